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
//! child that exits with [`PEER_FAILED_EXIT_CODE`] says it failed because of a peer).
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

use core::fmt;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::iox::{CleanupError, IoxEnv, RemovalReport};

/// Time between SIGTERM and SIGKILL in [`Supervisor::stop_all`], by default.
pub const DEFAULT_GRACE: Duration = Duration::from_secs(2);

/// How often [`Supervisor::wait`] and [`Supervisor::stop_all`] look at the children, by
/// default.
pub const DEFAULT_POLL_INTERVAL: Duration = Duration::from_millis(20);

/// How long [`Supervisor::wait`] keeps collecting incidents after the first one, by default,
/// before it blames one: a neighbour of a failed child often fails within milliseconds.
pub const DEFAULT_SETTLE: Duration = Duration::from_millis(500);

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
    /// It reports no activity (no [`ProgressFile`]).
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

/// What a child is doing, as it tells its [`ProgressFile`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activity {
    /// Computing (or anything but waiting on a link).
    Working = 0,
    /// Waiting for a message.
    Receiving = 1,
    /// Waiting for room on a link, or for a receiver.
    Sending = 2,
}

/// Words of a progress file: the message counter, the [`Activity`].
const PROGRESS_WORDS: usize = 2;
const PROGRESS_BYTES: usize = PROGRESS_WORDS * std::mem::size_of::<u64>();

/// Errors of [`ProgressFile`].
#[derive(Debug, thiserror::Error)]
#[error("progress file {path}: {cause}")]
pub struct ProgressFileError {
    /// The file.
    pub path: PathBuf,
    /// The OS error.
    pub cause: std::io::Error,
}

/// Counters a child shares with its supervisor through a small memory-mapped file: the
/// number of messages it has handled and what it is doing. Updating them is one atomic store
/// (no system call), so a stage can do it for every message. The supervisor creates the
/// file ([`Self::create`]), the child opens it ([`Self::open`]).
#[derive(Debug)]
pub struct ProgressFile {
    words: NonNull<AtomicU64>,
    path: PathBuf,
}

// SAFETY: the mapping is only accessed through atomics, and it lives until drop.
unsafe impl Send for ProgressFile {}
// SAFETY: as above: every access is an atomic operation.
unsafe impl Sync for ProgressFile {}

impl ProgressFile {
    /// Creates (or resets) the file at `path` (mode 0600, a symbolic link refused), all
    /// counters zero.
    pub fn create(path: &Path) -> Result<Self, ProgressFileError> {
        let error = |cause| ProgressFileError { path: path.to_path_buf(), cause };
        let file = crate::run_state::open_private(path, std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(true)).map_err(error)?;
        file.set_len(PROGRESS_BYTES as u64).map_err(error)?;
        Self::map(&file, path)
    }

    /// Opens the file a supervisor created.
    pub fn open(path: &Path) -> Result<Self, ProgressFileError> {
        let error = |cause| ProgressFileError { path: path.to_path_buf(), cause };
        let file = crate::run_state::open_private(path, std::fs::OpenOptions::new().read(true).write(true)).map_err(error)?;
        let len = file.metadata().map_err(error)?.len();
        if len != PROGRESS_BYTES as u64 {
            return Err(error(std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{len} bytes, expected {PROGRESS_BYTES}"))));
        }
        Self::map(&file, path)
    }

    fn map(file: &std::fs::File, path: &Path) -> Result<Self, ProgressFileError> {
        use std::os::fd::AsRawFd;
        // SAFETY: a fresh shared mapping of a file of exactly PROGRESS_BYTES (checked or set
        // above); the fd may be closed afterwards, the mapping stays valid until munmap.
        let ptr = unsafe { libc::mmap(std::ptr::null_mut(), PROGRESS_BYTES, libc::PROT_READ | libc::PROT_WRITE, libc::MAP_SHARED, file.as_raw_fd(), 0) };
        if ptr == libc::MAP_FAILED {
            return Err(ProgressFileError { path: path.to_path_buf(), cause: std::io::Error::last_os_error() });
        }
        let words =
            NonNull::new(ptr.cast::<AtomicU64>()).ok_or_else(|| ProgressFileError { path: path.to_path_buf(), cause: std::io::Error::other("mmap returned null") })?;
        Ok(Self { words, path: path.to_path_buf() })
    }

    fn word(&self, index: usize) -> &AtomicU64 {
        debug_assert!(index < PROGRESS_WORDS);
        // SAFETY: index < PROGRESS_WORDS, inside the mapping; mmap returns page-aligned
        // memory, so every u64 word is aligned; the mapping lives as long as self.
        unsafe { &*self.words.as_ptr().add(index) }
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages handled so far.
    pub fn count(&self) -> u64 {
        self.word(0).load(Ordering::Relaxed)
    }

    /// Counts `n` more messages.
    pub fn add(&self, n: u64) {
        self.word(0).fetch_add(n, Ordering::Relaxed);
    }

    /// What the child is doing.
    pub fn activity(&self) -> Activity {
        match self.word(1).load(Ordering::Relaxed) {
            1 => Activity::Receiving,
            2 => Activity::Sending,
            _ => Activity::Working,
        }
    }

    /// Tells what the child is doing.
    pub fn set_activity(&self, activity: Activity) {
        self.word(1).store(activity as u64, Ordering::Relaxed);
    }
}

impl Drop for ProgressFile {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`, unmapped once.
        unsafe {
            libc::munmap(self.words.as_ptr().cast(), PROGRESS_BYTES);
        }
    }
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

    #[test]
    fn progress_file_is_shared_between_two_maps() {
        let (supervisor_side, path) = progress_file("shared");
        let child_side = ProgressFile::open(&path).unwrap();
        child_side.add(3);
        child_side.set_activity(Activity::Sending);
        assert_eq!(supervisor_side.count(), 3);
        assert_eq!(supervisor_side.activity(), Activity::Sending);
        std::fs::write(&path, b"short").unwrap();
        assert!(ProgressFile::open(&path).is_err(), "a file of the wrong size is refused");
        let _ = std::fs::remove_file(path);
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
