//! The service processes: each stage in its own process, its ends of the links on
//! iceoryx2. The same entry serves the thin `sinscal-<service>` binaries (to run by hand,
//! one terminal each) and the supervisor, which starts them from the `sinscal` binary
//! itself so that the service code always matches the supervisor's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use sinscal::alignment::AlignmentMethod;
use sinscal::calibration::Calibration;
use sinscal::config::{Config, ConfigOrigin, Passes, MAX_FIXED_PASSES, MAX_HEIGHT_M, MAX_LATITUDE_DEG};
use sinscal::earth::GravitySource;
use sinscal::report::CalibrationResult;
use sinscal_pipeline::iox::{IoxEnv, IoxOptions};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::topology::{Link, Stage};
use sinscal_pipeline::transport::ipc::IpcContext;
use sinscal_pipeline::transport::WaitMode;

use std::time::Duration;

use std::sync::Arc;

use sinscal_pipeline::error::TransportError;
use sinscal_pipeline::supervisor::{Activity, ProgressFile, PEER_FAILED_EXIT_CODE};
use sinscal_pipeline::transport::{CopySender, Message, Received, Receiver, Sender};
use sinscal_pipeline::wire::RawBatchMsg;

use crate::replay::ReadArgs;
use crate::stages::{
    baseline_hop, run_baseline, run_compensator, run_estimator, run_navigator, run_recorder, run_source, Pacing, Progress, Replayed, SampleSource, Simulated,
    BASELINE_STAGES, DEFAULT_IDLE_TIMEOUT,
};

/// The services, each one process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Service {
    ImuSim,
    Compensator,
    Navigator,
    Estimator,
    /// A bare receiver of the source's samples: the baseline hop of latency runs.
    Baseline,
    /// The source for recorded data: publishes a recording on the raw link.
    Replay,
    /// A tap of the raw samples (the source's `--record-tap` link): writes what the source
    /// publishes (its first pass) to a file.
    Record,
}

impl Service {
    /// The process name, as `ps` shows it.
    pub fn process_name(self) -> &'static str {
        match self {
            Service::ImuSim => "sinscal-imu-sim",
            Service::Compensator => "sinscal-compensator",
            Service::Navigator => "sinscal-navigator",
            Service::Estimator => "sinscal-estimator",
            Service::Baseline => "sinscal-baseline",
            Service::Replay => "sinscal-replay",
            Service::Record => "sinscal-record",
        }
    }

    /// The iceoryx2 node name.
    pub fn node_name(self) -> &'static str {
        match self {
            Service::ImuSim => Stage::Imu.name(),
            Service::Compensator => Stage::Compensator.name(),
            Service::Navigator => Stage::Navigator.name(),
            Service::Estimator => Stage::Estimator.name(),
            Service::Baseline => BASELINE_STAGES[1],
            Service::Replay => Stage::Imu.name(),
            Service::Record => RECORD_NODE,
        }
    }

    /// The subcommand value naming it.
    pub fn arg(self) -> &'static str {
        match self {
            Service::ImuSim => "imu-sim",
            Service::Compensator => "compensator",
            Service::Navigator => "navigator",
            Service::Estimator => "estimator",
            Service::Baseline => "baseline",
            Service::Replay => "replay",
            Service::Record => "record",
        }
    }
}

/// Settings that override the config file, the same for every service of a pipeline.
#[derive(Args, Clone, Debug, Default)]
pub struct ConfigOverrides {
    /// Number of passes, or `auto`: until converged (overrides the config).
    #[arg(long)]
    pub passes: Option<Passes>,
    /// Sample rate of the simulated IMU, Hz (overrides the config).
    #[arg(long)]
    pub sample_rate_hz: Option<f64>,
    /// Alignment window, s (overrides the config).
    #[arg(long)]
    pub align_seconds: Option<f64>,
    /// Alignment method (overrides the config).
    #[arg(long, value_enum)]
    pub alignment: Option<AlignmentArg>,
    /// Latitude of the site, deg (overrides the config).
    #[arg(long, allow_negative_numbers = true)]
    pub latitude: Option<f64>,
    /// Height of the site, m (overrides the config).
    #[arg(long, allow_negative_numbers = true)]
    pub height: Option<f64>,
    /// Angle random walk the filter assumes, deg/sqrt(h) (overrides the config).
    #[arg(long)]
    pub arw: Option<f64>,
    /// Velocity random walk the filter assumes, ug/sqrt(Hz) (overrides the config).
    #[arg(long)]
    pub vrw: Option<f64>,
    /// The site's measured gravity, m/s^2 (overrides the config's `[site] gravity_m_s2`
    /// and WGS-84 normal gravity): alignment and mechanization run on it.
    #[arg(long)]
    pub gravity: Option<f64>,
    /// Where `gravity` came from (not a command-line option: a service given `--gravity`
    /// records it as the command line's).
    #[arg(skip)]
    pub gravity_source: Option<GravitySource>,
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

/// Loads a config file, or the compiled-in copy of a shipped one when `path` does not exist
/// from here but names one (`config/swing.toml` run from another directory), saying so on
/// stderr unless this process is a service started by the supervisor (which said it already).
pub fn load_config(path: &std::path::Path) -> Result<Config> {
    let (config, origin) = Config::load(path)?;
    static SAID: std::sync::Once = std::sync::Once::new();
    if origin == ConfigOrigin::Builtin && std::env::var_os(SUPERVISED_ENV).is_none() {
        SAID.call_once(|| {
            eprintln!(
                "sinscal: {} not found from {}; using the built-in copy of the shipped config",
                path.display(),
                std::env::current_dir().map(|d| d.display().to_string()).unwrap_or_else(|_| "here".into())
            )
        });
    }
    Ok(config)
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
        if let Some(latitude) = self.latitude {
            if !(latitude.is_finite() && latitude.abs() <= MAX_LATITUDE_DEG) {
                bail!("--latitude {latitude}: must be within +-{MAX_LATITUDE_DEG} deg");
            }
            config.site.latitude_deg = latitude;
        }
        if let Some(height) = self.height {
            if !(height.is_finite() && height.abs() <= MAX_HEIGHT_M) {
                bail!("--height {height}: must be within +-{MAX_HEIGHT_M} m");
            }
            config.site.height_m = height;
        }
        for (flag, value, field) in [("--arw", self.arw, &mut config.filter.arw_deg_per_sqrt_h), ("--vrw", self.vrw, &mut config.filter.vrw_ug_per_sqrt_hz)] {
            if let Some(value) = value {
                if !(value.is_finite() && value >= 0.0) {
                    bail!("{flag} {value}: must be a finite number >= 0");
                }
                *field = Some(value);
            }
        }
        // Last: the gravity is checked against normal gravity at the site as overridden.
        if let Some(gravity) = self.gravity {
            let source = self.gravity_source.unwrap_or(GravitySource::CommandLine);
            let given = if source == GravitySource::CommandLine { format!("--gravity {gravity}") } else { format!("gravity {gravity} m/s^2 of the {source}") };
            config.set_gravity(gravity, source).context(given)?;
        }
        Ok(config)
    }

    /// The same overrides as command-line arguments, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        let mut push = |flag: &str, value: Option<String>| {
            if let Some(value) = value {
                args.extend([flag.to_string(), value]);
            }
        };
        push("--passes", self.passes.map(|v| v.to_string()));
        push("--sample-rate-hz", self.sample_rate_hz.map(|v| v.to_string()));
        push("--align-seconds", self.align_seconds.map(|v| v.to_string()));
        push("--alignment", self.alignment.and_then(|v| v.to_possible_value()).map(|p| p.get_name().to_string()));
        push("--latitude", self.latitude.map(|v| v.to_string()));
        push("--height", self.height.map(|v| v.to_string()));
        push("--arw", self.arw.map(|v| v.to_string()));
        push("--vrw", self.vrw.map(|v| v.to_string()));
        push("--gravity", self.gravity.map(|v| v.to_string()));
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
}

/// The run configuration, for the services that read it.
#[derive(Args, Clone, Debug)]
pub struct ConfigArgs {
    /// Run configuration (TOML).
    #[arg(long, default_value = "config/swing.toml")]
    pub config: PathBuf,
    #[command(flatten)]
    pub overrides: ConfigOverrides,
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
    #[arg(long, requires = "realtime", allow_negative_numbers = true)]
    pub speed: Option<f64>,
}

/// The compensator: applies the estimator's parameters (link `params`) to the raw samples
/// (`raw`) and publishes them on `compensated`. It reads no configuration.
#[derive(Args, Clone, Debug)]
pub struct CompensatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
}

/// The navigator: aligns and navigates on the compensated samples (`compensated`), publishes
/// on `nav`.
#[derive(Args, Clone, Debug)]
pub struct NavigatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
}

/// The estimator: filters the navigation output (`nav`), sends the parameters back at each
/// pass boundary (`params`) and writes the result.
#[derive(Args, Clone, Debug)]
pub struct EstimatorArgs {
    #[command(flatten)]
    pub link: LinkArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Write the result (JSON) here (default: stdout).
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// Write the latency histograms as an HdrHistogram interval log here.
    #[arg(long)]
    pub hlog: Option<PathBuf>,
    /// Count samples whose end-to-end latency exceeds this, us.
    #[arg(long)]
    pub late_threshold_us: Option<f64>,
    /// Keep `<pass> <samples done>` in this file for a supervisor's progress bar.
    #[arg(long, hide = true)]
    pub progress: Option<PathBuf>,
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
    /// Write the recording here (.bin: binary; otherwise CSV increments).
    #[arg(long)]
    pub out: PathBuf,
}

/// One service and its own options (`sinscal service <name> ...`).
#[derive(Subcommand, Clone, Debug)]
pub enum ServiceCommand {
    ImuSim(ImuSimArgs),
    Compensator(CompensatorArgs),
    Navigator(NavigatorArgs),
    Estimator(EstimatorArgs),
    Baseline(BaselineArgs),
    Replay(ReplayArgs),
    Record(RecordArgs),
}

impl ServiceCommand {
    /// The service.
    pub fn service(&self) -> Service {
        match self {
            ServiceCommand::ImuSim(_) => Service::ImuSim,
            ServiceCommand::Compensator(_) => Service::Compensator,
            ServiceCommand::Navigator(_) => Service::Navigator,
            ServiceCommand::Estimator(_) => Service::Estimator,
            ServiceCommand::Baseline(_) => Service::Baseline,
            ServiceCommand::Replay(_) => Service::Replay,
            ServiceCommand::Record(_) => Service::Record,
        }
    }

    fn link(&self) -> &LinkArgs {
        match self {
            ServiceCommand::ImuSim(a) => &a.source.link,
            ServiceCommand::Compensator(a) => &a.link,
            ServiceCommand::Navigator(a) => &a.link,
            ServiceCommand::Estimator(a) => &a.link,
            ServiceCommand::Baseline(a) => &a.link,
            ServiceCommand::Replay(a) => &a.source.link,
            ServiceCommand::Record(a) => &a.link,
        }
    }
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

/// Name this process as `ps` shows it (`/proc/self/comm`); argv[0] is set by whoever
/// spawned it. Linux truncates the name to 15 bytes.
fn set_process_name(name: &str) {
    #[cfg(target_os = "linux")]
    if let Ok(name) = std::ffi::CString::new(name) {
        // SAFETY: PR_SET_NAME reads a NUL-terminated string of at most 16 bytes from the
        // pointer; CString guarantees the terminator and the kernel truncates the rest.
        unsafe {
            libc::prctl(libc::PR_SET_NAME, name.as_ptr() as libc::c_ulong, 0, 0, 0);
        }
    }
}

/// Progress in a small file the supervisor reads: `<pass> <samples done>`. A failed
/// write is not an error: progress is advisory (the hang check then fires).
struct FileProgress {
    path: PathBuf,
}

impl Progress for FileProgress {
    fn pass_progress(&mut self, pass: u32, done: u64) {
        let _ = std::fs::write(&self.path, format!("{pass} {done}\n"));
    }
    fn pass_done(&mut self, pass: u32) {
        let _ = std::fs::write(&self.path, format!("{} 0\n", pass + 1));
    }
}

/// Node name of the recording tap.
pub const RECORD_NODE: &str = "record";
/// The link the source publishes its copy for the recorder on.
pub const RECORD_LINK: &str = "raw-tap";

/// The pacing a source was asked for: `pace_hz`, or the recorded rate times `speed`.
fn pacing(pace_hz: Option<f64>, realtime: Option<f64>, recorded_rate_hz: f64) -> Result<Pacing> {
    let rate_hz = match (pace_hz, realtime) {
        (Some(rate), _) => check_pace_hz(rate, "--pace-hz")?,
        (None, Some(speed)) => check_pace_hz(recorded_rate_hz * check_speed(speed)?, "the recorded rate times --speed:")?,
        (None, None) => return Ok(Pacing::AsFastAsPossible),
    };
    Ok(Pacing::RealTime { rate_hz })
}

/// Environment variable naming the [`ProgressFile`] the supervisor made for this service.
pub const PROGRESS_ENV: &str = "SINSCAL_PROGRESS_FILE";

/// A link end that counts its messages and, when the supervisor gave this process a
/// progress file, shows each one there together with what the stage is doing (waiting to
/// receive, waiting to send, working), so the supervisor can tell which stage stopped.
pub struct Tracked<T> {
    inner: T,
    progress: Option<Arc<ProgressFile>>,
    count: u64,
}

impl<T> Tracked<T> {
    fn new(progress: &Option<Arc<ProgressFile>>, inner: T) -> Self {
        Tracked { inner, progress: progress.clone(), count: 0 }
    }

    fn set(&self, activity: Activity) {
        if let Some(p) = &self.progress {
            p.set_activity(activity);
        }
    }

    fn counted(&mut self) {
        self.count += 1;
        if let Some(p) = &self.progress {
            p.add(1);
        }
    }
}

impl<M: Message, T: Sender<M>> Sender<M> for Tracked<T> {
    type Loan = T::Loan;

    fn loan(&mut self) -> Result<Self::Loan, TransportError> {
        // A loan waits for a free slot when the link is full: that is waiting to send.
        self.set(Activity::Sending);
        let loan = self.inner.loan()?;
        self.set(Activity::Working);
        Ok(loan)
    }
    fn commit(&mut self, loan: Self::Loan) -> Result<(), TransportError> {
        self.set(Activity::Sending);
        self.inner.commit(loan)?;
        self.set(Activity::Working);
        self.counted();
        Ok(())
    }
    fn finish(&mut self) -> Result<(), TransportError> {
        self.set(Activity::Sending);
        self.inner.finish()
    }
    fn link(&self) -> &str {
        self.inner.link()
    }
}

impl<M: Message, T: Receiver<M>> Receiver<M> for Tracked<T> {
    type Guard = T::Guard;

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received<Self::Guard>>, TransportError> {
        self.set(Activity::Receiving);
        // Still waiting when nothing came: the stage will wait again at once.
        let message = self.inner.recv(timeout)?;
        if message.is_some() {
            self.set(Activity::Working);
            self.counted();
        }
        Ok(message)
    }
    fn link(&self) -> &str {
        self.inner.link()
    }
}

/// The progress file the supervisor made for this process, if any.
fn progress_file() -> Result<Option<Arc<ProgressFile>>> {
    match std::env::var_os(PROGRESS_ENV) {
        None => Ok(None),
        Some(path) => Ok(Some(Arc::new(ProgressFile::open(std::path::Path::new(&path))?))),
    }
}

/// True when the supervisor started this process.
fn supervised() -> bool {
    std::env::var_os(SUPERVISED_ENV).is_some()
}

/// Write a recording, binary for a `.bin` name, else CSV increments.
pub fn write_recording(path: &std::path::Path, recording: &sinscal::recording::Recording) -> Result<()> {
    let binary = path.extension().is_some_and(|e| e == "bin");
    if binary {
        sinscal::recording::write_binary(path, recording)?;
    } else {
        sinscal::recording::write_csv(path, recording, sinscal::recording::CsvForm::Increments)?;
    }
    Ok(())
}

/// How the estimator's progress file starts when the filter diverged; the message follows.
pub const DIVERGED_PREFIX: &str = "diverged: ";

/// Link name of the baseline hop.
pub const BASELINE_LINK: &str = "baseline";

/// What the baseline service writes: the latency of its bare hop.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BaselineResult {
    pub hop: sinscal::report::LatencySummary,
}

/// What a service started by hand waits for, by service.
fn waiting_for(service: Service) -> &'static str {
    match service {
        Service::ImuSim | Service::Replay => "waiting for sinscal-compensator to connect to link \"raw\" (and for the baseline or record tap, if asked)",
        Service::Compensator => "waiting for a source (sinscal-imu-sim or sinscal-replay) on link \"raw\", and for sinscal-navigator to connect to \"compensated\"",
        Service::Navigator => "waiting for sinscal-compensator on link \"compensated\", and for sinscal-estimator to connect to \"nav\"",
        Service::Estimator => "waiting for sinscal-navigator on link \"nav\", and for sinscal-compensator to connect to \"params\"",
        Service::Baseline => "waiting for a source started with --baseline on link \"baseline\"",
        Service::Record => "waiting for a source started with --record-tap on link \"raw-tap\"",
    }
}

/// Writes `text` to `path`, or to stdout; says where.
fn write_or_print(path: Option<&std::path::Path>, text: &str, what: &str) -> Result<String> {
    match path {
        Some(path) => {
            std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
            Ok(format!("wrote {what} to {}", path.display()))
        }
        None => {
            println!("{text}");
            Ok(format!("printed {what} on stdout"))
        }
    }
}

/// Run one service to the end of the stream; returns what it wrote, in words.
pub fn run(command: &ServiceCommand) -> Result<String> {
    let service = command.service();
    set_process_name(service.process_name());
    let link_args = command.link();
    let pipeline = PipelineName::new(&link_args.pipeline).context("--pipeline")?;
    let load = |c: &ConfigArgs| c.overrides.load(&c.config).with_context(|| format!("{}: configuration", service.process_name()));
    // Configuration errors first, before anything waits on a link.
    let loaded = match command {
        ServiceCommand::ImuSim(ImuSimArgs { source, .. }) | ServiceCommand::Replay(ReplayArgs { source, .. }) => Some(load(&source.config)?),
        ServiceCommand::Navigator(a) => Some(load(&a.config)?),
        ServiceCommand::Estimator(a) => Some(load(&a.config)?),
        ServiceCommand::Record(a) => Some(load(&a.config)?),
        ServiceCommand::Compensator(_) | ServiceCommand::Baseline(_) => None,
    };
    let progress = progress_file()?;
    let env = IoxEnv::new(&pipeline, &IoxOptions::new())?;
    let ctx = IpcContext::new(&env, service.node_name())?;
    if !supervised() {
        eprintln!("{}: pipeline {pipeline}: {}", service.process_name(), waiting_for(service));
    }
    let wait = if link_args.spin { WaitMode::Spin } else { WaitMode::Event };
    let receiver = |link: Link| link.receiver_options().wait(wait);
    let config = || loaded.clone().context("no configuration");
    match command {
        ServiceCommand::ImuSim(_) | ServiceCommand::Replay(_) => {
            let config = config()?;
            let (source, pace_hz, realtime) = match command {
                ServiceCommand::ImuSim(a) => (&a.source, a.pace_hz, None),
                ServiceCommand::Replay(a) => (&a.source, None, a.realtime.then_some(a.speed.unwrap_or(1.0))),
                _ => unreachable!("matched above"),
            };
            // Streamed for every pass, never held: memory does not grow with the data.
            let (mut samples, rate_hz): (Box<dyn SampleSource>, f64) = match command {
                ServiceCommand::Replay(a) => {
                    let reader = crate::replay::open(&a.recording, &a.read)?;
                    let rate = reader.metadata().sample_rate_hz;
                    (Box::new(Replayed::new(reader, source.max_samples)), rate)
                }
                _ => (Box::new(Simulated::new(config.simulator()?, source.max_samples)), config.sample_rate_hz),
            };
            let pacing = pacing(pace_hz, realtime, rate_hz)?;
            // Receivers first, then senders: a sender waits for its receivers to connect.
            let mut verdicts = Tracked::new(&progress, ctx.receiver(Link::Passes.name(), receiver(Link::Passes))?);
            let mut tx = Tracked::new(&progress, ctx.sender(Link::Raw.name(), Link::Raw.sender_options())?);
            let tap = |wanted: bool, link: &str, peer: &str| -> Result<Option<_>> {
                Ok(if wanted { Some(ctx.sender::<RawBatchMsg>(link, Link::Raw.sender_options().peer(peer))?) } else { None })
            };
            let mut baseline = tap(source.baseline, BASELINE_LINK, BASELINE_STAGES[1])?;
            let mut record = tap(source.record_tap, RECORD_LINK, RECORD_NODE)?;
            let mut taps: Vec<&mut dyn CopySender<RawBatchMsg>> = Vec::new();
            taps.extend(baseline.as_mut().map(|t| t as &mut dyn CopySender<RawBatchMsg>));
            taps.extend(record.as_mut().map(|t| t as &mut dyn CopySender<RawBatchMsg>));
            let passes = run_source(samples.as_mut(), &mut verdicts, pacing, &mut tx, &mut taps)?;
            Ok(format!("published {} messages ({passes} pass(es)) on link \"raw\"", tx.count))
        }
        ServiceCommand::Record(a) => {
            let config = config()?;
            let mut rx = Tracked::new(&progress, ctx.receiver::<RawBatchMsg>(RECORD_LINK, Link::Raw.receiver_options().wait(wait))?);
            let samples = run_recorder(&mut rx, DEFAULT_IDLE_TIMEOUT)?;
            let recording = sinscal::recording::Recording {
                metadata: sinscal::recording::RecordingMetadata::for_config(&config, format!("sinscal-record of pipeline {pipeline}")),
                samples,
            };
            write_recording(&a.out, &recording)?;
            Ok(format!("wrote {} samples to {}", recording.samples.len(), a.out.display()))
        }
        ServiceCommand::Baseline(a) => {
            let options = Link::Raw.receiver_options().wait(wait);
            let mut rx = Tracked::new(&progress, ctx.receiver::<RawBatchMsg>(BASELINE_LINK, options)?);
            let latency = run_baseline(&mut rx, DEFAULT_IDLE_TIMEOUT)?;
            let hop = baseline_hop(&latency);
            let text = serde_json::to_string_pretty(&BaselineResult { hop })?;
            write_or_print(a.result.as_deref(), &text, "the baseline hop's latency")
        }
        ServiceCommand::Compensator(_) => {
            // Receivers first, then senders: a sender waits for its receivers to connect.
            let mut rx = Tracked::new(&progress, ctx.receiver(Link::Raw.name(), receiver(Link::Raw))?);
            let mut params = Tracked::new(&progress, ctx.receiver(Link::Params.name(), receiver(Link::Params))?);
            let mut tx = Tracked::new(&progress, ctx.sender(Link::Compensated.name(), Link::Compensated.sender_options())?);
            run_compensator(&mut rx, &mut params, &mut tx, DEFAULT_IDLE_TIMEOUT)?;
            Ok(format!("compensated {} messages from link \"raw\" onto \"compensated\" with {} parameter update(s)", tx.count, params.count))
        }
        ServiceCommand::Navigator(_) => {
            let config = config()?;
            let mut rx = Tracked::new(&progress, ctx.receiver(Link::Compensated.name(), receiver(Link::Compensated))?);
            let mut tx = Tracked::new(&progress, ctx.sender(Link::Nav.name(), Link::Nav.sender_options())?);
            run_navigator(config.navigator_settings()?, &mut rx, &mut tx, DEFAULT_IDLE_TIMEOUT)?;
            Ok(format!("navigated {} messages from link \"compensated\" onto \"nav\"", tx.count))
        }
        ServiceCommand::Estimator(a) => {
            let config = config()?;
            let mut rx = Tracked::new(&progress, ctx.receiver(Link::Nav.name(), receiver(Link::Nav))?);
            let mut params = Tracked::new(&progress, ctx.sender(Link::Params.name(), Link::Params.sender_options())?);
            let mut verdicts = Tracked::new(&progress, ctx.sender(Link::Passes.name(), Link::Passes.sender_options())?);
            let calibration = Calibration::from_config(&config)?;
            let mut bar: Box<dyn Progress> = match &a.progress {
                Some(path) => Box::new(FileProgress { path: path.clone() }),
                None => Box::new(crate::stages::Silent),
            };
            let late_threshold = a.late_threshold_us.map(|us| Duration::from_secs_f64(us.max(0.0) * 1e-6));
            let outcome = run_estimator(calibration, &mut rx, &mut params, &mut verdicts, DEFAULT_IDLE_TIMEOUT, late_threshold, bar.as_mut());
            // Tell the supervisor why, before this service's ports close and its neighbours
            // fail in turn; a write failure leaves the exit status to say it.
            if let (Err(error), Some(path)) = (&outcome, &a.progress) {
                if crate::is_divergence(error) {
                    let _ = std::fs::write(path, format!("{DIVERGED_PREFIX}{error:#}"));
                }
            }
            let mut outcome = outcome?;
            let mut wrote = Vec::new();
            if let Some(path) = &a.hlog {
                let mut file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
                outcome.latency.write_interval_log(&mut file)?;
                wrote.push(format!("wrote the latency log to {}", path.display()));
            }
            // The estimator never sees truth: the supervisor adds it for simulated runs.
            let result = CalibrationResult {
                samples: outcome.samples,
                data_seconds: outcome.data_seconds,
                transport: "iceoryx2".into(),
                latency_ns: crate::latency_summaries(&outcome.latency),
                late_samples: late_threshold.map(|_| outcome.late_samples),
                gravity: Some(config.gravity()),
                ..CalibrationResult::from_calibration(&outcome.calibration).context("no pass ran")?
            };
            let text = result.to_json()?;
            wrote.insert(0, write_or_print(a.result.as_deref(), &text, &format!("the result of {} pass(es) of {} samples", result.passes.len(), result.samples))?);
            Ok(wrote.join("; "))
        }
    }
}

/// The transport error at the root of `error`, if any.
fn transport_error(error: &anyhow::Error) -> Option<&TransportError> {
    error.chain().find_map(|e| e.downcast_ref::<TransportError>())
}

/// `main` of a service: run it, report a failure by the service's name. A service stopped
/// by SIGTERM / SIGINT (after dropping its iceoryx2 node) dies by SIGTERM, so a supervisor
/// blames the signal and not the service; one that failed because a peer died or left exits
/// with [`PEER_FAILED_EXIT_CODE`], so the supervisor blames the peer.
pub fn main_for(command: ServiceCommand) -> ExitCode {
    let name = command.service().process_name();
    match run(&command) {
        Ok(summary) => {
            if !supervised() {
                eprintln!("{name}: done: {summary}");
            }
            ExitCode::SUCCESS
        }
        Err(error) => {
            let cause = transport_error(&error);
            if cause.is_some_and(TransportError::is_termination) {
                if !supervised() {
                    eprintln!("{name}: stopped by a termination signal");
                }
                // SAFETY: restoring the default action and raising a signal have no memory
                // preconditions; the process ends here.
                unsafe {
                    libc::signal(libc::SIGTERM, libc::SIG_DFL);
                    libc::raise(libc::SIGTERM);
                }
            }
            eprintln!("{name}: error: {error:#}");
            match cause {
                Some(TransportError::PeerDead { .. } | TransportError::PeerGone { .. } | TransportError::PeerStalled { .. }) => {
                    ExitCode::from(PEER_FAILED_EXIT_CODE as u8)
                }
                _ => ExitCode::FAILURE,
            }
        }
    }
}

/// `main` of a `sinscal-<service>` binary: parse its own options `A` (and only those), run it.
pub fn main_with<A: clap::FromArgMatches + Args>(name: &'static str, about: &'static str, wrap: fn(A) -> ServiceCommand) -> ExitCode {
    let command = A::augment_args(clap::Command::new(name)).version(env!("CARGO_PKG_VERSION")).about(about);
    let args = A::from_arg_matches(&command.get_matches()).unwrap_or_else(|e| e.exit());
    main_for(wrap(args))
}
