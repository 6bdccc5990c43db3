//! Where one user's run state lives, and how it is opened.
//!
//! Run state is what a running pipeline keeps on the machine besides its outputs: the run
//! directories (lock file, progress files, the estimator's result), the iceoryx2 root
//! directory (node and service files, event sockets). It lives in a directory of its user
//! only, [`user_dir`]:
//!
//! * `$XDG_RUNTIME_DIR/sinscal` when `XDG_RUNTIME_DIR` is set (the login manager makes that
//!   directory per user, mode 0700, and empties it at logout);
//! * otherwise `<tmp>/sinscal-<uid>` (`<tmp>`: `$TMPDIR` or `/tmp`).
//!
//! Every directory of it is created mode 0700 and then checked with `lstat`: a real directory
//! (not a symbolic link), owned by the effective user, no access for group or others.
//! Anything else is refused with [`RunStateError::Unsafe`], naming the path: another user
//! who made `/tmp/sinscal-0` first, or planted a link there, gets nothing written through it.
//! In a directory that passed the check only its owner can add entries, so paths below it
//! stay what they were checked to be. Files are opened with `O_NOFOLLOW` and created mode
//! 0600 ([`open_private`]), so a symbolic link planted in a run directory is refused, not
//! followed.

use std::fs::{DirBuilder, File, OpenOptions};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// Environment variable naming the user's private runtime directory (XDG base directories).
pub const RUNTIME_DIR_ENV: &str = "XDG_RUNTIME_DIR";
/// The directory of sinscal under `$XDG_RUNTIME_DIR`; under the temporary directory it is
/// `sinscal-<uid>`.
const APP_DIR: &str = "sinscal";
/// Directory of [`user_dir`] holding one directory per running pipeline.
pub const RUNS_DIR: &str = "runs";
/// Directory of [`user_dir`] that is the iceoryx2 root path (short: it starts every event
/// socket's path, which Unix limits to 107 bytes).
pub const ICEORYX_DIR: &str = "iox";
/// Mode of every run-state directory.
const PRIVATE_DIR_MODE: u32 = 0o700;
/// Mode of every run-state file.
pub const PRIVATE_FILE_MODE: u32 = 0o600;
/// Permission bits of group and others: none may be set on a run-state directory.
const GROUP_AND_OTHER_BITS: u32 = 0o077;

/// A run-state directory could not be made or is not safe to use.
#[derive(Debug, thiserror::Error)]
pub enum RunStateError {
    /// Creating the directory failed.
    #[error("cannot create the run-state directory {path}: {cause}")]
    Create {
        /// The directory.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// The directory exists but another user could reach into it.
    #[error("refusing the run-state directory {path}: {reason}; it must be a directory of user {uid} with mode 0700 (remove it, or set {RUNTIME_DIR_ENV} to a private directory)")]
    Unsafe {
        /// The directory.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
        /// The effective user id it must belong to.
        uid: u32,
    },
}

/// The effective user id of this process.
pub fn effective_uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// Fails unless `path` is a directory (not a link to one) of the effective user that group
/// and others cannot access.
pub fn check_private(path: &Path) -> Result<(), RunStateError> {
    let uid = effective_uid();
    let unsafe_because = |reason: String| RunStateError::Unsafe { path: path.to_path_buf(), reason, uid };
    let metadata = std::fs::symlink_metadata(path).map_err(|cause| RunStateError::Create { path: path.to_path_buf(), cause })?;
    if metadata.file_type().is_symlink() {
        return Err(unsafe_because("it is a symbolic link".into()));
    }
    if !metadata.is_dir() {
        return Err(unsafe_because("it is not a directory".into()));
    }
    if metadata.uid() != uid {
        return Err(unsafe_because(format!("it belongs to user {}", metadata.uid())));
    }
    let mode = metadata.mode() & 0o7777;
    if mode & GROUP_AND_OTHER_BITS != 0 {
        return Err(unsafe_because(format!("its mode is {mode:04o}, so other users can reach into it")));
    }
    Ok(())
}

/// Creates `path` (its parent must exist) mode 0700 unless it exists, then [`check_private`].
pub fn private_dir(path: &Path) -> Result<PathBuf, RunStateError> {
    match DirBuilder::new().mode(PRIVATE_DIR_MODE).create(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(cause) => return Err(RunStateError::Create { path: path.to_path_buf(), cause }),
    }
    check_private(path)?;
    Ok(path.to_path_buf())
}

/// This user's run-state directory (see the module documentation), created and checked.
pub fn user_dir() -> Result<PathBuf, RunStateError> {
    match std::env::var_os(RUNTIME_DIR_ENV).filter(|dir| !dir.is_empty()) {
        Some(base) => {
            let base = PathBuf::from(base);
            if base.is_relative() {
                let uid = effective_uid();
                return Err(RunStateError::Unsafe { path: base, reason: format!("{RUNTIME_DIR_ENV} must be an absolute path"), uid });
            }
            check_private(&base)?;
            private_dir(&base.join(APP_DIR))
        }
        None => private_dir(&std::env::temp_dir().join(format!("{APP_DIR}-{}", effective_uid()))),
    }
}

/// The directory holding this user's run directories, created and checked.
pub fn runs_dir() -> Result<PathBuf, RunStateError> {
    private_dir(&user_dir()?.join(RUNS_DIR))
}

/// This user's iceoryx2 root directory, created and checked.
pub fn iceoryx_root() -> Result<PathBuf, RunStateError> {
    private_dir(&user_dir()?.join(ICEORYX_DIR))
}

/// Opens `path` with `options` plus `O_NOFOLLOW`, a file it creates getting mode 0600. A
/// symbolic link at `path` is refused with an error that says so, never followed.
pub fn open_private(path: &Path, options: &mut OpenOptions) -> std::io::Result<File> {
    options.mode(PRIVATE_FILE_MODE).custom_flags(libc::O_NOFOLLOW).open(path).map_err(|error| match error.raw_os_error() {
        Some(libc::ELOOP) => std::io::Error::new(error.kind(), "it is a symbolic link: refused, not followed"),
        _ => error,
    })
}

/// Writes `bytes` to `path` through [`open_private`] (created 0600 or truncated; a link
/// refused).
pub fn write_private(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    use std::io::Write;
    open_private(path, OpenOptions::new().write(true).create(true).truncate(true))?.write_all(bytes.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sinscal-run-state-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        DirBuilder::new().mode(PRIVATE_DIR_MODE).create(&dir).unwrap();
        dir
    }

    #[test]
    fn a_new_directory_is_private_and_passes() {
        let dir = scratch("new");
        let made = private_dir(&dir.join("runs")).unwrap();
        assert_eq!(std::fs::metadata(&made).unwrap().mode() & 0o777, PRIVATE_DIR_MODE);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_directory_others_can_write_is_refused_by_name() {
        let dir = scratch("open");
        let shared = dir.join("runs");
        std::fs::create_dir(&shared).unwrap();
        std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o1777)).unwrap();
        let error = private_dir(&shared).unwrap_err().to_string();
        assert!(error.contains(&shared.display().to_string()) && error.contains("1777"), "{error}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_directory_of_another_user_is_refused() {
        let dir = scratch("owner");
        let theirs = dir.join("runs");
        std::fs::create_dir(&theirs).unwrap();
        let nobody = 65534;
        // Only root may give a directory away; other users test the mode and link checks.
        if std::os::unix::fs::chown(&theirs, Some(nobody), None).is_ok() {
            let error = private_dir(&theirs).unwrap_err().to_string();
            assert!(error.contains(&format!("belongs to user {nobody}")), "{error}");
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_symlinked_directory_is_refused() {
        let dir = scratch("dirlink");
        let elsewhere = dir.join("elsewhere");
        std::fs::create_dir(&elsewhere).unwrap();
        std::fs::set_permissions(&elsewhere, std::fs::Permissions::from_mode(0o700)).unwrap();
        let link = dir.join("runs");
        std::os::unix::fs::symlink(&elsewhere, &link).unwrap();
        let error = private_dir(&link).unwrap_err().to_string();
        assert!(error.contains("symbolic link"), "{error}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_planted_symlink_is_not_followed_and_new_files_are_0600() {
        let dir = scratch("filelink");
        let victim = dir.join("victim");
        std::fs::write(&victim, b"keep").unwrap();
        let planted = dir.join("result.json");
        std::os::unix::fs::symlink(&victim, &planted).unwrap();
        let error = open_private(&planted, OpenOptions::new().write(true).create(true).truncate(true)).unwrap_err();
        assert!(error.to_string().contains("symbolic link"), "{error}");
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
        let fresh = dir.join("supervisor.lock");
        open_private(&fresh, OpenOptions::new().write(true).create(true)).unwrap();
        assert_eq!(std::fs::metadata(&fresh).unwrap().mode() & 0o777, PRIVATE_FILE_MODE);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
