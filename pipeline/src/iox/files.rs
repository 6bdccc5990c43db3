//! A pipeline's iceoryx2 files on disk: who may touch them, and what is wrong with them when
//! iceoryx2 fails with no more than `InternalError`.
//!
//! # The node counter's mode
//!
//! iceoryx2 0.10 keeps a node counter, `<prefix><hash>_node.<version>.global_mgmt` in
//! [`SHM_DIR`], and creates it mode 0666: `GlobalManagementSegment` hard-codes
//! `enable_global_access(true)` so that every user of one iceoryx2 domain shares one counter,
//! and no setting changes it. A pipeline's domain is one user's (its prefix names the uid), so
//! [`restrict_node_counter`] makes the file 0600 once it is complete: another user could
//! otherwise rewrite the counter (node ids would collide) or truncate it (every process
//! mapping it would die of SIGBUS). iceoryx2 marks a segment complete by making it readable
//! to its owner (it is 0200 while being made), and opens one only when it is; 0600 keeps it
//! readable, so our own processes open it as before. A segment still being made is left
//! alone: the process making it restricts it after. Every other file of a pipeline is
//! created 0600 (shared memory, sockets) or 0400 (static configs, tags) by iceoryx2 itself,
//! in directories 0700 (see [`crate::run_state`]).

use std::fs::{OpenOptions, Permissions};
use std::io;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use iceoryx2::prelude::SemanticString;

use super::{collect_prefixed, IoxEnv, SHM_DIR};
use crate::error::TransportError;
use crate::run_state::{effective_uid, PRIVATE_FILE_MODE};

/// Shared memory a pipeline needs in [`SHM_DIR`]: its files there measured 11.3 MB
/// (`calibrate --config config/swing.toml`, the sizes in `/dev/shm` during the run); the
/// margin covers the record and baseline taps.
pub const SHM_NEEDED_BYTES: u64 = 16 << 20;

/// The owner's read bit: iceoryx2's mark of a complete shared memory segment.
const OWNER_READ: u32 = 0o400;
/// Permission bits of the group and of others.
const GROUP_AND_OTHER_BITS: u32 = 0o077;

/// Free bytes for this user on the file system holding `dir` (`statvfs`).
pub fn free_bytes(dir: &Path) -> io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    // SAFETY: statvfs writes only into the zeroed struct we own; the path is NUL-terminated.
    let mut stats: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(path.as_ptr(), &mut stats) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok((stats.f_bavail as u64).saturating_mul(stats.f_frsize as u64))
}

/// Makes `env`'s complete node counter 0600 (see the module documentation). Refuses one
/// that belongs to another user: it was planted, or left by another user's run of the same
/// name, and our nodes would count with it.
pub(crate) fn restrict_node_counter(env: &IoxEnv) -> Result<(), TransportError> {
    let suffix = String::from_utf8_lossy(env.config().global.node.global_mgmt_suffix.as_bytes()).into_owned();
    let mut files = Vec::new();
    collect_prefixed(Path::new(SHM_DIR), &env.pipeline().iceoryx_prefix(), false, &mut files);
    for path in files.into_iter().filter(|path| path.to_string_lossy().ends_with(&suffix)) {
        let refuse = |reason: String| TransportError::File { path: path.clone(), reason };
        let file = match OpenOptions::new().read(true).custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK).open(&path) {
            Ok(file) => file,
            // Gone, or still being made (not yet readable): nothing to restrict.
            Err(e) if matches!(e.kind(), io::ErrorKind::NotFound | io::ErrorKind::PermissionDenied) => continue,
            Err(e) => return Err(refuse(format!("cannot open it to restrict its mode: {e}"))),
        };
        let metadata = file.metadata().map_err(|e| refuse(format!("cannot read its mode: {e}")))?;
        if metadata.uid() != effective_uid() {
            return Err(refuse(format!("it belongs to uid {}, not to this user ({}): remove it (as its owner or root)", metadata.uid(), effective_uid())));
        }
        let mode = metadata.mode() & 0o777;
        if mode & OWNER_READ != 0 && mode & GROUP_AND_OTHER_BITS != 0 {
            // fchmod on the file opened: no path race.
            file.set_permissions(Permissions::from_mode(PRIVATE_FILE_MODE)).map_err(|e| refuse(format!("cannot make it {PRIVATE_FILE_MODE:04o}: {e}")))?;
        }
    }
    Ok(())
}

/// Where `env`'s files are and the likely cause of a failure among them: the iceoryx2 root
/// directory missing, not a directory, not ours or not writable; [`SHM_DIR`] nearly full;
/// files of the pipeline that belong to another user or that their owner cannot read.
pub(crate) fn diagnosis(env: &IoxEnv) -> String {
    let root_text = String::from_utf8_lossy(env.config().global.root_path().as_bytes()).into_owned();
    // Its components: without the trailing `/` iceoryx2 keeps, and `/` stays `/`.
    let root: PathBuf = Path::new(&root_text).components().collect();
    let prefix = env.pipeline().iceoryx_prefix();
    let mut causes = Vec::new();
    match std::fs::metadata(&root) {
        Err(e) => causes.push(format!("the root directory {}: {e}", root.display())),
        Ok(m) if !m.is_dir() => causes.push(format!("the root {} is not a directory", root.display())),
        Ok(m) if m.uid() != effective_uid() => causes.push(format!("the root directory {} belongs to uid {}", root.display(), m.uid())),
        Ok(m) if m.mode() & 0o200 == 0 => causes.push(format!("the root directory {} is not writable (mode {:04o})", root.display(), m.mode() & 0o7777)),
        Ok(_) => {}
    }
    if let Ok(free) = free_bytes(Path::new(SHM_DIR)) {
        if free < SHM_NEEDED_BYTES {
            causes.push(format!("{SHM_DIR} is nearly full ({:.1} MB free, a pipeline needs about {:.1} MB)", free as f64 / 1e6, SHM_NEEDED_BYTES as f64 / 1e6));
        }
    }
    let mut files = Vec::new();
    collect_prefixed(&root, &prefix, true, &mut files);
    collect_prefixed(Path::new(SHM_DIR), &prefix, false, &mut files);
    for path in files {
        let Ok(m) = std::fs::symlink_metadata(&path) else { continue };
        if m.uid() != effective_uid() {
            causes.push(format!("{} belongs to uid {} (a stale file of another user?)", path.display(), m.uid()));
        } else if m.mode() & OWNER_READ == 0 && m.file_type().is_file() {
            causes.push(format!("{} is not readable (mode {:04o}: unfinished, or its maker died)", path.display(), m.mode() & 0o7777));
        }
    }
    let place = format!("pipeline {}: files {}/**/{prefix}* and {SHM_DIR}/{prefix}*", env.pipeline(), root.display());
    match causes.len() {
        0 => place,
        n if n <= MAX_CAUSES => format!("{place}; likely cause: {}", causes.join("; ")),
        n => format!("{place}; likely cause: {}; and {} more", causes[..MAX_CAUSES].join("; "), n - MAX_CAUSES),
    }
}

/// Causes named in one message; the rest are counted.
const MAX_CAUSES: usize = 3;
