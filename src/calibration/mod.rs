//! The calibration loop (SPEC section 6, the paper's Steps 1-7).
//!
//! A pass runs the same raw data through compensator -> navigator -> estimator; at its
//! end the estimated residual is folded into the accumulated parameter set, which the
//! next pass's compensator applies, with navigation re-aligned and the filter's
//! parameter states restarted at zero. Within a pass the data flow is feed-forward, so
//! any host (this in-process loop, threads, processes) gives the same bits.
//!
//! ```no_run
//! use sinscal::calibration::Calibration;
//! use sinscal::config::Config;
//! let config = Config::from_file(std::path::Path::new("config/static.toml")).unwrap();
//! let raw: Vec<_> = config.simulator().unwrap().collect();
//! let mut calibration = Calibration::from_config(&config).unwrap();
//! calibration.run_in_process(&raw).unwrap();
//! println!("{:?}", calibration.estimate());
//! ```

pub mod noise;
pub mod plan;
pub mod window;

use crate::alignment::AlignmentError;
use crate::compensator::Compensator;
use crate::config::{Config, ConfigError};
use crate::errors::{ParameterSet, SensorErrors, PARAMETER_NAMES};
use crate::estimator::{Estimator, EstimatorError, EstimatorSettings, PassEstimate};
use crate::messages::ImuSample;
use crate::navigator::{Navigator, NavigatorSettings};
use crate::plan::{observability_ratios, prior_parameter_sigma};
use crate::report::ResultCovariance;

/// Why a calibration stopped.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("pass {pass_number}: {error}", pass_number = pass + 1)]
    Alignment { pass: u32, error: AlignmentError },
    #[error(transparent)]
    Diverged(#[from] EstimatorError),
    /// The fold of a pass's residual into the accumulated set left a NaN or infinity.
    #[error("the filter diverged in pass {pass_number}: the accumulated estimate of {parameter} is {value} after the fold", pass_number = pass + 1)]
    NotFinite { pass: u32, parameter: &'static str, value: f64 },
}

/// The state of a calibration across passes.
#[derive(Clone, Debug)]
pub struct Calibration {
    navigator: NavigatorSettings,
    estimator: EstimatorSettings,
    passes: u32,
    accumulated: SensorErrors,
    history: Vec<ParameterSet>,
    last_pass: Option<PassEstimate>,
}

impl Calibration {
    /// A calibration that starts from a perfect-IMU parameter set.
    pub fn new(navigator: NavigatorSettings, estimator: EstimatorSettings, passes: u32) -> Self {
        Calibration { navigator, estimator, passes, accumulated: SensorErrors::zero(), history: Vec::new(), last_pass: None }
    }

    /// The calibration a config describes.
    pub fn from_config(config: &Config) -> Result<Self, ConfigError> {
        Ok(Self::new(config.navigator_settings()?, config.estimator_settings(), config.calibration.passes))
    }

    /// Passes configured.
    pub fn passes(&self) -> u32 {
        self.passes
    }

    /// Passes finished so far.
    pub fn passes_done(&self) -> usize {
        self.history.len()
    }

    /// True once every configured pass has run.
    pub fn is_done(&self) -> bool {
        self.history.len() as u32 >= self.passes
    }

    /// The compensator of the next pass.
    pub fn compensator(&self) -> Compensator {
        Compensator::new(self.accumulated)
    }

    /// A fresh navigator for the next pass.
    pub fn navigator(&self) -> Navigator {
        Navigator::new(self.navigator)
    }

    /// A fresh estimator for the next pass.
    pub fn estimator(&self) -> Estimator {
        Estimator::new(self.estimator).for_pass(self.history.len() as u32)
    }

    /// The accumulated parameter set (the compensator's, SI).
    pub fn accumulated(&self) -> &SensorErrors {
        &self.accumulated
    }

    /// Fold a finished pass into the accumulated parameter set; an error (and nothing
    /// kept) if the result, or its 1-sigma, is not finite.
    pub fn end_pass(&mut self, estimate: PassEstimate) -> Result<(), CalibrationError> {
        let accumulated = self.accumulated.fold(&estimate.residual);
        let sigma = SensorErrors::from_state(&estimate.sigma_state).to_parameters().to_array();
        let values = accumulated.to_parameters().to_array().into_iter().zip(PARAMETER_NAMES).chain(sigma.into_iter().zip(PARAMETER_NAMES));
        if let Some((value, (name, _))) = values.into_iter().find(|(v, _)| !v.is_finite()) {
            return Err(CalibrationError::NotFinite { pass: self.history.len() as u32, parameter: name, value });
        }
        self.accumulated = accumulated;
        self.history.push(self.accumulated.to_parameters());
        self.last_pass = Some(estimate);
        Ok(())
    }

    /// 1-sigma of the 27 filter states after the last pass, SI (the parameter update's `sigma`).
    pub fn last_sigma_state(&self) -> Option<[f64; crate::errors::ERROR_STATE_COUNT]> {
        Some(self.last_pass?.sigma_state)
    }

    /// The accumulated estimate in report units.
    pub fn estimate(&self) -> ParameterSet {
        self.accumulated.to_parameters()
    }

    /// 1-sigma of the estimate from the last pass's filter, report units.
    pub fn sigma(&self) -> Option<ParameterSet> {
        let sigma = SensorErrors::from_state(&self.last_pass?.sigma_state).to_parameters();
        Some(ParameterSet::from_array(&sigma.to_array().map(f64::abs)))
    }

    /// Covariance of the estimate from the last pass's filter, result units, in
    /// [`PARAMETER_NAMES`](crate::errors::PARAMETER_NAMES) order.
    pub fn covariance(&self) -> Option<ResultCovariance> {
        Some(ResultCovariance::from_state(&self.last_pass?.covariance_state))
    }

    /// `sigma_posterior / sigma_prior` of the 24 parameters in the last pass (see [`crate::plan`]).
    pub fn observability(&self) -> Option<[f64; 24]> {
        Some(observability_ratios(&self.last_pass?.sigma_state, &prior_parameter_sigma(&self.estimator.tuning)))
    }

    /// The estimate after each pass.
    pub fn history(&self) -> &[ParameterSet] {
        &self.history
    }

    /// One pass over `raw` in this thread: the plain in-process host.
    pub fn run_pass_in_process(&self, raw: &[ImuSample]) -> Result<PassEstimate, CalibrationError> {
        self.run_pass_streaming(raw.iter().map(|sample| Ok::<_, CalibrationError>(*sample)))
    }

    /// One pass over a stream of samples in this thread, one sample in memory at a time
    /// (a simulator re-created for the pass, or a recording read block by block); the
    /// stream's first error ends the pass, and so does an alignment failure or a divergence.
    pub fn run_pass_streaming<E: From<CalibrationError>>(&self, samples: impl IntoIterator<Item = Result<ImuSample, E>>) -> Result<PassEstimate, E> {
        let compensator = self.compensator();
        let mut navigator = self.navigator();
        let mut estimator = self.estimator();
        let pass = self.history.len() as u32;
        for sample in samples {
            let nav = navigator.process(&compensator.process(&sample?)).map_err(|error| CalibrationError::Alignment { pass, error })?;
            estimator.process(&nav).map_err(CalibrationError::from)?;
        }
        Ok(estimator.finish())
    }

    /// All remaining passes in this thread.
    pub fn run_in_process(&mut self, raw: &[ImuSample]) -> Result<(), CalibrationError> {
        while !self.is_done() {
            let estimate = self.run_pass_in_process(raw)?;
            self.end_pass(estimate)?;
        }
        Ok(())
    }
}
