//! What a calibration shows besides its table: the history (the same rows on every
//! transport), the plots and the self-contained HTML report.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinscal::calibration::figures::PARAMETER_GROUPS;
use sinscal::model::errors::PARAMETER_NAMES;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinscal-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn calibrate(transport: &str, extra: &[&str], history: &Path) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_sinscal"))
        .current_dir(workspace())
        .env("IOX2_LOG_LEVEL", "Error")
        .args(["calibrate", "--config", "config/short.toml", "--transport", transport, "--history"])
        .arg(history)
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{transport}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// The estimator stage writes the history itself on every transport, so the three give the
/// same file; it has one row per velocity update of every pass and every parameter's column.
#[test]
fn history_is_the_same_on_every_transport() {
    let dir = scratch("history");
    let local = dir.join("local.csv");
    calibrate("in-process", &["-q"], &local);
    let text = std::fs::read_to_string(&local).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..4], ["pass", "time_s", "Bg_x", "Bg_y"]);
    for (name, _) in PARAMETER_NAMES {
        assert!(header.contains(&name) && header.contains(&format!("{name}_sigma").as_str()), "{name}");
    }
    let rows: Vec<&str> = lines.collect();
    let passes: Vec<&str> = rows.iter().map(|r| r.split(',').next().unwrap()).collect();
    // short.toml: two passes of 528 s at 100 Hz, a velocity update every 10 samples after the alignment.
    assert!(passes.iter().filter(|p| **p == "1").count() > 3000);
    assert_eq!(passes.iter().filter(|p| **p == "1").count(), passes.iter().filter(|p| **p == "2").count());
    for transport in ["threads", "iceoryx2"] {
        let other = dir.join(format!("{transport}.csv"));
        calibrate(transport, &["-q"], &other);
        assert!(std::fs::read_to_string(&other).unwrap() == text, "{transport} wrote another history");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The history read as a user reads it (a CSV parser, columns by name): the last row of the
/// last pass holds the result's estimate and sigma under each parameter's own name.
#[test]
fn history_columns_hold_what_their_names_say() {
    let dir = scratch("history-by-name");
    let (history, json) = (dir.join("history.csv"), dir.join("result.json"));
    calibrate("in-process", &["-q", "--json", json.to_str().unwrap()], &history);
    let result: sinscal::report::CalibrationResult = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let mut reader = csv::ReaderBuilder::new().comment(Some(b'#')).from_path(&history).unwrap();
    let headers = reader.headers().unwrap().clone();
    let column = |name: &str| headers.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    let last = rows.last().unwrap();
    let value = |name: &str| -> f64 { last[column(name)].parse().unwrap() };
    let (estimate, sigma) = (result.estimate.to_array(), result.sigma.to_array());
    for (i, (name, _)) in PARAMETER_NAMES.iter().enumerate() {
        let (e, s) = (value(name), value(&format!("{name}_sigma")));
        assert!((e - estimate[i]).abs() <= 1e-3 * sigma[i] + 1e-8 * estimate[i].abs(), "{name}: history {e}, result {}", estimate[i]);
        assert!((s - sigma[i]).abs() <= 1e-2 * sigma[i], "{name}_sigma: history {s}, result {}", sigma[i]);
    }
    // No sigma column holds a negative number anywhere in the file.
    for (name, _) in PARAMETER_NAMES {
        let at = column(&format!("{name}_sigma"));
        assert!(rows.iter().all(|r| r[at].parse::<f64>().unwrap() >= 0.0), "{name}_sigma");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The report is one file that refers to nothing outside itself (no URL, no linked file,
/// no script) and holds every parameter and the plots; `--plots` writes an SVG and a PNG
/// of every figure.
#[test]
fn report_is_self_contained_and_holds_every_parameter() {
    let dir = scratch("report");
    let (report, plots) = (dir.join("report.html"), dir.join("plots"));
    let history = dir.join("history.csv");
    let json = dir.join("result.json");
    let out = calibrate("in-process", &["--report", report.to_str().unwrap(), "--plots", plots.to_str().unwrap(), "--json", json.to_str().unwrap()], &history);
    assert!(String::from_utf8_lossy(&out.stderr).contains("wrote the report"));
    let html = std::fs::read_to_string(&report).unwrap();
    for banned in ["http://", "https://", "src=", "<link", "<script", "url(", "@import"] {
        assert!(!html.contains(banned), "the report refers to something outside it: {banned}");
    }
    for (name, _) in PARAMETER_NAMES {
        assert!(html.contains(&format!(">{name}<")), "no row for {name}");
    }
    assert!(html.contains("SHA-256") && html.contains("Provenance"));
    // Every warning of the result is in a warning box (short.toml: two passes on a short scheme).
    let result: sinscal::report::CalibrationResult = serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).unwrap()).unwrap();
    let warnings = sinscal_services::outputs::html_report::warnings(&result);
    assert!(!warnings.is_empty());
    for warning in warnings {
        assert!(html.contains(&format!("<div class=\"warn\"><b>Warning.</b> {}</div>", sinscal_services::outputs::html_report::escape(&warning))), "{warning}");
    }
    let svgs = html.matches("<svg").count();
    assert_eq!(svgs, PARAMETER_GROUPS.len() + 6, "every figure inline");
    let files: Vec<String> = std::fs::read_dir(&plots).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    for (group, ..) in PARAMETER_GROUPS {
        for ext in ["svg", "png"] {
            assert!(files.contains(&format!("{group}.{ext}")), "no {group}.{ext} in {files:?}");
        }
    }
    let png = std::fs::read(plots.join("gyro_bias.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 4, "report, plots, history and result only");
    let _ = std::fs::remove_dir_all(dir);
}
