//! `sinscal`: the command-line tool; each subcommand is a module of `sinscal_services::commands`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use sinscal_services::commands::calibrate::{calibrate, CalibrateArgs};
use sinscal_services::commands::compensate::{compensate, CompensateArgs};
use sinscal_services::commands::convert::{convert, ConvertArgs};
use sinscal_services::commands::latency::{latency, LatencyArgs};
use sinscal_services::commands::simulate::{simulate, SimulateArgs};
use sinscal_services::process::ServiceCommand;

#[derive(Parser)]
#[command(name = "sinscal", version, about = "Systematic calibration of an RLG strapdown INS")]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
    /// Prove a calibration: free-inertial navigation of a validation recording from its own
    /// alignment, raw and compensated, with the position, velocity and attitude errors.
    Navigate(sinscal_services::navigate::NavigateArgs),
    /// The sensors' noise from a long still recording: the overlapping Allan deviation of
    /// each, ARW, VRW, bias instability, correlation time, rate random walk.
    Noise(sinscal_services::commands::noise::NoiseArgs),
    /// Export a calibration result for flight code (a C header).
    Export(sinscal_services::export::ExportArgs),
    /// Watch a running pipeline: each parameter's running estimate, sigma and trend, each
    /// stage's latency, late samples and progress (it never disturbs the pipeline).
    Monitor(sinscal_services::monitor::MonitorArgs),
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Calibrate(args) => calibrate(args),
        Command::Latency(args) => latency(args),
        Command::Simulate(args) => simulate(args),
        Command::Convert(args) => convert(args),
        Command::Compensate(args) => compensate(args),
        Command::Plan(args) => sinscal_services::plan::run(args),
        Command::Navigate(args) => sinscal_services::navigate::run(args),
        Command::Noise(args) => sinscal_services::commands::noise::run(args),
        Command::Export(args) => sinscal_services::export::run(args),
        Command::Monitor(args) => sinscal_services::monitor::run(args),
        Command::Montecarlo(args) => sinscal_services::montecarlo::run(args),
        Command::Service { service } => return sinscal_services::process::main_for(service),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) if error.downcast_ref::<sinscal_services::commands::output::StdoutClosed>().is_some() => {
            eprintln!("sinscal: {error:#}");
            ExitCode::from(sinscal_services::commands::output::STDOUT_CLOSED_EXIT_CODE)
        }
        Err(error) => {
            eprintln!("sinscal: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
