//! Recorded IMU data: the CSV exchange format (SPEC section 9), the native binary
//! format (the fast path), axis and unit mapping onto the IMU body frame, and what can
//! be learned from the data alone (the alignment window and the sensor noise).
//!
//! # Sample timing
//!
//! A row's (or a sample's) timestamp is the **end** of its interval: the row at
//! `time_s = t_k` holds the mean rate / mean specific force (rates form) or the
//! increments (increments form) over `(t_{k-1}, t_k]`, exactly as
//! [`ImuSample`](crate::messages::ImuSample) holds `(time_s - dt_s, time_s]`.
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
//! # Binary (native, fast path)
//!
//! Little-endian throughout:
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic [`BINARY_MAGIC`] `b"SINSCAL\0"` |
//! | 4 | format version, u32 ([`BINARY_VERSION`]) |
//! | 4 | header length `H`, u32 (at most [`MAX_HEADER_BYTES`]) |
//! | H | header, bincode 1.3 (fixed-int little-endian): sample rate, latitude, height, units, axes, source, sample count, and (version 2) the site's gravity |
//! | 4 | CRC32 of the header bytes |
//! | per block | u32 sample count `n` (1..=[`BLOCK_SAMPLES`]), u32 CRC32 of the payload, payload `n` x 64 bytes: `time_s, dt_s, dtheta_rad[3], dvel_m_per_s[3]` as f64 |
//! | 4 | end marker: a block count of 0; nothing may follow |
//!
//! Samples are stored in SI increments (`rad`, `m/s`); `seq` is not stored (it is the
//! index). Errors name the byte offset (and the block for a checksum mismatch).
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

use std::collections::VecDeque;
use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::config::MAX_LATITUDE_DEG;
use crate::earth::{EARTH_RATE_RAD_PER_S, GRAVITY_RANGE_M_S2};
use crate::messages::ImuSample;
use crate::units::{ARCSEC, DEG, DEG_PER_H, STANDARD_GRAVITY_M_PER_S2};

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
/// Largest |height| accepted, m (as the config).
pub const MAX_HEIGHT_M: f64 = 20_000.0;
/// Why a recorded gravity is refused.
const GRAVITY_RANGE_REASON: &str = "must be a surface gravity in [9.7, 9.9] m/s^2";
/// The `#` comment of a CSV that carries the site's gravity (`# gravity_m_s2: 9.7964`).
pub const CSV_GRAVITY_COMMENT: &str = "gravity_m_s2:";
/// The axis label of data in the project's IMU body frame (the accelerometer axes).
pub const SINSCAL_BODY_AXES: &str = "sinscal-body";

/// First bytes of a native binary recording.
pub const BINARY_MAGIC: [u8; 8] = *b"SINSCAL\0";
/// The binary format version this build writes (and reads, with version 1).
/// Version 2 adds the site's measured gravity to the header; a version 1 file is read as
/// one that gives no gravity.
pub const BINARY_VERSION: u32 = 2;
/// The first binary format version, still read: its header has no gravity.
pub const BINARY_VERSION_NO_GRAVITY: u32 = 1;
/// Samples per block of a binary recording (the writer fills blocks to this).
pub const BLOCK_SAMPLES: usize = 4096;
/// Largest binary header accepted, bytes.
pub const MAX_HEADER_BYTES: u32 = 64 * 1024;
/// Gyro units of the samples in a binary recording.
pub const BINARY_GYRO_UNITS: &str = "rad";
/// Accelerometer units of the samples in a binary recording.
pub const BINARY_ACCEL_UNITS: &str = "m/s";
/// How far a binary sample's stored interval may be from the header's step (relative):
/// rounding only, as the writer stores the one nominal step in every sample.
pub const DT_AGREEMENT_TOLERANCE: f64 = 1e-9;
/// Bytes per stored sample: eight f64.
const SAMPLE_BYTES: usize = 64;
/// Byte offset of the binary header (after magic, version and header length).
const HEADER_OFFSET: u64 = 16;

/// Length of the moving mean of the angular rate used to tell still from moving, s.
pub const MOTION_AVERAGE_S: f64 = 1.0;
/// Shortest still stretch at the start accepted as an alignment window, s.
pub const MIN_STILL_S: f64 = 60.0;
/// The motion threshold is this multiple of the largest 1 s mean rate of the first
/// [`MIN_STILL_S`] (the still level: Earth rate and noise, or the base swing).
pub const STILL_THRESHOLD_FACTOR: f64 = 2.0;
/// Floor of the motion threshold, rad/s (0.05 deg/s, about 12 x the Earth rate), so a
/// noise-free static record does not turn rounding into motion.
pub const STILL_THRESHOLD_FLOOR_RAD_PER_S: f64 = 0.05 * DEG;
/// Largest still level accepted, rad/s (5 deg/s): a swing base reaches about 2 deg/s,
/// turntable rotations are about 10 deg/s.
pub const MAX_STILL_RATE_RAD_PER_S: f64 = 5.0 * DEG;
/// Order of the differences [`estimate_noise`] takes of the increments.
pub const NOISE_DIFFERENCE_ORDER: usize = 3;
/// `C(2n, n)` for n = [`NOISE_DIFFERENCE_ORDER`]: the variance gain of n-th differences of white noise.
const NOISE_DIFFERENCE_GAIN: f64 = 20.0;
/// Fewest samples [`estimate_noise`] works on.
pub const MIN_NOISE_SAMPLES: usize = 100;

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
    #[error("{origin}: cannot write: {cause}")]
    Write { origin: String, cause: io::Error },
    #[error("{reason}")]
    Data { reason: String },
}

/// The two forms of a CSV recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CsvForm {
    /// Mean angular rate (rad/s) and mean specific force (m/s^2) over each interval.
    Rates,
    /// Angle increment (rad) and velocity increment (m/s) over each interval.
    Increments,
}

/// Columns of the rates form, in canonical order.
pub const RATE_COLUMNS: [&str; 7] = ["time_s", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"];
/// Columns of the increments form, in canonical order.
pub const INCREMENT_COLUMNS: [&str; 7] = ["time_s", "dtheta_x", "dtheta_y", "dtheta_z", "dvel_x", "dvel_y", "dvel_z"];

impl CsvForm {
    /// The header columns of this form, in canonical order.
    pub fn columns(self) -> [&'static str; 7] {
        match self {
            CsvForm::Rates => RATE_COLUMNS,
            CsvForm::Increments => INCREMENT_COLUMNS,
        }
    }
}

impl fmt::Display for CsvForm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CsvForm::Rates => "rates",
            CsvForm::Increments => "increments",
        })
    }
}

impl FromStr for CsvForm {
    type Err = RecordingError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text.trim().to_ascii_lowercase().as_str() {
            "rates" => Ok(CsvForm::Rates),
            "increments" => Ok(CsvForm::Increments),
            _ => Err(option_error("CSV form", text, "expected `rates` or `increments`")),
        }
    }
}

fn option_error(option: &str, value: &str, reason: &str) -> RecordingError {
    RecordingError::Option { option: option.to_string(), value: quote(value), reason: reason.to_string() }
}

/// Parse a pulse weight `pulses:<weight>`; `None` if `text` is not of that form.
fn pulse_weight(option: &str, text: &str) -> Option<Result<f64, RecordingError>> {
    let weight = text.strip_prefix("pulses:")?;
    Some(match weight.trim().parse::<f64>() {
        Ok(w) if w.is_finite() && w > 0.0 => Ok(w),
        _ => Err(option_error(option, text, "the pulse weight after `pulses:` must be a finite number > 0")),
    })
}

/// Units of the gyro columns. The rate units go with the rates form, the angle units
/// (including pulse counts) with the increments form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GyroUnit {
    /// `rad/s` (rates form, SI).
    RadPerS,
    /// `deg/s` (rates form).
    DegPerS,
    /// `deg/h` (rates form).
    DegPerH,
    /// `rad` (increments form, SI).
    Rad,
    /// `deg` (increments form).
    Deg,
    /// `pulses:<arcsec per pulse>` (increments form): pulse counts of a ring-laser gyro.
    Pulses { arcsec_per_pulse: f64 },
}

impl GyroUnit {
    /// The SI unit of a form.
    pub fn si(form: CsvForm) -> Self {
        match form {
            CsvForm::Rates => GyroUnit::RadPerS,
            CsvForm::Increments => GyroUnit::Rad,
        }
    }

    /// The form this unit belongs to.
    pub fn form(self) -> CsvForm {
        match self {
            GyroUnit::RadPerS | GyroUnit::DegPerS | GyroUnit::DegPerH => CsvForm::Rates,
            GyroUnit::Rad | GyroUnit::Deg | GyroUnit::Pulses { .. } => CsvForm::Increments,
        }
    }

    /// One unit in SI: rad/s (rates) or rad (increments).
    pub fn to_si(self) -> f64 {
        match self {
            GyroUnit::RadPerS | GyroUnit::Rad => 1.0,
            GyroUnit::DegPerS | GyroUnit::Deg => DEG,
            GyroUnit::DegPerH => DEG_PER_H,
            GyroUnit::Pulses { arcsec_per_pulse } => arcsec_per_pulse * ARCSEC,
        }
    }
}

impl fmt::Display for GyroUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GyroUnit::RadPerS => f.write_str("rad/s"),
            GyroUnit::DegPerS => f.write_str("deg/s"),
            GyroUnit::DegPerH => f.write_str("deg/h"),
            GyroUnit::Rad => f.write_str("rad"),
            GyroUnit::Deg => f.write_str("deg"),
            GyroUnit::Pulses { arcsec_per_pulse } => write!(f, "pulses:{arcsec_per_pulse}"),
        }
    }
}

impl FromStr for GyroUnit {
    type Err = RecordingError;

    /// `rad/s`, `deg/s`, `deg/h`, `rad`, `deg` or `pulses:<arcsec per pulse>`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        const OPTION: &str = "gyro units";
        let lower = text.trim().to_ascii_lowercase();
        if let Some(weight) = pulse_weight(OPTION, &lower) {
            return weight.map(|arcsec_per_pulse| GyroUnit::Pulses { arcsec_per_pulse });
        }
        match lower.as_str() {
            "rad/s" => Ok(GyroUnit::RadPerS),
            "deg/s" => Ok(GyroUnit::DegPerS),
            "deg/h" => Ok(GyroUnit::DegPerH),
            "rad" => Ok(GyroUnit::Rad),
            "deg" => Ok(GyroUnit::Deg),
            _ => Err(option_error(OPTION, text, "expected rad/s, deg/s, deg/h (rates form) or rad, deg, pulses:<arcsec per pulse> (increments form)")),
        }
    }
}

/// Units of the accelerometer columns. The specific-force units go with the rates form,
/// the velocity units (including pulse counts) with the increments form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AccelUnit {
    /// `m/s2` or `m/s^2` (rates form, SI).
    MPerS2,
    /// `g`, standard gravity 9.80665 m/s^2 (rates form).
    G,
    /// `m/s` (increments form, SI).
    MPerS,
    /// `pulses:<m/s per pulse>` (increments form).
    Pulses { m_per_s_per_pulse: f64 },
}

impl AccelUnit {
    /// The SI unit of a form.
    pub fn si(form: CsvForm) -> Self {
        match form {
            CsvForm::Rates => AccelUnit::MPerS2,
            CsvForm::Increments => AccelUnit::MPerS,
        }
    }

    /// The form this unit belongs to.
    pub fn form(self) -> CsvForm {
        match self {
            AccelUnit::MPerS2 | AccelUnit::G => CsvForm::Rates,
            AccelUnit::MPerS | AccelUnit::Pulses { .. } => CsvForm::Increments,
        }
    }

    /// One unit in SI: m/s^2 (rates) or m/s (increments).
    pub fn to_si(self) -> f64 {
        match self {
            AccelUnit::MPerS2 | AccelUnit::MPerS => 1.0,
            AccelUnit::G => STANDARD_GRAVITY_M_PER_S2,
            AccelUnit::Pulses { m_per_s_per_pulse } => m_per_s_per_pulse,
        }
    }
}

impl fmt::Display for AccelUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AccelUnit::MPerS2 => f.write_str("m/s2"),
            AccelUnit::G => f.write_str("g"),
            AccelUnit::MPerS => f.write_str("m/s"),
            AccelUnit::Pulses { m_per_s_per_pulse } => write!(f, "pulses:{m_per_s_per_pulse}"),
        }
    }
}

impl FromStr for AccelUnit {
    type Err = RecordingError;

    /// `m/s2` (or `m/s^2`), `g`, `m/s` or `pulses:<m/s per pulse>`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        const OPTION: &str = "accel units";
        let lower = text.trim().to_ascii_lowercase();
        if let Some(weight) = pulse_weight(OPTION, &lower) {
            return weight.map(|m_per_s_per_pulse| AccelUnit::Pulses { m_per_s_per_pulse });
        }
        match lower.as_str() {
            "m/s2" | "m/s^2" => Ok(AccelUnit::MPerS2),
            "g" => Ok(AccelUnit::G),
            "m/s" => Ok(AccelUnit::MPerS),
            _ => Err(option_error(OPTION, text, "expected m/s2, g (rates form) or m/s, pulses:<m/s per pulse> (increments form)")),
        }
    }
}

/// A signed permutation taking the recording's axes onto the IMU body frame:
/// `ours[i] = sign[i] * source[axis[i]]`, the same for the gyros and the accelerometers.
///
/// Parsed from `"x=+y,y=+x,z=-z"` (each of our axes = a signed source axis; the sign may
/// be left out for `+`) or a preset name:
///
/// | name | source frame | map |
/// |---|---|---|
/// | `identity` (also `sinscal-body`) | already ours | `x=+x,y=+y,z=+z` |
/// | `frd` | x forward, y right, z down | `x=+y,y=+x,z=-z` (ours x = right, y = forward, z = up) |
/// | `flu` | x forward, y left, z up | `x=-y,y=+x,z=+z` |
///
/// A map must be a permutation of the source axes and a rotation (determinant +1): a
/// reflection would turn a right-handed frame into a left-handed one, and the gyro rates
/// (axial vectors) would not follow the accelerometers.
///
/// ```
/// use sinscal::recording::AxisMap;
/// let frd: AxisMap = "frd".parse().unwrap();
/// assert_eq!(frd, "x=+y,y=+x,z=-z".parse().unwrap());
/// assert_eq!(frd.apply([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
/// assert!("x=+y,y=+y,z=+z".parse::<AxisMap>().is_err());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AxisMap {
    axis: [usize; 3],
    negate: [bool; 3],
}

const AXIS_NAMES: [&str; 3] = ["x", "y", "z"];

impl Default for AxisMap {
    fn default() -> Self {
        AxisMap::IDENTITY
    }
}

impl AxisMap {
    /// Data already in the body frame.
    pub const IDENTITY: AxisMap = AxisMap { axis: [0, 1, 2], negate: [false, false, false] };
    /// Source x forward, y right, z down.
    pub const FRD: AxisMap = AxisMap { axis: [1, 0, 2], negate: [false, false, true] };
    /// Source x forward, y left, z up.
    pub const FLU: AxisMap = AxisMap { axis: [1, 0, 2], negate: [true, false, false] };

    /// A map from `axis[i]` (source axis index of our axis i) and `negate[i]`; it must be
    /// a permutation and a rotation.
    pub fn new(axis: [usize; 3], negate: [bool; 3]) -> Result<Self, RecordingError> {
        let map = AxisMap { axis, negate };
        let text = map.to_string();
        if axis.iter().any(|&a| a > 2) {
            return Err(option_error("axes", &text, "source axis index out of range"));
        }
        let mut used = [false; 3];
        for &a in &axis {
            if used[a] {
                return Err(option_error("axes", &text, &format!("source axis {} used twice: not a permutation", AXIS_NAMES[a])));
            }
            used[a] = true;
        }
        if map.determinant() < 0 {
            return Err(option_error("axes", &text, "a reflection (determinant -1): the mapped frame would be left-handed"));
        }
        Ok(map)
    }

    /// Determinant of the signed permutation matrix, +1 or -1.
    fn determinant(&self) -> i32 {
        let mut inversions = 0;
        for i in 0..3 {
            for j in i + 1..3 {
                if self.axis[i] > self.axis[j] {
                    inversions += 1;
                }
            }
        }
        let negations = self.negate.iter().filter(|&&n| n).count();
        if (inversions + negations) % 2 == 0 {
            1
        } else {
            -1
        }
    }

    /// True for the identity map.
    pub fn is_identity(&self) -> bool {
        *self == AxisMap::IDENTITY
    }

    /// Map one source vector onto our axes (exact: a permutation and sign flips).
    pub fn apply(&self, source: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            let v = source[self.axis[i]];
            if self.negate[i] {
                -v
            } else {
                v
            }
        })
    }
}

impl fmt::Display for AxisMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, ours) in AXIS_NAMES.iter().enumerate() {
            let sign = if self.negate[i] { '-' } else { '+' };
            let source = AXIS_NAMES.get(self.axis[i]).copied().unwrap_or("?");
            write!(f, "{}{ours}={sign}{source}", if i > 0 { "," } else { "" })?;
        }
        Ok(())
    }
}

fn axis_index(name: &str) -> Option<usize> {
    AXIS_NAMES.iter().position(|a| *a == name)
}

impl FromStr for AxisMap {
    type Err = RecordingError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let lower = text.trim().to_ascii_lowercase();
        match lower.as_str() {
            "identity" | "sinscal-body" => return Ok(AxisMap::IDENTITY),
            "frd" => return Ok(AxisMap::FRD),
            "flu" => return Ok(AxisMap::FLU),
            _ => {}
        }
        let expected = "expected a preset (identity, frd, flu) or `x=<sign><axis>,y=<sign><axis>,z=<sign><axis>` such as `x=+y,y=+x,z=-z`";
        let mut axis = [usize::MAX; 3];
        let mut negate = [false; 3];
        let assignments: Vec<&str> = lower.split(',').map(str::trim).collect();
        if assignments.len() != 3 {
            return Err(option_error("axes", text, &format!("{} assignment(s); {expected}", assignments.len())));
        }
        for assignment in assignments {
            let bad = || option_error("axes", text, &format!("`{assignment}` is not `<axis>=<sign><axis>`; {expected}"));
            let (ours, source) = assignment.split_once('=').ok_or_else(bad)?;
            let ours = axis_index(ours.trim()).ok_or_else(bad)?;
            let source = source.trim();
            let (negative, source) = match source.as_bytes().first() {
                Some(b'-') => (true, &source[1..]),
                Some(b'+') => (false, &source[1..]),
                _ => (false, source),
            };
            let source = axis_index(source.trim()).ok_or_else(bad)?;
            if axis[ours] != usize::MAX {
                return Err(option_error("axes", text, &format!("axis {} assigned twice", AXIS_NAMES[ours])));
            }
            axis[ours] = source;
            negate[ours] = negative;
        }
        AxisMap::new(axis, negate).map_err(|e| match e {
            RecordingError::Option { reason, .. } => option_error("axes", text, &reason),
            other => other,
        })
    }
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
    /// Nominal sample rate, Hz; `None`: from a clock fit over all the time stamps. When given,
    /// the time stamps must follow it (within `jitter_tolerance` of the step).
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
            number("latitude_deg", latitude, latitude.abs() <= MAX_LATITUDE_DEG, "must be within +-89 deg")?;
        }
        if let Some(height) = self.height_m {
            number("height_m", height, height.abs() <= MAX_HEIGHT_M, "must be within +-20000 m")?;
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
}

impl RecordingMetadata {
    /// The metadata of body-frame samples taken with `config`'s sample rate at its site.
    pub fn for_config(config: &crate::config::Config, source: String) -> Self {
        RecordingMetadata {
            sample_rate_hz: config.sample_rate_hz,
            latitude_deg: Some(config.site.latitude_deg),
            height_m: Some(config.site.height_m),
            // The gravity the site is said to have, never the simulator's truth; only the
            // normal formula says nothing about the site.
            gravity_m_s2: Some(config.gravity()).filter(|g| g.source != crate::earth::GravitySource::NormalFormula).map(|g| g.m_s2),
            axes: SINSCAL_BODY_AXES.to_string(),
            source,
        }
    }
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
        for (index, sample) in self.samples.iter().enumerate() {
            check_sample(sample, previous).map_err(|reason| RecordingError::InvalidRecording { origin: origin.to_string(), index, reason })?;
            previous = sample.time_s;
        }
        Ok(())
    }
}

/// The checks a stored sample must pass; the reason if it does not.
fn check_sample(sample: &ImuSample, previous_time_s: f64) -> Result<(), String> {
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
    Ok(())
}

/// A field value as quoted in messages: at most [`QUOTE_CHARS`] characters, controls escaped.
fn quote(value: &str) -> String {
    let mut out: String = value.chars().take(QUOTE_CHARS).flat_map(char::escape_debug).collect();
    if value.chars().count() > QUOTE_CHARS {
        out.push_str("...");
    }
    out
}

// ---------------------------------------------------------------------------------------
// Time stamps: one clock for the whole recording
// ---------------------------------------------------------------------------------------

/// A time stamp that breaks the rules of [`TimestampCheck`]: the sample's index (from 0)
/// and the reason. Readers turn the index into a line or a byte offset.
#[derive(Clone, Debug, PartialEq)]
pub struct TimestampIssue {
    pub index: u64,
    pub reason: String,
    /// True for jitter beyond the tolerance (found at the end, about the whole clock);
    /// false for an error of one step (order, gap, rate), which names its sample's place.
    pub jitter: bool,
    /// The time stamp with the largest residual, s, for jitter (a streaming reader no longer
    /// holds it); NaN otherwise.
    pub time_s: f64,
}

/// The clock a recording's time stamps follow: `t_k = t_0 + k * step_s + r_k`, fitted by
/// least squares over all of them (or with the stated step), and the jitter `r_k` left.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockFit {
    /// The nominal step, s: every sample's interval.
    pub step_s: f64,
    /// `1 / step_s`, or the stated rate exactly when one was stated.
    pub sample_rate_hz: f64,
    /// RMS of the residuals `r_k`, s.
    pub jitter_rms_s: f64,
    /// Largest `|r_k|`, s, and the sample it occurs at.
    pub jitter_max_s: f64,
    pub jitter_max_index: u64,
    /// Time stamps fitted.
    pub samples: u64,
    /// True when the step is the stated one (`--rate-hz`, a binary header), not fitted.
    pub stated: bool,
}

/// Largest number of vertices kept per convex hull in [`TimestampCheck`]: jittered time
/// stamps have a few dozen; only a clock that curves (drifts) has more, and there halving
/// the vertices moves the largest residual by less than the curve's own spacing.
const MAX_HULL_VERTICES: usize = 1 << 12;

/// Incremental check of a recording's time stamps, fed one at a time by any reader (CSV
/// row by row, binary block by block): memory is bounded by
/// [`NOMINAL_DT_STEPS`] time stamps and two convex hulls, not by the recording.
///
/// - Each time stamp must exceed the previous one ([`Self::push`] says by how much it does not).
/// - A provisional step: the stated one (which must agree with the median of the first
///   [`NOMINAL_DT_STEPS`] steps within `jitter_tolerance`), else that median (snapped to the
///   [`RATE_SNAP_RESOLUTION_HZ`] grid within rounding). A step above `max_gap_factor` x
///   it (a missing sample) or below 1 / `max_gap_factor` x it is an error.
/// - At the end ([`Self::finish`]) the clock line: the least-squares fit over all time
///   stamps `t_k = a + b k` (or the stated step as `b`, `a` fitted), computed on
///   `y_k = t_k - t_0 - k b_0` with running co-moments (so nothing cancels), and the
///   largest residual exactly, from the upper and lower convex hulls of the points `(k, y_k)`
///   (the largest of `y - m k` over the points is at a hull vertex). A fitted step within
///   rounding or 3 sigma of the fit of the grid is snapped to it. The largest `|r_k|` must be
///   at most `jitter_tolerance` x the step ([`DEFAULT_JITTER_TOLERANCE`]).
#[derive(Clone, Debug)]
pub struct TimestampCheck {
    stated_rate_hz: Option<f64>,
    stated_as: &'static str,
    max_gap_factor: f64,
    jitter_tolerance: f64,
    first: Vec<f64>,
    step_s: Option<f64>,
    count: u64,
    previous_s: f64,
    origin_s: f64,
    largest_abs_s: f64,
    mean_k: f64,
    mean_y: f64,
    c_kk: f64,
    c_ky: f64,
    c_yy: f64,
    /// Hull vertices `(k, y_k, t_k)`.
    upper: Vec<(f64, f64, f64)>,
    lower: Vec<(f64, f64, f64)>,
}

impl TimestampCheck {
    /// A check for time stamps of a stated rate (`None`: found from the data), named
    /// `stated_as` in messages (for example "given sample rate", "header sample rate").
    pub fn new(stated_rate_hz: Option<f64>, stated_as: &'static str, max_gap_factor: f64, jitter_tolerance: f64) -> Self {
        TimestampCheck {
            stated_rate_hz,
            stated_as,
            max_gap_factor,
            jitter_tolerance,
            first: Vec::with_capacity(NOMINAL_DT_STEPS + 1),
            step_s: None,
            count: 0,
            previous_s: f64::NEG_INFINITY,
            origin_s: 0.0,
            largest_abs_s: 0.0,
            mean_k: 0.0,
            mean_y: 0.0,
            c_kk: 0.0,
            c_ky: 0.0,
            c_yy: 0.0,
            upper: Vec::new(),
            lower: Vec::new(),
        }
    }

    /// The check a reader's options ask for.
    pub fn for_options(options: &ReadOptions, stated_as: &'static str) -> Self {
        TimestampCheck::new(options.sample_rate_hz, stated_as, options.max_gap_factor, options.jitter_tolerance)
    }

    /// Time stamps pushed so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The provisional step (gap checks), once known.
    pub fn provisional_step_s(&self) -> Option<f64> {
        self.step_s
    }

    /// Add the next time stamp: it must exceed the previous one, and its step must lie
    /// within the gap limits of the provisional step (checked when that settles).
    pub fn push(&mut self, time_s: f64) -> Result<(), TimestampIssue> {
        let index = self.count;
        if !time_s.is_finite() {
            return Err(TimestampIssue { time_s: f64::NAN, jitter: false, index, reason: format!("time {} s is not finite", number(time_s)) });
        }
        if time_s <= self.previous_s {
            let how = if time_s == self.previous_s { "repeats" } else { "goes backwards from" };
            return Err(TimestampIssue {
                time_s: f64::NAN,
                jitter: false,
                index,
                reason: format!("time {} s {how} the previous sample's {} s", number(time_s), number(self.previous_s)),
            });
        }
        if index == 0 {
            self.origin_s = time_s;
        }
        self.count += 1;
        let previous_s = std::mem::replace(&mut self.previous_s, time_s);
        self.largest_abs_s = self.largest_abs_s.max(time_s.abs());
        match self.step_s {
            Some(step) => {
                if index > 0 {
                    self.check_step(index, previous_s, time_s, step)?;
                }
                self.accumulate(index, time_s, step);
                Ok(())
            }
            None => {
                self.first.push(time_s);
                if self.first.len() > NOMINAL_DT_STEPS {
                    self.settle()?;
                }
                Ok(())
            }
        }
    }

    /// Fix the provisional step from the time stamps pushed so far and check them; a
    /// reader calls it before reporting a later error, so the first error in file order
    /// is the one reported. Without a stated rate, one time stamp is too few.
    pub fn settle(&mut self) -> Result<(), TimestampIssue> {
        if self.step_s.is_some() {
            return Ok(());
        }
        let first = std::mem::take(&mut self.first);
        let steps: Vec<f64> = first.windows(2).map(|w| w[1] - w[0]).collect();
        let median = median(&steps);
        let step = match (self.stated_rate_hz, median) {
            (Some(rate), median) => {
                let step = 1.0 / rate;
                if let Some(median) = median {
                    if (median - step).abs() > self.jitter_tolerance.max(RATE_SNAP_TOLERANCE) * step {
                        return Err(TimestampIssue {
                            time_s: f64::NAN,
                            jitter: false,
                            index: 0,
                            reason: format!(
                                "the {} is {} Hz (step {} s) but the median of the first {} time steps is {} s",
                                self.stated_as,
                                number(rate),
                                number(step),
                                steps.len(),
                                number(median)
                            ),
                        });
                    }
                }
                step
            }
            // The steps are differences of time stamps, each rounded to its ulp.
            (None, Some(median)) => snap_step(median, 2.0 * self.largest_abs_s * f64::EPSILON / median),
            (None, None) => {
                return Err(TimestampIssue {
                    time_s: f64::NAN,
                    jitter: false,
                    index: 0,
                    reason: "the sample interval cannot be inferred from one time stamp; give the sample rate".into(),
                })
            }
        };
        if !(step.is_finite() && step > 0.0 && 1.0 / step <= MAX_SAMPLE_RATE_HZ) {
            return Err(TimestampIssue {
                time_s: f64::NAN,
                jitter: false,
                index: 0,
                reason: format!("nominal time step {} s: the sample rate must be at most {MAX_SAMPLE_RATE_HZ} Hz", number(step)),
            });
        }
        self.step_s = Some(step);
        for (k, &t) in first.iter().enumerate() {
            if k > 0 {
                self.check_step(k as u64, first[k - 1], t, step)?;
            }
            self.accumulate(k as u64, t, step);
        }
        Ok(())
    }

    fn check_step(&self, index: u64, previous_s: f64, time_s: f64, nominal: f64) -> Result<(), TimestampIssue> {
        let step = time_s - previous_s;
        let factor = self.max_gap_factor;
        let issue = |kind: &str, bound: String| TimestampIssue {
            time_s: f64::NAN,
            jitter: false,
            index,
            reason: format!(
                "{kind}: time step {} s (from {} s to {} s) is {:.3}x the nominal step {} s; {bound} (max_gap_factor)",
                number(step),
                number(previous_s),
                number(time_s),
                step / nominal,
                number(nominal)
            ),
        };
        if step > factor * nominal {
            return Err(issue("gap (a missing sample?)", format!("steps up to {factor}x are tolerated")));
        }
        if step < nominal / factor {
            return Err(issue("irregular step", format!("steps down to 1/{factor} = {:.3}x are tolerated", 1.0 / factor)));
        }
        Ok(())
    }

    /// Add `(k, y_k)`, `y_k = t_k - t_0 - k step`, to the co-moments and the hulls.
    fn accumulate(&mut self, index: u64, time_s: f64, step: f64) {
        let k = index as f64;
        let y = (time_s - self.origin_s) - k * step;
        let n = (index + 1) as f64;
        let dk = k - self.mean_k;
        let dy = y - self.mean_y;
        self.mean_k += dk / n;
        self.mean_y += dy / n;
        self.c_kk += dk * (k - self.mean_k);
        self.c_ky += dk * (y - self.mean_y);
        self.c_yy += dy * (y - self.mean_y);
        let cross = |o: (f64, f64, f64), a: (f64, f64, f64), b: (f64, f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
        for (hull, sign) in [(&mut self.upper, 1.0), (&mut self.lower, -1.0)] {
            while hull.len() >= 2 && sign * cross(hull[hull.len() - 2], hull[hull.len() - 1], (k, y, time_s)) >= 0.0 {
                hull.pop();
            }
            hull.push((k, y, time_s));
            if hull.len() > MAX_HULL_VERTICES {
                let last = hull.len() - 1;
                let mut i = 0;
                hull.retain(|_| {
                    i += 1;
                    (i - 1) % 2 == 0 || i - 1 == last
                });
            }
        }
    }

    /// The clock fit over everything pushed, or the issue: too few time stamps, or jitter
    /// beyond the tolerance (named by the sample with the largest residual).
    pub fn finish(mut self) -> Result<ClockFit, TimestampIssue> {
        self.settle()?;
        let step0 = self.step_s.unwrap_or(f64::NAN);
        let n = self.count as f64;
        let (step, rate, slope) = match self.stated_rate_hz {
            Some(rate) => (step0, rate, 0.0),
            None => {
                let slope = if self.c_kk > 0.0 { self.c_ky / self.c_kk } else { 0.0 };
                let fitted = step0 + slope;
                let rss = (self.c_yy - slope * self.c_ky).max(0.0);
                let slope_sigma = if self.count > 2 { (rss / (n - 2.0) / self.c_kk).sqrt() } else { 0.0 };
                let tolerance = (2.0 * self.largest_abs_s * f64::EPSILON / fitted).max(3.0 * slope_sigma / fitted);
                let step = snap_step(fitted, tolerance);
                (step, 1.0 / step, step - step0)
            }
        };
        // Residuals about the line of slope `slope` (in y) through the centroid.
        let residual = |&(k, y, _): &(f64, f64, f64)| y - self.mean_y - slope * (k - self.mean_k);
        let rms = ((self.c_yy - 2.0 * slope * self.c_ky + slope * slope * self.c_kk).max(0.0) / n).sqrt();
        let high = self.upper.iter().map(|p| (residual(p), *p)).fold((f64::NEG_INFINITY, (0.0, 0.0, f64::NAN)), |a, b| if b.0 > a.0 { b } else { a });
        let low = self.lower.iter().map(|p| (residual(p), *p)).fold((f64::INFINITY, (0.0, 0.0, f64::NAN)), |a, b| if b.0 < a.0 { b } else { a });
        let (max, (at, _, at_time_s)) = if high.0 >= -low.0 { (high.0, high.1) } else { (-low.0, low.1) };
        let fit = ClockFit {
            step_s: step,
            sample_rate_hz: rate,
            jitter_rms_s: rms,
            jitter_max_s: max.max(0.0),
            jitter_max_index: at as u64,
            samples: self.count,
            stated: self.stated_rate_hz.is_some(),
        };
        // Rounding of the time stamps themselves is never jitter (a tolerance of 0 accepts clean data).
        if fit.jitter_max_s > self.jitter_tolerance * step + 4.0 * self.largest_abs_s * f64::EPSILON {
            let what = if fit.stated { format!("the {} {} Hz", self.stated_as, number(rate)) } else { format!("the least-squares clock {} Hz", number(rate)) };
            return Err(TimestampIssue {
                jitter: true,
                index: fit.jitter_max_index,
                time_s: at_time_s,
                reason: format!(
                    "time stamps jitter by up to {:.3e} s (rms {:.3e} s) about {what}: {:.1} % of the step {} s, beyond the tolerated {} % (jitter_tolerance); \
                     the samples cannot be one clock's (a drifting or irregular clock; a wrong rate)",
                    fit.jitter_max_s,
                    fit.jitter_rms_s,
                    100.0 * fit.jitter_max_s / step,
                    number(step),
                    100.0 * self.jitter_tolerance
                ),
            });
        }
        Ok(fit)
    }
}

impl fmt::Display for ClockFit {
    /// `100 Hz, time stamps jitter rms 2.89e-5 s, max 5.00e-5 s (0.50 % of the step)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} Hz, time stamps jitter rms {:.2e} s, max {:.2e} s ({:.2} % of the step)",
            number(self.sample_rate_hz),
            self.jitter_rms_s,
            self.jitter_max_s,
            100.0 * self.jitter_max_s / self.step_s
        )
    }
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

// ---------------------------------------------------------------------------------------
// CSV reading
// ---------------------------------------------------------------------------------------

/// Reads lines with their numbers, bounded in length, as UTF-8.
struct LineReader<R> {
    reader: R,
    origin: String,
    buffer: Vec<u8>,
    line: u64,
}

impl<R: BufRead> LineReader<R> {
    /// The next line (number, text without the line ending), or `None` at the end.
    fn next_line(&mut self) -> Result<Option<(u64, &str)>, RecordingError> {
        self.buffer.clear();
        let line = self.line + 1;
        let read = (&mut self.reader).take(MAX_LINE_BYTES as u64 + 1).read_until(b'\n', &mut self.buffer).map_err(|source| RecordingError::Io {
            origin: self.origin.clone(),
            line,
            cause: source,
        })?;
        if read == 0 {
            return Ok(None);
        }
        self.line = line;
        if self.buffer.last() == Some(&b'\n') {
            self.buffer.pop();
        } else if self.buffer.len() > MAX_LINE_BYTES {
            return Err(RecordingError::LineTooLong { origin: self.origin.clone(), line });
        }
        if self.buffer.last() == Some(&b'\r') {
            self.buffer.pop();
        }
        let text = std::str::from_utf8(&self.buffer).map_err(|_| RecordingError::NotText { origin: self.origin.clone(), line })?;
        // A UTF-8 byte-order mark may open the file.
        Ok(Some((line, if line == 1 { text.trim_start_matches('\u{feff}') } else { text })))
    }
}

/// The gravity a `# gravity_m_s2: VALUE` comment line before the header gives (`not
/// given`: none); other comments say nothing. A value that is not a surface gravity is an error.
fn gravity_comment(text: &str, origin: &str, line: u64) -> Result<Option<f64>, RecordingError> {
    let Some(value) = text.trim_start().trim_start_matches('#').trim_start().strip_prefix(CSV_GRAVITY_COMMENT).map(str::trim) else {
        return Ok(None);
    };
    if value == NOT_GIVEN {
        return Ok(None);
    }
    match value.parse::<f64>() {
        Ok(gravity) if GRAVITY_RANGE_M_S2.contains(&gravity) => Ok(Some(gravity)),
        _ => {
            Err(RecordingError::Header { origin: origin.to_string(), line, reason: format!("comment `{CSV_GRAVITY_COMMENT} {}`: {GRAVITY_RANGE_REASON}", quote(value)) })
        }
    }
}

/// What the CSV comments say for a site value the recording does not know.
const NOT_GIVEN: &str = "not given";

/// Blank and `#` comment lines carry no data.
fn is_skippable(text: &str) -> bool {
    let trimmed = text.trim_start();
    trimmed.is_empty() || trimmed.starts_with('#')
}

/// A parsed header: the form and, per file column, its name and canonical index.
struct CsvHeader {
    form: CsvForm,
    names: Vec<String>,
    canonical: Vec<usize>,
}

impl CsvHeader {
    fn parse(text: &str, origin: &str, line: u64) -> Result<Self, RecordingError> {
        let error = |reason: String| RecordingError::Header { origin: origin.to_string(), line, reason };
        let names: Vec<String> = text.split(',').map(|n| n.trim().to_string()).collect();
        let expected = format!("expected the rates form `{}` or the increments form `{}`", RATE_COLUMNS.join(","), INCREMENT_COLUMNS.join(","));
        if names.first().is_some_and(|n| n.parse::<f64>().is_ok()) {
            return Err(error(format!("no header: the first line `{}` is data; {expected}", quote(text))));
        }
        let mut form: Option<(CsvForm, &str)> = None;
        let mut canonical = Vec::with_capacity(names.len());
        for name in &names {
            if name.is_empty() {
                return Err(error(format!("empty column name; {expected}")));
            }
            let (index, column_form) = if let Some(i) = RATE_COLUMNS.iter().position(|c| c == name) {
                (i, (i > 0).then_some(CsvForm::Rates))
            } else if let Some(i) = INCREMENT_COLUMNS.iter().position(|c| c == name) {
                (i, Some(CsvForm::Increments))
            } else {
                return Err(error(format!("unknown column `{}`; {expected}", quote(name))));
            };
            if let Some(column_form) = column_form {
                match form {
                    None => form = Some((column_form, name)),
                    Some((f, first)) if f != column_form => {
                        return Err(error(format!("column `{name}` belongs to the {column_form} form but `{first}` to the {f} form")));
                    }
                    Some(_) => {}
                }
            }
            if canonical.contains(&index) {
                return Err(error(format!("column `{name}` appears twice")));
            }
            canonical.push(index);
        }
        let form = form.map_or(CsvForm::Rates, |(f, _)| f);
        let missing: Vec<&str> = form.columns().iter().enumerate().filter(|(i, _)| !canonical.contains(i)).map(|(_, c)| *c).collect();
        if !missing.is_empty() {
            return Err(error(format!("missing column(s) `{}`; {expected}", missing.join("`, `"))));
        }
        Ok(CsvHeader { form, names, canonical })
    }

    /// Parse one data row into canonical order.
    fn parse_row(&self, text: &str, origin: &str, line: u64) -> Result<RawRow, RecordingError> {
        let mut values = [0.0; 7];
        let mut count = 0;
        for (position, field) in text.split(',').enumerate() {
            if position >= self.names.len() {
                return Err(RecordingError::FieldCount { origin: origin.to_string(), line, found: text.split(',').count(), expected: self.names.len() });
            }
            let field = field.trim();
            let value: f64 =
                field.parse().map_err(|_| RecordingError::NotNumeric { origin: origin.to_string(), line, column: self.names[position].clone(), value: quote(field) })?;
            if !value.is_finite() {
                return Err(RecordingError::NotFinite { origin: origin.to_string(), line, column: self.names[position].clone(), value: quote(field) });
            }
            values[self.canonical[position]] = value;
            count += 1;
        }
        if count != self.names.len() {
            return Err(RecordingError::FieldCount { origin: origin.to_string(), line, found: count, expected: self.names.len() });
        }
        Ok(RawRow { line, time_s: values[0], gyro: [values[1], values[2], values[3]], accel: [values[4], values[5], values[6]] })
    }
}

/// A data row as written, in canonical column order.
#[derive(Clone, Copy, Debug)]
struct RawRow {
    line: u64,
    time_s: f64,
    gyro: [f64; 3],
    accel: [f64; 3],
}

/// Fewest steps whose median may judge the steps before a later error.
const MIN_SETTLE_STEPS: usize = 5;

/// Turns rows into samples: time order and steps (a [`TimestampCheck`]), units, ranges,
/// axes. Every sample's interval is the step of the clock fitted over the whole file, so a
/// first pass (`step_s` unknown) checks every row and fits the clock; a pass that knows the
/// step (`step_s`) builds each sample as its row is read, so memory does not grow with the file.
struct SampleBuilder {
    origin: String,
    options: ReadOptions,
    form: CsvForm,
    gyro_unit: GyroUnit,
    accel_unit: AccelUnit,
    timestamps: TimestampCheck,
    /// Lines of the first rows, whose step errors are found when the step settles.
    lines: Vec<u64>,
    /// Increments form: the first row, range-checked once its interval is known.
    first_row: Option<RawRow>,
    previous_time_s: Option<f64>,
    /// The clock's step, s, once known (from an earlier pass over the same file).
    step_s: Option<f64>,
    /// Samples built so far.
    emitted: u64,
}

impl SampleBuilder {
    fn time_error(&self, issue: TimestampIssue, line: u64) -> RecordingError {
        let line = self.lines.get(issue.index as usize).copied().unwrap_or(line);
        RecordingError::TimeStep { origin: self.origin.to_string(), line, reason: issue.reason }
    }

    /// Before reporting an error found on a later line: the step errors of the rows
    /// before it, which are found only when the step settles (first error in file order),
    /// once there are [`MIN_SETTLE_STEPS`] steps for a median robust to two bad ones.
    fn earlier_error(&mut self, later: RecordingError) -> RecordingError {
        if self.timestamps.count() <= MIN_SETTLE_STEPS as u64 {
            return later;
        }
        match self.timestamps.settle() {
            Ok(()) => later,
            Err(issue) => self.time_error(issue, 0),
        }
    }

    /// The sample of a row, in SI and body axes. Its interval is the clock's step when
    /// known; before that (the checking pass) NaN, the rates form's values then being the
    /// means, which [`scale_to_clock`] turns into increments once the clock is fitted.
    fn push(&mut self, row: RawRow) -> Result<ImuSample, RecordingError> {
        if let Some(previous_s) = self.previous_time_s {
            if row.time_s <= previous_s {
                let reason = if row.time_s == previous_s { "repeats" } else { "goes backwards from" };
                let error = RecordingError::TimeOrder { origin: self.origin.to_string(), line: row.line, time_s: row.time_s, previous_s, reason };
                return Err(self.earlier_error(error));
            }
        }
        // The steps and ranges were checked by the pass that fitted the clock.
        if self.step_s.is_none() {
            self.check_row(&row)?;
        }
        self.previous_time_s = Some(row.time_s);
        let (dt, per) = match (self.step_s, self.form) {
            (Some(step), CsvForm::Rates) => (step, step),
            (Some(step), CsvForm::Increments) => (step, 1.0),
            (None, _) => (f64::NAN, 1.0),
        };
        let gyro = row.gyro.map(|v| v * self.gyro_unit.to_si() * per);
        let accel = row.accel.map(|v| v * self.accel_unit.to_si() * per);
        let seq = self.emitted;
        self.emitted += 1;
        Ok(ImuSample { seq, time_s: row.time_s, dt_s: dt, dtheta_rad: self.options.axes.apply(gyro), dvel_m_per_s: self.options.axes.apply(accel) })
    }

    /// The checking pass: the row's time stamp against the clock so far, and its ranges.
    fn check_row(&mut self, row: &RawRow) -> Result<(), RecordingError> {
        if self.lines.len() <= NOMINAL_DT_STEPS {
            self.lines.push(row.line);
        }
        if let Err(issue) = self.timestamps.push(row.time_s) {
            return Err(self.time_error(issue, row.line));
        }
        // The range of an increment is that of its mean rate: over the row's own step
        // until the whole file's clock is known (the first row: the stated step or the
        // second row's step).
        let own_step_s = self
            .previous_time_s
            .map(|p| snap_step(row.time_s - p, 2.0 * row.time_s.abs() * f64::EPSILON / (row.time_s - p)))
            .or(self.options.sample_rate_hz.map(|r| 1.0 / r));
        match (self.form, own_step_s) {
            (CsvForm::Rates, _) => self.check_range(row, 1.0),
            (CsvForm::Increments, None) => {
                self.first_row = Some(*row);
                Ok(())
            }
            (CsvForm::Increments, Some(step)) => {
                if let Some(first) = self.first_row.take() {
                    self.check_range(&first, step)?;
                }
                self.check_range(row, step)
            }
        }
    }

    /// The limits on the mean rate and force of a row (`dt_s` turns increments into means;
    /// 1 for the rates form).
    fn check_range(&self, row: &RawRow, dt_s: f64) -> Result<(), RecordingError> {
        let columns = self.form.columns();
        for axis in 0..3 {
            let rate = row.gyro[axis] * self.gyro_unit.to_si() / dt_s;
            let force = row.accel[axis] * self.accel_unit.to_si() / dt_s;
            let error = |column: usize, value: f64, reason: String| RecordingError::OutOfRange {
                origin: self.origin.to_string(),
                line: row.line,
                column: columns[column].to_string(),
                value: number(value),
                reason,
            };
            if rate.is_nan() || rate.abs() > MAX_RATE_RAD_PER_S {
                let reason = format!("angular rate {} rad/s exceeds MAX_RATE_RAD_PER_S = {MAX_RATE_RAD_PER_S} rad/s (units {})", number(rate), self.gyro_unit);
                return Err(error(1 + axis, row.gyro[axis], reason));
            }
            if force.is_nan() || force.abs() > MAX_SPECIFIC_FORCE_M_PER_S2 {
                let reason = format!(
                    "specific force {} m/s^2 exceeds MAX_SPECIFIC_FORCE_M_PER_S2 = {MAX_SPECIFIC_FORCE_M_PER_S2} m/s^2 (units {})",
                    number(force),
                    self.accel_unit
                );
                return Err(error(4 + axis, row.accel[axis], reason));
            }
        }
        Ok(())
    }

    /// The end of the checking pass: the clock over the whole file (its step is every
    /// sample's interval).
    fn finish(&mut self) -> Result<ClockFit, RecordingError> {
        let rows = self.emitted as usize;
        if rows == 1 && self.options.sample_rate_hz.is_none() {
            return Err(RecordingError::TooShort {
                origin: self.origin.to_string(),
                rows,
                reason: "the sample interval cannot be inferred from one row; give the sample rate".into(),
            });
        }
        let fit = match std::mem::replace(&mut self.timestamps, TimestampCheck::new(None, "", 2.0, 0.0)).finish() {
            Ok(fit) => fit,
            Err(issue) if !issue.jitter => return Err(self.time_error(issue, 0)),
            Err(issue) => return Err(RecordingError::Jitter { origin: self.origin.to_string(), index: issue.index, time_s: issue.time_s, reason: issue.reason }),
        };
        if let Some(first) = self.first_row.take() {
            self.check_range(&first, fit.step_s)?;
        }
        Ok(fit)
    }
}

/// The samples of a checking pass on the fitted clock: every interval its step, the rates
/// form's means times it.
fn scale_to_clock(samples: &mut [ImuSample], form: CsvForm, clock: &ClockFit) {
    let dt = clock.step_s;
    for sample in samples {
        sample.dt_s = dt;
        if form == CsvForm::Rates {
            sample.dtheta_rad = sample.dtheta_rad.map(|v| v * dt);
            sample.dvel_m_per_s = sample.dvel_m_per_s.map(|v| v * dt);
        }
    }
}

/// Median of a slice (mean of the middle two for an even length); `None` if empty.
fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    Some(if sorted.len() % 2 == 1 { sorted[mid] } else { 0.5 * (sorted[mid - 1] + sorted[mid]) })
}

/// The nominal step from a median step: `1 / rate` exactly when the rate is within
/// rounding of the [`RATE_SNAP_RESOLUTION_HZ`] grid, else the median itself. Rounding
/// is [`RATE_SNAP_TOLERANCE`] (relative), or the timestamps' own resolution relative to
/// the step (`timestamp_tolerance`) if larger.
fn snap_step(median_s: f64, timestamp_tolerance: f64) -> f64 {
    let rate = 1.0 / median_s;
    let grid = 1.0 / RATE_SNAP_RESOLUTION_HZ;
    let snapped = (rate * grid).round() / grid;
    if snapped > 0.0 && (snapped - rate).abs() <= RATE_SNAP_TOLERANCE.max(timestamp_tolerance) * rate {
        1.0 / snapped
    } else {
        median_s
    }
}

/// Read a CSV recording (SPEC section 9) from a file. See the module doc for the format.
pub fn read_csv(path: &Path, options: &ReadOptions) -> Result<Recording, RecordingError> {
    let file = File::open(path).map_err(|source| RecordingError::Open { path: path.to_path_buf(), cause: source })?;
    read_csv_from(BufReader::with_capacity(1 << 16, file), &path.display().to_string(), options)
}

/// Read a CSV recording from any buffered reader; `origin` names it in errors. One pass:
/// the samples are held until the clock over all their time stamps is known.
pub fn read_csv_from(reader: impl BufRead, origin: &str, options: &ReadOptions) -> Result<Recording, RecordingError> {
    let mut rows = CsvReader::start(reader, origin, options, None)?;
    let mut samples = Vec::new();
    let clock = rows.check_pass(|sample| samples.push(sample))?;
    scale_to_clock(&mut samples, rows.header.form, &clock);
    Ok(Recording { metadata: rows.metadata, samples })
}

/// A CSV recording read row by row: an iterator over its samples that holds one row at a
/// time, so a pass over a file of any length runs in constant memory. Every interval is the
/// step of the clock fitted over all the time stamps, so [`CsvReader::new`] first reads the
/// whole file once (every row checked, the clock fitted in bounded memory by a
/// [`TimestampCheck`]) and goes back to the first row; the same checks and errors as
/// [`read_csv_from`], which collects it. [`CsvReader::with_clock`] starts a later pass over
/// the same file without checking it again. After an error it ends.
pub struct CsvReader<R> {
    lines: LineReader<R>,
    header: CsvHeader,
    header_line: u64,
    builder: SampleBuilder,
    metadata: RecordingMetadata,
    clock: Option<ClockFit>,
    done: bool,
}

impl<R: BufRead + Seek> CsvReader<R> {
    /// Check the whole file and fit its clock (one pass over the rows, bounded memory), then
    /// back to the first row: the metadata (the clock's rate) are then known.
    pub fn new(reader: R, origin: &str, options: &ReadOptions) -> Result<Self, RecordingError> {
        let mut reader = reader;
        let seek_error = |source| RecordingError::Io { origin: origin.to_string(), line: 0, cause: source };
        let start = reader.stream_position().map_err(seek_error)?;
        let mut checking = CsvReader::start(reader, origin, options, None)?;
        let clock = checking.check_pass(|_| ())?;
        let mut reader = checking.lines.reader;
        reader.seek(SeekFrom::Start(start)).map_err(seek_error)?;
        CsvReader::with_clock(reader, origin, options, clock)
    }
}

impl<R: BufRead> CsvReader<R> {
    /// A pass over a CSV whose clock an earlier pass over the same file fitted (and whose
    /// rows it checked): each sample is built as its row is read.
    pub fn with_clock(reader: R, origin: &str, options: &ReadOptions, clock: ClockFit) -> Result<Self, RecordingError> {
        CsvReader::start(reader, origin, options, Some(clock))
    }

    /// Read the comments and the header, up to the first data row.
    fn start(reader: R, origin: &str, options: &ReadOptions, clock: Option<ClockFit>) -> Result<Self, RecordingError> {
        options.validate()?;
        let mut lines = LineReader { reader, origin: origin.to_string(), buffer: Vec::with_capacity(256), line: 0 };
        let mut site = CommentSite::default();
        let (header_line, header) = loop {
            match lines.next_line()? {
                None => return Err(RecordingError::Empty { origin: origin.to_string(), reason: "no header line".into() }),
                Some((line, text)) if is_skippable(text) => site.read(text, origin, line)?,
                Some((line, text)) => break (line, CsvHeader::parse(text, origin, line)?),
            }
        };
        let form = header.form;
        let gyro_unit = options.gyro_units.unwrap_or(GyroUnit::si(form));
        let accel_unit = options.accel_units.unwrap_or(AccelUnit::si(form));
        for (kind, unit, unit_form) in [("gyro", gyro_unit.to_string(), gyro_unit.form()), ("accel", accel_unit.to_string(), accel_unit.form())] {
            if unit_form != form {
                return Err(RecordingError::Header {
                    origin: origin.to_string(),
                    line: header_line,
                    reason: format!("{kind} units `{unit}` are for the {unit_form} form, but the header is the {form} form"),
                });
            }
        }
        let builder = SampleBuilder {
            origin: origin.to_string(),
            options: *options,
            form,
            gyro_unit,
            accel_unit,
            timestamps: TimestampCheck::for_options(options, "given sample rate"),
            lines: Vec::with_capacity(NOMINAL_DT_STEPS + 1),
            first_row: None,
            previous_time_s: None,
            step_s: clock.map(|c| c.step_s),
            emitted: 0,
        };
        let source = format!("{origin} (CSV, {form} form; gyro {gyro_unit}, accel {accel_unit}; axes {})", options.axes);
        let metadata = RecordingMetadata {
            sample_rate_hz: clock.map_or(f64::NAN, |c| c.sample_rate_hz),
            latitude_deg: options.latitude_deg.or(site.latitude_deg),
            height_m: options.height_m.or(site.height_m),
            gravity_m_s2: options.gravity_m_s2.or(site.gravity_m_s2),
            axes: SINSCAL_BODY_AXES.to_string(),
            source,
        };
        Ok(CsvReader { lines, header, header_line, builder, metadata, clock, done: false })
    }

    /// Read every row (each sample to `keep`, its interval not yet known) and fit the
    /// clock; the first error in file order.
    fn check_pass(&mut self, mut keep: impl FnMut(ImuSample)) -> Result<ClockFit, RecordingError> {
        loop {
            let row = match self.lines.next_line() {
                Ok(None) => break,
                Ok(Some((_, text))) if is_skippable(text) => continue,
                Ok(Some((line, text))) => self.header.parse_row(text, &self.builder.origin, line),
                Err(error) => Err(error),
            };
            match row {
                Ok(row) => keep(self.builder.push(row)?),
                Err(error) => return Err(self.builder.earlier_error(error)),
            }
        }
        if self.builder.emitted == 0 {
            return Err(RecordingError::Empty { origin: self.builder.origin.clone(), reason: format!("no data rows after the header on line {}", self.header_line) });
        }
        let clock = self.builder.finish()?;
        self.metadata.sample_rate_hz = clock.sample_rate_hz;
        self.clock = Some(clock);
        Ok(clock)
    }

    /// What the recording says about itself.
    pub fn metadata(&self) -> &RecordingMetadata {
        &self.metadata
    }

    /// The clock fitted over all the time stamps.
    pub fn clock(&self) -> Option<ClockFit> {
        self.clock
    }

    /// The sample of the next data row; `None` at the end of the file.
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        loop {
            match self.lines.next_line()? {
                None => return Ok(None),
                Some((_, text)) if is_skippable(text) => continue,
                Some((line, text)) => {
                    let row = self.header.parse_row(text, &self.builder.origin, line)?;
                    return self.builder.push(row).map(Some);
                }
            }
        }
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

impl<R: BufRead> SampleStream for CsvReader<R> {
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        CsvReader::next_sample(self)
    }

    fn done(&mut self) -> &mut bool {
        &mut self.done
    }
}

impl<R: BufRead> Iterator for CsvReader<R> {
    type Item = Result<ImuSample, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        next_item(self)
    }
}

/// The site a CSV's `# latitude_deg: <deg>` / `# height_m: <m>` / `# gravity_m_s2: <m/s^2>`
/// comments before the header state (as [`write_csv`] writes them; `not given` is none).
#[derive(Default)]
struct CommentSite {
    latitude_deg: Option<f64>,
    height_m: Option<f64>,
    /// `# gravity_m_s2: <m/s^2>` ([`CSV_GRAVITY_COMMENT`]).
    gravity_m_s2: Option<f64>,
}

impl CommentSite {
    fn read(&mut self, text: &str, origin: &str, line: u64) -> Result<(), RecordingError> {
        self.gravity_m_s2 = gravity_comment(text, origin, line)?.or(self.gravity_m_s2);
        let Some(comment) = text.trim_start().strip_prefix('#') else { return Ok(()) };
        let Some((key, value)) = comment.split_once(':') else { return Ok(()) };
        let (slot, limit, unit) = match key.trim() {
            "latitude_deg" => (&mut self.latitude_deg, MAX_LATITUDE_DEG, "deg"),
            "height_m" => (&mut self.height_m, MAX_HEIGHT_M, "m"),
            _ => return Ok(()),
        };
        let value = value.trim();
        if value == NOT_GIVEN {
            return Ok(());
        }
        match value.parse::<f64>() {
            Ok(v) if v.is_finite() && v.abs() <= limit => {
                *slot = Some(v);
                Ok(())
            }
            _ => Err(RecordingError::Header {
                origin: origin.to_string(),
                line,
                reason: format!("comment `{}`: {} must be a number within +-{limit} {unit} (or `not given`)", quote(text.trim()), key.trim()),
            }),
        }
    }
}

// ---------------------------------------------------------------------------------------
// CSV writing
// ---------------------------------------------------------------------------------------

/// One line of free text for a `#` comment: line breaks and other controls become spaces.
fn comment_text(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { ' ' } else { c }).collect()
}

/// Write a recording as CSV in the given form (SI units, the recording's axes).
pub fn write_csv(path: &Path, recording: &Recording, form: CsvForm) -> Result<(), RecordingError> {
    let origin = path.display().to_string();
    recording.validate(&origin)?; // before creating the file, so a bad recording leaves none
    let file = File::create(path).map_err(|source| RecordingError::Write { origin: origin.clone(), cause: source })?;
    write_csv_to(BufWriter::with_capacity(1 << 16, file), &origin, recording, form)
}

/// Write a recording as CSV to any writer; `origin` names it in errors. Informative `#`
/// comments (source, rate, site, axes, units) precede the header; readers ignore them.
pub fn write_csv_to(writer: impl Write, origin: &str, recording: &Recording, form: CsvForm) -> Result<(), RecordingError> {
    recording.validate(origin)?;
    let mut w = writer;
    let write_error = |source| RecordingError::Write { origin: origin.to_string(), cause: source };
    let m = &recording.metadata;
    let optional = |v: Option<f64>| v.map_or(NOT_GIVEN.to_string(), |v| v.to_string());
    let units = match form {
        CsvForm::Rates => "time s; gyro rad/s; accel m/s^2 (means over the interval ending at time_s)",
        CsvForm::Increments => "time s; dtheta rad; dvel m/s (increments over the interval ending at time_s)",
    };
    let comments = format!(
        "# sinscal IMU recording, CSV {form} form: one row per sample; time_s is the END of the sample interval\n\
         # source: {}\n# sample_rate_hz: {}\n# latitude_deg: {}\n# height_m: {}\n# {CSV_GRAVITY_COMMENT} {}\n# axes: {}\n# units: {units}\n",
        comment_text(&m.source),
        m.sample_rate_hz,
        optional(m.latitude_deg),
        optional(m.height_m),
        optional(m.gravity_m_s2),
        comment_text(&m.axes),
    );
    w.write_all(comments.as_bytes()).map_err(write_error)?;
    writeln!(w, "{}", form.columns().join(",")).map_err(write_error)?;
    for s in &recording.samples {
        let (g, a) = match form {
            CsvForm::Rates => (s.dtheta_rad.map(|v| v / s.dt_s), s.dvel_m_per_s.map(|v| v / s.dt_s)),
            CsvForm::Increments => (s.dtheta_rad, s.dvel_m_per_s),
        };
        // `{}` / `{:e}` print the shortest text that parses back to the same f64.
        writeln!(w, "{},{:e},{:e},{:e},{:e},{:e},{:e}", s.time_s, g[0], g[1], g[2], a[0], a[1], a[2]).map_err(write_error)?;
    }
    w.flush().map_err(write_error)
}

// ---------------------------------------------------------------------------------------
// Binary
// ---------------------------------------------------------------------------------------

/// The bincode-encoded header of a binary recording as version 1 has it; version 2
/// encodes `(BinaryHeader, gravity_m_s2: Option<f64>)`, the same fields then the gravity.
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

/// Write a recording in the native binary format.
pub fn write_binary(path: &Path, recording: &Recording) -> Result<(), RecordingError> {
    let origin = path.display().to_string();
    recording.validate(&origin)?; // before creating the file, so a bad recording leaves none
    let file = File::create(path).map_err(|source| RecordingError::Write { origin: origin.clone(), cause: source })?;
    write_binary_to(BufWriter::with_capacity(1 << 16, file), &origin, recording)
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
        let header_bytes = header_codec().serialize(&(header, metadata.gravity_m_s2)).map_err(|e| RecordingError::InvalidRecording {
            origin: origin.to_string(),
            index: 0,
            reason: format!("metadata cannot be encoded (at most {MAX_HEADER_BYTES} bytes): {e}"),
        })?;
        w.write_all(&BINARY_MAGIC).map_err(write_error)?;
        w.write_all(&BINARY_VERSION.to_le_bytes()).map_err(write_error)?;
        w.write_all(&(header_bytes.len() as u32).to_le_bytes()).map_err(write_error)?;
        w.write_all(&header_bytes).map_err(write_error)?;
        w.write_all(&crc32fast::hash(&header_bytes).to_le_bytes()).map_err(write_error)?;
        let payload = Vec::with_capacity(BLOCK_SAMPLES * SAMPLE_BYTES);
        Ok(BinaryWriter { w, origin: origin.to_string(), declared: sample_count, written: 0, checks: StreamChecks::new(), payload, in_block: 0 })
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
        for v in [s.time_s, s.dt_s].into_iter().chain(s.dtheta_rad).chain(s.dvel_m_per_s) {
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
struct OffsetReader<'a, R> {
    inner: R,
    origin: &'a str,
    offset: u64,
}

impl<R: Read> OffsetReader<'_, R> {
    /// Read up to `buffer.len()` bytes; the count read (short only at the end of the data).
    fn fill(&mut self, buffer: &mut [u8]) -> Result<usize, RecordingError> {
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

/// The checks every sample of a binary recording passes as it is read (or written), with
/// the state they carry from one sample to the next; a rewind starts them afresh. Per-sample
/// checks of a stream belong here, so that every pass over the file makes them; a reader's
/// also hold the file to the header's clock (`clock`): every interval its step, the time
/// stamps checked as a CSV's by a [`TimestampCheck`] (gaps, the rate, and at the end the
/// jitter about the clock line, see [`StreamChecks::finish`]).
#[derive(Clone, Debug)]
struct StreamChecks {
    previous_time_s: f64,
    /// Samples checked.
    count: u64,
    clock: Option<HeaderClock>,
}

/// What a reader's [`StreamChecks`] hold the samples to: the header's clock.
#[derive(Clone, Debug)]
struct HeaderClock {
    rate_hz: f64,
    timestamps: TimestampCheck,
    /// Byte offsets of the first samples, whose step errors are found when the step settles.
    first_offsets: Vec<u64>,
}

/// A sample refused by [`StreamChecks`]: the sample at fault (an earlier one for a step
/// error found only when the step settles), its byte offset, and why.
struct Refusal {
    index: u64,
    offset: u64,
    reason: String,
}

impl StreamChecks {
    /// A writer's checks: each sample valid on its own and after the previous one.
    fn new() -> Self {
        StreamChecks { previous_time_s: f64::NEG_INFINITY, count: 0, clock: None }
    }

    /// A reader's checks: also the header's clock of `rate_hz`.
    fn reading(rate_hz: f64) -> Self {
        let timestamps = TimestampCheck::new(Some(rate_hz), "header sample rate", DEFAULT_MAX_GAP_FACTOR, DEFAULT_JITTER_TOLERANCE);
        StreamChecks { clock: Some(HeaderClock { rate_hz, timestamps, first_offsets: Vec::with_capacity(NOMINAL_DT_STEPS + 1) }), ..StreamChecks::new() }
    }

    /// Why `sample` (stored at byte `offset`) is refused, if it is.
    fn check(&mut self, sample: &ImuSample, offset: u64) -> Result<(), Refusal> {
        let index = self.count;
        let refuse = |reason: String| Refusal { index, offset, reason };
        check_sample(sample, self.previous_time_s).map_err(refuse)?;
        if let Some(clock) = &mut self.clock {
            // Every sample holds one interval of the header's clock.
            let step_s = 1.0 / clock.rate_hz;
            if (sample.dt_s - step_s).abs() > DT_AGREEMENT_TOLERANCE * step_s {
                return Err(refuse(format!(
                    "interval dt_s = {} s disagrees with the header sample rate {} Hz (step {} s)",
                    number(sample.dt_s),
                    number(clock.rate_hz),
                    number(step_s)
                )));
            }
            if clock.first_offsets.len() <= NOMINAL_DT_STEPS {
                clock.first_offsets.push(offset);
            }
            let first_offsets = &clock.first_offsets;
            clock.timestamps.push(sample.time_s).map_err(|issue| Refusal {
                index: issue.index,
                offset: first_offsets.get(issue.index as usize).copied().unwrap_or(offset),
                reason: issue.reason,
            })?;
        }
        self.previous_time_s = sample.time_s;
        self.count += 1;
        Ok(())
    }

    /// At the end marker (byte `end`): the clock over the whole file (a reader's), or the
    /// error: jitter beyond the tolerance, or a step error of the first samples.
    fn finish(&mut self, origin: &str, end: u64) -> Result<Option<ClockFit>, RecordingError> {
        let Some(clock) = self.clock.take() else { return Ok(None) };
        clock.timestamps.finish().map(Some).map_err(|issue| match issue.jitter {
            true => RecordingError::Jitter { origin: origin.to_string(), index: issue.index, time_s: issue.time_s, reason: issue.reason },
            false => RecordingError::BinaryData {
                origin: origin.to_string(),
                offset: clock.first_offsets.get(issue.index as usize).copied().unwrap_or(end),
                reason: format!("sample {}: {}", issue.index, issue.reason),
            },
        })
    }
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
    metadata: RecordingMetadata,
    sample_count: u64,
    /// Byte offset of the first block.
    data_offset: u64,
    /// Applied to every sample (a recording not in the body axes, read with an axis map).
    axes: AxisMap,
    checks: StreamChecks,
    /// The clock over the whole file, once a pass has reached the end marker.
    clock: Option<ClockFit>,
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
        if version != BINARY_VERSION && version != BINARY_VERSION_NO_GRAVITY {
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
            BINARY_VERSION_NO_GRAVITY => header_codec().deserialize::<BinaryHeader>(&header_bytes).map(|header| (header, None)),
            _ => header_codec().deserialize::<(BinaryHeader, Option<f64>)>(&header_bytes),
        };
        let (header, gravity_m_s2): (BinaryHeader, Option<f64>) = decoded.map_err(|e| header_error(format!("cannot decode: {e}")))?;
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
        for (name, value) in [("latitude_deg", header.latitude_deg), ("height_m", header.height_m)] {
            if value.is_some_and(|v| !v.is_finite()) {
                return Err(header_error(format!("{name} is not finite")));
            }
        }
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
        };
        Ok(BinaryReader {
            offset: r.offset,
            data_offset: r.offset,
            inner: r.inner,
            origin: origin.to_string(),
            metadata,
            sample_count: header.sample_count,
            axes: AxisMap::IDENTITY,
            checks: StreamChecks::reading(rate),
            clock: None,
            payload: vec![0u8; BLOCK_SAMPLES * SAMPLE_BYTES],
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
        let bytes = &mut self.payload[..count * SAMPLE_BYTES];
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
        let chunk = &self.payload[i * SAMPLE_BYTES..(i + 1) * SAMPLE_BYTES];
        let value = |k: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&chunk[8 * k..8 * k + 8]);
            f64::from_le_bytes(b)
        };
        let sample =
            ImuSample { seq: self.produced, time_s: value(0), dt_s: value(1), dtheta_rad: [value(2), value(3), value(4)], dvel_m_per_s: [value(5), value(6), value(7)] };
        let offset = self.payload_offset + (i * SAMPLE_BYTES) as u64;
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
        self.checks = StreamChecks::reading(self.metadata.sample_rate_hz);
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

/// A recording of either format opened for streaming: binary if the file opens with
/// [`BINARY_MAGIC`], else CSV, with the same option rules as [`read_recording`] (which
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
    Csv(CsvReader<BufReader<File>>),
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
        if got < head.len() || head != BINARY_MAGIC {
            let format = RecordingFormat::Csv(CsvReader::new(reader, &origin, options)?);
            return Ok(RecordingReader { path: path.to_path_buf(), options: *options, format });
        }
        for (option, given) in [("gyro units", options.gyro_units.map(|u| u.to_string())), ("accel units", options.accel_units.map(|u| u.to_string()))] {
            if let Some(value) = given {
                return Err(option_error(
                    option,
                    &value,
                    &format!("{origin} is a binary recording, stored in SI ({BINARY_GYRO_UNITS}, {BINARY_ACCEL_UNITS}); unit options apply to CSV only"),
                ));
            }
        }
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
        }
    }

    /// The clock of the time stamps: a CSV's fitted when it was opened, a binary's (the
    /// header's rate) once a pass has read the whole file.
    pub fn clock(&self) -> Option<ClockFit> {
        match &self.format {
            RecordingFormat::Binary(reader) => reader.clock(),
            RecordingFormat::Csv(reader) => reader.clock(),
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
                let file = File::open(&self.path).map_err(|source| RecordingError::Open { path: self.path.clone(), cause: source })?;
                let file = BufReader::with_capacity(1 << 16, file);
                let origin = self.path.display().to_string();
                // The file was checked and its clock fitted when it was opened.
                *reader = match reader.clock() {
                    Some(clock) => CsvReader::with_clock(file, &origin, &self.options, clock)?,
                    None => CsvReader::new(file, &origin, &self.options)?,
                };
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
        }
    }
}

/// Read a recording of either format: binary if the file opens with [`BINARY_MAGIC`],
/// else CSV.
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

/// The clock of a recording's time stamps at its sample rate (the rate in use): the
/// jitter (rms, max) about it, for a report. Errors as the readers' (a gap, jitter
/// beyond `options.jitter_tolerance`). [`ClockCheck`] does the same on a stream.
pub fn clock_of(recording: &Recording, options: &ReadOptions) -> Result<ClockFit, RecordingError> {
    let mut check = ClockCheck::new(&recording.metadata, options);
    for sample in &recording.samples {
        check.push(sample.time_s)?;
    }
    check.finish()
}

/// [`clock_of`] on a stream: push every sample's time stamp in order, then
/// [`finish`](Self::finish); it holds a [`TimestampCheck`] and the first time stamps (to
/// name the sample of an error found when the step settles).
pub struct ClockCheck {
    origin: String,
    check: TimestampCheck,
    first_times_s: Vec<f64>,
}

impl ClockCheck {
    /// A check at the rate of `metadata`, with the tolerances of `options`.
    pub fn new(metadata: &RecordingMetadata, options: &ReadOptions) -> Self {
        let check = TimestampCheck::new(Some(metadata.sample_rate_hz), "sample rate", options.max_gap_factor, options.jitter_tolerance);
        ClockCheck { origin: metadata.source.clone(), check, first_times_s: Vec::with_capacity(NOMINAL_DT_STEPS + 1) }
    }

    fn error(&self, issue: TimestampIssue, time_s: f64) -> RecordingError {
        let time_s = if issue.jitter { issue.time_s } else { self.first_times_s.get(issue.index as usize).copied().unwrap_or(time_s) };
        RecordingError::Jitter { origin: self.origin.clone(), index: issue.index, time_s, reason: issue.reason }
    }

    /// The next time stamp.
    pub fn push(&mut self, time_s: f64) -> Result<(), RecordingError> {
        if self.first_times_s.len() <= NOMINAL_DT_STEPS {
            self.first_times_s.push(time_s);
        }
        self.check.push(time_s).map_err(|issue| self.error(issue, time_s))
    }

    /// The clock over every time stamp pushed.
    pub fn finish(mut self) -> Result<ClockFit, RecordingError> {
        let check = std::mem::replace(&mut self.check, TimestampCheck::new(None, "", 2.0, 0.0));
        check.finish().map_err(|issue| self.error(issue, f64::NAN))
    }
}

// ---------------------------------------------------------------------------------------
// From the data alone
// ---------------------------------------------------------------------------------------

fn data_error(reason: String) -> RecordingError {
    RecordingError::Data { reason }
}

/// One trailing window of [`MOTION_AVERAGE_S`]: its start and end time and the magnitude
/// of the mean angular rate over it.
#[derive(Clone, Copy, Debug)]
struct MeanRateWindow {
    start_s: f64,
    end_s: f64,
    rate_rad_per_s: f64,
}

/// The trailing windows of at least [`MOTION_AVERAGE_S`] (the fewest whole samples
/// covering it) ending at each sample, by running sums over the samples pushed; it holds
/// only the samples of the current window.
struct MeanRateWindows {
    window: VecDeque<ImuSample>,
    sum: [f64; 3],
    span_s: f64,
}

impl MeanRateWindows {
    fn new() -> Self {
        MeanRateWindows { window: VecDeque::new(), sum: [0.0; 3], span_s: 0.0 }
    }

    /// Add the next sample; the window ending at it, once one covers [`MOTION_AVERAGE_S`].
    fn push(&mut self, s: &ImuSample) -> Option<MeanRateWindow> {
        let interval_start = |s: &ImuSample| s.time_s - s.dt_s;
        // Tolerance on the window length: rounding of the timestamps.
        let full = MOTION_AVERAGE_S - 1e-9;
        self.window.push_back(*s);
        for axis in 0..3 {
            self.sum[axis] += s.dtheta_rad[axis];
        }
        self.span_s += s.dt_s;
        while self.window.len() > 1 && s.time_s - interval_start(&self.window[1]) >= full {
            let Some(old) = self.window.pop_front() else { break };
            for axis in 0..3 {
                self.sum[axis] -= old.dtheta_rad[axis];
            }
            self.span_s -= old.dt_s;
        }
        let start_s = interval_start(self.window.front()?);
        if s.time_s - start_s >= full {
            let [x, y, z] = self.sum;
            return Some(MeanRateWindow { start_s, end_s: s.time_s, rate_rad_per_s: (x * x + y * y + z * z).sqrt() / self.span_s });
        }
        None
    }
}

/// [`detect_alignment_window`] on a stream: push the samples in order, in one pass and
/// constant memory (one [`MOTION_AVERAGE_S`] window), then [`finish`](Self::finish). The
/// still level is fixed by the windows of the first [`MIN_STILL_S`], all of which are at
/// most that level, so the one pass gives the same answer as two over the whole data.
#[derive(Default)]
pub struct AlignmentWindowDetector {
    windows: Option<MeanRateWindows>,
    start_s: Option<f64>,
    last_time_s: f64,
    still_level: f64,
    threshold: Option<f64>,
    quiet_start_s: f64,
    crossing: Option<MeanRateWindow>,
}

impl AlignmentWindowDetector {
    /// A detector that has seen no sample.
    pub fn new() -> Self {
        Self::default()
    }

    /// Take the next sample of the recording.
    pub fn push(&mut self, sample: &ImuSample) {
        let start_s = *self.start_s.get_or_insert_with(|| {
            self.quiet_start_s = sample.time_s - sample.dt_s;
            self.quiet_start_s
        });
        self.last_time_s = sample.time_s;
        if self.crossing.is_some() {
            return;
        }
        let Some(window) = self.windows.get_or_insert_with(MeanRateWindows::new).push(sample) else { return };
        let threshold = match self.threshold {
            Some(threshold) => threshold,
            None if window.end_s <= start_s + MIN_STILL_S + 1e-9 => {
                self.still_level = self.still_level.max(window.rate_rad_per_s);
                // Every window of the first MIN_STILL_S is at most the still level: quiet.
                self.quiet_start_s = window.start_s;
                return;
            }
            None => *self.threshold.insert((STILL_THRESHOLD_FACTOR * self.still_level).max(STILL_THRESHOLD_FLOOR_RAD_PER_S)),
        };
        if window.rate_rad_per_s > threshold {
            self.crossing = Some(window);
        } else if window.rate_rad_per_s <= self.still_level {
            self.quiet_start_s = window.start_s;
        }
    }

    /// True once the first rotation has been seen: more samples change nothing.
    pub fn is_decided(&self) -> bool {
        self.crossing.is_some()
    }

    /// The alignment window, s, or why there is none (see [`detect_alignment_window`]).
    pub fn finish(&self) -> Result<f64, RecordingError> {
        let start_s = self.start_s.ok_or_else(|| data_error("alignment window: no samples".into()))?;
        let duration_s = self.last_time_s - start_s;
        if duration_s < MIN_STILL_S {
            return Err(data_error(format!("alignment window: the recording is {duration_s} s long; a still stretch of at least {MIN_STILL_S} s is needed")));
        }
        let still_level = self.still_level;
        if still_level.is_nan() || still_level >= MAX_STILL_RATE_RAD_PER_S {
            return Err(data_error(format!(
                "alignment window: no still stretch at the start: the 1 s mean rate reaches {:.3} deg/s within the first {MIN_STILL_S} s (still allows up to {} deg/s)",
                still_level / DEG,
                MAX_STILL_RATE_RAD_PER_S / DEG
            )));
        }
        let threshold = (STILL_THRESHOLD_FACTOR * still_level).max(STILL_THRESHOLD_FLOOR_RAD_PER_S);
        let crossing = self.crossing.ok_or_else(|| {
            data_error(format!(
                "alignment window: no turntable rotation found: the 1 s mean rate never exceeds {:.4} deg/s ({STILL_THRESHOLD_FACTOR} x the still level {:.4} deg/s, at least {} deg/s)",
                threshold / DEG,
                still_level / DEG,
                STILL_THRESHOLD_FLOOR_RAD_PER_S / DEG
            ))
        })?;
        let length = self.quiet_start_s - start_s;
        if length < MIN_STILL_S {
            return Err(data_error(format!(
                "alignment window: the still stretch at the start is only {length:.2} s (motion above {:.4} deg/s at {:.2} s); at least {MIN_STILL_S} s is needed",
                threshold / DEG,
                crossing.end_s
            )));
        }
        Ok(length)
    }
}

/// The length (s) of the still stretch at the start of a recording, before the first
/// turntable rotation: the alignment window. Nothing is assumed about the scheme.
///
/// Rule:
/// 1. `m(t)` = the magnitude of the mean angular rate over the trailing
///    [`MOTION_AVERAGE_S`] = 1 s, `|sum dtheta| / sum dt` (a vector mean: it averages out
///    per-sample noise and quantization, which an average of `|w|` would not).
/// 2. The still level `L` = the largest `m` over the first [`MIN_STILL_S`] = 60 s. It
///    must stay below [`MAX_STILL_RATE_RAD_PER_S`] (5 deg/s), else the record does not
///    start still. On a static base `L` is about the Earth rate; on a swing base (2 deg
///    at 8 s: rates up to about 1.6 deg/s) it is the swing.
/// 3. Motion threshold `T = max(2 L, 0.05 deg/s)` ([`STILL_THRESHOLD_FACTOR`],
///    [`STILL_THRESHOLD_FLOOR_RAD_PER_S`]); turntable rotations (about 10 deg/s) cross it.
/// 4. At the first window with `m > T`, step back to the last window before it with
///    `m <= L`; the still stretch ends at the **start** of that window. The window is
///    then at most as lively as the known still stretch, so the turn can at most have
///    just begun inside it: the answer errs short (by up to about 1 s), never long.
///
/// The length runs from the start of the first sample's interval. Errors: fewer than
/// 60 s of data, no still start, a still stretch under 60 s, or no rotation at all.
/// [`AlignmentWindowDetector`] gives the same answer on a stream.
pub fn detect_alignment_window(samples: &[ImuSample]) -> Result<f64, RecordingError> {
    let mut detector = AlignmentWindowDetector::new();
    for sample in samples {
        detector.push(sample);
    }
    detector.finish()
}

/// How far the mean `|f|` of the still stretch may be from the site's gravity, relative:
/// a real accelerometer's bias (up to 10 mg) and scale factor error (up to 1 %) stay
/// within 2 %, while a unit error is a factor of 9.8 (g against m/s^2) or more.
pub const GRAVITY_TOLERANCE: f64 = 0.02;
/// Added to [`GRAVITY_TOLERANCE`] when the site is unknown: normal gravity over +-89 deg
/// and +-20 km spans 9.72 to 9.90 m/s^2, within 1 % of the standard 9.80665 m/s^2.
pub const UNKNOWN_SITE_GRAVITY_SPREAD: f64 = 0.01;
/// The still stretch's mean rate `|w|` must lie within this factor of the Earth rate: a
/// gyro bias up to about 400 deg/h (27x the Earth rate) fits, and so does a swing base,
/// whose bounded angle and coning leave a rate in the mean (the paper's swing: 7.6x over
/// its 600 s window, 17.7x over the first 60 s), while on a still base deg/s read as rad/s
/// is a factor of 57 more, and rad/s read as deg/s 57 less.
pub const EARTH_RATE_FACTOR: f64 = 30.0;

/// What the still stretch at the start of a recording measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StillLevels {
    /// The stretch's length, s, and samples.
    pub window_s: f64,
    pub samples: usize,
    /// Mean over the samples of `|dvel| / dt`, m/s^2 (invariant to a swinging base's tilt).
    pub specific_force_m_per_s2: f64,
    /// `|sum dtheta| / sum dt`, rad/s (a vector mean: noise and quantization average out).
    pub rate_rad_per_s: f64,
}

/// The levels of the first `window_s` seconds of the samples.
pub fn still_levels(samples: &[ImuSample], window_s: f64) -> Result<StillLevels, RecordingError> {
    let first = samples.first().ok_or_else(|| data_error("units check: no samples".into()))?;
    let end_s = first.time_s - first.dt_s + window_s;
    let window: Vec<&ImuSample> = samples.iter().take_while(|s| s.time_s <= end_s + 1e-9 * end_s.abs().max(1.0)).collect();
    if window.is_empty() {
        return Err(data_error(format!("units check: no sample in the first {window_s} s")));
    }
    let span_s: f64 = window.iter().map(|s| s.dt_s).sum();
    let force = window.iter().map(|s| norm(s.dvel_m_per_s) / s.dt_s).sum::<f64>() / window.len() as f64;
    let angle = window.iter().fold([0.0; 3], |sum, s| std::array::from_fn(|i| sum[i] + s.dtheta_rad[i]));
    Ok(StillLevels { window_s, samples: window.len(), specific_force_m_per_s2: force, rate_rad_per_s: norm(angle) / span_s })
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The unit the data are probably in: of the candidates (name, SI per unit), the one
/// that brings `ratio` (the level read with `read_as_si` over the expected level) within
/// `[1 / band, band]`, closest to 1; else the pulse weight that would, for pulse data.
fn suggest_unit(candidates: &[(&str, f64)], read_as_si: f64, ratio: f64, band: f64, pulses: Option<(&str, f64)>) -> Option<String> {
    let corrected = |si: f64| (ratio * si / read_as_si).ln().abs();
    let best = candidates.iter().filter(|c| corrected(c.1) <= band.ln()).min_by(|a, b| corrected(a.1).total_cmp(&corrected(b.1)));
    match (best, pulses) {
        (Some(best), _) => Some(best.0.to_string()),
        (None, Some((unit, per))) => Some(format!("pulses:{:.4} (the pulse weight, {unit}, that the data imply)", read_as_si / ratio / per)),
        (None, None) => None,
    }
}

/// Check the units of a recording against physics in its still stretch (the first
/// `window_s` s): the mean `|f|` against gravity (`gravity_m_per_s2`, the site's; `None`
/// if unknown: the standard gravity with [`UNKNOWN_SITE_GRAVITY_SPREAD`] more tolerance)
/// within [`GRAVITY_TOLERANCE`], and the mean rate against the Earth rate within a factor
/// [`EARTH_RATE_FACTOR`]. The units the data were read with (`None`: SI) let the error say
/// which unit the data are probably in and which option fixes it.
pub fn check_units(
    samples: &[ImuSample],
    window_s: f64,
    gravity_m_per_s2: Option<f64>,
    gyro: Option<GyroUnit>,
    accel: Option<AccelUnit>,
) -> Result<StillLevels, RecordingError> {
    let levels = still_levels(samples, window_s)?;
    let (gravity, tolerance, site) = match gravity_m_per_s2 {
        Some(g) => (g, GRAVITY_TOLERANCE, "the site's gravity"),
        None => (STANDARD_GRAVITY_M_PER_S2, GRAVITY_TOLERANCE + UNKNOWN_SITE_GRAVITY_SPREAD, "standard gravity (site unknown)"),
    };
    let stretch = format!("in the still stretch (the first {window_s:.1} s, {} samples)", levels.samples);
    let ratio = levels.specific_force_m_per_s2 / gravity;
    if ratio.is_nan() || (ratio - 1.0).abs() > tolerance {
        let read_as = accel.map_or("SI (m/s2 or m/s)".to_string(), |u| u.to_string());
        let candidates: &[(&str, f64)] = match accel.map(AccelUnit::form) {
            Some(CsvForm::Increments) => &[("m/s", 1.0)],
            Some(CsvForm::Rates) => &[("m/s2", 1.0), ("g", STANDARD_GRAVITY_M_PER_S2)],
            None => &[("m/s2 (rates) or m/s (increments)", 1.0), ("g", STANDARD_GRAVITY_M_PER_S2)],
        };
        let pulses = matches!(accel, Some(AccelUnit::Pulses { .. })).then_some(("m/s per pulse", 1.0));
        let hint = match suggest_unit(candidates, accel.map_or(1.0, AccelUnit::to_si), ratio, 1.0 + tolerance, pulses) {
            Some(unit) => format!("the data look like `{unit}` read as `{read_as}`: give --accel-units {}", unit.split(' ').next().unwrap_or(&unit)),
            None => format!("check --accel-units (read as `{read_as}`) and the data"),
        };
        return Err(data_error(format!(
            "units check: the mean specific force {stretch} is {} m/s^2, {}x {site} {gravity:.4} m/s^2 (a real accelerometer is within {} %): {hint}",
            number(levels.specific_force_m_per_s2),
            number((ratio * 1e4).round() / 1e4),
            100.0 * tolerance
        )));
    }
    let ratio = levels.rate_rad_per_s / EARTH_RATE_RAD_PER_S;
    if !(1.0 / EARTH_RATE_FACTOR..=EARTH_RATE_FACTOR).contains(&ratio) {
        let read_as = gyro.map_or("SI (rad/s or rad)".to_string(), |u| u.to_string());
        let candidates: &[(&str, f64)] = match gyro.map(GyroUnit::form) {
            Some(CsvForm::Increments) => &[("rad", 1.0), ("deg", DEG)],
            Some(CsvForm::Rates) => &[("rad/s", 1.0), ("deg/s", DEG), ("deg/h", DEG_PER_H)],
            None => &[("rad/s (rates) or rad (increments)", 1.0), ("deg/s (rates) or deg (increments)", DEG), ("deg/h", DEG_PER_H)],
        };
        let pulses = matches!(gyro, Some(GyroUnit::Pulses { .. })).then_some(("arcsec per pulse", ARCSEC));
        let hint = match suggest_unit(candidates, gyro.map_or(1.0, GyroUnit::to_si), ratio, EARTH_RATE_FACTOR, pulses) {
            Some(unit) => format!("the data look like `{unit}` read as `{read_as}`: give --gyro-units {}", unit.split(' ').next().unwrap_or(&unit)),
            None => format!("check --gyro-units (read as `{read_as}`) and the data"),
        };
        return Err(data_error(format!(
            "units check: the mean angular rate {stretch} is {} rad/s, {}x the Earth rate {EARTH_RATE_RAD_PER_S} rad/s (a real gyro on a still or swinging base is within {EARTH_RATE_FACTOR}x): {hint}",
            number(levels.rate_rad_per_s),
            number((ratio * 1e4).round() / 1e4)
        )));
    }
    Ok(levels)
}

/// White-noise densities estimated from a still stretch of the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseEstimate {
    /// Angle random walk, rad/sqrt(s): the RMS over the three gyros.
    pub arw_rad_per_sqrt_s: f64,
    /// Velocity random walk, (m/s)/sqrt(s): the RMS over the three accelerometers.
    pub vrw_m_per_s_per_sqrt_s: f64,
    /// Per gyro axis, rad/sqrt(s).
    pub arw_axes_rad_per_sqrt_s: [f64; 3],
    /// Per accelerometer axis, (m/s)/sqrt(s).
    pub vrw_axes_m_per_s_per_sqrt_s: [f64; 3],
    /// Samples used.
    pub samples: usize,
    /// How the numbers were obtained.
    pub method: &'static str,
    /// Per gyro axis, the pulse weight (rad) when the increments are whole multiples of
    /// one; its share has been taken out of [`Self::arw_axes_rad_per_sqrt_s`].
    pub gyro_quantum_rad: [Option<f64>; 3],
    /// False when, on some gyro axis, the pulse quantization accounts for more than half of
    /// the differences' variance: the ARW left after taking it out is then too uncertain
    /// to use, and a caller must be told the ARW instead (for example `--arw`).
    pub arw_separable: bool,
}

impl NoiseEstimate {
    /// The estimate raised to floors: a noise-free (simulated) recording gives about 0,
    /// which a filter cannot use as process noise. For example, floor at the config's
    /// [`FILTER_ARW_FLOOR_DEG_PER_SQRT_H`](crate::config::FILTER_ARW_FLOOR_DEG_PER_SQRT_H)
    /// x `DEG_PER_SQRT_H` and
    /// [`FILTER_VRW_FLOOR_UG_PER_SQRT_HZ`](crate::config::FILTER_VRW_FLOOR_UG_PER_SQRT_HZ)
    /// x `MICRO_G_PER_SQRT_HZ`.
    pub fn floored(mut self, arw_floor_rad_per_sqrt_s: f64, vrw_floor_m_per_s_per_sqrt_s: f64) -> Self {
        self.arw_rad_per_sqrt_s = self.arw_rad_per_sqrt_s.max(arw_floor_rad_per_sqrt_s);
        self.vrw_m_per_s_per_sqrt_s = self.vrw_m_per_s_per_sqrt_s.max(vrw_floor_m_per_s_per_sqrt_s);
        self.arw_axes_rad_per_sqrt_s = self.arw_axes_rad_per_sqrt_s.map(|v| v.max(arw_floor_rad_per_sqrt_s));
        self.vrw_axes_m_per_s_per_sqrt_s = self.vrw_axes_m_per_s_per_sqrt_s.map(|v| v.max(vrw_floor_m_per_s_per_sqrt_s));
        self
    }
}

const NOISE_METHOD: &str = "third-order differences of the increments over the still window: increment std = std(d3) / sqrt(20), density = std / sqrt(dt), the share of a detected pulse quantization taken out, RMS over the three axes";

/// Estimate the angle and velocity random walk from the first `window_s` seconds of the
/// data (a still stretch, e.g. from [`detect_alignment_window`]).
///
/// Per axis, with `x_k` the increments, the third differences
/// `d_k = x_{k+3} - 3 x_{k+2} + 3 x_{k+1} - x_k` of white increments of standard deviation
/// `s` have variance `C(6,3) s^2 = 20 s^2`, so `s = std(d) / sqrt(20)`, and the density
/// is `N = s / sqrt(dt)` (white rate noise of density N gives increments of std
/// `N sqrt(dt)`). Third rather than first differences (`std / sqrt(2)`): differences
/// remove a slowly varying signal, but the n-th difference of a smooth signal still
/// leaves about `x^(n) dt^n`; on the swing base at 100 Hz the first difference of the
/// swing's angle increments (about 2e-6 rad) is far above the ARW's (about 3e-8 rad),
/// while the third difference leaves about 1e-10 rad. A constant rate (Earth rate,
/// bias, gravity) vanishes in any difference.
///
/// Quantization shows in the differences too: pulse counting with the remainder carried
/// adds `r_{k-1} - r_k` to each increment (`r` about uniform, variance `q^2/12`), whose
/// third difference has variance `C(8,4) q^2/12 = 70 q^2/12`. The estimate is then
/// about `sqrt(N^2 + 3.5 q^2 / (12 dt))`: for q = 0.466 arcsec at 100 Hz that is about
/// 1.2e-5 rad/sqrt(s) (0.04 deg/sqrt(h)), tens of times a navigation-grade ARW, so on
/// pulse data the raw figure is dominated by the pulse weight. So the pulse weight is
/// detected ([`detect_quantum`]) and its share taken out; when it is more than half of
/// the total the remainder is too uncertain and [`NoiseEstimate::arw_separable`] is false
/// (the ARW itself then needs a long-tau Allan variance on a static base, or the
/// maker's figure).
///
/// On a noise-free recording the result is about 0: rounding on a static base (below
/// 1e-11); on the paper's swing base at 100 Hz what the third differences leave of the
/// swing, about 2e-10 rad/sqrt(s) and 2e-9 m/s/sqrt(s) (below 1e-3 of a
/// navigation-grade IMU's noise). Floor it with [`NoiseEstimate::floored`] before using
/// it as filter process noise.
pub fn estimate_noise(samples: &[ImuSample], window_s: f64) -> Result<NoiseEstimate, RecordingError> {
    if !(window_s.is_finite() && window_s > 0.0) {
        return Err(data_error(format!("noise estimate: window {window_s} s must be a finite number > 0")));
    }
    let first = samples.first().ok_or_else(|| data_error("noise estimate: no samples".into()))?;
    let end_s = first.time_s - first.dt_s + window_s;
    let count = samples.iter().take_while(|s| s.time_s <= end_s + 1e-9 * end_s.abs().max(1.0)).count();
    if count < MIN_NOISE_SAMPLES {
        return Err(data_error(format!("noise estimate: {count} samples in the {window_s} s window; at least {MIN_NOISE_SAMPLES} are needed")));
    }
    let window = &samples[..count];
    let dt = window.iter().map(|s| s.dt_s).sum::<f64>() / count as f64;
    let density = |value: &dyn Fn(&ImuSample) -> f64| {
        let x: Vec<f64> = window.iter().map(value).collect();
        let d: Vec<f64> = x.windows(NOISE_DIFFERENCE_ORDER + 1).map(|w| w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]).collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let variance = d.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (d.len() - 1) as f64;
        (variance / NOISE_DIFFERENCE_GAIN / dt).sqrt()
    };
    let gyro_quantum_rad: [Option<f64>; 3] = std::array::from_fn(|axis| detect_quantum(window.iter().map(|s| s.dtheta_rad[axis])));
    let mut arw_separable = true;
    let arw: [f64; 3] = std::array::from_fn(|axis| {
        let total = density(&|s: &ImuSample| s.dtheta_rad[axis]);
        let Some(q) = gyro_quantum_rad[axis] else { return total };
        // The quantization's share of the squared density, 3.5 q^2 / (12 dt) (see above).
        let quantization = QUANTIZATION_DIFFERENCE_SHARE * q * q / (12.0 * dt);
        let remainder = total * total - quantization;
        arw_separable &= remainder > quantization;
        remainder.max(0.0).sqrt()
    });
    let vrw: [f64; 3] = std::array::from_fn(|axis| density(&|s: &ImuSample| s.dvel_m_per_s[axis]));
    let rms = |v: [f64; 3]| ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) / 3.0).sqrt();
    Ok(NoiseEstimate {
        arw_rad_per_sqrt_s: rms(arw),
        vrw_m_per_s_per_sqrt_s: rms(vrw),
        arw_axes_rad_per_sqrt_s: arw,
        vrw_axes_m_per_s_per_sqrt_s: vrw,
        samples: count,
        method: NOISE_METHOD,
        gyro_quantum_rad,
        arw_separable,
    })
}

/// Variance of the third difference of carried-remainder quantization noise relative to
/// that of white increments: `C(8,4) / C(6,3) = 70 / 20`.
const QUANTIZATION_DIFFERENCE_SHARE: f64 = 3.5;
/// Quantized data take few distinct values: at most this fraction of the samples.
const MAX_DISTINCT_FRACTION_QUANTIZED: f64 = 0.1;
/// How close to a whole number of pulses every value must be.
const PULSE_COUNT_TOLERANCE: f64 = 1e-6;
/// More pulses than this in one sample means the "quantum" is rounding, not a pulse weight.
const MAX_PULSES_PER_SAMPLE: f64 = 1e6;

/// The pulse weight of quantized increments: the smallest gap between distinct values,
/// if every value is a whole multiple of it and the values are few; `None` otherwise.
pub fn detect_quantum(values: impl Iterator<Item = f64>) -> Option<f64> {
    let mut sorted: Vec<f64> = values.collect();
    let count = sorted.len();
    sorted.sort_by(f64::total_cmp);
    sorted.dedup();
    if count == 0 || sorted.len() as f64 > MAX_DISTINCT_FRACTION_QUANTIZED * count as f64 {
        return None;
    }
    let quantum = sorted.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    if !(quantum.is_finite() && quantum > 0.0) {
        return None;
    }
    sorted
        .iter()
        .all(|v| {
            let pulses = v / quantum;
            pulses.abs() <= MAX_PULSES_PER_SAMPLE && (pulses - pulses.round()).abs() < PULSE_COUNT_TOLERANCE
        })
        .then_some(quantum)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_lengths() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }

    #[test]
    fn nominal_step_snaps_only_rounding() {
        // 100 Hz timestamps k * 0.01 differ from 0.01 in the last bits.
        let step = 10.02 - 10.01;
        assert_ne!(step, 0.01);
        assert_eq!(snap_step(step, 0.0), 0.01);
        // A real 100.0004 Hz clock is not moved onto the grid.
        let step = 1.0 / 100.0004;
        assert_eq!(snap_step(step, 0.0), step);
    }

    #[test]
    fn axis_map_determinant_and_display() {
        assert_eq!(AxisMap::IDENTITY.determinant(), 1);
        assert_eq!(AxisMap::FRD.determinant(), 1);
        assert_eq!(AxisMap::FLU.determinant(), 1);
        assert_eq!(AxisMap { axis: [1, 0, 2], negate: [false; 3] }.determinant(), -1);
        assert_eq!(AxisMap { axis: [1, 2, 0], negate: [false; 3] }.determinant(), 1);
        assert!(AxisMap::new([0, 0, 1], [false; 3]).is_err());
        assert!(AxisMap::new([0, 1, 3], [false; 3]).is_err());
        assert_eq!(AxisMap::FLU.to_string(), "x=-y,y=+x,z=+z");
    }

    #[test]
    fn quoted_values_are_bounded_and_escaped() {
        assert_eq!(quote("a\nb"), "a\\nb");
        assert!(quote(&"x".repeat(100)).ends_with("..."));
    }
}
