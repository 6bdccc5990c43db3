//! Diagnostics through `tracing`: what the program noticed on the way (a dead run's leftovers
//! removed, a refused real-time setting, the attitude reference chosen), as opposed to results
//! and errors, which go to stdout and stderr as before. `RUST_LOG` (e.g. `RUST_LOG=debug`,
//! `RUST_LOG=sinscal_services=trace`) picks what is shown; without it `-q` shows errors only,
//! the default warnings, `-v` information, `-vv` debugging, `-vvv` everything.

use std::sync::OnceLock;

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{reload, EnvFilter, Registry};

/// The filter shown without `RUST_LOG` and without `-q`/`-v`: warnings, but only errors of
/// the zenoh crates (the bridge and `monitor --zenoh`), whose warnings repeat the failure the
/// command reports itself, with source paths of the build machine in them.
pub const DEFAULT_FILTER: &str = "warn,zenoh=error";

static FILTER: OnceLock<reload::Handle<EnvFilter, Registry>> = OnceLock::new();

/// Starts the diagnostics on stderr, filtered by `RUST_LOG` or else [`DEFAULT_FILTER`]; a
/// command raises or lowers it with [`set_verbosity`]. Lines are the level and the message.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    let (filter, handle) = reload::Layer::new(filter);
    let format = tracing_subscriber::fmt::layer().with_writer(std::io::stderr).without_time().with_target(false);
    if tracing_subscriber::registry().with(filter).with(format).try_init().is_ok() {
        let _ = FILTER.set(handle);
    }
}

/// The filter of `-q` (`quiet`) or `verbose` times `-v`.
pub fn filter_for(quiet: bool, verbose: u8) -> &'static str {
    match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => DEFAULT_FILTER,
        (false, 1) => "info",
        (false, 2) => "debug",
        _ => "trace",
    }
}

/// Applies a command's `-q`/`-v` unless `RUST_LOG` is set (it wins), and hands the same
/// filter to the services this process starts (through their environment).
pub fn set_verbosity(quiet: bool, verbose: u8) {
    if std::env::var_os(EnvFilter::DEFAULT_ENV).is_some() {
        return;
    }
    let filter = filter_for(quiet, verbose);
    if let Some(handle) = FILTER.get() {
        let _ = handle.reload(EnvFilter::new(filter));
    }
    // Still one thread here: the command has started nothing yet.
    std::env::set_var(EnvFilter::DEFAULT_ENV, filter);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quiet_shows_errors_only_and_each_v_shows_more() {
        assert_eq!(filter_for(true, 2), "error");
        let levels: Vec<&str> = (0..5).map(|v| filter_for(false, v)).collect();
        assert_eq!(levels, [DEFAULT_FILTER, "info", "debug", "trace", "trace"]);
    }
}
