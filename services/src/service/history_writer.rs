//! `calibrate --history FILE.csv`: the estimator stage writes every velocity update's row
//! itself, streamed (bounded memory), on every transport: in this process for in-process
//! and threads, in the estimator service (`--history`) over iceoryx2. Chosen over sending
//! the rows back on the wire: no new link, no rows to lose or decimate, and the supervisor
//! reads the file back for the plots.

use std::fs::File;
use std::io::{BufReader, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sinscal::calibration::history::{read_rows, HistoryRow, HistorySummary};
use sinscal::output_file::OutputFile;

use sinscal_pipeline::protocol::Progress;

/// Writes a history CSV, one line per row (every `every`-th row when decimated, for a
/// file only the plots read).
pub struct HistoryWriter {
    path: PathBuf,
    file: OutputFile,
    line: String,
    every: u64,
    seen: u64,
}

impl HistoryWriter {
    /// Creates `path` and writes the units comment and the header.
    pub fn create(path: &Path, every: u64) -> Result<Self> {
        let file = OutputFile::create(path).with_context(|| format!("--history {}: cannot create", path.display()))?;
        let mut writer = HistoryWriter { path: path.to_path_buf(), file, line: String::new(), every: every.max(1), seen: 0 };
        let head = format!("{}\n{}\n", HistoryRow::units_comment(), HistoryRow::header());
        writer.file.write_all(head.as_bytes()).with_context(|| writer.context())?;
        Ok(writer)
    }

    fn context(&self) -> String {
        format!("--history {}: cannot write", self.path.display())
    }

    /// Writes `row` (unless decimated away).
    pub fn write(&mut self, row: &HistoryRow) -> Result<()> {
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.every) {
            return Ok(());
        }
        self.line.clear();
        row.write_csv(&mut self.line);
        self.file.write_all(self.line.as_bytes()).with_context(|| format!("--history {}: cannot write", self.path.display()))
    }

    /// Puts the whole file in place ([`OutputFile::commit`]); a failure is an error, not a
    /// silently short history, and a run that fails before leaves the old file (or none).
    pub fn finish(self) -> Result<()> {
        let context = self.context();
        self.file.commit().with_context(|| context)
    }
}

/// A [`Progress`] that also writes the history.
pub struct WithHistory<'a> {
    pub inner: &'a mut dyn Progress,
    pub history: Option<HistoryWriter>,
}

impl Progress for WithHistory<'_> {
    fn pass_progress(&mut self, pass: u32, done: u64) {
        self.inner.pass_progress(pass, done);
    }
    fn pass_done(&mut self, pass: u32) {
        self.inner.pass_done(pass);
    }
    fn live(&mut self, view: &sinscal_pipeline::protocol::LiveView<'_>) {
        self.inner.live(view);
    }
    fn stamped(&mut self, stamps: &sinscal_pipeline::stamps::Stamps, late: bool) {
        self.inner.stamped(stamps, late);
    }
    fn wants_history(&self) -> bool {
        self.history.is_some()
    }
    fn history(&mut self, row: &HistoryRow) -> Result<(), sinscal_pipeline::protocol::BoxError> {
        match &mut self.history {
            Some(writer) => Ok(writer.write(row)?),
            None => Ok(()),
        }
    }
}

impl WithHistory<'_> {
    /// Flushes the history, if any.
    pub fn finish(self) -> Result<()> {
        self.history.map_or(Ok(()), HistoryWriter::finish)
    }
}

/// Reads a history file back into bounded memory, for the plots.
pub fn summarize(path: &Path) -> Result<HistorySummary> {
    let file = File::open(path).with_context(|| format!("cannot open the history {}", path.display()))?;
    let mut summary = HistorySummary::default();
    for row in read_rows(BufReader::new(file)) {
        summary.push(&row.with_context(|| format!("history {}", path.display()))?);
    }
    Ok(summary)
}
