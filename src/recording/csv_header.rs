//! The CSV format's text before the data (comments, the site they state, the header and its
//! columns) and the parsing of a data row into those columns.

use std::fmt;
use std::io::{BufRead, Read};
use std::str::FromStr;

use ::csv::ByteRecord;

use crate::maths::earth::GRAVITY_RANGE_M_S2;
use crate::maths::earth::{height_in_range, latitude_in_range, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON};

use crate::stages::messages::NO_TEMPERATURE_C;

use super::*;

/// The two forms of a CSV recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CsvForm {
    /// Mean angular rate (rad/s) and mean specific force (m/s^2) over each interval.
    Rates,
    /// Angle increment (rad) and velocity increment (m/s) over each interval.
    Increments,
}

/// Columns of the rates form, in canonical order.
pub const RATE_COLUMNS: [&str; 7] = ["time_s", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"];
/// Columns of the increments form, in canonical order.
pub const INCREMENT_COLUMNS: [&str; 7] = ["time_s", "dtheta_x", "dtheta_y", "dtheta_z", "dvel_x", "dvel_y", "dvel_z"];

impl CsvForm {
    /// The header columns of this form, in canonical order.
    pub fn columns(self) -> [&'static str; 7] {
        match self {
            CsvForm::Rates => RATE_COLUMNS,
            CsvForm::Increments => INCREMENT_COLUMNS,
        }
    }
}

impl fmt::Display for CsvForm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CsvForm::Rates => "rates",
            CsvForm::Increments => "increments",
        })
    }
}

impl FromStr for CsvForm {
    type Err = RecordingError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text.trim().to_ascii_lowercase().as_str() {
            "rates" => Ok(CsvForm::Rates),
            "increments" => Ok(CsvForm::Increments),
            _ => Err(option_error("CSV form", text, "expected `rates` or `increments`")),
        }
    }
}

/// Reads the lines before the data (comments and the header) with their numbers, bounded in
/// length, as UTF-8; the rows are then the `csv` crate's.
pub(crate) struct LineReader<R> {
    pub(crate) reader: R,
    pub(crate) origin: String,
    pub(crate) buffer: Vec<u8>,
    pub(crate) line: u64,
    /// Whether the line last read ended with a line break (a file cut short ends without).
    pub(crate) terminated: bool,
}

impl<R: BufRead> LineReader<R> {
    /// The next line (number, text without the line ending), or `None` at the end.
    pub(crate) fn next_line(&mut self) -> Result<Option<(u64, &str)>, RecordingError> {
        self.buffer.clear();
        let line = self.line + 1;
        let read = (&mut self.reader).take(MAX_LINE_BYTES as u64 + 1).read_until(b'\n', &mut self.buffer).map_err(|source| RecordingError::Io {
            origin: self.origin.clone(),
            line,
            cause: source,
        })?;
        if read == 0 {
            return Ok(None);
        }
        self.line = line;
        self.terminated = self.buffer.last() == Some(&b'\n');
        if self.terminated {
            self.buffer.pop();
        } else if self.buffer.len() > MAX_LINE_BYTES {
            return Err(RecordingError::LineTooLong { origin: self.origin.clone(), line });
        }
        if self.buffer.last() == Some(&b'\r') {
            self.buffer.pop();
        }
        let text = std::str::from_utf8(&self.buffer).map_err(|_| RecordingError::NotText { origin: self.origin.clone(), line })?;
        // A UTF-8 byte-order mark may open the file.
        Ok(Some((line, if line == 1 { text.trim_start_matches('\u{feff}') } else { text })))
    }
}

/// The gravity a `# gravity_m_s2: VALUE` comment line before the header gives (`not
/// given`: none); other comments say nothing. A value that is not a surface gravity is an error.
pub(crate) fn gravity_comment(text: &str, origin: &str, line: u64) -> Result<Option<f64>, RecordingError> {
    let Some(value) = text.trim_start().trim_start_matches('#').trim_start().strip_prefix(CSV_GRAVITY_COMMENT).map(str::trim) else {
        return Ok(None);
    };
    if value == NOT_GIVEN {
        return Ok(None);
    }
    match value.parse::<f64>() {
        Ok(gravity) if GRAVITY_RANGE_M_S2.contains(&gravity) => Ok(Some(gravity)),
        _ => {
            Err(RecordingError::Header { origin: origin.to_string(), line, reason: format!("comment `{CSV_GRAVITY_COMMENT} {}`: {GRAVITY_RANGE_REASON}", quote(value)) })
        }
    }
}

/// What the CSV comments say for a site value the recording does not know.
pub(crate) const NOT_GIVEN: &str = "not given";

/// Blank and `#` comment lines carry no data.
pub(crate) fn is_skippable(text: &str) -> bool {
    let trimmed = text.trim_start();
    trimmed.is_empty() || trimmed.starts_with('#')
}

/// The names other loggers give the rates form's columns (the MPU6050 logger's
/// `ax,ay,az,gx,gy,gz`), with the column each stands for.
pub const COLUMN_ALIASES: [(&str, &str); 6] = [("ax", "accel_x"), ("ay", "accel_y"), ("az", "accel_z"), ("gx", "gyro_x"), ("gy", "gyro_y"), ("gz", "gyro_z")];

/// The keys of the four lines the MPU6050 logger writes before its header (`Fs,100`,
/// `Logging Type,0`, `Initialization time,36.5`, `Waiting time,3`); `Fs` is the sample rate, Hz.
pub const MPU6050_PREAMBLE_KEYS: [&str; 4] = ["Fs", "Logging Type", "Initialization time", "Waiting time"];

/// What a logger's own lines before the header say: the MPU6050 logger's sample rate.
#[derive(Default)]
pub(crate) struct LoggerPreamble {
    /// The `Fs` line's rate, Hz.
    pub(crate) sample_rate_hz: Option<f64>,
    /// Whether the MPU6050 logger's lines were seen.
    pub(crate) mpu6050: bool,
}

impl LoggerPreamble {
    /// Take `text` if it is one of the MPU6050 logger's lines (true), else leave it (false).
    pub(crate) fn read(&mut self, text: &str, origin: &str, line: u64) -> Result<bool, RecordingError> {
        let Some((key, value)) = text.split_once(',') else { return Ok(false) };
        let key = key.trim();
        if !MPU6050_PREAMBLE_KEYS.contains(&key) {
            return Ok(false);
        }
        self.mpu6050 = true;
        if key == MPU6050_PREAMBLE_KEYS[0] {
            match value.trim().parse::<f64>() {
                Ok(rate) if rate > 0.0 && rate <= MAX_SAMPLE_RATE_HZ => self.sample_rate_hz = Some(rate),
                _ => {
                    return Err(RecordingError::Header {
                        origin: origin.to_string(),
                        line,
                        reason: format!("`{}`: the sample rate Fs must be in (0, 1e6] Hz", quote(text)),
                    })
                }
            }
        }
        Ok(true)
    }
}

/// The canonical index of the [`TEMPERATURE_COLUMN`], after a form's seven.
const TEMPERATURE_INDEX: usize = 7;

/// A parsed header: the form and, per file column, its name and canonical index.
pub(crate) struct CsvHeader {
    pub(crate) form: CsvForm,
    /// The time column's unit; `None`: no time column.
    pub(crate) time_unit: Option<TimeUnit>,
    /// Whether the file has the [`TEMPERATURE_COLUMN`].
    pub(crate) has_temperature: bool,
    pub(crate) names: Vec<String>,
    pub(crate) canonical: Vec<usize>,
}

impl CsvHeader {
    pub(crate) fn parse(text: &str, origin: &str, line: u64) -> Result<Self, RecordingError> {
        let error = |reason: String| RecordingError::Header { origin: origin.to_string(), line, reason };
        let names: Vec<String> = text.split(',').map(|n| n.trim().to_string()).collect();
        let expected = format!(
            "expected the rates form `{}` or the increments form `{}` (time in time_s, time_ms, time_us or time_ns, or no time column and a stated sample rate; optionally `{TEMPERATURE_COLUMN}`)",
            RATE_COLUMNS.join(","),
            INCREMENT_COLUMNS.join(",")
        );
        if names.first().is_some_and(|n| n.parse::<f64>().is_ok()) {
            return Err(error(format!("no header: the first line `{}` is data; {expected}", quote(text))));
        }
        let mut form: Option<(CsvForm, &str)> = None;
        let mut canonical = Vec::with_capacity(names.len());
        let mut time_unit = None;
        for name in &names {
            if name.is_empty() {
                return Err(error(format!("empty column name; {expected}")));
            }
            let time = TimeUnit::ALL.into_iter().find(|unit| unit.column() == name);
            time_unit = time_unit.or(time);
            let column = match (time, COLUMN_ALIASES.iter().find(|(alias, _)| alias == name)) {
                (Some(_), _) => RATE_COLUMNS[0],
                (None, Some((_, column))) => column,
                (None, None) => name.as_str(),
            };
            let (index, column_form) = if column == TEMPERATURE_COLUMN {
                (TEMPERATURE_INDEX, None)
            } else if let Some(i) = RATE_COLUMNS.iter().position(|c| *c == column) {
                (i, (i > 0).then_some(CsvForm::Rates))
            } else if let Some(i) = INCREMENT_COLUMNS.iter().position(|c| *c == column) {
                (i, Some(CsvForm::Increments))
            } else {
                return Err(error(format!("unknown column `{}`; {expected}", quote(name))));
            };
            if let Some(column_form) = column_form {
                match form {
                    None => form = Some((column_form, name)),
                    Some((f, first)) if f != column_form => {
                        return Err(error(format!("column `{name}` belongs to the {column_form} form but `{first}` to the {f} form")));
                    }
                    Some(_) => {}
                }
            }
            if canonical.contains(&index) {
                return Err(error(format!("column `{name}` appears twice")));
            }
            canonical.push(index);
        }
        let form = form.map_or(CsvForm::Rates, |(f, _)| f);
        let missing: Vec<&str> = form.columns().iter().enumerate().skip(1).filter(|(i, _)| !canonical.contains(i)).map(|(_, c)| *c).collect();
        if !missing.is_empty() {
            return Err(error(format!("missing column(s) `{}`; {expected}", missing.join("`, `"))));
        }
        let has_temperature = canonical.contains(&TEMPERATURE_INDEX);
        Ok(CsvHeader { form, time_unit, has_temperature, names, canonical })
    }

    /// Parse one data row (a record of the `csv` crate, on file line `line`) into canonical order.
    pub(crate) fn parse_row(&self, record: &ByteRecord, origin: &str, line: u64) -> Result<RawRow, RecordingError> {
        if record.len() != self.names.len() {
            return Err(RecordingError::FieldCount { origin: origin.to_string(), line, found: record.len(), expected: self.names.len() });
        }
        let mut values = [0.0; 8];
        values[TEMPERATURE_INDEX] = NO_TEMPERATURE_C;
        for (position, bytes) in record.iter().enumerate() {
            // Parsed from the bytes (the same grammar and rounding as `f64::from_str`): the
            // text is decoded only to quote a field that is not a number.
            let bytes = bytes.trim_ascii();
            let text = || std::str::from_utf8(bytes).map_err(|_| RecordingError::NotText { origin: origin.to_string(), line });
            let value: f64 = match fast_float2::parse(bytes) {
                Ok(value) => value,
                Err(_) => return Err(RecordingError::NotNumeric { origin: origin.to_string(), line, column: self.names[position].clone(), value: quote(text()?) }),
            };
            if !value.is_finite() {
                return Err(RecordingError::NotFinite { origin: origin.to_string(), line, column: self.names[position].clone(), value: quote(text()?) });
            }
            values[self.canonical[position]] = value;
        }
        Ok(RawRow {
            line,
            time_s: values[0],
            gyro: [values[1], values[2], values[3]],
            accel: [values[4], values[5], values[6]],
            temperature_c: values[TEMPERATURE_INDEX],
        })
    }
}

/// A data row as written, in canonical column order.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RawRow {
    pub(crate) line: u64,
    pub(crate) time_s: f64,
    pub(crate) gyro: [f64; 3],
    pub(crate) accel: [f64; 3],
    /// deg C; [`NO_TEMPERATURE_C`] for a file without the [`TEMPERATURE_COLUMN`].
    pub(crate) temperature_c: f64,
}

/// The site a CSV's `# latitude_deg: <deg>` / `# height_m: <m>` / `# gravity_m_s2: <m/s^2>`
/// comments before the header state (as [`write_csv`] writes them; `not given` is none).
#[derive(Default)]
pub(crate) struct CommentSite {
    pub(crate) latitude_deg: Option<f64>,
    pub(crate) height_m: Option<f64>,
    /// `# gravity_m_s2: <m/s^2>` ([`CSV_GRAVITY_COMMENT`]).
    pub(crate) gravity_m_s2: Option<f64>,
}

impl CommentSite {
    pub(crate) fn read(&mut self, text: &str, origin: &str, line: u64) -> Result<(), RecordingError> {
        self.gravity_m_s2 = gravity_comment(text, origin, line)?.or(self.gravity_m_s2);
        let Some(comment) = text.trim_start().strip_prefix('#') else { return Ok(()) };
        let Some((key, value)) = comment.split_once(':') else { return Ok(()) };
        let (slot, in_range, reason): (_, fn(f64) -> bool, _) = match key.trim() {
            "latitude_deg" => (&mut self.latitude_deg, latitude_in_range, LATITUDE_RANGE_REASON),
            "height_m" => (&mut self.height_m, height_in_range, HEIGHT_RANGE_REASON),
            _ => return Ok(()),
        };
        let value = value.trim();
        if value == NOT_GIVEN {
            return Ok(());
        }
        match value.parse::<f64>() {
            Ok(v) if in_range(v) => {
                *slot = Some(v);
                Ok(())
            }
            _ => Err(RecordingError::Header {
                origin: origin.to_string(),
                line,
                reason: format!("comment `{}`: {} {reason} (or `not given`)", quote(text.trim()), key.trim()),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_values_are_bounded_and_escaped() {
        assert_eq!(quote("a\nb"), "a\\nb");
        assert!(quote(&"x".repeat(100)).ends_with("..."));
    }
}
