//! The one table of the filter's state layout (docs/src/design.md, "The Kalman filter"): which state is where.
//!
//! The state vector is `x = [e; p]`: the 6 navigation errors `e = [phi (3); dv (3)]`, then the
//! 27 sensor-error states `p = [Bg (3); Ba (3); dKg (9, row-major); dKa (9, row-major); Da (3)]`.
//! The extended model appends ten geometry states; either model appends the twelve thermal
//! states when the temperature is known, and the six Gauss-Markov bias states last when bias
//! instability is configured.
//! The filter, the fold, the wire types (`sinscal_pipeline::wire::PARAMETER_STATES`) and the
//! report all read these constants; no other file spells an offset.

/// Navigation-error states (phi, dv).
pub const NAV_STATE_COUNT: usize = 6;
/// Row offset of phi within the navigation-error block.
pub const PHI: usize = 0;
/// Row offset of dv within the navigation-error block.
pub const DV: usize = 3;

/// The number of error-model entries the filter carries: Bg 3, Ba 3, dKg 9, dKa 9, Da 3.
pub const ERROR_STATE_COUNT: usize = 27;
/// Offset of the gyro bias Bg inside the 27-entry parameter block.
pub const BG: usize = 0;
/// Offset of the accelerometer bias Ba inside the parameter block.
pub const BA: usize = 3;
/// Offset of the gyro error matrix dKg (row-major) inside the parameter block.
pub const DKG: usize = 6;
/// Offset of the accelerometer error matrix dKa (row-major) inside the parameter block.
pub const DKA: usize = 15;
/// Offset of the accelerometer quadratic Da inside the parameter block.
pub const DA: usize = 24;

/// Number of filter states: navigation errors, then sensor errors.
pub const STATE_COUNT: usize = NAV_STATE_COUNT + ERROR_STATE_COUNT;

/// Upper-triangle entries of dKa (row-major index into the 9 entries) that are
/// pinned at zero because the accelerometers define the body frame: xy, xz, yz.
pub const PINNED_ACCEL_MATRIX_ENTRIES: [usize; 3] = [1, 2, 5];

/// The extended model (a real IMU on a real turntable) appends ten constant states after the 27: the inner lever
/// arm of accelerometer x (3) and of y (3) relative to accelerometer z, m body axes; the
/// accelerometer delay (1), s; the rotation-centre offset (3), m body axes
/// (`ImuGeometry::to_state()` order).
pub const EXTENSION: usize = ERROR_STATE_COUNT;
/// Offset of the inner lever arm of accelerometer x inside the parameter block.
pub const LEVER_X: usize = EXTENSION;
/// Offset of the inner lever arm of accelerometer y.
pub const LEVER_Y: usize = EXTENSION + 3;
/// Offset of the accelerometer delay.
pub const DELAY: usize = EXTENSION + 6;
/// Offset of the rotation-centre offset.
pub const CENTRE: usize = EXTENSION + 7;
/// Geometry states of the extended model.
pub const GEOMETRY_STATE_COUNT: usize = 10;
/// Parameter states of the extended model.
pub const EXTENDED_PARAMETER_COUNT: usize = ERROR_STATE_COUNT + GEOMETRY_STATE_COUNT;
/// Filter states of the extended model.
pub const EXTENDED_STATE_COUNT: usize = NAV_STATE_COUNT + EXTENDED_PARAMETER_COUNT;

/// Thermal states (the biases' and scale factors' change with temperature), appended after
/// the geometry (if any) and before the Markov states when the recording's temperature is
/// known: per C, gyro bias (3, rad/s), accelerometer bias (3, m/s^2), gyro scale factor (3),
/// accelerometer scale factor (3), each entering as its parameter does times `T - T_ref`
/// ([`crate::model::thermal`]).
pub const THERMAL_STATE_COUNT: usize = 12;
/// Offset of the gyro-bias coefficients inside the thermal block.
pub const THERMAL_GYRO_BIAS: usize = 0;
/// Offset of the accelerometer-bias coefficients inside the thermal block.
pub const THERMAL_ACCEL_BIAS: usize = 3;
/// Offset of the gyro scale-factor coefficients inside the thermal block.
pub const THERMAL_GYRO_SCALE: usize = 6;
/// Offset of the accelerometer scale-factor coefficients inside the thermal block.
pub const THERMAL_ACCEL_SCALE: usize = 9;

/// Gauss-Markov bias states (the biases' slow wander), appended last when bias instability is configured:
/// 3 gyro (rad/s), then 3 accelerometer (m/s^2), each `x' = -x / tau + w`.
pub const MARKOV_STATE_COUNT: usize = 6;

/// The parameter count of a model: the 27, then the geometry, the thermal and the Markov
/// blocks each when carried. The eight counts differ (27, 33, 37, 39, 43, 45, 49, 55), so a
/// count names its layout.
pub const fn parameter_count(geometry: bool, thermal: bool, markov: bool) -> usize {
    ERROR_STATE_COUNT + if geometry { GEOMETRY_STATE_COUNT } else { 0 } + if thermal { THERMAL_STATE_COUNT } else { 0 } + if markov { MARKOV_STATE_COUNT } else { 0 }
}
/// The blocks a parameter count carries (geometry, thermal, Markov); `None` for a count no
/// model has.
pub const fn blocks(p: usize) -> Option<(bool, bool, bool)> {
    let mut code = 0;
    while code < 8 {
        let (geometry, thermal, markov) = (code & 1 != 0, code & 2 != 0, code & 4 != 0);
        if parameter_count(geometry, thermal, markov) == p {
            return Some((geometry, thermal, markov));
        }
        code += 1;
    }
    None
}
/// True when a parameter block of `p` states ends with the Markov states.
pub const fn has_markov(p: usize) -> bool {
    matches!(blocks(p), Some((_, _, true)))
}
/// True when a parameter block of `p` states carries the extended model's geometry.
pub const fn has_geometry(p: usize) -> bool {
    matches!(blocks(p), Some((true, _, _)))
}
/// True when a parameter block of `p` states carries the thermal states.
pub const fn has_thermal(p: usize) -> bool {
    matches!(blocks(p), Some((_, true, _)))
}
/// Offset of the thermal block inside a parameter block of `p` states carrying it.
pub const fn thermal(p: usize) -> usize {
    if has_geometry(p) {
        EXTENDED_PARAMETER_COUNT
    } else {
        ERROR_STATE_COUNT
    }
}
/// Offset of the gyro Markov states inside a parameter block of `p` states carrying them.
pub const fn markov_gyro(p: usize) -> usize {
    p - MARKOV_STATE_COUNT
}
/// Offset of the accelerometer Markov states inside a parameter block of `p` states.
pub const fn markov_accel(p: usize) -> usize {
    p - MARKOV_STATE_COUNT + 3
}
/// The longest layout's parameter count (27, geometry 10, thermal 12, Markov 6), whose order
/// names every state.
pub const CANONICAL_PARAMETER_COUNT: usize = parameter_count(true, true, true);
/// Offset of the thermal block in the longest layout.
pub const CANONICAL_THERMAL: usize = EXTENDED_PARAMETER_COUNT;
/// Offset of the Markov states in the longest layout.
pub const CANONICAL_MARKOV: usize = CANONICAL_THERMAL + THERMAL_STATE_COUNT;
/// Where parameter state `state` of a block of `p` states sits in the longest layout, for
/// names: a state keeps its name whichever blocks come before it.
pub const fn canonical_state(p: usize, state: usize) -> usize {
    if has_markov(p) && state >= markov_gyro(p) {
        CANONICAL_MARKOV + state - markov_gyro(p)
    } else if has_thermal(p) && state >= thermal(p) {
        CANONICAL_THERMAL + state - thermal(p)
    } else {
        state
    }
}
/// Parameter states of the paper model with Markov bias states.
pub const PAPER_MARKOV_PARAMETER_COUNT: usize = parameter_count(false, false, true);
/// Parameter states of the extended model with Markov bias states.
pub const EXTENDED_MARKOV_PARAMETER_COUNT: usize = parameter_count(true, false, true);

// The thermal block tiles its twelve.
const _: () = assert!(
    THERMAL_ACCEL_BIAS == THERMAL_GYRO_BIAS + 3
        && THERMAL_GYRO_SCALE == THERMAL_ACCEL_BIAS + 3
        && THERMAL_ACCEL_SCALE == THERMAL_GYRO_SCALE + 3
        && THERMAL_STATE_COUNT == THERMAL_ACCEL_SCALE + 3
);
// Every combination of blocks has its own count.
const _: () = assert!(
    matches!(blocks(parameter_count(true, true, true)), Some((true, true, true)))
        && matches!(blocks(parameter_count(false, true, false)), Some((false, true, false)))
        && matches!(blocks(parameter_count(true, false, true)), Some((true, false, true)))
        && matches!(blocks(parameter_count(false, false, true)), Some((false, false, true)))
);

// The extension tiles its block too.
const _: () = assert!(LEVER_Y == LEVER_X + 3 && DELAY == LEVER_Y + 3 && CENTRE == DELAY + 1 && EXTENDED_PARAMETER_COUNT == CENTRE + 3);

// The groups tile the parameter block without gap or overlap.
const _: () = assert!(BA == BG + 3 && DKG == BA + 3 && DKA == DKG + 9 && DA == DKA + 9 && ERROR_STATE_COUNT == DA + 3);
