//! Excitation schemes as data: a list of `dwell` and `rotate` segments read from TOML
//! (docs/src/schemes.md), and the timeline of smooth motion pieces they expand into.
//!
//! ```
//! use sinscal::motion::scheme::Scheme;
//! let scheme: Scheme = Scheme::from_toml_str(r#"
//!     rate_deg_per_s = 10.0
//!     ramp_s = 1.0
//!     dwell_s = 60.0
//!     [[segment]]
//!     type = "dwell"
//!     [[segment]]
//!     type = "rotate"
//!     axis = "z"
//!     angle_deg = 90.0
//!     [[segment]]
//!     type = "dwell"
//!     seconds = 30.0
//! "#, "inline").unwrap();
//! let timeline = scheme.timeline().unwrap();
//! assert_eq!(timeline.duration_s(), 60.0 + 10.0 + 30.0);
//! ```

use std::path::Path;

use nalgebra::Matrix3;
use serde::Deserialize;

use crate::maths::attitude::axis_rotation;
use crate::maths::units::DEG;

/// Longest dwell accepted, s (about 11.6 days; a calibration dwell is minutes): a longer one is
/// a typo, refused when the scheme is read, before any sample exists.
pub const MAX_DWELL_S: f64 = 1e6;

/// A body axis of the IMU.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// 0, 1, 2 for x, y, z.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// One segment of a scheme.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Segment {
    /// Hold still; `seconds` defaults to the scheme's `dwell_s`.
    Dwell { seconds: Option<f64> },
    /// Turn about a body axis by `angle_deg` (sign gives the sense), at the scheme's
    /// rate and ramp unless given here.
    Rotate { axis: Axis, angle_deg: f64, rate_deg_per_s: Option<f64>, ramp_s: Option<f64> },
}

/// An excitation scheme: defaults plus the ordered segments.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scheme {
    /// Turn rate of the constant-rate part of a rotation, deg/s.
    pub rate_deg_per_s: f64,
    /// Length of each raised-cosine rate ramp (up and down), s.
    pub ramp_s: f64,
    /// Default dwell length, s.
    pub dwell_s: f64,
    /// The segments in order.
    #[serde(rename = "segment")]
    pub segments: Vec<Segment>,
}

/// A scheme that cannot be run, with the reason.
#[derive(Debug, thiserror::Error)]
pub enum SchemeError {
    #[error("{origin}: cannot read scheme: {cause}")]
    Read { origin: String, cause: std::io::Error },
    #[error("{origin}: no such scheme file, and no shipped scheme of that name (`sinscal config list` lists them)")]
    NotFound { origin: String },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: segment {index}: {reason}")]
    Segment { origin: String, index: usize, reason: String },
    #[error("{origin}: {reason}")]
    Invalid { origin: String, reason: String },
}

/// The motion within one smooth piece of a timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PieceMotion {
    /// Still on the turntable.
    Still,
    /// Raised-cosine ramp of the rate from 0 up to `rate` over the piece.
    RampUp,
    /// Constant rate.
    Constant,
    /// Raised-cosine ramp of the rate from `rate` down to 0 over the piece.
    RampDown,
}

/// A stretch of time over which the turntable motion is smooth (infinitely differentiable),
/// so that quadrature over it converges fast.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    pub start_s: f64,
    pub end_s: f64,
    pub motion: PieceMotion,
    /// Body axis turned about (meaningless when still).
    pub axis: usize,
    /// Signed constant rate of the rotation this piece belongs to, rad/s.
    pub rate_rad_per_s: f64,
    /// Turntable attitude `C_b^p` at the start of the piece.
    pub c_bp_start: Matrix3<f64>,
}

impl Piece {
    /// Turntable rate about `axis` and angle turned since the piece start, at time `t_s`.
    ///
    /// Ramp up over length `T`: `r(u) = R (1 - cos(pi u / T)) / 2`, angle
    /// `R/2 (u - T/pi sin(pi u / T))`; ramp down mirrors it.
    pub fn rate_and_angle(&self, t_s: f64) -> (f64, f64) {
        let u = t_s - self.start_s;
        let length = self.end_s - self.start_s;
        let rate = self.rate_rad_per_s;
        match self.motion {
            PieceMotion::Still => (0.0, 0.0),
            PieceMotion::Constant => (rate, rate * u),
            PieceMotion::RampUp => {
                let x = std::f64::consts::PI * u / length;
                (0.5 * rate * (1.0 - x.cos()), 0.5 * rate * (u - length / std::f64::consts::PI * x.sin()))
            }
            PieceMotion::RampDown => {
                let x = std::f64::consts::PI * u / length;
                (0.5 * rate * (1.0 + x.cos()), 0.5 * rate * (u + length / std::f64::consts::PI * x.sin()))
            }
        }
    }

    /// Angle the whole piece turns, rad.
    pub fn total_angle(&self) -> f64 {
        match self.motion {
            PieceMotion::Still => 0.0,
            _ => self.rate_and_angle(self.end_s).1,
        }
    }
}

/// A scheme expanded into smooth pieces with their start attitudes.
#[derive(Clone, Debug, PartialEq)]
pub struct Timeline {
    pub pieces: Vec<Piece>,
}

impl Timeline {
    /// Total length, s.
    pub fn duration_s(&self) -> f64 {
        self.pieces.last().map_or(0.0, |p| p.end_s)
    }

    /// Length of the still stretch at the start (the alignment dwell), s.
    pub fn initial_dwell_s(&self) -> f64 {
        self.pieces.iter().take_while(|p| p.motion == PieceMotion::Still).last().map_or(0.0, |p| p.end_s)
    }

    /// Every instant at which the turntable starts or stops turning (each dwell's end and
    /// each rotation's end), s, in order: the closed-loop feedback instants of a first pass.
    pub fn dwell_boundaries_s(&self) -> Vec<f64> {
        self.pieces.windows(2).filter(|w| (w[0].motion == PieceMotion::Still) != (w[1].motion == PieceMotion::Still)).map(|w| w[0].end_s).collect()
    }

    /// Turntable attitude `C_b^p` at the end of the scheme.
    pub fn final_c_bp(&self) -> Matrix3<f64> {
        self.pieces.last().map_or_else(Matrix3::identity, |p| p.c_bp_start * axis_rotation(p.axis, p.total_angle()))
    }
}

impl Scheme {
    /// Read a scheme from a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, SchemeError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SchemeError::Read { origin: origin.clone(), cause: source })?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parse a scheme from TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SchemeError> {
        let scheme: Scheme = toml::from_str(text).map_err(|e| SchemeError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        scheme.validate(origin)?;
        Ok(scheme)
    }

    fn validate(&self, origin: &str) -> Result<(), SchemeError> {
        let invalid = |reason: String| SchemeError::Invalid { origin: origin.to_string(), reason };
        if !(self.rate_deg_per_s.is_finite() && self.rate_deg_per_s > 0.0 && self.rate_deg_per_s <= 1000.0) {
            return Err(invalid(format!("rate_deg_per_s = {}: must be in (0, 1000]", self.rate_deg_per_s)));
        }
        if !(self.ramp_s.is_finite() && self.ramp_s >= 0.0) {
            return Err(invalid(format!("ramp_s = {}: must be >= 0", self.ramp_s)));
        }
        if !(self.dwell_s.is_finite() && self.dwell_s >= 0.0 && self.dwell_s <= MAX_DWELL_S) {
            return Err(invalid(format!("dwell_s = {}: must be in [0, MAX_DWELL_S = {MAX_DWELL_S}] s", self.dwell_s)));
        }
        if self.segments.is_empty() {
            return Err(invalid("no segments: a scheme needs at least one [[segment]]".into()));
        }
        for (index, segment) in self.segments.iter().enumerate() {
            let bad = |reason: String| SchemeError::Segment { origin: origin.to_string(), index: index + 1, reason };
            match *segment {
                Segment::Dwell { seconds } => {
                    if let Some(s) = seconds {
                        if !(s.is_finite() && (0.0..=MAX_DWELL_S).contains(&s)) {
                            return Err(bad(format!("seconds = {s}: must be in [0, MAX_DWELL_S = {MAX_DWELL_S}] s")));
                        }
                    }
                }
                Segment::Rotate { angle_deg, rate_deg_per_s, ramp_s, .. } => {
                    let rate = rate_deg_per_s.unwrap_or(self.rate_deg_per_s);
                    let ramp = ramp_s.unwrap_or(self.ramp_s);
                    if !(angle_deg.is_finite() && angle_deg != 0.0 && angle_deg.abs() <= 3600.0) {
                        return Err(bad(format!("angle_deg = {angle_deg}: must be non-zero and within +-3600")));
                    }
                    if !(rate.is_finite() && rate > 0.0 && rate <= 1000.0) {
                        return Err(bad(format!("rate_deg_per_s = {rate}: must be in (0, 1000]")));
                    }
                    if !(ramp.is_finite() && ramp >= 0.0) {
                        return Err(bad(format!("ramp_s = {ramp}: must be >= 0")));
                    }
                    if angle_deg.abs() / rate < ramp {
                        return Err(bad(format!("angle {angle_deg} deg at {rate} deg/s is shorter than the {ramp} s ramp")));
                    }
                }
            }
        }
        Ok(())
    }

    /// Expand into smooth pieces. A rotation of angle `A` at rate `R` with ramp `T`
    /// lasts `|A|/R + T`: ramps of `T` each (turning `R T / 2` each) around a constant part.
    pub fn timeline(&self) -> Result<Timeline, SchemeError> {
        let mut pieces = Vec::new();
        let mut t = 0.0;
        let mut c_bp = Matrix3::identity();
        let push = |pieces: &mut Vec<Piece>, t: &mut f64, c_bp: &mut Matrix3<f64>, length: f64, motion, axis, rate| {
            if length <= 0.0 {
                return;
            }
            let piece = Piece { start_s: *t, end_s: *t + length, motion, axis, rate_rad_per_s: rate, c_bp_start: *c_bp };
            *c_bp *= axis_rotation(axis, piece.total_angle());
            *t += length;
            pieces.push(piece);
        };
        for segment in &self.segments {
            match *segment {
                Segment::Dwell { seconds } => {
                    push(&mut pieces, &mut t, &mut c_bp, seconds.unwrap_or(self.dwell_s), PieceMotion::Still, 0, 0.0);
                }
                Segment::Rotate { axis, angle_deg, rate_deg_per_s, ramp_s } => {
                    let rate_deg = rate_deg_per_s.unwrap_or(self.rate_deg_per_s);
                    let ramp = ramp_s.unwrap_or(self.ramp_s);
                    let rate = rate_deg.copysign(angle_deg) * DEG;
                    let constant = angle_deg.abs() / rate_deg - ramp;
                    let axis = axis.index();
                    push(&mut pieces, &mut t, &mut c_bp, ramp, PieceMotion::RampUp, axis, rate);
                    push(&mut pieces, &mut t, &mut c_bp, constant, PieceMotion::Constant, axis, rate);
                    push(&mut pieces, &mut t, &mut c_bp, ramp, PieceMotion::RampDown, axis, rate);
                }
            }
        }
        if pieces.is_empty() {
            return Err(SchemeError::Invalid { origin: "scheme".into(), reason: "the scheme has zero length".into() });
        }
        Ok(Timeline { pieces })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Scheme {
        Scheme::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/schemes/paper.toml")).unwrap()
    }

    #[test]
    fn paper_scheme_turns_720_deg_per_axis_and_returns_home() {
        let scheme = paper();
        let mut per_axis = [0.0; 3];
        for segment in &scheme.segments {
            if let Segment::Rotate { axis, angle_deg, .. } = segment {
                per_axis[axis.index()] += angle_deg;
            }
        }
        assert_eq!(per_axis, [720.0; 3]);
        let timeline = scheme.timeline().unwrap();
        assert!((timeline.final_c_bp() - Matrix3::identity()).amax() < 1e-14, "{}", timeline.final_c_bp());
        assert_eq!(timeline.initial_dwell_s(), scheme.dwell_s);
    }

    #[test]
    fn ramps_integrate_to_the_commanded_angle() {
        let scheme =
            Scheme::from_toml_str("rate_deg_per_s = 10.0\nramp_s = 2.0\ndwell_s = 1.0\n[[segment]]\ntype = \"rotate\"\naxis = \"x\"\nangle_deg = -90.0\n", "test")
                .unwrap();
        let timeline = scheme.timeline().unwrap();
        let total: f64 = timeline.pieces.iter().map(Piece::total_angle).sum();
        assert!((total + 90.0 * DEG).abs() < 1e-15);
        assert!((timeline.duration_s() - 11.0).abs() < 1e-12);
        // The rate is continuous across piece boundaries.
        for pair in timeline.pieces.windows(2) {
            let end_rate = pair[0].rate_and_angle(pair[0].end_s).0;
            let start_rate = pair[1].rate_and_angle(pair[1].start_s).0;
            assert!((end_rate - start_rate).abs() < 1e-15);
        }
    }

    #[test]
    fn bad_schemes_are_rejected_with_the_field() {
        let unknown = Scheme::from_toml_str("rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = 1.0\nspeed = 3\n[[segment]]\ntype = \"dwell\"\n", "s.toml");
        assert!(unknown.unwrap_err().to_string().contains("speed"));
        let short =
            Scheme::from_toml_str("rate_deg_per_s = 10.0\nramp_s = 5.0\ndwell_s = 1.0\n[[segment]]\ntype = \"rotate\"\naxis = \"y\"\nangle_deg = 10.0\n", "s.toml");
        assert!(short.unwrap_err().to_string().contains("segment 1"));
        let axis =
            Scheme::from_toml_str("rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = 1.0\n[[segment]]\ntype = \"rotate\"\naxis = \"w\"\nangle_deg = 10.0\n", "s.toml");
        assert!(axis.is_err());
    }
}
