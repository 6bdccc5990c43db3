//! The CSV exchange format (SPEC section 9): the header, the rows, the streaming reader and the writer.

use std::fmt;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::str::FromStr;

use crate::config::{height_in_range, latitude_in_range, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON};
use crate::earth::GRAVITY_RANGE_M_S2;
use crate::messages::ImuSample;
use crate::output_file::OutputFile;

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

/// Reads lines with their numbers, bounded in length, as UTF-8.
struct LineReader<R> {
    reader: R,
    origin: String,
    buffer: Vec<u8>,
    line: u64,
}

impl<R: BufRead> LineReader<R> {
    /// The next line (number, text without the line ending), or `None` at the end.
    fn next_line(&mut self) -> Result<Option<(u64, &str)>, RecordingError> {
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
        if self.buffer.last() == Some(&b'\n') {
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
fn gravity_comment(text: &str, origin: &str, line: u64) -> Result<Option<f64>, RecordingError> {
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
const NOT_GIVEN: &str = "not given";

/// Blank and `#` comment lines carry no data.
fn is_skippable(text: &str) -> bool {
    let trimmed = text.trim_start();
    trimmed.is_empty() || trimmed.starts_with('#')
}

/// A parsed header: the form and, per file column, its name and canonical index.
struct CsvHeader {
    form: CsvForm,
    names: Vec<String>,
    canonical: Vec<usize>,
}

impl CsvHeader {
    fn parse(text: &str, origin: &str, line: u64) -> Result<Self, RecordingError> {
        let error = |reason: String| RecordingError::Header { origin: origin.to_string(), line, reason };
        let names: Vec<String> = text.split(',').map(|n| n.trim().to_string()).collect();
        let expected = format!("expected the rates form `{}` or the increments form `{}`", RATE_COLUMNS.join(","), INCREMENT_COLUMNS.join(","));
        if names.first().is_some_and(|n| n.parse::<f64>().is_ok()) {
            return Err(error(format!("no header: the first line `{}` is data; {expected}", quote(text))));
        }
        let mut form: Option<(CsvForm, &str)> = None;
        let mut canonical = Vec::with_capacity(names.len());
        for name in &names {
            if name.is_empty() {
                return Err(error(format!("empty column name; {expected}")));
            }
            let (index, column_form) = if let Some(i) = RATE_COLUMNS.iter().position(|c| c == name) {
                (i, (i > 0).then_some(CsvForm::Rates))
            } else if let Some(i) = INCREMENT_COLUMNS.iter().position(|c| c == name) {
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
        let missing: Vec<&str> = form.columns().iter().enumerate().filter(|(i, _)| !canonical.contains(i)).map(|(_, c)| *c).collect();
        if !missing.is_empty() {
            return Err(error(format!("missing column(s) `{}`; {expected}", missing.join("`, `"))));
        }
        Ok(CsvHeader { form, names, canonical })
    }

    /// Parse one data row into canonical order.
    fn parse_row(&self, text: &str, origin: &str, line: u64) -> Result<RawRow, RecordingError> {
        let mut values = [0.0; 7];
        let mut count = 0;
        for (position, field) in text.split(',').enumerate() {
            if position >= self.names.len() {
                return Err(RecordingError::FieldCount { origin: origin.to_string(), line, found: text.split(',').count(), expected: self.names.len() });
            }
            let field = field.trim();
            let value: f64 =
                field.parse().map_err(|_| RecordingError::NotNumeric { origin: origin.to_string(), line, column: self.names[position].clone(), value: quote(field) })?;
            if !value.is_finite() {
                return Err(RecordingError::NotFinite { origin: origin.to_string(), line, column: self.names[position].clone(), value: quote(field) });
            }
            values[self.canonical[position]] = value;
            count += 1;
        }
        if count != self.names.len() {
            return Err(RecordingError::FieldCount { origin: origin.to_string(), line, found: count, expected: self.names.len() });
        }
        Ok(RawRow { line, time_s: values[0], gyro: [values[1], values[2], values[3]], accel: [values[4], values[5], values[6]] })
    }
}

/// A data row as written, in canonical column order.
#[derive(Clone, Copy, Debug)]
struct RawRow {
    line: u64,
    time_s: f64,
    gyro: [f64; 3],
    accel: [f64; 3],
}

/// Fewest steps whose median may judge the steps before a later error.
const MIN_SETTLE_STEPS: usize = 5;

/// Turns rows into samples: time order and steps (a [`TimestampCheck`]), units, ranges,
/// axes. Every sample's interval is the step of the clock fitted over the whole file, so a
/// first pass (`step_s` unknown) checks every row and fits the clock; a pass that knows the
/// step (`step_s`) builds each sample as its row is read, so memory does not grow with the file.
struct SampleBuilder {
    origin: String,
    options: ReadOptions,
    form: CsvForm,
    gyro_unit: GyroUnit,
    accel_unit: AccelUnit,
    timestamps: TimestampCheck,
    /// Lines of the first rows, whose step errors are found when the step settles.
    lines: Vec<u64>,
    /// Increments form: the first row, range-checked once its interval is known.
    first_row: Option<RawRow>,
    previous_time_s: Option<f64>,
    /// The clock's step, s, once known (from an earlier pass over the same file).
    step_s: Option<f64>,
    /// Samples built so far.
    emitted: u64,
}

impl SampleBuilder {
    fn time_error(&self, issue: TimestampIssue, line: u64) -> RecordingError {
        let line = self.lines.get(issue.index as usize).copied().unwrap_or(line);
        RecordingError::TimeStep { origin: self.origin.to_string(), line, reason: issue.reason }
    }

    /// Before reporting an error found on a later line: the step errors of the rows
    /// before it, which are found only when the step settles (first error in file order),
    /// once there are [`MIN_SETTLE_STEPS`] steps for a median robust to two bad ones.
    fn earlier_error(&mut self, later: RecordingError) -> RecordingError {
        if self.timestamps.count() <= MIN_SETTLE_STEPS as u64 {
            return later;
        }
        match self.timestamps.settle() {
            Ok(()) => later,
            Err(issue) => self.time_error(issue, 0),
        }
    }

    /// The sample of a row, in SI and body axes. Its interval is the clock's step when
    /// known; before that (the checking pass) NaN, the rates form's values then being the
    /// means, which [`scale_to_clock`] turns into increments once the clock is fitted.
    fn push(&mut self, row: RawRow) -> Result<ImuSample, RecordingError> {
        if let Some(previous_s) = self.previous_time_s {
            if row.time_s <= previous_s {
                let reason = if row.time_s == previous_s { "repeats" } else { "goes backwards from" };
                let error = RecordingError::TimeOrder { origin: self.origin.to_string(), line: row.line, time_s: row.time_s, previous_s, reason };
                return Err(self.earlier_error(error));
            }
        }
        // The steps and ranges were checked by the pass that fitted the clock.
        if self.step_s.is_none() {
            self.check_row(&row)?;
        }
        self.previous_time_s = Some(row.time_s);
        let (dt, per) = match (self.step_s, self.form) {
            (Some(step), CsvForm::Rates) => (step, step),
            (Some(step), CsvForm::Increments) => (step, 1.0),
            (None, _) => (f64::NAN, 1.0),
        };
        let gyro = row.gyro.map(|v| v * self.gyro_unit.to_si() * per);
        let accel = row.accel.map(|v| v * self.accel_unit.to_si() * per);
        let seq = self.emitted;
        self.emitted += 1;
        Ok(ImuSample { seq, time_s: row.time_s, dt_s: dt, dtheta_rad: self.options.axes.apply(gyro), dvel_m_per_s: self.options.axes.apply(accel) })
    }

    /// The checking pass: the row's time stamp against the clock so far, and its ranges.
    fn check_row(&mut self, row: &RawRow) -> Result<(), RecordingError> {
        if self.lines.len() <= NOMINAL_DT_STEPS {
            self.lines.push(row.line);
        }
        if let Err(issue) = self.timestamps.push(row.time_s) {
            return Err(self.time_error(issue, row.line));
        }
        // The range of an increment is that of its mean rate: over the row's own step
        // until the whole file's clock is known (the first row: the stated step or the
        // second row's step).
        let own_step_s = self
            .previous_time_s
            .map(|p| snap_step(row.time_s - p, 2.0 * row.time_s.abs() * f64::EPSILON / (row.time_s - p)))
            .or(self.options.sample_rate_hz.map(|r| 1.0 / r));
        match (self.form, own_step_s) {
            (CsvForm::Rates, _) => self.check_range(row, 1.0),
            (CsvForm::Increments, None) => {
                self.first_row = Some(*row);
                Ok(())
            }
            (CsvForm::Increments, Some(step)) => {
                if let Some(first) = self.first_row.take() {
                    self.check_range(&first, step)?;
                }
                self.check_range(row, step)
            }
        }
    }

    /// The limits on the mean rate and force of a row (`dt_s` turns increments into means;
    /// 1 for the rates form).
    fn check_range(&self, row: &RawRow, dt_s: f64) -> Result<(), RecordingError> {
        let columns = self.form.columns();
        for axis in 0..3 {
            let rate = row.gyro[axis] * self.gyro_unit.to_si() / dt_s;
            let force = row.accel[axis] * self.accel_unit.to_si() / dt_s;
            let error = |column: usize, value: f64, reason: String| RecordingError::OutOfRange {
                origin: self.origin.to_string(),
                line: row.line,
                column: columns[column].to_string(),
                value: number(value),
                reason,
            };
            if rate.is_nan() || rate.abs() > MAX_RATE_RAD_PER_S {
                let reason = format!("angular rate {} rad/s exceeds MAX_RATE_RAD_PER_S = {MAX_RATE_RAD_PER_S} rad/s (units {})", number(rate), self.gyro_unit);
                return Err(error(1 + axis, row.gyro[axis], reason));
            }
            if force.is_nan() || force.abs() > MAX_SPECIFIC_FORCE_M_PER_S2 {
                let reason = format!(
                    "specific force {} m/s^2 exceeds MAX_SPECIFIC_FORCE_M_PER_S2 = {MAX_SPECIFIC_FORCE_M_PER_S2} m/s^2 (units {})",
                    number(force),
                    self.accel_unit
                );
                return Err(error(4 + axis, row.accel[axis], reason));
            }
        }
        Ok(())
    }

    /// The end of the checking pass: the clock over the whole file (its step is every
    /// sample's interval).
    fn finish(&mut self) -> Result<ClockFit, RecordingError> {
        let rows = self.emitted as usize;
        if rows == 1 && self.options.sample_rate_hz.is_none() {
            return Err(RecordingError::TooShort {
                origin: self.origin.to_string(),
                rows,
                reason: "the sample interval cannot be inferred from one row; give the sample rate".into(),
            });
        }
        let fit = match std::mem::replace(&mut self.timestamps, TimestampCheck::new(None, "", 2.0, 0.0)).finish() {
            Ok(fit) => fit,
            Err(issue) if !issue.jitter => return Err(self.time_error(issue, 0)),
            Err(issue) => return Err(RecordingError::Jitter { origin: self.origin.to_string(), index: issue.index, time_s: issue.time_s, reason: issue.reason }),
        };
        if let Some(first) = self.first_row.take() {
            self.check_range(&first, fit.step_s)?;
        }
        Ok(fit)
    }
}

/// The samples of a checking pass on the fitted clock: every interval its step, the rates
/// form's means times it.
fn scale_to_clock(samples: &mut [ImuSample], form: CsvForm, clock: &ClockFit) {
    let dt = clock.step_s;
    for sample in samples {
        sample.dt_s = dt;
        if form == CsvForm::Rates {
            sample.dtheta_rad = sample.dtheta_rad.map(|v| v * dt);
            sample.dvel_m_per_s = sample.dvel_m_per_s.map(|v| v * dt);
        }
    }
}

/// Read a CSV recording (SPEC section 9) from a file. See the module doc for the format.
pub fn read_csv(path: &Path, options: &ReadOptions) -> Result<Recording, RecordingError> {
    let file = File::open(path).map_err(|source| RecordingError::Open { path: path.to_path_buf(), cause: source })?;
    read_csv_from(BufReader::with_capacity(1 << 16, file), &path.display().to_string(), options)
}

/// Read a CSV recording from any buffered reader; `origin` names it in errors. One pass:
/// the samples are held until the clock over all their time stamps is known.
pub fn read_csv_from(reader: impl BufRead, origin: &str, options: &ReadOptions) -> Result<Recording, RecordingError> {
    let mut rows = CsvReader::start(reader, origin, options, None)?;
    let mut samples = Vec::new();
    let clock = rows.check_pass(|sample| samples.push(sample))?;
    scale_to_clock(&mut samples, rows.header.form, &clock);
    Ok(Recording { metadata: rows.metadata, samples })
}

/// A CSV recording read row by row: an iterator over its samples that holds one row at a
/// time, so a pass over a file of any length runs in constant memory. Every interval is the
/// step of the clock fitted over all the time stamps, so [`CsvReader::new`] first reads the
/// whole file once (every row checked, the clock fitted in bounded memory by a
/// [`TimestampCheck`]) and goes back to the first row; the same checks and errors as
/// [`read_csv_from`], which collects it. [`CsvReader::with_clock`] starts a later pass over
/// the same file without checking it again. After an error it ends.
pub struct CsvReader<R> {
    lines: LineReader<R>,
    header: CsvHeader,
    header_line: u64,
    builder: SampleBuilder,
    metadata: RecordingMetadata,
    clock: Option<ClockFit>,
    done: bool,
}

impl<R: BufRead + Seek> CsvReader<R> {
    /// Check the whole file and fit its clock (one pass over the rows, bounded memory), then
    /// back to the first row: the metadata (the clock's rate) are then known.
    pub fn new(reader: R, origin: &str, options: &ReadOptions) -> Result<Self, RecordingError> {
        let mut reader = reader;
        let seek_error = |source| RecordingError::Io { origin: origin.to_string(), line: 0, cause: source };
        let start = reader.stream_position().map_err(seek_error)?;
        let mut checking = CsvReader::start(reader, origin, options, None)?;
        let clock = checking.check_pass(|_| ())?;
        let mut reader = checking.lines.reader;
        reader.seek(SeekFrom::Start(start)).map_err(seek_error)?;
        CsvReader::with_clock(reader, origin, options, clock)
    }
}

impl<R: BufRead> CsvReader<R> {
    /// A pass over a CSV whose clock an earlier pass over the same file fitted (and whose
    /// rows it checked): each sample is built as its row is read.
    pub fn with_clock(reader: R, origin: &str, options: &ReadOptions, clock: ClockFit) -> Result<Self, RecordingError> {
        CsvReader::start(reader, origin, options, Some(clock))
    }

    /// Read the comments and the header, up to the first data row.
    fn start(reader: R, origin: &str, options: &ReadOptions, clock: Option<ClockFit>) -> Result<Self, RecordingError> {
        options.validate()?;
        let mut lines = LineReader { reader, origin: origin.to_string(), buffer: Vec::with_capacity(256), line: 0 };
        let mut site = CommentSite::default();
        let (header_line, header) = loop {
            match lines.next_line()? {
                None => return Err(RecordingError::Empty { origin: origin.to_string(), reason: "no header line".into() }),
                Some((line, text)) if is_skippable(text) => site.read(text, origin, line)?,
                Some((line, text)) => break (line, CsvHeader::parse(text, origin, line)?),
            }
        };
        let form = header.form;
        let gyro_unit = options.gyro_units.unwrap_or(GyroUnit::si(form));
        let accel_unit = options.accel_units.unwrap_or(AccelUnit::si(form));
        for (kind, unit, unit_form) in [("gyro", gyro_unit.to_string(), gyro_unit.form()), ("accel", accel_unit.to_string(), accel_unit.form())] {
            if unit_form != form {
                return Err(RecordingError::Header {
                    origin: origin.to_string(),
                    line: header_line,
                    reason: format!("{kind} units `{unit}` are for the {unit_form} form, but the header is the {form} form"),
                });
            }
        }
        let builder = SampleBuilder {
            origin: origin.to_string(),
            options: *options,
            form,
            gyro_unit,
            accel_unit,
            timestamps: TimestampCheck::for_options(options, "given sample rate"),
            lines: Vec::with_capacity(NOMINAL_DT_STEPS + 1),
            first_row: None,
            previous_time_s: None,
            step_s: clock.map(|c| c.step_s),
            emitted: 0,
        };
        let source = format!("{origin} (CSV, {form} form; gyro {gyro_unit}, accel {accel_unit}; axes {})", options.axes);
        let metadata = RecordingMetadata {
            sample_rate_hz: clock.map_or(f64::NAN, |c| c.sample_rate_hz),
            latitude_deg: options.latitude_deg.or(site.latitude_deg),
            height_m: options.height_m.or(site.height_m),
            gravity_m_s2: options.gravity_m_s2.or(site.gravity_m_s2),
            axes: SINSCAL_BODY_AXES.to_string(),
            source,
        };
        Ok(CsvReader { lines, header, header_line, builder, metadata, clock, done: false })
    }

    /// Read every row (each sample to `keep`, its interval not yet known) and fit the
    /// clock; the first error in file order.
    fn check_pass(&mut self, mut keep: impl FnMut(ImuSample)) -> Result<ClockFit, RecordingError> {
        loop {
            let row = match self.lines.next_line() {
                Ok(None) => break,
                Ok(Some((_, text))) if is_skippable(text) => continue,
                Ok(Some((line, text))) => self.header.parse_row(text, &self.builder.origin, line),
                Err(error) => Err(error),
            };
            match row {
                Ok(row) => keep(self.builder.push(row)?),
                Err(error) => return Err(self.builder.earlier_error(error)),
            }
        }
        if self.builder.emitted == 0 {
            return Err(RecordingError::Empty { origin: self.builder.origin.clone(), reason: format!("no data rows after the header on line {}", self.header_line) });
        }
        let clock = self.builder.finish()?;
        self.metadata.sample_rate_hz = clock.sample_rate_hz;
        self.clock = Some(clock);
        Ok(clock)
    }

    /// What the recording says about itself.
    pub fn metadata(&self) -> &RecordingMetadata {
        &self.metadata
    }

    /// The clock fitted over all the time stamps.
    pub fn clock(&self) -> Option<ClockFit> {
        self.clock
    }

    /// The sample of the next data row; `None` at the end of the file.
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        loop {
            match self.lines.next_line()? {
                None => return Ok(None),
                Some((_, text)) if is_skippable(text) => continue,
                Some((line, text)) => {
                    let row = self.header.parse_row(text, &self.builder.origin, line)?;
                    return self.builder.push(row).map(Some);
                }
            }
        }
    }
}

impl<R: BufRead> SampleStream for CsvReader<R> {
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        CsvReader::next_sample(self)
    }

    fn done(&mut self) -> &mut bool {
        &mut self.done
    }
}

impl<R: BufRead> Iterator for CsvReader<R> {
    type Item = Result<ImuSample, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        next_item(self)
    }
}

/// The site a CSV's `# latitude_deg: <deg>` / `# height_m: <m>` / `# gravity_m_s2: <m/s^2>`
/// comments before the header state (as [`write_csv`] writes them; `not given` is none).
#[derive(Default)]
struct CommentSite {
    latitude_deg: Option<f64>,
    height_m: Option<f64>,
    /// `# gravity_m_s2: <m/s^2>` ([`CSV_GRAVITY_COMMENT`]).
    gravity_m_s2: Option<f64>,
}

impl CommentSite {
    fn read(&mut self, text: &str, origin: &str, line: u64) -> Result<(), RecordingError> {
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

// ---------------------------------------------------------------------------------------
// CSV writing
// ---------------------------------------------------------------------------------------

/// One line of free text for a `#` comment: line breaks and other controls become spaces.
fn comment_text(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { ' ' } else { c }).collect()
}

/// Write a recording as CSV in the given form (SI units, the recording's axes), whole or not
/// at all ([`OutputFile`]).
pub fn write_csv(path: &Path, recording: &Recording, form: CsvForm) -> Result<(), RecordingError> {
    let origin = path.display().to_string();
    recording.validate(&origin)?; // before creating the file, so a bad recording leaves none
    let write_error = |source| RecordingError::Write { origin: origin.clone(), cause: source };
    let mut file = OutputFile::create(path).map_err(write_error)?;
    write_csv_to(&mut file, &origin, recording, form)?;
    file.commit().map_err(write_error)
}

/// Write a recording as CSV to any writer; `origin` names it in errors. Informative `#`
/// comments (source, rate, site, axes, units) precede the header; readers ignore them.
pub fn write_csv_to(writer: impl Write, origin: &str, recording: &Recording, form: CsvForm) -> Result<(), RecordingError> {
    recording.validate(origin)?;
    let mut w = writer;
    let write_error = |source| RecordingError::Write { origin: origin.to_string(), cause: source };
    let m = &recording.metadata;
    let optional = |v: Option<f64>| v.map_or(NOT_GIVEN.to_string(), |v| v.to_string());
    let units = match form {
        CsvForm::Rates => "time s; gyro rad/s; accel m/s^2 (means over the interval ending at time_s)",
        CsvForm::Increments => "time s; dtheta rad; dvel m/s (increments over the interval ending at time_s)",
    };
    let comments = format!(
        "# sinscal IMU recording, CSV {form} form: one row per sample; time_s is the END of the sample interval\n\
         # source: {}\n# sample_rate_hz: {}\n# latitude_deg: {}\n# height_m: {}\n# {CSV_GRAVITY_COMMENT} {}\n# axes: {}\n# units: {units}\n",
        comment_text(&m.source),
        m.sample_rate_hz,
        optional(m.latitude_deg),
        optional(m.height_m),
        optional(m.gravity_m_s2),
        comment_text(&m.axes),
    );
    w.write_all(comments.as_bytes()).map_err(write_error)?;
    writeln!(w, "{}", form.columns().join(",")).map_err(write_error)?;
    for s in &recording.samples {
        let (g, a) = match form {
            CsvForm::Rates => (s.dtheta_rad.map(|v| v / s.dt_s), s.dvel_m_per_s.map(|v| v / s.dt_s)),
            CsvForm::Increments => (s.dtheta_rad, s.dvel_m_per_s),
        };
        // `{}` / `{:e}` print the shortest text that parses back to the same f64.
        writeln!(w, "{},{:e},{:e},{:e},{:e},{:e},{:e}", s.time_s, g[0], g[1], g[2], a[0], a[1], a[2]).map_err(write_error)?;
    }
    w.flush().map_err(write_error)
}
