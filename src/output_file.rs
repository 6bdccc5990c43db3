//! Output files written whole or not at all.
//!
//! An [`OutputFile`] writes to a temporary file in the target's own directory
//! (`.<name>.XXXXXX.tmp.<extension>`) and renames it over the target only in [`OutputFile::commit`],
//! after flushing and `fsync`. `rename(2)` within one directory is atomic, so a reader sees
//! the old file or the new one, never a part; a failed write (a full disk, an error of the
//! producer, a panic) drops the temporary file and leaves the old file, or none, in place.
//! The rename replaces the directory entry: a symbolic link at the target is replaced, not
//! written through. A process killed with SIGKILL between create and commit leaves its
//! temporary file behind (the name says what it was for).
//!
//! ```
//! use std::io::Write;
//! use sinscal::output_file::{write_output, OutputFile};
//!
//! let dir = std::env::temp_dir().join(format!("sinscal-output-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! write_output(&dir.join("a.txt"), b"whole")?;
//! let mut partial = OutputFile::create(&dir.join("a.txt"))?;
//! partial.write_all(b"half")?;
//! drop(partial); // never committed: the old file stays
//! assert_eq!(std::fs::read(dir.join("a.txt"))?, b"whole");
//! # std::fs::remove_dir_all(dir)?;
//! # Ok::<(), std::io::Error>(())
//! ```

use std::ffi::OsString;
use std::fs::Permissions;
use std::io::{self, BufWriter, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// Mode of a new output before the umask, as `File::create` gives.
const NEW_FILE_MODE: u32 = 0o666;
/// Mode of a private output (a secret): its owner may read and write it, nobody else.
const PRIVATE_FILE_MODE: u32 = 0o600;
/// Permission bits of a mode (no file type).
const PERMISSION_BITS: u32 = 0o7777;
/// Buffer of the writer: large writes, few system calls.
const BUFFER_BYTES: usize = 1 << 16;

/// A file being written: a temporary file beside the target until [`Self::commit`].
#[derive(Debug)]
pub struct OutputFile {
    writer: BufWriter<tempfile::NamedTempFile>,
    target: PathBuf,
}

impl OutputFile {
    /// Starts writing `target`: creates the temporary file in its directory (so the rename
    /// stays on one file system). A target that exists keeps its permissions; a new one gets
    /// `File::create`'s (0666 less the umask).
    pub fn create(target: &Path) -> io::Result<Self> {
        let mode = std::fs::metadata(target).ok().filter(|m| m.is_file()).map_or(NEW_FILE_MODE, |m| m.permissions().mode() & PERMISSION_BITS);
        Self::create_with_mode(target, mode)
    }

    /// Starts writing a file only its owner may read or write (mode 0600, whatever the umask
    /// and whatever mode an existing target has): for secrets such as keys. The temporary
    /// file has that mode from its creation, so the secret is never readable by others.
    pub fn create_private(target: &Path) -> io::Result<Self> {
        Self::create_with_mode(target, PRIVATE_FILE_MODE)
    }

    fn create_with_mode(target: &Path, mode: u32) -> io::Result<Self> {
        let dir = match target.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent,
            _ => Path::new("."),
        };
        let name = target.file_name().ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"))?;
        let mut prefix = OsString::from(".");
        prefix.push(name);
        prefix.push(".");
        // The target's extension last, for writers that pick a format by the name.
        let mut suffix = OsString::from(".tmp");
        if let Some(extension) = target.extension() {
            suffix.push(".");
            suffix.push(extension);
        }
        let temporary = tempfile::Builder::new().prefix(&prefix).suffix(&suffix).permissions(Permissions::from_mode(mode)).tempfile_in(dir)?;
        Ok(Self { writer: BufWriter::with_capacity(BUFFER_BYTES, temporary), target: target.to_path_buf() })
    }

    /// The file this will become.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary file, for a writer that insists on opening a path itself (it must write
    /// there in place, as `File::create` does, before [`Self::commit`]). Its name ends with
    /// the target's extension.
    pub fn temporary_path(&self) -> &Path {
        self.writer.get_ref().path()
    }

    /// Flushes, syncs to disk and renames the temporary file over the target.
    pub fn commit(self) -> io::Result<()> {
        let temporary = self.writer.into_inner().map_err(io::IntoInnerError::into_error)?;
        temporary.as_file().sync_all()?;
        temporary.persist(&self.target).map_err(|e| e.error)?;
        Ok(())
    }

    /// Like [`Self::commit`], but an existing target is kept and the commit fails with
    /// [`io::ErrorKind::AlreadyExists`] (the link is made without replacing anything, so two
    /// writers cannot both win).
    pub fn commit_new(self) -> io::Result<()> {
        let temporary = self.writer.into_inner().map_err(io::IntoInnerError::into_error)?;
        temporary.as_file().sync_all()?;
        temporary.persist_noclobber(&self.target).map_err(|e| e.error)?;
        Ok(())
    }
}

impl Write for OutputFile {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        self.writer.write(bytes)
    }

    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.writer.write_all(bytes)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.writer.flush()
    }
}

/// Writes `bytes` to `target` whole or not at all.
pub fn write_output(target: &Path, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    let mut file = OutputFile::create(target)?;
    file.write_all(bytes.as_ref())?;
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sinscal-output-file-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        names
    }

    #[test]
    fn an_uncommitted_write_leaves_the_old_file_and_no_temporary() {
        let dir = scratch("uncommitted");
        let target = dir.join("result.json");
        write_output(&target, b"old").unwrap();
        let mut file = OutputFile::create(&target).unwrap();
        file.write_all(&[b'x'; 3 * BUFFER_BYTES]).unwrap();
        drop(file);
        assert_eq!(std::fs::read(&target).unwrap(), b"old");
        assert_eq!(entries(&dir), ["result.json"]);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_commit_replaces_a_symlink_instead_of_writing_through_it() {
        let dir = scratch("symlink");
        let victim = dir.join("victim");
        std::fs::write(&victim, b"keep").unwrap();
        let target = dir.join("out.json");
        std::os::unix::fs::symlink(&victim, &target).unwrap();
        write_output(&target, b"new").unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
        assert!(!std::fs::symlink_metadata(&target).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn an_existing_file_keeps_its_mode() {
        let dir = scratch("mode");
        let target = dir.join("private.csv");
        std::fs::write(&target, b"old").unwrap();
        std::fs::set_permissions(&target, Permissions::from_mode(0o600)).unwrap();
        write_output(&target, b"new").unwrap();
        assert_eq!(std::fs::metadata(&target).unwrap().permissions().mode() & PERMISSION_BITS, 0o600);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_private_file_is_0600_whatever_the_target_had_and_commit_new_keeps_an_existing_file() {
        let dir = scratch("private");
        let target = dir.join("key");
        let mut file = OutputFile::create_private(&target).unwrap();
        file.write_all(b"secret").unwrap();
        file.commit_new().unwrap();
        assert_eq!(std::fs::metadata(&target).unwrap().permissions().mode() & PERMISSION_BITS, PRIVATE_FILE_MODE);
        let mut second = OutputFile::create_private(&target).unwrap();
        second.write_all(b"other").unwrap();
        assert_eq!(second.commit_new().unwrap_err().kind(), io::ErrorKind::AlreadyExists);
        assert_eq!(std::fs::read(&target).unwrap(), b"secret");
        assert_eq!(entries(&dir), ["key"]);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_missing_directory_is_an_error_before_any_write() {
        let dir = scratch("missing");
        assert_eq!(OutputFile::create(&dir.join("no/such/dir/x")).unwrap_err().kind(), io::ErrorKind::NotFound);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
