//! Run configuration from TOML: the site, the base and its swing, the scheme, the
//! preset errors and noise of a simulated IMU, and the navigation, filter and
//! calibration settings. Unknown keys, wrong types and out-of-range values are
//! rejected with the file, the field and the reason.
//!
//! ```
//! use sinscal::config::Config;
//! let config = Config::from_toml_str(r#"
//!     scheme = "schemes/paper.toml"
//!     [site]
//!     latitude_deg = 34.0
//! "#, std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/inline.toml"))).unwrap();
//! assert_eq!(config.calibration.passes, sinscal::calibration::passes::Passes::Auto);
//! assert!(Config::from_toml_str("colour = 1", std::path::Path::new("x.toml")).unwrap_err().to_string().contains("colour"));
//! ```

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::calibration::feedback::Feedback;
use crate::calibration::passes::{Passes, MAX_FIXED_PASSES};
use crate::calibration::precalibration::Precalibration;
use crate::calibration::Calibration;
use crate::filter::{BiasInstability, ExtensionTuning, FilterTuning};
use crate::maths::attitude::Euler;
use crate::maths::earth::{normal_gravity_m_s2, Earth, Gravity, GravitySource, MAX_GRAVITY_ANOMALY_M_S2};
use crate::maths::units::{ARCSEC, DEG, DEG_PER_SQRT_H, MICRO_G, MICRO_G_PER_SQRT_HZ, MICRO_S2_PER_M, PPM};
use crate::model::errors::ParameterSet;
use crate::model::geometry::ImuGeometry;
use crate::motion::scheme::{Scheme, SchemeError, Timeline};
use crate::motion::trajectory::{Oscillation, Swing, Trajectory};
use crate::motion::transient::TurnOnTransient;
use crate::navigation::alignment::AlignmentMethod;
use crate::stages::estimator::{EstimatorSettings, FilterModel};
use crate::stages::navigator::NavigatorSettings;

pub mod builders;
mod builtin;
mod validation;
pub mod widening;
mod words;

use builtin::builtin_text;
pub use builtin::{builtin_file, builtin_files, load_scheme, ConfigOrigin};
use validation::Checker;
use words::config_words;

/// One millimetre, m.
const MM: f64 = 1e-3;
/// One microsecond, s.
const MICROSECOND: f64 = 1e-6;

/// The shortest filter bias correlation time, in measurement intervals.
pub const MIN_CORRELATION_MEASUREMENT_INTERVALS: f64 = 10.0;

/// Filter process noise used when neither the config nor the IMU model gives any:
/// a floor that keeps the covariance well conditioned on noise-free data.
pub const FILTER_ARW_FLOOR_DEG_PER_SQRT_H: f64 = 1e-4;
/// See [`FILTER_ARW_FLOOR_DEG_PER_SQRT_H`].
pub const FILTER_VRW_FLOOR_UG_PER_SQRT_HZ: f64 = 1.0;
/// Shortest swing period accepted, s: a swing base (a ship, a motion table) moves at a
/// few tenths of a hertz; 2 Hz is already beyond any, and faster is vibration, which the
/// small-angle swing model is not.
pub const MIN_SWING_PERIOD_S: f64 = 0.5;
/// Fewest samples per swing period: below it the coning and sculling corrections, which
/// assume the motion is smooth over a sample, no longer hold.
pub const MIN_SAMPLES_PER_SWING_PERIOD: f64 = 20.0;
/// Most samples one pass of a simulated scheme may have (scheme duration x sample rate):
/// 1e9, about 11.6 days at 1 kHz and some 15 minutes of computing per pass. The samples are
/// streamed, never held, so the limit bounds run time, not memory; it is checked when the
/// config is loaded and again when a simulator is made (an override may change the rate).
pub const MAX_SAMPLES_PER_PASS: u64 = 1_000_000_000;

/// A config that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read config: {cause}")]
    Read { path: PathBuf, cause: std::io::Error },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: field `{field}` = {value}: {reason}")]
    Range { path: PathBuf, field: String, value: String, reason: String },
    #[error("{path}: scheme: {cause}")]
    Scheme { path: PathBuf, cause: SchemeError },
}

/// Where the IMU is.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Site {
    pub latitude_deg: f64,
    #[serde(default)]
    pub height_m: f64,
    /// The site's measured gravity, m/s^2 (a gravimeter survey or a gravity model of the
    /// site); absent: WGS-84 normal gravity, and every Ka then carries the anomaly as dg/g.
    #[serde(default)]
    pub gravity_m_s2: Option<f64>,
    /// Simulated truth only: the simulated site's gravity is normal gravity plus this
    /// anomaly, ug. Navigation never sees it; it uses `gravity_m_s2` (or normal gravity).
    #[serde(default)]
    pub gravity_anomaly_ug: f64,
    /// The site's deflection of the vertical, north component xi, arcsec (the plumb-line
    /// zenith north of the ellipsoid normal; from a gravity model or astro-geodesy).
    /// Navigation levels on the plumb line, so it runs the Earth rate at the astronomic
    /// latitude `L + xi`; the east component eta only turns the aligned heading (Laplace)
    /// and is not needed.
    #[serde(default)]
    pub deflection_north_arcsec: f64,
    /// Simulated truth only: the simulated site's deflection of the vertical, arcsec,
    /// `[north (xi), east (eta)]`. Navigation never sees it.
    #[serde(default)]
    pub simulated_deflection_arcsec: [f64; 2],
}

/// Largest simulated deflection of the vertical accepted, arcsec (observed ones reach
/// about one arcminute in mountains).
pub const MAX_DEFLECTION_ARCSEC: f64 = 300.0;

/// Initial attitude of the base (SPEC Euler convention), deg.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseAttitude {
    pub heading_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
}

/// One Euler angle's swing, `A sin(2 pi t / T + phase)`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OscillationConfig {
    pub amplitude_deg: f64,
    pub period_s: f64,
    #[serde(default)]
    pub phase_deg: f64,
}

/// Base swing; an absent angle does not swing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwingConfig {
    pub heading: Option<OscillationConfig>,
    pub pitch: Option<OscillationConfig>,
    pub roll: Option<OscillationConfig>,
}

/// Sensor noise of the simulated IMU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    pub arw_deg_per_sqrt_h: f64,
    pub vrw_ug_per_sqrt_hz: f64,
    pub gyro_quantum_arcsec: f64,
    pub accel_quantum_m_per_s: f64,
    pub gyro_bias_instability_deg_per_h: f64,
    pub accel_bias_instability_ug: f64,
    pub bias_correlation_time_s: f64,
}

/// A turn-on transient of the simulated IMU's biases ([`crate::motion::transient`]): above the
/// settled values of `[errors]`, decaying as `exp(-t / time_constant_s)` from the start of
/// the scheme. Absent: constant biases.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransientConfig {
    /// Gyro bias above the settled value at turn-on, deg/h.
    pub gyro_bias_deg_per_h: [f64; 3],
    /// Accelerometer bias above the settled value at turn-on, ug.
    pub accel_bias_ug: [f64; 3],
    /// Time constant of the decay, s (required when either bias is non-zero).
    pub time_constant_s: f64,
}

/// The simulated IMU's temperature over the run, a warm-up ([`crate::motion::temperature`]):
/// from `start_c` at turn-on towards `settled_c` with time constant `time_constant_s`. Absent:
/// the samples carry no temperature. With `[errors.thermal]` the errors follow it.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemperatureConfig {
    pub start_c: f64,
    pub settled_c: f64,
    pub time_constant_s: f64,
}

/// Largest turn-on transient the config accepts: gyro deg/h, accelerometer ug (beyond the
/// model limits of a constant bias the first-order filter does not hold either).
const MAX_TRANSIENT_GYRO_DEG_PER_H: f64 = 100.0;
const MAX_TRANSIENT_ACCEL_UG: f64 = 10_000.0;

/// Where the simulated IMU's accelerometers sit and when they sample (docs/src/formats.md, the
/// extended model's effects). Absent: the paper's ideal IMU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeometryConfig {
    /// Positions of accelerometers x and y relative to accelerometer z, body axes, m.
    pub inner_lever_arm_m: InnerLeverArmConfig,
    /// Accelerometer samples late relative to the gyros (negative: ahead), s.
    pub accel_delay_s: f64,
    /// Reference point (accelerometer z) relative to the centre the table and base rotate about, body axes, m.
    pub rotation_centre_offset_m: [f64; 3],
}

/// `inner_lever_arm_m = { x = [..], y = [..] }`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InnerLeverArmConfig {
    pub x: [f64; 3],
    pub y: [f64; 3],
}

/// Largest lever arm or rotation-centre offset accepted, m: an IMU is not bigger than this.
pub const MAX_LEVER_ARM_M: f64 = 1.0;
/// Largest accelerometer delay accepted, s.
pub const MAX_ACCEL_DELAY_S: f64 = 0.1;

/// Navigation settings.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavigationConfig {
    pub alignment: AlignmentMethod,
    /// Alignment window; default: the scheme's initial dwell.
    pub align_seconds: Option<f64>,
}

impl Default for NavigationConfig {
    fn default() -> Self {
        NavigationConfig { alignment: AlignmentMethod::Inertial, align_seconds: None }
    }
}

/// Initial 1-sigma of the filter states, in report units.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialSigmaConfig {
    pub attitude_deg: [f64; 3],
    pub velocity_m_per_s: f64,
    pub gyro_bias_deg_per_h: f64,
    pub accel_bias_ug: f64,
    pub gyro_scale_ppm: f64,
    pub gyro_misalignment_arcsec: f64,
    pub accel_scale_ppm: f64,
    pub accel_misalignment_arcsec: f64,
    pub accel_quadratic_micro_s2_per_m: f64,
    /// Extended model: inner lever arms, each component, mm.
    pub inner_lever_arm_mm: f64,
    /// Extended model: accelerometer delay, us.
    pub accel_delay_us: f64,
    /// Extended model: rotation-centre offset, each component, mm.
    pub rotation_centre_offset_mm: f64,
}

impl Default for InitialSigmaConfig {
    fn default() -> Self {
        InitialSigmaConfig {
            attitude_deg: [0.5, 0.5, 1.0],
            velocity_m_per_s: 0.01,
            gyro_bias_deg_per_h: 0.1,
            accel_bias_ug: 500.0,
            gyro_scale_ppm: 500.0,
            gyro_misalignment_arcsec: 200.0,
            accel_scale_ppm: 500.0,
            accel_misalignment_arcsec: 200.0,
            accel_quadratic_micro_s2_per_m: 100.0,
            inner_lever_arm_mm: 100.0,
            accel_delay_us: 2000.0,
            rotation_centre_offset_mm: 200.0,
        }
    }
}

/// The filter's error model (`[filter] model`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelName {
    /// The paper's 33 states.
    #[default]
    Paper,
    /// The 33 plus inner lever arms, accelerometer delay and rotation-centre offset.
    Extended,
}

config_words!(ModelName { Paper => "paper", Extended => "extended" });

/// Filter tuning.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    pub measurement_interval_samples: u32,
    pub measurement_sigma_m_per_s: f64,
    pub measure_while_rotating: bool,
    pub rotation_threshold_deg_per_s: f64,
    /// Process noise assumed; default: the IMU's noise, or a floor if it has none.
    pub arw_deg_per_sqrt_h: Option<f64>,
    pub vrw_ug_per_sqrt_hz: Option<f64>,
    pub initial_sigma: InitialSigmaConfig,
    /// `"paper"` (the 33 states) or `"extended"`.
    pub model: ModelName,
    /// Bias instability the filter models with Gauss-Markov states (stationary 1-sigma),
    /// deg/h; absent: constant biases only. Needs `bias_correlation_time_s`.
    pub gyro_bias_instability_deg_per_h: Option<f64>,
    /// Accelerometer bias instability (stationary 1-sigma), ug.
    pub accel_bias_instability_ug: Option<f64>,
    /// Correlation time of the bias instability, s.
    pub bias_correlation_time_s: Option<f64>,
    /// The gyros' pulse weight (angle quantum), arcsec; 0: not quantized. Sets the window
    /// of the extended model's rate estimate ([`crate::stages::rate::half_window_for_quantum`]).
    pub gyro_quantum_arcsec: f64,
    /// The temperature the 24 are estimated at with `thermal`, deg C.
    pub reference_temperature_c: f64,
    /// Estimate how the biases and scale factors change per C (twelve thermal states,
    /// [`crate::model::thermal`]); needs data that carry the IMU's temperature.
    pub thermal: bool,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            measurement_interval_samples: 10,
            measurement_sigma_m_per_s: 1e-5,
            measure_while_rotating: true,
            rotation_threshold_deg_per_s: 1.0,
            arw_deg_per_sqrt_h: None,
            vrw_ug_per_sqrt_hz: None,
            initial_sigma: InitialSigmaConfig::default(),
            model: ModelName::Paper,
            gyro_bias_instability_deg_per_h: None,
            accel_bias_instability_ug: None,
            bias_correlation_time_s: None,
            gyro_quantum_arcsec: 0.0,
            reference_temperature_c: crate::model::thermal::DEFAULT_REFERENCE_TEMPERATURE_C,
            thermal: false,
        }
    }
}

/// Calibration loop settings.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationConfig {
    pub passes: Passes,
    /// Closed-loop feedback inside the first pass, at the scheme's dwell ends.
    pub feedback: Feedback,
    /// The coarse gyro-bias pre-calibration from the dwells before the first pass
    /// ([`crate::calibration::precalibration`]).
    pub gyro_bias_precalibration: Precalibration,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig { passes: Passes::Auto, feedback: Feedback::None, gyro_bias_precalibration: Precalibration::Auto }
    }
}

config_words!(Precalibration { Auto => "auto", On => "on", Off => "off" });

config_words!(Feedback { None => "none", Parameters => "parameters", Navigation => "navigation" });

fn default_sample_rate() -> f64 {
    100.0
}

/// A whole run configuration.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    #[serde(default)]
    pub name: String,
    /// Scheme file, relative to this config file.
    pub scheme: PathBuf,
    #[serde(default = "default_sample_rate")]
    pub sample_rate_hz: f64,
    #[serde(default)]
    pub seed: u64,
    pub site: Site,
    #[serde(default)]
    pub base: BaseAttitude,
    #[serde(default)]
    pub swing: SwingConfig,
    /// Preset errors of the simulated IMU (absent: a perfect IMU).
    #[serde(default)]
    pub errors: ParameterSet,
    #[serde(default)]
    pub noise: NoiseConfig,
    /// Accelerometer placement and timing of the simulated IMU.
    #[serde(default)]
    pub geometry: GeometryConfig,
    /// The simulated IMU's turn-on transient (absent: none).
    #[serde(default)]
    pub transient: TransientConfig,
    /// The simulated IMU's temperature (absent: none recorded).
    #[serde(default)]
    pub temperature: Option<TemperatureConfig>,
    #[serde(default)]
    pub navigation: NavigationConfig,
    #[serde(default)]
    pub filter: FilterConfig,
    #[serde(default)]
    pub calibration: CalibrationConfig,
    /// The file this came from (set on load).
    #[serde(skip)]
    pub path: PathBuf,
    /// The loaded scheme (set on load).
    #[serde(skip)]
    pub scheme_data: Option<Scheme>,
    /// Whether the scheme was the file next to this config or, not found there, the shipped
    /// scheme of that name (set on load).
    #[serde(skip)]
    pub scheme_origin: ConfigOrigin,
    /// The recording replayed has a temperature for every sample (set by the replay): the
    /// filter carries thermal states, as with a simulated `[temperature]`.
    #[serde(skip)]
    pub recorded_temperature: bool,
    /// A gravity given outside the file (command line, recording header); it takes the
    /// place of `[site] gravity_m_s2`. Set with [`Config::set_gravity`].
    #[serde(skip)]
    pub gravity_given: Option<(f64, GravitySource)>,
}

impl Config {
    /// Load and validate a config file (and the scheme it names).
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_path_buf(), cause: source })?;
        Self::from_toml_str(&text, path)
    }

    /// Load `path` if it exists; otherwise, when it names a shipped config (`config/swing.toml`,
    /// or just `swing`), the compiled-in copy of it and of its scheme, so the shipped cases run
    /// from any working directory. The origin says which was used.
    ///
    /// ```
    /// use sinscal::config::{Config, ConfigOrigin};
    /// let (config, origin) = Config::load(std::path::Path::new("swing")).unwrap();
    /// assert_eq!((config.name.as_str(), origin), ("paper-swing", ConfigOrigin::Builtin));
    /// assert!(Config::load(std::path::Path::new("config/no_such_case.toml")).is_err());
    /// ```
    pub fn load(path: &Path) -> Result<(Self, ConfigOrigin), ConfigError> {
        if path.exists() {
            return Ok((Self::from_file(path)?, ConfigOrigin::File));
        }
        match builtin_text(path) {
            Some((name, text)) => Ok((Self::parse(text, Path::new(name), true)?, ConfigOrigin::Builtin)),
            None => Self::from_file(path).map(|config| (config, ConfigOrigin::File)),
        }
    }

    /// Parse and validate TOML text as if read from `path` (the scheme path is relative to it).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, ConfigError> {
        Self::parse(text, path, false)
    }

    fn parse(text: &str, path: &Path, builtin: bool) -> Result<Self, ConfigError> {
        let mut config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        config.path = path.to_path_buf();
        config.validate()?;
        let scheme_path = path.parent().unwrap_or(Path::new(".")).join(&config.scheme);
        let scheme_error = |source| ConfigError::Scheme { path: path.to_path_buf(), cause: source };
        // A compiled-in config names a compiled-in scheme; a file on disk names the file next
        // to it or, when there is none, the shipped scheme of that name.
        let (scheme, origin) = match builtin.then(|| builtin_text(&scheme_path)).flatten() {
            Some((name, text)) => (Scheme::from_toml_str(text, name).map_err(scheme_error)?, ConfigOrigin::Builtin),
            None => load_scheme(&scheme_path, &config.scheme).map_err(scheme_error)?,
        };
        config.scheme_data = Some(scheme);
        config.scheme_origin = origin;
        let align = config.navigation.align_seconds.unwrap_or(0.0);
        Checker { path }.check("navigation.align_seconds", align, align <= config.timeline()?.duration_s(), "longer than the scheme")?;
        config.samples_per_pass()?;
        Ok(config)
    }

    /// WGS-84 normal gravity at the site, m/s^2.
    pub fn normal_gravity_m_s2(&self) -> f64 {
        normal_gravity_m_s2(self.site.latitude_deg * DEG, self.site.height_m)
    }

    /// Use `gravity_m_s2` from `source` (the command line, a recording's header) in place of
    /// the config's; checked against normal gravity at the site as it is now, so set the
    /// site first.
    pub fn set_gravity(&mut self, gravity_m_s2: f64, source: GravitySource) -> Result<(), ConfigError> {
        self.check_gravity(&format!("gravity ({source})"), gravity_m_s2)?;
        self.gravity_given = Some((gravity_m_s2, source));
        Ok(())
    }

    /// The gravity navigation uses and where it came from: a given one (command line,
    /// recording header), else `[site] gravity_m_s2`, else WGS-84 normal gravity. Never the
    /// simulator's true gravity (`gravity_anomaly_ug`).
    pub fn gravity(&self) -> Gravity {
        let normal_m_s2 = self.normal_gravity_m_s2();
        let (m_s2, source) = self.gravity_given.unwrap_or(match self.site.gravity_m_s2 {
            Some(gravity) => (gravity, GravitySource::Config),
            None => (normal_m_s2, GravitySource::NormalFormula),
        });
        Gravity { m_s2, source, normal_m_s2 }
    }
}
