//! Progress of a long job on stderr: one indicatif bar per pass, labelled by pass, with the
//! rate and the time remaining, on a terminal; plain lines every [`LINE_EVERY_PERCENT`] %
//! when stderr is not one; nothing with `-q`. Lines from elsewhere (the services' stderr)
//! go through [`Printer`], which suspends the bars while it writes whole lines.

use std::io::{IsTerminal, Write};
use std::time::Instant;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};

use sinscal::calibration::passes::Passes;

use sinscal_pipeline::protocol::Progress;

/// How much a command says on stderr.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verbosity {
    /// Errors and the result only.
    Quiet,
    Normal,
    /// Also a line per pass and what each service says.
    Verbose,
}

impl Verbosity {
    /// From the `-q` and `-v` flags.
    pub fn from_flags(quiet: bool, verbose: bool) -> Self {
        match (quiet, verbose) {
            (true, _) => Verbosity::Quiet,
            (false, true) => Verbosity::Verbose,
            _ => Verbosity::Normal,
        }
    }
}

/// Plain progress lines (stderr not a terminal) come every this many percent of a pass.
pub const LINE_EVERY_PERCENT: u64 = 10;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Bars,
    Lines,
    Off,
}

/// Writes whole lines to stderr without tearing the bars (cheap to clone, `Send`).
#[derive(Clone)]
pub struct Printer {
    multi: Option<MultiProgress>,
}

impl Printer {
    /// Writes `line` and its newline in one write (so lines of several writers never mix),
    /// the bars hidden meanwhile.
    pub fn line(&self, line: &str) {
        let write = || {
            let _ = std::io::stderr().lock().write_all(format!("{line}\n").as_bytes());
        };
        match &self.multi {
            Some(multi) => multi.suspend(write),
            None => write(),
        }
    }
}

/// The bars (or lines) of a job of `passes` passes of `samples_per_pass` samples each.
pub struct PassBars {
    mode: Mode,
    verbosity: Verbosity,
    multi: MultiProgress,
    passes: Passes,
    /// Stream pass 0 is the gyro-bias pre-calibration (the filter passes count from 1).
    precalibrates: bool,
    samples_per_pass: u64,
    /// The pass shown now, its bar, when it started and the next percentage to print a line at.
    current: Option<(u32, ProgressBar, Instant, u64)>,
    /// The bars of the passes done, kept alive: a dropped bar is no longer redrawn after a
    /// [`Printer`] line, and would vanish.
    finished: Vec<ProgressBar>,
    /// When the last pass ended (or the job started): when the next pass began, whenever
    /// its first report comes.
    since: Instant,
    /// The name of a one-pass job's only pass (`navigating`), in place of `pass 1/1`.
    job_label: Option<&'static str>,
}

impl PassBars {
    /// Bars on a terminal, lines otherwise, nothing when quiet.
    pub fn new(verbosity: Verbosity, passes: Passes, samples_per_pass: u64) -> Self {
        let mode = match verbosity {
            Verbosity::Quiet => Mode::Off,
            _ if std::io::stderr().is_terminal() => Mode::Bars,
            _ => Mode::Lines,
        };
        PassBars {
            mode,
            verbosity,
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
            passes,
            precalibrates: false,
            samples_per_pass: samples_per_pass.max(1),
            current: None,
            finished: Vec::new(),
            since: Instant::now(),
            job_label: None,
        }
    }

    /// The printer for other lines.
    pub fn printer(&self) -> Printer {
        Printer { multi: (self.mode == Mode::Bars).then(|| self.multi.clone()) }
    }

    /// The same bars, stream pass 0 being the gyro-bias pre-calibration when `precalibrates`.
    pub fn with_precalibration(self, precalibrates: bool) -> Self {
        PassBars { precalibrates, ..self }
    }

    /// The same bars, the one pass of a job that is not a calibration named `label`.
    pub fn with_label(self, label: &'static str) -> Self {
        PassBars { job_label: Some(label), ..self }
    }

    /// Most stream passes of the job (`--passes auto`: its cap), the pre-calibration included.
    pub fn passes(&self) -> u32 {
        self.passes.most() + u32::from(self.precalibrates)
    }

    /// The verbosity this was made with.
    pub fn verbosity(&self) -> Verbosity {
        self.verbosity
    }

    /// Prints `line` unless quiet.
    pub fn say(&self, line: &str) {
        if self.verbosity > Verbosity::Quiet {
            self.printer().line(line);
        }
    }

    /// The label of stream pass `pass`.
    fn label(&self, pass: u32) -> String {
        if let Some(label) = self.job_label {
            return label.to_string();
        }
        let Some(filter_pass) = pass.checked_sub(u32::from(self.precalibrates)) else { return "pass 0 (gyro-bias pre-calibration)".into() };
        match self.passes {
            Passes::Fixed(passes) => format!("pass {}/{passes}", filter_pass + 1),
            Passes::Auto => format!("pass {} (auto)", filter_pass + 1),
        }
    }

    /// Makes `pass` the current one, ending the one before.
    fn start(&mut self, pass: u32) {
        if self.current.as_ref().is_some_and(|(p, ..)| *p == pass) {
            return;
        }
        if let Some((previous, ..)) = self.current {
            self.pass_done(previous);
        }
        let bar = match self.mode {
            Mode::Bars => {
                let style = ProgressStyle::with_template("{prefix:>9} [{bar:36}] {percent:>3}% {human_pos}/{human_len} samples, {rate}, {elapsed} elapsed, {eta} left")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .with_key("rate", |state: &ProgressState, w: &mut dyn std::fmt::Write| {
                        let _ = write!(w, "{:.0} samples/s", state.per_sec());
                    })
                    .progress_chars("=> ");
                let bar = self.multi.add(ProgressBar::new(self.samples_per_pass).with_style(style).with_elapsed(self.since.elapsed()));
                bar.set_prefix(self.label(pass));
                bar
            }
            _ => ProgressBar::hidden(),
        };
        self.current = Some((pass, bar, self.since, LINE_EVERY_PERCENT));
    }

    /// Ends the current pass if any (at the end of a run).
    pub fn finish(&mut self) {
        if let Some((pass, ..)) = self.current {
            self.pass_done(pass);
        }
    }
}

/// `samples` per second, for the lines.
fn rate(samples: u64, started: Instant) -> f64 {
    samples as f64 / started.elapsed().as_secs_f64().max(1e-9)
}

impl Progress for PassBars {
    fn pass_progress(&mut self, pass: u32, done: u64) {
        self.start(pass);
        let label = self.label(pass);
        let (mode, total) = (self.mode, self.samples_per_pass);
        let Some((_, bar, started, next_percent)) = &mut self.current else { return };
        bar.set_position(done.min(total));
        let percent = done.min(total) * 100 / total;
        if mode == Mode::Lines && percent >= *next_percent && percent < 100 {
            let per_s = rate(done, *started);
            let left_s = (total - done.min(total)) as f64 / per_s.max(1e-9);
            Printer { multi: None }.line(&format!("sinscal: {label}: {percent:>3} % ({done} of {total} samples, {per_s:.0} samples/s, about {left_s:.0} s left)"));
            *next_percent = (percent / LINE_EVERY_PERCENT + 1) * LINE_EVERY_PERCENT;
        }
    }

    fn pass_done(&mut self, pass: u32) {
        if self.current.as_ref().is_none_or(|(p, ..)| *p != pass) {
            self.start(pass);
        }
        let label = self.label(pass);
        let Some((_, bar, started, _)) = self.current.take() else { return };
        self.since = Instant::now();
        let elapsed_s = started.elapsed().as_secs_f64();
        match self.mode {
            Mode::Bars => {
                bar.set_position(self.samples_per_pass);
                bar.finish();
                self.finished.push(bar);
            }
            Mode::Lines => Printer { multi: None }.line(&format!("sinscal: {label}: done in {elapsed_s:.1} s ({:.0} samples/s)", rate(self.samples_per_pass, started))),
            Mode::Off => {}
        }
    }
}

/// Progress of a job of `total` independent items (Monte Carlo runs), from any thread: one
/// bar on a terminal, plain lines every [`LINE_EVERY_PERCENT`] % otherwise, nothing with
/// `-q`; with `-v` also the line each item gives when it is done.
pub struct CountBar {
    mode: Mode,
    verbosity: Verbosity,
    bar: ProgressBar,
    total: u64,
    started: Instant,
    /// Items done, and the next percentage to print a line at.
    done: std::sync::Mutex<(u64, u64)>,
}

impl CountBar {
    /// Bars on a terminal, lines otherwise, nothing when quiet; `what` names the items.
    pub fn new(verbosity: Verbosity, total: u64, what: &str) -> Self {
        let mode = match verbosity {
            Verbosity::Quiet => Mode::Off,
            _ if std::io::stderr().is_terminal() => Mode::Bars,
            _ => Mode::Lines,
        };
        let bar = match mode {
            Mode::Bars => {
                let template = format!("[{{bar:36}}] {{pos}}/{{len}} {what}, {{elapsed}} elapsed, {{eta}} left");
                let style = ProgressStyle::with_template(&template).unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> ");
                ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr()).with_style(style)
            }
            _ => ProgressBar::hidden(),
        };
        CountBar { mode, verbosity, bar, total: total.max(1), started: Instant::now(), done: std::sync::Mutex::new((0, LINE_EVERY_PERCENT)) }
    }

    /// One item done; `line` is printed with `-v`.
    pub fn item_done(&self, line: &str) {
        if self.verbosity == Verbosity::Verbose {
            self.bar.suspend(|| Printer { multi: None }.line(line));
        }
        self.bar.inc(1);
        let Ok(mut done) = self.done.lock() else { return };
        done.0 += 1;
        let percent = done.0 * 100 / self.total;
        if self.mode == Mode::Lines && percent >= done.1 && done.0 < self.total {
            let elapsed_s = self.started.elapsed().as_secs_f64();
            let left_s = elapsed_s / done.0 as f64 * (self.total - done.0) as f64;
            Printer { multi: None }.line(&format!("sinscal: {percent:>3} % ({} of {}, {elapsed_s:.0} s, about {left_s:.0} s left)", done.0, self.total));
            done.1 = (percent / LINE_EVERY_PERCENT + 1) * LINE_EVERY_PERCENT;
        }
    }

    /// The bar cleared (a line saying the time taken off a terminal).
    pub fn finish(&self) {
        self.bar.finish_and_clear();
        if self.mode == Mode::Lines {
            Printer { multi: None }.line(&format!("sinscal: done in {:.1} s", self.started.elapsed().as_secs_f64()));
        }
    }
}
