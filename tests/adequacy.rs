//! The default command on a turn-on transient the filter is not told about
//! (`config/transient.toml`: the swing base, ARW 0.001 deg/sqrt(h), VRW 10 ug/sqrt(Hz),
//! biases settling from +0.02 / -0.015 / +0.01 deg/h and +40 / -30 / +25 ug with 900 s):
//! honest (Monte Carlo over 20 seeds: mean e^T P^-1 e inside its chi-square 95 % band) or a
//! non-zero verdict naming the drift. Release mode.

use std::path::Path;

use sinscal::calibration::Calibration;
use sinscal::config::widening::{calibrate_adequately, Verdict};
use sinscal::config::Config;
use sinscal::maths::chi_square::{chi_square_quantile, BAND_95};
use sinscal::report::CalibrationResult;
use sinscal_pipeline::host::in_process;

const SEEDS: u64 = 20;

fn transient(seed: u64) -> Config {
    let mut config = Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/transient.toml")).unwrap();
    config.seed = seed;
    config
}

/// What the default `sinscal calibrate` does, in this thread: run, check, widen when asked.
fn calibrate(config: &Config) -> (CalibrationResult, Verdict) {
    let raw: Vec<_> = config.simulator().unwrap().collect();
    calibrate_adequately(config, |config| {
        let calibration = Calibration::from_config(config).map_err(|e| e.to_string())?;
        let calibration = in_process::calibrate(&raw, calibration).map_err(|e| e.root().to_string())?;
        Ok::<_, String>(CalibrationResult { truth: Some(config.errors), ..CalibrationResult::from_calibration(&calibration).unwrap() })
    })
    .unwrap()
}

/// Per seed: the verdict, e^T P^-1 e over the observable parameters and their count.
fn monte_carlo() -> Vec<(Verdict, f64, usize)> {
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..2u64)
            .map(|worker| {
                scope.spawn(move || {
                    (0..SEEDS)
                        .filter(|s| s % 2 == worker)
                        .map(|s| {
                            let (result, verdict) = calibrate(&transient(100 + s));
                            let (nees, dof) = result.nees_observable().unwrap();
                            (verdict, nees, dof)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers.into_iter().flat_map(|w| w.join().unwrap()).collect()
    })
}

/// Every seed either is widened to a passing model or is refused; the widened ones' mean
/// e^T P^-1 e lies inside (or below: conservative) its 95 % band. Without the checks the same
/// seeds average 872 over 24 (`sinscal montecarlo --config config/transient.toml --runs 20`).
#[test]
fn the_default_command_is_honest_on_a_turn_on_transient() {
    let runs = monte_carlo();
    let refused = runs.iter().filter(|(v, _, _)| matches!(v, Verdict::Inadequate(_))).count();
    let accepted: Vec<_> = runs.iter().filter(|(v, _, _)| !matches!(v, Verdict::Inadequate(_))).collect();
    assert!(accepted.iter().all(|(v, _, _)| *v == Verdict::Widened), "a transient must not pass unwidened");
    let n = accepted.len() as f64;
    let mean = accepted.iter().map(|(_, nees, _)| nees).sum::<f64>() / n;
    let dof: usize = accepted.iter().map(|(_, _, dof)| dof).sum();
    let upper = chi_square_quantile(dof as f64, BAND_95[1]) / n;
    let lower = chi_square_quantile(dof as f64, BAND_95[0]) / n;
    eprintln!("refused {refused} of {SEEDS}; accepted: mean e^T P^-1 e {mean:.2} (95 % band {lower:.2}..{upper:.2}, mean dof {:.1})", dof as f64 / n);
    assert!(mean <= upper, "mean e^T P^-1 e {mean:.2} above its band's upper end {upper:.2}");
}
