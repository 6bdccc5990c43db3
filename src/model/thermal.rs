//! How the sensor errors change with temperature: each of the 27 parameter states as a
//! polynomial in the temperature's offset from a reference,
//!
//! ```text
//! p(T) = p(T_ref) + sum_{k=1..n} c_k (T - T_ref)^k
//! ```
//!
//! `p(T_ref)` is the result's `estimate` (the 24 at the reference temperature) and `c_k` the
//! coefficients of power `k`, in the 27-state order of [`SensorErrors::to_state`], SI per C^k.
//! The error model at temperature `T` is then the ordinary one with `p(T)`
//! ([`ThermalModel::errors_at`]): the compensator applies it with each sample's temperature.
//!
//! Two sources fill it: the calibration filter's thermal states (power 1, on the biases and
//! the scale factors, [`crate::model::layout::THERMAL_STATE_COUNT`]) when the recording's
//! temperature changes during the run, and `sinscal thermal`, which fits calibrations made at
//! several temperatures with a polynomial of a chosen order.
//!
//! In a result (docs/src/formats.md) the model is `estimate.thermal`: `reference_c` and one
//! object per power, `per_c`, `per_c2`, `per_c3`, each holding the groups the model has, in
//! the units of the 24 per C^k (`per_c.gyro_bias_deg_per_h` is deg/h per C); a group that is
//! absent does not change with temperature.

use std::ops::RangeInclusive;

use serde::{Deserialize, Serialize};

use crate::maths::units::{DEG_PER_H, MICRO_G, PPM};
use crate::model::errors::{AccelMisalignment, GyroMisalignment, ParameterSet, SensorErrors};
use crate::model::layout::{BA, BG, DKA, DKG, ERROR_STATE_COUNT, THERMAL_ACCEL_BIAS, THERMAL_ACCEL_SCALE, THERMAL_GYRO_BIAS, THERMAL_GYRO_SCALE, THERMAL_STATE_COUNT};

/// The highest power of the temperature offset a model may have.
pub const MAX_THERMAL_ORDER: usize = 3;

/// The reference temperature results are reported at unless told otherwise, deg C (a
/// laboratory's room temperature).
pub const DEFAULT_REFERENCE_TEMPERATURE_C: f64 = 25.0;

/// The temperature dependence of the 27 parameter states (module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct ThermalModel {
    /// `T_ref`, deg C.
    pub reference_c: f64,
    /// `terms[k - 1]`: the coefficients `c_k` of `(T - T_ref)^k`, SI per C^k, 27-state order.
    pub terms: Vec<[f64; ERROR_STATE_COUNT]>,
}

impl ThermalModel {
    /// `sum_k c_k (T - T_ref)^k`: the change of the 27 states from the reference to `temperature_c`.
    pub fn offset_at(&self, temperature_c: f64) -> [f64; ERROR_STATE_COUNT] {
        let delta = temperature_c - self.reference_c;
        let mut offset = [0.0; ERROR_STATE_COUNT];
        let mut power = 1.0;
        for term in &self.terms {
            power *= delta;
            for (o, c) in offset.iter_mut().zip(term) {
                *o += c * power;
            }
        }
        offset
    }

    /// The error model at `temperature_c`: `p(T) = p(T_ref) + offset`, `at_reference` being `p(T_ref)`.
    pub fn errors_at(&self, at_reference: &SensorErrors, temperature_c: f64) -> SensorErrors {
        let mut state = at_reference.to_state();
        for (s, o) in state.iter_mut().zip(self.offset_at(temperature_c)) {
            *s += o;
        }
        SensorErrors::from_state(&state)
    }

    /// The linear model of the filter's thermal states `k` ([`crate::model::layout`] thermal
    /// block order: gyro bias, accelerometer bias, gyro scale, accelerometer scale, per C, SI).
    pub fn linear(reference_c: f64, k: &[f64; THERMAL_STATE_COUNT]) -> Self {
        ThermalModel { reference_c, terms: vec![filter_term(k)] }
    }

    /// The filter's thermal states of the power-1 term (the inverse of [`Self::linear`] on
    /// the groups the filter has; zero without a power-1 term).
    pub fn linear_states(&self) -> [f64; THERMAL_STATE_COUNT] {
        self.terms.first().map_or([0.0; THERMAL_STATE_COUNT], filter_states)
    }

    /// The model in the result's units (module doc); `groups` says which groups to write
    /// ([`ThermalGroups::FILTER`] for the filter's, [`ThermalGroups::ALL`] for a fit of the 24).
    pub fn to_terms(&self, groups: ThermalGroups) -> ThermalTerms {
        let term = |k: usize| self.terms.get(k).map(|t| ThermalTerm::from_state(t, groups));
        ThermalTerms { reference_c: Some(self.reference_c), per_c: term(0), per_c2: term(1), per_c3: term(2) }
    }
}

/// The 27-state term of the filter's thermal states `k` (their block order, SI per C): the
/// biases and the diagonals of dKg and dKa.
fn filter_term(k: &[f64; THERMAL_STATE_COUNT]) -> [f64; ERROR_STATE_COUNT] {
    let mut term = [0.0; ERROR_STATE_COUNT];
    for i in 0..3 {
        term[BG + i] = k[THERMAL_GYRO_BIAS + i];
        term[BA + i] = k[THERMAL_ACCEL_BIAS + i];
        term[DKG + 4 * i] = k[THERMAL_GYRO_SCALE + i];
        term[DKA + 4 * i] = k[THERMAL_ACCEL_SCALE + i];
    }
    term
}

/// The filter's thermal states of a 27-state term: the inverse of [`filter_term`] on the
/// groups the filter has.
fn filter_states(term: &[f64; ERROR_STATE_COUNT]) -> [f64; THERMAL_STATE_COUNT] {
    let mut k = [0.0; THERMAL_STATE_COUNT];
    for i in 0..3 {
        k[THERMAL_GYRO_BIAS + i] = term[BG + i];
        k[THERMAL_ACCEL_BIAS + i] = term[BA + i];
        k[THERMAL_GYRO_SCALE + i] = term[DKG + 4 * i];
        k[THERMAL_ACCEL_SCALE + i] = term[DKA + 4 * i];
    }
    k
}

/// Which groups of the 24 a thermal model carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ThermalGroups {
    /// Biases and scale factors.
    pub biases_and_scales: bool,
    /// Misalignments and the accelerometer quadratic.
    pub the_rest: bool,
}

impl ThermalGroups {
    /// The calibration filter's: biases and scale factors.
    pub const FILTER: ThermalGroups = ThermalGroups { biases_and_scales: true, the_rest: false };
    /// Every group of the 24.
    pub const ALL: ThermalGroups = ThermalGroups { biases_and_scales: true, the_rest: true };
}

/// `estimate.thermal` (or `sigma.thermal`) of a result: the reference and one term per power.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThermalTerms {
    /// `T_ref`, deg C (absent in `sigma.thermal`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub reference_c: Option<f64>,
    /// Per C.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub per_c: Option<ThermalTerm>,
    /// Per C^2.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub per_c2: Option<ThermalTerm>,
    /// Per C^3.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub per_c3: Option<ThermalTerm>,
}

/// Why a thermal model in a result cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ThermalModelError {
    #[error("`thermal.reference_c` is missing: the temperature the 24 are given at")]
    NoReference,
    #[error("`thermal.reference_c` = {0}: expected a temperature between -80 and 200 deg C")]
    ReferenceOutOfRange(f64),
    #[error("`thermal.{term}` is given but `thermal.{missing}` is not: the powers must run from 1 without a gap")]
    Gap { term: &'static str, missing: &'static str },
    #[error("`thermal.{term}.{group}`: {value} is not a finite number")]
    NotFinite { term: &'static str, group: &'static str, value: f64 },
}

/// Longest alignment window, s, when the filter carries thermal states (the default window,
/// the scheme's initial dwell or the still stretch found in a recording, is cut to it).
///
/// The filter never sees the alignment's samples, so it calibrates the temperatures they were
/// taken at only by extrapolating the coefficients. A later pass aligns on data compensated
/// with that extrapolation, and its gyro-bias error `dBg` turns the gyrocompassed heading by
/// `dBg / (W_ie cos L)` (0.01 deg/h is 2.8 arcmin at 34 deg): on a warm-up that is several
/// arcminutes, whose second-order effects the filter's small-angle model does not carry, and
/// the sigma stops being honest after the first pass. A shorter window puts more of the warm-up
/// in the filter's data at the price of a noisier alignment (`ARW / sqrt(T)`); over 20 seeds
/// of `config/warmup.toml` (docs/src/thermal.md) 60 s and the 600 s dwell fail the Monte Carlo,
/// 120 s and 300 s pass it.
pub const MAX_THERMAL_ALIGNMENT_S: f64 = 300.0;

/// The temperatures a reading, a recording or a thermal model may state, deg C. -80 C is
/// below the cold end of the thermal chambers IMUs are calibrated in (-55 to -70 C) and
/// +200 C above any IMU's survival temperature, so every real reading passes; a column in
/// kelvin (room temperature 293 K) or in tenths of a degree, or a sensor's error code (-273,
/// 999), does not.
pub const TEMPERATURE_RANGE_C: RangeInclusive<f64> = -80.0..=200.0;

/// Whether `temperature_c` is a temperature a reading may have: finite, in [`TEMPERATURE_RANGE_C`].
pub fn temperature_in_range(temperature_c: f64) -> bool {
    TEMPERATURE_RANGE_C.contains(&temperature_c)
}

impl ThermalTerms {
    /// The model these terms describe, checked.
    pub fn to_model(&self) -> Result<ThermalModel, ThermalModelError> {
        let reference_c = self.reference_c.ok_or(ThermalModelError::NoReference)?;
        if !temperature_in_range(reference_c) {
            return Err(ThermalModelError::ReferenceOutOfRange(reference_c));
        }
        let named = [("per_c", self.per_c), ("per_c2", self.per_c2), ("per_c3", self.per_c3)];
        let count = named.iter().rposition(|(_, t)| t.is_some()).map_or(0, |last| last + 1);
        let mut terms = Vec::with_capacity(count);
        for k in 0..count {
            let (name, term) = named[k];
            let term = term.ok_or(ThermalModelError::Gap { term: named[count - 1].0, missing: name })?;
            if let Some((group, value)) = term.first_non_finite() {
                return Err(ThermalModelError::NotFinite { term: name, group, value });
            }
            terms.push(term.to_state());
        }
        Ok(ThermalModel { reference_c, terms })
    }
}

/// One power's coefficients in the result's units per C^k; an absent group is zero.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThermalTerm {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gyro_bias_deg_per_h: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gyro_scale_ppm: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gyro_misalignment_arcsec: Option<GyroMisalignment>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub accel_bias_ug: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub accel_scale_ppm: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub accel_misalignment_arcsec: Option<AccelMisalignment>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub accel_quadratic_micro_s2_per_m: Option<[f64; 3]>,
}

impl ThermalTerm {
    /// The term of the 27 states `state` (SI per C^k), with the groups `groups` written.
    pub fn from_state(state: &[f64; ERROR_STATE_COUNT], groups: ThermalGroups) -> Self {
        let p = SensorErrors::from_state(state).to_parameters();
        let (a, b) = (groups.biases_and_scales, groups.the_rest);
        ThermalTerm {
            gyro_bias_deg_per_h: a.then_some(p.gyro_bias_deg_per_h),
            gyro_scale_ppm: a.then_some(p.gyro_scale_ppm),
            gyro_misalignment_arcsec: b.then_some(p.gyro_misalignment_arcsec),
            accel_bias_ug: a.then_some(p.accel_bias_ug),
            accel_scale_ppm: a.then_some(p.accel_scale_ppm),
            accel_misalignment_arcsec: b.then_some(p.accel_misalignment_arcsec),
            accel_quadratic_micro_s2_per_m: b.then_some(p.accel_quadratic_micro_s2_per_m),
        }
    }

    /// The term of the filter's thermal states `k` (SI per C), in the result's units.
    pub fn of_filter_states(k: &[f64; THERMAL_STATE_COUNT]) -> Self {
        ThermalTerm::from_state(&filter_term(k), ThermalGroups::FILTER)
    }

    /// The filter's thermal states of this term (SI per C; the groups the filter has).
    pub fn filter_states(&self) -> [f64; THERMAL_STATE_COUNT] {
        filter_states(&self.to_state())
    }

    /// The 27 states of this term, SI per C^k (absent groups zero).
    pub fn to_state(&self) -> [f64; ERROR_STATE_COUNT] {
        SensorErrors::from_parameters(&self.to_parameters()).to_state()
    }

    /// The term as a parameter set in the same units (absent groups zero).
    pub fn to_parameters(&self) -> ParameterSet {
        ParameterSet {
            gyro_bias_deg_per_h: self.gyro_bias_deg_per_h.unwrap_or_default(),
            gyro_scale_ppm: self.gyro_scale_ppm.unwrap_or_default(),
            gyro_misalignment_arcsec: self.gyro_misalignment_arcsec.unwrap_or_default(),
            accel_bias_ug: self.accel_bias_ug.unwrap_or_default(),
            accel_scale_ppm: self.accel_scale_ppm.unwrap_or_default(),
            accel_misalignment_arcsec: self.accel_misalignment_arcsec.unwrap_or_default(),
            accel_quadratic_micro_s2_per_m: self.accel_quadratic_micro_s2_per_m.unwrap_or_default(),
            ..ParameterSet::default()
        }
    }

    fn first_non_finite(&self) -> Option<(&'static str, f64)> {
        let p = self.to_parameters();
        let groups: [(&'static str, Vec<f64>); 7] = [
            ("gyro_bias_deg_per_h", p.gyro_bias_deg_per_h.to_vec()),
            ("gyro_scale_ppm", p.gyro_scale_ppm.to_vec()),
            ("gyro_misalignment_arcsec", p.to_array()[6..12].to_vec()),
            ("accel_bias_ug", p.accel_bias_ug.to_vec()),
            ("accel_scale_ppm", p.accel_scale_ppm.to_vec()),
            ("accel_misalignment_arcsec", p.to_array()[18..21].to_vec()),
            ("accel_quadratic_micro_s2_per_m", p.accel_quadratic_micro_s2_per_m.to_vec()),
        ];
        groups.into_iter().find_map(|(name, values)| values.into_iter().find(|v| !v.is_finite()).map(|v| (name, v)))
    }
}

/// The SI unit of each of the filter's thermal states per C, in the result's units: deg/h,
/// ug, ppm, ppm (per C), for messages and the report.
pub const THERMAL_STATE_UNITS: [(&str, f64); 4] = [("deg/h/C", DEG_PER_H), ("ug/C", MICRO_G), ("ppm/C", PPM), ("ppm/C", PPM)];

/// The names of the filter's thermal states, e.g. `Bg_x/C`.
pub const THERMAL_STATE_NAMES: [&str; THERMAL_STATE_COUNT] =
    ["Bg_x/C", "Bg_y/C", "Bg_z/C", "Ba_x/C", "Ba_y/C", "Ba_z/C", "Kg_x/C", "Kg_y/C", "Kg_z/C", "Ka_x/C", "Ka_y/C", "Ka_z/C"];

/// The temperature a result's data were taken at, deg C: what `sinscal thermal` fits against.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TemperatureSpan {
    /// Mean over the samples.
    pub mean_c: f64,
    pub min_c: f64,
    pub max_c: f64,
}

impl TemperatureSpan {
    /// The span of the measured temperatures (`None` when no sample has one).
    pub fn of(temperatures_c: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut tally = TemperatureTally::default();
        temperatures_c.into_iter().for_each(|t| tally.add(t));
        tally.span()
    }

    /// The difference between the hottest and the coldest reading, deg C.
    pub fn span_c(&self) -> f64 {
        self.max_c - self.min_c
    }
}

/// A running [`TemperatureSpan`] of samples as they pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemperatureTally {
    sum_c: f64,
    count: u64,
    min_c: f64,
    max_c: f64,
}

impl Default for TemperatureTally {
    fn default() -> Self {
        TemperatureTally { sum_c: 0.0, count: 0, min_c: f64::INFINITY, max_c: f64::NEG_INFINITY }
    }
}

impl TemperatureTally {
    /// Counts a sample's temperature (an unmeasured one, NaN, is not a temperature).
    pub fn add(&mut self, temperature_c: f64) {
        if temperature_c.is_finite() {
            self.sum_c += temperature_c;
            self.count += 1;
            self.min_c = self.min_c.min(temperature_c);
            self.max_c = self.max_c.max(temperature_c);
        }
    }

    /// The span so far (`None` before any measured temperature).
    pub fn span(&self) -> Option<TemperatureSpan> {
        (self.count > 0).then(|| TemperatureSpan { mean_c: self.sum_c / self.count as f64, min_c: self.min_c, max_c: self.max_c })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The linear model of the filter's states changes exactly the biases and the scale
    /// factors, by `k (T - T_ref)`, and reads back through the result's units.
    #[test]
    fn the_linear_model_moves_biases_and_scales_by_k_times_the_offset() {
        let k: [f64; THERMAL_STATE_COUNT] = std::array::from_fn(|i| (i as f64 + 1.0) * 1e-7);
        let model = ThermalModel::linear(25.0, &k);
        assert_eq!(model.linear_states(), k);
        let base = SensorErrors::from_parameters(&ParameterSet::paper_preset());
        let at = model.errors_at(&base, 35.0);
        let change: Vec<f64> = at.to_state().iter().zip(base.to_state()).map(|(a, b)| a - b).collect();
        for i in 0..3 {
            assert!((change[BG + i] - 10.0 * k[THERMAL_GYRO_BIAS + i]).abs() < 1e-18);
            assert!((change[BA + i] - 10.0 * k[THERMAL_ACCEL_BIAS + i]).abs() < 1e-18);
            assert!((change[DKG + 4 * i] - 10.0 * k[THERMAL_GYRO_SCALE + i]).abs() < 1e-18);
            assert!((change[DKA + 4 * i] - 10.0 * k[THERMAL_ACCEL_SCALE + i]).abs() < 1e-18);
        }
        let moved = change.iter().filter(|c| **c != 0.0).count();
        assert_eq!(moved, THERMAL_STATE_COUNT);
        let back = model.to_terms(ThermalGroups::FILTER).to_model().unwrap();
        for (a, b) in back.terms[0].iter().zip(&model.terms[0]) {
            assert!((a - b).abs() <= 1e-12 * b.abs(), "{a} vs {b}");
        }
    }

    /// A cubic model evaluates as its polynomial, and a gap in the powers is refused by name.
    #[test]
    fn powers_evaluate_in_order_and_a_gap_is_refused() {
        let mut terms = vec![[0.0; ERROR_STATE_COUNT]; 3];
        terms[0][BG] = 1.0;
        terms[1][BG] = 0.5;
        terms[2][BG] = 0.25;
        let model = ThermalModel { reference_c: 20.0, terms };
        assert_eq!(model.offset_at(22.0)[BG], 2.0 + 0.5 * 4.0 + 0.25 * 8.0);
        let mut written = model.to_terms(ThermalGroups::ALL);
        written.per_c2 = None;
        assert_eq!(written.to_model(), Err(ThermalModelError::Gap { term: "per_c3", missing: "per_c2" }));
        written.reference_c = None;
        assert_eq!(written.to_model(), Err(ThermalModelError::NoReference));
    }
}
