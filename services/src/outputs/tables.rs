//! What the commands share for their output: files checked before a run, the hlog, the tables.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};

use sinscal::calibration::passes::CONVERGED_FRACTION_OF_SIGMA;
use sinscal::calibration::plan::UNOBSERVABLE_RATIO;
use sinscal::output_file::OutputFile;
use sinscal::report::{CalibrationResult, LatencySummary};
use sinscal_pipeline::latency::LatencyReport;

/// Fails at once, naming the option and the path, when `path` could not be written at the
/// end of the run: makes (and drops) the temporary file its [`OutputFile`] would write, so
/// the target itself is never touched before the run has its result.
pub fn check_writable(option: &str, path: Option<&Path>) -> Result<()> {
    let Some(path) = path else { return Ok(()) };
    if path.is_dir() {
        anyhow::bail!("{option} {}: is a directory", path.display());
    }
    OutputFile::create(path).map(drop).with_context(|| format!("{option} {}: cannot write there", path.display()))
}

/// [`check_writable`] for an output directory (`--plots`): fails at once, naming the option
/// and the directory, when no file could be written in it at the end of the run. Creates
/// the directory, as the run would, and makes (and drops) a temporary file in it.
pub fn check_writable_dir(option: &str, dir: Option<&Path>) -> Result<()> {
    let Some(dir) = dir else { return Ok(()) };
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("{option} {}: is not a directory", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("{option} {}: cannot create the directory", dir.display()))?;
    OutputFile::create(&dir.join("write-check")).map(drop).with_context(|| format!("{option} {}: cannot write there", dir.display()))
}

/// The `--json` value that means standard output.
pub const STDOUT_PATH: &str = "-";

/// True when an output option names standard output (`-`).
pub fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == STDOUT_PATH
}

/// Standard output was closed by its reader (`EPIPE`, as under `| head`).
#[derive(Debug)]
pub struct StdoutClosed;

impl std::fmt::Display for StdoutClosed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("standard output was closed before all was written (broken pipe)")
    }
}

impl std::error::Error for StdoutClosed {}

/// Exit code after [`StdoutClosed`]: 128 + SIGPIPE, what a shell reports for a program the
/// closed pipe ended, so `cmd | head` scripts see the same as with any Unix tool.
pub const STDOUT_CLOSED_EXIT_CODE: u8 = 128 + 13;

/// Writes `text` to standard output; a closed pipe is [`StdoutClosed`], any other failure (a
/// full disk under `> file`) an error saying so: never the panic of `println!`.
pub fn print_stdout(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(error) if error.kind() == std::io::ErrorKind::BrokenPipe => Err(StdoutClosed.into()),
        Err(error) => Err(anyhow::Error::new(error).context("cannot write to standard output")),
    }
}

/// The latency table, in us, with each hop's p99 against the baseline hop's (the one table
/// printer, [`LatencyReport::to_table`]).
pub fn latency_text(series: &BTreeMap<String, LatencySummary>, baseline: Option<&LatencySummary>) -> String {
    format!("\nlatency\n{}", LatencyReport(series.clone()).to_table(baseline))
}

/// Correlations listed under the table.
pub const STRONG_CORRELATION: f64 = 0.9;

/// The gravity line of a result: for a recording what the gravity used costs the
/// accelerometer scale factors (said here and in the report, once), for a simulation only the
/// gravity (its data were made with it, so no anomaly is in them).
pub fn gravity_text(result: &CalibrationResult) -> Option<String> {
    let from_recording = result.provenance.as_ref().is_some_and(|p| p.input.kind == "recording");
    result.gravity.map(|gravity| if from_recording { gravity.describe() } else { gravity.summary() })
}

/// The result as the table and lines `calibrate` prints.
pub fn result_text(result: &CalibrationResult) -> String {
    use std::fmt::Write;
    let mut text = String::new();
    // Writing to a String cannot fail: the results of writeln! are dropped.
    let _ = writeln!(text, "{}", result.table());
    if let Some(worst) = result.worst_relative_error_percent() {
        let _ = writeln!(text, "worst relative error: {worst:.3e} %");
    }
    if let (Some((nees, dof)), Some(worst_sigma)) = (result.nees_observable(), result.worst_normalized_error()) {
        let over = if dof == 24 { "24".to_string() } else { format!("the {dof} observable") };
        let _ = writeln!(text, "e^T P^-1 e over {over} (full covariance; chi-square({dof}) if the sigma is honest): {nees:.2}; worst |error/sigma|: {worst_sigma:.2}");
    }
    if !result.convergence.is_empty() {
        let passes: Vec<String> = result.convergence.iter().map(|c| format!("{:.3e} ({})", c.change_sigma, c.parameter)).collect();
        let _ = writeln!(text, "largest change per pass, in 1-sigma (converged below {CONVERGED_FRACTION_OF_SIGMA}): {}", passes.join(", "));
    }
    let correlations = result.strong_correlations(STRONG_CORRELATION);
    if !correlations.is_empty() {
        let listed: Vec<String> = correlations.iter().map(|(a, b, rho)| format!("{a}/{b} {rho:+.2}")).collect();
        let _ = writeln!(text, "correlations beyond {STRONG_CORRELATION}: {}", listed.join(", "));
    }
    if !result.unobservable.is_empty() {
        let _ = writeln!(text, "NOT CALIBRATED (sigma above {UNOBSERVABLE_RATIO} of its prior: the data do not determine it): {}", result.unobservable.join(", "));
    }
    if !result.latency_ns.is_empty() {
        text.push_str(&latency_text(&result.latency_ns, None));
    }
    if let Some(late) = result.late_samples {
        let _ = writeln!(text, "late samples: {late} ({})", crate::service::live_publisher::LATE_SAMPLE_DEFINITION);
    }
    if let Some(online) = &result.online {
        let _ = writeln!(
            text,
            "online: the result came {:.2} s after the last live sample, {:.2} s of it the later passes from the buffer",
            online.last_sample_to_result_s, online.later_passes_s
        );
    }
    if let Some(gravity) = gravity_text(result) {
        let _ = writeln!(text, "\n{gravity}");
    }
    let _ = writeln!(
        text,
        "\n{} samples x {} passes ({:.0} s of data each) in {:.2} s wall, transport {}",
        result.samples,
        result.passes.len(),
        result.data_seconds,
        result.wall_seconds,
        result.transport
    );
    text
}

/// Writes a result: the JSON to `json` (whole or not at all; `-` is standard output, which
/// then holds the JSON alone and the table goes to stderr) before the table to standard
/// output, so a table that cannot be printed (a closed pipe, a full disk) does not cost the
/// result.
pub fn write_result(result: &CalibrationResult, table: &str, json: Option<&Path>) -> Result<()> {
    match json {
        Some(path) if is_stdout(path) => {
            crate::options::config_file::say_line(table.trim_end());
            print_stdout(&format!("{}\n", result.to_json()?))
        }
        Some(path) => {
            sinscal::output_file::write_output(path, result.to_json()?).with_context(|| format!("cannot write {}", path.display()))?;
            print_stdout(table)
        }
        None => print_stdout(table),
    }
}

/// The adequacy checks (docs/src/adequacy.md): each with its value and bound, and the model
/// widening when one was made; empty when the result has none.
pub fn adequacy_text(result: &CalibrationResult) -> String {
    use std::fmt::Write;
    let mut text = String::new();
    let Some(adequacy) = &result.adequacy else { return text };
    // Writing to a String cannot fail: the results of writeln! are dropped.
    let _ = writeln!(text, "\nadequacy checks (99.9 % bounds): {}", if adequacy.pass { "pass" } else { "FAIL" });
    for check in &adequacy.checks {
        let verdict = match (check.evaluated, check.judged, check.pass) {
            (false, _, _) => "not evaluated",
            (true, false, _) => "reported",
            (true, true, true) => "pass",
            (true, true, false) => "FAIL",
        };
        let _ = writeln!(text, "  {:<28} {:>12.4} bound {:>10.4}  {verdict}", check.name, check.value, check.bound);
    }
    if let Some(w) = &adequacy.widened {
        let _ = writeln!(
            text,
            "  the model was widened: Gauss-Markov bias states tuned from the data ({:.4} deg/h, {:.3} ug, correlation {:.0} s), because {} failed",
            w.gyro_bias_instability_deg_per_h,
            w.accel_bias_instability_ug,
            w.bias_correlation_s,
            w.because.join(", ")
        );
    }
    text
}
