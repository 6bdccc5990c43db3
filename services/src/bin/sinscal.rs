//! `sinscal`: the command-line tool. It parses the command line ([`sinscal_services::cli`])
//! and runs the subcommand's module.

use std::process::ExitCode;

use clap::Parser;

use sinscal_services::cli::{Cli, Command};
use sinscal_services::commands::calibrate::calibrate;
use sinscal_services::commands::compensate::compensate;
use sinscal_services::commands::convert::convert;
use sinscal_services::commands::latency::latency;
use sinscal_services::commands::simulate::simulate;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Calibrate(args) => calibrate(args),
        Command::Latency(args) => latency(args),
        Command::Simulate(args) => simulate(args),
        Command::Convert(args) => convert(args),
        Command::Compensate(args) => compensate(args),
        Command::Plan(args) => sinscal_services::commands::plan::run(args),
        Command::Navigate(args) => sinscal_services::navigate::run(args),
        Command::Noise(args) => sinscal_services::commands::noise::run(args),
        Command::Export(args) => sinscal_services::export::run(args),
        Command::Monitor(args) => sinscal_services::monitor::run(args),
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
