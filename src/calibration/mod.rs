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

pub mod allan;
pub mod figures;
pub mod history;
pub mod noise;
pub mod plan;
pub mod window;

use crate::alignment::AlignmentError;
use crate::compensator::Compensator;
use crate::config::{Config, ConfigError};
use crate::errors::{ParameterSet, SensorErrors, PARAMETER_NAMES};
use crate::estimator::{Estimator, EstimatorError, EstimatorSettings, FilterModel, PassEstimate};
use crate::messages::{ImuSample, NavSample};
use crate::navigator::{Navigator, NavigatorSettings};
use crate::plan::{observability_ratios, prior_parameter_sigma};
use crate::report::ResultCovariance;
use crate::simulator::{ImuGeometry, GEOMETRY_STATE_COUNT, GEOMETRY_STATE_NAMES};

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
    /// The extended model's accumulated geometry (zero with the paper model).
    accumulated_geometry: ImuGeometry,
    history: Vec<ParameterSet>,
    last_pass: Option<PassEstimate>,
}

impl Calibration {
    /// A calibration that starts from a perfect-IMU parameter set.
    pub fn new(navigator: NavigatorSettings, estimator: EstimatorSettings, passes: u32) -> Self {
        Calibration {
            navigator,
            estimator,
            passes,
            accumulated: SensorErrors::zero(),
            accumulated_geometry: ImuGeometry::default(),
            history: Vec::new(),
            last_pass: None,
        }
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
        Compensator::new(self.accumulated).with_geometry(self.accumulated_geometry)
    }

    /// A fresh navigator for the next pass.
    pub fn navigator(&self) -> Navigator {
        Navigator::new(self.navigator)
    }

    /// A fresh estimator for the next pass.
    pub fn estimator(&self) -> Estimator {
        Estimator::new(self.estimator).for_pass(self.history.len() as u32).with_centre_offset(self.accumulated_geometry.rotation_centre_offset_m)
    }

    /// The accumulated geometry (the compensator's and the estimator's, SI; zero with the paper model).
    pub fn accumulated_geometry(&self) -> &ImuGeometry {
        &self.accumulated_geometry
    }

    /// A calibration resumed with this accumulated geometry (a pipeline stage that received it).
    pub fn set_accumulated_geometry(&mut self, geometry: ImuGeometry) {
        self.accumulated_geometry = geometry;
    }

    /// True when the filter carries the extended model.
    pub fn is_extended(&self) -> bool {
        matches!(self.estimator.model, FilterModel::Extended(_))
    }

    /// The accumulated geometry estimate, and its 1-sigma from the last pass (extended model only).
    pub fn geometry(&self) -> Option<(ImuGeometry, ImuGeometry)> {
        let last = self.last_pass?.geometry?;
        Some((self.accumulated_geometry, ImuGeometry::from_state(&last.sigma_state)))
    }

    /// The accumulated parameter set (the compensator's, SI).
    pub fn accumulated(&self) -> &SensorErrors {
        &self.accumulated
    }

    /// Fold a finished pass into the accumulated parameter set; an error (and nothing
    /// kept) if the result, or its 1-sigma, is not finite.
    pub fn end_pass(&mut self, estimate: PassEstimate) -> Result<(), CalibrationError> {
        let accumulated = self.accumulated.fold(&estimate.residual);
        let geometry = estimate.geometry.map_or(self.accumulated_geometry, |g| self.accumulated_geometry.fold(&g.residual));
        let sigma = SensorErrors::from_state(&estimate.sigma_state).to_parameters().to_array();
        let geometry_sigma = estimate.geometry.map_or([0.0; GEOMETRY_STATE_COUNT], |g| g.sigma_state);
        let values = accumulated
            .to_parameters()
            .to_array()
            .into_iter()
            .zip(PARAMETER_NAMES.map(|(name, _)| name))
            .chain(sigma.into_iter().zip(PARAMETER_NAMES.map(|(name, _)| name)));
        let values = values.chain(geometry.to_state().into_iter().chain(geometry_sigma).zip(GEOMETRY_STATE_NAMES.into_iter().chain(GEOMETRY_STATE_NAMES)));
        if let Some((value, name)) = values.into_iter().find(|(v, _)| !v.is_finite()) {
            return Err(CalibrationError::NotFinite { pass: self.history.len() as u32, parameter: name, value });
        }
        self.accumulated = accumulated;
        self.accumulated_geometry = geometry;
        self.history.push(self.estimate_with(estimate.geometry.is_some()));
        self.last_pass = Some(estimate);
        Ok(())
    }

    /// 1-sigma of the 27 filter states after the last pass, SI (the parameter update's `sigma`).
    pub fn last_sigma_state(&self) -> Option<[f64; crate::errors::ERROR_STATE_COUNT]> {
        Some(self.last_pass?.sigma_state)
    }

    /// The accumulated estimate in report units.
    pub fn estimate(&self) -> ParameterSet {
        self.estimate_with(self.last_pass.is_some_and(|p| p.geometry.is_some()))
    }

    fn estimate_with(&self, geometry: bool) -> ParameterSet {
        let set = self.accumulated.to_parameters();
        if geometry {
            set.with_geometry(&self.accumulated_geometry)
        } else {
            set
        }
    }

    /// 1-sigma of the estimate from the last pass's filter, report units.
    pub fn sigma(&self) -> Option<ParameterSet> {
        let last = self.last_pass?;
        let sigma = SensorErrors::from_state(&last.sigma_state).to_parameters();
        let sigma = ParameterSet::from_array(&sigma.to_array().map(f64::abs));
        Some(match last.geometry {
            Some(g) => sigma.with_geometry(&ImuGeometry::from_state(&g.sigma_state)),
            None => sigma,
        })
    }

    /// Covariance of the estimate from the last pass's filter, result units, in
    /// [`PARAMETER_NAMES`](crate::errors::PARAMETER_NAMES) order.
    pub fn covariance(&self) -> Option<ResultCovariance> {
        let last = self.last_pass?;
        Some(match last.geometry {
            Some(g) => ResultCovariance::from_extended_state(&g.covariance_state),
            None => ResultCovariance::from_state(&last.covariance_state),
        })
    }

    /// `sigma_posterior / sigma_prior` of the 24 parameters in the last pass (see [`crate::plan`]).
    pub fn observability(&self) -> Option<[f64; 24]> {
        Some(observability_ratios(&self.last_pass?.sigma_state, &prior_parameter_sigma(&self.estimator.tuning)))
    }

    /// `sigma_posterior / sigma_prior` of the ten geometry states in the last pass (extended model).
    pub fn geometry_observability(&self) -> Option<[f64; GEOMETRY_STATE_COUNT]> {
        let (FilterModel::Extended(extension), Some(g)) = (self.estimator.model, self.last_pass?.geometry) else { return None };
        let prior = self.estimator.tuning.extended_initial_covariance(&extension).diagonal();
        Some(std::array::from_fn(|i| g.sigma_state[i] / prior[crate::filter::NAV_STATE_COUNT + crate::filter::EXTENSION + i].sqrt()))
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
        self.run_pass_observed(samples, |_, _| Ok(()))
    }

    /// [`Self::run_pass_streaming`], handing `observe` the estimator after every navigation
    /// sample it took (a history, a progress report); an error from `observe` ends the pass.
    pub fn run_pass_observed<E: From<CalibrationError>>(
        &self,
        samples: impl IntoIterator<Item = Result<ImuSample, E>>,
        mut observe: impl FnMut(&Estimator, &NavSample) -> Result<(), E>,
    ) -> Result<PassEstimate, E> {
        let mut compensator = self.compensator();
        let mut navigator = self.navigator();
        let mut estimator = self.estimator();
        let pass = self.history.len() as u32;
        for sample in samples {
            let nav = navigator.process(&compensator.process(&sample?)).map_err(|error| CalibrationError::Alignment { pass, error })?;
            estimator.process(&nav).map_err(CalibrationError::from)?;
            observe(&estimator, &nav)?;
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
