//! The calibration result (docs/src/formats.md, the result) and its printed table in the layout of the
//! paper's Table 1.

use std::collections::BTreeMap;
use std::fmt::Write;

use serde::{Deserialize, Serialize};

use crate::calibration::passes::Passes;
use crate::calibration::plan::{is_unobservable, unobservable_names};
use crate::calibration::Calibration;
use crate::maths::earth::Gravity;
use crate::model::covariance::ResultCovariance;
use crate::model::errors::{ParameterSet, PARAMETER_NAMES};
use crate::model::geometry::GEOMETRY_STATE_NAMES;
use crate::model::thermal::{THERMAL_STATE_NAMES, THERMAL_STATE_UNITS};
use crate::stages::adequacy::ResultAdequacy;

/// Percentiles of one latency series, ns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

/// The result of a calibration run, exactly the result schema of docs/src/formats.md.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    pub estimate: ParameterSet,
    pub sigma: ParameterSet,
    /// The preset errors, for simulated runs only.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub truth: Option<ParameterSet>,
    /// The estimate after each pass.
    pub passes: Vec<ParameterSet>,
    /// Samples per pass.
    pub samples: u64,
    /// Length of the data of one pass, s.
    pub data_seconds: f64,
    pub wall_seconds: f64,
    pub transport: String,
    /// Latency series keyed `hop:<from>-><to>`, `stage:<name>`, `end_to_end`.
    #[serde(default)]
    pub latency_ns: BTreeMap<String, LatencySummary>,
    /// Paced runs: samples whose end-to-end latency exceeded one sample period.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub late_samples: Option<u64>,
    /// The gravity navigation ran on and where it came from (absent in results written
    /// before it was recorded).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gravity: Option<Gravity>,
    /// Full covariance of the estimate, result units (absent in results of older versions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub covariance: Option<ResultCovariance>,
    /// `sigma_posterior / sigma_prior` of each parameter in the last pass.
    #[serde(default)]
    pub observability: BTreeMap<String, f64>,
    /// The parameters whose observability ratio is above [`crate::calibration::plan::UNOBSERVABLE_RATIO`]: the data
    /// did not determine them, and their estimate is mostly the prior.
    #[serde(default)]
    pub unobservable: Vec<String>,
    /// Per pass, the parameter whose estimate moved the most in that pass, and by how
    /// many of its 1-sigma (`--passes auto` stops when this is below 1 %).
    #[serde(default)]
    pub convergence: Vec<PassChange>,
    /// Whether the model fits the data: the adequacy checks of the last pass
    /// ([`crate::stages::adequacy`]; absent in results of older versions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub adequacy: Option<ResultAdequacy>,
    /// Online runs (`calibrate --online`): how soon the result followed the live data.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub online: Option<OnlineTiming>,
    /// The IMU's temperature over the data, when the recording (or the simulation) has one.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub temperature: Option<crate::model::thermal::TemperatureSpan>,
    /// Where the result came from: tool, input and its hash, site, alignment, noise, model,
    /// passes (absent in results of older versions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub provenance: Option<Provenance>,
}

/// When an online calibration's result arrived: the first pass ran paced on the live samples,
/// the later passes from the on-disk buffer of them as fast as the pipeline goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OnlineTiming {
    /// From the source publishing the last live sample to the estimator holding the result, s.
    pub last_sample_to_result_s: f64,
    /// Of that, the later passes (from the end of the first pass's fold to the result), s.
    pub later_passes_s: f64,
}

/// Where a result came from, enough to reproduce it or to tell two results apart.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// `sinscal` and its version (`CARGO_PKG_VERSION`).
    pub tool: String,
    pub version: String,
    /// The command line, as given.
    pub command: Vec<String>,
    pub input: ProvenanceInput,
    pub site: ProvenanceSite,
    pub alignment: ProvenanceAlignment,
    pub noise: ProvenanceNoise,
    /// The error model estimated, e.g. `paper-24 (33-state filter)`.
    pub model: String,
    pub passes: Passes,
}

/// The data a result was computed from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProvenanceInput {
    /// `recording` or `simulation`.
    pub kind: String,
    /// The recording (replay) or the config (simulation), as given.
    pub path: String,
    /// SHA-256 of the file's bytes, lower-case hex (`None` for a compiled-in config).
    pub sha256: Option<String>,
    /// The config the run used (the filter tuning for a replay).
    pub config: String,
}

/// The site navigation ran at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProvenanceSite {
    pub latitude_deg: f64,
    pub height_m: f64,
    pub gravity_m_s2: f64,
    pub gravity_source: crate::maths::earth::GravitySource,
}

/// The alignment window: the first `seconds` of the data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProvenanceAlignment {
    /// `analytic` or `inertial`.
    pub method: crate::navigation::alignment::AlignmentMethod,
    pub seconds: f64,
    /// How the window was chosen: `config`, `command line`, `found in the data`.
    pub source: String,
}

/// The white noise the filter assumed, and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProvenanceNoise {
    pub arw_deg_per_sqrt_h: f64,
    pub vrw_ug_per_sqrt_hz: f64,
    /// e.g. `config [noise] (the simulated IMU's)`, `estimated from the still stretch`, `command line`, `floor`.
    pub source: String,
}

/// The largest change of one pass.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PassChange {
    pub parameter: String,
    pub change_sigma: f64,
}

/// A result that holds a NaN or an infinity, which JSON cannot (serde_json writes `null`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("the result's {field} is {value}, not a finite number: refusing to write it")]
pub struct NonFiniteResult {
    pub field: String,
    pub value: f64,
}

/// Relative error of `estimate` against `truth`, percent.
pub fn relative_error_percent(estimate: f64, truth: f64) -> f64 {
    100.0 * (estimate - truth) / truth
}

/// One line of the result table, without its newline: param, unit, preset, estimate, rel.err,
/// 1-sigma, obs; the preset and rel.err cells only `with_truth`.
fn table_row(out: &mut String, with_truth: bool, [name, unit, preset, estimate, relative, sigma, ratio]: [&str; 7]) {
    let _ = write!(out, "{name:<8} {unit:<11}");
    if with_truth {
        let _ = write!(out, " {preset:>12}");
    }
    let _ = write!(out, " {estimate:>16}");
    if with_truth {
        let _ = write!(out, " {relative:>12}");
    }
    let _ = write!(out, " {sigma:>12} {ratio:>9}");
}

impl CalibrationResult {
    /// The parameter part of a result, assembled from a finished calibration (every host
    /// calls this, then sets what it measured: samples, times, transport, latency).
    /// `None` before the first pass has ended.
    pub fn from_calibration(calibration: &Calibration) -> Option<Self> {
        let observability = calibration.observability()?;
        let geometry_ratios = calibration.geometry_observability();
        let geometry_observability = geometry_ratios.map(|ratios| GEOMETRY_STATE_NAMES.iter().map(|name| name.to_string()).zip(ratios));
        let geometry_unobservable = geometry_ratios
            .map(|ratios| GEOMETRY_STATE_NAMES.iter().zip(ratios).filter(|(_, ratio)| is_unobservable(*ratio)).map(|(name, _)| name.to_string()).collect::<Vec<_>>());
        // The thermal states alike: a temperature that does not vary determines none of them.
        let thermal_ratios = calibration.thermal_observability();
        let thermal_observability = thermal_ratios.map(|ratios| THERMAL_STATE_NAMES.iter().map(|name| name.to_string()).zip(ratios));
        let thermal_unobservable = thermal_ratios
            .map(|ratios| THERMAL_STATE_NAMES.iter().zip(ratios).filter(|(_, ratio)| is_unobservable(*ratio)).map(|(name, _)| name.to_string()).collect::<Vec<_>>());
        Some(CalibrationResult {
            estimate: calibration.estimate(),
            sigma: calibration.sigma()?,
            truth: None,
            passes: calibration.history().to_vec(),
            samples: 0,
            data_seconds: 0.0,
            wall_seconds: 0.0,
            transport: String::new(),
            latency_ns: BTreeMap::new(),
            late_samples: None,
            gravity: None,
            covariance: calibration.covariance(),
            adequacy: calibration.adequacy().as_ref().map(ResultAdequacy::from),
            observability: PARAMETER_NAMES
                .iter()
                .map(|(name, _)| name.to_string())
                .zip(observability)
                .chain(geometry_observability.into_iter().flatten())
                .chain(thermal_observability.into_iter().flatten())
                .collect(),
            // The extended model's geometry states too: a lever arm the data do not
            // determine is as uncalibrated as a bias.
            unobservable: unobservable_names(&observability)
                .into_iter()
                .map(String::from)
                .chain(geometry_unobservable.into_iter().flatten())
                .chain(thermal_unobservable.into_iter().flatten())
                .collect(),
            provenance: None,
            online: None,
            temperature: calibration.temperature(),
            convergence: calibration
                .changes_in_sigmas()
                .iter()
                .map(|change| {
                    let (index, change_sigma) = change.iter().copied().enumerate().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0, f64::NAN));
                    PassChange { parameter: PARAMETER_NAMES[index].0.to_string(), change_sigma }
                })
                .collect(),
        })
    }

    /// `e^T P^-1 e` over the 24 with the full covariance (for simulated runs): the
    /// consistency figure, chi-square with 24 degrees of freedom when the sigma is honest.
    pub fn nees(&self) -> Option<f64> {
        let (estimate, truth) = (self.estimate.to_array(), self.truth?.to_array());
        let error: [f64; 24] = std::array::from_fn(|i| estimate[i] - truth[i]);
        self.covariance.as_ref()?.nees(&error)
    }

    /// `e^T P^-1 e` over the parameters not listed `unobservable`, and how many those are
    /// (see [`ResultCovariance::nees_observable`]); simulated runs only.
    pub fn nees_observable(&self) -> Option<(f64, usize)> {
        let (estimate, truth) = (self.estimate.to_array(), self.truth?.to_array());
        let error: [f64; 24] = std::array::from_fn(|i| estimate[i] - truth[i]);
        let observable: [bool; 24] = std::array::from_fn(|i| !self.unobservable.iter().any(|name| name == PARAMETER_NAMES[i].0));
        self.covariance.as_ref()?.nees_observable(&error, &observable)
    }

    /// The result as pretty JSON, refusing one with a non-finite number (which would
    /// become `null`).
    pub fn to_json(&self) -> Result<String, NonFiniteResult> {
        let sets = [("estimate", Some(&self.estimate)), ("sigma", Some(&self.sigma)), ("truth", self.truth.as_ref())];
        let passes = self.passes.iter().enumerate().map(|(i, set)| (format!("passes[{i}]"), set));
        let sets = sets.into_iter().filter_map(|(name, set)| Some((name.to_string(), set?))).chain(passes);
        let values =
            sets.flat_map(|(name, set)| set.to_array().into_iter().zip(PARAMETER_NAMES).map(move |(value, (parameter, _))| (format!("{name}.{parameter}"), value)));
        let scalars = [("data_seconds".to_string(), self.data_seconds), ("wall_seconds".to_string(), self.wall_seconds)];
        if let Some((field, value)) = values.chain(scalars).find(|(_, value)| !value.is_finite()) {
            return Err(NonFiniteResult { field, value });
        }
        Ok(serde_json::to_string_pretty(self).expect("a result of finite numbers and strings always serializes"))
    }

    /// The table: one row per parameter with preset, estimate, relative error (%) and
    /// 1-sigma; then the relative error after each pass.
    pub fn table(&self) -> String {
        let estimate = self.estimate.to_array();
        let sigma = self.sigma.to_array();
        let truth = self.truth.map(|t| t.to_array());
        let passes: Vec<[f64; 24]> = self.passes.iter().map(ParameterSet::to_array).collect();
        let mut out = String::new();
        // A recording has no preset: its table has no preset and no error columns.
        let with_truth = truth.is_some();
        table_row(&mut out, with_truth, ["param", "unit", "preset", "estimate", "rel.err %", "1-sigma", "obs"]);
        if truth.is_some() {
            for pass in 1..=passes.len() {
                let _ = write!(out, " {:>11}", format!("pass{pass} %"));
            }
        }
        out.push('\n');
        for (index, (name, unit)) in PARAMETER_NAMES.iter().enumerate() {
            let (preset, relative) = match truth {
                Some(t) => (format!("{:.6}", t[index]), format!("{:+.6}", relative_error_percent(estimate[index], t[index]))),
                None => ("-".into(), "-".into()),
            };
            let ratio = self.observability.get(*name).copied();
            // Not calibrated: no number that reads as a calibrated value or its error.
            // `unobservable` lists them (for the filter, the ratios above the threshold).
            let calibrated = !self.unobservable.iter().any(|u| u == name);
            let (estimate, relative) = match calibrated {
                true => (format!("{:.8}", estimate[index]), relative),
                false => ("NOT CALIBRATED".to_string(), "-".to_string()),
            };
            let ratio = ratio.map_or("-".to_string(), |r| format!("{r:.1e}"));
            table_row(&mut out, with_truth, [name, unit, &preset, &estimate, &relative, &format!("{:.3e}", sigma[index]), &ratio]);
            if let Some(t) = truth {
                for pass in &passes {
                    let cell = if calibrated { format!("{:+.2e}", relative_error_percent(pass[index], t[index])) } else { "-".to_string() };
                    let _ = write!(out, " {cell:>11}");
                }
            }
            out.push('\n');
        }
        if let (Some(estimate), Some(sigma)) = (self.estimate.geometry(), self.sigma.geometry()) {
            self.geometry_rows(&mut out, &estimate, &sigma);
        }
        self.thermal_rows(&mut out);
        out
    }

    /// The thermal states' rows (per C, at the reference temperature's 24), when estimated.
    fn thermal_rows(&self, out: &mut String) {
        let states = |terms: Option<crate::model::thermal::ThermalTerms>| Some(terms?.per_c?.filter_states());
        let (Some(estimate), Some(sigma)) = (states(self.estimate.thermal), states(self.sigma.thermal)) else { return };
        let truth = states(self.truth.and_then(|t| t.thermal));
        for (i, name) in THERMAL_STATE_NAMES.iter().enumerate() {
            let (unit, scale) = THERMAL_STATE_UNITS[i / 3];
            let preset = truth.map_or("-".to_string(), |t| format!("{:.6}", t[i] / scale));
            let error = truth.map_or("-".to_string(), |t| format!("{:+.6}", (estimate[i] - t[i]) / scale));
            let ratio = self.observability.get(*name).map_or("-".to_string(), |r| format!("{r:.1e}"));
            let calibrated = !self.unobservable.iter().any(|u| u == name);
            let value = if calibrated { format!("{:.8}", estimate[i] / scale) } else { "NOT CALIBRATED".to_string() };
            let error = if calibrated { error } else { "-".to_string() };
            table_row(out, truth.is_some(), [name, unit, &preset, &value, &error, &format!("{:.3e}", sigma[i] / scale), &ratio]);
            out.push('\n');
        }
        if let Some(reference_c) = self.estimate.thermal.and_then(|t| t.reference_c) {
            let _ = writeln!(
                out,
                "(thermal rows: change per C; the 24 above are at {reference_c} C{})",
                if truth.is_some() { ", the rel.err column is estimate - preset in the row's unit" } else { "" }
            );
        }
    }

    /// The extended model's rows: lever arms and offset in mm, delay in us.
    fn geometry_rows(&self, out: &mut String, estimate: &crate::model::geometry::ImuGeometry, sigma: &crate::model::geometry::ImuGeometry) {
        let truth = self.truth.and_then(|t| t.geometry()).map(|g| g.to_state());
        let (estimate, sigma) = (estimate.to_state(), sigma.to_state());
        for (i, name) in GEOMETRY_STATE_NAMES.iter().enumerate() {
            let (unit, scale) = if *name == "tau" { ("us", 1e6) } else { ("mm", 1e3) };
            let preset = truth.map_or("-".to_string(), |t| format!("{:.6}", t[i] * scale));
            let error = truth.map_or("-".to_string(), |t| format!("{:+.6}", (estimate[i] - t[i]) * scale));
            let ratio = self.observability.get(*name).map_or("-".to_string(), |r| format!("{r:.1e}"));
            let calibrated = !self.unobservable.iter().any(|u| u == name);
            let value = if calibrated { format!("{:.8}", estimate[i] * scale) } else { "NOT CALIBRATED".to_string() };
            let error = if calibrated { error } else { "-".to_string() };
            let spread = format!("{:.3e}", sigma[i] * scale);
            table_row(out, truth.is_some(), [name, unit, &preset, &value, &error, &spread, &ratio]);
            out.push('\n');
        }
        if truth.is_some() {
            let _ = writeln!(out, "(geometry rows: the rel.err column is the error estimate - preset, in the row's unit)");
        }
    }

    /// The largest |relative error| (%) over the 24, for simulated runs.
    pub fn worst_relative_error_percent(&self) -> Option<f64> {
        let truth = self.truth?.to_array();
        Some(self.estimate.to_array().iter().zip(truth).map(|(e, t)| relative_error_percent(*e, t).abs()).fold(0.0, f64::max))
    }

    /// The largest |error / sigma| over the 24 (for simulated runs). A per-parameter view;
    /// the consistency of the whole estimate is [`Self::nees`], since the parameters are
    /// correlated (the sum of (error / sigma)^2 is not chi-square distributed).
    pub fn worst_normalized_error(&self) -> Option<f64> {
        let truth = self.truth?.to_array();
        Some(self.estimate.to_array().iter().zip(truth).zip(self.sigma.to_array()).map(|((e, t), s)| ((e - t) / s).abs()).fold(0.0, f64::max))
    }

    /// Pairs of parameters correlated beyond `threshold` in magnitude, strongest first.
    pub fn strong_correlations(&self, threshold: f64) -> Vec<(&str, &str, f64)> {
        let Some(covariance) = &self.covariance else { return Vec::new() };
        let n = covariance.parameters.len();
        let mut pairs: Vec<_> = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .map(|(i, j)| (covariance.parameters[i].as_str(), covariance.parameters[j].as_str(), covariance.correlation(i, j)))
            .filter(|(_, _, rho)| rho.abs() > threshold)
            .collect();
        pairs.sort_by(|a, b| b.2.abs().total_cmp(&a.2.abs()));
        pairs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result() -> CalibrationResult {
        let preset = ParameterSet::paper_preset();
        CalibrationResult {
            estimate: preset,
            sigma: preset,
            truth: None,
            passes: vec![preset, preset],
            samples: 1,
            data_seconds: 1.0,
            wall_seconds: 1.0,
            transport: "in-process".into(),
            latency_ns: BTreeMap::new(),
            late_samples: None,
            gravity: None,
            adequacy: None,
            covariance: None,
            observability: BTreeMap::new(),
            unobservable: Vec::new(),
            provenance: None,
            online: None,
            temperature: None,
            convergence: Vec::new(),
        }
    }

    /// serde_json writes a NaN as `null`, which is why `to_json` checks every number.
    #[test]
    fn a_non_finite_result_is_refused_not_written_as_null() {
        assert!(serde_json::to_string(&f64::NAN).unwrap() == "null");
        let mut bad = result();
        bad.passes[1].accel_scale_ppm[2] = f64::NAN;
        let error = bad.to_json().unwrap_err();
        assert_eq!(error.field, "passes[1].Ka_z", "{error}");
        let text = result().to_json().unwrap();
        assert!(!text.contains("null"));
        assert_eq!(serde_json::from_str::<CalibrationResult>(&text).unwrap(), result());
    }
}
