//! Observability: what a scheme determines, predicted before it is run (`SchemePlan`) and
//! reported after (`CalibrationResult::unobservable`), and the sigma judged by Monte Carlo
//! with the full covariance.

use std::path::Path;

use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::plan::SchemePlan;
use sinscal::report::CalibrationResult;
use sinscal::scheme::Scheme;

fn workspace(relative: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn realistic_on(scheme: &str) -> Config {
    let mut config = Config::from_file(&workspace("config/realistic.toml")).unwrap();
    config.scheme_data = Some(Scheme::from_file(&workspace(scheme)).unwrap());
    config
}

fn calibrate(config: &Config) -> CalibrationResult {
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let mut calibration = Calibration::from_config(config).unwrap();
    calibration.run_in_process(&raw).unwrap();
    CalibrationResult { truth: Some(config.errors), ..CalibrationResult::from_calibration(&calibration).unwrap() }
}

/// Turning about the vertical only never tilts the z axis against gravity: the z
/// accelerometer's bias and scale factor (and the gyro scale factors of the horizontal
/// axes, which never turn) stay unobservable. The plan says so before the run, and the run
/// says so after, printing them as not calibrated. The paper's scheme leaves none.
#[test]
fn z_only_scheme_reports_its_unobservable_parameters() {
    let z_only = realistic_on("config/schemes/z_only.toml");
    let plan = SchemePlan::for_config(&z_only).unwrap();
    for name in ["Ba_z", "Ka_z", "Kg_x", "Kg_y"] {
        assert!(plan.unobservable().contains(&name), "{name} missing from {:?}", plan.unobservable());
    }
    let result = calibrate(&z_only);
    let reported: Vec<&str> = result.unobservable.iter().map(String::as_str).collect();
    assert_eq!(reported, plan.unobservable(), "the run and the plan agree");
    assert!(result.table().contains("NOT CALIBRATED"), "{}", result.table());
    let paper = SchemePlan::for_config(&realistic_on("config/schemes/paper.toml")).unwrap();
    assert!(paper.unobservable().is_empty(), "{:?}", paper.unobservable());
    assert!(paper.observability.iter().all(|ratio| *ratio < 0.02), "{:?}", paper.observability);
}

/// The plan's predicted sigma is the sigma a run on noisy data reports (the covariance
/// does not depend on the measured values, only on the motion).
#[test]
fn plan_predicts_the_reported_sigma() {
    let config = realistic_on("config/schemes/paper.toml");
    let plan = SchemePlan::for_config(&config).unwrap();
    let result = calibrate(&config);
    for ((predicted, reported), (name, _)) in plan.sigma.to_array().iter().zip(result.sigma.to_array()).zip(sinscal::errors::PARAMETER_NAMES) {
        assert!((predicted / reported - 1.0).abs() < 0.02, "{name}: predicted {predicted:e}, reported {reported:e}");
    }
}

/// Twenty noise seeds on the realistic case: the mean of e^T P^-1 e over the 24 with the
/// full covariance is chi-square(480) / 20 if the sigma is honest, inside [19.2, 29.4]
/// with 99.9 % probability (Wilson-Hilferty).
#[test]
fn monte_carlo_nees_is_chi_square() {
    const SEEDS: u64 = 20;
    let base = Config::from_file(&workspace("config/realistic.toml")).unwrap();
    let nees: Vec<f64> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..2u64)
            .map(|worker| {
                let base = base.clone();
                scope.spawn(move || {
                    (0..SEEDS)
                        .filter(|seed| seed % 2 == worker)
                        .map(|seed| {
                            let mut config = base.clone();
                            config.seed = 100 + seed;
                            calibrate(&config).nees().unwrap()
                        })
                        .collect::<Vec<f64>>()
                })
            })
            .collect();
        workers.into_iter().flat_map(|w| w.join().unwrap()).collect()
    });
    let mean = nees.iter().sum::<f64>() / nees.len() as f64;
    eprintln!("mean e^T P^-1 e {mean:.2} over {} seeds: {nees:.1?}", nees.len());
    assert!((19.2..=29.4).contains(&mean), "mean e^T P^-1 e {mean:.2} over {} seeds: {nees:?}", nees.len());
}
