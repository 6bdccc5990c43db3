//! `sinscal-estimator`: the estimator service of the sinscal pipeline, one process.

use std::process::ExitCode;

use clap::Parser;
use sinscal_services::process::{main_for, Service, ServiceArgs};

#[derive(Parser)]
#[command(name = "sinscal-estimator", version, about = "The estimator stage of a sinscal pipeline")]
struct Cli {
    #[command(flatten)]
    args: ServiceArgs,
}

fn main() -> ExitCode {
    main_for(Service::Estimator, &Cli::parse().args)
}
