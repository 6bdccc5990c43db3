//! Recorded data end to end through the command-line tool: recordings made by
//! `sinscal simulate` (and by the `sinscal-record` tap) replay to the simulated run's
//! estimates; bad input fails with a clear message and a non-zero exit.

use std::path::{Path, PathBuf};

use sinscal::config::Config;
use sinscal::maths::earth::GravitySource;
use sinscal::maths::units::{DEG, STANDARD_GRAVITY_M_PER_S2};
use sinscal::model::errors::ParameterSet;
use sinscal::recording::{write_csv, CsvForm, Recording};
use sinscal::report::CalibrationResult;

mod common;
use common::{fails_with, ok, s, sinscal, workspace};

fn scratch(name: &str) -> PathBuf {
    common::scratch("replay", name)
}

fn result(path: &Path) -> CalibrationResult {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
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
        // The paper model, as the simulated run (a replay defaults to the extended one).
        let mut args = vec!["calibrate", "--replay", s(recording), "--model", "paper", "--align-seconds", "600", "--transport", transport, "--json", s(&out)];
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
    ok(sinscal([
        "calibrate",
        "--config",
        "config/short.toml",
        "--replay",
        s(&tap),
        "--model",
        "paper",
        "--align-seconds",
        "120",
        "--transport",
        "in-process",
        "--json",
        s(&replayed),
    ]));
    assert_eq!(result(&live).estimate, result(&replayed).estimate);
    let _ = std::fs::remove_dir_all(dir);
}

/// A calibration result holding only `estimate`, for `sinscal compensate`.
fn calibration_of(estimate: ParameterSet) -> CalibrationResult {
    CalibrationResult {
        estimate,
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
        online: None,
        temperature: None,
        convergence: vec![],
        gravity: None,
        provenance: None,
        adequacy: None,
    }
}

/// Compensating a recording with its own preset errors gives back a perfect IMU's data.
#[test]
fn compensate_with_the_truth_recovers_the_perfect_imu() {
    let dir = scratch("compensate");
    let (raw, compensated, truth_json) = (dir.join("raw.bin"), dir.join("compensated.bin"), dir.join("truth.json"));
    ok(sinscal(["simulate", "--config", "config/short.toml", "--out", s(&raw)]));
    let config = Config::from_file(&workspace().join("config/short.toml")).unwrap();
    let truth = calibration_of(config.errors);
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

/// A recording with the IMU's temperature keeps every reading bit for bit through `convert`
/// (CSV to binary and back), `compensate` and the record tap of its replay, and `convert`
/// and `calibrate --replay` say its range.
#[test]
fn the_temperature_survives_convert_compensate_and_the_record_tap() {
    let dir = scratch("temperature");
    let (_, mut recording) = simulate_short(&dir);
    for sample in &mut recording.samples {
        sample.temperature_c = 20.0 + 15.0 * (1.0 - (-sample.time_s / 170.0).exp());
    }
    recording.metadata.has_temperature = true;
    let bits = |recording: &Recording| recording.samples.iter().map(|s| s.temperature_c.to_bits()).collect::<Vec<_>>();
    let (csv, bin, back, compensated) = (dir.join("warm.csv"), dir.join("warm.bin"), dir.join("back.csv"), dir.join("compensated.csv"));
    write_csv(&csv, &recording, CsvForm::Increments).unwrap();
    let output = ok(sinscal(["convert", s(&csv), s(&bin)]));
    let range = sinscal::recording::describe_temperature(sinscal::model::thermal::TemperatureSpan::of(recording.samples.iter().map(|s| s.temperature_c)));
    assert!(String::from_utf8_lossy(&output.stderr).contains(&range), "no {range:?} in {}", String::from_utf8_lossy(&output.stderr));
    let binary = sinscal::recording::read_binary(&bin).unwrap();
    assert_eq!((binary.metadata.has_temperature, bits(&binary)), (true, bits(&recording)));
    assert_eq!(binary.samples, recording.samples);
    ok(sinscal(["convert", s(&bin), s(&back)]));
    let text = sinscal::recording::read_csv(&back, &Default::default()).unwrap();
    assert_eq!((text.metadata.has_temperature, bits(&text)), (true, bits(&recording)));
    assert_eq!(text.samples, recording.samples);
    let truth = dir.join("truth.json");
    let config = Config::from_file(&workspace().join("config/short.toml")).unwrap();
    std::fs::write(&truth, serde_json::to_string(&calibration_of(config.errors)).unwrap()).unwrap();
    ok(sinscal(["compensate", "--calibration", s(&truth), s(&bin), s(&compensated)]));
    let compensated = sinscal::recording::read_csv(&compensated, &Default::default()).unwrap();
    assert_eq!((compensated.metadata.has_temperature, bits(&compensated)), (true, bits(&recording)));
    let tap = dir.join("tap.bin");
    let output = ok(sinscal(["calibrate", "--replay", s(&bin), "--record", s(&tap), "--json", s(&dir.join("replayed.json"))]));
    assert!(String::from_utf8_lossy(&output.stderr).contains(&format!("528.0 s, {range}")), "{}", String::from_utf8_lossy(&output.stderr));
    let tapped = sinscal::recording::read_binary(&tap).unwrap();
    assert_eq!((tapped.metadata.has_temperature, bits(&tapped)), (true, bits(&recording)));
    let _ = std::fs::remove_dir_all(dir);
}

/// The worst and the rms difference of the velocity increments of `recording` from `reference`, m/s.
fn dvel_difference(recording: &[sinscal::stages::messages::ImuSample], reference: impl IntoIterator<Item = sinscal::stages::messages::ImuSample>) -> (f64, f64) {
    let (mut worst, mut sum_squares, mut count): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for (got, want) in recording.iter().zip(reference) {
        for axis in 0..3 {
            let difference = (got.dvel_m_per_s[axis] - want.dvel_m_per_s[axis]).abs();
            (worst, sum_squares, count) = (worst.max(difference), sum_squares + difference * difference, count + 1.0);
        }
    }
    (worst, (sum_squares / count).sqrt())
}

/// A result of the extended model (inner lever arms, accelerometer delay) applied by
/// `compensate` undoes the size effect and the time offset of a recording made with them:
/// what is left is a small fraction of what the 24 parameters alone leave. The compensator
/// aligns the streams causally (with the accelerometers late it delays the gyros' stream to
/// theirs), so the reference is a perfect IMU whose accelerometers are as late, compared on the
/// velocity increments, where the size effect is.
/// Measured (`cargo test --release -p sinscal-services --test replay compensate_undoes -- --nocapture`):
/// rms 2.8e-6 m/s left by the 24 parameters alone, 9.5e-9 with the geometry; worst 3.2e-5 and 2.9e-6.
#[test]
fn compensate_undoes_the_lever_arms_and_the_time_offset() {
    let dir = scratch("compensate-geometry");
    let text = std::fs::read_to_string(workspace().join("config/short.toml")).unwrap();
    let scheme = workspace().join("config/schemes/short.toml");
    let text = text.replace("scheme = \"schemes/short.toml\"", &format!("scheme = {:?}", scheme.display().to_string()))
        + "\n[geometry]\ninner_lever_arm_m = { x = [0.03, 0.01, -0.01], y = [-0.01, 0.03, 0.01] }\naccel_delay_s = 0.0005\n";
    let config_path = dir.join("turntable.toml");
    std::fs::write(&config_path, text).unwrap();
    let (raw, only_24, both) = (dir.join("raw.bin"), dir.join("only_24.bin"), dir.join("both.bin"));
    ok(sinscal(["simulate", "--config", s(&config_path), "--out", s(&raw)]));
    let config = Config::from_file(&config_path).unwrap();
    let (paper_json, extended_json) = (dir.join("paper.json"), dir.join("extended.json"));
    std::fs::write(&paper_json, serde_json::to_string(&calibration_of(config.errors)).unwrap()).unwrap();
    let extended = calibration_of(config.errors.with_geometry(&config.geometry()));
    std::fs::write(&extended_json, serde_json::to_string(&extended).unwrap()).unwrap();
    ok(sinscal(["compensate", "--calibration", s(&paper_json), s(&raw), s(&only_24)]));
    ok(sinscal(["compensate", "--calibration", s(&extended_json), s(&raw), s(&both)]));
    let mut perfect = config.clone();
    perfect.errors = ParameterSet::default();
    perfect.geometry.inner_lever_arm_m = Default::default();
    let (worst_24, rms_24) = dvel_difference(&sinscal::recording::read_binary(&only_24).unwrap().samples, perfect.simulator().unwrap());
    let (worst_both, rms_both) = dvel_difference(&sinscal::recording::read_binary(&both).unwrap().samples, perfect.simulator().unwrap());
    let said = format!(
        "velocity-increment difference from the reference (worst, rms), m/s: 24 parameters {worst_24:e}, {rms_24:e}; with the geometry {worst_both:e}, {rms_both:e}"
    );
    eprintln!("{said}");
    // The worst samples are where the turntable's angular acceleration jumps (ramp ends), which
    // a causal estimate of dw/dt from the gyro data sees one sample late.
    assert!(rms_24 > 1e-8 && rms_both < 0.05 * rms_24 && worst_both < 0.2 * worst_24, "{said}");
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
    // A recording's own site out of range is that file's header field, not an option.
    let mut south_pole = sinscal::recording::read_csv(&ok_csv, &Default::default()).unwrap();
    (south_pole.metadata.latitude_deg, south_pole.metadata.height_m) = (Some(91.0), Some(0.0));
    let bin = dir.join("lat91.bin");
    sinscal::recording::write_binary(&bin, &south_pole).unwrap();
    let output = sinscal(["calibrate", "--replay", s(&bin), "--transport", "in-process"]);
    assert!(!String::from_utf8_lossy(&output.stderr).contains("--latitude"), "{}", String::from_utf8_lossy(&output.stderr));
    fails_with(output, &["lat91.bin", "header", "latitude_deg 91", "+-89 deg"]);
    let csv_91 = dir.join("lat91.csv");
    std::fs::write(&csv_91, format!("# latitude_deg: 91\n{}", std::fs::read_to_string(&ok_csv).unwrap())).unwrap();
    fails_with(sinscal(["calibrate", "--replay", s(&csv_91), "--transport", "in-process"]), &["lat91.csv", "line 1", "latitude_deg: 91", "+-89 deg"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// A uniform value in [-1, 1) for sample `k` (a low-discrepancy sequence: deterministic).
fn uniform(k: usize) -> f64 {
    2.0 * ((k as f64 * 0.618_033_988_749_895 + 0.5).fract()) - 1.0
}

/// Write `recording` as CSV with +-`amplitude_s` uniform jitter on its time stamps.
fn write_jittered(recording: &Recording, amplitude_s: f64, path: &Path) {
    let mut jittered = recording.clone();
    for (k, sample) in jittered.samples.iter_mut().enumerate() {
        sample.time_s += amplitude_s * uniform(k);
    }
    write_csv(path, &jittered, CsvForm::Increments).unwrap();
}

/// `config/short.toml` simulated to `short.bin` in `dir`, and read back.
fn simulate_short(dir: &Path) -> (PathBuf, Recording) {
    let bin = dir.join("short.bin");
    ok(sinscal(["simulate", "--config", "config/short.toml", "--out", s(&bin)]));
    let recording = sinscal::recording::read_binary(&bin).unwrap();
    (bin, recording)
}

fn worst_relative_error(path: &Path) -> f64 {
    let truth = ParameterSet::paper_preset().to_array();
    result(path).estimate.to_array().iter().zip(truth).map(|(e, t)| ((e - t) / t).abs()).fold(0.0, f64::max)
}

/// A logger's +-50 us jitter on the paper's swing recording: the step comes from the whole
/// file and every interval is the nominal one, so it calibrates as the clean recording
/// does (the median of the first 100 steps gave a 228 % error). The CSV's site comments
/// stand in for --latitude / --height. Jitter beyond the tolerance is refused.
#[test]
fn jittered_time_stamps_calibrate_like_clean_ones() {
    let dir = scratch("jitter");
    let (bin, csv, out) = (dir.join("swing.bin"), dir.join("jittered.csv"), dir.join("jittered.json"));
    ok(sinscal(["simulate", "--config", "config/swing.toml", "--out", s(&bin)]));
    let recording = sinscal::recording::read_binary(&bin).unwrap();
    write_jittered(&recording, 50e-6, &csv);
    let output = ok(sinscal(["calibrate", "--replay", s(&csv), "--align-seconds", "600", "--transport", "in-process", "--json", s(&out)]));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("100 Hz, time stamps jitter rms 2.89e-5 s, max 5.00e-5 s"), "{stderr}");
    assert!(stderr.contains("latitude 34 deg (from the recording)"), "{stderr}");
    let worst = worst_relative_error(&out);
    assert!(worst < 1e-4, "worst relative error {worst:e}");
    // The given rate is the step; a wrong one is refused.
    let (_, short) = simulate_short(&dir);
    let short_csv = dir.join("short.csv");
    write_jittered(&short, 50e-6, &short_csv);
    ok(sinscal(["convert", s(&short_csv), s(&dir.join("given.bin")), "--rate-hz", "100"]));
    fails_with(sinscal(["convert", s(&short_csv), s(&dir.join("given.bin")), "--rate-hz", "100.01"]), &["short.csv", "given sample rate 100.01 Hz"]);
    write_jittered(&short, 1.5e-3, &short_csv);
    fails_with(sinscal(["calibrate", "--replay", s(&short_csv), "--transport", "in-process"]), &["short.csv", "jitter by up to 1.500e-3 s", "beyond the tolerated 10 %"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// Accelerometers in g or gyros in deg/s read as SI: the still stretch says which unit is
/// wrong and which option fixes it, in `calibrate` and in `convert`; units given explicitly
/// are honoured with a warning.
#[test]
fn wrong_units_are_found_in_the_still_stretch() {
    let dir = scratch("units");
    let (_, recording) = simulate_short(&dir);
    let (in_g, in_deg) = (dir.join("in_g.csv"), dir.join("in_deg.csv"));
    let mut g = recording.clone();
    g.samples.iter_mut().for_each(|s| s.dvel_m_per_s = s.dvel_m_per_s.map(|v| v / STANDARD_GRAVITY_M_PER_S2));
    write_csv(&in_g, &g, CsvForm::Rates).unwrap();
    let mut deg = recording.clone();
    deg.samples.iter_mut().for_each(|s| s.dtheta_rad = s.dtheta_rad.map(|v| v / DEG));
    write_csv(&in_deg, &deg, CsvForm::Rates).unwrap();
    fails_with(sinscal(["calibrate", "--replay", s(&in_g), "--transport", "in-process"]), &["in_g.csv", "specific force", "--accel-units g"]);
    fails_with(sinscal(["convert", s(&in_g), s(&dir.join("out.bin"))]), &["in_g.csv", "--accel-units g"]);
    ok(sinscal(["convert", s(&in_g), s(&dir.join("out.bin")), "--accel-units", "g"]));
    fails_with(sinscal(["calibrate", "--replay", s(&in_deg), "--transport", "in-process"]), &["in_deg.csv", "angular rate", "--gyro-units deg/s"]);
    fails_with(sinscal(["convert", s(&in_deg), s(&dir.join("out.bin"))]), &["in_deg.csv", "--gyro-units deg/s"]);
    // Units the user gives are the user's word: read in them, the odd still level a warning
    // that names the unit the data fit; the sensor left at the default is still checked.
    let given = ok(sinscal(["convert", s(&in_g), s(&dir.join("given.bin")), "--accel-units", "m/s2"]));
    let warning = String::from_utf8_lossy(&given.stderr);
    assert!(warning.contains("in_g.csv") && warning.contains("--accel-units g") && warning.contains("read as given (--accel-units m/s2)"), "{warning}");
    fails_with(sinscal(["convert", s(&in_deg), s(&dir.join("out.bin")), "--accel-units", "m/s2"]), &["in_deg.csv", "--gyro-units deg/s"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// Settings that make no physical sense are refused, naming the setting.
#[test]
fn nonsense_windows_presets_and_periods_are_refused() {
    let dir = scratch("nonsense");
    let (bin, _) = simulate_short(&dir);
    fails_with(sinscal(["calibrate", "--replay", s(&bin), "--align-seconds", "99999", "--transport", "in-process"]), &["--align-seconds 99999", "beyond the data"]);
    fails_with(sinscal(["calibrate", "--replay", s(&bin), "--align-seconds", "10", "--transport", "in-process"]), &["--align-seconds 10", "at least 60 s"]);
    let text = std::fs::read_to_string(workspace().join("config/short.toml")).unwrap();
    let config = dir.join("bad.toml");
    std::fs::write(&config, text.replacen("period_s = 8.0", "period_s = 0.001", 1)).unwrap();
    fails_with(sinscal(["calibrate", "--config", s(&config), "--transport", "in-process"]), &["bad.toml", "swing.pitch.period_s", "at least 0.5 s"]);
    std::fs::write(&config, text.replacen("gyro_scale_ppm = [150.0,", "gyro_scale_ppm = [99999.0,", 1)).unwrap();
    fails_with(sinscal(["calibrate", "--config", s(&config), "--transport", "in-process"]), &["bad.toml", "Kg_x", "10000 ppm"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// A calibration whose accelerometer quadratic has no real root for a sample is refused,
/// naming the sample, instead of clamping it.
#[test]
fn compensate_refuses_a_quadratic_without_a_real_root() {
    let dir = scratch("noroot");
    let (raw, out, calibration) = (dir.join("raw.bin"), dir.join("out.bin"), dir.join("bad.json"));
    ok(sinscal(["simulate", "--config", "config/short.toml", "--out", s(&raw)]));
    let mut estimate = ParameterSet::default();
    // 4 Da f > (1 + Ka)^2 at f = 9.8 m/s^2 along z: Da = -0.05 s^2/m.
    estimate.accel_quadratic_micro_s2_per_m[2] = -5e4;
    std::fs::write(&calibration, serde_json::to_string(&calibration_of(estimate)).unwrap()).unwrap();
    fails_with(sinscal(["compensate", "--calibration", s(&calibration), s(&raw), s(&out)]), &["raw.bin", "sample 0", "accelerometer z", "no real root"]);
    assert!(!out.exists(), "nothing written");
    let _ = std::fs::remove_dir_all(dir);
}

/// The site's gravity (every Ka carries its error as dg/g): `--gravity` reaches the navigator and estimator processes
/// (iceoryx2 gives the in-process estimate exactly), `sinscal simulate --gravity` stamps it
/// into a recording's header (binary) or comment (CSV) and a replay takes it from there,
/// and the result says which gravity was used and where it came from.
#[test]
fn the_site_gravity_reaches_every_service_and_the_result_says_where_it_came_from() {
    let dir = scratch("gravity");
    let config = Config::from_file(&workspace().join("config/short.toml")).unwrap();
    let site_gravity = config.normal_gravity_m_s2() + 60.0 * sinscal::maths::units::MICRO_G;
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
    // A simulation's data were made with the gravity it navigates on: one line, no anomaly paragraph.
    assert!(stdout.contains("normal formula (WGS-84)") && !stdout.contains("moves every Ka"), "{stdout}");
    let (given, stdout) = calibrate(&["--transport", "in-process", "--gravity", &g], "given.json");
    assert_eq!((given.gravity.unwrap().source, given.gravity.unwrap().m_s2), (GravitySource::CommandLine, site_gravity));
    assert!(stdout.contains("(command line), +58.8 mGal (+60.0 ug) from normal gravity"), "{stdout}");
    assert_ne!(given.estimate, normal.estimate, "the gravity given changes nothing");
    let (processes, _) = calibrate(&["--gravity", &g], "processes.json");
    assert_eq!(processes.estimate, given.estimate, "iceoryx2 services did not get --gravity");
    for (name, extra) in [("short.bin", vec![]), ("short.csv", vec!["--latitude", "34", "--height", "400"])] {
        let recording = dir.join(name);
        ok(sinscal(["simulate", "--config", "config/short.toml", "--gravity", &g, "--out", s(&recording)]));
        let mut args = vec!["--replay", s(&recording), "--model", "paper", "--align-seconds", "120", "--transport", "in-process"];
        args.extend(extra);
        let (replayed, _) = calibrate(&args, "replayed.json");
        assert_eq!(replayed.gravity.unwrap().source, GravitySource::RecordingHeader, "{name}");
        assert_eq!(replayed.estimate, given.estimate, "{name}");
    }
    fails_with(sinscal(["calibrate", "--config", "config/short.toml", "--gravity", "98.1", "--transport", "in-process"]), &["--gravity 98.1", "normal gravity"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// PSINS's ring-laser-gyro record (`../shared/realdata`, skipped when absent) has no rotation:
/// `calibrate` says so; forced on a stated window it runs, fails its adequacy checks, and
/// marks every parameter, the extended model's geometry included, NOT CALIBRATED.
#[test]
fn a_record_without_rotation_is_said_to_determine_nothing() {
    let record = workspace().join("../shared/realdata/psins_lasergyro/lasergyro.imu");
    if !record.exists() {
        println!("skipped: {} is absent", record.display());
        return;
    }
    let out = sinscal(["calibrate", "--replay", s(&record), "--transport", "in-process"]);
    fails_with(out, &["no rotation in the record", "nothing in it can be calibrated"]);
    let out = sinscal(["calibrate", "--replay", s(&record), "--transport", "in-process", "--align-seconds", "300"]);
    assert!(!out.status.success(), "a record that determines nothing must not pass");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let listed = stdout.lines().find(|l| l.starts_with("NOT CALIBRATED")).unwrap_or_else(|| panic!("no NOT CALIBRATED line: {stdout}"));
    for name in ["Bg_x", "Ka_z", "Lx_x", "tau", "l_z"] {
        assert!(listed.contains(name), "{name} not listed: {listed}");
    }
    for row in stdout.lines().filter(|l| l.starts_with("Lx_x ") || l.starts_with("l_z ") || l.starts_with("tau ")) {
        assert!(row.contains("NOT CALIBRATED"), "a number printed for a state the data do not determine: {row}");
    }
}

/// The MPU6050 recording (`../shared/realdata`, skipped when absent): too few poses with
/// quiet gyros, so `--scheme detect` says so and fits the accelerometers' poses; its result,
/// with a -0.11 g accelerometer bias, is read back by `compensate`; `convert` reads it in the
/// units given.
#[test]
fn a_hand_placed_mems_record_falls_back_to_the_accelerometers_poses_and_compensates() {
    let record = workspace().join("../shared/realdata/mpu6050/example_data_calibration.csv");
    if !record.exists() {
        println!("skipped: {} is absent", record.display());
        return;
    }
    let dir = scratch("mpu6050");
    let (json, out) = (dir.join("r.json"), dir.join("c.csv"));
    let units = ["--gyro-units", "counts:0:131:deg/s", "--accel-units", "counts:0:16384:g"];
    let output = ok(sinscal(["calibrate", "--replay", s(&record), "--scheme", "detect", "--json", s(&json)].into_iter().chain(units)));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("record at least 6 poses") && stderr.contains("the accelerometers alone find 10 still poses"), "{stderr}");
    ok(sinscal(["compensate", "--calibration", s(&json)].into_iter().chain(units).chain([s(&record), s(&out)])));
    // `convert` honours the units given; its units check reads the 37 s still the record opens
    // with (not a fixed 60 s reaching into the first hand move) and only warns of the MEMS
    // levels (|f| 0.91 g, the gyros 839 Earth rates), suggesting no other unit for counts.
    let converted = ok(sinscal(["convert", s(&record), s(&dir.join("r.bin"))].into_iter().chain(units)));
    let stderr = String::from_utf8_lossy(&converted.stderr);
    assert!(stderr.contains("(the first 37.4 s, 3736 samples)") && stderr.contains("read as given (--gyro-units counts:0:131:deg/s)"), "{stderr}");
    assert!(!stderr.contains("look like"), "a unit suggested for raw counts: {stderr}");
    let _ = std::fs::remove_dir_all(dir);
}
