//! `sinscal navigate`: prove a calibration by navigating with it (see
//! [`sinscal::navigation::validation`]). The recording is streamed once; the raw and the compensated
//! navigation run side by side on each sample.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;

use sinscal::config::{FILTER_ARW_FLOOR_DEG_PER_SQRT_H, FILTER_VRW_FLOOR_UG_PER_SQRT_HZ};
use sinscal::navigation::validation::{AttitudeReference, ErrorSeries, NavigationCheck, NavigationCheckError, NavigationChecker, NavigationSummary, Truth};
use sinscal::recording::RecordingMetadata;

use sinscal::calibration::figures::{Figure, Line, Panel};

use crate::options::config_file::load_config;
use crate::options::overrides::AlignmentArg;
use crate::options::recording::ReadArgs;
use crate::outputs::progress_bars::{PassBars, Verbosity};
use crate::outputs::result_file::{sha256_file, CalibrationFile};
use crate::outputs::tables::{check_writable, check_writable_dir};
use crate::outputs::{html_report, plots};
use crate::service::replay::{self, ReplayRequest};
use sinscal_pipeline::protocol::Progress;

/// Samples between progress reports.
const PROGRESS_EVERY: u64 = 4096;

/// Points of each plotted curve at most (the errors change over minutes: a point every few
/// seconds of an hour shows every feature).
const PLOT_POINTS: usize = 2000;

/// The config whose settings (none of its motion) a recording is navigated with when no
/// `--config` is given: the site, gravity, alignment window and method come from the
/// recording or the command line.
pub const DEFAULT_CONFIG: &str = "config/validation.toml";

/// What `sinscal simulate` writes as a recording's source, before the config path.
const SIMULATE_SOURCE_PREFIX: &str = "sinscal simulate --config ";

/// How the vertical channel is handled, for the user and the JSON.
pub const VERTICAL_CHANNEL: &str = "held: height fixed at the surveyed value, v_U = 0 (a free vertical channel diverges in minutes)";

/// Arguments of `sinscal navigate`.
#[derive(Args)]
pub struct NavigateArgs {
    /// The calibration result to check (JSON, as `sinscal calibrate --json` writes).
    #[arg(long)]
    pub calibration: PathBuf,
    /// The validation recording (CSV or binary): a still start to align on, then whatever
    /// the IMU did (e.g. `sinscal simulate --config config/validation.toml --out v.bin`).
    #[arg(long)]
    pub recording: PathBuf,
    /// The simulation config the recording was made with: its true attitude becomes the
    /// attitude reference (default: the config named in the recording's header, if it
    /// loads and matches; otherwise none is needed on a still base).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Site latitude, deg (default: the recording's header).
    #[arg(long)]
    pub latitude: Option<f64>,
    /// Site height, m (default: the recording's header).
    #[arg(long)]
    pub height: Option<f64>,
    /// The site's measured gravity, m/s^2 (default: the recording's header, else normal gravity).
    #[arg(long)]
    pub gravity: Option<f64>,
    /// Alignment window, s (default: the still stretch found in the data).
    #[arg(long)]
    pub align_seconds: Option<f64>,
    /// Alignment method (default: inertial, which works on still and swinging bases).
    #[arg(long, value_enum)]
    pub alignment: Option<AlignmentArg>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Write the figures (JSON) here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Rows of the printed table every this many seconds of navigation.
    #[arg(long, default_value_t = 600.0)]
    pub table_interval_s: f64,
    /// Write the plots (the paper's Fig. 5: position error, velocity error, attitude drift,
    /// raw and compensated; SVG and PNG) into this directory.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Write a self-contained HTML report (provenance, summary table, plots, warnings) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub verbosity: crate::options::verbosity::VerbosityArgs,
}

/// One row of the table (both navigations at one time).
#[derive(Serialize)]
struct Row {
    time_s: f64,
    raw: Point,
    compensated: Point,
}

#[derive(Serialize)]
struct Point {
    horizontal_position_error_m: f64,
    velocity_error_m_s: f64,
    attitude_drift_arcsec: Option<f64>,
}

impl Point {
    fn of(series: &ErrorSeries, index: usize) -> Self {
        Point {
            horizontal_position_error_m: series.horizontal_position_m[index],
            velocity_error_m_s: series.velocity_m_s[index],
            attitude_drift_arcsec: series.attitude_drift_arcsec[index],
        }
    }
}

/// The JSON `sinscal navigate --json` writes.
#[derive(Serialize)]
struct NavigateJson {
    recording: String,
    recording_sha256: String,
    calibration: String,
    /// The simulation config whose true attitude was the reference, if any.
    truth_config: Option<String>,
    attitude_reference: AttitudeReference,
    vertical_channel: &'static str,
    align_seconds: f64,
    navigation_seconds: f64,
    not_applied: Vec<&'static str>,
    raw: NavigationSummary,
    compensated: NavigationSummary,
    /// `raw.max_horizontal_position_error_m / compensated.max_horizontal_position_error_m`.
    position_error_ratio: Option<f64>,
    table: Vec<Row>,
}

/// Run `sinscal navigate`.
pub fn run(args: NavigateArgs) -> Result<()> {
    if !(args.table_interval_s.is_finite() && args.table_interval_s >= 1.0) {
        bail!("--table-interval-s {}: must be at least 1 s", args.table_interval_s);
    }
    check_writable("--json", args.json.as_deref())?;
    check_writable("--report", args.report.as_deref())?;
    check_writable_dir("--plots", args.plots.as_deref())?;
    args.verbosity.apply_to_logging();
    let verbosity = args.verbosity.level();
    let say = |line: &str| {
        if verbosity > Verbosity::Quiet {
            eprintln!("{line}");
        }
    };
    let calibration = CalibrationFile::read(&args.calibration)?;
    if let Some(note) = calibration.not_applied_note(true) {
        say(&format!("{}: {note}", args.calibration.display()));
    }
    let origin = args.recording.display().to_string();
    let mut reader = replay::open(&args.recording, &args.read)?;
    // The noise is not needed to navigate: given (as the floors), so it is not estimated.
    let request = ReplayRequest {
        latitude: args.latitude,
        height: args.height,
        align_seconds: args.align_seconds,
        arw: Some(FILTER_ARW_FLOOR_DEG_PER_SQRT_H),
        vrw: Some(FILTER_VRW_FLOOR_UG_PER_SQRT_HZ),
        alignment: args.alignment,
        passes: None,
        read: args.read.options()?,
        gravity: args.gravity,
        // No filter runs here.
        model: None,
        reference_temperature: None,
        thermal: false,
    };
    let resolved = replay::resolve(&args.recording, &mut reader, &request)?;
    for line in resolved.report.iter().filter(|line| !line.starts_with("filter noise")) {
        say(line);
    }
    let config = resolved.overrides.load(args.config.as_deref().unwrap_or(Path::new(DEFAULT_CONFIG)))?;
    let settings = config.navigator_settings()?;
    let truth = truth_for(args.config.as_deref(), reader.metadata(), resolved.samples)?;
    let truth_config = truth.as_ref().map(|(_, path)| path.display().to_string());
    let mut compensator = calibration.compensator();
    let mut checker = NavigationChecker::new(settings, truth.map(|(truth, _)| truth));
    let mut bars = PassBars::new(verbosity, sinscal::calibration::passes::Passes::Fixed(1), resolved.samples).with_label("navigating");
    for (taken, sample) in (1u64..).zip(reader.by_ref()) {
        let sample = sample?;
        if taken == 1 {
            calibration.check_temperature(&sample, &args.recording)?;
        }
        let compensated = compensator.process_checked(&sample).map_err(|root| NavigationCheckError::NoRealRoot { index: sample.seq, time_s: sample.time_s, root });
        compensated.and_then(|compensated| checker.push(&sample, &compensated)).with_context(|| format!("{origin} compensated with {}", args.calibration.display()))?;
        if taken.is_multiple_of(PROGRESS_EVERY) {
            bars.pass_progress(0, taken);
        }
    }
    bars.pass_done(0);
    let check = checker.finish().with_context(|| origin.clone())?;
    print_check(&check, &args, truth_config.as_deref());
    if args.plots.is_some() || args.report.is_some() {
        let figures = figures(&check);
        let svgs = match &args.plots {
            Some(dir) => {
                let (svgs, written) = plots::write_all(dir, &figures)?;
                bars.say(&format!("sinscal: wrote {} plots (SVG and PNG) to {}", written.len() / 2, dir.display()));
                svgs
            }
            None => figures.iter().map(|f| Ok((f.title.clone(), plots::svg(f)?))).collect::<Result<Vec<_>>>()?,
        };
        if let Some(path) = &args.report {
            let mut rows = provenance_rows(&args.calibration)?;
            rows.push(("calibration".into(), args.calibration.display().to_string()));
            rows.push(("recording".into(), origin.clone()));
            rows.push(("recording SHA-256".into(), sha256_file(&args.recording)?));
            rows.extend(resolved.report.iter().filter(|line| !line.starts_with("filter noise")).map(|line| ("recording note".to_string(), line.clone())));
            rows.push(("attitude reference".into(), truth_config.as_ref().map_or("still stretches only (no truth)".into(), |c| format!("the true attitude of {c}"))));
            rows.push(("vertical channel".into(), VERTICAL_CHANNEL.into()));
            rows.push(("alignment".into(), format!("{:.1} s", check.align_seconds)));
            let view = html_report::NavigationView { check: &check, provenance: &rows, not_applied: calibration.not_applied_note(true), svgs: &svgs };
            html_report::write_navigation(path, &view)?;
            bars.say(&format!("sinscal: wrote the report to {}", path.display()));
        }
    }
    if let Some(path) = &args.json {
        let json = NavigateJson {
            recording: origin,
            recording_sha256: sha256_file(&args.recording)?,
            calibration: args.calibration.display().to_string(),
            truth_config,
            attitude_reference: check.attitude_reference,
            vertical_channel: VERTICAL_CHANNEL,
            align_seconds: check.align_seconds,
            navigation_seconds: check.times_s.last().map_or(0.0, |t| t - check.navigation_start_s),
            not_applied: calibration.extended.iter().copied().filter(|name| *name == "rotation_centre_offset_m").collect(),
            raw: check.raw_summary,
            compensated: check.compensated_summary,
            position_error_ratio: check.compensated_summary.position_error_ratio,
            table: check
                .rows_every(args.table_interval_s)
                .into_iter()
                .map(|i| Row { time_s: check.times_s[i], raw: Point::of(&check.raw, i), compensated: Point::of(&check.compensated, i) })
                .collect(),
        };
        let text = serde_json::to_string_pretty(&json)?;
        sinscal::output_file::write_output(path, text).with_context(|| format!("--json {}: cannot write there", path.display()))?;
    }
    Ok(())
}

/// The true motion of the recording: from `--config` (which must match the recording), or
/// from the config its header names (used only if it loads and matches), with its path.
fn truth_for(config: Option<&Path>, metadata: &RecordingMetadata, samples: u64) -> Result<Option<(Truth, PathBuf)>> {
    let (path, given) = match config {
        Some(path) => (path.to_path_buf(), true),
        None => match metadata.source.strip_prefix(SIMULATE_SOURCE_PREFIX) {
            Some(path) => (PathBuf::from(path.trim()), false),
            None => return Ok(None),
        },
    };
    let loaded = load_config(&path).and_then(|config| {
        let expected = config.samples_per_pass()?;
        if expected != samples || config.sample_rate_hz != metadata.sample_rate_hz {
            bail!(
                "{} simulates {expected} samples at {} Hz, the recording has {samples} at {} Hz: it is not this config's recording",
                path.display(),
                config.sample_rate_hz,
                metadata.sample_rate_hz
            );
        }
        Ok(Truth { trajectory: config.trajectory()?, rotation_centre_offset_m: config.geometry().rotation_centre_offset_m })
    });
    match loaded {
        Ok(truth) => {
            tracing::info!("attitude reference: the true motion of {}{}", path.display(), if given { "" } else { " (named in the recording's header)" });
            Ok(Some((truth, path)))
        }
        Err(error) if given => Err(error.context("--config")),
        Err(error) => {
            tracing::warn!("attitude reference: none from the header's config ({error:#}); the attitude drift is measured over still stretches");
            Ok(None)
        }
    }
}

fn format_drift(drift: Option<f64>) -> String {
    drift.map_or("-".to_string(), |d| format!("{d:.3}"))
}

fn print_check(check: &NavigationCheck, args: &NavigateArgs, truth_config: Option<&str>) {
    let reference = match (check.attitude_reference, truth_config) {
        (AttitudeReference::Truth, Some(config)) => format!("attitude drift against the true attitude of {config}"),
        _ => "attitude drift since the IMU last stopped moving (no truth: still stretches only)".to_string(),
    };
    println!(
        "navigation of {} from its own alignment ({:.1} s), raw and compensated with {}\nreference: position fixed, velocity zero; {reference}\nvertical channel {VERTICAL_CHANNEL}\n",
        args.recording.display(),
        check.align_seconds,
        args.calibration.display()
    );
    println!(
        "{:>9} | {:>14} {:>12} {:>12} | {:>14} {:>12} {:>12} | {:>9}",
        "time s", "raw pos m", "vel m/s", "att arcsec", "comp. pos m", "vel m/s", "att arcsec", "pos ratio"
    );
    for i in check.rows_every(args.table_interval_s) {
        let (raw, compensated) = (&check.raw, &check.compensated);
        let ratio = raw.horizontal_position_m[i] / compensated.horizontal_position_m[i];
        println!(
            "{:>9.0} | {:>14.4} {:>12.3e} {:>12} | {:>14.6} {:>12.3e} {:>12} | {:>9.3e}",
            check.times_s[i],
            raw.horizontal_position_m[i],
            raw.velocity_m_s[i],
            format_drift(raw.attitude_drift_arcsec[i]),
            compensated.horizontal_position_m[i],
            compensated.velocity_m_s[i],
            format_drift(compensated.attitude_drift_arcsec[i]),
            ratio
        );
    }
    for (name, s) in [("raw", &check.raw_summary), ("compensated", &check.compensated_summary)] {
        println!(
            "{name:<12} max horizontal position error {:.6} m (final {:.6} m), max velocity error {:.3e} m/s, max attitude drift {} arcsec",
            s.max_horizontal_position_error_m,
            s.final_horizontal_position_error_m,
            s.max_velocity_error_m_s,
            format_drift(s.max_attitude_drift_arcsec)
        );
    }
    match check.compensated_summary.position_error_ratio {
        Some(ratio) => println!("position error ratio raw / compensated (maxima): {ratio:.3e}"),
        None => println!("position error ratio raw / compensated: the compensated error is zero"),
    }
}

/// The paper's Fig. 5: one figure each for the horizontal position error, the velocity
/// error and the attitude drift over time, raw and compensated in a panel each (they differ
/// by 100x to 1e6x: on one linear axis the compensated curve would be a flat line at zero).
pub fn figures(check: &NavigationCheck) -> Vec<Figure> {
    let start = check.navigation_start_s;
    let stride = check.times_s.len().div_ceil(PLOT_POINTS).max(1);
    let series = |values: &dyn Fn(usize) -> Option<f64>| -> Vec<(f64, f64)> {
        let last = check.times_s.len().saturating_sub(1);
        (0..check.times_s.len()).filter(|i| i % stride == 0 || *i == last).filter_map(|i| values(i).map(|v| ((check.times_s[i] - start) / 60.0, v))).collect()
    };
    let figure = |name: &str, title: &str, unit: &str, value: &dyn Fn(&ErrorSeries, usize) -> Option<f64>| Figure {
        name: name.into(),
        title: title.into(),
        x_label: "time since the end of the alignment (min)".into(),
        // The quantity is in the title: the y labels are short enough for a panel's height.
        panels: [("raw", "raw", &check.raw, 1), ("compensated", "comp.", &check.compensated, 0)]
            .into_iter()
            .map(|(side, short, errors, color)| Panel {
                y_label: format!("{short} ({unit})"),
                lines: vec![Line { label: side.into(), color, dashed: false, points: series(&|i| value(errors, i)) }],
                bands: Vec::new(),
                y_range: None,
            })
            .collect(),
        markers: Vec::new(),
    };
    vec![
        figure("navigation_position_error", "Horizontal position error (m), raw (top) and compensated (bottom)", "m", &|e, i| Some(e.horizontal_position_m[i])),
        figure("navigation_velocity_error", "Velocity error (m/s), raw (top) and compensated (bottom)", "m/s", &|e, i| Some(e.velocity_m_s[i])),
        figure("navigation_attitude_drift", "Attitude drift (arcsec), raw (top) and compensated (bottom)", "arcsec", &|e, i| e.attitude_drift_arcsec[i]),
    ]
}

/// The `provenance` of the calibration file as named rows (`calibration input`, ...); none
/// when it has none.
fn provenance_rows(calibration: &Path) -> Result<Vec<(String, String)>> {
    let text = std::fs::read_to_string(calibration).with_context(|| format!("cannot read the calibration {}", calibration.display()))?;
    let root: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", calibration.display()))?;
    let Some(provenance) = root.get("provenance").filter(|p| !p.is_null()) else { return Ok(Vec::new()) };
    let provenance: sinscal::report::Provenance =
        serde_json::from_value(provenance.clone()).with_context(|| format!("{}: provenance: not what sinscal calibrate writes", calibration.display()))?;
    Ok(html_report::provenance_fields(&provenance, "calibration "))
}
