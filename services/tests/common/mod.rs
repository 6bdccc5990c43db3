//! Helpers shared by the end-to-end tests that run the `sinscal` binary.
// Each test crate includes this module and uses only some of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root (the tests run the binary from there, as a user would).
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A command for `binary`, run from the repository root with iceoryx2's log at errors only.
pub fn command(binary: &str) -> Command {
    let mut command = Command::new(binary);
    command.current_dir(workspace()).env("IOX2_LOG_LEVEL", "Error");
    command
}

/// `sinscal` as a [`Command`], for tests that add pipes, environment or wait on it.
pub fn sinscal_command() -> Command {
    command(env!("CARGO_BIN_EXE_sinscal"))
}

/// Run `sinscal ARGS` from the repository root.
pub fn sinscal<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    sinscal_command().args(args).output().unwrap()
}

/// The output of a run that must succeed.
pub fn ok(output: Output) -> Output {
    assert!(output.status.success(), "stderr: {}", String::from_utf8_lossy(&output.stderr));
    output
}

/// A run that must fail cleanly (no panic), its stderr naming every needle.
pub fn fails_with(output: Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "exited 0; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panicked: {stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "no {needle:?} in: {stderr}");
    }
}

/// A fresh scratch directory for test `name` of suite `suite`, unique to this process.
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinscal-{suite}-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A path as a command-line argument.
pub fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}
