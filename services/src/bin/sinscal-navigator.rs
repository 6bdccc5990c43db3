//! `sinscal-navigator`: the navigator service of the sinscal pipeline, one process.

use std::process::ExitCode;

use clap::Parser;
use sinscal_services::process::{main_for, Service, ServiceArgs};

#[derive(Parser)]
#[command(name = "sinscal-navigator", version, about = "The navigator stage of a sinscal pipeline")]
struct Cli {
    #[command(flatten)]
    args: ServiceArgs,
}

fn main() -> ExitCode {
    main_for(Service::Navigator, &Cli::parse().args)
}
