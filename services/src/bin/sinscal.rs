//! `sinscal`: the command-line tool.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::report::CalibrationResult;
use sinscal_services::stages::Silent;

#[derive(Parser)]
#[command(name = "sinscal", version, about = "Systematic calibration of an RLG strapdown INS")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Transport {
    /// All stages chained in one loop in this process.
    InProcess,
    /// One thread per stage, crossbeam channels between them.
    Threads,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::InProcess => "in-process",
            Transport::Threads => "threads",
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
        #[arg(long, value_enum, default_value_t = Transport::InProcess)]
        transport: Transport,
        /// Number of passes (overrides the config).
        #[arg(long)]
        passes: Option<u32>,
        /// Write the result (SPEC section 8 schema) to this JSON file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

fn calibrate(config_path: PathBuf, transport: Transport, passes: Option<u32>, json: Option<PathBuf>) -> Result<()> {
    let mut config = Config::from_file(&config_path)?;
    if let Some(passes) = passes {
        if !(1..=50).contains(&passes) {
            bail!("--passes {passes}: must be in [1, 50]");
        }
        config.calibration.passes = passes;
    }
    let started = Instant::now();
    let simulator = config.simulator()?;
    let dt_s = simulator.dt_s();
    let raw: Vec<_> = simulator.collect();
    let mut calibration = Calibration::from_config(&config)?;
    let mut latency_ns = Default::default();
    match transport {
        Transport::InProcess => calibration.run_in_process(&raw).context("calibration pass failed")?,
        Transport::Threads => {
            let outcome = sinscal_services::threads::run(&raw, config.navigator_settings()?, calibration, &mut Silent)?;
            latency_ns = sinscal_services::latency_summaries(&outcome.latency);
            calibration = outcome.calibration;
        }
    }
    let result = CalibrationResult {
        estimate: calibration.estimate(),
        sigma: calibration.sigma().context("no pass ran")?,
        truth: Some(config.errors),
        passes: calibration.history().to_vec(),
        samples: raw.len() as u64,
        data_seconds: raw.len() as f64 * dt_s,
        wall_seconds: started.elapsed().as_secs_f64(),
        transport: transport.name().to_string(),
        latency_ns,
    };
    println!("{}", result.table());
    if let Some(worst) = result.worst_relative_error_percent() {
        println!("worst relative error: {worst:.3e} %");
    }
    if let Some((chi_square, worst_sigma)) = result.chi_square() {
        println!("sum (error/sigma)^2 over 24: {chi_square:.2}; worst |error/sigma|: {worst_sigma:.2}");
    }
    println!(
        "{} samples x {} passes ({:.0} s of data each) in {:.2} s wall, transport {}",
        result.samples, result.passes.len(), result.data_seconds, result.wall_seconds, result.transport
    );
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&result)?;
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Calibrate { config, transport, passes, json } => calibrate(config, transport, passes, json),
    }
}
