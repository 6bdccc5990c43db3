//! The navigator stage: compensated samples in, navigation samples out. It aligns
//! over the first `align_seconds` of a pass, then runs the strapdown mechanization.
//!
//! Per sample: while aligning, add the sample to the alignment window (the output is
//! marked not navigating); on the sample that fills the window, compute the attitude
//! and start navigating at rest from there; afterwards, one mechanization update.

use nalgebra::{UnitQuaternion, Vector3};

use crate::alignment::{AlignmentError, AlignmentMethod, CoarseAlignment};
use crate::earth::Earth;
use crate::mechanization::Strapdown;
use crate::messages::{ImuSample, NavSample};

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
/// use sinscal::alignment::AlignmentMethod;
/// use sinscal::earth::Earth;
/// use sinscal::messages::ImuSample;
/// use sinscal::navigator::{Navigator, NavigatorSettings};
/// let earth = Earth::at(0.6, 0.0);
/// let mut navigator = Navigator::new(NavigatorSettings { earth, alignment: AlignmentMethod::Analytic, align_seconds: 1.0 });
/// let dt = 0.01;
/// let sample = |seq: u64| ImuSample {
///     seq, time_s: (seq + 1) as f64 * dt, dt_s: dt,
///     dtheta_rad: [0.0, earth.w_ie_n.y * dt, earth.w_ie_n.z * dt],
///     dvel_m_per_s: [0.0, 0.0, earth.gravity_m_per_s2 * dt],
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
                let strapdown = Strapdown::new(self.settings.earth, q_bn, Vector3::zeros()).with_previous_increments(previous_dtheta, previous_dvel);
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

/// `(w, x, y, z)` of a unit quaternion.
pub fn quaternion_to_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.quaternion();
    [q.w, q.i, q.j, q.k]
}

/// The unit quaternion of `(w, x, y, z)`.
pub fn quaternion_from_array(q: &[f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}
