//! `sinscal montecarlo`: is the reported sigma honest? The same calibration over many noise
//! seeds, in this process on all cores, judged after every pass against the truth the
//! simulator used (which the estimator never sees).
//!
//! Per pass and parameter: the mean error, its standard deviation, the mean reported
//! 1-sigma and the standard deviation of `z = error / sigma` (1 when the sigma is honest).
//! For the whole estimate, the normalised estimation error squared with the full
//! covariance, `NEES = e^T P^-1 e` over the `k` parameters the run reports observable (all
//! 24 on the paper's scheme; see `ResultCovariance::nees_observable` for why the others are
//! left out): chi-square with `k` degrees of freedom for an honest filter, so the mean over
//! `N` runs is `chi2(k N) / N`; its two-sided 95 % band (statrs' chi-square quantiles) and the fraction
//! of runs outside the single-run band are reported.

pub mod figures;

use sinscal::model::covariance::nees_over;
use sinscal::model::layout::THERMAL_STATE_COUNT;
use sinscal::model::thermal::{THERMAL_STATE_NAMES, THERMAL_STATE_UNITS};
use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use sinscal::calibration::feedback::Feedback;
use sinscal::calibration::passes::Passes;
use sinscal::calibration::plan::is_unobservable;
use sinscal::calibration::precalibration::Precalibration;
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::maths::chi_square::{chi_square_quantile, BAND_95};
use sinscal::model::errors::PARAMETER_NAMES;
use sinscal_pipeline::host::in_process;
use sinscal_pipeline::protocol::{BoxError, Progress, Simulated};

use crate::options::overrides::ConfigOverrides;
use crate::options::verbosity::VerbosityArgs;
use crate::outputs::progress_bars::CountBar;
use crate::outputs::tables::{check_writable, check_writable_dir};

/// Parameters of the paper's model: the NEES's degrees of freedom when all are observable.
const PARAMETERS: usize = 24;

/// Arguments of `sinscal montecarlo`.
#[derive(Args)]
pub struct MonteCarloArgs {
    /// Run configuration (TOML): the simulated case; its seed is replaced per run.
    #[arg(long, default_value = "config/realistic.toml")]
    config: PathBuf,
    /// Replace the config's scheme with this one.
    #[arg(long)]
    scheme: Option<PathBuf>,
    /// Number of runs (noise seeds).
    #[arg(long)]
    runs: usize,
    /// Parallel runs (default: every core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Seed of the first run; run `i` uses `seed_start + i`.
    #[arg(long, default_value_t = 1)]
    seed_start: u64,
    /// Passes per run, or `auto` (overrides the config).
    #[arg(long)]
    passes: Option<Passes>,
    /// Closed-loop feedback in the first pass at the dwell boundaries: none, parameters or
    /// navigation (overrides `[calibration] feedback`).
    #[arg(long)]
    feedback: Option<Feedback>,
    /// The coarse gyro-bias pre-calibration from the dwells before the first pass: auto (when
    /// the gyro-bias prior passes the small-angle limit), on or off (overrides
    /// `[calibration] gyro_bias_precalibration`).
    #[arg(long)]
    gyro_bias_precalibration: Option<Precalibration>,
    /// Write the statistics as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the per-pass, per-parameter statistics as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write the histograms of error / sigma and of the NEES against its chi-square density
    /// (SVG and PNG) into this directory.
    #[arg(long)]
    plots: Option<PathBuf>,
    #[command(flatten)]
    verbosity: VerbosityArgs,
}

/// One run's state after one pass: the error and 1-sigma of every parameter (result
/// units), its NEES over the observable parameters and how many those are.
#[derive(Clone, Debug)]
pub struct PassSample {
    pub error: [f64; 24],
    pub sigma: [f64; 24],
    pub nees: f64,
    pub dof: usize,
    /// With thermal states: the NEES of the observable ones against the simulated IMU's
    /// change per C, and how many those are.
    pub thermal_nees: Option<(f64, usize)>,
    /// With thermal states: the NEES of the observable 24 and thermal states together, over
    /// their joint covariance, and how many those are.
    pub joint_nees: Option<(f64, usize)>,
}

/// Statistics of one parameter over the runs.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ParameterStats {
    pub mean_error: f64,
    pub std_error: f64,
    pub mean_sigma: f64,
    pub std_z: f64,
}

/// Statistics over the runs after one pass.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PassStats {
    /// Pass, from 1.
    pub pass: usize,
    /// Runs that reached this pass.
    pub runs: usize,
    /// Degrees of freedom of the NEES: the parameters observable in every run.
    pub nees_dof: usize,
    pub nees_mean: f64,
    /// The 95 % band of the mean NEES of `runs` honest runs.
    pub nees_band: [f64; 2],
    /// Fraction of runs whose NEES is outside the single-run 95 % band.
    pub outside_fraction: f64,
    pub parameters: BTreeMap<String, ParameterStats>,
    /// With thermal states: the mean NEES of the observable thermal states, its degrees of
    /// freedom and the 95 % band of the mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thermal: Option<ThermalNeesStats>,
}

/// The thermal states' NEES over the runs.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ThermalNeesStats {
    pub nees_dof: usize,
    pub nees_mean: f64,
    pub nees_band: [f64; 2],
    /// The same for the observable 24 and thermal states together (their joint covariance).
    pub joint_nees_dof: usize,
    pub joint_nees_mean: f64,
    pub joint_nees_band: [f64; 2],
}

/// The JSON of `sinscal montecarlo`: the last pass at the top level, every pass in `passes`.
#[derive(Serialize)]
struct MonteCarloJson {
    config: String,
    seeds: [u64; 2],
    runs: usize,
    nees_dof: usize,
    nees_mean: f64,
    nees_band: [f64; 2],
    outside_fraction: f64,
    parameters: BTreeMap<String, ParameterStats>,
    passes: Vec<PassStats>,
    /// Runs that failed, with the reason.
    failed: Vec<String>,
}

/// The 95 % band of the mean of `runs` independent chi-square(`dof`) values: the sum is
/// chi-square(`dof runs`), its 2.5 % and 97.5 % quantiles divided by `runs` (NaN for no
/// degrees of freedom).
pub fn nees_mean_band(runs: usize, dof: usize) -> [f64; 2] {
    BAND_95.map(|p| chi_square_quantile((dof * runs) as f64, p) / runs as f64)
}

fn mean_and_std(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = values.clone().count() as f64;
    let mean = values.clone().sum::<f64>() / n;
    let variance = values.map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, variance.sqrt())
}

/// Statistics of pass `pass` (from 1) over `samples`, one per run that reached it.
pub fn pass_stats(pass: usize, samples: &[&PassSample]) -> PassStats {
    // Runs whose observable set differs from the first's would mix distributions: the band
    // takes the smallest, and the table says which.
    let dof = samples.iter().map(|s| s.dof).min().unwrap_or(PARAMETERS);
    let single = nees_mean_band(1, dof);
    let (nees_mean, _) = mean_and_std(samples.iter().map(|s| s.nees));
    let outside = samples.iter().filter(|s| !(single[0]..=single[1]).contains(&s.nees)).count();
    let parameters = PARAMETER_NAMES
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            let (mean_error, std_error) = mean_and_std(samples.iter().map(|s| s.error[i]));
            let (mean_sigma, _) = mean_and_std(samples.iter().map(|s| s.sigma[i]));
            let (_, std_z) = mean_and_std(samples.iter().map(|s| s.error[i] / s.sigma[i]));
            (name.to_string(), ParameterStats { mean_error, std_error, mean_sigma, std_z })
        })
        .collect();
    let thermal: Vec<((f64, usize), (f64, usize))> = samples.iter().filter_map(|s| s.thermal_nees.zip(s.joint_nees)).collect();
    let thermal = (thermal.len() == samples.len() && !thermal.is_empty()).then(|| {
        let (dof, joint_dof) = (thermal.iter().map(|t| t.0 .1).min().unwrap_or(0), thermal.iter().map(|t| t.1 .1).min().unwrap_or(0));
        let ((nees_mean, _), (joint_nees_mean, _)) = (mean_and_std(thermal.iter().map(|t| t.0 .0)), mean_and_std(thermal.iter().map(|t| t.1 .0)));
        ThermalNeesStats {
            nees_dof: dof,
            nees_mean,
            nees_band: nees_mean_band(thermal.len(), dof),
            joint_nees_dof: joint_dof,
            joint_nees_mean,
            joint_nees_band: nees_mean_band(thermal.len(), joint_dof),
        }
    });
    PassStats {
        pass,
        runs: samples.len(),
        nees_dof: dof,
        nees_mean,
        nees_band: nees_mean_band(samples.len(), dof),
        outside_fraction: outside as f64 / samples.len() as f64,
        parameters,
        thermal,
    }
}

/// One calibration of `config` in this thread, through the pipeline's in-process host (the
/// first pass simulates, the later ones replay its samples); the state after every pass.
pub fn run_one(config: &Config) -> Result<Vec<PassSample>> {
    let mut source = Simulated::new(config.simulator()?, None);
    let thermal_truth = config.true_thermal().map(|t| t.linear_states());
    let mut passes = PassSamples { truth: config.errors.to_array(), thermal_truth, passes: Vec::new() };
    in_process::run(&mut source, config.navigator_settings()?, Calibration::from_config(config)?, &mut passes)?;
    Ok(passes.passes)
}

/// The [`Progress`] of a Monte Carlo run: each filter pass's error, sigma and NEES against
/// the simulator's truth, as the pass is folded.
struct PassSamples {
    truth: [f64; 24],
    /// The simulated IMU's change per C of the biases and scale factors (SI, the thermal states' order).
    thermal_truth: Option<[f64; THERMAL_STATE_COUNT]>,
    passes: Vec<PassSample>,
}

impl Progress for PassSamples {
    fn pass_progress(&mut self, _pass: u32, _done: u64) {}
    fn pass_done(&mut self, _pass: u32) {}

    fn pass_folded(&mut self, calibration: &Calibration) -> Result<(), BoxError> {
        let estimate = calibration.estimate().to_array();
        let error: [f64; 24] = std::array::from_fn(|i| estimate[i] - self.truth[i]);
        let sigma = calibration.sigma().ok_or("no sigma after a pass")?.to_array();
        let ratios = calibration.observability().ok_or("no observability after a pass")?;
        let observable: [bool; 24] = std::array::from_fn(|i| !is_unobservable(ratios[i]));
        let covariance = calibration.covariance();
        let (nees, dof) = covariance.as_ref().and_then(|c| c.nees_observable(&error, &observable)).unwrap_or((f64::NAN, PARAMETERS));
        let (mut thermal_nees, mut joint_nees) = (None, None);
        if let (Some(truth), Some((estimate, last)), Some(ratios), Some(covariance)) =
            (self.thermal_truth, calibration.thermal(), calibration.thermal_observability(), &covariance)
        {
            let thermal_error: [f64; THERMAL_STATE_COUNT] = std::array::from_fn(|i| estimate[i] - truth[i]);
            let thermal_observable = ratios.map(|r| !is_unobservable(r));
            thermal_nees = nees_over(|i, j| last.covariance_state[(i, j)], &thermal_error, &thermal_observable);
            // Over the result's covariance: the 24 first, the thermal states (result units per C) after the geometry if any.
            let first = covariance.parameters.iter().position(|name| name == THERMAL_STATE_NAMES[0]).ok_or("no thermal states in the covariance")?;
            let at = |i: usize| if i < PARAMETERS { i } else { first + i - PARAMETERS };
            let joint_error: Vec<f64> = error.iter().copied().chain((0..THERMAL_STATE_COUNT).map(|i| thermal_error[i] / THERMAL_STATE_UNITS[i / 3].1)).collect();
            let joint_observable: Vec<bool> = observable.iter().chain(&thermal_observable).copied().collect();
            joint_nees = nees_over(|i, j| covariance.matrix[at(i)][at(j)], &joint_error, &joint_observable);
        }
        self.passes.push(PassSample { error, sigma, nees, dof, thermal_nees, joint_nees });
        Ok(())
    }
}

/// The calibration of `config` once per seed of `seeds`, on `jobs` threads (default: every
/// core), each run's outcome with its seed, in seed order; `bar` counts the runs.
pub fn run_seeds(config: &Config, seeds: std::ops::RangeInclusive<u64>, jobs: Option<usize>, bar: &CountBar) -> Result<Vec<(u64, Result<Vec<PassSample>>)>> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs.unwrap_or(0)).build().context("cannot start the worker threads")?;
    Ok(pool.install(|| {
        seeds
            .into_par_iter()
            .map(|seed| {
                let mut run = config.clone();
                run.seed = seed;
                let outcome = run_one(&run);
                bar.item_done(&match &outcome {
                    Ok(passes) => format!("sinscal: seed {seed}: {} pass(es), NEES {:.2}", passes.len(), passes.last().map_or(f64::NAN, |p| p.nees)),
                    Err(error) => format!("sinscal: seed {seed}: failed: {error:#}"),
                });
                (seed, outcome)
            })
            .collect()
    }))
}

/// The statistics after each pass over the runs that reached it (at least two).
pub fn per_pass(runs: &[Vec<PassSample>]) -> Vec<PassStats> {
    let most_passes = runs.iter().map(Vec::len).max().unwrap_or(0);
    (0..most_passes)
        .map(|pass| (pass, runs.iter().filter_map(|r| r.get(pass)).collect::<Vec<_>>()))
        .filter(|(_, samples)| samples.len() >= 2)
        .map(|(pass, samples)| pass_stats(pass + 1, &samples))
        .collect()
}

/// The table of one pass's statistics.
fn table(stats: &PassStats) -> String {
    let mut out = format!(
        "after pass {}: {} runs, NEES over {} parameters: mean {:.2} (95 % band of the mean [{:.2}, {:.2}]), {:.0} % of runs outside the single-run band [{:.2}, {:.2}]\n",
        stats.pass,
        stats.runs,
        stats.nees_dof,
        stats.nees_mean,
        stats.nees_band[0],
        stats.nees_band[1],
        100.0 * stats.outside_fraction,
        nees_mean_band(1, stats.nees_dof)[0],
        nees_mean_band(1, stats.nees_dof)[1]
    );
    if let Some(t) = &stats.thermal {
        out += &format!(
            "thermal states: NEES over {} observable: mean {:.2} (95 % band of the mean [{:.2}, {:.2}]); with the 24, over their joint covariance: {} observable, mean {:.2} ([{:.2}, {:.2}])\n",
            t.nees_dof, t.nees_mean, t.nees_band[0], t.nees_band[1], t.joint_nees_dof, t.joint_nees_mean, t.joint_nees_band[0], t.joint_nees_band[1]
        );
    }
    out += &format!("{:<8} {:<11} {:>12} {:>12} {:>12} {:>8}\n", "param", "unit", "mean error", "std error", "mean sigma", "std z");
    for (name, unit) in PARAMETER_NAMES {
        let p = &stats.parameters[name];
        out += &format!("{name:<8} {unit:<11} {:>12.3e} {:>12.3e} {:>12.3e} {:>8.2}\n", p.mean_error, p.std_error, p.mean_sigma, p.std_z);
    }
    out
}

fn csv(passes: &[PassStats]) -> String {
    let mut out = String::from("pass,runs,parameter,mean_error,std_error,mean_sigma,std_z,nees_dof,nees_mean,nees_band_lo,nees_band_hi,outside_fraction\n");
    for stats in passes {
        for (name, _) in PARAMETER_NAMES {
            let p = &stats.parameters[name];
            out += &format!(
                "{},{},{name},{:e},{:e},{:e},{},{},{},{},{},{}\n",
                stats.pass,
                stats.runs,
                p.mean_error,
                p.std_error,
                p.mean_sigma,
                p.std_z,
                stats.nees_dof,
                stats.nees_mean,
                stats.nees_band[0],
                stats.nees_band[1],
                stats.outside_fraction
            );
        }
    }
    out
}

/// Run `sinscal montecarlo`.
pub fn run(args: MonteCarloArgs) -> Result<()> {
    args.verbosity.apply_to_logging();
    if args.runs < 2 {
        bail!("--runs {}: at least 2 runs are needed for a spread", args.runs);
    }
    if args.jobs == Some(0) {
        bail!("--jobs 0: at least one");
    }
    check_writable("--json", args.json.as_deref())?;
    check_writable("--csv", args.csv.as_deref())?;
    check_writable_dir("--plots", args.plots.as_deref())?;
    let Some(last_seed) = args.seed_start.checked_add(args.runs as u64 - 1) else { bail!("--seed-start {}: the seeds overflow", args.seed_start) };
    let mut config = ConfigOverrides { passes: args.passes, ..ConfigOverrides::default() }.load(&args.config)?;
    if let Some(scheme) = &args.scheme {
        let (data, origin) = crate::options::config_file::load_scheme(scheme)?;
        (config.scheme_data, config.scheme_origin, config.scheme) = (Some(data), origin, scheme.clone());
    }
    if let Some(feedback) = args.feedback {
        config.calibration.feedback = feedback;
    }
    if let Some(precalibration) = args.gyro_bias_precalibration {
        config.calibration.gyro_bias_precalibration = precalibration;
    }
    config.check_precalibration_feedback()?;
    Calibration::check_small_angle(&config)?;
    let bar = CountBar::new(args.verbosity.level(), args.runs as u64, "runs");
    let outcomes = run_seeds(&config, args.seed_start..=last_seed, args.jobs, &bar)?;
    bar.finish();
    let mut failed = Vec::new();
    let mut runs = Vec::new();
    for (seed, outcome) in outcomes {
        match outcome {
            Ok(passes) => runs.push(passes),
            Err(error) => failed.push(format!("seed {seed}: {error:#}")),
        }
    }
    for failure in &failed {
        tracing::warn!("sinscal: run failed: {failure}");
    }
    let passes = per_pass(&runs);
    let most_passes = runs.iter().map(Vec::len).max().unwrap_or(0);
    // The final state of every run, whatever its number of passes.
    let finals: Vec<&PassSample> = runs.iter().filter_map(|r| r.last()).collect();
    if finals.len() < 2 {
        bail!("{} of {} runs failed: no statistics", failed.len(), args.runs);
    }
    let last = pass_stats(most_passes, &finals);
    for stats in &passes {
        println!("{}", table(stats));
    }
    println!(
        "final ({} runs, seeds {}..={last_seed}, config {}): NEES mean {:.2}, 95 % band [{:.2}, {:.2}]: {}",
        last.runs,
        args.seed_start,
        args.config.display(),
        last.nees_mean,
        last.nees_band[0],
        last.nees_band[1],
        if (last.nees_band[0]..=last.nees_band[1]).contains(&last.nees_mean) { "consistent" } else { "NOT consistent: the sigma is not honest" }
    );
    if let Some(dir) = &args.plots {
        crate::outputs::plots::write_all(dir, &crate::commands::montecarlo::figures::figures(&finals))?;
    }
    if let Some(path) = &args.csv {
        sinscal::output_file::write_output(path, csv(&passes)).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.json {
        let json = MonteCarloJson {
            config: args.config.display().to_string(),
            seeds: [args.seed_start, last_seed],
            runs: last.runs,
            nees_dof: last.nees_dof,
            nees_mean: last.nees_mean,
            nees_band: last.nees_band,
            outside_fraction: last.outside_fraction,
            parameters: last.parameters,
            passes,
            failed: failed.clone(),
        };
        sinscal::output_file::write_output(path, serde_json::to_string_pretty(&json)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if !failed.is_empty() {
        bail!("{} of {} runs failed (the first: {})", failed.len(), args.runs, failed[0]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the tabulated chi-square(24) quantiles, 2.5 % 12.401 and 97.5 % 39.364; the
    /// band of a mean of 20 is about 24 +- 1.96 sqrt(48 / 20); no degrees of freedom, no band.
    #[test]
    fn chi_square_band() {
        let [lo, hi] = nees_mean_band(1, PARAMETERS);
        assert!((lo - 12.401).abs() < 0.001 && (hi - 39.364).abs() < 0.001, "{lo} {hi}");
        assert!(nees_mean_band(5, 0).iter().all(|end| end.is_nan()));
        const Z_975: f64 = 1.959_963_984_540_054;
        let [lo, hi] = nees_mean_band(20, PARAMETERS);
        let dof = PARAMETERS as f64;
        let half_width = Z_975 * (2.0 * dof / 20.0).sqrt();
        assert!((lo - (dof - half_width)).abs() < 0.1 && (hi - (dof + half_width)).abs() < 0.1, "{lo} {hi}");
    }
}
