//! The command-line options that several commands and services share: the config overrides
//! and how a config is loaded, how a recording is read, the transports, the site, verbosity.
//! A command's own options are beside it in [`crate::commands`]; a service's in
//! [`crate::service::args`].

pub mod config_file;
pub mod negative_numbers;
pub mod overrides;
pub mod pacing;
pub mod recording;
pub mod site;
pub mod transport;
pub mod verbosity;
