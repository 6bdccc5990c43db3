//! The navigator stage: compensated samples in, navigation samples out. It aligns
//! over the first `align_seconds` of a pass, then runs the strapdown mechanization.
//!
//! Per sample: while aligning, add the sample to the alignment window (the output is
//! marked not navigating); on the sample that fills the window, compute the attitude
//! and start navigating at rest from there; afterwards, one mechanization update.

use nalgebra::{UnitQuaternion, Vector3};

use crate::maths::earth::Earth;
use crate::navigation::alignment::{AlignmentError, AlignmentMethod, CoarseAlignment};
use crate::navigation::mechanization::{Strapdown, CALIBRATION_FRAME};
use crate::stages::messages::{ImuSample, NavSample};

/// How the navigator runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavigatorSettings {
    pub earth: Earth,
    pub alignment: AlignmentMethod,
    /// Length of the alignment window at the start of each pass, s.
    pub align_seconds: f64,
}

#[derive(Clone, Debug)]
enum Phase {
    Aligning(CoarseAlignment),
    Navigating(Strapdown),
}

/// Alignment, then strapdown navigation.
///
/// ```
/// use sinscal::navigation::alignment::AlignmentMethod;
/// use sinscal::maths::earth::Earth;
/// use sinscal::stages::messages::ImuSample;
/// use sinscal::stages::navigator::{Navigator, NavigatorSettings};
/// let earth = Earth::at(0.6, 0.0);
/// let mut navigator = Navigator::new(NavigatorSettings { earth, alignment: AlignmentMethod::Analytic, align_seconds: 1.0 });
/// let dt = 0.01;
/// let sample = |seq: u64| ImuSample {
///     seq, time_s: (seq + 1) as f64 * dt, dt_s: dt,
///     dtheta_rad: [0.0, earth.w_ie_n.y * dt, earth.w_ie_n.z * dt],
///     dvel_m_per_s: [0.0, 0.0, earth.gravity_m_per_s2 * dt],
///     ..ImuSample::default()
/// };
/// let outputs: Vec<_> = (0..200).map(|k| navigator.process(&sample(k)).unwrap()).collect();
/// assert_eq!(outputs[98].navigating, 0);
/// assert_eq!(outputs[99].navigating, 1);
/// assert!(outputs[199].v_n_m_per_s.iter().all(|v| v.abs() < 1e-9));
/// ```
#[derive(Clone, Debug)]
pub struct Navigator {
    settings: NavigatorSettings,
    phase: Phase,
}

impl Navigator {
    /// A navigator at the start of a pass.
    pub fn new(settings: NavigatorSettings) -> Self {
        let alignment = CoarseAlignment::new(settings.alignment, settings.earth, settings.align_seconds);
        Navigator { settings, phase: Phase::Aligning(alignment) }
    }

    /// The settings this navigator runs with.
    pub fn settings(&self) -> &NavigatorSettings {
        &self.settings
    }

    /// Process one compensated sample.
    pub fn process(&mut self, sample: &ImuSample) -> Result<NavSample, AlignmentError> {
        let dtheta = Vector3::from(sample.dtheta_rad);
        let dvel = Vector3::from(sample.dvel_m_per_s);
        let mut output = NavSample {
            seq: sample.seq,
            time_s: sample.time_s,
            dt_s: sample.dt_s,
            dtheta_rad: sample.dtheta_rad,
            dvel_m_per_s: sample.dvel_m_per_s,
            temperature_c: sample.temperature_c,
            ..NavSample::default()
        };
        match &mut self.phase {
            Phase::Aligning(alignment) => {
                alignment.add(&dtheta, &dvel, sample.dt_s);
                if !alignment.is_complete() {
                    return Ok(output);
                }
                let q_bn = alignment.attitude()?;
                let (previous_dtheta, previous_dvel) = alignment.last_increments();
                let strapdown = Strapdown::new(self.settings.earth, CALIBRATION_FRAME, q_bn, Vector3::zeros()).with_previous_increments(previous_dtheta, previous_dvel);
                self.phase = Phase::Navigating(strapdown);
            }
            Phase::Navigating(strapdown) => strapdown.update(&dtheta, &dvel, sample.dt_s),
        }
        if let Phase::Navigating(strapdown) = &self.phase {
            output.navigating = 1;
            output.q_bn = quaternion_to_array(&strapdown.q_bn());
            output.v_n_m_per_s = strapdown.v_n().into();
        }
        Ok(output)
    }
}

impl Navigator {
    /// Remove the navigation errors `phi` (rad) and `dv` (m/s) an estimator fed back
    /// ([`Strapdown::correct`]); nothing while still aligning.
    pub fn correct(&mut self, phi: &Vector3<f64>, dv: &Vector3<f64>) {
        if let Phase::Navigating(strapdown) = &mut self.phase {
            strapdown.correct(phi, dv);
        }
    }
}

/// `(w, x, y, z)` of a unit quaternion.
pub fn quaternion_to_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.quaternion();
    [q.w, q.i, q.j, q.k]
}

/// The unit quaternion of `(w, x, y, z)`.
pub fn quaternion_from_array(q: &[f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f64 = 0.01;

    /// A still IMU whose body axes are the ENU axes: it measures the Earth rate and gravity.
    fn still(earth: &Earth, seq: u64) -> ImuSample {
        ImuSample {
            seq,
            time_s: (seq + 1) as f64 * DT_S,
            dt_s: DT_S,
            dtheta_rad: (earth.w_ie_n * DT_S).into(),
            dvel_m_per_s: [0.0, 0.0, earth.gravity_m_per_s2 * DT_S],
            ..ImuSample::default()
        }
    }

    fn settings() -> NavigatorSettings {
        NavigatorSettings { earth: Earth::at(0.6, 100.0), alignment: AlignmentMethod::Analytic, align_seconds: 1.0 }
    }

    /// Every output names its input (sequence, time, interval) and carries the increments
    /// the estimator needs unchanged, aligning or not.
    #[test]
    fn outputs_carry_their_samples_increments() {
        let settings = settings();
        let mut navigator = Navigator::new(settings);
        for seq in 0..150 {
            let mut sample = still(&settings.earth, seq);
            sample.dtheta_rad[0] = 1e-7 * seq as f64;
            let out = navigator.process(&sample).unwrap();
            assert_eq!((out.seq, out.time_s, out.dt_s), (sample.seq, sample.time_s, sample.dt_s));
            assert_eq!((out.dtheta_rad, out.dvel_m_per_s), (sample.dtheta_rad, sample.dvel_m_per_s));
            assert_eq!(out.navigating, u32::from(seq >= 99), "sample {seq}");
        }
    }

    /// On a still IMU with its axes on ENU, alignment finds the identity attitude and
    /// navigation stays at rest.
    #[test]
    fn a_still_imu_aligns_to_its_attitude_and_stays_at_rest() {
        let settings = settings();
        let mut navigator = Navigator::new(settings);
        let last = (0..1000).map(|seq| navigator.process(&still(&settings.earth, seq)).unwrap()).last().unwrap();
        let q_bn = quaternion_from_array(&last.q_bn);
        assert!(q_bn.angle() < 1e-9, "attitude off by {} rad", q_bn.angle());
        assert!(last.v_n_m_per_s.iter().all(|v| v.abs() < 1e-9), "{:?}", last.v_n_m_per_s);
    }

    /// A gyro bias left in the samples tilts the frame and the velocity error grows: the
    /// navigator integrates what it is given (the estimator sees that growth).
    #[test]
    fn an_uncompensated_gyro_bias_makes_the_velocity_drift() {
        let settings = settings();
        let mut navigator = Navigator::new(settings);
        let bias_rad_per_s = 1e-5;
        let mut last = NavSample::default();
        for seq in 0..6000 {
            let mut sample = still(&settings.earth, seq);
            if seq >= 100 {
                sample.dtheta_rad[0] += bias_rad_per_s * DT_S;
            }
            last = navigator.process(&sample).unwrap();
        }
        // A tilt about east of b t gives a north velocity error of about -g b t^2 / 2.
        let t = 59.0;
        let expected = -0.5 * settings.earth.gravity_m_per_s2 * bias_rad_per_s * t * t;
        assert!((last.v_n_m_per_s[1] / expected - 1.0).abs() < 0.05, "v_N {} vs {expected}", last.v_n_m_per_s[1]);
    }

    /// A navigator made anew for each pass gives that pass the same bits (the protocol
    /// re-creates it at every start of pass).
    #[test]
    fn a_new_navigator_repeats_a_pass_bit_for_bit() {
        let settings = settings();
        let run = || {
            let mut navigator = Navigator::new(settings);
            (0..500).map(|seq| navigator.process(&still(&settings.earth, seq)).unwrap()).collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }
}
