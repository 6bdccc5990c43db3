//! Still poses in a recording: found in the data, or read from a section list.
//!
//! **Detection.** A moving window of [`DetectionSettings::window_s`] slides over the
//! samples; for each window position `k` the summed variances of the three mean rates and
//! of the three mean specific forces are
//!
//! ```text
//! v_w(k) = sum_i var(w_i over the window),   v_f(k) = sum_i var(f_i over the window)
//! ```
//!
//! A window is quiet when both are below [`DetectionSettings::threshold_factor`] times the
//! same quantile ([`DetectionSettings::quiet_quantile`]) of all windows: the data's own
//! quietest windows set the noise floor, so any bias, any unit and any grade pass (a
//! variance does not see a constant offset). Every sample of a quiet window is still; a run
//! of still samples, trimmed by [`DetectionSettings::trim_s`] at each end (the settling of a
//! hand-placed sensor), is a pose when it lasts at least [`DetectionSettings::min_pose_s`].
//! The motion between poses is what lies between them. A turntable record whose program is
//! unknown is found the same way (its dwells are poses, its rotations the motion).
//!
//! **Section lists** (`--poses FILE.json`), the form imucal writes:
//! `{"name": {"start": S, "end": E}, ...}` with `start`/`end` sample indices (the first
//! sample is 0, `end` exclusive), or `{"name": {"start_s": T0, "end_s": T1}}` in seconds of the
//! recording's `time_s`. Sections the data show rotating (a mean rate above
//! [`MOVING_SECTION_RATE_RAD_PER_S`], e.g. imucal's `x_rot`) are motion, not poses.

use nalgebra::Vector3;

use crate::maths::units::DEG;
use crate::stages::messages::ImuSample;

/// A section whose mean angular rate magnitude, after removing the quietest pose's mean
/// rate (the bias), exceeds this is motion, not a still pose (rad/s; 2 deg/s).
pub const MOVING_SECTION_RATE_RAD_PER_S: f64 = 2.0 * DEG;
/// A quiet window is still only if its mean rate is within this many of its noise sigmas of
/// the still level ...
pub const STEADY_RATE_SIGMAS: f64 = 5.0;
/// ... or within this, rad/s (0.5 deg/s: a MEMS bias wanders less between poses; a
/// turntable turns at 10 deg/s, a hand faster).
pub const STEADY_RATE_FLOOR_RAD_PER_S: f64 = 0.5 * DEG;

/// How still poses are told from motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectionSettings {
    /// Length of the moving window, s.
    pub window_s: f64,
    /// A window is quiet when its variances are below this multiple of the quiet quantile's.
    pub threshold_factor: f64,
    /// The quantile of all windows' variances taken as the noise floor (0.01: the quietest 1 %).
    pub quiet_quantile: f64,
    /// Shortest pose kept, s (after trimming).
    pub min_pose_s: f64,
    /// Trimmed from each end of a still run, s.
    pub trim_s: f64,
    /// Whether the gyros must be quiet and steady too; `false`: the accelerometers alone
    /// judge (as imu_tk does), for a hand-placed MEMS record whose gyros wobble while the
    /// specific force holds still.
    pub gyros_judge: bool,
}

impl Default for DetectionSettings {
    fn default() -> Self {
        DetectionSettings { window_s: 0.5, threshold_factor: 8.0, quiet_quantile: 0.01, min_pose_s: 2.0, trim_s: 0.25, gyros_judge: true }
    }
}

/// One still pose: samples `start..end` (indices into the recording, `end` exclusive).
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    pub name: String,
    pub start: usize,
    pub end: usize,
}

impl Pose {
    /// Samples in the pose.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// Whether the pose holds no sample.
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }

    /// The mean rate and mean specific force over the pose, rad/s and m/s^2.
    pub fn means(&self, samples: &[ImuSample]) -> (Vector3<f64>, Vector3<f64>) {
        let (mut theta, mut vel, mut time) = (Vector3::zeros(), Vector3::zeros(), 0.0);
        for s in &samples[self.start..self.end] {
            theta += Vector3::from(s.dtheta_rad);
            vel += Vector3::from(s.dvel_m_per_s);
            time += s.dt_s;
        }
        (theta / time, vel / time)
    }
}

/// Why poses could not be found or read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("{origin}: not a section list ({{\"name\": {{\"start\": S, \"end\": E}}}}, samples, or start_s/end_s, seconds): {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: section `{name}`: field `{field}`: {message}")]
    Field { origin: String, name: String, field: String, message: String },
    #[error("{origin}: {message}")]
    Data { origin: String, message: String },
}

/// Mean rates and mean specific forces of each sample, rad/s and m/s^2.
pub fn means_of(samples: &[ImuSample]) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    samples.iter().map(|s| (Vector3::from(s.dtheta_rad) / s.dt_s, Vector3::from(s.dvel_m_per_s) / s.dt_s)).unzip()
}

/// The summed variance of the three components over each window of `n` consecutive
/// values (window `k` covers `k..k + n`), by running sums.
fn moving_variance(x: &[Vector3<f64>], n: usize) -> Vec<f64> {
    if x.len() < n {
        return Vec::new();
    }
    // Centred on the first value, so the running sums do not cancel a large offset.
    let offset = x[0];
    let (mut sum, mut square) = (Vector3::zeros(), Vector3::zeros());
    let mut out = Vec::with_capacity(x.len() - n + 1);
    for (k, value) in x.iter().enumerate() {
        let d = value - offset;
        sum += d;
        square += d.component_mul(&d);
        if k >= n {
            let old = x[k - n] - offset;
            sum -= old;
            square -= old.component_mul(&old);
        }
        if k + 1 >= n {
            let mean = sum / n as f64;
            out.push((square / n as f64 - mean.component_mul(&mean)).iter().map(|v| v.max(0.0)).sum());
        }
    }
    out
}

/// The mean over each window of `n` consecutive values (window `k` covers `k..k + n`).
fn moving_mean(x: &[Vector3<f64>], n: usize) -> Vec<Vector3<f64>> {
    let mut sum: Vector3<f64> = x.iter().take(n).sum();
    let mut out = vec![sum / n as f64];
    for k in n..x.len() {
        sum += x[k] - x[k - n];
        out.push(sum / n as f64);
    }
    out
}

/// The `q` quantile of `values` (by sorting a copy).
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// The still poses of `samples`, in time order, named `pose 1`, `pose 2`, ...
/// `origin` names the data in errors.
pub fn detect(samples: &[ImuSample], settings: &DetectionSettings, origin: &str) -> Result<Vec<Pose>, PoseError> {
    let data_error = |message: String| PoseError::Data { origin: origin.to_string(), message };
    let dt_s = median_interval_s(samples).ok_or_else(|| data_error("too few samples to find still poses".into()))?;
    let n = ((settings.window_s / dt_s).round() as usize).max(3);
    if samples.len() < 2 * n {
        return Err(data_error(format!("{} samples: too few for a {} s window", samples.len(), settings.window_s)));
    }
    let (rates, forces) = means_of(samples);
    let (var_w, var_f) = (moving_variance(&rates, n), moving_variance(&forces, n));
    // Floors keep a noise-free (simulated) record from calling rounding motion.
    let limit_w = settings.threshold_factor * quantile(&var_w, settings.quiet_quantile).max(1e-18);
    let limit_f = settings.threshold_factor * quantile(&var_f, settings.quiet_quantile).max(1e-12);
    // A steady rotation (a turntable's) has no variance: its mean rate must also stay near
    // the still level, the median over the quiet windows of their mean rates (the bias; most
    // quiet time is still time).
    let mean_w = moving_mean(&rates, n);
    let quiet: Vec<usize> = (0..var_w.len()).filter(|&k| (!settings.gyros_judge || var_w[k] < limit_w) && var_f[k] < limit_f).collect();
    if quiet.is_empty() {
        return Ok(Vec::new());
    }
    let level = Vector3::from_fn(|axis, _| quantile(&quiet.iter().map(|&k| mean_w[k][axis]).collect::<Vec<_>>(), 0.5));
    let limit_rate = (STEADY_RATE_SIGMAS * (limit_w / n as f64).sqrt()).max(STEADY_RATE_FLOOR_RAD_PER_S);
    let mut still = vec![false; samples.len()];
    for k in quiet.into_iter().filter(|&k| !settings.gyros_judge || (mean_w[k] - level).norm() < limit_rate) {
        still[k..k + n].iter_mut().for_each(|s| *s = true);
    }
    let trim = (settings.trim_s / dt_s).round() as usize;
    let shortest = (settings.min_pose_s / dt_s).round() as usize;
    let mut poses = Vec::new();
    let mut i = 0;
    while i < still.len() {
        if !still[i] {
            i += 1;
            continue;
        }
        let mut j = i;
        while j < still.len() && still[j] {
            j += 1;
        }
        let (start, end) = (i + trim, j.saturating_sub(trim));
        if end > start && end - start >= shortest {
            poses.push(Pose { name: format!("pose {}", poses.len() + 1), start, end });
        }
        i = j;
    }
    Ok(poses)
}

/// The median sample interval, s (`None` for fewer than two samples).
pub fn median_interval_s(samples: &[ImuSample]) -> Option<f64> {
    (samples.len() >= 2).then(|| quantile(&samples.iter().map(|s| s.dt_s).collect::<Vec<_>>(), 0.5))
}

/// The still poses a section list names (JSON text `text`, from `origin`), checked against
/// `samples`; sections the data show rotating are left out (they are the motion).
pub fn from_section_list(text: &str, origin: &str, samples: &[ImuSample]) -> Result<Vec<Pose>, PoseError> {
    let parse_error = |message: String| PoseError::Parse { origin: origin.to_string(), message };
    let root: serde_json::Value = serde_json::from_str(text).map_err(|e| parse_error(e.to_string()))?;
    let sections = root.as_object().ok_or_else(|| parse_error("expected an object of named sections".into()))?;
    let mut poses = Vec::new();
    for (name, section) in sections {
        let field_error = |field: &str, message: String| PoseError::Field { origin: origin.to_string(), name: name.clone(), field: field.to_string(), message };
        let object = section.as_object().ok_or_else(|| field_error("(section)", format!("expected {{\"start\": S, \"end\": E}}, found {section}")))?;
        let in_seconds = object.contains_key("start_s") || object.contains_key("end_s");
        let (start_field, end_field) = if in_seconds { ("start_s", "end_s") } else { ("start", "end") };
        for key in object.keys() {
            if key != start_field && key != end_field {
                return Err(field_error(key, format!("unknown field (expected `{start_field}` and `{end_field}`)")));
            }
        }
        let number = |field: &str| -> Result<f64, PoseError> {
            let value = object.get(field).ok_or_else(|| field_error(field, "missing".into()))?;
            value.as_f64().filter(|v| v.is_finite() && *v >= 0.0).ok_or_else(|| field_error(field, format!("expected a number >= 0, found {value}")))
        };
        let (start, end) = (number(start_field)?, number(end_field)?);
        let (start, end) = if in_seconds {
            (index_at_time(samples, start), index_at_time(samples, end))
        } else {
            if start.fract() != 0.0 || end.fract() != 0.0 {
                return Err(field_error(start_field, format!("sample indices are whole numbers ({start}, {end}); seconds go in `start_s`/`end_s`")));
            }
            (start as usize, end as usize)
        };
        if end > samples.len() {
            return Err(field_error(end_field, format!("ends at sample {end}, past the recording's {} samples", samples.len())));
        }
        if end <= start {
            return Err(field_error(end_field, format!("ends at sample {end}, not after its start {start}")));
        }
        poses.push(Pose { name: name.clone(), start, end });
    }
    poses.sort_by_key(|p| p.start);
    for pair in poses.windows(2) {
        if pair[1].start < pair[0].end {
            let message = format!("overlaps section `{}` (samples {}..{})", pair[0].name, pair[0].start, pair[0].end);
            return Err(PoseError::Field { origin: origin.to_string(), name: pair[1].name.clone(), field: "start".into(), message });
        }
    }
    let rates: Vec<Vector3<f64>> = poses.iter().map(|p| p.means(samples).0).collect();
    // The bias: the mean rate of the quietest section (a still one, in any list with a pose).
    let bias = rates.iter().copied().min_by(|a, b| a.norm().total_cmp(&b.norm())).unwrap_or_default();
    let still: Vec<Pose> = poses.into_iter().zip(&rates).filter(|(_, w)| (*w - bias).norm() < MOVING_SECTION_RATE_RAD_PER_S).map(|(p, _)| p).collect();
    Ok(still)
}

/// The index of the first sample whose interval ends at or after `time_s`.
fn index_at_time(samples: &[ImuSample], time_s: f64) -> usize {
    samples.partition_point(|s| s.time_s < time_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stages::messages::NO_TEMPERATURE_C;

    /// Still stretches with a bias, joined by rotations at 30 deg/s, with white noise.
    fn record(stills_s: &[f64], move_s: f64, dt: f64) -> (Vec<ImuSample>, Vec<(f64, f64)>) {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let (mut samples, mut truth, mut t) = (Vec::new(), Vec::new(), 0.0);
        for (i, &still) in stills_s.iter().enumerate() {
            let spans = [(still, false), (if i + 1 < stills_s.len() { move_s } else { 0.0 }, true)];
            for (span, moving) in spans {
                if !moving {
                    truth.push((t, t + span));
                }
                let n = (span / dt).round() as usize;
                for _ in 0..n {
                    t += dt;
                    let rate = if moving { 30.0 * DEG } else { 0.0 };
                    let w = [0.02 + rate + 1e-3 * noise.sample(&mut rng), -0.01 + 1e-3 * noise.sample(&mut rng), 1e-3 * noise.sample(&mut rng)];
                    let f = [0.3 + 0.01 * noise.sample(&mut rng), 0.01 * noise.sample(&mut rng), 9.8 + 0.01 * noise.sample(&mut rng)];
                    let seq = samples.len() as u64;
                    samples.push(ImuSample { seq, time_s: t, dt_s: dt, dtheta_rad: w.map(|v| v * dt), dvel_m_per_s: f.map(|v| v * dt), temperature_c: NO_TEMPERATURE_C });
                }
            }
        }
        (samples, truth)
    }

    #[test]
    fn detects_each_still_with_a_bias_and_trims_the_ends() {
        let (samples, truth) = record(&[10.0, 3.0, 2.6, 5.0], 2.0, 0.01);
        let poses = detect(&samples, &DetectionSettings::default(), "test").unwrap();
        assert_eq!(poses.len(), truth.len(), "{poses:?}");
        for (pose, (t0, t1)) in poses.iter().zip(&truth) {
            let (start, end) = (samples[pose.start].time_s, samples[pose.end - 1].time_s);
            assert!(start >= *t0 && end <= *t1 + 1e-9, "{pose:?} outside {t0}..{t1}");
            assert!(start - t0 < 0.6 && t1 - end < 0.6, "{pose:?} trims too much of {t0}..{t1}");
        }
    }

    #[test]
    fn a_still_shorter_than_two_seconds_is_not_a_pose() {
        let (samples, _) = record(&[10.0, 1.5, 5.0], 2.0, 0.01);
        assert_eq!(detect(&samples, &DetectionSettings::default(), "test").unwrap().len(), 2);
    }

    #[test]
    fn section_list_in_samples_or_seconds_leaves_rotations_out() {
        let (samples, _) = record(&[10.0, 3.0, 5.0], 2.0, 0.01);
        let list = r#"{"a": {"start": 100, "end": 900}, "turn": {"start": 1050, "end": 1150}, "b": {"start_s": 12.2, "end_s": 14.8}}"#;
        let poses = from_section_list(list, "list.json", &samples).unwrap();
        assert_eq!(poses.iter().map(|p| p.name.as_str()).collect::<Vec<_>>(), ["a", "b"]);
        assert!(poses[1].start.abs_diff(1219) <= 1 && poses[1].end.abs_diff(1479) <= 1, "{:?}", poses[1]);
    }

    #[test]
    fn section_list_errors_name_the_file_section_and_field() {
        let (samples, _) = record(&[10.0, 3.0], 2.0, 0.01);
        let cases = [
            (r#"{"a": {"start": 10}}"#, "list.json: section `a`: field `end`: missing"),
            (r#"{"a": {"start": 10, "end": 99999}}"#, "field `end`: ends at sample 99999, past"),
            (r#"{"a": {"start": 10.5, "end": 20}}"#, "field `start`: sample indices are whole numbers"),
            (r#"{"a": {"begin": 10, "end": 20}}"#, "field `begin`: unknown field"),
            (r#"{"a": {"start": 10, "end": 200}, "b": {"start": 100, "end": 300}}"#, "section `b`: field `start`: overlaps section `a`"),
            ("[1, 2]", "list.json: not a section list"),
        ];
        for (text, expected) in cases {
            let error = from_section_list(text, "list.json", &samples).unwrap_err().to_string();
            assert!(error.contains(expected), "{text}: {error}");
        }
    }
}
