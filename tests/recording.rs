//! Recorded IMU data: every bad CSV input gets a named error, and the formats round-trip.

mod recording_common;

use recording_common::*;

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

    // Version 1: the header without the gravity, as that version wrote it.
    let old = read_binary_from(&old_version_bytes(BINARY_VERSION_NO_GRAVITY, &recording)[..], "v1.bin").unwrap();
    assert_eq!((old.metadata.gravity_m_s2, old.samples), (None, recording.samples));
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

/// A binary header's site out of range is refused as that header's field (file, field,
/// value, range), like the CSV's comments and the config's `[site]`.
#[test]
fn a_binary_header_site_out_of_range_is_refused_naming_the_field() {
    for (latitude, height, needle) in
        [(Some(91.0), Some(0.0), "field latitude_deg 91.0: must be within +-89 deg"), (Some(30.0), Some(1e308), "field height_m 1e308: must be within")]
    {
        let mut recording = simulated(&config("static.toml"), 10);
        (recording.metadata.latitude_deg, recording.metadata.height_m) = (latitude, height);
        let (error, message) = binary_error(&binary_bytes(&recording));
        assert!(matches!(error, RecordingError::BinaryHeader { .. }), "{error:?}");
        assert!(message.starts_with("file.bin: ") && message.contains("header") && message.contains(needle), "{message}");
    }
    for (comment, needle) in [("latitude_deg: 91", "latitude_deg must be within +-89 deg"), ("height_m: 1e308", "height_m must be within")] {
        let (error, message) = expect_err(read(&format!("# {comment}\n{INCREMENTS}\n{}", rows(3))));
        assert!(matches!(error, RecordingError::Header { line: 1, .. }), "{error:?}");
        assert!(message.contains(comment) && message.contains(needle), "{message}");
    }
}

#[test]
fn six_hundred_thousand_rows_read_fast() {
    const ROWS: usize = 600_000;
    let dt = 0.01;
    let samples: Vec<ImuSample> = (0..ROWS)
        .map(|k| {
            let t = (k + 1) as f64 * dt;
            let s = (0.785 * t).sin();
            ImuSample {
                seq: k as u64,
                time_s: t,
                dt_s: dt,
                dtheta_rad: [2.7e-4 * s, -1.3e-4 * s, 7.3e-7],
                dvel_m_per_s: [1.2e-3 * s, 3.4e-4, 0.0979 + 1e-6 * s],
                temperature_c: NO_TEMPERATURE_C,
            }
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
            has_temperature: false,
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
