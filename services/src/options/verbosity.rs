//! How much a long job says on stderr (`-q`, `-v`).

use clap::Args;

/// How much a long job says on stderr (`-q`, `-v`).
#[derive(Args, Clone, Copy)]
pub struct VerbosityArgs {
    /// Nothing on stderr but errors (the result still goes to stdout).
    #[arg(short, long, conflicts_with = "verbose")]
    pub quiet: bool,
    /// More: every service's messages (calibrate), every run (montecarlo), the files written;
    /// again (-vv, -vvv) for debugging diagnostics (see also RUST_LOG, docs/src/cli.md).
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub verbose: u8,
}

impl VerbosityArgs {
    pub fn level(self) -> crate::outputs::progress_bars::Verbosity {
        crate::outputs::progress_bars::Verbosity::from_flags(self.quiet, self.verbose > 0)
    }

    /// Sets the diagnostics' filter to these flags (see [`crate::service::logging`]).
    pub fn apply_to_logging(self) {
        crate::service::logging::set_verbosity(self.quiet, self.verbose);
    }
}
