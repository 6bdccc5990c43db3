//! Online calibration (`calibrate --online`): the first pass runs on the live samples as
//! they arrive, while they are kept in a bounded on-disk buffer (the binary recording format,
//! written block by block); the later passes read that buffer as fast as the pipeline goes.
//! The buffer holds the same bits the live source delivered, so the result is the offline
//! run's on the same data.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use sinscal::recording::{BinaryWriter, ReadOptions, RecordingMetadata, RecordingReader, BLOCK_SAMPLES};
use sinscal::report::OnlineTiming;
use sinscal::stages::messages::ImuSample;

use sinscal_pipeline::protocol::{BoxError, PassEnd, SampleSource};

/// Bytes a sample takes in the binary format (`time_s, dt_s, dtheta_rad[3], dvel_m_per_s[3]`).
const BUFFER_SAMPLE_BYTES: u64 = 64;
/// Bytes each block of [`BLOCK_SAMPLES`] adds (count and CRC32), and the header at most.
const BUFFER_BLOCK_BYTES: u64 = 8;
const BUFFER_HEADER_BYTES: u64 = 64 * 1024;
/// The buffer's default bound, MiB: 16.7 h of a 1 kHz IMU.
pub const DEFAULT_BUFFER_MAX_MIB: u64 = 4096;
/// File name of the buffer in a supervised run's directory.
pub const BUFFER_FILE: &str = "online-buffer.bin";

/// Bytes the buffer of one pass of `samples` takes on disk, at most.
pub fn buffer_bytes(samples: u64) -> u64 {
    BUFFER_HEADER_BYTES + samples * BUFFER_SAMPLE_BYTES + samples.div_ceil(BLOCK_SAMPLES as u64) * BUFFER_BLOCK_BYTES
}

/// Refuses a pass whose buffer would exceed `max_mib` or the free space of `path`'s
/// file system, before the first sample: an online run must not fail hours in.
pub fn check_buffer_room(path: &Path, samples: u64, max_mib: u64) -> Result<()> {
    let needed = buffer_bytes(samples);
    let mib = |bytes: u64| bytes as f64 / (1024.0 * 1024.0);
    if needed > max_mib.saturating_mul(1024 * 1024) {
        bail!("--online: one pass of {samples} samples needs a {:.1} MiB buffer, beyond --online-buffer-max-mib {max_mib}", mib(needed));
    }
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if let Ok(free) = sinscal_pipeline::iox::files::free_bytes(dir) {
        if needed > free {
            bail!("--online: the buffer of {:.1} MiB does not fit in the {:.1} MiB free in {}", mib(needed), mib(free), dir.display());
        }
    }
    Ok(())
}

/// A live source whose first pass is kept on disk for the later passes.
pub struct Buffered {
    live: Box<dyn SampleSource>,
    path: PathBuf,
    metadata: RecordingMetadata,
    samples: u64,
    /// The first pass's buffer while it is written.
    writer: Option<BinaryWriter<BufWriter<File>>>,
    /// The buffer read back, for the later passes.
    reader: Option<RecordingReader>,
    pass: u32,
}

impl Buffered {
    /// `live` delivers `samples` samples (the scheme's length) in its first pass; they are
    /// written to `path`, with `metadata` (rate, site) in its header.
    pub fn new(live: Box<dyn SampleSource>, path: PathBuf, metadata: RecordingMetadata, samples: u64) -> Self {
        Buffered { live, path, metadata, samples, writer: None, reader: None, pass: 0 }
    }

    /// The next live sample, written to the buffer on its way; the buffer is finished (last
    /// block, end marker) when the live pass ends.
    fn next_live(&mut self) -> Option<Result<ImuSample, BoxError>> {
        match self.live.next_sample() {
            Some(Ok(sample)) => {
                let kept = self.writer.as_mut().map_or(Ok(()), |w| w.push(&sample));
                Some(kept.map(|_| sample).context("writing the online buffer").map_err(BoxError::from))
            }
            Some(Err(error)) => Some(Err(error)),
            None => match self.writer.take()?.finish() {
                Ok(_) => None,
                Err(error) => Some(Err(anyhow::Error::from(error).context("finishing the online buffer").into())),
            },
        }
    }
}

impl SampleSource for Buffered {
    fn start_pass(&mut self, pass: u32) -> Result<(), BoxError> {
        self.pass = pass;
        if pass == 0 {
            let origin = self.path.display().to_string();
            let file = sinscal_pipeline::run_state::open_private(&self.path, std::fs::OpenOptions::new().write(true).create(true).truncate(true))
                .with_context(|| format!("cannot create the online buffer {origin}"))?;
            self.writer = Some(BinaryWriter::new(BufWriter::with_capacity(1 << 16, file), &origin, &self.metadata, self.samples)?);
            return self.live.start_pass(0);
        }
        if self.reader.is_none() {
            self.reader = Some(RecordingReader::open(&self.path, &ReadOptions::default()).context("reading the online buffer")?);
        }
        let Some(reader) = self.reader.as_mut() else { unreachable!("opened above") };
        reader.rewind()?;
        Ok(())
    }

    fn next_sample(&mut self) -> Option<Result<ImuSample, BoxError>> {
        match (self.pass, self.reader.as_mut()) {
            (0, _) => self.next_live(),
            (_, Some(reader)) => reader.next().map(|sample| sample.map_err(BoxError::from)),
            (_, None) => None,
        }
    }
}

/// The timing of an online run from its pass ends, the result held at `now_ns`: from the last
/// live sample (the first pass's last) to the result, and the later passes' share of it.
pub fn timing(pass_ends: &[PassEnd], now_ns: u64) -> Option<OnlineTiming> {
    let first = pass_ends.first()?;
    let seconds = |from: u64| now_ns.saturating_sub(from) as f64 * 1e-9;
    (first.last_sample_published_ns > 0)
        .then(|| OnlineTiming { last_sample_to_result_s: seconds(first.last_sample_published_ns), later_passes_s: seconds(first.folded_ns) })
}
