//! Time stamps of real loggers (jittered, drifting, with gaps), units, site comments, file order.

mod recording_common;

use recording_common::*;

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
    let levels = check_units(&recording.samples, 60.0, Some(gravity), None, None).and_then(UnitsCheck::into_result).unwrap();
    assert!((levels.specific_force_m_per_s2 / gravity - 1.0).abs() < 1e-3 && (levels.rate_rad_per_s / EARTH_RATE_RAD_PER_S - 1.0).abs() < 0.05, "{levels:?}");
    check_units(&recording.samples, 60.0, None, None, None).and_then(UnitsCheck::into_result).unwrap();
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
    let message = check_units(&in_g.samples, 60.0, Some(gravity), None, None).and_then(UnitsCheck::into_result).unwrap_err().to_string();
    assert!(message.contains("specific force") && message.contains("`g` read as `SI") && message.contains("--accel-units g"), "{message}");
    let given_g = read_with(&scaled(4, 1.0 / STANDARD_GRAVITY_M_PER_S2), &ReadOptions { accel_units: Some(AccelUnit::G), ..ReadOptions::default() }).unwrap();
    check_units(&given_g.samples, 60.0, Some(gravity), None, Some(AccelUnit::G)).and_then(UnitsCheck::into_result).unwrap();
    let read_as_g = read_with(&text, &ReadOptions { accel_units: Some(AccelUnit::G), ..ReadOptions::default() }).unwrap();
    let message = check_units(&read_as_g.samples, 60.0, Some(gravity), None, Some(AccelUnit::G)).and_then(UnitsCheck::into_result).unwrap_err().to_string();
    assert!(message.contains("`m/s2` read as `g`") && message.contains("--accel-units m/s2"), "{message}");
    let in_deg = read(&scaled(1, 1.0 / DEG)).unwrap();
    let message = check_units(&in_deg.samples, 60.0, Some(gravity), Some(GyroUnit::RadPerS), None).and_then(UnitsCheck::into_result).unwrap_err().to_string();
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
