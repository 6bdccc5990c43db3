//! The service processes: each stage in its own process, its ends of the links on
//! iceoryx2. The same entry serves the thin `sinscal-<service>` binaries (to run by hand,
//! one terminal each) and the supervisor, which starts them from the `sinscal` binary
//! itself so that the service code always matches the supervisor's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use sinscal::calibration::Calibration;
use sinscal::alignment::AlignmentMethod;
use sinscal::config::{Config, ConfigOrigin, MAX_HEIGHT_M, MAX_LATITUDE_DEG};
use sinscal::report::CalibrationResult;
use sinscal_pipeline::iox::{IoxEnv, IoxOptions};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::topology::{Link, Stage};
use sinscal_pipeline::transport::ipc::IpcContext;
use sinscal_pipeline::transport::WaitMode;

use std::time::Duration;

use sinscal_pipeline::transport::Sender;
use sinscal_pipeline::wire::RawBatchMsg;

use crate::replay::ReadArgs;
use crate::stages::{baseline_hop, run_baseline, run_recorder, run_compensator, run_estimator, run_navigator, run_source, Pacing, Progress, BASELINE_STAGES, DEFAULT_IDLE_TIMEOUT};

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
    /// Number of passes (overrides the config).
    #[arg(long)]
    pub passes: Option<u32>,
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
        SAID.call_once(|| eprintln!("sinscal: {} not found from {}; using the built-in copy of the shipped config", path.display(), std::env::current_dir().map(|d| d.display().to_string()).unwrap_or_else(|_| "here".into())));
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
            if !(1..=50).contains(&passes) {
                bail!("--passes {passes}: must be in [1, 50]");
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
        args
    }
}

/// Command-line options every service takes.
#[derive(Args, Clone, Debug)]
pub struct ServiceArgs {
    /// Pipeline name: every service of one pipeline must use the same one.
    #[arg(long)]
    pub pipeline: String,
    /// Run configuration (TOML).
    #[arg(long, default_value = "config/swing.toml")]
    pub config: PathBuf,
    #[command(flatten)]
    pub overrides: ConfigOverrides,
    /// Source: publish only the first N samples of the scheme.
    #[arg(long)]
    pub max_samples: Option<u64>,
    /// Source: pace the samples in real time at this rate, Hz (default: as fast as possible).
    #[arg(long)]
    pub pace_hz: Option<f64>,
    /// Source: also publish every sample on the bare baseline link.
    #[arg(long)]
    pub baseline: bool,
    /// Source: also publish every sample on the record tap link, for a `sinscal-record`.
    #[arg(long)]
    pub record_tap: bool,
    /// Replay: the recording to publish (CSV or binary).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Replay: pace the samples in real time at the recorded rate.
    #[arg(long)]
    pub realtime: bool,
    /// Replay: with --realtime, play this many times faster than recorded.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Record: write the recording here (.bin: binary; otherwise CSV increments).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Estimator: count samples whose end-to-end latency exceeds this, us.
    #[arg(long)]
    pub late_threshold_us: Option<f64>,
    /// Busy-poll for messages instead of sleeping on iceoryx2 events (latency runs).
    #[arg(long)]
    pub spin: bool,
    /// Estimator: write the result (JSON) here.
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// Estimator: write the latency histograms as an HdrHistogram interval log here.
    #[arg(long)]
    pub hlog: Option<PathBuf>,
    /// Estimator: keep `<pass> <samples done>` in this file for a supervisor to watch.
    #[arg(long)]
    pub progress: Option<PathBuf>,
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

/// The pacing a source was asked for.
fn pacing(args: &ServiceArgs, recorded_rate_hz: f64) -> Result<Pacing> {
    let rate_hz = match (args.pace_hz, args.realtime) {
        (Some(rate), _) => rate,
        (None, true) => {
            if !(args.speed.is_finite() && args.speed > 0.0) {
                bail!("--speed {}: must be > 0", args.speed);
            }
            recorded_rate_hz * args.speed
        }
        (None, false) => return Ok(Pacing::AsFastAsPossible),
    };
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("pace {rate_hz} Hz: must be > 0");
    }
    Ok(Pacing::RealTime { rate_hz })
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

/// Run one service to the end of the stream.
pub fn run(service: Service, args: &ServiceArgs) -> Result<()> {
    set_process_name(service.process_name());
    let config = args.overrides.load(&args.config).with_context(|| format!("{}: configuration", service.process_name()))?;
    let pipeline = PipelineName::new(&args.pipeline).context("--pipeline")?;
    let env = IoxEnv::new(&pipeline, &IoxOptions::new())?;
    let ctx = IpcContext::new(&env, service.node_name())?;
    let wait = if args.spin { WaitMode::Spin } else { WaitMode::Event };
    let receiver = |link: Link| link.receiver_options().wait(wait);
    let passes = config.calibration.passes;
    match service {
        Service::ImuSim | Service::Replay => {
            let limit = args.max_samples.unwrap_or(u64::MAX) as usize;
            let (raw, rate_hz): (Vec<_>, f64) = match service {
                Service::Replay => {
                    let path = args.recording.as_ref().context("--recording FILE is required")?;
                    let recording = crate::replay::load(path, &args.read)?;
                    let rate = recording.metadata.sample_rate_hz;
                    (recording.samples.into_iter().take(limit).collect(), rate)
                }
                _ => (config.simulator()?.take(limit).collect(), config.sample_rate_hz),
            };
            let pacing = pacing(args, rate_hz)?;
            let mut tx = ctx.sender(Link::Raw.name(), Link::Raw.sender_options())?;
            let tap = |wanted: bool, link: &str, peer: &str| -> Result<Option<_>> {
                Ok(if wanted { Some(ctx.sender::<RawBatchMsg>(link, Link::Raw.sender_options().peer(peer))?) } else { None })
            };
            let mut baseline = tap(args.baseline, BASELINE_LINK, BASELINE_STAGES[1])?;
            let mut record = tap(args.record_tap, RECORD_LINK, RECORD_NODE)?;
            let mut taps: Vec<&mut dyn Sender<RawBatchMsg>> = Vec::new();
            taps.extend(baseline.as_mut().map(|t| t as &mut dyn Sender<RawBatchMsg>));
            taps.extend(record.as_mut().map(|t| t as &mut dyn Sender<RawBatchMsg>));
            run_source(&raw, passes, pacing, &mut tx, &mut taps)
        }
        Service::Record => {
            let path = args.out.as_ref().context("--out FILE is required")?;
            let mut rx = ctx.receiver::<RawBatchMsg>(RECORD_LINK, Link::Raw.receiver_options().wait(wait))?;
            let samples = run_recorder(&mut rx, DEFAULT_IDLE_TIMEOUT)?;
            let recording = sinscal::recording::Recording {
                metadata: sinscal::recording::RecordingMetadata::for_config(&config, format!("sinscal-record of pipeline {}", args.pipeline)),
                samples,
            };
            write_recording(path, &recording)
        }
        Service::Baseline => {
            let options = Link::Raw.receiver_options().wait(wait);
            let mut rx = ctx.receiver::<RawBatchMsg>(BASELINE_LINK, options)?;
            let latency = run_baseline(&mut rx, DEFAULT_IDLE_TIMEOUT)?;
            let hop = baseline_hop(&latency);
            let text = serde_json::to_string_pretty(&BaselineResult { hop })?;
            match &args.result {
                Some(path) => std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?,
                None => println!("{text}"),
            }
            Ok(())
        }
        Service::Compensator => {
            // Receivers first, then senders: a sender waits for its receivers to connect.
            let mut rx = ctx.receiver(Link::Raw.name(), receiver(Link::Raw))?;
            let mut params = ctx.receiver(Link::Params.name(), receiver(Link::Params))?;
            let mut tx = ctx.sender(Link::Compensated.name(), Link::Compensated.sender_options())?;
            run_compensator(&mut rx, &mut params, &mut tx, DEFAULT_IDLE_TIMEOUT)
        }
        Service::Navigator => {
            let mut rx = ctx.receiver(Link::Compensated.name(), receiver(Link::Compensated))?;
            let mut tx = ctx.sender(Link::Nav.name(), Link::Nav.sender_options())?;
            run_navigator(config.navigator_settings()?, &mut rx, &mut tx, DEFAULT_IDLE_TIMEOUT)
        }
        Service::Estimator => {
            let mut rx = ctx.receiver(Link::Nav.name(), receiver(Link::Nav))?;
            let mut params = ctx.sender(Link::Params.name(), Link::Params.sender_options())?;
            let calibration = Calibration::from_config(&config)?;
            let mut progress: Box<dyn Progress> = match &args.progress {
                Some(path) => Box::new(FileProgress { path: path.clone() }),
                None => Box::new(crate::stages::Silent),
            };
            let late_threshold = args.late_threshold_us.map(|us| Duration::from_secs_f64(us.max(0.0) * 1e-6));
            let outcome = run_estimator(calibration, &mut rx, &mut params, DEFAULT_IDLE_TIMEOUT, late_threshold, progress.as_mut());
            // Tell the supervisor why, before this service's ports close and its neighbours
            // fail in turn; a write failure leaves the exit status to say it.
            if let (Err(error), Some(path)) = (&outcome, &args.progress) {
                if crate::is_divergence(error) {
                    let _ = std::fs::write(path, format!("{DIVERGED_PREFIX}{error:#}"));
                }
            }
            let mut outcome = outcome?;
            if let Some(path) = &args.hlog {
                let mut file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
                outcome.latency.write_interval_log(&mut file)?;
            }
            // The estimator never sees truth: the supervisor adds it for simulated runs.
            let result = CalibrationResult {
                estimate: outcome.calibration.estimate(),
                sigma: outcome.calibration.sigma().context("no pass ran")?,
                truth: None,
                passes: outcome.calibration.history().to_vec(),
                samples: outcome.samples,
                data_seconds: outcome.data_seconds,
                wall_seconds: 0.0,
                transport: "iceoryx2".into(),
                latency_ns: crate::latency_summaries(&outcome.latency),
                late_samples: late_threshold.map(|_| outcome.late_samples),
            };
            let text = result.to_json()?;
            match &args.result {
                Some(path) => std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?,
                None => println!("{text}"),
            }
            Ok(())
        }
    }
}

/// `main` of a service binary: run it, report a failure by the service's name.
pub fn main_for(service: Service, args: &ServiceArgs) -> ExitCode {
    match run(service, args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("{}: error: {error:#}", service.process_name());
            ExitCode::FAILURE
        }
    }
}
