//! `sinscal calibrate`: the configured scheme simulated, or a recording, over any transport.

pub mod multipose;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::options::overrides::{AlignmentArg, BiasInstabilityArgs, ConfigOverrides, FeedbackArg, ModelArg};
use crate::options::pacing::check_speed;
use crate::options::recording::ReadArgs;
use crate::options::site::SiteArgs;
use crate::options::transport::Transport;
use crate::options::verbosity::VerbosityArgs;
use crate::outputs::progress_bars::{PassBars, Verbosity};
use crate::outputs::provenance::{provenance, Given};
use crate::service::history_writer::{HistoryWriter, WithHistory};
use crate::service::pipeline_run::{self, PipelineRun, Source};
use crate::service::realtime::RtCli;
use crate::service::replay::{self, ReplayRequest};
use sinscal::calibration::passes::Passes;
use sinscal::calibration::Calibration;
use sinscal::config::widening::{calibrate_adequately, Verdict};
use sinscal::config::{Config, ModelName};
use sinscal::recording::RecordingReader;
use sinscal::report::CalibrationResult;
use sinscal_pipeline::host::threads::ThreadsOptions;
use sinscal_pipeline::host::{in_process, threads};
use sinscal_pipeline::protocol::{Progress, Replayed, SampleSource, Simulated};

use crate::commands::calibrate::multipose::{self as poses_path, GradeArg, Outcome, PoseRequest, SchemeArg};
use crate::outputs::tables::*;

#[derive(Args)]
pub struct CalibrateArgs {
    /// Run configuration (TOML): the simulated case, or the filter tuning for a replay.
    #[arg(help_heading = "Input", long, default_value = "config/swing.toml")]
    config: PathBuf,
    /// Calibrate this recording (CSV or binary) instead of a simulation.
    #[arg(help_heading = "Input", long)]
    replay: Option<PathBuf>,
    #[command(flatten, next_help_heading = "Input")]
    read: ReadArgs,
    #[command(flatten, next_help_heading = "Input")]
    site: SiteArgs,
    /// Write the result to this JSON file (its schema: docs/result.schema.json).
    #[arg(help_heading = "Output", long)]
    json: Option<PathBuf>,
    /// Write the latency histograms as an HdrHistogram interval log.
    #[arg(help_heading = "Output", long)]
    hlog: Option<PathBuf>,
    /// iceoryx2: also record the raw samples to this file (sinscal-record).
    #[arg(help_heading = "Output", long)]
    record: Option<PathBuf>,
    /// Write every parameter estimate and its 1-sigma at every velocity update, every pass, here (CSV).
    #[arg(help_heading = "Output", long)]
    history: Option<PathBuf>,
    /// Write the plots (SVG and PNG) into this directory.
    #[arg(help_heading = "Output", long)]
    plots: Option<PathBuf>,
    /// Write a self-contained HTML report (provenance, warnings, table, plots) here.
    #[arg(help_heading = "Output", long)]
    report: Option<PathBuf>,
    /// Number of passes, or `auto` (until every parameter moves by less than 1 % of its
    /// sigma between passes, at most 12) (overrides the config).
    #[arg(help_heading = "Filter and alignment", long)]
    passes: Option<Passes>,
    /// Replay: alignment window, s (default: the still stretch found in the data).
    #[arg(help_heading = "Filter and alignment", long, requires = "replay")]
    align_seconds: Option<f64>,
    /// Replay: alignment method (default: inertial, which works on still and swinging bases).
    #[arg(help_heading = "Filter and alignment", long, value_enum, requires = "replay")]
    alignment: Option<AlignmentArg>,
    /// Replay: angle random walk for the filter, deg/sqrt(h) (default: estimated from the data).
    #[arg(help_heading = "Filter and alignment", long, requires = "replay")]
    arw: Option<f64>,
    /// Replay: velocity random walk for the filter, ug/sqrt(Hz) (default: estimated from the data).
    #[arg(help_heading = "Filter and alignment", long, requires = "replay")]
    vrw: Option<f64>,
    /// The filter's error model (overrides the config's `[filter] model`; a replay defaults to extended).
    #[arg(help_heading = "Filter and alignment", long, value_enum)]
    model: Option<ModelArg>,
    /// The temperature the 24 are reported at when the data carry one, deg C: the filter
    /// then estimates how the biases and scale factors change per C (default 25, or a
    /// recording's own temperature when it hardly changes; overrides `[filter] reference_temperature_c`).
    #[arg(long, value_name = "C")]
    reference_temperature: Option<f64>,
    /// Estimate how the biases and scale factors change per C (twelve thermal states) from a
    /// temperature that changes during the data (a warm-up); needs a temperature_c column or a
    /// simulated [temperature] (`[filter] thermal = true` in a config). The default alignment
    /// window is then at most 300 s, so that the filter sees the warm-up's start.
    #[arg(long)]
    thermal: bool,
    #[command(flatten, next_help_heading = "Filter and alignment")]
    bias_instability: BiasInstabilityArgs,
    #[command(flatten, next_help_heading = "Filter and alignment")]
    feedback: FeedbackArg,
    /// How the stages exchange samples.
    #[arg(help_heading = "Pipeline", long, value_enum, default_value_t = Transport::Iceoryx2)]
    transport: Transport,
    /// iceoryx2: pipeline name (default: unique to this run).
    #[arg(help_heading = "Pipeline", long)]
    pipeline: Option<String>,
    /// iceoryx2: busy-poll instead of sleeping on events.
    #[arg(help_heading = "Pipeline", long)]
    spin: bool,
    #[command(flatten, next_help_heading = "Pipeline")]
    rt: RtCli,
    /// Replay over iceoryx2: pace at the recorded rate, as a live IMU would.
    #[arg(help_heading = "Pipeline", long)]
    realtime: bool,
    /// With --realtime: this many times faster than recorded (0.001 to 10000; default 1).
    #[arg(help_heading = "Pipeline", long, requires = "realtime")]
    speed: Option<f64>,
    /// With --realtime: calibrate online: the first pass paced as the samples arrive, kept in
    /// a buffer on disk, the later passes from it as fast as the pipeline goes.
    #[arg(help_heading = "Pipeline", long, requires = "realtime")]
    online: bool,
    #[command(flatten, next_help_heading = "Messages")]
    verbosity: VerbosityArgs,
    /// Replay: `detect` finds the still poses and the motion between them in the data (no
    /// scheme needed); a MEMS grade is then calibrated from the poses.
    #[arg(long, value_enum, requires = "replay")]
    scheme: Option<SchemeArg>,
    /// Replay: the still poses from a section list (JSON, imucal's form:
    /// `{"name": {"start": S, "end": E}}` in samples, or `start_s`/`end_s` in seconds).
    #[arg(long, requires = "replay")]
    poses: Option<PathBuf>,
    /// With --scheme detect or --poses: the IMU's grade (default: found from the data).
    #[arg(long, value_enum)]
    grade: Option<GradeArg>,
}

/// History rows per pass kept in the temporary history of a run that only plots or
/// reports (no `--history`): more than a plot shows, a few MB at most.
const PLOT_HISTORY_ROWS_PER_PASS: u64 = 20_000;

/// A file removed when dropped (the temporary history of a plots-only run).
struct TemporaryFile(PathBuf);

impl Drop for TemporaryFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// What the run's data are. One value per run, so the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
pub enum Data {
    Simulated,
    Replayed { reader: RecordingReader, resolved: replay::ResolvedReplay },
}

pub fn calibrate(args: CalibrateArgs) -> Result<()> {
    let started = Instant::now();
    check_calibrate_options(&args)?;
    let speed = args.speed.unwrap_or(1.0);
    args.verbosity.apply_to_logging();
    let verbosity = args.verbosity.level();
    check_writable("--json", args.json.as_deref().filter(|path| !is_stdout(path)))?;
    if verbosity == Verbosity::Quiet {
        crate::options::config_file::be_quiet();
    }
    check_writable("--hlog", args.hlog.as_deref())?;
    check_writable("--history", args.history.as_deref())?;
    check_writable("--report", args.report.as_deref())?;
    check_writable_dir("--plots", args.plots.as_deref())?;
    if let Some(path) = &args.record {
        crate::service::entry::recording_format(path).context("--record")?;
        check_writable("--record", Some(path))?;
    }
    if let (Some(path), true) = (&args.replay, args.scheme.is_some() || args.poses.is_some()) {
        let request = PoseRequest {
            recording: path,
            read: &args.read,
            poses: args.poses.as_deref(),
            grade: args.grade,
            latitude_deg: args.site.latitude,
            height_m: args.site.height,
            gravity_m_s2: args.site.gravity,
        };
        let mut say = |line: &str| {
            if verbosity > Verbosity::Quiet {
                eprintln!("{line}");
            }
        };
        match poses_path::run(&request, &mut say)? {
            Outcome::Fitted(result) => {
                let mut table = result_text(&result);
                if let (Some(g), Some(sigma)) = (result.estimate.gyro_g_sensitivity_deg_per_h_per_g, result.sigma.gyro_g_sensitivity_deg_per_h_per_g) {
                    table.push_str("gyro g-sensitivity G, deg/h per g (row: gyro x, y, z; column: f_x, f_y, f_z), +- 1-sigma:\n");
                    for (row, sigma_row) in g.iter().zip(&sigma) {
                        table.push_str(&format!("  {}\n", row.iter().zip(sigma_row).map(|(v, s)| format!("{v:>10.1} +- {s:<8.1}")).collect::<Vec<_>>().join(" ")));
                    }
                }
                write_result(&result, &table, args.json.as_deref())?;
                return Ok(());
            }
            Outcome::Filter(lines) => lines.iter().for_each(|line| say(line)),
        }
    } else if args.grade.is_some() {
        bail!("--grade applies with --scheme detect or --poses");
    }
    let data = match &args.replay {
        None => Data::Simulated,
        Some(path) => {
            let mut reader = replay::open(path, &args.read)?;
            let request = replay_request(&args)?;
            let resolved = replay::resolve(path, &mut reader, &request)?;
            if verbosity > Verbosity::Quiet {
                for line in resolved.report.iter().chain(&resolved.thermal_note) {
                    eprintln!("{line}");
                }
            }
            Data::Replayed { reader, resolved }
        }
    };
    let overrides = match &data {
        // The simulated site is the config's unless given (the simulator and the estimator
        // both read it from the overridden config).
        Data::Simulated => ConfigOverrides {
            passes: args.passes,
            latitude: args.site.latitude,
            height: args.site.height,
            gravity: args.site.gravity,
            model: args.model,
            reference_temperature: args.reference_temperature,
            thermal: args.thermal,
            ..ConfigOverrides::default()
        },
        Data::Replayed { resolved, .. } => resolved.overrides.clone(),
    };
    let overrides = ConfigOverrides { bias_instability: args.bias_instability, feedback: args.feedback.feedback, ..overrides };
    let config = overrides.load(&args.config)?;
    config.check_precalibration_feedback()?;
    Calibration::check_small_angle(&config)?;
    if args.record.is_some() && args.transport != Transport::Iceoryx2 {
        bail!("--record taps the iceoryx2 raw link: use --transport iceoryx2, or `sinscal simulate` to write a recording");
    }
    if args.realtime && (args.replay.is_none() || args.transport != Transport::Iceoryx2) {
        bail!("--realtime paces a replay over iceoryx2: give --replay FILE and --transport iceoryx2");
    }
    // A simulated run knows its truth; the estimator never sees it.
    let truth = match &data {
        Data::Simulated if config.filter.model == ModelName::Extended => Some(config.errors.with_geometry(&config.geometry())),
        Data::Simulated => Some(config.errors),
        Data::Replayed { .. } => None,
    };
    let replay_report = match &data {
        Data::Simulated => Vec::new(),
        Data::Replayed { resolved, .. } => resolved.report.clone(),
    };
    let samples_per_pass = match &data {
        Data::Simulated => config.simulator()?.sample_count(),
        Data::Replayed { resolved, .. } => resolved.samples,
    };
    // The plots and the report read the history back; without --history it goes to a
    // temporary file, every N-th row only.
    let (history, _temporary) = match (&args.history, args.plots.is_some() || args.report.is_some()) {
        (Some(path), _) => (Some((path.clone(), 1)), None),
        (None, true) => {
            let path = std::env::temp_dir().join(format!("sinscal-history-{}.csv", std::process::id()));
            let rows = samples_per_pass / u64::from(config.filter.measurement_interval_samples.max(1));
            (Some((path.clone(), (rows / PLOT_HISTORY_ROWS_PER_PASS).max(1))), Some(TemporaryFile(path)))
        }
        (None, false) => (None, None),
    };
    // A failed adequacy check that looks like drift widens the model with Gauss-Markov bias
    // states tuned from the data and runs again (sinscal::config::widening).
    let mut first_data = Some(data);
    let (mut result, verdict) = calibrate_adequately(&config, |config| {
        let data = match first_data.take() {
            Some(data) => data,
            None => reopen(&args)?,
        };
        let f = &config.filter;
        let bias_instability = BiasInstabilityArgs {
            gyro_bias_instability: f.gyro_bias_instability_deg_per_h,
            accel_bias_instability: f.accel_bias_instability_ug,
            bias_correlation_s: f.bias_correlation_time_s,
        };
        let overrides = ConfigOverrides { bias_instability, ..overrides.clone() };
        run_once(&args, config, &overrides, data, samples_per_pass, &history, verbosity, speed)
    })?;
    result.truth = truth;
    result.wall_seconds = started.elapsed().as_secs_f64();
    result.transport = args.transport.name().to_string();
    // This process knows where the gravity came from (a service only sees `--gravity`).
    result.gravity = Some(config.gravity());
    let given = Given { align_seconds: args.align_seconds.is_some(), arw: args.arw.is_some(), vrw: args.vrw.is_some() };
    result.provenance = Some(provenance(&args.config, &config, args.replay.as_deref().map(|path| (path, given)))?);
    // The progress printer of a finished run, for the closing lines.
    let bars = PassBars::new(verbosity, config.calibration.passes, samples_per_pass);
    // The file first: a table that cannot be printed (a closed pipe, a full disk) must not
    // cost the result.
    let table = result_text(&result) + &adequacy_text(&result);
    write_result(&result, &table, args.json.as_deref())?;
    if let Verdict::Inadequate(reason) = &verdict {
        bail!("the model does not fit these data, so the sigma is not honest (adequacy checks, docs/src/adequacy.md): {reason}");
    }
    if let (Some(path), Verbosity::Verbose) = (&args.history, verbosity) {
        bars.say(&format!("sinscal: wrote the history to {}", path.display()));
    }
    if let Some((history_path, _)) = &history {
        if args.plots.is_some() || args.report.is_some() {
            let figures = figures_of(&args, &config, history_path, result.truth.as_ref())?;
            let svgs = match &args.plots {
                Some(dir) => {
                    let (svgs, written) = crate::outputs::plots::write_all(dir, &figures)?;
                    bars.say(&format!("sinscal: wrote {} plots (SVG and PNG) to {}", written.len() / 2, dir.display()));
                    svgs
                }
                None => figures.iter().map(|f| Ok((f.title.clone(), crate::outputs::plots::svg(f)?))).collect::<Result<Vec<_>>>()?,
            };
            if let Some(path) = &args.report {
                crate::outputs::html_report::write(path, &result, &replay_report, &svgs)?;
                bars.say(&format!("sinscal: wrote the report to {}", path.display()));
            }
        }
    }
    Ok(())
}

/// One run of the calibration over `data` with `config` (its `[filter]` bias instability
/// carried to the services by `overrides`).
#[allow(clippy::too_many_arguments)]
fn run_once(
    args: &CalibrateArgs,
    config: &Config,
    overrides: &ConfigOverrides,
    data: Data,
    samples_per_pass: u64,
    history: &Option<(PathBuf, u64)>,
    verbosity: Verbosity,
    speed: f64,
) -> Result<CalibrationResult> {
    let precalibrates = Calibration::precalibrates(config);
    let mut bars = PassBars::new(verbosity, config.calibration.passes, samples_per_pass).with_precalibration(precalibrates);
    let result = match args.transport {
        Transport::Iceoryx2 => {
            let source = match &data {
                Data::Simulated => Source::Simulator,
                Data::Replayed { resolved, .. } => {
                    Source::Replay { recording: resolved.recording.clone(), read: args.read.clone(), realtime: args.realtime, speed, online: args.online }
                }
            };
            let late_threshold_us = args.realtime.then(|| 1e6 / (config.sample_rate_hz * speed));
            let outcome = pipeline_run::run(&PipelineRun {
                source,
                record: args.record.clone(),
                config: args.config.clone(),
                overrides: overrides.clone(),
                passes: config.calibration.passes,
                precalibrates,
                pipeline: args.pipeline.clone(),
                spin: args.spin,
                max_samples: None,
                pace_hz: None,
                baseline: false,
                late_threshold_us,
                hlog: args.hlog.clone(),
                late_trace: None,
                progress: Some(verbosity),
                samples_per_pass,
                history: history.clone(),
                rt: args.rt.request()?,
            })?;
            outcome.result
        }
        Transport::Threads | Transport::InProcess => {
            // Streamed for every pass (the simulator re-created, the file read again).
            let mut source: Box<dyn SampleSource> = match data {
                Data::Simulated => Box::new(Simulated::new(config.simulator()?, None)),
                Data::Replayed { reader, .. } => Box::new(Replayed::new(reader, None)),
            };
            let writer = history.as_ref().map(|(path, every)| HistoryWriter::create(path, *every)).transpose()?;
            let mut observer = WithHistory { inner: &mut bars, history: writer };
            let result = calibrate_here(config, source.as_mut(), args.transport, args.hlog.as_deref(), &mut observer)?;
            observer.finish()?;
            bars.finish();
            result
        }
    };
    Ok(result)
}

/// What a replay asks of the recording's resolution (site, alignment, noise, model).
fn replay_request(args: &CalibrateArgs) -> Result<ReplayRequest> {
    Ok(ReplayRequest {
        latitude: args.site.latitude,
        height: args.site.height,
        align_seconds: args.align_seconds,
        arw: args.arw,
        vrw: args.vrw,
        alignment: args.alignment,
        passes: args.passes,
        read: args.read.options()?,
        gravity: args.site.gravity,
        model: args.model,
        reference_temperature: args.reference_temperature,
        thermal: args.thermal,
    })
}

/// The data of a run again, for a run after a widening: the simulator is re-created from the
/// config by the run; a recording is opened again.
fn reopen(args: &CalibrateArgs) -> Result<Data> {
    match &args.replay {
        None => Ok(Data::Simulated),
        Some(path) => {
            let mut reader = replay::open(path, &args.read)?;
            let request = replay_request(args)?;
            let resolved = replay::resolve(path, &mut reader, &request)?;
            Ok(Data::Replayed { reader, resolved })
        }
    }
}

/// Every figure of a calibration: the motion and the IMU outputs (one more pass over the
/// data: the simulator again, or the recording read again), the parameters' histories and
/// the velocities, all from bounded memory.
pub fn figures_of(
    args: &CalibrateArgs,
    config: &Config,
    history: &Path,
    truth: Option<&sinscal::model::errors::ParameterSet>,
) -> Result<Vec<sinscal::calibration::figures::Figure>> {
    use sinscal::calibration::figures;
    let summary = crate::service::history_writer::summarize(history)?;
    let imu = match &args.replay {
        None => figures::imu_envelope(config.simulator()?, sinscal::calibration::history::SUMMARY_BUCKETS),
        Some(path) => {
            let reader = replay::open(path, &args.read)?;
            let mut failed = None;
            let samples = reader.map_while(|sample| sample.map_err(|e| failed = Some(e)).ok());
            let envelope = figures::imu_envelope(samples, sinscal::calibration::history::SUMMARY_BUCKETS);
            if let Some(error) = failed {
                return Err(anyhow::Error::from(error).context(format!("reading {} again for the IMU plots", path.display())));
            }
            envelope
        }
    };
    let mut all = figures::motion_figures(&summary);
    all.extend(figures::imu_figures(&imu));
    all.extend(figures::parameter_figures(&summary, truth));
    all.push(figures::velocity_error_figure(&summary));
    all.push(figures::velocity_residual_figure(&summary));
    Ok(all)
}

/// Options that apply to one transport only are refused with another, not ignored.
pub fn check_calibrate_options(args: &CalibrateArgs) -> Result<()> {
    let iceoryx2_only = [("--pipeline", args.pipeline.is_some()), ("--spin", args.spin), ("--rt", args.rt.rt)];
    for (flag, given) in iceoryx2_only {
        if given && args.transport != Transport::Iceoryx2 {
            bail!("{flag} applies to --transport iceoryx2 only, not {}", args.transport.name());
        }
    }
    if let Some(speed) = args.speed {
        check_speed(speed)?;
    }
    Ok(())
}

/// Calibrate the samples of `source` in this process: the protocol's four stages in this
/// thread (round-robin over in-process queues) or in a thread each.
pub fn calibrate_here(
    config: &Config,
    source: &mut dyn SampleSource,
    transport: Transport,
    hlog: Option<&Path>,
    progress: &mut dyn Progress,
) -> Result<CalibrationResult> {
    let calibration = Calibration::from_config(config)?;
    let navigator = config.navigator_settings()?;
    let outcome = match transport {
        Transport::Threads => threads::run(source, navigator, calibration, ThreadsOptions::default(), progress)?.0,
        _ => in_process::run(source, navigator, calibration, progress)?,
    };
    Ok(outcome.into_result(transport.name(), hlog, false)?)
}
