//! `sinscal simulate`: what the simulator would publish, written to a recording.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use crate::options::overrides::ConfigOverrides;
use crate::service::entry::write_recording;
use sinscal::output_file::OutputFile;
use sinscal::recording::{BinaryWriter, Recording, RecordingMetadata};
use sinscal::stages::messages::ImuSample;

#[derive(Args)]
pub struct SimulateArgs {
    /// Run configuration (TOML).
    #[arg(long, default_value = "config/swing.toml")]
    config: PathBuf,
    /// The recording to write: .bin for binary, .csv for CSV (increments); nothing else.
    #[arg(long)]
    out: PathBuf,
    /// The site's measured gravity, m/s^2, for the recording's header (overrides the
    /// config's `[site] gravity_m_s2`; the simulated truth stays the config's anomaly).
    #[arg(long)]
    gravity: Option<f64>,
}

pub fn simulate(args: SimulateArgs) -> Result<()> {
    let config = ConfigOverrides { gravity: args.gravity, ..ConfigOverrides::default() }.load(&args.config)?;
    let simulator = config.simulator()?;
    let metadata = RecordingMetadata::for_config(&config, format!("sinscal simulate --config {}", args.config.display()));
    let count = simulator.sample_count();
    if crate::service::entry::recording_format(&args.out)? == crate::service::entry::RecordingFormat::Binary {
        // Streamed to the file block by block: a recording of any length in constant memory.
        stream_binary(&args.out, &metadata, count, simulator)?;
    } else {
        write_recording(&args.out, &Recording { metadata, samples: simulator.collect() })?;
    }
    eprintln!("{}: {count} samples, {:.0} s at {} Hz", args.out.display(), count as f64 / config.sample_rate_hz, config.sample_rate_hz);
    Ok(())
}

/// Write `count` samples to a binary recording as they come; a failed write leaves the old
/// file, or none ([`OutputFile`]).
pub fn stream_binary(path: &Path, metadata: &RecordingMetadata, count: u64, samples: impl Iterator<Item = ImuSample>) -> Result<()> {
    let mut file = OutputFile::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut writer = BinaryWriter::new(&mut file, &path.display().to_string(), metadata, count)?;
    for sample in samples {
        writer.push(&sample)?;
    }
    writer.finish()?;
    file.commit().with_context(|| format!("cannot write {}", path.display()))
}
