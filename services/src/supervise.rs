//! The supervisor host: starts the four service processes of one pipeline, waits until
//! they are connected and done, shows progress, and collects the estimator's result.
//!
//! When a service dies or hangs, or Ctrl-C arrives, it names the service, stops the
//! rest (SIGTERM, then SIGKILL after a grace period), removes the pipeline's iceoryx2
//! resources, and fails. The services are started from this executable itself (its
//! hidden `service` subcommand, argv[0] and the process name set to the service's), so
//! their code is always the supervisor's; the `sinscal-<service>` binaries run the same
//! code by hand.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use sinscal::report::CalibrationResult;
use sinscal_pipeline::iox::{IoxEnv, IoxOptions, SignalHandling};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::supervisor::{Incident, Supervisor};

use crate::process::{BaselineResult, ConfigOverrides, Service};
use crate::replay::ReadArgs;

/// A service that reports no progress for this long counts as hung.
pub const HANG_TIMEOUT: Duration = Duration::from_secs(30);
/// Time between SIGTERM and SIGKILL when stopping the services.
pub const STOP_GRACE: Duration = Duration::from_secs(2);
/// Files of the run directory the estimator writes.
const RESULT_FILE: &str = "result.json";
const PROGRESS_FILE: &str = "progress";
const BASELINE_FILE: &str = "baseline.json";
/// How often the supervisor looks at its children.
const POLL_INTERVAL: Duration = Duration::from_millis(20);

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_interrupt(_signal: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Catch SIGINT and SIGTERM in the supervisor so it can stop and clean up first.
fn catch_interrupts() {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            libc::signal(signal, on_interrupt as extern "C" fn(libc::c_int) as libc::sighandler_t);
        }
    }
}

/// Where the samples come from.
#[derive(Clone, Debug)]
pub enum Source {
    /// The simulator of the config (`sinscal-imu-sim`).
    Simulator,
    /// A recording (`sinscal-replay`), paced at its rate times `speed` if `realtime`.
    Replay { recording: PathBuf, read: ReadArgs, realtime: bool, speed: f64 },
}

/// What to run.
#[derive(Clone, Debug)]
pub struct PipelineRun {
    pub source: Source,
    /// Also record the raw samples to this file (`sinscal-record`).
    pub record: Option<PathBuf>,
    pub config: PathBuf,
    /// Overrides of the config, passed to every service.
    pub overrides: ConfigOverrides,
    /// Passes the source publishes (the config's, or the override).
    pub passes: u32,
    /// Pipeline name; `None`: unique to this run.
    pub pipeline: Option<String>,
    pub spin: bool,
    /// Publish only the first N samples.
    pub max_samples: Option<u64>,
    /// Pace the source in real time at this rate.
    pub pace_hz: Option<f64>,
    /// Run the baseline hop beside the pipeline.
    pub baseline: bool,
    /// Count samples later than this end to end, us.
    pub late_threshold_us: Option<f64>,
    /// Write the HdrHistogram interval log here.
    pub hlog: Option<PathBuf>,
    /// Show a progress bar (on a terminal).
    pub show_progress: bool,
    /// Samples per pass, for the progress bar.
    pub samples_per_pass: u64,
}

/// A scratch directory for one pipeline's result file, removed when dropped.
struct RunDirectory(PathBuf);

impl RunDirectory {
    fn new(pipeline: &PipelineName) -> Result<Self> {
        let path = std::env::temp_dir().join(format!("sinscal-{pipeline}"));
        std::fs::create_dir_all(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(RunDirectory(path))
    }
}

impl Drop for RunDirectory {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn service_command(exe: &Path, service: Service, run: &PipelineRun, pipeline: &PipelineName, directory: &Path) -> Command {
    let mut command = Command::new(exe);
    std::os::unix::process::CommandExt::arg0(&mut command, service.process_name());
    command
        .args(["service", service.arg(), "--pipeline", pipeline.as_str()])
        .args(run.overrides.to_args())
        .arg("--config")
        .arg(&run.config)
        .env(crate::process::SUPERVISED_ENV, "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    if run.spin {
        command.arg("--spin");
    }
    match service {
        Service::ImuSim | Service::Replay => {
            if let Source::Replay { recording, read, realtime, speed } = &run.source {
                command.arg("--recording").arg(recording).args(read.to_args());
                if *realtime {
                    command.args(["--realtime", "--speed", &speed.to_string()]);
                }
            }
            if run.record.is_some() {
                command.arg("--record-tap");
            }
            if let Some(n) = run.max_samples {
                command.args(["--max-samples", &n.to_string()]);
            }
            if let Some(rate) = run.pace_hz {
                command.args(["--pace-hz", &rate.to_string()]);
            }
            if run.baseline {
                command.arg("--baseline");
            }
        }
        Service::Estimator => {
            command.arg("--result").arg(directory.join(RESULT_FILE)).arg("--progress").arg(directory.join(PROGRESS_FILE));
            if let Some(hlog) = &run.hlog {
                command.arg("--hlog").arg(hlog);
            }
            if let Some(us) = run.late_threshold_us {
                command.args(["--late-threshold-us", &us.to_string()]);
            }
        }
        Service::Baseline => {
            command.arg("--result").arg(directory.join(BASELINE_FILE));
        }
        Service::Record => {
            if let Some(out) = &run.record {
                command.arg("--out").arg(out);
            }
        }
        Service::Compensator | Service::Navigator => {}
    }
    command
}

/// What a pipeline run produced.
pub struct PipelineOutcome {
    /// The estimator's result (`wall_seconds` and `truth` left for the caller).
    pub result: CalibrationResult,
    /// The baseline hop, when it ran.
    pub baseline: Option<BaselineResult>,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path, who: &str) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("the {who} wrote no result to {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a {who} result", path.display()))
}

fn progress_bar(run: &PipelineRun) -> ProgressBar {
    if !run.show_progress {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(run.samples_per_pass * run.passes as u64);
    let style = ProgressStyle::with_template("{spinner} pass {msg} [{bar:40}] {pos}/{len} samples, {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}

/// Run the pipeline to its result.
pub fn run(run: &PipelineRun) -> Result<PipelineOutcome> {
    catch_interrupts();
    let pipeline = match &run.pipeline {
        Some(name) => PipelineName::new(name).context("--pipeline")?,
        None => PipelineName::unique(),
    };
    let env = IoxEnv::new(&pipeline, &IoxOptions::new().signal_handling(SignalHandling::Untouched))?;
    // A named pipeline may have been left behind by a crashed run: clean it first.
    env.remove_dead_nodes().map_err(|e| anyhow!("pipeline {pipeline}: {e}"))?;
    let directory = RunDirectory::new(&pipeline)?;
    let result_path = directory.0.join(RESULT_FILE);
    let progress_path = directory.0.join(PROGRESS_FILE);
    let exe = std::env::current_exe().context("cannot find this executable to start the services")?;

    let mut supervisor = Supervisor::new().grace(STOP_GRACE).poll_interval(POLL_INTERVAL);
    let source = match run.source {
        Source::Simulator => Service::ImuSim,
        Source::Replay { .. } => Service::Replay,
    };
    let pipeline_services = [source, Service::Compensator, Service::Navigator, Service::Estimator];
    let extras = [run.baseline.then_some(Service::Baseline), run.record.as_ref().map(|_| Service::Record)];
    for service in pipeline_services.into_iter().chain(extras.into_iter().flatten()) {
        let mut command = service_command(&exe, service, run, &pipeline, &directory.0);
        supervisor.spawn(service.process_name(), &mut command)?;
    }
    let estimator = Service::Estimator.process_name();
    supervisor.set_hang_timeout(estimator, Some(HANG_TIMEOUT))?;

    let bar = progress_bar(run);
    let outcome = watch(&mut supervisor, &progress_path, &bar, run.samples_per_pass);
    bar.finish_and_clear();
    let (_, removed) = supervisor.stop_and_clean(&env).map_err(|e| anyhow!("pipeline {pipeline}: cleaning up: {e}"))?;
    if let Err(error) = outcome {
        let cleaned = if removed.dead_nodes.is_empty() && removed.files.is_empty() {
            String::new()
        } else {
            format!(" (removed {} stale node(s), {} file(s))", removed.dead_nodes.len(), removed.files.len())
        };
        return Err(error.context(format!("pipeline {pipeline} failed; every service stopped{cleaned}")));
    }
    let result = read_json(&result_path, "estimator")?;
    let baseline = match run.baseline {
        true => Some(read_json(&directory.0.join(BASELINE_FILE), "baseline")?),
        false => None,
    };
    Ok(PipelineOutcome { result, baseline })
}

/// Watch the children until all ended cleanly, one failed, or an interrupt arrived.
fn watch(supervisor: &mut Supervisor, progress: &Path, bar: &ProgressBar, samples_per_pass: u64) -> Result<()> {
    let estimator = Service::Estimator.process_name();
    let started = Instant::now();
    let mut last = String::new();
    loop {
        let now = std::fs::read_to_string(progress).unwrap_or_default();
        if now != last {
            supervisor.note_progress(estimator)?;
            let mut words = now.split_whitespace().map(|w| w.parse::<u64>().ok());
            if let (Some(Some(pass)), Some(Some(done))) = (words.next(), words.next()) {
                bar.set_message(format!("{}", pass + 1));
                bar.set_position(pass * samples_per_pass + done.min(samples_per_pass));
            }
            last = now;
        }
        if INTERRUPTED.load(Ordering::SeqCst) {
            bail!("interrupted after {:.1} s", started.elapsed().as_secs_f64());
        }
        if let Some(incident) = supervisor.poll()?.into_iter().min_by_key(|i| i.blame_rank()) {
            // A child killed or hung is the cause; otherwise a divergence the estimator
            // reported is, whichever of the exits (it and its neighbours) came first.
            let report = std::fs::read_to_string(progress).unwrap_or_default();
            match report.strip_prefix(crate::process::DIVERGED_PREFIX) {
                Some(message) if matches!(incident, Incident::Died { signal: None, .. }) => bail!("service {estimator} failed: {message}"),
                _ => bail!("service {incident}"),
            }
        }
        if supervisor.running().is_empty() {
            return Ok(());
        }
        std::thread::sleep(POLL_INTERVAL);
    }
}
