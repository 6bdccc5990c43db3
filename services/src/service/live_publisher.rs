//! The estimator's live views: about once a second (of wall time) it publishes the running
//! estimate with its sigma and the pipeline's health on the lossy services of
//! [`sinscal_pipeline::live`], for `sinscal monitor`. Publishing never waits for a viewer.

use std::time::{Duration, Instant};

use anyhow::Result;
use sinscal_pipeline::latency::LatencyRecorder;
use sinscal_pipeline::live::{Health, LiveEstimate, LiveHeader, LivePublisher, SeriesPercentiles, ESTIMATE_LINK, HEALTH_LINK, HEALTH_SERIES};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::stamps::{monotonic_now_ns, Stamps};
use sinscal_pipeline::topology::STAGES;
use sinscal_pipeline::transport::ipc::IpcContext;

use sinscal_pipeline::protocol::Progress;

/// Wall time between two live samples (pass ends are published at once).
pub const LIVE_INTERVAL: Duration = Duration::from_secs(1);

/// What a late sample is, in the monitor and the result alike.
pub const LATE_SAMPLE_DEFINITION: &str = "a sample whose end-to-end latency (published by the source to filtered by the estimator) \
     exceeds one sample period at the paced rate, 1 / (rate x speed), counted over the paced passes only: every pass with \
     --realtime, the first (live) pass with --online (the later passes run from the buffer as fast as they go)";

// The estimator stage's view moved with it to the pipeline crate; its old path stays valid.
use sinscal_pipeline::protocol::LiveView;

/// Publishes the live views of the estimator; forwards progress to `inner`.
pub struct LiveProgress {
    inner: Box<dyn Progress>,
    estimate: LivePublisher<LiveEstimate>,
    health: LivePublisher<Health>,
    samples_per_pass: u64,
    late_threshold_ns: u64,
    last: Option<Instant>,
    seq: u64,
    /// The latency series since the last health sample, fed by every sample's stamps: a
    /// compact recorder read and reset each second (taking a window out of the whole-run
    /// histograms, 262 KB each, cost the estimator about 1 ms a second at the cost of late
    /// samples: `benches/rt_trace.sh`).
    window: LatencyRecorder,
    /// `--online`: only the first stream pass is paced, so only its late samples count.
    online: bool,
    /// Late samples of the first stream pass, and whether it has ended.
    first_pass_late: (u64, bool),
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
        online: bool,
    ) -> Box<dyn Progress> {
        let publishers = LivePublisher::new(ctx.node(), pipeline, ESTIMATE_LINK).and_then(|e| Ok((e, LivePublisher::new(ctx.node(), pipeline, HEALTH_LINK)?)));
        let views = publishers.map_err(anyhow::Error::from).and_then(|p| Ok((p, LatencyRecorder::compact(&STAGES)?)));
        let ((estimate, health), window) = match views {
            Ok(views) => views,
            Err(error) => {
                tracing::warn!("sinscal-estimator: live views off (sinscal monitor will see nothing): {error}");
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
            window,
            online,
            first_pass_late: (0, false),
        })
    }

    /// Percentiles of `key` in the window (the samples since the last health sample).
    fn interval(&self, key: &'static str) -> SeriesPercentiles {
        match self.window.histogram(key) {
            Some(window) if !window.is_empty() => SeriesPercentiles {
                count: window.len(),
                p50_ns: window.value_at_quantile(0.5),
                p99_ns: window.value_at_quantile(0.99),
                p999_ns: window.value_at_quantile(0.999),
                max_ns: window.max(),
            },
            _ => SeriesPercentiles::default(),
        }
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
            *slot = self.interval(key);
        }
        self.window.reset();
        let health = Health {
            header,
            samples_done: view.done,
            samples_per_pass: self.samples_per_pass,
            late_samples: if self.online { self.first_pass_late.0 } else { view.late_samples },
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
        self.first_pass_late.1 = true;
        self.inner.pass_done(pass);
    }

    fn stamped(&mut self, stamps: &Stamps, late: bool) {
        if late && !self.first_pass_late.1 {
            self.first_pass_late.0 += 1;
        }
        self.window.record(stamps);
        self.inner.stamped(stamps, late);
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
