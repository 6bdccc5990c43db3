//! `calibrate --report FILE.html`: one self-contained file (inline CSS and SVG, no script,
//! no network, no external reference): provenance, warnings, the result table with sigma,
//! and the plots. `navigate --report` writes the same kind of file for a navigation check.

use std::fmt::Write;
use std::path::Path;

use anyhow::{Context, Result};
use sinscal::calibration::plan::{is_unobservable, UNOBSERVABLE_RATIO};
use sinscal::model::errors::PARAMETER_NAMES;
use sinscal::navigation::validation::{NavigationCheck, NavigationSummary};
use sinscal::report::{relative_error_percent, CalibrationResult};

/// A result's provenance as (name, value) rows in words, each name after `prefix`
/// (`calibration ` where the report is of another run).
pub fn provenance_fields(p: &sinscal::report::Provenance, prefix: &str) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    let mut add = |field: &str, value: String| rows.push((format!("{prefix}{field}"), value));
    add("tool", format!("{} {}", p.tool, p.version));
    add("command", p.command.join(" "));
    add("input", format!("{} {}", p.input.kind, p.input.path));
    add("input SHA-256", p.input.sha256.clone().unwrap_or_else(|| "none: the compiled-in copy of a shipped config".into()));
    add("config", p.input.config.clone());
    add("site", format!("latitude {} deg, height {} m", p.site.latitude_deg, p.site.height_m));
    add("alignment", format!("{:?}, the first {:.2} s ({})", p.alignment.method, p.alignment.seconds, p.alignment.source));
    add("filter noise", format!("ARW {:.3e} deg/sqrt(h), VRW {:.3e} ug/sqrt(Hz) ({})", p.noise.arw_deg_per_sqrt_h, p.noise.vrw_ug_per_sqrt_hz, p.noise.source));
    add("model", p.model.clone());
    add("passes", p.passes.to_string());
    rows
}

/// The provenance rows of the report, (field, value) in the order shown: the result's
/// `provenance` (the same fields as its JSON), then what the run measured, then `notes`
/// (how a recording was resolved, one line each).
pub fn provenance_rows(result: &CalibrationResult, notes: &[String]) -> Vec<(String, String)> {
    let mut rows = result.provenance.as_ref().map_or_else(Vec::new, |p| provenance_fields(p, ""));
    let mut add = |field: &str, value: String| rows.push((field.to_string(), value));
    if let Some(gravity) = crate::outputs::tables::gravity_text(result) {
        add("gravity", gravity);
    }
    add("data", format!("{} samples per pass ({:.0} s), {} pass(es)", result.samples, result.data_seconds, result.passes.len()));
    add("transport", format!("{} ({:.2} s wall)", result.transport, result.wall_seconds));
    for note in notes {
        add("recording", note.clone());
    }
    rows
}

/// `text` with the five HTML special characters escaped.
pub fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;").replace('\'', "&#39;")
}

/// A parameter whose last pass moved it by more than this many of its 1-sigma has not
/// converged: one more pass would move it again.
pub const NOT_CONVERGED_SIGMAS: f64 = 1.0;

/// The warnings of a result: parameters the data did not determine, and parameters the
/// last pass still moved by more than [`NOT_CONVERGED_SIGMAS`] sigma.
pub fn warnings(result: &CalibrationResult) -> Vec<String> {
    let mut out = Vec::new();
    if !result.unobservable.is_empty() {
        out.push(format!(
            "NOT CALIBRATED (sigma above {UNOBSERVABLE_RATIO} of its prior: the data do not determine it; the estimate is mostly the prior): {}",
            result.unobservable.join(", ")
        ));
    }
    if let [.., before, last] = result.passes.as_slice() {
        let sigma = result.sigma.to_array();
        let moved: Vec<String> = PARAMETER_NAMES
            .iter()
            .zip(before.to_array().iter().zip(last.to_array()))
            .zip(sigma)
            .filter(|(((name, _), (b, l)), s)| !result.unobservable.iter().any(|u| u == name) && (l - *b).abs() > NOT_CONVERGED_SIGMAS * s)
            .map(|(((name, _), (b, l)), s)| format!("{name} ({:.1} sigma)", (l - b).abs() / s))
            .collect();
        if !moved.is_empty() {
            out.push(format!("NOT CONVERGED: the last pass still moved these by more than {NOT_CONVERGED_SIGMAS} sigma (run more passes): {}", moved.join(", ")));
        }
    } else if result.passes.len() == 1 {
        out.push("One pass only: convergence cannot be judged (the fold of pass 1 is first order; run 2 or more passes).".into());
    }
    out
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1240px;margin:1em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em}h2{font-size:1.25em;margin-top:1.6em;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;font-size:0.9em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
th{background:#f0f0f0}td.l,th.l{text-align:left}tr.bad td{background:#fde8e8}\
.warn{border:2px solid #c0392b;background:#fdecea;padding:0.6em 1em;margin:1em 0;border-radius:4px}\
.ok{border:2px solid #27ae60;background:#eafaf1;padding:0.6em 1em;margin:1em 0;border-radius:4px}\
figure{margin:1.2em 0}figure svg{width:100%;height:auto}figcaption{font-size:0.9em;color:#555}";

/// The report: `svgs` are (caption, SVG document) of the plots, inlined.
pub fn html(result: &CalibrationResult, notes: &[String], svgs: &[(String, String)]) -> String {
    let mut out = String::new();
    page_start(&mut out, "sinscal calibration report");
    let warnings = warnings(result);
    if warnings.is_empty() {
        out.push_str("<div class=\"ok\">Every parameter observable and converged (last pass moved each by less than 1 sigma).</div>\n");
    }
    for warning in &warnings {
        let _ = writeln!(out, "<div class=\"warn\"><b>Warning.</b> {}</div>", escape(warning));
    }
    provenance_table(&mut out, &provenance_rows(result, notes));
    result_table(&mut out, result);
    plots_section(&mut out, svgs);
    out.push_str("</body></html>\n");
    out
}

/// The document's start, up to and with the `<h1>` heading.
fn page_start(out: &mut String, title: &str) {
    let title = escape(title);
    let _ = write!(out, "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}</title><style>{STYLE}</style></head><body>\n<h1>{title}</h1>\n");
}

/// The provenance table, (field, value) rows.
fn provenance_table(out: &mut String, rows: &[(String, String)]) {
    out.push_str("<h2>Provenance</h2>\n<table>\n");
    for (field, value) in rows {
        let _ = writeln!(out, "<tr><th class=\"l\">{}</th><td class=\"l\">{}</td></tr>", escape(field), escape(value));
    }
    out.push_str("</table>\n");
}

/// The plots, inlined: (caption, SVG document) each.
fn plots_section(out: &mut String, svgs: &[(String, String)]) {
    if !svgs.is_empty() {
        out.push_str("<h2>Plots</h2>\n");
    }
    for (caption, svg) in svgs {
        // The SVG documents are inlined without their XML declaration.
        // (and without the namespace attribute, which HTML does not need and which is the
        // only URL in them).
        let body = svg.find("<svg").map_or(svg.as_str(), |at| &svg[at..]).replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1);
        let _ = writeln!(out, "<figure>{body}<figcaption>{}</figcaption></figure>", escape(caption));
    }
}

fn result_table(out: &mut String, result: &CalibrationResult) {
    let estimate = result.estimate.to_array();
    let sigma = result.sigma.to_array();
    let truth = result.truth.map(|t| t.to_array());
    out.push_str("<h2>Result</h2>\n<table>\n<tr><th class=\"l\">parameter</th><th class=\"l\">unit</th>");
    if truth.is_some() {
        out.push_str("<th>preset</th>");
    }
    out.push_str("<th>estimate</th><th>1-sigma</th>");
    if truth.is_some() {
        out.push_str("<th>rel. error %</th>");
    }
    out.push_str("<th>obs. ratio</th>");
    for pass in 1..=result.passes.len() {
        let _ = write!(out, "<th>after pass {pass}</th>");
    }
    out.push_str("</tr>\n");
    for (index, (name, unit)) in PARAMETER_NAMES.iter().enumerate() {
        let ratio = result.observability.get(*name).copied();
        let bad = ratio.is_some_and(is_unobservable);
        let _ = write!(out, "<tr{}><td class=\"l\">{name}</td><td class=\"l\">{}</td>", if bad { " class=\"bad\"" } else { "" }, escape(unit));
        if let Some(t) = truth {
            let _ = write!(out, "<td>{:.6}</td>", t[index]);
        }
        let shown = if bad { "NOT CALIBRATED".to_string() } else { format!("{:.8}", estimate[index]) };
        let _ = write!(out, "<td>{shown}</td><td>{:.3e}</td>", sigma[index]);
        if let Some(t) = truth {
            let _ = write!(out, "<td>{:+.3e}</td>", relative_error_percent(estimate[index], t[index]));
        }
        let _ = write!(out, "<td>{}</td>", ratio.map_or("-".to_string(), |r| format!("{r:.1e}")));
        for pass in &result.passes {
            let _ = write!(out, "<td>{:.6}</td>", pass.to_array()[index]);
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</table>\n");
}

/// Writes the report to `path`.
pub fn write(path: &Path, result: &CalibrationResult, notes: &[String], svgs: &[(String, String)]) -> Result<()> {
    sinscal::output_file::write_output(path, html(result, notes, svgs)).with_context(|| format!("--report {}: cannot write", path.display()))
}

/// What `navigate --report` shows.
pub struct NavigationView<'a> {
    pub check: &'a NavigationCheck,
    /// (field, value): the calibration's provenance, the recording and its SHA-256, ...
    pub provenance: &'a [(String, String)],
    /// The extended parameters present in the calibration but not applied, for the user.
    pub not_applied: Option<String>,
    /// (caption, SVG document) of the plots.
    pub svgs: &'a [(String, String)],
}

/// The warnings of a navigation check: the compensated error not smaller than the raw one
/// (in any of the three), extended parameters not applied.
pub fn navigation_warnings(view: &NavigationView) -> Vec<String> {
    let (raw, compensated) = (&view.check.raw_summary, &view.check.compensated_summary);
    let mut out = Vec::new();
    let mut compare = |what: &str, r: Option<f64>, c: Option<f64>| {
        if let (Some(r), Some(c)) = (r, c) {
            if c.partial_cmp(&r) != Some(std::cmp::Ordering::Less) {
                out.push(format!("The compensated {what} ({c:.4e}) is not smaller than the raw one ({r:.4e}): the calibration does not improve the navigation."));
            }
        }
    };
    compare("maximum horizontal position error, m", Some(raw.max_horizontal_position_error_m), Some(compensated.max_horizontal_position_error_m));
    compare("maximum velocity error, m/s", Some(raw.max_velocity_error_m_s), Some(compensated.max_velocity_error_m_s));
    compare("maximum attitude drift, arcsec", raw.max_attitude_drift_arcsec, compensated.max_attitude_drift_arcsec);
    if let Some(note) = &view.not_applied {
        out.push(format!("Extended parameters present but {note}"));
    }
    out
}

/// One figure of a [`NavigationSummary`].
type SummaryField = fn(&NavigationSummary) -> Option<f64>;

/// The navigation report.
pub fn navigation_html(view: &NavigationView) -> String {
    let mut out = String::new();
    page_start(&mut out, "sinscal navigation check");
    let warnings = navigation_warnings(view);
    if warnings.is_empty() {
        out.push_str("<div class=\"ok\">The compensated navigation is better than the raw one in position, velocity and attitude; every parameter applied.</div>\n");
    }
    for warning in &warnings {
        let _ = writeln!(out, "<div class=\"warn\"><b>Warning.</b> {}</div>", escape(warning));
    }
    provenance_table(&mut out, view.provenance);
    let (raw, compensated) = (&view.check.raw_summary, &view.check.compensated_summary);
    let seconds = view.check.times_s.last().map_or(0.0, |t| t - view.check.navigation_start_s);
    let _ = writeln!(out, "<h2>Summary</h2>\n<p>{seconds:.0} s of free-inertial navigation after the alignment.</p>\n<table>");
    out.push_str("<tr><th class=\"l\">error</th><th class=\"l\">unit</th><th>raw</th><th>compensated</th><th>raw / compensated</th></tr>\n");
    let ratio = |r: f64, c: f64| if c > 0.0 { format!("{:.3e}", r / c) } else { "-".into() };
    let rows: [(&str, &str, SummaryField); 5] = [
        ("max horizontal position error", "m", |s| Some(s.max_horizontal_position_error_m)),
        ("final horizontal position error", "m", |s| Some(s.final_horizontal_position_error_m)),
        ("max velocity error", "m/s", |s| Some(s.max_velocity_error_m_s)),
        ("final velocity error", "m/s", |s| Some(s.final_velocity_error_m_s)),
        ("max attitude drift", "arcsec", |s| s.max_attitude_drift_arcsec),
    ];
    for (name, unit, value) in rows {
        let (r, c) = (value(raw), value(compensated));
        let shown = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4e}"));
        let _ = writeln!(
            out,
            "<tr><td class=\"l\">{name}</td><td class=\"l\">{unit}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            shown(r),
            shown(c),
            r.zip(c).map_or("-".to_string(), |(r, c)| ratio(r, c))
        );
    }
    out.push_str("</table>\n");
    plots_section(&mut out, view.svgs);
    out.push_str("</body></html>\n");
    out
}

/// Writes the navigation report to `path`.
pub fn write_navigation(path: &Path, view: &NavigationView) -> Result<()> {
    sinscal::output_file::write_output(path, navigation_html(view)).with_context(|| format!("--report {}: cannot write", path.display()))
}
