//! The service processes: each stage in its own process, its ends of the links on
//! iceoryx2. The same entry serves the thin `sinscal-<service>` binaries (to run by hand,
//! one terminal each) and the supervisor, which starts them from the `sinscal` binary
//! itself so that the service code always matches the supervisor's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use sinscal::calibration::Calibration;
use sinscal::report::CalibrationResult;
use sinscal_pipeline::iox::{IoxEnv, IoxOptions};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::transport::ipc::IpcContext;
use sinscal_pipeline::transport::WaitMode;

use std::time::Duration;

use std::sync::Arc;

use sinscal_pipeline::error::TransportError;
use sinscal_pipeline::host::processes::{StageProcess, Taps};
use sinscal_pipeline::host::supervised::incident::PEER_FAILED_EXIT_CODE;
use sinscal_pipeline::host::supervised::progress_file::ProgressFile;
use sinscal_pipeline::protocol::{baseline_hop, FeedbackPlan, Pacing, Progress, ProtocolError, Replayed, SampleSource, Silent, Simulated, DEFAULT_IDLE_TIMEOUT};

use crate::options::config_file::{say_line, SUPERVISED_ENV};
use crate::options::overrides::{overrides_of, ConfigOverrides};
use crate::options::pacing::{check_pace_hz, check_speed};
use crate::service::args::{BaselineArgs, CompensatorArgs, ConfigArgs, EstimatorArgs, ImuSimArgs, LinkArgs, NavigatorArgs, RecordArgs, ReplayArgs};
use crate::service::roles::Service;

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
/// Keeps `<pass> <samples done>` in a file for the supervisor's progress bar, written by a
/// thread of normal priority: a file write takes 0.1 to 3 ms (measured), which on the
/// estimator's own thread delayed the samples behind it (`benches/rt_trace.sh`).
struct FileProgress {
    tx: Option<std::sync::mpsc::Sender<String>>,
    writer: Option<std::thread::JoinHandle<()>>,
}

impl FileProgress {
    fn new(path: PathBuf) -> Self {
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        let writer = std::thread::spawn(move || {
            crate::service::realtime::normal_scheduling();
            while let Ok(mut text) = rx.recv() {
                // only the newest line matters
                while let Ok(newer) = rx.try_recv() {
                    text = newer;
                }
                let _ = sinscal_pipeline::run_state::write_private(&path, text);
            }
        });
        FileProgress { tx: Some(tx), writer: Some(writer) }
    }

    fn write(&self, text: String) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(text);
        }
    }
}

impl Drop for FileProgress {
    /// The last line is written before the service goes on (the supervisor reads it).
    fn drop(&mut self) {
        self.tx = None;
        if let Some(writer) = self.writer.take() {
            let _ = writer.join();
        }
    }
}

impl Progress for FileProgress {
    fn pass_progress(&mut self, pass: u32, done: u64) {
        self.write(format!("{pass} {done}\n"));
    }
    fn pass_done(&mut self, pass: u32) {
        self.write(format!("{} 0\n", pass + 1));
    }
}

/// The online buffer a replay was given, if any.
fn online_buffer(command: &ServiceCommand) -> Option<&std::path::Path> {
    match command {
        ServiceCommand::Replay(a) => a.online_buffer.as_deref(),
        _ => None,
    }
}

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

/// The progress file the supervisor made for this process, if any.
fn progress_file() -> Result<Option<Arc<ProgressFile>>> {
    match std::env::var_os(PROGRESS_ENV) {
        None => Ok(None),
        Some(path) => Ok(Some(Arc::new(ProgressFile::open(std::path::Path::new(&path))?))),
    }
}

/// True when the supervisor started this process.
/// Set by the supervisor of a `-v` run: its services say what they wait for and what they did.
pub const VERBOSE_ENV: &str = "SINSCAL_VERBOSE";

/// True when this service keeps its routine lines to itself (supervised, not verbose).
fn quiet_service() -> bool {
    supervised() && std::env::var_os(VERBOSE_ENV).is_none()
}

fn supervised() -> bool {
    std::env::var_os(SUPERVISED_ENV).is_some()
}

/// The format a recording's file name asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordingFormat {
    /// `.bin`: the native binary format.
    Binary,
    /// `.csv`: CSV increments.
    Csv,
}

/// The format of `path` by its extension, `.bin` or `.csv`; any other (`.BIN`, `.csv.gz`,
/// none) is refused by name rather than written as something it does not say.
pub fn recording_format(path: &std::path::Path) -> Result<RecordingFormat> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("bin") => Ok(RecordingFormat::Binary),
        Some("csv") => Ok(RecordingFormat::Csv),
        Some("gz") => bail!("{}: compressed recordings are not written; name it .csv or .bin (and compress it afterwards)", path.display()),
        Some(other) => bail!("{}: unknown extension .{other}; name it .bin (binary) or .csv (CSV increments)", path.display()),
        None => bail!("{}: no extension; name it .bin (binary) or .csv (CSV increments)", path.display()),
    }
}

/// Write a recording, binary for a `.bin` name, CSV increments for `.csv` ([`recording_format`]).
pub fn write_recording(path: &std::path::Path, recording: &sinscal::recording::Recording) -> Result<()> {
    let binary = recording_format(path)? == RecordingFormat::Binary;
    if binary {
        sinscal::recording::write_binary(path, recording)?;
    } else {
        sinscal::recording::write_csv(path, recording, sinscal::recording::CsvForm::Increments)?;
    }
    Ok(())
}

/// How the estimator's progress file starts when the filter diverged; the message follows.
pub const DIVERGED_PREFIX: &str = "diverged: ";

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
            sinscal::output_file::write_output(path, text).with_context(|| format!("cannot write {}", path.display()))?;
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
    for refused in crate::service::realtime::apply(&link_args.rt) {
        tracing::warn!("{}: --rt: {refused}", service.process_name());
    }
    let pipeline = PipelineName::new(&link_args.pipeline).context("--pipeline")?;
    let load = |c: &ConfigArgs, overrides: ConfigOverrides| overrides.load(&c.config).with_context(|| format!("{}: configuration", service.process_name()));
    // Configuration errors first, before anything waits on a link.
    let loaded = match command {
        ServiceCommand::ImuSim(a) => Some(load(&a.source.config, overrides_of(None, Some(&a.rate), Some(&a.site), None, None))?),
        ServiceCommand::Replay(a) => Some(load(&a.source.config, ConfigOverrides::default())?),
        ServiceCommand::Navigator(a) => Some(load(&a.config, overrides_of(None, None, Some(&a.site), Some(&a.navigation), None))?),
        ServiceCommand::Estimator(a) => Some(load(
            &a.config,
            ConfigOverrides { feedback: a.feedback.feedback, ..overrides_of(Some(&a.passes), None, Some(&a.site), Some(&a.navigation), Some(&a.filter)) },
        )?),
        ServiceCommand::Record(a) => Some(load(&a.config, overrides_of(None, Some(&a.rate), Some(&a.site), None, None))?),
        ServiceCommand::Compensator(a) => Some(load(&a.config, a.feedback.overrides())?),
        ServiceCommand::Baseline(_) => None,
    };
    let progress = progress_file()?;
    let env = IoxEnv::new(&pipeline, &IoxOptions::new())?;
    let ctx = IpcContext::new(&env, service.node_name())?;
    if !quiet_service() {
        say_line(&format!("{}: pipeline {pipeline}: {}", service.process_name(), waiting_for(service)));
    }
    let wait = if link_args.spin { WaitMode::Spin } else { WaitMode::Event };
    let stage = StageProcess::new(&ctx, wait, progress, DEFAULT_IDLE_TIMEOUT);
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
            let (mut samples, metadata): (Box<dyn SampleSource>, _) = match command {
                ServiceCommand::Replay(a) => {
                    let reader = crate::service::replay::open(&a.recording, &a.read)?;
                    let metadata = reader.metadata().clone();
                    (Box::new(Replayed::new(reader, source.max_samples)), metadata)
                }
                _ => (Box::new(Simulated::new(config.simulator()?, source.max_samples)), sinscal::recording::RecordingMetadata::for_config(&config, "simulated".into())),
            };
            let rate_hz = metadata.sample_rate_hz;
            let mut pacing = pacing(pace_hz, realtime, rate_hz)?;
            if let (ServiceCommand::Replay(a), Some(path), Pacing::RealTime { rate_hz }) = (command, online_buffer(command), pacing) {
                let count = a.online_samples.context("--online-buffer needs --online-samples (the samples of one pass)")?;
                let count = source.max_samples.map_or(count, |max| max.min(count));
                crate::service::online_buffer::check_buffer_room(path, count, a.online_buffer_max_mib)?;
                samples = Box::new(crate::service::online_buffer::Buffered::new(samples, path.to_path_buf(), metadata, count));
                pacing = Pacing::Online { rate_hz };
            }
            let (published, passes) = stage.source(samples.as_mut(), pacing, Taps { baseline: source.baseline, record: source.record_tap })?;
            Ok(format!("published {published} messages ({passes} pass(es)) on link \"raw\""))
        }
        ServiceCommand::Record(a) => {
            let config = config()?;
            let samples = stage.recorder()?;
            let mut metadata = sinscal::recording::RecordingMetadata::for_config(&config, format!("sinscal-record of pipeline {pipeline}"));
            // The tapped source's samples say whether they carry a temperature (a replayed
            // recording's, kept on the way); the writer refuses a mixture.
            metadata.has_temperature = sinscal::model::thermal::TemperatureSpan::of(samples.iter().map(|s| s.temperature_c)).is_some();
            let recording = sinscal::recording::Recording { metadata, samples };
            write_recording(&a.out, &recording)?;
            Ok(format!("wrote {} samples to {}", recording.samples.len(), a.out.display()))
        }
        ServiceCommand::Baseline(a) => {
            let hop = baseline_hop(&stage.baseline()?);
            let text = serde_json::to_string_pretty(&BaselineResult { hop })?;
            write_or_print(a.result.as_deref(), &text, "the baseline hop's latency")
        }
        ServiceCommand::Compensator(_) => {
            let config = config()?;
            let done = stage.compensator(FeedbackPlan::of(&Calibration::from_config(&config)?))?;
            Ok(format!("compensated {} messages from link \"raw\" onto \"compensated\" with {} parameter update(s)", done.sent, done.updates))
        }
        ServiceCommand::Navigator(_) => {
            let config = config()?;
            let done = stage.navigator(config.navigator_settings()?)?;
            Ok(format!("navigated {} messages from link \"compensated\" onto \"nav\"", done.sent))
        }
        ServiceCommand::Estimator(a) => {
            let config = config()?;
            let calibration = Calibration::from_config(&config)?;
            let bar: Box<dyn Progress> = match &a.progress {
                Some(path) => Box::new(FileProgress::new(path.clone())),
                None => Box::new(Silent),
            };
            let late_threshold = a.late_threshold_us.map(|us| Duration::from_secs_f64(us.max(0.0) * 1e-6));
            let mut live = crate::service::live_publisher::LiveProgress::wrap(bar, &ctx, &pipeline, a.samples_per_pass, late_threshold, a.online);
            let history = a.history.as_deref().map(|path| crate::service::history_writer::HistoryWriter::create(path, a.history_every)).transpose()?;
            let mut observer = crate::service::history_writer::WithHistory { inner: live.as_mut(), history };
            let mut traced = crate::service::realtime::LateTrace::new(&mut observer, a.late_trace.clone());
            let outcome = stage.estimator(calibration, late_threshold, &mut traced).map_err(anyhow::Error::from);
            let outcome = outcome.and_then(|outcome| traced.finish().map(|()| outcome));
            let outcome = outcome.and_then(|outcome| observer.finish().map(|()| outcome));
            // Tell the supervisor why, before this service's ports close and its neighbours
            // fail in turn; a write failure leaves the exit status to say it.
            if let (Err(error), Some(path)) = (&outcome, &a.progress) {
                if crate::is_divergence(error) {
                    // the progress writer's last line first, so this one stays
                    drop(live);
                    let _ = sinscal_pipeline::run_state::write_private(path, format!("{DIVERGED_PREFIX}{error:#}"));
                }
            }
            let mut outcome = outcome?;
            let online = a.online.then(|| crate::service::online_buffer::timing(&outcome.pass_ends, sinscal_pipeline::stamps::monotonic_now_ns())).flatten();
            if a.online {
                outcome.late_samples = outcome.late_by_pass.first().copied().unwrap_or(0);
            }
            let mut wrote = Vec::new();
            if let Some(path) = &a.hlog {
                wrote.push(format!("wrote the latency log to {}", path.display()));
            }
            // The estimator never sees truth: the supervisor adds it for simulated runs.
            let result = CalibrationResult { gravity: Some(config.gravity()), online, ..outcome.into_result("iceoryx2", a.hlog.as_deref(), late_threshold.is_some())? };
            let text = result.to_json()?;
            wrote.insert(0, write_or_print(a.result.as_deref(), &text, &format!("the result of {} pass(es) of {} samples", result.passes.len(), result.samples))?);
            Ok(wrote.join("; "))
        }
    }
}

/// The transport error at the root of `error`, if any.
fn transport_error(error: &anyhow::Error) -> Option<&TransportError> {
    error.chain().find_map(|e| e.downcast_ref::<TransportError>().or_else(|| e.downcast_ref::<ProtocolError>().and_then(ProtocolError::transport)))
}

/// `main` of a service: run it, report a failure by the service's name. A service stopped
/// by SIGTERM / SIGINT (after dropping its iceoryx2 node) dies by that signal, so a supervisor
/// blames the signal and not the service; one that failed because a peer died or left exits
/// with [`PEER_FAILED_EXIT_CODE`], so the supervisor blames the peer.
pub fn main_for(command: ServiceCommand) -> ExitCode {
    crate::service::logging::init();
    let name = command.service().process_name();
    match run(&command) {
        Ok(summary) => {
            if !quiet_service() {
                say_line(&format!("{name}: done: {summary}"));
            }
            ExitCode::SUCCESS
        }
        Err(error) => {
            let cause = transport_error(&error);
            if let Some(signal) = cause.and_then(TransportError::termination) {
                if !supervised() {
                    say_line(&format!("{name}: stopped by {signal}"));
                }
                // SAFETY: restoring the default action and raising a signal have no memory
                // preconditions; the process ends here.
                unsafe {
                    libc::signal(signal.number(), libc::SIG_DFL);
                    libc::raise(signal.number());
                }
            }
            say_line(&format!("{name}: error: {error:#}"));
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
    let command = crate::options::negative_numbers::numbers_may_be_negative(A::augment_args(clap::Command::new(name)).version(env!("CARGO_PKG_VERSION")).about(about));
    let args = A::from_arg_matches(&command.get_matches()).unwrap_or_else(|e| e.exit());
    main_for(wrap(args))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::options::overrides::OverrideGroup;

    /// The override flags each group stands for.
    const GROUP_FLAGS: [(OverrideGroup, &[&str]); 6] = [
        (OverrideGroup::Passes, &["passes"]),
        (OverrideGroup::Rate, &["sample-rate-hz"]),
        (OverrideGroup::Site, &["latitude", "height", "gravity"]),
        (OverrideGroup::Navigation, &["align-seconds", "alignment"]),
        (OverrideGroup::Filter, &["arw", "vrw", "model"]),
        (OverrideGroup::Feedback, &["feedback"]),
    ];

    /// What the supervisor passes a service is what its command line takes: each service
    /// accepts exactly the override flags of its groups.
    #[test]
    fn each_service_takes_the_overrides_of_its_groups_and_no_others() {
        let command = ServiceCommand::augment_subcommands(clap::Command::new("service"));
        for service in [Service::ImuSim, Service::Compensator, Service::Navigator, Service::Estimator, Service::Baseline, Service::Replay, Service::Record] {
            let sub = command.find_subcommand(service.arg()).unwrap_or_else(|| panic!("no subcommand {}", service.arg()));
            let longs: Vec<&str> = sub.get_arguments().filter_map(|a| a.get_long()).collect();
            for (group, flags) in GROUP_FLAGS {
                let wanted = service.override_groups().contains(&group);
                for flag in flags {
                    assert_eq!(longs.contains(flag), wanted, "{}: --{flag}", service.arg());
                }
            }
        }
    }
}
