//! Is the reported sigma honest? The Monte Carlo of `sinscal montecarlo` over 20 noise seeds of
//! the realistic case on the short scheme (two-minute dwells: cheap enough for CI), judged
//! with the full covariance over the parameters the runs report observable.

use std::path::Path;

use sinscal::config::{Config, Passes};
use sinscal::scheme::Scheme;
use sinscal_services::montecarlo::{per_pass, run_seeds, PassStats};
use sinscal_services::progress::{CountBar, Verbosity};

/// Seeds of the Monte Carlo (the issue asks for at least 20).
const SEEDS: u64 = 20;
/// Passes of each run.
const PASSES: u32 = 3;

fn workspace(relative: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(relative)
}

/// The statistics after each pass of `SEEDS` runs of the realistic case on the short scheme.
fn short_realistic_monte_carlo() -> Vec<PassStats> {
    let mut config = Config::from_file(&workspace("config/realistic.toml")).unwrap();
    config.scheme_data = Some(Scheme::from_file(&workspace("config/schemes/short.toml")).unwrap());
    config.calibration.passes = Passes::Fixed(PASSES);
    let bar = CountBar::new(Verbosity::Quiet, SEEDS, "runs");
    let runs: Vec<_> =
        run_seeds(&config, 100..=100 + SEEDS - 1, None, &bar).unwrap().into_iter().map(|(seed, run)| run.unwrap_or_else(|e| panic!("seed {seed}: {e:#}"))).collect();
    let stats = per_pass(&runs);
    for pass in &stats {
        eprintln!(
            "pass {}: NEES over {} mean {:.2}, band [{:.2}, {:.2}], {:.0} % of runs outside",
            pass.pass,
            pass.nees_dof,
            pass.nees_mean,
            pass.nees_band[0],
            pass.nees_band[1],
            100.0 * pass.outside_fraction
        );
    }
    assert_eq!(stats.len(), PASSES as usize);
    assert!(stats.iter().all(|pass| pass.runs == SEEDS as usize));
    stats
}

fn assert_inside(stats: &PassStats) {
    let [lo, hi] = stats.nees_band;
    assert!(
        (lo..=hi).contains(&stats.nees_mean),
        "after pass {}: NEES mean {:.2} over {} parameters outside the 95 % band [{lo:.2}, {hi:.2}]",
        stats.pass,
        stats.nees_mean,
        stats.nees_dof
    );
}

#[test]
fn monte_carlo_nees_is_inside_the_band_after_the_last_pass() {
    let stats = short_realistic_monte_carlo();
    assert_inside(stats.last().unwrap());
}
