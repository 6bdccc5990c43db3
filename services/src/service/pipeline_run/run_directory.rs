//! The run directory of a supervised pipeline (`<run state>/runs/<pipeline>`): claimed with
//! a lock file so that two supervisors never share a pipeline name, the leftovers of dead
//! runs found and removed, the shared memory checked before a run starts.

use super::*;

/// The directory of one running pipeline (`<run state>/runs/<pipeline>`, see
/// [`run_state`]: private to this user, mode 0700, checked): the lock that says the run is
/// alive, the result files, the services' progress files. Removed when dropped.
pub(super) struct RunDirectory {
    pub(super) path: PathBuf,
    _lock: File,
}

enum Lock {
    Held(File),
    /// Held by someone else; the pid written in the file, if any.
    Busy(Option<i32>),
    /// The file does not exist (only when not creating).
    Missing,
}

/// Takes the lock file at `path` without waiting (creating it, mode 0600, and its private
/// directory if `create`; a symbolic link is refused). A lock whose file was unlinked while
/// we waited for it is not a lock: retry.
fn try_lock(path: &Path, create: bool) -> Result<Lock> {
    loop {
        if create {
            if let Some(dir) = path.parent() {
                run_state::private_dir(dir)?;
            }
        }
        let file = match run_state::open_private(path, std::fs::OpenOptions::new().read(true).write(true).create(create).truncate(false)) {
            Ok(file) => file,
            // Removed by a sweep between create_dir_all and open: start again.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && create => continue,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Lock::Missing),
            Err(e) => return Err(e).with_context(|| format!("cannot open {}", path.display())),
        };
        // SAFETY: flock on a file descriptor we own; no memory is involved.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let error = std::io::Error::last_os_error();
            if error.raw_os_error() == Some(libc::EWOULDBLOCK) {
                return Ok(Lock::Busy(read_pid(&file)));
            }
            return Err(error).with_context(|| format!("cannot lock {}", path.display()));
        }
        let same = |m: &std::fs::Metadata, n: &std::fs::Metadata| m.ino() == n.ino() && m.dev() == n.dev();
        match (file.metadata(), std::fs::metadata(path)) {
            (Ok(ours), Ok(now)) if same(&ours, &now) => return Ok(Lock::Held(file)),
            _ if !create => return Ok(Lock::Missing),
            _ => continue,
        }
    }
}

fn read_pid(mut file: &File) -> Option<i32> {
    let mut text = String::new();
    file.read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}

/// True while process `pid` exists (kill(pid, 0); EPERM: it exists, owned by someone else).
fn process_alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    pid > 0 && (unsafe { libc::kill(pid, 0) } == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}

/// This user's directory of run directories ([`run_state::runs_dir`]).
pub fn runs_root() -> Result<PathBuf> {
    Ok(run_state::runs_dir()?)
}

/// The pipelines on this machine a monitor could watch: those whose supervisor holds its run's
/// lock, and those with iceoryx2 resources (services started by hand), sorted, each once.
pub fn running_pipelines() -> Vec<String> {
    let entries = runs_root().ok().and_then(|root| std::fs::read_dir(root).ok()).map(|d| d.flatten().collect::<Vec<_>>()).unwrap_or_default();
    let mut names: Vec<String> = entries
        .iter()
        .filter(|entry| matches!(try_lock(&entry.path().join(LOCK_FILE), false), Ok(Lock::Busy(_))))
        .filter_map(|entry| entry.file_name().to_str().map(str::to_string))
        .collect();
    names.extend(pipelines_with_files(&IoxOptions::new()).unwrap_or_default().iter().map(|name| name.to_string()));
    names.sort();
    names.dedup();
    names
}

impl RunDirectory {
    /// Claims `pipeline` for this process, or says who holds it.
    pub(super) fn claim(pipeline: &PipelineName) -> Result<Self> {
        let path = runs_root()?.join(pipeline.as_str());
        for _ in 0..CLAIM_ATTEMPTS {
            match try_lock(&path.join(LOCK_FILE), true)? {
                Lock::Held(mut file) => {
                    file.set_len(0).and_then(|_| write!(file, "{}", std::process::id())).with_context(|| format!("cannot write {}", path.join(LOCK_FILE).display()))?;
                    return Ok(RunDirectory { path, _lock: file });
                }
                Lock::Busy(Some(pid)) if process_alive(pid) => {
                    bail!("pipeline {pipeline} is in use by sinscal pid {pid}: wait for it to end, or choose another --pipeline name")
                }
                // A sweep is removing what a dead run of this name left: wait for it.
                Lock::Busy(_) | Lock::Missing => std::thread::sleep(CLAIM_RETRY),
            }
        }
        bail!("pipeline {pipeline} is in use: {} stays locked", path.join(LOCK_FILE).display())
    }
}

impl Drop for RunDirectory {
    fn drop(&mut self) {
        // Removed while still locked; whoever opened the lock file meanwhile sees it unlinked.
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

pub(super) fn describe_removal(removed: &RemovalReport) -> Option<String> {
    (!removed.dead_nodes.is_empty() || !removed.files.is_empty()).then(|| format!("{} stale node(s), {} file(s)", removed.dead_nodes.len(), removed.files.len()))
}

/// The files of `env`'s pipeline and their size in bytes, before a clean-up (the stale
/// nodes' resources included, which [`RemovalReport::files`] does not list).
fn inventory(env: &IoxEnv) -> (usize, u64) {
    let files = env.leftover_files();
    (files.len(), files.iter().filter_map(|f| std::fs::symlink_metadata(f).ok()).map(|m| m.len()).sum())
}

/// Removes what the dead run `name` left if `remove` finds it dead (`Ok(None)`: it does
/// not), described as "N stale node(s), M file(s) (B bytes)".
fn clean_dead_run(name: &PipelineName, remove: impl FnOnce(&IoxEnv) -> Result<Option<RemovalReport>, CleanupError>) -> Result<Option<String>, CleanupError> {
    let env = IoxEnv::new(name, &IoxOptions::new().signal_handling(SignalHandling::Untouched))?;
    let (files, bytes) = inventory(&env);
    let removed = remove(&env)?;
    Ok(removed.filter(|r| !r.dead_nodes.is_empty() || files > 0).map(|r| format!("{} stale node(s), {files} file(s) ({:.1} MB)", r.dead_nodes.len(), bytes as f64 / 1e6)))
}

/// How long a run whose supervisor is gone may still show live nodes: its services were
/// killed with it (parent-death signal) but a process being torn down holds its iceoryx2
/// lock until the kernel closes its files, after its command line has already gone.
const EXITING_SERVICES_GRACE: Duration = Duration::from_secs(2);

/// [`clean_dead_run`] of a run whose supervisor lock is free, waiting up to
/// [`EXITING_SERVICES_GRACE`] for services that are still exiting.
pub(super) fn clean_run_of_gone_supervisor(name: &PipelineName) -> Result<Option<String>, CleanupError> {
    let started = Instant::now();
    loop {
        match clean_dead_run(name, |env| env.remove_all().map(Some)) {
            Err(CleanupError::StillAlive { .. }) if started.elapsed() < EXITING_SERVICES_GRACE => std::thread::sleep(Duration::from_millis(50)),
            done => return done,
        }
    }
}

/// Fails, naming the directory and both sizes, when the shared memory file system has less
/// room than a pipeline needs: without it a service dies of SIGBUS when it first touches a
/// page that cannot be backed.
pub(super) fn check_shared_memory(dir: &Path, needed_bytes: u64) -> Result<()> {
    let free = free_bytes(dir).with_context(|| format!("cannot see the free space of {}", dir.display()))?;
    if free < needed_bytes {
        bail!(
            "{} has {:.1} MB free, and a pipeline needs about {:.1} MB of shared memory there: free some (other runs' leftovers?) or enlarge it",
            dir.display(),
            free as f64 / 1e6,
            needed_bytes as f64 / 1e6
        );
    }
    Ok(())
}

/// Removes what dead runs left behind, saying what: the iceoryx2 resources and run
/// directory of every run whose supervisor is gone (its lock is free), and the iceoryx2 files
/// of pipelines without a run directory whose nodes are all dead ([`ABANDONED_MIN_AGE`]).
/// A pipeline with a live supervisor or a live node is never touched. Failures are reported,
/// not fatal: they concern other runs.
pub(super) fn sweep_dead_runs(own: &PipelineName) -> Vec<String> {
    let mut said = Vec::new();
    let Ok(root) = runs_root() else { return said };
    let entries = std::fs::read_dir(&root).map(|d| d.flatten().collect::<Vec<_>>()).unwrap_or_default();
    for entry in entries {
        let Some(name) = entry.file_name().to_str().and_then(|n| PipelineName::new(n).ok()) else { continue };
        if &name == own {
            continue;
        }
        // Only real private directories: what fails the check is reported by its own run.
        if run_state::check_private(&entry.path()).is_err() {
            continue;
        }
        let Ok(Lock::Held(file)) = try_lock(&entry.path().join(LOCK_FILE), false) else { continue };
        let why = read_pid(&file).map_or("its supervisor is gone".to_string(), |pid| format!("supervisor pid {pid} gone"));
        match clean_run_of_gone_supervisor(&name) {
            Ok(what) => {
                said.extend(what.map(|what| format!("removed what dead run {name} left ({why}): {what}")));
                let _ = std::fs::remove_dir_all(entry.path());
            }
            Err(e) => said.push(format!("could not clean dead run {name} ({why}): {e}")),
        }
    }
    let names = pipelines_with_files(&IoxOptions::new()).unwrap_or_default();
    for name in names.iter().filter(|n| *n != own && !root.join(n.as_str()).exists()) {
        match clean_dead_run(name, |env| env.remove_if_abandoned(ABANDONED_MIN_AGE)) {
            Ok(what) => said.extend(what.map(|what| format!("removed what dead run {name} left (no supervisor, every node dead): {what}"))),
            Err(e) => said.push(format!("could not clean dead run {name}: {e}")),
        }
    }
    said
}
