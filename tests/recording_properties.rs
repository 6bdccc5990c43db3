//! Properties of the readers and writers over arbitrary input.

mod recording_common;

use recording_common::*;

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

/// A valid recording: `n` samples at a common rate from `t0`, random increments, with a
/// temperature anywhere in the accepted range or without one.
fn arbitrary_recording() -> impl Strategy<Value = Recording> {
    (
        prop_oneof![Just(50.0), Just(100.0), Just(125.0), Just(200.0), Just(256.0), Just(400.0), Just(1000.0), Just(2000.0)],
        0.0f64..1e6,
        prop::collection::vec(prop::array::uniform7(-1.0f64..1.0), 2..300),
        prop::option::of(-89.0f64..89.0),
        any::<bool>(),
    )
        .prop_map(|(rate, t0, values, latitude, has_temperature)| {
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
                    // -80..200 deg C, the accepted range.
                    temperature_c: if has_temperature { 60.0 + 140.0 * v[6] } else { NO_TEMPERATURE_C },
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
                    has_temperature,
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
        prop_assert_eq!((back.metadata.sample_rate_hz, back.metadata.has_temperature), (recording.metadata.sample_rate_hz, recording.metadata.has_temperature));

        let mut text = Vec::new();
        write_csv_to(&mut text, "memory", &recording, CsvForm::Rates).unwrap();
        let back = read_csv_from(&text[..], "memory", &ReadOptions::default()).unwrap();
        prop_assert_eq!(back.samples.len(), recording.samples.len());
        for (a, b) in recording.samples.iter().zip(&back.samples) {
            prop_assert_eq!((a.time_s, a.dt_s, a.temperature_c.to_bits()), (b.time_s, b.dt_s, b.temperature_c.to_bits()));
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
    assert_eq!(sinscal::calibration::noise::detect_quantum([3.0, 6.0, 9.0, 3.0, 6.0, 0.0, -3.0].into_iter().cycle().take(1000)), Some(3.0));
}
