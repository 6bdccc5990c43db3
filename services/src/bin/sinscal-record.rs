//! `sinscal-record`: one service of the sinscal pipeline, one process; takes only its own options.

use std::process::ExitCode;

use sinscal_services::service::entry::{main_with, ServiceCommand};

fn main() -> ExitCode {
    main_with("sinscal-record", "Records the raw samples of a sinscal pipeline", ServiceCommand::Record)
}
