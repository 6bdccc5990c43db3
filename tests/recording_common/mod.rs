//! What the recording tests share: sample data, temp files, CSV and binary helpers.

// Each test crate uses a part of these.
#![allow(dead_code, unused_imports)]

pub use std::path::{Path, PathBuf};
pub use std::time::Instant;

pub use proptest::prelude::*;
pub use sinscal::calibration::noise::estimate_noise;
pub use sinscal::calibration::window::{check_units, detect_alignment_window, UnitsCheck};
pub use sinscal::config::Config;
pub use sinscal::maths::earth::EARTH_RATE_RAD_PER_S;
pub use sinscal::maths::units::{ARCSEC, DEG, DEG_PER_H, DEG_PER_SQRT_H, MICRO_G_PER_SQRT_HZ, STANDARD_GRAVITY_M_PER_S2};
pub use sinscal::recording::{
    clock_of, read_binary, read_binary_from, read_csv, read_csv_from, read_recording, write_binary, write_binary_to, write_csv, write_csv_to, AccelUnit, AxisMap,
    CsvForm, GyroUnit, ReadOptions, Recording, RecordingError, RecordingMetadata, BINARY_MAGIC, BINARY_VERSION, BINARY_VERSION_NO_GRAVITY, BLOCK_SAMPLES,
    MAX_RATE_RAD_PER_S, SINSCAL_BODY_AXES,
};
pub use sinscal::stages::messages::{ImuSample, NO_TEMPERATURE_C};

pub const INCREMENTS: &str = "time_s,dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y,dvel_z";
pub const RATES: &str = "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z";
/// Samples in the first 700 s at 100 Hz: the 600 s alignment dwell and the first turn.
pub const FIRST_700_S: usize = 70_000;

pub fn config(name: &str) -> Config {
    Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)).unwrap()
}

pub fn simulated(config: &Config, count: usize) -> Recording {
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(count).collect();
    Recording { metadata: RecordingMetadata::for_config(config, format!("simulated {}", config.name)), samples }
}

/// A file path of this test process in the temp dir, removed on drop.
pub struct TempFile(pub PathBuf);

impl TempFile {
    pub fn new(name: &str) -> Self {
        TempFile(std::env::temp_dir().join(format!("sinscal-recording-test-{}-{name}", std::process::id())))
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

pub fn read(text: &str) -> Result<Recording, RecordingError> {
    read_csv_from(text.as_bytes(), "test.csv", &ReadOptions::default())
}

pub fn read_with(text: &str, options: &ReadOptions) -> Result<Recording, RecordingError> {
    read_csv_from(text.as_bytes(), "test.csv", options)
}

/// `n` still rows of the increments form at 100 Hz.
pub fn rows(n: usize) -> String {
    (1..=n).map(|k| format!("{},0,0,0,0,0,0.098\n", k as f64 * 0.01)).collect()
}

pub fn expect_err(result: Result<Recording, RecordingError>) -> (RecordingError, String) {
    let error = result.expect_err("expected an error");
    let message = error.to_string();
    (error, message)
}

pub fn binary_bytes(recording: &Recording) -> Vec<u8> {
    let mut bytes = Vec::new();
    write_binary_to(&mut bytes, "memory", recording).unwrap();
    bytes
}

/// Byte offset of the first block: magic 8, version 4, length 4, header, header CRC 4.
pub fn first_block_offset(bytes: &[u8]) -> usize {
    16 + u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize + 4
}

pub fn binary_error(bytes: &[u8]) -> (RecordingError, String) {
    let error = read_binary_from(bytes, "file.bin").unwrap_err();
    let message = error.to_string();
    (error, message)
}

/// The bytes `recording` had as a binary of an older `version` (1: no gravity; 2: the
/// gravity, no temperature), encoded here by hand as those versions laid them out (bincode
/// 1.3 fixed-int little-endian header, 64-byte samples), not by the writer: what a file
/// written by an older build holds.
pub fn old_version_bytes(version: u32, recording: &Recording) -> Vec<u8> {
    assert!(version == 1 || version == 2, "versions 1 and 2 only");
    let m = &recording.metadata;
    let mut header = Vec::new();
    let option = |out: &mut Vec<u8>, value: Option<f64>| match value {
        None => out.push(0),
        Some(v) => {
            out.push(1);
            out.extend_from_slice(&v.to_le_bytes());
        }
    };
    let string = |out: &mut Vec<u8>, text: &str| {
        out.extend_from_slice(&(text.len() as u64).to_le_bytes());
        out.extend_from_slice(text.as_bytes());
    };
    header.extend_from_slice(&m.sample_rate_hz.to_le_bytes());
    option(&mut header, m.latitude_deg);
    option(&mut header, m.height_m);
    for text in ["rad", "m/s", &m.axes, &m.source] {
        string(&mut header, text);
    }
    header.extend_from_slice(&(recording.samples.len() as u64).to_le_bytes());
    if version == 2 {
        option(&mut header, m.gravity_m_s2);
    }
    let mut bytes = BINARY_MAGIC.to_vec();
    bytes.extend_from_slice(&version.to_le_bytes());
    bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&crc32fast::hash(&header).to_le_bytes());
    for block in recording.samples.chunks(BLOCK_SAMPLES) {
        let mut payload = Vec::new();
        for s in block {
            for v in [s.time_s, s.dt_s].into_iter().chain(s.dtheta_rad).chain(s.dvel_m_per_s) {
                payload.extend_from_slice(&v.to_le_bytes());
            }
        }
        bytes.extend_from_slice(&(block.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        bytes.extend_from_slice(&payload);
    }
    bytes.extend_from_slice(&0u32.to_le_bytes());
    bytes
}
