//! `sinscal`: the command-line tool.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use sinscal::calibration::{Calibration, CONVERGED_FRACTION_OF_SIGMA};
use sinscal::compensator::Compensator;
use sinscal::config::{Config, Passes};
use sinscal::errors::SensorErrors;
use sinscal::messages::ImuSample;
use sinscal::plan::UNOBSERVABLE_RATIO;
use sinscal::recording::{BinaryWriter, Recording, RecordingMetadata, RecordingReader};
use sinscal::report::{CalibrationResult, LatencySummary};
use sinscal_services::process::{write_recording, AlignmentArg, ConfigOverrides, ServiceCommand};
use sinscal_services::replay::{self, ReadArgs, ReplayRequest};
use sinscal_services::stages::{baseline_hop, Pacing, Replayed, SampleSource, Silent, Simulated};
use sinscal_services::supervise::{self, PipelineRun, Source};
use sinscal_services::threads::ThreadsOptions;

#[derive(Parser)]
#[command(name = "sinscal", version, about = "Systematic calibration of an RLG strapdown INS")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Transport {
    /// One process per stage, iceoryx2 shared memory between them.
    Iceoryx2,
    /// One thread per stage, crossbeam channels between them.
    Threads,
    /// All stages chained in one loop in this thread.
    InProcess,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Threads => "threads",
            Transport::InProcess => "in-process",
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Calibrate: the configured scheme simulated, or a recording (--replay).
    Calibrate(CalibrateArgs),
    /// Run the pipeline paced in real time and report per-hop, per-stage and end-to-end
    /// latency, with a bare baseline hop measured in the same run.
    Latency(LatencyArgs),
    /// Write what the simulator would publish to a recording (.csv or .bin).
    Simulate(SimulateArgs),
    /// Convert a recording between CSV and binary (and axes or units on the way).
    Convert(ConvertArgs),
    /// Apply a calibration result to a recording.
    Compensate(CompensateArgs),
    /// Covariance analysis of a scheme: the predicted sigma and observability of every
    /// parameter, before the scheme is run (no data simulated).
    Plan(sinscal_services::plan::PlanArgs),
    /// Many noise seeds in this process on all cores: is the reported sigma honest after
    /// each pass (NEES with the full covariance, error / sigma per parameter)?
    Montecarlo(sinscal_services::montecarlo::MonteCarloArgs),
    /// Run one service of a pipeline in this process (what the supervisor starts).
    #[command(hide = true)]
    Service {
        #[command(subcommand)]
        service: ServiceCommand,
    },
}

/// Where a recording was made, when it does not say (a CSV never does).
#[derive(Args, Clone, Copy)]
struct SiteArgs {
    /// Site latitude, deg (default: the recording's header).
    #[arg(long, allow_negative_numbers = true)]
    latitude: Option<f64>,
    /// Site height, m (default: the recording's header).
    #[arg(long, allow_negative_numbers = true)]
    height: Option<f64>,
    /// The site's measured gravity, m/s^2 (default: the recording's header, else the
    /// config's `[site] gravity_m_s2`, else WGS-84 normal gravity). Simulated runs too.
    #[arg(long)]
    gravity: Option<f64>,
}

#[derive(Args)]
struct CalibrateArgs {
    /// Run configuration (TOML): the simulated case, or the filter tuning for a replay.
    #[arg(long, default_value = "config/swing.toml")]
    config: PathBuf,
    /// How the stages exchange samples.
    #[arg(long, value_enum, default_value_t = Transport::Iceoryx2)]
    transport: Transport,
    /// Number of passes, or `auto` (until every parameter moves by less than 1 % of its
    /// sigma between passes, at most 12) (overrides the config).
    #[arg(long)]
    passes: Option<Passes>,
    /// Write the result (SPEC section 8 schema) to this JSON file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// iceoryx2: pipeline name (default: unique to this run).
    #[arg(long)]
    pipeline: Option<String>,
    /// iceoryx2: busy-poll instead of sleeping on events.
    #[arg(long)]
    spin: bool,
    /// Write the latency histograms as an HdrHistogram interval log.
    #[arg(long)]
    hlog: Option<PathBuf>,
    /// iceoryx2: also record the raw samples to this file (sinscal-record).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Calibrate this recording (CSV or binary) instead of a simulation.
    #[arg(long)]
    replay: Option<PathBuf>,
    #[command(flatten)]
    read: ReadArgs,
    #[command(flatten)]
    site: SiteArgs,
    /// Replay: alignment window, s (default: the still stretch found in the data).
    #[arg(long)]
    align_seconds: Option<f64>,
    /// Replay: alignment method (default: inertial, which works on still and swinging bases).
    #[arg(long, value_enum)]
    alignment: Option<AlignmentArg>,
    /// Replay: angle random walk for the filter, deg/sqrt(h) (default: estimated from the data).
    #[arg(long)]
    arw: Option<f64>,
    /// Replay: velocity random walk for the filter, ug/sqrt(Hz) (default: estimated from the data).
    #[arg(long)]
    vrw: Option<f64>,
    /// Replay over iceoryx2: pace at the recorded rate, as a live IMU would.
    #[arg(long)]
    realtime: bool,
    /// With --realtime: this many times faster than recorded (0.001 to 10000; default 1).
    #[arg(long, requires = "realtime", allow_negative_numbers = true)]
    speed: Option<f64>,
}

/// What the run's data are. One value per run, so the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Data {
    Simulated,
    Replayed { reader: RecordingReader, resolved: replay::ResolvedReplay },
}

fn calibrate(args: CalibrateArgs) -> Result<()> {
    let started = Instant::now();
    check_calibrate_options(&args)?;
    let speed = args.speed.unwrap_or(1.0);
    check_writable("--json", args.json.as_deref())?;
    check_writable("--hlog", args.hlog.as_deref())?;
    let data = match &args.replay {
        None => Data::Simulated,
        Some(path) => {
            let mut reader = replay::open(path, &args.read)?;
            let request = ReplayRequest {
                latitude: args.site.latitude,
                height: args.site.height,
                align_seconds: args.align_seconds,
                arw: args.arw,
                vrw: args.vrw,
                alignment: args.alignment,
                passes: args.passes,
                read: args.read.options()?,
                gravity: args.site.gravity,
            };
            let resolved = replay::resolve(path, &mut reader, &request)?;
            for line in &resolved.report {
                eprintln!("{line}");
            }
            Data::Replayed { reader, resolved }
        }
    };
    let overrides = match &data {
        Data::Simulated => ConfigOverrides { passes: args.passes, gravity: args.site.gravity, ..ConfigOverrides::default() },
        Data::Replayed { resolved, .. } => resolved.overrides.clone(),
    };
    let config = overrides.load(&args.config)?;
    Calibration::check_small_angle(&config)?;
    if args.record.is_some() && args.transport != Transport::Iceoryx2 {
        bail!("--record taps the iceoryx2 raw link: use --transport iceoryx2, or `sinscal simulate` to write a recording");
    }
    if args.realtime && (args.replay.is_none() || args.transport != Transport::Iceoryx2) {
        bail!("--realtime paces a replay over iceoryx2: give --replay FILE and --transport iceoryx2");
    }
    // A simulated run knows its truth; the estimator never sees it.
    let truth = match &data {
        Data::Simulated => Some(config.errors),
        Data::Replayed { .. } => None,
    };
    let mut result = match args.transport {
        Transport::Iceoryx2 => {
            let (source, samples_per_pass) = match &data {
                Data::Simulated => (Source::Simulator, config.simulator()?.sample_count()),
                Data::Replayed { resolved, .. } => {
                    (Source::Replay { recording: resolved.recording.clone(), read: args.read.clone(), realtime: args.realtime, speed }, resolved.samples)
                }
            };
            let late_threshold_us = args.realtime.then(|| 1e6 / (config.sample_rate_hz * speed));
            let outcome = supervise::run(&PipelineRun {
                source,
                record: args.record.clone(),
                config: args.config.clone(),
                overrides,
                passes: config.calibration.passes,
                pipeline: args.pipeline.clone(),
                spin: args.spin,
                max_samples: None,
                pace_hz: None,
                baseline: false,
                late_threshold_us,
                hlog: args.hlog.clone(),
                show_progress: std::io::stderr().is_terminal(),
                samples_per_pass,
            })?;
            outcome.result
        }
        Transport::Threads | Transport::InProcess => {
            // Streamed for every pass (the simulator re-created, the file read again).
            let mut source: Box<dyn SampleSource> = match data {
                Data::Simulated => Box::new(Simulated::new(config.simulator()?, None)),
                Data::Replayed { reader, .. } => Box::new(Replayed::new(reader, None)),
            };
            calibrate_here(&config, source.as_mut(), args.transport, args.hlog.as_deref())?
        }
    };
    result.truth = truth;
    result.wall_seconds = started.elapsed().as_secs_f64();
    result.transport = args.transport.name().to_string();
    // This process knows where the gravity came from (a service only sees `--gravity`).
    result.gravity = Some(config.gravity());
    print_result(&result);
    if let Some(path) = args.json {
        let text = result.to_json()?;
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// Options that apply to one transport only are refused with another, not ignored.
fn check_calibrate_options(args: &CalibrateArgs) -> Result<()> {
    let iceoryx2_only = [("--pipeline", args.pipeline.is_some()), ("--spin", args.spin)];
    for (flag, given) in iceoryx2_only {
        if given && args.transport != Transport::Iceoryx2 {
            bail!("{flag} applies to --transport iceoryx2 only, not {}", args.transport.name());
        }
    }
    if args.hlog.is_some() && args.transport == Transport::InProcess {
        bail!("--hlog: --transport in-process has no hops to log: use iceoryx2 or threads");
    }
    if let Some(speed) = args.speed {
        sinscal_services::process::check_speed(speed)?;
    }
    Ok(())
}

/// Fails at once, naming the option and the path, when `path` could not be written at the
/// end of the run: opens it for writing (no truncation), and removes it again if that
/// created it, so a run that fails later leaves no file behind.
fn check_writable(option: &str, path: Option<&Path>) -> Result<()> {
    let Some(path) = path else { return Ok(()) };
    let existed = path.exists();
    std::fs::OpenOptions::new().write(true).create(true).truncate(false).open(path).with_context(|| format!("{option} {}: cannot write there", path.display()))?;
    if !existed {
        std::fs::remove_file(path).with_context(|| format!("{option} {}: cannot remove the test file", path.display()))?;
    }
    Ok(())
}

/// Calibrate the samples of `source` in this process, in one loop or one thread per stage.
fn calibrate_here(config: &Config, source: &mut dyn SampleSource, transport: Transport, hlog: Option<&Path>) -> Result<CalibrationResult> {
    let mut calibration = Calibration::from_config(config)?;
    let mut latency_ns = BTreeMap::new();
    let (mut samples, mut data_seconds) = (0, 0.0);
    if transport == Transport::Threads {
        let (mut outcome, _) = sinscal_services::threads::run(source, config.navigator_settings()?, calibration, ThreadsOptions::default(), &mut Silent)?;
        latency_ns = sinscal_services::latency_summaries(&outcome.latency);
        if let Some(path) = hlog {
            write_hlog(path, &mut outcome.latency)?;
        }
        (samples, data_seconds) = (outcome.samples, outcome.data_seconds);
        calibration = outcome.calibration;
    } else {
        while !calibration.is_done() {
            let pass = calibration.passes_done() as u32;
            (samples, data_seconds) = (0, 0.0);
            let stream = source.pass(pass)?.inspect(|sample| {
                if let Ok(sample) = sample {
                    samples += 1;
                    data_seconds += sample.dt_s;
                }
            });
            let estimate = calibration.run_pass_streaming(stream).with_context(|| format!("calibration pass {} failed", pass + 1))?;
            calibration.end_pass(estimate)?;
        }
    }
    Ok(CalibrationResult { samples, data_seconds, latency_ns, ..CalibrationResult::from_calibration(&calibration).context("no pass ran")? })
}

fn write_hlog(path: &Path, latency: &mut sinscal_pipeline::latency::LatencyRecorder) -> Result<()> {
    let mut file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    latency.write_interval_log(&mut file)?;
    Ok(())
}

#[derive(Args)]
struct SimulateArgs {
    /// Run configuration (TOML).
    #[arg(long, default_value = "config/swing.toml")]
    config: PathBuf,
    /// The recording to write: .bin for binary, otherwise CSV (increments).
    #[arg(long)]
    out: PathBuf,
    /// The site's measured gravity, m/s^2, for the recording's header (overrides the
    /// config's `[site] gravity_m_s2`; the simulated truth stays the config's anomaly).
    #[arg(long)]
    gravity: Option<f64>,
}

fn simulate(args: SimulateArgs) -> Result<()> {
    let config = ConfigOverrides { gravity: args.gravity, ..ConfigOverrides::default() }.load(&args.config)?;
    let simulator = config.simulator()?;
    let metadata = RecordingMetadata::for_config(&config, format!("sinscal simulate --config {}", args.config.display()));
    let count = simulator.sample_count();
    if args.out.extension().is_some_and(|e| e == "bin") {
        // Streamed to the file block by block: a recording of any length in constant memory.
        stream_binary(&args.out, &metadata, count, simulator)?;
    } else {
        write_recording(&args.out, &Recording { metadata, samples: simulator.collect() })?;
    }
    eprintln!("{}: {count} samples, {:.0} s at {} Hz", args.out.display(), count as f64 / config.sample_rate_hz, config.sample_rate_hz);
    Ok(())
}

/// Write `count` samples to a binary recording as they come; a failed write leaves no file.
fn stream_binary(path: &Path, metadata: &RecordingMetadata, count: u64, samples: impl Iterator<Item = ImuSample>) -> Result<()> {
    let write = || -> Result<()> {
        let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = BinaryWriter::new(std::io::BufWriter::with_capacity(1 << 16, file), &path.display().to_string(), metadata, count)?;
        for sample in samples {
            writer.push(&sample)?;
        }
        writer.finish()?;
        Ok(())
    };
    write().inspect_err(|_| {
        let _ = std::fs::remove_file(path);
    })
}

#[derive(Args)]
struct ConvertArgs {
    /// The recording to read (CSV or binary).
    input: PathBuf,
    /// The recording to write: .bin for binary, otherwise CSV (increments).
    output: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
    #[command(flatten)]
    site: SiteArgs,
}

fn convert(args: ConvertArgs) -> Result<()> {
    let mut options = args.read.options()?;
    options.latitude_deg = args.site.latitude;
    options.height_m = args.site.height;
    options.gravity_m_s2 = args.site.gravity;
    let recording = sinscal::recording::read_recording(&args.input, &options)?;
    check_units_of(&args.input, &recording, &options)?;
    write_recording(&args.output, &recording)?;
    eprintln!("{} -> {}: {} samples", args.input.display(), args.output.display(), recording.samples.len());
    Ok(())
}

/// The units check of `calibrate --replay` on a recording being converted: in the still
/// stretch found in the data, against the site's gravity when the recording or the options
/// give the site, else against standard gravity with a tolerance covering every site.
fn check_units_of(path: &Path, recording: &Recording, options: &sinscal::recording::ReadOptions) -> Result<()> {
    let m = &recording.metadata;
    let normal = m.latitude_deg.map(|latitude| sinscal::earth::normal_gravity_m_s2(latitude * sinscal::units::DEG, m.height_m.unwrap_or(0.0)));
    let gravity = m.gravity_m_s2.or(normal);
    let window_s = match replay::still_window(path, recording, gravity, options)? {
        Ok(window_s) => window_s,
        Err(reason) => {
            eprintln!("{}: units checked over the first seconds only: no still stretch before a rotation ({reason})", path.display());
            return Ok(());
        }
    };
    sinscal::recording::check_units(&recording.samples, window_s, gravity, options.gyro_units, options.accel_units).with_context(|| replay::units_context(path))?;
    Ok(())
}

#[derive(Args)]
struct CompensateArgs {
    /// A calibration result (JSON, as `sinscal calibrate --json` writes).
    #[arg(long)]
    calibration: PathBuf,
    /// The recording to compensate (CSV or binary).
    input: PathBuf,
    /// The compensated recording to write: .bin for binary, otherwise CSV (increments).
    output: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
}

fn compensate(args: CompensateArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.calibration).with_context(|| format!("cannot read {}", args.calibration.display()))?;
    let result: CalibrationResult = serde_json::from_str(&text).with_context(|| format!("{}: not a calibration result", args.calibration.display()))?;
    if let Some((name, unit, value)) = result.estimate.out_of_bounds() {
        bail!("{}: estimate {name} = {value} {unit}: must be a finite number below 1e5 in magnitude", args.calibration.display());
    }
    let compensator = Compensator::new(SensorErrors::from_parameters(&result.estimate));
    let mut recording = replay::load(&args.input, &args.read)?;
    for (index, sample) in recording.samples.iter_mut().enumerate() {
        *sample = compensator.process_checked(sample).map_err(|root| {
            anyhow::anyhow!(
                "{}: sample {index} (time {} s): {root}: the calibration's Da does not fit this recording's specific force ({})",
                args.input.display(),
                sinscal::recording::number(sample.time_s),
                args.calibration.display()
            )
        })?;
    }
    recording.metadata.source = format!("{} compensated with {}", recording.metadata.source, args.calibration.display());
    write_recording(&args.output, &recording)?;
    eprintln!("{} -> {}: {} samples compensated", args.input.display(), args.output.display(), recording.samples.len());
    Ok(())
}

#[derive(Args)]
struct LatencyArgs {
    /// Sample rate, Hz: the source publishes one sample per period.
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Length of the run, s.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// How the stages exchange samples (iceoryx2 or threads).
    #[arg(long, value_enum, default_value_t = Transport::Iceoryx2)]
    transport: Transport,
    /// Run configuration (TOML); its sample rate is replaced by --rate-hz.
    #[arg(long, default_value = "config/swing.toml")]
    config: PathBuf,
    /// Write the latency result (JSON) here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the HdrHistogram interval log here.
    #[arg(long)]
    hlog: Option<PathBuf>,
    /// iceoryx2: busy-poll instead of sleeping on events.
    #[arg(long)]
    spin: bool,
}

/// Alignment window of a latency run: long enough to align, short enough that most of
/// the run exercises navigation and the filter.
const LATENCY_ALIGN_FRACTION: f64 = 0.1;

/// The `sinscal latency` result.
#[derive(serde::Serialize)]
struct LatencyResult {
    rate_hz: f64,
    seconds: f64,
    transport: String,
    samples: u64,
    late_samples: u64,
    late_threshold_ns: u64,
    latency_ns: BTreeMap<String, LatencySummary>,
}

fn latency(args: LatencyArgs) -> Result<()> {
    check_writable("--json", args.json.as_deref())?;
    check_writable("--hlog", args.hlog.as_deref())?;
    if !(args.rate_hz.is_finite() && (1.0..=20_000.0).contains(&args.rate_hz)) {
        bail!("--rate-hz {}: must be in [1, 20000]", args.rate_hz);
    }
    if !(args.seconds.is_finite() && args.seconds >= 1.0 && args.seconds <= 3600.0) {
        bail!("--seconds {}: must be in [1, 3600]", args.seconds);
    }
    let overrides =
        ConfigOverrides { passes: Some(Passes::Fixed(1)), sample_rate_hz: Some(args.rate_hz), align_seconds: Some(args.seconds * LATENCY_ALIGN_FRACTION), ..ConfigOverrides::default() };
    let config = overrides.load(&args.config)?;
    let samples = (args.rate_hz * args.seconds).round() as u64;
    if samples > config.simulator()?.sample_count() {
        bail!("--seconds {}: longer than the scheme of {}", args.seconds, args.config.display());
    }
    let period_us = 1e6 / args.rate_hz;
    let (latency_ns, late_samples, baseline_hop) = match args.transport {
        Transport::Iceoryx2 => {
            let outcome = supervise::run(&PipelineRun {
                source: Source::Simulator,
                record: None,
                config: args.config.clone(),
                overrides,
                passes: Passes::Fixed(1),
                pipeline: None,
                spin: args.spin,
                max_samples: Some(samples),
                pace_hz: Some(args.rate_hz),
                baseline: true,
                late_threshold_us: Some(period_us),
                hlog: args.hlog.clone(),
                show_progress: false,
                samples_per_pass: samples,
            })?;
            let baseline = outcome.baseline.context("the baseline hop reported nothing")?;
            (outcome.result.latency_ns, outcome.result.late_samples.unwrap_or(0), baseline.hop)
        }
        Transport::Threads => {
            let mut source = Simulated::new(config.simulator()?, Some(samples));
            let options =
                ThreadsOptions { pacing: Pacing::RealTime { rate_hz: args.rate_hz }, baseline: true, late_threshold: Some(Duration::from_secs_f64(period_us * 1e-6)) };
            let (mut outcome, baseline) =
                sinscal_services::threads::run(&mut source, config.navigator_settings()?, Calibration::from_config(&config)?, options, &mut Silent)?;
            if let Some(path) = &args.hlog {
                write_hlog(path, &mut outcome.latency)?;
            }
            let baseline = baseline.context("the baseline hop reported nothing")?;
            let hop = baseline_hop(&baseline);
            (sinscal_services::latency_summaries(&outcome.latency), outcome.late_samples, hop)
        }
        Transport::InProcess => bail!("--transport in-process has no hops to measure: use iceoryx2 or threads"),
    };
    let mut latency_ns = latency_ns;
    latency_ns.insert("baseline_hop".to_string(), baseline_hop);
    let result = LatencyResult {
        rate_hz: args.rate_hz,
        seconds: args.seconds,
        transport: args.transport.name().to_string(),
        samples,
        late_samples,
        late_threshold_ns: (period_us * 1e3) as u64,
        latency_ns,
    };
    println!(
        "{} Hz for {} s over {}: {} samples, {} later than one period ({:.0} us) end to end",
        result.rate_hz, result.seconds, result.transport, result.samples, result.late_samples, period_us
    );
    print_latency(&result.latency_ns, Some(&baseline_hop));
    if let Some(path) = args.json {
        std::fs::write(&path, serde_json::to_string_pretty(&result)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The latency table, in us, with each hop's p99 against the baseline hop's.
fn print_latency(series: &BTreeMap<String, LatencySummary>, baseline: Option<&LatencySummary>) {
    let us = |ns: u64| ns as f64 / 1e3;
    println!("\nlatency, us                     count        p50        p99      p99.9        max{}", if baseline.is_some() { "  p99/baseline" } else { "" });
    for (key, s) in series {
        let ratio = match baseline {
            Some(b) if key.starts_with("hop:") && b.p99 > 0 => format!("  {:>12.2}", s.p99 as f64 / b.p99 as f64),
            _ => String::new(),
        };
        println!("{key:<28} {:>9} {:>10.1} {:>10.1} {:>10.1} {:>10.1}{ratio}", s.count, us(s.p50), us(s.p99), us(s.p999), us(s.max));
    }
}

/// Correlations listed under the table.
const STRONG_CORRELATION: f64 = 0.9;

fn print_result(result: &CalibrationResult) {
    println!("{}", result.table());
    if let Some(worst) = result.worst_relative_error_percent() {
        println!("worst relative error: {worst:.3e} %");
    }
    if let (Some(nees), Some(worst_sigma)) = (result.nees(), result.worst_normalized_error()) {
        println!("e^T P^-1 e over 24 (full covariance; chi-square(24) if the sigma is honest): {nees:.2}; worst |error/sigma|: {worst_sigma:.2}");
    }
    if !result.convergence.is_empty() {
        let passes: Vec<String> = result.convergence.iter().map(|c| format!("{:.3e} ({})", c.change_sigma, c.parameter)).collect();
        println!("largest change per pass, in 1-sigma (converged below {CONVERGED_FRACTION_OF_SIGMA}): {}", passes.join(", "));
    }
    let correlations = result.strong_correlations(STRONG_CORRELATION);
    if !correlations.is_empty() {
        let listed: Vec<String> = correlations.iter().map(|(a, b, rho)| format!("{a}/{b} {rho:+.2}")).collect();
        println!("correlations beyond {STRONG_CORRELATION}: {}", listed.join(", "));
    }
    if !result.unobservable.is_empty() {
        println!("NOT CALIBRATED (sigma above {UNOBSERVABLE_RATIO} of its prior: the data do not determine it): {}", result.unobservable.join(", "));
    }
    if !result.latency_ns.is_empty() {
        print_latency(&result.latency_ns, None);
    }
    if let Some(late) = result.late_samples {
        println!("samples later than one sample period end to end: {late}");
    }
    if let Some(gravity) = &result.gravity {
        println!("\n{}", gravity.describe());
    }
    println!(
        "\n{} samples x {} passes ({:.0} s of data each) in {:.2} s wall, transport {}",
        result.samples,
        result.passes.len(),
        result.data_seconds,
        result.wall_seconds,
        result.transport
    );
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Calibrate(args) => calibrate(args),
        Command::Latency(args) => latency(args),
        Command::Simulate(args) => simulate(args),
        Command::Convert(args) => convert(args),
        Command::Compensate(args) => compensate(args),
        Command::Plan(args) => sinscal_services::plan::run(args),
        Command::Montecarlo(args) => sinscal_services::montecarlo::run(args),
        Command::Service { service } => return sinscal_services::process::main_for(service),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("sinscal: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
