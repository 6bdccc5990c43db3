//! The sensor error model (docs/src/design.md, "The sensor error model"): 24 parameters, the forward model that
//! corrupts true rates and specific forces, its exact inverse, and the fold that
//! composes a residual estimate into an accumulated parameter set.
//!
//! Per axis i, with j, k the other two:
//!
//! ```text
//! gyro   w~_i = w_i + Bg_i + Kg_i w_i + Mg_ij w_j + Mg_ik w_k
//! accel  f~_i = f_i + Ba_i + Ka_i f_i + Ma_ij f_j + Ma_ik f_k + Da_i f_i^2
//! ```
//!
//! In matrix form `w~ = Bg + (I + dKg) w` and `f~ = Ba + (I + dKa) f + Da .* f.^2`,
//! where `dKg` has the scale factors on its diagonal and the misalignments off it
//! (`dKg[i][j] = Mg_ij`), and `dKa` likewise with its upper triangle zero because the
//! accelerometers define the body axes.
//!
//! ```
//! use nalgebra::Vector3;
//! use sinscal::model::errors::{ParameterSet, SensorErrors};
//! let errors = SensorErrors::from_parameters(&ParameterSet::paper_preset());
//! let f = Vector3::new(0.1, -0.2, 9.8);
//! let back = errors.compensate_specific_force(&errors.corrupt_specific_force(&f));
//! assert!((back - f).norm() < 1e-14);
//! ```

use crate::model::layout::{BA, BG, DA, DKA, DKG};
use crate::model::layout::{ERROR_STATE_COUNT, PINNED_ACCEL_MATRIX_ENTRIES};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::maths::units::{ARCSEC, DEG_PER_H, MICRO_G, MICRO_S2_PER_M, PPM};

/// The 24 error parameters in SI units, in the matrix form the equations use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorErrors {
    /// Gyro bias Bg, rad/s.
    pub gyro_bias_rad_per_s: Vector3<f64>,
    /// Gyro error matrix dKg: diagonal Kg (scale factor), off-diagonal Mg (misalignment), rad/rad.
    pub gyro_matrix: Matrix3<f64>,
    /// Accelerometer bias Ba, m/s^2.
    pub accel_bias_m_per_s2: Vector3<f64>,
    /// Accelerometer error matrix dKa: diagonal Ka, strictly lower Ma, upper triangle zero.
    pub accel_matrix: Matrix3<f64>,
    /// Accelerometer quadratic Da, s^2/m (multiplies f_i^2).
    pub accel_quadratic_s2_per_m: Vector3<f64>,
}

impl Default for SensorErrors {
    fn default() -> Self {
        Self::zero()
    }
}

impl SensorErrors {
    /// A perfect IMU.
    pub fn zero() -> Self {
        SensorErrors {
            gyro_bias_rad_per_s: Vector3::zeros(),
            gyro_matrix: Matrix3::zeros(),
            accel_bias_m_per_s2: Vector3::zeros(),
            accel_matrix: Matrix3::zeros(),
            accel_quadratic_s2_per_m: Vector3::zeros(),
        }
    }

    /// `w~ = Bg + (I + dKg) w`.
    pub fn corrupt_rate(&self, w_ib_b: &Vector3<f64>) -> Vector3<f64> {
        self.gyro_bias_rad_per_s + w_ib_b + self.gyro_matrix * w_ib_b
    }

    /// `f~ = Ba + (I + dKa) f + Da .* f.^2`.
    pub fn corrupt_specific_force(&self, f_b: &Vector3<f64>) -> Vector3<f64> {
        self.accel_bias_m_per_s2 + f_b + self.accel_matrix * f_b + self.accel_quadratic_s2_per_m.component_mul(&f_b.component_mul(f_b))
    }

    /// Exact inverse of [`Self::corrupt_rate`]: `w = (I + dKg)^-1 (w~ - Bg)`.
    pub fn compensate_rate(&self, w_measured: &Vector3<f64>) -> Vector3<f64> {
        self.gyro_inverse() * (w_measured - self.gyro_bias_rad_per_s)
    }

    /// `(I + dKg)^-1`, computed once by the compensator and reused per sample. Parameter
    /// sets from users are checked against [`MAX_PARAMETER_MAGNITUDE`] (config presets,
    /// calibration files), which keeps `I + dKg` invertible; the identity fallback is
    /// unreachable for them.
    pub fn gyro_inverse(&self) -> Matrix3<f64> {
        (Matrix3::identity() + self.gyro_matrix).try_inverse().unwrap_or_else(Matrix3::identity)
    }

    /// Exact inverse of [`Self::corrupt_specific_force`], quadratic term included.
    ///
    /// Because dKa is lower triangular, row i involves only `f_0..f_i`, so the
    /// rows are solved in order, each a quadratic `Da_i f_i^2 + (1 + Ka_i) f_i = r_i`
    /// taken by its root near `r_i / (1 + Ka_i)` in the cancellation-free form
    /// `f_i = 2 r_i / (b + sqrt(b^2 + 4 Da_i r_i))`.
    /// Where the quadratic has no real root (`b^2 + 4 Da_i r_i < 0`, far beyond any real
    /// sensor's range for the Da a calibration finds) the discriminant is clamped to 0, the
    /// nearest real answer; [`Self::try_compensate_specific_force`] refuses instead.
    pub fn compensate_specific_force(&self, f_measured: &Vector3<f64>) -> Vector3<f64> {
        self.solve_specific_force(f_measured, false).unwrap_or_else(|_| Vector3::zeros())
    }

    /// [`Self::compensate_specific_force`], or the axis whose quadratic has no real root.
    pub fn try_compensate_specific_force(&self, f_measured: &Vector3<f64>) -> Result<Vector3<f64>, NoRealRoot> {
        self.solve_specific_force(f_measured, true)
    }

    fn solve_specific_force(&self, f_measured: &Vector3<f64>, strict: bool) -> Result<Vector3<f64>, NoRealRoot> {
        debug_assert!(PINNED_ACCEL_MATRIX_ENTRIES.iter().all(|&e| self.accel_matrix[(e / 3, e % 3)] == 0.0));
        let mut f = Vector3::zeros();
        for i in 0..3 {
            let mut rhs = f_measured[i] - self.accel_bias_m_per_s2[i];
            for j in 0..i {
                rhs -= self.accel_matrix[(i, j)] * f[j];
            }
            let b = 1.0 + self.accel_matrix[(i, i)];
            let a = self.accel_quadratic_s2_per_m[i];
            let discriminant = b * b + 4.0 * a * rhs;
            if strict && (discriminant.is_nan() || discriminant < 0.0) {
                return Err(NoRealRoot { axis: i, measured_m_per_s2: f_measured[i], discriminant });
            }
            f[i] = 2.0 * rhs / (b + discriminant.max(0.0).sqrt());
        }
        Ok(f)
    }

    /// The 27 filter states of this parameter set, in the filter's state order (docs/src/design.md, "The Kalman filter"):
    /// Bg (3), Ba (3), dKg (9, row-major), dKa (9, row-major), Da (3).
    pub fn to_state(&self) -> [f64; ERROR_STATE_COUNT] {
        let mut state = [0.0; ERROR_STATE_COUNT];
        for i in 0..3 {
            state[BG + i] = self.gyro_bias_rad_per_s[i];
            state[BA + i] = self.accel_bias_m_per_s2[i];
            state[DA + i] = self.accel_quadratic_s2_per_m[i];
            for j in 0..3 {
                state[DKG + 3 * i + j] = self.gyro_matrix[(i, j)];
                state[DKA + 3 * i + j] = self.accel_matrix[(i, j)];
            }
        }
        state
    }

    /// Inverse of [`Self::to_state`].
    pub fn from_state(state: &[f64; ERROR_STATE_COUNT]) -> Self {
        SensorErrors {
            gyro_bias_rad_per_s: Vector3::from_row_slice(&state[BG..BA]),
            accel_bias_m_per_s2: Vector3::from_row_slice(&state[BA..DKG]),
            gyro_matrix: Matrix3::from_row_slice(&state[DKG..DKA]),
            accel_matrix: Matrix3::from_row_slice(&state[DKA..DA]),
            accel_quadratic_s2_per_m: Vector3::from_row_slice(&state[DA..ERROR_STATE_COUNT]),
        }
    }

    /// Compose a residual estimated on data already compensated with `self`.
    ///
    /// If the compensated data obey `w_c = dBg + (I + ddKg) w`, the raw data obey
    /// `w~ = Bg + (I + dKg) w_c`, so exactly `Bg' = Bg + (I + dKg) dBg` and
    /// `I + dKg' = (I + dKg)(I + ddKg)`. The accelerometer fold is the same to
    /// first order in the residual, plus the two cross terms the quadratic makes:
    /// `Ka'_i += 2 Da_i dBa_i` and `Da'_i = Da_i + (1 + Ka_i) dDa_i + 2 Da_i dKa_i`.
    pub fn fold(&self, residual: &SensorErrors) -> SensorErrors {
        let identity = Matrix3::identity();
        let gyro_scale = identity + self.gyro_matrix;
        let accel_scale = identity + self.accel_matrix;
        let mut accel_matrix = accel_scale * (identity + residual.accel_matrix) - identity;
        let mut accel_quadratic = self.accel_quadratic_s2_per_m;
        for i in 0..3 {
            let da = self.accel_quadratic_s2_per_m[i];
            accel_matrix[(i, i)] += 2.0 * da * residual.accel_bias_m_per_s2[i];
            accel_quadratic[i] += accel_scale[(i, i)] * residual.accel_quadratic_s2_per_m[i] + 2.0 * da * residual.accel_matrix[(i, i)];
        }
        for &entry in &PINNED_ACCEL_MATRIX_ENTRIES {
            accel_matrix[(entry / 3, entry % 3)] = 0.0;
        }
        SensorErrors {
            gyro_bias_rad_per_s: self.gyro_bias_rad_per_s + gyro_scale * residual.gyro_bias_rad_per_s,
            gyro_matrix: gyro_scale * (identity + residual.gyro_matrix) - identity,
            accel_bias_m_per_s2: self.accel_bias_m_per_s2 + accel_scale * residual.accel_bias_m_per_s2,
            accel_matrix,
            accel_quadratic_s2_per_m: accel_quadratic,
        }
    }

    /// The parameter set in the units of the result schema (docs/src/formats.md, the result).
    pub fn to_parameters(&self) -> ParameterSet {
        let g = &self.gyro_matrix;
        let a = &self.accel_matrix;
        let scaled = |v: Vector3<f64>, unit: f64| [v.x / unit, v.y / unit, v.z / unit];
        ParameterSet {
            gyro_bias_deg_per_h: scaled(self.gyro_bias_rad_per_s, DEG_PER_H),
            gyro_scale_ppm: scaled(g.diagonal(), PPM),
            gyro_misalignment_arcsec: GyroMisalignment {
                xy: g[(0, 1)] / ARCSEC,
                xz: g[(0, 2)] / ARCSEC,
                yx: g[(1, 0)] / ARCSEC,
                yz: g[(1, 2)] / ARCSEC,
                zx: g[(2, 0)] / ARCSEC,
                zy: g[(2, 1)] / ARCSEC,
            },
            accel_bias_ug: scaled(self.accel_bias_m_per_s2, MICRO_G),
            accel_scale_ppm: scaled(a.diagonal(), PPM),
            accel_misalignment_arcsec: AccelMisalignment { yx: a[(1, 0)] / ARCSEC, zx: a[(2, 0)] / ARCSEC, zy: a[(2, 1)] / ARCSEC },
            accel_quadratic_micro_s2_per_m: scaled(self.accel_quadratic_s2_per_m, MICRO_S2_PER_M),
            ..ParameterSet::default()
        }
    }

    /// The SI parameter set of a report-unit one.
    pub fn from_parameters(p: &ParameterSet) -> Self {
        let vector = |v: &[f64; 3], unit: f64| Vector3::new(v[0], v[1], v[2]) * unit;
        let m = &p.gyro_misalignment_arcsec;
        let s = &p.gyro_scale_ppm;
        let gyro_matrix = Matrix3::new(s[0] * PPM, m.xy * ARCSEC, m.xz * ARCSEC, m.yx * ARCSEC, s[1] * PPM, m.yz * ARCSEC, m.zx * ARCSEC, m.zy * ARCSEC, s[2] * PPM);
        let m = &p.accel_misalignment_arcsec;
        let s = &p.accel_scale_ppm;
        let accel_matrix = Matrix3::new(s[0] * PPM, 0.0, 0.0, m.yx * ARCSEC, s[1] * PPM, 0.0, m.zx * ARCSEC, m.zy * ARCSEC, s[2] * PPM);
        SensorErrors {
            gyro_bias_rad_per_s: vector(&p.gyro_bias_deg_per_h, DEG_PER_H),
            gyro_matrix,
            accel_bias_m_per_s2: vector(&p.accel_bias_ug, MICRO_G),
            accel_matrix,
            accel_quadratic_s2_per_m: vector(&p.accel_quadratic_micro_s2_per_m, MICRO_S2_PER_M),
        }
    }
}

/// Gyro misalignments Mg_ij, arcsec: the sensitivity of gyro i to rate about axis j.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroMisalignment {
    pub xy: f64,
    pub xz: f64,
    pub yx: f64,
    pub yz: f64,
    pub zx: f64,
    pub zy: f64,
}

/// Accelerometer misalignments Ma_ij, arcsec (xy = xz = yz = 0 by definition of the body axes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelMisalignment {
    pub yx: f64,
    pub zx: f64,
    pub zy: f64,
}

/// The 24 parameters in the units of the result schema (docs/src/formats.md) (also the config's preset errors).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterSet {
    pub gyro_bias_deg_per_h: [f64; 3],
    pub gyro_scale_ppm: [f64; 3],
    pub gyro_misalignment_arcsec: GyroMisalignment,
    pub accel_bias_ug: [f64; 3],
    pub accel_scale_ppm: [f64; 3],
    pub accel_misalignment_arcsec: AccelMisalignment,
    pub accel_quadratic_micro_s2_per_m: [f64; 3],
    /// Extended model only: positions of accelerometers x and y relative to accelerometer z, body axes, m.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub inner_lever_arm_m: Option<InnerLeverArms>,
    /// Extended model only: accelerometer samples late relative to the gyros, s.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub accel_delay_s: Option<f64>,
    /// Extended model only: the reference point relative to the rotation centre, body axes, m.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rotation_centre_offset_m: Option<[f64; 3]>,
    /// Multi-pose (MEMS) calibrations only: the gyros' g-sensitivity `G`, deg/h per g
    /// (1 g = 9.80665 m/s^2): row i is gyro i, column j the specific force along j, so
    /// `w~ = Bg + (I + dKg) w + G f` ([`G_SENSITIVITY_UNIT`] converts to rad/s per m/s^2).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gyro_g_sensitivity_deg_per_h_per_g: Option<[[f64; 3]; 3]>,
    /// How the parameters change with temperature ([`crate::model::thermal`]); the 24 above
    /// are then at `thermal.reference_c`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub thermal: Option<crate::model::thermal::ThermalTerms>,
}

/// The compensated rate with the gyros' g-sensitivity `G` (rad/s per m/s^2) removed:
/// `w = (I + dKg)^-1 (w~ - Bg - G f)`, `f` the compensated specific force and
/// `gyro_inverse` = [`SensorErrors::gyro_inverse`].
pub fn compensate_rate_with_g_sensitivity(
    errors: &SensorErrors,
    gyro_inverse: &Matrix3<f64>,
    g_sensitivity: &Matrix3<f64>,
    w_measured: &Vector3<f64>,
    f_b: &Vector3<f64>,
) -> Vector3<f64> {
    gyro_inverse * (w_measured - errors.gyro_bias_rad_per_s - g_sensitivity * f_b)
}

/// One deg/h per g in SI, rad/s per m/s^2.
pub const G_SENSITIVITY_UNIT: f64 = DEG_PER_H / crate::maths::units::STANDARD_GRAVITY_M_PER_S2;

impl ParameterSet {
    /// The gyros' g-sensitivity in SI (rad/s per m/s^2; zero when the set has none).
    pub fn gyro_g_sensitivity(&self) -> Matrix3<f64> {
        self.gyro_g_sensitivity_deg_per_h_per_g.map_or_else(Matrix3::zeros, |rows| Matrix3::from_fn(|i, j| rows[i][j] * G_SENSITIVITY_UNIT))
    }
}

/// `{"x": [3], "y": [3]}`: the inner lever arms of accelerometers x and y, m.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InnerLeverArms {
    pub x: [f64; 3],
    pub y: [f64; 3],
}

impl ParameterSet {
    /// The same set, carrying the extended model's `geometry` (SI) too.
    pub fn with_geometry(self, geometry: &crate::model::geometry::ImuGeometry) -> Self {
        ParameterSet {
            inner_lever_arm_m: Some(InnerLeverArms { x: geometry.inner_lever_arm_x_m.into(), y: geometry.inner_lever_arm_y_m.into() }),
            accel_delay_s: Some(geometry.accel_delay_s),
            rotation_centre_offset_m: Some(geometry.rotation_centre_offset_m.into()),
            ..self
        }
    }

    /// The extended model's geometry, when the set carries one.
    pub fn geometry(&self) -> Option<crate::model::geometry::ImuGeometry> {
        let arms = self.inner_lever_arm_m?;
        Some(crate::model::geometry::ImuGeometry {
            inner_lever_arm_x_m: arms.x.into(),
            inner_lever_arm_y_m: arms.y.into(),
            accel_delay_s: self.accel_delay_s?,
            rotation_centre_offset_m: self.rotation_centre_offset_m?.into(),
        })
    }
}

/// An accelerometer reading the error model cannot have produced: its quadratic
/// `Da_i f^2 + (1 + Ka_i) f = r_i` has no real root.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("accelerometer {}: measured {measured_m_per_s2} m/s^2: the quadratic Da f^2 + (1 + Ka) f = r has no real root (discriminant {discriminant:e} < 0)", ["x", "y", "z"][*axis])]
pub struct NoRealRoot {
    pub axis: usize,
    pub measured_m_per_s2: f64,
    pub discriminant: f64,
}

/// Largest magnitude of a scale factor, misalignment or quadratic coefficient in its report
/// unit (ppm, arcsec, 1e-6 s^2/m): it keeps `I + dKg` and `I + dKa` diagonally dominant, so
/// invertible.
pub const MAX_PARAMETER_MAGNITUDE: f64 = 1e5;
/// Largest magnitude of a bias, ug and deg/h: a bias does not enter the matrices, and a MEMS
/// sensor's reach well past 1e5 (accelerometers to 0.2 g = 2e5 ug, gyros to 10 deg/s =
/// 36,000 deg/h): 1 g and 1,000 deg/s keep only the absurd out.
pub const MAX_BIAS_MAGNITUDE: [(&str, f64); 2] = [("ug", 1e6), ("deg/h", 3.6e6)];

/// The largest magnitude a parameter of report unit `unit` may have.
pub fn magnitude_limit(unit: &str) -> f64 {
    MAX_BIAS_MAGNITUDE.iter().find(|(u, _)| *u == unit).map_or(MAX_PARAMETER_MAGNITUDE, |(_, limit)| *limit)
}

/// The largest magnitude of a preset error the model describes, per report unit: 1000 deg/h
/// of gyro bias (a MEMS gyro's; whether the calibration can start from such a bias is
/// the prior's question, `Calibration::check_small_angle`), 1 % of scale factor, 1 deg of misalignment, 10 mg of accelerometer bias,
/// and a quadratic of 1e-3 s^2/m (10 mg at 1 g). The filter's model is linear in the
/// errors (the filter's first-order model drops their products); at these sizes a product is about 1e-4,
/// the accuracy the calibration aims at, and beyond them the estimates would not mean
/// what they say (a 99999 ppm scale factor is a different sensor, not an error).
pub fn model_limit(unit: &str) -> f64 {
    match unit {
        "deg/h" => 1000.0,
        "ppm" => 1e4,
        "arcsec" => 3600.0,
        "ug" => 1e4,
        _ => 1e3,
    }
}

/// Names of the 24 parameters in report order, with their units.
pub const PARAMETER_NAMES: [(&str, &str); 24] = [
    ("Bg_x", "deg/h"),
    ("Bg_y", "deg/h"),
    ("Bg_z", "deg/h"),
    ("Kg_x", "ppm"),
    ("Kg_y", "ppm"),
    ("Kg_z", "ppm"),
    ("Mg_xy", "arcsec"),
    ("Mg_xz", "arcsec"),
    ("Mg_yx", "arcsec"),
    ("Mg_yz", "arcsec"),
    ("Mg_zx", "arcsec"),
    ("Mg_zy", "arcsec"),
    ("Ba_x", "ug"),
    ("Ba_y", "ug"),
    ("Ba_z", "ug"),
    ("Ka_x", "ppm"),
    ("Ka_y", "ppm"),
    ("Ka_z", "ppm"),
    ("Ma_yx", "arcsec"),
    ("Ma_zx", "arcsec"),
    ("Ma_zy", "arcsec"),
    ("Da_x", "1e-6 s^2/m"),
    ("Da_y", "1e-6 s^2/m"),
    ("Da_z", "1e-6 s^2/m"),
];

impl ParameterSet {
    /// The paper's preset errors (the paper's Table 1).
    pub fn paper_preset() -> Self {
        ParameterSet {
            gyro_bias_deg_per_h: [0.03, 0.05, 0.04],
            gyro_scale_ppm: [150.0, 100.0, 200.0],
            gyro_misalignment_arcsec: GyroMisalignment { xy: 50.0, xz: -50.0, yx: 50.0, yz: -50.0, zx: 50.0, zy: -50.0 },
            accel_bias_ug: [150.0, 100.0, 200.0],
            accel_scale_ppm: [100.0, 150.0, 200.0],
            accel_misalignment_arcsec: AccelMisalignment { yx: -100.0, zx: 100.0, zy: -100.0 },
            accel_quadratic_micro_s2_per_m: [20.0, 15.0, 25.0],
            ..ParameterSet::default()
        }
    }

    /// The first parameter that is not finite or exceeds its [`magnitude_limit`] in its
    /// report unit, with its name, unit, value and that limit.
    pub fn out_of_bounds(&self) -> Option<(&'static str, &'static str, f64, f64)> {
        self.to_array()
            .into_iter()
            .zip(PARAMETER_NAMES)
            .find(|(value, (_, unit))| !(value.is_finite() && value.abs() < magnitude_limit(unit)))
            .map(|(value, (name, unit))| (name, unit, value, magnitude_limit(unit)))
    }

    /// The first parameter beyond what the error model can describe
    /// ([`model_limit`] for its unit), with its name, unit, value and the limit.
    pub fn beyond_model_limits(&self) -> Option<(&'static str, &'static str, f64, f64)> {
        self.to_array()
            .into_iter()
            .zip(PARAMETER_NAMES)
            .map(|(value, (name, unit))| (name, unit, value, model_limit(unit)))
            .find(|&(_, _, value, limit)| !(value.is_finite() && value.abs() <= limit))
    }

    /// The 24 values in [`PARAMETER_NAMES`] order.
    pub fn to_array(&self) -> [f64; 24] {
        let g = &self.gyro_misalignment_arcsec;
        let a = &self.accel_misalignment_arcsec;
        let mut out = [0.0; 24];
        let parts: [&[f64]; 7] = [
            &self.gyro_bias_deg_per_h,
            &self.gyro_scale_ppm,
            &[g.xy, g.xz, g.yx, g.yz, g.zx, g.zy],
            &self.accel_bias_ug,
            &self.accel_scale_ppm,
            &[a.yx, a.zx, a.zy],
            &self.accel_quadratic_micro_s2_per_m,
        ];
        let mut index = 0;
        for part in parts {
            out[index..index + part.len()].copy_from_slice(part);
            index += part.len();
        }
        out
    }

    /// Inverse of [`Self::to_array`].
    pub fn from_array(v: &[f64; 24]) -> Self {
        let three = |at: usize| [v[at], v[at + 1], v[at + 2]];
        ParameterSet {
            gyro_bias_deg_per_h: three(0),
            gyro_scale_ppm: three(3),
            gyro_misalignment_arcsec: GyroMisalignment { xy: v[6], xz: v[7], yx: v[8], yz: v[9], zx: v[10], zy: v[11] },
            accel_bias_ug: three(12),
            accel_scale_ppm: three(15),
            accel_misalignment_arcsec: AccelMisalignment { yx: v[18], zx: v[19], zy: v[20] },
            accel_quadratic_micro_s2_per_m: three(21),
            ..ParameterSet::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn preset() -> SensorErrors {
        SensorErrors::from_parameters(&ParameterSet::paper_preset())
    }

    #[test]
    fn a_quadratic_without_a_real_root_is_refused_when_asked() {
        let mut errors = SensorErrors::zero();
        errors.accel_quadratic_s2_per_m = Vector3::new(0.0, 0.0, -0.05);
        let f = Vector3::new(0.0, 0.0, 9.8);
        let root = errors.try_compensate_specific_force(&f).unwrap_err();
        assert_eq!(root.axis, 2);
        assert!(root.to_string().contains("accelerometer z") && root.discriminant < 0.0, "{root}");
        assert!(errors.compensate_specific_force(&f).iter().all(|v| v.is_finite()), "the pipeline's clamp stays");
        assert!(errors.try_compensate_specific_force(&Vector3::new(0.0, 0.0, 1.0)).is_ok());
    }

    #[test]
    fn compensate_inverts_corrupt_to_1e_15() {
        let errors = preset();
        let rates = [Vector3::new(0.17, -0.02, 3e-5), Vector3::new(-1e-5, 2e-5, 7e-5), Vector3::zeros()];
        for w in rates {
            let back = errors.compensate_rate(&errors.corrupt_rate(&w));
            assert!((back - w).amax() < 1e-15, "{back} vs {w}");
        }
        let forces = [Vector3::new(0.0, 0.0, 9.8), Vector3::new(-9.8, 0.3, -0.1), Vector3::new(5.0, -5.0, 6.0)];
        for f in forces {
            let back = errors.compensate_specific_force(&errors.corrupt_specific_force(&f));
            assert!((back - f).amax() < 1e-15 * 10.0, "{back} vs {f}");
            // Relative to the 1 g scale of the input, that is 1e-15.
            assert!((back - f).amax() / 9.8 < 1e-15);
        }
    }

    #[test]
    fn state_and_parameter_round_trips() {
        let errors = preset();
        assert_eq!(SensorErrors::from_state(&errors.to_state()), errors);
        let p = ParameterSet::paper_preset();
        let back = SensorErrors::from_parameters(&p).to_parameters();
        for (a, b) in p.to_array().iter().zip(back.to_array()) {
            assert!((a - b).abs() < 1e-12 * a.abs().max(1.0));
        }
        assert_eq!(ParameterSet::from_array(&p.to_array()), p);
    }

    #[test]
    fn fold_composes_gyro_exactly() {
        let first = preset();
        let residual = SensorErrors {
            gyro_bias_rad_per_s: Vector3::new(1e-8, -2e-8, 3e-9),
            gyro_matrix: Matrix3::new(1e-6, 2e-6, 0.0, -1e-6, 3e-6, 1e-7, 0.0, 5e-7, -2e-6),
            ..SensorErrors::zero()
        };
        let folded = first.fold(&residual);
        let w = Vector3::new(0.1, -0.05, 0.02);
        let two_step = first.corrupt_rate(&residual.corrupt_rate(&w));
        let difference = (folded.corrupt_rate(&w) - two_step).amax();
        assert!(difference < 1e-16, "{difference:e}");
    }

    #[test]
    fn fold_composes_accel_to_first_order() {
        let first = preset();
        let residual = SensorErrors {
            accel_bias_m_per_s2: Vector3::new(1e-5, -2e-5, 3e-5),
            accel_matrix: Matrix3::new(1e-6, 0.0, 0.0, 2e-6, -1e-6, 0.0, 3e-6, 1e-6, 2e-6),
            accel_quadratic_s2_per_m: Vector3::new(1e-7, -1e-7, 2e-7),
            ..SensorErrors::zero()
        };
        let folded = first.fold(&residual);
        let f = Vector3::new(0.0, 0.0, 9.8);
        let two_step = first.corrupt_specific_force(&residual.corrupt_specific_force(&f));
        let correction = (two_step - first.corrupt_specific_force(&f)).amax();
        let difference = (folded.corrupt_specific_force(&f) - two_step).amax();
        // What is left is second order in the residual plus the cubic 2 Da dDa f^3 that
        // the model cannot represent: a tiny fraction of the correction the fold makes.
        assert!(difference < 1e-3 * correction, "{difference:e} vs correction {correction:e}");
    }
}
