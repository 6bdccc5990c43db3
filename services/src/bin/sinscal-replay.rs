//! `sinscal-replay`: one service of the sinscal pipeline, one process; takes only its own options.

use std::process::ExitCode;

use sinscal_services::service::entry::{main_with, ServiceCommand};

fn main() -> ExitCode {
    main_with("sinscal-replay", "The source for recorded data of a sinscal pipeline", ServiceCommand::Replay)
}
