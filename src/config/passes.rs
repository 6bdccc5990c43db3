//! How many passes a calibration runs: a fixed count or `auto`.

use serde::Deserialize;

/// Most passes `Passes::Fixed` accepts.
pub const MAX_FIXED_PASSES: u32 = 50;

/// How many passes a calibration runs: `passes = 3` or `passes = "auto"` in a config,
/// `--passes 3` or `--passes auto` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(try_from = "PassesToml")]
pub enum Passes {
    /// Until every parameter's change between two passes is below a fraction of its
    /// sigma, within a cap (see [`crate::calibration`]).
    Auto,
    /// Exactly this many.
    Fixed(u32),
}

/// `passes` as TOML writes it: a number or the word `auto`.
#[derive(Deserialize)]
#[serde(untagged)]
enum PassesToml {
    Count(i64),
    Word(String),
}

impl TryFrom<PassesToml> for Passes {
    type Error = String;
    fn try_from(value: PassesToml) -> Result<Self, String> {
        match value {
            PassesToml::Count(n) => u32::try_from(n).map(Passes::Fixed).map_err(|_| format!("{n}: must be in [1, {MAX_FIXED_PASSES}] or \"auto\"")),
            PassesToml::Word(word) => word.parse(),
        }
    }
}

impl std::str::FromStr for Passes {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text.trim() {
            "auto" => Ok(Passes::Auto),
            number => number.parse().map(Passes::Fixed).map_err(|_| format!("{number:?}: expected a number of passes or \"auto\"")),
        }
    }
}

/// Written as TOML and JSON read it: the number, or `"auto"`.
impl serde::Serialize for Passes {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Passes::Auto => serializer.serialize_str("auto"),
            Passes::Fixed(n) => serializer.serialize_u32(*n),
        }
    }
}

impl std::fmt::Display for Passes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Passes::Auto => write!(f, "auto"),
            Passes::Fixed(n) => write!(f, "{n}"),
        }
    }
}

impl Passes {
    /// The most passes a calibration runs: the count, or [`crate::calibration::AUTO_MAX_PASSES`].
    pub fn most(self) -> u32 {
        match self {
            Passes::Auto => crate::calibration::AUTO_MAX_PASSES,
            Passes::Fixed(n) => n,
        }
    }

    /// True when `n` passes is a valid fixed count (auto is always valid).
    pub fn is_valid(self) -> bool {
        match self {
            Passes::Auto => true,
            Passes::Fixed(n) => (1..=MAX_FIXED_PASSES).contains(&n),
        }
    }
}
