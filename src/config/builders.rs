//! The calibration a config describes: the config builds the domain's objects (the multi-pass
//! calibration, its pre-calibration plan, the scheme's observability plan) and checks the
//! prior against the small-angle limit; the domain never reads the config.

use crate::alignment::AlignmentError;
use crate::calibration::feedback::Feedback;
use crate::calibration::plan::{observability_ratios, prior_parameter_sigma, state_sigma_to_parameters, SchemePlan};
use crate::calibration::precalibration::{Precalibration, PrecalibrationError, PrecalibrationPlan};
use crate::calibration::{Calibration, CalibrationError, MAX_ALIGNMENT_HEADING_ERROR_DEG};
use crate::compensator::Compensator;
use crate::config::{Config, ConfigError};
use crate::earth::EARTH_RATE_RAD_PER_S;
use crate::errors::SensorErrors;
use crate::estimator::{Estimator, EstimatorError};
use crate::navigator::Navigator;
use crate::simulator::{ImuSimulator, NoiseModel};
use crate::units::{DEG, DEG_PER_H};

/// `atan(b / (W cos L))`, deg: the heading error a gyro bias `b` (deg/h) gives a
/// gyrocompassing alignment at the config's latitude.
fn alignment_heading_error_deg(config: &Config, bias_deg_per_h: f64) -> f64 {
    let horizontal_earth_rate_deg_per_h = EARTH_RATE_RAD_PER_S * (config.site.latitude_deg * DEG).cos() / DEG_PER_H;
    (bias_deg_per_h / horizontal_earth_rate_deg_per_h).atan() / DEG
}

impl Calibration {
    /// The calibration a config describes.
    pub fn from_config(config: &Config) -> Result<Self, ConfigError> {
        let mut calibration = Self::new(config.navigator_settings()?, config.estimator_settings(), config.calibration.passes);
        if Self::precalibrates(config) {
            calibration = calibration.with_precalibration(Self::precalibration_plan(config)?);
        }
        Ok(match config.calibration.feedback {
            Feedback::None => calibration,
            feedback => calibration.with_feedback(feedback, config.timeline()?.dwell_boundaries_s()),
        })
    }

    /// Refuses a gyro-bias prior beyond [`MAX_ALIGNMENT_HEADING_ERROR_DEG`] of alignment heading
    /// error at the config's latitude, saying why and what would work. With the gyro-bias
    /// pre-calibration ([`Self::precalibrates`]) the residual bias it predicts for the scheme
    /// counts instead of the prior (that run must also close the loop in its first pass:
    /// [`Config::check_precalibration_feedback`]).
    pub fn check_small_angle(config: &Config) -> Result<(), CalibrationError> {
        let horizontal_earth_rate_deg_per_h = EARTH_RATE_RAD_PER_S * (config.site.latitude_deg * DEG).cos() / DEG_PER_H;
        let max_deg_per_h = horizontal_earth_rate_deg_per_h * (MAX_ALIGNMENT_HEADING_ERROR_DEG * DEG).tan();
        let sigma_deg_per_h = config.filter.initial_sigma.gyro_bias_deg_per_h;
        if Self::precalibrates(config) {
            let plan = Self::precalibration_plan(config).map_err(|_| PrecalibrationError::Unobservable)?;
            let residual_deg_per_h = plan.predicted_bias_sigma_rad_per_s().ok_or(PrecalibrationError::Unobservable)? / DEG_PER_H;
            let heading_deg = alignment_heading_error_deg(config, residual_deg_per_h);
            if heading_deg.is_nan() || heading_deg > MAX_ALIGNMENT_HEADING_ERROR_DEG {
                return Err(CalibrationError::BeyondPrecalibration { sigma_deg_per_h, residual_deg_per_h, heading_deg, max_deg_per_h });
            }
            return Ok(());
        }
        let heading_deg = alignment_heading_error_deg(config, sigma_deg_per_h);
        if heading_deg.is_nan() || heading_deg > MAX_ALIGNMENT_HEADING_ERROR_DEG {
            return Err(CalibrationError::BeyondSmallAngle { sigma_deg_per_h, heading_deg, max_deg_per_h });
        }
        Ok(())
    }

    /// Whether a config runs the gyro-bias pre-calibration: "auto" when its gyro-bias prior
    /// turns the first alignment's heading past [`MAX_ALIGNMENT_HEADING_ERROR_DEG`].
    pub fn precalibrates(config: &Config) -> bool {
        match config.calibration.gyro_bias_precalibration {
            Precalibration::On => true,
            Precalibration::Off => false,
            Precalibration::Auto => {
                let heading_deg = alignment_heading_error_deg(config, config.filter.initial_sigma.gyro_bias_deg_per_h);
                heading_deg.is_nan() || heading_deg > MAX_ALIGNMENT_HEADING_ERROR_DEG
            }
        }
    }

    /// The pre-calibration plan of a config (its scheme's dwells, site, noise and prior).
    pub fn precalibration_plan(config: &Config) -> Result<PrecalibrationPlan, ConfigError> {
        let tuning = config.estimator_settings().tuning;
        Ok(PrecalibrationPlan::new(&config.timeline()?, config.earth(), tuning.arw_rad_per_sqrt_s, tuning.gyro_scale_sigma.max(tuning.gyro_misalignment_sigma_rad)))
    }
}

/// A plan that cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("the alignment of the nominal motion failed: {0}")]
    Alignment(#[from] AlignmentError),
    #[error("the filter failed on the nominal motion: {0}")]
    Estimator(#[from] EstimatorError),
}

impl SchemePlan {
    /// The plan of the config's scheme, base, site, rate and filter tuning.
    pub fn for_config(config: &Config) -> Result<Self, PlanError> {
        let perfect = ImuSimulator::new(config.trajectory()?, SensorErrors::zero(), NoiseModel::default(), config.sample_rate_hz, config.seed);
        let estimator_settings = config.estimator_settings();
        let mut compensator = Compensator::new(SensorErrors::zero());
        let mut navigator = Navigator::new(config.navigator_settings()?);
        let mut estimator = Estimator::new(estimator_settings);
        for sample in perfect {
            estimator.process(&navigator.process(&compensator.process(&sample))?)?;
        }
        let pass = estimator.finish();
        let prior_state = prior_parameter_sigma(&estimator_settings.tuning);
        Ok(SchemePlan {
            sigma: state_sigma_to_parameters(&pass.sigma_state),
            prior_sigma: state_sigma_to_parameters(&prior_state),
            observability: observability_ratios(&pass.sigma_state, &prior_state),
            duration_s: config.timeline()?.duration_s(),
        })
    }
}
