//! Time stamps: one clock for the whole recording (the fitted line, its jitter, gaps).

use std::fmt;

use super::*;

/// A time stamp that breaks the rules of [`TimestampCheck`]: the sample's index (from 0)
/// and the reason. Readers turn the index into a line or a byte offset.
#[derive(Clone, Debug, PartialEq)]
pub struct TimestampIssue {
    pub index: u64,
    pub reason: String,
    /// True for jitter beyond the tolerance (found at the end, about the whole clock);
    /// false for an error of one step (order, gap, rate), which names its sample's place.
    pub jitter: bool,
    /// The time stamp with the largest residual, s, for jitter (a streaming reader no longer
    /// holds it); NaN otherwise.
    pub time_s: f64,
}

/// The clock a recording's time stamps follow: `t_k = t_0 + k * step_s + r_k`, fitted by
/// least squares over all of them (or with the stated step), and the jitter `r_k` left.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockFit {
    /// The nominal step, s: every sample's interval.
    pub step_s: f64,
    /// `1 / step_s`, or the stated rate exactly when one was stated.
    pub sample_rate_hz: f64,
    /// RMS of the residuals `r_k`, s.
    pub jitter_rms_s: f64,
    /// Largest `|r_k|`, s, and the sample it occurs at.
    pub jitter_max_s: f64,
    pub jitter_max_index: u64,
    /// Time stamps fitted.
    pub samples: u64,
    /// True when the step is the stated one (`--rate-hz`, a binary header), not fitted.
    pub stated: bool,
}

/// Largest number of vertices kept per convex hull in [`TimestampCheck`]: jittered time
/// stamps have a few dozen; only a clock that curves (drifts) has more, and there halving
/// the vertices moves the largest residual by less than the curve's own spacing.
const MAX_HULL_VERTICES: usize = 1 << 12;

/// Incremental check of a recording's time stamps, fed one at a time by any reader (CSV
/// row by row, binary block by block): memory is bounded by
/// [`NOMINAL_DT_STEPS`] time stamps and two convex hulls, not by the recording.
///
/// - Each time stamp must exceed the previous one ([`Self::push`] says by how much it does not).
/// - A provisional step: the stated one (which must agree with the median of the first
///   [`NOMINAL_DT_STEPS`] steps within `jitter_tolerance`), else that median (snapped to the
///   [`RATE_SNAP_RESOLUTION_HZ`] grid within rounding). A step above `max_gap_factor` x
///   it (a missing sample) or below 1 / `max_gap_factor` x it is an error.
/// - At the end ([`Self::finish`]) the clock line: the least-squares fit over all time
///   stamps `t_k = a + b k` (or the stated step as `b`, `a` fitted), computed on
///   `y_k = t_k - t_0 - k b_0` with running co-moments (so nothing cancels), and the
///   largest residual exactly, from the upper and lower convex hulls of the points `(k, y_k)`
///   (the largest of `y - m k` over the points is at a hull vertex). A fitted step within
///   rounding or 3 sigma of the fit of the grid is snapped to it. The largest `|r_k|` must be
///   at most `jitter_tolerance` x the step ([`DEFAULT_JITTER_TOLERANCE`]).
#[derive(Clone, Debug)]
pub struct TimestampCheck {
    stated_rate_hz: Option<f64>,
    stated_as: &'static str,
    max_gap_factor: f64,
    jitter_tolerance: f64,
    first: Vec<f64>,
    step_s: Option<f64>,
    count: u64,
    previous_s: f64,
    origin_s: f64,
    largest_abs_s: f64,
    mean_k: f64,
    mean_y: f64,
    c_kk: f64,
    c_ky: f64,
    c_yy: f64,
    /// Hull vertices `(k, y_k, t_k)`.
    upper: Vec<(f64, f64, f64)>,
    lower: Vec<(f64, f64, f64)>,
}

impl TimestampCheck {
    /// A check for time stamps of a stated rate (`None`: found from the data), named
    /// `stated_as` in messages (for example "given sample rate", "header sample rate").
    pub fn new(stated_rate_hz: Option<f64>, stated_as: &'static str, max_gap_factor: f64, jitter_tolerance: f64) -> Self {
        TimestampCheck {
            stated_rate_hz,
            stated_as,
            max_gap_factor,
            jitter_tolerance,
            first: Vec::with_capacity(NOMINAL_DT_STEPS + 1),
            step_s: None,
            count: 0,
            previous_s: f64::NEG_INFINITY,
            origin_s: 0.0,
            largest_abs_s: 0.0,
            mean_k: 0.0,
            mean_y: 0.0,
            c_kk: 0.0,
            c_ky: 0.0,
            c_yy: 0.0,
            upper: Vec::new(),
            lower: Vec::new(),
        }
    }

    /// The check a reader's options ask for.
    pub fn for_options(options: &ReadOptions, stated_as: &'static str) -> Self {
        TimestampCheck::new(options.sample_rate_hz, stated_as, options.max_gap_factor, options.jitter_tolerance)
    }

    /// Time stamps pushed so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The provisional step (gap checks), once known.
    pub fn provisional_step_s(&self) -> Option<f64> {
        self.step_s
    }

    /// Add the next time stamp: it must exceed the previous one, and its step must lie
    /// within the gap limits of the provisional step (checked when that settles).
    pub fn push(&mut self, time_s: f64) -> Result<(), TimestampIssue> {
        let index = self.count;
        if !time_s.is_finite() {
            return Err(TimestampIssue { time_s: f64::NAN, jitter: false, index, reason: format!("time {} s is not finite", number(time_s)) });
        }
        if time_s <= self.previous_s {
            let how = if time_s == self.previous_s { "repeats" } else { "goes backwards from" };
            return Err(TimestampIssue {
                time_s: f64::NAN,
                jitter: false,
                index,
                reason: format!("time {} s {how} the previous sample's {} s", number(time_s), number(self.previous_s)),
            });
        }
        if index == 0 {
            self.origin_s = time_s;
        }
        self.count += 1;
        let previous_s = std::mem::replace(&mut self.previous_s, time_s);
        self.largest_abs_s = self.largest_abs_s.max(time_s.abs());
        match self.step_s {
            Some(step) => {
                if index > 0 {
                    self.check_step(index, previous_s, time_s, step)?;
                }
                self.accumulate(index, time_s, step);
                Ok(())
            }
            None => {
                self.first.push(time_s);
                if self.first.len() > NOMINAL_DT_STEPS {
                    self.settle()?;
                }
                Ok(())
            }
        }
    }

    /// Fix the provisional step from the time stamps pushed so far and check them; a
    /// reader calls it before reporting a later error, so the first error in file order
    /// is the one reported. Without a stated rate, one time stamp is too few.
    pub fn settle(&mut self) -> Result<(), TimestampIssue> {
        if self.step_s.is_some() {
            return Ok(());
        }
        let first = std::mem::take(&mut self.first);
        let steps: Vec<f64> = first.windows(2).map(|w| w[1] - w[0]).collect();
        let median = median(&steps);
        let step = match (self.stated_rate_hz, median) {
            (Some(rate), median) => {
                let step = 1.0 / rate;
                if let Some(median) = median {
                    if (median - step).abs() > self.jitter_tolerance.max(RATE_SNAP_TOLERANCE) * step {
                        return Err(TimestampIssue {
                            time_s: f64::NAN,
                            jitter: false,
                            index: 0,
                            reason: format!(
                                "the {} is {} Hz (step {} s) but the median of the first {} time steps is {} s",
                                self.stated_as,
                                number(rate),
                                number(step),
                                steps.len(),
                                number(median)
                            ),
                        });
                    }
                }
                step
            }
            // The steps are differences of time stamps, each rounded to its ulp.
            (None, Some(median)) => snap_step(median, 2.0 * self.largest_abs_s * f64::EPSILON / median),
            (None, None) => {
                return Err(TimestampIssue {
                    time_s: f64::NAN,
                    jitter: false,
                    index: 0,
                    reason: "the sample interval cannot be inferred from one time stamp; give the sample rate".into(),
                })
            }
        };
        if !(step.is_finite() && step > 0.0 && 1.0 / step <= MAX_SAMPLE_RATE_HZ) {
            return Err(TimestampIssue {
                time_s: f64::NAN,
                jitter: false,
                index: 0,
                reason: format!("nominal time step {} s: the sample rate must be at most {MAX_SAMPLE_RATE_HZ} Hz", number(step)),
            });
        }
        self.step_s = Some(step);
        for (k, &t) in first.iter().enumerate() {
            if k > 0 {
                self.check_step(k as u64, first[k - 1], t, step)?;
            }
            self.accumulate(k as u64, t, step);
        }
        Ok(())
    }

    fn check_step(&self, index: u64, previous_s: f64, time_s: f64, nominal: f64) -> Result<(), TimestampIssue> {
        let step = time_s - previous_s;
        let factor = self.max_gap_factor;
        let issue = |kind: &str, bound: String| TimestampIssue {
            time_s: f64::NAN,
            jitter: false,
            index,
            reason: format!(
                "{kind}: time step {} s (from {} s to {} s) is {:.3}x the nominal step {} s; {bound} (max_gap_factor)",
                number(step),
                number(previous_s),
                number(time_s),
                step / nominal,
                number(nominal)
            ),
        };
        if step > factor * nominal {
            return Err(issue("gap (a missing sample?)", format!("steps up to {factor}x are tolerated")));
        }
        if step < nominal / factor {
            return Err(issue("irregular step", format!("steps down to 1/{factor} = {:.3}x are tolerated", 1.0 / factor)));
        }
        Ok(())
    }

    /// Add `(k, y_k)`, `y_k = t_k - t_0 - k step`, to the co-moments and the hulls.
    fn accumulate(&mut self, index: u64, time_s: f64, step: f64) {
        let k = index as f64;
        let y = (time_s - self.origin_s) - k * step;
        let n = (index + 1) as f64;
        let dk = k - self.mean_k;
        let dy = y - self.mean_y;
        self.mean_k += dk / n;
        self.mean_y += dy / n;
        self.c_kk += dk * (k - self.mean_k);
        self.c_ky += dk * (y - self.mean_y);
        self.c_yy += dy * (y - self.mean_y);
        let cross = |o: (f64, f64, f64), a: (f64, f64, f64), b: (f64, f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
        for (hull, sign) in [(&mut self.upper, 1.0), (&mut self.lower, -1.0)] {
            while hull.len() >= 2 && sign * cross(hull[hull.len() - 2], hull[hull.len() - 1], (k, y, time_s)) >= 0.0 {
                hull.pop();
            }
            hull.push((k, y, time_s));
            if hull.len() > MAX_HULL_VERTICES {
                let last = hull.len() - 1;
                let mut i = 0;
                hull.retain(|_| {
                    i += 1;
                    (i - 1) % 2 == 0 || i - 1 == last
                });
            }
        }
    }

    /// The clock fit over everything pushed, or the issue: too few time stamps, or jitter
    /// beyond the tolerance (named by the sample with the largest residual).
    pub fn finish(mut self) -> Result<ClockFit, TimestampIssue> {
        self.settle()?;
        let step0 = self.step_s.unwrap_or(f64::NAN);
        let n = self.count as f64;
        let (step, rate, slope) = match self.stated_rate_hz {
            Some(rate) => (step0, rate, 0.0),
            None => {
                let slope = if self.c_kk > 0.0 { self.c_ky / self.c_kk } else { 0.0 };
                let fitted = step0 + slope;
                let rss = (self.c_yy - slope * self.c_ky).max(0.0);
                let slope_sigma = if self.count > 2 { (rss / (n - 2.0) / self.c_kk).sqrt() } else { 0.0 };
                let tolerance = (2.0 * self.largest_abs_s * f64::EPSILON / fitted).max(3.0 * slope_sigma / fitted);
                let step = snap_step(fitted, tolerance);
                (step, 1.0 / step, step - step0)
            }
        };
        // Residuals about the line of slope `slope` (in y) through the centroid.
        let residual = |&(k, y, _): &(f64, f64, f64)| y - self.mean_y - slope * (k - self.mean_k);
        let rms = ((self.c_yy - 2.0 * slope * self.c_ky + slope * slope * self.c_kk).max(0.0) / n).sqrt();
        let high = self.upper.iter().map(|p| (residual(p), *p)).fold((f64::NEG_INFINITY, (0.0, 0.0, f64::NAN)), |a, b| if b.0 > a.0 { b } else { a });
        let low = self.lower.iter().map(|p| (residual(p), *p)).fold((f64::INFINITY, (0.0, 0.0, f64::NAN)), |a, b| if b.0 < a.0 { b } else { a });
        let (max, (at, _, at_time_s)) = if high.0 >= -low.0 { (high.0, high.1) } else { (-low.0, low.1) };
        let fit = ClockFit {
            step_s: step,
            sample_rate_hz: rate,
            jitter_rms_s: rms,
            jitter_max_s: max.max(0.0),
            jitter_max_index: at as u64,
            samples: self.count,
            stated: self.stated_rate_hz.is_some(),
        };
        // Rounding of the time stamps themselves is never jitter (a tolerance of 0 accepts clean data).
        if fit.jitter_max_s > self.jitter_tolerance * step + 4.0 * self.largest_abs_s * f64::EPSILON {
            let what = if fit.stated { format!("the {} {} Hz", self.stated_as, number(rate)) } else { format!("the least-squares clock {} Hz", number(rate)) };
            return Err(TimestampIssue {
                jitter: true,
                index: fit.jitter_max_index,
                time_s: at_time_s,
                reason: format!(
                    "time stamps jitter by up to {:.3e} s (rms {:.3e} s) about {what}: {:.1} % of the step {} s, beyond the tolerated {} % (jitter_tolerance); \
                     the samples cannot be one clock's (a drifting or irregular clock; a wrong rate)",
                    fit.jitter_max_s,
                    fit.jitter_rms_s,
                    100.0 * fit.jitter_max_s / step,
                    number(step),
                    100.0 * self.jitter_tolerance
                ),
            });
        }
        Ok(fit)
    }
}

impl fmt::Display for ClockFit {
    /// `100 Hz, time stamps jitter rms 2.89e-5 s, max 5.00e-5 s (0.50 % of the step)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} Hz, time stamps jitter rms {:.2e} s, max {:.2e} s ({:.2} % of the step)",
            number(self.sample_rate_hz),
            self.jitter_rms_s,
            self.jitter_max_s,
            100.0 * self.jitter_max_s / self.step_s
        )
    }
}

/// The clock of a recording's time stamps at its sample rate (the rate in use): the
/// jitter (rms, max) about it, for a report. Errors as the readers' (a gap, jitter
/// beyond `options.jitter_tolerance`). [`ClockCheck`] does the same on a stream.
pub fn clock_of(recording: &Recording, options: &ReadOptions) -> Result<ClockFit, RecordingError> {
    let mut check = ClockCheck::new(&recording.metadata, options);
    for sample in &recording.samples {
        check.push(sample.time_s)?;
    }
    check.finish()
}

/// [`clock_of`] on a stream: push every sample's time stamp in order, then
/// [`finish`](Self::finish); it holds a [`TimestampCheck`] and the first time stamps (to
/// name the sample of an error found when the step settles).
pub struct ClockCheck {
    origin: String,
    check: TimestampCheck,
    first_times_s: Vec<f64>,
}

impl ClockCheck {
    /// A check at the rate of `metadata`, with the tolerances of `options`.
    pub fn new(metadata: &RecordingMetadata, options: &ReadOptions) -> Self {
        let check = TimestampCheck::new(Some(metadata.sample_rate_hz), "sample rate", options.max_gap_factor, options.jitter_tolerance);
        ClockCheck { origin: metadata.source.clone(), check, first_times_s: Vec::with_capacity(NOMINAL_DT_STEPS + 1) }
    }

    fn error(&self, issue: TimestampIssue, time_s: f64) -> RecordingError {
        let time_s = if issue.jitter { issue.time_s } else { self.first_times_s.get(issue.index as usize).copied().unwrap_or(time_s) };
        RecordingError::Jitter { origin: self.origin.clone(), index: issue.index, time_s, reason: issue.reason }
    }

    /// The next time stamp.
    pub fn push(&mut self, time_s: f64) -> Result<(), RecordingError> {
        if self.first_times_s.len() <= NOMINAL_DT_STEPS {
            self.first_times_s.push(time_s);
        }
        self.check.push(time_s).map_err(|issue| self.error(issue, time_s))
    }

    /// The clock over every time stamp pushed.
    pub fn finish(mut self) -> Result<ClockFit, RecordingError> {
        let check = std::mem::replace(&mut self.check, TimestampCheck::new(None, "", 2.0, 0.0));
        check.finish().map_err(|issue| self.error(issue, f64::NAN))
    }
}

/// Median of a slice (mean of the middle two for an even length); `None` if empty.
pub(crate) fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    Some(if sorted.len() % 2 == 1 { sorted[mid] } else { 0.5 * (sorted[mid - 1] + sorted[mid]) })
}

/// The nominal step from a median step: `1 / rate` exactly when the rate is within
/// rounding of the [`RATE_SNAP_RESOLUTION_HZ`] grid, else the median itself. Rounding
/// is [`RATE_SNAP_TOLERANCE`] (relative), or the timestamps' own resolution relative to
/// the step (`timestamp_tolerance`) if larger.
pub(crate) fn snap_step(median_s: f64, timestamp_tolerance: f64) -> f64 {
    let rate = 1.0 / median_s;
    let grid = 1.0 / RATE_SNAP_RESOLUTION_HZ;
    let snapped = (rate * grid).round() / grid;
    if snapped > 0.0 && (snapped - rate).abs() <= RATE_SNAP_TOLERANCE.max(timestamp_tolerance) * rate {
        1.0 / snapped
    } else {
        median_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_lengths() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }

    #[test]
    fn nominal_step_snaps_only_rounding() {
        // 100 Hz timestamps k * 0.01 differ from 0.01 in the last bits.
        let step = 10.02 - 10.01;
        assert_ne!(step, 0.01);
        assert_eq!(snap_step(step, 0.0), 0.01);
        // A real 100.0004 Hz clock is not moved onto the grid.
        let step = 1.0 / 100.0004;
        assert_eq!(snap_step(step, 0.0), step);
    }
}
