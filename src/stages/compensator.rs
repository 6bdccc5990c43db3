//! The compensator stage: raw IMU samples in, compensated samples out, with the exact
//! inverse of the sensor error model (docs/src/design.md, "The sensor error model") on the mean rate and mean
//! specific force of each interval.
//!
//! With a geometry ([`ImuGeometry`], the extended model), after that inverse:
//! 1. the time offset: the stream that is ahead is delayed by `|tau|` (the gyros when the
//!    accelerometers are late, `tau > 0`), so both cover the same intervals. With the
//!    angle (or velocity) integral interpolated through the last three sample boundaries,
//!    the increment over `(t_{k-1} - d, t_k - d]` is `x_k - (d / dt) (x_k - x_{k-1})`
//!    (`x` the increments): causal, exact for a quadratic integral, and its local error
//!    does not accumulate (the sum over samples telescopes);
//! 2. the size effect: `f_i -= e_i^T (dW + W^2) rho_i` for i = x, y, with `W = [w x]` of
//!    the sample's mean rate and `dW` from the rate at the interval's ends, each
//!    extrapolated from the last three means ([`rate_at_end`]), so that the
//!    velocity this removes, `int dW rho dt = [(w(t_k) - w(t_{k-1})) x] rho`, telescopes too.
//!    Being causal, this rate is not the estimator's (centred, [`crate::stages::rate`]); the estimator
//!    adds back the velocity by which the two differ, so its model matches these data.

use nalgebra::{Matrix3, Vector3};

use crate::maths::attitude::skew;
use crate::model::errors::{compensate_rate_with_g_sensitivity, NoRealRoot, SensorErrors};
use crate::model::geometry::ImuGeometry;
use crate::model::layout::THERMAL_STATE_COUNT;
use crate::model::thermal::ThermalModel;
use crate::stages::messages::{ImuSample, NO_TEMPERATURE_C};

/// What the geometry compensation remembers: the last two samples (`[k-1, k-2]`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct History {
    /// Mean rate and specific force after the error-model inverse, before the time shift.
    w: [Vector3<f64>; 2],
    f: [Vector3<f64>; 2],
    /// Time-aligned mean rates.
    w_aligned: [Vector3<f64>; 2],
    /// Rate extrapolated to the end of the previous interval.
    w_end: Vector3<f64>,
}

/// The increment mean over the interval delayed by `delay_s` (`0 <= d < dt`), from the
/// cubic through the integral's last four sample boundaries: with `r = d / dt`,
/// `x_k (1 - 3r/2 + r^2/2) + x_{k-1} (2r - r^2) + x_{k-2} (r^2/2 - r/2)`. Its error in the
/// mean is `d dt^2 x^(3) / 3` (the quadratic's would be `d dt x'' / 2`: at the turntable's
/// ramps 50 times larger, enough to bias the gyro scale factors by 1e-2 %).
fn delayed(x: Vector3<f64>, previous: &[Vector3<f64>; 2], delay_s: f64, dt: f64) -> Vector3<f64> {
    let r = delay_s / dt;
    x * (1.0 - 1.5 * r + 0.5 * r * r) + previous[0] * (2.0 * r - r * r) + previous[1] * (0.5 * r * r - 0.5 * r)
}

/// The rate at the end of the latest interval from the last three interval means (newest
/// first), exact for a quadratic rate: `(11 w_k - 7 w_{k-1} + 2 w_{k-2}) / 6`.
pub fn rate_at_end(w: &Vector3<f64>, previous: &[Vector3<f64>; 2]) -> Vector3<f64> {
    (11.0 * w - 7.0 * previous[0] + 2.0 * previous[1]) / 6.0
}

/// Applies a parameter set to IMU samples.
///
/// ```
/// use sinscal::stages::compensator::Compensator;
/// use sinscal::model::errors::SensorErrors;
/// use sinscal::stages::messages::ImuSample;
/// let mut compensator = Compensator::new(SensorErrors::zero());
/// let raw = ImuSample { seq: 0, time_s: 0.01, dt_s: 0.01, dtheta_rad: [1e-6; 3], dvel_m_per_s: [0.0, 0.0, 0.098], ..ImuSample::default() };
/// assert_eq!(compensator.process(&raw), raw);
/// ```
#[derive(Clone, Debug)]
pub struct Compensator {
    /// The parameter set at the thermal model's reference temperature (the set, without one).
    errors: SensorErrors,
    /// How the parameters change with temperature, when the calibration has a thermal model.
    thermal: Option<ThermalModel>,
    /// The parameter set applied to the last sample and `(I + dKg)^-1` of it, with the
    /// temperature it was evaluated at (the same temperature needs no new inverse).
    applied: SensorErrors,
    applied_temperature_c: f64,
    gyro_inverse: Matrix3<f64>,
    geometry: ImuGeometry,
    /// The gyros' g-sensitivity `G`, rad/s per m/s^2, when the calibration has one.
    g_sensitivity: Option<Matrix3<f64>>,
    previous: Option<History>,
}

impl Compensator {
    /// A compensator for the parameter set `errors`.
    pub fn new(errors: SensorErrors) -> Self {
        Compensator {
            gyro_inverse: errors.gyro_inverse(),
            errors,
            thermal: None,
            applied: errors,
            applied_temperature_c: NO_TEMPERATURE_C,
            geometry: ImuGeometry::default(),
            g_sensitivity: None,
            previous: None,
        }
    }

    /// The same compensator, applying the parameter set at each sample's temperature:
    /// `p(T) = p(T_ref) + sum_k c_k (T - T_ref)^k` ([`ThermalModel`]; the set given to
    /// [`Self::new`] is `p(T_ref)`). A sample without a temperature ([`NO_TEMPERATURE_C`]) gets
    /// `p(T_ref)`: the commands refuse a thermal calibration for a recording without one.
    pub fn with_thermal(self, thermal: ThermalModel) -> Self {
        Compensator { thermal: Some(thermal), applied_temperature_c: NO_TEMPERATURE_C, ..self }
    }

    /// [`Self::with_thermal`] of the filter's thermal states `k` ([`ThermalModel::linear`]); the
    /// same compensator when they are all zero (a first pass), so it costs nothing there.
    pub fn with_linear_thermal(self, reference_c: f64, k: &[f64; THERMAL_STATE_COUNT]) -> Self {
        if k.iter().all(|v| *v == 0.0) {
            return self;
        }
        self.with_thermal(ThermalModel::linear(reference_c, k))
    }

    /// The thermal model applied, if any.
    pub fn thermal(&self) -> Option<&ThermalModel> {
        self.thermal.as_ref()
    }

    /// The same compensator, also removing the gyros' g-sensitivity `G` (rad/s per m/s^2):
    /// the specific force is compensated first, then `w = (I + dKg)^-1 (w~ - Bg - G f)`.
    pub fn with_gyro_g_sensitivity(self, g_sensitivity: Matrix3<f64>) -> Self {
        Compensator { g_sensitivity: (g_sensitivity != Matrix3::zeros()).then_some(g_sensitivity), ..self }
    }

    /// The same compensator, also undoing the time offset and the size effect of `geometry`
    /// (the rotation-centre offset is the estimator's: it changes no sample).
    pub fn with_geometry(self, geometry: ImuGeometry) -> Self {
        Compensator { geometry, previous: None, ..self }
    }

    /// The geometry applied.
    pub fn geometry(&self) -> &ImuGeometry {
        &self.geometry
    }

    /// Apply `errors` from the next sample on (closed-loop feedback within a pass); the
    /// geometry and its sample history stay.
    pub fn set_errors(&mut self, errors: SensorErrors) {
        self.gyro_inverse = errors.gyro_inverse();
        self.errors = errors;
        self.applied = errors;
        self.applied_temperature_c = NO_TEMPERATURE_C;
    }

    /// The parameter set for a sample at `temperature_c` (the set itself without a thermal
    /// model or a temperature), with `(I + dKg)^-1` of it kept for the next sample.
    fn errors_at(&mut self, temperature_c: f64) -> SensorErrors {
        match &self.thermal {
            Some(thermal) if temperature_c.is_finite() && temperature_c != self.applied_temperature_c => {
                self.applied = thermal.errors_at(&self.errors, temperature_c);
                self.gyro_inverse = self.applied.gyro_inverse();
                self.applied_temperature_c = temperature_c;
            }
            Some(_) if temperature_c.is_finite() => {}
            _ if self.applied_temperature_c.is_finite() || self.applied != self.errors => {
                self.applied = self.errors;
                self.gyro_inverse = self.errors.gyro_inverse();
                self.applied_temperature_c = NO_TEMPERATURE_C;
            }
            _ => {}
        }
        self.applied
    }

    /// The parameter set applied.
    pub fn errors(&self) -> &SensorErrors {
        &self.errors
    }

    /// Compensate one sample: `w = (I + dKg)^-1 (w~ - Bg)`, and `f` the exact root of
    /// `f~ = Ba + (I + dKa) f + Da .* f.^2`, each on the interval means.
    pub fn process(&mut self, raw: &ImuSample) -> ImuSample {
        let errors = self.errors_at(raw.temperature_c);
        self.compensate(raw, &errors, |f| Ok(errors.compensate_specific_force(f))).unwrap_or(*raw)
    }

    /// [`Self::process`], refusing a specific force whose quadratic has no real root
    /// instead of clamping it (for recorded data, where it means the calibration does
    /// not fit).
    pub fn process_checked(&mut self, raw: &ImuSample) -> Result<ImuSample, NoRealRoot> {
        let errors = self.errors_at(raw.temperature_c);
        self.compensate(raw, &errors, |f| errors.try_compensate_specific_force(f))
    }

    fn compensate(&mut self, raw: &ImuSample, errors: &SensorErrors, solve: impl Fn(&Vector3<f64>) -> Result<Vector3<f64>, NoRealRoot>) -> Result<ImuSample, NoRealRoot> {
        let dt = raw.dt_s;
        let w_measured = Vector3::from(raw.dtheta_rad) / dt;
        let f_measured = Vector3::from(raw.dvel_m_per_s) / dt;
        let f = solve(&f_measured)?;
        let w = match &self.g_sensitivity {
            None => self.gyro_inverse * (w_measured - errors.gyro_bias_rad_per_s),
            Some(g) => compensate_rate_with_g_sensitivity(errors, &self.gyro_inverse, g, &w_measured, &f),
        };
        let (w, f) = if self.geometry.is_ideal() { (w, f) } else { self.undo_geometry(w, f, dt) };
        Ok(ImuSample { dtheta_rad: (w * dt).into(), dvel_m_per_s: (f * dt).into(), ..*raw })
    }

    /// Steps 1 and 2 of the module doc on the means `w`, `f` of one sample.
    fn undo_geometry(&mut self, w: Vector3<f64>, f: Vector3<f64>, dt: f64) -> (Vector3<f64>, Vector3<f64>) {
        let g = self.geometry;
        // The first sample (still, at the start of a scheme) has no history: repeat it.
        let h = self.previous.unwrap_or(History { w: [w; 2], f: [f; 2], w_aligned: [w; 2], w_end: w });
        let (w_aligned, f_aligned) = match g.accel_delay_s {
            d if d > 0.0 => (delayed(w, &h.w, d, dt), f),
            d => (w, delayed(f, &h.f, -d, dt)),
        };
        let w_end = rate_at_end(&w_aligned, &h.w_aligned);
        let w_skew = skew(&w_aligned);
        let lever = skew(&((w_end - h.w_end) / dt)) + w_skew * w_skew;
        let mut f_out = f_aligned;
        for (axis, rho) in [(0, g.inner_lever_arm_x_m), (1, g.inner_lever_arm_y_m)] {
            f_out[axis] -= (lever * rho)[axis];
        }
        self.previous = Some(History { w: [w, h.w[0]], f: [f, h.f[0]], w_aligned: [w_aligned, h.w_aligned[0]], w_end });
        (w_aligned, f_out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The delay interpolation is exact for a cubic integral (a quadratic rate), and the
    /// rate extrapolation for a quadratic rate: both against the closed forms.
    #[test]
    fn delay_and_rate_extrapolation_are_exact_for_a_quadratic_rate() {
        let rate = |t: f64| Vector3::new(0.1 + 0.3 * t - 0.7 * t * t, -0.2 * t * t, 0.05);
        let integral = |t: f64| Vector3::new(0.1 * t + 0.15 * t * t - 0.7 / 3.0 * t.powi(3), -0.2 / 3.0 * t.powi(3), 0.05 * t);
        let (dt, delay) = (0.01, 5e-4);
        let t_k = 0.37;
        let mean = |end: f64| (integral(end) - integral(end - dt)) / dt;
        let shifted = delayed(mean(t_k), &[mean(t_k - dt), mean(t_k - 2.0 * dt)], delay, dt);
        let exact = (integral(t_k - delay) - integral(t_k - dt - delay)) / dt;
        assert!((shifted - exact).amax() < 1e-13, "{:e}", (shifted - exact).amax());
        let end = rate_at_end(&mean(t_k), &[mean(t_k - dt), mean(t_k - 2.0 * dt)]);
        assert!((end - rate(t_k)).amax() < 1e-12, "{:e}", (end - rate(t_k)).amax());
    }
    use crate::model::errors::ParameterSet;

    /// Corrupting a sample with a parameter set (ten times the paper's preset) and
    /// compensating it with the same set gives the sample back, to rounding.
    #[test]
    fn compensate_undoes_corrupt_on_samples() {
        let preset = ParameterSet::paper_preset().to_array().map(|v| 10.0 * v);
        let errors = SensorErrors::from_parameters(&ParameterSet::from_array(&preset));
        let mut compensator = Compensator::new(errors);
        let dt = 0.01;
        for k in 0..50 {
            let phase = k as f64 * 0.37;
            let w = Vector3::new(0.2 * phase.sin(), -0.1 * phase.cos(), 0.05 + 0.3 * (2.0 * phase).sin());
            let f = Vector3::new(3.0 * phase.cos(), -2.0 * phase.sin(), 9.8 * (0.5 * phase).cos());
            let raw = ImuSample {
                seq: k,
                time_s: (k + 1) as f64 * dt,
                dt_s: dt,
                dtheta_rad: (errors.corrupt_rate(&w) * dt).into(),
                dvel_m_per_s: (errors.corrupt_specific_force(&f) * dt).into(),
                temperature_c: 25.0,
            };
            let back = compensator.process(&raw);
            let (dtheta, dvel) = (Vector3::from(back.dtheta_rad), Vector3::from(back.dvel_m_per_s));
            assert!((dtheta - w * dt).amax() < 1e-15 * (w * dt).amax().max(1e-3 * dt), "sample {k}: dtheta {dtheta:?}");
            assert!((dvel - f * dt).amax() < 1e-14 * (f * dt).amax(), "sample {k}: dvel {dvel:?}");
            assert_eq!((back.seq, back.time_s, back.dt_s), (raw.seq, raw.time_s, raw.dt_s));
        }
    }

    /// With a thermal model, each sample is compensated with the parameters at its own
    /// temperature: corrupting with `p(T)` and compensating gives the sample back, and a
    /// sample without a temperature gets `p(T_ref)`.
    #[test]
    fn a_thermal_model_applies_the_parameters_at_each_sample_s_temperature() {
        use crate::model::layout::THERMAL_STATE_COUNT;
        use crate::model::thermal::ThermalModel;
        let base = SensorErrors::from_parameters(&ParameterSet::paper_preset());
        let k: [f64; THERMAL_STATE_COUNT] = std::array::from_fn(|i| [1e-8, 2e-5, 3e-6, 4e-6][i / 3] * (1.0 + i as f64 % 3.0));
        let thermal = ThermalModel::linear(25.0, &k);
        let mut compensator = Compensator::new(base).with_thermal(thermal.clone());
        let dt = 0.01;
        let (w, f) = (Vector3::new(0.1, -0.2, 0.3), Vector3::new(1.0, -2.0, 9.0));
        for (seq, temperature_c) in [20.0, 20.0, 31.5, f64::NAN, 40.0].into_iter().enumerate() {
            let errors = if temperature_c.is_nan() { base } else { thermal.errors_at(&base, temperature_c) };
            let raw = ImuSample {
                seq: seq as u64,
                time_s: (seq + 1) as f64 * dt,
                dt_s: dt,
                dtheta_rad: (errors.corrupt_rate(&w) * dt).into(),
                dvel_m_per_s: (errors.corrupt_specific_force(&f) * dt).into(),
                temperature_c,
            };
            let back = compensator.process(&raw);
            assert!((Vector3::from(back.dtheta_rad) / dt - w).amax() < 1e-14, "at {temperature_c} C: {:?}", back.dtheta_rad);
            assert!((Vector3::from(back.dvel_m_per_s) / dt - f).amax() < 1e-13, "at {temperature_c} C: {:?}", back.dvel_m_per_s);
            let plain = Compensator::new(base).process(&raw);
            assert_eq!(temperature_c.is_nan() || temperature_c == 25.0, plain == back, "at {temperature_c} C the model must change the sample");
        }
    }
}
