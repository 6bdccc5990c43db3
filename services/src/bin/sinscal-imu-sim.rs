//! `sinscal-imu-sim`: one service of the sinscal pipeline, one process; takes only its own options.

use std::process::ExitCode;

use sinscal_services::service::entry::{main_with, ServiceCommand};

fn main() -> ExitCode {
    main_with("sinscal-imu-sim", "The simulated IMU of a sinscal pipeline (the source)", ServiceCommand::ImuSim)
}
