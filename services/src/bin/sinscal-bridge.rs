//! `sinscal-bridge`: republishes a running pipeline's live estimate, health and result on
//! Zenoh for `sinscal monitor --zenoh` on another host (see `sinscal_services::service::bridge`).

use std::process::ExitCode;

use clap::Parser;

use sinscal_services::service::bridge::{run, BridgeArgs};

/// Republishes a sinscal pipeline's live views on Zenoh (sinscal/<pipeline>/estimate|health|result), sealed with a shared key (make one: sinscal zenoh-key new FILE).
#[derive(Parser)]
#[command(name = "sinscal-bridge", version)]
struct Cli {
    #[command(flatten)]
    args: BridgeArgs,
}

fn main() -> ExitCode {
    sinscal_services::service::logging::init();
    match run(Cli::parse().args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("sinscal-bridge: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
