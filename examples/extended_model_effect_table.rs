//! A measurement, printed (it checks nothing; `tests/extended_model.rs` does): each turntable
//! effect alone, then all three, paper model against extended, static and swing base,
//! noise-free; one `TABLE` line per case (the table of `docs/src/validation/extended-model.md`):
//!
//! ```text
//! cargo run --release --example extended_model_effect_table
//! ```

#[path = "../tests/extended_model_common/mod.rs"]
mod extended_model_common;

use extended_model_common::{geometry_errors, load, set_geometry};
use sinscal::calibration::Calibration;
use sinscal::config::ModelName;
use sinscal::model::geometry::ImuGeometry;
use sinscal::report::CalibrationResult;

fn main() {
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
                let raw: Vec<_> = config.simulator().unwrap().collect();
                match sinscal_pipeline::host::in_process::calibrate(&raw, Calibration::from_config(&config).unwrap()) {
                    Ok(calibration) => {
                        let result = CalibrationResult { truth: Some(config.errors), ..CalibrationResult::from_calibration(&calibration).unwrap() };
                        let geometry_error = calibration.geometry().map(|(g, _)| geometry_errors(&g, &geometry));
                        eprintln!(
                            "TABLE {base} | {effect} | {model:?} | worst {:.2e} % | worst |e/sigma| {:.3} | e^T P^-1 e {:.1} | geometry {geometry_error:?}",
                            result.worst_relative_error_percent().unwrap(),
                            result.worst_normalized_error().unwrap(),
                            result.nees().unwrap_or(f64::NAN)
                        );
                    }
                    Err(error) => eprintln!("TABLE {base} | {effect} | {model:?} | refused: {}", error.root()),
                }
            }
        }
    }
}
