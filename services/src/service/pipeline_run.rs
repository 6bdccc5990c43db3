//! The supervisor host: starts the four service processes of one pipeline, waits until
//! they are connected and done, shows progress, and collects the estimator's result.
//!
//! When a service dies or hangs, or Ctrl-C arrives, it names the service, stops the
//! rest (SIGTERM, then SIGKILL after a grace period), removes the pipeline's iceoryx2
//! resources, and fails. The services are started from this executable itself (its
//! hidden `service` subcommand, argv[0] and the process name set to the service's), so
//! their code is always the supervisor's; the `sinscal-<service>` binaries run the same
//! code by hand.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use sinscal::calibration::passes::Passes;
use sinscal::report::CalibrationResult;
use sinscal_pipeline::host::supervised::incident::Incident;
use sinscal_pipeline::host::supervised::progress_file::ProgressFile;
use sinscal_pipeline::host::supervised::Supervisor;
use sinscal_pipeline::iox::files::{free_bytes, SHM_NEEDED_BYTES};
use sinscal_pipeline::iox::{pipelines_with_files, CleanupError, IoxEnv, IoxOptions, NodeLiveness, RemovalReport, SignalHandling};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::run_state;

use crate::options::overrides::ConfigOverrides;
use crate::options::pacing::{check_pace_hz, check_speed};
use crate::options::recording::ReadArgs;
use crate::outputs::progress_bars::{PassBars, Printer, Verbosity};
use crate::service::entry::{BaselineResult, PROGRESS_ENV};
use crate::service::roles::Service;
use sinscal_pipeline::protocol::Progress;

pub mod run_directory;

use run_directory::{check_shared_memory, describe_removal, sweep_dead_runs, RunDirectory};

/// A service that reports no progress for this long (plus [`PACING_PERIODS`] sample periods
/// of a paced source) counts as hung. Shorter than the transport's 30 s stall timeout, so a
/// stopped stage is found before its neighbours give up on it.
pub const HANG_TIMEOUT: Duration = Duration::from_secs(20);
/// Environment variable that replaces [`HANG_TIMEOUT`] once a service has made its first
/// progress, in seconds (tests; start-up work such as simulating the scheme keeps
/// [`HANG_TIMEOUT`]).
pub const HANG_TIMEOUT_ENV: &str = "SINSCAL_HANG_TIMEOUT_S";
/// Sample periods of a paced source a service may spend without a message, on top of
/// [`HANG_TIMEOUT`]: a source paced at 2 Hz is not hung because it sends twice a second.
pub const PACING_PERIODS: f64 = 10.0;
/// Time between SIGTERM and SIGKILL when stopping the services.
pub const STOP_GRACE: Duration = Duration::from_secs(2);
/// Files of the run directory the estimator writes.
const RESULT_FILE: &str = "result.json";
const PROGRESS_FILE: &str = "progress";
const BASELINE_FILE: &str = "baseline.json";
/// How often the supervisor looks at its children.
const POLL_INTERVAL: Duration = Duration::from_millis(20);
/// File of a run directory that the run's supervisor holds locked (flock) while it lives,
/// with its pid in it: a lock nobody holds is a dead run.
const LOCK_FILE: &str = "supervisor.lock";
/// iceoryx2 files of a pipeline with no run directory (a run by hand, or by an older
/// sinscal) are removed only when all its nodes are dead and its files are this old.
pub const ABANDONED_MIN_AGE: Duration = Duration::from_secs(60);
/// How often a claim of a pipeline name retries while a sweep holds its dead run's lock.
const CLAIM_ATTEMPTS: u32 = 40;
const CLAIM_RETRY: Duration = Duration::from_millis(50);

/// The signal that interrupted the supervisor, 0 for none.
static INTERRUPTED: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_interrupt(signal: libc::c_int) {
    INTERRUPTED.store(signal, Ordering::SeqCst);
}

/// Catch SIGINT, SIGTERM and SIGHUP in the supervisor so it can stop and clean up first.
fn catch_interrupts() {
    for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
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
    /// A recording (`sinscal-replay`), paced at its rate times `speed` if `realtime`; `online`:
    /// only the first pass paced, kept in a buffer in the run directory for the later passes.
    Replay { recording: PathBuf, read: ReadArgs, realtime: bool, speed: f64, online: bool },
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
    /// Passes the calibration runs (the config's, or the override), for the progress bar.
    pub passes: Passes,
    /// The estimator runs the gyro-bias pre-calibration in stream pass 0 (for the progress bar).
    pub precalibrates: bool,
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
    /// Write every late sample's stamps here (`sinscal latency --trace`).
    pub late_trace: Option<PathBuf>,
    /// Progress bars (or lines) at this verbosity; `None`: none, and the services' lines go
    /// straight to stderr.
    pub progress: Option<Verbosity>,
    /// Samples per pass, for the progress bar.
    pub samples_per_pass: u64,
    /// The estimator writes its history here (`--history`), every N-th row.
    pub history: Option<(PathBuf, u64)>,
    /// Real-time scheduling (`--rt`): SCHED_FIFO per stage, locked memory, and the CPUs of
    /// `--cpu-affinity` (none, one for all, or one per stage).
    pub rt: Option<Vec<usize>>,
}

/// The arguments of one service, as `sinscal service <name>` takes them.
fn service_command(exe: &Path, service: Service, run: &PipelineRun, pipeline: &PipelineName, directory: &Path) -> Command {
    let mut command = Command::new(exe);
    std::os::unix::process::CommandExt::arg0(&mut command, service.process_name());
    command
        .args(["service", service.arg(), "--pipeline", pipeline.as_str()])
        .env(crate::options::config_file::SUPERVISED_ENV, "1")
        .env(PROGRESS_ENV, progress_path(directory, service))
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    if run.spin {
        command.arg("--spin");
    }
    if let Some(cpus) = &run.rt {
        command.args(["--rt-priority", &crate::service::realtime::priority_of(service).to_string()]);
        if let Some(cpu) = crate::service::realtime::cpu_of(service, cpus) {
            command.args(["--cpu", &cpu.to_string()]);
        }
    }
    let with_config = |command: &mut Command| {
        command.arg("--config").arg(&run.config).args(run.overrides.to_args(service.override_groups()));
    };
    match service {
        Service::ImuSim | Service::Replay => {
            with_config(&mut command);
            if let Source::Replay { recording, read, realtime, speed, online } = &run.source {
                command.arg("--recording").arg(recording).args(read.to_args());
                if *realtime {
                    command.args(["--realtime", "--speed", &speed.to_string()]);
                }
                if *online {
                    command
                        .arg("--online-buffer")
                        .arg(directory.join(crate::service::online_buffer::BUFFER_FILE))
                        .args(["--online-samples", &run.samples_per_pass.to_string()]);
                }
            }
            if run.record.is_some() {
                command.arg("--record-tap");
            }
            if let Some(n) = run.max_samples {
                command.args(["--max-samples", &n.to_string()]);
            }
            // Only the simulator takes a pace; a replay is paced by --realtime.
            if let (Service::ImuSim, Some(rate)) = (service, run.pace_hz) {
                command.args(["--pace-hz", &rate.to_string()]);
            }
            if run.baseline {
                command.arg("--baseline");
            }
        }
        Service::Estimator => {
            with_config(&mut command);
            command.arg("--result").arg(directory.join(RESULT_FILE)).arg("--progress").arg(directory.join(PROGRESS_FILE));
            command.args(["--samples-per-pass", &run.samples_per_pass.to_string()]);
            if let Some(hlog) = &run.hlog {
                command.arg("--hlog").arg(hlog);
            }
            if let Some(us) = run.late_threshold_us {
                command.args(["--late-threshold-us", &us.to_string()]);
                if let Some(path) = &run.late_trace {
                    command.arg("--late-trace").arg(path);
                }
            }
            if let Some((path, every)) = &run.history {
                command.arg("--history").arg(path).args(["--history-every", &every.to_string()]);
            }
            if matches!(run.source, Source::Replay { online: true, .. }) {
                command.arg("--online");
            }
        }
        Service::Baseline => {
            command.arg("--result").arg(directory.join(BASELINE_FILE));
        }
        Service::Record => {
            with_config(&mut command);
            if let Some(out) = &run.record {
                command.arg("--out").arg(out);
            }
        }
        Service::Navigator | Service::Compensator => with_config(&mut command),
    }
    command
}

fn progress_path(directory: &Path, service: Service) -> PathBuf {
    directory.join(format!("progress.{}", service.arg()))
}

/// How long a service may go without a message: [`HANG_TIMEOUT`] (or [`HANG_TIMEOUT_ENV`])
/// plus [`PACING_PERIODS`] sample periods of a paced source.
fn hang_timeout(run: &PipelineRun) -> Result<Duration> {
    let base = match std::env::var(HANG_TIMEOUT_ENV) {
        Ok(text) => {
            let seconds: f64 = text
                .parse()
                .ok()
                .filter(|s: &f64| s.is_finite() && *s > 0.0 && *s < 1e6)
                .ok_or_else(|| anyhow!("{HANG_TIMEOUT_ENV}={text}: must be a number of seconds in (0, 1e6)"))?;
            Duration::from_secs_f64(seconds)
        }
        Err(_) => HANG_TIMEOUT,
    };
    let pace_hz = match &run.source {
        Source::Replay { realtime: true, speed, .. } => {
            let rate = run.overrides.load(&run.config)?.sample_rate_hz;
            Some(check_pace_hz(rate * check_speed(*speed)?, "the recorded rate times --speed:")?)
        }
        _ => run.pace_hz.map(|rate| check_pace_hz(rate, "pace")).transpose()?,
    };
    Ok(base + pace_hz.map_or(Duration::ZERO, |rate| Duration::from_secs_f64(PACING_PERIODS / rate)))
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

/// Run the pipeline to its result.
pub fn run(run: &PipelineRun) -> Result<PipelineOutcome> {
    catch_interrupts();
    let pipeline = match &run.pipeline {
        Some(name) => PipelineName::new(name).context("--pipeline")?,
        None => PipelineName::unique(),
    };
    let timeout = hang_timeout(run)?;
    // First, so a name too long for the event sockets is refused before anything is made.
    let env = IoxEnv::new(&pipeline, &IoxOptions::new().signal_handling(SignalHandling::Untouched)).context("--pipeline")?;
    let directory = RunDirectory::claim(&pipeline)?;
    // A dead run's leftovers are this user's state changing under them: said by default.
    for line in sweep_dead_runs(&pipeline) {
        tracing::warn!("sinscal: {line}");
    }
    // After the sweep, which may have freed some.
    check_shared_memory(Path::new(sinscal_pipeline::iox::SHM_DIR), SHM_NEEDED_BYTES)?;
    // No other supervisor holds the name; services started by hand may still use it.
    let alive: Vec<String> = env
        .nodes()?
        .into_iter()
        .filter(|n| n.liveness == NodeLiveness::Alive && n.name != sinscal_pipeline::live::OBSERVER_NODE)
        .map(|n| format!("{} (pid {})", n.name, n.pid.map_or("?".into(), |p| p.to_string())))
        .collect();
    if !alive.is_empty() {
        bail!("pipeline {pipeline} is in use by live iceoryx2 node(s) {}: stop them, or choose another --pipeline name", alive.join(", "));
    }
    // A run of this name that died left its resources: remove them first.
    let removed = env.remove_all().map_err(|e| anyhow!("pipeline {pipeline}: {e}"))?;
    if let Some(what) = describe_removal(&removed) {
        tracing::info!("sinscal: removed what a dead run of pipeline {pipeline} left: {what}");
    }
    let result_path = directory.path.join(RESULT_FILE);
    let progress_path_bar = directory.path.join(PROGRESS_FILE);
    let exe = std::env::current_exe().context("cannot find this executable to start the services")?;

    let mut supervisor = Supervisor::new().grace(STOP_GRACE).poll_interval(POLL_INTERVAL);
    let source = match run.source {
        Source::Simulator => Service::ImuSim,
        Source::Replay { .. } => Service::Replay,
    };
    let pipeline_services = [source, Service::Compensator, Service::Navigator, Service::Estimator];
    let extras = [run.baseline.then_some(Service::Baseline), run.record.as_ref().map(|_| Service::Record)];
    let mut bars = PassBars::new(run.progress.unwrap_or(Verbosity::Quiet), run.passes, run.samples_per_pass).with_precalibration(run.precalibrates);
    // With bars, the services' stderr comes through one pipe to a thread that prints each
    // whole line with the bars suspended; each service writes a line in one write (at most
    // PIPE_BUF bytes are atomic), so lines never mix.
    let (lines, services_stderr) = match run.progress {
        Some(verbosity) => {
            let (reader, writer) = std::io::pipe().context("cannot make the pipe for the services' messages")?;
            (Some(spawn_line_printer(reader, bars.printer(), verbosity)), Some(writer))
        }
        None => (None, None),
    };
    for service in pipeline_services.into_iter().chain(extras.into_iter().flatten()) {
        let progress = ProgressFile::create(&progress_path(&directory.path, service))?;
        let mut command = service_command(&exe, service, run, &pipeline, &directory.path);
        if run.progress == Some(Verbosity::Verbose) {
            command.env(crate::service::entry::VERBOSE_ENV, "1");
        }
        if let Some(writer) = &services_stderr {
            command.stderr(writer.try_clone().context("cannot share the services' message pipe")?);
        }
        supervisor.spawn(service.process_name(), &mut command)?;
        supervisor.watch_progress(service.process_name(), progress, timeout, HANG_TIMEOUT)?;
    }
    // The children hold the pipe now: the printer ends when the last of them has exited.
    drop(services_stderr);

    let outcome = watch(&mut supervisor, &progress_path_bar, &mut bars);
    if outcome.is_ok() {
        bars.finish();
    }
    let (_, removed) = supervisor.stop_and_clean(&env).map_err(|e| anyhow!("pipeline {pipeline}: cleaning up: {e}"))?;
    if let Some(lines) = lines {
        // Every child has exited, so the pipe is closed and the printer has printed all.
        let _ = lines.join();
    }
    if let Err(error) = outcome {
        let cleaned = describe_removal(&removed).map(|what| format!(" (removed {what})")).unwrap_or_default();
        return Err(error.context(format!("pipeline {pipeline} failed; every service stopped{cleaned}")));
    }
    let result = read_json(&result_path, "estimator")?;
    let baseline = match run.baseline {
        true => Some(read_json(&directory.path.join(BASELINE_FILE), "baseline")?),
        false => None,
    };
    Ok(PipelineOutcome { result, baseline })
}

/// Watch the children until all ended cleanly, one failed, or an interrupt arrived.
/// Prints every line the services write (all of them when verbose; otherwise only what
/// is not a routine "waiting for" or "done" line) through `printer`, until the pipe closes.
fn spawn_line_printer(reader: std::io::PipeReader, printer: Printer, verbosity: Verbosity) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        for line in std::io::BufRead::lines(std::io::BufReader::new(reader)) {
            let Ok(line) = line else { break };
            let routine = line.contains(": pipeline ") && line.contains("waiting for") || line.contains(": done: ");
            if verbosity == Verbosity::Verbose || (!routine && verbosity > Verbosity::Quiet) || line.contains("error") {
                printer.line(&line);
            }
        }
    })
}

fn watch(supervisor: &mut Supervisor, progress: &Path, bars: &mut PassBars) -> Result<()> {
    let estimator = Service::Estimator.process_name();
    let started = Instant::now();
    let mut last = String::new();
    loop {
        let now = std::fs::read_to_string(progress).unwrap_or_default();
        if now != last {
            let mut words = now.split_whitespace().map(|w| w.parse::<u64>().ok());
            if let (Some(Some(pass)), Some(Some(done))) = (words.next(), words.next()) {
                // `<pass> 0`: pass `pass - 1` ended (whether another follows, only the next
                // report says: a bar started here would show an extra pass of `--passes auto`).
                match (pass.checked_sub(1), done) {
                    (Some(ended), 0) => bars.pass_done(ended as u32),
                    _ if pass < u64::from(bars.passes()) => bars.pass_progress(pass as u32, done),
                    _ => {}
                }
            }
            last = now;
        }
        let signal = INTERRUPTED.load(Ordering::SeqCst);
        if signal != 0 {
            bail!("interrupted by {} after {:.1} s", sinscal_pipeline::host::supervised::incident::signal_name(signal), started.elapsed().as_secs_f64());
        }
        if let Some(incident) = supervisor.poll_blamed()? {
            // A child killed or hung is the cause; otherwise a divergence the estimator
            // reported is, whichever of the exits (it and its neighbours) came first.
            let report = std::fs::read_to_string(progress).unwrap_or_default();
            match report.strip_prefix(crate::service::entry::DIVERGED_PREFIX) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_little_shared_memory_is_refused_naming_the_directory_and_sizes() {
        let error = check_shared_memory(Path::new("/dev/shm"), u64::MAX).unwrap_err().to_string();
        assert!(error.contains("/dev/shm has") && error.contains("MB free") && error.contains("needs about"), "{error}");
        check_shared_memory(Path::new("/dev/shm"), 0).unwrap();
    }
}
