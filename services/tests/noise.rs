//! `sinscal noise FILE` end to end: the table, `--json` (the white noise of the simulated
//! still IMU within 10 %) and `--plot`; a moving or missing recording refused with the reason.

mod common;

use common::{fails_with, ok, s, scratch, sinscal};

#[test]
fn noise_reports_the_simulated_white_noise_with_json_and_plots() {
    let dir = scratch("noise", "still");
    let (recording, json, plots) = (dir.join("still.bin"), dir.join("noise.json"), dir.join("plots"));
    ok(sinscal(["simulate", "--config", "config/noise_still.toml", "--out", s(&recording)]));
    let out = ok(sinscal(["noise", s(&recording), "--json", s(&json), "--plot", s(&plots)]));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("arw_deg_per_sqrt_h") && table.contains("gyro_z") && table.contains("accel_z"), "{table}");
    let noise: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // config/noise_still.toml: ARW 0.01 deg/sqrt(h), VRW 20 ug/sqrt(Hz).
    for (key, want) in [("arw_deg_per_sqrt_h", 0.01), ("vrw_ug_per_sqrt_hz", 20.0)] {
        let got = noise["filter"][key].as_f64().unwrap();
        assert!((got / want - 1.0).abs() < 0.1, "{key} {got}");
    }
    let gyro = &noise["sensors"]["gyro_x"];
    assert!(gyro["bias_instability_deg_per_h"].as_f64().unwrap() > 0.0 && gyro["curve"].as_array().unwrap().len() > 20, "{gyro}");
    assert!(noise["sensors"]["accel_y"]["vrw_m_per_s_per_sqrt_h"].as_f64().is_some());
    for name in ["allan_gyros", "allan_accels"] {
        for ext in ["png", "svg"] {
            assert!(std::fs::metadata(plots.join(format!("{name}.{ext}"))).unwrap().len() > 1000);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn noise_refuses_a_moving_or_missing_recording() {
    let dir = scratch("noise", "bad");
    let recording = dir.join("short.bin");
    ok(sinscal(["simulate", "--config", "config/short.toml", "--out", s(&recording)]));
    fails_with(sinscal(["noise", s(&recording)]), &["short.bin", "not a still recording"]);
    fails_with(sinscal(["noise", "no/such/recording.bin"]), &["no/such/recording.bin"]);
    let _ = std::fs::remove_dir_all(&dir);
}
