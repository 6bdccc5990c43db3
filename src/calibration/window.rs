//! What a recording says about its own start: the still stretch that can serve as the
//! alignment window, the still levels, and the check of the declared units against them.

use std::collections::VecDeque;

use crate::maths::earth::EARTH_RATE_RAD_PER_S;
use crate::maths::units::{ARCSEC, DEG, DEG_PER_H, STANDARD_GRAVITY_M_PER_S2};
use crate::stages::messages::ImuSample;

use crate::recording::{data_error, number, AccelUnit, CsvForm, GyroUnit, RecordingError};

/// Length of the moving mean of the angular rate used to tell still from moving, s.
pub const MOTION_AVERAGE_S: f64 = 1.0;
/// Shortest still stretch at the start accepted as an alignment window, s.
pub const MIN_STILL_S: f64 = 60.0;
/// The motion threshold is this multiple of the largest 1 s mean rate of the first
/// [`MIN_STILL_S`] (the still level: Earth rate and noise, or the base swing).
pub const STILL_THRESHOLD_FACTOR: f64 = 2.0;
/// Floor of the motion threshold, rad/s (0.05 deg/s, about 12 x the Earth rate), so a
/// noise-free static record does not turn rounding into motion.
pub const STILL_THRESHOLD_FLOOR_RAD_PER_S: f64 = 0.05 * DEG;
/// Largest still level accepted, rad/s (5 deg/s): a swing base reaches about 2 deg/s,
/// turntable rotations are about 10 deg/s.
pub const MAX_STILL_RATE_RAD_PER_S: f64 = 5.0 * DEG;

/// One trailing window of [`MOTION_AVERAGE_S`]: its start and end time and the magnitude
/// of the mean angular rate over it.
#[derive(Clone, Copy, Debug)]
struct MeanRateWindow {
    start_s: f64,
    end_s: f64,
    rate_rad_per_s: f64,
}

/// The trailing windows of at least [`MOTION_AVERAGE_S`] (the fewest whole samples
/// covering it) ending at each sample, by running sums over the samples pushed; it holds
/// only the samples of the current window.
struct MeanRateWindows {
    window: VecDeque<ImuSample>,
    sum: [f64; 3],
    span_s: f64,
}

impl MeanRateWindows {
    fn new() -> Self {
        MeanRateWindows { window: VecDeque::new(), sum: [0.0; 3], span_s: 0.0 }
    }

    /// Add the next sample; the window ending at it, once one covers [`MOTION_AVERAGE_S`].
    fn push(&mut self, s: &ImuSample) -> Option<MeanRateWindow> {
        let interval_start = |s: &ImuSample| s.time_s - s.dt_s;
        // Tolerance on the window length: rounding of the timestamps.
        let full = MOTION_AVERAGE_S - 1e-9;
        self.window.push_back(*s);
        for axis in 0..3 {
            self.sum[axis] += s.dtheta_rad[axis];
        }
        self.span_s += s.dt_s;
        while self.window.len() > 1 && s.time_s - interval_start(&self.window[1]) >= full {
            let Some(old) = self.window.pop_front() else { break };
            for axis in 0..3 {
                self.sum[axis] -= old.dtheta_rad[axis];
            }
            self.span_s -= old.dt_s;
        }
        let start_s = interval_start(self.window.front()?);
        if s.time_s - start_s >= full {
            let [x, y, z] = self.sum;
            return Some(MeanRateWindow { start_s, end_s: s.time_s, rate_rad_per_s: (x * x + y * y + z * z).sqrt() / self.span_s });
        }
        None
    }
}

/// [`detect_alignment_window`] on a stream: push the samples in order, in one pass and
/// constant memory (one [`MOTION_AVERAGE_S`] window), then [`finish`](Self::finish). The
/// still level is fixed by the windows of the first [`MIN_STILL_S`], all of which are at
/// most that level, so the one pass gives the same answer as two over the whole data.
#[derive(Default)]
pub struct AlignmentWindowDetector {
    windows: Option<MeanRateWindows>,
    start_s: Option<f64>,
    last_time_s: f64,
    still_level: f64,
    threshold: Option<f64>,
    quiet_start_s: f64,
    crossing: Option<MeanRateWindow>,
}

impl AlignmentWindowDetector {
    /// A detector that has seen no sample.
    pub fn new() -> Self {
        Self::default()
    }

    /// Take the next sample of the recording.
    pub fn push(&mut self, sample: &ImuSample) {
        let start_s = *self.start_s.get_or_insert_with(|| {
            self.quiet_start_s = sample.time_s - sample.dt_s;
            self.quiet_start_s
        });
        self.last_time_s = sample.time_s;
        if self.crossing.is_some() {
            return;
        }
        let Some(window) = self.windows.get_or_insert_with(MeanRateWindows::new).push(sample) else { return };
        let threshold = match self.threshold {
            Some(threshold) => threshold,
            None if window.end_s <= start_s + MIN_STILL_S + 1e-9 => {
                self.still_level = self.still_level.max(window.rate_rad_per_s);
                // Every window of the first MIN_STILL_S is at most the still level: quiet.
                self.quiet_start_s = window.start_s;
                return;
            }
            None => *self.threshold.insert((STILL_THRESHOLD_FACTOR * self.still_level).max(STILL_THRESHOLD_FLOOR_RAD_PER_S)),
        };
        if window.rate_rad_per_s > threshold {
            self.crossing = Some(window);
        } else if window.rate_rad_per_s <= self.still_level {
            self.quiet_start_s = window.start_s;
        }
    }

    /// True once the first rotation has been seen: more samples change nothing.
    pub fn is_decided(&self) -> bool {
        self.crossing.is_some()
    }

    /// The alignment window, s, or why there is none (see [`detect_alignment_window`]).
    pub fn finish(&self) -> Result<f64, RecordingError> {
        let start_s = self.start_s.ok_or_else(|| data_error("alignment window: no samples".into()))?;
        let duration_s = self.last_time_s - start_s;
        if duration_s < MIN_STILL_S {
            return Err(data_error(format!("alignment window: the recording is {duration_s} s long; a still stretch of at least {MIN_STILL_S} s is needed")));
        }
        let still_level = self.still_level;
        if still_level.is_nan() || still_level >= MAX_STILL_RATE_RAD_PER_S {
            return Err(data_error(format!(
                "alignment window: no still stretch at the start: the 1 s mean rate reaches {:.3} deg/s within the first {MIN_STILL_S} s (still allows up to {} deg/s)",
                still_level / DEG,
                MAX_STILL_RATE_RAD_PER_S / DEG
            )));
        }
        let threshold = (STILL_THRESHOLD_FACTOR * still_level).max(STILL_THRESHOLD_FLOOR_RAD_PER_S);
        let crossing = self.crossing.ok_or_else(|| {
            data_error(format!(
                "alignment window: no rotation in the record: the 1 s mean rate never exceeds {:.4} deg/s ({STILL_THRESHOLD_FACTOR} x the still level {:.4} deg/s, at least {} deg/s); \
                 a calibration needs the IMU turned through several attitudes, so nothing in it can be calibrated (a still record gives its noise: sinscal noise FILE)",
                threshold / DEG,
                still_level / DEG,
                STILL_THRESHOLD_FLOOR_RAD_PER_S / DEG
            ))
        })?;
        let length = self.quiet_start_s - start_s;
        if length < MIN_STILL_S {
            return Err(data_error(format!(
                "alignment window: the still stretch at the start is only {length:.2} s (motion above {:.4} deg/s at {:.2} s); at least {MIN_STILL_S} s is needed",
                threshold / DEG,
                crossing.end_s
            )));
        }
        Ok(length)
    }
}

/// The length (s) of the still stretch at the start of a recording, before the first
/// turntable rotation: the alignment window. Nothing is assumed about the scheme.
///
/// Rule:
/// 1. `m(t)` = the magnitude of the mean angular rate over the trailing
///    [`MOTION_AVERAGE_S`] = 1 s, `|sum dtheta| / sum dt` (a vector mean: it averages out
///    per-sample noise and quantization, which an average of `|w|` would not).
/// 2. The still level `L` = the largest `m` over the first [`MIN_STILL_S`] = 60 s. It
///    must stay below [`MAX_STILL_RATE_RAD_PER_S`] (5 deg/s), else the record does not
///    start still. On a static base `L` is about the Earth rate; on a swing base (2 deg
///    at 8 s: rates up to about 1.6 deg/s) it is the swing.
/// 3. Motion threshold `T = max(2 L, 0.05 deg/s)` ([`STILL_THRESHOLD_FACTOR`],
///    [`STILL_THRESHOLD_FLOOR_RAD_PER_S`]); turntable rotations (about 10 deg/s) cross it.
/// 4. At the first window with `m > T`, step back to the last window before it with
///    `m <= L`; the still stretch ends at the **start** of that window. The window is
///    then at most as lively as the known still stretch, so the turn can at most have
///    just begun inside it: the answer errs short (by up to about 1 s), never long.
///
/// The length runs from the start of the first sample's interval. Errors: fewer than
/// 60 s of data, no still start, a still stretch under 60 s, or no rotation at all.
/// [`AlignmentWindowDetector`] gives the same answer on a stream.
pub fn detect_alignment_window(samples: &[ImuSample]) -> Result<f64, RecordingError> {
    let mut detector = AlignmentWindowDetector::new();
    for sample in samples {
        detector.push(sample);
    }
    detector.finish()
}

/// How far the mean `|f|` of the still stretch may be from the site's gravity, relative:
/// any grade's accelerometers stay within it (a MEMS bias up to 0.2 g with a scale error up to
/// 5 %; a navigation-grade one is within 2 % by far), while a unit error is a factor of 3.3
/// (ft/s^2 against m/s^2), 9.8 (g against m/s^2) or 1000 (mg against g).
pub const GRAVITY_TOLERANCE: f64 = 0.25;
/// Added to [`GRAVITY_TOLERANCE`] when the site is unknown: normal gravity over +-89 deg
/// and +-20 km spans 9.72 to 9.90 m/s^2, within 1 % of the standard 9.80665 m/s^2.
pub const UNKNOWN_SITE_GRAVITY_SPREAD: f64 = 0.01;
/// The still stretch's mean rate `|w|` must lie within this factor of the Earth rate: a
/// gyro bias up to about 400 deg/h (27x the Earth rate) fits, and so does a swing base,
/// whose bounded angle and coning leave a rate in the mean (the paper's swing: 7.6x over
/// its 600 s window, 17.7x over the first 60 s), while on a still base deg/s read as rad/s
/// is a factor of 57 more, and rad/s read as deg/s 57 less.
pub const EARTH_RATE_FACTOR: f64 = 30.0;

/// What the still stretch at the start of a recording measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StillLevels {
    /// The stretch's length, s, and samples.
    pub window_s: f64,
    pub samples: usize,
    /// Mean over the samples of `|dvel| / dt`, m/s^2 (invariant to a swinging base's tilt).
    pub specific_force_m_per_s2: f64,
    /// `|sum dtheta| / sum dt`, rad/s (a vector mean: noise and quantization average out).
    pub rate_rad_per_s: f64,
    /// `sum dvel / sum dt`, body axes, m/s^2: the mean specific force as a vector (which way
    /// gravity points in the body).
    pub mean_specific_force_m_per_s2: [f64; 3],
}

/// The levels of the first `window_s` seconds of the samples.
pub fn still_levels(samples: &[ImuSample], window_s: f64) -> Result<StillLevels, RecordingError> {
    let first = samples.first().ok_or_else(|| data_error("units check: no samples".into()))?;
    let end_s = first.time_s - first.dt_s + window_s;
    let window: Vec<&ImuSample> = samples.iter().take_while(|s| s.time_s <= end_s + 1e-9 * end_s.abs().max(1.0)).collect();
    if window.is_empty() {
        return Err(data_error(format!("units check: no sample in the first {window_s} s")));
    }
    let span_s: f64 = window.iter().map(|s| s.dt_s).sum();
    let force = window.iter().map(|s| norm(s.dvel_m_per_s) / s.dt_s).sum::<f64>() / window.len() as f64;
    let angle = window.iter().fold([0.0; 3], |sum, s| std::array::from_fn(|i| sum[i] + s.dtheta_rad[i]));
    let velocity = window.iter().fold([0.0; 3], |sum, s| std::array::from_fn(|i| sum[i] + s.dvel_m_per_s[i]));
    Ok(StillLevels {
        window_s,
        samples: window.len(),
        specific_force_m_per_s2: force,
        rate_rad_per_s: norm(angle) / span_s,
        mean_specific_force_m_per_s2: velocity.map(|v| v / span_s),
    })
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The unit the data are probably in: of the candidates (name, SI per unit), the one
/// that brings `ratio` (the level read with `read_as_si` over the expected level) within
/// `[1 / band, band]`, closest to 1; else the pulse weight that would, for pulse data.
fn suggest_unit(candidates: &[(&str, f64)], read_as_si: f64, ratio: f64, band: f64, pulses: Option<(&str, f64)>) -> Option<String> {
    let corrected = |si: f64| (ratio * si / read_as_si).ln().abs();
    let best = candidates.iter().filter(|c| corrected(c.1) <= band.ln()).min_by(|a, b| corrected(a.1).total_cmp(&corrected(b.1)));
    match (best, pulses) {
        (Some(best), _) => Some(best.0.to_string()),
        (None, Some((unit, per))) => Some(format!("pulses:{:.4} (the pulse weight, {unit}, that the data imply)", read_as_si / ratio / per)),
        (None, None) => None,
    }
}

/// What the units check found in the still stretch: its levels, and for each sensor whose
/// level does not fit an IMU at rest the reason (naming the unit the data fit better, if one
/// does). Whether a mismatch refuses the data is the caller's choice: units the user gave are
/// the user's word, a default is only a guess.
#[derive(Clone, Debug, PartialEq)]
pub struct UnitsCheck {
    /// The still stretch's levels, in the units the data were read with.
    pub levels: StillLevels,
    /// Why the accelerometers' level does not fit gravity, if it does not.
    pub accel_mismatch: Option<String>,
    /// Why the gyros' level does not fit the Earth rate, if it does not.
    pub gyro_mismatch: Option<String>,
}

impl UnitsCheck {
    /// The levels, or the first mismatch (the accelerometers' first) as the error.
    pub fn into_result(self) -> Result<StillLevels, RecordingError> {
        match self.accel_mismatch.or(self.gyro_mismatch) {
            Some(reason) => Err(data_error(reason)),
            None => Ok(self.levels),
        }
    }
}

/// Check the units of a recording against physics in its still stretch (the first
/// `window_s` s): the mean `|f|` against gravity (`gravity_m_per_s2`, the site's; `None`
/// if unknown: the standard gravity with [`UNKNOWN_SITE_GRAVITY_SPREAD`] more tolerance)
/// within [`GRAVITY_TOLERANCE`], and the mean rate against the Earth rate within a factor
/// [`EARTH_RATE_FACTOR`]. The units the data were read with (`None`: SI) let a mismatch say
/// which unit the data are probably in and which option fixes it.
pub fn check_units(
    samples: &[ImuSample],
    window_s: f64,
    gravity_m_per_s2: Option<f64>,
    gyro: Option<GyroUnit>,
    accel: Option<AccelUnit>,
) -> Result<UnitsCheck, RecordingError> {
    let levels = still_levels(samples, window_s)?;
    let mut check = UnitsCheck { levels, accel_mismatch: None, gyro_mismatch: None };
    let (gravity, tolerance, site) = match gravity_m_per_s2 {
        Some(g) => (g, GRAVITY_TOLERANCE, "the site's gravity"),
        None => (STANDARD_GRAVITY_M_PER_S2, GRAVITY_TOLERANCE + UNKNOWN_SITE_GRAVITY_SPREAD, "standard gravity (site unknown)"),
    };
    let stretch = format!("in the still stretch (the first {window_s:.1} s, {} samples)", levels.samples);
    let ratio = levels.specific_force_m_per_s2 / gravity;
    if ratio.is_nan() || (ratio - 1.0).abs() > tolerance {
        let read_as = accel.map_or("SI (m/s2 or m/s)".to_string(), |u| u.to_string());
        // Raw counts have the user's own offset and scale: no other unit fits them better.
        let candidates: &[(&str, f64)] = match accel.map(AccelUnit::form) {
            _ if matches!(accel, Some(AccelUnit::Counts(_))) => &[],
            Some(CsvForm::Increments) => &[("m/s", 1.0)],
            Some(CsvForm::Rates) => &[("m/s2", 1.0), ("g", STANDARD_GRAVITY_M_PER_S2)],
            None => &[("m/s2 (rates) or m/s (increments)", 1.0), ("g", STANDARD_GRAVITY_M_PER_S2)],
        };
        let pulses = matches!(accel, Some(AccelUnit::Pulses { .. })).then_some(("m/s per pulse", 1.0));
        let hint = match suggest_unit(candidates, accel.map_or(1.0, AccelUnit::to_si), ratio, 1.0 + tolerance, pulses) {
            Some(unit) => format!("the data look like `{unit}` read as `{read_as}`: give --accel-units {}", unit.split(' ').next().unwrap_or(&unit)),
            None => format!("check --accel-units (read as `{read_as}`) and the data"),
        };
        check.accel_mismatch = Some(format!(
            "units check: the mean specific force {stretch} is {} m/s^2, {}x {site} {gravity:.4} m/s^2 (a real accelerometer is within {} %): {hint}",
            number(levels.specific_force_m_per_s2),
            number((ratio * 1e4).round() / 1e4),
            100.0 * tolerance
        ));
    }
    let ratio = levels.rate_rad_per_s / EARTH_RATE_RAD_PER_S;
    if !(1.0 / EARTH_RATE_FACTOR..=EARTH_RATE_FACTOR).contains(&ratio) {
        let read_as = gyro.map_or("SI (rad/s or rad)".to_string(), |u| u.to_string());
        let candidates: &[(&str, f64)] = match gyro.map(GyroUnit::form) {
            _ if matches!(gyro, Some(GyroUnit::Counts(_))) => &[],
            Some(CsvForm::Increments) => &[("rad", 1.0), ("deg", DEG)],
            Some(CsvForm::Rates) => &[("rad/s", 1.0), ("deg/s", DEG), ("deg/h", DEG_PER_H)],
            None => &[("rad/s (rates) or rad (increments)", 1.0), ("deg/s (rates) or deg (increments)", DEG), ("deg/h", DEG_PER_H)],
        };
        let pulses = matches!(gyro, Some(GyroUnit::Pulses { .. })).then_some(("arcsec per pulse", ARCSEC));
        let hint = match suggest_unit(candidates, gyro.map_or(1.0, GyroUnit::to_si), ratio, EARTH_RATE_FACTOR, pulses) {
            Some(unit) => format!(
                "the data look like `{unit}` read as `{read_as}`: give --gyro-units {} (or, if `{read_as}` is right, this is a MEMS gyro's bias of {:.3} deg/s: say so with --gyro-units, and the data are read as given)",
                unit.split(' ').next().unwrap_or(&unit),
                levels.rate_rad_per_s / DEG
            ),
            None => format!("check --gyro-units (read as `{read_as}`) and the data"),
        };
        check.gyro_mismatch = Some(format!(
            "units check: the mean angular rate {stretch} is {} rad/s, {}x the Earth rate {EARTH_RATE_RAD_PER_S} rad/s (a real gyro on a still or swinging base is within {EARTH_RATE_FACTOR}x): {hint}",
            number(levels.rate_rad_per_s),
            number((ratio * 1e4).round() / 1e4)
        ));
    }
    Ok(check)
}
