//! The reproduction targets (SPEC section 7, issue 2): the paper's static and swing
//! cases to 0.01% on all 24 parameters, and an honest 1-sigma on noisy data. Run in
//! release mode (`cargo test --release`): each is a full three-pass paper scheme.

use std::path::Path;

use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::errors::ParameterSet;
use sinscal::report::CalibrationResult;

fn calibrate(config: &Config) -> CalibrationResult {
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let mut calibration = Calibration::from_config(config).unwrap();
    calibration.run_in_process(&raw).unwrap();
    CalibrationResult { truth: Some(config.errors), samples: raw.len() as u64, ..CalibrationResult::from_calibration(&calibration).unwrap() }
}

fn load(name: &str) -> Config {
    Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)).unwrap()
}

fn assert_within_percent(config: &Config, limit_percent: f64) {
    let result = calibrate(config);
    let worst = result.worst_relative_error_percent().unwrap();
    assert!(worst < limit_percent, "{}: worst relative error {worst:e} %\n{}", config.name, result.table());
}

#[test]
fn paper_static_case_within_0_01_percent() {
    assert_within_percent(&load("static.toml"), 0.01);
}

#[test]
fn paper_swing_case_within_0_01_percent() {
    assert_within_percent(&load("swing.toml"), 0.01);
}

#[test]
fn realistic_noise_sigma_is_honest() {
    let config = load("realistic.toml");
    let result = calibrate(&config);
    let worst_sigma = result.worst_normalized_error().unwrap();
    let nees = result.nees().unwrap();
    assert!(worst_sigma < 4.5, "an estimate is {worst_sigma:.2} sigma off\n{}", result.table());
    // 51.2 is the 99.9 % point of chi-square(24).
    assert!(nees <= 51.2, "e^T P^-1 e = {nees:.1} over 24\n{}", result.table());
}

/// The estimator never reads truth: other presets (signs flipped, sizes changed) give
/// other estimates, each matching its own truth.
#[test]
fn estimates_follow_their_own_truth() {
    let mut config = load("static.toml");
    let paper = config.errors.to_array();
    let scale = [-1.7, 0.6, -0.4, 2.0];
    config.errors = ParameterSet::from_array(&std::array::from_fn(|i| paper[i] * scale[i % scale.len()]));
    let result = calibrate(&config);
    assert!(result.worst_relative_error_percent().unwrap() < 0.01, "{}", result.table());
    for (estimate, original) in result.estimate.to_array().iter().zip(paper) {
        assert!((estimate - original).abs() > 0.1 * original.abs(), "{}", result.table());
    }
}
