//! Recorded data end to end through the command-line tool: recordings made by
//! `sinscal simulate` (and by the `sinscal-record` tap) replay to the simulated run's
//! estimates; bad input fails with a clear message and a non-zero exit.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinscal::config::Config;
use sinscal::earth::GravitySource;
use sinscal::errors::ParameterSet;
use sinscal::report::CalibrationResult;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn sinscal<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_sinscal")).current_dir(workspace()).env("IOX2_LOG_LEVEL", "Error").args(args).output().unwrap()
}

fn ok(output: Output) -> Output {
    assert!(output.status.success(), "stderr: {}", String::from_utf8_lossy(&output.stderr));
    output
}

fn fails_with(output: Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "exited 0; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panicked: {stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "no {needle:?} in: {stderr}");
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinscal-replay-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn result(path: &Path) -> CalibrationResult {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// The paper's swing case, simulated, recorded in both forms and replayed (in-process and
/// over iceoryx2), gives the simulated run's estimates exactly, given the same alignment
/// window; with the window found in the data it is still within 0.01 % of truth.
#[test]
fn swing_recordings_replay_to_the_simulated_estimates() {
    let dir = scratch("swing");
    let (bin, csv, simulated) = (dir.join("swing.bin"), dir.join("swing.csv"), dir.join("simulated.json"));
    ok(sinscal(["simulate", "--config", "config/swing.toml", "--out", s(&bin)]));
    ok(sinscal(["simulate", "--config", "config/swing.toml", "--out", s(&csv)]));
    ok(sinscal(["calibrate", "--config", "config/swing.toml", "--transport", "in-process", "--json", s(&simulated)]));
    let expected = result(&simulated).estimate;
    for (recording, transport, extra) in [(&bin, "in-process", vec![]), (&csv, "in-process", vec!["--latitude", "34", "--height", "400"]), (&bin, "iceoryx2", vec![])] {
        let out = dir.join("replayed.json");
        let mut args = vec!["calibrate", "--replay", s(recording), "--align-seconds", "600", "--transport", transport, "--json", s(&out)];
        args.extend(extra);
        ok(sinscal(&args));
        let replayed = result(&out);
        assert_eq!(replayed.estimate, expected, "{} over {transport}", recording.display());
        assert!(replayed.truth.is_none(), "a replay knows no truth");
    }
    let out = dir.join("auto.json");
    let output = ok(sinscal(["calibrate", "--replay", s(&bin), "--transport", "in-process", "--json", s(&out)]));
    assert!(String::from_utf8_lossy(&output.stderr).contains("found in the data"));
    let truth = ParameterSet::paper_preset().to_array();
    for (estimate, truth) in result(&out).estimate.to_array().iter().zip(truth) {
        assert!(((estimate - truth) / truth).abs() < 1e-4, "{estimate} vs {truth}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// What `sinscal-record` taps off a live pipeline replays to the same estimate.
#[test]
fn a_recorded_live_run_replays_identically() {
    let dir = scratch("record");
    let (tap, live, replayed) = (dir.join("tap.bin"), dir.join("live.json"), dir.join("replayed.json"));
    ok(sinscal(["calibrate", "--config", "config/short.toml", "--record", s(&tap), "--json", s(&live)]));
    ok(sinscal(["calibrate", "--config", "config/short.toml", "--replay", s(&tap), "--align-seconds", "120", "--transport", "in-process", "--json", s(&replayed)]));
    assert_eq!(result(&live).estimate, result(&replayed).estimate);
    let _ = std::fs::remove_dir_all(dir);
}

/// Compensating a recording with its own preset errors gives back a perfect IMU's data.
#[test]
fn compensate_with_the_truth_recovers_the_perfect_imu() {
    let dir = scratch("compensate");
    let (raw, compensated, truth_json) = (dir.join("raw.bin"), dir.join("compensated.bin"), dir.join("truth.json"));
    ok(sinscal(["simulate", "--config", "config/short.toml", "--out", s(&raw)]));
    let config = Config::from_file(&workspace().join("config/short.toml")).unwrap();
    let truth = CalibrationResult {
        estimate: config.errors,
        sigma: ParameterSet::default(),
        truth: None,
        passes: vec![],
        samples: 0,
        data_seconds: 0.0,
        wall_seconds: 0.0,
        transport: "none".into(),
        latency_ns: Default::default(),
        late_samples: None,
        covariance: None,
        observability: Default::default(),
        unobservable: vec![],
        gravity: None,
    };
    std::fs::write(&truth_json, serde_json::to_string(&truth).unwrap()).unwrap();
    ok(sinscal(["compensate", "--calibration", s(&truth_json), s(&raw), s(&compensated)]));
    let recording = sinscal::recording::read_binary(&compensated).unwrap();
    let mut perfect = config.clone();
    perfect.errors = ParameterSet::default();
    let mut worst: f64 = 0.0;
    for (got, want) in recording.samples.iter().zip(perfect.simulator().unwrap()) {
        for axis in 0..3 {
            worst = worst.max((got.dtheta_rad[axis] - want.dtheta_rad[axis]).abs() / 1e-3);
            worst = worst.max((got.dvel_m_per_s[axis] - want.dvel_m_per_s[axis]).abs() / 0.1);
        }
    }
    assert_eq!(recording.samples.len() as u64, perfect.simulator().unwrap().sample_count());
    assert!(worst < 1e-12, "worst relative difference {worst:e}");
    let _ = std::fs::remove_dir_all(dir);
}

/// On noisy pulse data the ARW is not guessed; given, the sigma stays honest with the VRW
/// estimated from the data.
#[test]
fn noisy_replay_needs_the_arw_and_keeps_sigma_honest() {
    let dir = scratch("noisy");
    let (bin, out) = (dir.join("realistic.bin"), dir.join("noisy.json"));
    ok(sinscal(["simulate", "--config", "config/realistic.toml", "--out", s(&bin)]));
    fails_with(sinscal(["calibrate", "--replay", s(&bin), "--transport", "in-process"]), &["realistic.bin", "pulses", "--arw"]);
    ok(sinscal(["calibrate", "--replay", s(&bin), "--arw", "0.001", "--transport", "in-process", "--json", s(&out)]));
    let mut replayed = result(&out);
    replayed.truth = Some(Config::from_file(&workspace().join("config/realistic.toml")).unwrap().errors);
    let (nees, worst) = (replayed.nees().unwrap(), replayed.worst_normalized_error().unwrap());
    assert!(worst < 4.5 && nees <= 51.2, "e^T P^-1 e {nees}, worst {worst} sigma\n{}", replayed.table());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_command_lines_fail_clearly() {
    let dir = scratch("bad");
    fails_with(sinscal(["calibrate", "--replay", "no/such/file.csv", "--transport", "in-process"]), &["no/such/file.csv"]);
    let csv = dir.join("tiny.csv");
    std::fs::write(&csv, "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0.01,0,0,0,0,0,9.8\n0.02,0,0,0,0,0,nan\n").unwrap();
    fails_with(sinscal(["calibrate", "--replay", s(&csv), "--latitude", "30", "--height", "0", "--transport", "in-process"]), &["tiny.csv", "3"]);
    let ok_csv = dir.join("ok.csv");
    std::fs::write(&ok_csv, "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0.01,0,0,0,0,0,9.8\n0.02,0,0,0,0,0,9.8\n").unwrap();
    fails_with(sinscal(["calibrate", "--replay", s(&ok_csv), "--latitude", "95", "--height", "0", "--transport", "in-process"]), &["--latitude", "95"]);
    fails_with(sinscal(["calibrate", "--replay", s(&ok_csv), "--height", "0", "--transport", "in-process"]), &["ok.csv", "--latitude"]);
    let config = dir.join("bad.toml");
    std::fs::write(&config, "scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 30.0\nlatitude = 4\n").unwrap();
    fails_with(sinscal(["calibrate", "--config", s(&config), "--transport", "in-process"]), &["bad.toml", "latitude"]);
    std::fs::write(&config, "scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = \"thirty\"\n").unwrap();
    fails_with(sinscal(["calibrate", "--config", s(&config), "--transport", "in-process"]), &["bad.toml", "latitude_deg"]);
    fails_with(sinscal(["calibrate", "--passes", "0", "--transport", "in-process"]), &["--passes"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// The site's gravity (issue 14): `--gravity` reaches the navigator and estimator processes
/// (iceoryx2 gives the in-process estimate exactly), `sinscal simulate --gravity` stamps it
/// into a recording's header (binary) or comment (CSV) and a replay takes it from there,
/// and the result says which gravity was used and where it came from.
#[test]
fn the_site_gravity_reaches_every_service_and_the_result_says_where_it_came_from() {
    let dir = scratch("gravity");
    let config = Config::from_file(&workspace().join("config/short.toml")).unwrap();
    let site_gravity = config.normal_gravity_m_s2() + 60.0 * sinscal::units::MICRO_G;
    let g = site_gravity.to_string();
    let calibrate = |extra: &[&str], name: &str| {
        let out = dir.join(name);
        let mut args = vec!["calibrate", "--config", "config/short.toml", "--json", s(&out)];
        args.extend(extra);
        let output = ok(sinscal(&args));
        (result(&out), String::from_utf8_lossy(&output.stdout).to_string())
    };
    let (normal, stdout) = calibrate(&["--transport", "in-process"], "normal.json");
    let gravity = normal.gravity.unwrap();
    assert_eq!((gravity.source, gravity.m_s2), (GravitySource::NormalFormula, config.normal_gravity_m_s2()));
    assert!(stdout.contains("normal formula (WGS-84)") && stdout.contains("moves every Ka by 51.0 ppm"), "{stdout}");
    let (given, stdout) = calibrate(&["--transport", "in-process", "--gravity", &g], "given.json");
    assert_eq!((given.gravity.unwrap().source, given.gravity.unwrap().m_s2), (GravitySource::CommandLine, site_gravity));
    assert!(stdout.contains("(command line), +58.8 mGal (+60.0 ug) from normal gravity"), "{stdout}");
    assert_ne!(given.estimate, normal.estimate, "the gravity given changes nothing");
    let (processes, _) = calibrate(&["--gravity", &g], "processes.json");
    assert_eq!(processes.estimate, given.estimate, "iceoryx2 services did not get --gravity");
    for (name, extra) in [("short.bin", vec![]), ("short.csv", vec!["--latitude", "34", "--height", "400"])] {
        let recording = dir.join(name);
        ok(sinscal(["simulate", "--config", "config/short.toml", "--gravity", &g, "--out", s(&recording)]));
        let mut args = vec!["--replay", s(&recording), "--align-seconds", "120", "--transport", "in-process"];
        args.extend(extra);
        let (replayed, _) = calibrate(&args, "replayed.json");
        assert_eq!(replayed.gravity.unwrap().source, GravitySource::RecordingHeader, "{name}");
        assert_eq!(replayed.estimate, given.estimate, "{name}");
    }
    fails_with(sinscal(["calibrate", "--config", "config/short.toml", "--gravity", "98.1", "--transport", "in-process"]), &["--gravity 98.1", "normal gravity"]);
    let _ = std::fs::remove_dir_all(dir);
}
