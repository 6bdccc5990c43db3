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
