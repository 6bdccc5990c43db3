//! `sinscal-record`: the record service of the sinscal pipeline, one process.

use std::process::ExitCode;

use clap::Parser;
use sinscal_services::process::{main_for, Service, ServiceArgs};

#[derive(Parser)]
#[command(name = "sinscal-record", version, about = "The record service of a sinscal pipeline")]
struct Cli {
    #[command(flatten)]
    args: ServiceArgs,
}

fn main() -> ExitCode {
    main_for(Service::Record, &Cli::parse().args)
}
