//! What the estimator stage tells its host while it runs: progress, the history rows, the
//! running state for live views.

use sinscal::calibration::history::HistoryRow;
use sinscal::calibration::Calibration;
use sinscal::model::errors::SensorErrors;
use sinscal::stages::estimator::Estimator;
use sinscal::stages::messages::NavSample;

use crate::latency::LatencyRecorder;
use crate::live::LIVE_PARAMETERS;
use crate::protocol::{BoxError, ProtocolError};
use crate::stamps::Stamps;

/// Something the estimator reports while it runs.
pub trait Progress {
    /// `done` samples of `pass` have been filtered.
    fn pass_progress(&mut self, pass: u32, done: u64);
    /// `pass` has ended.
    fn pass_done(&mut self, pass: u32);
    /// A filter pass has been folded into `calibration` (not the gyro-bias pre-calibration):
    /// its estimate, sigma and covariance after that pass (a Monte Carlo's per-pass rows); an
    /// error ends the run. Nothing by default.
    fn pass_folded(&mut self, _calibration: &Calibration) -> Result<(), BoxError> {
        Ok(())
    }
    /// True when [`Self::history`] wants the rows (they are computed only then).
    fn wants_history(&self) -> bool {
        false
    }
    /// The state after one velocity update; an error (a failed write) ends the run, so a
    /// history never silently loses a row.
    fn history(&mut self, _row: &HistoryRow) -> Result<(), BoxError> {
        Ok(())
    }
    /// The running state, with each progress report and at each pass end, for live views;
    /// nothing by default.
    fn live(&mut self, _view: &LiveView<'_>) {}
    /// Every sample once the estimator is done with it, with all its stamps, and whether it
    /// was later than the late threshold (for the live health's window and the trace of late
    /// samples, `sinscal latency --trace`); nothing by default.
    fn stamped(&mut self, _stamps: &Stamps, _late: bool) {}
}

/// No progress reporting.
pub struct Silent;

impl Progress for Silent {
    fn pass_progress(&mut self, _pass: u32, _done: u64) {}
    fn pass_done(&mut self, _pass: u32) {}
}

/// Hands `progress` the history row of the estimator's update, if `nav` made one (its
/// measurement count passed `*measured`) and `progress` wants it. The estimator stage calls
/// this after each navigation sample, so every host writes the same history.
pub fn observe_update(
    progress: &mut dyn Progress,
    pass: u32,
    accumulated: &SensorErrors,
    estimator: &Estimator,
    nav: &NavSample,
    measured: &mut u64,
) -> Result<(), ProtocolError> {
    if estimator.measurements() > *measured {
        *measured = estimator.measurements();
        if progress.wants_history() {
            progress.history(&HistoryRow::from_estimator(pass, accumulated, estimator, nav)).map_err(ProtocolError::Observer)?;
        }
    }
    Ok(())
}

/// What the estimator stage shows the live views.
pub struct LiveView<'a> {
    /// The filter pass running (or just finished, when `estimator` is `None`), from 0 (the
    /// gyro-bias pre-calibration shows as 0 too, without a running filter).
    pub pass: u32,
    /// Samples of the pass filtered.
    pub done: u64,
    /// Data time of the last sample filtered, s.
    pub data_time_s: f64,
    /// The calibration so far.
    pub calibration: &'a Calibration,
    /// The running pass's estimator; `None` between passes (the calibration holds the fold).
    pub estimator: Option<&'a Estimator>,
    /// The latency series so far.
    pub latency: &'a LatencyRecorder,
    /// Samples late so far.
    pub late_samples: u64,
}

impl<'a> LiveView<'a> {
    /// The view of pass `pass` after `done` samples (see the fields).
    pub fn new(
        pass: u32,
        done: u64,
        data_time_s: f64,
        calibration: &'a Calibration,
        estimator: Option<&'a Estimator>,
        latency: &'a LatencyRecorder,
        late_samples: u64,
    ) -> Self {
        LiveView { pass, done, data_time_s, calibration, estimator, latency, late_samples }
    }

    /// The running estimate and its 1-sigma in report units: the accumulated set with the
    /// running pass's residual folded in (as the pass end will), and that filter's sigma.
    pub fn estimate(&self) -> ([f64; LIVE_PARAMETERS], [f64; LIVE_PARAMETERS]) {
        match self.estimator {
            Some(estimator) => {
                let (state, state_sigma) = estimator.running_parameters();
                let estimate = self.calibration.accumulated().fold(&SensorErrors::from_state(&state));
                let sigma = SensorErrors::from_state(&state_sigma).to_parameters().to_array().map(f64::abs);
                (estimate.to_parameters().to_array(), sigma)
            }
            None => (self.calibration.estimate().to_array(), self.calibration.sigma().map_or([0.0; LIVE_PARAMETERS], |s| s.to_array())),
        }
    }
}
