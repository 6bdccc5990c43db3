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
//! supervisor stops its children too, so none outlives it.
//!
//! After a crash, [`Supervisor::stop_and_clean`] also removes the pipeline's iceoryx2
//! resources ([`IoxEnv::remove_all`]: dead-node clean-up, then every remaining file with
//! the pipeline's prefix), so the next run starts clean.
//!
//! ```no_run
//! use std::process::Command;
//! use std::time::Duration;
//! use sinscal_pipeline::supervisor::Supervisor;
//!
//! let mut sup = Supervisor::new().grace(Duration::from_secs(2));
//! sup.spawn("sinscal-navigator", Command::new("sinscal-navigator").args(["--pipeline", "p1"]))?;
//! sup.spawn("sinscal-estimator", Command::new("sinscal-estimator").args(["--pipeline", "p1"]))?;
//! sup.set_hang_timeout("sinscal-estimator", Some(Duration::from_secs(5)))?;
//! match sup.wait(None, |_| {}) {
//!     Ok(()) => println!("all stages ended cleanly"),
//!     Err(e) => eprintln!("pipeline failed: {e}"), // e.g. "sinscal-estimator (pid 4711) was killed by SIGKILL"
//! }
//! # Ok::<(), sinscal_pipeline::supervisor::SupervisorError>(())
//! ```

use core::fmt;
use std::os::unix::process::ExitStatusExt;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

use crate::iox::{CleanupError, IoxEnv, RemovalReport};

/// Time between SIGTERM and SIGKILL in [`Supervisor::stop_all`], by default.
pub const DEFAULT_GRACE: Duration = Duration::from_secs(2);

/// How often [`Supervisor::wait`] and [`Supervisor::stop_all`] look at the children, by
/// default.
pub const DEFAULT_POLL_INTERVAL: Duration = Duration::from_millis(20);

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
    },
}

impl Incident {
    /// Order in which simultaneous incidents are blamed: a child killed by a signal is more
    /// likely the cause than one that hung, and one that hung more than one that exited with
    /// an error (often the consequence of a dead neighbour).
    pub fn blame_rank(&self) -> u8 {
        match self {
            Self::Died {
                signal: Some(_), ..
            } => 0,
            Self::Hung { .. } => 1,
            Self::Died { .. } => 2,
        }
    }

    /// The name of the child concerned.
    pub fn name(&self) -> &str {
        match self {
            Self::Died { name, .. } | Self::Hung { name, .. } => name,
        }
    }
}

fn signal_name(signal: i32) -> String {
    const NAMES: [(i32, &str); 7] = [
        (libc::SIGKILL, "SIGKILL"),
        (libc::SIGTERM, "SIGTERM"),
        (libc::SIGINT, "SIGINT"),
        (libc::SIGSEGV, "SIGSEGV"),
        (libc::SIGABRT, "SIGABRT"),
        (libc::SIGBUS, "SIGBUS"),
        (libc::SIGFPE, "SIGFPE"),
    ];
    NAMES.iter().find(|(n, _)| *n == signal).map_or_else(
        || format!("signal {signal}"),
        |(_, name)| (*name).to_owned(),
    )
}

impl fmt::Display for Incident {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Died {
                name,
                pid,
                signal: Some(signal),
                ..
            } => write!(
                f,
                "{name} (pid {pid}) was killed by {}",
                signal_name(*signal)
            ),
            Self::Died {
                name, pid, code, ..
            } => match code {
                Some(code) => write!(f, "{name} (pid {pid}) exited with code {code}"),
                None => write!(f, "{name} (pid {pid}) ended abnormally"),
            },
            Self::Hung {
                name,
                pid,
                silent_for,
            } => write!(f, "{name} (pid {pid}) hung: no progress for {silent_for:?}"),
        }
    }
}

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

#[derive(Debug)]
struct Supervised {
    name: String,
    child: Child,
    status: Option<ExitStatus>,
    reported: bool,
    hang_timeout: Option<Duration>,
    last_progress: Instant,
}

impl Supervised {
    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Reaps the child if it ended; true when it has ended.
    fn reap(&mut self) -> Result<bool, SupervisorError> {
        if self.status.is_none() {
            self.status = self
                .child
                .try_wait()
                .map_err(|source| SupervisorError::Wait {
                    name: self.name.clone(),
                    cause: source,
                })?;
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

    fn incident(&self) -> Option<Incident> {
        let status = self.status?;
        (!status.success()).then(|| Incident::Died {
            name: self.name.clone(),
            pid: self.pid(),
            code: status.code(),
            signal: status.signal(),
        })
    }
}

/// Owns and watches a set of named child processes; see the module docs.
#[derive(Debug)]
pub struct Supervisor {
    children: Vec<Supervised>,
    grace: Duration,
    poll_interval: Duration,
}

impl Default for Supervisor {
    fn default() -> Self {
        Self {
            children: Vec::new(),
            grace: DEFAULT_GRACE,
            poll_interval: DEFAULT_POLL_INTERVAL,
        }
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

    /// Starts `command` as the child `name`; returns its pid.
    pub fn spawn(&mut self, name: &str, command: &mut Command) -> Result<u32, SupervisorError> {
        if self.children.iter().any(|c| c.name == name) {
            return Err(SupervisorError::Name(format!(
                "a child named {name} already exists"
            )));
        }
        let child = command.spawn().map_err(|source| SupervisorError::Spawn {
            name: name.to_owned(),
            cause: source,
        })?;
        let pid = child.id();
        self.children.push(Supervised {
            name: name.to_owned(),
            child,
            status: None,
            reported: false,
            hang_timeout: None,
            last_progress: Instant::now(),
        });
        Ok(pid)
    }

    fn child_mut(&mut self, name: &str) -> Result<&mut Supervised, SupervisorError> {
        self.children
            .iter_mut()
            .find(|c| c.name == name)
            .ok_or_else(|| SupervisorError::Name(format!("no child named {name}")))
    }

    /// Reports the child `name` as hung after `timeout` without [`Self::note_progress`]
    /// (`None`: never). The clock starts now.
    pub fn set_hang_timeout(
        &mut self,
        name: &str,
        timeout: Option<Duration>,
    ) -> Result<(), SupervisorError> {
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
        self.children
            .iter()
            .find(|c| c.name == name)
            .map(Supervised::pid)
    }

    /// Names of the children not known to have ended.
    pub fn running(&self) -> Vec<String> {
        self.children
            .iter()
            .filter(|c| c.status.is_none())
            .map(|c| c.name.clone())
            .collect()
    }

    /// Exit status of each child that ended, by name.
    pub fn exit_statuses(&self) -> Vec<(String, ExitStatus)> {
        self.children
            .iter()
            .filter_map(|c| c.status.map(|s| (c.name.clone(), s)))
            .collect()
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
            let incident = if ended {
                c.incident()
            } else {
                c.hang_timeout
                    .filter(|t| c.last_progress.elapsed() > *t)
                    .map(|_| Incident::Hung {
                        name: c.name.clone(),
                        pid: c.pid(),
                        silent_for: c.last_progress.elapsed(),
                    })
            };
            if let Some(incident) = incident {
                c.reported = true;
                incidents.push(incident);
            }
        }
        Ok(incidents)
    }

    /// Watches until every child ended cleanly (`Ok`), a child died or hung (stops the
    /// rest, returns [`SupervisorError::Failed`] naming it), or `timeout` passed (stops all,
    /// [`SupervisorError::Timeout`]). `on_tick` runs once per poll, e.g. to show progress
    /// or call [`Self::note_progress`].
    pub fn wait(
        &mut self,
        timeout: Option<Duration>,
        mut on_tick: impl FnMut(&mut Supervisor),
    ) -> Result<(), SupervisorError> {
        let start = Instant::now();
        loop {
            on_tick(self);
            if let Some(first) = self.poll()?.into_iter().min_by_key(Incident::blame_rank) {
                self.stop_all();
                return Err(SupervisorError::Failed(first));
            }
            if self.running().is_empty() {
                return Ok(());
            }
            if timeout.is_some_and(|t| start.elapsed() >= t) {
                let running = self.running();
                self.stop_all();
                return Err(SupervisorError::Timeout {
                    waited: start.elapsed(),
                    running,
                });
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
        while Instant::now() < deadline
            && self.children.iter_mut().any(|c| !c.reap().unwrap_or(true))
        {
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
        self.children
            .iter()
            .zip(kinds)
            .map(|(c, kind)| Stopped {
                name: c.name.clone(),
                kind,
            })
            .collect()
    }

    /// [`Self::stop_all`], then removes the pipeline's iceoryx2 resources.
    pub fn stop_and_clean(
        &mut self,
        env: &IoxEnv,
    ) -> Result<(Vec<Stopped>, RemovalReport), CleanupError> {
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
    fn failing_child_is_named_and_the_rest_stopped() {
        let mut sup = Supervisor::new().grace(Duration::from_millis(500));
        sup.spawn("long", &mut sleeper("30")).unwrap();
        sup.spawn("bad", &mut Command::new("false")).unwrap();
        let err = sup.wait(Some(Duration::from_secs(5)), |_| {}).unwrap_err();
        assert!(
            matches!(&err, SupervisorError::Failed(i) if i.name() == "bad"),
            "{err}"
        );
        assert!(err.to_string().contains("exited with code 1"), "{err}");
        assert!(sup.running().is_empty());
    }

    #[test]
    fn hung_child_is_reported() {
        let mut sup = Supervisor::new().grace(Duration::from_millis(500));
        sup.spawn("quiet", &mut sleeper("30")).unwrap();
        sup.set_hang_timeout("quiet", Some(Duration::from_millis(50)))
            .unwrap();
        let err = sup.wait(Some(Duration::from_secs(5)), |_| {}).unwrap_err();
        assert!(
            matches!(&err, SupervisorError::Failed(Incident::Hung { name, .. }) if name == "quiet")
        );
        let stopped = sup.exit_statuses();
        assert_eq!(stopped[0].1.signal(), Some(libc::SIGTERM));
    }
}
