//! The counters a child shares with its supervisor through a small memory-mapped file.

use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU64, Ordering};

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
