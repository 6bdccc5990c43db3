//! The estimator's live views: about once a second (of wall time) it publishes the running
//! estimate with its sigma and the pipeline's health on the lossy services of
//! [`sinscal_pipeline::live`], for `sinscal monitor`. Publishing never waits for a viewer.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::Result;
use hdrhistogram::Histogram;
use sinscal_pipeline::latency::LatencyRecorder;
use sinscal_pipeline::live::{Health, LiveEstimate, LiveHeader, LivePublisher, SeriesPercentiles, ESTIMATE_LINK, HEALTH_LINK, HEALTH_SERIES};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::stamps::monotonic_now_ns;
use sinscal_pipeline::transport::ipc::IpcContext;

use sinscal_pipeline::protocol::Progress;

/// Wall time between two live samples (pass ends are published at once).
pub const LIVE_INTERVAL: Duration = Duration::from_secs(1);

// The estimator stage's view moved with it to the pipeline crate; its old path stays valid.
pub use sinscal_pipeline::protocol::LiveView;

/// Publishes the live views of the estimator; forwards progress to `inner`.
pub struct LiveProgress {
    inner: Box<dyn Progress>,
    estimate: LivePublisher<LiveEstimate>,
    health: LivePublisher<Health>,
    samples_per_pass: u64,
    late_threshold_ns: u64,
    last: Option<Instant>,
    seq: u64,
    /// Each series as it was at the last health sample, to give the interval's percentiles.
    previous: BTreeMap<&'static str, Histogram<u64>>,
}

impl LiveProgress {
    /// `inner` with the live views of `pipeline` published on `ctx`'s node; `inner` alone,
    /// said on stderr, when the live services cannot be opened (the views are advisory: they
    /// never stop a calibration).
    pub fn wrap(
        inner: Box<dyn Progress>,
        ctx: &IpcContext,
        pipeline: &PipelineName,
        samples_per_pass: Option<u64>,
        late_threshold: Option<Duration>,
    ) -> Box<dyn Progress> {
        let publishers = LivePublisher::new(ctx.node(), pipeline, ESTIMATE_LINK).and_then(|e| Ok((e, LivePublisher::new(ctx.node(), pipeline, HEALTH_LINK)?)));
        let (estimate, health) = match publishers {
            Ok(publishers) => publishers,
            Err(error) => {
                eprintln!("sinscal-estimator: live views off (sinscal monitor will see nothing): {error}");
                return inner;
            }
        };
        Box::new(LiveProgress {
            inner,
            estimate,
            health,
            samples_per_pass: samples_per_pass.unwrap_or(0),
            late_threshold_ns: late_threshold.map_or(0, |t| t.as_nanos() as u64),
            last: None,
            seq: 0,
            previous: BTreeMap::new(),
        })
    }

    /// Percentiles of `key` since the last call. Bucket by bucket (`now`'s count minus the
    /// last call's), with the last call's histogram overwritten in place: no allocation and
    /// no copy of the whole histogram (262 KB each), which took the estimator milliseconds
    /// every second under `mlockall` and made late samples (`benches/rt_trace.sh`).
    fn interval(&mut self, key: &'static str, latency: &LatencyRecorder) -> SeriesPercentiles {
        let Some(now) = latency.histogram(key) else { return SeriesPercentiles::default() };
        let Some(before) = self.previous.get_mut(key) else {
            self.previous.insert(key, now.clone());
            return window_percentiles(now, None);
        };
        let window = window_percentiles(now, Some(before));
        before.reset();
        // The same bounds: `add` cannot fail, and it resizes nothing.
        let _ = before.add(now);
        window
    }

    fn publish(&mut self, view: &LiveView<'_>) -> Result<()> {
        let (estimate, sigma) = view.estimate();
        let now_ns = monotonic_now_ns();
        let calibration = view.calibration;
        // `--passes auto`: the cap until it has converged, then the passes it took.
        let passes_done = calibration.passes_done() as u32;
        let passes = if calibration.is_done() { passes_done } else { calibration.passes().most() };
        let header = LiveHeader { seq: self.seq, published_ns: now_ns, pass: view.pass, passes, passes_done, reserved: 0 };
        let live = LiveEstimate { header, data_time_s: view.data_time_s, estimate, sigma };
        self.estimate.publish(&live)?;
        let mut series = [SeriesPercentiles::default(); HEALTH_SERIES.len()];
        for (slot, key) in series.iter_mut().zip(HEALTH_SERIES) {
            *slot = self.interval(key, view.latency);
        }
        let health = Health {
            header,
            samples_done: view.done,
            samples_per_pass: self.samples_per_pass,
            late_samples: view.late_samples,
            late_threshold_ns: self.late_threshold_ns,
            series,
        };
        self.health.publish(&health)?;
        self.seq += 1;
        Ok(())
    }
}

impl Progress for LiveProgress {
    fn pass_progress(&mut self, pass: u32, done: u64) {
        self.inner.pass_progress(pass, done);
    }

    fn pass_done(&mut self, pass: u32) {
        self.inner.pass_done(pass);
    }

    fn live(&mut self, view: &LiveView<'_>) {
        let due = view.estimator.is_none() || self.last.is_none_or(|t| t.elapsed() >= LIVE_INTERVAL);
        if due {
            self.last = Some(Instant::now());
            // A live view is advisory: a failure to publish never stops the calibration.
            let _ = self.publish(view);
        }
    }
}

/// Count, p50, p99, p99.9 and max of the values in `now` that are not in `before` (the
/// recorder only adds counts, so `before` is always within `now`).
fn window_percentiles(now: &Histogram<u64>, before: Option<&Histogram<u64>>) -> SeriesPercentiles {
    let count = now.len() - before.map_or(0, |b| b.len().min(now.len()));
    if count == 0 {
        return SeriesPercentiles::default();
    }
    // The rank of each quantile, as `value_at_quantile` counts it.
    let rank = |q: f64| ((q * count as f64).ceil() as u64).clamp(1, count);
    let ranks = [rank(0.5), rank(0.99), rank(0.999)];
    let mut values = [0u64; 3];
    let (mut seen, mut max) = (0u64, 0u64);
    for bucket in now.iter_recorded() {
        let value = bucket.value_iterated_to();
        let in_window = bucket.count_at_value().saturating_sub(before.map_or(0, |b| b.count_at(value)));
        if in_window == 0 {
            continue;
        }
        for (slot, &r) in values.iter_mut().zip(&ranks) {
            if seen < r && seen + in_window >= r {
                *slot = now.highest_equivalent(value);
            }
        }
        seen += in_window;
        max = now.highest_equivalent(value);
    }
    SeriesPercentiles { count, p50_ns: values[0], p99_ns: values[1], p999_ns: values[2], max_ns: max }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The in-place window gives what subtracting a copy of the earlier histogram gives.
    #[test]
    fn window_percentiles_equal_those_of_the_subtracted_histogram() {
        let mut now = Histogram::<u64>::new_with_bounds(1, 3_600_000_000_000, 3).unwrap();
        for i in 0..5000u64 {
            now.record(1000 + i * 7).unwrap();
        }
        let before = now.clone();
        for i in 0..3000u64 {
            now.record(20_000 + (i * i) % 900_000).unwrap();
        }
        let mut window = now.clone();
        window.subtract(&before).unwrap();
        let got = window_percentiles(&now, Some(&before));
        assert_eq!(got.count, 3000);
        assert_eq!(got.p50_ns, window.value_at_quantile(0.5));
        assert_eq!(got.p99_ns, window.value_at_quantile(0.99));
        assert_eq!(got.p999_ns, window.value_at_quantile(0.999));
        assert_eq!(got.max_ns, window.max());
        let all = window_percentiles(&now, None);
        assert_eq!((all.count, all.p50_ns, all.max_ns), (8000, now.value_at_quantile(0.5), now.max()));
    }
}
