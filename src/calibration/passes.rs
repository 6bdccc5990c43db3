//! How many passes a calibration runs: a fixed count, or `auto` (until the estimate stops
//! moving against its sigma, within a cap).

use serde::Deserialize;

use crate::model::errors::{ParameterSet, PARAMETER_NAMES};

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
    /// The most passes a calibration runs: the count, or [`AUTO_MAX_PASSES`].
    pub fn most(self) -> u32 {
        match self {
            Passes::Auto => AUTO_MAX_PASSES,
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

/// Most passes [`Passes::Auto`] runs before it reports that the calibration did not converge.
pub const AUTO_MAX_PASSES: u32 = 12;
/// [`Passes::Auto`] stops after the pass in which every parameter's estimate moved by less
/// than this fraction of its 1-sigma: another pass would change nothing the sigma can see.
pub const CONVERGED_FRACTION_OF_SIGMA: f64 = 0.01;
/// Parameters a non-convergence message names, the largest changes first.
const MOVING_NAMED: usize = 6;

/// The moving parameters as a non-convergence message names them.
pub(crate) fn describe_moving(moving: &[(&'static str, f64)]) -> String {
    let named: Vec<String> = moving.iter().take(MOVING_NAMED).map(|(name, sigmas)| format!("{name} ({sigmas:.3} sigma)")).collect();
    let more = moving.len().saturating_sub(MOVING_NAMED);
    let rest = if more > 0 { format!(" and {more} more") } else { String::new() };
    format!("{}{rest}", named.join(", "))
}

/// The change of every parameter's estimate in one pass over its 1-sigma after that pass,
/// [`PARAMETER_NAMES`] order.
pub fn change_in_sigmas(before: &ParameterSet, after: &ParameterSet, sigma: &ParameterSet) -> [f64; 24] {
    let (before, after, sigma) = (before.to_array(), after.to_array(), sigma.to_array());
    std::array::from_fn(|i| (after[i] - before[i]).abs() / sigma[i])
}

/// The parameters whose change in sigmas is not below [`CONVERGED_FRACTION_OF_SIGMA`],
/// the largest first (a NaN counts as moving).
pub fn moving_parameters(change_sigmas: &[f64; 24]) -> Vec<(&'static str, f64)> {
    let mut moving: Vec<(&'static str, f64)> =
        PARAMETER_NAMES.iter().zip(change_sigmas).filter(|(_, c)| c.is_nan() || **c >= CONVERGED_FRACTION_OF_SIGMA).map(|((name, _), c)| (*name, *c)).collect();
    moving.sort_by(|a, b| b.1.total_cmp(&a.1));
    moving
}
