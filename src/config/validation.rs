//! The config's checks: every field in its range (the error names the file, the field, the
//! value and the range), the sections consistent with each other, a given gravity near normal
//! gravity at the site.

use super::*;
use crate::maths::earth::{height_in_range, latitude_in_range, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON};

/// Checks a value against a range and names the field if it is outside.
pub(super) struct Checker<'a> {
    pub(super) path: &'a Path,
}

impl Checker<'_> {
    pub(super) fn check(&self, field: &str, value: f64, ok: bool, reason: &str) -> Result<(), ConfigError> {
        if value.is_finite() && ok {
            return Ok(());
        }
        Err(ConfigError::Range { path: self.path.to_path_buf(), field: field.to_string(), value: value.to_string(), reason: reason.to_string() })
    }

    pub(super) fn non_negative(&self, field: &str, value: f64) -> Result<(), ConfigError> {
        self.check(field, value, value >= 0.0, "must be a finite number >= 0")
    }

    pub(super) fn positive(&self, field: &str, value: f64) -> Result<(), ConfigError> {
        self.check(field, value, value > 0.0, "must be a finite number > 0")
    }
}

impl Config {
    /// Every field in its range, and the sections consistent with each other.
    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker { path: &self.path };
        let latitude = self.site.latitude_deg;
        c.check("site.latitude_deg", latitude, latitude_in_range(latitude), LATITUDE_RANGE_REASON)?;
        c.check("site.height_m", self.site.height_m, height_in_range(self.site.height_m), HEIGHT_RANGE_REASON)?;
        if let Some(gravity) = self.site.gravity_m_s2 {
            self.check_gravity("site.gravity_m_s2", gravity)?;
        }
        let anomaly = self.site.gravity_anomaly_ug;
        c.check("site.gravity_anomaly_ug", anomaly, anomaly.abs() * MICRO_G <= MAX_GRAVITY_ANOMALY_M_S2, "must be within +-1000 mGal (1020 ug)")?;
        let deflections = [
            ("site.deflection_north_arcsec", self.site.deflection_north_arcsec),
            ("site.simulated_deflection_arcsec[0]", self.site.simulated_deflection_arcsec[0]),
            ("site.simulated_deflection_arcsec[1]", self.site.simulated_deflection_arcsec[1]),
        ];
        for (field, value) in deflections {
            c.check(field, value, value.abs() <= MAX_DEFLECTION_ARCSEC, "must be within +-300 arcsec")?;
        }
        c.check("sample_rate_hz", self.sample_rate_hz, (1.0..=100_000.0).contains(&self.sample_rate_hz), "must be in [1, 100000] Hz")?;
        c.check("base.pitch_deg", self.base.pitch_deg, self.base.pitch_deg.abs() < 80.0, "must be within +-80 deg")?;
        c.non_negative("base.heading_deg", self.base.heading_deg.abs())?;
        c.non_negative("base.roll_deg", self.base.roll_deg.abs())?;
        for (name, oscillation) in [("heading", self.swing.heading), ("pitch", self.swing.pitch), ("roll", self.swing.roll)] {
            if let Some(o) = oscillation {
                c.check(&format!("swing.{name}.amplitude_deg"), o.amplitude_deg, o.amplitude_deg.abs() <= 30.0, "must be within +-30 deg")?;
                let shortest = MIN_SWING_PERIOD_S.max(MIN_SAMPLES_PER_SWING_PERIOD / self.sample_rate_hz);
                c.check(
                    &format!("swing.{name}.period_s"),
                    o.period_s,
                    o.period_s >= shortest,
                    &format!(
                        "must be at least {shortest} s (a swing base moves at most at {} Hz, and a period needs {MIN_SAMPLES_PER_SWING_PERIOD} samples)",
                        1.0 / MIN_SWING_PERIOD_S
                    ),
                )?;
                c.non_negative(&format!("swing.{name}.phase_deg"), o.phase_deg.abs())?;
            }
        }
        if let Some((name, unit, value, limit)) = self.errors.out_of_bounds() {
            c.check(&format!("errors ({name}, {unit})"), value, false, &format!("must be a finite number below {limit:e} in magnitude"))?;
        }
        if let Some((name, unit, value, limit)) = self.errors.beyond_model_limits() {
            c.check(
                &format!("errors ({name}, {unit})"),
                value,
                false,
                &format!("must be within +-{limit} {unit}: beyond it the linear error model does not hold (see errors::model_limit)"),
            )?;
        }
        let n = &self.noise;
        let noise_fields = [
            ("noise.arw_deg_per_sqrt_h", n.arw_deg_per_sqrt_h),
            ("noise.vrw_ug_per_sqrt_hz", n.vrw_ug_per_sqrt_hz),
            ("noise.gyro_quantum_arcsec", n.gyro_quantum_arcsec),
            ("noise.accel_quantum_m_per_s", n.accel_quantum_m_per_s),
            ("noise.gyro_bias_instability_deg_per_h", n.gyro_bias_instability_deg_per_h),
            ("noise.accel_bias_instability_ug", n.accel_bias_instability_ug),
            ("noise.bias_correlation_time_s", n.bias_correlation_time_s),
        ];
        for (field, value) in noise_fields {
            c.non_negative(field, value)?;
        }
        let g = &self.geometry;
        let lengths = [
            ("geometry.inner_lever_arm_m.x", g.inner_lever_arm_m.x),
            ("geometry.inner_lever_arm_m.y", g.inner_lever_arm_m.y),
            ("geometry.rotation_centre_offset_m", g.rotation_centre_offset_m),
        ];
        for (field, vector) in lengths {
            for (axis, value) in vector.iter().enumerate() {
                c.check(&format!("{field}[{axis}]"), *value, value.abs() <= MAX_LEVER_ARM_M, "must be within +-1 m")?;
            }
        }
        let t = &self.transient;
        for axis in 0..3 {
            let (gyro, accel) = (t.gyro_bias_deg_per_h[axis], t.accel_bias_ug[axis]);
            c.check(&format!("transient.gyro_bias_deg_per_h[{axis}]"), gyro, gyro.abs() <= MAX_TRANSIENT_GYRO_DEG_PER_H, "must be within +-100 deg/h")?;
            c.check(&format!("transient.accel_bias_ug[{axis}]"), accel, accel.abs() <= MAX_TRANSIENT_ACCEL_UG, "must be within +-10000 ug")?;
        }
        let any_transient = t.gyro_bias_deg_per_h.iter().chain(&t.accel_bias_ug).any(|v| *v != 0.0);
        c.check(
            "transient.time_constant_s",
            t.time_constant_s,
            if any_transient { t.time_constant_s > 0.0 } else { t.time_constant_s >= 0.0 },
            "must be a finite number > 0 with a transient",
        )?;
        let (coldest, hottest) = (*crate::model::thermal::TEMPERATURE_RANGE_C.start(), *crate::model::thermal::TEMPERATURE_RANGE_C.end());
        let range_reason = format!("must be within {coldest}..{hottest} deg C");
        if let Some(t) = &self.temperature {
            for (field, value) in [("temperature.start_c", t.start_c), ("temperature.settled_c", t.settled_c)] {
                c.check(field, value, (coldest..=hottest).contains(&value), &range_reason)?;
            }
            c.positive("temperature.time_constant_s", t.time_constant_s)?;
        }
        let reference = self.filter.reference_temperature_c;
        c.check("filter.reference_temperature_c", reference, (coldest..=hottest).contains(&reference), &range_reason)?;
        if let Some(thermal) = &self.errors.thermal {
            if let Err(error) = thermal.to_model() {
                return Err(ConfigError::Parse { path: self.path.clone(), message: format!("[errors.thermal]: {error}") });
            }
            if self.temperature.is_none() {
                return Err(ConfigError::Parse {
                    path: self.path.clone(),
                    message: "errors.thermal: the errors follow the temperature, but the config has no [temperature] for them to follow".into(),
                });
            }
        }
        c.check("geometry.accel_delay_s", g.accel_delay_s, g.accel_delay_s.abs() <= MAX_ACCEL_DELAY_S, "must be within +-0.1 s")?;
        if let Some(align) = self.navigation.align_seconds {
            c.positive("navigation.align_seconds", align)?;
        }
        let f = &self.filter;
        c.check("filter.measurement_interval_samples", f.measurement_interval_samples as f64, f.measurement_interval_samples >= 1, "must be >= 1")?;
        c.positive("filter.measurement_sigma_m_per_s", f.measurement_sigma_m_per_s)?;
        c.non_negative("filter.rotation_threshold_deg_per_s", f.rotation_threshold_deg_per_s)?;
        c.non_negative("filter.gyro_quantum_arcsec", f.gyro_quantum_arcsec)?;
        if let Some(v) = f.arw_deg_per_sqrt_h {
            c.non_negative("filter.arw_deg_per_sqrt_h", v)?;
        }
        if let Some(v) = f.vrw_ug_per_sqrt_hz {
            c.non_negative("filter.vrw_ug_per_sqrt_hz", v)?;
        }
        let s = &f.initial_sigma;
        for (axis, value) in s.attitude_deg.iter().enumerate() {
            c.positive(&format!("filter.initial_sigma.attitude_deg[{axis}]"), *value)?;
        }
        let sigma_fields = [
            ("velocity_m_per_s", s.velocity_m_per_s),
            ("gyro_bias_deg_per_h", s.gyro_bias_deg_per_h),
            ("accel_bias_ug", s.accel_bias_ug),
            ("gyro_scale_ppm", s.gyro_scale_ppm),
            ("gyro_misalignment_arcsec", s.gyro_misalignment_arcsec),
            ("accel_scale_ppm", s.accel_scale_ppm),
            ("accel_misalignment_arcsec", s.accel_misalignment_arcsec),
            ("accel_quadratic_micro_s2_per_m", s.accel_quadratic_micro_s2_per_m),
            ("inner_lever_arm_mm", s.inner_lever_arm_mm),
            ("accel_delay_us", s.accel_delay_us),
            ("rotation_centre_offset_mm", s.rotation_centre_offset_mm),
        ];
        for (field, value) in sigma_fields {
            c.positive(&format!("filter.initial_sigma.{field}"), value)?;
        }
        self.check_bias_instability()?;
        let passes = self.calibration.passes;
        if !passes.is_valid() {
            let (field, value) = ("calibration.passes".to_string(), passes.to_string());
            return Err(ConfigError::Range { path: c.path.to_path_buf(), field, value, reason: format!("must be in [1, {MAX_FIXED_PASSES}] or \"auto\"") });
        }
        Ok(())
    }

    /// A run that needs the gyro-bias pre-calibration ([`crate::calibration::Calibration::precalibrates`])
    /// must close the loop in its first filter pass (`[calibration] feedback = "navigation"`):
    /// open loop, that pass carries the pre-calibration's residual and every uncompensated error
    /// past the first-order model, and the result's sigma is not honest (the MEMS grade converged
    /// open loop with e^T P^-1 e of 2673 over 24). Checked with the command line's overrides
    /// applied (`--feedback`), before the run.
    pub fn check_precalibration_feedback(&self) -> Result<(), ConfigError> {
        let feedback = self.calibration.feedback;
        if feedback == Feedback::Navigation || !Calibration::precalibrates(self) {
            return Ok(());
        }
        let why = match self.calibration.gyro_bias_precalibration {
            Precalibration::On => "[calibration] gyro_bias_precalibration = \"on\" runs the coarse gyro-bias pre-calibration".to_string(),
            _ => format!(
                "[filter.initial_sigma] gyro_bias_deg_per_h = {} is past the small-angle limit, so the coarse gyro-bias pre-calibration runs",
                self.filter.initial_sigma.gyro_bias_deg_per_h
            ),
        };
        Err(ConfigError::Range {
            path: self.path.clone(),
            field: "calibration.feedback".into(),
            value: format!("{:?}", feedback.name()),
            reason: format!(
                "{why}, and its first pass must close the loop (feedback = \"navigation\", or --feedback navigation): open loop, the first pass carries \
the pre-calibration's residual and every uncompensated error past the first-order model, and the result's sigma is not honest (measured on the MEMS grade: e^T P^-1 e of 2673 for 24)"
            ),
        })
    }

    /// The filter's bias instability (`[filter] gyro_bias_instability_deg_per_h`,
    /// `accel_bias_instability_ug`, `bias_correlation_time_s`): either none of the three, or
    /// a correlation time with at least one non-zero 1-sigma. The correlation time must be
    /// at least [`MIN_CORRELATION_MEASUREMENT_INTERVALS`] measurement intervals (the
    /// filter's discretisation is first order in interval / correlation time).
    pub fn check_bias_instability(&self) -> Result<(), ConfigError> {
        let c = Checker { path: &self.path };
        let f = &self.filter;
        let sigmas = [("filter.gyro_bias_instability_deg_per_h", f.gyro_bias_instability_deg_per_h), ("filter.accel_bias_instability_ug", f.accel_bias_instability_ug)];
        for (field, value) in sigmas {
            if let Some(value) = value {
                c.non_negative(field, value)?;
            }
        }
        let absent = |field: &str, reason: &str| ConfigError::Range { path: self.path.clone(), field: field.into(), value: "absent".into(), reason: reason.into() };
        let any_sigma = sigmas.iter().any(|(_, v)| v.is_some());
        match f.bias_correlation_time_s {
            None if any_sigma => Err(absent(
                "filter.bias_correlation_time_s",
                "required with filter.gyro_bias_instability_deg_per_h or filter.accel_bias_instability_ug (command line: --bias-correlation-s)",
            )),
            None => Ok(()),
            Some(_) if !any_sigma => Err(absent(
                "filter.gyro_bias_instability_deg_per_h",
                "filter.bias_correlation_time_s is set but neither bias instability is (command line: --gyro-bias-instability, --accel-bias-instability)",
            )),
            Some(tau) => {
                let shortest = MIN_CORRELATION_MEASUREMENT_INTERVALS * f64::from(f.measurement_interval_samples) / self.sample_rate_hz;
                c.check(
                    "filter.bias_correlation_time_s",
                    tau,
                    tau >= shortest,
                    &format!("must be at least {MIN_CORRELATION_MEASUREMENT_INTERVALS} measurement intervals ({shortest} s): the filter's Gauss-Markov discretisation is first order in interval / correlation time"),
                )?;
                let zero = sigmas.iter().all(|(_, v)| v.unwrap_or(0.0) == 0.0);
                c.check(
                    "filter.gyro_bias_instability_deg_per_h",
                    f.gyro_bias_instability_deg_per_h.unwrap_or(0.0),
                    !zero,
                    "and filter.accel_bias_instability_ug are both zero: give at least one",
                )
            }
        }
    }

    /// A given gravity must lie within [`MAX_GRAVITY_ANOMALY_M_S2`] of normal gravity at the site.
    pub(super) fn check_gravity(&self, field: &str, gravity_m_s2: f64) -> Result<(), ConfigError> {
        let normal = self.normal_gravity_m_s2();
        let reason = format!("must be within {MAX_GRAVITY_ANOMALY_M_S2} m/s^2 (1000 mGal) of normal gravity at the site, {normal:.6} m/s^2");
        Checker { path: &self.path }.check(field, gravity_m_s2, (gravity_m_s2 - normal).abs() <= MAX_GRAVITY_ANOMALY_M_S2, &reason)
    }
}
