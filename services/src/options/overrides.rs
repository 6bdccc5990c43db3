//! The command-line arguments shared by the `sinscal` commands and the service processes:
//! the config overrides, how a recording is read, the transports, the per-service options.
//! Of this crate's other modules it uses only the option types of `rt`, `online` and `progress`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use sinscal::alignment::AlignmentMethod;
use sinscal::config::{
    height_in_range, latitude_in_range, Config, ConfigOrigin, Feedback, ModelName, Passes, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON, MAX_FIXED_PASSES,
};
use sinscal::earth::GravitySource;
use sinscal::recording::ReadOptions;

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

/// Set by `-q`: no notes on stderr (errors still go there).
static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Silences the notes of this process (`-q`): [`load_config`]'s "using the built-in copy".
pub fn be_quiet() {
    QUIET.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Loads a config file, or the compiled-in copy of a shipped one when `path` does not exist
/// from here but names one (`config/swing.toml` run from another directory), saying so on
/// stderr unless this process is a service started by the supervisor (which said it already).
pub fn load_config(path: &std::path::Path) -> Result<Config> {
    let (config, origin) = Config::load(path)?;
    static SAID: std::sync::Once = std::sync::Once::new();
    if origin == ConfigOrigin::Builtin && std::env::var_os(SUPERVISED_ENV).is_none() && !QUIET.load(std::sync::atomic::Ordering::Relaxed) {
        SAID.call_once(|| say_line(&format!("sinscal: {} not found from {}; using the built-in copy of the shipped config", path.display(), current_dir_text())));
    }
    if config.scheme_origin == ConfigOrigin::Builtin && origin == ConfigOrigin::File {
        say_builtin_scheme(&config.scheme, &format!("next to {}", path.display()));
    }
    Ok(config)
}

/// Loads a scheme given on the command line (`plan --scheme`, `montecarlo --scheme`): the
/// file, or the shipped scheme it names when there is no such file from here.
pub fn load_scheme(path: &std::path::Path) -> Result<(sinscal::scheme::Scheme, ConfigOrigin)> {
    let (scheme, origin) = sinscal::config::load_scheme(path, path)?;
    if origin == ConfigOrigin::Builtin {
        say_builtin_scheme(path, &format!("from {}", current_dir_text()));
    }
    Ok((scheme, origin))
}

fn say_builtin_scheme(scheme: &std::path::Path, looked: &str) {
    if std::env::var_os(SUPERVISED_ENV).is_none() {
        say_line(&format!("sinscal: scheme {} not found {looked}; using the shipped scheme of that name", scheme.display()));
    }
}

fn current_dir_text() -> String {
    std::env::current_dir().map(|d| d.display().to_string()).unwrap_or_else(|_| "here".into())
}

/// Writes `line` and its newline to stderr in one write: the lines of several services on
/// one pipe (the supervisor's) never mix mid-line.
pub fn say_line(line: &str) {
    use std::io::Write;
    let _ = std::io::stderr().lock().write_all(format!("{line}\n").as_bytes());
}

/// Set by the supervisor in the environment of the services it starts.
pub const SUPERVISED_ENV: &str = "SINSCAL_SUPERVISED";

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
        let b = &self.bias_instability;
        push(OverrideGroup::Filter, "--gyro-bias-instability", b.gyro_bias_instability.map(|v| v.to_string()));
        push(OverrideGroup::Filter, "--accel-bias-instability", b.accel_bias_instability.map(|v| v.to_string()));
        push(OverrideGroup::Filter, "--bias-correlation-s", b.bias_correlation_s.map(|v| v.to_string()));
        args
    }
}

/// Options of every service: which pipeline, how to wait.
#[derive(Args, Clone, Debug)]
pub struct LinkArgs {
    /// Pipeline name: every service of one pipeline must use the same one.
    #[arg(long)]
    pub pipeline: String,
    /// Busy-poll for messages instead of sleeping on iceoryx2 events (latency runs).
    #[arg(long)]
    pub spin: bool,
    #[command(flatten)]
    pub rt: crate::service::realtime::RtArgs,
}

/// The run configuration, for the services that read it (each with the overrides of its
/// own stage beside it).
#[derive(Args, Clone, Debug)]
pub struct ConfigArgs {
    /// Run configuration (TOML).
    #[arg(long, default_value = "config/swing.toml")]
    pub config: PathBuf,
}

/// Options of both sources (simulator and replay).
#[derive(Args, Clone, Debug)]
pub struct SourceArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Publish only the first N samples.
    #[arg(long)]
    pub max_samples: Option<u64>,
    /// Also publish every sample on the bare baseline link (for a `sinscal service baseline`).
    #[arg(long)]
    pub baseline: bool,
    /// Also publish every sample on the record tap link, for a `sinscal-record`.
    #[arg(long)]
    pub record_tap: bool,
}

/// The simulated IMU of the config: publishes its samples on link `raw`, once per pass.
#[derive(Args, Clone, Debug)]
pub struct ImuSimArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub rate: RateArg,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    /// Pace the samples in real time at this rate, Hz (default: as fast as possible).
    #[arg(long)]
    pub pace_hz: Option<f64>,
}

/// A recording in place of the simulator: publishes it on link `raw`, once per pass.
#[derive(Args, Clone, Debug)]
pub struct ReplayArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    /// The recording to publish (CSV or binary).
    #[arg(long)]
    pub recording: PathBuf,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Pace the samples in real time at the recorded rate.
    #[arg(long)]
    pub realtime: bool,
    /// With --realtime: play this many times faster than recorded (see [`SPEED_RANGE`]).
    #[arg(long, requires = "realtime")]
    pub speed: Option<f64>,
    /// Online calibration: keep the first (real-time) pass in this buffer file and publish the
    /// later passes from it as fast as the pipeline takes them.
    #[arg(long, requires = "realtime")]
    pub online_buffer: Option<PathBuf>,
    /// With --online-buffer: the samples of one pass (the length of the scheme).
    #[arg(long, requires = "online_buffer")]
    pub online_samples: Option<u64>,
    /// With --online-buffer: the most the buffer may take, MiB.
    #[arg(long, requires = "online_buffer", default_value_t = crate::service::online_buffer::DEFAULT_BUFFER_MAX_MIB)]
    pub online_buffer_max_mib: u64,
}

/// The compensator: applies the estimator's parameters (link `params`) to the raw samples
/// (`raw`) and publishes them on `compensated`. Its configuration says only where the
/// first pass closes the loop (`[calibration] feedback`, the scheme's dwell ends).
#[derive(Args, Clone, Debug)]
pub struct CompensatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Its `[calibration] feedback` and scheme say where the first pass closes the loop.
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub feedback: FeedbackArg,
}

/// The navigator: aligns and navigates on the compensated samples (`compensated`), publishes
/// on `nav`.
#[derive(Args, Clone, Debug)]
pub struct NavigatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    #[command(flatten)]
    pub navigation: NavigationOverrideArgs,
}

/// The estimator: filters the navigation output (`nav`), sends the parameters back at each
/// pass boundary (`params`) and writes the result.
#[derive(Args, Clone, Debug)]
pub struct EstimatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub passes: PassesArg,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    #[command(flatten)]
    pub navigation: NavigationOverrideArgs,
    #[command(flatten)]
    pub filter: FilterOverrideArgs,
    #[command(flatten)]
    pub feedback: FeedbackArg,
    /// Write the result (JSON) here (default: stdout).
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// Write the latency histograms as an HdrHistogram interval log here.
    #[arg(long)]
    pub hlog: Option<PathBuf>,
    /// Count samples whose end-to-end latency exceeds this, us.
    #[arg(long)]
    pub late_threshold_us: Option<f64>,
    /// With --late-threshold-us: write every late sample's stamps here (tab-separated, `CLOCK_MONOTONIC` ns).
    #[arg(long, requires = "late_threshold_us")]
    pub late_trace: Option<PathBuf>,
    /// Keep `<pass> <samples done>` in this file for a supervisor's progress bar.
    #[arg(long, hide = true)]
    pub progress: Option<PathBuf>,
    /// Write every parameter estimate and its sigma at every velocity update here (CSV).
    #[arg(long)]
    pub history: Option<PathBuf>,
    /// Write only every N-th history row (a history only plots read).
    #[arg(long, hide = true, default_value_t = 1)]
    pub history_every: u64,
    /// Online calibration (the source's --online-buffer): late samples are counted in the
    /// real-time first pass only, and the result says how soon it followed the last sample.
    #[arg(long)]
    pub online: bool,
    /// The samples of one pass, for the live health's progress (`sinscal monitor`).
    #[arg(long)]
    pub samples_per_pass: Option<u64>,
}

/// The bare receiver of a latency run's baseline hop (link `baseline`).
#[derive(Args, Clone, Debug)]
pub struct BaselineArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    /// Write the hop's latency (JSON) here (default: stdout).
    #[arg(long)]
    pub result: Option<PathBuf>,
}

/// The recorder: writes what a source started with `--record-tap` publishes (link `raw-tap`).
#[derive(Args, Clone, Debug)]
pub struct RecordArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub rate: RateArg,
    #[command(flatten)]
    pub site: SiteOverrideArgs,
    /// Write the recording here (.bin: binary; otherwise CSV increments).
    #[arg(long)]
    pub out: PathBuf,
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

/// Accepted `--speed` of a real-time replay: slower than 1/1000 of the recorded rate is not
/// a live IMU any more, faster than 10000x is what "as fast as possible" is for.
pub const SPEED_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e4;
/// Accepted `--pace-hz`.
pub const PACE_RANGE_HZ: std::ops::RangeInclusive<f64> = 1e-2..=1e6;

/// Checks a `--speed`.
pub fn check_speed(speed: f64) -> Result<f64> {
    if !SPEED_RANGE.contains(&speed) {
        bail!("--speed {speed}: must be in [{}, {}] (times the recorded rate)", SPEED_RANGE.start(), SPEED_RANGE.end());
    }
    Ok(speed)
}

/// Checks a pacing rate, Hz (`what` names where it came from).
pub fn check_pace_hz(rate_hz: f64, what: &str) -> Result<f64> {
    if !PACE_RANGE_HZ.contains(&rate_hz) {
        bail!("{what} {rate_hz} Hz: must be in [{}, {}] Hz", PACE_RANGE_HZ.start(), PACE_RANGE_HZ.end());
    }
    Ok(rate_hz)
}

/// How to read a recording (CSV header tells rates or increments).
#[derive(Args, Clone, Debug, Default)]
pub struct ReadArgs {
    /// Map the recording's axes onto the IMU frame: `identity`, `frd`, `flu`, or e.g.
    /// `x=+y,y=+x,z=-z` (each IMU axis as a signed recording axis).
    #[arg(long)]
    pub axes: Option<String>,
    /// Gyro units of a CSV: rad/s, deg/s, deg/h (rates), rad, deg (increments), pulses:<arcsec per pulse>,
    /// or raw counts counts:OFFSET:COUNTS_PER_UNIT:UNIT (e.g. counts:-447,156,-86:131:deg/s; one
    /// number or three per axis; see docs/src/recordings.md).
    #[arg(long, allow_hyphen_values = true)]
    pub gyro_units: Option<String>,
    /// Accelerometer units of a CSV: m/s2, g (rates), m/s (increments), pulses:<m/s per pulse>,
    /// or raw counts counts:OFFSET:COUNTS_PER_UNIT:UNIT (e.g. counts:0:16384:g).
    #[arg(long, allow_hyphen_values = true)]
    pub accel_units: Option<String>,
    /// Units of a CSV's time column: s, ms, us or ns (default: the header's time_s, time_ms,
    /// time_us or time_ns; this overrides it).
    #[arg(long)]
    pub time_units: Option<String>,
    /// The sample rate, Hz, for a user who knows it (default: a least-squares clock fit over
    /// all the time stamps); the time stamps must follow it within the jitter tolerance. A CSV
    /// without a time column needs it.
    #[arg(long)]
    pub rate_hz: Option<f64>,
}

impl ReadArgs {
    /// The reader options these arguments give.
    pub fn options(&self) -> Result<ReadOptions> {
        let mut options = ReadOptions::default();
        if let Some(axes) = &self.axes {
            options.axes = axes.parse().with_context(|| "--axes")?;
        }
        if let Some(units) = &self.gyro_units {
            options.gyro_units = Some(units.parse().with_context(|| "--gyro-units")?);
        }
        if let Some(units) = &self.accel_units {
            options.accel_units = Some(units.parse().with_context(|| "--accel-units")?);
        }
        if let Some(units) = &self.time_units {
            options.time_units = Some(units.parse().with_context(|| "--time-units")?);
        }
        options.sample_rate_hz = self.rate_hz;
        options.validate().map_err(|e| anyhow::anyhow!("--rate-hz: {e}"))?;
        Ok(options)
    }

    /// The same as command-line arguments, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        let rate = self.rate_hz.map(|r| r.to_string());
        [("--axes", &self.axes), ("--gyro-units", &self.gyro_units), ("--accel-units", &self.accel_units), ("--time-units", &self.time_units), ("--rate-hz", &rate)]
            .into_iter()
            .filter_map(|(flag, value)| value.as_ref().map(|v| [flag.to_string(), v.clone()]))
            .flatten()
            .collect()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Transport {
    /// One process per stage, iceoryx2 shared memory between them.
    Iceoryx2,
    /// One thread per stage, crossbeam channels between them.
    Threads,
    /// All stages chained in one loop in this thread.
    InProcess,
}

impl Transport {
    /// The value naming it on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Threads => "threads",
            Transport::InProcess => "in-process",
        }
    }
}

/// Where a recording was made, when it does not say (a CSV never does).
#[derive(Args, Clone, Copy)]
pub struct SiteArgs {
    /// Site latitude, deg (default: a recording's header; a simulation: the config's `[site]`).
    #[arg(long)]
    pub latitude: Option<f64>,
    /// Site height, m (default: a recording's header; a simulation: the config's `[site]`).
    #[arg(long)]
    pub height: Option<f64>,
    /// The site's measured gravity, m/s^2 (default: the recording's header, else the
    /// config's `[site] gravity_m_s2`, else WGS-84 normal gravity). Simulated runs too.
    #[arg(long)]
    pub gravity: Option<f64>,
}

/// How much a long job says on stderr (`-q`, `-v`).
#[derive(Args, Clone, Copy)]
pub struct VerbosityArgs {
    /// Nothing on stderr but errors (the result still goes to stdout).
    #[arg(short, long, conflicts_with = "verbose")]
    pub quiet: bool,
    /// More: every service's messages (calibrate), every run (montecarlo), the files written;
    /// again (-vv, -vvv) for debugging diagnostics (see also RUST_LOG, docs/src/cli.md).
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub verbose: u8,
}

impl VerbosityArgs {
    pub fn level(self) -> crate::outputs::progress_bars::Verbosity {
        crate::outputs::progress_bars::Verbosity::from_flags(self.quiet, self.verbose > 0)
    }

    /// Sets the diagnostics' filter to these flags (see [`crate::service::logging`]).
    pub fn apply_to_logging(self) {
        crate::service::logging::set_verbosity(self.quiet, self.verbose);
    }
}
