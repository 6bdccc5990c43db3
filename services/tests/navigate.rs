//! `sinscal navigate` and `sinscal export` end to end: a calibration proven by navigating
//! with it (the paper's Fig. 5), bad inputs refused, the C header agreeing with the Rust
//! compensator, and a real result valid against `docs/result.schema.json`.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::Vector3;
use serde_json::Value;
use sinscal::model::errors::{ParameterSet, SensorErrors};
use sinscal::model::geometry::ImuGeometry;
use sinscal::stages::compensator::Compensator;
use sinscal::stages::messages::{ImuSample, NO_TEMPERATURE_C};

mod common;
use common::{fails_with, ok, s, sinscal, workspace};

fn scratch(name: &str) -> PathBuf {
    common::scratch("navigate", name)
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The figures of `sinscal navigate` with `calibration` (JSON).
fn navigate_json(dir: &Path, recording: &Path, calibration: &Path) -> Value {
    let out = dir.join("navigate.json");
    ok(sinscal(["navigate", "--calibration", s(calibration), "--recording", s(recording), "--json", s(&out)]));
    json(&out)
}

/// Final horizontal position errors (raw, compensated) of `sinscal navigate` with `calibration`.
fn navigate(dir: &Path, recording: &Path, calibration: &Path) -> (f64, f64) {
    let figures = navigate_json(dir, recording, calibration);
    assert_eq!(figures["attitude_reference"], "truth", "the header names config/validation.toml");
    for side in ["raw", "compensated"] {
        for field in ["max_horizontal_position_error_m", "max_velocity_error_m_s", "max_attitude_drift_arcsec", "position_error_ratio"] {
            assert!(figures[side][field].is_number(), "{side}.{field} in {figures}");
        }
    }
    let final_error = |side: &str| figures[side]["final_horizontal_position_error_m"].as_f64().unwrap();
    (final_error("raw"), final_error("compensated"))
}

/// On the validation recording (paper preset errors, no noise, an hour still after a turn),
/// the horizontal position error after the hour, compensated with the noisy realistic run's
/// calibration, is at least 10x smaller than raw; with the noise-free paper (swing-base)
/// calibration at least 1000x. Measured: raw 7452 m; realistic 41 m (182x); paper 1.7 mm (4.3e6x).
#[test]
fn navigating_with_the_calibration_shrinks_the_position_error() {
    let dir = scratch("fig5");
    let recording = dir.join("validation.bin");
    ok(sinscal(["simulate", "--config", "config/validation.toml", "--out", s(&recording)]));
    // The realistic result last: the drift comparison below needs its 3 arcsec, not the
    // noise-free swing result's 1e-4 arcsec (the floor, where either reference can be larger).
    for (config, factor) in [("config/swing.toml", 1000.0), ("config/realistic.toml", 10.0)] {
        let result = dir.join("result.json");
        ok(sinscal(["calibrate", "--config", config, "--transport", "in-process", "--json", s(&result)]));
        let (raw, compensated) = navigate(&dir, &recording, &result);
        assert!(raw > 1000.0, "{config}: raw error {raw} m: the validation case does not excite the errors");
        assert!(raw >= factor * compensated, "{config}: raw {raw} m, compensated {compensated} m: less than {factor}x");
    }
    // Without truth (a header naming no config): the same positions, the drift over still stretches only.
    let csv = dir.join("validation.csv");
    ok(sinscal(["convert", s(&recording), s(&csv)]));
    let text = std::fs::read_to_string(&csv).unwrap().replacen("# source: sinscal simulate --config config/validation.toml", "# source: a lab", 1);
    std::fs::write(&csv, text).unwrap();
    let result = dir.join("result.json");
    let (with_truth, without) = (navigate_json(&dir, &recording, &result), navigate_json(&dir, &csv, &result));
    assert_eq!(without["attitude_reference"], "still_since_last_motion");
    assert_eq!(with_truth["compensated"]["max_horizontal_position_error_m"], without["compensated"]["max_horizontal_position_error_m"]);
    let drift = |figures: &Value| figures["compensated"]["max_attitude_drift_arcsec"].as_f64().unwrap();
    assert!(drift(&without) > 0.0 && drift(&without) <= drift(&with_truth), "drift {} without truth, {} with", drift(&without), drift(&with_truth));
    let _ = std::fs::remove_dir_all(dir);
}

/// A missing recording, a result of the wrong shape, a recording too short to align and a
/// recording without temperature for a thermal calibration are refused with a message naming
/// the problem, never a panic.
#[test]
fn bad_navigate_inputs_are_refused() {
    let dir = scratch("bad");
    let good = dir.join("good.json");
    std::fs::write(&good, serde_json::json!({ "estimate": ParameterSet::paper_preset() }).to_string()).unwrap();
    let missing = dir.join("missing.bin");
    fails_with(sinscal(["navigate", "--calibration", s(&good), "--recording", s(&missing)]), &["missing.bin"]);
    let wrong = dir.join("wrong.json");
    let mut estimate = serde_json::to_value(ParameterSet::paper_preset()).unwrap();
    estimate["gyro_scale_ppm"] = serde_json::json!([1.0, 2.0]);
    std::fs::write(&wrong, serde_json::json!({ "estimate": estimate }).to_string()).unwrap();
    let short = dir.join("short.csv");
    let mut text = String::from("time_s,dtheta_x,dtheta_y,dtheta_z,dvel_x,dvel_y,dvel_z\n");
    for k in 1..=6050 {
        text += &format!("{},0,6.05e-7,4.08e-7,0,0,0.0979526\n", k as f64 * 0.01);
    }
    std::fs::write(&short, text).unwrap();
    fails_with(sinscal(["navigate", "--calibration", s(&wrong), "--recording", s(&short)]), &["wrong.json", "estimate.gyro_scale_ppm"]);
    fails_with(sinscal(["navigate", "--calibration", s(&dir.join("none.json")), "--recording", s(&short)]), &["none.json"]);
    fails_with(sinscal(["navigate", "--calibration", s(&good), "--recording", s(&short), "--latitude", "34", "--height", "400"]), &["short.csv"]);
    let with_window =
        |seconds: &str| sinscal(["navigate", "--calibration", s(&good), "--recording", s(&short), "--latitude", "34", "--height", "400", "--align-seconds", seconds]);
    fails_with(with_window("100"), &["--align-seconds 100: beyond the data (60.50 s)"]);
    fails_with(with_window("60"), &["short.csv", "too short to align and navigate: 60.50 s of data"]);
    // A calibration with a thermal model needs each sample's temperature.
    let thermal = dir.join("thermal.json");
    let mut result = serde_json::json!({ "estimate": ParameterSet::paper_preset() });
    result["estimate"]["thermal"] = serde_json::json!({ "reference_c": 25, "per_c": { "gyro_bias_deg_per_h": [0.001, 0, 0] } });
    std::fs::write(&thermal, result.to_string()).unwrap();
    fails_with(
        sinscal(["navigate", "--calibration", s(&thermal), "--recording", s(&short), "--latitude", "34", "--height", "400", "--align-seconds", "60"]),
        &["the calibration has a thermal model (estimate.thermal) but", "short.csv has no temperature_c column"],
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// `sinscal export --c-header` of `calibration` into `dir`, `program` (C, including
/// "sinscal_calibration.h") compiled with it and run on `input`: its output lines as numbers.
fn exported_c_output(dir: &Path, calibration: &Path, program: &Path, input: &str) -> Vec<Vec<f64>> {
    let header = dir.join("sinscal_calibration.h");
    ok(sinscal(["export", "--calibration", s(calibration), "--c-header", s(&header)]));
    let binary = dir.join("apply");
    ok(Command::new("cc").args(["-std=c99", "-Wall", "-Werror", "-O2", "-o", s(&binary), s(program), "-lm"]).output().unwrap());
    let mut child = Command::new(&binary).stdin(std::process::Stdio::piped()).stdout(std::process::Stdio::piped()).spawn().unwrap();
    std::io::Write::write_all(child.stdin.as_mut().unwrap(), input.as_bytes()).unwrap();
    let output = ok(child.wait_with_output().unwrap());
    String::from_utf8(output.stdout).unwrap().lines().map(|l| l.split(' ').map(|x| x.parse().unwrap()).collect()).collect()
}

/// A turning and accelerating IMU: mean rate and specific force (rad/s, m/s^2) of `count` samples.
fn turning_samples(count: usize) -> Vec<[f64; 6]> {
    (0..count)
        .map(|k| {
            let p = k as f64 * 0.41;
            [0.2 * p.sin(), -0.1 * p.cos(), 0.05 + 0.3 * (2.0 * p).sin(), 3.0 * p.cos(), -2.0 * p.sin(), 9.8 * (0.5 * p).cos()]
        })
        .collect()
}

/// The header of a calibration with a cubic thermal model (every one of the 24 changing,
/// reference 20 C, with inner lever arms): `sinscal_compensate_at` and
/// `sinscal_compensate_stream_at` at temperatures from -30 to +70 C (the reference among them)
/// agree with `Compensator::with_thermal` to 1e-13, and a NaN temperature is refused (-1).
/// Skipped only when no C compiler is found.
#[test]
fn the_c_header_applies_the_thermal_model_as_the_rust_compensator() {
    use sinscal::model::thermal::{ThermalGroups, ThermalModel};
    if Command::new("cc").arg("--version").output().is_err() {
        eprintln!("no C compiler (cc): skipped");
        return;
    }
    const DT_S: f64 = 0.01;
    let dir = scratch("c-thermal");
    let estimate = ParameterSet::from_array(&ParameterSet::paper_preset().to_array().map(|v| 10.0 * v));
    // Per C^k, each of the 24 a few per mille of the preset per C, smaller for higher powers.
    let terms: Vec<[f64; 27]> = (1..=3)
        .map(|k| {
            let p = ParameterSet::from_array(&std::array::from_fn(|j| estimate.to_array()[j] * (0.004 + 0.001 * (j % 5) as f64) * [1.0, -0.05, 0.002][k - 1]));
            SensorErrors::from_parameters(&p).to_state()
        })
        .collect();
    let written = ThermalModel { reference_c: 20.0, terms }.to_terms(ThermalGroups::ALL);
    let model = written.to_model().unwrap();
    let geometry = ImuGeometry { inner_lever_arm_x_m: Vector3::new(0.03, -0.01, 0.02), inner_lever_arm_y_m: Vector3::new(-0.02, 0.04, 0.01), ..ImuGeometry::default() };
    let mut result = serde_json::json!({ "estimate": estimate });
    result["estimate"]["thermal"] = serde_json::to_value(written).unwrap();
    result["estimate"]["inner_lever_arm_m"] = serde_json::json!({ "x": geometry.inner_lever_arm_x_m.as_slice(), "y": geometry.inner_lever_arm_y_m.as_slice() });
    result["estimate"]["accel_delay_s"] = 0.0.into();
    let calibration = dir.join("calibration.json");
    std::fs::write(&calibration, result.to_string()).unwrap();
    let program = dir.join("apply.c");
    std::fs::write(
        &program,
        r#"#include <stdio.h>
#include "sinscal_calibration.h"
int main(void) {
    double t, wm[3], fm[3], w[3], f[3], ws[3], fs[3];
    struct sinscal_stream stream;
    sinscal_stream_init(&stream);
    if (SINSCAL_THERMAL_ORDER != 3 || SINSCAL_THERMAL_REFERENCE_C != 20.0) return 4;
    while (scanf("%lf %lf %lf %lf %lf %lf %lf", &t, &wm[0], &wm[1], &wm[2], &fm[0], &fm[1], &fm[2]) == 7) {
        if (sinscal_compensate_at(NAN, wm, fm, w, f) != -1) return 3;
        if (sinscal_compensate_at(t, wm, fm, w, f) != 0 || sinscal_compensate_stream_at(&stream, 0.01, t, wm, fm, ws, fs) != 0) return 2;
        printf("%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", w[0], w[1], w[2], f[0], f[1], f[2], ws[0], ws[1], ws[2], fs[0], fs[1], fs[2]);
    }
    return 0;
}
"#,
    )
    .unwrap();
    let samples = turning_samples(40);
    let temperatures: Vec<f64> = (0..samples.len()).map(|k| if k % 7 == 3 { 20.0 } else { -30.0 + 100.0 * ((k as f64 * 0.37).sin() * 0.5 + 0.5) }).collect();
    let input: String = samples.iter().zip(&temperatures).map(|(v, t)| format!("{t:e} ") + &v.map(|x| format!("{x:e}")).join(" ") + "\n").collect();
    let lines = exported_c_output(&dir, &calibration, &program, &input);
    assert_eq!(lines.len(), samples.len());
    let errors = SensorErrors::from_parameters(&estimate);
    let mut per_sample = Compensator::new(errors).with_thermal(model.clone());
    let mut stream = Compensator::new(errors).with_thermal(model).with_geometry(geometry);
    for ((sample, temperature_c), c) in samples.iter().zip(&temperatures).zip(&lines) {
        let raw = ImuSample {
            seq: 0,
            time_s: 1.0,
            dt_s: DT_S,
            dtheta_rad: [sample[0], sample[1], sample[2]].map(|x| x * DT_S),
            dvel_m_per_s: [sample[3], sample[4], sample[5]].map(|x| x * DT_S),
            temperature_c: *temperature_c,
        };
        let means = |out: ImuSample| -> Vec<f64> { out.dtheta_rad.iter().chain(&out.dvel_m_per_s).map(|x| x / DT_S).collect() };
        let plain = means(Compensator::new(errors).process(&raw));
        let rust: Vec<f64> = means(per_sample.process(&raw)).into_iter().chain(means(stream.process(&raw))).collect();
        assert_eq!(*temperature_c == 20.0, plain == rust[..6], "at {temperature_c} C the model must change the sample, at the reference not");
        for (r, c) in rust.iter().zip(c) {
            assert!((r - c).abs() <= 1e-13 * r.abs().max(1e-3), "C {c} vs Rust {r} at {temperature_c} C for {sample:?}");
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The generated C header, compiled with `cc` and applied to samples, gives what the Rust
/// compensator gives (to 1e-14 relative: the same operations, in the same order): the
/// per-sample `sinscal_compensate` against `Compensator::new`, and the streaming
/// `sinscal_compensate_stream` of an extended-model result (inner lever arms, the
/// accelerometers late and then ahead) against `Compensator::with_geometry`, the second
/// time with a MEMS result's gyro g-sensitivity as well. Skipped only when no C compiler is
/// found.
#[test]
fn the_c_header_compensates_as_the_rust_compensator() {
    if Command::new("cc").arg("--version").output().is_err() {
        eprintln!("no C compiler (cc): skipped");
        return;
    }
    const DT_S: f64 = 0.01;
    let dir = scratch("c");
    let estimate = ParameterSet::from_array(&ParameterSet::paper_preset().to_array().map(|v| 10.0 * v));
    let program = dir.join("apply.c");
    std::fs::write(
        &program,
        "#include <stdio.h>\n#include \"sinscal_calibration.h\"\nint main(void) {\n  double wm[3], fm[3], w[3], f[3], ws[3], fs[3];\n\
         struct sinscal_stream stream;\n  sinscal_stream_init(&stream);\n\
         while (scanf(\"%lf %lf %lf %lf %lf %lf\", &wm[0], &wm[1], &wm[2], &fm[0], &fm[1], &fm[2]) == 6) {\n\
         if (sinscal_compensate(wm, fm, w, f) != 0 || sinscal_compensate_stream(&stream, 0.01, wm, fm, ws, fs) != 0) return 2;\n\
         printf(\"%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\\n\",\n\
         w[0], w[1], w[2], f[0], f[1], f[2], ws[0], ws[1], ws[2], fs[0], fs[1], fs[2]);\n  }\n  return 0;\n}\n",
    )
    .unwrap();
    let samples = turning_samples(40);
    let input: String = samples.iter().map(|v| v.map(|x| format!("{x:e}")).join(" ") + "\n").collect();
    // deg/h per g: row gyro i, column specific force j (a MEMS gyro's size).
    let g_rows = [[17.2, 1.0, -17.8], [16.7, 21.1, 25.6], [-0.2, -14.0, 10.2]];
    for (accel_delay_s, g_sensitivity) in [(5e-4, None), (-3e-4, Some(g_rows))] {
        let geometry = ImuGeometry {
            inner_lever_arm_x_m: Vector3::new(0.03, -0.01, 0.02),
            inner_lever_arm_y_m: Vector3::new(-0.02, 0.04, 0.01),
            accel_delay_s,
            ..ImuGeometry::default()
        };
        let calibration = dir.join("calibration.json");
        let arms = serde_json::json!({ "x": geometry.inner_lever_arm_x_m.as_slice(), "y": geometry.inner_lever_arm_y_m.as_slice() });
        let mut result = serde_json::json!({ "estimate": estimate, "provenance": {"tool": "test"} });
        result["estimate"]["inner_lever_arm_m"] = arms;
        result["estimate"]["accel_delay_s"] = accel_delay_s.into();
        if let Some(rows) = g_sensitivity {
            result["estimate"]["gyro_g_sensitivity_deg_per_h_per_g"] = serde_json::json!(rows);
        }
        std::fs::write(&calibration, result.to_string()).unwrap();
        let lines = exported_c_output(&dir, &calibration, &program, &input);
        assert_eq!(lines.len(), samples.len());
        let errors = SensorErrors::from_parameters(&estimate);
        let g = ParameterSet { gyro_g_sensitivity_deg_per_h_per_g: g_sensitivity, ..estimate }.gyro_g_sensitivity();
        let mut per_sample = Compensator::new(errors).with_gyro_g_sensitivity(g);
        let mut stream = Compensator::new(errors).with_gyro_g_sensitivity(g).with_geometry(geometry);
        for (sample, c) in samples.iter().zip(&lines) {
            let raw = ImuSample {
                seq: 0,
                time_s: 1.0,
                dt_s: DT_S,
                dtheta_rad: [sample[0], sample[1], sample[2]].map(|x| x * DT_S),
                dvel_m_per_s: [sample[3], sample[4], sample[5]].map(|x| x * DT_S),
                temperature_c: NO_TEMPERATURE_C,
            };
            let means = |out: ImuSample| -> Vec<f64> { out.dtheta_rad.iter().chain(&out.dvel_m_per_s).map(|x| x / DT_S).collect() };
            let rust: Vec<f64> = means(per_sample.process(&raw)).into_iter().chain(means(stream.process(&raw))).collect();
            for (r, c) in rust.iter().zip(c) {
                assert!((r - c).abs() <= 1e-13 * r.abs().max(1e-3), "C {c} vs Rust {r} for {sample:?} (delay {accel_delay_s} s, G {g_sensitivity:?})");
            }
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A real result (the short swing case, simulated, with provenance) is valid against
/// `docs/result.schema.json`, and the validator catches a result of the wrong shape.
#[test]
fn a_real_result_is_valid_against_the_schema() {
    let dir = scratch("schema");
    let result = dir.join("result.json");
    ok(sinscal(["calibrate", "--config", "config/short.toml", "--transport", "in-process", "--json", s(&result)]));
    let schema: Value = serde_json::from_str(&std::fs::read_to_string(workspace().join("docs/result.schema.json")).unwrap()).unwrap();
    assert_eq!(schema["$schema"], "https://json-schema.org/draft/2020-12/schema");
    let mut value = json(&result);
    assert!(value["provenance"]["input"]["kind"] == "simulation", "{}", value["provenance"]);
    let validator = jsonschema::draft202012::new(&schema).unwrap_or_else(|error| panic!("docs/result.schema.json is no valid 2020-12 schema: {error}"));
    let errors: Vec<String> = validator.iter_errors(&value).map(|error| format!("{}: {error}", error.instance_path())).collect();
    assert!(errors.is_empty(), "{errors:#?}");
    value["estimate"]["gyro_bias_deg_per_h"] = serde_json::json!([1.0, 2.0]);
    let error = validator.validate(&value).unwrap_err();
    assert_eq!(error.instance_path().to_string(), "/estimate/gyro_bias_deg_per_h", "{error}");
    value["estimate"]["gyro_bias_deg_per_h"] = serde_json::json!([1.0, 2.0, 3.0]);
    value["provenance"]["site"]["latitude_deg"] = serde_json::json!("34");
    assert!(!validator.is_valid(&value));
    let _ = std::fs::remove_dir_all(dir);
}

/// A result calibrated from a recording names it with its SHA-256, the site from its header,
/// the alignment window given and where the noise came from.
#[test]
fn the_provenance_names_the_recording_and_its_hash() {
    let dir = scratch("provenance");
    let (recording, result) = (dir.join("short.bin"), dir.join("result.json"));
    ok(sinscal(["simulate", "--config", "config/short.toml", "--out", s(&recording)]));
    ok(sinscal(["calibrate", "--replay", s(&recording), "--align-seconds", "120", "--arw", "0.001", "--transport", "in-process", "--json", s(&result)]));
    let provenance = &json(&result)["provenance"];
    assert_eq!(provenance["input"]["kind"], "recording");
    assert_eq!(provenance["input"]["path"], s(&recording));
    assert_eq!(provenance["input"]["sha256"], sinscal_services::outputs::result_file::sha256_file(&recording).unwrap().as_str());
    assert_eq!((provenance["site"]["latitude_deg"].as_f64(), provenance["site"]["height_m"].as_f64()), (Some(34.0), Some(400.0)));
    assert_eq!((provenance["alignment"]["seconds"].as_f64(), provenance["alignment"]["source"].as_str()), (Some(120.0), Some("command line")));
    let noise = provenance["noise"]["source"].as_str().unwrap();
    assert!(noise.starts_with("ARW: command line; VRW: ") && noise.contains("still stretch"), "{noise}");
    assert_eq!(provenance["version"], env!("CARGO_PKG_VERSION"));
    let _ = std::fs::remove_dir_all(dir);
}

/// `navigate --plots --report` on the validation recording: the three figures of the
/// paper's Fig. 5 (SVG and PNG), and one self-contained HTML file (no external reference)
/// with the provenance, the recording's SHA-256, the summary and the plots inline; a
/// calibration that does not help, with an extended parameter, gets both warnings.
#[test]
fn navigate_writes_the_plots_and_a_self_contained_report() {
    let dir = scratch("views");
    let recording = dir.join("validation.bin");
    ok(sinscal(["simulate", "--config", "config/validation.toml", "--out", s(&recording)]));
    let result = dir.join("result.json");
    ok(sinscal(["calibrate", "--config", "config/short.toml", "--transport", "in-process", "-q", "--json", s(&result)]));
    let (plots, report) = (dir.join("plots"), dir.join("report.html"));
    ok(sinscal(["navigate", "--calibration", s(&result), "--recording", s(&recording), "--plots", s(&plots), "--report", s(&report)]));
    for name in ["navigation_position_error", "navigation_velocity_error", "navigation_attitude_drift"] {
        for ext in ["svg", "png"] {
            let file = plots.join(format!("{name}.{ext}"));
            assert!(std::fs::metadata(&file).is_ok_and(|m| m.len() > 1000), "{} missing or empty", file.display());
        }
    }
    let html = std::fs::read_to_string(&report).unwrap();
    for external in ["http://", "https://", "src=", "<link", "<script"] {
        assert!(!html.contains(external), "the report holds {external:?}");
    }
    let sha = sinscal_services::outputs::result_file::sha256_file(&recording).unwrap();
    for needle in [sha.as_str(), s(&recording), "calibration config", "config/short.toml", "raw / compensated", "class=\"ok\""] {
        assert!(html.contains(needle), "no {needle:?} in the report");
    }
    assert!(!html.contains("provenance.input"), "the report's provenance shows dotted JSON keys, not names");
    assert_eq!(html.matches("<svg").count(), 3);
    assert!(!html.contains("class=\"warn\""));
    // No compensation at all (every parameter zero) and an extended parameter: both warnings.
    let useless = dir.join("useless.json");
    let mut estimate = serde_json::to_value(ParameterSet::from_array(&ParameterSet::paper_preset().to_array().map(|_| 0.0))).unwrap();
    estimate["rotation_centre_offset_m"] = serde_json::json!([0.01, 0.0, 0.0]);
    std::fs::write(&useless, serde_json::json!({ "estimate": estimate }).to_string()).unwrap();
    ok(sinscal(["navigate", "--calibration", s(&useless), "--recording", s(&recording), "-q", "--report", s(&report)]));
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(html.contains("is not smaller than the raw one") && html.contains("rotation_centre_offset_m"), "warnings missing");
    let _ = std::fs::remove_dir_all(dir);
}
