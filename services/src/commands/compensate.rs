//! `sinscal compensate`: a calibration result applied to a recording (with each sample's
//! temperature when the result has a thermal model).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use crate::options::recording::ReadArgs;
use crate::outputs::result_file::CalibrationFile;
use crate::service::entry::write_recording;
use crate::service::replay;

#[derive(Args)]
pub struct CompensateArgs {
    /// A calibration result (JSON, as `sinscal calibrate --json` writes).
    #[arg(long)]
    calibration: PathBuf,
    /// The recording to compensate (CSV or binary).
    input: PathBuf,
    /// The compensated recording to write: .bin for binary, .csv for CSV (increments); nothing else.
    output: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
}

pub fn compensate(args: CompensateArgs) -> Result<()> {
    crate::service::entry::recording_format(&args.output).context("the output recording")?;
    // The tolerant reader: a result with the extended model's fields (or a newer version's) reads.
    let calibration = CalibrationFile::read(&args.calibration)?;
    if let Some(note) = calibration.not_applied_note(true) {
        eprintln!("{}: {note}", args.calibration.display());
    }
    let mut compensator = calibration.compensator();
    let mut recording = replay::load(&args.input, &args.read)?;
    if let Some(first) = recording.samples.first() {
        calibration.check_temperature(first, &args.input)?;
    }
    for (index, sample) in recording.samples.iter_mut().enumerate() {
        *sample = compensator.process_checked(sample).map_err(|root| {
            anyhow::anyhow!(
                "{}: sample {index} (time {} s): {root}: the calibration's Da does not fit this recording's specific force ({})",
                args.input.display(),
                sinscal::recording::number(sample.time_s),
                args.calibration.display()
            )
        })?;
    }
    recording.metadata.source = format!("{} compensated with {}", recording.metadata.source, args.calibration.display());
    write_recording(&args.output, &recording)?;
    eprintln!("{} -> {}: {} samples compensated", args.input.display(), args.output.display(), recording.samples.len());
    Ok(())
}
