//! `sinscal zenoh-key new FILE`: a new shared key of the Zenoh bridge
//! ([`crate::service::bridge::key`]).

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

use crate::service::bridge::key::ZenohKey;

/// `sinscal zenoh-key`: the bridge's shared key.
#[derive(Subcommand, Clone, Debug)]
pub enum ZenohKeyCommand {
    /// Make a new random key in FILE (mode 0600; an existing FILE is never replaced). Give the
    /// same file to `sinscal-bridge --zenoh-key` and `sinscal monitor --zenoh-key`.
    New {
        /// The key file to create.
        file: PathBuf,
    },
}

/// Runs `sinscal zenoh-key ...`.
pub fn run(command: ZenohKeyCommand) -> Result<()> {
    match command {
        ZenohKeyCommand::New { file } => {
            ZenohKey::generate()?.write_new(&file)?;
            eprintln!(
                "sinscal: wrote a new Zenoh key to {} (mode 0600). Copy it to each monitor's host over a channel you trust (scp) and keep it mode 0600 there.",
                file.display()
            );
            Ok(())
        }
    }
}
