//! The reproduction targets (the paper's Table 1 case): the paper's static and swing
//! cases to 0.01% on all 24 parameters, and an honest 1-sigma on noisy data. Run in
//! release mode (`cargo test --release`): each is a full three-pass paper scheme.

use std::path::Path;

use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::maths::earth::GravitySource;
use sinscal::maths::units::MICRO_G;
use sinscal::model::errors::ParameterSet;
use sinscal::report::CalibrationResult;

fn calibrate(config: &Config) -> CalibrationResult {
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let calibration = sinscal_pipeline::host::in_process::calibrate(&raw, Calibration::from_config(config).unwrap()).unwrap();
    CalibrationResult {
        truth: Some(config.errors),
        samples: raw.len() as u64,
        gravity: Some(config.gravity()),
        ..CalibrationResult::from_calibration(&calibration).unwrap()
    }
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

/// The site's gravity: the accelerometer scale factors are read against gravity,
/// so a site 60 ug above normal gravity that navigation takes for normal puts dg/g = 60 ppm
/// into every Ka; given the site's gravity (as `--gravity` does), all 24 are within 0.01 %.
/// The paper's swing case, noise-free (`config/swing_anomaly.toml`: swing.toml + 60 ug).
#[test]
fn gravity_anomaly_goes_into_every_ka_unless_the_site_gravity_is_given() {
    const ANOMALY_UG: f64 = 60.0;
    let mut config = load("swing_anomaly.toml");
    assert_eq!((config.site.gravity_anomaly_ug, config.site.gravity_m_s2), (ANOMALY_UG, None));
    let normal = calibrate(&config);
    let gravity = normal.gravity.unwrap();
    assert_eq!(gravity.source, GravitySource::NormalFormula);
    // (1 + Ka) g_true / g = 1 + Ka + (1 + Ka) dg / g to first order in dg.
    let dg_over_g = ANOMALY_UG * MICRO_G / gravity.m_s2;
    for axis in 0..3 {
        let truth_ppm = config.errors.accel_scale_ppm[axis];
        let expected_ppm = truth_ppm + (1.0 + truth_ppm * 1e-6) * dg_over_g * 1e6;
        let estimate_ppm = normal.estimate.accel_scale_ppm[axis];
        assert!((estimate_ppm - expected_ppm).abs() < 0.1, "Ka[{axis}] {estimate_ppm} ppm, expected {expected_ppm} ppm with normal gravity\n{}", normal.table());
    }
    config.set_gravity(gravity.normal_m_s2 + ANOMALY_UG * MICRO_G, GravitySource::CommandLine).unwrap();
    let given = calibrate(&config);
    assert_eq!(given.gravity.unwrap().source, GravitySource::CommandLine);
    let worst = given.worst_relative_error_percent().unwrap();
    assert!(worst < 0.01, "site gravity given: worst relative error {worst:e} %\n{}", given.table());
}

/// Deflection of the vertical: the true plumb line a few arcsec off the ellipsoid normal
/// (the simulated specific force at rest tilted by xi north, eta east). The alignment
/// levels on the plumb line, so its attitude is tilted by the deflection (tests/engine.rs
/// `deflection_of_the_vertical_tilts_the_alignment`). The frame it finds sees the Earth
/// rate at the astronomic latitude L + xi: navigated at the geodetic latitude, the
/// difference (W xi, 3.6e-4 deg/h for 5 arcsec) biases the gyro biases past 0.01 %; with
/// the site's xi given (`[site] deflection_north_arcsec`) all 24 are within 0.01 %, and
/// eta, which only turns the heading, is not needed.
#[test]
fn deflection_of_the_vertical_biases_the_gyros_unless_its_north_component_is_given() {
    const XI_ARCSEC: f64 = 5.0;
    const ETA_ARCSEC: f64 = -3.0;
    let mut config = load("swing.toml");
    config.site.simulated_deflection_arcsec = [XI_ARCSEC, ETA_ARCSEC];
    let unmodelled = calibrate(&config);
    let worst = unmodelled.worst_relative_error_percent().unwrap();
    assert!(worst > 0.05, "deflection not given: worst relative error only {worst:e} %\n{}", unmodelled.table());
    config.site.deflection_north_arcsec = XI_ARCSEC;
    let modelled = calibrate(&config);
    let worst = modelled.worst_relative_error_percent().unwrap();
    assert!(worst < 0.01, "deflection ({XI_ARCSEC}, {ETA_ARCSEC}) arcsec, xi given: worst relative error {worst:e} %\n{}", modelled.table());
}
