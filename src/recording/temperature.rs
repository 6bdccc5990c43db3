//! The IMU's temperature in a recording: the range a reading must lie in, the check every
//! stored sample passes, and the range a recording spans (for the summaries).
//!
//! A recording has a temperature or not, as a whole ([`RecordingMetadata::has_temperature`](super::RecordingMetadata::has_temperature)):
//! with one, every sample carries a finite reading in [`TEMPERATURE_RANGE_C`]; without, every
//! sample carries [`NO_TEMPERATURE_C`](crate::stages::messages::NO_TEMPERATURE_C). There are no per-sample holes: a thermometer that
//! missed a reading is a defect of the file, named where it is, not a sample to guess.

use std::fmt;
use std::ops::RangeInclusive;

use crate::stages::messages::ImuSample;

use super::number;

/// The CSV column of the IMU's temperature, deg C (optional, in either form).
pub const TEMPERATURE_COLUMN: &str = "temperature_c";

/// The temperatures a reading may have, deg C. -80 C is below the cold end of the thermal
/// chambers IMUs are calibrated in (-55 to -70 C) and +200 C above any IMU's survival
/// temperature, so every real reading passes; a column in kelvin (room temperature 293 K)
/// or in tenths of a degree, or a sensor's error code (-273, 999), does not.
pub const TEMPERATURE_RANGE_C: RangeInclusive<f64> = -80.0..=200.0;

/// Why a temperature reading is refused.
pub const TEMPERATURE_RANGE_REASON: &str =
    "a temperature must be in [-80, 200] deg C (TEMPERATURE_RANGE_C: colder than any thermal chamber, hotter than any IMU survives; is the column in kelvin?)";

/// Whether `temperature_c` is a reading a recording may hold: finite, in [`TEMPERATURE_RANGE_C`].
pub fn temperature_in_range(temperature_c: f64) -> bool {
    TEMPERATURE_RANGE_C.contains(&temperature_c)
}

/// The check of a stored sample's temperature against its recording's
/// (`has_temperature`): a reading in range, or [`NO_TEMPERATURE_C`](crate::stages::messages::NO_TEMPERATURE_C) for a recording without one.
pub(crate) fn check_temperature(sample: &ImuSample, has_temperature: bool) -> Result<(), String> {
    let t = sample.temperature_c;
    match (has_temperature, t.is_nan()) {
        (true, _) if !temperature_in_range(t) => Err(format!("temperature {} deg C: {TEMPERATURE_RANGE_REASON}", number(t))),
        (false, false) => {
            Err(format!("the sample has a temperature ({} deg C) but the recording's metadata says it has none (has_temperature false): it would be lost", number(t)))
        }
        _ => Ok(()),
    }
}

/// The coldest and hottest readings of a recording, deg C.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemperatureRange {
    pub min_c: f64,
    pub max_c: f64,
}

impl TemperatureRange {
    /// The range of the samples' readings; `None` when none has one ([`NO_TEMPERATURE_C`](crate::stages::messages::NO_TEMPERATURE_C)).
    pub fn of<'a>(samples: impl IntoIterator<Item = &'a ImuSample>) -> Option<Self> {
        samples.into_iter().fold(None, TemperatureRange::extend)
    }

    /// `range` widened by the sample's reading (unchanged for a sample without one), for a
    /// summary built as a recording streams past.
    pub fn extend(range: Option<Self>, sample: &ImuSample) -> Option<Self> {
        let t = sample.temperature_c;
        if t.is_nan() {
            return range;
        }
        Some(match range {
            None => TemperatureRange { min_c: t, max_c: t },
            Some(r) => TemperatureRange { min_c: r.min_c.min(t), max_c: r.max_c.max(t) },
        })
    }

    /// The difference between the hottest and the coldest reading, deg C.
    pub fn span_c(&self) -> f64 {
        self.max_c - self.min_c
    }
}

impl fmt::Display for TemperatureRange {
    /// `temperature 21.5 to 34.25 deg C (span 12.75 deg C)`: the readings as stored, the
    /// span to a micro-degree (the difference's rounding, 14.329999999999998, is no reading).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let span_c = (self.span_c() * SPAN_STEPS_PER_C).round() / SPAN_STEPS_PER_C;
        write!(f, "temperature {} to {} deg C (span {} deg C)", number(self.min_c), number(self.max_c), number(span_c))
    }
}

/// The span of a [`TemperatureRange`] is shown to 1 / this, deg C.
const SPAN_STEPS_PER_C: f64 = 1e6;

/// What a summary says of a recording's temperature: its range, or that it has none.
pub fn describe_temperature(range: Option<TemperatureRange>) -> String {
    range.map_or_else(|| "no temperature".to_string(), |r| r.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stages::messages::NO_TEMPERATURE_C;

    fn at(temperature_c: f64) -> ImuSample {
        ImuSample { temperature_c, ..ImuSample::default() }
    }

    #[test]
    fn a_reading_must_match_the_recording_and_lie_in_range() {
        assert!(check_temperature(&at(25.0), true).is_ok());
        assert!(check_temperature(&at(NO_TEMPERATURE_C), false).is_ok());
        for bad in [NO_TEMPERATURE_C, f64::INFINITY, -80.5, 293.15] {
            let reason = check_temperature(&at(bad), true).unwrap_err();
            assert!(reason.contains("[-80, 200] deg C"), "{reason}");
        }
        assert!(check_temperature(&at(25.0), false).unwrap_err().contains("has_temperature false"));
    }

    #[test]
    fn the_range_skips_samples_without_a_reading() {
        assert_eq!(TemperatureRange::of(&[at(NO_TEMPERATURE_C)]), None);
        let range = TemperatureRange::of(&[at(30.0), at(21.5), at(34.25)]).unwrap();
        assert_eq!((range.min_c, range.max_c, range.span_c()), (21.5, 34.25, 12.75));
        assert_eq!(range.to_string(), "temperature 21.5 to 34.25 deg C (span 12.75 deg C)");
        assert_eq!(describe_temperature(None), "no temperature");
        let rounded = TemperatureRange { min_c: 20.0, max_c: 34.33 };
        assert_eq!(rounded.to_string(), "temperature 20 to 34.33 deg C (span 14.33 deg C)", "span {}", rounded.span_c());
    }
}
