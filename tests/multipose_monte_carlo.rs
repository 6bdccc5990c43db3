//! Is the multi-pose fit's covariance honest? A simulated hand-placed MEMS session (still
//! poses, smooth turns about fixed body axes between them, MEMS-sized errors including the
//! gyros' g-sensitivity, white noise), the same IMU and poses over many noise seeds: the mean
//! `e^T P^-1 e` over the fitted parameters, with their full covariance, must lie in the
//! chi-square band of the mean.
//!
//! The simulator here is written from the error model's equations, not from the library's
//! corruption code, and its increments are exact: a turn about a fixed body axis `a` by
//! `theta(t)` has the angle increment `a (theta(t_k) - theta(t_k-1))`; the specific force's
//! mean over a sample is Simpson's rule on `C_b^n(t)^T g_up` (error far below the noise).

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use sinscal::calibration::multipose::{fit, MultiPoseSettings, PARAMETER_COUNT, PARAMETER_NAMES};
use sinscal::calibration::poses::Pose;
use sinscal::maths::chi_square::chi_square_quantile;
use sinscal::stages::messages::ImuSample;

const GRAVITY_M_PER_S2: f64 = 9.80665;
const DT_S: f64 = 0.01;
const POSES: usize = 18;
const POSE_S: f64 = 3.0;
const TURN_S: f64 = 1.5;
/// Gyro and accelerometer white noise per sample (0.01 deg/s/sqrt(Hz), 100 ug/sqrt(Hz) at 100 Hz).
const GYRO_NOISE_RAD_PER_S: f64 = 0.1 * std::f64::consts::PI / 180.0;
const ACCEL_NOISE_M_PER_S2: f64 = 1e-3 * GRAVITY_M_PER_S2;
const RUNS: usize = 30;

/// The true errors, SI, in the fit's parameter order (Ba, Ka, Ma yx zx zy, Da, Bg, dKg row-major, G row-major).
fn truth() -> [f64; PARAMETER_COUNT] {
    let deg = std::f64::consts::PI / 180.0;
    let g_per = 0.01 * deg / GRAVITY_M_PER_S2; // 0.01 deg/s per g
    [
        0.3,
        -0.2,
        0.45, // Ba, m/s^2
        0.01,
        -0.008,
        0.012, // Ka
        0.004,
        -0.003,
        0.005, // Ma
        2e-4,
        -1.5e-4,
        1e-4, // Da, s^2/m
        0.5 * deg,
        -0.3 * deg,
        0.8 * deg, // Bg
        0.012,
        0.004,
        -0.003,
        0.002,
        -0.009,
        0.005,
        -0.004,
        0.003,
        0.015, // dKg
        1.0 * g_per,
        -0.5 * g_per,
        0.3 * g_per,
        0.2 * g_per,
        0.8 * g_per,
        -0.4 * g_per,
        -0.6 * g_per,
        0.1 * g_per,
        0.5 * g_per, // G
    ]
}

/// The raw sensor outputs for the true rate and specific force (the error model written out).
fn sensed(x: &[f64; PARAMETER_COUNT], w: &Vector3<f64>, f: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let dka = Matrix3::new(x[3], 0.0, 0.0, x[6], x[4], 0.0, x[7], x[8], x[5]);
    let f_sensed = Vector3::new(x[0], x[1], x[2]) + (Matrix3::identity() + dka) * f + Vector3::new(x[9] * f.x * f.x, x[10] * f.y * f.y, x[11] * f.z * f.z);
    let dkg = Matrix3::from_row_slice(&x[15..24]);
    let g = Matrix3::from_row_slice(&x[24..33]);
    let w_sensed = Vector3::new(x[12], x[13], x[14]) + (Matrix3::identity() + dkg) * w + g * f;
    (w_sensed, f_sensed)
}

/// The session's turns: body axis and angle of each, the same for every run.
fn turns() -> Vec<(Unit<Vector3<f64>>, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(2014);
    (0..POSES - 1)
        .map(|_| {
            let axis = Unit::new_normalize(Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)));
            (axis, rng.gen_range(70.0..150.0_f64).to_radians() * if rng.gen_bool(0.5) { 1.0 } else { -1.0 })
        })
        .collect()
}

/// One session with noise seed `seed`: the samples and the poses (exactly the still spans).
fn session(seed: u64) -> (Vec<ImuSample>, Vec<Pose>) {
    let x = truth();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (gyro_noise, accel_noise) = (Normal::new(0.0, GYRO_NOISE_RAD_PER_S).unwrap(), Normal::new(0.0, ACCEL_NOISE_M_PER_S2).unwrap());
    let up = Vector3::new(0.0, 0.0, GRAVITY_M_PER_S2);
    let mut c_nb = Rotation3::from_euler_angles(0.3, -0.2, 1.0);
    let (mut samples, mut poses) = (Vec::new(), Vec::new());
    let push = |samples: &mut Vec<ImuSample>, w_mean: Vector3<f64>, f_mean: Vector3<f64>, rng: &mut ChaCha8Rng| {
        let (w, f) = sensed(&x, &w_mean, &f_mean);
        let w = w + Vector3::from_fn(|_, _| gyro_noise.sample(rng));
        let f = f + Vector3::from_fn(|_, _| accel_noise.sample(rng));
        let seq = samples.len() as u64;
        samples.push(ImuSample {
            seq,
            time_s: (seq + 1) as f64 * DT_S,
            dt_s: DT_S,
            dtheta_rad: (w * DT_S).into(),
            dvel_m_per_s: (f * DT_S).into(),
            ..ImuSample::default()
        });
    };
    let turns = turns();
    let still = (POSE_S / DT_S).round() as usize;
    let turn_samples = (TURN_S / DT_S).round() as usize;
    for p in 0..POSES {
        let start = samples.len();
        for _ in 0..still {
            push(&mut samples, Vector3::zeros(), c_nb.inverse() * up, &mut rng);
        }
        poses.push(Pose { name: format!("p{p}"), start, end: samples.len() });
        let Some(&(axis, angle)) = turns.get(p) else { break };
        // theta(s) = angle (s - sin(2 pi s) / (2 pi)): starts and ends at rest.
        let theta = |k: f64| {
            let s = k / turn_samples as f64;
            angle * (s - (2.0 * std::f64::consts::PI * s).sin() / (2.0 * std::f64::consts::PI))
        };
        let start_attitude = c_nb;
        let force = |k: f64| (start_attitude * Rotation3::from_axis_angle(&axis, theta(k))).inverse() * up;
        for k in 1..=turn_samples {
            let k = k as f64;
            let w_mean = axis.into_inner() * ((theta(k) - theta(k - 1.0)) / DT_S);
            let f_mean = (force(k - 1.0) + 4.0 * force(k - 0.5) + force(k)) / 6.0;
            push(&mut samples, w_mean, f_mean, &mut rng);
        }
        c_nb = start_attitude * Rotation3::from_axis_angle(&axis, angle);
    }
    (samples, poses)
}

#[test]
fn the_multipose_fit_covariance_is_honest_by_monte_carlo() {
    let settings = MultiPoseSettings { gravity_m_per_s2: GRAVITY_M_PER_S2, gyro_g_sensitivity: true, poses_still_for_gyros: true };
    let x = truth();
    let mut nees = Vec::new();
    let mut dof = usize::MAX;
    for seed in 1..=RUNS as u64 {
        let (samples, poses) = session(seed);
        let result = fit(&samples, &poses, &settings).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let free: Vec<usize> = (0..PARAMETER_COUNT).filter(|&k| result.free[k]).collect();
        let p = nalgebra::DMatrix::from_fn(free.len(), free.len(), |i, j| result.covariance[(free[i], free[j])]);
        let e = nalgebra::DVector::from_iterator(free.len(), free.iter().map(|&k| result.parameters[k] - x[k]));
        let cholesky = p.clone().cholesky().unwrap_or_else(|| panic!("seed {seed}: covariance not positive definite"));
        let value = e.dot(&cholesky.solve(&e));
        let worst = free.iter().enumerate().map(|(i, &k)| (PARAMETER_NAMES[k], e[i] / p[(i, i)].sqrt())).max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()));
        eprintln!("seed {seed}: {} free, e^T P^-1 e {value:.2}, worst {worst:?}", free.len());
        nees.push(value);
        dof = dof.min(free.len());
    }
    let mean = nees.iter().sum::<f64>() / nees.len() as f64;
    let band = [0.025, 0.975].map(|q| chi_square_quantile((dof * RUNS) as f64, q) / RUNS as f64);
    eprintln!("mean e^T P^-1 e {mean:.2} over {dof} parameters, 95 % band of the mean [{:.2}, {:.2}]", band[0], band[1]);
    assert_eq!(dof, PARAMETER_COUNT, "every parameter is determined by {POSES} poses in general orientations");
    assert!((band[0]..=band[1]).contains(&mean), "mean e^T P^-1 e {mean:.2} outside [{:.2}, {:.2}]", band[0], band[1]);
}
