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
