//! What the extended-model tests (`tests/extended_model.rs`) and the measurement
//! `examples/extended_model_effect_table.rs` share: loading a shipped config, and the
//! geometry's errors against the simulated truth.

use std::path::Path;

use sinscal::config::Config;
use sinscal::model::geometry::ImuGeometry;

/// The shipped config `config/<name>`.
pub fn load(name: &str) -> Config {
    Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)).unwrap()
}

/// Worst lever-arm error (m), delay error (s) and rotation-centre error (m).
pub fn geometry_errors(estimate: &ImuGeometry, truth: &ImuGeometry) -> (f64, f64, f64) {
    let lever = (estimate.inner_lever_arm_x_m - truth.inner_lever_arm_x_m).amax().max((estimate.inner_lever_arm_y_m - truth.inner_lever_arm_y_m).amax());
    (lever, (estimate.accel_delay_s - truth.accel_delay_s).abs(), (estimate.rotation_centre_offset_m - truth.rotation_centre_offset_m).amax())
}

/// Sets the config's `[geometry]` to `g`.
pub fn set_geometry(config: &mut Config, g: &ImuGeometry) {
    config.geometry.inner_lever_arm_m.x = g.inner_lever_arm_x_m.into();
    config.geometry.inner_lever_arm_m.y = g.inner_lever_arm_y_m.into();
    config.geometry.accel_delay_s = g.accel_delay_s;
    config.geometry.rotation_centre_offset_m = g.rotation_centre_offset_m.into();
}
