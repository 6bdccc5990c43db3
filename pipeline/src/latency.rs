//! Latency histograms per hop, per stage and end to end, computed from message stamps.
//!
//! Every message carries all its time stamps ([`Stamps`]), so the last stage can compute
//! every latency of the pipeline from the messages it receives: no histogram has to be
//! collected from the other processes. For a pipeline of stages `s0 -> s1 -> ... -> sN`
//! (names in order, stage `k` using the slots of [`StampSlot::enter`]`(k)` /
//! [`StampSlot::leave`]`(k)`):
//!
//! - `hop:<sk>-><sk+1>`: `leave(k)` -> `enter(k+1)`, publish to receive;
//! - `stage:<sk>` for `k >= 1`: `enter(k)` -> `leave(k)`, receive to publish (for the last
//!   stage: receive to done);
//! - `end_to_end`: `leave(0)` -> `leave(N)`, source publish to last stage done.
//!
//! A series skips messages that lack one of its two stamps. Recorders of the same stage
//! list merge ([`LatencyRecorder::merge`]), e.g. across passes or processes.
//!
//! [`LatencyReport`] serialises into the result's `latency_ns` form (`docs/result.schema.json`); the recorder can
//! also write an HdrHistogram interval log (one tagged histogram per series and interval,
//! V2 + deflate, readable by HdrHistogram's `HistogramLogProcessor` and
//! `hdrhistogram::serialization::interval_log::IntervalLogIterator`).
//!
//! ```
//! use sinscal_pipeline::latency::LatencyRecorder;
//! use sinscal_pipeline::stamps::{StampSlot, Stamps};
//!
//! let mut rec = LatencyRecorder::new(&["imu", "compensator", "estimator"])?;
//! let mut s = Stamps::new(0, 0);
//! for (slot, t) in [(0, 1_000), (1, 1_500), (2, 1_700), (3, 2_700), (4, 2_800)] {
//!     s.stamp_at(StampSlot::new(slot).unwrap(), t);
//! }
//! rec.record(&s);
//! let report = rec.report();
//! assert_eq!(report.get("hop:imu->compensator").map(|l| l.max), Some(500));
//! assert_eq!(report.get("stage:compensator").map(|l| l.max), Some(200));
//! assert_eq!(report.get("end_to_end").map(|l| l.count), Some(1));
//! let json = serde_json::to_string(&report).unwrap();
//! assert!(json.contains("\"hop:compensator->estimator\":{\"count\":1"));
//! # Ok::<(), sinscal_pipeline::latency::LatencyError>(())
//! ```

use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, SystemTime};

use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::stamps::{monotonic_now_ns, StampSlot, Stamps, MAX_STAGES};
use sinscal::report::LatencySummary;

/// Largest latency a histogram tracks exactly (larger values are clamped to it): 1 h.
pub const MAX_TRACKABLE_NS: u64 = 3_600_000_000_000;

/// Significant decimal digits of the histograms.
pub const SIGNIFICANT_DIGITS: u8 = 3;

/// Key of the end-to-end series.
pub const END_TO_END_KEY: &str = "end_to_end";

/// Errors of the latency module.
#[derive(Debug, thiserror::Error)]
pub enum LatencyError {
    /// The stage list does not fit the stamp layout.
    #[error("a latency pipeline needs 2 to {MAX_STAGES} stages, got {0}")]
    StageCount(usize),
    /// A stage name would make an invalid series key or log tag.
    #[error("stage name {0:?} must be non-empty without spaces or commas")]
    StageName(String),
    /// Two recorders describe different pipelines.
    #[error("cannot merge latencies of different stage lists")]
    Mismatch,
    /// Creating or adding histograms failed.
    #[error("histogram: {0}")]
    Histogram(String),
    /// Writing the log failed.
    #[error("writing the interval log: {0}")]
    Io(#[from] std::io::Error),
}

/// The summary of one histogram.
fn summary_of(h: &Histogram<u64>) -> LatencySummary {
    LatencySummary { count: h.len(), p50: h.value_at_quantile(0.50), p99: h.value_at_quantile(0.99), p999: h.value_at_quantile(0.999), max: h.max() }
}

/// All series by key (`hop:a->b`, `stage:a`, `end_to_end`): serialises as the JSON object
/// `latency_ns` of the result (`docs/result.schema.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct LatencyReport(pub BTreeMap<String, LatencySummary>);

impl LatencyReport {
    /// The series `key`.
    pub fn get(&self, key: &str) -> Option<&LatencySummary> {
        self.0.get(key)
    }

    /// A fixed-width text table in microseconds, for printing; with a `baseline` hop, each
    /// hop's p99 against the baseline's. The one latency table of the project.
    pub fn to_table(&self, baseline: Option<&LatencySummary>) -> String {
        const US: f64 = 1e3;
        let width = self.0.keys().map(String::len).max().unwrap_or(0).max(6);
        let ratio_header = if baseline.is_some() { "  p99/baseline" } else { "" };
        let mut out = format!("{:<width$} {:>10} {:>10} {:>10} {:>10} {:>10}{ratio_header}\n", "series", "count", "p50 us", "p99 us", "p99.9 us", "max us");
        for (key, s) in &self.0 {
            let ratio = match baseline {
                Some(b) if key.starts_with("hop:") && b.p99 > 0 => format!("  {:>12.2}", s.p99 as f64 / b.p99 as f64),
                _ => String::new(),
            };
            out.push_str(&format!(
                "{key:<width$} {:>10} {:>10.1} {:>10.1} {:>10.1} {:>10.1}{ratio}\n",
                s.count,
                s.p50 as f64 / US,
                s.p99 as f64 / US,
                s.p999 as f64 / US,
                s.max as f64 / US
            ));
        }
        out
    }
}

/// One latency series: a key and the two stamp slots it spans.
#[derive(Clone, Debug)]
struct Series {
    key: String,
    from: StampSlot,
    to: StampSlot,
    total: Histogram<u64>,
    interval: Histogram<u64>,
}

/// One closed interval of the interval log.
#[derive(Clone, Debug)]
struct Interval {
    start_ns: u64,
    end_ns: u64,
    histograms: Vec<Histogram<u64>>,
}

/// Collects latencies from message stamps; see the module docs.
#[derive(Clone, Debug)]
pub struct LatencyRecorder {
    stages: Vec<String>,
    series: Vec<Series>,
    interval_len_ns: Option<u64>,
    interval_start_ns: Option<u64>,
    intervals: Vec<Interval>,
    /// `CLOCK_MONOTONIC` and wall clock read together, to date the log.
    epoch: (u64, SystemTime),
}

/// Significant digits of a [`LatencyRecorder::compact`] recorder: 1 % resolution, about
/// 30 KB a histogram instead of 262 KB, cheap to read and reset every second.
pub const COMPACT_SIGNIFICANT_DIGITS: u8 = 2;

fn new_histogram(digits: u8) -> Result<Histogram<u64>, LatencyError> {
    Histogram::new_with_bounds(1, MAX_TRACKABLE_NS, digits).map_err(|e| LatencyError::Histogram(e.to_string()))
}

fn slot(index: Option<StampSlot>, stages: usize) -> Result<StampSlot, LatencyError> {
    index.ok_or(LatencyError::StageCount(stages))
}

impl LatencyRecorder {
    /// A recorder for the pipeline `stages` (source first, 2 to [`MAX_STAGES`] names).
    pub fn new(stages: &[&str]) -> Result<Self, LatencyError> {
        Self::with_digits(stages, SIGNIFICANT_DIGITS)
    }

    /// A recorder of [`COMPACT_SIGNIFICANT_DIGITS`], for windows read and [`Self::reset`]
    /// often (the live health).
    pub fn compact(stages: &[&str]) -> Result<Self, LatencyError> {
        Self::with_digits(stages, COMPACT_SIGNIFICANT_DIGITS)
    }

    /// Empties every series (not the interval log).
    pub fn reset(&mut self) {
        for s in &mut self.series {
            s.total.reset();
        }
    }

    fn with_digits(stages: &[&str], digits: u8) -> Result<Self, LatencyError> {
        let n = stages.len();
        if !(2..=MAX_STAGES).contains(&n) {
            return Err(LatencyError::StageCount(n));
        }
        if let Some(bad) = stages.iter().find(|s| s.is_empty() || Tag::new(s).is_none()) {
            return Err(LatencyError::StageName((*bad).to_owned()));
        }
        let mut spans = Vec::new();
        for k in 0..n - 1 {
            spans.push((format!("hop:{}->{}", stages[k], stages[k + 1]), slot(StampSlot::leave(k), n)?, slot(StampSlot::enter(k + 1), n)?));
        }
        for (k, stage) in stages.iter().enumerate().skip(1) {
            spans.push((format!("stage:{stage}"), slot(StampSlot::enter(k), n)?, slot(StampSlot::leave(k), n)?));
        }
        spans.push((END_TO_END_KEY.to_owned(), slot(StampSlot::leave(0), n)?, slot(StampSlot::leave(n - 1), n)?));
        let series = spans
            .into_iter()
            .map(|(key, from, to)| Ok(Series { key, from, to, total: new_histogram(digits)?, interval: new_histogram(digits)? }))
            .collect::<Result<_, LatencyError>>()?;
        Ok(Self {
            stages: stages.iter().map(|s| (*s).to_owned()).collect(),
            series,
            interval_len_ns: None,
            interval_start_ns: None,
            intervals: Vec::new(),
            epoch: (monotonic_now_ns(), SystemTime::now()),
        })
    }

    /// Also keeps per-interval histograms of `length` for the interval log (by the time of
    /// the last stamp of each message).
    pub fn with_intervals(mut self, length: Duration) -> Self {
        let ns = u64::try_from(length.as_nanos()).unwrap_or(u64::MAX).max(1);
        self.interval_len_ns = Some(ns);
        self
    }

    /// The stage names, source first.
    pub fn stages(&self) -> &[String] {
        &self.stages
    }

    /// Records every series `stamps` has both stamps for.
    pub fn record(&mut self, stamps: &Stamps) {
        self.roll_interval_to(stamps);
        self.record_where(stamps, 1, |_| true);
    }

    /// Records a batch of `count` messages whose stamps are all `stamps` but for slot `own`
    /// (which the caller stamps message by message): each series that does not use `own`
    /// once, `count` times over, the histograms of `count` calls of [`Self::record`]. Each
    /// message's series through `own` then come from [`Self::record_through`]. With
    /// intervals, the batch's series fall in the interval of its first message.
    pub fn record_batch_upstream(&mut self, stamps: &Stamps, own: StampSlot, count: u64) {
        self.record_where(stamps, count, |s| s.from != own && s.to != own);
    }

    /// Records the series of `stamps` that use slot `own` (see [`Self::record_batch_upstream`]).
    pub fn record_through(&mut self, stamps: &Stamps, own: StampSlot) {
        self.roll_interval_to(stamps);
        self.record_where(stamps, 1, |s| s.from == own || s.to == own);
    }

    /// With intervals, closes the interval the last stamp of `stamps` is past.
    fn roll_interval_to(&mut self, stamps: &Stamps) {
        if let Some(len) = self.interval_len_ns {
            if let Some(t) = stamps.t_ns.iter().copied().max().filter(|t| *t > 0) {
                self.roll_interval(t, len);
            }
        }
    }

    /// Records `count` times each series `stamps` has both stamps for and `which` selects.
    fn record_where(&mut self, stamps: &Stamps, count: u64, which: impl Fn(&Series) -> bool) {
        let intervals = self.interval_len_ns.is_some();
        for s in self.series.iter_mut().filter(|s| which(s)) {
            if let Some(ns) = stamps.elapsed_ns(s.from, s.to) {
                let ns = ns.max(1);
                s.total.saturating_record_n(ns, count);
                if intervals {
                    s.interval.saturating_record_n(ns, count);
                }
            }
        }
    }

    fn roll_interval(&mut self, t: u64, len: u64) {
        let start = *self.interval_start_ns.get_or_insert(t);
        if t.saturating_sub(start) < len {
            return;
        }
        self.close_interval(start, t);
        self.interval_start_ns = Some(t);
    }

    fn close_interval(&mut self, start_ns: u64, end_ns: u64) {
        if self.series.iter().all(|s| s.interval.is_empty()) {
            return;
        }
        let histograms = self
            .series
            .iter_mut()
            .map(|s| {
                let h = s.interval.clone();
                s.interval.reset();
                h
            })
            .collect();
        self.intervals.push(Interval { start_ns, end_ns, histograms });
    }

    /// Adds `other`'s samples (same stage list required). Interval histograms are appended.
    pub fn merge(&mut self, other: &LatencyRecorder) -> Result<(), LatencyError> {
        if self.stages != other.stages {
            return Err(LatencyError::Mismatch);
        }
        for (mine, theirs) in self.series.iter_mut().zip(&other.series) {
            mine.total.add(&theirs.total).map_err(|e| LatencyError::Histogram(format!("{e:?}")))?;
        }
        self.intervals.extend(other.intervals.iter().cloned());
        self.intervals.sort_by_key(|i| i.start_ns);
        Ok(())
    }

    /// The summary of every series.
    pub fn report(&self) -> LatencyReport {
        LatencyReport(self.series.iter().map(|s| (s.key.clone(), summary_of(&s.total))).collect())
    }

    /// The whole-run histogram of series `key`.
    pub fn histogram(&self, key: &str) -> Option<&Histogram<u64>> {
        self.series.iter().find(|s| s.key == key).map(|s| &s.total)
    }

    /// Writes an HdrHistogram interval log: with [`Self::with_intervals`], one tagged
    /// histogram per series and interval (the open interval included); otherwise one per
    /// series spanning the whole run. Tags are the series keys; times are seconds since the
    /// recorder was created (`BaseTime` = its wall-clock creation time).
    pub fn write_interval_log<W: Write>(&mut self, out: &mut W) -> Result<(), LatencyError> {
        let now = monotonic_now_ns();
        let open_start = self.interval_start_ns.unwrap_or(self.epoch.0);
        self.close_interval(open_start, now);
        if self.interval_len_ns.is_none() {
            self.intervals = vec![Interval { start_ns: self.epoch.0, end_ns: now, histograms: self.series.iter().map(|s| s.total.clone()).collect() }];
        }
        let mut serializer = V2DeflateSerializer::new();
        let mut writer = IntervalLogWriterBuilder::new()
            .add_comment(&format!("sinscal latency, stages {}", self.stages.join(" -> ")))
            .add_comment("values in ns")
            .with_base_time(self.epoch.1)
            .with_start_time(self.epoch.1)
            .begin_log_with(out, &mut serializer)?;
        let since_epoch = |t: u64| Duration::from_nanos(t.saturating_sub(self.epoch.0));
        for interval in &self.intervals {
            let start = since_epoch(interval.start_ns);
            let length = since_epoch(interval.end_ns).saturating_sub(start);
            for (s, h) in self.series.iter().zip(&interval.histograms) {
                if h.is_empty() {
                    continue;
                }
                writer.write_histogram(h, start, length, Tag::new(&s.key)).map_err(|e| LatencyError::Histogram(e.to_string()))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {

    /// A batch recorded upstream once and through the last stage's slot per message gives the
    /// histograms of recording every message whole.
    #[test]
    fn a_batch_recorded_once_upstream_is_every_message_recorded() {
        let stages = ["imu", "compensator", "navigator", "estimator"];
        let (mut whole, mut batched) = (LatencyRecorder::new(&stages).unwrap(), LatencyRecorder::new(&stages).unwrap());
        let own = StampSlot::leave(3).unwrap();
        let mut stamps = Stamps::new(0, 0);
        for (k, t) in stamps.t_ns.iter_mut().take(6).enumerate() {
            *t = 1_000 + 70 * k as u64;
        }
        batched.record_batch_upstream(&stamps, own, 32);
        for i in 0..32u64 {
            stamps.stamp_at(own, 2_000 + 13 * i * i);
            whole.record(&stamps);
            batched.record_through(&stamps, own);
        }
        for (a, b) in whole.series.iter().zip(&batched.series) {
            assert_eq!(a.total, b.total, "{}", a.key);
        }
        assert_eq!(whole.report(), batched.report());
    }

    /// A compact recorder keeps the series of a full one at 1 % resolution, and a reset
    /// empties it for the next window.
    #[test]
    fn a_compact_recorder_resets_to_a_new_window() {
        let mut window = LatencyRecorder::compact(&STAGES).unwrap();
        let mut stamps = Stamps::new(0, 0);
        for (k, t) in stamps.t_ns.iter_mut().take(7).enumerate() {
            *t = 1_000_000 + 12_345 * k as u64;
        }
        window.record(&stamps);
        let e2e = window.histogram(END_TO_END_KEY).unwrap();
        assert_eq!(e2e.len(), 1);
        assert!((e2e.max() as f64 - 6.0 * 12_345.0).abs() <= 0.01 * 6.0 * 12_345.0);
        window.reset();
        assert!(window.histogram(END_TO_END_KEY).unwrap().is_empty());
    }

    use super::*;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};

    const STAGES: [&str; 4] = ["imu", "compensator", "navigator", "estimator"];

    /// Stamps with hop `h` ns, stage time `s` ns, starting at `t0`.
    fn synthetic(seq: u64, t0: u64, hop: u64, stage: u64) -> Stamps {
        let mut st = Stamps::new(seq, 0);
        let mut t = t0;
        st.stamp_at(StampSlot::leave(0).unwrap(), t);
        for k in 1..STAGES.len() {
            t += hop;
            st.stamp_at(StampSlot::enter(k).unwrap(), t);
            t += stage;
            st.stamp_at(StampSlot::leave(k).unwrap(), t);
        }
        st
    }

    #[test]
    fn percentiles_of_synthetic_stamps() {
        let mut rec = LatencyRecorder::new(&STAGES).unwrap();
        // hops 1..=1000 us, stage time fixed 10 us
        for i in 1..=1000u64 {
            rec.record(&synthetic(i, 1_000_000 * i, i * 1_000, 10_000));
        }
        let r = rec.report();
        assert_eq!(r.0.len(), 3 + 3 + 1);
        let hop = r.get("hop:imu->compensator").unwrap();
        assert_eq!(hop.count, 1000);
        let close = |got: u64, want: u64| (got as f64 - want as f64).abs() <= want as f64 * 2e-3;
        assert!(close(hop.p50, 500_000), "{hop:?}");
        assert!(close(hop.p99, 990_000), "{hop:?}");
        assert!(close(hop.p999, 999_000), "{hop:?}");
        assert!(close(hop.max, 1_000_000), "{hop:?}");
        let stage = r.get("stage:estimator").unwrap();
        assert!(close(stage.p50, 10_000) && close(stage.max, 10_000));
        // end to end = 3 hops + 3 stages
        let e2e = r.get(END_TO_END_KEY).unwrap();
        assert!(close(e2e.max, 3 * 1_000_000 + 3 * 10_000), "{e2e:?}");
    }

    #[test]
    fn missing_stamps_skip_only_their_series() {
        let mut rec = LatencyRecorder::new(&STAGES).unwrap();
        let mut s = synthetic(0, 1_000, 100, 100);
        s.t_ns[StampSlot::enter(2).unwrap().index()] = crate::stamps::UNSTAMPED;
        rec.record(&s);
        let r = rec.report();
        assert_eq!(r.get("hop:compensator->navigator").unwrap().count, 0);
        assert_eq!(r.get("stage:navigator").unwrap().count, 0);
        assert_eq!(r.get("hop:imu->compensator").unwrap().count, 1);
        assert_eq!(r.get(END_TO_END_KEY).unwrap().count, 1);
    }

    #[test]
    fn merge_adds_counts_and_checks_stages() {
        let mut a = LatencyRecorder::new(&STAGES).unwrap();
        let mut b = LatencyRecorder::new(&STAGES).unwrap();
        a.record(&synthetic(0, 1_000, 100, 100));
        b.record(&synthetic(1, 2_000, 300, 100));
        a.merge(&b).unwrap();
        let hop = *a.report().get("hop:imu->compensator").unwrap();
        assert_eq!((hop.count, hop.max), (2, 300));
        let other = LatencyRecorder::new(&["a", "b"]).unwrap();
        assert!(matches!(a.merge(&other), Err(LatencyError::Mismatch)));
    }

    #[test]
    fn report_serialises_in_spec_form() {
        let mut rec = LatencyRecorder::new(&STAGES).unwrap();
        rec.record(&synthetic(0, 1_000, 100, 100));
        let v: serde_json::Value = serde_json::to_value(rec.report()).unwrap();
        let e2e = &v["end_to_end"];
        for field in ["count", "p50", "p99", "p999", "max"] {
            assert!(e2e[field].is_u64(), "{field} in {v}");
        }
        assert!(v["stage:compensator"].is_object());
        assert!(v["hop:navigator->estimator"].is_object());
        assert!(rec.report().to_table(None).contains("end_to_end"));
    }

    #[test]
    fn interval_log_round_trips() {
        const INTERVAL_NS: u64 = 1_000_000;
        let mut rec = LatencyRecorder::new(&STAGES).unwrap().with_intervals(Duration::from_nanos(INTERVAL_NS));
        let t0 = rec.epoch.0;
        for i in 0..30u64 {
            rec.record(&synthetic(i, t0 + i * INTERVAL_NS / 10, 1_000, 1_000));
        }
        let mut log = Vec::new();
        rec.write_interval_log(&mut log).unwrap();
        let mut tagged = 0;
        let mut counted = 0;
        for entry in IntervalLogIterator::new(&log) {
            if let Ok(LogEntry::Interval(h)) = entry {
                if h.tag().map(|t| t.as_str() == "end_to_end") == Some(true) {
                    tagged += 1;
                    let bytes = base64_decode(h.encoded_histogram());
                    let hist: Histogram<u64> = hdrhistogram::serialization::Deserializer::new().deserialize(&mut bytes.as_slice()).unwrap();
                    counted += hist.len();
                }
            }
        }
        assert!(tagged >= 3, "{}", String::from_utf8_lossy(&log));
        assert_eq!(counted, 30);
    }

    /// Minimal base64 decoder for the test (the log stores histograms in base64).
    fn base64_decode(s: &str) -> Vec<u8> {
        const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut out = Vec::new();
        let (mut acc, mut bits) = (0u32, 0);
        for c in s.bytes().filter(|c| *c != b'=') {
            let v = ALPHABET.iter().position(|a| *a == c).unwrap() as u32;
            acc = (acc << 6) | v;
            bits += 6;
            if bits >= 8 {
                bits -= 8;
                out.push((acc >> bits) as u8);
                acc &= (1 << bits) - 1;
            }
        }
        out
    }
}
