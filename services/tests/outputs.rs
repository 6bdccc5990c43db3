//! Outputs are written whole or not at all: on a full file system a run fails, naming the
//! file, and leaves the old file as it was and no temporary file behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{fails_with, s, scratch, sinscal};

/// A small tmpfs mounted on a scratch directory, unmounted when dropped; `None` where this
/// test may not mount (not root, no mount namespace rights in CI).
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(name: &str) -> Option<Self> {
        let dir = scratch("outputs", name);
        let mounted = Command::new("mount").args(["-t", "tmpfs", "-o", "size=256k", "tmpfs", s(&dir)]).output().ok()?.status.success();
        if !mounted {
            let _ = std::fs::remove_dir(&dir);
            return None;
        }
        Some(Self(dir))
    }

    /// Fills the file system to the last byte.
    fn fill(&self) {
        use std::io::Write;
        let mut filler = std::fs::File::create(self.0.join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while filler.write_all(&block).is_ok() {}
        while filler.write_all(&block[..1]).is_ok() {}
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

#[test]
fn a_full_disk_leaves_the_old_outputs_whole_and_no_temporary_files() {
    let Some(disk) = SmallDisk::mount("full") else {
        eprintln!("cannot mount a tmpfs here: the atomic writer is tested by sinscal::output_file's unit tests only");
        return;
    };
    let json = disk.0.join("result.json");
    let csv = disk.0.join("sim.csv");
    std::fs::write(&json, "old result").unwrap();
    std::fs::write(&csv, "old recording").unwrap();
    disk.fill();
    let out = sinscal(["calibrate", "--config", "config/short.toml", "--transport", "in-process", "-q", "--json", s(&json)]);
    fails_with(out, &[s(&json)]);
    let out = sinscal(["simulate", "--config", "config/short.toml", "--out", s(&csv)]);
    fails_with(out, &[s(&csv)]);
    assert_eq!(std::fs::read_to_string(&json).unwrap(), "old result");
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), "old recording");
    assert_eq!(entries(&disk.0), ["filler", "result.json", "sim.csv"], "temporary files left behind");
}

/// `calibrate` of the short config in this process with `--json json`, stdout to `stdout`.
fn calibrate_to(json: &str, stdout: std::process::Stdio) -> std::process::Child {
    common::sinscal_command()
        .args(["calibrate", "--config", "config/short.toml", "--transport", "in-process", "-q", "--json", json])
        .stdout(stdout)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn parses(path: &Path) -> bool {
    std::fs::read_to_string(path).ok().and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok()).is_some()
}

#[test]
fn a_full_standard_output_is_an_error_not_a_panic_and_the_json_is_written() {
    let dir = scratch("outputs", "dev-full");
    let json = dir.join("r.json");
    let out = calibrate_to(s(&json), std::fs::File::create("/dev/full").unwrap().into()).wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    fails_with(out, &["cannot write to standard output", "No space left on device"]);
    assert!(parses(&json), "no --json file");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_closed_standard_output_ends_with_the_sigpipe_code_and_the_json_is_written() {
    let dir = scratch("outputs", "epipe");
    let json = dir.join("r.json");
    let mut child = calibrate_to(s(&json), std::process::Stdio::piped());
    drop(child.stdout.take()); // the reader leaves before anything is printed
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(141), "{stderr}");
    assert!(stderr.contains("broken pipe") && !stderr.contains("panicked"), "{stderr}");
    assert!(parses(&json), "no --json file");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn json_dash_puts_the_json_alone_on_standard_output() {
    let out = calibrate_to("-", std::process::Stdio::piped()).wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let result: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON document");
    assert!(result["estimate"].is_object());
    assert!(String::from_utf8_lossy(&out.stderr).contains("Bg_x"), "the table is not on stderr");
    assert!(!common::workspace().join("-").exists(), "a file named '-' was written");
}

#[test]
fn quiet_silences_the_built_in_config_note() {
    let elsewhere = scratch("outputs", "quiet");
    let run = |quiet: bool| {
        let mut command = common::sinscal_command();
        command.current_dir(&elsewhere).args(["calibrate", "--config", "config/short.toml", "--transport", "in-process"]);
        if quiet {
            command.arg("-q");
        }
        String::from_utf8_lossy(&command.output().unwrap().stderr).into_owned()
    };
    assert!(run(false).contains("using the built-in copy"), "the note never shows: the test shows nothing");
    assert!(!run(true).contains("using the built-in copy"));
    std::fs::remove_dir_all(elsewhere).unwrap();
}

#[test]
fn a_recording_name_of_unknown_or_compressed_extension_is_refused_by_name() {
    let dir = scratch("outputs", "extensions");
    for name in ["x.BIN", "x.csv.gz", "x.txt", "x"] {
        let out = sinscal(["simulate", "--config", "config/short.toml", "--out", s(&dir.join(name))]);
        fails_with(out, &[name]);
        assert!(!dir.join(name).exists());
    }
    std::fs::remove_dir_all(dir).unwrap();
}
