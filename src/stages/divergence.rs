//! When the estimator has diverged: the checks after every update (finite state, no exploded
//! estimate, no grown sigma, the time-averaged NIS over windows), what they found, and the
//! error that stops a pass (see the module doc of [`crate::stages::estimator`]).

use crate::filter::{parameter_state_name, CalibrationFilter, FilterError};

use crate::model::layout;
use crate::model::layout::NAV_STATE_COUNT;

/// Velocity updates per window of the time-averaged NIS test (10 s at the default
/// 10 Hz measurement rate).
pub const NIS_WINDOW_MEASUREMENTS: u32 = 100;
/// Mean NIS over one window beyond which the filter has diverged: innovations 10 times
/// their predicted sigma (rms per axis) for a whole window. A consistent filter averages 3;
/// the shipped configs peak at 11.9 (`static.toml`, pass 1, where the first-order error
/// model meets the full preset errors; later passes below 1e-5) and `realistic.toml` at
/// 3.3 in every pass (`PassEstimate::worst_mean_nis`).
pub const NIS_DIVERGENCE_LIMIT: f64 = 300.0;
/// Consecutive windows above [`NIS_DIVERGENCE_LIMIT`] that make a divergence (30 s at the
/// default rate).
pub const NIS_DIVERGED_WINDOWS: u32 = 3;
/// A parameter estimate this many initial 1-sigmas from zero has exploded.
pub const EXPLODED_ESTIMATE_SIGMAS: f64 = 1e3;
/// A parameter 1-sigma this many times its initial value has grown, which a filter
/// without process noise on the parameters cannot do: the covariance broke down.
pub const GROWN_SIGMA_FACTOR: f64 = 2.0;

/// How the filter diverged.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Divergence {
    #[error("{0}")]
    Update(#[from] FilterError),
    #[error("the filter state or covariance is not finite (NaN or infinity)")]
    NotFinite,
    #[error("the velocity innovations averaged {mean_nis:.3e} times their variance over the last {NIS_WINDOW_MEASUREMENTS} updates, {NIS_DIVERGED_WINDOWS} such windows in a row (normalised innovation squared; consistent: 3, limit {NIS_DIVERGENCE_LIMIT})")]
    Innovations { mean_nis: f64 },
    #[error("parameter {} estimated at {estimate:.3e} (SI), {sigmas:.1e} times its initial 1-sigma (limit {EXPLODED_ESTIMATE_SIGMAS:e})", parameter_state_name(*state))]
    /// `state` in the parameter order of [`layout::canonical_state`] (the 27, the geometry, the Markov states).
    ExplodedEstimate { state: usize, estimate: f64, sigmas: f64 },
    #[error("the 1-sigma of parameter {} grew to {factor:.3} times its initial value (limit {GROWN_SIGMA_FACTOR}): the covariance broke down", parameter_state_name(*state))]
    GrownSigma { state: usize, factor: f64 },
}

/// The divergence checks on a filter's state after an update (see the module doc).
pub(crate) fn check_filter<const N: usize, const P: usize>(filter: &CalibrationFilter<N, P>, initial_sigma: &[f64]) -> Result<(), Divergence> {
    if !(filter.x.iter().all(|v| v.is_finite()) && filter.p.diagonal().iter().all(|v| v.is_finite())) {
        return Err(Divergence::NotFinite);
    }
    let sigma = filter.sigma();
    for state in NAV_STATE_COUNT..N {
        let initial = initial_sigma[state];
        if initial == 0.0 {
            continue; // a pinned state
        }
        let sigmas = filter.x[state].abs() / initial;
        if sigmas > EXPLODED_ESTIMATE_SIGMAS {
            return Err(Divergence::ExplodedEstimate { state: layout::canonical_state(P, state - NAV_STATE_COUNT), estimate: filter.x[state], sigmas });
        }
        let factor = sigma[state] / initial;
        if factor > GROWN_SIGMA_FACTOR {
            return Err(Divergence::GrownSigma { state: layout::canonical_state(P, state - NAV_STATE_COUNT), factor });
        }
    }
    Ok(())
}

/// The time-averaged NIS over consecutive windows of [`NIS_WINDOW_MEASUREMENTS`].
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct NisWindow {
    sum: f64,
    count: u32,
    /// Full windows in a row whose mean was above the limit.
    windows_over: u32,
    pub(crate) worst_mean: f64,
}

impl NisWindow {
    /// Add one update's NIS; an error when it completes the last of
    /// [`NIS_DIVERGED_WINDOWS`] windows in a row above the limit.
    pub(crate) fn add(&mut self, nis: f64) -> Result<(), Divergence> {
        self.sum += nis;
        self.count += 1;
        if self.count < NIS_WINDOW_MEASUREMENTS {
            return Ok(());
        }
        let mean_nis = self.sum / f64::from(self.count);
        let over = mean_nis.is_nan() || mean_nis > NIS_DIVERGENCE_LIMIT;
        *self = NisWindow { windows_over: if over { self.windows_over + 1 } else { 0 }, worst_mean: self.worst_mean.max(mean_nis), ..NisWindow::default() };
        match self.windows_over >= NIS_DIVERGED_WINDOWS {
            true => Err(Divergence::Innovations { mean_nis }),
            false => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One outlier, however large, spoils one window and is forgotten; innovations far
    /// beyond their covariance for three windows in a row are a divergence.
    #[test]
    fn nis_test_trips_on_sustained_innovations_not_on_one_outlier() {
        let mut window = NisWindow::default();
        let consistent = 3.0;
        for k in 0..10 * NIS_WINDOW_MEASUREMENTS {
            let nis = if k % (2 * NIS_WINDOW_MEASUREMENTS) == 7 { 1e12 } else { consistent };
            assert_eq!(window.add(nis), Ok(()), "update {k}");
        }
        let sustained = 2.0 * NIS_DIVERGENCE_LIMIT;
        let trips = (0..NIS_DIVERGED_WINDOWS * NIS_WINDOW_MEASUREMENTS).map(|_| window.add(sustained)).position(|r| r.is_err());
        assert_eq!(trips, Some((NIS_DIVERGED_WINDOWS * NIS_WINDOW_MEASUREMENTS - 1) as usize));
        assert!(window.worst_mean > 1e9);
    }
}
