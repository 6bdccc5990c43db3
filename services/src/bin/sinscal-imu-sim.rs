//! `sinscal-imu-sim`: the imu-sim service of the sinscal pipeline, one process.

use std::process::ExitCode;

use clap::Parser;
use sinscal_services::process::{main_for, Service, ServiceArgs};

#[derive(Parser)]
#[command(name = "sinscal-imu-sim", version, about = "The imu-sim stage of a sinscal pipeline")]
struct Cli {
    #[command(flatten)]
    args: ServiceArgs,
}

fn main() -> ExitCode {
    main_for(Service::ImuSim, &Cli::parse().args)
}
