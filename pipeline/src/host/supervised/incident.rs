//! What the supervisor reports about a child: it died (exit code or signal) or hung (and
//! why), ranked so that the child that caused a failure is blamed before its neighbours.

use core::fmt;
use std::time::Duration;

/// Exit code of a child that failed because one of its peers failed or left (it says which
/// on stderr): blamed after every other incident.
pub const PEER_FAILED_EXIT_CODE: i32 = 3;

/// Why a child counts as hung.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HangCause {
    /// The process is stopped (SIGSTOP, SIGTSTP, a debugger).
    Stopped,
    /// It was working (not waiting on a link) and made no progress.
    Working,
    /// It was waiting to receive: the cause is more likely upstream.
    Receiving,
    /// It was waiting for room or a receiver: the cause is more likely downstream.
    Sending,
    /// It reports no activity (no [`ProgressFile`](super::progress_file::ProgressFile)).
    Silent,
}

impl HangCause {
    fn describe(self) -> &'static str {
        match self {
            Self::Stopped => "stopped by a signal (SIGSTOP?)",
            Self::Working => "while working",
            Self::Receiving => "while waiting to receive",
            Self::Sending => "while waiting to send",
            Self::Silent => "",
        }
    }
}

/// Something went wrong with one child.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Incident {
    /// The child ended with a non-zero exit code or by a signal.
    Died {
        /// The child's name.
        name: String,
        /// Its process id.
        pid: u32,
        /// Its exit code, if it exited.
        code: Option<i32>,
        /// The signal that ended it, if any.
        signal: Option<i32>,
    },
    /// The child reported no progress for longer than its hang timeout.
    Hung {
        /// The child's name.
        name: String,
        /// Its process id.
        pid: u32,
        /// Time since its last progress.
        silent_for: Duration,
        /// What it was doing.
        cause: HangCause,
    },
}

impl Incident {
    /// Order in which simultaneous incidents are blamed (lowest first): a child killed by a
    /// signal, then one stopped by a signal, one stuck while working, one that exited with
    /// an error of its own, one that exited because of a peer ([`PEER_FAILED_EXIT_CODE`]),
    /// and last one that hung waiting on a neighbour (the neighbour is the likelier cause).
    pub fn blame_rank(&self) -> u8 {
        match self {
            Self::Died { signal: Some(_), .. } => 0,
            Self::Hung { cause: HangCause::Stopped, .. } => 1,
            Self::Hung { cause: HangCause::Working | HangCause::Silent, .. } => 2,
            Self::Died { code: Some(PEER_FAILED_EXIT_CODE), .. } => 4,
            Self::Died { .. } => 3,
            Self::Hung { .. } => 5,
        }
    }

    /// The name of the child concerned.
    pub fn name(&self) -> &str {
        match self {
            Self::Died { name, .. } | Self::Hung { name, .. } => name,
        }
    }
}

/// The usual name of `signal` (`SIGTERM`), or `signal N` for one not listed.
pub fn signal_name(signal: i32) -> String {
    const NAMES: [(i32, &str); 8] = [
        (libc::SIGKILL, "SIGKILL"),
        (libc::SIGTERM, "SIGTERM"),
        (libc::SIGINT, "SIGINT"),
        (libc::SIGHUP, "SIGHUP"),
        (libc::SIGSEGV, "SIGSEGV"),
        (libc::SIGABRT, "SIGABRT"),
        (libc::SIGBUS, "SIGBUS"),
        (libc::SIGFPE, "SIGFPE"),
    ];
    NAMES.iter().find(|(n, _)| *n == signal).map_or_else(|| format!("signal {signal}"), |(_, name)| (*name).to_owned())
}

impl fmt::Display for Incident {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Died { name, pid, signal: Some(libc::SIGBUS), .. } => write!(
                f,
                "{name} (pid {pid}) was killed by SIGBUS: most likely the shared memory in {} ran out (check `df {}`)",
                crate::iox::SHM_DIR,
                crate::iox::SHM_DIR
            ),
            Self::Died { name, pid, signal: Some(signal), .. } => write!(f, "{name} (pid {pid}) was killed by {}", signal_name(*signal)),
            Self::Died { name, pid, code, .. } => match code {
                Some(code) => write!(f, "{name} (pid {pid}) exited with code {code}"),
                None => write!(f, "{name} (pid {pid}) ended abnormally"),
            },
            Self::Hung { name, pid, silent_for, cause } => {
                write!(f, "{name} (pid {pid}) hung: no progress for {:.1} s", silent_for.as_secs_f64())?;
                match cause {
                    HangCause::Silent => Ok(()),
                    cause => write!(f, ", {}", cause.describe()),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A child that exits because its peer failed is blamed after one killed by a signal.
    #[test]
    fn blame_order() {
        let died = |code, signal| Incident::Died { name: "x".into(), pid: 1, code, signal };
        let hung = |cause| Incident::Hung { name: "x".into(), pid: 1, silent_for: Duration::ZERO, cause };
        let order = [
            died(None, Some(libc::SIGKILL)),
            hung(HangCause::Stopped),
            hung(HangCause::Working),
            died(Some(1), None),
            died(Some(PEER_FAILED_EXIT_CODE), None),
            hung(HangCause::Receiving),
        ];
        assert!(order.windows(2).all(|w| w[0].blame_rank() < w[1].blame_rank()));
    }
}
