//! Memory that does not grow with the data, end to end: a recording streams pass after pass
//! through every transport to the same bits, a defect anywhere in it is found before the
//! first pass, and a config whose data would not fit in any memory is refused when read.
//! (Peak RSS against the recording's length: `cargo bench -p sinscal-services --bench memory`.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinscal::report::CalibrationResult;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn sinscal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sinscal")).current_dir(workspace()).env("IOX2_LOG_LEVEL", "Error").args(args).output().unwrap()
}

fn ok(output: Output) -> Output {
    assert!(output.status.success(), "stderr: {}", String::from_utf8_lossy(&output.stderr));
    output
}

fn fails_with(output: Output, needles: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).to_string();
    assert!(!output.status.success(), "exited 0; stderr: {stderr}");
    assert!(!stderr.contains("panicked") && !stderr.contains("memory allocation"), "{stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "no {needle:?} in: {stderr}");
    }
    stderr
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinscal-memory-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn estimate(path: &Path) -> sinscal::model::errors::ParameterSet {
    serde_json::from_str::<CalibrationResult>(&std::fs::read_to_string(path).unwrap()).unwrap().estimate
}

/// A CSV (re-read row by row each pass) and a binary (re-read block by block) give the
/// in-process estimate of the binary bit for bit over threads and iceoryx2, three passes each.
#[test]
fn recordings_stream_pass_after_pass_to_the_same_bits_on_every_transport() {
    let dir = scratch("stream");
    let (bin, csv) = (dir.join("short.bin"), dir.join("short.csv"));
    ok(sinscal(&["simulate", "--config", "config/short.toml", "--out", s(&bin)]));
    ok(sinscal(&["simulate", "--config", "config/short.toml", "--out", s(&csv)]));
    let reference = dir.join("reference.json");
    let common = ["calibrate", "--config", "config/short.toml", "--align-seconds", "120", "--passes", "3", "--replay"];
    ok(sinscal(&[&common[..], &[s(&bin), "--transport", "in-process", "--json", s(&reference)]].concat()));
    let pipeline = format!("memtest{}", std::process::id());
    for (recording, transport) in [(&csv, "in-process"), (&bin, "threads"), (&csv, "iceoryx2"), (&bin, "iceoryx2")] {
        let out = dir.join("out.json");
        let mut args = [&common[..], &[s(recording), "--transport", transport, "--json", s(&out), "--latitude", "34", "--height", "400"]].concat();
        if transport == "iceoryx2" {
            args.extend(["--pipeline", &pipeline]);
        }
        ok(sinscal(&args));
        assert_eq!(estimate(&out), estimate(&reference), "{} over {transport}", recording.display());
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The resolution pass reads the whole recording before the run: a truncated tail fails
/// the command before any pass, naming the file and the byte.
#[test]
fn a_defect_at_the_end_of_a_recording_stops_the_run_before_the_first_pass() {
    let dir = scratch("truncated");
    let bin = dir.join("cut.bin");
    ok(sinscal(&["simulate", "--config", "config/short.toml", "--out", s(&bin)]));
    let bytes = std::fs::read(&bin).unwrap();
    std::fs::write(&bin, &bytes[..bytes.len() - 1000]).unwrap();
    for transport in ["in-process", "iceoryx2"] {
        let stderr = fails_with(sinscal(&["calibrate", "--replay", s(&bin), "--transport", transport]), &["cut.bin", "truncated at byte"]);
        assert!(!stderr.contains("alignment window:"), "resolution went on past the defect: {stderr}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A 1e12 s dwell (which once aborted with `memory allocation of 9663676416 bytes failed`)
/// and a scheme within the dwell limit but beyond the samples-per-pass limit are refused
/// when the config is read, naming the field, by every command that reads a config.
#[test]
fn configs_with_absurdly_long_data_are_refused_before_anything_runs() {
    let dir = scratch("absurd");
    let config = dir.join("absurd.toml");
    std::fs::write(&config, "scheme = \"scheme.toml\"\n[site]\nlatitude_deg = 34.0\n").unwrap();
    let long_dwell = "rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = 600.0\n[[segment]]\ntype = \"dwell\"\nseconds = 1e12\n";
    std::fs::write(dir.join("scheme.toml"), long_dwell).unwrap();
    let out = dir.join("never.bin");
    for args in [
        vec!["calibrate", "--config", s(&config), "--transport", "in-process"],
        vec!["calibrate", "--config", s(&config)],
        vec!["simulate", "--config", s(&config), "--out", s(&out)],
    ] {
        fails_with(sinscal(&args), &["absurd.toml", "segment 1", "seconds = 1000000000000", "MAX_DWELL_S"]);
    }
    assert!(!out.exists(), "a refused simulate wrote a file");
    let many = format!("rate_deg_per_s = 10.0\nramp_s = 1.0\ndwell_s = 1e6\n{}", "[[segment]]\ntype = \"dwell\"\n".repeat(20));
    std::fs::write(dir.join("scheme.toml"), many).unwrap();
    fails_with(sinscal(&["calibrate", "--config", s(&config), "--transport", "in-process"]), &["absurd.toml", "samples per pass", "MAX_SAMPLES_PER_PASS"]);
    let _ = std::fs::remove_dir_all(dir);
}
