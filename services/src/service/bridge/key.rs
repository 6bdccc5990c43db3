//! The shared secret of the Zenoh bridge: a 256-bit key in a file of its own, given to
//! `sinscal-bridge --zenoh-key FILE` and `sinscal monitor --zenoh ENDPOINT --zenoh-key FILE`
//! (see [`crate::service::bridge::seal`] for what it seals).
//!
//! The file holds the key as 64 hex digits and a newline; `sinscal zenoh-key new FILE` makes
//! one from the system's random source, mode 0600, written whole or not at all, and never over
//! an existing file. A key file is read only when it is a regular file (not a symbolic link),
//! owned by the effective user, with no permission bit for group or others: anything else is
//! refused with the file's name and the reason, since a key another user can read or replace
//! protects nothing.

use std::fmt;
use std::fs::OpenOptions;
use std::io::{Read, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use chacha20poly1305::aead::common::Generate;
use sinscal::output_file::OutputFile;
use sinscal_pipeline::run_state::effective_uid;

/// Length of the key, bytes (XChaCha20-Poly1305's key).
pub const KEY_BYTES: usize = 32;
/// Length of the key as hex text, characters.
const KEY_HEX_DIGITS: usize = 2 * KEY_BYTES;
/// Longest key file read: the hex digits and a CRLF; a longer file is not a key file.
const MAX_FILE_BYTES: u64 = KEY_HEX_DIGITS as u64 + 2;
/// Permission bits for group and others, none of which a key file may have.
const GROUP_AND_OTHER_BITS: u32 = 0o077;
/// Permission bits of a mode (no file type).
const PERMISSION_BITS: u32 = 0o7777;

/// A 256-bit shared key. Its `Debug` form does not show the key.
#[derive(Clone, PartialEq, Eq)]
pub struct ZenohKey([u8; KEY_BYTES]);

impl fmt::Debug for ZenohKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ZenohKey(..)")
    }
}

impl ZenohKey {
    /// A new key from the system's random source.
    pub fn generate() -> Result<Self> {
        <[u8; KEY_BYTES]>::try_generate().map(ZenohKey).map_err(|e| anyhow!("the system's random source failed: {e}"))
    }

    /// The key from its raw bytes.
    pub fn from_bytes(bytes: [u8; KEY_BYTES]) -> Self {
        ZenohKey(bytes)
    }

    /// The raw bytes, for the cipher.
    pub fn bytes(&self) -> &[u8; KEY_BYTES] {
        &self.0
    }

    /// The key of a key file's text: 64 hex digits and at most one line ending; the error
    /// says what is wrong with it.
    pub fn from_text(text: &str) -> std::result::Result<Self, String> {
        let digits = text.strip_suffix('\n').map(|t| t.strip_suffix('\r').unwrap_or(t)).unwrap_or(text);
        if digits.len() != KEY_HEX_DIGITS {
            return Err(format!("it holds {} characters, not the {KEY_HEX_DIGITS} hex digits of a {KEY_BYTES}-byte key", digits.chars().count()));
        }
        let mut bytes = [0; KEY_BYTES];
        hex::decode_to_slice(digits, &mut bytes).map_err(|e| format!("it is not {KEY_HEX_DIGITS} hex digits ({e})"))?;
        Ok(ZenohKey(bytes))
    }

    /// The key file's text: 64 lower-case hex digits and a newline.
    pub fn to_text(&self) -> String {
        format!("{}\n", hex::encode(self.0))
    }

    /// Reads the key file `path`, refusing (naming the file and the reason) one that is not a
    /// regular file of this user with no group or other permission, or is not a key.
    pub fn read(path: &Path) -> Result<Self> {
        let refuse = |reason: String| anyhow!("refusing the Zenoh key file {}: {reason}", path.display());
        // O_NOFOLLOW: a link is refused, not followed; O_NONBLOCK: a FIFO planted there cannot
        // hold the open (it is then refused as not a regular file).
        let file = OpenOptions::new().read(true).custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK).open(path).map_err(|e| match e.raw_os_error() {
            Some(libc::ELOOP) => refuse("it is a symbolic link (give the file itself)".into()),
            _ => anyhow!("cannot open the Zenoh key file {}: {e}", path.display()),
        })?;
        // The checks are of the file opened (fstat), so it cannot be swapped after them.
        let metadata = file.metadata().with_context(|| format!("cannot read the Zenoh key file {}", path.display()))?;
        if !metadata.is_file() {
            return Err(refuse("it is not a regular file".into()));
        }
        let uid = effective_uid();
        if metadata.uid() != uid {
            return Err(refuse(format!("it belongs to user {}, not to user {uid} who runs this", metadata.uid())));
        }
        let mode = metadata.mode() & PERMISSION_BITS;
        if mode & GROUP_AND_OTHER_BITS != 0 {
            return Err(refuse(format!("its mode is {mode:04o}, so other users may read or change it; it must be 0600 (chmod 600 {})", path.display())));
        }
        if metadata.len() > MAX_FILE_BYTES {
            return Err(refuse(format!("it is {} bytes long, not a key file ({KEY_HEX_DIGITS} hex digits and a newline)", metadata.len())));
        }
        let mut text = String::new();
        file.take(MAX_FILE_BYTES + 1).read_to_string(&mut text).map_err(|e| refuse(format!("it is not text ({e})")))?;
        Self::from_text(&text).map_err(|reason| refuse(format!("{reason} (make a key with: sinscal zenoh-key new FILE)")))
    }

    /// Writes the key to a new file `path`, mode 0600, whole or not at all; an existing file
    /// is kept and refused (a new key would lock out every monitor holding the old one).
    pub fn write_new(&self, path: &Path) -> Result<()> {
        if std::fs::symlink_metadata(path).is_ok() {
            bail!("{} exists: not replaced (a new key locks out every monitor that has the old one; remove the file first to replace the key)", path.display());
        }
        let cannot = || format!("cannot write the Zenoh key file {}", path.display());
        let mut file = OutputFile::create_private(path).with_context(cannot)?;
        file.write_all(self.to_text().as_bytes()).with_context(cannot)?;
        file.commit_new().with_context(cannot)
    }
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;
    use std::path::PathBuf;

    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sinscal-zenoh-key-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_new_key_file_is_0600_and_reads_back_the_same_key() {
        let dir = scratch("new");
        let path = dir.join("bridge.key");
        let key = ZenohKey::generate().unwrap();
        key.write_new(&path).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & PERMISSION_BITS, 0o600);
        assert_eq!(ZenohKey::read(&path).unwrap(), key);
        assert_ne!(ZenohKey::generate().unwrap(), key, "two keys from the random source are equal");
        let error = ZenohKey::generate().unwrap().write_new(&path).unwrap_err().to_string();
        assert!(error.contains("exists"), "{error}");
        assert_eq!(ZenohKey::read(&path).unwrap(), key, "the existing key was replaced");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn key_files_others_can_reach_or_that_are_no_key_are_refused_with_the_reason() {
        let dir = scratch("refused");
        let path = dir.join("bridge.key");
        ZenohKey::generate().unwrap().write_new(&path).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o640)).unwrap();
        let error = format!("{:#}", ZenohKey::read(&path).unwrap_err());
        assert!(error.contains(&path.display().to_string()) && error.contains("0640"), "{error}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let link = dir.join("link.key");
        std::os::unix::fs::symlink(&path, &link).unwrap();
        assert!(format!("{:#}", ZenohKey::read(&link).unwrap_err()).contains("symbolic link"));
        let short = dir.join("short.key");
        std::fs::write(&short, "abcd\n").unwrap();
        std::fs::set_permissions(&short, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert!(format!("{:#}", ZenohKey::read(&short).unwrap_err()).contains("4 characters"));
        assert!(format!("{:#}", ZenohKey::read(&dir).unwrap_err()).contains("not a regular file"));
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn key_text_is_64_hex_digits_and_an_optional_line_ending() {
        let key = ZenohKey::from_bytes([0xa5; KEY_BYTES]);
        assert_eq!(ZenohKey::from_text(&key.to_text()).unwrap(), key);
        assert_eq!(ZenohKey::from_text(key.to_text().trim_end()).unwrap(), key);
        assert_eq!(ZenohKey::from_text(&key.to_text().replace('\n', "\r\n")).unwrap(), key);
        assert!(ZenohKey::from_text(&"g".repeat(KEY_HEX_DIGITS)).unwrap_err().contains("hex"));
        assert!(ZenohKey::from_text(&format!("{}\n\n", hex::encode([0; KEY_BYTES]))).is_err());
        assert_eq!(format!("{key:?}"), "ZenohKey(..)");
    }
}
