//! The closed loop of the first pass: what it feeds back, when a feedback instant is reached,
//! and what one step hands the other stages ([`crate::calibration::Calibration::feedback_step`]).

use nalgebra::Vector3;
use serde::Deserialize;

use crate::model::errors::SensorErrors;
use crate::stages::messages::ImuSample;

/// What the first pass feeds back at each dwell end (`[calibration] feedback`, see
/// [`crate::calibration`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Feedback {
    /// Open loop: the pass compensates with the previous pass's estimate throughout.
    #[default]
    None,
    /// The parameter estimate so far, into the compensator.
    Parameters,
    /// The parameters, and the navigation errors (attitude, velocity) into the navigator.
    Navigation,
}

/// A data time this close to a feedback instant counts as reached, s (sample times are
/// sums of intervals, the scheme's instants exact).
const FEEDBACK_TIME_TOLERANCE_S: f64 = 1e-9;

/// True when `sample` starts at or after the feedback instant `time_s`: the feedback due
/// then happens before it (every stage decides this from the data times alone).
pub fn feedback_reached(sample: &ImuSample, time_s: f64) -> bool {
    (sample.time_s - sample.dt_s).partial_cmp(&(time_s - FEEDBACK_TIME_TOLERANCE_S)) != Some(std::cmp::Ordering::Less)
}

/// One closed-loop step ([`crate::calibration::Calibration::feedback_step`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeedbackStep {
    /// The parameter set the compensator applies from now on.
    pub errors: SensorErrors,
    /// The attitude error `phi` (rad) and velocity error `dv` (m/s) the navigator removes
    /// ([`Feedback::Navigation`] only).
    pub navigation: Option<(Vector3<f64>, Vector3<f64>)>,
}
