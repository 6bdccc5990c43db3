//! Online calibration end to end: the first pass paced as a live IMU, the later passes from
//! the on-disk buffer, gives the offline run's result bit for bit.

use std::path::{Path, PathBuf};
use std::process::Command;

use sinscal::report::CalibrationResult;

mod common;
use common::{ok, sinscal_command as sinscal};

fn scratch(name: &str) -> PathBuf {
    common::scratch("online", name)
}

fn result(path: &Path) -> CalibrationResult {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The short scheme recorded, then calibrated offline (in-process, 3 passes) and online (over
/// iceoryx2, the first pass paced at 50x the recorded rate, passes 2 and 3 from the buffer).
fn recording_and_offline(dir: &Path) -> (PathBuf, CalibrationResult) {
    let (recording, offline) = (dir.join("short.bin"), dir.join("offline.json"));
    ok(sinscal().args(["simulate", "--config", "config/short.toml", "--out"]).arg(&recording).output().unwrap());
    ok(sinscal()
        .args(["calibrate", "--config", "config/short.toml", "--passes", "3", "--transport", "in-process", "--replay"])
        .arg(&recording)
        .arg("--json")
        .arg(&offline)
        .output()
        .unwrap());
    (recording, result(&offline))
}

fn online_command(recording: &Path, json: &Path, pipeline: &str) -> Command {
    let mut command = sinscal();
    command
        .args(["calibrate", "--config", "config/short.toml", "--passes", "3", "--realtime", "--speed", "50", "--online", "--pipeline", pipeline, "--replay"])
        .arg(recording)
        .arg("--json")
        .arg(json);
    command
}

fn assert_same_result(online: &CalibrationResult, offline: &CalibrationResult) {
    assert_eq!(online.estimate, offline.estimate);
    assert_eq!(online.sigma, offline.sigma);
    assert_eq!(online.passes, offline.passes);
    assert_eq!(online.samples, offline.samples);
}

#[test]
fn online_calibration_equals_the_offline_run() {
    let dir = scratch("equal");
    let (recording, offline) = recording_and_offline(&dir);
    let json = dir.join("online.json");
    ok(online_command(&recording, &json, &format!("online-eq-{}", std::process::id())).output().unwrap());
    let online = result(&json);
    assert_same_result(&online, &offline);
    let timing = online.online.expect("an online run reports its timing");
    assert!(timing.later_passes_s > 0.0 && timing.last_sample_to_result_s >= timing.later_passes_s, "{timing:?}");
    assert_eq!(online.transport, "iceoryx2");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn online_needs_realtime() {
    let out = sinscal().args(["calibrate", "--config", "config/short.toml", "--online", "--replay", "x.bin"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--realtime"), "{}", String::from_utf8_lossy(&out.stderr));
}

/// `sinscal monitor` attached to a running online calibration shows the live estimates; killed
/// with SIGKILL mid-run (its subscriptions left behind), the pipeline still finishes, with the
/// offline result.
#[test]
fn a_monitor_killed_mid_run_leaves_the_result_unchanged() {
    use std::io::BufRead;
    use std::process::Stdio;
    let dir = scratch("monitor");
    let (recording, offline) = recording_and_offline(&dir);
    let (json, name) = (dir.join("online.json"), format!("online-mon-{}", std::process::id()));
    let run = online_command(&recording, &json, &name).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    // Attach once the supervisor has claimed the name (a monitor waits for the live services).
    std::thread::sleep(std::time::Duration::from_secs(2));
    let mut monitor = sinscal().args(["monitor", "--plain", "--pipeline", &name]).stdout(Stdio::piped()).spawn().unwrap();
    let lines = std::io::BufReader::new(monitor.stdout.take().unwrap()).lines();
    let seen = lines.map_while(Result::ok).find(|line| line.starts_with("pass 1/3") && line.contains("Bg_x"));
    monitor.kill().unwrap();
    monitor.wait().unwrap();
    let seen = seen.expect("the monitor showed the first pass");
    assert!(seen.contains("late "), "{seen}");
    let output = run.wait_with_output().unwrap();
    assert!(output.status.success(), "stderr: {}", String::from_utf8_lossy(&output.stderr));
    assert_same_result(&result(&json), &offline);
    let _ = std::fs::remove_dir_all(&dir);
}
