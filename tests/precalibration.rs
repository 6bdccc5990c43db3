//! The coarse gyro-bias pre-calibration ("pass 0") on the 10 deg/h tactical grade: alone it
//! recovers the gyro biases within its stated sigma (noise-free and noisy), the calibration
//! after it converges with `--passes auto`, and data that does not follow its scheme is refused;
//! its failures stop the run in pass 0.

use std::path::{Path, PathBuf};

use sinscal::calibration::passes::Passes;
use sinscal::calibration::precalibration::{PrecalibrationError, PrecalibrationEstimate};
use sinscal::calibration::{Calibration, CalibrationError};
use sinscal::config::Config;
use sinscal::maths::units::DEG_PER_H;
use sinscal_pipeline::host::in_process;
use sinscal_pipeline::protocol::ProtocolError;

fn workspace(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn tactical_10dph() -> Config {
    Config::from_file(&workspace("config/grades/tactical_10dph.toml")).unwrap()
}

/// Pass 0 over the config's simulated data (and the one filter pass the protocol runs after it).
fn precalibrate(config: &Config) -> Result<PrecalibrationEstimate, ProtocolError> {
    let calibration = Calibration::new(config.navigator_settings().unwrap(), config.estimator_settings(), Passes::Fixed(1))
        .with_precalibration(Calibration::precalibration_plan(config).unwrap())
        .with_feedback(config.calibration.feedback, config.timeline().unwrap().dwell_boundaries_s());
    assert!(calibration.needs_precalibration());
    let raw: Vec<_> = config.simulator().unwrap().collect();
    Ok(*in_process::calibrate(&raw, calibration)?.precalibration().unwrap())
}

/// Each axis's error over its stated sigma.
fn bias_errors_in_sigmas(config: &Config, estimate: &PrecalibrationEstimate) -> [f64; 3] {
    let truth = config.sensor_errors().gyro_bias_rad_per_s;
    std::array::from_fn(|i| (estimate.gyro_bias_rad_per_s[i] - truth[i]) / estimate.gyro_bias_sigma_rad_per_s[i])
}

#[test]
fn the_precalibration_recovers_the_gyro_biases_within_its_sigma() {
    let mut clean = tactical_10dph();
    clean.noise.arw_deg_per_sqrt_h = 0.0;
    clean.noise.vrw_ug_per_sqrt_hz = 0.0;
    let noisy = tactical_10dph();
    for (name, config) in [("noise-free", &clean), ("noisy", &noisy)] {
        let estimate = precalibrate(config).unwrap();
        let z = bias_errors_in_sigmas(config, &estimate);
        let error_deg_per_h = (estimate.gyro_bias_rad_per_s - config.sensor_errors().gyro_bias_rad_per_s) / DEG_PER_H;
        println!(
            "{name}: error {:?} deg/h, sigma {:?} deg/h, z {z:?}, chi2/dof {:.2}",
            error_deg_per_h.as_slice(),
            (estimate.gyro_bias_sigma_rad_per_s / DEG_PER_H).as_slice(),
            estimate.chi2_per_dof
        );
        assert!(z.iter().all(|z| z.abs() < 3.0), "{name}: {z:?}");
        // Far inside the small-angle limit of the first alignment (3.3 deg/h at 34 deg).
        assert!(error_deg_per_h.amax() < 0.5, "{name}: {error_deg_per_h}");
    }
}

#[test]
fn passes_auto_converges_on_the_10_deg_per_h_tactical_grade() {
    for seed in [7, 8] {
        let mut config = tactical_10dph();
        config.seed = seed;
        Calibration::check_small_angle(&config).unwrap();
        let raw: Vec<_> = config.simulator().unwrap().collect();
        let calibration = in_process::calibrate(&raw, Calibration::from_config(&config).unwrap()).unwrap();
        let truth = config.errors.to_array();
        let (estimate, sigma) = (calibration.estimate().to_array(), calibration.sigma().unwrap().to_array());
        let worst = (0..3).map(|i| ((estimate[i] - truth[i]) / sigma[i]).abs()).fold(0.0, f64::max);
        println!("seed {seed}: {} passes after pass 0, worst gyro-bias error {worst:.2} sigma", calibration.passes_done());
        assert!(calibration.is_done() && calibration.precalibration().is_some());
        assert!(worst < 4.0, "seed {seed}: {worst}");
    }
}

#[test]
fn data_that_does_not_follow_the_scheme_is_refused() {
    // The 10 deg/h data, calibrated against the literal x, y, z order of the paper's scheme.
    let config = tactical_10dph();
    let text = std::fs::read_to_string(workspace("config/grades/tactical_10dph.toml")).unwrap().replace("../schemes/paper.toml", "../schemes/paper_xyz.toml");
    let other = Config::from_toml_str(&text, &workspace("config/grades/tactical_10dph.toml")).unwrap();
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let error = in_process::calibrate(&raw, Calibration::from_config(&other).unwrap()).unwrap_err();
    let message = error.root().to_string();
    println!("{message}");
    assert!(matches!(error.root(), ProtocolError::Calibration(CalibrationError::Precalibration(PrecalibrationError::SchemeMismatch { .. }))), "{message}");
    assert!(message.starts_with("gyro-bias pre-calibration: ") && message.contains("does not follow the scheme"), "{message}");
}

/// A failure in the pre-calibration's pass stops the run in stream pass 0, before any filter
/// pass: an IMU that reads nothing cannot be aligned (no gravity, no Earth rate to level and
/// head on).
#[test]
fn an_alignment_failure_in_pass_0_stops_the_run_before_the_filter() {
    let config = tactical_10dph();
    let silent: Vec<_> =
        config.simulator().unwrap().map(|sample| sinscal::stages::messages::ImuSample { dtheta_rad: [0.0; 3], dvel_m_per_s: [0.0; 3], ..sample }).collect();
    let error = in_process::calibrate(&silent, Calibration::from_config(&config).unwrap()).unwrap_err();
    let message = error.root().to_string();
    assert!(matches!(error.root(), ProtocolError::Navigation { pass: 0, .. }), "{message}");
    assert!(message.starts_with("pass 0, sample "), "{message}");
}

/// "auto" leaves every config with a prior inside the small-angle limit as it was (the paper's
/// Table 1 cases keep their bits), and runs on the grades past it.
#[test]
fn auto_runs_only_past_the_small_angle_limit() {
    for name in ["swing", "static", "realistic", "short", "grades/navigation", "grades/tactical"] {
        let config = Config::from_file(&workspace(&format!("config/{name}.toml"))).unwrap();
        assert!(!Calibration::precalibrates(&config) && !Calibration::from_config(&config).unwrap().needs_precalibration(), "{name}");
    }
    for name in ["grades/tactical_10dph", "grades/mems"] {
        assert!(Calibration::precalibrates(&Config::from_file(&workspace(&format!("config/{name}.toml"))).unwrap()), "{name}");
    }
}
