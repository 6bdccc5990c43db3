//! The extended model: inner lever arms, accelerometer delay and rotation-centre
//! offset as filter states, on the simulator's exact physics of each effect. Release mode.

mod extended_model_common;

use extended_model_common::{geometry_errors, load};
use sinscal::calibration::Calibration;
use sinscal::config::{Config, ModelName};
use sinscal::report::CalibrationResult;
use sinscal::simulator::ImuGeometry;

/// Three passes in-process; the result (truth attached) and the calibration.
fn calibrate(config: &Config) -> (CalibrationResult, Calibration) {
    let mut calibration = Calibration::from_config(config).unwrap();
    while !calibration.is_done() {
        let pass = calibration.run_pass_streaming(config.simulator().unwrap().map(Ok::<_, sinscal::calibration::CalibrationError>)).unwrap();
        calibration.end_pass(pass).unwrap();
    }
    let result = CalibrationResult { truth: Some(config.errors), gravity: Some(config.gravity()), ..CalibrationResult::from_calibration(&calibration).unwrap() };
    (result, calibration)
}

fn extended(name: &str) -> Config {
    let mut config = load(name);
    config.filter.model = ModelName::Extended;
    config
}

fn assert_all_effects_calibrated(name: &str) {
    let config = extended(name);
    let (result, calibration) = calibrate(&config);
    let worst = result.worst_relative_error_percent().unwrap();
    let (geometry, _) = calibration.geometry().unwrap();
    let (lever, delay, centre) = geometry_errors(&geometry, &config.geometry());
    eprintln!("{name}: worst {worst:e} %, lever arm {lever:e} m, delay {delay:e} s, centre {centre:e} m\n{}", result.table());
    assert!(worst < 0.01, "{name}: worst relative error {worst:e} %\n{}", result.table());
    assert!(lever < 1e-4, "{name}: lever arm off by {lever:e} m");
    assert!(delay < 1e-6, "{name}: delay off by {delay:e} s");
    assert!(centre < 1e-4, "{name}: rotation-centre offset off by {centre:e} m");
}

#[test]
fn extended_model_calibrates_all_effects_on_a_static_base() {
    assert_all_effects_calibrated("turntable_static.toml");
}

#[test]
fn extended_model_calibrates_all_effects_on_a_swinging_base() {
    assert_all_effects_calibrated("turntable_swing.toml");
}

/// No loss on clean data: the extended model on the paper's own cases (no turntable effect)
/// stays within the 1e-4 % floor, as the paper model does: measured 6.6e-5 % static and
/// 7.5e-5 % swing (paper model 6.5e-5 % and 7.5e-5 %). Before the mechanization's
/// rate-curvature correction the swing was at 2.6e-4 %: the accelerometer-delay state took up
/// the sculling term's error on the swing (`src/navigation/mechanization.rs`,
/// `docs/src/validation/extended-model.md`).
#[test]
fn extended_model_loses_little_on_clean_data() {
    for (name, limit_percent) in [("static.toml", 1e-4), ("swing.toml", 1e-4)] {
        let (result, calibration) = calibrate(&extended(name));
        let worst = result.worst_relative_error_percent().unwrap();
        let (geometry, _) = calibration.geometry().unwrap();
        let (lever, delay, centre) = geometry_errors(&geometry, &ImuGeometry::default());
        eprintln!("{name}: worst {worst:e} %, lever arm {lever:e} m, delay {delay:e} s, centre {centre:e} m");
        assert!(worst < limit_percent, "{name}: worst relative error {worst:e} %\n{}", result.table());
        assert!(lever < 1e-5 && delay < 1e-7 && centre < 1e-5, "{name}: geometry {geometry:?} on an ideal IMU");
    }
}
