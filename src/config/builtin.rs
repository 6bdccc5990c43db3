//! The shipped configs and schemes, compiled in, so the shipped cases run from any working
//! directory.

use std::path::Path;

use crate::motion::scheme::{Scheme, SchemeError};

/// The configs and schemes shipped in the repository's `config/`, compiled in, keyed by
/// their path from the repository root. They make the shipped cases run from any working
/// directory (see [`Config::load`]).
const BUILTIN_FILES: &[(&str, &str)] = &[
    ("config/static.toml", include_str!("../../config/static.toml")),
    ("config/swing.toml", include_str!("../../config/swing.toml")),
    ("config/swing_anomaly.toml", include_str!("../../config/swing_anomaly.toml")),
    ("config/realistic.toml", include_str!("../../config/realistic.toml")),
    ("config/short.toml", include_str!("../../config/short.toml")),
    ("config/two_minutes.toml", include_str!("../../config/two_minutes.toml")),
    ("config/turntable_static.toml", include_str!("../../config/turntable_static.toml")),
    ("config/turntable_swing.toml", include_str!("../../config/turntable_swing.toml")),
    ("config/validation.toml", include_str!("../../config/validation.toml")),
    ("config/grades/navigation.toml", include_str!("../../config/grades/navigation.toml")),
    ("config/grades/tactical.toml", include_str!("../../config/grades/tactical.toml")),
    ("config/grades/tactical_10dph.toml", include_str!("../../config/grades/tactical_10dph.toml")),
    ("config/grades/mems.toml", include_str!("../../config/grades/mems.toml")),
    ("config/noise_still.toml", include_str!("../../config/noise_still.toml")),
    ("config/schemes/paper.toml", include_str!("../../config/schemes/paper.toml")),
    ("config/schemes/paper_xyz.toml", include_str!("../../config/schemes/paper_xyz.toml")),
    ("config/schemes/short.toml", include_str!("../../config/schemes/short.toml")),
    ("config/schemes/two_minutes.toml", include_str!("../../config/schemes/two_minutes.toml")),
    ("config/schemes/validation.toml", include_str!("../../config/schemes/validation.toml")),
    ("config/schemes/still.toml", include_str!("../../config/schemes/still.toml")),
    ("config/schemes/z_only.toml", include_str!("../../config/schemes/z_only.toml")),
];

/// Where a loaded config or scheme came from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ConfigOrigin {
    /// The file at the path given.
    #[default]
    File,
    /// A shipped config compiled into the program, because the path given does not exist
    /// from this working directory but names one of the shipped configs.
    Builtin,
}

/// The compiled-in text of a shipped file, for a relative `path` such as
/// `config/swing.toml`, `./config/swing.toml` or `swing.toml` / `swing` (a shipped config by name).
pub(crate) fn builtin_text(path: &Path) -> Option<(&'static str, &'static str)> {
    if path.is_absolute() {
        return None;
    }
    let text = path.to_string_lossy().replace('\\', "/");
    // `config/grades/../schemes/paper.toml` (a grade's scheme) is `config/schemes/paper.toml`.
    let mut parts: Vec<&str> = Vec::new();
    for part in text.split('/') {
        match part {
            "." | "" => {}
            ".." if parts.last().is_some_and(|last| *last != "..") => {
                parts.pop();
            }
            _ => parts.push(part),
        }
    }
    let joined = parts.join("/");
    let relative = joined.as_str();
    let candidates = [relative.to_string(), format!("config/{relative}"), format!("config/{relative}.toml")];
    BUILTIN_FILES.iter().find(|(name, _)| candidates.iter().any(|c| c == name)).copied()
}

/// The shipped configs and schemes, as (path from the repository root, text), configs first.
pub fn builtin_files() -> impl Iterator<Item = (&'static str, &'static str)> {
    BUILTIN_FILES.iter().copied()
}

/// A shipped config or scheme by name: as [`builtin_text`], and also a scheme by its bare
/// name (`z_only`, `z_only.toml`) when no config has that name.
pub fn builtin_file(name: &str) -> Option<(&'static str, &'static str)> {
    let path = Path::new(name);
    builtin_text(path).or_else(|| builtin_text(&Path::new("schemes").join(path)))
}

/// The shipped scheme that a scheme path not found on disk names: `schemes/short.toml` (as a
/// copied config names it), `../schemes/paper.toml` (as a copied grade names it),
/// `config/schemes/z_only.toml` (from outside the repository).
fn builtin_scheme(path: &Path) -> Option<(&'static str, &'static str)> {
    let without_parents: std::path::PathBuf = path.components().skip_while(|c| matches!(c, std::path::Component::ParentDir)).collect();
    let found = [path, without_parents.as_path()].into_iter().filter_map(builtin_text).find(|(name, _)| name.starts_with("config/schemes/"));
    found
}

/// Loads a scheme: the file at `path` if it exists, otherwise the shipped scheme `path` names
/// (see [`builtin_scheme`]); the origin says which. `named` is the scheme as the user wrote
/// it (for the built-in look-up when `path` has been joined to a config's directory).
pub fn load_scheme(path: &Path, named: &Path) -> Result<(Scheme, ConfigOrigin), SchemeError> {
    if path.exists() {
        return Ok((Scheme::from_file(path)?, ConfigOrigin::File));
    }
    match builtin_scheme(path).or_else(|| builtin_scheme(named)) {
        Some((name, text)) => Ok((Scheme::from_toml_str(text, name)?, ConfigOrigin::Builtin)),
        None => Err(SchemeError::NotFound { origin: path.display().to_string() }),
    }
}
