//! `sinscal-replay`: the replay service of the sinscal pipeline, one process.

use std::process::ExitCode;

use clap::Parser;
use sinscal_services::process::{main_for, Service, ServiceArgs};

#[derive(Parser)]
#[command(name = "sinscal-replay", version, about = "The replay service of a sinscal pipeline")]
struct Cli {
    #[command(flatten)]
    args: ServiceArgs,
}

fn main() -> ExitCode {
    main_for(Service::Replay, &Cli::parse().args)
}
