//! The calibration result (SPEC section 8) and its printed table in the layout of the
//! paper's Table 1.

use std::collections::BTreeMap;
use std::fmt::Write;

use serde::{Deserialize, Serialize};

use crate::errors::{ParameterSet, PARAMETER_NAMES};

/// Percentiles of one latency series, ns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

/// The result of a calibration run, exactly the SPEC section 8 schema.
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

impl CalibrationResult {
    /// The result as pretty JSON, refusing one with a non-finite number (which would
    /// become `null`).
    pub fn to_json(&self) -> Result<String, NonFiniteResult> {
        let sets = [("estimate", Some(&self.estimate)), ("sigma", Some(&self.sigma)), ("truth", self.truth.as_ref())];
        let passes = self.passes.iter().enumerate().map(|(i, set)| (format!("passes[{i}]"), set));
        let sets = sets.into_iter().filter_map(|(name, set)| Some((name.to_string(), set?))).chain(passes);
        let values = sets.flat_map(|(name, set)| set.to_array().into_iter().zip(PARAMETER_NAMES).map(move |(value, (parameter, _))| (format!("{name}.{parameter}"), value)));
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
        let _ = write!(out, "{:<8} {:<11} {:>12} {:>16} {:>12} {:>12}", "param", "unit", "preset", "estimate", "rel.err %", "1-sigma");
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
            let _ = write!(out, "{name:<8} {unit:<11} {preset:>12} {:>16.8} {relative:>12} {:>12.3e}", estimate[index], sigma[index]);
            if let Some(t) = truth {
                for pass in &passes {
                    let _ = write!(out, " {:>+11.2e}", relative_error_percent(pass[index], t[index]));
                }
            }
            out.push('\n');
        }
        out
    }

    /// The largest |relative error| (%) over the 24, for simulated runs.
    pub fn worst_relative_error_percent(&self) -> Option<f64> {
        let truth = self.truth?.to_array();
        Some(
            self.estimate
                .to_array()
                .iter()
                .zip(truth)
                .map(|(e, t)| relative_error_percent(*e, t).abs())
                .fold(0.0, f64::max),
        )
    }

    /// Sum over the 24 of ((estimate - truth) / sigma)^2, and the largest |error / sigma|.
    pub fn chi_square(&self) -> Option<(f64, f64)> {
        let truth = self.truth?.to_array();
        let mut sum = 0.0;
        let mut worst: f64 = 0.0;
        for ((e, t), s) in self.estimate.to_array().iter().zip(truth).zip(self.sigma.to_array()) {
            let normalized = (e - t) / s;
            sum += normalized * normalized;
            worst = worst.max(normalized.abs());
        }
        Some((sum, worst))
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
