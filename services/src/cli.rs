//! The `sinscal` command line: its subcommands and their arguments, as clap parses them.
//! It lives in the library rather than in the binary so that a test can parse every command
//! line the documentation shows (`tests/docs_commands.rs`) with the very parser users run.
//!
//! Every value-taking option takes a negative number too ([`numbers_may_be_negative`]).

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

use crate::options::negative_numbers::numbers_may_be_negative;

use crate::commands::calibrate::CalibrateArgs;
use crate::commands::compensate::CompensateArgs;
use crate::commands::convert::ConvertArgs;
use crate::commands::export::ExportArgs;
use crate::commands::latency::LatencyArgs;
use crate::commands::monitor::MonitorArgs;
use crate::commands::montecarlo::MonteCarloArgs;
use crate::commands::navigate::NavigateArgs;
use crate::commands::noise::NoiseArgs;
use crate::commands::plan::PlanArgs;
use crate::commands::simulate::SimulateArgs;
use crate::commands::thermal::ThermalArgs;
use crate::service::entry::ServiceCommand;

/// `sinscal` and its subcommand.
#[derive(Parser)]
#[command(
    name = "sinscal",
    version,
    about = "Systematic calibration of an RLG strapdown INS",
    after_help = "The user's guide is docs/src/ (docs/src/cli.md: every command; docs/result.schema.json: the result).\nDiagnostics: RUST_LOG=info|debug|trace, or -v/-q where a command has them."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

impl Cli {
    /// The command tree users run: clap's derive with [`numbers_may_be_negative`].
    pub fn tree() -> clap::Command {
        numbers_may_be_negative(Self::command())
    }

    /// Parses `argv` (the program name first) with [`Self::tree`].
    pub fn try_parse_args<I, T>(argv: I) -> Result<Self, clap::Error>
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        Self::from_arg_matches(&Self::tree().try_get_matches_from(argv)?)
    }

    /// Parses the process's arguments with [`Self::tree`]; on an error, prints clap's
    /// message and exits.
    pub fn parse_args() -> Self {
        Self::try_parse_args(std::env::args_os()).unwrap_or_else(|e| e.exit())
    }
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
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
    Plan(PlanArgs),
    /// Prove a calibration: free-inertial navigation of a validation recording from its own
    /// alignment, raw and compensated, with the position, velocity and attitude errors.
    Navigate(NavigateArgs),
    /// The sensors' noise from a long still recording: the overlapping Allan deviation of
    /// each, ARW, VRW, bias instability, correlation time, rate random walk.
    Noise(NoiseArgs),
    /// Export a calibration result for flight code (a C header).
    Export(ExportArgs),
    /// Fit calibrations made at several temperatures (a thermal chamber) into a thermal
    /// model: each parameter a polynomial in temperature, with the fit's chi-square check.
    Thermal(ThermalArgs),
    /// Watch a running pipeline: each parameter's running estimate, sigma and trend, each
    /// stage's latency, late samples and progress (it never disturbs the pipeline).
    Monitor(MonitorArgs),
    /// Many noise seeds in this process on all cores: is the reported sigma honest after
    /// each pass (NEES with the full covariance, error / sigma per parameter)?
    Montecarlo(MonteCarloArgs),
    /// The shared key of `sinscal-bridge` and `sinscal monitor --zenoh`: make one.
    ZenohKey {
        #[command(subcommand)]
        command: crate::commands::zenoh_key::ZenohKeyCommand,
    },
    /// The shipped configs and schemes: list them, or print one to start from.
    Config {
        #[command(subcommand)]
        command: crate::commands::config::ConfigCommand,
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
