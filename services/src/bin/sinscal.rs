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
use sinscal_services::process::{Service, ServiceArgs};
use sinscal_services::stages::Silent;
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
            supervise::run(&PipelineRun {
                config: args.config.clone(),
                passes: config.calibration.passes,
                pipeline: args.pipeline,
                spin: args.spin,
                hlog: args.hlog,
                show_progress: std::io::stderr().is_terminal(),
                samples_per_pass,
            })?
        }
        Transport::Threads | Transport::InProcess => {
            let simulator = config.simulator()?;
            let dt_s = simulator.dt_s();
            let raw: Vec<_> = simulator.collect();
            let mut calibration = Calibration::from_config(&config)?;
            let mut latency_ns = Default::default();
            if args.transport == Transport::Threads {
                let mut outcome = sinscal_services::threads::run(&raw, config.navigator_settings()?, calibration, &mut Silent)?;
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

fn print_result(result: &CalibrationResult) {
    println!("{}", result.table());
    if let Some(worst) = result.worst_relative_error_percent() {
        println!("worst relative error: {worst:.3e} %");
    }
    if let Some((chi_square, worst_sigma)) = result.chi_square() {
        println!("sum (error/sigma)^2 over 24: {chi_square:.2}; worst |error/sigma|: {worst_sigma:.2}");
    }
    if !result.latency_ns.is_empty() {
        println!("\nlatency, us            count        p50        p99      p99.9        max");
        for (key, s) in &result.latency_ns {
            let us = |ns: u64| ns as f64 / 1e3;
            println!("{key:<28} {:>9} {:>10.1} {:>10.1} {:>10.1} {:>10.1}", s.count, us(s.p50), us(s.p99), us(s.p999), us(s.max));
        }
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
