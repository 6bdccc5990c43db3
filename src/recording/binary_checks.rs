//! The checks a binary recording's samples pass as they are read or written ([`StreamChecks`]):
//! each sample valid after the previous one and, reading, held to the header's clock.

use crate::stages::messages::ImuSample;

use super::*;

/// How far a binary sample's stored interval may be from the header's step (relative):
/// rounding only, as the writer stores the one nominal step in every sample.
pub const DT_AGREEMENT_TOLERANCE: f64 = 1e-9;

/// The checks every sample of a binary recording passes as it is read (or written), with
/// the state they carry from one sample to the next; a rewind starts them afresh. Per-sample
/// checks of a stream belong here, so that every pass over the file makes them; a reader's
/// also hold the file to the header's clock (`clock`): every interval its step, the time
/// stamps checked as a CSV's by a [`TimestampCheck`] (gaps, the rate, and at the end the
/// jitter about the clock line, see [`StreamChecks::finish`]).
#[derive(Clone, Debug)]
pub(super) struct StreamChecks {
    previous_time_s: f64,
    /// Whether every sample carries a temperature (the header's flag).
    has_temperature: bool,
    /// Samples checked.
    count: u64,
    clock: Option<HeaderClock>,
}

/// What a reader's [`StreamChecks`] hold the samples to: the header's clock.
#[derive(Clone, Debug)]
struct HeaderClock {
    rate_hz: f64,
    timestamps: TimestampCheck,
    /// Byte offsets of the first samples, whose step errors are found when the step settles.
    first_offsets: Vec<u64>,
}

/// A sample refused by [`StreamChecks`]: the sample at fault (an earlier one for a step
/// error found only when the step settles), its byte offset, and why.
pub(super) struct Refusal {
    pub(super) index: u64,
    pub(super) offset: u64,
    pub(super) reason: String,
}

impl StreamChecks {
    /// A writer's checks: each sample valid on its own (with a temperature or without, as
    /// `has_temperature` says) and after the previous one.
    pub(super) fn new(has_temperature: bool) -> Self {
        StreamChecks { previous_time_s: f64::NEG_INFINITY, has_temperature, count: 0, clock: None }
    }

    /// A reader's checks: also the header's clock of `rate_hz`.
    pub(super) fn reading(rate_hz: f64, has_temperature: bool) -> Self {
        let timestamps = TimestampCheck::new(Some(rate_hz), "header sample rate", DEFAULT_MAX_GAP_FACTOR, DEFAULT_JITTER_TOLERANCE);
        StreamChecks { clock: Some(HeaderClock { rate_hz, timestamps, first_offsets: Vec::with_capacity(NOMINAL_DT_STEPS + 1) }), ..StreamChecks::new(has_temperature) }
    }

    /// Why `sample` (stored at byte `offset`) is refused, if it is.
    pub(super) fn check(&mut self, sample: &ImuSample, offset: u64) -> Result<(), Refusal> {
        let index = self.count;
        let refuse = |reason: String| Refusal { index, offset, reason };
        check_sample(sample, self.previous_time_s, self.has_temperature).map_err(refuse)?;
        if let Some(clock) = &mut self.clock {
            // Every sample holds one interval of the header's clock.
            let step_s = 1.0 / clock.rate_hz;
            if (sample.dt_s - step_s).abs() > DT_AGREEMENT_TOLERANCE * step_s {
                return Err(refuse(format!(
                    "interval dt_s = {} s disagrees with the header sample rate {} Hz (step {} s)",
                    number(sample.dt_s),
                    number(clock.rate_hz),
                    number(step_s)
                )));
            }
            if clock.first_offsets.len() <= NOMINAL_DT_STEPS {
                clock.first_offsets.push(offset);
            }
            let first_offsets = &clock.first_offsets;
            clock.timestamps.push(sample.time_s).map_err(|issue| Refusal {
                index: issue.index,
                offset: first_offsets.get(issue.index as usize).copied().unwrap_or(offset),
                reason: issue.reason,
            })?;
        }
        self.previous_time_s = sample.time_s;
        self.count += 1;
        Ok(())
    }

    /// At the end marker (byte `end`): the clock over the whole file (a reader's), or the
    /// error: jitter beyond the tolerance, or a step error of the first samples.
    pub(super) fn finish(&mut self, origin: &str, end: u64) -> Result<Option<ClockFit>, RecordingError> {
        let Some(clock) = self.clock.take() else { return Ok(None) };
        clock.timestamps.finish().map(Some).map_err(|issue| match issue.jitter {
            true => RecordingError::Jitter { origin: origin.to_string(), index: issue.index, time_s: issue.time_s, reason: issue.reason },
            false => RecordingError::BinaryData {
                origin: origin.to_string(),
                offset: clock.first_offsets.get(issue.index as usize).copied().unwrap_or(end),
                reason: format!("sample {}: {}", issue.index, issue.reason),
            },
        })
    }
}
