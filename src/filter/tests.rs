//! Unit tests of the filter: block propagation against the dense form, the update, the
//! Gauss-Markov states.

use nalgebra::UnitQuaternion;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn tuning() -> FilterTuning {
    FilterTuning {
        attitude_sigma_rad: [1e-3, 2e-3, 5e-3],
        velocity_sigma_m_per_s: 0.01,
        gyro_bias_sigma_rad_per_s: 1e-6,
        accel_bias_sigma_m_per_s2: 1e-3,
        gyro_scale_sigma: 1e-3,
        gyro_misalignment_sigma_rad: 1e-3,
        accel_scale_sigma: 1e-3,
        accel_misalignment_sigma_rad: 1e-3,
        accel_quadratic_sigma_s2_per_m: 1e-4,
        arw_rad_per_sqrt_s: 1e-6,
        vrw_m_per_s_per_sqrt_s: 1e-4,
        measurement_sigma_m_per_s: 1e-3,
    }
}

/// A filter with a random symmetric positive definite `P` (`L L^T`, `L` random lower
/// triangular scaled by the initial sigmas) and a random state.
fn random_filter(rng: &mut ChaCha8Rng) -> CalibrationFilter {
    let mut filter = CalibrationFilter::new(Earth::at(0.6, 400.0), &tuning());
    let scale = tuning().initial_covariance().diagonal().map(|v| v.sqrt().max(1e-7));
    let l = Covariance::from_fn(|i, j| if j <= i { scale[i] * rng.gen_range(-1.0..1.0) } else { 0.0 }) + Covariance::from_diagonal(&scale);
    filter.p = l * l.transpose();
    filter.x = StateVector::from_fn(|i, _| scale[i] * rng.gen_range(-1.0..1.0));
    filter
}

fn relative_difference<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    (a - b).amax() / b.amax()
}

/// The block propagation (running sums, no 33x33 product) against the dense
/// `x <- Phi x`, `P <- Phi P Phi^T + Q_d`, with `Phi = [[Phi_ee, Phi_ep], [0, I]]` built
/// sample by sample: `Phi_ep = sum_k (I + A (T - tau_k)) B_k dt_k`.
#[test]
fn block_propagation_matches_the_dense_form() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..5 {
        let mut filter = random_filter(&mut rng);
        let (x0, p0) = (filter.x, filter.p);
        let dt = 0.01;
        let steps = 10;
        let mut samples = Vec::new();
        for _ in 0..steps {
            let axis = Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
            let c_bn = UnitQuaternion::from_scaled_axis(axis).to_rotation_matrix().into_inner();
            let w = Vector3::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
            let f = c_bn.transpose() * Vector3::new(rng.gen_range(-0.1..0.1), rng.gen_range(-0.1..0.1), 9.8);
            filter.accumulate(&c_bn, &w, &f, dt);
            samples.push((c_bn, w, f));
        }
        filter.propagate();

        let t = dt * steps as f64;
        let f_n_mean = samples.iter().map(|(c, _, f)| c * f).sum::<Vector3<f64>>() / steps as f64;
        let a = filter.nav_dynamics(&f_n_mean);
        let mut phi = Covariance::identity();
        let a_t = a * t;
        phi.fixed_view_mut::<NAV_STATE_COUNT, NAV_STATE_COUNT>(0, 0).copy_from(&(Matrix6::identity() + a_t + 0.5 * a_t * a_t));
        let mut phi_ep = Coupling::zeros();
        for (k, (c_bn, w, f)) in samples.iter().enumerate() {
            let tau = (k as f64 + 0.5) * dt;
            phi_ep += (Matrix6::identity() + a * (t - tau)) * sensor_coupling(c_bn, w, f) * dt;
        }
        phi.fixed_view_mut::<NAV_STATE_COUNT, ERROR_STATE_COUNT>(0, NAV_STATE_COUNT).copy_from(&phi_ep);
        let q = tuning();
        let q_phi = q.arw_rad_per_sqrt_s.powi(2) * t;
        let q_dv = q.vrw_m_per_s_per_sqrt_s.powi(2) * t;
        let q_d = Covariance::from_diagonal(&StateVector::from_fn(|i, _| match i {
            0..3 => q_phi,
            3..6 => q_dv,
            _ => 0.0,
        }));
        let p_dense = phi * p0 * phi.transpose() + q_d;
        let x_dense = phi * x0;
        assert!(relative_difference(&filter.p, &p_dense) < 1e-12, "P: {:e}", relative_difference(&filter.p, &p_dense));
        assert!(relative_difference(&filter.x, &x_dense) < 1e-12, "x: {:e}", relative_difference(&filter.x, &x_dense));
        assert_eq!(filter.p, filter.p.transpose());
    }
}

/// The update against the textbook form with dense `H`: `S = H P H^T + R`,
/// `K = P H^T S^-1`, `x + K (z - H x)`, `(I - K H) P (I - K H)^T + K R K^T`, and the
/// returned NIS `nu^T S^-1 nu`.
#[test]
fn update_matches_the_textbook_form() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..5 {
        let mut filter = random_filter(&mut rng);
        let (x0, p0) = (filter.x, filter.p);
        let z = Vector3::new(rng.gen_range(-0.01..0.01), rng.gen_range(-0.01..0.01), rng.gen_range(-0.01..0.01));
        let nis = filter.update(&z).unwrap();

        let h = SMatrix::<f64, 3, STATE_COUNT>::from_fn(|r, c| if c == DV + r { 1.0 } else { 0.0 });
        let r = Matrix3::from_diagonal_element(tuning().measurement_sigma_m_per_s.powi(2));
        let s = h * p0 * h.transpose() + r;
        let s_inv = s.try_inverse().unwrap();
        let k = p0 * h.transpose() * s_inv;
        let innovation = z - h * x0;
        let x = x0 + k * innovation;
        let i_kh = Covariance::identity() - k * h;
        let p = i_kh * p0 * i_kh.transpose() + k * r * k.transpose();
        assert!(relative_difference(&filter.x, &x) < 1e-12, "x: {:e}", relative_difference(&filter.x, &x));
        assert!(relative_difference(&filter.p, &p) < 1e-10, "P: {:e}", relative_difference(&filter.p, &p));
        let nis_textbook = (innovation.transpose() * s_inv * innovation)[0];
        assert!((nis - nis_textbook).abs() < 1e-10 * nis_textbook, "NIS {nis} against {nis_textbook}");
        debug_assert_symmetric(&filter.p);
    }
}

/// A covariance that is not positive definite, or not finite, is an error, and the
/// filter is left as it was: no measurement is dropped silently.
#[test]
fn a_broken_covariance_is_an_error_not_a_skipped_update() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut filter = random_filter(&mut rng);
    filter.p[(DV + 1, DV + 1)] = -1.0;
    let before = filter.clone();
    let error = filter.update(&Vector3::zeros()).unwrap_err();
    assert!(matches!(error, FilterError::NotPositiveDefinite { .. }), "{error}");
    assert_eq!((filter.x, filter.p), (before.x, before.p));
    filter.p[(DV + 1, DV + 1)] = f64::NAN;
    assert!(matches!(filter.update(&Vector3::zeros()), Err(FilterError::NotFinite { .. })));
    filter.p = before.p;
    filter.p[(DV + 1, DV + 1)] = 1.0;
    assert!(matches!(filter.update(&Vector3::new(f64::INFINITY, 0.0, 0.0)), Err(FilterError::NotFinite { .. })));
}

/// The Markov states against the dense form `x <- Phi x`, `P <- Phi P Phi^T + Q_d` with
/// `Phi_bb = a I`, `Q_bb = sigma^2 (1 - a^2) I`, `a = exp(-T / T_c)`, and their coupling
/// `sum_k [(I + A (T - tau_k)) B_k - B_k tau_k / T_c] dt_k`; and a prior at the stationary
/// variance stays there.
#[test]
fn markov_states_propagate_as_first_order_gauss_markov() {
    const P: usize = crate::model::layout::PAPER_MARKOV_PARAMETER_COUNT;
    const N: usize = NAV_STATE_COUNT + P;
    let markov = BiasInstability { gyro_sigma_rad_per_s: 2e-8, accel_sigma_m_per_s2: 5e-5, correlation_time_s: 3.0 };
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut filter = PaperMarkovFilter::for_model(Earth::at(0.6, 400.0), &tuning(), None, None, Some(&markov));
    let stationary = filter.p;
    let scale = filter.p.diagonal().map(|v| v.sqrt().max(1e-7));
    let l = SMatrix::<f64, N, N>::from_fn(|i, j| if j <= i { scale[i] * rng.gen_range(-1.0..1.0) } else { 0.0 }) + SMatrix::<f64, N, N>::from_diagonal(&scale);
    filter.p = l * l.transpose();
    filter.x = SVector::<f64, N>::from_fn(|i, _| scale[i] * rng.gen_range(-1.0..1.0));
    let (x0, p0) = (filter.x, filter.p);
    let (dt, steps) = (0.01, 10);
    let mut samples = Vec::new();
    for _ in 0..steps {
        let axis = Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let c_bn = UnitQuaternion::from_scaled_axis(axis).to_rotation_matrix().into_inner();
        let w = Vector3::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
        let f = c_bn.transpose() * Vector3::new(0.0, 0.0, 9.8);
        filter.accumulate(&c_bn, &w, &f, dt);
        samples.push((c_bn, w, f));
    }
    filter.propagate();

    let t = dt * steps as f64;
    let a = filter.nav_dynamics(&(samples.iter().map(|(c, _, f)| c * f).sum::<Vector3<f64>>() / steps as f64));
    let mut phi = SMatrix::<f64, N, N>::identity();
    let a_t = a * t;
    phi.fixed_view_mut::<NAV_STATE_COUNT, NAV_STATE_COUNT>(0, 0).copy_from(&(Matrix6::identity() + a_t + 0.5 * a_t * a_t));
    let mut phi_ep = SMatrix::<f64, NAV_STATE_COUNT, P>::zeros();
    for (k, (c_bn, w, f)) in samples.iter().enumerate() {
        let tau = (k as f64 + 0.5) * dt;
        let b = coupling::<P>(c_bn, w, f, None);
        for r in 0..3 {
            for i in 0..3 {
                assert_eq!((b[(r, markov_gyro(P) + i)], b[(DV + r, markov_accel(P) + i)]), (b[(r, BG + i)], b[(DV + r, BA + i)]));
            }
        }
        let mut decayed = SMatrix::<f64, NAV_STATE_COUNT, P>::zeros();
        decayed
            .fixed_columns_mut::<MARKOV_STATE_COUNT>(P - MARKOV_STATE_COUNT)
            .copy_from(&(b.fixed_columns::<MARKOV_STATE_COUNT>(P - MARKOV_STATE_COUNT) * (tau / markov.correlation_time_s)));
        phi_ep += ((Matrix6::identity() + a * (t - tau)) * b - decayed) * dt;
    }
    phi.fixed_view_mut::<NAV_STATE_COUNT, P>(0, NAV_STATE_COUNT).copy_from(&phi_ep);
    let decay = (-t / markov.correlation_time_s).exp();
    let mut q_d = SMatrix::<f64, N, N>::zeros();
    for i in 0..3 {
        q_d[(i, i)] = tuning().arw_rad_per_sqrt_s.powi(2) * t;
        q_d[(DV + i, DV + i)] = tuning().vrw_m_per_s_per_sqrt_s.powi(2) * t;
    }
    for (i, sigma) in markov.sigma().into_iter().enumerate() {
        let state = N - MARKOV_STATE_COUNT + i;
        phi[(state, state)] = decay;
        q_d[(state, state)] = sigma * sigma * (1.0 - decay * decay);
    }
    let (p_dense, x_dense) = (phi * p0 * phi.transpose() + q_d, phi * x0);
    assert!(relative_difference(&filter.p, &p_dense) < 1e-12, "P: {:e}", relative_difference(&filter.p, &p_dense));
    assert!(relative_difference(&filter.x, &x_dense) < 1e-12, "x: {:e}", relative_difference(&filter.x, &x_dense));
    assert_eq!(filter.p, filter.p.transpose());

    // With no measurement the Markov block of the stationary prior stays at sigma^2.
    let mut filter = PaperMarkovFilter::for_model(Earth::at(0.6, 400.0), &tuning(), None, None, Some(&markov));
    for _ in 0..50 {
        for (c_bn, w, f) in &samples {
            filter.accumulate(c_bn, w, f, dt);
        }
        filter.propagate();
    }
    for state in N - MARKOV_STATE_COUNT..N {
        let ratio = filter.p[(state, state)] / stationary[(state, state)];
        assert!((ratio - 1.0).abs() < 1e-12, "state {state}: variance {ratio} times the stationary one");
    }
}

#[test]
fn parameter_state_names_follow_the_state_order() {
    let names: Vec<String> = (0..ERROR_STATE_COUNT).map(parameter_state_name).collect();
    assert_eq!(&names[..4], ["Bg_x", "Bg_y", "Bg_z", "Ba_x"]);
    assert_eq!(&names[DKG..DKG + 2], ["dKg_xx", "dKg_xy"]);
    assert_eq!(names[DKA + 7], "dKa_zy");
    assert_eq!(names[ERROR_STATE_COUNT - 1], "Da_z");
    let markov = crate::model::layout::PAPER_MARKOV_PARAMETER_COUNT;
    let names: Vec<String> = (markov - MARKOV_STATE_COUNT..markov).map(|s| parameter_state_name(crate::model::layout::canonical_state(markov, s))).collect();
    assert_eq!(names, ["bg_x", "bg_y", "bg_z", "ba_x", "ba_y", "ba_z"]);
}

/// Accumulating only the structurally non-zero entries of `B_k` gives the bits of the dense
/// running sums `sum B_k dt_k`, `sum B_k dt_k tau_k`, in the extended model with its motion.
#[test]
fn sparse_accumulation_is_the_dense_sum_bit_for_bit() {
    const P: usize = EXTENDED_PARAMETER_COUNT;
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let extension = ExtensionTuning { inner_lever_arm_sigma_m: 0.05, accel_delay_sigma_s: 1e-3, rotation_centre_offset_sigma_m: 0.1 };
    let mut filter = ExtendedFilter::extended(Earth::at(0.6, 400.0), &tuning(), &extension);
    let (mut b_dt, mut b_dt_tau) = (SMatrix::<f64, NAV_STATE_COUNT, P>::zeros(), SMatrix::<f64, NAV_STATE_COUNT, P>::zeros());
    let (dt, mut duration) = (0.01, 0.0);
    for _ in 0..10 {
        let axis = Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let c_bn = UnitQuaternion::from_scaled_axis(axis).to_rotation_matrix().into_inner();
        let w = Vector3::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
        let f = c_bn.transpose() * Vector3::new(0.0, 0.0, 9.8);
        let motion = BodyMotion { w_dot_rad_per_s2: w * 3.0, w_nb_rad_per_s: w * 0.9 };
        filter.accumulate_moving(&c_bn, &w, &f, Some(&motion), 0.0, dt);
        let b = coupling::<P>(&c_bn, &w, &f, Some(&motion));
        b_dt += b * dt;
        b_dt_tau += b * (dt * (duration + 0.5 * dt));
        duration += dt;
    }
    assert_eq!((filter.block.b_dt, filter.block.b_dt_tau), (b_dt, b_dt_tau));
}
