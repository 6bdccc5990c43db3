//! Covariance analysis of a scheme before anyone spends hours on a turntable.
//!
//! The Kalman covariance of a linear(ised) filter does not depend on the measured values,
//! only on the motion through `F`: so one pass of the navigator and the estimator over the
//! increments of a *perfect* IMU on the scheme's nominal motion gives the covariance a real
//! pass would end with, for the filter noise the config assumes. From it:
//!
//! - the predicted 1-sigma of every parameter, in the result's units;
//! - the observability ratio `sigma_posterior / sigma_prior` of each parameter: near 0 the
//!   scheme determines the parameter, near 1 the data say nothing about it and the
//!   "estimate" is the prior (zero) with the prior's sigma;
//! - the parameters above [`UNOBSERVABLE_RATIO`]: those the scheme leaves unobservable.
//!
//! ```no_run
//! use sinscal::config::Config;
//! use sinscal::calibration::plan::SchemePlan;
//! let config = Config::from_file(std::path::Path::new("config/realistic.toml")).unwrap();
//! let plan = SchemePlan::for_config(&config).unwrap();
//! assert!(plan.unobservable().is_empty());
//! ```

use crate::filter::FilterTuning;

use crate::model::errors::{ParameterSet, SensorErrors, PARAMETER_NAMES};
use crate::model::layout::ERROR_STATE_COUNT;
use crate::model::layout::NAV_STATE_COUNT;

/// A parameter whose posterior sigma is above this fraction of its prior sigma is not
/// calibrated by the scheme: the data have removed less than 90 % of the prior
/// uncertainty, so what the filter reports for it is mostly the prior.
pub const UNOBSERVABLE_RATIO: f64 = 0.1;

/// What one pass of a scheme can determine.
#[derive(Clone, Debug, PartialEq)]
pub struct SchemePlan {
    /// Predicted 1-sigma of every parameter after one pass, result units.
    pub sigma: ParameterSet,
    /// The prior 1-sigma the filter starts each pass from, result units.
    pub prior_sigma: ParameterSet,
    /// `sigma_posterior / sigma_prior` per parameter, in [`PARAMETER_NAMES`] order.
    pub observability: [f64; 24],
    /// Length of the scheme, s.
    pub duration_s: f64,
}

impl SchemePlan {
    /// Names of the parameters the scheme leaves unobservable.
    pub fn unobservable(&self) -> Vec<&'static str> {
        unobservable_names(&self.observability)
    }
}

/// The prior 1-sigma of the 27 parameter states every pass starts from, SI.
pub fn prior_parameter_sigma(tuning: &FilterTuning) -> [f64; ERROR_STATE_COUNT] {
    let prior = tuning.initial_covariance().diagonal().map(f64::sqrt);
    std::array::from_fn(|i| prior[NAV_STATE_COUNT + i])
}

/// 1-sigma of the 27 states as a result-unit parameter set (magnitudes).
pub fn state_sigma_to_parameters(sigma_state: &[f64; ERROR_STATE_COUNT]) -> ParameterSet {
    ParameterSet::from_array(&SensorErrors::from_state(sigma_state).to_parameters().to_array().map(f64::abs))
}

/// `sigma_posterior / sigma_prior` of the 24 parameters, in [`PARAMETER_NAMES`] order. Unit
/// conversions cancel in the ratio, so it is formed on the result-unit sets.
pub fn observability_ratios(posterior_state: &[f64; ERROR_STATE_COUNT], prior_state: &[f64; ERROR_STATE_COUNT]) -> [f64; 24] {
    let posterior = state_sigma_to_parameters(posterior_state).to_array();
    let prior = state_sigma_to_parameters(prior_state).to_array();
    std::array::from_fn(|i| posterior[i] / prior[i])
}

/// True when an observability ratio says the data did not determine the parameter.
pub fn is_unobservable(ratio: f64) -> bool {
    ratio > UNOBSERVABLE_RATIO
}

/// Names of the parameters whose observability ratio is above [`UNOBSERVABLE_RATIO`].
pub fn unobservable_names(observability: &[f64; 24]) -> Vec<&'static str> {
    PARAMETER_NAMES.iter().zip(observability).filter(|(_, ratio)| is_unobservable(**ratio)).map(|((name, _), _)| *name).collect()
}
