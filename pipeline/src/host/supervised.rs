//! Starting, watching and stopping the stage processes of a pipeline.
//!
//! A [`Supervisor`] owns the child processes it spawned. [`Supervisor::poll`] reaps the
//! children that ended (`try_wait`, never blocking) and reports as an [`Incident`] each one
//! that died (non-zero exit or signal) or hung (made no progress, as told by
//! [`Supervisor::note_progress`], for longer than its hang timeout). [`Supervisor::wait`]
//! runs that loop until every child ended cleanly, or stops all the others on the first
//! incident and returns it, naming the child (of incidents seen in the same poll, a death by
//! signal is blamed first). [`Supervisor::stop_all`] sends SIGTERM, waits
//! a grace period, then sends SIGKILL to whatever is left, and reaps everything. Dropping a
//! supervisor stops its children too, so none outlives it; and a child started by
//! [`Supervisor::spawn`] gets the Linux parent-death signal (SIGKILL), so none outlives even a
//! supervisor killed with SIGKILL. The signal is tied to the *thread* that spawned the child:
//! keep a supervisor on the thread that created it.
//!
//! # Progress and blame
//!
//! A child may share a [`ProgressFile`] with the supervisor ([`Supervisor::watch_progress`]):
//! a message counter and what the child is doing (working, waiting to receive, waiting to
//! send). A child whose counter stands still longer than its hang timeout is reported as
//! [`Incident::Hung`], with the cause: stopped by a signal (`/proc/<pid>/stat` state `T`),
//! stuck while working, or waiting on a neighbour. The incidents of the first
//! [`DEFAULT_SETTLE`] after the first one are ranked ([`Incident::blame_rank`]) so that the
//! child that caused a failure is named, not the neighbours that failed because of it (a
//! child that exits with [`incident::PEER_FAILED_EXIT_CODE`] says it failed because of a peer).
//!
//! After a crash, [`Supervisor::stop_and_clean`] also removes the pipeline's iceoryx2
//! resources ([`IoxEnv::remove_all`]: dead-node clean-up, then every remaining file with
//! the pipeline's prefix), so the next run starts clean.
//!
//! ```no_run
//! use std::process::Command;
//! use std::time::Duration;
//! use sinscal_pipeline::host::supervised::Supervisor;
//!
//! let mut sup = Supervisor::new().grace(Duration::from_secs(2));
//! sup.spawn("sinscal-navigator", Command::new("sinscal-navigator").args(["--pipeline", "p1"]))?;
//! sup.spawn("sinscal-estimator", Command::new("sinscal-estimator").args(["--pipeline", "p1"]))?;
//! sup.set_hang_timeout("sinscal-estimator", Some(Duration::from_secs(5)))?;
//! match sup.wait(None, |_| {}) {
//!     Ok(()) => println!("all stages ended cleanly"),
//!     Err(e) => eprintln!("pipeline failed: {e}"), // e.g. "sinscal-estimator (pid 4711) was killed by SIGKILL"
//! }
//! # Ok::<(), sinscal_pipeline::host::supervised::SupervisorError>(())
//! ```

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

use crate::iox::{CleanupError, IoxEnv, RemovalReport};

pub mod incident;
pub mod progress_file;

use incident::{HangCause, Incident};
use progress_file::{Activity, ProgressFile};

/// Time between SIGTERM and SIGKILL in [`Supervisor::stop_all`], by default.
pub const DEFAULT_GRACE: Duration = Duration::from_secs(2);

/// How often [`Supervisor::wait`] and [`Supervisor::stop_all`] look at the children, by
/// default.
pub const DEFAULT_POLL_INTERVAL: Duration = Duration::from_millis(20);

/// How long [`Supervisor::wait`] keeps collecting incidents after the first one, by default,
/// before it blames one: a neighbour of a failed child often fails within milliseconds.
pub const DEFAULT_SETTLE: Duration = Duration::from_millis(500);

/// Errors of the supervisor.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// A child could not be started.
    #[error("starting {name}: {cause}")]
    Spawn {
        /// The child's name.
        name: String,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A child name is already taken or unknown.
    #[error("{0}")]
    Name(String),
    /// Querying a child's status failed.
    #[error("watching {name}: {cause}")]
    Wait {
        /// The child's name.
        name: String,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A child died or hung; the others were stopped.
    #[error("{0}")]
    Failed(Incident),
    /// The children did not all end in time; they were stopped.
    #[error("timed out after {waited:?} with {} still running", running.join(", "))]
    Timeout {
        /// How long [`Supervisor::wait`] waited.
        waited: Duration,
        /// The children that were still running.
        running: Vec<String>,
    },
}

/// How [`Supervisor::stop_all`] ended a child.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopKind {
    /// It had already ended.
    AlreadyEnded,
    /// It ended after SIGTERM, within the grace period.
    Terminated,
    /// It needed SIGKILL.
    Killed,
}

/// One child as [`Supervisor::stop_all`] left it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Stopped {
    /// The child's name.
    pub name: String,
    /// How it ended.
    pub kind: StopKind,
}

/// True when the process `pid` is stopped (state `T` or `t` in `/proc/<pid>/stat`).
fn is_stopped(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // The state follows the command name, which is in parentheses and may contain anything.
    stat.rfind(')').and_then(|i| stat[i + 1..].split_whitespace().next()).is_some_and(|state| state == "T" || state == "t")
}

#[derive(Debug)]
struct Supervised {
    name: String,
    child: Child,
    status: Option<ExitStatus>,
    reported: bool,
    hang_timeout: Option<Duration>,
    last_progress: Instant,
    progress: Option<(ProgressFile, u64)>,
    /// Allowed silence until the progress counter first moves (start-up work).
    startup_timeout: Option<Duration>,
}

impl Supervised {
    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Reaps the child if it ended; true when it has ended.
    fn reap(&mut self) -> Result<bool, SupervisorError> {
        if self.status.is_none() {
            self.status = self.child.try_wait().map_err(|source| SupervisorError::Wait { name: self.name.clone(), cause: source })?;
        }
        Ok(self.status.is_some())
    }

    fn signal(&self, signal: i32) {
        let Ok(pid) = libc::pid_t::try_from(self.pid()) else {
            return;
        };
        // SAFETY: kill has no memory-safety preconditions. The child is not reaped yet
        // (status is None), so its pid cannot have been reused by another process. ESRCH
        // (already gone) is harmless and ignored.
        unsafe {
            libc::kill(pid, signal);
        }
    }

    /// Moves the hang clock if the child's progress counter moved.
    fn read_progress(&mut self) {
        if let Some((file, last)) = &mut self.progress {
            let now = file.count();
            if now != *last {
                *last = now;
                self.last_progress = Instant::now();
                self.startup_timeout = None;
            }
        }
    }

    fn hang(&self) -> Option<Incident> {
        let silent_for = self.last_progress.elapsed();
        let allowed = self.hang_timeout.map(|t| self.startup_timeout.map_or(t, |s| s.max(t)));
        if allowed.is_none_or(|t| silent_for <= t) {
            return None;
        }
        let cause = if is_stopped(self.pid()) {
            HangCause::Stopped
        } else {
            match self.progress.as_ref().map(|(file, _)| file.activity()) {
                None => HangCause::Silent,
                Some(Activity::Working) => HangCause::Working,
                Some(Activity::Receiving) => HangCause::Receiving,
                Some(Activity::Sending) => HangCause::Sending,
            }
        };
        Some(Incident::Hung { name: self.name.clone(), pid: self.pid(), silent_for, cause })
    }

    fn incident(&self) -> Option<Incident> {
        let status = self.status?;
        (!status.success()).then(|| Incident::Died { name: self.name.clone(), pid: self.pid(), code: status.code(), signal: status.signal() })
    }
}

/// Owns and watches a set of named child processes; see the module docs.
#[derive(Debug)]
pub struct Supervisor {
    children: Vec<Supervised>,
    grace: Duration,
    poll_interval: Duration,
    settle: Duration,
}

impl Default for Supervisor {
    fn default() -> Self {
        Self { children: Vec::new(), grace: DEFAULT_GRACE, poll_interval: DEFAULT_POLL_INTERVAL, settle: DEFAULT_SETTLE }
    }
}

impl Supervisor {
    /// No children yet; grace [`DEFAULT_GRACE`], poll interval [`DEFAULT_POLL_INTERVAL`].
    pub fn new() -> Self {
        Self::default()
    }

    /// Time between SIGTERM and SIGKILL.
    pub fn grace(mut self, grace: Duration) -> Self {
        self.grace = grace;
        self
    }

    /// How often children are looked at.
    pub fn poll_interval(mut self, interval: Duration) -> Self {
        self.poll_interval = interval;
        self
    }

    /// How long incidents are collected after the first before one is blamed.
    pub fn settle(mut self, settle: Duration) -> Self {
        self.settle = settle;
        self
    }

    /// Starts `command` as the child `name`; returns its pid. The child gets SIGKILL when
    /// the thread calling this ends (Linux parent-death signal), so it cannot outlive a
    /// supervisor that was killed.
    pub fn spawn(&mut self, name: &str, command: &mut Command) -> Result<u32, SupervisorError> {
        if self.children.iter().any(|c| c.name == name) {
            return Err(SupervisorError::Name(format!("a child named {name} already exists")));
        }
        // SAFETY: getpid has no preconditions.
        let parent = unsafe { libc::getpid() };
        // SAFETY: the hook runs in the child between fork and exec and calls only the
        // async-signal-safe prctl and getppid; it allocates nothing.
        unsafe {
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The parent may have died before prctl took effect: then no signal comes.
                if libc::getppid() != parent {
                    return Err(std::io::Error::other("the supervisor died while starting this child"));
                }
                Ok(())
            });
        }
        let child = command.spawn().map_err(|source| SupervisorError::Spawn { name: name.to_owned(), cause: source })?;
        let pid = child.id();
        self.children.push(Supervised {
            name: name.to_owned(),
            child,
            status: None,
            reported: false,
            hang_timeout: None,
            last_progress: Instant::now(),
            progress: None,
            startup_timeout: None,
        });
        Ok(pid)
    }

    /// Watches the child `name`'s [`ProgressFile`]: every change of its counter is progress,
    /// and it counts as hung after `hang_timeout` without any (`startup_timeout`, if longer,
    /// until its first progress). The clock starts now.
    pub fn watch_progress(&mut self, name: &str, file: ProgressFile, hang_timeout: Duration, startup_timeout: Duration) -> Result<(), SupervisorError> {
        let child = self.child_mut(name)?;
        let count = file.count();
        child.progress = Some((file, count));
        child.hang_timeout = Some(hang_timeout);
        child.startup_timeout = Some(startup_timeout);
        child.last_progress = Instant::now();
        Ok(())
    }

    fn child_mut(&mut self, name: &str) -> Result<&mut Supervised, SupervisorError> {
        self.children.iter_mut().find(|c| c.name == name).ok_or_else(|| SupervisorError::Name(format!("no child named {name}")))
    }

    /// Reports the child `name` as hung after `timeout` without [`Self::note_progress`]
    /// (`None`: never). The clock starts now.
    pub fn set_hang_timeout(&mut self, name: &str, timeout: Option<Duration>) -> Result<(), SupervisorError> {
        let child = self.child_mut(name)?;
        child.hang_timeout = timeout;
        child.last_progress = Instant::now();
        Ok(())
    }

    /// The child `name` made progress (resets its hang clock).
    pub fn note_progress(&mut self, name: &str) -> Result<(), SupervisorError> {
        self.child_mut(name)?.last_progress = Instant::now();
        Ok(())
    }

    /// The pid of child `name`.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.children.iter().find(|c| c.name == name).map(Supervised::pid)
    }

    /// Names of the children not known to have ended.
    pub fn running(&self) -> Vec<String> {
        self.children.iter().filter(|c| c.status.is_none()).map(|c| c.name.clone()).collect()
    }

    /// Exit status of each child that ended, by name.
    pub fn exit_statuses(&self) -> Vec<(String, ExitStatus)> {
        self.children.iter().filter_map(|c| c.status.map(|s| (c.name.clone(), s))).collect()
    }

    /// Reaps ended children without blocking; returns the new incidents (each reported
    /// once).
    pub fn poll(&mut self) -> Result<Vec<Incident>, SupervisorError> {
        let mut incidents = Vec::new();
        for c in &mut self.children {
            let ended = c.reap()?;
            if c.reported {
                continue;
            }
            c.read_progress();
            let incident = if ended { c.incident() } else { c.hang() };
            if let Some(incident) = incident {
                c.reported = true;
                incidents.push(incident);
            }
        }
        Ok(incidents)
    }

    /// [`Self::poll`]; after a first incident, keeps polling for the settle time (or until
    /// every child ended) and returns the incident to blame ([`Incident::blame_rank`]).
    pub fn poll_blamed(&mut self) -> Result<Option<Incident>, SupervisorError> {
        let mut incidents = self.poll()?;
        if incidents.is_empty() {
            return Ok(None);
        }
        let deadline = crate::transport::instant_after(Instant::now(), self.settle);
        while Instant::now() < deadline && !self.running().is_empty() {
            std::thread::sleep(self.poll_interval);
            incidents.extend(self.poll()?);
        }
        Ok(incidents.into_iter().min_by_key(Incident::blame_rank))
    }

    /// Watches until every child ended cleanly (`Ok`), a child died or hung (stops the
    /// rest, returns [`SupervisorError::Failed`] naming it), or `timeout` passed (stops all,
    /// [`SupervisorError::Timeout`]). `on_tick` runs once per poll, e.g. to show progress
    /// or call [`Self::note_progress`].
    pub fn wait(&mut self, timeout: Option<Duration>, mut on_tick: impl FnMut(&mut Supervisor)) -> Result<(), SupervisorError> {
        let start = Instant::now();
        loop {
            on_tick(self);
            if let Some(first) = self.poll_blamed()? {
                self.stop_all();
                return Err(SupervisorError::Failed(first));
            }
            if self.running().is_empty() {
                return Ok(());
            }
            if timeout.is_some_and(|t| start.elapsed() >= t) {
                let running = self.running();
                self.stop_all();
                return Err(SupervisorError::Timeout { waited: start.elapsed(), running });
            }
            std::thread::sleep(self.poll_interval);
        }
    }

    /// Stops every child: SIGTERM, up to the grace period to end, then SIGKILL; reaps all.
    pub fn stop_all(&mut self) -> Vec<Stopped> {
        let mut kinds: Vec<StopKind> = self
            .children
            .iter_mut()
            .map(|c| match c.reap() {
                Ok(false) => {
                    c.signal(libc::SIGTERM);
                    StopKind::Terminated
                }
                _ => StopKind::AlreadyEnded,
            })
            .collect();
        let deadline = crate::transport::instant_after(Instant::now(), self.grace);
        while Instant::now() < deadline && self.children.iter_mut().any(|c| !c.reap().unwrap_or(true)) {
            std::thread::sleep(self.poll_interval);
        }
        for (c, kind) in self.children.iter_mut().zip(kinds.iter_mut()) {
            if !c.reap().unwrap_or(false) {
                c.signal(libc::SIGKILL);
                *kind = StopKind::Killed;
                // Blocking reap: SIGKILL cannot be ignored, so this returns promptly.
                c.status = c.child.wait().ok();
            }
        }
        self.children.iter().zip(kinds).map(|(c, kind)| Stopped { name: c.name.clone(), kind }).collect()
    }

    /// [`Self::stop_all`], then removes the pipeline's iceoryx2 resources.
    pub fn stop_and_clean(&mut self, env: &IoxEnv) -> Result<(Vec<Stopped>, RemovalReport), CleanupError> {
        let stopped = self.stop_all();
        let removed = env.remove_all()?;
        Ok((stopped, removed))
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop_all();
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    fn sleeper(seconds: &str) -> Command {
        let mut c = Command::new("sleep");
        c.arg(seconds);
        c
    }

    #[test]
    fn clean_exit_is_ok() {
        let mut sup = Supervisor::new();
        sup.spawn("t", &mut Command::new("true")).unwrap();
        sup.wait(Some(Duration::from_secs(5)), |_| {}).unwrap();
    }

    #[test]
    fn a_child_killed_by_sigbus_is_explained_as_shared_memory_exhaustion() {
        let mut sup = Supervisor::new();
        sup.spawn("shm", Command::new("sh").args(["-c", "kill -BUS $$"])).unwrap();
        let err = sup.wait(Some(Duration::from_secs(5)), |_| {}).unwrap_err().to_string();
        assert!(err.contains("SIGBUS") && err.contains("shared memory") && err.contains("/dev/shm"), "{err}");
    }

    #[test]
    fn failing_child_is_named_and_the_rest_stopped() {
        let mut sup = Supervisor::new().grace(Duration::from_millis(500));
        sup.spawn("long", &mut sleeper("30")).unwrap();
        sup.spawn("bad", &mut Command::new("false")).unwrap();
        let err = sup.wait(Some(Duration::from_secs(5)), |_| {}).unwrap_err();
        assert!(matches!(&err, SupervisorError::Failed(i) if i.name() == "bad"), "{err}");
        assert!(err.to_string().contains("exited with code 1"), "{err}");
        assert!(sup.running().is_empty());
    }

    #[test]
    fn hung_child_is_reported() {
        let mut sup = Supervisor::new().grace(Duration::from_millis(500));
        sup.spawn("quiet", &mut sleeper("30")).unwrap();
        sup.set_hang_timeout("quiet", Some(Duration::from_millis(50))).unwrap();
        let err = sup.wait(Some(Duration::from_secs(5)), |_| {}).unwrap_err();
        assert!(matches!(&err, SupervisorError::Failed(Incident::Hung { name, .. }) if name == "quiet"));
        let stopped = sup.exit_statuses();
        assert_eq!(stopped[0].1.signal(), Some(libc::SIGTERM));
    }

    fn progress_file(tag: &str) -> (ProgressFile, PathBuf) {
        let path = std::env::temp_dir().join(format!("sinscal-progress-test-{}-{tag}", std::process::id()));
        (ProgressFile::create(&path).unwrap(), path)
    }

    /// Of a stopped child and a child waiting on it, the stopped one is blamed, though both
    /// are silent; a waiting child is blamed last.
    #[test]
    fn a_stopped_child_is_blamed_before_a_waiting_one() {
        let mut sup = Supervisor::new().grace(Duration::from_millis(500)).settle(Duration::from_millis(200));
        let timeout = Duration::from_millis(100);
        let (waiting, waiting_path) = progress_file("waiting");
        waiting.set_activity(Activity::Receiving);
        sup.spawn("waiting", &mut sleeper("30")).unwrap();
        sup.watch_progress("waiting", waiting, timeout, timeout).unwrap();
        let (stopped, stopped_path) = progress_file("stopped");
        sup.spawn("stopped", &mut sleeper("30")).unwrap();
        sup.watch_progress("stopped", stopped, timeout, timeout).unwrap();
        // SAFETY: kill(2) on our own child, not yet reaped.
        unsafe { libc::kill(sup.pid("stopped").unwrap() as i32, libc::SIGSTOP) };
        let err = sup.wait(Some(Duration::from_secs(5)), |_| {}).unwrap_err();
        assert!(matches!(&err, SupervisorError::Failed(Incident::Hung { name, cause: HangCause::Stopped, .. }) if name == "stopped"), "{err}");
        assert!(err.to_string().contains("stopped by a signal"), "{err}");
        assert!(sup.running().is_empty(), "a stopped child is killed too");
        let _ = (std::fs::remove_file(waiting_path), std::fs::remove_file(stopped_path));
    }

    /// The parent-death signal: a child goes with its supervisor. The kernel sends it when
    /// the spawning thread ends (as it does when a SIGKILLed process's threads end), which a
    /// test can show without killing itself.
    #[test]
    fn a_child_dies_with_its_supervisor() {
        let pid = std::thread::spawn(|| {
            let mut sup = Supervisor::new();
            let pid = sup.spawn("orphan", &mut sleeper("30")).unwrap();
            // Forget the supervisor: its Drop would stop the child, the test is about the
            // kernel doing it when the spawning thread is gone.
            std::mem::forget(sup);
            pid
        })
        .join()
        .unwrap();
        let start = Instant::now();
        let mut status = 0;
        // SAFETY: waitpid on our own child; status is a valid out pointer.
        while unsafe { libc::waitpid(pid as i32, &mut status, libc::WNOHANG) } == 0 {
            assert!(start.elapsed() < Duration::from_secs(5), "the child outlived the thread that spawned it");
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(libc::WIFSIGNALED(status) && libc::WTERMSIG(status) == libc::SIGKILL);
    }
}
