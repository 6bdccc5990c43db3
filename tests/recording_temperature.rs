//! The IMU's temperature in recordings: the optional `temperature_c` CSV column (either form,
//! any position, every bad value named by line and column), binary version 3 (stored per
//! sample, read back bit for bit; versions 1 and 2 still read as before), and files without
//! one reading exactly as they did.

mod recording_common;

use recording_common::*;
use sinscal::model::thermal::TemperatureSpan;
use sinscal::recording::{RecordingReader, INCREMENT_COLUMNS, TEMPERATURE_COLUMN};

/// Five rows of (time, three gyro values, three accel values, temperature).
const ROWS: [[f64; 8]; 5] = [
    [0.01, 1e-6, -2e-6, 3e-6, 1e-4, -2e-4, 0.098, 21.25],
    [0.02, 2e-6, -2e-6, 3e-6, 2e-4, -2e-4, 0.098, 21.5],
    [0.03, 3e-6, -2e-6, 3e-6, 3e-4, -2e-4, 0.098, 22.0],
    [0.04, 4e-6, -2e-6, 3e-6, 4e-4, -2e-4, 0.098, -12.75],
    [0.05, 5e-6, -2e-6, 3e-6, 5e-4, -2e-4, 0.098, 150.0],
];

/// A CSV of [`ROWS`] whose header is `columns` (the form's seven and `temperature_c`, in any
/// order): each row's values in that order, `temperature` standing for the row's reading.
fn csv_of(columns: &[&str], form: CsvForm, temperature: impl Fn(usize) -> String) -> String {
    let mut text = format!("# a logger's comment\n{}\n", columns.join(","));
    for (k, row) in ROWS.iter().enumerate() {
        let fields: Vec<String> = columns
            .iter()
            .map(|column| match form.columns().iter().position(|c| c == column) {
                Some(i) => row[i].to_string(),
                None => temperature(k),
            })
            .collect();
        text.push_str(&fields.join(","));
        text.push('\n');
    }
    text
}

fn written(k: usize) -> String {
    ROWS[k][7].to_string()
}

/// A recording of `count` simulated samples warming up from 20 deg C (readings with all their digits).
fn warming(count: usize) -> Recording {
    let mut recording = simulated(&config("static.toml"), count);
    for sample in &mut recording.samples {
        sample.temperature_c = 20.0 + 15.0 * (1.0 - (-sample.time_s / 3.7).exp());
    }
    recording.metadata.has_temperature = true;
    recording
}

fn temperature_bits(recording: &Recording) -> Vec<u64> {
    recording.samples.iter().map(|s| s.temperature_c.to_bits()).collect()
}

#[test]
fn the_column_is_read_in_either_form_and_any_position() {
    let with = |mut columns: Vec<&'static str>, at: usize| {
        columns.insert(at, TEMPERATURE_COLUMN);
        columns
    };
    for form in [CsvForm::Increments, CsvForm::Rates] {
        let plain = read(&csv_of(&form.columns(), form, written)).unwrap();
        for at in [7, 0, 2, 5] {
            let columns = with(form.columns().to_vec(), at);
            let recording = read(&csv_of(&columns, form, written)).unwrap();
            assert!(recording.metadata.has_temperature, "{form} form, column {at}");
            assert!(recording.metadata.source.contains("temperature_c deg C"), "{}", recording.metadata.source);
            let temperatures: Vec<f64> = recording.samples.iter().map(|s| s.temperature_c).collect();
            assert_eq!(temperatures, ROWS.map(|r| r[7]), "{form} form, column {at}");
            // Everything else as the same file without the column gives.
            for (got, plain) in recording.samples.iter().zip(&plain.samples) {
                assert_eq!(ImuSample { temperature_c: NO_TEMPERATURE_C, ..*got }, *plain, "{form} form, column {at}");
            }
        }
    }
    // Through the streaming reader (the checking pass, then the pass that builds the
    // samples), with an axis map on the way.
    let file = TempFile::new("temperature-frd.csv");
    std::fs::write(&file.0, csv_of(&with(INCREMENT_COLUMNS.to_vec(), 3), CsvForm::Increments, written)).unwrap();
    let options = ReadOptions { axes: AxisMap::FRD, ..ReadOptions::default() };
    let mut reader = RecordingReader::open(&file.0, &options).unwrap();
    assert!(reader.metadata().has_temperature);
    for pass in 0..2 {
        let temperatures: Vec<f64> = reader.by_ref().map(|s| s.unwrap().temperature_c).collect();
        assert_eq!(temperatures, ROWS.map(|r| r[7]), "pass {pass}");
        reader.rewind().unwrap();
    }
}

/// A file without the column reads exactly as before: the same samples, each without a
/// temperature, and is written back without the column.
#[test]
fn a_file_without_the_column_reads_as_before() {
    let recording = read(&format!("{INCREMENTS}\n{}", rows(3))).unwrap();
    assert!(!recording.metadata.has_temperature);
    let expected: Vec<ImuSample> = (0..3)
        .map(|k| ImuSample { seq: k, time_s: (k + 1) as f64 * 0.01, dt_s: 0.01, dtheta_rad: [0.0; 3], dvel_m_per_s: [0.0, 0.0, 0.098], temperature_c: NO_TEMPERATURE_C })
        .collect();
    assert_eq!(recording.samples, expected);
    assert!(recording.samples.iter().all(|s| s.temperature_c.is_nan()));
    assert_eq!(TemperatureSpan::of(recording.samples.iter().map(|s| s.temperature_c)), None);
    let mut text = Vec::new();
    write_csv_to(&mut text, "memory", &recording, CsvForm::Increments).unwrap();
    let text = String::from_utf8(text).unwrap();
    assert!(text.lines().any(|line| line == INCREMENTS), "{text}");
    assert!(!text.contains(TEMPERATURE_COLUMN), "{text}");
}

/// Every value that is not a plausible reading is an error naming the file, the line and
/// the column; a row without the field is one too (no holes). The range's ends pass.
#[test]
fn each_bad_temperature_is_refused_naming_line_and_column() {
    let columns = [&INCREMENT_COLUMNS[..], &[TEMPERATURE_COLUMN]].concat();
    // Row k is on line k + 3 (a comment, the header).
    for (row, value, needle) in [
        (2, "", "is not a number"),
        (2, "abc", "is not a number"),
        (0, "warm", "is not a number"),
        (2, "nan", "is not finite"),
        (4, "inf", "is not finite"),
        (2, "-80.5", "[-80, 200] deg C"),
        (0, "293.15", "[-80, 200] deg C"),
        (3, "1e300", "[-80, 200] deg C"),
    ] {
        let text = csv_of(&columns, CsvForm::Increments, |k| if k == row { value.to_string() } else { written(k) });
        let (error, message) = expect_err(read(&text));
        let line = row as u64 + 3;
        match &error {
            RecordingError::NotNumeric { line: l, column, .. }
            | RecordingError::NotFinite { line: l, column, .. }
            | RecordingError::OutOfRange { line: l, column, .. } => {
                assert_eq!((*l, column.as_str()), (line, TEMPERATURE_COLUMN), "{message}");
            }
            other => panic!("`{value}`: {other:?}"),
        }
        assert!(message.starts_with(&format!("test.csv: line {line}, column `temperature_c`: `{value}")), "{message}");
        assert!(message.contains(needle), "{message}");
    }
    let missing = csv_of(&columns, CsvForm::Increments, written).replace(",22\n", "\n");
    let (error, _) = expect_err(read(&missing));
    assert!(matches!(error, RecordingError::FieldCount { line: 5, found: 7, expected: 8, .. }), "{error:?}");
    let twice = [&columns[..], &[TEMPERATURE_COLUMN]].concat();
    let (error, message) = expect_err(read(&csv_of(&twice, CsvForm::Increments, written)));
    assert!(matches!(error, RecordingError::Header { line: 2, .. }) && message.contains("`temperature_c` appears twice"), "{message}");
    let ends = read(&csv_of(&columns, CsvForm::Increments, |k| ["-80", "200", "0", "-0", "25"][k].to_string())).unwrap();
    assert_eq!(ends.samples.iter().map(|s| s.temperature_c).collect::<Vec<_>>(), [-80.0, 200.0, 0.0, 0.0, 25.0]);
}

/// CSV and binary both give back every reading bit for bit, and the binary stores it as a
/// ninth f64 per sample only when the recording has one.
#[test]
fn the_temperature_round_trips_bit_exactly() {
    let recording = warming(BLOCK_SAMPLES + 10);
    for form in [CsvForm::Increments, CsvForm::Rates] {
        let mut text = Vec::new();
        write_csv_to(&mut text, "memory", &recording, form).unwrap();
        let text = String::from_utf8(text).unwrap();
        assert!(text.lines().any(|line| line == format!("{},temperature_c", form.columns().join(","))), "{form} form");
        let back = read(&text).unwrap();
        assert!(back.metadata.has_temperature);
        assert_eq!(temperature_bits(&back), temperature_bits(&recording), "{form} form");
        if form == CsvForm::Increments {
            assert_eq!(back.samples, recording.samples);
        }
    }
    let bytes = binary_bytes(&recording);
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), BINARY_VERSION);
    let back = read_binary_from(&bytes[..], "warm.bin").unwrap();
    assert_eq!((back.metadata.has_temperature, temperature_bits(&back)), (true, temperature_bits(&recording)));
    assert_eq!(back.samples, recording.samples);
    // Two blocks of 72-byte samples, each with its count and CRC, then the end marker.
    let samples = recording.samples.len();
    assert_eq!(bytes.len(), first_block_offset(&bytes) + 2 * 8 + samples * 72 + 4);
    let plain = simulated(&config("static.toml"), samples);
    let plain_bytes = binary_bytes(&plain);
    assert_eq!(plain_bytes.len(), first_block_offset(&plain_bytes) + 2 * 8 + samples * 64 + 4, "no temperature: 64 bytes a sample");
    assert_eq!(read_binary_from(&plain_bytes[..], "plain.bin").unwrap(), plain);
    // The front reader of files passes it through, and a rewound pass gives it again.
    let file = TempFile::new("warm.bin");
    write_binary(&file.0, &recording).unwrap();
    let via = read_recording(&file.0, &ReadOptions::default()).unwrap();
    assert_eq!((via.metadata.has_temperature, temperature_bits(&via)), (true, temperature_bits(&recording)));
    let mut reader = RecordingReader::open(&file.0, &ReadOptions::default()).unwrap();
    let _ = reader.by_ref().count();
    reader.rewind().unwrap();
    assert_eq!(reader.map(|s| s.unwrap().temperature_c.to_bits()).collect::<Vec<_>>(), temperature_bits(&recording));
}

/// A version 3 file whose flag says temperature, with a reading out of range, is refused at
/// that sample's byte; a flag that is not a bool is a header error at byte 16. The writers
/// refuse a recording whose samples do not match its flag, rather than drop a reading.
#[test]
fn a_stored_temperature_is_checked_and_must_match_the_flag() {
    let recording = warming(20);
    let mut bytes = binary_bytes(&recording);
    let payload = first_block_offset(&bytes) + 8;
    let at = payload + 7 * 72 + 64;
    bytes[at..at + 8].copy_from_slice(&350.0f64.to_le_bytes());
    let crc = crc32fast::hash(&bytes[payload..payload + 20 * 72]);
    bytes[payload - 4..payload].copy_from_slice(&crc.to_le_bytes());
    let (error, message) = binary_error(&bytes);
    assert!(matches!(error, RecordingError::BinaryData { offset, .. } if offset == (payload + 7 * 72) as u64), "{error:?}");
    assert!(message.contains("sample 7: temperature 350 deg C") && message.contains("[-80, 200] deg C"), "{message}");

    let mut bytes = binary_bytes(&recording);
    let flag = first_block_offset(&bytes) - 5;
    assert_eq!(bytes[flag], 1, "the header's last byte is the temperature flag");
    bytes[flag] = 2;
    let crc = crc32fast::hash(&bytes[16..flag + 1]);
    bytes[flag + 1..flag + 5].copy_from_slice(&crc.to_le_bytes());
    let (error, message) = binary_error(&bytes);
    assert!(matches!(error, RecordingError::BinaryHeader { offset: 16, .. }), "{error:?}");
    assert!(message.contains("byte 16: header: cannot decode (version 3)"), "{message}");

    let mut hole = recording.clone();
    hole.samples[4].temperature_c = NO_TEMPERATURE_C;
    let mut lost = recording;
    lost.metadata.has_temperature = false;
    for (bad, needle) in [(&hole, "temperature NaN deg C"), (&lost, "it would be lost")] {
        let error = write_binary_to(Vec::new(), "memory", bad).unwrap_err();
        let index = if bad.metadata.has_temperature { 4 } else { 0 };
        assert!(matches!(error, RecordingError::InvalidRecording { index: i, .. } if i == index), "{error:?}");
        assert!(error.to_string().contains(needle), "{error}");
        let error = write_csv_to(Vec::new(), "memory", bad, CsvForm::Increments).unwrap_err();
        assert!(error.to_string().contains(needle), "{error}");
    }
}

/// Files written by the older builds (versions 1 and 2, laid out here by hand) still read:
/// the same samples, none with a temperature, over several blocks and passes.
#[test]
fn older_binary_versions_still_read() {
    let mut site = config("static.toml");
    site.site.gravity_m_s2 = Some(9.7965);
    let recording = simulated(&site, BLOCK_SAMPLES + 10);
    for (version, gravity) in [(BINARY_VERSION_NO_GRAVITY, None), (2, Some(9.7965))] {
        let bytes = old_version_bytes(version, &recording);
        let old = read_binary_from(&bytes[..], "old.bin").unwrap();
        assert_eq!((old.metadata.gravity_m_s2, old.metadata.has_temperature), (gravity, false), "version {version}");
        assert_eq!(old.samples, recording.samples, "version {version}");
        assert!(old.samples.iter().all(|s| s.temperature_c.is_nan()));
        let file = TempFile::new(&format!("v{version}.bin"));
        std::fs::write(&file.0, &bytes).unwrap();
        let mut reader = RecordingReader::open(&file.0, &ReadOptions::default()).unwrap();
        for pass in 0..2 {
            assert_eq!(reader.by_ref().collect::<Result<Vec<_>, _>>().unwrap(), recording.samples, "version {version}, pass {pass}");
            reader.rewind().unwrap();
        }
    }
    // What version 3 writes for the same recording reads back the same.
    assert_eq!(read_binary_from(&binary_bytes(&recording)[..], "v3.bin").unwrap(), recording);
}
