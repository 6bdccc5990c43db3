//! Pipeline names and the names derived from them.
//!
//! Everything a pipeline creates in iceoryx2 is scoped by its [`PipelineName`] twice:
//! service names are `sinscal/<pipeline>/<link>`, and the iceoryx2 file prefix (the
//! `global.prefix` of its `Config`, used for every file under the iceoryx2 root directory and
//! in `/dev/shm`) is `sinscal.u<uid>.<pipeline>.`, `<uid>` the effective user id. Two
//! pipelines with different names never open each other's services, and one pipeline's files
//! can be listed and removed by prefix without touching another's (`.` cannot occur in a
//! name, so `a` never matches `a_b`'s files); `/dev/shm` is shared by all users, so the user
//! id keeps two users' pipelines of the same name apart there.
//!
//! ```
//! use sinscal_pipeline::names::PipelineName;
//!
//! let name = PipelineName::new("bench-1")?;
//! assert_eq!(name.service_name("raw")?, "sinscal/bench-1/raw");
//! let uid = sinscal_pipeline::run_state::effective_uid();
//! assert_eq!(name.iceoryx_prefix(), format!("sinscal.u{uid}.bench-1."));
//! assert!(PipelineName::new("no spaces").is_err());
//! # Ok::<(), sinscal_pipeline::names::NameError>(())
//! ```

use core::fmt;

/// First component of every service name and file prefix.
pub const NAME_ROOT: &str = "sinscal";

/// Longest accepted pipeline name, in bytes (keeps file and service names well below
/// iceoryx2's limits).
pub const MAX_PIPELINE_NAME_LEN: usize = 64;

/// Longest accepted link name, in bytes.
pub const MAX_LINK_NAME_LEN: usize = 64;

/// The start of the iceoryx2 file prefix of every pipeline of this user: `sinscal.u<uid>.`.
pub fn user_prefix() -> String {
    format!("{NAME_ROOT}.u{}.", crate::run_state::effective_uid())
}

/// A name was rejected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// The name is empty or longer than allowed.
    #[error("{what} name {name:?} must be 1 to {max} bytes long")]
    Length {
        /// "pipeline" or "link".
        what: &'static str,
        /// The rejected name.
        name: String,
        /// The maximum length.
        max: usize,
    },
    /// The name contains a character outside the allowed set.
    #[error("{what} name {name:?} may only contain {allowed}")]
    Character {
        /// "pipeline" or "link".
        what: &'static str,
        /// The rejected name.
        name: String,
        /// Description of the allowed set.
        allowed: &'static str,
    },
}

fn is_name_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_' || c == '-'
}

fn validate(what: &'static str, name: &str, max: usize, allowed: &'static str, ok: impl Fn(char) -> bool) -> Result<(), NameError> {
    if name.is_empty() || name.len() > max {
        return Err(NameError::Length { what, name: name.to_owned(), max });
    }
    if !name.chars().all(ok) {
        return Err(NameError::Character { what, name: name.to_owned(), allowed });
    }
    Ok(())
}

/// Validates a link name: `[A-Za-z0-9_-]` segments separated by `/`.
pub fn validate_link_name(link: &str) -> Result<(), NameError> {
    validate("link", link, MAX_LINK_NAME_LEN, "ASCII letters, digits, '_', '-' and '/'", |c| is_name_char(c) || c == '/')?;
    if link.split('/').any(str::is_empty) {
        return Err(NameError::Character { what: "link", name: link.to_owned(), allowed: "non-empty segments between '/'" });
    }
    Ok(())
}

/// The name of one pipeline instance: `[A-Za-z0-9_-]{1,64}`.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PipelineName(String);

impl PipelineName {
    /// Validates `name`.
    pub fn new(name: &str) -> Result<Self, NameError> {
        validate("pipeline", name, MAX_PIPELINE_NAME_LEN, "ASCII letters, digits, '_' and '-'", is_name_char)?;
        Ok(Self(name.to_owned()))
    }

    /// A name unique among the live runs of this user: `run-<pid>-<n>`, `n` counting this
    /// process's names. Short, since the name is part of every event socket's path (see
    /// [`crate::iox`]); a dead process's name that comes round again with its pid finds the
    /// run dead and cleans what it left.
    pub fn unique() -> Self {
        static COUNT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        Self(format!("run-{}-{}", std::process::id(), COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)))
    }

    /// The name as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 service name of `link` in this pipeline: `sinscal/<pipeline>/<link>`.
    pub fn service_name(&self, link: &str) -> Result<String, NameError> {
        validate_link_name(link)?;
        Ok(format!("{NAME_ROOT}/{}/{link}", self.0))
    }

    /// The iceoryx2 file prefix of this pipeline: `sinscal.u<uid>.<pipeline>.`.
    pub fn iceoryx_prefix(&self) -> String {
        format!("{}{}.", user_prefix(), self.0)
    }
}

impl fmt::Display for PipelineName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_names() {
        assert!(PipelineName::new("").is_err());
        assert!(PipelineName::new("a.b").is_err());
        assert!(PipelineName::new("a/b").is_err());
        assert!(PipelineName::new(&"x".repeat(MAX_PIPELINE_NAME_LEN + 1)).is_err());
        assert!(validate_link_name("raw/events").is_ok());
        assert!(validate_link_name("raw//events").is_err());
        assert!(validate_link_name("raw events").is_err());
    }

    #[test]
    fn unique_names_are_valid_and_distinct() {
        let (a, b) = (PipelineName::unique(), PipelineName::unique());
        assert_ne!(a, b);
        assert!(PipelineName::new(a.as_str()).is_ok());
    }

    #[test]
    fn prefixes_do_not_nest() {
        let a = PipelineName::new("a").unwrap().iceoryx_prefix();
        let ab = PipelineName::new("a_b").unwrap().iceoryx_prefix();
        assert!(!ab.starts_with(&a));
    }
}
