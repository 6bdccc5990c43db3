//! Loading a config or a scheme named on the command line: the file, or the compiled-in copy
//! of a shipped one, said on stderr; and the one way a note reaches stderr ([`say_line`]).

use anyhow::Result;
use sinscal::config::{Config, ConfigOrigin};

/// Set by `-q`: no notes on stderr (errors still go there).
static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Silences the notes of this process (`-q`): [`load_config`]'s "using the built-in copy".
pub fn be_quiet() {
    QUIET.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Loads a config file, or the compiled-in copy of a shipped one when `path` does not exist
/// from here but names one (`config/swing.toml` run from another directory), saying so on
/// stderr unless this process is a service started by the supervisor (which said it already).
pub fn load_config(path: &std::path::Path) -> Result<Config> {
    let (config, origin) = Config::load(path)?;
    static SAID: std::sync::Once = std::sync::Once::new();
    if origin == ConfigOrigin::Builtin && std::env::var_os(SUPERVISED_ENV).is_none() && !QUIET.load(std::sync::atomic::Ordering::Relaxed) {
        SAID.call_once(|| say_line(&format!("sinscal: {} not found from {}; using the built-in copy of the shipped config", path.display(), current_dir_text())));
    }
    if config.scheme_origin == ConfigOrigin::Builtin && origin == ConfigOrigin::File {
        say_builtin_scheme(&config.scheme, &format!("next to {}", path.display()));
    }
    Ok(config)
}

/// Loads a scheme given on the command line (`plan --scheme`, `montecarlo --scheme`): the
/// file, or the shipped scheme it names when there is no such file from here.
pub fn load_scheme(path: &std::path::Path) -> Result<(sinscal::motion::scheme::Scheme, ConfigOrigin)> {
    let (scheme, origin) = sinscal::config::load_scheme(path, path)?;
    if origin == ConfigOrigin::Builtin {
        say_builtin_scheme(path, &format!("from {}", current_dir_text()));
    }
    Ok((scheme, origin))
}

fn say_builtin_scheme(scheme: &std::path::Path, looked: &str) {
    if std::env::var_os(SUPERVISED_ENV).is_none() {
        say_line(&format!("sinscal: scheme {} not found {looked}; using the shipped scheme of that name", scheme.display()));
    }
}

fn current_dir_text() -> String {
    std::env::current_dir().map(|d| d.display().to_string()).unwrap_or_else(|_| "here".into())
}

/// Writes `line` and its newline to stderr in one write: the lines of several services on
/// one pipe (the supervisor's) never mix mid-line.
pub fn say_line(line: &str) {
    use std::io::Write;
    let _ = std::io::stderr().lock().write_all(format!("{line}\n").as_bytes());
}

/// Set by the supervisor in the environment of the services it starts.
pub const SUPERVISED_ENV: &str = "SINSCAL_SUPERVISED";
