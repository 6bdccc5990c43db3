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

/// Every effect at once: the 24 within `worst_limit_percent`, lever arms and the
/// rotation-centre offset within 1 um, the delay within 10 ns. Measured (4 passes, auto):
/// static 7.2e-5 %, lever arms 30 nm, delay 2.7 ns, offset 24 nm; swing 1.6e-4 % (the Ka),
/// 17 nm, 6.9 ns, 16 nm.
fn assert_all_effects_calibrated(name: &str, worst_limit_percent: f64) {
    let config = extended(name);
    let (result, calibration) = calibrate(&config);
    let worst = result.worst_relative_error_percent().unwrap();
    let (geometry, _) = calibration.geometry().unwrap();
    let (lever, delay, centre) = geometry_errors(&geometry, &config.geometry());
    eprintln!("{name}: worst {worst:e} %, lever arm {lever:e} m, delay {delay:e} s, centre {centre:e} m\n{}", result.table());
    assert!(worst < worst_limit_percent, "{name}: worst relative error {worst:e} %\n{}", result.table());
    assert!(lever < 1e-6, "{name}: lever arm off by {lever:e} m");
    assert!(delay < 1e-8, "{name}: delay off by {delay:e} s");
    assert!(centre < 1e-6, "{name}: rotation-centre offset off by {centre:e} m");
}

#[test]
fn extended_model_calibrates_all_effects_on_a_static_base() {
    assert_all_effects_calibrated("turntable_static.toml", 1e-4);
}

#[test]
fn extended_model_calibrates_all_effects_on_a_swinging_base() {
    assert_all_effects_calibrated("turntable_swing.toml", 2e-4);
}

/// The configs' geometry reduced to the measuring point off the rotation centre.
fn off_centre_only(name: &str) -> Config {
    let mut config = load(name);
    let offset = config.geometry().rotation_centre_offset_m;
    set_geometry(&mut config, &ImuGeometry { rotation_centre_offset_m: offset, ..ImuGeometry::default() });
    config
}

/// The frame term alone: with the point 5.5 cm off the centre and the velocity measured only
/// while the table is still, no measurement sees the offset, so the paper model suffices if
/// the navigation is right. Before the calibration's navigator navigated in the frame fixed
/// at the site (`NavigationFrame::SiteFixed`), the transport rate of the point's few cm of
/// travel tilted the frame after every rotation and left 4.7e-3 % (Ba, Da); now 6.6e-5 %.
#[test]
fn a_measuring_point_off_the_centre_does_not_tilt_the_held_frame() {
    let mut config = off_centre_only("turntable_static.toml");
    config.filter.measure_while_rotating = false;
    config.filter.rotation_threshold_deg_per_s = 0.01;
    let (result, _) = calibrate(&config);
    let worst = result.worst_relative_error_percent().unwrap();
    assert!(worst < 1e-4, "worst relative error {worst:e} %\n{}", result.table());
}

/// The attitude row alone: on the swinging base the point moves all the time, and the
/// attitude error turns the offset velocity the measurement takes out (`H_phi = -[u x]`,
/// `filter::OffCentreRows`). Without that row (the frame term already right) the extended
/// model stopped at 3.4e-3 % (Bg_z, Mg_zx, Mg_zy); with it 1.7e-4 %.
#[test]
fn the_attitude_error_turns_the_off_centre_velocity_on_a_swing() {
    let mut config = off_centre_only("turntable_swing.toml");
    config.filter.model = ModelName::Extended;
    let (result, calibration) = calibrate(&config);
    let worst = result.worst_relative_error_percent().unwrap();
    let (geometry, _) = calibration.geometry().unwrap();
    let (_, _, centre) = geometry_errors(&geometry, &config.geometry());
    assert!(worst < 2e-4, "worst relative error {worst:e} %\n{}", result.table());
    assert!(centre < 1e-6, "rotation-centre offset off by {centre:e} m");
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
