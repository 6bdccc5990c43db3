//! `sinscal`: the command-line tool; each subcommand is a module of `sinscal_services::commands`.

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};

use sinscal_services::commands::calibrate::{calibrate, CalibrateArgs};
use sinscal_services::commands::compensate::{compensate, CompensateArgs};
use sinscal_services::commands::convert::{convert, ConvertArgs};
use sinscal_services::commands::latency::{latency, LatencyArgs};
use sinscal_services::commands::simulate::{simulate, SimulateArgs};
use sinscal_services::process::ServiceCommand;

#[derive(Parser)]
#[command(
    name = "sinscal",
    version,
    about = "Systematic calibration of an RLG strapdown INS",
    after_help = "The user's guide is docs/src/ (docs/src/cli.md: every command; docs/result.schema.json: the result).\nDiagnostics: RUST_LOG=info|debug|trace, or -v/-q where a command has them."
)]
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
    /// The shipped configs and schemes: list them, or print one to start from.
    Config {
        #[command(subcommand)]
        command: sinscal_services::commands::config::ConfigCommand,
    },
    /// Print a completion script for a shell to standard output, e.g.
    /// `sinscal completions bash > ~/.local/share/bash-completion/completions/sinscal`.
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff) to standard output, e.g. `sinscal man | man -l -`.
    Man,
    /// Run one service of a pipeline in this process (what the supervisor starts).
    #[command(hide = true)]
    Service {
        #[command(subcommand)]
        service: ServiceCommand,
    },
}

/// Writes generated text to stdout, a closed pipe (`| head`) an error rather than a panic.
fn write_stdout(bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(bytes).and_then(|()| stdout.flush()).map_err(|error| anyhow::anyhow!("writing to standard output: {error}"))
}

fn main() -> ExitCode {
    sinscal_services::logging::init();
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
        Command::Config { command } => sinscal_services::commands::config::run(command),
        Command::Completions { shell } => {
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "sinscal", &mut script);
            write_stdout(&script)
        }
        Command::Man => {
            let mut page = Vec::new();
            clap_mangen::Man::new(Cli::command()).render(&mut page).map_err(anyhow::Error::from).and_then(|()| write_stdout(&page))
        }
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
