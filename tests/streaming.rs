//! Streaming: the readers and the writer that pass over a recording one sample (one block)
//! at a time give exactly what the whole-recording functions give, on every pass; a pass
//! over a stream gives the slice's estimate bit for bit; and configs whose data would be
//! absurdly long are refused when they are read, before any sample exists.

use std::path::{Path, PathBuf};

use sinscal::calibration::Calibration;
use sinscal::config::{Config, ConfigError};
use sinscal::recording::{
    read_binary, read_csv, write_binary, write_binary_to, write_csv, BinaryReader, BinaryWriter, CsvForm, ReadOptions, Recording, RecordingMetadata, RecordingReader,
    BLOCK_SAMPLES,
};
use sinscal::stages::messages::ImuSample;
use sinscal_pipeline::host::in_process;
use sinscal_pipeline::protocol::{Silent, Simulated};

fn config(name: &str) -> Config {
    Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)).unwrap()
}

/// A file path of this test process in the temp dir, removed on drop.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str) -> Self {
        TempFile(std::env::temp_dir().join(format!("sinscal-streaming-test-{}-{name}", std::process::id())))
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The first 3.5 blocks of the short case: full blocks and a partial last one.
fn recording() -> Recording {
    let config = config("short.toml");
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(BLOCK_SAMPLES * 7 / 2).collect();
    Recording { metadata: RecordingMetadata::for_config(&config, "streaming test".into()), samples }
}

fn collect(stream: impl Iterator<Item = Result<ImuSample, sinscal::recording::RecordingError>>) -> Vec<ImuSample> {
    stream.collect::<Result<Vec<_>, _>>().unwrap()
}

#[test]
fn binary_reader_streams_what_read_binary_reads_on_every_pass() {
    let recording = recording();
    let file = TempFile::new("pass.bin");
    write_binary(&file.0, &recording).unwrap();
    assert_eq!(read_binary(&file.0).unwrap(), recording);
    let mut reader = BinaryReader::open(&file.0).unwrap();
    assert_eq!(reader.metadata(), &recording.metadata);
    assert_eq!(reader.sample_count(), recording.samples.len() as u64);
    for pass in 0..3 {
        assert_eq!(collect(reader.by_ref()), recording.samples, "pass {pass}");
        assert!(reader.next().is_none(), "a finished pass stays finished");
        reader.rewind().unwrap();
    }
    // A rewind in the middle of a pass starts it again from the first sample.
    let _ = reader.by_ref().take(BLOCK_SAMPLES + 5).count();
    reader.rewind().unwrap();
    assert_eq!(collect(reader.by_ref()), recording.samples);
}

#[test]
fn binary_reader_stops_at_a_corrupt_block_after_the_good_ones() {
    let recording = recording();
    let mut bytes = Vec::new();
    write_binary_to(&mut bytes, "memory", &recording).unwrap();
    // A byte in the third block's payload: the first two blocks are delivered, then the error.
    let at = bytes.len() - 4 - (BLOCK_SAMPLES / 2) * 64 - 8 - 100;
    bytes[at] ^= 0x40;
    let mut reader = BinaryReader::new(&bytes[..], "memory").unwrap();
    let good = reader.by_ref().take_while(|s| s.is_ok()).count();
    assert_eq!(good, 2 * BLOCK_SAMPLES);
    assert!(reader.next().is_none(), "the stream ends after its error");
    let error = BinaryReader::new(&bytes[..], "memory").unwrap().find_map(Result::err).unwrap().to_string();
    assert!(error.contains("block 2") && error.contains("checksum"), "{error}");
}

#[test]
fn binary_writer_writes_the_bytes_write_binary_writes_and_refuses_a_short_stream() {
    let recording = recording();
    let mut whole = Vec::new();
    write_binary_to(&mut whole, "memory", &recording).unwrap();
    let mut writer = BinaryWriter::new(Vec::new(), "memory", &recording.metadata, recording.samples.len() as u64).unwrap();
    for sample in &recording.samples {
        writer.push(sample).unwrap();
    }
    assert_eq!(writer.finish().unwrap(), whole);
    let mut short = BinaryWriter::new(Vec::new(), "memory", &recording.metadata, recording.samples.len() as u64 + 1).unwrap();
    for sample in &recording.samples {
        short.push(sample).unwrap();
    }
    let error = short.finish().unwrap_err().to_string();
    assert!(error.contains("declares"), "{error}");
}

#[test]
fn recording_reader_streams_a_csv_row_by_row_on_every_pass() {
    let recording = recording();
    let file = TempFile::new("pass.csv");
    write_csv(&file.0, &recording, CsvForm::Increments).unwrap();
    let options = ReadOptions { latitude_deg: Some(34.0), height_m: Some(400.0), ..ReadOptions::default() };
    let whole = read_csv(&file.0, &options).unwrap();
    assert_eq!(whole.samples, recording.samples);
    let mut reader = RecordingReader::open(&file.0, &options).unwrap();
    assert!(!reader.is_binary());
    assert_eq!(reader.metadata(), &whole.metadata);
    for pass in 0..2 {
        assert_eq!(collect(reader.by_ref()), recording.samples, "pass {pass}");
        reader.rewind().unwrap();
    }
}

#[test]
fn a_streamed_simulation_gives_the_slice_estimate_bit_for_bit() {
    let config = config("short.toml");
    let raw: Vec<ImuSample> = config.simulator().unwrap().collect();
    let from_slice = in_process::calibrate(&raw, Calibration::from_config(&config).unwrap()).unwrap();
    let mut simulated = Simulated::new(config.simulator().unwrap(), None);
    let streamed = in_process::run(&mut simulated, config.navigator_settings().unwrap(), Calibration::from_config(&config).unwrap(), &mut Silent).unwrap().calibration;
    assert_eq!(streamed.estimate(), from_slice.estimate());
    assert_eq!(streamed.last_sigma_state(), from_slice.last_sigma_state());
}

/// A config over `scheme` (TOML text), both in the temp dir.
fn config_with_scheme(name: &str, scheme: &str, rate_hz: f64) -> (Result<Config, ConfigError>, [TempFile; 2]) {
    let files = [TempFile::new(&format!("{name}.toml")), TempFile::new(&format!("{name}-scheme.toml"))];
    std::fs::write(&files[1].0, scheme).unwrap();
    let scheme_name = files[1].0.file_name().unwrap().to_str().unwrap();
    let text = format!("scheme = \"{scheme_name}\"\nsample_rate_hz = {rate_hz}\n[site]\nlatitude_deg = 34.0\n");
    std::fs::write(&files[0].0, &text).unwrap();
    (Config::from_file(&files[0].0), files)
}

#[test]
fn absurdly_long_schemes_are_refused_when_read() {
    let dwell = "rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = 60.0\n[[segment]]\ntype = \"dwell\"\nseconds = 1e12\n";
    let error = config_with_scheme("dwell", dwell, 100.0).0.unwrap_err().to_string();
    assert!(error.contains("segment 1") && error.contains("seconds = 1000000000000") && error.contains("MAX_DWELL_S"), "{error}");
    // Every dwell within bounds, but 50 of them at 100 kHz: 5e12 samples a pass.
    let many = format!("rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = 1e6\n{}", "[[segment]]\ntype = \"dwell\"\n".repeat(50));
    let error = config_with_scheme("many", &many, 100_000.0).0.unwrap_err().to_string();
    assert!(error.contains("samples per pass") && error.contains("MAX_SAMPLES_PER_PASS"), "{error}");
    // A rate raised after loading (a command-line override) is caught when the simulator is made.
    let (config, _files) = config_with_scheme("override", "rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = 1e6\n[[segment]]\ntype = \"dwell\"\n", 100.0);
    let mut config = config.unwrap();
    config.sample_rate_hz = 1e5;
    assert!(config.simulator().unwrap_err().to_string().contains("MAX_SAMPLES_PER_PASS"));
}
