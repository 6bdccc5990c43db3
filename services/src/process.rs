//! The service processes: each stage in its own process, its ends of the links on
//! iceoryx2. The same entry serves the thin `sinscal-<service>` binaries (to run by hand,
//! one terminal each) and the supervisor, which starts them from the `sinscal` binary
//! itself so that the service code always matches the supervisor's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::report::CalibrationResult;
use sinscal_pipeline::iox::{IoxEnv, IoxOptions};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::topology::{Link, Stage};
use sinscal_pipeline::transport::ipc::IpcContext;
use sinscal_pipeline::transport::WaitMode;

use crate::stages::{run_compensator, run_estimator, run_navigator, run_source, Progress, DEFAULT_IDLE_TIMEOUT};

/// The services, each one process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Service {
    ImuSim,
    Compensator,
    Navigator,
    Estimator,
}

impl Service {
    /// All pipeline services, in pipeline order.
    pub const ALL: [Service; 4] = [Service::ImuSim, Service::Compensator, Service::Navigator, Service::Estimator];

    /// The process name, as `ps` shows it.
    pub fn process_name(self) -> &'static str {
        match self {
            Service::ImuSim => "sinscal-imu-sim",
            Service::Compensator => "sinscal-compensator",
            Service::Navigator => "sinscal-navigator",
            Service::Estimator => "sinscal-estimator",
        }
    }

    /// The pipeline stage it hosts.
    pub fn stage(self) -> Stage {
        match self {
            Service::ImuSim => Stage::Imu,
            Service::Compensator => Stage::Compensator,
            Service::Navigator => Stage::Navigator,
            Service::Estimator => Stage::Estimator,
        }
    }

    /// The subcommand value naming it.
    pub fn arg(self) -> &'static str {
        match self {
            Service::ImuSim => "imu-sim",
            Service::Compensator => "compensator",
            Service::Navigator => "navigator",
            Service::Estimator => "estimator",
        }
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
    /// Number of passes (overrides the config; source and estimator must agree).
    #[arg(long)]
    pub passes: Option<u32>,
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

fn load_config(args: &ServiceArgs) -> Result<Config> {
    let mut config = Config::from_file(&args.config)?;
    if let Some(passes) = args.passes {
        if !(1..=50).contains(&passes) {
            bail!("--passes {passes}: must be in [1, 50]");
        }
        config.calibration.passes = passes;
    }
    Ok(config)
}

/// Run one service to the end of the stream.
pub fn run(service: Service, args: &ServiceArgs) -> Result<()> {
    set_process_name(service.process_name());
    let config = load_config(args).with_context(|| format!("{}: configuration", service.process_name()))?;
    let pipeline = PipelineName::new(&args.pipeline).context("--pipeline")?;
    let env = IoxEnv::new(&pipeline, &IoxOptions::new())?;
    let ctx = IpcContext::new(&env, service.stage().name())?;
    let wait = if args.spin { WaitMode::Spin } else { WaitMode::Event };
    let receiver = |link: Link| link.receiver_options().wait(wait);
    let passes = config.calibration.passes;
    match service {
        Service::ImuSim => {
            let raw: Vec<_> = config.simulator()?.collect();
            let mut tx = ctx.sender(Link::Raw.name(), Link::Raw.sender_options())?;
            run_source(&raw, passes, &mut tx)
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
            let mut outcome = run_estimator(calibration, &mut rx, &mut params, DEFAULT_IDLE_TIMEOUT, progress.as_mut())?;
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
            };
            let text = serde_json::to_string_pretty(&result)?;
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
