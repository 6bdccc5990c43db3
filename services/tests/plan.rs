//! `sinscal plan` end to end: the JSON a user reads before running a scheme.

use std::path::Path;
use std::process::Command;

#[test]
fn plan_json_lists_what_a_z_only_scheme_leaves_unobservable() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let json = std::env::temp_dir().join(format!("sinscal-plan-{}.json", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_sinscal"))
        .current_dir(workspace)
        .args(["plan", "--scheme", "config/schemes/z_only.toml", "--compare", "config/schemes/paper.toml", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("NOT CALIBRATED") && stdout.contains("every parameter observable"), "{stdout}");
    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let unobservable: Vec<&str> = plan["unobservable"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
    assert!(unobservable.contains(&"Ba_z") && unobservable.contains(&"Ka_z"), "{unobservable:?}");
    assert_eq!(plan["duration_s"].as_f64(), Some(5480.0));
    assert!(plan["observability"]["Ba_z"].as_f64().unwrap() > 0.1);
    assert_eq!(plan["compare"]["unobservable"].as_array().map(Vec::len), Some(0));
    assert!(plan["sigma"]["accel_bias_ug"][2].as_f64().unwrap() > 0.0);
    let bad = Command::new(env!("CARGO_BIN_EXE_sinscal")).current_dir(workspace).args(["plan", "--scheme", "config/schemes/none.toml"]).output().unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("none.toml"));
    let _ = std::fs::remove_file(json);
}
