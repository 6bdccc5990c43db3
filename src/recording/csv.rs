//! Reading the CSV exchange format (docs/src/formats.md, the CSV format): the rows (parsed by the `csv` crate), their
//! checks and the streaming reader; plain or gzip-compressed input.

use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read};
use std::path::Path;

use ::csv::ByteRecord;

use crate::stages::messages::ImuSample;

use super::*;

/// Rows that carry no data: blank (spaces only) and `#` comments with leading spaces (the
/// `csv` crate skips empty lines and comments that start their line).
fn is_skippable_record(record: &ByteRecord) -> bool {
    match record.get(0).map(<[u8]>::trim_ascii) {
        Some(first) if first.starts_with(b"#") => true,
        Some(first) => record.len() == 1 && first.is_empty(),
        None => true,
    }
}

/// What passes from the input to the CSV parser: whether the input has ended and its last
/// byte (a row cut short has no line ending), and the length of the line being read, so a
/// file without line breaks is refused at [`MAX_LINE_BYTES`] rather than taken in whole.
struct ByteWatch<R> {
    inner: R,
    last_byte: Option<u8>,
    at_end: bool,
    line_bytes: usize,
}

/// The error [`ByteWatch`] raises on a line longer than [`MAX_LINE_BYTES`].
#[derive(Debug)]
struct LineTooLong;

impl fmt::Display for LineTooLong {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a line longer than {MAX_LINE_BYTES} bytes")
    }
}

impl std::error::Error for LineTooLong {}

impl<R: Read> Read for ByteWatch<R> {
    fn read(&mut self, buffer: &mut [u8]) -> io::Result<usize> {
        // Chunks of at most the line limit: a longer line then spans two or more of them.
        let limit = buffer.len().min(MAX_LINE_BYTES);
        let read = self.inner.read(&mut buffer[..limit])?;
        let chunk = &buffer[..read];
        let Some(&last) = chunk.last() else {
            self.at_end = true;
            return Ok(0);
        };
        self.last_byte = Some(last);
        let first_line_end = chunk.iter().position(|&b| b == b'\n');
        let too_long = match first_line_end {
            Some(first) => {
                let longest = self.line_bytes + first;
                self.line_bytes = chunk.len() - 1 - chunk.iter().rposition(|&b| b == b'\n').unwrap_or(first);
                longest
            }
            None => {
                self.line_bytes += chunk.len();
                self.line_bytes
            }
        } > MAX_LINE_BYTES;
        if too_long {
            return Err(io::Error::other(LineTooLong));
        }
        Ok(read)
    }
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
        let gyro = self.gyro_unit.to_si_axes(row.gyro).map(|v| v * per);
        let accel = self.accel_unit.to_si_axes(row.accel).map(|v| v * per);
        let seq = self.emitted;
        self.emitted += 1;
        Ok(ImuSample {
            seq,
            time_s: row.time_s,
            dt_s: dt,
            dtheta_rad: self.options.axes.apply(gyro),
            dvel_m_per_s: self.options.axes.apply(accel),
            temperature_c: row.temperature_c,
        })
    }

    /// The checking pass: the row's time stamp against the clock so far, and its ranges.
    fn check_row(&mut self, row: &RawRow) -> Result<(), RecordingError> {
        if self.lines.len() <= NOMINAL_DT_STEPS {
            self.lines.push(row.line);
        }
        if let Err(issue) = self.timestamps.push(row.time_s) {
            return Err(self.time_error(issue, row.line));
        }
        // NaN only without the column; a read value is finite (the parser's check).
        if !row.temperature_c.is_nan() && !temperature_in_range(row.temperature_c) {
            return Err(RecordingError::OutOfRange {
                origin: self.origin.to_string(),
                line: row.line,
                column: TEMPERATURE_COLUMN.to_string(),
                value: number(row.temperature_c),
                reason: TEMPERATURE_RANGE_REASON.to_string(),
            });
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
        let (rates, forces) = (self.gyro_unit.to_si_axes(row.gyro), self.accel_unit.to_si_axes(row.accel));
        for axis in 0..3 {
            let rate = rates[axis] / dt_s;
            let force = forces[axis] / dt_s;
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

/// Read a CSV recording (docs/src/formats.md, the CSV format) from a file (gzip-compressed if it opens with the
/// gzip magic bytes). See the module doc for the format.
pub fn read_csv(path: &Path, options: &ReadOptions) -> Result<Recording, RecordingError> {
    read_csv_from(open_input(path)?, &path.display().to_string(), options)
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

/// A CSV recording read row by row (the `csv` crate parses the rows): an iterator over its
/// samples that holds one row at a time, so a pass over a file of any length runs in
/// constant memory. Every interval is the step of the clock fitted over all the time stamps,
/// so [`CsvReader::open`] first reads the whole input once (every row checked, the clock
/// fitted in bounded memory by a [`TimestampCheck`]) and then opens it again; the same checks
/// and errors as [`read_csv_from`], which collects it. [`CsvReader::with_clock`] starts a
/// later pass over the same input without checking it again. After an error it ends.
pub struct CsvReader<R> {
    rows: ::csv::Reader<ByteWatch<R>>,
    record: ByteRecord,
    header: CsvHeader,
    header_line: u64,
    /// Seconds per unit of the time column; `None`: no time column, the row's index on the
    /// stated rate gives its time.
    time_to_s: Option<f64>,
    /// Data rows read so far.
    rows_read: u64,
    builder: SampleBuilder,
    metadata: RecordingMetadata,
    clock: Option<ClockFit>,
    done: bool,
}

impl<R: BufRead> CsvReader<R> {
    /// Check the whole input from `open` and fit its clock (one pass over the rows, bounded
    /// memory), then open it again for the samples: the metadata (the clock's rate) are then known.
    pub fn open(mut open: impl FnMut() -> Result<R, RecordingError>, origin: &str, options: &ReadOptions) -> Result<Self, RecordingError> {
        let clock = CsvReader::start(open()?, origin, options, None)?.check_pass(|_| ())?;
        CsvReader::with_clock(open()?, origin, options, clock)
    }

    /// A pass over a CSV whose clock an earlier pass over the same file fitted (and whose
    /// rows it checked): each sample is built as its row is read.
    pub fn with_clock(reader: R, origin: &str, options: &ReadOptions, clock: ClockFit) -> Result<Self, RecordingError> {
        CsvReader::start(reader, origin, options, Some(clock))
    }

    /// Read the comments and the header, up to the first data row.
    fn start(reader: R, origin: &str, options: &ReadOptions, clock: Option<ClockFit>) -> Result<Self, RecordingError> {
        options.validate()?;
        let mut lines = LineReader { reader, origin: origin.to_string(), buffer: Vec::with_capacity(256), line: 0, terminated: true };
        let mut site = CommentSite::default();
        let mut logger = LoggerPreamble::default();
        let (header_line, header) = loop {
            match lines.next_line()? {
                None => return Err(RecordingError::Empty { origin: origin.to_string(), reason: "no header line".into() }),
                Some((line, text)) if is_skippable(text) => site.read(text, origin, line)?,
                Some((line, text)) if logger.read(text, origin, line)? => {}
                Some((line, text)) => break (line, CsvHeader::parse(text, origin, line)?),
            }
        };
        let options = &logger_options(options, &logger, origin, header_line)?;
        if header.time_unit.is_none() && options.sample_rate_hz.is_none() {
            let reason = "no time column (time_s, time_ms, time_us or time_ns): a file without one needs its sample rate stated (--rate-hz)".to_string();
            return Err(RecordingError::Header { origin: origin.to_string(), line: header_line, reason });
        }
        let time_unit = options.time_units.or(header.time_unit);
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
        let time = time_unit.map_or_else(|| format!("no time column, {} Hz stated", number(options.sample_rate_hz.unwrap_or(f64::NAN))), |unit| format!("time {unit}"));
        let temperature = if header.has_temperature { format!("; {TEMPERATURE_COLUMN} deg C") } else { String::new() };
        let source = format!("{origin} (CSV, {form} form; {time}; gyro {gyro_unit}, accel {accel_unit}{temperature}; axes {})", options.axes);
        let metadata = RecordingMetadata {
            sample_rate_hz: clock.map_or(f64::NAN, |c| c.sample_rate_hz),
            latitude_deg: options.latitude_deg.or(site.latitude_deg),
            height_m: options.height_m.or(site.height_m),
            gravity_m_s2: options.gravity_m_s2.or(site.gravity_m_s2),
            axes: SINSCAL_BODY_AXES.to_string(),
            source,
            has_temperature: header.has_temperature,
        };
        let watch = ByteWatch { inner: lines.reader, last_byte: None, at_end: false, line_bytes: 0 };
        let rows = ::csv::ReaderBuilder::new().has_headers(false).flexible(true).quoting(false).comment(Some(b'#')).buffer_capacity(1 << 16).from_reader(watch);
        let time_to_s = time_unit.map(TimeUnit::to_s);
        Ok(CsvReader { rows, record: ByteRecord::new(), header, header_line, time_to_s, rows_read: 0, builder, metadata, clock, done: false })
    }

    /// The next data row; `None` at the end of the input.
    fn next_row(&mut self) -> Result<Option<RawRow>, RecordingError> {
        let origin = &self.builder.origin;
        loop {
            // The parser counts lines from 1 where it starts, the line after the header.
            let line = self.header_line + self.rows.position().line();
            let more = self.rows.read_byte_record(&mut self.record).map_err(|error| match error.into_kind() {
                ::csv::ErrorKind::Io(cause) if cause.get_ref().is_some_and(|e| e.is::<LineTooLong>()) => RecordingError::LineTooLong { origin: origin.clone(), line },
                ::csv::ErrorKind::Io(cause) => RecordingError::Io { origin: origin.clone(), line, cause },
                other => RecordingError::Io { origin: origin.clone(), line, cause: io::Error::other(format!("{other:?}")) },
            })?;
            if !more {
                return Ok(None);
            }
            if is_skippable_record(&self.record) {
                continue;
            }
            let line = self.header_line + self.record.position().map_or(line - self.header_line, ::csv::Position::line);
            let mut row = self.header.parse_row(&self.record, origin, line)?;
            self.rows_read += 1;
            row.time_s = match (self.time_to_s, self.builder.options.sample_rate_hz) {
                (Some(to_s), _) => row.time_s * to_s,
                (None, Some(rate_hz)) => self.rows_read as f64 / rate_hz,
                (None, None) => unreachable!("start() refuses a file without a time column or a rate"),
            };
            // The parser gives back a row before the end of the input only once its line
            // ending is read: a row returned at the end has none, and a cut file ends so.
            let watch = self.rows.get_ref();
            if watch.at_end && !matches!(watch.last_byte, Some(b'\n' | b'\r')) {
                return Err(RecordingError::UnterminatedRow { origin: origin.clone(), line });
            }
            return Ok(Some(row));
        }
    }

    /// Read every row (each sample to `keep`, its interval not yet known) and fit the
    /// clock; the first error in file order.
    fn check_pass(&mut self, mut keep: impl FnMut(ImuSample)) -> Result<ClockFit, RecordingError> {
        loop {
            match self.next_row() {
                Ok(None) => break,
                Ok(Some(row)) => keep(self.builder.push(row)?),
                Err(error) => return Err(self.builder.earlier_error(error)),
            }
        }
        if self.builder.emitted == 0 {
            return Err(RecordingError::Empty { origin: self.builder.origin.clone(), reason: format!("no data rows after the header on line {}", self.header_line) });
        }
        let clock = self.builder.finish()?;
        if self.builder.options.time_units.is_none() && self.header.time_unit == Some(TimeUnit::S) && clock.sample_rate_hz < MIN_SECONDS_RATE_HZ {
            return Err(self.slow_clock(&clock));
        }
        self.metadata.sample_rate_hz = clock.sample_rate_hz;
        self.clock = Some(clock);
        Ok(clock)
    }

    /// The error of `time_s` stamps that step too slowly for an IMU: the unit they look like.
    fn slow_clock(&self, clock: &ClockFit) -> RecordingError {
        let rate = clock.sample_rate_hz;
        let looks = TimeUnit::ALL[1..].iter().find(|unit| (MIN_SECONDS_RATE_HZ..=MAX_SAMPLE_RATE_HZ).contains(&(rate / unit.to_s())));
        let advice = match looks {
            Some(unit) => format!(
                "they look like {} ({} Hz): name the column `{}` or give --time-units {unit}",
                match unit {
                    TimeUnit::Ms => "milliseconds",
                    TimeUnit::Us => "microseconds",
                    _ => "nanoseconds",
                },
                number(rate / unit.to_s()),
                unit.column()
            ),
            None => "name the column's unit (time_ms, time_us, time_ns) or give --time-units".to_string(),
        };
        let reason = format!(
            "column `time_s`: the time stamps step by {} ({} Hz if they are seconds, below the {MIN_SECONDS_RATE_HZ} Hz of any IMU); {advice} (--time-units s keeps seconds)",
            number(clock.step_s),
            number(rate)
        );
        RecordingError::Header { origin: self.builder.origin.clone(), line: self.header_line, reason }
    }

    /// What the recording says about itself.
    pub fn metadata(&self) -> &RecordingMetadata {
        &self.metadata
    }

    /// The clock fitted over all the time stamps.
    pub fn clock(&self) -> Option<ClockFit> {
        self.clock
    }
}

impl<R: BufRead> SampleStream for CsvReader<R> {
    fn next_sample(&mut self) -> Result<Option<ImuSample>, RecordingError> {
        match self.next_row()? {
            None => Ok(None),
            Some(row) => self.builder.push(row).map(Some),
        }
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

/// Slowest clock of `time_s` stamps taken as seconds without `--time-units s`, Hz: slower
/// stamps are almost surely in a smaller unit.
pub const MIN_SECONDS_RATE_HZ: f64 = 1.0;

/// The options with what a logger's own lines state: the MPU6050 logger's `Fs` rate (a
/// given rate must agree), and its raw counts, which need a stated offset and scale.
fn logger_options(options: &ReadOptions, logger: &LoggerPreamble, origin: &str, header_line: u64) -> Result<ReadOptions, RecordingError> {
    let mut options = *options;
    if !logger.mpu6050 {
        return Ok(options);
    }
    if let Some(rate) = logger.sample_rate_hz {
        match options.sample_rate_hz {
            Some(given) if (given - rate).abs() > RATE_SNAP_TOLERANCE * rate => {
                return Err(option_error("sample_rate_hz", &number(given), &format!("{origin} states Fs = {} Hz", number(rate))));
            }
            _ => options.sample_rate_hz = Some(rate),
        }
    }
    if !matches!(options.gyro_units, Some(GyroUnit::Counts(_))) || !matches!(options.accel_units, Some(AccelUnit::Counts(_))) {
        let reason = "the MPU6050 logger writes raw counts: give their offsets and scales, e.g. the datasheet's nominal ones at the default ranges \
                      --gyro-units counts:0:131:deg/s --accel-units counts:0:16384:g (offsets 0 leave the biases to the calibration)";
        return Err(RecordingError::Header { origin: origin.to_string(), line: header_line, reason: reason.to_string() });
    }
    Ok(options)
}

/// A recording's bytes: the file's, or, when it opens with the gzip magic bytes, the
/// decompressed stream (`flate2`).
pub fn open_input(path: &Path) -> Result<Box<dyn BufRead + Send>, RecordingError> {
    let open_error = |cause| RecordingError::Open { path: path.to_path_buf(), cause };
    let mut file = BufReader::with_capacity(1 << 16, File::open(path).map_err(open_error)?);
    let gzip = file.fill_buf().map_err(open_error)?.starts_with(&GZIP_MAGIC);
    Ok(if gzip { Box::new(BufReader::with_capacity(1 << 16, flate2::bufread::MultiGzDecoder::new(file))) } else { Box::new(file) })
}

/// The first two bytes of a gzip stream (RFC 1952).
pub const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];
