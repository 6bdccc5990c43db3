//! A warm-up in one run: the simulated IMU warms from 20 C towards 35 C with its biases and
//! scale factors following the temperature, and the samples carry it (config/warmup.toml).
//! The filter's thermal states find the change per C within their sigma and report the 24 at
//! the reference temperature; a temperature that does not change leaves every coefficient
//! NOT CALIBRATED; a recording with a temperature column turns the thermal states on by itself.

use std::path::PathBuf;

use serde_json::Value;
use sinscal::model::layout::THERMAL_STATE_COUNT;
use sinscal::model::thermal::{ThermalTerms, THERMAL_STATE_NAMES};

mod common;
use common::{ok, s, sinscal, workspace};

fn scratch(name: &str) -> PathBuf {
    common::scratch("warmup", name)
}

/// The filter's twelve thermal states of a result's `thermal` (SI per C).
fn thermal_states(value: &Value) -> [f64; THERMAL_STATE_COUNT] {
    let terms: ThermalTerms = serde_json::from_value(value.clone()).expect("a thermal object");
    let per_c = terms.per_c.expect("a per_c term");
    per_c.filter_states()
}

fn calibrate(config: &str, json: &std::path::Path) -> (Value, String) {
    let output = ok(sinscal(["calibrate", "--config", config, "--transport", "in-process", "--json", s(json)]));
    let text = String::from_utf8_lossy(&output.stdout).to_string() + &String::from_utf8_lossy(&output.stderr);
    (serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap(), text)
}

#[test]
fn a_warm_up_gives_the_change_per_c_within_its_sigma_and_the_24_at_the_reference() {
    let dir = scratch("warm");
    let config = workspace().join("config/warmup.toml");
    let (result, table) = calibrate(s(&config), &dir.join("r.json"));
    assert_eq!(result["estimate"]["thermal"]["reference_c"], 25.0, "{}", result["estimate"]["thermal"]);
    let (estimate, sigma, truth) =
        (thermal_states(&result["estimate"]["thermal"]), thermal_states(&result["sigma"]["thermal"]), thermal_states(&result["truth"]["thermal"]));
    let unobservable: Vec<&str> = result["unobservable"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
    let mut checked = 0;
    for (i, name) in THERMAL_STATE_NAMES.iter().enumerate() {
        if unobservable.contains(name) {
            continue;
        }
        let z = (estimate[i] - truth[i]) / sigma[i];
        assert!(z.abs() < 4.0, "{name}: estimate {} truth {} sigma {} ({z:.2} sigma)\n{table}", estimate[i], truth[i], sigma[i]);
        checked += 1;
    }
    assert_eq!(checked, THERMAL_STATE_COUNT, "thermal states not determined: {unobservable:?}\n{table}");
    // The covariance carries the thermal states after the 24, in the result's units per C,
    // their diagonal the sigma's and their correlations with the 24 there.
    let covariance = &result["covariance"];
    let names: Vec<&str> = covariance["parameters"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
    assert_eq!(names.len(), 24 + THERMAL_STATE_COUNT, "{names:?}");
    let sigma_result = &result["sigma"]["thermal"]["per_c"];
    for (k, (name, group, axis)) in [("Ba_x/C", "accel_bias_ug", 0), ("Kg_z/C", "gyro_scale_ppm", 2), ("Ka_y/C", "accel_scale_ppm", 1)].into_iter().enumerate() {
        let i = names.iter().position(|n| *n == name).unwrap_or_else(|| panic!("no {name} in {names:?}"));
        let variance = covariance["matrix"][i][i].as_f64().unwrap();
        let sigma = sigma_result[group][axis].as_f64().unwrap();
        assert!((variance.sqrt() / sigma - 1.0).abs() < 1e-6, "{k}: {name} sqrt(P) {} against sigma {sigma}", variance.sqrt());
    }
    let (ba_x, ba_x_per_c) = (names.iter().position(|n| *n == "Ba_x").unwrap(), names.iter().position(|n| *n == "Ba_x/C").unwrap());
    let m = &covariance["matrix"];
    let correlation = m[ba_x][ba_x_per_c].as_f64().unwrap() / (m[ba_x][ba_x].as_f64().unwrap() * m[ba_x_per_c][ba_x_per_c].as_f64().unwrap()).sqrt();
    assert!(correlation.abs() > 0.1 && correlation.abs() < 1.0, "Ba_x with Ba_x/C: correlation {correlation}");
    // The 600 s initial dwell is cut: the filter sees the warm-up from 300 s on (24.3 C).
    assert_eq!(result["provenance"]["alignment"]["seconds"], 300.0, "{}", result["provenance"]["alignment"]);
    let temperature = &result["temperature"];
    assert!(temperature["min_c"].as_f64().unwrap() > 19.9 && temperature["max_c"].as_f64().unwrap() < 35.0, "{temperature}");
    assert!(table.contains("Ba_x/C") && table.contains("the 24 above are at 25 C"), "{table}");
    assert_eq!(result["adequacy"]["pass"], true, "{}", result["adequacy"]);
}

#[test]
fn a_steady_temperature_leaves_every_coefficient_not_calibrated() {
    let dir = scratch("steady");
    let text = std::fs::read_to_string(workspace().join("config/warmup.toml")).unwrap();
    let steady = text
        .replace("start_c = 20.0", "start_c = 30.0")
        .replace("settled_c = 35.0", "settled_c = 30.0")
        .replace("reference_temperature_c = 25.0", "reference_temperature_c = 30.0")
        .replace("reference_c = 25.0", "reference_c = 30.0")
        .replace("schemes/paper.toml", s(&workspace().join("config/schemes/paper.toml")))
        .replace("passes = \"auto\"", "passes = 2");
    let config = dir.join("steady.toml");
    std::fs::write(&config, steady).unwrap();
    let (result, table) = calibrate(s(&config), &dir.join("r.json"));
    let unobservable: Vec<&str> = result["unobservable"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
    for name in THERMAL_STATE_NAMES {
        assert!(unobservable.contains(&name), "{name} calibrated at a steady temperature: {unobservable:?}\n{table}");
    }
    assert!(table.matches("NOT CALIBRATED").count() >= THERMAL_STATE_COUNT, "{table}");
    // The 24 at the temperature the data were taken at are as well determined as without thermal states.
    assert!(!unobservable.contains(&"Ba_x"), "{unobservable:?}");
}

#[test]
fn a_recording_with_a_temperature_column_turns_the_thermal_states_on() {
    let dir = scratch("replay");
    let recording = dir.join("warm.bin");
    ok(sinscal(["simulate", "--config", s(&workspace().join("config/warmup.toml")), "--out", s(&recording)]));
    let json = dir.join("r.json");
    let run = |extra: &[&str]| {
        let mut args = vec!["calibrate", "--replay", s(&recording), "--model", "paper", "--passes", "2", "--transport", "in-process", "--json", s(&json)];
        args.extend(extra);
        let output = sinscal(args);
        let result: Option<Value> = std::fs::read_to_string(dir.join("r.json")).ok().and_then(|text| serde_json::from_str(&text).ok());
        let _ = std::fs::remove_file(dir.join("r.json"));
        (String::from_utf8_lossy(&output.stderr).to_string(), result)
    };
    let (text, result) = run(&["--thermal"]);
    assert!(text.contains("the filter estimates how the biases and scale factors change per C; the 24 at 25 C"), "{text}");
    assert!(text.contains("alignment window: cut to 300 s with --thermal"), "{text}");
    let result = result.expect("a result");
    assert_eq!(result["estimate"]["thermal"]["reference_c"], 25.0);
    assert!(result["observability"].get("Ka_x/C").is_some(), "{}", result["observability"]);
    // Without --thermal the temperature is carried and said, not modelled.
    let (text, result) = run(&[]);
    assert!(text.contains("carried, not modelled (--thermal"), "{text}");
    assert!(result.is_none_or(|r| r["estimate"].get("thermal").is_none()));
}

#[test]
fn thermal_states_without_a_temperature_are_refused() {
    let output = sinscal(["calibrate", "--config", "config/short.toml", "--thermal", "--transport", "in-process"]);
    common::fails_with(output, &["--thermal", "carry no temperature"]);
}
