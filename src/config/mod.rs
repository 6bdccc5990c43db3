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

use crate::alignment::AlignmentMethod;
use crate::attitude::Euler;
use crate::calibration::feedback::Feedback;
use crate::calibration::passes::{Passes, MAX_FIXED_PASSES};
use crate::calibration::precalibration::Precalibration;
use crate::calibration::Calibration;
use crate::earth::{normal_gravity_m_s2, Earth, Gravity, GravitySource, MAX_GRAVITY_ANOMALY_M_S2};
use crate::errors::{ParameterSet, SensorErrors};
use crate::estimator::{EstimatorSettings, FilterModel};
use crate::filter::{BiasInstability, ExtensionTuning, FilterTuning};
use crate::model::geometry::ImuGeometry;
use crate::navigator::NavigatorSettings;
use crate::scheme::{Scheme, SchemeError, Timeline};
use crate::simulator::{ImuSimulator, NoiseModel};
use crate::trajectory::{Oscillation, Swing, Trajectory};
use crate::transient::TurnOnTransient;
use crate::units::{ARCSEC, DEG, DEG_PER_H, DEG_PER_SQRT_H, MICRO_G, MICRO_G_PER_SQRT_HZ, MICRO_S2_PER_M, PPM};

pub mod builders;
mod builtin;
mod words;

use builtin::builtin_text;
pub use builtin::{builtin_file, builtin_files, load_scheme, ConfigOrigin};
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
/// Largest latitude accepted: the ENU equations divide by cos L.
pub const MAX_LATITUDE_DEG: f64 = 89.0;
/// Shortest swing period accepted, s: a swing base (a ship, a motion table) moves at a
/// few tenths of a hertz; 2 Hz is already beyond any, and faster is vibration, which the
/// small-angle swing model is not.
pub const MIN_SWING_PERIOD_S: f64 = 0.5;
/// Fewest samples per swing period: below it the coning and sculling corrections, which
/// assume the motion is smooth over a sample, no longer hold.
pub const MIN_SAMPLES_PER_SWING_PERIOD: f64 = 20.0;
/// Largest |height| accepted, m: every land site (the Dead Sea shore at -430 m, Everest at
/// 8849 m) and a high-altitude balloon, while a height that is a typo or a unit slip (feet,
/// millimetres) is refused. Within it the linear free-air term of normal gravity leaves out
/// at most 3 g h^2 / a^2 = 3e-4 m/s^2, well inside [`MAX_GRAVITY_ANOMALY_M_S2`].
pub const MAX_HEIGHT_M: f64 = 20_000.0;
/// Why a latitude is refused (the config, recordings and the command line say the same).
pub const LATITUDE_RANGE_REASON: &str = "must be within +-89 deg";
/// Why a height is refused.
pub const HEIGHT_RANGE_REASON: &str = "must be within +-20000 m";

/// The one range check of a site latitude, deg: finite and within [`MAX_LATITUDE_DEG`].
pub fn latitude_in_range(latitude_deg: f64) -> bool {
    latitude_deg.is_finite() && latitude_deg.abs() <= MAX_LATITUDE_DEG
}

/// The one range check of a site height, m: finite and within [`MAX_HEIGHT_M`].
pub fn height_in_range(height_m: f64) -> bool {
    height_m.is_finite() && height_m.abs() <= MAX_HEIGHT_M
}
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

/// A turn-on transient of the simulated IMU's biases ([`crate::transient`]): above the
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

/// Largest turn-on transient the config accepts: gyro deg/h, accelerometer ug (beyond the
/// model limits of a constant bias the first-order filter does not hold either).
const MAX_TRANSIENT_GYRO_DEG_PER_H: f64 = 100.0;
const MAX_TRANSIENT_ACCEL_UG: f64 = 10_000.0;

/// Where the simulated IMU's accelerometers sit and when they sample (SPEC section 8, the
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
    /// of the extended model's rate estimate ([`crate::rate::half_window_for_quantum`]).
    pub gyro_quantum_arcsec: f64,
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
    /// A gravity given outside the file (command line, recording header); it takes the
    /// place of `[site] gravity_m_s2`. Set with [`Config::set_gravity`].
    #[serde(skip)]
    pub gravity_given: Option<(f64, GravitySource)>,
}

/// Checks a value against a range and names the field if it is outside.
struct Checker<'a> {
    path: &'a Path,
}

impl Checker<'_> {
    fn check(&self, field: &str, value: f64, ok: bool, reason: &str) -> Result<(), ConfigError> {
        if value.is_finite() && ok {
            return Ok(());
        }
        Err(ConfigError::Range { path: self.path.to_path_buf(), field: field.to_string(), value: value.to_string(), reason: reason.to_string() })
    }

    fn non_negative(&self, field: &str, value: f64) -> Result<(), ConfigError> {
        self.check(field, value, value >= 0.0, "must be a finite number >= 0")
    }

    fn positive(&self, field: &str, value: f64) -> Result<(), ConfigError> {
        self.check(field, value, value > 0.0, "must be a finite number > 0")
    }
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

    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker { path: &self.path };
        let latitude = self.site.latitude_deg;
        c.check("site.latitude_deg", latitude, latitude_in_range(latitude), LATITUDE_RANGE_REASON)?;
        c.check("site.height_m", self.site.height_m, height_in_range(self.site.height_m), HEIGHT_RANGE_REASON)?;
        if let Some(gravity) = self.site.gravity_m_s2 {
            self.check_gravity("site.gravity_m_s2", gravity)?;
        }
        let anomaly = self.site.gravity_anomaly_ug;
        c.check("site.gravity_anomaly_ug", anomaly, anomaly.abs() * MICRO_G <= MAX_GRAVITY_ANOMALY_M_S2, "must be within +-1000 mGal (1020 ug)")?;
        let deflections = [
            ("site.deflection_north_arcsec", self.site.deflection_north_arcsec),
            ("site.simulated_deflection_arcsec[0]", self.site.simulated_deflection_arcsec[0]),
            ("site.simulated_deflection_arcsec[1]", self.site.simulated_deflection_arcsec[1]),
        ];
        for (field, value) in deflections {
            c.check(field, value, value.abs() <= MAX_DEFLECTION_ARCSEC, "must be within +-300 arcsec")?;
        }
        c.check("sample_rate_hz", self.sample_rate_hz, (1.0..=100_000.0).contains(&self.sample_rate_hz), "must be in [1, 100000] Hz")?;
        c.check("base.pitch_deg", self.base.pitch_deg, self.base.pitch_deg.abs() < 80.0, "must be within +-80 deg")?;
        c.non_negative("base.heading_deg", self.base.heading_deg.abs())?;
        c.non_negative("base.roll_deg", self.base.roll_deg.abs())?;
        for (name, oscillation) in [("heading", self.swing.heading), ("pitch", self.swing.pitch), ("roll", self.swing.roll)] {
            if let Some(o) = oscillation {
                c.check(&format!("swing.{name}.amplitude_deg"), o.amplitude_deg, o.amplitude_deg.abs() <= 30.0, "must be within +-30 deg")?;
                let shortest = MIN_SWING_PERIOD_S.max(MIN_SAMPLES_PER_SWING_PERIOD / self.sample_rate_hz);
                c.check(
                    &format!("swing.{name}.period_s"),
                    o.period_s,
                    o.period_s >= shortest,
                    &format!(
                        "must be at least {shortest} s (a swing base moves at most at {} Hz, and a period needs {MIN_SAMPLES_PER_SWING_PERIOD} samples)",
                        1.0 / MIN_SWING_PERIOD_S
                    ),
                )?;
                c.non_negative(&format!("swing.{name}.phase_deg"), o.phase_deg.abs())?;
            }
        }
        if let Some((name, unit, value, limit)) = self.errors.out_of_bounds() {
            c.check(&format!("errors ({name}, {unit})"), value, false, &format!("must be a finite number below {limit:e} in magnitude"))?;
        }
        if let Some((name, unit, value, limit)) = self.errors.beyond_model_limits() {
            c.check(
                &format!("errors ({name}, {unit})"),
                value,
                false,
                &format!("must be within +-{limit} {unit}: beyond it the linear error model does not hold (see errors::model_limit)"),
            )?;
        }
        let n = &self.noise;
        let noise_fields = [
            ("noise.arw_deg_per_sqrt_h", n.arw_deg_per_sqrt_h),
            ("noise.vrw_ug_per_sqrt_hz", n.vrw_ug_per_sqrt_hz),
            ("noise.gyro_quantum_arcsec", n.gyro_quantum_arcsec),
            ("noise.accel_quantum_m_per_s", n.accel_quantum_m_per_s),
            ("noise.gyro_bias_instability_deg_per_h", n.gyro_bias_instability_deg_per_h),
            ("noise.accel_bias_instability_ug", n.accel_bias_instability_ug),
            ("noise.bias_correlation_time_s", n.bias_correlation_time_s),
        ];
        for (field, value) in noise_fields {
            c.non_negative(field, value)?;
        }
        let g = &self.geometry;
        let lengths = [
            ("geometry.inner_lever_arm_m.x", g.inner_lever_arm_m.x),
            ("geometry.inner_lever_arm_m.y", g.inner_lever_arm_m.y),
            ("geometry.rotation_centre_offset_m", g.rotation_centre_offset_m),
        ];
        for (field, vector) in lengths {
            for (axis, value) in vector.iter().enumerate() {
                c.check(&format!("{field}[{axis}]"), *value, value.abs() <= MAX_LEVER_ARM_M, "must be within +-1 m")?;
            }
        }
        let t = &self.transient;
        for axis in 0..3 {
            let (gyro, accel) = (t.gyro_bias_deg_per_h[axis], t.accel_bias_ug[axis]);
            c.check(&format!("transient.gyro_bias_deg_per_h[{axis}]"), gyro, gyro.abs() <= MAX_TRANSIENT_GYRO_DEG_PER_H, "must be within +-100 deg/h")?;
            c.check(&format!("transient.accel_bias_ug[{axis}]"), accel, accel.abs() <= MAX_TRANSIENT_ACCEL_UG, "must be within +-10000 ug")?;
        }
        let any_transient = t.gyro_bias_deg_per_h.iter().chain(&t.accel_bias_ug).any(|v| *v != 0.0);
        c.check(
            "transient.time_constant_s",
            t.time_constant_s,
            if any_transient { t.time_constant_s > 0.0 } else { t.time_constant_s >= 0.0 },
            "must be a finite number > 0 with a transient",
        )?;
        c.check("geometry.accel_delay_s", g.accel_delay_s, g.accel_delay_s.abs() <= MAX_ACCEL_DELAY_S, "must be within +-0.1 s")?;
        if let Some(align) = self.navigation.align_seconds {
            c.positive("navigation.align_seconds", align)?;
        }
        let f = &self.filter;
        c.check("filter.measurement_interval_samples", f.measurement_interval_samples as f64, f.measurement_interval_samples >= 1, "must be >= 1")?;
        c.positive("filter.measurement_sigma_m_per_s", f.measurement_sigma_m_per_s)?;
        c.non_negative("filter.rotation_threshold_deg_per_s", f.rotation_threshold_deg_per_s)?;
        c.non_negative("filter.gyro_quantum_arcsec", f.gyro_quantum_arcsec)?;
        if let Some(v) = f.arw_deg_per_sqrt_h {
            c.non_negative("filter.arw_deg_per_sqrt_h", v)?;
        }
        if let Some(v) = f.vrw_ug_per_sqrt_hz {
            c.non_negative("filter.vrw_ug_per_sqrt_hz", v)?;
        }
        let s = &f.initial_sigma;
        for (axis, value) in s.attitude_deg.iter().enumerate() {
            c.positive(&format!("filter.initial_sigma.attitude_deg[{axis}]"), *value)?;
        }
        let sigma_fields = [
            ("velocity_m_per_s", s.velocity_m_per_s),
            ("gyro_bias_deg_per_h", s.gyro_bias_deg_per_h),
            ("accel_bias_ug", s.accel_bias_ug),
            ("gyro_scale_ppm", s.gyro_scale_ppm),
            ("gyro_misalignment_arcsec", s.gyro_misalignment_arcsec),
            ("accel_scale_ppm", s.accel_scale_ppm),
            ("accel_misalignment_arcsec", s.accel_misalignment_arcsec),
            ("accel_quadratic_micro_s2_per_m", s.accel_quadratic_micro_s2_per_m),
            ("inner_lever_arm_mm", s.inner_lever_arm_mm),
            ("accel_delay_us", s.accel_delay_us),
            ("rotation_centre_offset_mm", s.rotation_centre_offset_mm),
        ];
        for (field, value) in sigma_fields {
            c.positive(&format!("filter.initial_sigma.{field}"), value)?;
        }
        self.check_bias_instability()?;
        let passes = self.calibration.passes;
        if !passes.is_valid() {
            let (field, value) = ("calibration.passes".to_string(), passes.to_string());
            return Err(ConfigError::Range { path: c.path.to_path_buf(), field, value, reason: format!("must be in [1, {MAX_FIXED_PASSES}] or \"auto\"") });
        }
        Ok(())
    }

    /// A run that needs the gyro-bias pre-calibration ([`crate::calibration::Calibration::precalibrates`])
    /// must close the loop in its first filter pass (`[calibration] feedback = "navigation"`):
    /// open loop, that pass carries the pre-calibration's residual and every uncompensated error
    /// past the first-order model, and the result's sigma is not honest (the MEMS grade converged
    /// open loop with e^T P^-1 e of 2673 over 24). Checked with the command line's overrides
    /// applied (`--feedback`), before the run.
    pub fn check_precalibration_feedback(&self) -> Result<(), ConfigError> {
        let feedback = self.calibration.feedback;
        if feedback == Feedback::Navigation || !Calibration::precalibrates(self) {
            return Ok(());
        }
        let why = match self.calibration.gyro_bias_precalibration {
            Precalibration::On => "[calibration] gyro_bias_precalibration = \"on\" runs the coarse gyro-bias pre-calibration".to_string(),
            _ => format!(
                "[filter.initial_sigma] gyro_bias_deg_per_h = {} is past the small-angle limit, so the coarse gyro-bias pre-calibration runs",
                self.filter.initial_sigma.gyro_bias_deg_per_h
            ),
        };
        Err(ConfigError::Range {
            path: self.path.clone(),
            field: "calibration.feedback".into(),
            value: format!("{:?}", feedback.name()),
            reason: format!(
                "{why}, and its first pass must close the loop (feedback = \"navigation\", or --feedback navigation): open loop, the first pass carries \
the pre-calibration's residual and every uncompensated error past the first-order model, and the result's sigma is not honest (measured on the MEMS grade: e^T P^-1 e of 2673 for 24)"
            ),
        })
    }

    /// The filter's bias instability (`[filter] gyro_bias_instability_deg_per_h`,
    /// `accel_bias_instability_ug`, `bias_correlation_time_s`): either none of the three, or
    /// a correlation time with at least one non-zero 1-sigma. The correlation time must be
    /// at least [`MIN_CORRELATION_MEASUREMENT_INTERVALS`] measurement intervals (the
    /// filter's discretisation is first order in interval / correlation time).
    pub fn check_bias_instability(&self) -> Result<(), ConfigError> {
        let c = Checker { path: &self.path };
        let f = &self.filter;
        let sigmas = [("filter.gyro_bias_instability_deg_per_h", f.gyro_bias_instability_deg_per_h), ("filter.accel_bias_instability_ug", f.accel_bias_instability_ug)];
        for (field, value) in sigmas {
            if let Some(value) = value {
                c.non_negative(field, value)?;
            }
        }
        let absent = |field: &str, reason: &str| ConfigError::Range { path: self.path.clone(), field: field.into(), value: "absent".into(), reason: reason.into() };
        let any_sigma = sigmas.iter().any(|(_, v)| v.is_some());
        match f.bias_correlation_time_s {
            None if any_sigma => Err(absent(
                "filter.bias_correlation_time_s",
                "required with filter.gyro_bias_instability_deg_per_h or filter.accel_bias_instability_ug (command line: --bias-correlation-s)",
            )),
            None => Ok(()),
            Some(_) if !any_sigma => Err(absent(
                "filter.gyro_bias_instability_deg_per_h",
                "filter.bias_correlation_time_s is set but neither bias instability is (command line: --gyro-bias-instability, --accel-bias-instability)",
            )),
            Some(tau) => {
                let shortest = MIN_CORRELATION_MEASUREMENT_INTERVALS * f64::from(f.measurement_interval_samples) / self.sample_rate_hz;
                c.check(
                    "filter.bias_correlation_time_s",
                    tau,
                    tau >= shortest,
                    &format!("must be at least {MIN_CORRELATION_MEASUREMENT_INTERVALS} measurement intervals ({shortest} s): the filter's Gauss-Markov discretisation is first order in interval / correlation time"),
                )?;
                let zero = sigmas.iter().all(|(_, v)| v.unwrap_or(0.0) == 0.0);
                c.check(
                    "filter.gyro_bias_instability_deg_per_h",
                    f.gyro_bias_instability_deg_per_h.unwrap_or(0.0),
                    !zero,
                    "and filter.accel_bias_instability_ug are both zero: give at least one",
                )
            }
        }
    }

    /// The filter's bias instability, SI; `None` when not configured.
    pub fn bias_instability(&self) -> Option<BiasInstability> {
        let f = &self.filter;
        Some(BiasInstability {
            gyro_sigma_rad_per_s: f.gyro_bias_instability_deg_per_h.unwrap_or(0.0) * DEG_PER_H,
            accel_sigma_m_per_s2: f.accel_bias_instability_ug.unwrap_or(0.0) * MICRO_G,
            correlation_time_s: f.bias_correlation_time_s?,
        })
    }

    /// WGS-84 normal gravity at the site, m/s^2.
    pub fn normal_gravity_m_s2(&self) -> f64 {
        normal_gravity_m_s2(self.site.latitude_deg * DEG, self.site.height_m)
    }

    /// A given gravity must lie within [`MAX_GRAVITY_ANOMALY_M_S2`] of normal gravity at the site.
    fn check_gravity(&self, field: &str, gravity_m_s2: f64) -> Result<(), ConfigError> {
        let normal = self.normal_gravity_m_s2();
        let reason = format!("must be within {MAX_GRAVITY_ANOMALY_M_S2} m/s^2 (1000 mGal) of normal gravity at the site, {normal:.6} m/s^2");
        Checker { path: &self.path }.check(field, gravity_m_s2, (gravity_m_s2 - normal).abs() <= MAX_GRAVITY_ANOMALY_M_S2, &reason)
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
            None => self.timeline()?.initial_dwell_s(),
        };
        Checker { path: &self.path }.positive("navigation.align_seconds (default: the scheme's initial dwell)", align_seconds)?;
        Ok(NavigatorSettings { earth: self.earth(), alignment: self.navigation.alignment, align_seconds })
    }

    /// The estimator's settings.
    pub fn estimator_settings(&self) -> EstimatorSettings {
        let f = &self.filter;
        let s = &f.initial_sigma;
        let arw = f.arw_deg_per_sqrt_h.unwrap_or(if self.noise.arw_deg_per_sqrt_h > 0.0 { self.noise.arw_deg_per_sqrt_h } else { FILTER_ARW_FLOOR_DEG_PER_SQRT_H });
        let vrw = f.vrw_ug_per_sqrt_hz.unwrap_or(if self.noise.vrw_ug_per_sqrt_hz > 0.0 { self.noise.vrw_ug_per_sqrt_hz } else { FILTER_VRW_FLOOR_UG_PER_SQRT_HZ });
        EstimatorSettings {
            earth: self.earth(),
            tuning: FilterTuning {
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
            },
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
            rate_half_window_samples: crate::rate::half_window_for_quantum(f.gyro_quantum_arcsec * ARCSEC, 1.0 / self.sample_rate_hz, f.measurement_sigma_m_per_s),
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
        Ok(simulator.with_geometry(self.geometry()).with_transient(self.transient()))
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
