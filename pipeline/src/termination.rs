//! The signals that ask a stage to stop cleanly: what a transport error reports when one
//! arrived, and what a service re-raises after its clean stop so that it dies by that signal.

/// A signal asking a stage to stop cleanly (caught under [`crate::iox::SignalHandling::Surface`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TerminationSignal {
    /// SIGINT (Ctrl-C).
    Interrupt,
    /// SIGTERM.
    Terminate,
}

impl TerminationSignal {
    /// The signal's number, to re-raise it after a clean stop.
    pub fn number(self) -> i32 {
        match self {
            Self::Interrupt => libc::SIGINT,
            Self::Terminate => libc::SIGTERM,
        }
    }
}

impl core::fmt::Display for TerminationSignal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Interrupt => "SIGINT",
            Self::Terminate => "SIGTERM",
        })
    }
}
