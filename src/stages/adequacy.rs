//! Is the model adequate for these data? Checks the estimator runs on every pass, observing
//! only (the estimates are the same bits with or without them), from what the filter
//! computes anyway: its innovations and its running estimate.
//!
//! A Kalman filter whose model is right has two properties that effects it leaves out break:
//!
//! 1. **Innovations** `nu_k = z_k - H x_k` with covariance `S_k`: whitened,
//!    `u_k = L_k^-1 nu_k` (`S_k = L_k L_k^T`), they are independent unit normals. So
//!    - the mean NIS `(1/N) sum u_k^T u_k` over the pass is `chi2(3N) / N` (mean 3): above its
//!      99.9 % point, the velocity errors are larger than the model lets them be;
//!    - the mean NIS over each stretch of [`STRETCH_MEASUREMENTS`] updates is `chi2(3W) / W`:
//!      the worst stretch is judged at 99.9 % after a Bonferroni correction over the stretches
//!      (something happens in one part of the data only: a turn-on transient, a bump);
//!    - the lag-one correlation `r = sum u_k . u_{k-1} / (3 (N - 1))` is zero within
//!      `WHITENESS_Z / sqrt(3 (N - 1))` (two-sided 99.9 %). Reported, **not judged**: the
//!      filter's own discretisation (the velocity noise lumped per measurement interval)
//!      correlates consecutive innovations by r = 0.07 on data that follow its model exactly
//!      (`config/realistic.toml`, whose sigma the Monte Carlo finds honest), far beyond the
//!      chance bound, and a turn-on transient changes it by less than that.
//!
//!    On noise-free data the filter's noise floor is far above the innovations, so all
//!    three sit near zero: a conservative sigma passes, as it should.
//! 2. **Running estimates**: `x(t)` is `E[p | data up to t]`, so for constant parameters `p`
//!    the change after a split time `t_s`, `d = x(T) - x(t_s)`, is independent of the final
//!    error and has covariance `P(t_s) - P(T)`: the information the data after `t_s` added.
//!    `d^T (P(t_s) - P(T))^+ d` is chi-square with as many degrees of freedom as the later
//!    data added information in (directions where it cut the variance by less than
//!    [`MIN_VARIANCE_REDUCTION`] are left out: nothing to compare there). It is the test
//!    that the estimate from the data before `t_s` agrees with that from the data after,
//!    within their covariances, without a second filter run. Split at
//!    [`SPLIT_FRACTIONS`] of the pass's updates. A bias that drifts (a turn-on transient, a
//!    warm-up) makes the early estimate disagree with the late one.
//!
//! Each judged check is at 99.9 %, so a run whose model holds fails one by chance with a
//! probability below 0.6 % (6 judged checks).

use nalgebra::{SymmetricEigen, Vector3};

use crate::filter::ParameterCovariance;
use crate::maths::chi_square::{chi_square_quantile, P_999};
use crate::maths::units::{DEG_PER_H, MICRO_G};
use crate::model::layout::ERROR_STATE_COUNT;

/// Updates per stretch of the per-stretch NIS (60 s at the default 10 Hz measurement rate).
pub const STRETCH_MEASUREMENTS: u64 = 600;
/// Updates between two snapshots of the running estimate (20 s at 10 Hz); the split points
/// are the snapshots nearest [`SPLIT_FRACTIONS`].
pub const SNAPSHOT_EVERY_MEASUREMENTS: u64 = 200;
/// Where the running estimate is split: fractions of the pass's velocity updates.
pub const SPLIT_FRACTIONS: [f64; 4] = [0.125, 0.25, 0.5, 0.75];
/// A direction in which the data after a split cut the variance by less than this fraction
/// is left out of the split test: the later data say nothing there to compare.
pub const MIN_VARIANCE_REDUCTION: f64 = 1e-3;
/// Two-sided 99.9 % point of the standard normal (the whiteness check's chance bound).
pub const WHITENESS_Z: f64 = 3.290_526_731_491_926;
/// Checks in a report: mean NIS, worst stretch, whiteness, one per split.
pub const CHECK_COUNT: usize = 3 + SPLIT_FRACTIONS.len();

/// Which check (the names the result and the table print).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CheckKind {
    /// Mean NIS over the pass.
    Innovations,
    /// The worst stretch's mean NIS.
    WorstStretch,
    /// Lag-one correlation of the whitened innovations.
    Whiteness,
    /// Running estimate before and after the split at `SPLIT_FRACTIONS[i]`.
    Split(usize),
}

impl CheckKind {
    /// The check's name in the result.
    pub fn name(self) -> &'static str {
        match self {
            CheckKind::Innovations => "innovations_mean_nis",
            CheckKind::WorstStretch => "innovations_worst_stretch",
            CheckKind::Whiteness => "innovations_whiteness",
            CheckKind::Split(0) => "split_at_1/8",
            CheckKind::Split(1) => "split_at_1/4",
            CheckKind::Split(2) => "split_at_1/2",
            CheckKind::Split(_) => "split_at_3/4",
        }
    }

    /// What a failure of this check looks like, for the user.
    pub fn failure_means(self) -> &'static str {
        match self {
            CheckKind::Innovations => "the velocity errors are larger than the model allows over the whole run: noise not as assumed (--arw, --vrw too small), or an effect the model leaves out (unmodelled base motion, temperature)",
            CheckKind::WorstStretch => "one stretch of the data does not fit the model: a turn-on transient (the biases settling), a bump or jolt of the base, a temperature step",
            CheckKind::Whiteness => "(reported, not judged: the filter's discretisation correlates consecutive innovations by about 0.07 on data that follow its model) much larger: an effect the model does not have, which the states chase (unmodelled base motion such as heave or sway)",
            CheckKind::Split(_) => "the estimate from the data before the split disagrees with the estimate from the data after it: the biases drift (a turn-on transient or warm-up; temperature), which constant parameters cannot follow",
        }
    }
}

/// How the gyro and accelerometer biases the running estimate holds changed after a split:
/// the drift a failed split check points at.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BiasChange {
    /// `Bg(T) - Bg(t_s)`, deg/h.
    pub gyro_deg_per_h: [f64; 3],
    /// `Ba(T) - Ba(t_s)`, ug.
    pub accel_ug: [f64; 3],
    /// 1-sigma of those changes were the model right (`sqrt diag (P(t_s) - P(T))`), deg/h.
    pub gyro_sigma_deg_per_h: [f64; 3],
    /// The same for the accelerometer biases, ug.
    pub accel_sigma_ug: [f64; 3],
}

/// One check: its value against its bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdequacyCheck {
    pub kind: CheckKind,
    /// False when the data were too short for it (no stretch, no split); it then passes.
    pub evaluated: bool,
    /// False for a check only reported (whiteness, see the module doc); it then passes.
    pub judged: bool,
    pub value: f64,
    /// The 99.9 % bound the value must not exceed.
    pub bound: f64,
    /// Chi-square degrees of freedom of the value (NIS and split checks; 0 for whiteness).
    pub degrees_of_freedom: u64,
    /// Data time the check refers to, s (the worst stretch's start, the split time); 0 otherwise.
    pub time_s: f64,
    /// Split checks: the biases' change after the split.
    pub bias_change: Option<BiasChange>,
}

impl AdequacyCheck {
    /// Not above the bound (a check not evaluated passes).
    pub fn passes(&self) -> bool {
        !self.evaluated || !self.judged || self.value <= self.bound
    }

    fn not_evaluated(kind: CheckKind) -> Self {
        AdequacyCheck { kind, evaluated: false, judged: kind != CheckKind::Whiteness, value: 0.0, bound: 0.0, degrees_of_freedom: 0, time_s: 0.0, bias_change: None }
    }
}

/// The checks of one pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdequacyReport {
    pub checks: [AdequacyCheck; CHECK_COUNT],
}

impl AdequacyReport {
    /// Every check passes.
    pub fn passes(&self) -> bool {
        self.checks.iter().all(AdequacyCheck::passes)
    }

    /// The checks that fail.
    pub fn failed(&self) -> impl Iterator<Item = &AdequacyCheck> {
        self.checks.iter().filter(|c| !c.passes())
    }

    /// The failed split check with the earliest split, if any: where the drift shows first.
    pub fn earliest_failed_split(&self) -> Option<&AdequacyCheck> {
        self.failed().find(|c| matches!(c.kind, CheckKind::Split(_)))
    }
}

/// The running estimate of the 27 parameter states at one update.
#[derive(Clone, Debug)]
struct Snapshot {
    measurements: u64,
    time_s: f64,
    estimate: [f64; ERROR_STATE_COUNT],
    covariance: ParameterCovariance,
}

/// What the checks collect over a pass (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct AdequacyMonitor {
    nis_sum: f64,
    count: u64,
    lag_sum: f64,
    previous: Option<Vector3<f64>>,
    stretch_sum: f64,
    stretch_count: u64,
    stretch_start_s: f64,
    stretches: u64,
    /// The worst stretch's mean NIS and start time.
    worst_stretch: Option<(f64, f64)>,
    snapshots: Vec<Snapshot>,
}

impl AdequacyMonitor {
    /// Take one update's NIS and whitened innovation at data time `time_s`; true when the
    /// running estimate is due for a snapshot ([`Self::snapshot`]).
    pub fn after_update(&mut self, time_s: f64, nis: f64, whitened: &Vector3<f64>) -> bool {
        self.nis_sum += nis;
        self.count += 1;
        if let Some(previous) = self.previous.replace(*whitened) {
            self.lag_sum += whitened.dot(&previous);
        }
        if self.stretch_count == 0 {
            self.stretch_start_s = time_s;
        }
        self.stretch_sum += nis;
        self.stretch_count += 1;
        if self.stretch_count == STRETCH_MEASUREMENTS {
            let mean = self.stretch_sum / STRETCH_MEASUREMENTS as f64;
            if self.worst_stretch.is_none_or(|(worst, _)| mean > worst) {
                self.worst_stretch = Some((mean, self.stretch_start_s));
            }
            self.stretches += 1;
            (self.stretch_sum, self.stretch_count) = (0.0, 0);
        }
        self.count.is_multiple_of(SNAPSHOT_EVERY_MEASUREMENTS)
    }

    /// Keep the running estimate of the 27 (SI) and its covariance at data time `time_s`.
    pub fn snapshot(&mut self, time_s: f64, estimate: [f64; ERROR_STATE_COUNT], covariance: ParameterCovariance) {
        self.snapshots.push(Snapshot { measurements: self.count, time_s, estimate, covariance });
    }

    /// The filter's parameter states moved to new coordinates `r' = T (r - r^)` (a closed-loop
    /// step, `r^` the running estimate then): the kept snapshots move with them.
    pub fn change_coordinates(&mut self, transform: &ParameterCovariance, running: &[f64; ERROR_STATE_COUNT]) {
        let running = nalgebra::SVector::<f64, ERROR_STATE_COUNT>::from(*running);
        for snapshot in &mut self.snapshots {
            snapshot.estimate = (transform * (nalgebra::SVector::from(snapshot.estimate) - running)).into();
            let moved = transform * snapshot.covariance * transform.transpose();
            snapshot.covariance = 0.5 * (moved + moved.transpose());
        }
    }

    /// The checks, with the pass's final estimate of the 27 (SI) and its covariance.
    pub fn finish(&self, estimate: &[f64; ERROR_STATE_COUNT], covariance: &ParameterCovariance) -> AdequacyReport {
        let mut checks = [AdequacyCheck::not_evaluated(CheckKind::Innovations); CHECK_COUNT];
        if self.count > 0 {
            let n = self.count as f64;
            let dof = 3.0 * n;
            checks[0] =
                AdequacyCheck { evaluated: true, value: self.nis_sum / n, bound: chi_square_quantile(dof, P_999) / n, degrees_of_freedom: 3 * self.count, ..checks[0] };
        }
        checks[1] = AdequacyCheck::not_evaluated(CheckKind::WorstStretch);
        if let Some((mean, start_s)) = self.worst_stretch {
            let w = STRETCH_MEASUREMENTS as f64;
            let p = 1.0 - (1.0 - P_999) / self.stretches as f64;
            checks[1] = AdequacyCheck {
                evaluated: true,
                value: mean,
                bound: chi_square_quantile(3.0 * w, p) / w,
                degrees_of_freedom: 3 * STRETCH_MEASUREMENTS,
                time_s: start_s,
                ..checks[1]
            };
        }
        checks[2] = AdequacyCheck::not_evaluated(CheckKind::Whiteness);
        if self.count > 2 {
            let pairs = 3.0 * (self.count - 1) as f64;
            checks[2] = AdequacyCheck { evaluated: true, value: self.lag_sum / pairs, bound: WHITENESS_Z / pairs.sqrt(), ..checks[2] };
        }
        for (i, fraction) in SPLIT_FRACTIONS.iter().enumerate() {
            let kind = CheckKind::Split(i);
            let target = fraction * self.count as f64;
            let nearest = self.snapshots.iter().min_by(|a, b| (a.measurements as f64 - target).abs().total_cmp(&(b.measurements as f64 - target).abs()));
            checks[3 + i] = match nearest.filter(|s| s.measurements < self.count) {
                Some(early) => split_check(kind, early, estimate, covariance),
                None => AdequacyCheck::not_evaluated(kind),
            };
        }
        AdequacyReport { checks }
    }
}

/// The split test of the module doc: `d = x(T) - x(t_s)` against `P(t_s) - P(T)`, in the
/// coordinates that make `P(t_s)` the identity (correlation form, then its Cholesky factor),
/// where the eigenvalues of the gain are the fractions of the variance the later data removed.
fn split_check(kind: CheckKind, early: &Snapshot, estimate: &[f64; ERROR_STATE_COUNT], covariance: &ParameterCovariance) -> AdequacyCheck {
    let not_evaluated = AdequacyCheck::not_evaluated(kind);
    let d = nalgebra::SVector::<f64, ERROR_STATE_COUNT>::from(std::array::from_fn(|i| estimate[i] - early.estimate[i]));
    let gain = early.covariance - covariance;
    // Pinned states (zero variance) are left out: unit diagonal, no change, no gain.
    let scale = early.covariance.diagonal().map(|v| if v > 0.0 { 1.0 / v.sqrt() } else { 0.0 });
    let mut correlation = ParameterCovariance::from_fn(|i, j| early.covariance[(i, j)] * scale[i] * scale[j]);
    for i in 0..ERROR_STATE_COUNT {
        if scale[i] == 0.0 {
            correlation[(i, i)] = 1.0;
        }
    }
    let Some(cholesky) = correlation.cholesky() else { return not_evaluated };
    let l = cholesky.l();
    let scaled_gain = ParameterCovariance::from_fn(|i, j| gain[(i, j)] * scale[i] * scale[j]);
    let Some(l_inverse) = l.try_inverse() else { return not_evaluated };
    let whitened_gain = l_inverse * scaled_gain * l_inverse.transpose();
    let whitened_d = l_inverse * d.component_mul(&scale);
    let eigen = SymmetricEigen::new(0.5 * (whitened_gain + whitened_gain.transpose()));
    let (mut value, mut dof) = (0.0, 0u64);
    for (k, lambda) in eigen.eigenvalues.iter().enumerate() {
        if *lambda > MIN_VARIANCE_REDUCTION {
            value += eigen.eigenvectors.column(k).dot(&whitened_d).powi(2) / lambda;
            dof += 1;
        }
    }
    if dof == 0 {
        return not_evaluated;
    }
    let sigma = |i: usize| gain[(i, i)].max(0.0).sqrt();
    let bias_change = BiasChange {
        gyro_deg_per_h: std::array::from_fn(|i| d[i] / DEG_PER_H),
        accel_ug: std::array::from_fn(|i| d[3 + i] / MICRO_G),
        gyro_sigma_deg_per_h: std::array::from_fn(|i| sigma(i) / DEG_PER_H),
        accel_sigma_ug: std::array::from_fn(|i| sigma(3 + i) / MICRO_G),
    };
    AdequacyCheck {
        kind,
        evaluated: true,
        judged: true,
        value,
        bound: chi_square_quantile(dof as f64, P_999),
        degrees_of_freedom: dof,
        time_s: early.time_s,
        bias_change: Some(bias_change),
    }
}

/// One check as the result carries it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResultCheck {
    pub name: String,
    /// False when the data were too short for it (it then passes).
    pub evaluated: bool,
    /// False for a check only reported, not judged (whiteness).
    pub judged: bool,
    pub value: f64,
    /// The 99.9 % bound.
    pub bound: f64,
    pub pass: bool,
    /// Chi-square degrees of freedom of the value (0: a standard normal's `|z|`).
    pub degrees_of_freedom: u64,
    /// Data time the check refers to (the worst stretch's start, the split time), s.
    pub time_s: f64,
    /// Split checks: the biases' change after the split.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub bias_change: Option<ResultBiasChange>,
    /// What a failure looks like.
    pub failure_means: String,
}

/// [`BiasChange`] in the result.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResultBiasChange {
    pub gyro_deg_per_h: [f64; 3],
    pub accel_ug: [f64; 3],
    pub gyro_sigma_deg_per_h: [f64; 3],
    pub accel_sigma_ug: [f64; 3],
}

/// Gauss-Markov bias states the run added because a check failed, tuned from the data.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Widening {
    pub gyro_bias_instability_deg_per_h: f64,
    pub accel_bias_instability_ug: f64,
    pub bias_correlation_s: f64,
    /// The checks that called for it (names).
    pub because: Vec<String>,
    /// The checks of the run before the widening.
    pub before: Vec<ResultCheck>,
}

/// The `adequacy` member of the result.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResultAdequacy {
    /// Every check passes.
    pub pass: bool,
    pub checks: Vec<ResultCheck>,
    /// The model was widened and run again (absent: the first run's model).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub widened: Option<Widening>,
}

impl From<&AdequacyReport> for ResultAdequacy {
    fn from(report: &AdequacyReport) -> Self {
        let checks = report
            .checks
            .iter()
            .map(|c| ResultCheck {
                name: c.kind.name().to_string(),
                evaluated: c.evaluated,
                judged: c.judged,
                value: c.value,
                bound: c.bound,
                pass: c.passes(),
                degrees_of_freedom: c.degrees_of_freedom,
                time_s: c.time_s,
                bias_change: c.bias_change.map(|b| ResultBiasChange {
                    gyro_deg_per_h: b.gyro_deg_per_h,
                    accel_ug: b.accel_ug,
                    gyro_sigma_deg_per_h: b.gyro_sigma_deg_per_h,
                    accel_sigma_ug: b.accel_sigma_ug,
                }),
                failure_means: c.kind.failure_means().to_string(),
            })
            .collect();
        ResultAdequacy { pass: report.passes(), checks, widened: None }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// Unit normal innovations pass the NIS and whiteness checks; the same with a slowly
    /// varying offset (a drift the model does not have) fail both.
    #[test]
    fn innovation_checks_pass_white_noise_and_fail_a_drift() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let report = |offset: &dyn Fn(u64) -> f64, rng: &mut ChaCha8Rng| {
            let mut monitor = AdequacyMonitor::default();
            for k in 0..20_000u64 {
                let u = Vector3::from_fn(|_, _| StandardNormal.sample(rng)) + Vector3::repeat(offset(k));
                monitor.after_update(k as f64 * 0.1, u.norm_squared(), &u);
            }
            monitor.finish(&[0.0; ERROR_STATE_COUNT], &ParameterCovariance::identity())
        };
        let white = report(&|_| 0.0, &mut rng);
        assert!(white.checks[..3].iter().all(|c| c.evaluated && c.passes()), "{:?}", white.checks);
        let drift = report(&|k| 2.0 * (-(k as f64) / 3000.0).exp(), &mut rng);
        assert!(!drift.checks[0].passes() && !drift.checks[1].passes(), "{:?}", drift.checks);
        assert!(drift.checks[2].value > drift.checks[2].bound && white.checks[2].value < white.checks[2].bound, "{:?}", drift.checks[2]);
        assert!(drift.checks[1].time_s < 60.0, "the worst stretch is the first: {:?}", drift.checks[1]);
    }

    /// A constant parameter observed in white noise: the running estimate's change after the
    /// split matches `P(t_s) - P(T)` (the split check passes); a parameter that jumps half way
    /// fails it.
    #[test]
    fn split_check_passes_a_constant_and_fails_a_jump() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut run = |jump: f64| {
            let (mut mean, mut variance) = (0.0, 1.0);
            let noise_variance: f64 = 0.01;
            let mut monitor = AdequacyMonitor::default();
            let steps = 4000u64;
            for k in 0..steps {
                let truth = if k >= steps / 2 { jump } else { 0.0 };
                let noise: f64 = StandardNormal.sample(&mut rng);
                let z = truth + noise_variance.sqrt() * noise;
                let s = variance + noise_variance;
                let innovation = z - mean;
                let gain = variance / s;
                mean += gain * innovation;
                variance *= 1.0 - gain;
                let u = Vector3::new(innovation / s.sqrt(), 0.0, 0.0);
                let mut covariance = ParameterCovariance::zeros();
                covariance[(0, 0)] = variance;
                let mut estimate = [0.0; ERROR_STATE_COUNT];
                estimate[0] = mean;
                if monitor.after_update(k as f64, u.norm_squared(), &u) {
                    monitor.snapshot(k as f64, estimate, covariance);
                }
                if k + 1 == steps {
                    return monitor.finish(&estimate, &covariance);
                }
            }
            unreachable!()
        };
        let constant = run(0.0);
        assert!(constant.checks[3..].iter().all(|c| c.evaluated && c.passes() && c.degrees_of_freedom == 1), "{:?}", constant.checks);
        let jumped = run(0.05);
        assert!(!jumped.checks[3].passes() && !jumped.checks[4].passes(), "{:?}", jumped.checks);
    }
}
