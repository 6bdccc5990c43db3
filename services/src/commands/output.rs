//! What the commands share for their output: files checked before a run, the hlog, the tables.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};

use sinscal::calibration::CONVERGED_FRACTION_OF_SIGMA;
use sinscal::plan::UNOBSERVABLE_RATIO;
use sinscal::report::{CalibrationResult, LatencySummary};
use sinscal_pipeline::latency::LatencyReport;

/// Fails at once, naming the option and the path, when `path` could not be written at the
/// end of the run: opens it for writing (no truncation), and removes it again if that
/// created it, so a run that fails later leaves no file behind.
pub fn check_writable(option: &str, path: Option<&Path>) -> Result<()> {
    let Some(path) = path else { return Ok(()) };
    let existed = path.exists();
    std::fs::OpenOptions::new().write(true).create(true).truncate(false).open(path).with_context(|| format!("{option} {}: cannot write there", path.display()))?;
    if !existed {
        std::fs::remove_file(path).with_context(|| format!("{option} {}: cannot remove the test file", path.display()))?;
    }
    Ok(())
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

/// The adequacy checks (docs/src/adequacy.md): each with its value and bound, and the model
/// widening when one was made.
pub fn print_adequacy(result: &CalibrationResult) {
    let Some(adequacy) = &result.adequacy else { return };
    println!();
    println!("adequacy checks (99.9 % bounds): {}", if adequacy.pass { "pass" } else { "FAIL" });
    for check in &adequacy.checks {
        let verdict = match (check.evaluated, check.judged, check.pass) {
            (false, _, _) => "not evaluated",
            (true, false, _) => "reported",
            (true, true, true) => "pass",
            (true, true, false) => "FAIL",
        };
        println!("  {:<28} {:>12.4} bound {:>10.4}  {verdict}", check.name, check.value, check.bound);
    }
    if let Some(w) = &adequacy.widened {
        println!(
            "  the model was widened: Gauss-Markov bias states tuned from the data ({:.4} deg/h, {:.3} ug, correlation {:.0} s), because {} failed",
            w.gyro_bias_instability_deg_per_h,
            w.accel_bias_instability_ug,
            w.bias_correlation_s,
            w.because.join(", ")
        );
    }
}
