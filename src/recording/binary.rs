//! The native binary format (the fast path): header, checksummed blocks, the streaming reader and the writer.
//!
//! Little-endian throughout:
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic [`BINARY_MAGIC`] `b"SINSCAL\0"` |
//! | 4 | format version, u32 ([`BINARY_VERSION`]) |
//! | 4 | header length `H`, u32 (at most [`MAX_HEADER_BYTES`]) |
//! | H | header, bincode 1.3 (fixed-int little-endian): sample rate, latitude, height, units, axes, source, sample count, then (version 2) the site's gravity `Option<f64>` and (version 3) whether the samples carry a temperature, `bool` |
//! | 4 | CRC32 of the header bytes |
//! | per block | u32 sample count `n` (1..=[`BLOCK_SAMPLES`]), u32 CRC32 of the payload, payload `n` x 64 bytes: `time_s, dt_s, dtheta_rad[3], dvel_m_per_s[3]` as f64, or with a temperature `n` x 72 bytes: the same then `temperature_c` (deg C) |
//! | 4 | end marker: a block count of 0; nothing may follow |
//!
//! Samples are stored in SI increments (`rad`, `m/s`); `seq` is not stored (it is the
//! index). The temperature is stored only when the recording has one (the header's flag), so
//! a recording without one costs what it did in version 2. Errors name the byte offset (and
//! the block for a checksum mismatch).

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::maths::earth::GRAVITY_RANGE_M_S2;
use crate::output_file::OutputFile;
use crate::stages::messages::{ImuSample, NO_TEMPERATURE_C};

use super::binary_checks::StreamChecks;
use super::*;

/// First bytes of a native binary recording.
pub const BINARY_MAGIC: [u8; 8] = *b"SINSCAL\0";
/// The binary format version this build writes (and reads, with versions 1 and 2).
/// Version 2 adds the site's measured gravity to the header; version 3 a flag saying
/// whether every sample carries the IMU's temperature (then stored after its increments).
/// Older files read as they always did: version 1 as giving no gravity, both as having no
/// temperature.
pub const BINARY_VERSION: u32 = 3;
/// The first binary format version, still read: its header has no gravity.
pub const BINARY_VERSION_NO_GRAVITY: u32 = 1;
/// The second binary format version, still read: its samples have no temperature.
pub const BINARY_VERSION_NO_TEMPERATURE: u32 = 2;
/// Samples per block of a binary recording (the writer fills blocks to this).
pub const BLOCK_SAMPLES: usize = 4096;
/// Largest binary header accepted, bytes.
pub const MAX_HEADER_BYTES: u32 = 64 * 1024;
/// Gyro units of the samples in a binary recording.
pub const BINARY_GYRO_UNITS: &str = "rad";
/// Accelerometer units of the samples in a binary recording.
pub const BINARY_ACCEL_UNITS: &str = "m/s";
/// Bytes per stored sample: eight f64, nine with a temperature.
fn sample_bytes(has_temperature: bool) -> usize {
    8 * if has_temperature { 9 } else { 8 }
}
/// Byte offset of the binary header (after magic, version and header length).
const HEADER_OFFSET: u64 = 16;

/// The bincode-encoded header of a binary recording as version 1 has it; version 2
/// encodes `(BinaryHeader, gravity_m_s2: Option<f64>)`, the same fields then the gravity,
/// and version 3 `(BinaryHeader, gravity_m_s2: Option<f64>, has_temperature: bool)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct BinaryHeader {
    sample_rate_hz: f64,
    latitude_deg: Option<f64>,
    height_m: Option<f64>,
    gyro_units: String,
    accel_units: String,
    axes: String,
    source: String,
    sample_count: u64,
}

/// bincode 1.3 settings of the header: fixed-width little-endian integers, a size
/// limit, no trailing bytes.
fn header_codec() -> impl bincode::Options {
    use bincode::Options;
    bincode::DefaultOptions::new().with_fixint_encoding().with_little_endian().with_limit(MAX_HEADER_BYTES as u64).reject_trailing_bytes()
}

/// Write a recording in the native binary format, whole or not at all ([`OutputFile`]).
pub fn write_binary(path: &Path, recording: &Recording) -> Result<(), RecordingError> {
    let origin = path.display().to_string();
    recording.validate(&origin)?; // before creating the file, so a bad recording leaves none
    let write_error = |source| RecordingError::Write { origin: origin.clone(), cause: source };
    let mut file = OutputFile::create(path).map_err(write_error)?;
    write_binary_to(&mut file, &origin, recording)?;
    file.commit().map_err(write_error)
}

/// Write a recording in the native binary format to any writer; `origin` names it in errors.
pub fn write_binary_to(writer: impl Write, origin: &str, recording: &Recording) -> Result<(), RecordingError> {
    recording.validate(origin)?;
    let mut blocks = BinaryWriter::new(writer, origin, &recording.metadata, recording.samples.len() as u64)?;
    for sample in &recording.samples {
        blocks.push(sample)?;
    }
    blocks.finish().map(|_| ())
}

/// The native binary format written sample by sample, one block of [`BLOCK_SAMPLES`] in
/// memory: for recordings too long to hold (a simulated scheme, a live tap). The sample
/// count goes in the header, so it is declared up front; [`finish`](Self::finish) refuses a
/// stream that did not deliver it. Each sample gets the checks of [`Recording::validate`].
pub struct BinaryWriter<W: Write> {
    w: W,
    origin: String,
    declared: u64,
    written: u64,
    checks: StreamChecks,
    /// Whether each sample's temperature is stored (the header's flag).
    has_temperature: bool,
    payload: Vec<u8>,
    in_block: usize,
}

impl<W: Write> BinaryWriter<W> {
    /// Write the preamble and the header of a recording of `sample_count` samples.
    pub fn new(writer: W, origin: &str, metadata: &RecordingMetadata, sample_count: u64) -> Result<Self, RecordingError> {
        use bincode::Options;
        let rate = metadata.sample_rate_hz;
        if !(rate.is_finite() && rate > 0.0 && rate <= MAX_SAMPLE_RATE_HZ) {
            return Err(RecordingError::InvalidRecording { origin: origin.to_string(), index: 0, reason: format!("metadata sample rate {rate} Hz must be in (0, 1e6]") });
        }
        let mut w = writer;
        let write_error = |source| RecordingError::Write { origin: origin.to_string(), cause: source };
        let header = BinaryHeader {
            sample_rate_hz: rate,
            latitude_deg: metadata.latitude_deg,
            height_m: metadata.height_m,
            gyro_units: BINARY_GYRO_UNITS.to_string(),
            accel_units: BINARY_ACCEL_UNITS.to_string(),
            axes: metadata.axes.clone(),
            source: metadata.source.clone(),
            sample_count,
        };
        let header_bytes = header_codec().serialize(&(header, metadata.gravity_m_s2, metadata.has_temperature)).map_err(|e| RecordingError::InvalidRecording {
            origin: origin.to_string(),
            index: 0,
            reason: format!("metadata cannot be encoded (at most {MAX_HEADER_BYTES} bytes): {e}"),
        })?;
        w.write_all(&BINARY_MAGIC).map_err(write_error)?;
        w.write_all(&BINARY_VERSION.to_le_bytes()).map_err(write_error)?;
        w.write_all(&(header_bytes.len() as u32).to_le_bytes()).map_err(write_error)?;
        w.write_all(&header_bytes).map_err(write_error)?;
        w.write_all(&crc32fast::hash(&header_bytes).to_le_bytes()).map_err(write_error)?;
        let has_temperature = metadata.has_temperature;
        let payload = Vec::with_capacity(BLOCK_SAMPLES * sample_bytes(has_temperature));
        let checks = StreamChecks::new(has_temperature);
        Ok(BinaryWriter { w, origin: origin.to_string(), declared: sample_count, written: 0, checks, has_temperature, payload, in_block: 0 })
    }

    fn write_error(&self, source: io::Error) -> RecordingError {
        RecordingError::Write { origin: self.origin.clone(), cause: source }
    }

    /// Append one sample (its `seq` is not stored: it is the index).
    pub fn push(&mut self, s: &ImuSample) -> Result<(), RecordingError> {
        let index = self.written as usize;
        let invalid = |reason: String| RecordingError::InvalidRecording { origin: self.origin.clone(), index, reason };
        if self.written >= self.declared {
            return Err(invalid(format!("more samples than the {} declared in the header", self.declared)));
        }
        self.checks.check(s, 0).map_err(|refusal| invalid(refusal.reason))?;
        let temperature = self.has_temperature.then_some(s.temperature_c);
        for v in [s.time_s, s.dt_s].into_iter().chain(s.dtheta_rad).chain(s.dvel_m_per_s).chain(temperature) {
            self.payload.extend_from_slice(&v.to_le_bytes());
        }
        self.written += 1;
        self.in_block += 1;
        if self.in_block == BLOCK_SAMPLES {
            self.write_block()?;
        }
        Ok(())
    }

    fn write_block(&mut self) -> Result<(), RecordingError> {
        if self.in_block == 0 {
            return Ok(());
        }
        let frame = [(self.in_block as u32).to_le_bytes(), crc32fast::hash(&self.payload).to_le_bytes()];
        for bytes in [&frame[0][..], &frame[1][..]] {
            self.w.write_all(bytes).map_err(|e| self.write_error(e))?;
        }
        self.w.write_all(&self.payload).map_err(|e| self.write_error(e))?;
        self.payload.clear();
        self.in_block = 0;
        Ok(())
    }

    /// Write the last block and the end marker; the writer back.
    pub fn finish(mut self) -> Result<W, RecordingError> {
        if self.written != self.declared {
            return Err(RecordingError::InvalidRecording {
                origin: self.origin.clone(),
                index: self.written as usize,
                reason: format!("the stream ended after {} samples; the header declares {}", self.written, self.declared),
            });
        }
        self.write_block()?;
        self.w.write_all(&0u32.to_le_bytes()).map_err(|e| self.write_error(e))?;
        self.w.flush().map_err(|e| self.write_error(e))?;
        Ok(self.w)
    }
}

/// A reader that knows its byte offset and reports short reads as truncation there.
pub(crate) struct OffsetReader<'a, R> {
    pub(crate) inner: R,
    pub(crate) origin: &'a str,
    pub(crate) offset: u64,
}

impl<R: Read> OffsetReader<'_, R> {
    /// Read up to `buffer.len()` bytes; the count read (short only at the end of the data).
    pub(crate) fn fill(&mut self, buffer: &mut [u8]) -> Result<usize, RecordingError> {
        let mut got = 0;
        while got < buffer.len() {
            match self.inner.read(&mut buffer[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => return Err(RecordingError::BinaryIo { origin: self.origin.to_string(), offset: self.offset + got as u64, cause: source }),
            }
        }
        self.offset += got as u64;
        Ok(got)
    }

    /// Read exactly `buffer.len()` bytes of `what`, else a truncation error.
    fn exact(&mut self, buffer: &mut [u8], what: &str) -> Result<(), RecordingError> {
        let start = self.offset;
        let got = self.fill(buffer)?;
        if got < buffer.len() {
            return Err(RecordingError::Truncated {
                origin: self.origin.to_string(),
                offset: self.offset,
                reason: format!("{what}: {} bytes from byte {start} expected, the data end after {got}", buffer.len()),
            });
        }
        Ok(())
    }

    fn u32(&mut self, what: &str) -> Result<u32, RecordingError> {
        let mut bytes = [0; 4];
        self.exact(&mut bytes, what)?;
        Ok(u32::from_le_bytes(bytes))
    }
}

/// Read a native binary recording from a file.
pub fn read_binary(path: &Path) -> Result<Recording, RecordingError> {
    let file = File::open(path).map_err(|source| RecordingError::Open { path: path.to_path_buf(), cause: source })?;
    read_binary_from(BufReader::with_capacity(1 << 16, file), &path.display().to_string())
}

/// Read a native binary recording from any reader; `origin` names it in errors.
pub fn read_binary_from(reader: impl Read, origin: &str) -> Result<Recording, RecordingError> {
    let mut blocks = BinaryReader::new(reader, origin)?;
    let samples = blocks.by_ref().collect::<Result<Vec<_>, _>>()?;
    Ok(Recording { metadata: blocks.metadata, samples })
}

/// A binary recording read block by block: an iterator over its samples that holds one
/// block of [`BLOCK_SAMPLES`] at a time, so a pass over a file of any length runs in
/// constant memory. Every block's CRC and every sample are checked as they are read, with
/// the same errors as [`read_binary_from`] (which collects it): the end marker, the header's
/// sample count and trailing bytes when the end is reached. After an error it ends.
/// [`BinaryReader::rewind`] starts a new pass from the first sample.
pub struct BinaryReader<R> {
    inner: R,
    origin: String,
    /// Byte offset of `inner`.
    offset: u64,
    pub(crate) metadata: RecordingMetadata,
    sample_count: u64,
    /// Byte offset of the first block.
    data_offset: u64,
    /// Applied to every sample (a recording not in the body axes, read with an axis map).
    pub(crate) axes: AxisMap,
    checks: StreamChecks,
    /// The clock over the whole file, once a pass has reached the end marker.
    clock: Option<ClockFit>,
    /// Bytes per stored sample (with the temperature or without).
    sample_bytes: usize,
    payload: Vec<u8>,
    block: u64,
    block_samples: usize,
    next_in_block: usize,
    payload_offset: u64,
    produced: u64,
    done: bool,
}

impl BinaryReader<BufReader<File>> {
    /// Open a binary recording and read its header.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let file = File::open(path).map_err(|source| RecordingError::Open { path: path.to_path_buf(), cause: source })?;
        BinaryReader::new(BufReader::with_capacity(1 << 16, file), &path.display().to_string())
    }
}

impl<R: Read> BinaryReader<R> {
    /// Read the preamble and header from `reader`; `origin` names it in errors.
    pub fn new(reader: R, origin: &str) -> Result<Self, RecordingError> {
        use bincode::Options;
        let mut r = OffsetReader { inner: reader, origin, offset: 0 };
        let mut magic = [0u8; 8];
        let got = r.fill(&mut magic)?;
        if magic[..got] != BINARY_MAGIC[..got] || got < magic.len() {
            if magic[..got] == BINARY_MAGIC[..got] {
                return Err(RecordingError::Truncated { origin: origin.to_string(), offset: got as u64, reason: "magic bytes: 8 bytes expected".into() });
            }
            return Err(RecordingError::BadMagic { origin: origin.to_string(), found: format!("{:02x?}", &magic[..got]), expected: format!("{:02x?}", BINARY_MAGIC) });
        }
        let version = r.u32("format version")?;
        if !(BINARY_VERSION_NO_GRAVITY..=BINARY_VERSION).contains(&version) {
            return Err(RecordingError::Version { origin: origin.to_string(), offset: 8, found: version, supported: BINARY_VERSION });
        }
        let header_length = r.u32("header length")?;
        if header_length > MAX_HEADER_BYTES {
            return Err(RecordingError::BinaryHeader {
                origin: origin.to_string(),
                offset: 12,
                reason: format!("header length {header_length} bytes exceeds MAX_HEADER_BYTES = {MAX_HEADER_BYTES}"),
            });
        }
        let mut header_bytes = vec![0u8; header_length as usize];
        r.exact(&mut header_bytes, "header")?;
        let stored = r.u32("header checksum")?;
        let computed = crc32fast::hash(&header_bytes);
        if stored != computed {
            return Err(RecordingError::Checksum { origin: origin.to_string(), what: "header".into(), offset: HEADER_OFFSET, stored, computed });
        }
        let header_error = |reason: String| RecordingError::BinaryHeader { origin: origin.to_string(), offset: HEADER_OFFSET, reason };
        let decoded = match version {
            BINARY_VERSION_NO_GRAVITY => header_codec().deserialize::<BinaryHeader>(&header_bytes).map(|header| (header, None, false)),
            BINARY_VERSION_NO_TEMPERATURE => header_codec().deserialize::<(BinaryHeader, Option<f64>)>(&header_bytes).map(|(header, gravity)| (header, gravity, false)),
            _ => header_codec().deserialize::<(BinaryHeader, Option<f64>, bool)>(&header_bytes),
        };
        let (header, gravity_m_s2, has_temperature) = decoded.map_err(|e| header_error(format!("cannot decode (version {version}): {e}")))?;
        let rate = header.sample_rate_hz;
        if !(rate.is_finite() && rate > 0.0 && rate <= MAX_SAMPLE_RATE_HZ) {
            return Err(header_error(format!("sample rate {rate} Hz must be in (0, 1e6]")));
        }
        if header.gyro_units != BINARY_GYRO_UNITS || header.accel_units != BINARY_ACCEL_UNITS {
            return Err(header_error(format!(
                "units `{}`, `{}`: this reader takes `{BINARY_GYRO_UNITS}`, `{BINARY_ACCEL_UNITS}`",
                quote(&header.gyro_units),
                quote(&header.accel_units)
            )));
        }
        // The site's own range checks, as the config's and the CSV comments' (a header is
        // not the command line: it is reported as the header's field).
        let check_site = |name: &str, value: Option<f64>, in_range: fn(f64) -> bool, reason: &str| match value {
            Some(value) if !in_range(value) => Err(header_error(format!("field {name} {value:?}: {reason}"))),
            _ => Ok(()),
        };
        check_site("latitude_deg", header.latitude_deg, latitude_in_range, LATITUDE_RANGE_REASON)?;
        check_site("height_m", header.height_m, height_in_range, HEIGHT_RANGE_REASON)?;
        if header.axes != SINSCAL_BODY_AXES && header.axes.parse::<AxisMap>().is_err() {
            return Err(header_error(format!(
                "axes `{}`: neither `{SINSCAL_BODY_AXES}` nor an axis map (identity, frd, flu, or e.g. x=+y,y=+x,z=-z)",
                quote(&header.axes)
            )));
        }
        if let Some(gravity) = gravity_m_s2.filter(|g| !GRAVITY_RANGE_M_S2.contains(g)) {
            return Err(header_error(format!("gravity_m_s2 {gravity}: {GRAVITY_RANGE_REASON}")));
        }
        let metadata = RecordingMetadata {
            sample_rate_hz: rate,
            latitude_deg: header.latitude_deg,
            height_m: header.height_m,
            gravity_m_s2,
            axes: header.axes,
            source: header.source,
            has_temperature,
        };
        Ok(BinaryReader {
            offset: r.offset,
            data_offset: r.offset,
            inner: r.inner,
            origin: origin.to_string(),
            metadata,
            sample_count: header.sample_count,
            axes: AxisMap::IDENTITY,
            checks: StreamChecks::reading(rate, has_temperature),
            clock: None,
            sample_bytes: sample_bytes(has_temperature),
            payload: vec![0u8; BLOCK_SAMPLES * sample_bytes(has_temperature)],
            block: 0,
            block_samples: 0,
            next_in_block: 0,
            payload_offset: 0,
            produced: 0,
            done: false,
        })
    }

    /// What the header says about the recording (with any axis map applied).
    pub fn metadata(&self) -> &RecordingMetadata {
        &self.metadata
    }

    /// The number of samples the header declares (the end of a pass checks it).
    pub fn sample_count(&self) -> u64 {
        self.sample_count
    }

    /// The clock of the header's rate and the jitter about it, once a pass has read the
    /// whole file (the end marker).
    pub fn clock(&self) -> Option<ClockFit> {
        self.clock
    }

    /// Read the next block into `payload`; false at the end marker (after the end checks).
    fn read_block(&mut self) -> Result<bool, RecordingError> {
        let origin = self.origin.as_str();
        let mut r = OffsetReader { inner: &mut self.inner, origin, offset: self.offset };
        let block = self.block;
        let block_offset = r.offset;
        let count = r.u32(&format!("block {block} sample count"))? as usize;
        if count == 0 {
            if self.produced != self.sample_count {
                return Err(RecordingError::BinaryData {
                    origin: origin.to_string(),
                    offset: r.offset - 4,
                    reason: format!("end marker after {} samples, the header says {}", self.produced, self.sample_count),
                });
            }
            let end = r.offset;
            let mut extra = [0u8; 1];
            if r.fill(&mut extra)? > 0 {
                return Err(RecordingError::BinaryData { origin: origin.to_string(), offset: end, reason: "data after the end marker".into() });
            }
            self.offset = r.offset;
            // The whole file's verdict on its time stamps: the jitter about the clock line.
            self.clock = self.checks.finish(&self.origin, end)?;
            return Ok(false);
        }
        if count > BLOCK_SAMPLES {
            return Err(RecordingError::BinaryData {
                origin: origin.to_string(),
                offset: block_offset,
                reason: format!("block {block}: sample count {count} exceeds BLOCK_SAMPLES = {BLOCK_SAMPLES}"),
            });
        }
        if self.produced + count as u64 > self.sample_count {
            return Err(RecordingError::BinaryData {
                origin: origin.to_string(),
                offset: block_offset,
                reason: format!("block {block}: {} samples so far plus {count} exceed the header's count {}", self.produced, self.sample_count),
            });
        }
        let stored = r.u32(&format!("block {block} checksum"))?;
        let payload_offset = r.offset;
        let bytes = &mut self.payload[..count * self.sample_bytes];
        r.exact(bytes, &format!("block {block} samples"))?;
        let computed = crc32fast::hash(bytes);
        if stored != computed {
            return Err(RecordingError::Checksum { origin: origin.to_string(), what: format!("block {block}"), offset: block_offset, stored, computed });
        }
        self.offset = r.offset;
        self.payload_offset = payload_offset;
        self.block += 1;
        self.block_samples = count;
        self.next_in_block = 0;
        Ok(true)
    }

    /// The next sample, decoded and checked; `None` after the end marker.
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        if self.next_in_block == self.block_samples && !self.read_block()? {
            return Ok(None);
        }
        let i = self.next_in_block;
        let chunk = &self.payload[i * self.sample_bytes..(i + 1) * self.sample_bytes];
        let value = |k: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&chunk[8 * k..8 * k + 8]);
            f64::from_le_bytes(b)
        };
        let sample = ImuSample {
            seq: self.produced,
            time_s: value(0),
            dt_s: value(1),
            dtheta_rad: [value(2), value(3), value(4)],
            dvel_m_per_s: [value(5), value(6), value(7)],
            temperature_c: if self.metadata.has_temperature { value(8) } else { NO_TEMPERATURE_C },
        };
        let offset = self.payload_offset + (i * self.sample_bytes) as u64;
        self.checks.check(&sample, offset).map_err(|refusal| RecordingError::BinaryData {
            origin: self.origin.clone(),
            offset: refusal.offset,
            reason: format!("sample {}: {}", refusal.index, refusal.reason),
        })?;
        self.next_in_block += 1;
        self.produced += 1;
        Ok(Some(ImuSample { dtheta_rad: self.axes.apply(sample.dtheta_rad), dvel_m_per_s: self.axes.apply(sample.dvel_m_per_s), ..sample }))
    }
}

impl<R: Read + Seek> BinaryReader<R> {
    /// Back to the first sample, for another pass (the header is not read again).
    pub fn rewind(&mut self) -> Result<(), RecordingError> {
        self.inner.seek(SeekFrom::Start(self.data_offset)).map_err(|source| RecordingError::BinaryIo {
            origin: self.origin.clone(),
            offset: self.data_offset,
            cause: source,
        })?;
        self.offset = self.data_offset;
        self.checks = StreamChecks::reading(self.metadata.sample_rate_hz, self.metadata.has_temperature);
        (self.block, self.block_samples, self.next_in_block, self.produced, self.done) = (0, 0, 0, 0, false);
        Ok(())
    }
}

impl<R: Read> SampleStream for BinaryReader<R> {
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        BinaryReader::next_sample(self)
    }

    fn done(&mut self) -> &mut bool {
        &mut self.done
    }
}

impl<R: Read> Iterator for BinaryReader<R> {
    type Item = Result<ImuSample, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        next_item(self)
    }
}
