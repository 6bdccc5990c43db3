//! The calibration a config describes: the config builds the domain's objects (the multi-pass
//! calibration, its pre-calibration plan, the scheme's observability plan) and checks the
//! prior against the small-angle limit; the domain never reads the config.

use crate::calibration::feedback::Feedback;
use crate::calibration::plan::{observability_ratios, prior_parameter_sigma, state_sigma_to_parameters, SchemePlan};
use crate::calibration::precalibration::{Precalibration, PrecalibrationError, PrecalibrationPlan};
use crate::calibration::{Calibration, CalibrationError, MAX_ALIGNMENT_HEADING_ERROR_DEG};
use crate::config::{Config, ConfigError};
use crate::filter::ThermalTuning;
use crate::maths::earth::{GravitySource, EARTH_RATE_RAD_PER_S};
use crate::maths::units::{DEG, DEG_PER_H};
use crate::model::errors::SensorErrors;
use crate::model::thermal::{ThermalModel, MAX_THERMAL_ALIGNMENT_S};
use crate::motion::simulator::{ImuSimulator, NoiseModel};
use crate::motion::temperature::WarmUp;
use crate::navigation::alignment::AlignmentError;
use crate::recording::{RecordingMetadata, SINSCAL_BODY_AXES};
use crate::stages::compensator::Compensator;
use crate::stages::estimator::{Estimator, EstimatorError};
use crate::stages::navigator::Navigator;

use super::*;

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

/// The domain objects of a config's sections.
impl Config {
    /// The filter's bias instability, SI; `None` when not configured.
    pub fn bias_instability(&self) -> Option<BiasInstability> {
        let f = &self.filter;
        Some(BiasInstability {
            gyro_sigma_rad_per_s: f.gyro_bias_instability_deg_per_h.unwrap_or(0.0) * DEG_PER_H,
            accel_sigma_m_per_s2: f.accel_bias_instability_ug.unwrap_or(0.0) * MICRO_G,
            correlation_time_s: f.bias_correlation_time_s?,
        })
    }

    /// The Earth model navigation runs on at the site, with the gravity of [`Config::gravity`]
    /// and the Earth rate of the plumb-line frame (`[site] deflection_north_arcsec`).
    pub fn earth(&self) -> Earth {
        Earth::at(self.site.latitude_deg * DEG, self.site.height_m).with_gravity(self.gravity().m_s2).with_deflection_north(self.site.deflection_north_arcsec * ARCSEC)
    }

    /// The simulated site's true gravity, `-g^n` in ENU (what a body at rest feels as
    /// specific force): normal gravity plus the anomaly, along the plumb line, which a
    /// deflection (xi north, eta east) tilts from the ellipsoid normal:
    /// `f^n = g (sin eta, sin xi cos eta, cos xi cos eta)`.
    fn true_rest_force_n(&self) -> nalgebra::Vector3<f64> {
        let g = self.normal_gravity_m_s2() + self.site.gravity_anomaly_ug * MICRO_G;
        let [xi, eta] = self.site.simulated_deflection_arcsec.map(|a| a * ARCSEC);
        g * nalgebra::Vector3::new(eta.sin(), xi.sin() * eta.cos(), xi.cos() * eta.cos())
    }

    /// The scheme's timeline.
    pub fn timeline(&self) -> Result<Timeline, ConfigError> {
        let scheme = self.scheme_data.as_ref().ok_or_else(|| ConfigError::Parse { path: self.path.clone(), message: "scheme not loaded".into() })?;
        scheme.timeline().map_err(|source| ConfigError::Scheme { path: self.path.clone(), cause: source })
    }

    /// The true motion of a simulated run.
    pub fn trajectory(&self) -> Result<Trajectory, ConfigError> {
        let oscillation = |o: Option<OscillationConfig>| {
            o.map_or(Oscillation::default(), |o| Oscillation { amplitude_rad: o.amplitude_deg * DEG, period_s: o.period_s, phase_rad: o.phase_deg * DEG })
        };
        Ok(Trajectory {
            timeline: self.timeline()?,
            base_attitude: Euler { heading_rad: self.base.heading_deg * DEG, pitch_rad: self.base.pitch_deg * DEG, roll_rad: self.base.roll_deg * DEG },
            swing: Swing { heading: oscillation(self.swing.heading), pitch: oscillation(self.swing.pitch), roll: oscillation(self.swing.roll) },
            earth: Earth::at(self.site.latitude_deg * DEG, self.site.height_m),
            rest_force_n: self.true_rest_force_n(),
        })
    }

    /// The preset errors of the simulated IMU, SI.
    pub fn sensor_errors(&self) -> SensorErrors {
        SensorErrors::from_parameters(&self.errors)
    }

    /// The simulated IMU's noise, SI.
    pub fn noise_model(&self) -> NoiseModel {
        let n = &self.noise;
        NoiseModel {
            arw_rad_per_sqrt_s: n.arw_deg_per_sqrt_h * DEG_PER_SQRT_H,
            vrw_m_per_s_per_sqrt_s: n.vrw_ug_per_sqrt_hz * MICRO_G_PER_SQRT_HZ,
            gyro_quantum_rad: n.gyro_quantum_arcsec * ARCSEC,
            accel_quantum_m_per_s: n.accel_quantum_m_per_s,
            gyro_bias_instability_rad_per_s: n.gyro_bias_instability_deg_per_h * DEG_PER_H,
            accel_bias_instability_m_per_s2: n.accel_bias_instability_ug * MICRO_G,
            bias_correlation_time_s: n.bias_correlation_time_s,
        }
    }

    /// The navigator's settings.
    pub fn navigator_settings(&self) -> Result<NavigatorSettings, ConfigError> {
        let align_seconds = match self.navigation.align_seconds {
            Some(seconds) => seconds,
            None if self.filter.thermal && self.has_temperature() => self.timeline()?.initial_dwell_s().min(MAX_THERMAL_ALIGNMENT_S),
            None => self.timeline()?.initial_dwell_s(),
        };
        Checker { path: &self.path }.positive("navigation.align_seconds (default: the scheme's initial dwell, at most 300 s with thermal states)", align_seconds)?;
        Ok(NavigatorSettings { earth: self.earth(), alignment: self.navigation.alignment, align_seconds })
    }

    /// The estimator's settings.
    pub fn estimator_settings(&self) -> EstimatorSettings {
        let f = &self.filter;
        let s = &f.initial_sigma;
        let arw = f.arw_deg_per_sqrt_h.unwrap_or(if self.noise.arw_deg_per_sqrt_h > 0.0 { self.noise.arw_deg_per_sqrt_h } else { FILTER_ARW_FLOOR_DEG_PER_SQRT_H });
        let vrw = f.vrw_ug_per_sqrt_hz.unwrap_or(if self.noise.vrw_ug_per_sqrt_hz > 0.0 { self.noise.vrw_ug_per_sqrt_hz } else { FILTER_VRW_FLOOR_UG_PER_SQRT_HZ });
        let tuning = FilterTuning {
            attitude_sigma_rad: s.attitude_deg.map(|a| a * DEG),
            velocity_sigma_m_per_s: s.velocity_m_per_s,
            gyro_bias_sigma_rad_per_s: s.gyro_bias_deg_per_h * DEG_PER_H,
            accel_bias_sigma_m_per_s2: s.accel_bias_ug * MICRO_G,
            gyro_scale_sigma: s.gyro_scale_ppm * PPM,
            gyro_misalignment_sigma_rad: s.gyro_misalignment_arcsec * ARCSEC,
            accel_scale_sigma: s.accel_scale_ppm * PPM,
            accel_misalignment_sigma_rad: s.accel_misalignment_arcsec * ARCSEC,
            accel_quadratic_sigma_s2_per_m: s.accel_quadratic_micro_s2_per_m * MICRO_S2_PER_M,
            arw_rad_per_sqrt_s: arw * DEG_PER_SQRT_H,
            vrw_m_per_s_per_sqrt_s: vrw * MICRO_G_PER_SQRT_HZ,
            measurement_sigma_m_per_s: f.measurement_sigma_m_per_s,
        };
        EstimatorSettings {
            earth: self.earth(),
            tuning,
            measurement_interval_samples: f.measurement_interval_samples,
            measure_while_rotating: f.measure_while_rotating,
            rotation_threshold_rad_per_s: f.rotation_threshold_deg_per_s * DEG,
            model: match f.model {
                ModelName::Paper => FilterModel::Paper,
                ModelName::Extended => FilterModel::Extended(ExtensionTuning {
                    inner_lever_arm_sigma_m: s.inner_lever_arm_mm * MM,
                    accel_delay_sigma_s: s.accel_delay_us * MICROSECOND,
                    rotation_centre_offset_sigma_m: s.rotation_centre_offset_mm * MM,
                }),
            },
            bias_instability: self.bias_instability(),
            thermal: (f.thermal && self.has_temperature()).then(|| ThermalTuning::from_prior(f.reference_temperature_c, &tuning)),
            rate_half_window_samples: crate::stages::rate::half_window_for_quantum(
                f.gyro_quantum_arcsec * ARCSEC,
                1.0 / self.sample_rate_hz,
                f.measurement_sigma_m_per_s,
            ),
        }
    }

    /// The simulated IMU's accelerometer placement and timing, SI.
    pub fn geometry(&self) -> ImuGeometry {
        let g = &self.geometry;
        ImuGeometry {
            inner_lever_arm_x_m: g.inner_lever_arm_m.x.into(),
            inner_lever_arm_y_m: g.inner_lever_arm_m.y.into(),
            accel_delay_s: g.accel_delay_s,
            rotation_centre_offset_m: g.rotation_centre_offset_m.into(),
        }
    }

    /// Samples in one pass of the simulated scheme (its duration x the sample rate), refused
    /// beyond [`MAX_SAMPLES_PER_PASS`].
    pub fn samples_per_pass(&self) -> Result<u64, ConfigError> {
        let duration_s = self.timeline()?.duration_s();
        let samples = duration_s * self.sample_rate_hz;
        let reason = format!("the scheme's {duration_s} s at {} Hz: more than MAX_SAMPLES_PER_PASS = {MAX_SAMPLES_PER_PASS} samples per pass", self.sample_rate_hz);
        Checker { path: &self.path }.check("scheme duration x sample_rate_hz (samples per pass)", samples, samples <= MAX_SAMPLES_PER_PASS as f64, &reason)?;
        Ok(samples as u64)
    }

    /// The simulated IMU of this config.
    pub fn simulator(&self) -> Result<ImuSimulator, ConfigError> {
        self.samples_per_pass()?;
        let simulator = ImuSimulator::new(self.trajectory()?, self.sensor_errors(), self.noise_model(), self.sample_rate_hz, self.seed);
        let simulator = simulator.with_geometry(self.geometry()).with_transient(self.transient());
        Ok(match self.temperature {
            Some(t) => simulator.with_temperature(WarmUp { start_c: t.start_c, settled_c: t.settled_c, time_constant_s: t.time_constant_s }, self.true_thermal()),
            None => simulator,
        })
    }

    /// Whether the data carry the IMU's temperature: a simulated `[temperature]`, or a
    /// recording with one ([`Config::recorded_temperature`]).
    pub fn has_temperature(&self) -> bool {
        self.temperature.is_some() || self.recorded_temperature
    }

    /// How the simulated IMU's errors change with temperature (`[errors.thermal]`), checked on load.
    pub fn true_thermal(&self) -> Option<ThermalModel> {
        self.errors.thermal.and_then(|t| t.to_model().ok())
    }

    /// The simulated IMU's turn-on transient, SI.
    pub fn transient(&self) -> TurnOnTransient {
        let t = &self.transient;
        TurnOnTransient {
            gyro_bias_rad_per_s: nalgebra::Vector3::from(t.gyro_bias_deg_per_h) * DEG_PER_H,
            accel_bias_m_per_s2: nalgebra::Vector3::from(t.accel_bias_ug) * MICRO_G,
            time_constant_s: t.time_constant_s,
        }
    }
}

impl RecordingMetadata {
    /// The metadata of body-frame samples taken with `config`'s sample rate at its site.
    pub fn for_config(config: &Config, source: String) -> Self {
        RecordingMetadata {
            sample_rate_hz: config.sample_rate_hz,
            latitude_deg: Some(config.site.latitude_deg),
            height_m: Some(config.site.height_m),
            // The gravity the site is said to have, never the simulator's truth; only the
            // normal formula says nothing about the site.
            gravity_m_s2: Some(config.gravity()).filter(|g| g.source != GravitySource::NormalFormula).map(|g| g.m_s2),
            axes: SINSCAL_BODY_AXES.to_string(),
            source,
            // A simulated warm-up gives every sample its temperature.
            has_temperature: config.temperature.is_some(),
        }
    }
}
