//! What the commands share for their output: files checked before a run, the hlog, the tables.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};

use sinscal::calibration::CONVERGED_FRACTION_OF_SIGMA;
use sinscal::output_file::OutputFile;
use sinscal::plan::UNOBSERVABLE_RATIO;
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

/// The latency table, in us, with each hop's p99 against the baseline hop's (the one table
/// printer, [`LatencyReport::to_table`]).
pub fn print_latency(series: &BTreeMap<String, LatencySummary>, baseline: Option<&LatencySummary>) {
    print!("\nlatency\n{}", LatencyReport(series.clone()).to_table(baseline));
}

/// Correlations listed under the table.
pub const STRONG_CORRELATION: f64 = 0.9;

pub fn print_result(result: &CalibrationResult) {
    println!("{}", result.table());
    if let Some(worst) = result.worst_relative_error_percent() {
        println!("worst relative error: {worst:.3e} %");
    }
    if let (Some((nees, dof)), Some(worst_sigma)) = (result.nees_observable(), result.worst_normalized_error()) {
        let over = if dof == 24 { "24".to_string() } else { format!("the {dof} observable") };
        println!("e^T P^-1 e over {over} (full covariance; chi-square({dof}) if the sigma is honest): {nees:.2}; worst |error/sigma|: {worst_sigma:.2}");
    }
    if !result.convergence.is_empty() {
        let passes: Vec<String> = result.convergence.iter().map(|c| format!("{:.3e} ({})", c.change_sigma, c.parameter)).collect();
        println!("largest change per pass, in 1-sigma (converged below {CONVERGED_FRACTION_OF_SIGMA}): {}", passes.join(", "));
    }
    let correlations = result.strong_correlations(STRONG_CORRELATION);
    if !correlations.is_empty() {
        let listed: Vec<String> = correlations.iter().map(|(a, b, rho)| format!("{a}/{b} {rho:+.2}")).collect();
        println!("correlations beyond {STRONG_CORRELATION}: {}", listed.join(", "));
    }
    if !result.unobservable.is_empty() {
        println!("NOT CALIBRATED (sigma above {UNOBSERVABLE_RATIO} of its prior: the data do not determine it): {}", result.unobservable.join(", "));
    }
    if !result.latency_ns.is_empty() {
        print_latency(&result.latency_ns, None);
    }
    if let Some(late) = result.late_samples {
        println!("samples later than one sample period end to end: {late}");
    }
    if let Some(online) = &result.online {
        println!(
            "online: the result came {:.2} s after the last live sample, {:.2} s of it the later passes from the buffer",
            online.last_sample_to_result_s, online.later_passes_s
        );
    }
    if let Some(gravity) = &result.gravity {
        println!("\n{}", gravity.describe());
    }
    println!(
        "\n{} samples x {} passes ({:.0} s of data each) in {:.2} s wall, transport {}",
        result.samples,
        result.passes.len(),
        result.data_seconds,
        result.wall_seconds,
        result.transport
    );
}
