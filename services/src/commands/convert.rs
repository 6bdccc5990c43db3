//! `sinscal convert`: a recording between CSV and binary (and axes or units on the way).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use crate::options::recording::ReadArgs;
use crate::options::site::SiteArgs;
use crate::service::entry::write_recording;
use crate::service::replay;
use sinscal::recording::Recording;

#[derive(Args)]
pub struct ConvertArgs {
    /// The recording to read (CSV or binary).
    input: PathBuf,
    /// The recording to write: .bin for binary, .csv for CSV (increments); nothing else.
    output: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
    #[command(flatten)]
    site: SiteArgs,
}

pub fn convert(args: ConvertArgs) -> Result<()> {
    crate::service::entry::recording_format(&args.output).context("the output recording")?;
    let mut options = args.read.options()?;
    options.latitude_deg = args.site.latitude;
    options.height_m = args.site.height;
    options.gravity_m_s2 = args.site.gravity;
    let recording = sinscal::recording::read_recording(&args.input, &options)?;
    check_units_of(&args.input, &recording, &options)?;
    write_recording(&args.output, &recording)?;
    let temperature = sinscal::recording::describe_temperature(sinscal::model::thermal::TemperatureSpan::of(recording.samples.iter().map(|s| s.temperature_c)));
    eprintln!("{} -> {}: {} samples, {temperature}", args.input.display(), args.output.display(), recording.samples.len());
    Ok(())
}

/// The units check of `calibrate --replay` on a recording being converted: in the still
/// stretch found in the data, against the site's gravity when the recording or the options
/// give the site, else against standard gravity with a tolerance covering every site.
pub fn check_units_of(path: &Path, recording: &Recording, options: &sinscal::recording::ReadOptions) -> Result<()> {
    let m = &recording.metadata;
    let normal = m.latitude_deg.map(|latitude| sinscal::maths::earth::normal_gravity_m_s2(latitude * sinscal::maths::units::DEG, m.height_m.unwrap_or(0.0)));
    let gravity = m.gravity_m_s2.or(normal);
    let window_s = match replay::still_window(path, recording, gravity, options)? {
        Ok(window_s) => window_s,
        Err(reason) => {
            tracing::warn!("{}: units checked over the first seconds only: no still stretch before a rotation ({reason})", path.display());
            return Ok(());
        }
    };
    replay::units_checked(path, &recording.samples, window_s, gravity, options)?;
    Ok(())
}
