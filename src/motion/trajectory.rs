//! The true motion of the IMU: the turntable timeline on top of a base that may swing,
//! at a fixed point on the rotating Earth (docs/src/schemes.md).
//!
//! Frames: n is the local ENU frame, p the turntable base (platform), b the IMU body.
//! `C_b^n(t) = C_p^n(t) C_b^p(t)`, where `C_p^n` is the base attitude (initial attitude
//! plus swing, in the SPEC Euler convention) and `C_b^p` the turntable's rotations
//! about the body's own axes. The IMU turns about its own centre, so its true
//! velocity is zero and its specific force is `f^n = -g^n`.

use nalgebra::{Matrix3, Vector3};

use crate::maths::attitude::{axis_rotation_of, axis_rotation_transpose_mul, sin_cos_offset, Euler, EulerTrig};
use crate::maths::earth::Earth;
use crate::motion::scheme::{Piece, PieceMotion, Timeline};

/// One Euler angle's oscillation `A sin(2 pi t / T + phase)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Oscillation {
    pub amplitude_rad: f64,
    pub period_s: f64,
    pub phase_rad: f64,
}

/// One oscillation's phase `2 pi t / T + phase` at a reference time, with its sine and cosine.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Phase {
    rad: f64,
    sin_cos: (f64, f64),
}

impl Oscillation {
    fn omega_rad_per_s(&self) -> f64 {
        std::f64::consts::TAU / self.period_s
    }

    /// The phase at `t_s`, from `(sin, cos)(omega t_s)` and the phase's own `phase_sin_cos`:
    /// `sin(omega t + phase) = sin(omega t) cos(phase) + cos(omega t) sin(phase)`, and the
    /// cosine alike.
    fn phase_at(&self, t_s: f64, (s, c): (f64, f64), (sin_phase, cos_phase): (f64, f64)) -> Phase {
        Phase { rad: self.omega_rad_per_s() * t_s + self.phase_rad, sin_cos: (s * cos_phase + c * sin_phase, c * cos_phase - s * sin_phase) }
    }

    /// Value and rate `u_s` after the instant of `reference` (its phase advanced by
    /// `omega u` by angle addition).
    fn near(&self, reference: &Phase, u_s: f64) -> (f64, f64) {
        if self.amplitude_rad == 0.0 {
            return (0.0, 0.0);
        }
        let omega = self.omega_rad_per_s();
        let (s, c) = sin_cos_offset(reference.rad, reference.sin_cos, omega * u_s);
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

impl Swing {
    /// Heading, pitch, roll.
    fn oscillations(&self) -> [&Oscillation; 3] {
        [&self.heading, &self.pitch, &self.roll]
    }
}

/// The constant sines and cosines of a trajectory ([`Trajectory::trig`]): the base attitude's,
/// each oscillation's phase constant's, and which earlier oscillation (heading, pitch, roll)
/// swings at the same period, so that their `sin_cos(omega t)` is computed once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryTrig {
    base: EulerTrig,
    phase_sin_cos: [(f64, f64); 3],
    same_period_as: [Option<usize>; 3],
}

/// The swing's phases at a reference time `t_ref_s`: the states at instants near it (the
/// quadrature nodes of one sample) follow by angle addition, with one `sin_cos` per
/// oscillation for all of them ([`Trajectory::swing_near`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingNear {
    t_ref_s: f64,
    /// Heading, pitch, roll.
    phases: [Phase; 3],
}

/// What a perfect IMU triad reads at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensed {
    /// `w_ib^b`, rad/s.
    pub w_ib_b: Vector3<f64>,
    /// `f^b`, m/s^2.
    pub f_b: Vector3<f64>,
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

/// The motion at one instant ([`Trajectory::motion_in`]): what [`Trajectory::sensed_in`] and
/// [`Trajectory::state_in`] share.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Motion {
    /// The sines and cosines of the base attitude `C_p^n` (base attitude plus swing).
    base: EulerTrig,
    /// The turntable's `(sin, cos)` of its angle (`None` when still: no rotation).
    table_sin_cos: Option<(f64, f64)>,
    sensed: Sensed,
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
    /// The trajectory's constant sines and cosines, for [`Self::swing_near`] and [`Self::sensed_in`].
    pub fn trig(&self) -> TrajectoryTrig {
        let oscillations = self.swing.oscillations();
        TrajectoryTrig {
            base: EulerTrig::of(&self.base_attitude),
            phase_sin_cos: oscillations.map(|o| o.phase_rad.sin_cos()),
            same_period_as: std::array::from_fn(|i| (0..i).find(|&j| oscillations[j].amplitude_rad != 0.0 && oscillations[j].period_s == oscillations[i].period_s)),
        }
    }

    /// The swing's phases at `t_ref_s`, for [`Self::sensed_in`] at instants near it: one
    /// `sin_cos` per distinct period.
    pub fn swing_near(&self, t_ref_s: f64, trig: &TrajectoryTrig) -> SwingNear {
        let mut omega_t_sin_cos = [(0.0, 1.0); 3];
        let mut phases = [Phase::default(); 3];
        for (i, oscillation) in self.swing.oscillations().into_iter().enumerate() {
            if oscillation.amplitude_rad == 0.0 {
                continue;
            }
            omega_t_sin_cos[i] = match trig.same_period_as[i] {
                Some(j) => omega_t_sin_cos[j],
                None => (oscillation.omega_rad_per_s() * t_ref_s).sin_cos(),
            };
            phases[i] = oscillation.phase_at(t_ref_s, omega_t_sin_cos[i], trig.phase_sin_cos[i]);
        }
        SwingNear { t_ref_s, phases }
    }

    /// The sines and cosines of the base attitude `C_p^n` and the base rate `w_np^p` at `t_s`
    /// (base attitude plus swing, in the SPEC Euler convention).
    fn base(&self, trig: &TrajectoryTrig, near: &SwingNear, t_s: f64) -> (EulerTrig, Vector3<f64>) {
        let u = t_s - near.t_ref_s;
        let [(heading, heading_rate), (pitch, pitch_rate), (roll, roll_rate)] = std::array::from_fn(|i| self.swing.oscillations()[i].near(&near.phases[i], u));
        let angles = trig.base.offset(&self.base_attitude, &Euler { heading_rad: heading, pitch_rad: pitch, roll_rad: roll });
        let rates = Euler { heading_rad: heading_rate, pitch_rad: pitch_rate, roll_rad: roll_rate };
        (angles, angles.body_rate(&rates))
    }

    /// The turntable's `(sin, cos)` of its angle on `piece` at `t_s` (`None` when still: no
    /// rotation) and its rate `w_pb^b`.
    fn table(piece: &Piece, t_s: f64) -> (Option<(f64, f64)>, Vector3<f64>) {
        let (table_rate, table_angle) = piece.rate_and_angle(t_s);
        let mut w_pb_b = Vector3::zeros();
        w_pb_b[piece.axis] = table_rate;
        // Still: the turntable is at its start attitude (no rotation by a zero angle to compute).
        ((piece.motion != PieceMotion::Still).then(|| table_angle.sin_cos()), w_pb_b)
    }

    /// The motion at `t_s` on `piece`, near the reference of `near` (`trig` = [`Self::trig`]):
    /// the base attitude `C_p^n`, the turntable's angle and what a perfect IMU reads there.
    ///
    /// `w_ib^b = C_p^b (w_np^p + C_n^p w_ie^n) + w_pb^b` (base swing and Earth rate seen in the
    /// body, plus the turntable; the frame is Earth-fixed and the velocity zero, so
    /// `w_en^n = 0`), and `f^b = C_p^b C_n^p (-g^n)` (`(0, 0, g)` without deflection), with
    /// `C_p^b = R_axis(angle)^T C_b^p(start)^T`: plane rotations of vectors, no matrix product.
    // Inlined so that the simulator's loop ([`Self::sensed_in`]) keeps no more than it reads.
    #[inline(always)]
    fn motion_in(&self, piece: &Piece, t_s: f64, trig: &TrajectoryTrig, near: &SwingNear) -> Motion {
        let (table_sin_cos, w_pb_b) = Self::table(piece, t_s);
        let (base, w_np_p) = self.base(trig, near, t_s);
        let to_body = |v_p: Vector3<f64>| {
            let v = piece.c_bp_start.tr_mul(&v_p);
            table_sin_cos.map_or(v, |sin_cos| axis_rotation_transpose_mul(piece.axis, sin_cos, &v))
        };
        let sensed = Sensed { w_ib_b: to_body(w_np_p + base.c_nb_mul(&self.earth.w_ie_n)) + w_pb_b, f_b: to_body(base.c_nb_mul(&self.rest_force_n)) };
        Motion { base, table_sin_cos, sensed }
    }

    /// What a perfect IMU reads at `t_s` on `piece`, near the reference of `near`
    /// (`trig` = [`Self::trig`]; the equations at [`Self::motion_in`]).
    pub fn sensed_in(&self, piece: &Piece, t_s: f64, trig: &TrajectoryTrig, near: &SwingNear) -> Sensed {
        self.motion_in(piece, t_s, trig, near).sensed
    }

    /// The true state at `t_s`, given the timeline piece that contains it (`trig` =
    /// [`Self::trig`]; the simulator's loop takes [`Self::sensed_in`]):
    /// `C_b^n = C_p^n C_b^p(start) R_axis(angle)`, and the rates and force of [`Self::sensed_in`].
    pub fn state_in(&self, piece: &Piece, t_s: f64, trig: &TrajectoryTrig) -> TrueState {
        let Motion { base, table_sin_cos, sensed } = self.motion_in(piece, t_s, trig, &self.swing_near(t_s, trig));
        let c_bp = table_sin_cos.map_or(piece.c_bp_start, |sin_cos| piece.c_bp_start * axis_rotation_of(piece.axis, sin_cos));
        TrueState { c_bn: base.c_bn() * c_bp, w_ib_b: sensed.w_ib_b, f_b: sensed.f_b }
    }

    /// The timeline piece that contains `t_s` (the last one past the end).
    pub fn piece_at(&self, t_s: f64) -> &Piece {
        let pieces = &self.timeline.pieces;
        &pieces[pieces.partition_point(|p| p.end_s < t_s).min(pieces.len().saturating_sub(1))]
    }

    /// The true state at `t_s` (searches the timeline; for random access, not hot loops;
    /// `trig` = [`Self::trig`]).
    pub fn state_at(&self, t_s: f64, trig: &TrajectoryTrig) -> TrueState {
        self.state_in(self.piece_at(t_s), t_s, trig)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    /// The swing case's motion. In a dwell, the rates the closed form gives (near a reference
    /// 5 ms away, by angle addition) are the attitude's own, `[w_nb^b x] = C_n^b dC_b^n/dt` by
    /// a central difference, plus the Earth rate, and the force is `C_n^b (-g^n)`. Inside a
    /// turn, both are the matrix form's, `w_ib^b = C_p^b w_np^p + w_pb^b + C_n^b w_ie^n` and
    /// `f^b = C_n^b (-g^n)` with `C_p^n`, `w_np^p` from the Euler angles directly, and the
    /// central difference of `state_at`'s attitude.
    #[test]
    fn sensed_rates_and_force_are_the_attitudes() {
        let config = Config::from_file(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/swing.toml"))).unwrap();
        let trajectory = config.trajectory().unwrap();
        let trig = trajectory.trig();
        let (t, h) = (1234.567, 1e-5);
        let sensed = trajectory.sensed_in(trajectory.piece_at(t), t, &trig, &trajectory.swing_near(t - 0.005, &trig));
        let c = trajectory.state_at(t, &trig).c_bn;
        let w_skew = c.transpose() * (trajectory.state_at(t + h, &trig).c_bn - trajectory.state_at(t - h, &trig).c_bn) / (2.0 * h);
        let w_ib_b = Vector3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]) + c.transpose() * trajectory.earth.w_ie_n;
        assert!((sensed.w_ib_b - w_ib_b).norm() < 1e-9, "{} vs {w_ib_b}", sensed.w_ib_b);
        assert!((sensed.f_b - c.transpose() * trajectory.rest_force_n).norm() < 1e-13);

        let moving = trajectory.timeline.pieces.iter().find(|p| p.motion != PieceMotion::Still).unwrap();
        for t in [moving.start_s + 0.3, 0.5 * (moving.start_s + moving.end_s)] {
            let piece = trajectory.piece_at(t);
            let sensed = trajectory.sensed_in(piece, t, &trig, &trajectory.swing_near(t - 0.005, &trig));
            let value = |o: &Oscillation| {
                let x = o.omega_rad_per_s() * t + o.phase_rad;
                (o.amplitude_rad * x.sin(), o.amplitude_rad * o.omega_rad_per_s() * x.cos())
            };
            let [(h_a, h_r), (p_a, p_r), (r_a, r_r)] = trajectory.swing.oscillations().map(value);
            let b = &trajectory.base_attitude;
            let euler = Euler { heading_rad: b.heading_rad + h_a, pitch_rad: b.pitch_rad + p_a, roll_rad: b.roll_rad + r_a };
            let w_np_p = crate::maths::attitude::body_rate_from_euler_rates(&euler, &Euler { heading_rad: h_r, pitch_rad: p_r, roll_rad: r_r });
            let (rate, angle) = piece.rate_and_angle(t);
            let c_bp = piece.c_bp_start * crate::maths::attitude::axis_rotation(piece.axis, angle);
            let c_bn = crate::maths::attitude::c_bn_from_euler(&euler) * c_bp;
            let w_ib_b = c_bp.transpose() * w_np_p + Vector3::from_fn(|i, _| if i == piece.axis { rate } else { 0.0 }) + c_bn.transpose() * trajectory.earth.w_ie_n;
            assert!((sensed.w_ib_b - w_ib_b).norm() < 1e-15, "t = {t}: {} vs {w_ib_b}", sensed.w_ib_b);
            // The random-access attitude turns with the table too: its central difference is the rate.
            let c = trajectory.state_at(t, &trig).c_bn;
            let w_skew = c.transpose() * (trajectory.state_at(t + h, &trig).c_bn - trajectory.state_at(t - h, &trig).c_bn) / (2.0 * h);
            let w_difference = Vector3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]) + c.transpose() * trajectory.earth.w_ie_n;
            assert!((sensed.w_ib_b - w_difference).norm() < 1e-9, "t = {t}: {} vs {w_difference}", sensed.w_ib_b);
            assert!((sensed.f_b - c_bn.transpose() * trajectory.rest_force_n).norm() < 1e-13, "t = {t}");
        }
    }
}
