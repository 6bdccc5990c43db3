//! The PSINS toolbox's text log of a strapdown IMU (`*.imu`, as its `data/lasergyro.imu`):
//! read as it is written, pulses and all, so a ring-laser-gyro record needs no conversion.
//!
//! The file opens with `%` comment lines (the first is [`PSINS_MAGIC`]), then three header
//! lines of six numbers each, whitespace-separated, then one line per sample:
//!
//! | line | six numbers |
//! |---|---|
//! | header 1 | pitch, roll, yaw (deg) and VE, VN, VU (m/s) at the start, "maybe inaccurate": not used (alignment finds the attitude from the data) |
//! | header 2 | latitude (deg), longitude (deg), height (m), t0 (s), the sampling interval (ms), g (m/s^2) |
//! | header 3 | the pulse weights: gyros x y z in arcsec, accelerometers x y z in ug*s |
//! | sample | pulse counts over the interval: gyro x y z, accelerometer x y z |
//!
//! Sample `k` (from 0) ends at `t0 + (k + 1) interval`: PSINS's logs carry no time column, the
//! interval is the IMU's clock. Increments are pulses times weights: a gyro pulse of `w`
//! arcsec is `w` [`ARCSEC`] rad; an accelerometer pulse of `w` ug*s is `w 1e-6 g` m/s with
//! the header's `g`, which is PSINS's own unit of g (its `glv.g0`), not the site's gravity.
//! The axes are PSINS's convention, x right, y forward, z up: sinscal's body axes.

use std::io::BufRead;

use super::csv_header::LineReader;
use super::*;
use crate::maths::units::ARCSEC;
use crate::stages::messages::NO_TEMPERATURE_C;

/// The first line of a PSINS log (its writer's own words).
pub const PSINS_MAGIC: &str = "% PSINS-format";
/// Numbers on every header and sample line.
const FIELDS: usize = 6;
/// Milliseconds per second (the header's interval is in ms).
const MS_PER_S: f64 = 1e3;
/// ug per g.
const MICRO: f64 = 1e-6;

/// A PSINS log read line by line: an iterator over its samples in constant memory.
pub struct PsinsReader<R> {
    lines: LineReader<R>,
    /// Names the log in errors (a field of its own, so a sample's line can be borrowed
    /// from `lines` while an error is made).
    origin: String,
    gyro_weight_rad: [f64; 3],
    accel_weight_m_per_s: [f64; 3],
    t0_s: f64,
    step_s: f64,
    axes: AxisMap,
    emitted: u64,
    previous_time_s: f64,
    metadata: RecordingMetadata,
    done: bool,
}

/// Lines that carry no numbers: `%` comments and blank lines.
fn is_comment_or_blank(text: &str) -> bool {
    let text = text.trim_start();
    text.is_empty() || text.starts_with('%')
}

/// The six numbers of a line; the error names the line and the field.
fn numbers(text: &str, origin: &str, line: u64, what: &str) -> Result<[f64; FIELDS], RecordingError> {
    let fields: Vec<&str> = text.split_whitespace().collect();
    if fields.len() != FIELDS {
        return Err(RecordingError::FieldCount { origin: origin.to_string(), line, found: fields.len(), expected: FIELDS });
    }
    let mut values = [0.0_f64; FIELDS];
    for (index, (value, field)) in values.iter_mut().zip(&fields).enumerate() {
        let column = format!("{what} field {}", index + 1);
        *value = field.parse::<f64>().map_err(|_| RecordingError::NotNumeric { origin: origin.to_string(), line, column: column.clone(), value: quote(field) })?;
        if !value.is_finite() {
            return Err(RecordingError::NotFinite { origin: origin.to_string(), line, column, value: quote(field) });
        }
    }
    Ok(values)
}

impl<R: BufRead> PsinsReader<R> {
    /// Read the comments and the three header lines. Unit and time options are refused (the
    /// file states its weights and interval); a stated rate must agree with the interval; a
    /// given latitude, height or gravity takes precedence over the header's.
    pub fn new(reader: R, origin: &str, options: &ReadOptions) -> Result<Self, RecordingError> {
        options.validate()?;
        refuse_unit_options(options, &format!("{origin} is a PSINS log, whose third header line states the pulse weights"))?;
        let mut lines = LineReader { reader, origin: origin.to_string(), buffer: Vec::with_capacity(128), line: 0, terminated: true };
        let mut header = Vec::with_capacity(3);
        while header.len() < 3 {
            let Some((line, text)) = lines.next_line()? else {
                return Err(RecordingError::Empty { origin: origin.to_string(), reason: format!("a PSINS log needs three header lines; it has {}", header.len()) });
            };
            if is_comment_or_blank(text) {
                continue;
            }
            header.push((line, numbers(text, origin, line, &format!("header line {}", header.len() + 1))?));
        }
        let (site_line, [latitude_deg, _longitude_deg, height_m, t0_s, interval_ms, g_unit_m_s2]) = header[1];
        let header_error = |line: u64, reason: String| RecordingError::Header { origin: origin.to_string(), line, reason };
        if !latitude_in_range(latitude_deg) {
            return Err(header_error(site_line, format!("latitude {} deg (field 1 of the second header line) {LATITUDE_RANGE_REASON}", number(latitude_deg))));
        }
        if !height_in_range(height_m) {
            return Err(header_error(site_line, format!("height {} m (field 3 of the second header line) {HEIGHT_RANGE_REASON}", number(height_m))));
        }
        if !(interval_ms > 0.0 && MS_PER_S / interval_ms <= MAX_SAMPLE_RATE_HZ) {
            return Err(header_error(
                site_line,
                format!("sampling interval {} ms (field 5 of the second header line) must be > 0 and at most {MAX_SAMPLE_RATE_HZ} Hz", number(interval_ms)),
            ));
        }
        if !GRAVITY_RANGE_M_S2.contains(&g_unit_m_s2) {
            return Err(header_error(
                site_line,
                format!("g {} m/s^2 (field 6 of the second header line, the unit of the ug*s weights) {GRAVITY_RANGE_REASON}", number(g_unit_m_s2)),
            ));
        }
        let (weights_line, weights) = header[2];
        if let Some(index) = weights.iter().position(|w| *w <= 0.0) {
            return Err(header_error(weights_line, format!("pulse weight {} (field {} of the third header line) must be > 0", number(weights[index]), index + 1)));
        }
        let step_s = interval_ms / MS_PER_S;
        let sample_rate_hz = 1.0 / step_s;
        if let Some(rate) = options.sample_rate_hz {
            if (rate - sample_rate_hz).abs() > RATE_SNAP_TOLERANCE * sample_rate_hz {
                return Err(option_error(
                    "sample_rate_hz",
                    &number(rate),
                    &format!("{origin} states an interval of {} ms ({} Hz)", number(interval_ms), number(sample_rate_hz)),
                ));
            }
        }
        let source = format!(
            "{origin} (PSINS log; pulses of {} arcsec and {} ug*s, g = {} m/s^2; axes {})",
            number(weights[0]),
            number(weights[3]),
            number(g_unit_m_s2),
            options.axes
        );
        let metadata = RecordingMetadata {
            sample_rate_hz,
            latitude_deg: options.latitude_deg.or(Some(latitude_deg)),
            height_m: options.height_m.or(Some(height_m)),
            gravity_m_s2: options.gravity_m_s2,
            axes: SINSCAL_BODY_AXES.to_string(),
            source,
            // A PSINS log has no thermometer column.
            has_temperature: false,
        };
        Ok(PsinsReader {
            lines,
            origin: origin.to_string(),
            gyro_weight_rad: [weights[0], weights[1], weights[2]].map(|w| w * ARCSEC),
            accel_weight_m_per_s: [weights[3], weights[4], weights[5]].map(|w| w * MICRO * g_unit_m_s2),
            t0_s,
            step_s,
            axes: options.axes,
            emitted: 0,
            previous_time_s: f64::NEG_INFINITY,
            metadata,
            done: false,
        })
    }

    /// What the log says about itself (after the options).
    pub fn metadata(&self) -> &RecordingMetadata {
        &self.metadata
    }

    /// The log's clock: its stated interval.
    pub fn clock(&self) -> ClockFit {
        ClockFit {
            step_s: self.step_s,
            sample_rate_hz: self.metadata.sample_rate_hz,
            jitter_rms_s: 0.0,
            jitter_max_s: 0.0,
            jitter_max_index: 0,
            samples: self.emitted,
            stated: true,
        }
    }
}

impl<R: BufRead> SampleStream for PsinsReader<R> {
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        let (line, pulses) = loop {
            let Some((line, text)) = self.lines.next_line()? else {
                if self.emitted == 0 {
                    return Err(RecordingError::Empty { origin: self.origin.clone(), reason: "no samples after the three header lines".into() });
                }
                return Ok(None);
            };
            if is_comment_or_blank(text) {
                continue;
            }
            let pulses = numbers(text, &self.origin, line, "sample")?;
            let cut = !self.lines.terminated;
            // Only the last line can lack a line break: a file cut inside a count.
            if cut {
                return Err(RecordingError::UnterminatedRow { origin: self.origin.clone(), line });
            }
            break (line, pulses);
        };
        let time_s = self.t0_s + (self.emitted + 1) as f64 * self.step_s;
        let sample = ImuSample {
            seq: self.emitted,
            time_s,
            dt_s: self.step_s,
            dtheta_rad: self.axes.apply(std::array::from_fn(|i| pulses[i] * self.gyro_weight_rad[i])),
            dvel_m_per_s: self.axes.apply(std::array::from_fn(|i| pulses[3 + i] * self.accel_weight_m_per_s[i])),
            temperature_c: NO_TEMPERATURE_C,
        };
        check_sample(&sample, self.previous_time_s, false).map_err(|reason| RecordingError::SampleRow {
            origin: self.origin.clone(),
            line,
            index: self.emitted,
            reason,
        })?;
        self.previous_time_s = time_s;
        self.emitted += 1;
        Ok(Some(sample))
    }

    fn done(&mut self) -> &mut bool {
        &mut self.done
    }
}

impl<R: BufRead> Iterator for PsinsReader<R> {
    type Item = Result<ImuSample, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        next_item(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "% PSINS-format SIMU log file.\n%   comment\n\n0 0 -90.6 0 0 0\n34.246048 108.909664 380 0 10 9.780327\n0.1 0.1 0.1 125 125 125\n";

    fn read(text: &str) -> Result<Vec<ImuSample>, RecordingError> {
        PsinsReader::new(text.as_bytes(), "log.imu", &ReadOptions::default())?.collect()
    }

    #[test]
    fn pulses_times_weights_on_the_stated_clock() {
        let samples = read(&format!("{HEAD}0 0 2 0 0 80\n-7 9 3 0 1 80\n")).unwrap();
        assert_eq!(samples.len(), 2);
        assert_eq!(samples[0].time_s, 0.01);
        assert_eq!(samples[1].time_s, 0.02);
        assert_eq!(samples[1].dt_s, 0.01);
        assert_eq!(samples[1].dtheta_rad, [-7.0, 9.0, 3.0].map(|pulses| pulses * (0.1 * ARCSEC)));
        let g_s = 125e-6 * 9.780327;
        assert!((samples[0].dvel_m_per_s[2] - 80.0 * g_s).abs() < 1e-15);
        let reader = PsinsReader::new(HEAD.as_bytes(), "log.imu", &ReadOptions::default()).unwrap();
        assert_eq!(reader.metadata().latitude_deg, Some(34.246048));
        assert_eq!(reader.metadata().height_m, Some(380.0));
        assert_eq!(reader.metadata().gravity_m_s2, None, "the header's g is the pulse unit, not the site's gravity");
    }

    #[test]
    fn defects_name_the_line_and_field() {
        let error = read(&format!("{HEAD}0 0 2 0 0\n")).unwrap_err().to_string();
        assert!(error.contains("line 7") && error.contains("5"), "{error}");
        let error = read(&format!("{HEAD}0 0 x 0 0 80\n")).unwrap_err().to_string();
        assert!(error.contains("line 7") && error.contains("sample field 3"), "{error}");
        let error = read(&HEAD.replace("34.246048", "95")).unwrap_err().to_string();
        assert!(error.contains("line 5") && error.contains("latitude 95"), "{error}");
        let error = read(&HEAD.replace(" 10 9.78", " 0 9.78")).unwrap_err().to_string();
        assert!(error.contains("sampling interval 0 ms"), "{error}");
        let error = read(HEAD).unwrap_err().to_string();
        assert!(error.contains("no samples"), "{error}");
        let error = read(&format!("{HEAD}0 0 2 0 0 80\n0 0 2 0 0 8")).unwrap_err().to_string();
        assert!(error.contains("line 8"), "a cut last line: {error}");
        let error = read(&format!("{HEAD}0 0 2 0 0 80\n0 0 1e9 0 0 80\n")).unwrap_err().to_string();
        assert!(error.contains("log.imu: line 8: sample 1: rate") && !error.contains("header"), "a sample beyond the rate limit: {error}");
        let options = ReadOptions { gyro_units: Some("deg/s".parse().unwrap()), ..ReadOptions::default() };
        let error = PsinsReader::new(HEAD.as_bytes(), "log.imu", &options).err().unwrap().to_string();
        assert!(error.contains("PSINS log") && error.contains("gyro units"), "{error}");
    }
}
