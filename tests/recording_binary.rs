//! Binary recordings: every defect is refused with its byte offset.

mod recording_common;

use recording_common::*;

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
