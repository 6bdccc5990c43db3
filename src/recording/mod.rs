//! Recorded IMU data: the CSV exchange format (docs/src/formats.md, the CSV format), the native binary
//! format (the fast path), axis and unit mapping onto the IMU body frame, and what can
//! be learned from the data alone (the alignment window and the sensor noise).
//!
//! # Sample timing
//!
//! A row's (or a sample's) timestamp is the **end** of its interval: the row at
//! `time_s = t_k` holds the mean rate / mean specific force (rates form) or the
//! increments (increments form) over `(t_{k-1}, t_k]`, exactly as
//! [`ImuSample`](crate::stages::messages::ImuSample) holds `(time_s - dt_s, time_s]`.
//!
//! Every row's interval `dt_s` is the **nominal step** of the recording's clock, never
//! the difference of two (jittered) time stamps: a hardware-clocked IMU integrates over
//! its own clock's interval, and logging jitter must not leak into the increments.
//!
//! The nominal step is `1 / sample_rate_hz` when [`ReadOptions::sample_rate_hz`] is
//! given, else the slope of a least-squares line through **all** the time stamps
//! ([`TimestampCheck`]); if its rate lies within rounding (relative
//! [`RATE_SNAP_TOLERANCE`], the time stamps' resolution `2 |t| eps / step`, or 3 sigma of
//! the fit, whichever is largest) of a whole number of [`RATE_SNAP_RESOLUTION_HZ`], the step
//! is `1 / that rate` exactly (100 Hz data give exactly `dt = 0.01`). The time stamps
//! must follow that clock: a step beyond `max_gap_factor` (1.5) x nominal is a missing
//! sample, and a time stamp further than `jitter_tolerance` ([`DEFAULT_JITTER_TOLERANCE`],
//! 10 % of the step) from the line is an error; the jitter (rms, max) is reported by
//! [`clock_of`].
//!
//! # CSV
//!
//! Optional `#` comment lines (anywhere; ignored, as are blank lines, except that a
//! `# gravity_m_s2: VALUE` comment before the header gives the site's gravity), a header line,
//! one row per sample, fields separated by `,` (spaces around fields allowed). The
//! header names the form; its seven columns may come in any order:
//!
//! | form | header | units (SI defaults) |
//! |---|---|---|
//! | rates | `time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z` | s; rad/s; m/s^2: means over the interval ending at `time_s` |
//! | increments | `time_s,dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y,dvel_z` | s; rad; m/s over that interval |
//!
//! An optional [`TEMPERATURE_COLUMN`] (deg C, in [`TEMPERATURE_RANGE_C`], either form) gives the IMU's temperature.
//!
//! Other units and axis conventions are declared in [`ReadOptions`] (parsed from strings
//! so a command line can take them): see [`GyroUnit`], [`AccelUnit`], [`AxisMap`].
//! Latitude and height come from the options (the command line or the config), not from
//! the file. Every data defect is an error naming the file, the line and the reason;
//! nothing is skipped.
//!
//! ```text
//! # IMU log, level and still, 100 Hz
//! time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z
//! 0.01,0,6.05e-5,4.08e-5,0,0,9.7966
//! 0.02,0,6.05e-5,4.08e-5,0,0,9.7966
//! ```
//!
//! [`write_csv`] prints every number in Rust's shortest round-trip form, so reading
//! the increments form back gives bit-identical samples. The rates form stores
//! `dtheta / dt`; reading multiplies by `dt` again, which can differ from the original
//! increment in the last bit (1 ulp), so it round-trips to within 1 ulp.
//!
//! # Binary
//!
//! The native format, the fast path: see [`binary`].
//!
//! ```
//! use sinscal::recording::{read_csv_from, ReadOptions};
//! let text = "# a comment\ntime_s,dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y,dvel_z\n\
//!             0.01,0,0,0,0,0,0.098\n0.02,0,0,0,0,0,0.098\n0.03,0,0,0,0,0,0.098\n";
//! let recording = read_csv_from(text.as_bytes(), "inline", &ReadOptions::default()).unwrap();
//! assert_eq!(recording.samples.len(), 3);
//! assert_eq!(recording.samples[0].dt_s, 0.01); // the first row: the nominal step
//! assert_eq!(recording.metadata.sample_rate_hz, 100.0);
//! let bad = "time_s,dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y,dvel_z\n0.01,0,0,x,0,0,0.098\n";
//! let error = read_csv_from(bad.as_bytes(), "inline", &ReadOptions::default()).unwrap_err();
//! assert!(error.to_string().contains("line 2"), "{error}");
//! ```

mod axes;
mod binary;
mod binary_checks;
mod csv;
mod csv_header;
mod csv_write;
mod psins;
mod temperature;
mod timestamps;
mod units;

pub use axes::*;
pub use binary::*;
pub use csv::*;
pub use csv_header::*;
pub use csv_write::*;
pub use psins::*;
pub use temperature::*;
pub use timestamps::*;
pub use units::*;

use std::fs::File;
use std::io::{self, BufRead, BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::maths::earth::GRAVITY_RANGE_M_S2;
use crate::maths::earth::{height_in_range, latitude_in_range, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON};
use crate::stages::messages::ImuSample;

/// Largest angular rate accepted, rad/s (any axis): far beyond any turntable or vehicle.
pub const MAX_RATE_RAD_PER_S: f64 = 1e3;
/// Largest specific force accepted, m/s^2 (any axis): about 100 g.
pub const MAX_SPECIFIC_FORCE_M_PER_S2: f64 = 1e3;
/// Default largest time step, as a multiple of the nominal step, before a gap is an error
/// (and the smallest is the nominal step divided by it).
pub const DEFAULT_MAX_GAP_FACTOR: f64 = 1.5;
/// Default largest jitter: a time stamp may lie at most this fraction of the step from the
/// clock line fitted over the whole recording. 10 % (1 ms at 100 Hz) is 20x the +-50 us of
/// a host-stamped logger, yet keeps every step within 0.8x..1.2x of nominal, well inside
/// the 1.5x gap limit, so a missing sample can never pass for jitter.
pub const DEFAULT_JITTER_TOLERANCE: f64 = 0.1;
/// Number of leading time steps whose median gives the provisional step (gap checks).
pub const NOMINAL_DT_STEPS: usize = 100;
/// Grid a median-derived sample rate is snapped to when it is that close, Hz.
pub const RATE_SNAP_RESOLUTION_HZ: f64 = 1e-3;
/// Relative distance from the grid within which the rate is snapped (rounding only).
pub const RATE_SNAP_TOLERANCE: f64 = 1e-9;
/// Largest CSV line accepted, bytes (keeps a binary file fed to the CSV reader bounded).
pub const MAX_LINE_BYTES: usize = 64 * 1024;
/// Largest sample rate accepted in the options or a binary header, Hz.
pub const MAX_SAMPLE_RATE_HZ: f64 = 1e6;
/// Why a recorded gravity is refused.
const GRAVITY_RANGE_REASON: &str = "must be a surface gravity in [9.7, 9.9] m/s^2";
/// The `#` comment of a CSV that carries the site's gravity (`# gravity_m_s2: 9.7964`).
pub const CSV_GRAVITY_COMMENT: &str = "gravity_m_s2:";
/// The axis label of data in the project's IMU body frame (the accelerometer axes).
pub const SINSCAL_BODY_AXES: &str = "sinscal-body";

/// Longest field value quoted in an error message, characters.
const QUOTE_CHARS: usize = 40;

/// A recording that cannot be read or written, or data that do not allow an answer.
/// Every variant names the file (or origin) and where: the line for CSV, the byte offset
/// for binary.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: cannot open recording: {cause}")]
    Open { path: PathBuf, cause: io::Error },
    #[error("{origin}: line {line}: read failed: {cause}")]
    Io { origin: String, line: u64, cause: io::Error },
    #[error("{origin}: line {line}: not UTF-8 text")]
    NotText { origin: String, line: u64 },
    #[error("{origin}: line {line}: longer than {limit} bytes", limit = MAX_LINE_BYTES)]
    LineTooLong { origin: String, line: u64 },
    #[error("{origin}: empty recording: {reason}")]
    Empty { origin: String, reason: String },
    #[error("{origin}: only {rows} data row(s): {reason}")]
    TooShort { origin: String, rows: usize, reason: String },
    #[error("{origin}: line {line}: header: {reason}")]
    Header { origin: String, line: u64, reason: String },
    #[error("{origin}: line {line}: the last row has no line ending, so the file looks cut short (a number cut in its last digits still parses); a complete recording ends every row with a newline")]
    UnterminatedRow { origin: String, line: u64 },
    #[error("{origin}: line {line}: {found} fields, the header has {expected}")]
    FieldCount { origin: String, line: u64, found: usize, expected: usize },
    #[error("{origin}: line {line}, column `{column}`: `{value}` is not a number")]
    NotNumeric { origin: String, line: u64, column: String, value: String },
    #[error("{origin}: line {line}, column `{column}`: `{value}` is not finite (NaN or infinity)")]
    NotFinite { origin: String, line: u64, column: String, value: String },
    #[error("{origin}: line {line}, column `{column}`: `{value}`: {reason}")]
    OutOfRange { origin: String, line: u64, column: String, value: String, reason: String },
    #[error("{origin}: line {line}: time {} s {reason} the previous row's {} s", number(*time_s), number(*previous_s))]
    TimeOrder { origin: String, line: u64, time_s: f64, previous_s: f64, reason: &'static str },
    #[error("{origin}: line {line}: {reason}")]
    TimeStep { origin: String, line: u64, reason: String },
    #[error("{origin}: byte 0: not a sinscal binary recording: magic bytes {found}, expected {expected}")]
    BadMagic { origin: String, found: String, expected: String },
    #[error("{origin}: byte {offset}: binary format version {found}; this build reads versions 1 to {supported}")]
    Version { origin: String, offset: u64, found: u32, supported: u32 },
    #[error("{origin}: truncated at byte {offset}: {reason}")]
    Truncated { origin: String, offset: u64, reason: String },
    #[error("{origin}: {what} at byte {offset}: checksum mismatch (stored {stored:08x}, computed {computed:08x})")]
    Checksum { origin: String, what: String, offset: u64, stored: u32, computed: u32 },
    #[error("{origin}: byte {offset}: header: {reason}")]
    BinaryHeader { origin: String, offset: u64, reason: String },
    #[error("{origin}: byte {offset}: {reason}")]
    BinaryData { origin: String, offset: u64, reason: String },
    #[error("{origin}: byte {offset}: read failed: {cause}")]
    BinaryIo { origin: String, offset: u64, cause: io::Error },
    #[error("{option} `{value}`: {reason}")]
    Option { option: String, value: String, reason: String },
    #[error("{origin}: sample {index} (time {} s): {reason}", number(*time_s))]
    Jitter { origin: String, index: u64, time_s: f64, reason: String },
    #[error("{origin}: sample {index}: {reason}")]
    InvalidRecording { origin: String, index: usize, reason: String },
    /// A text line that parsed but whose sample is not physical (beyond the rate or force
    /// limits, a step in time): named by its line and its index among the samples.
    #[error("{origin}: line {line}: sample {index}: {reason}")]
    SampleRow { origin: String, line: u64, index: u64, reason: String },
    #[error("{origin}: cannot write: {cause}")]
    Write { origin: String, cause: io::Error },
    #[error("{reason}")]
    Data { reason: String },
}

/// A bad option value, named with the reason.
pub(crate) fn option_error(option: &str, value: &str, reason: &str) -> RecordingError {
    RecordingError::Option { option: option.to_string(), value: quote(value), reason: reason.to_string() }
}

/// Refuses the unit options for a format that states its own units (`why`: what it is).
pub(crate) fn refuse_unit_options(options: &ReadOptions, why: &str) -> Result<(), RecordingError> {
    for (option, given) in [
        ("gyro units", options.gyro_units.map(|u| u.to_string())),
        ("accel units", options.accel_units.map(|u| u.to_string())),
        ("time units", options.time_units.map(|u| u.to_string())),
    ] {
        if let Some(value) = given {
            return Err(option_error(option, &value, &format!("{why}; unit options apply to CSV only")));
        }
    }
    Ok(())
}

/// Data that do not allow an answer.
pub(crate) fn data_error(reason: String) -> RecordingError {
    RecordingError::Data { reason }
}

/// How to read a recording: its axis convention and units, what is known about the site,
/// and the time-step tolerances (CSV only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReadOptions {
    /// From the recording's axes onto the body frame (default: identity).
    pub axes: AxisMap,
    /// Gyro units; `None`: SI for the header's form (rad/s or rad).
    pub gyro_units: Option<GyroUnit>,
    /// Accelerometer units; `None`: SI for the header's form (m/s^2 or m/s).
    pub accel_units: Option<AccelUnit>,
    /// Units of a CSV's time column; `None`: the header's (`time_s`, `time_ms`, `time_us`,
    /// `time_ns`). When given, it overrides the header's.
    pub time_units: Option<TimeUnit>,
    /// Nominal sample rate, Hz; `None`: from a clock fit over all the time stamps. When given,
    /// the time stamps must follow it (within `jitter_tolerance` of the step); a CSV without
    /// a time column needs it (row `k`, from 0, then ends at `(k + 1) / sample_rate_hz`).
    pub sample_rate_hz: Option<f64>,
    /// Site latitude, deg (for the metadata; takes precedence over a binary header's).
    pub latitude_deg: Option<f64>,
    /// Site height, m (likewise).
    pub height_m: Option<f64>,
    /// The site's measured gravity, m/s^2 (likewise: over a header's or a CSV comment's).
    pub gravity_m_s2: Option<f64>,
    /// A time step above `max_gap_factor` x the nominal step (or below nominal /
    /// `max_gap_factor`) is an error. Must be > 1.
    pub max_gap_factor: f64,
    /// Largest distance of a time stamp from the fitted clock line, as a fraction of the
    /// nominal step (and how far a stated rate may be from the median of the first steps).
    /// In `[0, max_gap_factor - 1)` and below 0.5.
    pub jitter_tolerance: f64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            axes: AxisMap::IDENTITY,
            gyro_units: None,
            accel_units: None,
            time_units: None,
            sample_rate_hz: None,
            latitude_deg: None,
            height_m: None,
            gravity_m_s2: None,
            max_gap_factor: DEFAULT_MAX_GAP_FACTOR,
            jitter_tolerance: DEFAULT_JITTER_TOLERANCE,
        }
    }
}

impl ReadOptions {
    /// Check the options' own values.
    pub fn validate(&self) -> Result<(), RecordingError> {
        let number = |option: &str, value: f64, ok: bool, reason: &str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(option_error(option, &value.to_string(), reason))
            }
        };
        number("max_gap_factor", self.max_gap_factor, self.max_gap_factor > 1.0, "must be a finite number > 1")?;
        number(
            "jitter_tolerance",
            self.jitter_tolerance,
            self.jitter_tolerance >= 0.0 && self.jitter_tolerance < 0.5 && self.jitter_tolerance < self.max_gap_factor - 1.0,
            "must be in [0, 0.5) and below max_gap_factor - 1",
        )?;
        if let Some(rate) = self.sample_rate_hz {
            number("sample_rate_hz", rate, rate > 0.0 && rate <= MAX_SAMPLE_RATE_HZ, "must be in (0, 1e6] Hz")?;
        }
        if let Some(latitude) = self.latitude_deg {
            number("latitude_deg", latitude, latitude_in_range(latitude), LATITUDE_RANGE_REASON)?;
        }
        if let Some(height) = self.height_m {
            number("height_m", height, height_in_range(height), HEIGHT_RANGE_REASON)?;
        }
        if let Some(gravity) = self.gravity_m_s2 {
            number("gravity_m_s2", gravity, GRAVITY_RANGE_M_S2.contains(&gravity), GRAVITY_RANGE_REASON)?;
        }
        Ok(())
    }
}

/// What a recording says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingMetadata {
    /// Nominal sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Site latitude, deg, if known.
    pub latitude_deg: Option<f64>,
    /// Site height, m, if known.
    pub height_m: Option<f64>,
    /// The site's measured gravity, m/s^2, if known (binary version 2, CSV comment).
    #[serde(default)]
    pub gravity_m_s2: Option<f64>,
    /// The axis convention the samples are in (after any mapping): [`SINSCAL_BODY_AXES`]
    /// for the IMU body frame.
    pub axes: String,
    /// Where the data came from and how they were read.
    pub source: String,
    /// Whether every sample carries the IMU's temperature (a CSV's `temperature_c` column,
    /// binary version 3's flag); without, every sample's is `NO_TEMPERATURE_C`.
    #[serde(default)]
    pub has_temperature: bool,
}

/// A whole recording: metadata and the samples in SI increments.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    pub metadata: RecordingMetadata,
    pub samples: Vec<ImuSample>,
}

impl Recording {
    /// Time from the start of the first interval to the end of the last, s.
    pub fn duration_s(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(first), Some(last)) => last.time_s - (first.time_s - first.dt_s),
            _ => 0.0,
        }
    }

    /// Map the samples from their axes onto the body frame and label them
    /// [`SINSCAL_BODY_AXES`].
    pub fn map_axes(&mut self, map: AxisMap) {
        for sample in &mut self.samples {
            sample.dtheta_rad = map.apply(sample.dtheta_rad);
            sample.dvel_m_per_s = map.apply(sample.dvel_m_per_s);
        }
        self.metadata.axes = SINSCAL_BODY_AXES.to_string();
    }

    /// Check what a writer needs: a positive finite sample rate, finite values, positive
    /// intervals, strictly increasing times and values within the physical limits.
    pub fn validate(&self, origin: &str) -> Result<(), RecordingError> {
        let rate = self.metadata.sample_rate_hz;
        if !(rate.is_finite() && rate > 0.0 && rate <= MAX_SAMPLE_RATE_HZ) {
            return Err(RecordingError::InvalidRecording { origin: origin.to_string(), index: 0, reason: format!("metadata sample rate {rate} Hz must be in (0, 1e6]") });
        }
        let mut previous = f64::NEG_INFINITY;
        let has_temperature = self.metadata.has_temperature;
        for (index, sample) in self.samples.iter().enumerate() {
            check_sample(sample, previous, has_temperature).map_err(|reason| RecordingError::InvalidRecording { origin: origin.to_string(), index, reason })?;
            previous = sample.time_s;
        }
        Ok(())
    }
}

/// The checks a stored sample (of a recording with a temperature or not) must pass; why not.
fn check_sample(sample: &ImuSample, previous_time_s: f64, has_temperature: bool) -> Result<(), String> {
    let values = [sample.time_s, sample.dt_s].into_iter().chain(sample.dtheta_rad).chain(sample.dvel_m_per_s);
    if values.into_iter().any(|v| !v.is_finite()) {
        return Err("a value is not finite (NaN or infinity)".into());
    }
    if sample.dt_s <= 0.0 {
        return Err(format!("interval dt_s = {} s must be > 0", sample.dt_s));
    }
    if sample.time_s <= previous_time_s {
        return Err(format!("time {} s does not increase on the previous sample's {} s", sample.time_s, previous_time_s));
    }
    for (axis, name) in AXIS_NAMES.iter().enumerate() {
        let rate = sample.dtheta_rad[axis] / sample.dt_s;
        if rate.is_nan() || rate.abs() > MAX_RATE_RAD_PER_S {
            return Err(format!("rate {rate} rad/s about {name} exceeds MAX_RATE_RAD_PER_S = {MAX_RATE_RAD_PER_S} rad/s"));
        }
        let force = sample.dvel_m_per_s[axis] / sample.dt_s;
        if force.is_nan() || force.abs() > MAX_SPECIFIC_FORCE_M_PER_S2 {
            return Err(format!("specific force {force} m/s^2 along {name} exceeds MAX_SPECIFIC_FORCE_M_PER_S2 = {MAX_SPECIFIC_FORCE_M_PER_S2} m/s^2"));
        }
    }
    check_temperature(sample, has_temperature)
}

/// A field value as quoted in messages: at most [`QUOTE_CHARS`] characters, controls escaped.
fn quote(value: &str) -> String {
    let mut out: String = value.chars().take(QUOTE_CHARS).flat_map(char::escape_debug).collect();
    if value.chars().count() > QUOTE_CHARS {
        out.push_str("...");
    }
    out
}

/// A number for a message, in its shortest round-trip form, with an exponent when it is
/// very large or small (`1e300`, not 301 digits).
pub fn number(value: f64) -> String {
    let magnitude = value.abs();
    if magnitude != 0.0 && !(1e-5..1e16).contains(&magnitude) {
        format!("{value:e}")
    } else {
        value.to_string()
    }
}

/// A reader of samples one at a time, ending at the end of the data or at an error.
trait SampleStream {
    /// The next sample; `None` at the end.
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError>;
    /// Set once the stream has ended.
    fn done(&mut self) -> &mut bool;
}

/// The iterator item of a [`SampleStream`]: after its end or an error, nothing more.
fn next_item(stream: &mut impl SampleStream) -> Option<Result<ImuSample, RecordingError>> {
    if *stream.done() {
        return None;
    }
    let next = stream.next_sample();
    *stream.done() = !matches!(next, Ok(Some(_)));
    next.transpose()
}

/// A recording opened for streaming: binary if the file opens with [`BINARY_MAGIC`], a
/// PSINS log if with [`PSINS_MAGIC`], else CSV, with the same option rules as [`read_recording`] (which
/// collects it). An iterator over the samples in constant memory; [`RecordingReader::rewind`]
/// starts the next pass (a binary seeks back to its first block, a CSV is opened again and
/// read row by row: no copy of the data is made).
pub struct RecordingReader {
    path: PathBuf,
    options: ReadOptions,
    format: RecordingFormat,
}

#[allow(clippy::large_enum_variant)] // one per open recording
enum RecordingFormat {
    Binary(BinaryReader<BufReader<File>>),
    Csv(CsvReader<Box<dyn BufRead + Send>>),
    Psins(PsinsReader<Box<dyn BufRead + Send>>),
}

impl RecordingReader {
    /// Open `path` and read what precedes the first sample (binary header, CSV header and
    /// the rows that fix the nominal step).
    pub fn open(path: &Path, options: &ReadOptions) -> Result<Self, RecordingError> {
        options.validate()?;
        let origin = path.display().to_string();
        let open_error = |source| RecordingError::Open { path: path.to_path_buf(), cause: source };
        let mut file = File::open(path).map_err(open_error)?;
        let mut head = [0u8; 8];
        let got = OffsetReader { inner: &mut file, origin: &origin, offset: 0 }.fill(&mut head)?;
        file.seek(SeekFrom::Start(0)).map_err(open_error)?;
        let reader = BufReader::with_capacity(1 << 16, file);
        if head.starts_with(&GZIP_MAGIC) {
            let mut input = open_input(path)?;
            if input.fill_buf().is_ok_and(|bytes| bytes.starts_with(&BINARY_MAGIC)) {
                return Err(RecordingError::Empty {
                    origin,
                    reason: "a gzip-compressed binary recording: the binary format is read uncompressed (gunzip it first)".into(),
                });
            }
        }
        if got < head.len() || head != BINARY_MAGIC {
            let mut input = open_input(path)?;
            let format = if input.fill_buf().is_ok_and(|bytes| bytes.starts_with(PSINS_MAGIC.as_bytes())) {
                RecordingFormat::Psins(PsinsReader::new(input, &origin, options)?)
            } else {
                RecordingFormat::Csv(CsvReader::open(|| open_input(path), &origin, options)?)
            };
            return Ok(RecordingReader { path: path.to_path_buf(), options: *options, format });
        }
        refuse_unit_options(options, &format!("{origin} is a binary recording, stored in SI ({BINARY_GYRO_UNITS}, {BINARY_ACCEL_UNITS})"))?;
        let mut binary = BinaryReader::new(reader, &origin)?;
        if !options.axes.is_identity() {
            if binary.metadata.axes == SINSCAL_BODY_AXES {
                return Err(option_error(
                    "axes",
                    &options.axes.to_string(),
                    &format!("{origin} is already in {SINSCAL_BODY_AXES} axes; an axis map applies to data in other axes"),
                ));
            }
            binary.axes = options.axes;
            binary.metadata.axes = SINSCAL_BODY_AXES.to_string();
        } else if let Ok(map) = binary.metadata.axes.parse::<AxisMap>() {
            // The header names the axes the samples are in (the reader checked it parses).
            binary.axes = map;
            binary.metadata.axes = SINSCAL_BODY_AXES.to_string();
        }
        if let Some(rate) = options.sample_rate_hz {
            let stored = binary.metadata.sample_rate_hz;
            if (rate - stored).abs() > RATE_SNAP_TOLERANCE * stored {
                return Err(option_error(
                    "sample_rate_hz",
                    &number(rate),
                    &format!("{origin} is recorded at {} Hz (its header, checked against its time stamps)", number(stored)),
                ));
            }
        }
        if options.latitude_deg.is_some() {
            binary.metadata.latitude_deg = options.latitude_deg;
        }
        if options.height_m.is_some() {
            binary.metadata.height_m = options.height_m;
        }
        if options.gravity_m_s2.is_some() {
            binary.metadata.gravity_m_s2 = options.gravity_m_s2;
        }
        Ok(RecordingReader { path: path.to_path_buf(), options: *options, format: RecordingFormat::Binary(binary) })
    }

    /// What the recording says about itself (after the options).
    pub fn metadata(&self) -> &RecordingMetadata {
        match &self.format {
            RecordingFormat::Binary(reader) => reader.metadata(),
            RecordingFormat::Csv(reader) => reader.metadata(),
            RecordingFormat::Psins(reader) => reader.metadata(),
        }
    }

    /// The clock of the time stamps: a CSV's fitted when it was opened, a binary's (the
    /// header's rate) once a pass has read the whole file.
    pub fn clock(&self) -> Option<ClockFit> {
        match &self.format {
            RecordingFormat::Binary(reader) => reader.clock(),
            RecordingFormat::Csv(reader) => reader.clock(),
            RecordingFormat::Psins(reader) => Some(reader.clock()),
        }
    }

    /// True for a binary recording.
    pub fn is_binary(&self) -> bool {
        matches!(self.format, RecordingFormat::Binary(_))
    }

    /// Back to the first sample, for another pass.
    pub fn rewind(&mut self) -> Result<(), RecordingError> {
        match &mut self.format {
            RecordingFormat::Binary(reader) => reader.rewind(),
            RecordingFormat::Csv(reader) => {
                let origin = self.path.display().to_string();
                // The file was checked and its clock fitted when it was opened.
                *reader = match reader.clock() {
                    Some(clock) => CsvReader::with_clock(open_input(&self.path)?, &origin, &self.options, clock)?,
                    None => CsvReader::open(|| open_input(&self.path), &origin, &self.options)?,
                };
                Ok(())
            }
            RecordingFormat::Psins(reader) => {
                *reader = PsinsReader::new(open_input(&self.path)?, &self.path.display().to_string(), &self.options)?;
                Ok(())
            }
        }
    }
}

impl Iterator for RecordingReader {
    type Item = Result<ImuSample, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        match &mut self.format {
            RecordingFormat::Binary(reader) => reader.next(),
            RecordingFormat::Csv(reader) => reader.next(),
            RecordingFormat::Psins(reader) => reader.next(),
        }
    }
}

/// Read a recording: binary if the file opens with [`BINARY_MAGIC`], a PSINS log if with
/// [`PSINS_MAGIC`] ([`psins`]), else CSV.
///
/// For a binary recording the samples are already SI, so unit options are an error; an
/// axis map other than the identity applies only to a recording not already labelled
/// [`SINSCAL_BODY_AXES`] (and relabels it; a header naming an axis map is mapped by it);
/// a given sample rate must agree with the header (within rounding); a given latitude or
/// height takes precedence over the header's. A binary's time stamps are held to the
/// header's clock with the default tolerances. [`RecordingReader`] streams the same
/// samples without holding them.
pub fn read_recording(path: &Path, options: &ReadOptions) -> Result<Recording, RecordingError> {
    let mut reader = RecordingReader::open(path, options)?;
    let samples = reader.by_ref().collect::<Result<Vec<_>, _>>()?;
    Ok(Recording { metadata: reader.metadata().clone(), samples })
}
