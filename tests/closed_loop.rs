//! The closed loop of the first pass, one step on its own: it moves the estimator to new
//! coordinates without changing the total estimate or its covariance.

use std::path::Path;

use nalgebra::SVector;
use sinscal::calibration::feedback::Feedback;
use sinscal::calibration::{fold_jacobian, Calibration};
use sinscal::config::Config;
use sinscal::model::errors::SensorErrors;
use sinscal::model::layout::ERROR_STATE_COUNT;
use sinscal::stages::compensator::Compensator;
use sinscal::stages::estimator::Estimator;

/// A closed-loop step changes the coordinates, not the estimate: the total error's mean
/// `fold(A, r^)` and covariance `J(A) P J(A)^T` are the same before and after it, to
/// rounding, and the parameter states are zero after it.
#[test]
fn a_closed_loop_step_keeps_the_total_estimate_and_its_covariance() {
    let mut config = Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/short.toml")).unwrap();
    config.calibration.feedback = Feedback::Navigation;
    let calibration = Calibration::from_config(&config).unwrap();
    let (mut compensator, mut navigator, mut estimator) = (calibration.compensator(), calibration.navigator(), calibration.estimator());
    // Past the alignment and the first rotation, stopped at a block boundary.
    for (k, sample) in config.simulator().unwrap().enumerate() {
        if k > 15_000 && estimator.at_block_boundary() {
            break;
        }
        estimator.process(&navigator.process(&compensator.process(&sample)).unwrap()).unwrap();
    }
    let total = |compensator: &Compensator, estimator: &Estimator| {
        let applied = *compensator.errors();
        let jacobian = fold_jacobian(&applied);
        let mean = SVector::<f64, ERROR_STATE_COUNT>::from(applied.fold(&SensorErrors::from_state(&estimator.running_parameters().0)).to_state());
        (mean, jacobian * estimator.running_covariance() * jacobian.transpose())
    };
    let (mean_before, covariance_before) = total(&compensator, &estimator);
    assert!(mean_before.amax() > 0.0);
    calibration.close_loop(&mut compensator, &mut navigator, &mut estimator);
    assert_eq!(estimator.running_parameters().0, [0.0; ERROR_STATE_COUNT]);
    let (mean_after, covariance_after) = total(&compensator, &estimator);
    for i in 0..ERROR_STATE_COUNT {
        assert!((mean_after[i] - mean_before[i]).abs() <= 1e-12 * mean_before[i].abs().max(1e-12), "state {i}: {} vs {}", mean_after[i], mean_before[i]);
        for j in 0..ERROR_STATE_COUNT {
            let scale = (covariance_before[(i, i)] * covariance_before[(j, j)]).sqrt();
            assert!((covariance_after[(i, j)] - covariance_before[(i, j)]).abs() <= 1e-9 * scale, "covariance ({i}, {j})");
        }
    }
}
