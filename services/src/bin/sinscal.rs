//! `sinscal`: the command-line tool.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::report::CalibrationResult;
use sinscal_services::process::{ConfigOverrides, Service, ServiceArgs};
use sinscal_services::stages::{Pacing, Silent};
use sinscal_services::threads::ThreadsOptions;
use sinscal_services::supervise::{self, PipelineRun};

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
    /// Simulate the configured scheme and calibrate the IMU from it.
    Calibrate {
        /// Run configuration (TOML).
        #[arg(long, default_value = "config/swing.toml")]
        config: PathBuf,
        /// How the stages exchange samples.
        #[arg(long, value_enum, default_value_t = Transport::Iceoryx2)]
        transport: Transport,
        /// Number of passes (overrides the config).
        #[arg(long)]
        passes: Option<u32>,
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
    },
    /// Run the pipeline paced in real time and report per-hop, per-stage and end-to-end
    /// latency, with a bare baseline hop measured in the same run.
    Latency {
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
    },
    /// Run one service of a pipeline in this process (what the supervisor starts).
    #[command(hide = true)]
    Service {
        #[arg(value_enum)]
        service: Service,
        #[command(flatten)]
        args: ServiceArgs,
    },
}

struct CalibrateArgs {
    config: PathBuf,
    transport: Transport,
    passes: Option<u32>,
    json: Option<PathBuf>,
    pipeline: Option<String>,
    spin: bool,
    hlog: Option<PathBuf>,
}

fn calibrate(args: CalibrateArgs) -> Result<()> {
    let mut config = Config::from_file(&args.config)?;
    if let Some(passes) = args.passes {
        if !(1..=50).contains(&passes) {
            bail!("--passes {passes}: must be in [1, 50]");
        }
        config.calibration.passes = passes;
    }
    let started = Instant::now();
    let mut result = match args.transport {
        Transport::Iceoryx2 => {
            let samples_per_pass = config.simulator()?.sample_count();
            let overrides = ConfigOverrides { passes: args.passes, ..ConfigOverrides::default() };
            supervise::run(&PipelineRun {
                config: args.config.clone(),
                overrides,
                passes: config.calibration.passes,
                pipeline: args.pipeline,
                spin: args.spin,
                max_samples: None,
                pace_hz: None,
                baseline: false,
                late_threshold_us: None,
                hlog: args.hlog,
                show_progress: std::io::stderr().is_terminal(),
                samples_per_pass,
            })?
            .result
        }
        Transport::Threads | Transport::InProcess => {
            let simulator = config.simulator()?;
            let dt_s = simulator.dt_s();
            let raw: Vec<_> = simulator.collect();
            let mut calibration = Calibration::from_config(&config)?;
            let mut latency_ns = Default::default();
            if args.transport == Transport::Threads {
                let (mut outcome, _) = sinscal_services::threads::run(&raw, config.navigator_settings()?, calibration, ThreadsOptions::default(), &mut Silent)?;
                latency_ns = sinscal_services::latency_summaries(&outcome.latency);
                if let Some(path) = &args.hlog {
                    let mut file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
                    outcome.latency.write_interval_log(&mut file)?;
                }
                calibration = outcome.calibration;
            } else {
                calibration.run_in_process(&raw).context("calibration pass failed")?;
            }
            CalibrationResult {
                estimate: calibration.estimate(),
                sigma: calibration.sigma().context("no pass ran")?,
                truth: None,
                passes: calibration.history().to_vec(),
                samples: raw.len() as u64,
                data_seconds: raw.len() as f64 * dt_s,
                wall_seconds: 0.0,
                transport: String::new(),
                latency_ns,
                late_samples: None,
            }
        }
    };
    // A simulated run knows its truth; the estimator never saw it.
    result.truth = Some(config.errors);
    result.wall_seconds = started.elapsed().as_secs_f64();
    result.transport = args.transport.name().to_string();
    print_result(&result);
    if let Some(path) = args.json {
        let text = serde_json::to_string_pretty(&result)?;
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

struct LatencyArgs {
    rate_hz: f64,
    seconds: f64,
    transport: Transport,
    config: PathBuf,
    json: Option<PathBuf>,
    hlog: Option<PathBuf>,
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
    latency_ns: std::collections::BTreeMap<String, sinscal::report::LatencySummary>,
}

fn latency(args: LatencyArgs) -> Result<()> {
    if !(args.rate_hz.is_finite() && (1.0..=20_000.0).contains(&args.rate_hz)) {
        bail!("--rate-hz {}: must be in [1, 20000]", args.rate_hz);
    }
    if !(args.seconds.is_finite() && args.seconds >= 1.0 && args.seconds <= 3600.0) {
        bail!("--seconds {}: must be in [1, 3600]", args.seconds);
    }
    let overrides = ConfigOverrides { passes: Some(1), sample_rate_hz: Some(args.rate_hz), align_seconds: Some(args.seconds * LATENCY_ALIGN_FRACTION), ..ConfigOverrides::default() };
    let config = overrides.load(&args.config)?;
    let samples = (args.rate_hz * args.seconds).round() as u64;
    if samples > config.simulator()?.sample_count() {
        bail!("--seconds {}: longer than the scheme of {}", args.seconds, args.config.display());
    }
    let period_us = 1e6 / args.rate_hz;
    let (latency_ns, late_samples, baseline_hop) = match args.transport {
        Transport::Iceoryx2 => {
            let outcome = supervise::run(&PipelineRun {
                config: args.config.clone(),
                overrides,
                passes: 1,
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
            let raw: Vec<_> = config.simulator()?.take(samples as usize).collect();
            let options = ThreadsOptions {
                pacing: Pacing::RealTime { rate_hz: args.rate_hz },
                baseline: true,
                late_threshold: Some(std::time::Duration::from_secs_f64(period_us * 1e-6)),
            };
            let (mut outcome, baseline) = sinscal_services::threads::run(&raw, config.navigator_settings()?, Calibration::from_config(&config)?, options, &mut Silent)?;
            if let Some(path) = &args.hlog {
                let mut file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
                outcome.latency.write_interval_log(&mut file)?;
            }
            let baseline = baseline.context("the baseline hop reported nothing")?;
            let hop = sinscal_services::stages::baseline_hop(&baseline);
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
    println!("{} Hz for {} s over {}: {} samples, {} later than one period ({:.0} us) end to end", result.rate_hz, result.seconds, result.transport, result.samples, result.late_samples, period_us);
    print_latency(&result.latency_ns, Some(&baseline_hop));
    if let Some(path) = args.json {
        std::fs::write(&path, serde_json::to_string_pretty(&result)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The latency table, in us, with each hop's p99 against the baseline hop's.
fn print_latency(series: &std::collections::BTreeMap<String, sinscal::report::LatencySummary>, baseline: Option<&sinscal::report::LatencySummary>) {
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

fn print_result(result: &CalibrationResult) {
    println!("{}", result.table());
    if let Some(worst) = result.worst_relative_error_percent() {
        println!("worst relative error: {worst:.3e} %");
    }
    if let Some((chi_square, worst_sigma)) = result.chi_square() {
        println!("sum (error/sigma)^2 over 24: {chi_square:.2}; worst |error/sigma|: {worst_sigma:.2}");
    }
    if !result.latency_ns.is_empty() {
        print_latency(&result.latency_ns, None);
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
        Command::Calibrate { config, transport, passes, json, pipeline, spin, hlog } => {
            calibrate(CalibrateArgs { config, transport, passes, json, pipeline, spin, hlog })
        }
        Command::Latency { rate_hz, seconds, transport, config, json, hlog, spin } => {
            latency(LatencyArgs { rate_hz, seconds, transport, config, json, hlog, spin })
        }
        Command::Service { service, args } => return sinscal_services::process::main_for(service, &args),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("sinscal: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
