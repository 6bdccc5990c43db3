//! `sinscal`: the command-line tool. It parses the command line ([`sinscal_services::cli`])
//! and runs the subcommand's module (`sinscal_services::commands`); the completion script and
//! the man page are generated here from the same tree, and the hidden `service` subcommand
//! runs one stage of a supervised pipeline (`sinscal_services::service::entry`).

use std::process::ExitCode;

use sinscal_services::cli::{Cli, Command};
use sinscal_services::commands::calibrate::calibrate;
use sinscal_services::commands::compensate::compensate;
use sinscal_services::commands::convert::convert;
use sinscal_services::commands::latency::latency;
use sinscal_services::commands::simulate::simulate;

/// Writes generated text to stdout, a closed pipe (`| head`) an error rather than a panic.
fn write_stdout(bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(bytes).and_then(|()| stdout.flush()).map_err(|error| anyhow::anyhow!("writing to standard output: {error}"))
}

fn main() -> ExitCode {
    sinscal_services::service::logging::init();
    let cli = Cli::parse_args();
    let outcome = match cli.command {
        Command::Calibrate(args) => calibrate(args),
        Command::Latency(args) => latency(args),
        Command::Simulate(args) => simulate(args),
        Command::Convert(args) => convert(args),
        Command::Compensate(args) => compensate(args),
        Command::Plan(args) => sinscal_services::commands::plan::run(args),
        Command::Navigate(args) => sinscal_services::commands::navigate::run(args),
        Command::Noise(args) => sinscal_services::commands::noise::run(args),
        Command::Export(args) => sinscal_services::commands::export::run(args),
        Command::Thermal(args) => sinscal_services::commands::thermal::run(args),
        Command::Monitor(args) => sinscal_services::commands::monitor::run(args),
        Command::Montecarlo(args) => sinscal_services::commands::montecarlo::run(args),
        Command::ZenohKey { command } => sinscal_services::commands::zenoh_key::run(command),
        Command::Config { command } => sinscal_services::commands::config::run(command),
        Command::Completions { shell } => {
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::tree(), "sinscal", &mut script);
            write_stdout(&script)
        }
        Command::Man => {
            let mut page = Vec::new();
            clap_mangen::Man::new(Cli::tree()).render(&mut page).map_err(anyhow::Error::from).and_then(|()| write_stdout(&page))
        }
        Command::Service { service } => return sinscal_services::service::entry::main_for(service),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) if error.downcast_ref::<sinscal_services::outputs::tables::StdoutClosed>().is_some() => {
            eprintln!("sinscal: {error:#}");
            ExitCode::from(sinscal_services::outputs::tables::STDOUT_CLOSED_EXIT_CODE)
        }
        Err(error) => {
            eprintln!("sinscal: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
