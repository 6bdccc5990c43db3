//! Multi-pose calibration: the sensor errors from still poses and the motion between them,
//! with no turntable, no scheme and no Earth rate (hand-placed MEMS recordings).
//!
//! The model is sinscal's forward error model (docs/src/design.md, "The sensor error model") plus, optionally, the gyros'
//! sensitivity to specific force `G` (3 x 3, rad/s per m/s^2):
//!
//! ```text
//! w~ = Bg + (I + dKg) w + G f        f~ = Ba + (I + dKa) f + Da .* f.^2
//! ```
//!
//! so the result is an ordinary parameter set whose compensation is the exact inverse
//! ([`SensorErrors::compensate_specific_force`]) followed by
//! `w = (I + dKg)^-1 (w~ - Bg - G f)` with the compensated `f`.
//!
//! Three groups of residuals, over the poses `p` (means over the pose, compensated with the
//! current parameters) and the pairs of consecutive poses:
//!
//! ```text
//! accelerometers  r_a,p = |f_p| - g                          (1 per pose)
//! still rates     r_s,p = mean over pose p of w              (3 per pose)
//! gravity carried r_d,p = u_{p+1} x (C_{p,p+1}^T u_p)        (3 per pair, 2 independent)
//! ```
//!
//! `u_p = f_p / |f_p|`, and `C_{p,p+1}` the attitude of the body at the start of pose `p+1`
//! relative to the end of pose `p` (both still, so any instant of a pose has its attitude),
//! integrated from the compensated rates sample by sample (`q <- q (x) q(w_k dt_k)`); no
//! sample is then in both a still rate and a carried gravity, whose noises would be correlated.
//! Poses the accelerometers alone found (the gyros may move in them) carry it from mid-pose
//! to mid-pose instead ([`MultiPoseSettings::poses_still_for_gyros`]). The Earth rate is left
//! out (under 0.03 deg over a hand move; a MEMS gyro's noise and bias dwarf it), so nothing
//! depends on the heading or gyrocompassing. `g` is the site's gravity.
//!
//! Levenberg-Marquardt minimises `sum_groups r_g^T r_g / s_g^2` over the free parameters with a
//! forward-difference Jacobian `J`. Each group's scale `s_g` comes from its residuals at the
//! solution, `s_g^2 = r_g^T r_g / (m_g - h_g)`: `m_g` the group's independent residuals, `h_g`
//! its leverage (how many of the parameters it determines, the diagonal of `J H^-1 J^T` summed
//! over its rows; the accelerometers' `|f| = g` alone determines their dozen). When the white
//! noise explains that scatter (below its 97.5 % chi-square point; the noise's own scale is
//! known from the samples within the poses) the noise's scale is taken, as a scatter over a
//! few degrees of freedom is small by chance as often as not. The fit is repeated with the new
//! scales until they settle. The covariance is `P = (J^T W J)^-1`, `W = diag(1 / s_g^2)`; over
//! 30 noise seeds of a simulated 18-pose MEMS session its mean `e^T P^-1 e` over the 33 is
//! 31.35, inside the 95 % band [30.16, 35.97] (`tests/multipose_monte_carlo.rs`). Poses the
//! accelerometers alone found keep a share of the degrees of freedom in proportion to `m_g`
//! and the scatter's scale: their sigma is not shown honest.
//!
//! A parameter is NOT CALIBRATED (fixed at zero, left out of `P`) when the poses do not
//! determine it: its variance inflation `VIF_k = H_kk (H^-1)_kk` (`H = J^T W J`: how much
//! the others' uncertainty widens its sigma) exceeds [`MAX_VARIANCE_INFLATION`], or too few
//! residuals remain. The observability reported is `sqrt(1 - 1 / VIF_k)`: 0 when the data
//! determine the parameter independently of the others, near 1 when only a combination of it
//! with others is determined.

use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3};

use crate::calibration::poses::Pose;
use crate::maths::chi_square::chi_square_quantile;
use crate::model::errors::{compensate_rate_with_g_sensitivity, SensorErrors};
use crate::stages::messages::ImuSample;

/// Parameters in the fit's vector (SI): Ba, Ka, Ma (yx, zx, zy), Da, Bg, dKg (row-major), G (row-major).
pub const PARAMETER_COUNT: usize = 33;
const BA: usize = 0;
const KA: usize = 3;
const MA: usize = 6;
const DA: usize = 9;
const BG: usize = 12;
const DKG: usize = 15;
/// Index of the first g-sensitivity entry (`G`, row-major) in the fit's vector.
pub const G_SENSITIVITY_AT: usize = 24;
/// `(row, column)` of Ma_yx, Ma_zx, Ma_zy in dKa.
const MA_ENTRIES: [(usize, usize); 3] = [(1, 0), (2, 0), (2, 1)];
/// The fit's parameter names (the result's for the 24; `Gg_ij` the g-sensitivity of gyro i to f_j).
pub const PARAMETER_NAMES: [&str; PARAMETER_COUNT] = [
    "Ba_x", "Ba_y", "Ba_z", "Ka_x", "Ka_y", "Ka_z", "Ma_yx", "Ma_zx", "Ma_zy", "Da_x", "Da_y", "Da_z", "Bg_x", "Bg_y", "Bg_z", "Kg_x", "Mg_xy", "Mg_xz", "Mg_yx", "Kg_y",
    "Mg_yz", "Mg_zx", "Mg_zy", "Kg_z", "Gg_xx", "Gg_xy", "Gg_xz", "Gg_yx", "Gg_yy", "Gg_yz", "Gg_zx", "Gg_zy", "Gg_zz",
];
/// Forward-difference steps, SI, per parameter kind (about 1e-7 of each one's MEMS size
/// relative to the residuals' resolution).
const STEP: [f64; 7] = [1e-6, 1e-7, 1e-7, 1e-8, 1e-8, 1e-7, 1e-8];

/// Above this variance inflation a parameter is NOT CALIBRATED: its sigma is more than 100
/// times what the data would give it alone.
pub const MAX_VARIANCE_INFLATION: f64 = 1e4;
/// The chi-square point below which a group's scatter counts as the white noise's alone.
const WHITE_NOISE_QUANTILE: f64 = 0.975;
/// Rounds of rescaling the groups by their scatter.
const SCALE_ROUNDS: usize = 4;
/// Levenberg-Marquardt iterations per round, at most.
const MAX_ITERATIONS: usize = 50;

/// What to fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultiPoseSettings {
    /// The site's gravity, m/s^2.
    pub gravity_m_per_s2: f64,
    /// Fit the gyros' g-sensitivity `G` (MEMS gyros need it; ring-laser gyros have none).
    pub gyro_g_sensitivity: bool,
    /// The poses are still for the gyros too (found from the rates and the specific force, or
    /// given): the gravity is carried from one pose's end to the next one's start, so that no
    /// sample of a pose is in both its still rate and a carried gravity. `false` for poses the
    /// accelerometers alone found, in which the gyros may move: it is carried from mid-pose to
    /// mid-pose, through the half of each pose nearest the move.
    pub poses_still_for_gyros: bool,
}

/// The result of a multi-pose fit.
#[derive(Clone, Debug, PartialEq)]
pub struct MultiPoseFit {
    /// The 24 parameters (zero where NOT CALIBRATED).
    pub errors: SensorErrors,
    /// `G`, rad/s per m/s^2 (zero when not fitted).
    pub gyro_g_sensitivity: Matrix3<f64>,
    /// The whole parameter vector, SI, [`PARAMETER_NAMES`] order.
    pub parameters: [f64; PARAMETER_COUNT],
    /// Which parameters were fitted.
    pub free: [bool; PARAMETER_COUNT],
    /// Covariance of the whole vector, SI: zero rows and columns for the fixed ones.
    pub covariance: DMatrix<f64>,
    /// `sqrt(1 - 1 / VIF)` of each fitted parameter (0 for fixed ones).
    pub observability: [f64; PARAMETER_COUNT],
    /// Rms of each group at the solution: |f| - g (m/s^2), still rates (rad/s), gravity carried (rad).
    pub residual_rms: [f64; 3],
    /// Poses and pairs used.
    pub poses: usize,
}

/// Why the fit could not be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MultiPoseError {
    #[error("{poses} still poses: the fit needs at least {needed}")]
    TooFewPoses { poses: usize, needed: usize },
    #[error("{poses} still poses give {residuals} independent residuals for {parameters} free parameters: record at least {needed} poses (more attitudes, each still for 2 s or more)")]
    TooFewResiduals { poses: usize, residuals: usize, parameters: usize, needed: usize },
    #[error("the fit did not converge: {0}")]
    Singular(String),
}

/// Fewest poses for a fit (with fewer than 13, some accelerometer parameters are NOT CALIBRATED).
pub const MIN_POSES: usize = 4;

/// The data of the fit: raw mean rates and specific forces, and the poses.
struct Data<'a> {
    rates: Vec<Vector3<f64>>,
    forces: Vec<Vector3<f64>>,
    dt_s: Vec<f64>,
    poses: &'a [Pose],
    raw_force_means: Vec<Vector3<f64>>,
    gravity: f64,
    /// Each group's scale from the samples' white noise alone ([`white_noise_scales`]); none
    /// for poses the accelerometers alone found, whose gyros' scatter is the wobble's.
    noise_floor: Option<[f64; 3]>,
    poses_still_for_gyros: bool,
}

/// The 24 and `G` of a parameter vector.
fn unpack(x: &[f64; PARAMETER_COUNT]) -> (SensorErrors, Matrix3<f64>) {
    let mut accel_matrix = Matrix3::from_diagonal(&Vector3::new(x[KA], x[KA + 1], x[KA + 2]));
    for (k, &(i, j)) in MA_ENTRIES.iter().enumerate() {
        accel_matrix[(i, j)] = x[MA + k];
    }
    let errors = SensorErrors {
        gyro_bias_rad_per_s: Vector3::new(x[BG], x[BG + 1], x[BG + 2]),
        gyro_matrix: Matrix3::from_row_slice(&x[DKG..G_SENSITIVITY_AT]),
        accel_bias_m_per_s2: Vector3::new(x[BA], x[BA + 1], x[BA + 2]),
        accel_matrix,
        accel_quadratic_s2_per_m: Vector3::new(x[DA], x[DA + 1], x[DA + 2]),
    };
    (errors, Matrix3::from_row_slice(&x[G_SENSITIVITY_AT..PARAMETER_COUNT]))
}

impl Data<'_> {
    /// The residual groups (accelerometers, still rates, gravity carried) for `x`.
    fn residuals(&self, x: &[f64; PARAMETER_COUNT]) -> [Vec<f64>; 3] {
        let (errors, g_sensitivity) = unpack(x);
        let gyro_inverse = errors.gyro_inverse();
        let force_means: Vec<Vector3<f64>> = self.raw_force_means.iter().map(|f| errors.compensate_specific_force(f)).collect();
        let accel = force_means.iter().map(|f| f.norm() - self.gravity).collect();
        let rate = |k: usize| {
            let f = errors.compensate_specific_force(&self.forces[k]);
            compensate_rate_with_g_sensitivity(&errors, &gyro_inverse, &g_sensitivity, &self.rates[k], &f)
        };
        let mut still = Vec::with_capacity(3 * self.poses.len());
        for pose in self.poses {
            let (mut sum, mut time) = (Vector3::zeros(), 0.0);
            for k in pose.start..pose.end {
                sum += rate(k) * self.dt_s[k];
                time += self.dt_s[k];
            }
            still.extend((sum / time).iter());
        }
        let mut carried = Vec::with_capacity(3 * self.poses.len());
        for (p, pair) in self.poses.windows(2).enumerate() {
            let (from, to) = carried_span(pair, self.poses_still_for_gyros);
            let mut q = UnitQuaternion::identity();
            for k in from..to {
                q *= UnitQuaternion::from_scaled_axis(rate(k) * self.dt_s[k]);
            }
            let predicted = q.inverse() * force_means[p].normalize();
            carried.extend(force_means[p + 1].normalize().cross(&predicted).iter());
        }
        [accel, still, carried]
    }
}

/// The samples the gravity of a pair of consecutive poses is carried over ([`MultiPoseSettings::poses_still_for_gyros`]).
fn carried_span(pair: &[Pose], still_for_gyros: bool) -> (usize, usize) {
    if still_for_gyros {
        (pair[0].end, pair[1].start)
    } else {
        (pair[0].end - pair[0].len() / 2, pair[1].start + pair[1].len() / 2)
    }
}

/// Independent residuals per group for `poses` poses: 1 and 3 per pose, 2 per pair.
fn independent_counts(poses: usize) -> [f64; 3] {
    [poses as f64, 3.0 * poses as f64, 2.0 * (poses as f64 - 1.0)]
}

/// The groups' scales that the sensors' white noise alone gives, from the scatter of the
/// samples within poses still for the gyros: `|f| - g` of a pose has the variance of its
/// samples' specific force along gravity over their number, a still rate that of its samples'
/// rates over their number, and the gravity carried across a move the integrated rate noise
/// `sigma_w^2 dt^2 n` (`n` samples between the poses) plus the two poses' gravity directions'
/// noise. A floor under the scatter of the residuals, which carries every error of the model.
fn white_noise_scales(rates: &[Vector3<f64>], forces: &[Vector3<f64>], samples: &[ImuSample], poses: &[Pose]) -> [f64; 3] {
    let mean = |values: &[f64]| values.iter().sum::<f64>() / values.len().max(1) as f64;
    let (mut along, mut across, mut rate, mut rate_per_sample) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut dt_sum, mut dt_count) = (0.0, 0usize);
    for pose in poses {
        let n = pose.len().max(2) as f64;
        let (w_mean, f_mean) = pose.means(samples);
        let u = f_mean.normalize();
        let (mut f_along, mut f_total, mut w_total) = (0.0, 0.0, 0.0);
        for k in pose.start..pose.end {
            let df = forces[k] - f_mean;
            f_along += df.dot(&u).powi(2);
            f_total += df.norm_squared();
            w_total += (rates[k] - w_mean).norm_squared();
            dt_sum += samples[k].dt_s;
            dt_count += 1;
        }
        along.push(f_along / (n - 1.0) / n);
        // The two components across gravity, in rad^2 per component.
        across.push((f_total - f_along) / (n - 1.0) / n / 2.0 / f_mean.norm_squared().max(f64::MIN_POSITIVE));
        rate.push(w_total / (n - 1.0) / n / 3.0);
        rate_per_sample.push(w_total / (n - 1.0) / 3.0);
    }
    let (sigma_w2, dt) = (mean(&rate_per_sample), dt_sum / dt_count.max(1) as f64);
    let carried: Vec<f64> = poses
        .windows(2)
        .map(|pair| {
            let (from, to) = carried_span(pair, true);
            sigma_w2 * dt * dt * (to - from) as f64 + 2.0 * mean(&across)
        })
        .collect();
    [mean(&along).sqrt(), mean(&rate).sqrt(), mean(&carried).sqrt()]
}

/// Fit the poses of `samples` (at least [`MIN_POSES`]).
pub fn fit(samples: &[ImuSample], poses: &[Pose], settings: &MultiPoseSettings) -> Result<MultiPoseFit, MultiPoseError> {
    let needed = MIN_POSES;
    if poses.len() < needed {
        return Err(MultiPoseError::TooFewPoses { poses: poses.len(), needed });
    }
    let (rates, forces) = crate::calibration::poses::means_of(samples);
    let raw_force_means = poses.iter().map(|p| p.means(samples).1).collect();
    let noise_floor = settings.poses_still_for_gyros.then(|| white_noise_scales(&rates, &forces, samples, poses));
    let data = Data {
        rates,
        forces,
        dt_s: samples.iter().map(|s| s.dt_s).collect(),
        poses,
        raw_force_means,
        gravity: settings.gravity_m_per_s2,
        noise_floor,
        poses_still_for_gyros: settings.poses_still_for_gyros,
    };
    let mut free = [true; PARAMETER_COUNT];
    if !settings.gyro_g_sensitivity {
        free[G_SENSITIVITY_AT..].iter_mut().for_each(|f| *f = false);
    }
    // Start: no error but the gyro bias, the mean rate over the stills.
    let mut x = [0.0; PARAMETER_COUNT];
    let bias: Vector3<f64> = poses.iter().map(|p| p.means(samples).0).sum::<Vector3<f64>>() / poses.len() as f64;
    x[BG..BG + 3].copy_from_slice(bias.as_slice());
    fix_undetermined_accelerometers(&data, &x, &mut free);
    loop {
        let (solution, scales) = solve(&data, x, &free)?;
        let h = information(&data, &solution, &free, &scales);
        let inflation = variance_inflation(&h);
        // Fix the worst-determined parameter and fit again, until every free one is determined.
        let worst = inflation.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(k, v)| (k, *v));
        match worst {
            Some((k, v)) if v.is_nan() || v > MAX_VARIANCE_INFLATION => {
                let index = free_indices(&free)[k];
                free[index] = false;
                x = solution;
                x[index] = 0.0;
            }
            _ => return Ok(finish(&data, solution, free, &h, &inflation)),
        }
    }
}

/// The accelerometer parameters must be determined by `|f| = g` alone (the gravity carried
/// between poses would otherwise lend them the gyros' information, and an underdetermined
/// `Ba`/`Da` pair would be fitted to the gyros' residuals): with fewer poses than free
/// accelerometer parameters plus [`SPARE_ACCEL_RESIDUALS`], the quadratic terms go first; then
/// the worst-inflated one, until all are below [`MAX_VARIANCE_INFLATION`] on that group.
fn fix_undetermined_accelerometers(data: &Data, x: &[f64; PARAMETER_COUNT], free: &mut [bool; PARAMETER_COUNT]) {
    loop {
        let accel: Vec<usize> = (BA..BG).filter(|&k| free[k]).collect();
        let at = DVector::from_vec(data.residuals(x)[0].clone());
        let mut j = DMatrix::zeros(at.len(), accel.len());
        for (column, &k) in accel.iter().enumerate() {
            let step = STEP[[BA, KA, MA, DA].iter().rposition(|&start| k >= start).unwrap_or(0)];
            let mut shifted = *x;
            shifted[k] += step;
            j.set_column(column, &((DVector::from_vec(data.residuals(&shifted)[0].clone()) - &at) / step));
        }
        let inflation = variance_inflation(&(j.transpose() * j));
        let too_many = accel.len() + SPARE_ACCEL_RESIDUALS > data.poses.len();
        let quadratic = accel.iter().rposition(|&k| k >= DA);
        let worst_quadratic = (0..accel.len()).filter(|&k| accel[k] >= DA).max_by(|&a, &b| inflation[a].total_cmp(&inflation[b]));
        let fix = match (too_many, quadratic, worst_quadratic) {
            (true, Some(q), _) => Some(q),
            (false, _, Some(k)) if inflation[k].is_nan() || inflation[k] > MAX_VARIANCE_INFLATION => Some(k),
            _ => None,
        };
        match fix {
            Some(k) => free[accel[k]] = false,
            None => return,
        }
    }
}

/// Residuals of `|f| = g` kept beyond the accelerometer parameters fitted, for their scatter.
const SPARE_ACCEL_RESIDUALS: usize = 3;

fn free_indices(free: &[bool; PARAMETER_COUNT]) -> Vec<usize> {
    (0..PARAMETER_COUNT).filter(|&k| free[k]).collect()
}

/// `H_kk (H^-1)_kk` of each free parameter (infinite when `H` is singular).
fn variance_inflation(h: &DMatrix<f64>) -> Vec<f64> {
    // On the correlation form, so the parameters' units do not matter.
    let d = DVector::from_iterator(h.nrows(), h.diagonal().iter().map(|v| 1.0 / v.max(f64::MIN_POSITIVE).sqrt()));
    let normalized = DMatrix::from_fn(h.nrows(), h.ncols(), |i, j| h[(i, j)] * d[i] * d[j]);
    match normalized.clone().cholesky() {
        Some(c) => c.inverse().diagonal().iter().copied().collect(),
        None => {
            // The singular direction's largest components are the parameters to blame.
            let eigen = normalized.symmetric_eigen();
            let weakest = eigen.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(k, _)| k);
            eigen.eigenvectors.column(weakest).iter().map(|v| if v.abs() > 0.3 { f64::INFINITY } else { 1.0 }).collect()
        }
    }
}

/// The weighted, stacked residuals.
fn stacked(groups: &[Vec<f64>; 3], scales: &[f64; 3]) -> DVector<f64> {
    DVector::from_iterator(groups.iter().map(Vec::len).sum(), groups.iter().zip(scales).flat_map(|(g, s)| g.iter().map(move |r| r / s)))
}

/// The weighted Jacobian over the free parameters, by forward differences.
fn jacobian(data: &Data, x: &[f64; PARAMETER_COUNT], free: &[bool; PARAMETER_COUNT], scales: &[f64; 3], at: &DVector<f64>) -> DMatrix<f64> {
    let indices = free_indices(free);
    let mut j = DMatrix::zeros(at.len(), indices.len());
    for (column, &k) in indices.iter().enumerate() {
        let step = STEP[[BA, KA, MA, DA, BG, DKG, G_SENSITIVITY_AT].iter().rposition(|&start| k >= start).unwrap_or(0)];
        let mut shifted = *x;
        shifted[k] += step;
        let r = stacked(&data.residuals(&shifted), scales);
        j.set_column(column, &((r - at) / step));
    }
    j
}

fn information(data: &Data, x: &[f64; PARAMETER_COUNT], free: &[bool; PARAMETER_COUNT], scales: &[f64; 3]) -> DMatrix<f64> {
    let at = stacked(&data.residuals(x), scales);
    let j = jacobian(data, x, free, scales, &at);
    j.transpose() * j
}

/// Each group's leverage `h_g = sum over its rows of (J H^-1 J^T)_ii` (`J` the weighted
/// Jacobian, `H = J^T J`): how many of the free parameters its residuals determine (the `h_g`
/// sum to their number). A group's scatter has `m_g - h_g` degrees of freedom (variance
/// component estimation); a share in proportion to `m_g` gets it wrong when one group alone
/// determines many parameters, as `|f| = g` does the accelerometers'. `None` when `H` is singular.
fn group_leverage(data: &Data, x: &[f64; PARAMETER_COUNT], free: &[bool; PARAMETER_COUNT], scales: &[f64; 3], groups: &[Vec<f64>; 3]) -> Option<[f64; 3]> {
    let at = stacked(groups, scales);
    let j = jacobian(data, x, free, scales, &at);
    let h_inverse = (j.transpose() * &j).cholesky()?.inverse();
    let mut leverage = [0.0; 3];
    let mut row = 0;
    for (g, group) in groups.iter().enumerate() {
        for i in row..row + group.len() {
            let j_i = j.row(i);
            leverage[g] += (j_i * &h_inverse * j_i.transpose())[(0, 0)];
        }
        row += group.len();
    }
    Some(leverage)
}

/// Levenberg-Marquardt from `x` over the free parameters, rescaling the groups by their
/// scatter between rounds; the solution and the final scales.
fn solve(data: &Data, mut x: [f64; PARAMETER_COUNT], free: &[bool; PARAMETER_COUNT]) -> Result<([f64; PARAMETER_COUNT], [f64; 3]), MultiPoseError> {
    // First scales: a MEMS IMU's sizes (m/s^2, rad/s, rad); the rounds replace them.
    let mut scales = [1e-2, 1e-3, 1e-2];
    let indices = free_indices(free);
    let counts = independent_counts(data.poses.len());
    let total: f64 = counts.iter().sum();
    let dof = total - indices.len() as f64;
    if dof < 1.0 {
        // 6 p - 2 residuals (independent_counts) must exceed the free parameters.
        let needed = (indices.len() + 3).div_ceil(6);
        return Err(MultiPoseError::TooFewResiduals { poses: data.poses.len(), residuals: total as usize, parameters: indices.len(), needed });
    }
    for _ in 0..SCALE_ROUNDS {
        let mut lambda = 1e-3;
        let mut r = stacked(&data.residuals(&x), &scales);
        let mut cost = r.norm_squared();
        for _ in 0..MAX_ITERATIONS {
            let j = jacobian(data, &x, free, &scales, &r);
            let h = j.transpose() * &j;
            let gradient = j.transpose() * &r;
            let mut improved = false;
            while lambda < 1e12 {
                let damped = &h + DMatrix::from_diagonal(&h.diagonal().map(|v| lambda * v.max(1e-30)));
                let Some(step) = damped.cholesky().map(|c| c.solve(&(-&gradient))) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut trial = x;
                for (s, &k) in step.iter().zip(&indices) {
                    trial[k] += s;
                }
                let r_trial = stacked(&data.residuals(&trial), &scales);
                let cost_trial = r_trial.norm_squared();
                if cost_trial.is_finite() && cost_trial < cost {
                    let relative = (cost - cost_trial) / cost.max(f64::MIN_POSITIVE);
                    (x, r, cost, lambda, improved) = (trial, r_trial, cost_trial, (lambda / 10.0).max(1e-12), relative > 1e-12);
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        let groups = data.residuals(&x);
        // Poses the accelerometers alone found keep the proportional share: with wobbling
        // gyros the model is rough there, and the leverage's exact count of degrees of freedom
        // gave a worse fit on the MPU6050 record (docs/src/real-recordings.md).
        let leverage = if data.poses_still_for_gyros { group_leverage(data, &x, free, &scales, &groups) } else { None };
        let rescaled: [f64; 3] = std::array::from_fn(|g| {
            // The group's own degrees of freedom: its independent residuals less the part of
            // the parameters it determines (its leverage); the proportional share when the
            // information is singular.
            let share = leverage.map_or(dof * counts[g] / total, |h| (counts[g] - h[g]).max(1.0));
            let scatter = groups[g].iter().map(|v| v * v).sum::<f64>() / share;
            // A scatter the white noise explains (below its 97.5 % chi-square point) takes the
            // white noise's scale, known from thousands of samples: the scatter over a few
            // degrees of freedom (the accelerometers' with a dozen poses) is small or large by
            // chance, and a sigma from it is too small as often as not. A larger scatter has
            // errors beyond the noise in it, and it is the scale.
            // Only with the leverage's count of degrees of freedom, which the quantile needs.
            let floor = data.noise_floor.filter(|_| leverage.is_some()).map(|floor| floor[g]);
            match floor {
                Some(floor) if scatter <= floor * floor * chi_square_quantile(share, WHITE_NOISE_QUANTILE) / share => floor,
                _ => scatter.sqrt(),
            }
            .max(f64::MIN_POSITIVE)
        });
        let settled = rescaled.iter().zip(&scales).all(|(a, b)| (a / b - 1.0).abs() < 1e-3);
        scales = rescaled;
        if settled {
            break;
        }
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(MultiPoseError::Singular("a parameter is not finite".into()));
    }
    Ok((x, scales))
}

fn finish(data: &Data, x: [f64; PARAMETER_COUNT], free: [bool; PARAMETER_COUNT], h: &DMatrix<f64>, inflation: &[f64]) -> MultiPoseFit {
    let indices = free_indices(&free);
    let inverse = h.clone().cholesky().map_or_else(|| DMatrix::zeros(h.nrows(), h.ncols()), |c| c.inverse());
    let mut covariance = DMatrix::zeros(PARAMETER_COUNT, PARAMETER_COUNT);
    let mut observability = [0.0; PARAMETER_COUNT];
    for (a, &i) in indices.iter().enumerate() {
        observability[i] = (1.0 - 1.0 / inflation[a]).max(0.0).sqrt();
        for (b, &j) in indices.iter().enumerate() {
            covariance[(i, j)] = inverse[(a, b)];
        }
    }
    let groups = data.residuals(&x);
    let residual_rms = std::array::from_fn(|g| (groups[g].iter().map(|v| v * v).sum::<f64>() / groups[g].len().max(1) as f64).sqrt());
    let (errors, gyro_g_sensitivity) = unpack(&x);
    MultiPoseFit { errors, gyro_g_sensitivity, parameters: x, free, covariance, observability, residual_rms, poses: data.poses.len() }
}
