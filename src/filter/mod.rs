//! The 33-state calibration Kalman filter (docs/src/design.md, "The Kalman filter").
//!
//! State `x = [phi (3), dv (3), Bg (3), Ba (3), dKg (9), dKa (9), Da (3)]`: the first six
//! are the navigation errors `e`, the other 27 the constant sensor-error parameters `p`.
//! Continuous dynamics, from the phi-angle error equations in ENU:
//!
//! ```text
//! phi' = -w_in^n x phi + dw_in^n - C_b^n dw_ib^b,       dw_ib^b = Bg + dKg w_ib^b
//! dv'  =  f^n x phi - (2 w_ie^n + w_en^n) x dv + C_b^n df^b,  df^b = Ba + dKa f^b + Da .* f^b.^2
//! ```
//!
//! so `F = [[A, B], [0, 0]]` with `A` (6x6) the navigation-error block and `B` (6x27) the
//! sensor-error coupling, which changes every sample as the IMU turns.
//!
//! Discretisation and the structure that makes it cheap: over a block of samples
//! between measurements (length `T`), `A` is constant to first order while `B` is not.
//! The transition is `Phi = [[Phi_ee, Phi_ep], [0, I]]` with the second-order forms
//! `Phi_ee = I + A T + (A T)^2 / 2` and `Phi_ep = sum_k (I + A (T - tau_k)) B_k dt_k`,
//! `tau_k` the middle of sample k, each `B_k` evaluated at the mid-interval attitude.
//! The per-sample work is two running sums of `B_k dt_k` (81 non-zero entries); the
//! covariance is propagated once per block, and because the parameter block is
//! constant it needs no dense 33x33 triple product:
//!
//! ```text
//! M      = Phi_ee P_ep + Phi_ep P_pp                       (the new P_ep)
//! P_ee  <- (Phi_ee P_ee + Phi_ep P_pe) Phi_ee^T + M Phi_ep^T + Q_d
//! P_pp  <- P_pp
//! ```
//!
//! Process noise enters only phi and dv through `G = [-C_b^n 0; 0 C_b^n; 0 0]`; with
//! isotropic white noise `G q G^T = diag(ARW^2 I, VRW^2 I)`, whatever the attitude.
//! The measurement is the velocity error, `H = [0 I 0]`, and the covariance update is
//! the Joseph form `P = (I - K H) P (I - K H)^T + K R K^T`, chosen because it keeps `P`
//! symmetric positive definite when the parameter variances shrink by ten orders of
//! magnitude over a pass; it is formed on one triangle and mirrored, so `P` is exactly
//! symmetric, and debug builds form the other triangle too and check it against the mirror.
//!
//! The extended model ([`ExtendedFilter`], for a real IMU on a real turntable) appends ten constant states after the
//! 27 ([`crate::model::geometry::ImuGeometry`] order, [`EXTENSION`]): the inner lever arms
//! `rho_x`, `rho_y` of accelerometers x and y relative to z (m, body), the accelerometer
//! delay `tau` (s, positive late) and the offset `l` of the reference point from the
//! rotation centre (m, body). Their couplings, with `W = [w_ib^b x]`, `dW = [dw/dt x]`:
//!
//! ```text
//! size effect  df_i = e_i^T (dW + W^2) rho_i        -> dv' += C_b^n e_i e_i^T (dW + W^2) rho_i
//! delay        f~(t) = f(t - tau) ~ f - tau df^b/dt, df^b/dt = -w_nb^b x f^b (f^n constant)
//!                                                    -> dv' += C_b^n (w_nb^b x f^b) tau
//! off-centre   z = v^n = dv + C_b^n (w_nb^b x l) + noise   (H block C_b^n [w_nb^b x] on l)
//! ```
//!
//! The paper model is the same code at `P = 27` (the extension terms are compiled out), so
//! its estimates are bit-identical to the 33-state filter's.
//!
//! Bias instability ([`BiasInstability`], either model): six first-order Gauss-Markov states
//! `b = [b_g (3); b_a (3)]` appended last ([`crate::model::layout::MARKOV_STATE_COUNT`]),
//! the slowly wandering part of the biases on top of the constant `Bg`, `Ba`:
//!
//! ```text
//! b' = -b / T_c + w,   E[w w^T] = q I,  q = 2 sigma^2 / T_c   (stationary variance sigma^2)
//! dw_ib^b += b_g,  df^b += b_a     (the same couplings as Bg and Ba: -C_b^n on phi, C_b^n on dv)
//! ```
//!
//! Over a block of length `T`, `a = exp(-T / T_c)`: `b <- a b`, `P_bb <- a^2 P_bb + sigma^2 (1 - a^2) I`
//! (the exact discrete form of `q`), the cross-covariances with `b` scale by `a`, and the
//! coupling into the navigation errors is `sum_k [(I + A (T - tau_k)) B_k - B_k tau_k / T_c] dt_k`
//! (the decay to first order in `T / T_c`, 1e-4 at 0.1 s and 1000 s, and without its product
//! with `A T`; the drive `w` entering `phi`, `dv` within one block is third order and left out). `P_0` on `b` is `sigma^2 I`: the bias has wandered
//! long before the data starts. Without bias instability these states are compiled out and the
//! filters are bit-identical to the ones without.
//!
//! Temperature ([`ThermalTuning`], either model, when the data carry the IMU's temperature):
//! twelve constant states `k` after the geometry (if any) and before the Markov states
//! ([`crate::model::layout::THERMAL_STATE_COUNT`]), the change per C of the biases and scale
//! factors, so that at the sample's temperature `T`, with `dT = T - T_ref`,
//!
//! ```text
//! dw_ib^b += (k_Bg + k_Kg .* w_ib^b) dT     -> phi' -= C_b^n (k_Bg + k_Kg .* w) dT
//! df^b    += (k_Ba + k_Ka .* f^b) dT        -> dv'  += C_b^n (k_Ba + k_Ka .* f) dT
//! ```
//!
//! and the 27 are the errors at `T_ref`. Without a temperature they are compiled out.

use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};

use kernels::{mul, mul_transpose, with_avx2};

use crate::maths::attitude::skew;
use crate::maths::earth::Earth;
use crate::model::layout::{
    has_geometry, has_markov, has_thermal, markov_accel, markov_gyro, parameter_count, thermal, BA, BG, CENTRE, DA, DELAY, DKA, DKG, DV, LEVER_X, LEVER_Y,
    MARKOV_STATE_COUNT,
};
use crate::model::layout::{CANONICAL_MARKOV, CANONICAL_THERMAL};
use crate::model::layout::{ERROR_STATE_COUNT, EXTENDED_PARAMETER_COUNT, EXTENDED_STATE_COUNT, EXTENSION, NAV_STATE_COUNT, PINNED_ACCEL_MATRIX_ENTRIES, STATE_COUNT};
use crate::model::layout::{THERMAL_ACCEL_BIAS, THERMAL_ACCEL_SCALE, THERMAL_GYRO_BIAS, THERMAL_GYRO_SCALE};

pub type StateVector = SVector<f64, STATE_COUNT>;
pub type Covariance = SMatrix<f64, STATE_COUNT, STATE_COUNT>;
/// The covariance of the 27 parameter states, SI.
pub type ParameterCovariance = SMatrix<f64, ERROR_STATE_COUNT, ERROR_STATE_COUNT>;
/// The sensor-error coupling block `B` of `F` (6 x 27).
pub type Coupling = SMatrix<f64, NAV_STATE_COUNT, ERROR_STATE_COUNT>;
/// The extended model's filter: 6 + 27 + 10 states.
pub type ExtendedFilter = CalibrationFilter<EXTENDED_STATE_COUNT, EXTENDED_PARAMETER_COUNT>;
/// The covariance of the twelve thermal states, SI per C^2.
pub type ThermalCovariance = SMatrix<f64, { crate::model::layout::THERMAL_STATE_COUNT }, { crate::model::layout::THERMAL_STATE_COUNT }>;
/// The covariance of the parameter states before the thermal ones (the 27, and the ten
/// geometry states of the extended model; rows past them zero) with the twelve, SI.
pub type ThermalCrossCovariance = SMatrix<f64, EXTENDED_PARAMETER_COUNT, { crate::model::layout::THERMAL_STATE_COUNT }>;
/// The covariance of the extended model's 37 parameter states, SI.
pub type ExtendedParameterCovariance = SMatrix<f64, EXTENDED_PARAMETER_COUNT, EXTENDED_PARAMETER_COUNT>;

/// The bias instability the filter models with Gauss-Markov states (see the module doc), SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BiasInstability {
    /// Stationary 1-sigma of the gyro bias's wandering part, rad/s.
    pub gyro_sigma_rad_per_s: f64,
    /// Stationary 1-sigma of the accelerometer bias's wandering part, m/s^2.
    pub accel_sigma_m_per_s2: f64,
    /// Correlation time `T_c`, s.
    pub correlation_time_s: f64,
}

impl BiasInstability {
    /// The stationary 1-sigma of the six Markov states (gyro, then accelerometer).
    fn sigma(&self) -> [f64; MARKOV_STATE_COUNT] {
        std::array::from_fn(|i| if i < 3 { self.gyro_sigma_rad_per_s } else { self.accel_sigma_m_per_s2 })
    }
}

/// The thermal states' reference temperature and prior (see the module doc), SI per C.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThermalTuning {
    /// `T_ref`, deg C: the 27 are the errors there.
    pub reference_c: f64,
    /// Gyro bias change, rad/s per C.
    pub gyro_bias_sigma_rad_per_s_per_c: f64,
    /// Accelerometer bias change, m/s^2 per C.
    pub accel_bias_sigma_m_per_s2_per_c: f64,
    /// Gyro scale-factor change, per C.
    pub gyro_scale_sigma_per_c: f64,
    /// Accelerometer scale-factor change, per C.
    pub accel_scale_sigma_per_c: f64,
}

/// The span over which the default thermal prior lets a parameter change by its own prior
/// 1-sigma, C ([`ThermalTuning::from_prior`]): a warm-up's or a chamber's range.
pub const THERMAL_PRIOR_SPAN_C: f64 = 10.0;

impl ThermalTuning {
    /// The thermal prior implied by the parameters' own: each may change by its prior 1-sigma
    /// over [`THERMAL_PRIOR_SPAN_C`], whatever the grade.
    pub fn from_prior(reference_c: f64, tuning: &FilterTuning) -> Self {
        ThermalTuning {
            reference_c,
            gyro_bias_sigma_rad_per_s_per_c: tuning.gyro_bias_sigma_rad_per_s / THERMAL_PRIOR_SPAN_C,
            accel_bias_sigma_m_per_s2_per_c: tuning.accel_bias_sigma_m_per_s2 / THERMAL_PRIOR_SPAN_C,
            gyro_scale_sigma_per_c: tuning.gyro_scale_sigma / THERMAL_PRIOR_SPAN_C,
            accel_scale_sigma_per_c: tuning.accel_scale_sigma / THERMAL_PRIOR_SPAN_C,
        }
    }

    /// The prior 1-sigma of the twelve states, in their block order.
    pub fn sigma(&self) -> [f64; crate::model::layout::THERMAL_STATE_COUNT] {
        std::array::from_fn(|i| {
            [self.gyro_bias_sigma_rad_per_s_per_c, self.accel_bias_sigma_m_per_s2_per_c, self.gyro_scale_sigma_per_c, self.accel_scale_sigma_per_c][i / 3]
        })
    }
}

/// The paper model with Gauss-Markov bias states: 6 + 27 + 6.
pub type PaperMarkovFilter =
    CalibrationFilter<{ NAV_STATE_COUNT + crate::model::layout::PAPER_MARKOV_PARAMETER_COUNT }, { crate::model::layout::PAPER_MARKOV_PARAMETER_COUNT }>;
/// The extended model with Gauss-Markov bias states: 6 + 37 + 6.
pub type ExtendedMarkovFilter =
    CalibrationFilter<{ NAV_STATE_COUNT + crate::model::layout::EXTENDED_MARKOV_PARAMETER_COUNT }, { crate::model::layout::EXTENDED_MARKOV_PARAMETER_COUNT }>;

/// The paper model with thermal states: 6 + 27 + 12.
pub type PaperThermalFilter = CalibrationFilter<{ NAV_STATE_COUNT + parameter_count(false, true, false) }, { parameter_count(false, true, false) }>;
/// The extended model with thermal states: 6 + 37 + 12.
pub type ExtendedThermalFilter = CalibrationFilter<{ NAV_STATE_COUNT + parameter_count(true, true, false) }, { parameter_count(true, true, false) }>;
/// The paper model with thermal and Gauss-Markov bias states: 6 + 27 + 12 + 6.
pub type PaperThermalMarkovFilter = CalibrationFilter<{ NAV_STATE_COUNT + parameter_count(false, true, true) }, { parameter_count(false, true, true) }>;
/// The extended model with thermal and Gauss-Markov bias states: 6 + 37 + 12 + 6.
pub type ExtendedThermalMarkovFilter = CalibrationFilter<{ NAV_STATE_COUNT + parameter_count(true, true, true) }, { parameter_count(true, true, true) }>;

/// Initial 1-sigma of the extended model's extra states, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtensionTuning {
    /// Inner lever arms, each component, m.
    pub inner_lever_arm_sigma_m: f64,
    /// Accelerometer delay, s.
    pub accel_delay_sigma_s: f64,
    /// Rotation-centre offset, each component, m.
    pub rotation_centre_offset_sigma_m: f64,
}

/// The body motion the extension's couplings need over one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyMotion {
    /// `dw_ib^b/dt`, rad/s^2.
    pub w_dot_rad_per_s2: Vector3<f64>,
    /// `w_nb^b = w_ib^b - C_n^b w_in^n`, rad/s.
    pub w_nb_rad_per_s: Vector3<f64>,
}

/// Initial 1-sigma of every state and the noise the filter assumes, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterTuning {
    /// Attitude error phi, rad (per axis: E, N, U).
    pub attitude_sigma_rad: [f64; 3],
    /// Velocity error, m/s.
    pub velocity_sigma_m_per_s: f64,
    /// Gyro bias, rad/s.
    pub gyro_bias_sigma_rad_per_s: f64,
    /// Accelerometer bias, m/s^2.
    pub accel_bias_sigma_m_per_s2: f64,
    /// Gyro scale factors (diagonal of dKg).
    pub gyro_scale_sigma: f64,
    /// Gyro misalignments (off-diagonal of dKg), rad.
    pub gyro_misalignment_sigma_rad: f64,
    /// Accelerometer scale factors (diagonal of dKa).
    pub accel_scale_sigma: f64,
    /// Accelerometer misalignments (lower triangle of dKa), rad.
    pub accel_misalignment_sigma_rad: f64,
    /// Accelerometer quadratic, s^2/m.
    pub accel_quadratic_sigma_s2_per_m: f64,
    /// Angle random walk assumed, rad/sqrt(s).
    pub arw_rad_per_sqrt_s: f64,
    /// Velocity random walk assumed, (m/s)/sqrt(s).
    pub vrw_m_per_s_per_sqrt_s: f64,
    /// Velocity measurement noise, m/s (1-sigma).
    pub measurement_sigma_m_per_s: f64,
}

impl FilterTuning {
    /// The initial covariance `P_0` (diagonal; the upper triangle of dKa pinned at zero).
    pub fn initial_covariance(&self) -> Covariance {
        self.initial_covariance_of(None)
    }

    /// `P_0` of the extended model: the 33 as [`Self::initial_covariance`], then the extension.
    pub fn extended_initial_covariance(&self, extension: &ExtensionTuning) -> SMatrix<f64, EXTENDED_STATE_COUNT, EXTENDED_STATE_COUNT> {
        self.initial_covariance_of(Some(extension))
    }

    /// `P_0` of the model with `N` states: the extension's states when `extension` is given,
    /// the thermal states when `thermal_tuning` is, the Markov states (stationary variance)
    /// when `markov` is.
    pub fn model_initial_covariance<const N: usize>(
        &self,
        extension: Option<&ExtensionTuning>,
        thermal_tuning: Option<&ThermalTuning>,
        markov: Option<&BiasInstability>,
    ) -> SMatrix<f64, N, N> {
        let mut p0 = self.initial_covariance_of::<N>(extension);
        if let Some(t) = thermal_tuning {
            let first = NAV_STATE_COUNT + thermal(N - NAV_STATE_COUNT);
            for (i, sigma) in t.sigma().into_iter().enumerate() {
                p0[(first + i, first + i)] = sigma * sigma;
            }
        }
        if let Some(m) = markov {
            let first = N - MARKOV_STATE_COUNT;
            for (i, sigma) in m.sigma().into_iter().enumerate() {
                p0[(first + i, first + i)] = sigma * sigma;
            }
        }
        p0
    }

    fn initial_covariance_of<const N: usize>(&self, extension: Option<&ExtensionTuning>) -> SMatrix<f64, N, N> {
        let mut sigma = SVector::<f64, N>::zeros();
        for i in 0..3 {
            sigma[i] = self.attitude_sigma_rad[i];
            sigma[DV + i] = self.velocity_sigma_m_per_s;
            let p = NAV_STATE_COUNT;
            sigma[p + BG + i] = self.gyro_bias_sigma_rad_per_s;
            sigma[p + BA + i] = self.accel_bias_sigma_m_per_s2;
            sigma[p + DA + i] = self.accel_quadratic_sigma_s2_per_m;
            for j in 0..3 {
                let (gyro, accel) =
                    if i == j { (self.gyro_scale_sigma, self.accel_scale_sigma) } else { (self.gyro_misalignment_sigma_rad, self.accel_misalignment_sigma_rad) };
                sigma[p + DKG + 3 * i + j] = gyro;
                sigma[p + DKA + 3 * i + j] = accel;
            }
        }
        for &entry in &PINNED_ACCEL_MATRIX_ENTRIES {
            sigma[NAV_STATE_COUNT + DKA + entry] = 0.0;
        }
        if let Some(e) = extension {
            let p = NAV_STATE_COUNT;
            for i in 0..3 {
                sigma[p + LEVER_X + i] = e.inner_lever_arm_sigma_m;
                sigma[p + LEVER_Y + i] = e.inner_lever_arm_sigma_m;
                sigma[p + CENTRE + i] = e.rotation_centre_offset_sigma_m;
            }
            sigma[p + DELAY] = e.accel_delay_sigma_s;
        }
        SMatrix::<f64, N, N>::from_diagonal(&sigma.component_mul(&sigma))
    }
}

/// The coupling `B` of one sample, written out as a matrix (the filter itself only keeps
/// running sums of it): rows phi `-C_b^n [I | w^T (x) I]` on Bg and dKg, rows dv
/// `C_b^n [I | f^T (x) I | diag(f.^2)]` on Ba, dKa and Da.
pub fn sensor_coupling(c_bn: &Matrix3<f64>, w_ib_b: &Vector3<f64>, f_b: &Vector3<f64>) -> Coupling {
    coupling(c_bn, w_ib_b, f_b, None)
}

/// [`sensor_coupling`] for `P` parameter states; with the extended model's `P` and a
/// `motion`, also the extension's columns: rows dv `C_b^n e_i e_i^T (dW + W^2)` on `rho_i`
/// (i = x, y) and `C_b^n (w_nb^b x f^b)` on `tau`.
pub fn coupling<const P: usize>(c_bn: &Matrix3<f64>, w_ib_b: &Vector3<f64>, f_b: &Vector3<f64>, motion: Option<&BodyMotion>) -> SMatrix<f64, NAV_STATE_COUNT, P> {
    let mut b = SMatrix::<f64, NAV_STATE_COUNT, P>::zeros();
    for_each_coupling::<P>(c_bn, w_ib_b, f_b, motion, 0.0, |row, column, value| b[(row, column)] = value);
    b
}

/// Calls `entry(row, column, value)` once for every entry of [`coupling`] that is not zero by
/// its structure (the rest of `B` is zero whatever the motion): 81 entries of the paper's 162,
/// 102 of the extended model's 222; the thermal states add 36, scaled by the temperature
/// offset `temperature_offset_c` (`T - T_ref`).
fn for_each_coupling<const P: usize>(
    c_bn: &Matrix3<f64>,
    w_ib_b: &Vector3<f64>,
    f_b: &Vector3<f64>,
    motion: Option<&BodyMotion>,
    temperature_offset_c: f64,
    mut entry: impl FnMut(usize, usize, f64),
) {
    for r in 0..3 {
        for i in 0..3 {
            let c = c_bn[(r, i)];
            entry(r, BG + i, -c);
            entry(DV + r, BA + i, c);
            entry(DV + r, DA + i, c * f_b[i] * f_b[i]);
            for j in 0..3 {
                entry(r, DKG + 3 * i + j, -c * w_ib_b[j]);
                entry(DV + r, DKA + 3 * i + j, c * f_b[j]);
            }
        }
    }
    if has_markov(P) {
        // The wandering biases enter as the constant ones do.
        for r in 0..3 {
            for i in 0..3 {
                entry(r, markov_gyro(P) + i, -c_bn[(r, i)]);
                entry(DV + r, markov_accel(P) + i, c_bn[(r, i)]);
            }
        }
    }
    if has_thermal(P) {
        // The biases and scale factors at T: theirs at T_ref plus k (T - T_ref).
        let first = thermal(P);
        for r in 0..3 {
            for i in 0..3 {
                let c = c_bn[(r, i)] * temperature_offset_c;
                entry(r, first + THERMAL_GYRO_BIAS + i, -c);
                entry(r, first + THERMAL_GYRO_SCALE + i, -c * w_ib_b[i]);
                entry(DV + r, first + THERMAL_ACCEL_BIAS + i, c);
                entry(DV + r, first + THERMAL_ACCEL_SCALE + i, c * f_b[i]);
            }
        }
    }
    if let (true, Some(m)) = (has_geometry(P), motion) {
        let w = skew(w_ib_b);
        let lever = skew(&m.w_dot_rad_per_s2) + w * w;
        let delay = c_bn * m.w_nb_rad_per_s.cross(f_b);
        for r in 0..3 {
            for (axis, column) in [(0, LEVER_X), (1, LEVER_Y)] {
                for j in 0..3 {
                    entry(DV + r, column + j, c_bn[(r, axis)] * lever[(axis, j)]);
                }
            }
            entry(DV + r, DELAY, delay[r]);
        }
    }
}

/// The name of parameter state `state` (the longest layout's order, [`crate::model::layout::canonical_state`]:
/// the 27 of [`crate::model::errors::SensorErrors::to_state`], the geometry, the thermal states, the Markov states), e.g. `Bg_x`, `dKg_xy`, `Da_z`, for messages.
pub fn parameter_state_name(state: usize) -> String {
    const AXES: [&str; 3] = ["x", "y", "z"];
    if state >= CANONICAL_MARKOV {
        return format!("b{}_{}", if state < CANONICAL_MARKOV + 3 { "g" } else { "a" }, AXES[(state - CANONICAL_MARKOV) % 3]);
    }
    if state >= CANONICAL_THERMAL {
        return crate::model::thermal::THERMAL_STATE_NAMES.get(state - CANONICAL_THERMAL).map_or_else(|| format!("state {state}"), |name| name.to_string());
    }
    if state >= EXTENSION {
        return crate::model::geometry::GEOMETRY_STATE_NAMES.get(state - EXTENSION).map_or_else(|| format!("state {state}"), |name| name.to_string());
    }
    let (group, index) = match state {
        s if s < BA => ("Bg", s - BG),
        s if s < DKG => ("Ba", s - BA),
        s if s < DKA => ("dKg", s - DKG),
        s if s < DA => ("dKa", s - DKA),
        s => ("Da", s - DA),
    };
    match group {
        "dKg" | "dKa" => format!("{group}_{}{}", AXES[index / 3], AXES[index % 3]),
        _ => format!("{group}_{}", AXES.get(index).unwrap_or(&"?")),
    }
}

/// Why a measurement update could not be made.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// NaN or infinity in the innovation or its covariance: the state has blown up.
    #[error("the velocity innovation {innovation_m_per_s:?} m/s or its variance {variance_m2_per_s2:?} m^2/s^2 is not finite")]
    NotFinite { innovation_m_per_s: [f64; 3], variance_m2_per_s2: [f64; 3] },
    /// The innovation covariance failed its Cholesky decomposition: `P` is no longer a
    /// covariance (numerical breakdown).
    #[error("the innovation covariance is not positive definite (variances {variance_m2_per_s2:?} m^2/s^2): the filter covariance broke down")]
    NotPositiveDefinite { variance_m2_per_s2: [f64; 3] },
}

/// Running sums over the samples of one propagation block.
#[derive(Clone, Copy, Debug)]
struct Block<const P: usize> {
    /// `sum B_k dt_k`.
    b_dt: SMatrix<f64, NAV_STATE_COUNT, P>,
    /// `sum B_k dt_k tau_k`, `tau_k` the middle of sample k from the block start.
    b_dt_tau: SMatrix<f64, NAV_STATE_COUNT, P>,
    /// `sum f^n dt`, for the mean specific force in `A`.
    f_n_dt: Vector3<f64>,
    /// Block length so far, s.
    duration_s: f64,
}

impl<const P: usize> Block<P> {
    fn new() -> Self {
        Block { b_dt: SMatrix::zeros(), b_dt_tau: SMatrix::zeros(), f_n_dt: Vector3::zeros(), duration_s: 0.0 }
    }
}

/// In debug builds, check that the Joseph update left `P` symmetric to rounding,
/// relative to the scale of each entry's row and column.
fn debug_assert_symmetric<const N: usize>(p: &SMatrix<f64, N, N>) {
    if cfg!(debug_assertions) {
        for i in 0..N {
            for j in 0..i {
                let scale = (p[(i, i)] * p[(j, j)]).abs().sqrt() + f64::MIN_POSITIVE;
                let asymmetry = (p[(i, j)] - p[(j, i)]).abs() / scale;
                assert!(asymmetry < 1e-8, "P asymmetric at ({i}, {j}): {asymmetry:e}");
            }
        }
    }
}

/// The 33-state filter.
///
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// use sinscal::maths::earth::Earth;
/// use sinscal::filter::{CalibrationFilter, FilterTuning};
/// let tuning = FilterTuning {
///     attitude_sigma_rad: [1e-3; 3], velocity_sigma_m_per_s: 0.1,
///     gyro_bias_sigma_rad_per_s: 1e-6, accel_bias_sigma_m_per_s2: 1e-3,
///     gyro_scale_sigma: 1e-3, gyro_misalignment_sigma_rad: 1e-3,
///     accel_scale_sigma: 1e-3, accel_misalignment_sigma_rad: 1e-3,
///     accel_quadratic_sigma_s2_per_m: 1e-4,
///     arw_rad_per_sqrt_s: 1e-7, vrw_m_per_s_per_sqrt_s: 1e-5, measurement_sigma_m_per_s: 1e-4,
/// };
/// let mut filter = CalibrationFilter::new(Earth::at(0.6, 0.0), &tuning);
/// let f_b = Vector3::new(0.0, 0.0, 9.8);
/// for _ in 0..10 {
///     filter.accumulate(&Matrix3::identity(), &Vector3::zeros(), &f_b, 0.01);
/// }
/// filter.propagate();
/// let nis = filter.update(&Vector3::zeros()).unwrap();
/// assert!(nis.abs() < 1e-12);
/// assert!(filter.sigma()[3] < 0.1);
/// ```
///
/// `N` states, of which `P = N - 6` parameters: the paper's 33 (the default) or the
/// extended model's 43 ([`ExtendedFilter`]).
#[derive(Clone, Debug)]
pub struct CalibrationFilter<const N: usize = STATE_COUNT, const P: usize = ERROR_STATE_COUNT> {
    earth: Earth,
    /// State estimate `x`.
    pub x: SVector<f64, N>,
    /// Error covariance `P`.
    pub p: SMatrix<f64, N, N>,
    q_phi: f64,
    q_dv: f64,
    r: Matrix3<f64>,
    /// The Markov states' model (only with `P` carrying them).
    markov: Option<BiasInstability>,
    block: Block<P>,
    /// The last update's innovation whitened, `L^-1 nu` (`S = L L^T`): unit normal and
    /// white while the model holds ([`crate::stages::adequacy`]).
    pub whitened_innovation: Vector3<f64>,
}

impl CalibrationFilter {
    /// A filter at rest: `x = 0`, `P = P_0`.
    pub fn new(earth: Earth, tuning: &FilterTuning) -> Self {
        Self::with_covariance(earth, tuning, tuning.initial_covariance())
    }
}

impl ExtendedFilter {
    /// The extended model's filter at rest.
    pub fn extended(earth: Earth, tuning: &FilterTuning, extension: &ExtensionTuning) -> Self {
        Self::with_covariance(earth, tuning, tuning.extended_initial_covariance(extension))
    }
}

impl<const N: usize, const P: usize> CalibrationFilter<N, P> {
    /// The filter of any model at rest: the extension's states when `extension` is given, the
    /// thermal states when `thermal_tuning` is, the Markov states when `markov` is; `N` and
    /// `P` must be the matching counts ([`CalibrationFilter`], [`ExtendedFilter`],
    /// [`PaperMarkovFilter`], [`PaperThermalFilter`], ...).
    pub fn for_model(
        earth: Earth,
        tuning: &FilterTuning,
        extension: Option<&ExtensionTuning>,
        thermal_tuning: Option<&ThermalTuning>,
        markov: Option<&BiasInstability>,
    ) -> Self {
        debug_assert_eq!((has_geometry(P), has_thermal(P), has_markov(P)), (extension.is_some(), thermal_tuning.is_some(), markov.is_some()));
        let filter = Self::with_covariance(earth, tuning, tuning.model_initial_covariance::<N>(extension, thermal_tuning, markov));
        CalibrationFilter { markov: markov.copied().filter(|_| has_markov(P)), ..filter }
    }

    fn with_covariance(earth: Earth, tuning: &FilterTuning, p0: SMatrix<f64, N, N>) -> Self {
        debug_assert_eq!(N, NAV_STATE_COUNT + P);
        let measurement_variance = tuning.measurement_sigma_m_per_s.powi(2);
        CalibrationFilter {
            earth,
            x: SVector::zeros(),
            p: p0,
            q_phi: tuning.arw_rad_per_sqrt_s.powi(2),
            q_dv: tuning.vrw_m_per_s_per_sqrt_s.powi(2),
            r: Matrix3::from_diagonal_element(measurement_variance),
            markov: None,
            block: Block::new(),
            whitened_innovation: Vector3::zeros(),
        }
    }

    /// Add one sample to the current block: `c_bn_mid` the attitude at the middle of the
    /// interval, `w_ib_b` and `f_b` the mean measured rate and specific force over it.
    ///
    /// `B_k` has rows phi: `-C` on Bg, `-C[r][i] w_j` on dKg(i, j); rows dv: `C` on Ba,
    /// `C[r][i] f_j` on dKa(i, j), `C[r][i] f_i^2` on Da(i).
    pub fn accumulate(&mut self, c_bn_mid: &Matrix3<f64>, w_ib_b: &Vector3<f64>, f_b: &Vector3<f64>, dt: f64) {
        self.accumulate_moving(c_bn_mid, w_ib_b, f_b, None, 0.0, dt);
    }

    /// [`Self::accumulate`] with the body motion the extended model's couplings need and the
    /// sample's temperature offset `T - T_ref` the thermal states' couplings need (C).
    pub fn accumulate_moving(
        &mut self,
        c_bn_mid: &Matrix3<f64>,
        w_ib_b: &Vector3<f64>,
        f_b: &Vector3<f64>,
        motion: Option<&BodyMotion>,
        temperature_offset_c: f64,
        dt: f64,
    ) {
        let block = &mut self.block;
        let tau = block.duration_s + 0.5 * dt;
        // Only the structurally non-zero entries of `B_k`: the others add zeros.
        let dt_tau = dt * tau;
        let (b_dt, b_dt_tau) = (&mut block.b_dt, &mut block.b_dt_tau);
        for_each_coupling::<P>(c_bn_mid, w_ib_b, f_b, motion, temperature_offset_c, |row, column, value| {
            b_dt[(row, column)] += value * dt;
            b_dt_tau[(row, column)] += value * dt_tau;
        });
        block.f_n_dt += c_bn_mid * f_b * dt;
        block.duration_s += dt;
    }

    /// Length of the block accumulated so far, s.
    pub fn block_duration_s(&self) -> f64 {
        self.block.duration_s
    }

    /// The navigation-error dynamics `A` at mean specific force `f_n`, in the frame the
    /// calibration navigates in ([`crate::navigation::mechanization::CALIBRATION_FRAME`]: fixed at the site,
    /// so no transport rate and no Schuler coupling):
    ///
    /// `A = [[-[w_ie x], 0], [[f^n x], -[2 w_ie x]]]`.
    pub fn nav_dynamics(&self, f_n: &Vector3<f64>) -> Matrix6<f64> {
        let w_ie = self.earth.w_ie_n;
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&w_ie)));
        a.fixed_view_mut::<3, 3>(DV, 0).copy_from(&skew(f_n));
        a.fixed_view_mut::<3, 3>(DV, DV).copy_from(&(-skew(&(2.0 * w_ie))));
        a
    }

    /// Propagate `x` and `P` over the accumulated block, then start a new block.
    pub fn propagate(&mut self) {
        let block = std::mem::replace(&mut self.block, Block::new());
        let t = block.duration_s;
        if t <= 0.0 {
            return;
        }
        let a = self.nav_dynamics(&(block.f_n_dt / t));
        let a_t = a * t;
        let phi_ee = Matrix6::identity() + a_t + 0.5 * a_t * a_t;
        // sum_k (I + A (T - tau_k)) B_k dt_k = S0 + A (T S0 - S_tau).
        let mut phi_ep: SMatrix<f64, NAV_STATE_COUNT, P> = block.b_dt + mul(&a, &(block.b_dt * t - block.b_dt_tau));
        // The Markov states decay over the block: their coupling weighs sample k by 1 - tau_k / T_c.
        let markov = self.markov.filter(|_| has_markov(P));
        if let Some(m) = &markov {
            let first = P - MARKOV_STATE_COUNT;
            let decayed = block.b_dt_tau.fixed_columns::<MARKOV_STATE_COUNT>(first) / m.correlation_time_s;
            let mut columns = phi_ep.fixed_columns_mut::<MARKOV_STATE_COUNT>(first);
            columns -= decayed;
        }

        let (x_e, x_p) = (self.x.fixed_rows::<NAV_STATE_COUNT>(0).into_owned(), self.x.fixed_rows::<P>(NAV_STATE_COUNT).into_owned());
        self.x.fixed_rows_mut::<NAV_STATE_COUNT>(0).copy_from(&(phi_ee * x_e + phi_ep * x_p));

        let p_ee = self.p.fixed_view::<NAV_STATE_COUNT, NAV_STATE_COUNT>(0, 0).into_owned();
        let p_ep = self.p.fixed_view::<NAV_STATE_COUNT, P>(0, NAV_STATE_COUNT).into_owned();
        let p_pe = self.p.fixed_view::<P, NAV_STATE_COUNT>(NAV_STATE_COUNT, 0);
        let p_pp = self.p.fixed_view::<P, P>(NAV_STATE_COUNT, NAV_STATE_COUNT);
        let (m, m_t, mut p_ee_new) = with_avx2(|| {
            // The new P_pe = M^T = P_pe Phi_ee^T + P_pp Phi_ep^T: P is exactly symmetric, so
            // each entry is the same sum in the same order as M's (the same bits), and its long
            // columns keep the vector units busy where M's six-row ones would wait.
            let m_t: SMatrix<f64, P, NAV_STATE_COUNT> = mul_transpose(&p_pe, &phi_ee) + mul_transpose(&p_pp, &phi_ep);
            let m = m_t.transpose();
            let n: Matrix6<f64> = mul(&phi_ee, &p_ee) + mul_transpose(&phi_ep, &p_ep);
            (m, m_t, mul_transpose(&n, &phi_ee) + mul_transpose(&m, &phi_ep))
        });
        let q = Vector6::new(self.q_phi, self.q_phi, self.q_phi, self.q_dv, self.q_dv, self.q_dv) * t;
        p_ee_new += Matrix6::from_diagonal(&q);
        // Symmetrise the small block; the rest is copied, so P stays exactly symmetric.
        let p_ee_new = 0.5 * (p_ee_new + p_ee_new.transpose());
        self.p.fixed_view_mut::<NAV_STATE_COUNT, NAV_STATE_COUNT>(0, 0).copy_from(&p_ee_new);
        self.p.fixed_view_mut::<NAV_STATE_COUNT, P>(0, NAV_STATE_COUNT).copy_from(&m);
        self.p.fixed_view_mut::<P, NAV_STATE_COUNT>(NAV_STATE_COUNT, 0).copy_from(&m_t);
        if let Some(m) = markov {
            self.decay_markov_states(&m, t);
        }
    }

    /// `b <- a b` and `P <- D P D + Q` with `D = diag(1, .., a I)`, `a = exp(-T / T_c)`,
    /// `Q = sigma^2 (1 - a^2)` on the Markov states: the parameter block is no longer
    /// constant there. Exactly symmetric: rows and columns are scaled alike.
    fn decay_markov_states(&mut self, m: &BiasInstability, t: f64) {
        let a = (-t / m.correlation_time_s).exp();
        let first = N - MARKOV_STATE_COUNT;
        for (i, sigma) in m.sigma().into_iter().enumerate() {
            let state = first + i;
            self.x[state] *= a;
            for j in 0..N {
                self.p[(state, j)] *= a;
            }
            for j in 0..N {
                self.p[(j, state)] *= a;
            }
            self.p[(state, state)] += sigma * sigma * (1.0 - a * a);
        }
    }

    /// 1-sigma of every state, `sqrt(diag P)`.
    pub fn sigma(&self) -> SVector<f64, N> {
        self.p.diagonal().map(|v| v.max(0.0).sqrt())
    }

    /// The parameter estimates (27, or 37 in the extended model).
    pub fn parameter_estimate(&self) -> [f64; P] {
        self.x.fixed_rows::<P>(NAV_STATE_COUNT).into_owned().into()
    }

    /// The covariance of the parameter states (the parameter block of `P`).
    pub fn parameter_covariance(&self) -> SMatrix<f64, P, P> {
        self.p.fixed_view::<P, P>(NAV_STATE_COUNT, NAV_STATE_COUNT).into_owned()
    }

    /// The parameter 1-sigmas.
    pub fn parameter_sigma(&self) -> [f64; P] {
        self.sigma().fixed_rows::<P>(NAV_STATE_COUNT).into_owned().into()
    }
}

mod kernels;
#[cfg(test)]
mod tests;
pub mod update;
