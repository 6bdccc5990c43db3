//! Helpers shared by the integration tests: re-executing the test binary as a peer process.
//!
//! A test spawns `current_exe()` filtered to its own `peer_entry` test, with the role and
//! its arguments in environment variables; `peer_entry` runs the role and exits the
//! process with the role's result, so the parent sees an ordinary exit status.

#![allow(dead_code)]

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use sinscal_pipeline::iox::{IoxEnv, IoxOptions, SignalHandling};
use sinscal_pipeline::names::PipelineName;

/// Environment variable naming the peer role; unset in the parent test process.
pub const ROLE_VAR: &str = "SINSCAL_PIPELINE_TEST_ROLE";
/// Environment variable carrying the pipeline name.
pub const PIPELINE_VAR: &str = "SINSCAL_PIPELINE_TEST_PIPELINE";
/// Environment variable carrying the role's argument.
pub const ARG_VAR: &str = "SINSCAL_PIPELINE_TEST_ARG";

/// Exit code of a peer whose role returned an error.
pub const EXIT_ROLE_FAILED: i32 = 3;

/// Generous bound for anything a test waits on.
pub const TEST_TIMEOUT: Duration = Duration::from_secs(20);

/// A fresh pipeline name for one test.
pub fn test_pipeline(tag: &str) -> PipelineName {
    PipelineName::new(&format!("t-{tag}-{}", PipelineName::unique().as_str())).expect("valid test pipeline name")
}

/// The iceoryx2 environment of the parent test process: signals untouched, so the test
/// harness keeps its own Ctrl-C behaviour; no config file, so tests do not depend on cwd.
pub fn parent_env(pipeline: &PipelineName) -> IoxEnv {
    IoxEnv::new(pipeline, &IoxOptions::new().config_file(None).signal_handling(SignalHandling::Untouched)).expect("iceoryx2 environment")
}

/// Removes a pipeline's iceoryx2 files when dropped, even if the test panicked. Declare it
/// before any context of the pipeline, so it is dropped after them.
pub struct CleanupGuard(pub IoxEnv);

impl Drop for CleanupGuard {
    fn drop(&mut self) {
        if let Err(e) = self.0.remove_all() {
            eprintln!("cleaning up {}: {e}", self.0.pipeline());
        }
    }
}

/// The environment of a peer process: SIGTERM surfaces as a clean termination request.
pub fn peer_env(pipeline: &PipelineName) -> IoxEnv {
    IoxEnv::new(pipeline, &IoxOptions::new().config_file(None)).expect("iceoryx2 environment")
}

/// The command that runs `role` with `arg` in a peer process.
pub fn peer_command(entry: &str, role: &str, pipeline: &PipelineName, arg: &str) -> Command {
    let exe = std::env::current_exe().expect("test executable path");
    let mut cmd = Command::new(exe);
    cmd.args([entry, "--exact", "--nocapture", "--test-threads", "1"]).env(ROLE_VAR, role).env(PIPELINE_VAR, pipeline.as_str()).env(ARG_VAR, arg).stdout(Stdio::null());
    cmd
}

/// Spawns a peer.
pub fn spawn_peer(entry: &str, role: &str, pipeline: &PipelineName, arg: &str) -> Child {
    peer_command(entry, role, pipeline, arg).spawn().expect("spawn peer")
}

/// In a peer process: the role, pipeline and argument; `None` in the parent.
pub fn peer_role() -> Option<(String, PipelineName, String)> {
    let role = std::env::var(ROLE_VAR).ok()?;
    let pipeline = std::env::var(PIPELINE_VAR).expect("pipeline variable");
    let arg = std::env::var(ARG_VAR).unwrap_or_default();
    Some((role, PipelineName::new(&pipeline).expect("valid pipeline"), arg))
}

/// Ends a peer process with the role's outcome.
pub fn exit_with(result: Result<(), String>) -> ! {
    match result {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            eprintln!("peer failed: {e}");
            std::process::exit(EXIT_ROLE_FAILED)
        }
    }
}

/// Sends `signal` to `pid`.
pub fn send_signal(pid: u32, signal: i32) {
    // SAFETY: kill has no memory-safety preconditions; the pid belongs to a child this test
    // has not reaped yet.
    unsafe {
        libc::kill(pid as libc::pid_t, signal);
    }
}

/// Files anywhere under this user's iceoryx2 root or in /dev/shm whose name mentions `pipeline`.
pub fn files_mentioning(pipeline: &PipelineName) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, needle: &str, out: &mut Vec<std::path::PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, needle, out);
            } else if e.file_name().to_string_lossy().contains(needle) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&sinscal_pipeline::run_state::iceoryx_root().expect("run-state directory"), pipeline.as_str(), &mut out);
    walk(std::path::Path::new("/dev/shm"), pipeline.as_str(), &mut out);
    out
}
