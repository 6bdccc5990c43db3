//! Observability: what a scheme determines, predicted before it is run (`SchemePlan`) and
//! reported after (`CalibrationResult::unobservable`), and the sigma judged by Monte Carlo
//! with the full covariance.

use std::path::Path;

use sinscal::calibration::feedback::Feedback;
use sinscal::calibration::passes::{Passes, AUTO_MAX_PASSES, CONVERGED_FRACTION_OF_SIGMA};
use sinscal::calibration::plan::SchemePlan;
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::motion::scheme::Scheme;
use sinscal::report::CalibrationResult;
use sinscal_pipeline::host::in_process;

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
    let calibration = in_process::calibrate(&raw, Calibration::from_config(config).unwrap()).unwrap();
    CalibrationResult { truth: Some(config.errors), ..CalibrationResult::from_calibration(&calibration).unwrap() }
}

/// Turning about the vertical only never tilts the z axis against gravity: the z
/// accelerometer's bias and scale factor (and the gyro scale factors of the horizontal
/// axes, which never turn) stay unobservable. The plan says so before the run, and the run
/// says so after, printing them as not calibrated. The paper's scheme leaves none.
#[test]
fn z_only_scheme_reports_its_unobservable_parameters() {
    let mut z_only = realistic_on("config/schemes/z_only.toml");
    z_only.calibration.passes = Passes::Fixed(3);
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
    for ((predicted, reported), (name, _)) in plan.sigma.to_array().iter().zip(result.sigma.to_array()).zip(sinscal::model::errors::PARAMETER_NAMES) {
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

/// `--passes auto` on the tactical grade (`config/grades/tactical.toml`: gyro biases to
/// 2 deg/h, scale factors to 2000 ppm, the paper's 600 s dwells) converges with the
/// closed-loop feedback of the first pass (`feedback = "navigation"`): every parameter's
/// last change below 1 % of its sigma, within the cap. Open loop, pass 1 diverged for 7 of
/// 12 seeds (NIS 301 > 300 at 9840 s). Measured (seed 7): 5 passes, e^T P^-1 e 32.6, 12 s in release.
#[test]
fn passes_auto_converges_on_the_tactical_grade() {
    let mut config = Config::from_file(&workspace("config/grades/tactical.toml")).unwrap();
    config.calibration.feedback = Feedback::Navigation;
    assert_eq!(config.calibration.passes, Passes::Auto);
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let calibration = in_process::calibrate(&raw, Calibration::from_config(&config).unwrap()).unwrap();
    let changes = calibration.changes_in_sigmas();
    assert!(calibration.is_done() && (2..=AUTO_MAX_PASSES as usize).contains(&changes.len()), "{} passes", changes.len());
    assert!(changes.last().unwrap().iter().all(|c| *c < CONVERGED_FRACTION_OF_SIGMA), "{changes:?}");
    assert!(changes[0].iter().any(|c| *c > 1.0), "pass 1 moved the estimate: {:?}", changes[0]);
    let result = CalibrationResult { truth: Some(config.errors), ..CalibrationResult::from_calibration(&calibration).unwrap() };
    assert!(result.unobservable.is_empty(), "the paper's scheme leaves none: {:?}", result.unobservable);
    eprintln!("tactical, 600 s dwells, feedback navigation: {} passes, e^T P^-1 e {:.1}", changes.len(), result.nees().unwrap());
}

/// A gyro-bias prior whose alignment heading error is past the small-angle model (the MEMS
/// grade, 300 deg/h) is refused before any pass without the gyro-bias pre-calibration, saying
/// why and what would work; with it ("auto") the pre-calibration's predicted residual counts,
/// a run with it must close the loop in pass 1 (a config error), and a residual still past the limit (a noisy
/// gyro) is refused too.
#[test]
fn a_mems_gyro_bias_prior_is_refused_with_the_reason() {
    let mut mems = Config::from_file(&workspace("config/grades/mems.toml")).unwrap();
    Calibration::check_small_angle(&mems).unwrap();
    mems.calibration.gyro_bias_precalibration = sinscal::calibration::precalibration::Precalibration::Off;
    let message = Calibration::check_small_angle(&mems).unwrap_err().to_string();
    assert!(message.contains("heading") && message.contains("small-angle") && message.contains("what would work"), "{message}");
    mems.calibration.gyro_bias_precalibration = sinscal::calibration::precalibration::Precalibration::Auto;
    mems.check_precalibration_feedback().unwrap();
    mems.calibration.feedback = Feedback::None;
    // Past the small-angle limit either way; the open loop is the config's error, naming the file and the field.
    Calibration::check_small_angle(&mems).unwrap();
    let message = mems.check_precalibration_feedback().unwrap_err().to_string();
    assert!(message.contains("mems.toml: field `calibration.feedback` = \"none\"") && message.contains("close the loop") && message.contains("not honest"), "{message}");
    mems.calibration.feedback = Feedback::Navigation;
    mems.noise.arw_deg_per_sqrt_h = 10.0;
    let message = Calibration::check_small_angle(&mems).unwrap_err().to_string();
    assert!(message.contains("pre-calibration") && message.contains("residual") && message.contains("what would work"), "{message}");
    for grade in ["navigation", "tactical", "tactical_10dph"] {
        Calibration::check_small_angle(&Config::from_file(&workspace(&format!("config/grades/{grade}.toml"))).unwrap()).unwrap();
    }
}
