//! How fast a source may be paced: `--speed` of a real-time replay, `--pace-hz` of the
//! simulator, each checked against its range.

use anyhow::{bail, Result};

/// Accepted `--speed` of a real-time replay: slower than 1/1000 of the recorded rate is not
/// a live IMU any more, faster than 10000x is what "as fast as possible" is for.
pub const SPEED_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e4;
/// Accepted `--pace-hz`.
pub const PACE_RANGE_HZ: std::ops::RangeInclusive<f64> = 1e-2..=1e6;

/// Checks a `--speed`.
pub fn check_speed(speed: f64) -> Result<f64> {
    if !SPEED_RANGE.contains(&speed) {
        bail!("--speed {speed}: must be in [{}, {}] (times the recorded rate)", SPEED_RANGE.start(), SPEED_RANGE.end());
    }
    Ok(speed)
}

/// Checks a pacing rate, Hz (`what` names where it came from).
pub fn check_pace_hz(rate_hz: f64, what: &str) -> Result<f64> {
    if !PACE_RANGE_HZ.contains(&rate_hz) {
        bail!("{what} {rate_hz} Hz: must be in [{}, {}] Hz", PACE_RANGE_HZ.start(), PACE_RANGE_HZ.end());
    }
    Ok(rate_hz)
}
