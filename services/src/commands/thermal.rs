//! `sinscal thermal R1.json R2.json ... --json MODEL.json`: calibrations made at several
//! temperatures (a thermal chamber) fitted into a thermal model, each of the 24 parameters a
//! polynomial in `T - T_ref` ([`sinscal::model::thermal_fit`], generalized least squares with
//! each result's full covariance). MODEL.json is result-shaped, so `compensate`, `navigate`
//! and `export` read it: `estimate` the 24 at the reference with `estimate.thermal`, `sigma`
//! likewise, `covariance` of the 24 at the reference, and `thermal_fit` (the inputs, the
//! chi-square check, the worst residual of each parameter, the coefficients' covariance).
//!
//! A result that carries its own thermal model (a calibration over a warm-up) gives its 24
//! at its `reference_c`: it is used, at that temperature, only when its own data's
//! temperatures span that reference (calibrated with `--reference-temperature` at its
//! chamber's temperature); otherwise its 24 are an extrapolation to another temperature and
//! it is refused. Its own coefficients are not used.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use serde_json::Value;

use crate::outputs::result_file::{parameters, CalibrationFile};
use crate::outputs::tables::print_stdout;
use sinscal::maths::chi_square::{chi_square_quantile, P_999};
use sinscal::model::covariance::ResultCovariance;
use sinscal::model::errors::{ParameterSet, SensorErrors, PARAMETER_NAMES};
use sinscal::model::thermal::TemperatureSpan;
use sinscal::model::thermal::{ThermalGroups, ThermalTerm, ThermalTerms, DEFAULT_REFERENCE_TEMPERATURE_C, MAX_THERMAL_ORDER, TEMPERATURE_RANGE_C};
use sinscal::model::thermal_fit::{fit, ParameterCovariance24, ThermalFit, ThermalObservation, FITTED_PARAMETERS};

/// A result whose own data span more than this was not calibrated at one temperature, deg C.
pub const WIDE_SPAN_C: f64 = 2.0;

/// How far a warm-up result's reference may lie outside its data's temperatures and still
/// count as the temperature of its 24, deg C.
pub const REFERENCE_INSIDE_DATA_C: f64 = 0.5;

/// Arguments of `sinscal thermal`.
#[derive(Args)]
pub struct ThermalArgs {
    /// Calibration results (JSON, as `sinscal calibrate --json` writes), each made at one
    /// steady temperature.
    #[arg(required = true)]
    pub results: Vec<PathBuf>,
    /// Write the thermal model here (a result-shaped JSON that compensate, navigate and export read).
    #[arg(long)]
    pub json: PathBuf,
    /// The polynomial's order (0 = constant: a check that the parameters do not change).
    #[arg(long, default_value_t = 1)]
    pub order: usize,
    /// The temperature the 24 are given at, deg C.
    #[arg(long, default_value_t = DEFAULT_REFERENCE_TEMPERATURE_C)]
    pub reference_temperature: f64,
    /// Each result's temperature, deg C, one per result in order (default: each result's
    /// `temperature.mean_c`), e.g. `--temperatures -20,0,25,45,70`.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub temperatures: Option<Vec<f64>>,
}

/// One input of the fit, as MODEL.json records it.
#[derive(Clone, Debug, Serialize)]
struct FitInput {
    file: String,
    temperature_c: f64,
    /// `temperature.mean_c`, `estimate.thermal.reference_c` or `--temperatures`.
    temperature_from: &'static str,
    /// `covariance` or `sigma` (squared on the diagonal, correlations unknown).
    uncertainty_from: &'static str,
}

/// One parameter's worst standardized residual.
#[derive(Debug, Serialize)]
struct ParameterResidual {
    parameter: &'static str,
    worst_residual_sigma: f64,
    file: String,
}

/// `thermal_fit` of MODEL.json.
#[derive(Debug, Serialize)]
struct FitReport {
    order: usize,
    reference_c: f64,
    inputs: Vec<FitInput>,
    chi_square: f64,
    degrees_of_freedom: usize,
    /// The 99.9 % chi-square bound; absent when the fit interpolates (cannot be checked).
    #[serde(skip_serializing_if = "Option::is_none")]
    bound: Option<f64>,
    checked: bool,
    worst_residuals: Vec<ParameterResidual>,
    /// The covariance of every coefficient (`Bg_x`, ..., `Bg_x/C`, ..., `Bg_x/C^2`, ...), result units per C^k.
    covariance: ResultCovariance,
}

/// MODEL.json.
#[derive(Debug, Serialize)]
struct ModelFile {
    estimate: ParameterSet,
    sigma: ParameterSet,
    covariance: ResultCovariance,
    /// The span of the inputs' temperatures: the range the model was fitted over.
    temperature: Option<TemperatureSpan>,
    thermal_fit: FitReport,
}

/// The 24 of `covariance` in [`PARAMETER_NAMES`] order, found by name.
fn covariance_24(covariance: &ResultCovariance) -> Result<ParameterCovariance24> {
    let n = covariance.parameters.len();
    if covariance.matrix.len() != n || covariance.matrix.iter().any(|row| row.len() != n) {
        bail!("`covariance.matrix`: expected {n} rows of {n} numbers (one per name of `covariance.parameters`)");
    }
    let mut index = [0usize; FITTED_PARAMETERS];
    for (slot, (name, _)) in index.iter_mut().zip(PARAMETER_NAMES) {
        *slot = covariance.parameters.iter().position(|p| p == name).with_context(|| format!("`covariance.parameters`: no {name}"))?;
    }
    let p = ParameterCovariance24::from_fn(|i, j| covariance.matrix[index[i]][index[j]]);
    if let Some(value) = p.iter().find(|v| !v.is_finite()) {
        bail!("`covariance.matrix`: {value} is not a finite number");
    }
    Ok(p)
}

/// One result read for the fit: its observation and how it was read, with notes for the user.
fn read_input(path: &Path, given_temperature_c: Option<f64>, notes: &mut Vec<String>) -> Result<(ThermalObservation, FitInput)> {
    let file = path.display().to_string();
    let not_a_result = || format!("{file}: not a calibration result (as `sinscal calibrate --json` writes)");
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {file}"))?;
    let calibration = CalibrationFile::parse(&text).with_context(not_a_result)?;
    let root: Value = serde_json::from_str(&text).with_context(not_a_result)?;
    let read = || -> Result<_> {
        let covariance: Option<ResultCovariance> =
            root.get("covariance").map(|v| serde_json::from_value(v.clone())).transpose().context("`covariance`: expected {parameters, matrix}")?;
        // The sigma only without a covariance: it is then the fallback.
        let sigma = if covariance.is_none() { root.get("sigma").map(|v| parameters(v, "sigma")).transpose()? } else { None };
        let span: Option<TemperatureSpan> =
            root.get("temperature").map(|v| serde_json::from_value(v.clone())).transpose().context("`temperature`: expected {mean_c, min_c, max_c}")?;
        Ok((covariance, sigma, span))
    };
    let (covariance, sigma, span) = read().with_context(not_a_result)?;
    let (covariance, uncertainty_from) = match (covariance, sigma) {
        (Some(c), _) => (covariance_24(&c).with_context(|| file.clone())?, "covariance"),
        (None, Some(sigma)) => {
            notes.push(format!("{file}: no `covariance`: its sigma squared on the diagonal (its correlations unknown, taken as none)"));
            (ParameterCovariance24::from_diagonal(&sigma.to_array().map(|s| s * s).into()), "sigma")
        }
        (None, None) => bail!("{file}: neither `covariance` nor `sigma`: the fit weighs each result by its uncertainty"),
    };
    let (temperature_c, temperature_from) = match (&calibration.thermal, span, given_temperature_c) {
        (Some(thermal), Some(span), given) if (span.min_c - REFERENCE_INSIDE_DATA_C..=span.max_c + REFERENCE_INSIDE_DATA_C).contains(&thermal.reference_c) => {
            if let Some(given) = given.filter(|t| (t - thermal.reference_c).abs() > REFERENCE_INSIDE_DATA_C) {
                bail!("{file}: --temperatures gives {given} C, but its 24 are at its thermal model's reference {} C", thermal.reference_c);
            }
            notes.push(format!("{file}: its own thermal model (estimate.thermal) is not used: its 24 are fitted at its reference, {} C", thermal.reference_c));
            (thermal.reference_c, "estimate.thermal.reference_c")
        }
        (Some(thermal), _, _) => bail!(
            "{file}: it has its own thermal model (estimate.thermal) with its 24 at {} C, outside the temperatures of its data{}: calibrate it with \
             --reference-temperature at its chamber's temperature (or without its temperature column)",
            thermal.reference_c,
            span.map_or(" (not given)".to_string(), |s| format!(" ({:.1} .. {:.1} C)", s.min_c, s.max_c))
        ),
        (None, _, Some(given)) => (given, "--temperatures"),
        (None, Some(span), None) => (span.mean_c, "temperature.mean_c"),
        (None, None, None) => bail!("{file}: no `temperature` (its recording had no temperature_c column): give each result's temperature with --temperatures"),
    };
    if let Some(span) = span.filter(|s| s.max_c - s.min_c > WIDE_SPAN_C) {
        notes.push(format!(
            "warning: {file}: its data span {:.1} .. {:.1} C (more than {WIDE_SPAN_C} C): it was not calibrated at one temperature, and is fitted at {temperature_c:.2} C",
            span.min_c, span.max_c
        ));
    }
    if !TEMPERATURE_RANGE_C.contains(&temperature_c) {
        bail!("{file}: temperature {temperature_c} C ({temperature_from}): expected {} .. {} C", TEMPERATURE_RANGE_C.start(), TEMPERATURE_RANGE_C.end());
    }
    let beyond: Vec<&str> =
        calibration.extended.iter().copied().chain(calibration.estimate.gyro_g_sensitivity_deg_per_h_per_g.map(|_| "gyro_g_sensitivity_deg_per_h_per_g")).collect();
    if !beyond.is_empty() {
        notes.push(format!("{file}: not fitted (the model carries the 24): {}", beyond.join(", ")));
    }
    let observation = ThermalObservation { temperature_c, estimate: calibration.estimate.to_array(), covariance };
    Ok((observation, FitInput { file, temperature_c, temperature_from, uncertainty_from }))
}

/// The 24 of `values` (result units per C^k) as a thermal term of every group.
fn term(values: &[f64; FITTED_PARAMETERS]) -> ThermalTerm {
    ThermalTerm::from_state(&SensorErrors::from_parameters(&ParameterSet::from_array(values)).to_state(), ThermalGroups::ALL)
}

/// The terms of powers 1..N of `rows` (`rows[k]` power k), `reference_c` written when given.
fn terms(rows: &[[f64; FITTED_PARAMETERS]], reference_c: Option<f64>) -> Option<ThermalTerms> {
    let power = |k: usize| rows.get(k).map(term);
    (rows.len() > 1).then(|| ThermalTerms { reference_c, per_c: power(1), per_c2: power(2), per_c3: power(3) })
}

/// The name of coefficient `k` of parameter `name`: `Bg_x`, `Bg_x/C`, `Bg_x/C^2`.
fn coefficient_name(name: &str, k: usize) -> String {
    match k {
        0 => name.to_string(),
        1 => format!("{name}/C"),
        _ => format!("{name}/C^{k}"),
    }
}

/// The printed table: each parameter's coefficients with their sigma and its worst residual.
fn table(fitted: &ThermalFit, inputs: &[FitInput]) -> String {
    let sigma = fitted.sigma();
    let worst = fitted.worst_residuals();
    let mut header = format!("{:<7} {:<11}", "param", "unit");
    for k in 0..=fitted.order {
        header += &format!(" {:>26}", if k == 0 { format!("at {} C", fitted.reference_c) } else { format!("per C^{k}") });
    }
    header += "  worst residual";
    let mut lines = vec![header];
    for (j, (name, unit)) in PARAMETER_NAMES.iter().enumerate() {
        let mut line = format!("{name:<7} {unit:<11}");
        for (value, sigma) in fitted.coefficients.iter().zip(&sigma) {
            line += &format!(" {:>12.5e} +- {:<10.3e}", value[j], sigma[j]);
        }
        if let Some(worst) = &worst {
            let (z, i) = worst[j];
            line += &format!("  {z:+.2} sigma ({}, {:.1} C)", inputs[i].file, inputs[i].temperature_c);
        }
        lines.push(line);
    }
    lines.join("\n") + "\n"
}

/// Run `sinscal thermal`.
pub fn run(args: ThermalArgs) -> Result<()> {
    if args.order > MAX_THERMAL_ORDER {
        bail!("--order {}: at most {MAX_THERMAL_ORDER}", args.order);
    }
    if !TEMPERATURE_RANGE_C.contains(&args.reference_temperature) {
        bail!("--reference-temperature {}: expected {} .. {} C", args.reference_temperature, TEMPERATURE_RANGE_C.start(), TEMPERATURE_RANGE_C.end());
    }
    if let Some(given) = &args.temperatures {
        if given.len() != args.results.len() {
            bail!("--temperatures gives {} temperature(s) for {} result(s): one per result, in order", given.len(), args.results.len());
        }
    }
    crate::outputs::tables::check_writable("--json", Some(&args.json))?;
    let mut notes = Vec::new();
    let mut observations = Vec::new();
    let mut inputs = Vec::new();
    for (i, path) in args.results.iter().enumerate() {
        let (observation, input) = read_input(path, args.temperatures.as_ref().map(|t| t[i]), &mut notes)?;
        observations.push(observation);
        inputs.push(input);
    }
    for note in &notes {
        eprintln!("{note}");
    }
    let fitted = fit(&observations, args.order, args.reference_temperature).context("the fit")?;
    print_stdout(&table(&fitted, &inputs))?;
    let checked = fitted.degrees_of_freedom > 0;
    let bound = checked.then(|| chi_square_quantile(fitted.degrees_of_freedom as f64, P_999));
    match bound {
        Some(bound) => eprintln!("chi-square {:.1} over {} degrees of freedom (99.9 % bound {bound:.1})", fitted.chi_square, fitted.degrees_of_freedom),
        None => eprintln!(
            "{} results for order {}: the polynomial interpolates them, and the fit cannot be checked (give more results to check it)",
            inputs.len(),
            args.order
        ),
    }
    let worst: Vec<ParameterResidual> = fitted
        .worst_residuals()
        .map(|worst| {
            worst
                .iter()
                .zip(PARAMETER_NAMES)
                .map(|(&(z, i), (name, _))| ParameterResidual { parameter: name, worst_residual_sigma: z, file: inputs[i].file.clone() })
                .collect()
        })
        .unwrap_or_default();
    // A NaN chi-square (a degenerate covariance) fails too.
    if let Some(bound) = bound.filter(|bound| fitted.chi_square.is_nan() || fitted.chi_square > *bound) {
        let w = worst.iter().max_by(|a, b| a.worst_residual_sigma.abs().total_cmp(&b.worst_residual_sigma.abs())).context("no residuals")?;
        bail!(
            "the polynomial does not fit: chi-square {:.1} over {} degrees of freedom, beyond its 99.9 % bound {bound:.1}; worst {} ({:+.1} sigma in {}): \
             raise --order or check the results (no model written)",
            fitted.chi_square,
            fitted.degrees_of_freedom,
            w.parameter,
            w.worst_residual_sigma,
            w.file
        );
    }
    let sigma = fitted.sigma();
    let names: Vec<String> = (0..=args.order).flat_map(|k| PARAMETER_NAMES.iter().map(move |(name, _)| coefficient_name(name, k))).collect();
    let at_reference = fitted.covariance_at_reference();
    let model = ModelFile {
        estimate: ParameterSet { thermal: terms(&fitted.coefficients, Some(fitted.reference_c)), ..ParameterSet::from_array(&fitted.coefficients[0]) },
        sigma: ParameterSet { thermal: terms(&sigma, None), ..ParameterSet::from_array(&sigma[0]) },
        covariance: ResultCovariance {
            parameters: PARAMETER_NAMES.iter().map(|(name, _)| name.to_string()).collect(),
            matrix: at_reference.row_iter().map(|row| row.iter().copied().collect()).collect(),
        },
        temperature: TemperatureSpan::of(inputs.iter().map(|i| i.temperature_c)),
        thermal_fit: FitReport {
            order: args.order,
            reference_c: fitted.reference_c,
            chi_square: fitted.chi_square,
            degrees_of_freedom: fitted.degrees_of_freedom,
            bound,
            checked,
            worst_residuals: worst,
            covariance: ResultCovariance { parameters: names, matrix: fitted.covariance.row_iter().map(|row| row.iter().copied().collect()).collect() },
            inputs,
        },
    };
    let text = serde_json::to_string_pretty(&model)?;
    sinscal::output_file::write_output(&args.json, text).with_context(|| format!("--json {}: cannot write there", args.json.display()))?;
    eprintln!("{}: the thermal model (order {}, the 24 at {} C)", args.json.display(), args.order, fitted.reference_c);
    Ok(())
}
