//! The IMU's temperature in a recording: the range a reading must lie in, the check every
//! stored sample passes, and the range a recording spans (for the summaries).
//!
//! A recording has a temperature or not, as a whole ([`RecordingMetadata::has_temperature`](super::RecordingMetadata::has_temperature)):
//! with one, every sample carries a finite reading in [`TEMPERATURE_RANGE_C`]; without, every
//! sample carries [`NO_TEMPERATURE_C`](crate::stages::messages::NO_TEMPERATURE_C). There are no per-sample holes: a thermometer that
//! missed a reading is a defect of the file, named where it is, not a sample to guess.

use crate::model::thermal::{temperature_in_range, TemperatureSpan};
use crate::stages::messages::ImuSample;

use super::number;

/// The CSV column of the IMU's temperature, deg C (optional, in either form).
pub const TEMPERATURE_COLUMN: &str = "temperature_c";

/// Why a temperature reading is refused.
pub const TEMPERATURE_RANGE_REASON: &str =
    "a temperature must be in [-80, 200] deg C (TEMPERATURE_RANGE_C: colder than any thermal chamber, hotter than any IMU survives; is the column in kelvin?)";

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

/// The span of a recording's temperature is shown to 1 / this, deg C.
const SPAN_STEPS_PER_C: f64 = 1e6;

/// What a summary says of a recording's temperature: `temperature 21.5 to 34.25 deg C (span
/// 12.75 deg C)`, the readings as stored and the span to a micro-degree (the difference's
/// rounding, 14.329999999999998, is no reading), or that it has none.
pub fn describe_temperature(span: Option<TemperatureSpan>) -> String {
    span.map_or_else(
        || "no temperature".to_string(),
        |r| {
            let span_c = (r.span_c() * SPAN_STEPS_PER_C).round() / SPAN_STEPS_PER_C;
            format!("temperature {} to {} deg C (span {} deg C)", number(r.min_c), number(r.max_c), number(span_c))
        },
    )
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
        let span = |samples: &[ImuSample]| TemperatureSpan::of(samples.iter().map(|s| s.temperature_c));
        assert_eq!(span(&[at(NO_TEMPERATURE_C)]), None);
        let range = span(&[at(30.0), at(21.5), at(34.25)]).unwrap();
        assert_eq!((range.min_c, range.max_c, range.span_c()), (21.5, 34.25, 12.75));
        assert_eq!(describe_temperature(Some(range)), "temperature 21.5 to 34.25 deg C (span 12.75 deg C)");
        assert_eq!(describe_temperature(None), "no temperature");
        let rounded = TemperatureSpan { mean_c: 27.0, min_c: 20.0, max_c: 34.33 };
        assert_eq!(describe_temperature(Some(rounded)), "temperature 20 to 34.33 deg C (span 14.33 deg C)", "span {}", rounded.span_c());
    }
}
