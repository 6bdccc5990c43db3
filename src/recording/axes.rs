//! Axis conventions: the signed permutation that takes a recording's axes onto the IMU body frame.

use std::fmt;
use std::str::FromStr;

use super::*;

/// A signed permutation taking the recording's axes onto the IMU body frame:
/// `ours[i] = sign[i] * source[axis[i]]`, the same for the gyros and the accelerometers.
///
/// Parsed from `"x=+y,y=+x,z=-z"` (each of our axes = a signed source axis; the sign may
/// be left out for `+`) or a preset name:
///
/// | name | source frame | map |
/// |---|---|---|
/// | `identity` (also `sinscal-body`) | already ours | `x=+x,y=+y,z=+z` |
/// | `frd` | x forward, y right, z down | `x=+y,y=+x,z=-z` (ours x = right, y = forward, z = up) |
/// | `flu` | x forward, y left, z up | `x=-y,y=+x,z=+z` |
///
/// A map must be a permutation of the source axes and a rotation (determinant +1): a
/// reflection would turn a right-handed frame into a left-handed one, and the gyro rates
/// (axial vectors) would not follow the accelerometers.
///
/// ```
/// use sinscal::recording::AxisMap;
/// let frd: AxisMap = "frd".parse().unwrap();
/// assert_eq!(frd, "x=+y,y=+x,z=-z".parse().unwrap());
/// assert_eq!(frd.apply([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
/// assert!("x=+y,y=+y,z=+z".parse::<AxisMap>().is_err());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AxisMap {
    axis: [usize; 3],
    negate: [bool; 3],
}

pub(crate) const AXIS_NAMES: [&str; 3] = ["x", "y", "z"];

impl Default for AxisMap {
    fn default() -> Self {
        AxisMap::IDENTITY
    }
}

impl AxisMap {
    /// Data already in the body frame.
    pub const IDENTITY: AxisMap = AxisMap { axis: [0, 1, 2], negate: [false, false, false] };
    /// Source x forward, y right, z down.
    pub const FRD: AxisMap = AxisMap { axis: [1, 0, 2], negate: [false, false, true] };
    /// Source x forward, y left, z up.
    pub const FLU: AxisMap = AxisMap { axis: [1, 0, 2], negate: [true, false, false] };

    /// A map from `axis[i]` (source axis index of our axis i) and `negate[i]`; it must be
    /// a permutation and a rotation.
    pub fn new(axis: [usize; 3], negate: [bool; 3]) -> Result<Self, RecordingError> {
        let map = AxisMap { axis, negate };
        let text = map.to_string();
        if axis.iter().any(|&a| a > 2) {
            return Err(option_error("axes", &text, "source axis index out of range"));
        }
        let mut used = [false; 3];
        for &a in &axis {
            if used[a] {
                return Err(option_error("axes", &text, &format!("source axis {} used twice: not a permutation", AXIS_NAMES[a])));
            }
            used[a] = true;
        }
        if map.determinant() < 0 {
            return Err(option_error("axes", &text, "a reflection (determinant -1): the mapped frame would be left-handed"));
        }
        Ok(map)
    }

    /// Determinant of the signed permutation matrix, +1 or -1.
    fn determinant(&self) -> i32 {
        let mut inversions = 0;
        for i in 0..3 {
            for j in i + 1..3 {
                if self.axis[i] > self.axis[j] {
                    inversions += 1;
                }
            }
        }
        let negations = self.negate.iter().filter(|&&n| n).count();
        if (inversions + negations) % 2 == 0 {
            1
        } else {
            -1
        }
    }

    /// True for the identity map.
    pub fn is_identity(&self) -> bool {
        *self == AxisMap::IDENTITY
    }

    /// Map one source vector onto our axes (exact: a permutation and sign flips).
    pub fn apply(&self, source: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            let v = source[self.axis[i]];
            if self.negate[i] {
                -v
            } else {
                v
            }
        })
    }
}

impl fmt::Display for AxisMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, ours) in AXIS_NAMES.iter().enumerate() {
            let sign = if self.negate[i] { '-' } else { '+' };
            let source = AXIS_NAMES.get(self.axis[i]).copied().unwrap_or("?");
            write!(f, "{}{ours}={sign}{source}", if i > 0 { "," } else { "" })?;
        }
        Ok(())
    }
}

fn axis_index(name: &str) -> Option<usize> {
    AXIS_NAMES.iter().position(|a| *a == name)
}

impl FromStr for AxisMap {
    type Err = RecordingError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let lower = text.trim().to_ascii_lowercase();
        match lower.as_str() {
            "identity" | "sinscal-body" => return Ok(AxisMap::IDENTITY),
            "frd" => return Ok(AxisMap::FRD),
            "flu" => return Ok(AxisMap::FLU),
            _ => {}
        }
        let expected = "expected a preset (identity, frd, flu) or `x=<sign><axis>,y=<sign><axis>,z=<sign><axis>` such as `x=+y,y=+x,z=-z`";
        let mut axis = [usize::MAX; 3];
        let mut negate = [false; 3];
        let assignments: Vec<&str> = lower.split(',').map(str::trim).collect();
        if assignments.len() != 3 {
            return Err(option_error("axes", text, &format!("{} assignment(s); {expected}", assignments.len())));
        }
        for assignment in assignments {
            let bad = || option_error("axes", text, &format!("`{assignment}` is not `<axis>=<sign><axis>`; {expected}"));
            let (ours, source) = assignment.split_once('=').ok_or_else(bad)?;
            let ours = axis_index(ours.trim()).ok_or_else(bad)?;
            let source = source.trim();
            let (negative, source) = match source.as_bytes().first() {
                Some(b'-') => (true, &source[1..]),
                Some(b'+') => (false, &source[1..]),
                _ => (false, source),
            };
            let source = axis_index(source.trim()).ok_or_else(bad)?;
            if axis[ours] != usize::MAX {
                return Err(option_error("axes", text, &format!("axis {} assigned twice", AXIS_NAMES[ours])));
            }
            axis[ours] = source;
            negate[ours] = negative;
        }
        AxisMap::new(axis, negate).map_err(|e| match e {
            RecordingError::Option { reason, .. } => option_error("axes", text, &reason),
            other => other,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_map_determinant_and_display() {
        assert_eq!(AxisMap::IDENTITY.determinant(), 1);
        assert_eq!(AxisMap::FRD.determinant(), 1);
        assert_eq!(AxisMap::FLU.determinant(), 1);
        assert_eq!(AxisMap { axis: [1, 0, 2], negate: [false; 3] }.determinant(), -1);
        assert_eq!(AxisMap { axis: [1, 2, 0], negate: [false; 3] }.determinant(), 1);
        assert!(AxisMap::new([0, 0, 1], [false; 3]).is_err());
        assert!(AxisMap::new([0, 1, 3], [false; 3]).is_err());
        assert_eq!(AxisMap::FLU.to_string(), "x=-y,y=+x,z=+z");
    }
}
