//! The history of a calibration: every parameter estimate and its 1-sigma at every velocity
//! update of every pass, in result units, as one CSV row each (`calibrate --history`), and a
//! bounded-memory summary of it for plots ([`Envelope`]).
//!
//! The estimate in a row is what the calibration would report if the pass ended there: the
//! accumulated set of the earlier passes folded with the filter's residual estimate
//! (`accumulated.fold(residual)`); the sigma is the filter's 1-sigma of the residual in the
//! same units (the fold scales it by `1 + O(1e-4)`, which the result's sigma ignores too).

use std::fmt::Write;

use crate::maths::attitude::euler_from_c_bn;
use crate::maths::units::DEG;
use crate::model::errors::{SensorErrors, PARAMETER_NAMES};
use crate::stages::estimator::Estimator;
use crate::stages::messages::NavSample;
use crate::stages::navigator::quaternion_from_array;

/// Values in a row after `pass` and `time_s`: 24 estimates, 24 sigmas and [`EXTRA_COLUMNS`].
pub const ROW_VALUES: usize = 48 + EXTRA_COLUMNS.len();
/// Index of the first sigma in [`HistoryRow::values`].
pub const SIGMA_AT: usize = 24;
/// Index of the first navigated velocity in [`HistoryRow::values`].
pub const VELOCITY_AT: usize = 48;
/// Index of the first innovation in [`HistoryRow::values`].
pub const INNOVATION_AT: usize = 51;
/// Index of the heading in [`HistoryRow::values`] (then pitch, roll).
pub const ATTITUDE_AT: usize = 54;

/// The columns after the parameters: the navigated velocity (the filter's measurement, ENU,
/// the velocity error since the true velocity is zero), the innovation `z - H x` (the
/// velocity residual), and the navigated attitude (Euler angles as docs/src/conventions.md defines them).
pub const EXTRA_COLUMNS: [&str; 9] = ["v_e_m_s", "v_n_m_s", "v_u_m_s", "nu_e_m_s", "nu_n_m_s", "nu_u_m_s", "heading_deg", "pitch_deg", "roll_deg"];

/// Why a history file could not be read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum HistoryError {
    #[error("line {line}: {reason}")]
    Line { line: u64, reason: String },
    #[error("no header line (expected `{expected}`)")]
    NoHeader { expected: String },
}

/// One velocity update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HistoryRow {
    /// Pass, from 1 (as the table prints it).
    pub pass: u32,
    /// Data time of the update, s.
    pub time_s: f64,
    /// The 24 estimates, then their 24 sigmas (result units, [`PARAMETER_NAMES`] order),
    /// then [`EXTRA_COLUMNS`].
    pub values: [f64; ROW_VALUES],
}

impl HistoryRow {
    /// The row of the estimator's last update in pass `pass` (from 0) after the
    /// navigation sample `nav`, the earlier passes having accumulated `accumulated`.
    pub fn from_estimator(pass: u32, accumulated: &SensorErrors, estimator: &Estimator, nav: &NavSample) -> Self {
        let (state, state_sigma) = estimator.running_parameters();
        let estimate = accumulated.fold(&SensorErrors::from_state(&state)).to_parameters().to_array();
        let sigma = SensorErrors::from_state(&state_sigma).to_parameters().to_array();
        let euler = euler_from_c_bn(&quaternion_from_array(&nav.q_bn).to_rotation_matrix().into_inner());
        let mut values = [0.0; ROW_VALUES];
        values[..SIGMA_AT].copy_from_slice(&estimate);
        for (slot, s) in values[SIGMA_AT..VELOCITY_AT].iter_mut().zip(sigma) {
            *slot = s.abs();
        }
        values[VELOCITY_AT..INNOVATION_AT].copy_from_slice(&nav.v_n_m_per_s);
        values[INNOVATION_AT..ATTITUDE_AT].copy_from_slice(&estimator.last_innovation_m_per_s());
        values[ATTITUDE_AT..].copy_from_slice(&[euler.heading_rad / DEG, euler.pitch_rad / DEG, euler.roll_rad / DEG]);
        HistoryRow { pass: pass + 1, time_s: nav.time_s, values }
    }

    /// The CSV header, in the order of [`HistoryRow::values`]: `pass,time_s,Bg_x,...,Da_z,`
    /// then `Bg_x_sigma,...,Da_z_sigma,` then [`EXTRA_COLUMNS`].
    pub fn header() -> String {
        let estimates = PARAMETER_NAMES.iter().map(|(name, _)| name.to_string());
        let sigmas = PARAMETER_NAMES.iter().map(|(name, _)| format!("{name}_sigma"));
        ["pass".to_string(), "time_s".to_string()]
            .into_iter()
            .chain(estimates)
            .chain(sigmas)
            .chain(EXTRA_COLUMNS.iter().map(|c| c.to_string()))
            .collect::<Vec<_>>()
            .join(",")
    }

    /// The comment line before the header: what the file is and the units of the columns.
    pub fn units_comment() -> String {
        let units: Vec<String> = PARAMETER_NAMES.iter().map(|(name, unit)| format!("{name} {unit}")).collect();
        format!("# sinscal calibration history: one row per velocity update; estimate and 1-sigma in result units: {}", units.join(", "))
    }

    /// Appends the row as one CSV line (with its newline) to `out`. Ten significant digits:
    /// far below any sigma, and the file stays a third of the round-trip size.
    pub fn write_csv(&self, out: &mut String) {
        let _ = write!(out, "{},{:.4}", self.pass, self.time_s);
        for value in &self.values {
            let _ = write!(out, ",{value:.9e}");
        }
        out.push('\n');
    }

    /// Parses a line written by [`Self::write_csv`]; `line` is its number, for the error.
    pub fn parse_csv(text: &str, line: u64) -> Result<Self, HistoryError> {
        let error = |reason: String| HistoryError::Line { line, reason };
        let mut fields = text.trim_end().split(',');
        let pass = fields.next().unwrap_or_default();
        let pass: u32 = pass.parse().map_err(|_| error(format!("pass {pass:?} is not a whole number")))?;
        let mut number = |name: &str| -> Result<f64, HistoryError> {
            let field = fields.next().ok_or_else(|| error(format!("too few fields: no {name}")))?;
            field.parse::<f64>().map_err(|_| error(format!("{name} {field:?} is not a number")))
        };
        let time_s = number("time_s")?;
        let mut values = [0.0; ROW_VALUES];
        for (index, slot) in values.iter_mut().enumerate() {
            *slot = number(&format!("column {}", index + 3))?;
        }
        if fields.next().is_some() {
            return Err(error(format!("more than {} fields", ROW_VALUES + 2)));
        }
        Ok(HistoryRow { pass, time_s, values })
    }
}

/// Reads a history written by `calibrate --history`, row by row, checking its header.
pub fn read_rows(text: impl std::io::BufRead) -> impl Iterator<Item = Result<HistoryRow, HistoryError>> {
    let header = HistoryRow::header();
    let mut seen_header = false;
    text.lines().enumerate().filter_map(move |(index, line)| {
        let number = index as u64 + 1;
        let line = match line {
            Ok(line) => line,
            Err(e) => return Some(Err(HistoryError::Line { line: number, reason: e.to_string() })),
        };
        if line.starts_with('#') || line.trim().is_empty() {
            return None;
        }
        if !seen_header {
            seen_header = true;
            return (line.trim_end() != header).then(|| Err(HistoryError::NoHeader { expected: header.clone() }));
        }
        Some(HistoryRow::parse_csv(&line, number))
    })
}

/// A series of rows summarised in bounded memory: at most `2 * capacity` buckets of
/// consecutive rows, each keeping the first time and the minimum and maximum of every
/// column. When it fills, neighbouring buckets merge and the bucket length doubles, so
/// any number of rows fits and a plot drawn from the minima and maxima shows every
/// excursion (a swing faster than the bucket length shows as its envelope, never aliased).
#[derive(Clone, Debug)]
pub struct Envelope {
    capacity: usize,
    rows_per_bucket: u64,
    columns: usize,
    buckets: Vec<Bucket>,
    rows_in_last: u64,
    rows: u64,
}

/// Consecutive rows of an [`Envelope`].
#[derive(Clone, Debug, PartialEq)]
pub struct Bucket {
    /// Time of its first row.
    pub time_s: f64,
    /// Per column, the smallest and the largest value.
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

impl Envelope {
    /// An empty envelope of `columns` values per row, keeping between `capacity` and
    /// `2 * capacity` buckets once it has that many rows.
    pub fn new(columns: usize, capacity: usize) -> Self {
        Envelope { capacity: capacity.max(1), rows_per_bucket: 1, columns, buckets: Vec::new(), rows_in_last: 0, rows: 0 }
    }

    /// Adds one row; `values` must have the envelope's number of columns.
    pub fn push(&mut self, time_s: f64, values: &[f64]) {
        debug_assert_eq!(values.len(), self.columns);
        self.rows += 1;
        if let Some(last) = self.buckets.last_mut().filter(|_| self.rows_in_last < self.rows_per_bucket) {
            for ((min, max), v) in last.min.iter_mut().zip(last.max.iter_mut()).zip(values) {
                *min = min.min(*v);
                *max = max.max(*v);
            }
            self.rows_in_last += 1;
            return;
        }
        if self.buckets.len() >= 2 * self.capacity {
            self.halve();
        }
        self.buckets.push(Bucket { time_s, min: values.to_vec(), max: values.to_vec() });
        self.rows_in_last = 1;
    }

    /// Merges neighbouring buckets (the bucket length doubles).
    fn halve(&mut self) {
        let merged = self
            .buckets
            .chunks(2)
            .map(|pair| {
                let mut bucket = pair[0].clone();
                if let Some(second) = pair.get(1) {
                    for i in 0..self.columns {
                        bucket.min[i] = bucket.min[i].min(second.min[i]);
                        bucket.max[i] = bucket.max[i].max(second.max[i]);
                    }
                }
                bucket
            })
            .collect();
        self.buckets = merged;
        self.rows_per_bucket *= 2;
        self.rows_in_last = self.rows_per_bucket;
    }

    /// The buckets, in time order.
    pub fn buckets(&self) -> &[Bucket] {
        &self.buckets
    }

    /// Rows pushed.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Column `column` as a polyline through every bucket's minimum and maximum at its time,
    /// each point offset by `time_offset_s` and scaled by `scale`.
    pub fn zigzag(&self, column: usize, time_offset_s: f64, scale: f64) -> Vec<(f64, f64)> {
        self.buckets.iter().flat_map(|b| [(b.time_s + time_offset_s, b.min[column] * scale), (b.time_s + time_offset_s, b.max[column] * scale)]).collect()
    }
}

/// A calibration history in bounded memory: one [`Envelope`] of [`HistoryRow::values`] per pass.
#[derive(Clone, Debug, Default)]
pub struct HistorySummary {
    /// (pass from 1, its rows).
    pub passes: Vec<(u32, Envelope)>,
}

/// Buckets per pass of a [`HistorySummary`] (between this and twice this): more points
/// than a plot has pixels across.
pub const SUMMARY_BUCKETS: usize = 1000;

impl HistorySummary {
    /// Adds a row; a row of a pass other than the last one seen starts a new pass.
    pub fn push(&mut self, row: &HistoryRow) {
        if self.passes.last().is_none_or(|(pass, _)| *pass != row.pass) {
            self.passes.push((row.pass, Envelope::new(ROW_VALUES, SUMMARY_BUCKETS)));
        }
        if let Some((_, envelope)) = self.passes.last_mut() {
            envelope.push(row.time_s, &row.values);
        }
    }
}
