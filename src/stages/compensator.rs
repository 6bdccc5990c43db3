//! The compensator stage: raw IMU samples in, compensated samples out, with the exact
//! inverse of the sensor error model (SPEC section 2) on the mean rate and mean
//! specific force of each interval.

use nalgebra::{Matrix3, Vector3};

use crate::errors::{NoRealRoot, SensorErrors};
use crate::messages::ImuSample;

/// Applies a parameter set to IMU samples.
///
/// ```
/// use sinscal::compensator::Compensator;
/// use sinscal::errors::SensorErrors;
/// use sinscal::messages::ImuSample;
/// let compensator = Compensator::new(SensorErrors::zero());
/// let raw = ImuSample { seq: 0, time_s: 0.01, dt_s: 0.01, dtheta_rad: [1e-6; 3], dvel_m_per_s: [0.0, 0.0, 0.098] };
/// assert_eq!(compensator.process(&raw), raw);
/// ```
#[derive(Clone, Debug)]
pub struct Compensator {
    errors: SensorErrors,
    gyro_inverse: Matrix3<f64>,
}

impl Compensator {
    /// A compensator for the parameter set `errors`.
    pub fn new(errors: SensorErrors) -> Self {
        Compensator { gyro_inverse: errors.gyro_inverse(), errors }
    }

    /// The parameter set applied.
    pub fn errors(&self) -> &SensorErrors {
        &self.errors
    }

    /// Compensate one sample: `w = (I + dKg)^-1 (w~ - Bg)`, and `f` the exact root of
    /// `f~ = Ba + (I + dKa) f + Da .* f.^2`, each on the interval means.
    pub fn process(&self, raw: &ImuSample) -> ImuSample {
        self.compensate(raw, |f| Ok(self.errors.compensate_specific_force(f))).unwrap_or(*raw)
    }

    /// [`Self::process`], refusing a specific force whose quadratic has no real root
    /// instead of clamping it (for recorded data, where it means the calibration does
    /// not fit).
    pub fn process_checked(&self, raw: &ImuSample) -> Result<ImuSample, NoRealRoot> {
        self.compensate(raw, |f| self.errors.try_compensate_specific_force(f))
    }

    fn compensate(&self, raw: &ImuSample, solve: impl Fn(&Vector3<f64>) -> Result<Vector3<f64>, NoRealRoot>) -> Result<ImuSample, NoRealRoot> {
        let dt = raw.dt_s;
        let w_measured = Vector3::from(raw.dtheta_rad) / dt;
        let f_measured = Vector3::from(raw.dvel_m_per_s) / dt;
        let w = self.gyro_inverse * (w_measured - self.errors.gyro_bias_rad_per_s);
        let f = solve(&f_measured)?;
        Ok(ImuSample { dtheta_rad: (w * dt).into(), dvel_m_per_s: (f * dt).into(), ..*raw })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::errors::ParameterSet;

    /// Corrupting a sample with a parameter set (ten times the paper's preset) and
    /// compensating it with the same set gives the sample back, to rounding.
    #[test]
    fn compensate_undoes_corrupt_on_samples() {
        let preset = ParameterSet::paper_preset().to_array().map(|v| 10.0 * v);
        let errors = SensorErrors::from_parameters(&ParameterSet::from_array(&preset));
        let compensator = Compensator::new(errors);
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
            };
            let back = compensator.process(&raw);
            let (dtheta, dvel) = (Vector3::from(back.dtheta_rad), Vector3::from(back.dvel_m_per_s));
            assert!((dtheta - w * dt).amax() < 1e-15 * (w * dt).amax().max(1e-3 * dt), "sample {k}: dtheta {dtheta:?}");
            assert!((dvel - f * dt).amax() < 1e-14 * (f * dt).amax(), "sample {k}: dvel {dvel:?}");
            assert_eq!((back.seq, back.time_s, back.dt_s), (raw.seq, raw.time_s, raw.dt_s));
        }
    }
}
