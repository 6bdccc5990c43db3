//! What a run does when the adequacy checks ([`crate::stages::adequacy`]) fail: widen the model
//! honestly or say that it cannot.
//!
//! A failed split check (the early estimate disagrees with the late one) or a failed
//! worst stretch is what drifting biases look like: a turn-on transient, a warm-up. The
//! filter then gets Gauss-Markov bias states ([`crate::filter::BiasInstability`]) tuned from
//! the data, and the run is made again:
//! - correlation time: half the data time of the earliest failed split (a drift that shows
//!   before `t_s` and not after has settled within about `t_s / 2`), at least the filter's
//!   shortest ([`super::MIN_CORRELATION_MEASUREMENT_INTERVALS`] measurement intervals);
//! - 1-sigma: per sensor, the largest excess of a bias change over its predicted 1-sigma
//!   at a failed split, `sqrt(max(d_i^2 - s_i^2, 0))` over the axes (gyro deg/h,
//!   accelerometer ug), times the factors of [`SIGMA_LADDER`] in turn until a run passes
//!   every check.
//!
//! A run the user gave bias instability to is judged as it is (no tuning over the user's
//! model), and so is a failure of the whole-run NIS alone (the noise is not as assumed:
//! that is `--arw`, `--vrw`, not drift). Either, or a ladder that never passes, is an
//! inadequate model: the caller reports the failed checks and exits non-zero.

use super::{Config, MIN_CORRELATION_MEASUREMENT_INTERVALS};
use crate::report::CalibrationResult;
use crate::stages::adequacy::{CheckKind, ResultAdequacy, ResultCheck, Widening};

/// Factors on the data's bias-change excess tried in turn, smallest first: the smallest
/// widening that passes is kept (a larger one only costs sigma).
pub const SIGMA_LADDER: [f64; 3] = [0.5, 1.0, 2.0];

/// Gauss-Markov bias states for the filter, in config units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriftModel {
    pub gyro_bias_instability_deg_per_h: f64,
    pub accel_bias_instability_ug: f64,
    pub bias_correlation_s: f64,
}

/// The verdict on a run's model.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// Every check passed on the model as given.
    Adequate,
    /// Checks failed; the model was widened ([`ResultAdequacy::widened`]) and then passed.
    Widened,
    /// Checks failed and no widening helped: the reason, for the user (non-zero exit).
    Inadequate(String),
}

/// The checks that failed.
fn failed(adequacy: &ResultAdequacy) -> impl Iterator<Item = &ResultCheck> {
    adequacy.checks.iter().filter(|c| !c.pass)
}

/// True for a split check (by its name, [`CheckKind::name`]).
fn is_split(check: &ResultCheck) -> bool {
    check.bias_change.is_some()
}

/// True when the failed checks look like drift (a split or the worst stretch).
fn calls_for_drift(adequacy: &ResultAdequacy) -> bool {
    failed(adequacy).any(|c| is_split(c) || c.name == CheckKind::WorstStretch.name())
}

/// Per axis a bias change and its predicted 1-sigma.
type BiasChangeAndSigma = ([f64; 3], [f64; 3]);

/// The drift model the failed checks of `report` point at, before the ladder's factor;
/// `None` when no split check failed.
pub fn drift_from_checks(adequacy: &ResultAdequacy, config: &Config) -> Option<DriftModel> {
    let earliest = failed(adequacy).filter(|c| is_split(c)).min_by(|a, b| a.time_s.total_cmp(&b.time_s))?;
    let excess = |changes: &dyn Fn(&ResultCheck) -> Option<BiasChangeAndSigma>| {
        failed(adequacy).filter_map(changes).flat_map(|(d, s)| (0..3).map(move |i| (d[i] * d[i] - s[i] * s[i]).max(0.0).sqrt())).fold(0.0_f64, f64::max)
    };
    let gyro = excess(&|c| c.bias_change.as_ref().map(|b| (b.gyro_deg_per_h, b.gyro_sigma_deg_per_h)));
    let accel = excess(&|c| c.bias_change.as_ref().map(|b| (b.accel_ug, b.accel_sigma_ug)));
    let shortest_s = MIN_CORRELATION_MEASUREMENT_INTERVALS * f64::from(config.filter.measurement_interval_samples) / config.sample_rate_hz;
    let drift = DriftModel { gyro_bias_instability_deg_per_h: gyro, accel_bias_instability_ug: accel, bias_correlation_s: (0.5 * earliest.time_s).max(shortest_s) };
    (gyro > 0.0 || accel > 0.0).then_some(drift)
}

/// The failed checks, named with what they look like.
pub fn describe_failures(adequacy: &ResultAdequacy) -> String {
    let failed: Vec<String> =
        failed(adequacy).map(|c| format!("{} = {:.4} above its 99.9 % bound {:.4} (at {:.0} s): {}", c.name, c.value, c.bound, c.time_s, c.failure_means)).collect();
    failed.join("; ")
}

/// Run `config` with `run`; when its adequacy checks call for drift and the config has no
/// bias instability of its own, again with the drift model tuned from the data, up the
/// [`SIGMA_LADDER`]. The result returned is the last run's, with `adequacy.widened` saying
/// what was added and why.
pub fn calibrate_adequately<E>(config: &Config, mut run: impl FnMut(&Config) -> Result<CalibrationResult, E>) -> Result<(CalibrationResult, Verdict), E> {
    let first = run(config)?;
    let Some(report) = first.adequacy.clone() else { return Ok((first, Verdict::Adequate)) };
    if report.pass {
        return Ok((first, Verdict::Adequate));
    }
    let failures = describe_failures(&report);
    if config.bias_instability().is_some() {
        return Ok((
            first,
            Verdict::Inadequate(format!(
                "{failures}; the filter already models the bias instability given, so nothing is tuned: give larger values or a shorter correlation time"
            )),
        ));
    }
    let drift = match (calls_for_drift(&report), drift_from_checks(&report, config)) {
        (true, Some(drift)) => drift,
        _ => return Ok((first, Verdict::Inadequate(failures))),
    };
    let because: Vec<String> = failed(&report).map(|c| c.name.clone()).collect();
    let before = report.checks;
    let mut last = first;
    for factor in SIGMA_LADDER {
        let tried = DriftModel {
            gyro_bias_instability_deg_per_h: drift.gyro_bias_instability_deg_per_h * factor,
            accel_bias_instability_ug: drift.accel_bias_instability_ug * factor,
            ..drift
        };
        let mut widened = config.clone();
        widened.filter.gyro_bias_instability_deg_per_h = Some(tried.gyro_bias_instability_deg_per_h);
        widened.filter.accel_bias_instability_ug = Some(tried.accel_bias_instability_ug);
        widened.filter.bias_correlation_time_s = Some(tried.bias_correlation_s);
        let mut result = run(&widened)?;
        let passes = result.adequacy.as_ref().is_some_and(|a| a.pass);
        if let Some(adequacy) = result.adequacy.as_mut() {
            adequacy.widened = Some(Widening {
                gyro_bias_instability_deg_per_h: tried.gyro_bias_instability_deg_per_h,
                accel_bias_instability_ug: tried.accel_bias_instability_ug,
                bias_correlation_s: tried.bias_correlation_s,
                because: because.clone(),
                before: before.clone(),
            });
        }
        if passes {
            return Ok((result, Verdict::Widened));
        }
        last = result;
    }
    let still = last.adequacy.as_ref().map(describe_failures).unwrap_or_default();
    Ok((
        last,
        Verdict::Inadequate(format!(
            "{failures}; Gauss-Markov bias states tuned from the data (up to {:.4} deg/h, {:.3} ug, {:.0} s) did not make the model fit: {still}",
            drift.gyro_bias_instability_deg_per_h * SIGMA_LADDER[SIGMA_LADDER.len() - 1],
            drift.accel_bias_instability_ug * SIGMA_LADDER[SIGMA_LADDER.len() - 1],
            drift.bias_correlation_s
        )),
    ))
}
