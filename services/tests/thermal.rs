//! `sinscal thermal` end to end on synthetic results: calibrations at several temperatures
//! made from a known quadratic model plus noise drawn from each result's own (full,
//! correlated) covariance. The fit recovers the coefficients within their sigma, its sigma is
//! honest over many seeds (e^T P^-1 e of every coefficient), a too-low order fails the
//! chi-square check naming a parameter, bad inputs are refused, and the model it writes is
//! applied by `compensate` with each sample's temperature.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::{json, Value};
use sinscal::maths::chi_square::chi_square_quantile;
use sinscal::model::errors::{ParameterSet, PARAMETER_NAMES};

mod common;
use common::{fails_with, ok, s, sinscal};

type Matrix24 = SMatrix<f64, 24, 24>;

fn scratch(name: &str) -> PathBuf {
    common::scratch("thermal", name)
}

/// A typical navigation-grade calibration's 1-sigma of each parameter, by its unit.
fn sigma_of(unit: &str) -> f64 {
    match unit {
        "deg/h" => 0.003,
        "ppm" => 1.5,
        "arcsec" => 2.0,
        "ug" => 5.0,
        _ => 0.5,
    }
}

/// The known model: the 24 at 25 C (the paper's preset), per C and per C^2, result units.
/// The curvature is 0.05 sigma per C^2: 45 sigma at 30 C from the reference.
fn truth() -> [[f64; 24]; 3] {
    let preset = ParameterSet::paper_preset().to_array();
    let sigma: [f64; 24] = std::array::from_fn(|j| sigma_of(PARAMETER_NAMES[j].1));
    [preset, std::array::from_fn(|j| sigma[j] * (0.3 - 0.05 * (j % 7) as f64)), std::array::from_fn(|j| sigma[j] * 0.05 * if j % 2 == 0 { 1.0 } else { -1.0 })]
}

/// A covariance with the sigma of [`sigma_of`] (times 0.5 .. 1.5) and strong correlations:
/// `D R D`, `R` the correlation of `G G^T + 12 I`, `G` standard normal.
fn covariance(rng: &mut ChaCha8Rng) -> Matrix24 {
    let g = Matrix24::from_fn(|_, _| StandardNormal.sample(rng));
    let m = g * g.transpose() + Matrix24::identity() * 12.0;
    let d: [f64; 24] = std::array::from_fn(|j| sigma_of(PARAMETER_NAMES[j].1) * (0.5 + (j as f64 * 0.37).fract()));
    Matrix24::from_fn(|i, j| m[(i, j)] / (m[(i, i)] * m[(j, j)]).sqrt() * d[i] * d[j])
}

/// A result at `temperature_c` from `model` (`model[k]` per C^k) plus noise drawn from its
/// covariance; `with_covariance` false writes only its sigma.
fn result(model: &[[f64; 24]], temperature_c: f64, rng: &mut ChaCha8Rng, with_covariance: bool) -> Value {
    let p = covariance(rng);
    let noise = p.cholesky().unwrap().l() * SVector::<f64, 24>::from_fn(|_, _| StandardNormal.sample(rng));
    let d = temperature_c - 25.0;
    let estimate: [f64; 24] = std::array::from_fn(|j| model.iter().enumerate().map(|(k, c)| c[j] * d.powi(k as i32)).sum::<f64>() + noise[j]);
    let sigma: [f64; 24] = std::array::from_fn(|j| p[(j, j)].sqrt());
    let mut value = json!({
        "estimate": ParameterSet::from_array(&estimate),
        "sigma": ParameterSet::from_array(&sigma),
        "temperature": {"mean_c": temperature_c, "min_c": temperature_c - 0.2, "max_c": temperature_c + 0.2},
    });
    if with_covariance {
        value["covariance"] = json!({
            "parameters": PARAMETER_NAMES.iter().map(|(name, _)| *name).collect::<Vec<_>>(),
            "matrix": p.row_iter().map(|row| row.iter().copied().collect::<Vec<f64>>()).collect::<Vec<_>>(),
        });
    }
    value
}

/// Results at `temperatures` from the known model with seed `seed`, written into `dir`.
fn write_results(dir: &Path, temperatures: &[f64], seed: u64) -> Vec<PathBuf> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = truth();
    temperatures
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let path = dir.join(format!("r{i}.json"));
            std::fs::write(&path, result(&model, *t, &mut rng, true).to_string()).unwrap();
            path
        })
        .collect()
}

/// `sinscal thermal FILES --json MODEL --order N` (and `extra` arguments).
fn thermal(files: &[PathBuf], model: &Path, order: &str, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<&str> = vec!["thermal"];
    args.extend(files.iter().map(|f| s(f)));
    args.extend(["--json", s(model), "--order", order]);
    args.extend(extra);
    sinscal(args)
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The fitted coefficients of MODEL.json as one vector in `thermal_fit.covariance` order
/// (power-major), with that covariance.
fn coefficients(model: &Value, order: usize) -> (DVector<f64>, DMatrix<f64>) {
    let power = |k: usize| -> [f64; 24] {
        let term = if k == 0 { model["estimate"].clone() } else { model["estimate"]["thermal"][["", "per_c", "per_c2", "per_c3"][k]].clone() };
        let mut object = term.as_object().unwrap().clone();
        object.remove("thermal");
        object.remove("reference_c");
        serde_json::from_value::<ParameterSet>(Value::Object(object)).unwrap().to_array()
    };
    let values = DVector::from_iterator(24 * (order + 1), (0..=order).flat_map(power));
    let matrix = &model["thermal_fit"]["covariance"]["matrix"];
    let n = values.len();
    (values, DMatrix::from_fn(n, n, |i, j| matrix[i][j].as_f64().unwrap()))
}

/// Five temperatures from -20 to +60 C: `--order 2` recovers the known quadratic within 4
/// sigma for each of the 72 coefficients and passes its chi-square check; over 50 seeds the
/// mean of e^T P^-1 e over the 72 (the full covariance of the fit) is inside the 99.9 % band
/// of chi-square(72) means, and so is the mean chi-square of the fit (48 degrees of freedom).
#[test]
fn order_two_recovers_a_quadratic_with_an_honest_sigma() {
    let dir = scratch("recover");
    let temperatures = [-20.0, 0.0, 25.0, 45.0, 60.0];
    let model_path = dir.join("model.json");
    let truth = DVector::from_iterator(72, truth().into_iter().flatten());
    let seeds = 50;
    let (mut nees_sum, mut chi_sum) = (0.0, 0.0);
    for seed in 0..seeds {
        let files = write_results(&dir, &temperatures, seed);
        let output = ok(thermal(&files, &model_path, "2", &[]));
        let model = json(&model_path);
        let (values, p) = coefficients(&model, 2);
        let error = &values - &truth;
        if seed == 0 {
            for i in 0..72 {
                assert!(error[i].abs() < 4.0 * p[(i, i)].sqrt(), "coefficient {i}: error {} sigma {}", error[i], p[(i, i)].sqrt());
            }
            assert_eq!(model["thermal_fit"]["degrees_of_freedom"], 48);
            assert_eq!(model["thermal_fit"]["checked"], true);
            assert_eq!(model["estimate"]["thermal"]["reference_c"], 25.0);
            assert!(model["sigma"]["thermal"]["per_c2"]["accel_bias_ug"].is_array() && model["sigma"]["thermal"].get("reference_c").is_none());
            assert_eq!(model["thermal_fit"]["inputs"][0]["temperature_from"], "temperature.mean_c");
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert!(stderr.contains("over 48 degrees of freedom"), "{stderr}");
        }
        nees_sum += error.dot(&p.clone().cholesky().unwrap().solve(&error));
        chi_sum += model["thermal_fit"]["chi_square"].as_f64().unwrap();
    }
    let band = |dof: f64| [0.0005, 0.9995].map(|p| chi_square_quantile(dof * seeds as f64, p) / seeds as f64);
    let (nees, chi) = (nees_sum / seeds as f64, chi_sum / seeds as f64);
    let [low, high] = band(72.0);
    assert!(nees > low && nees < high, "mean e^T P^-1 e {nees} outside [{low}, {high}] (72 coefficients)");
    let [low, high] = band(48.0);
    assert!(chi > low && chi < high, "mean chi-square {chi} outside [{low}, {high}] (48 degrees of freedom)");
    eprintln!("over {seeds} seeds: mean e^T P^-1 e {nees:.2} (72 coefficients), mean chi-square {chi:.2} (48 dof)");
    let _ = std::fs::remove_dir_all(dir);
}

/// A straight line through quadratic data fails the check: non-zero exit, the parameter
/// named, no model written; three results for order 2 interpolate and say so.
#[test]
fn too_low_an_order_fails_the_chi_square_check() {
    let dir = scratch("order");
    let files = write_results(&dir, &[-20.0, 0.0, 25.0, 45.0, 60.0], 7);
    let model = dir.join("model.json");
    fails_with(thermal(&files, &model, "1", &[]), &["the polynomial does not fit", "raise --order or check the results", "worst "]);
    assert!(!model.exists(), "a failed fit must not leave a model to apply");
    let output = ok(thermal(&files[..3], &model, "2", &[]));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("the fit cannot be checked"), "{stderr}");
    assert_eq!(json(&model)["thermal_fit"]["checked"], false);
    let _ = std::fs::remove_dir_all(dir);
}

/// Bad inputs: a file that is not a result, a result without temperature, too few results
/// for the order, --order 4, a count of --temperatures that does not match; and the
/// fallback of a result without covariance is said. --temperatures replaces the results'.
#[test]
fn bad_inputs_are_refused_with_the_reason() {
    let dir = scratch("bad");
    let files = write_results(&dir, &[0.0, 25.0, 50.0], 3);
    let model = dir.join("model.json");
    let junk = dir.join("junk.json");
    std::fs::write(&junk, r#"{"hello": 1}"#).unwrap();
    fails_with(thermal(&[files[0].clone(), junk.clone()], &model, "1", &[]), &["junk.json", "not a calibration result", "estimate"]);
    let mut no_temperature = json(&files[1]);
    no_temperature.as_object_mut().unwrap().remove("temperature");
    let cold = dir.join("cold.json");
    std::fs::write(&cold, no_temperature.to_string()).unwrap();
    fails_with(thermal(&[files[0].clone(), cold.clone()], &model, "1", &[]), &["cold.json", "no `temperature`", "--temperatures"]);
    fails_with(thermal(&files[..2], &model, "2", &[]), &["2 calibration(s) for order 2", "at least 3"]);
    fails_with(thermal(&files, &model, "4", &[]), &["--order 4: at most 3"]);
    fails_with(thermal(&files, &model, "1", &["--temperatures", "0,25"]), &["2 temperature(s) for 3 result(s)"]);
    // Negative temperatures on the command line; the results' own are replaced.
    ok(thermal(&[files[0].clone(), cold], &model, "1", &["--temperatures", "-5,25"]));
    assert_eq!(json(&model)["thermal_fit"]["inputs"][0]["temperature_c"], -5.0);
    assert_eq!(json(&model)["thermal_fit"]["inputs"][0]["temperature_from"], "--temperatures");
    let mut sigma_only = json(&files[2]);
    sigma_only.as_object_mut().unwrap().remove("covariance");
    let loose = dir.join("loose.json");
    std::fs::write(&loose, sigma_only.to_string()).unwrap();
    let output = ok(thermal(&[files[0].clone(), loose], &model, "1", &[]));
    assert!(String::from_utf8_lossy(&output.stderr).contains("loose.json: no `covariance`: its sigma squared on the diagonal"));
    let _ = std::fs::remove_dir_all(dir);
}

/// A result whose data span more than 2 C is fitted with a warning; a result with its own
/// thermal model is fitted at its reference when its data span it, and refused when its 24
/// are an extrapolation to a temperature its data were not at.
#[test]
fn wide_spans_are_warned_of_and_warm_up_results_used_only_at_their_own_temperature() {
    let dir = scratch("warm-up");
    let files = write_results(&dir, &[0.0, 25.0, 50.0], 11);
    let model = dir.join("model.json");
    let mut wide = json(&files[0]);
    wide["temperature"] = json!({"mean_c": 0.0, "min_c": -3.0, "max_c": 4.0});
    std::fs::write(&files[0], wide.to_string()).unwrap();
    let output = ok(thermal(&files, &model, "2", &[]));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("warning: ") && stderr.contains("r0.json: its data span -3.0 .. 4.0 C (more than 2 C)"), "{stderr}");
    let mut warm = json(&files[2]);
    warm["estimate"]["thermal"] = json!({"reference_c": 50.0, "per_c": {"gyro_bias_deg_per_h": [0.001, 0.0, 0.0]}});
    warm["temperature"] = json!({"mean_c": 48.0, "min_c": 40.0, "max_c": 56.0});
    std::fs::write(&files[2], warm.to_string()).unwrap();
    let output = ok(thermal(&files, &model, "2", &[]));
    assert!(String::from_utf8_lossy(&output.stderr).contains("r2.json: its own thermal model (estimate.thermal) is not used: its 24 are fitted at its reference, 50 C"));
    assert_eq!(json(&model)["thermal_fit"]["inputs"][2]["temperature_from"], "estimate.thermal.reference_c");
    warm["estimate"]["thermal"]["reference_c"] = json!(25.0);
    std::fs::write(&files[2], warm.to_string()).unwrap();
    fails_with(
        thermal(&files, &model, "2", &[]),
        &["r2.json: it has its own thermal model (estimate.thermal) with its 24 at 25 C, outside the temperatures of its data (40.0 .. 56.0 C)"],
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A still CSV recording of `rows` samples at 100 Hz (rates), with a temperature column when given.
fn still_csv(path: &Path, rows: usize, temperature_c: Option<&dyn Fn(usize) -> f64>) {
    let mut text = String::from("# latitude_deg: 34\n# height_m: 400\n");
    text += if temperature_c.is_some() {
        "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,temperature_c\n"
    } else {
        "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n"
    };
    for k in 0..rows {
        text += &format!("{},1e-5,2e-5,6e-5,0.01,-0.02,9.79", (k + 1) as f64 * 0.01);
        if let Some(t) = temperature_c {
            text += &format!(",{}", t(k));
        }
        text += "\n";
    }
    std::fs::write(path, text).unwrap();
}

/// `compensate` with a thermal model refuses a recording without temperature, naming it and
/// the field.
#[test]
fn compensate_refuses_a_recording_without_temperature() {
    let dir = scratch("compensate");
    let files = write_results(&dir, &[0.0, 25.0, 50.0], 5);
    let model = dir.join("model.json");
    ok(thermal(&files, &model, "2", &[]));
    let (recording, out) = (dir.join("still.csv"), dir.join("out.csv"));
    still_csv(&recording, 300, None);
    fails_with(
        sinscal(["compensate", "--calibration", s(&model), s(&recording), s(&out)]),
        &["the calibration has a thermal model (estimate.thermal) but", "still.csv has no temperature_c column"],
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A still CSV recording whose samples were corrupted by hand with the parameters at each
/// sample's temperature (a cubic model, 10 .. 50 C), compensated with that thermal model:
/// the true rate and specific force come back to rounding, while the same parameters without
/// their thermal model leave the change with temperature in (a check that can fail).
#[test]
fn compensate_removes_the_errors_at_each_sample_s_temperature() {
    use nalgebra::Vector3;
    use sinscal::model::errors::SensorErrors;
    use sinscal::model::thermal::{ThermalGroups, ThermalModel};
    let dir = scratch("compensate-thermal");
    let estimate = ParameterSet::from_array(&ParameterSet::paper_preset().to_array().map(|v| 10.0 * v));
    let terms: Vec<[f64; 27]> = (1..=3)
        .map(|k| {
            let per_c = ParameterSet::from_array(&std::array::from_fn(|j| estimate.to_array()[j] * 0.005 * [1.0, -0.03, 0.001][k - 1]));
            SensorErrors::from_parameters(&per_c).to_state()
        })
        .collect();
    let written = ThermalModel { reference_c: 25.0, terms }.to_terms(ThermalGroups::ALL);
    let model = written.to_model().unwrap();
    let base = SensorErrors::from_parameters(&estimate);
    let (rows, dt) = (400, 0.01);
    let temperature_c = |k: usize| 10.0 + 40.0 * k as f64 / rows as f64;
    let (w, f) = (Vector3::new(1e-5, 2e-5, 6e-5), Vector3::new(0.01, -0.02, 9.79));
    let mut text = String::from("# latitude_deg: 34\n# height_m: 400\ntime_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,temperature_c\n");
    for k in 0..rows {
        let errors = model.errors_at(&base, temperature_c(k));
        let (w_raw, f_raw) = (errors.corrupt_rate(&w), errors.corrupt_specific_force(&f));
        text += &format!("{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}\n", (k + 1) as f64 * dt, w_raw.x, w_raw.y, w_raw.z, f_raw.x, f_raw.y, f_raw.z, temperature_c(k));
    }
    let recording = dir.join("warm.csv");
    std::fs::write(&recording, text).unwrap();
    let mut calibration = json!({ "estimate": estimate });
    let plain = dir.join("plain.json");
    std::fs::write(&plain, calibration.to_string()).unwrap();
    calibration["estimate"]["thermal"] = serde_json::to_value(written).unwrap();
    let thermal_model = dir.join("model.json");
    std::fs::write(&thermal_model, calibration.to_string()).unwrap();
    // The largest error of the compensated means against the truth: rad/s and m/s^2.
    let worst = |calibration: &Path| -> (f64, f64) {
        let out = dir.join("out.csv");
        ok(sinscal(["compensate", "--calibration", s(calibration), s(&recording), s(&out)]));
        let mut reader = csv::ReaderBuilder::new().comment(Some(b'#')).from_path(&out).unwrap();
        let headers = reader.headers().unwrap().clone();
        assert_eq!(headers.get(7), Some("temperature_c"), "{headers:?}");
        let (mut gyro, mut accel) = (0.0f64, 0.0f64);
        for record in reader.records() {
            let v: Vec<f64> = record.unwrap().iter().map(|x| x.parse().unwrap()).collect();
            for i in 0..3 {
                gyro = gyro.max((v[1 + i] / dt - w[i]).abs());
                accel = accel.max((v[4 + i] / dt - f[i]).abs());
            }
        }
        (gyro, accel)
    };
    let (gyro, accel) = worst(&thermal_model);
    assert!(gyro < 1e-12 && accel < 1e-9, "with the thermal model: gyro {gyro:e} rad/s, accel {accel:e} m/s^2");
    let (gyro, accel) = worst(&plain);
    assert!(gyro > 1e-7 && accel > 1e-5, "without it the change with temperature must remain: gyro {gyro:e} rad/s, accel {accel:e} m/s^2");
    eprintln!("without the thermal model: gyro {gyro:e} rad/s, accel {accel:e} m/s^2 left");
    let _ = std::fs::remove_dir_all(dir);
}
