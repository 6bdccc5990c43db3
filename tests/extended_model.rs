//! The extended model: inner lever arms, accelerometer delay and rotation-centre
//! offset as filter states, on the simulator's exact physics of each effect. Release mode.

mod extended_model_common;

use extended_model_common::{geometry_errors, load, set_geometry};
use sinscal::calibration::Calibration;
use sinscal::config::{Config, ModelName};
use sinscal::model::geometry::ImuGeometry;
use sinscal::report::CalibrationResult;

/// Three passes in-process; the result (truth attached) and the calibration.
fn calibrate(config: &Config) -> (CalibrationResult, Calibration) {
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let calibration = sinscal_pipeline::host::in_process::calibrate(&raw, Calibration::from_config(config).unwrap()).unwrap();
    let result = CalibrationResult { truth: Some(config.errors), gravity: Some(config.gravity()), ..CalibrationResult::from_calibration(&calibration).unwrap() };
    (result, calibration)
}

fn extended(name: &str) -> Config {
    let mut config = load(name);
    config.filter.model = ModelName::Extended;
    config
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
/// `filter::update::OffCentreRows`). Without that row (the frame term already right) the extended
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
