//! Is the reported sigma honest? The Monte Carlo of `sinscal montecarlo` over 20 noise seeds of
//! the realistic case on the short scheme (two-minute dwells: cheap enough for CI), judged
//! with the full covariance over the parameters the runs report observable.

use std::path::Path;

use sinscal::calibration::feedback::Feedback;
use sinscal::calibration::passes::Passes;
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::motion::scheme::Scheme;
use sinscal::report::CalibrationResult;
use sinscal_pipeline::host::in_process;
use sinscal_services::commands::montecarlo::{per_pass, run_seeds, PassStats};
use sinscal_services::outputs::progress_bars::{CountBar, Verbosity};

mod common;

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
    let stats = monte_carlo(&config, SEEDS);
    assert_eq!(stats.len(), PASSES as usize);
    stats
}

/// The statistics after each pass of `seeds` runs of `config` (seeds from 100).
fn monte_carlo(config: &Config, seeds: u64) -> Vec<PassStats> {
    let bar = CountBar::new(Verbosity::Quiet, seeds, "runs");
    let runs: Vec<_> =
        run_seeds(config, 100..=100 + seeds - 1, None, &bar).unwrap().into_iter().map(|(seed, run)| run.unwrap_or_else(|e| panic!("seed {seed}: {e:#}"))).collect();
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
    assert!(stats.iter().all(|pass| pass.runs == seeds as usize));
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

/// Measured (seeds 100 to 119): NEES mean 24.78 after pass 1 (5 % of runs outside the
/// single-run band), 23.78 after passes 2 and 3; band of the mean [21.06, 27.13]. (On the
/// paper's scheme, 600 s dwells, pass 1 is not honest: 448.6, see the README.)
#[test]
fn monte_carlo_nees_is_inside_the_band_after_pass_1_and_after_the_last() {
    let stats = short_realistic_monte_carlo();
    assert_eq!(stats[0].nees_dof, 24, "the short scheme determines all 24");
    assert_inside(&stats[0]);
    assert_inside(stats.last().unwrap());
}

/// Open-loop seeds of the paper-scheme check: enough to show pass 1's NEES far outside.
const OPEN_LOOP_SEEDS: u64 = 3;

/// A single pass that tells the truth (a first-pass estimate is what `--passes 1` and the
/// live views show): on the paper's scheme (600 s
/// dwells; the short schemes do not show the problem, 600 s dwells on the short scheme
/// included: 27.1 open loop over 20 seeds) pass 1 open loop is far outside the band (12
/// seeds: NEES 448.6, Ka 7-15 sigma off), and with the closed-loop feedback of the
/// parameters and the navigation errors at every dwell boundary it is inside (20 seeds
/// 100 to 119: 23.86, band [21.06, 27.13]). 117 s in release alone (loaded machine, load 8
/// on two cores; 23 runs of 1.16 M samples): only the full scheme shows the linearisation
/// error, and the issue asks for at least 20 seeds.
#[test]
fn closed_loop_feedback_makes_pass_1_honest_on_the_paper_scheme() {
    let mut config = Config::from_file(&workspace("config/realistic.toml")).unwrap();
    config.calibration.passes = Passes::Fixed(1);
    let open_loop = &monte_carlo(&config, OPEN_LOOP_SEEDS)[0];
    assert!(open_loop.nees_mean > 10.0 * open_loop.nees_band[1], "open loop, pass 1: NEES mean {:.1}: the problem is gone?", open_loop.nees_mean);
    config.calibration.feedback = Feedback::Navigation;
    let closed_loop = &monte_carlo(&config, SEEDS)[0];
    assert_eq!(closed_loop.nees_dof, 24);
    assert_inside(closed_loop);
}

/// The closed loop carried by the pipeline's protocol: `calibrate` with feedback =
/// navigation gives the same bits over in-process, threads (`[calibration] feedback` in the
/// config) and iceoryx2 (`--feedback navigation`, which the supervisor hands the compensator
/// and the estimator) as the library call of the in-process host (the Monte Carlo's path), and not those of the
/// open loop.
#[test]
fn calibrate_carries_the_feedback_with_the_engines_bits_on_every_transport() {
    let dir = common::scratch("montecarlo", "feedback");
    let short = workspace("config/short.toml");
    let text = std::fs::read_to_string(&short).unwrap();
    let config = dir.join("feedback.toml");
    let text = text.replace("[calibration]", "[calibration]\nfeedback = \"navigation\"");
    std::fs::write(&config, with_scheme(&text, &workspace("config/schemes/short.toml"))).unwrap();
    let loaded = Config::from_file(&config).unwrap();
    assert_eq!(loaded.calibration.feedback, Feedback::Navigation);
    let raw: Vec<_> = loaded.simulator().unwrap().collect();
    let engine = in_process::calibrate(&raw, Calibration::from_config(&loaded).unwrap()).unwrap();
    let expected = CalibrationResult::from_calibration(&engine).unwrap();
    let pipeline = format!("feedback-{}", std::process::id());
    let run = |config: &Path, transport: &str, extra: &[&str]| -> CalibrationResult {
        let json = dir.join(format!("{transport}.json"));
        let mut args = vec!["calibrate", "--config", common::s(config), "--transport", transport, "-q", "--json", common::s(&json)];
        args.extend(extra);
        common::ok(common::sinscal(args));
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let runs = [
        ("in-process", run(&config, "in-process", &[])),
        ("threads", run(&config, "threads", &[])),
        ("iceoryx2", run(&short, "iceoryx2", &["--feedback", "navigation", "--pipeline", &pipeline])),
    ];
    for (transport, result) in runs {
        assert_eq!((&result.estimate, &result.sigma, &result.covariance), (&expected.estimate, &expected.sigma, &expected.covariance), "{transport}");
        assert_eq!(result.passes, expected.passes, "{transport}");
    }
    let open_loop = run(&short, "in-process", &["--feedback", "none"]);
    assert_ne!(open_loop.estimate, expected.estimate);
    let _ = std::fs::remove_dir_all(dir);
}

/// The gyro-bias pre-calibration ("pass 0", `gyro_bias_precalibration = "on"` on the short
/// scheme, with the first filter pass's closed loop) gives the in-process library call's bits over
/// in-process, threads and iceoryx2, and a replay of the simulated recording (its alignment
/// window given, the paper model) gives them too, in-process and over iceoryx2; the history
/// counts the filter passes only.
#[test]
fn calibrate_runs_the_precalibration_with_the_engines_bits_on_every_transport_and_a_replay() {
    let dir = common::scratch("montecarlo", "precalibration");
    let text = std::fs::read_to_string(workspace("config/short.toml")).unwrap();
    let config = dir.join("precalibration.toml");
    let text = text.replace("[calibration]", "[calibration]\ngyro_bias_precalibration = \"on\"\nfeedback = \"navigation\"");
    std::fs::write(&config, with_scheme(&text, &workspace("config/schemes/short.toml"))).unwrap();
    let loaded = Config::from_file(&config).unwrap();
    let raw: Vec<_> = loaded.simulator().unwrap().collect();
    let engine = in_process::calibrate(&raw, Calibration::from_config(&loaded).unwrap()).unwrap();
    assert!(engine.precalibration().is_some());
    let expected = CalibrationResult::from_calibration(&engine).unwrap();
    let pipeline = format!("precalibration-{}", std::process::id());
    let (recording, history) = (dir.join("short.bin"), dir.join("history.csv"));
    common::ok(common::sinscal(["simulate", "--config", common::s(&config), "--out", common::s(&recording)]));
    let run = |transport: &str, extra: &[&str]| -> CalibrationResult {
        let json = dir.join(format!("{transport}.json"));
        let mut args = vec!["calibrate", "--config", common::s(&config), "--transport", transport, "-q", "--json", common::s(&json)];
        args.extend(extra);
        common::ok(common::sinscal(args));
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let replay = ["--replay", common::s(&recording), "--model", "paper", "--align-seconds", "120"];
    let runs = [
        ("in-process", run("in-process", &[])),
        ("threads", run("threads", &[])),
        ("iceoryx2", run("iceoryx2", &["--pipeline", &pipeline, "--history", common::s(&history)])),
        ("replay in-process", run("in-process", &replay)),
        ("replay iceoryx2", run("iceoryx2", &[&replay[..], &["--pipeline", &pipeline]].concat())),
    ];
    for (transport, result) in runs {
        assert_eq!(result.estimate, expected.estimate, "{transport}");
        assert_eq!(result.passes, expected.passes, "{transport}");
        if !transport.starts_with("replay") {
            assert_eq!((&result.sigma, &result.covariance), (&expected.sigma, &expected.covariance), "{transport}");
        }
    }
    let passes: std::collections::BTreeSet<String> =
        std::fs::read_to_string(&history).unwrap().lines().filter(|l| !l.starts_with('#')).skip(1).map(|l| l.split(',').next().unwrap().to_string()).collect();
    assert_eq!(passes.into_iter().collect::<Vec<_>>(), ["1", "2"]);
    let _ = std::fs::remove_dir_all(dir);
}

/// `text` with its `scheme = ...` line pointing at `scheme` (the copy lives elsewhere).
fn with_scheme(text: &str, scheme: &Path) -> String {
    text.lines()
        .map(|line| if line.starts_with("scheme = ") { format!("scheme = {:?}", scheme.display().to_string()) } else { line.to_string() })
        .collect::<Vec<_>>()
        .join("\n")
}
