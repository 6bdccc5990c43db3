//! Settings that override the config file from the command line, by the stage that reads
//! them ([`OverrideGroup`]): a command takes all of them, a service only its stage's groups.

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use sinscal::calibration::feedback::Feedback;
use sinscal::calibration::passes::{Passes, MAX_FIXED_PASSES};
use sinscal::config::{Config, ModelName};
use sinscal::maths::earth::GravitySource;
use sinscal::maths::earth::{height_in_range, latitude_in_range, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON};
use sinscal::navigation::alignment::AlignmentMethod;

use crate::options::config_file::load_config;

/// Settings that override the config file. A command holds all of them; each service takes
/// only the groups its stage reads ([`OverrideGroup`]), as its own options.
#[derive(Clone, Debug, Default)]
pub struct ConfigOverrides {
    /// Number of passes, or `auto`.
    pub passes: Option<Passes>,
    /// Sample rate of the simulated IMU, Hz.
    pub sample_rate_hz: Option<f64>,
    /// Alignment window, s.
    pub align_seconds: Option<f64>,
    /// Alignment method.
    pub alignment: Option<AlignmentArg>,
    /// Latitude of the site, deg.
    pub latitude: Option<f64>,
    /// Height of the site, m.
    pub height: Option<f64>,
    /// Angle random walk the filter assumes, deg/sqrt(h).
    pub arw: Option<f64>,
    /// Velocity random walk the filter assumes, ug/sqrt(Hz).
    pub vrw: Option<f64>,
    /// The site's measured gravity, m/s^2 (overrides the config's `[site] gravity_m_s2`
    /// and WGS-84 normal gravity): alignment and mechanization run on it.
    pub gravity: Option<f64>,
    /// Where `gravity` came from (a service given `--gravity` records it as the command
    /// line's).
    pub gravity_source: Option<GravitySource>,
    /// The filter's error model.
    pub model: Option<ModelArg>,
    /// The bias instability the filter models.
    pub bias_instability: BiasInstabilityArgs,
    /// The first pass's closed-loop feedback.
    pub feedback: Option<Feedback>,
    /// The temperature the 24 are estimated at when the data carry one, deg C.
    pub reference_temperature: Option<f64>,
    /// The recording replayed has a temperature for every sample (set by the replay, not by a user).
    pub recorded_temperature: bool,
    /// Estimate how the biases and scale factors change per C.
    pub thermal: bool,
}

/// The groups of config overrides, by the stage that reads them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OverrideGroup {
    /// `--passes`: the estimator (it tells the source when the stream ends).
    Passes,
    /// `--sample-rate-hz`: the simulator and the recorder.
    Rate,
    /// `--latitude`, `--height`, `--gravity`: the simulator, navigator, estimator, recorder.
    Site,
    /// `--align-seconds`, `--alignment`: the navigator and the estimator.
    Navigation,
    /// `--arw`, `--vrw`, `--model`, the bias instability: the estimator.
    Filter,
    /// `--feedback`: the compensator and the estimator (they close the loop together).
    Feedback,
}

/// `--passes`, as a service's option.
#[derive(Args, Clone, Debug, Default)]
pub struct PassesArg {
    /// Number of passes, or `auto`: until every parameter moves by less than 1 % of its
    /// sigma between passes, at most 12 (overrides the config).
    #[arg(long)]
    pub passes: Option<Passes>,
}

/// `--feedback`, as a service's option.
#[derive(Args, Clone, Debug, Default)]
pub struct FeedbackArg {
    /// Closed-loop feedback in the first pass at the dwell boundaries: none, parameters or
    /// navigation (overrides `[calibration] feedback`).
    #[arg(long)]
    pub feedback: Option<Feedback>,
}

impl FeedbackArg {
    /// The overrides of this option alone.
    pub fn overrides(&self) -> ConfigOverrides {
        ConfigOverrides { feedback: self.feedback, ..ConfigOverrides::default() }
    }
}

/// `--sample-rate-hz`, as a service's option.
#[derive(Args, Clone, Debug, Default)]
pub struct RateArg {
    /// Sample rate of the simulated IMU, Hz (overrides the config).
    #[arg(long)]
    pub sample_rate_hz: Option<f64>,
}

/// The site overrides, as a service's options.
#[derive(Args, Clone, Debug, Default)]
pub struct SiteOverrideArgs {
    /// Latitude of the site, deg (overrides the config).
    #[arg(long)]
    pub latitude: Option<f64>,
    /// Height of the site, m (overrides the config).
    #[arg(long)]
    pub height: Option<f64>,
    /// The site's measured gravity, m/s^2 (overrides the config's `[site] gravity_m_s2`
    /// and WGS-84 normal gravity): alignment and mechanization run on it.
    #[arg(long)]
    pub gravity: Option<f64>,
}

/// The alignment overrides, as a service's options.
#[derive(Args, Clone, Debug, Default)]
pub struct NavigationOverrideArgs {
    /// Alignment window, s (overrides the config).
    #[arg(long)]
    pub align_seconds: Option<f64>,
    /// Alignment method (overrides the config).
    #[arg(long, value_enum)]
    pub alignment: Option<AlignmentArg>,
}

/// The filter overrides, as a service's options.
#[derive(Args, Clone, Debug, Default)]
pub struct FilterOverrideArgs {
    /// Angle random walk the filter assumes, deg/sqrt(h) (overrides the config).
    #[arg(long)]
    pub arw: Option<f64>,
    /// Velocity random walk the filter assumes, ug/sqrt(Hz) (overrides the config).
    #[arg(long)]
    pub vrw: Option<f64>,
    /// The filter's error model (overrides the config's `[filter] model`).
    #[arg(long, value_enum)]
    pub model: Option<ModelArg>,
    #[command(flatten)]
    pub bias_instability: BiasInstabilityArgs,
    /// The temperature the 24 are reported at when the recording has a temperature column,
    /// deg C (the filter then estimates how the biases and scale factors change per C; overrides
    /// `[filter] reference_temperature_c`, default 25).
    #[arg(long, value_name = "C")]
    pub reference_temperature: Option<f64>,
    /// The recording's samples all carry a temperature (the replay's note to the estimator
    /// service; a user never gives it).
    #[arg(long, hide = true)]
    pub recorded_temperature: bool,
    /// Estimate how the biases and scale factors change per C (twelve thermal states; needs a
    /// temperature in the data; `[filter] thermal = true` in a config).
    #[arg(long)]
    pub thermal: bool,
}

/// The bias instability the filter models with Gauss-Markov states (overrides `[filter]`).
#[derive(Args, Clone, Copy, Debug, Default, PartialEq)]
pub struct BiasInstabilityArgs {
    /// Gyro bias instability the filter models (stationary 1-sigma of a first-order
    /// Gauss-Markov bias), deg/h (overrides `[filter] gyro_bias_instability_deg_per_h`;
    /// needs a correlation time).
    #[arg(long, value_name = "DEG_PER_H")]
    pub gyro_bias_instability: Option<f64>,
    /// Accelerometer bias instability the filter models, ug (overrides `[filter] accel_bias_instability_ug`).
    #[arg(long, value_name = "UG")]
    pub accel_bias_instability: Option<f64>,
    /// Correlation time of the modelled bias instability, s (overrides `[filter] bias_correlation_time_s`).
    #[arg(long, value_name = "S")]
    pub bias_correlation_s: Option<f64>,
}

impl PassesArg {
    fn apply(&self, o: &mut ConfigOverrides) {
        o.passes = self.passes;
    }
}

impl RateArg {
    fn apply(&self, o: &mut ConfigOverrides) {
        o.sample_rate_hz = self.sample_rate_hz;
    }
}

impl SiteOverrideArgs {
    fn apply(&self, o: &mut ConfigOverrides) {
        (o.latitude, o.height, o.gravity) = (self.latitude, self.height, self.gravity);
    }
}

impl NavigationOverrideArgs {
    fn apply(&self, o: &mut ConfigOverrides) {
        (o.align_seconds, o.alignment) = (self.align_seconds, self.alignment);
    }
}

impl FilterOverrideArgs {
    fn apply(&self, o: &mut ConfigOverrides) {
        (o.arw, o.vrw, o.model, o.bias_instability) = (self.arw, self.vrw, self.model, self.bias_instability);
        (o.reference_temperature, o.recorded_temperature, o.thermal) = (self.reference_temperature, self.recorded_temperature, self.thermal);
    }
}

/// The filter's error models, as command-line values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModelArg {
    /// The paper's 33 states.
    Paper,
    /// The 33 plus inner lever arms, accelerometer delay and rotation-centre offset.
    Extended,
}

impl From<ModelArg> for ModelName {
    fn from(value: ModelArg) -> Self {
        match value {
            ModelArg::Paper => ModelName::Paper,
            ModelArg::Extended => ModelName::Extended,
        }
    }
}

/// The alignment methods, as command-line values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum AlignmentArg {
    Analytic,
    Inertial,
}

impl From<AlignmentArg> for AlignmentMethod {
    fn from(value: AlignmentArg) -> Self {
        match value {
            AlignmentArg::Analytic => AlignmentMethod::Analytic,
            AlignmentArg::Inertial => AlignmentMethod::Inertial,
        }
    }
}

impl ConfigOverrides {
    /// Load `path` (see [`load_config`]) and apply the overrides, checking each.
    pub fn load(&self, path: &std::path::Path) -> Result<Config> {
        let mut config = load_config(path)?;
        if let Some(passes) = self.passes {
            if !passes.is_valid() {
                bail!("--passes {passes}: must be in [1, {MAX_FIXED_PASSES}] or auto");
            }
            config.calibration.passes = passes;
        }
        if let Some(rate) = self.sample_rate_hz {
            if !(rate.is_finite() && (1.0..=100_000.0).contains(&rate)) {
                bail!("--sample-rate-hz {rate}: must be in [1, 100000]");
            }
            config.sample_rate_hz = rate;
        }
        if let Some(seconds) = self.align_seconds {
            if !(seconds.is_finite() && seconds > 0.0) {
                bail!("--align-seconds {seconds}: must be > 0");
            }
            config.navigation.align_seconds = Some(seconds);
        }
        if let Some(method) = self.alignment {
            config.navigation.alignment = method.into();
        }
        if let Some(model) = self.model {
            config.filter.model = model.into();
        }
        if let Some(feedback) = self.feedback {
            config.calibration.feedback = feedback;
        }
        if let Some(latitude) = self.latitude {
            if !latitude_in_range(latitude) {
                bail!("--latitude {latitude}: {LATITUDE_RANGE_REASON}");
            }
            config.site.latitude_deg = latitude;
        }
        if let Some(height) = self.height {
            if !height_in_range(height) {
                bail!("--height {height}: {HEIGHT_RANGE_REASON}");
            }
            config.site.height_m = height;
        }
        if let Some(reference) = self.reference_temperature {
            let (coldest, hottest) = (*sinscal::model::thermal::TEMPERATURE_RANGE_C.start(), *sinscal::model::thermal::TEMPERATURE_RANGE_C.end());
            if !(coldest..=hottest).contains(&reference) {
                bail!("--reference-temperature {reference}: must be within {coldest}..{hottest} deg C");
            }
            config.filter.reference_temperature_c = reference;
        }
        config.recorded_temperature |= self.recorded_temperature;
        config.filter.thermal |= self.thermal;
        if config.filter.thermal && !config.has_temperature() {
            bail!("--thermal (or [filter] thermal = true): the data carry no temperature (a recording's temperature_c column, or a simulated [temperature]) to estimate the change per C from");
        }
        let filter = &mut config.filter;
        let noise_flags = [
            ("--arw", self.arw, &mut filter.arw_deg_per_sqrt_h),
            ("--vrw", self.vrw, &mut filter.vrw_ug_per_sqrt_hz),
            ("--gyro-bias-instability", self.bias_instability.gyro_bias_instability, &mut filter.gyro_bias_instability_deg_per_h),
            ("--accel-bias-instability", self.bias_instability.accel_bias_instability, &mut filter.accel_bias_instability_ug),
            ("--bias-correlation-s", self.bias_instability.bias_correlation_s, &mut filter.bias_correlation_time_s),
        ];
        for (flag, value, field) in noise_flags {
            if let Some(value) = value {
                if !(value.is_finite() && value >= 0.0) {
                    bail!("{flag} {value}: must be a finite number >= 0");
                }
                *field = Some(value);
            }
        }
        config.check_bias_instability().context("the filter's bias instability (--gyro-bias-instability, --accel-bias-instability, --bias-correlation-s or [filter])")?;
        // Last: the gravity is checked against normal gravity at the site as overridden.
        if let Some(gravity) = self.gravity {
            let source = self.gravity_source.unwrap_or(GravitySource::CommandLine);
            let given = if source == GravitySource::CommandLine { format!("--gravity {gravity}") } else { format!("gravity {gravity} m/s^2 of the {source}") };
            config.set_gravity(gravity, source).context(given)?;
        }
        Ok(config)
    }

    /// The overrides of `groups` as command-line arguments, for a service process.
    pub fn to_args(&self, groups: &[OverrideGroup]) -> Vec<String> {
        let mut args = Vec::new();
        let mut push = |group: OverrideGroup, flag: &str, value: Option<String>| {
            if let (Some(value), true) = (value, groups.contains(&group)) {
                args.extend([flag.to_string(), value]);
            }
        };
        let name = |value: Option<clap::builder::PossibleValue>| value.map(|p| p.get_name().to_string());
        push(OverrideGroup::Passes, "--passes", self.passes.map(|v| v.to_string()));
        push(OverrideGroup::Rate, "--sample-rate-hz", self.sample_rate_hz.map(|v| v.to_string()));
        push(OverrideGroup::Navigation, "--align-seconds", self.align_seconds.map(|v| v.to_string()));
        push(OverrideGroup::Navigation, "--alignment", name(self.alignment.and_then(|v| v.to_possible_value())));
        push(OverrideGroup::Site, "--latitude", self.latitude.map(|v| v.to_string()));
        push(OverrideGroup::Site, "--height", self.height.map(|v| v.to_string()));
        push(OverrideGroup::Filter, "--arw", self.arw.map(|v| v.to_string()));
        push(OverrideGroup::Filter, "--vrw", self.vrw.map(|v| v.to_string()));
        push(OverrideGroup::Site, "--gravity", self.gravity.map(|v| v.to_string()));
        push(OverrideGroup::Filter, "--model", name(self.model.and_then(|v| v.to_possible_value())));
        push(OverrideGroup::Feedback, "--feedback", self.feedback.map(|v| v.name().to_string()));
        push(OverrideGroup::Filter, "--reference-temperature", self.reference_temperature.map(|v| v.to_string()));

        let b = &self.bias_instability;
        push(OverrideGroup::Filter, "--gyro-bias-instability", b.gyro_bias_instability.map(|v| v.to_string()));
        push(OverrideGroup::Filter, "--accel-bias-instability", b.accel_bias_instability.map(|v| v.to_string()));
        push(OverrideGroup::Filter, "--bias-correlation-s", b.bias_correlation_s.map(|v| v.to_string()));
        if self.recorded_temperature && groups.contains(&OverrideGroup::Filter) {
            args.push("--recorded-temperature".to_string());
        }
        if self.thermal && groups.contains(&OverrideGroup::Filter) {
            args.push("--thermal".to_string());
        }
        args
    }
}

/// The config overrides a service was given, in one set.
pub fn overrides_of(
    passes: Option<&PassesArg>,
    rate: Option<&RateArg>,
    site: Option<&SiteOverrideArgs>,
    navigation: Option<&NavigationOverrideArgs>,
    filter: Option<&FilterOverrideArgs>,
) -> ConfigOverrides {
    let mut o = ConfigOverrides::default();
    passes.inspect(|g| g.apply(&mut o));
    rate.inspect(|g| g.apply(&mut o));
    site.inspect(|g| g.apply(&mut o));
    navigation.inspect(|g| g.apply(&mut o));
    filter.inspect(|g| g.apply(&mut o));
    o
}
