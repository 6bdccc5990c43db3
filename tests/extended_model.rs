//! The extended model (issue 10): inner lever arms, accelerometer delay and rotation-centre
//! offset as filter states, on the simulator's exact physics of each effect. Release mode.

use std::path::Path;

use sinscal::calibration::Calibration;
use sinscal::config::{Config, ModelName};
use sinscal::report::CalibrationResult;
use sinscal::simulator::ImuGeometry;

fn load(name: &str) -> Config {
    Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)).unwrap()
}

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

/// Worst lever-arm error (m), delay error (s) and rotation-centre error (m).
fn geometry_errors(estimate: &ImuGeometry, truth: &ImuGeometry) -> (f64, f64, f64) {
    let lever = (estimate.inner_lever_arm_x_m - truth.inner_lever_arm_x_m).amax().max((estimate.inner_lever_arm_y_m - truth.inner_lever_arm_y_m).amax());
    (lever, (estimate.accel_delay_s - truth.accel_delay_s).abs(), (estimate.rotation_centre_offset_m - truth.rotation_centre_offset_m).amax())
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
/// the sculling term's error on the swing (`src/navigation/mechanization.rs`, README).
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

/// The table on this simulator: each effect alone, then all three, paper model
/// against extended, static and swing base (noise-free). A measurement, not a check:
/// `cargo test --release --test extended_model -- --ignored --nocapture effect_table`.
#[test]
#[ignore]
fn effect_table() {
    for base in ["turntable_static.toml", "turntable_swing.toml"] {
        let all = load(base).geometry();
        let effects = [
            ("inner lever arms", ImuGeometry { inner_lever_arm_x_m: all.inner_lever_arm_x_m, inner_lever_arm_y_m: all.inner_lever_arm_y_m, ..ImuGeometry::default() }),
            ("delay", ImuGeometry { accel_delay_s: all.accel_delay_s, ..ImuGeometry::default() }),
            ("off-centre", ImuGeometry { rotation_centre_offset_m: all.rotation_centre_offset_m, ..ImuGeometry::default() }),
            ("all three", all),
        ];
        for (effect, geometry) in effects {
            for model in [ModelName::Paper, ModelName::Extended] {
                let mut config = load(base);
                config.filter.model = model;
                set_geometry(&mut config, &geometry);
                let mut calibration = Calibration::from_config(&config).unwrap();
                let outcome = (|| {
                    while !calibration.is_done() {
                        let pass = calibration.run_pass_streaming(config.simulator().unwrap().map(Ok::<_, sinscal::calibration::CalibrationError>))?;
                        calibration.end_pass(pass)?;
                    }
                    Ok::<_, sinscal::calibration::CalibrationError>(())
                })();
                match outcome {
                    Ok(()) => {
                        let result = CalibrationResult { truth: Some(config.errors), ..CalibrationResult::from_calibration(&calibration).unwrap() };
                        let geometry_error = calibration.geometry().map(|(g, _)| geometry_errors(&g, &geometry));
                        eprintln!(
                            "TABLE {base} | {effect} | {model:?} | worst {:.2e} % | worst |e/sigma| {:.3} | e^T P^-1 e {:.1} | geometry {geometry_error:?}",
                            result.worst_relative_error_percent().unwrap(),
                            result.worst_normalized_error().unwrap(),
                            result.nees().unwrap_or(f64::NAN)
                        );
                    }
                    Err(error) => eprintln!("TABLE {base} | {effect} | {model:?} | refused: {error}"),
                }
            }
        }
    }
}

fn set_geometry(config: &mut Config, g: &ImuGeometry) {
    config.geometry.inner_lever_arm_m.x = g.inner_lever_arm_x_m.into();
    config.geometry.inner_lever_arm_m.y = g.inner_lever_arm_y_m.into();
    config.geometry.accel_delay_s = g.accel_delay_s;
    config.geometry.rotation_centre_offset_m = g.rotation_centre_offset_m.into();
}
