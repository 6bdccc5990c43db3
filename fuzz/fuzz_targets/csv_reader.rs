//! Arbitrary bytes into the CSV reader, under options chosen by the first byte: it must
//! return a recording or an error, never panic, and what it returns must be valid.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinscal::recording::{read_csv_from, write_csv_to, AccelUnit, AxisMap, CsvForm, GyroUnit, ReadOptions};

fuzz_target!(|data: &[u8]| {
    let (selector, text) = match data.split_first() {
        Some((first, rest)) => (*first, rest),
        None => (0, data),
    };
    let mut options = ReadOptions::default();
    if selector & 1 != 0 {
        options.axes = AxisMap::FRD;
    }
    if selector & 2 != 0 {
        options.sample_rate_hz = Some(100.0);
    }
    if selector & 4 != 0 {
        options.max_gap_factor = 3.0;
        options.jitter_tolerance = 0.4;
    }
    if selector & 8 != 0 {
        options.gyro_units = Some(GyroUnit::Pulses { arcsec_per_pulse: 0.466 });
        options.accel_units = Some(AccelUnit::MPerS);
    }
    if selector & 16 != 0 {
        options.gyro_units = Some(GyroUnit::DegPerS);
        options.accel_units = Some(AccelUnit::G);
    }
    if let Ok(recording) = read_csv_from(text, "fuzz", &options) {
        assert!(!recording.samples.is_empty());
        recording.validate("fuzz").expect("a recording that was read is valid");
        let mut out = Vec::new();
        write_csv_to(&mut out, "fuzz", &recording, CsvForm::Increments).expect("a recording that was read can be written");
    }
});
