//! The true motion of the IMU: the turntable timeline on top of a base that may swing,
//! at a fixed point on the rotating Earth (SPEC section 3).
//!
//! Frames: n is the local ENU frame, p the turntable base (platform), b the IMU body.
//! `C_b^n(t) = C_p^n(t) C_b^p(t)`, where `C_p^n` is the base attitude (initial attitude
//! plus swing, in the SPEC Euler convention) and `C_b^p` the turntable's rotations
//! about the body's own axes. The IMU turns about its own centre, so its true
//! velocity is zero and its specific force is `f^n = -g^n`.

use nalgebra::{Matrix3, Vector3};

use crate::attitude::{axis_rotation, c_bn_and_body_rate_from_euler, Euler};
use crate::earth::Earth;
use crate::scheme::{Piece, PieceMotion, Timeline};

/// One Euler angle's oscillation `A sin(2 pi t / T + phase)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Oscillation {
    pub amplitude_rad: f64,
    pub period_s: f64,
    pub phase_rad: f64,
}

impl Oscillation {
    /// Value and rate at `t_s`.
    fn at(&self, t_s: f64) -> (f64, f64) {
        if self.amplitude_rad == 0.0 {
            return (0.0, 0.0);
        }
        let omega = std::f64::consts::TAU / self.period_s;
        let (s, c) = (omega * t_s + self.phase_rad).sin_cos();
        (self.amplitude_rad * s, self.amplitude_rad * omega * c)
    }
}

/// Base swing on each Euler angle (all zero: a static base).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Swing {
    pub heading: Oscillation,
    pub pitch: Oscillation,
    pub roll: Oscillation,
}

/// The true kinematic state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrueState {
    /// `C_b^n`.
    pub c_bn: Matrix3<f64>,
    /// `w_ib^b`, rad/s: what a perfect gyro triad reads.
    pub w_ib_b: Vector3<f64>,
    /// `f^b`, m/s^2: what a perfect accelerometer triad reads.
    pub f_b: Vector3<f64>,
}

/// The complete true motion.
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub timeline: Timeline,
    pub base_attitude: Euler,
    pub swing: Swing,
    pub earth: Earth,
    /// The site's true specific force at rest, `-g^n` in ENU, m/s^2: `(0, 0, g)` along the
    /// ellipsoid normal, or tilted by a deflection of the vertical. Its magnitude is the
    /// site's true gravity, which need not be `earth`'s normal gravity.
    pub rest_force_n: Vector3<f64>,
}

impl Trajectory {
    /// Base attitude `C_p^n` and base rate `w_np^p` at `t_s`.
    fn base(&self, t_s: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (heading, heading_rate) = self.swing.heading.at(t_s);
        let (pitch, pitch_rate) = self.swing.pitch.at(t_s);
        let (roll, roll_rate) = self.swing.roll.at(t_s);
        let euler = Euler {
            heading_rad: self.base_attitude.heading_rad + heading,
            pitch_rad: self.base_attitude.pitch_rad + pitch,
            roll_rad: self.base_attitude.roll_rad + roll,
        };
        let rates = Euler { heading_rad: heading_rate, pitch_rad: pitch_rate, roll_rad: roll_rate };
        c_bn_and_body_rate_from_euler(&euler, &rates)
    }

    /// The true state at `t_s`, given the timeline piece that contains it.
    ///
    /// `w_nb^b = C_p^b w_np^p + w_pb^b` (base swing seen in the body, plus the turntable),
    /// `w_ib^b = w_nb^b + C_n^b w_ie^n` (the frame is Earth-fixed and the velocity zero,
    /// so `w_en^n = 0`), and `f^b = C_n^b (-g^n)` (`(0, 0, g)` without deflection).
    pub fn state_in(&self, piece: &Piece, t_s: f64) -> TrueState {
        let (table_rate, table_angle) = piece.rate_and_angle(t_s);
        // Still: the turntable is at its start attitude (no rotation by a zero angle to compute).
        let c_bp = if piece.motion == PieceMotion::Still { piece.c_bp_start } else { piece.c_bp_start * axis_rotation(piece.axis, table_angle) };
        let mut w_pb_b = Vector3::zeros();
        w_pb_b[piece.axis] = table_rate;
        let (c_pn, w_np_p) = self.base(t_s);
        let c_bn = c_pn * c_bp;
        let c_nb = c_bn.transpose();
        let w_ib_b = c_bp.transpose() * w_np_p + w_pb_b + c_nb * self.earth.w_ie_n;
        let f_b = c_nb * self.rest_force_n;
        TrueState { c_bn, w_ib_b, f_b }
    }

    /// The true state at `t_s` (searches the timeline; for random access, not hot loops).
    pub fn state_at(&self, t_s: f64) -> TrueState {
        let pieces = &self.timeline.pieces;
        let index = pieces.partition_point(|p| p.end_s < t_s).min(pieces.len().saturating_sub(1));
        self.state_in(&pieces[index], t_s)
    }
}
