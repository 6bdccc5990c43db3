//! Recorded IMU data: every bad input gets a named error, the formats round-trip,
//! axes and units map as declared, and the alignment window and the noise are found
//! from the data alone.

use std::path::{Path, PathBuf};
use std::time::Instant;

use proptest::prelude::*;
use sinscal::config::Config;
use sinscal::earth::EARTH_RATE_RAD_PER_S;
use sinscal::messages::ImuSample;
use sinscal::recording::{
    check_units, clock_of, detect_alignment_window, estimate_noise, read_binary, read_binary_from, read_csv, read_csv_from, read_recording, write_binary,
    write_binary_to, write_csv, write_csv_to, AccelUnit, AxisMap, CsvForm, GyroUnit, ReadOptions, Recording, RecordingError, RecordingMetadata, BINARY_MAGIC,
    BINARY_VERSION, BINARY_VERSION_NO_GRAVITY, BLOCK_SAMPLES, MAX_RATE_RAD_PER_S, SINSCAL_BODY_AXES,
};
use sinscal::units::{ARCSEC, DEG, DEG_PER_H, DEG_PER_SQRT_H, MICRO_G_PER_SQRT_HZ, STANDARD_GRAVITY_M_PER_S2};

const INCREMENTS: &str = "time_s,dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y,dvel_z";
const RATES: &str = "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z";
/// Samples in the first 700 s at 100 Hz: the 600 s alignment dwell and the first turn.
const FIRST_700_S: usize = 70_000;

fn config(name: &str) -> Config {
    Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)).unwrap()
}

fn simulated(config: &Config, count: usize) -> Recording {
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(count).collect();
    Recording { metadata: RecordingMetadata::for_config(config, format!("simulated {}", config.name)), samples }
}

/// A file path of this test process in the temp dir, removed on drop.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str) -> Self {
        TempFile(std::env::temp_dir().join(format!("sinscal-recording-test-{}-{name}", std::process::id())))
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn read(text: &str) -> Result<Recording, RecordingError> {
    read_csv_from(text.as_bytes(), "test.csv", &ReadOptions::default())
}

fn read_with(text: &str, options: &ReadOptions) -> Result<Recording, RecordingError> {
    read_csv_from(text.as_bytes(), "test.csv", options)
}

/// `n` still rows of the increments form at 100 Hz.
fn rows(n: usize) -> String {
    (1..=n).map(|k| format!("{},0,0,0,0,0,0.098\n", k as f64 * 0.01)).collect()
}

fn expect_err(result: Result<Recording, RecordingError>) -> (RecordingError, String) {
    let error = result.expect_err("expected an error");
    let message = error.to_string();
    (error, message)
}

// ---------------------------------------------------------------------------------------
// Bad input, one test each
// ---------------------------------------------------------------------------------------

#[test]
fn header_with_an_unknown_column_is_named() {
    let (error, message) = expect_err(read(&format!("time_s,dtheta_x,dtheta_y,dtheta_q,dvel_x,dvel_y,dvel_z\n{}", rows(3))));
    assert!(matches!(error, RecordingError::Header { line: 1, .. }), "{error:?}");
    assert!(message.contains("test.csv") && message.contains("line 1") && message.contains("unknown column `dtheta_q`"), "{message}");
}

#[test]
fn header_with_a_missing_column_is_named() {
    let (error, message) = expect_err(read(&format!("# comment\ntime_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y\n{}", rows(3))));
    assert!(matches!(error, RecordingError::Header { line: 2, .. }), "{error:?}");
    assert!(message.contains("missing column(s) `accel_z`"), "{message}");
}

#[test]
fn header_mixing_forms_or_repeating_a_column_or_absent_is_rejected() {
    let (_, message) = expect_err(read("time_s,gyro_x,gyro_y,gyro_z,dvel_x,dvel_y,dvel_z\n0.01,0,0,0,0,0,0\n"));
    assert!(message.contains("`dvel_x` belongs to the increments form but `gyro_x` to the rates form"), "{message}");
    let (_, message) = expect_err(read("time_s,gyro_x,gyro_x,gyro_z,accel_x,accel_y,accel_z\n"));
    assert!(message.contains("`gyro_x` appears twice"), "{message}");
    let (_, message) = expect_err(read(&rows(3)));
    assert!(message.contains("line 1") && message.contains("no header"), "{message}");
}

#[test]
fn columns_may_come_in_any_order() {
    let recording = read("dvel_z,time_s,dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y\n0.098,0.01,1e-6,0,0,0,0\n0.098,0.02,1e-6,0,0,0,0\n").unwrap();
    assert_eq!(recording.samples[1].time_s, 0.02);
    assert_eq!(recording.samples[1].dtheta_rad, [1e-6, 0.0, 0.0]);
    assert_eq!(recording.samples[1].dvel_m_per_s, [0.0, 0.0, 0.098]);
}

#[test]
fn non_numeric_field_is_named_with_line_and_column() {
    let (error, message) = expect_err(read(&format!("{INCREMENTS}\n{}0.04,0,abc,0,0,0,0.098\n", rows(3))));
    assert!(matches!(error, RecordingError::NotNumeric { line: 5, .. }), "{error:?}");
    assert!(message.contains("line 5") && message.contains("`dtheta_y`") && message.contains("`abc` is not a number"), "{message}");
    let (_, message) = expect_err(read(&format!("{INCREMENTS}\n0.01,0,,0,0,0,0.098\n")));
    assert!(message.contains("`` is not a number"), "{message}");
}

#[test]
fn nan_and_infinity_are_rejected() {
    for token in ["NaN", "nan", "inf", "-infinity", "1e400"] {
        let (error, message) = expect_err(read(&format!("{INCREMENTS}\n{}0.03,0,0,0,{token},0,0.098\n", rows(2))));
        assert!(matches!(error, RecordingError::NotFinite { line: 4, .. }), "{token}: {error:?}");
        assert!(message.contains("`dvel_x`") && message.contains("not finite"), "{message}");
    }
}

#[test]
fn rate_above_the_physical_limit_is_rejected() {
    let (error, message) = expect_err(read(&format!("{RATES}\n0.01,0,0,0,0,0,9.8\n0.02,0,2e3,0,0,0,9.8\n")));
    assert!(matches!(error, RecordingError::OutOfRange { line: 3, .. }), "{error:?}");
    assert!(message.contains("`gyro_y`") && message.contains("MAX_RATE_RAD_PER_S"), "{message}");
    // In the increments form the limit is on the mean rate dtheta / dt: 11 rad in 0.01 s.
    let (_, message) = expect_err(read(&format!("{INCREMENTS}\n{}0.03,0,0,11,0,0,0.098\n", rows(2))));
    assert!(message.contains("line 4") && message.contains("`dtheta_z`") && message.contains("1100 rad/s"), "{message}");
    // Exactly at the limit is accepted.
    read(&format!("{RATES}\n0.01,{MAX_RATE_RAD_PER_S},0,0,0,0,9.8\n0.02,0,0,0,0,0,9.8\n")).unwrap();
}

#[test]
fn specific_force_above_the_physical_limit_is_rejected() {
    let (error, message) = expect_err(read(&format!("{RATES}\n0.01,0,0,0,0,0,9.8\n0.02,0,0,0,0,-1001,9.8\n")));
    assert!(matches!(error, RecordingError::OutOfRange { line: 3, .. }), "{error:?}");
    assert!(message.contains("`accel_y`") && message.contains("MAX_SPECIFIC_FORCE_M_PER_S2"), "{message}");
    // 200 g given in g units.
    let options = ReadOptions { accel_units: Some(AccelUnit::G), ..ReadOptions::default() };
    let (_, message) = expect_err(read_with(&format!("{RATES}\n0.01,0,0,0,0,0,1\n0.02,0,0,0,0,0,200\n"), &options));
    assert!(message.contains("line 3") && message.contains("units g"), "{message}");
}

#[test]
fn row_with_too_few_fields_is_rejected() {
    let (error, message) = expect_err(read(&format!("{INCREMENTS}\n{}0.03,0,0,0,0,0\n", rows(2))));
    assert!(matches!(error, RecordingError::FieldCount { line: 4, found: 6, expected: 7, .. }), "{error:?}");
    assert!(message.contains("line 4: 6 fields, the header has 7"), "{message}");
}

#[test]
fn row_with_too_many_fields_is_rejected() {
    let (error, message) = expect_err(read(&format!("{INCREMENTS}\n{}0.03,0,0,0,0,0,0.098,\n", rows(2))));
    assert!(matches!(error, RecordingError::FieldCount { line: 4, found: 8, expected: 7, .. }), "{error:?}");
    assert!(message.contains("8 fields"), "{message}");
}

#[test]
fn timestamp_going_backwards_is_rejected() {
    let (error, message) = expect_err(read(&format!("{INCREMENTS}\n{}0.025,0,0,0,0,0,0.098\n", rows(3))));
    assert!(matches!(error, RecordingError::TimeOrder { line: 5, .. }), "{error:?}");
    assert!(message.contains("line 5") && message.contains("goes backwards from the previous row's 0.03 s"), "{message}");
}

#[test]
fn timestamp_repeating_is_rejected() {
    let (error, message) = expect_err(read(&format!("{INCREMENTS}\n{}0.03,0,0,0,0,0,0.098\n", rows(3))));
    assert!(matches!(error, RecordingError::TimeOrder { line: 5, .. }), "{error:?}");
    assert!(message.contains("time 0.03 s repeats the previous row's 0.03 s"), "{message}");
}

#[test]
fn gap_larger_than_tolerated_is_rejected_and_the_tolerance_is_an_option() {
    // 200 regular rows (the nominal step comes from the first 100 steps), then a 0.02 s step.
    let text = format!("{INCREMENTS}\n{}2.02,0,0,0,0,0,0.196\n", rows(200));
    let (error, message) = expect_err(read(&text));
    assert!(matches!(error, RecordingError::TimeStep { line: 202, .. }), "{error:?}");
    assert!(message.contains("gap") && message.contains("2.000x the nominal step 0.01 s"), "{message}");
    assert!(message.contains("up to 1.5x are tolerated") && message.contains("max_gap_factor"), "{message}");
    // A gap inside the first rows is found too: the median is robust to it.
    let (_, message) = expect_err(read(&format!("{INCREMENTS}\n0.01,0,0,0,0,0,0\n0.02,0,0,0,0,0,0\n0.05,0,0,0,0,0,0\n0.06,0,0,0,0,0,0\n0.07,0,0,0,0,0,0\n")));
    assert!(message.contains("line 4") && message.contains("gap"), "{message}");
    // A larger factor lets the step pass, but every interval is the one nominal step, so
    // the late time stamp is then off the clock: refused as jitter, naming the sample.
    let (error, message) = expect_err(read_with(&text, &ReadOptions { max_gap_factor: 2.5, ..ReadOptions::default() }));
    assert!(matches!(error, RecordingError::Jitter { index: 200, .. }), "{error:?}");
    assert!(message.contains("sample 200 (time 2.02 s)") && message.contains("jitter_tolerance"), "{message}");
    // A step far below nominal is an irregularity of the same kind.
    let (_, message) = expect_err(read(&format!("{INCREMENTS}\n{}2.003,0,0,0,0,0,0.098\n", rows(200))));
    assert!(message.contains("line 202") && message.contains("irregular step"), "{message}");
}

#[test]
fn every_interval_is_the_clock_step_and_jitter_beyond_the_tolerance_is_refused() {
    // +-0.5 % jitter: every interval is the one fitted step (the first row's too), not the
    // difference of two time stamps (0.0095 s to 0.01005 s here).
    let text = format!("{INCREMENTS}\n{}0.10005,0,0,0,0,0,0.098\n0.11,0,0,0,0,0,0.098\n0.11995,0,0,0,0,0,0.098\n0.13,0,0,0,0,0,0.098\n", rows(9));
    let recording = read(&text).unwrap();
    let step = recording.samples[0].dt_s;
    assert!(recording.samples.iter().all(|s| s.dt_s == step) && (step - 0.01).abs() < 1e-6, "{:?}", recording.samples.iter().map(|s| s.dt_s).collect::<Vec<_>>());
    assert_eq!(recording.metadata.sample_rate_hz, 1.0 / step);
    let clock = clock_of(&recording, &ReadOptions::default()).unwrap();
    assert!((clock.jitter_max_s - 5e-5).abs() < 2e-5 && clock.jitter_rms_s < clock.jitter_max_s, "{clock}");
    // One time stamp 1.5 ms (15 % of the step) off the clock: refused, naming it.
    let text = format!("{INCREMENTS}\n{}0.1015,0,0,0,0,0,0.098\n0.11,0,0,0,0,0,0.098\n0.12,0,0,0,0,0,0.098\n", rows(9));
    let (error, message) = expect_err(read(&text));
    assert!(matches!(error, RecordingError::Jitter { index: 9, .. }), "{error:?}");
    assert!(message.contains("sample 9 (time 0.1015 s)") && message.contains("beyond the tolerated 10 %"), "{message}");
    // A looser tolerance accepts it, with the fitted step in every interval.
    let loose = read_with(&text, &ReadOptions { jitter_tolerance: 0.2, ..ReadOptions::default() }).unwrap();
    assert!(loose.samples.iter().all(|s| s.dt_s == loose.samples[0].dt_s && (s.dt_s - 0.01).abs() < 1e-4));
}

#[test]
fn empty_file_is_rejected() {
    let (error, message) = expect_err(read(""));
    assert!(matches!(error, RecordingError::Empty { .. }), "{error:?}");
    assert!(message.contains("test.csv") && message.contains("no header line"), "{message}");
    let (_, message) = expect_err(read("# only\n# comments\n\n"));
    assert!(message.contains("no header line"), "{message}");
    let (error, message) = expect_err(read(&format!("# c\n{INCREMENTS}\n\n")));
    assert!(matches!(error, RecordingError::Empty { .. }), "{error:?}");
    assert!(message.contains("no data rows after the header on line 2"), "{message}");
}

#[test]
fn single_row_needs_the_sample_rate() {
    let text = format!("{INCREMENTS}\n{}", rows(1));
    let (error, message) = expect_err(read(&text));
    assert!(matches!(error, RecordingError::TooShort { rows: 1, .. }), "{error:?}");
    assert!(message.contains("give the sample rate"), "{message}");
    let recording = read_with(&text, &ReadOptions { sample_rate_hz: Some(100.0), ..ReadOptions::default() }).unwrap();
    assert_eq!(recording.samples[0].dt_s, 0.01);
}

#[test]
fn given_sample_rate_must_agree_with_the_timestamps() {
    let (error, message) = expect_err(read_with(&format!("{INCREMENTS}\n{}", rows(10)), &ReadOptions { sample_rate_hz: Some(200.0), ..ReadOptions::default() }));
    assert!(matches!(error, RecordingError::TimeStep { .. }), "{error:?}");
    assert!(message.contains("200 Hz") && message.contains("median"), "{message}");
}

#[test]
fn missing_file_is_named() {
    let path = Path::new("/nonexistent/sinscal/recording.csv");
    for result in [read_csv(path, &ReadOptions::default()), read_binary(path), read_recording(path, &ReadOptions::default())] {
        let (error, message) = expect_err(result);
        assert!(matches!(error, RecordingError::Open { .. }), "{error:?}");
        assert!(message.contains("/nonexistent/sinscal/recording.csv") && message.contains("cannot open"), "{message}");
    }
}

#[test]
fn text_that_is_not_utf8_or_a_line_too_long_is_rejected() {
    let mut bytes = format!("{INCREMENTS}\n{}", rows(2)).into_bytes();
    bytes.extend_from_slice(b"0.03,0,0,0,0,0,\xff\n");
    let error = read_csv_from(&bytes[..], "bytes", &ReadOptions::default()).unwrap_err();
    assert!(matches!(error, RecordingError::NotText { line: 4, .. }), "{error:?}");
    let long = format!("{INCREMENTS}\n{}\n", "1".repeat(100_000));
    let error = read(&long).unwrap_err();
    assert!(matches!(error, RecordingError::LineTooLong { line: 2, .. }), "{error:?}");
}

#[test]
fn options_are_checked() {
    for options in [
        ReadOptions { max_gap_factor: 1.0, ..ReadOptions::default() },
        ReadOptions { max_gap_factor: f64::NAN, ..ReadOptions::default() },
        ReadOptions { jitter_tolerance: 0.6, ..ReadOptions::default() },
        ReadOptions { sample_rate_hz: Some(0.0), ..ReadOptions::default() },
        ReadOptions { latitude_deg: Some(91.0), ..ReadOptions::default() },
    ] {
        let error = read_with(&format!("{INCREMENTS}\n{}", rows(3)), &options).unwrap_err();
        assert!(matches!(error, RecordingError::Option { .. }), "{error:?}");
    }
}

#[test]
fn comments_blank_lines_crlf_and_spaces_are_accepted() {
    let text =
        "\u{feff}# exported\r\n\r\n time_s , dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y,dvel_z\r\n0.01, 0,0,0,0,0,0.098\r\n# mid-file note\r\n0.02,0,0,0,0,0, 0.098\r\n";
    let recording = read(text).unwrap();
    assert_eq!(recording.samples.len(), 2);
    assert_eq!(recording.samples[1].seq, 1);
}

// ---------------------------------------------------------------------------------------
// Binary errors
// ---------------------------------------------------------------------------------------

fn binary_bytes(recording: &Recording) -> Vec<u8> {
    let mut bytes = Vec::new();
    write_binary_to(&mut bytes, "memory", recording).unwrap();
    bytes
}

/// Byte offset of the first block: magic 8, version 4, length 4, header, header CRC 4.
fn first_block_offset(bytes: &[u8]) -> usize {
    16 + u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize + 4
}

fn binary_error(bytes: &[u8]) -> (RecordingError, String) {
    let error = read_binary_from(bytes, "file.bin").unwrap_err();
    let message = error.to_string();
    (error, message)
}

#[test]
fn binary_bad_magic_is_rejected() {
    let mut bytes = binary_bytes(&simulated(&config("static.toml"), 10));
    bytes[3] = b'x';
    let (error, message) = binary_error(&bytes);
    assert!(matches!(error, RecordingError::BadMagic { .. }), "{error:?}");
    assert!(message.contains("file.bin: byte 0: not a sinscal binary recording"), "{message}");
    let (error, _) = binary_error(format!("{INCREMENTS}\n").as_bytes());
    assert!(matches!(error, RecordingError::BadMagic { .. }), "{error:?}");
}

#[test]
fn binary_wrong_version_is_rejected() {
    let mut bytes = binary_bytes(&simulated(&config("static.toml"), 10));
    bytes[8..12].copy_from_slice(&7u32.to_le_bytes());
    let (error, message) = binary_error(&bytes);
    assert!(matches!(error, RecordingError::Version { found: 7, supported: BINARY_VERSION, offset: 8, .. }), "{error:?}");
    assert!(message.contains("byte 8") && message.contains("version 7"), "{message}");
}

#[test]
fn binary_truncation_names_the_byte_offset() {
    let bytes = binary_bytes(&simulated(&config("static.toml"), BLOCK_SAMPLES + 10));
    for cut in [bytes.len() - 10, bytes.len() - 1, first_block_offset(&bytes) + 6, 12, 5, 0] {
        let (error, message) = binary_error(&bytes[..cut]);
        match error {
            RecordingError::Truncated { offset, .. } => assert_eq!(offset, cut as u64, "{message}"),
            other => panic!("cut at {cut}: {other:?}"),
        }
        assert!(message.contains(&format!("truncated at byte {cut}")), "{message}");
    }
}

#[test]
fn binary_checksum_mismatch_names_the_block_and_offset() {
    let bytes = binary_bytes(&simulated(&config("static.toml"), 2 * BLOCK_SAMPLES + 5));
    let block_1 = first_block_offset(&bytes) + 8 + BLOCK_SAMPLES * 64;
    let mut corrupt = bytes.clone();
    corrupt[block_1 + 8 + 100] ^= 0x10;
    let (error, message) = binary_error(&corrupt);
    match error {
        RecordingError::Checksum { ref what, offset, .. } => {
            assert_eq!(what, "block 1");
            assert_eq!(offset, block_1 as u64);
        }
        ref other => panic!("{other:?}"),
    }
    assert!(message.contains(&format!("block 1 at byte {block_1}: checksum mismatch")), "{message}");
    let mut corrupt = bytes;
    corrupt[20] ^= 1;
    let (error, message) = binary_error(&corrupt);
    assert!(matches!(error, RecordingError::Checksum { offset: 16, .. }), "{error:?}");
    assert!(message.contains("header at byte 16"), "{message}");
}

#[test]
fn binary_header_that_does_not_decode_is_rejected() {
    let header = [1u8, 2, 3, 4, 5];
    let mut bytes = BINARY_MAGIC.to_vec();
    bytes.extend_from_slice(&1u32.to_le_bytes());
    bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&crc32fast::hash(&header).to_le_bytes());
    bytes.extend_from_slice(&0u32.to_le_bytes());
    let (error, message) = binary_error(&bytes);
    assert!(matches!(error, RecordingError::BinaryHeader { offset: 16, .. }), "{error:?}");
    assert!(message.contains("byte 16: header: cannot decode"), "{message}");
    // An absurd header length is refused before any allocation.
    let mut bytes = BINARY_MAGIC.to_vec();
    bytes.extend_from_slice(&1u32.to_le_bytes());
    bytes.extend_from_slice(&u32::MAX.to_le_bytes());
    let (error, _) = binary_error(&bytes);
    assert!(matches!(error, RecordingError::BinaryHeader { offset: 12, .. }), "{error:?}");
}

#[test]
fn binary_trailing_bytes_and_invalid_recordings_are_rejected() {
    let recording = simulated(&config("static.toml"), 10);
    let mut bytes = binary_bytes(&recording);
    bytes.push(0);
    let (error, message) = binary_error(&bytes);
    assert!(matches!(error, RecordingError::BinaryData { .. }), "{error:?}");
    assert!(message.contains("after the end marker"), "{message}");
    let mut bad = recording.clone();
    bad.samples[4].dvel_m_per_s[1] = f64::NAN;
    let error = write_binary_to(Vec::new(), "memory", &bad).unwrap_err();
    assert!(matches!(error, RecordingError::InvalidRecording { index: 4, .. }), "{error:?}");
    let mut bad = recording;
    bad.samples[6].time_s = bad.samples[5].time_s;
    let error = write_csv_to(Vec::new(), "memory", &bad, CsvForm::Rates).unwrap_err();
    assert!(matches!(error, RecordingError::InvalidRecording { index: 6, .. }), "{error:?}");
}

// ---------------------------------------------------------------------------------------
// Round trips
// ---------------------------------------------------------------------------------------

#[test]
fn csv_increments_round_trip_is_exact() {
    let recording = simulated(&config("realistic.toml"), 6_000);
    let file = TempFile::new("increments.csv");
    write_csv(&file.0, &recording, CsvForm::Increments).unwrap();
    let back = read_csv(&file.0, &ReadOptions::default()).unwrap();
    assert_eq!(back.samples, recording.samples);
    assert_eq!(back.metadata.sample_rate_hz, 100.0);
    assert_eq!(back.metadata.axes, SINSCAL_BODY_AXES);
}

#[test]
fn csv_rates_round_trip_is_within_one_ulp() {
    let recording = simulated(&config("realistic.toml"), 6_000);
    let file = TempFile::new("rates.csv");
    write_csv(&file.0, &recording, CsvForm::Rates).unwrap();
    let back = read_csv(&file.0, &ReadOptions::default()).unwrap();
    assert_eq!(back.samples.len(), recording.samples.len());
    let mut exact = 0;
    for (a, b) in recording.samples.iter().zip(&back.samples) {
        assert_eq!((a.seq, a.time_s, a.dt_s), (b.seq, b.time_s, b.dt_s));
        for (x, y) in a.dtheta_rad.iter().chain(&a.dvel_m_per_s).zip(b.dtheta_rad.iter().chain(&b.dvel_m_per_s)) {
            assert!((x - y).abs() <= x.abs() * f64::EPSILON, "{x:e} vs {y:e}");
            exact += usize::from(x == y);
        }
    }
    eprintln!("rates form: {exact} of {} values bit-identical after (dtheta / dt) * dt, the rest within 1 ulp", 6 * recording.samples.len());
}

#[test]
fn binary_round_trip_is_exact_and_read_recording_picks_the_format() {
    let recording = simulated(&config("swing.toml"), 2 * BLOCK_SAMPLES + 123);
    let file = TempFile::new("round.bin");
    write_binary(&file.0, &recording).unwrap();
    let back = read_binary(&file.0).unwrap();
    assert_eq!(back, recording, "samples and metadata");
    let options = ReadOptions { latitude_deg: Some(40.0), ..ReadOptions::default() };
    let via = read_recording(&file.0, &options).unwrap();
    assert_eq!(via.samples, recording.samples);
    assert_eq!(via.metadata.latitude_deg, Some(40.0), "a given latitude takes precedence");
    let error = read_recording(&file.0, &ReadOptions { gyro_units: Some(GyroUnit::Deg), ..ReadOptions::default() }).unwrap_err();
    assert!(error.to_string().contains("unit options apply to CSV only"), "{error}");
    let error = read_recording(&file.0, &ReadOptions { axes: AxisMap::FRD, ..ReadOptions::default() }).unwrap_err();
    assert!(error.to_string().contains("already in sinscal-body axes"), "{error}");

    let csv = TempFile::new("round.csv");
    write_csv(&csv.0, &recording, CsvForm::Increments).unwrap();
    assert_eq!(read_recording(&csv.0, &ReadOptions::default()).unwrap().samples, recording.samples);
}

/// The site's gravity travels with a recording: in the version 2 binary header and in the
/// CSV's `# gravity_m_s2:` comment, read back from both; a given one takes precedence; a
/// version 1 file (no gravity in its header) still reads, as one that gives none.
#[test]
fn the_site_gravity_round_trips_and_version_1_files_still_read() {
    let mut site = config("static.toml");
    assert_eq!(simulated(&site, 10).metadata.gravity_m_s2, None, "normal gravity says nothing about the site");
    site.site.gravity_m_s2 = Some(9.7965);
    let recording = simulated(&site, 10);
    assert_eq!(recording.metadata.gravity_m_s2, Some(9.7965));
    let bytes = binary_bytes(&recording);
    assert_eq!(read_binary_from(&bytes[..], "v2.bin").unwrap(), recording);
    let mut csv = Vec::new();
    write_csv_to(&mut csv, "memory", &recording, CsvForm::Increments).unwrap();
    let text = String::from_utf8(csv).unwrap();
    assert!(text.contains("# gravity_m_s2: 9.7965\n"), "{text}");
    assert_eq!(read(&text).unwrap().metadata.gravity_m_s2, Some(9.7965));
    let given = ReadOptions { gravity_m_s2: Some(9.8), ..ReadOptions::default() };
    assert_eq!(read_with(&text, &given).unwrap().metadata.gravity_m_s2, Some(9.8), "a given gravity takes precedence");

    // Version 1: the same header without the trailing `Option<f64>` (None: one zero byte).
    let mut v1 = binary_bytes(&simulated(&config("static.toml"), 10));
    let header_end = first_block_offset(&v1) - 4;
    assert_eq!(v1[header_end - 1], 0, "a None gravity encodes as one zero byte");
    v1.remove(header_end - 1);
    let header_length = u32::from_le_bytes(v1[12..16].try_into().unwrap()) - 1;
    v1[8..12].copy_from_slice(&BINARY_VERSION_NO_GRAVITY.to_le_bytes());
    v1[12..16].copy_from_slice(&header_length.to_le_bytes());
    let crc = crc32fast::hash(&v1[16..header_end - 1]);
    v1[header_end - 1..header_end + 3].copy_from_slice(&crc.to_le_bytes());
    let old = read_binary_from(&v1[..], "v1.bin").unwrap();
    assert_eq!((old.metadata.gravity_m_s2, old.samples.len()), (None, 10));
}

/// A gravity comment or header field that is not a surface gravity is an error naming it.
#[test]
fn a_bad_recorded_gravity_is_rejected() {
    for value in ["9.81e3", "abc", "nan"] {
        let (error, message) = expect_err(read(&format!("# gravity_m_s2: {value}\n{INCREMENTS}\n{}", rows(3))));
        assert!(matches!(error, RecordingError::Header { line: 1, .. }), "{error:?}");
        assert!(message.contains("gravity_m_s2") && message.contains(value), "{message}");
    }
    assert_eq!(read(&format!("# gravity_m_s2: not given\n{INCREMENTS}\n{}", rows(3))).unwrap().metadata.gravity_m_s2, None);
    let mut recording = simulated(&config("static.toml"), 10);
    recording.metadata.gravity_m_s2 = Some(98.1);
    let (_, message) = binary_error(&binary_bytes(&recording));
    assert!(message.contains("gravity_m_s2 98.1"), "{message}");
    let error = read_with(INCREMENTS, &ReadOptions { gravity_m_s2: Some(0.0), ..ReadOptions::default() }).unwrap_err();
    assert!(error.to_string().contains("gravity_m_s2"), "{error}");
}

#[test]
fn six_hundred_thousand_rows_read_fast() {
    const ROWS: usize = 600_000;
    let dt = 0.01;
    let samples: Vec<ImuSample> = (0..ROWS)
        .map(|k| {
            let t = (k + 1) as f64 * dt;
            let s = (0.785 * t).sin();
            ImuSample { seq: k as u64, time_s: t, dt_s: dt, dtheta_rad: [2.7e-4 * s, -1.3e-4 * s, 7.3e-7], dvel_m_per_s: [1.2e-3 * s, 3.4e-4, 0.0979 + 1e-6 * s] }
        })
        .collect();
    let recording = Recording {
        metadata: RecordingMetadata {
            sample_rate_hz: 100.0,
            latitude_deg: None,
            height_m: None,
            gravity_m_s2: None,
            axes: SINSCAL_BODY_AXES.into(),
            source: "synthetic".into(),
        },
        samples,
    };
    let csv = TempFile::new("big.csv");
    let bin = TempFile::new("big.bin");
    write_csv(&csv.0, &recording, CsvForm::Increments).unwrap();
    write_binary(&bin.0, &recording).unwrap();
    let start = Instant::now();
    let from_csv = read_csv(&csv.0, &ReadOptions::default()).unwrap();
    let csv_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let from_bin = read_binary(&bin.0).unwrap();
    let bin_s = start.elapsed().as_secs_f64();
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
    eprintln!("read {ROWS} rows: CSV {csv_s:.3} s ({:.1} MB), binary {bin_s:.3} s ({:.1} MB)", size(&csv.0), size(&bin.0));
    assert_eq!(from_csv.samples, recording.samples);
    assert_eq!(from_bin.samples, recording.samples);
}

// ---------------------------------------------------------------------------------------
// Axes and units
// ---------------------------------------------------------------------------------------

#[test]
fn axis_maps_parse_from_presets_and_assignments() {
    assert_eq!("identity".parse::<AxisMap>().unwrap(), AxisMap::IDENTITY);
    assert_eq!("x=+x,y=+y,z=+z".parse::<AxisMap>().unwrap(), AxisMap::IDENTITY);
    assert_eq!("FRD".parse::<AxisMap>().unwrap(), "x=+y, y=x, z=-z".parse().unwrap());
    assert_eq!("flu".parse::<AxisMap>().unwrap(), "x=-y,y=+x,z=+z".parse().unwrap());
    assert_eq!("z=-z,x=+y,y=+x".parse::<AxisMap>().unwrap(), AxisMap::FRD, "any order");
    assert_eq!(AxisMap::FRD.to_string(), "x=+y,y=+x,z=-z");
    assert_eq!(AxisMap::FLU.to_string().parse::<AxisMap>().unwrap(), AxisMap::FLU);
    for (text, reason) in [
        ("x=+y,y=+y,z=+z", "source axis y used twice: not a permutation"),
        ("x=+x,y=+y,z=-z", "reflection"),
        ("x=+y,y=+x,z=+z", "reflection"),
        ("x=+x,y=+y", "2 assignment(s)"),
        ("x=+x,x=+y,z=+z", "axis x assigned twice"),
        ("x=+w,y=+y,z=+z", "`x=+w` is not"),
        ("north-east-down", "expected a preset"),
    ] {
        let message = text.parse::<AxisMap>().unwrap_err().to_string();
        assert!(message.starts_with("axes `") && message.contains(reason), "{text}: {message}");
    }
}

#[test]
fn units_parse_and_reject_nonsense() {
    assert_eq!("deg/h".parse::<GyroUnit>().unwrap(), GyroUnit::DegPerH);
    assert_eq!("pulses:0.466".parse::<GyroUnit>().unwrap(), GyroUnit::Pulses { arcsec_per_pulse: 0.466 });
    assert_eq!("m/s^2".parse::<AccelUnit>().unwrap(), AccelUnit::MPerS2);
    assert_eq!("G".parse::<AccelUnit>().unwrap(), AccelUnit::G);
    assert_eq!("pulses:1e-4".parse::<AccelUnit>().unwrap(), AccelUnit::Pulses { m_per_s_per_pulse: 1e-4 });
    for text in ["furlongs", "pulses:-1", "pulses:abc", "pulses:inf", ""] {
        assert!(text.parse::<GyroUnit>().is_err(), "{text}");
        assert!(text.parse::<AccelUnit>().is_err(), "{text}");
    }
    for unit in ["rad/s", "deg/s", "deg/h", "rad", "deg", "pulses:0.5"] {
        assert_eq!(unit.parse::<GyroUnit>().unwrap().to_string(), unit);
    }
    // Units must match the header's form.
    let options = ReadOptions { gyro_units: Some(GyroUnit::Rad), ..ReadOptions::default() };
    let message = read_with(&format!("{RATES}\n0.01,0,0,0,0,0,9.8\n"), &options).unwrap_err().to_string();
    assert!(message.contains("line 1") && message.contains("gyro units `rad` are for the increments form, but the header is the rates form"), "{message}");
}

#[test]
fn rate_units_convert_to_si_increments() {
    let options = ReadOptions { gyro_units: Some(GyroUnit::DegPerS), accel_units: Some(AccelUnit::G), ..ReadOptions::default() };
    let recording = read_with(&format!("{RATES}\n0.01,10,0,-1,0,0,1\n0.02,10,0,-1,0,0.5,1\n"), &options).unwrap();
    let s = recording.samples[1];
    assert_eq!(s.dt_s, 0.01);
    assert_eq!(s.dtheta_rad, [10.0 * DEG * 0.01, 0.0, -DEG * 0.01]);
    assert_eq!(s.dvel_m_per_s, [0.0, 0.5 * STANDARD_GRAVITY_M_PER_S2 * 0.01, STANDARD_GRAVITY_M_PER_S2 * 0.01]);
    let options = ReadOptions { gyro_units: Some(GyroUnit::DegPerH), ..ReadOptions::default() };
    let recording = read_with(&format!("{RATES}\n0.01,15,0,0,0,0,9.8\n0.02,15,0,0,0,0,9.8\n"), &options).unwrap();
    assert_eq!(recording.samples[0].dtheta_rad[0], 15.0 * DEG_PER_H * 0.01);
    assert!(recording.metadata.source.contains("gyro deg/h"), "{}", recording.metadata.source);
}

#[test]
fn pulse_units_convert_to_si_increments() {
    let options = ReadOptions { gyro_units: Some("pulses:0.466".parse().unwrap()), accel_units: Some("pulses:0.0001".parse().unwrap()), ..ReadOptions::default() };
    let recording = read_with(&format!("{INCREMENTS}\n0.01,3,-1,0,2,0,981\n0.02,3,-1,0,2,0,980\n"), &options).unwrap();
    let s = recording.samples[0];
    assert_eq!(s.dtheta_rad, [3.0 * 0.466 * ARCSEC, -0.466 * ARCSEC, 0.0]);
    assert_eq!(s.dvel_m_per_s, [2.0 * 0.0001, 0.0, 981.0 * 0.0001]);
    let options = ReadOptions { gyro_units: Some(GyroUnit::Deg), ..ReadOptions::default() };
    let recording = read_with(&format!("{INCREMENTS}\n0.01,0.1,0,0,0,0,0.098\n0.02,0.1,0,0,0,0,0.098\n"), &options).unwrap();
    assert_eq!(recording.samples[1].dtheta_rad[0], 0.1 * DEG);
}

/// A level, still IMU facing North at latitude L: in FRD (forward = North, right = East,
/// down) the gyros read `W (cos L, 0, -sin L)` and the accelerometers `(0, 0, -g)`; in FLU
/// `W (cos L, 0, sin L)` and `(0, 0, g)`. Mapped, both must give the body frame's
/// `(0, W cos L, W sin L)` and `(0, 0, g)`.
#[test]
fn axis_presets_map_a_still_imu_onto_the_body_frame() {
    let latitude = 34.0 * DEG;
    let (w, g) = (EARTH_RATE_RAD_PER_S, 9.7966);
    let (wn, wu) = (w * latitude.cos(), w * latitude.sin());
    for (preset, gyro, accel) in [("frd", [wn, 0.0, -wu], [0.0, 0.0, -g]), ("flu", [wn, 0.0, wu], [0.0, 0.0, g])] {
        let row = |t: f64| format!("{t},{},{},{},{},{},{}\n", gyro[0], gyro[1], gyro[2], accel[0], accel[1], accel[2]);
        let text = format!("{RATES}\n{}{}", row(0.01), row(0.02));
        let options = ReadOptions { axes: preset.parse().unwrap(), ..ReadOptions::default() };
        let recording = read_with(&text, &options).unwrap();
        let s = recording.samples[1];
        let rate = s.dtheta_rad.map(|v| v / s.dt_s);
        let force = s.dvel_m_per_s.map(|v| v / s.dt_s);
        for (got, want) in rate.iter().zip([0.0, wn, wu]) {
            assert!((got - want).abs() < 1e-18, "{preset}: rate {rate:?}");
        }
        for (got, want) in force.iter().zip([0.0, 0.0, g]) {
            assert!((got - want).abs() < 1e-12, "{preset}: force {force:?}");
        }
        assert_eq!(recording.metadata.axes, SINSCAL_BODY_AXES);
        assert!(recording.metadata.source.contains(&options.axes.to_string()));
    }
}

// ---------------------------------------------------------------------------------------
// From the data: alignment window and noise
// ---------------------------------------------------------------------------------------

#[test]
fn alignment_window_is_found_on_static_and_swing_bases() {
    for name in ["static.toml", "swing.toml", "realistic.toml"] {
        let config = config(name);
        let dwell = config.timeline().unwrap().initial_dwell_s();
        assert_eq!(dwell, 600.0);
        let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
        let window = detect_alignment_window(&samples).unwrap();
        eprintln!("{name}: alignment window {window:.3} s (scheme dwell {dwell} s)");
        assert!(window <= dwell && window > dwell - 1.5, "{name}: {window}");
    }
}

#[test]
fn alignment_window_errors_when_there_is_no_still_start_or_no_rotation() {
    let config = config("swing.toml");
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
    let message = detect_alignment_window(&samples[..5_000]).unwrap_err().to_string();
    assert!(message.contains("50 s long") && message.contains("at least 60 s"), "{message}");
    let message = detect_alignment_window(&samples[..59_000]).unwrap_err().to_string();
    assert!(message.contains("no turntable rotation found"), "{message}");
    // Starting 30 s before the first turn: the still stretch is too short.
    let message = detect_alignment_window(&samples[57_000..]).unwrap_err().to_string();
    assert!(message.contains("still stretch at the start is only") || message.contains("no still stretch"), "{message}");
    // Starting inside the turn: no still start.
    let message = detect_alignment_window(&samples[60_200..]).unwrap_err().to_string();
    assert!(message.contains("no still stretch at the start"), "{message}");
    assert!(detect_alignment_window(&[]).is_err());
}

/// Noise-free data: rounding only on a static base (the simulator's interval bounds
/// `k dt` carry rounding of about 1e-15 s, which shows as 1e-14 m/s steps in `dvel`); on
/// the swing base what the third
/// differences leave of the swing, about 1e-3 of navigation-grade noise (ARW 2.9e-7
/// rad/sqrt(s), VRW 9.8e-5 m/s/sqrt(s)) or less.
#[test]
fn noise_estimate_is_near_zero_without_noise() {
    let samples: Vec<ImuSample> = config("static.toml").simulator().unwrap().take(FIRST_700_S).collect();
    let noise = estimate_noise(&samples, detect_alignment_window(&samples).unwrap()).unwrap();
    eprintln!("noise-free static: ARW {:e} rad/sqrt(s), VRW {:e} m/s/sqrt(s)", noise.arw_rad_per_sqrt_s, noise.vrw_m_per_s_per_sqrt_s);
    assert!(noise.arw_rad_per_sqrt_s < 1e-12 && noise.vrw_m_per_s_per_sqrt_s < 1e-10, "{noise:?}");
    let samples: Vec<ImuSample> = config("swing.toml").simulator().unwrap().take(FIRST_700_S).collect();
    let window = detect_alignment_window(&samples).unwrap();
    let noise = estimate_noise(&samples, window).unwrap();
    eprintln!("noise-free swing: ARW {:e} rad/sqrt(s), VRW {:e} m/s/sqrt(s)", noise.arw_rad_per_sqrt_s, noise.vrw_m_per_s_per_sqrt_s);
    assert!(noise.arw_rad_per_sqrt_s < 1e-3 * 2.9e-7 && noise.vrw_m_per_s_per_sqrt_s < 1e-3 * 9.8e-5, "{noise:?}");
    let floored = noise.floored(1e-4 * DEG_PER_SQRT_H, MICRO_G_PER_SQRT_HZ);
    assert_eq!(floored.arw_rad_per_sqrt_s, 1e-4 * DEG_PER_SQRT_H);
    assert_eq!(floored.vrw_m_per_s_per_sqrt_s, MICRO_G_PER_SQRT_HZ);
    assert!(estimate_noise(&samples[..50], 10.0).is_err());
    assert!(estimate_noise(&samples, f64::NAN).is_err());
}

/// The realistic profile: ARW 0.001 deg/sqrt(h), VRW 10 ug/sqrt(Hz), gyro pulses of
/// 0.466 arcsec, on the swing base. The VRW comes out within 10 % of truth; the pulse
/// weight is detected exactly, and since it dominates the gyro differences (the raw figure
/// would be `sqrt(N^2 + 3.5 q^2 / (12 dt))`, 42 x the ARW) the ARW is reported as not
/// separable rather than guessed; with the quantization switched off, the ARW itself comes
/// out within 10 %.
#[test]
fn noise_estimate_matches_the_realistic_profile() {
    let true_arw = 0.001 * std::f64::consts::PI / 180.0 / 60.0;
    let true_vrw = 10.0 * 9.80665e-6;
    let dt = 0.01;
    let mut config = config("realistic.toml");
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
    let window = detect_alignment_window(&samples).unwrap();
    let noise = estimate_noise(&samples, window).unwrap();
    let q = 0.466 * ARCSEC;
    let arw_with_pulses = (true_arw * true_arw + 3.5 * q * q / (12.0 * dt)).sqrt();
    eprintln!(
        "realistic: window {window:.2} s; VRW {:.4e} (true {true_vrw:.4e}); ARW {:.4e} (true {true_arw:.4e}, with 0.466\" pulses predicted {arw_with_pulses:.4e}) [{}]",
        noise.vrw_m_per_s_per_sqrt_s, noise.arw_rad_per_sqrt_s, noise.method
    );
    assert!((noise.vrw_m_per_s_per_sqrt_s / true_vrw - 1.0).abs() < 0.1, "{noise:?}");
    for axis in noise.vrw_axes_m_per_s_per_sqrt_s {
        assert!((axis / true_vrw - 1.0).abs() < 0.1, "{noise:?}");
    }
    assert!(arw_with_pulses > 40.0 * true_arw);
    for quantum in noise.gyro_quantum_rad {
        let quantum = quantum.expect("the pulse weight is detected on every gyro");
        assert!((quantum / q - 1.0).abs() < 1e-9, "{noise:?}");
    }
    assert!(!noise.arw_separable, "{noise:?}");

    config.noise.gyro_quantum_arcsec = 0.0;
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
    let noise = estimate_noise(&samples, window).unwrap();
    eprintln!("realistic without pulses: ARW {:.4e} (true {true_arw:.4e})", noise.arw_rad_per_sqrt_s);
    assert_eq!(noise.gyro_quantum_rad, [None; 3]);
    assert!(noise.arw_separable);
    assert!((noise.arw_rad_per_sqrt_s / true_arw - 1.0).abs() < 0.1, "{noise:?}");
    for axis in noise.arw_axes_rad_per_sqrt_s {
        assert!((axis / true_arw - 1.0).abs() < 0.1, "{noise:?}");
    }
}

// ---------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------

/// Tokens that make near-valid CSV: numbers, edge cases, header words, separators.
fn csv_token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0.01".to_string()),
        Just("0.02".to_string()),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("1e400".to_string()),
        Just("1e-320".to_string()),
        Just("".to_string()),
        Just("-0".to_string()),
        Just("#".to_string()),
        Just("\n".to_string()),
        Just("\r\n".to_string()),
        Just(",".to_string()),
        Just(INCREMENTS.to_string()),
        Just(RATES.to_string()),
        Just("time_s".to_string()),
        Just("gyro_x".to_string()),
        any::<f64>().prop_map(|v| v.to_string()),
        (1u32..100).prop_map(|k| format!("{}", k as f64 * 0.01)),
        "[ -~]{0,12}",
    ]
}

fn arbitrary_options() -> impl Strategy<Value = ReadOptions> {
    (prop::option::of(prop_oneof![Just(100.0), Just(1e-3), Just(1e6)]), 1.01f64..10.0, prop_oneof![Just("identity"), Just("frd"), Just("flu")]).prop_map(
        |(rate, gap, axes)| ReadOptions {
            sample_rate_hz: rate,
            max_gap_factor: gap,
            jitter_tolerance: 0.0,
            axes: axes.parse().unwrap_or_default(),
            ..ReadOptions::default()
        },
    )
}

/// A valid recording: `n` samples at a common rate from `t0`, random increments.
fn arbitrary_recording() -> impl Strategy<Value = Recording> {
    (
        prop_oneof![Just(50.0), Just(100.0), Just(125.0), Just(200.0), Just(256.0), Just(400.0), Just(1000.0), Just(2000.0)],
        0.0f64..1e6,
        prop::collection::vec(prop::array::uniform6(-1.0f64..1.0), 2..300),
        prop::option::of(-89.0f64..89.0),
    )
        .prop_map(|(rate, t0, values, latitude)| {
            let dt = 1.0 / rate;
            let samples = values
                .iter()
                .enumerate()
                .map(|(k, v)| ImuSample {
                    seq: k as u64,
                    time_s: t0 + (k + 1) as f64 * dt,
                    dt_s: dt,
                    dtheta_rad: [v[0] * 1e-3, v[1] * 1e-6, v[2] * 1e-9],
                    dvel_m_per_s: [v[3] * 1e-1, v[4] * 1e-4, v[5] * 1e-7],
                })
                .collect();
            Recording {
                metadata: RecordingMetadata {
                    sample_rate_hz: rate,
                    latitude_deg: latitude,
                    height_m: Some(12.5),
                    gravity_m_s2: None,
                    axes: SINSCAL_BODY_AXES.into(),
                    source: "proptest\nline".into(),
                },
                samples,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn readers_never_panic_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..2000)) {
        let _ = read_csv_from(&bytes[..], "fuzz", &ReadOptions::default());
        let _ = read_binary_from(&bytes[..], "fuzz");
        let mut with_magic = BINARY_MAGIC.to_vec();
        with_magic.extend_from_slice(&bytes);
        let _ = read_binary_from(&with_magic[..], "fuzz");
    }

    #[test]
    fn csv_reader_never_panics_on_near_valid_text(tokens in prop::collection::vec(csv_token(), 0..80), options in arbitrary_options()) {
        let text: String = tokens.concat();
        let _ = read_csv_from(text.as_bytes(), "fuzz", &options);
        let with_header = format!("{INCREMENTS}\n{}", tokens.join(","));
        let _ = read_csv_from(with_header.as_bytes(), "fuzz", &options);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn valid_recordings_round_trip(recording in arbitrary_recording()) {
        let mut bytes = Vec::new();
        write_binary_to(&mut bytes, "memory", &recording).unwrap();
        let back = read_binary_from(&bytes[..], "memory").unwrap();
        prop_assert_eq!(&back, &recording);

        let mut text = Vec::new();
        write_csv_to(&mut text, "memory", &recording, CsvForm::Increments).unwrap();
        let back = read_csv_from(&text[..], "memory", &ReadOptions::default()).unwrap();
        prop_assert_eq!(&back.samples, &recording.samples);
        prop_assert_eq!(back.metadata.sample_rate_hz, recording.metadata.sample_rate_hz);

        let mut text = Vec::new();
        write_csv_to(&mut text, "memory", &recording, CsvForm::Rates).unwrap();
        let back = read_csv_from(&text[..], "memory", &ReadOptions::default()).unwrap();
        prop_assert_eq!(back.samples.len(), recording.samples.len());
        for (a, b) in recording.samples.iter().zip(&back.samples) {
            prop_assert_eq!((a.time_s, a.dt_s), (b.time_s, b.dt_s));
            for (x, y) in a.dtheta_rad.iter().chain(&a.dvel_m_per_s).zip(b.dtheta_rad.iter().chain(&b.dvel_m_per_s)) {
                prop_assert!((x - y).abs() <= x.abs() * f64::EPSILON, "{:e} vs {:e}", x, y);
            }
        }
    }

    #[test]
    fn any_single_byte_corruption_of_a_binary_recording_is_detected(recording in arbitrary_recording(), position in any::<prop::sample::Index>(), flip in 1u8..=255) {
        let mut bytes = Vec::new();
        write_binary_to(&mut bytes, "memory", &recording).unwrap();
        let at = position.index(bytes.len());
        bytes[at] ^= flip;
        prop_assert!(read_binary_from(&bytes[..], "memory").is_err(), "corruption at byte {} of {} not detected", at, bytes.len());
    }
}

#[test]
fn what_the_csv_reader_accepts_the_writers_accept() {
    // At the rate limit exactly, and timestamps a nanosecond apart (2e9 Hz: refused).
    let text = format!("{RATES}\n0.01,{MAX_RATE_RAD_PER_S},0,0,0,0,1000\n0.02,-1000,0,0,0,0,-1000\n");
    let recording = read(&text).unwrap();
    write_binary_to(Vec::new(), "memory", &recording).unwrap();
    write_csv_to(Vec::new(), "memory", &recording, CsvForm::Rates).unwrap();
    let (error, message) = expect_err(read(&format!("{INCREMENTS}\n1e-9,0,0,0,0,0,0\n2e-9,0,0,0,0,0,0\n")));
    assert!(matches!(error, RecordingError::TimeStep { line: 2, .. }), "{error:?}");
    assert!(message.contains("at most 1000000 Hz"), "{message}");
}

/// Noise-free data, whose increments repeat to rounding on a static base, are not taken
/// for pulse data.
#[test]
fn rounding_is_not_a_pulse_weight() {
    let samples: Vec<ImuSample> = config("static.toml").simulator().unwrap().take(FIRST_700_S).collect();
    let noise = estimate_noise(&samples, 590.0).unwrap();
    assert_eq!(noise.gyro_quantum_rad, [None; 3], "{noise:?}");
    assert!(noise.arw_separable);
    assert_eq!(sinscal::recording::detect_quantum([3.0, 6.0, 9.0, 3.0, 6.0, 0.0, -3.0].into_iter().cycle().take(1000)), Some(3.0));
}

// ---------------------------------------------------------------------------------------
// Time stamps of real loggers, units, site comments, file order (issue 8)
// ---------------------------------------------------------------------------------------

/// A uniform value in [-1, 1) for sample `k` (a low-discrepancy sequence: deterministic).
fn uniform(k: usize) -> f64 {
    2.0 * ((k as f64 * 0.618_033_988_749_895 + 0.5).fract()) - 1.0
}

/// `recording` with +-`amplitude_s` uniform jitter on every time stamp.
fn jittered(recording: &Recording, amplitude_s: f64) -> Recording {
    let mut jittered = recording.clone();
    for (k, s) in jittered.samples.iter_mut().enumerate() {
        s.time_s += amplitude_s * uniform(k);
    }
    jittered
}

fn csv_text(recording: &Recording, form: CsvForm) -> String {
    let mut text = Vec::new();
    write_csv_to(&mut text, "memory", recording, form).unwrap();
    String::from_utf8(text).unwrap()
}

#[test]
fn jittered_time_stamps_give_the_clock_of_the_whole_file() {
    let clean = simulated(&config("static.toml"), 60_000);
    for form in [CsvForm::Increments, CsvForm::Rates] {
        let recording = read(&csv_text(&jittered(&clean, 50e-6), form)).unwrap();
        // The step of the whole file, exactly 0.01 s; the median of the first 100 steps is not.
        assert_eq!(recording.metadata.sample_rate_hz, 100.0, "{form}");
        assert!(recording.samples.iter().all(|s| s.dt_s == 0.01), "{form}");
        let first: Vec<f64> = recording.samples.windows(2).take(100).map(|w| w[1].time_s - w[0].time_s).collect();
        let mut sorted = first.clone();
        sorted.sort_by(f64::total_cmp);
        assert!((sorted[50] - 0.01).abs() > 1e-7, "the first steps' median would be biased: {}", sorted[50]);
        for (got, want) in recording.samples.iter().zip(&clean.samples) {
            for (g, w) in got.dvel_m_per_s.iter().chain(&got.dtheta_rad).zip(want.dvel_m_per_s.iter().chain(&want.dtheta_rad)) {
                assert!((g - w).abs() <= 2.0 * w.abs() * f64::EPSILON, "{form}: the increments are the clean ones");
            }
        }
        let clock = clock_of(&recording, &ReadOptions::default()).unwrap();
        assert!(clock.jitter_max_s > 4.9e-5 && clock.jitter_max_s < 5.1e-5, "{clock}");
        assert!((clock.jitter_rms_s - 5e-5 / 3f64.sqrt()).abs() < 1e-6, "{clock}");
    }
    // Beyond the tolerance (+-2 ms, 20 % of the step): refused, naming the worst sample.
    let (error, message) = expect_err(read(&csv_text(&jittered(&clean, 2e-3), CsvForm::Increments)));
    assert!(matches!(error, RecordingError::Jitter { .. }), "{error:?}");
    assert!(message.contains("jitter by up to 2.00") && message.contains("beyond the tolerated 10 %"), "{message}");
    // A given rate is used as the step, and the time stamps must follow it.
    let text = csv_text(&jittered(&clean, 50e-6), CsvForm::Increments);
    let given = read_with(&text, &ReadOptions { sample_rate_hz: Some(100.0), ..ReadOptions::default() }).unwrap();
    assert!(given.samples.iter().all(|s| s.dt_s == 0.01));
    let (error, message) = expect_err(read_with(&text, &ReadOptions { sample_rate_hz: Some(100.01), ..ReadOptions::default() }));
    assert!(matches!(error, RecordingError::Jitter { .. }) && message.contains("given sample rate 100.01 Hz"), "{message}");
}

#[test]
fn binary_time_stamps_are_checked_as_strictly_as_csv() {
    let recording = simulated(&config("static.toml"), 1_000);
    // One missing sample: a gap, naming the sample and its byte offset.
    let mut missing = recording.clone();
    missing.samples.remove(500);
    let bytes = binary_bytes(&missing);
    let (error, message) = binary_error(&bytes);
    let offset = (first_block_offset(&bytes) + 8 + 500 * 64) as u64;
    assert!(matches!(error, RecordingError::BinaryData { offset: o, .. } if o == offset), "{error:?}");
    assert!(message.contains("sample 500") && message.contains("gap"), "{message}");
    // A header rate that disagrees with the samples' intervals.
    let mut header = recording.clone();
    header.metadata.sample_rate_hz = 200.0;
    let (_, message) = binary_error(&binary_bytes(&header));
    assert!(message.contains("sample 0") && message.contains("disagrees with the header sample rate 200 Hz"), "{message}");
    // ... or with the time stamps (intervals rewritten to match the header's rate).
    let mut drift = recording.clone();
    drift.metadata.sample_rate_hz = 100.5;
    for s in &mut drift.samples {
        s.dt_s = 1.0 / 100.5;
    }
    let (error, message) = binary_error(&binary_bytes(&drift));
    assert!(matches!(error, RecordingError::Jitter { .. }) && message.contains("header sample rate 100.5 Hz"), "{message}");
    // An axes label that is neither the body frame nor a map.
    let mut axes = recording.clone();
    axes.metadata.axes = "sideways".into();
    let (error, message) = binary_error(&binary_bytes(&axes));
    assert!(matches!(error, RecordingError::BinaryHeader { .. }) && message.contains("axes `sideways`"), "{message}");
    // A label that is a map is applied on reading.
    let mut frd = recording.clone();
    frd.metadata.axes = "frd".into();
    let file = TempFile::new("frd.bin");
    write_binary(&file.0, &frd).unwrap();
    let back = read_recording(&file.0, &ReadOptions::default()).unwrap();
    assert_eq!(back.metadata.axes, SINSCAL_BODY_AXES);
    assert_eq!(back.samples[3].dvel_m_per_s, AxisMap::FRD.apply(recording.samples[3].dvel_m_per_s));
}

#[test]
fn units_are_checked_against_gravity_and_the_earth_rate_in_the_still_stretch() {
    let recording = simulated(&config("static.toml"), 10_000);
    let gravity = config("static.toml").earth().gravity_m_per_s2;
    let levels = check_units(&recording.samples, 60.0, Some(gravity), None, None).unwrap();
    assert!((levels.specific_force_m_per_s2 / gravity - 1.0).abs() < 1e-3 && (levels.rate_rad_per_s / EARTH_RATE_RAD_PER_S - 1.0).abs() < 0.05, "{levels:?}");
    check_units(&recording.samples, 60.0, None, None, None).unwrap();
    // Written in g and deg/s, read with the wrong units.
    let text = csv_text(&recording, CsvForm::Rates);
    let scaled = |column: usize, factor: f64| -> String {
        text.lines()
            .map(|line| match line.starts_with('#') || line.starts_with("time_s") {
                true => format!("{line}\n"),
                false => {
                    let mut fields: Vec<String> = line.split(',').map(String::from).collect();
                    for field in &mut fields[column..column + 3] {
                        *field = format!("{:e}", field.parse::<f64>().unwrap() * factor);
                    }
                    fields.join(",") + "\n"
                }
            })
            .collect()
    };
    let in_g = read(&scaled(4, 1.0 / STANDARD_GRAVITY_M_PER_S2)).unwrap();
    let message = check_units(&in_g.samples, 60.0, Some(gravity), None, None).unwrap_err().to_string();
    assert!(message.contains("specific force") && message.contains("`g` read as `SI") && message.contains("--accel-units g"), "{message}");
    let given_g = read_with(&scaled(4, 1.0 / STANDARD_GRAVITY_M_PER_S2), &ReadOptions { accel_units: Some(AccelUnit::G), ..ReadOptions::default() }).unwrap();
    check_units(&given_g.samples, 60.0, Some(gravity), None, Some(AccelUnit::G)).unwrap();
    let read_as_g = read_with(&text, &ReadOptions { accel_units: Some(AccelUnit::G), ..ReadOptions::default() }).unwrap();
    let message = check_units(&read_as_g.samples, 60.0, Some(gravity), None, Some(AccelUnit::G)).unwrap_err().to_string();
    assert!(message.contains("`m/s2` read as `g`") && message.contains("--accel-units m/s2"), "{message}");
    let in_deg = read(&scaled(1, 1.0 / DEG)).unwrap();
    let message = check_units(&in_deg.samples, 60.0, Some(gravity), Some(GyroUnit::RadPerS), None).unwrap_err().to_string();
    assert!(message.contains("angular rate") && message.contains("`deg/s` read as `rad/s`") && message.contains("--gyro-units deg/s"), "{message}");
}

#[test]
fn a_csv_written_by_the_simulator_says_its_site() {
    let recording = simulated(&config("static.toml"), 100);
    let back = read(&csv_text(&recording, CsvForm::Increments)).unwrap();
    assert_eq!((back.metadata.latitude_deg, back.metadata.height_m), (Some(34.0), Some(400.0)));
    let given = read_with(&csv_text(&recording, CsvForm::Increments), &ReadOptions { latitude_deg: Some(10.0), ..ReadOptions::default() }).unwrap();
    assert_eq!(given.metadata.latitude_deg, Some(10.0), "the option overrides the comment");
    let (error, message) = expect_err(read(&format!("# latitude_deg: 95\n{INCREMENTS}\n{}", rows(3))));
    assert!(matches!(error, RecordingError::Header { line: 1, .. }) && message.contains("latitude_deg"), "{message}");
}

#[test]
fn the_first_error_in_file_order_is_reported_with_numbers_as_written() {
    // An out-of-range value on line 4, then a time step back on line 5.
    let (error, message) = expect_err(read(&format!("{RATES}\n0.01,0,0,0,0,0,9.8\n0.02,0,0,0,0,0,9.8\n0.03,1e300,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n")));
    assert!(matches!(error, RecordingError::OutOfRange { line: 4, .. }), "{error:?}");
    assert!(message.contains("`1e300`") && message.len() < 300, "{message}");
    // A gap on line 4 among the first rows, a non-number on line 8.
    let (error, _) = expect_err(read(&format!(
        "{INCREMENTS}\n0.01,0,0,0,0,0,0\n0.02,0,0,0,0,0,0\n0.05,0,0,0,0,0,0\n0.06,0,0,0,0,0,0\n0.07,0,0,0,0,0,0\n0.08,0,0,0,0,0,0\n0.09,0,x,0,0,0,0\n"
    )));
    assert!(matches!(error, RecordingError::TimeStep { line: 4, .. }), "{error:?}");
    let (_, message) = expect_err(read(&format!("{INCREMENTS}\n{}1e300,0,0,0,0,0,0\n1e299,0,0,0,0,0,0\n", rows(2))));
    assert!(message.contains("time 1e299 s goes backwards from the previous row's 1e300 s"), "{message}");
}
