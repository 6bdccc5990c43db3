//! Recordings as loggers write them: cut files, gzip, raw counts, time units, files without a
//! time column, the MPU6050 logger's format.

mod recording_common;

use std::io::Write;

use recording_common::*;
use sinscal::recording::RecordingReader;

/// A simulated recording written as CSV (increments form), as bytes.
fn csv_bytes(count: usize, form: CsvForm) -> (Recording, Vec<u8>) {
    let recording = simulated(&config("short.toml"), count);
    let mut bytes = Vec::new();
    write_csv_to(&mut bytes, "memory", &recording, form).unwrap();
    (recording, bytes)
}

#[test]
fn a_file_cut_inside_its_last_row_is_refused_naming_the_line() {
    let (_, bytes) = csv_bytes(300, CsvForm::Rates);
    let text = std::str::from_utf8(&bytes).unwrap();
    let last_line = text.lines().count() as u64;
    let last_start = text[..text.len() - 1].rfind('\n').unwrap() + 1;
    // Every cut inside the last row (as `head -c N` makes): refused, whether or not the
    // cut row still parses as numbers (`...e-2` cut to `...e` does not, `...e-2` cut after
    // a digit of the mantissa does).
    for cut in last_start + 1..bytes.len() - 1 {
        let (error, message) = expect_err(read_csv_from(&bytes[..cut], "cut.csv", &ReadOptions::default()));
        assert!(message.contains("cut.csv") && message.contains(&format!("line {last_line}")), "cut at {cut}: {message}");
        if bytes[..cut].ends_with(b",") || !text[last_start..cut].contains(',') {
            continue; // a row with an empty or missing field: a field-count or number error
        }
        let parses = text[last_start..cut].split(',').all(|f| f.trim().parse::<f64>().is_ok());
        if parses && text[last_start..cut].split(',').count() == 7 {
            assert!(matches!(error, RecordingError::UnterminatedRow { .. }), "cut at {cut}: {error:?}");
            assert!(message.contains("no line ending") && message.contains("cut short"), "{message}");
        }
    }
    // A whole file without its final newline is refused the same way (the row cannot be
    // told from a cut one); a cut at a line end is a shorter, whole recording.
    let (error, _) = expect_err(read_csv_from(&bytes[..bytes.len() - 1], "cut.csv", &ReadOptions::default()));
    assert!(matches!(error, RecordingError::UnterminatedRow { line, .. } if line == last_line), "{error:?}");
    assert_eq!(read_csv_from(&bytes[..last_start], "cut.csv", &ReadOptions::default()).unwrap().samples.len(), 299);
    // A trailing comment without a newline after a whole last row is not a cut row.
    let mut commented = bytes.clone();
    commented.extend_from_slice(b"# end");
    assert_eq!(read_csv_from(&commented[..], "c.csv", &ReadOptions::default()).unwrap().samples.len(), 300);
}

#[test]
fn gzip_recordings_are_read_as_the_plain_file_and_a_gzip_binary_is_refused_by_name() {
    let (_, bytes) = csv_bytes(500, CsvForm::Increments);
    let plain = TempFile::new("plain.csv");
    std::fs::write(&plain.0, &bytes).unwrap();
    let gzip = TempFile::new("data.csv.gz");
    let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    encoder.write_all(&bytes).unwrap();
    std::fs::write(&gzip.0, encoder.finish().unwrap()).unwrap();
    let expected = read_recording(&plain.0, &ReadOptions::default()).unwrap();
    assert_eq!(read_recording(&gzip.0, &ReadOptions::default()).unwrap().samples, expected.samples);
    assert_eq!(read_csv(&gzip.0, &ReadOptions::default()).unwrap().samples, expected.samples);
    // The streaming reader opens it twice (check, then samples) and again on rewind.
    let mut reader = RecordingReader::open(&gzip.0, &ReadOptions::default()).unwrap();
    assert_eq!(reader.by_ref().count(), 500);
    reader.rewind().unwrap();
    assert_eq!(reader.map(Result::unwrap).collect::<Vec<_>>(), expected.samples);

    let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    encoder.write_all(&binary_bytes(&expected)).unwrap();
    let gzip_binary = TempFile::new("data.bin.gz");
    std::fs::write(&gzip_binary.0, encoder.finish().unwrap()).unwrap();
    let message = read_recording(&gzip_binary.0, &ReadOptions::default()).unwrap_err().to_string();
    assert!(message.contains("data.bin.gz") && message.contains("gzip-compressed binary"), "{message}");
    // A corrupt gzip stream is an error naming the file, not a panic or a short recording.
    let mut corrupt = std::fs::read(&gzip.0).unwrap();
    let middle = corrupt.len() / 2;
    corrupt.truncate(middle);
    std::fs::write(&gzip.0, corrupt).unwrap();
    let message = read_recording(&gzip.0, &ReadOptions::default()).unwrap_err().to_string();
    assert!(message.contains("data.csv.gz"), "{message}");
}

/// `n` rows `ax,ay,az,gx,gy,gz` of an MPU6050 still with its z axis up: offsets (100, -50, 200)
/// and (-447, 156, -86) counts, the datasheet's 16384 counts/g and 131 counts/(deg/s).
fn mpu6050_text(n: usize) -> String {
    let mut text = String::from("Fs,100\nLogging Type,0\nInitialization time,36.5\nWaiting time,3\nax,ay,az,gx,gy,gz\n");
    for k in 0..n {
        let wobble = (k % 3) as i32 - 1;
        text.push_str(&format!("{},{},{},{},{},{}\n", 100 + wobble, -50, 200 + 16384, -447 + wobble, 156, -86));
    }
    text
}

#[test]
fn raw_counts_take_an_offset_and_a_scale_per_axis_or_one_for_all() {
    let gyro: GyroUnit = "counts:-447,156,-86:131:deg/s".parse().unwrap();
    let accel: AccelUnit = "counts:100,-50,200:16384:g".parse().unwrap();
    assert_eq!(gyro.to_string(), "counts:-447,156,-86:131:deg/s");
    assert_eq!(accel.to_string(), "counts:100,-50,200:16384:g");
    let text = "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0.01,-316,156,-86,100,-50,16584\n0.02,-316,156,-86,100,-50,16584\n";
    let recording = read_with(text, &ReadOptions { gyro_units: Some(gyro), accel_units: Some(accel), ..ReadOptions::default() }).unwrap();
    let sample = recording.samples[1];
    // (-316 - -447) / 131 = 1 deg/s about x, over 0.01 s; (16584 - 200) / 16384 = 1 g along z.
    assert!((sample.dtheta_rad[0] - DEG * 0.01).abs() < 1e-15, "{:?}", sample.dtheta_rad);
    assert_eq!(sample.dtheta_rad[1], 0.0);
    assert!((sample.dvel_m_per_s[2] - STANDARD_GRAVITY_M_PER_S2 * 0.01).abs() < 1e-14, "{:?}", sample.dvel_m_per_s);
    assert!(recording.metadata.source.contains("counts:-447,156,-86:131:deg/s"), "{}", recording.metadata.source);
    for (text, expected) in [
        ("counts:1,2:131:deg/s", "OFFSET `1,2`"),
        ("counts:0:0:deg/s", "COUNTS_PER_UNIT `0`"),
        ("counts:0:131:furlongs", "unknown UNIT `furlongs`"),
        ("counts:0:131", "expected counts:OFFSET:COUNTS_PER_UNIT:UNIT"),
    ] {
        let message = text.parse::<GyroUnit>().unwrap_err().to_string();
        assert!(message.contains(expected) && message.contains("gyro units"), "{text}: {message}");
    }
    // Counts are a rates-form unit: refused on an increments header.
    let options = ReadOptions { gyro_units: Some(gyro), ..ReadOptions::default() };
    let (_, message) = expect_err(read_with(&format!("{INCREMENTS}\n{}", rows(3)), &options));
    assert!(message.contains("are for the rates form"), "{message}");
}

#[test]
fn time_stamps_in_ms_us_ns_are_read_by_header_or_option_and_ms_that_look_like_seconds_are_named() {
    let body = |scale: f64| (1..=300).map(|k| format!("{},0,0,0,0,0,9.8\n", k as f64 * 0.01 * scale)).collect::<String>();
    let columns = "gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z";
    for (column, scale) in [("time_s", 1.0), ("time_ms", 1e3), ("time_us", 1e6), ("time_ns", 1e9)] {
        let recording = read(&format!("{column},{columns}\n{}", body(scale))).unwrap();
        assert_eq!(recording.metadata.sample_rate_hz, 100.0, "{column}");
        assert!((recording.samples[299].time_s - 3.0).abs() < 1e-12, "{column}: {}", recording.samples[299].time_s);
    }
    // Milliseconds under a `time_s` header: named, with how to declare them.
    let ms_as_s = format!("time_s,{columns}\n{}", body(1e3));
    let (error, message) = expect_err(read(&ms_as_s));
    assert!(matches!(error, RecordingError::Header { line: 1, .. }), "{error:?}");
    assert!(message.contains("look like milliseconds (100 Hz)") && message.contains("`time_ms`") && message.contains("--time-units ms"), "{message}");
    let recording = read_with(&ms_as_s, &ReadOptions { time_units: Some("ms".parse().unwrap()), ..ReadOptions::default() }).unwrap();
    assert_eq!(recording.metadata.sample_rate_hz, 100.0);
    // A stated unit is honoured, even when the stamps step slowly.
    let slow = read_with(&ms_as_s, &ReadOptions { time_units: Some("s".parse().unwrap()), ..ReadOptions::default() }).unwrap();
    assert_eq!(slow.metadata.sample_rate_hz, 0.1);
    assert!("minutes".parse::<sinscal::recording::TimeUnit>().unwrap_err().to_string().contains("expected s, ms, us or ns"));
}

#[test]
fn a_file_without_a_time_column_needs_a_stated_rate() {
    let text = format!("gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n{}", "0,0,0,0,0,9.8\n".repeat(50));
    let (error, message) = expect_err(read(&text));
    assert!(matches!(error, RecordingError::Header { line: 1, .. }), "{error:?}");
    assert!(message.contains("no time column") && message.contains("--rate-hz"), "{message}");
    let recording = read_with(&text, &ReadOptions { sample_rate_hz: Some(50.0), ..ReadOptions::default() }).unwrap();
    assert_eq!(recording.samples.len(), 50);
    assert_eq!(recording.samples[0].time_s, 1.0 / 50.0);
    assert_eq!(recording.samples[49].time_s, 1.0);
    assert_eq!(recording.samples[0].dt_s, 0.02);
}

#[test]
fn the_mpu6050_logger_format_is_read_with_its_rate_and_needs_its_counts_declared() {
    let text = mpu6050_text(200);
    let (error, message) = expect_err(read(&text));
    assert!(matches!(error, RecordingError::Header { line: 5, .. }), "{error:?}");
    assert!(message.contains("MPU6050") && message.contains("--gyro-units counts:0:131:deg/s --accel-units counts:0:16384:g"), "{message}");
    let options = ReadOptions {
        gyro_units: Some("counts:-447,156,-86:131:deg/s".parse().unwrap()),
        accel_units: Some("counts:100,-50,200:16384:g".parse().unwrap()),
        ..ReadOptions::default()
    };
    let recording = read_with(&text, &options).unwrap();
    assert_eq!(recording.metadata.sample_rate_hz, 100.0);
    assert_eq!(recording.samples.len(), 200);
    let mean_z: f64 = recording.samples.iter().map(|s| s.dvel_m_per_s[2] / s.dt_s).sum::<f64>() / 200.0;
    assert!((mean_z - STANDARD_GRAVITY_M_PER_S2).abs() < 1e-12, "{mean_z}");
    // A stated rate must agree with its `Fs` line.
    let (_, message) = expect_err(read_with(&text, &ReadOptions { sample_rate_hz: Some(200.0), ..options }));
    assert!(message.contains("Fs = 100 Hz"), "{message}");
    let (_, message) = expect_err(read_with(&text.replace("Fs,100", "Fs,fast"), &options));
    assert!(message.contains("line 1") && message.contains("Fs must be"), "{message}");
}

#[test]
fn the_real_mpu6050_files_are_read_when_present() {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/mpu6050");
    if !folder.exists() {
        eprintln!("skipped: {} is absent (the real recordings are not part of a clone)", folder.display());
        return;
    }
    let options =
        ReadOptions { gyro_units: Some("counts:0:131:deg/s".parse().unwrap()), accel_units: Some("counts:0:16384:g".parse().unwrap()), ..ReadOptions::default() };
    let recording = read_recording(&folder.join("example_data_calibration.csv"), &options).unwrap();
    assert_eq!(recording.metadata.sample_rate_hz, 100.0);
    assert!(recording.samples.len() > 10_000, "{}", recording.samples.len());
}
