//! Coarse multi-position gyro-bias pre-calibration ("pass 0"): the gyro biases from the Earth
//! rate seen in every dwell of the scheme, before the first alignment.
//!
//! A gyro bias `b_g` turns the first alignment's heading by `atan(b_g / (W cos L))`; past
//! ~15 deg the filter's small-angle error model fails ([`super::MAX_ALIGNMENT_HEADING_ERROR_DEG`]).
//! In dwell `k` the gyros see `m_k = C_{b0}^{bk} w_ie^{b0} + b_g` (+ `dKg` times the Earth rate),
//! where `C_{b0}^{bk} = (C_b^p)_k^T (C_b^p)_0` is the turntable's nominal rotation between
//! dwell 0 and dwell k (from the scheme: the table's encoders, not the gyros, whose scale
//! errors would enter) and `w_ie^{b0}` the Earth rate in dwell 0's body frame (unknown
//! heading). Least squares over all dwells gives the six unknowns (3 equations a dwell).
//!
//! **The dwell's mean rate on a swinging base.** The plain mean of the gyro output is wrong on
//! a swinging base: the swing's coning (pitch and roll a quarter period apart) adds
//! `~A^2 w / 2` (measured: 35 to 99 deg/h on the paper's 2 deg, 8 s swing). So each dwell's
//! attitude `q(t) = C_{b(t)}^{b(s)}` is integrated from the increments (with the two-sample
//! coning term), its rotation vector `psi(t) = log(C_{b(t)}^{b^})` taken against the dwell's
//! mean body frame `b^` (found by iteration: the Hann-weighted mean of `psi(t) - m (t - s)`
//! is zero), and the rate is the Hann-weighted mean of `d psi / dt`,
//! `m = -sum w'(u) psi(u) du / sum w(u) du` with `w(u) = sin^2(pi u / T)`: the swing's
//! periodic part leaks as `(P / T)^2`, its start and end values not at all.
//!
//! **1-sigma.** Per dwell and axis `sigma_k^2 = 1.5 N^2 / T_k + (sigma_dKg W)^2` (the Hann
//! slope of an angle random walk `N` over `T_k`; the scale-factor and misalignment prior times
//! the Earth rate, the neglected terms); the covariance `(H^T W H)^-1` is scaled up by the
//! residuals' chi-square per degree of freedom when above 1, and the neglected term is added
//! to the bias variance again, unaveraged (it is systematic).
//!
//! **Checks** (the data must follow the scheme): every dwell has its samples; the
//! accelerometers' up direction in each dwell is where the scheme's rotation puts dwell 0's
//! (within [`MAX_UP_MISMATCH_DEG`]); `|w_ie^{b0}|` is the Earth rate and its vertical part
//! `W sin L` (within [`MAX_EARTH_RATE_MISMATCH`] of `W`).

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

use serde::Deserialize;

use crate::maths::earth::Earth;
use crate::maths::units::{DEG, DEG_PER_H};
use crate::motion::scheme::{PieceMotion, Timeline};
use crate::stages::messages::NavSample;

/// When the gyro-bias pre-calibration runs (`[calibration] gyro_bias_precalibration`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precalibration {
    /// When the gyro-bias prior passes the small-angle limit of the first alignment.
    #[default]
    Auto,
    /// Always.
    On,
    /// Never.
    Off,
}

/// Largest angle between a dwell's measured up direction and the scheme's, deg: far above the
/// accelerometer errors and the swing (a few mrad), far below any turntable step (90 deg).
pub const MAX_UP_MISMATCH_DEG: f64 = 5.0;
/// Largest mismatch of the estimated Earth rate (its magnitude and its vertical part) with the
/// site's, as a fraction of `W`.
pub const MAX_EARTH_RATE_MISMATCH: f64 = 0.2;
/// Fewest samples a dwell must have, as a fraction of its scheme length.
const MIN_DWELL_COVERAGE: f64 = 0.9;
/// Iterations of the dwell's mean frame (each shrinks the error by the swing angle, ~0.03).
const MEAN_FRAME_ITERATIONS: usize = 3;
/// The Hann slope's variance for a random walk of unit intensity over unit time:
/// `int w^2 / (int w)^2 = (3 T / 8) / (T / 2)^2`.
const HANN_SLOPE_VARIANCE: f64 = 1.5;
/// A sample belongs to a dwell if it lies within it up to this, s.
const TIME_TOLERANCE_S: f64 = 1e-9;

/// Why the pre-calibration could not give an estimate.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PrecalibrationError {
    #[error("gyro-bias pre-calibration: dwell {number} of the scheme ({start_s:.1}-{end_s:.1} s) has {covered_s:.1} s of data: the data does not cover the scheme", number = index + 1)]
    MissingDwell { index: usize, start_s: f64, end_s: f64, covered_s: f64 },
    #[error("gyro-bias pre-calibration: in dwell {number} of the scheme ({start_s:.1} s) the accelerometers' up direction is {angle_deg:.1} deg from where the scheme's rotations put it \
(limit {MAX_UP_MISMATCH_DEG} deg): the data does not follow the scheme (another scheme file, or the table turned otherwise)", number = index + 1)]
    SchemeMismatch { index: usize, start_s: f64, angle_deg: f64 },
    #[error(
        "gyro-bias pre-calibration: the Earth rate from the dwells is {magnitude_deg_per_h:.2} deg/h with a vertical part of {vertical_deg_per_h:.2} deg/h, \
the site's is {expected_deg_per_h:.2} and {expected_vertical_deg_per_h:.2} (W sin L): the data does not follow the scheme or the site's latitude is wrong"
    )]
    EarthRate { magnitude_deg_per_h: f64, vertical_deg_per_h: f64, expected_deg_per_h: f64, expected_vertical_deg_per_h: f64 },
    #[error("gyro-bias pre-calibration: the scheme's dwells do not determine the gyro biases (fewer than two distinct positions)")]
    Unobservable,
}

/// A dwell of the scheme: its time span and the nominal rotation `C_{b0}^{bk}`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DwellPlan {
    pub start_s: f64,
    pub end_s: f64,
    /// `C_{b0}^{bk} = (C_b^p)_k^T (C_b^p)_0`.
    pub c_b0_bk: Matrix3<f64>,
}

/// What the pre-calibration needs: the scheme's dwells, the site, the noise and the prior of
/// the neglected terms.
#[derive(Clone, Debug, PartialEq)]
pub struct PrecalibrationPlan {
    pub dwells: Vec<DwellPlan>,
    pub earth: Earth,
    /// Gyro angle random walk `N`, rad/sqrt(s).
    pub arw_rad_per_sqrt_s: f64,
    /// 1-sigma of the gyro scale factors and misalignments (the larger), rad/rad.
    pub gyro_matrix_sigma: f64,
}

/// One dwell's measured means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DwellMean {
    /// Mean rate in the dwell's mean body frame, rad/s.
    pub w_ib_b: Vector3<f64>,
    /// Mean specific force, m/s^2.
    pub f_b: Vector3<f64>,
    /// Length of the data in the dwell, s.
    pub duration_s: f64,
}

/// The pre-calibration's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrecalibrationEstimate {
    /// Gyro bias `b_g`, rad/s.
    pub gyro_bias_rad_per_s: Vector3<f64>,
    /// Its 1-sigma, rad/s.
    pub gyro_bias_sigma_rad_per_s: Vector3<f64>,
    /// The Earth rate in dwell 0's body frame, rad/s.
    pub w_ie_b0: Vector3<f64>,
    /// Dwells used.
    pub dwells: usize,
    /// Residual chi-square per degree of freedom.
    pub chi2_per_dof: f64,
}

impl PrecalibrationPlan {
    /// The plan of a scheme's timeline: every still piece is a dwell.
    pub fn new(timeline: &Timeline, earth: Earth, arw_rad_per_sqrt_s: f64, gyro_matrix_sigma: f64) -> Self {
        let still = timeline.pieces.iter().filter(|p| p.motion == PieceMotion::Still);
        let c_bp_0 = still.clone().next().map_or_else(Matrix3::identity, |p| p.c_bp_start);
        let dwells = still.map(|p| DwellPlan { start_s: p.start_s, end_s: p.end_s, c_b0_bk: p.c_bp_start.transpose() * c_bp_0 }).collect();
        PrecalibrationPlan { dwells, earth, arw_rad_per_sqrt_s, gyro_matrix_sigma }
    }

    /// Per-axis variance of a dwell's mean rate of length `duration_s`, (rad/s)^2.
    fn dwell_variance(&self, duration_s: f64) -> f64 {
        HANN_SLOPE_VARIANCE * self.arw_rad_per_sqrt_s.powi(2) / duration_s.max(f64::MIN_POSITIVE) + self.neglected_variance()
    }

    /// `(sigma_dKg W)^2`: the neglected scale and misalignment terms, (rad/s)^2.
    fn neglected_variance(&self) -> f64 {
        (self.gyro_matrix_sigma * self.earth.w_ie_n.norm()).powi(2)
    }

    /// The gyro-bias 1-sigma the plan predicts (no data: nominal dwell lengths), rad/s, the
    /// largest axis; `None` if the dwells do not determine it.
    pub fn predicted_bias_sigma_rad_per_s(&self) -> Option<f64> {
        let (information, _) = self.normal_equations(self.dwells.iter().map(|d| (d, d.end_s - d.start_s, Vector3::zeros())));
        let covariance = information.try_inverse()?;
        Some((3..6).map(|i| (covariance[(i, i)] + self.neglected_variance()).sqrt()).fold(0.0, f64::max))
    }

    /// `H^T W H` and `H^T W m` over the dwells `(plan, length, mean rate)`, `H_k = [C_{b0}^{bk}  I]`.
    fn normal_equations<'a>(&self, dwells: impl Iterator<Item = (&'a DwellPlan, f64, Vector3<f64>)>) -> (SMatrix<f64, 6, 6>, SVector<f64, 6>) {
        let mut information = SMatrix::<f64, 6, 6>::zeros();
        let mut vector = SVector::<f64, 6>::zeros();
        for (plan, duration_s, m) in dwells {
            let h = design(&plan.c_b0_bk);
            let weight = 1.0 / self.dwell_variance(duration_s);
            information += weight * h.transpose() * h;
            vector += weight * h.transpose() * m;
        }
        (information, vector)
    }
}

/// `H_k = [C_{b0}^{bk}  I]`.
fn design(c_b0_bk: &Matrix3<f64>) -> SMatrix<f64, 3, 6> {
    let mut h = SMatrix::<f64, 3, 6>::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(c_b0_bk);
    h.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
    h
}

/// The samples of the dwell being filled.
#[derive(Clone, Debug, Default)]
struct DwellBuffer {
    /// Sample end times, s, and `C_{b(t)}^{b(s)}` after each.
    attitudes: Vec<(f64, UnitQuaternion<f64>)>,
    start_s: Option<f64>,
    end_s: f64,
    dvel_sum: Vector3<f64>,
    previous_dtheta: Option<Vector3<f64>>,
    samples: u64,
}

impl DwellBuffer {
    fn add(&mut self, nav: &NavSample) {
        let start = nav.time_s - nav.dt_s;
        let dtheta = Vector3::from(nav.dtheta_rad);
        // The two-sample coning term `dtheta_{k-1} x dtheta_k / 12`.
        let rotation = dtheta + self.previous_dtheta.map_or_else(Vector3::zeros, |previous| previous.cross(&dtheta) / 12.0);
        let attitude = self.attitudes.last().map_or_else(UnitQuaternion::identity, |(_, q)| *q) * UnitQuaternion::from_scaled_axis(rotation);
        self.start_s.get_or_insert(start);
        self.attitudes.push((nav.time_s, attitude));
        self.end_s = nav.time_s;
        self.dvel_sum += Vector3::from(nav.dvel_m_per_s);
        self.previous_dtheta = Some(dtheta);
        self.samples += 1;
    }

    /// The dwell's mean rate in its mean body frame and mean specific force.
    fn mean(&self) -> DwellMean {
        let start_s = self.start_s.unwrap_or(self.end_s);
        let length = self.end_s - start_s;
        let hann = |u: f64| (std::f64::consts::PI * u / length).sin().powi(2);
        let hann_rate = |u: f64| std::f64::consts::PI / length * (std::f64::consts::TAU * u / length).sin();
        let weight_sum: f64 = self.attitudes.iter().map(|(t, _)| hann(t - start_s)).sum();
        // C_{b^}^{b(s)}: the mean frame against the dwell's first.
        let mut mean_frame = UnitQuaternion::identity();
        let mut rate = Vector3::zeros();
        for _ in 0..MEAN_FRAME_ITERATIONS {
            let inverse = mean_frame.inverse();
            let psi = |q: &UnitQuaternion<f64>| (inverse * q).scaled_axis();
            rate = -self.attitudes.iter().map(|(t, q)| hann_rate(t - start_s) * psi(q)).sum::<Vector3<f64>>() / weight_sum;
            let offset = self.attitudes.iter().map(|(t, q)| hann(t - start_s) * (psi(q) - rate * (t - start_s))).sum::<Vector3<f64>>() / weight_sum;
            mean_frame *= UnitQuaternion::from_scaled_axis(offset);
        }
        DwellMean { w_ib_b: rate, f_b: self.dvel_sum / length.max(f64::MIN_POSITIVE), duration_s: length }
    }
}

/// The pre-calibration as a per-sample stage: feed it every navigation sample of pass 0
/// ([`Self::process`], the compensated increments), then [`Self::finish`].
#[derive(Clone, Debug)]
pub struct GyroBiasPrecalibration {
    plan: PrecalibrationPlan,
    /// Index of the dwell being filled.
    current: usize,
    buffer: DwellBuffer,
    means: Vec<(DwellMean, u64)>,
}

impl GyroBiasPrecalibration {
    /// A pre-calibration before its first sample.
    pub fn new(plan: PrecalibrationPlan) -> Self {
        GyroBiasPrecalibration { plan, current: 0, buffer: DwellBuffer::default(), means: Vec::new() }
    }

    /// Takes one sample: kept if it lies inside the current dwell; a sample past the dwell's
    /// end closes it.
    pub fn process(&mut self, nav: &NavSample) {
        let start = nav.time_s - nav.dt_s;
        while let Some(dwell) = self.plan.dwells.get(self.current) {
            if start + TIME_TOLERANCE_S < dwell.start_s {
                return; // between dwells: the table turns
            }
            if nav.time_s <= dwell.end_s + TIME_TOLERANCE_S {
                self.buffer.add(nav);
                return;
            }
            self.close_dwell();
        }
    }

    fn close_dwell(&mut self) {
        let buffer = std::mem::take(&mut self.buffer);
        self.means.push((buffer.mean(), buffer.samples));
        self.current += 1;
    }

    /// The estimate from every dwell, or why there is none.
    pub fn finish(mut self) -> Result<PrecalibrationEstimate, PrecalibrationError> {
        while self.current < self.plan.dwells.len() {
            self.close_dwell();
        }
        let plan = &self.plan;
        for (index, (dwell, (mean, samples))) in plan.dwells.iter().zip(&self.means).enumerate() {
            if *samples < 2 || mean.duration_s < MIN_DWELL_COVERAGE * (dwell.end_s - dwell.start_s) {
                return Err(PrecalibrationError::MissingDwell { index, start_s: dwell.start_s, end_s: dwell.end_s, covered_s: mean.duration_s });
            }
        }
        let up = |mean: &DwellMean| mean.f_b.normalize();
        let up_0 = up(&self.means[0].0);
        for (index, (dwell, (mean, _))) in plan.dwells.iter().zip(&self.means).enumerate() {
            let angle_deg = (dwell.c_b0_bk * up_0).angle(&up(mean)) / DEG;
            if angle_deg.is_nan() || angle_deg > MAX_UP_MISMATCH_DEG {
                return Err(PrecalibrationError::SchemeMismatch { index, start_s: dwell.start_s, angle_deg });
            }
        }
        let (information, vector) = plan.normal_equations(plan.dwells.iter().zip(&self.means).map(|(d, (m, _))| (d, m.duration_s, m.w_ib_b)));
        let covariance = information.try_inverse().ok_or(PrecalibrationError::Unobservable)?;
        let x = covariance * vector;
        let chi2: f64 =
            plan.dwells.iter().zip(&self.means).map(|(d, (m, _))| (m.w_ib_b - design(&d.c_b0_bk) * x).norm_squared() / plan.dwell_variance(m.duration_s)).sum();
        let dof = (3 * self.means.len()).saturating_sub(6).max(1) as f64;
        let chi2_per_dof = chi2 / dof;
        let scale = chi2_per_dof.max(1.0);
        let w_ie_b0 = x.fixed_rows::<3>(0).into_owned();
        let rate = plan.earth.w_ie_n.norm();
        let vertical = w_ie_b0.dot(&up_0);
        if (w_ie_b0.norm() - rate).abs() > MAX_EARTH_RATE_MISMATCH * rate || (vertical - plan.earth.w_ie_n.z).abs() > MAX_EARTH_RATE_MISMATCH * rate {
            return Err(PrecalibrationError::EarthRate {
                magnitude_deg_per_h: w_ie_b0.norm() / DEG_PER_H,
                vertical_deg_per_h: vertical / DEG_PER_H,
                expected_deg_per_h: rate / DEG_PER_H,
                expected_vertical_deg_per_h: plan.earth.w_ie_n.z / DEG_PER_H,
            });
        }
        Ok(PrecalibrationEstimate {
            gyro_bias_rad_per_s: x.fixed_rows::<3>(3).into_owned(),
            gyro_bias_sigma_rad_per_s: Vector3::from_fn(|i, _| (scale * covariance[(3 + i, 3 + i)] + plan.neglected_variance()).sqrt()),
            w_ie_b0,
            dwells: self.means.len(),
            chi2_per_dof,
        })
    }
}
