//! The one table of the filter's state layout (docs/src/design.md, "The Kalman filter"): which state is where.
//!
//! The state vector is `x = [e; p]`: the 6 navigation errors `e = [phi (3); dv (3)]`, then the
//! 27 sensor-error states `p = [Bg (3); Ba (3); dKg (9, row-major); dKa (9, row-major); Da (3)]`.
//! The extended model appends ten geometry states, and either model the six Gauss-Markov
//! bias states last when bias instability is configured.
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

/// Gauss-Markov bias states (the biases' slow wander), appended last when bias instability is configured:
/// 3 gyro (rad/s), then 3 accelerometer (m/s^2), each `x' = -x / tau + w`. Models:
/// the paper's 27 (+6 = 33 parameter states) or the extended 37 (+6 = 43).
pub const MARKOV_STATE_COUNT: usize = 6;
/// Offset of the gyro Markov states inside a parameter block of `p` states carrying them.
pub const fn markov_gyro(p: usize) -> usize {
    p - MARKOV_STATE_COUNT
}
/// Offset of the accelerometer Markov states inside a parameter block of `p` states.
pub const fn markov_accel(p: usize) -> usize {
    p - MARKOV_STATE_COUNT + 3
}
/// True when a parameter block of `p` states ends with the Markov states.
pub const fn has_markov(p: usize) -> bool {
    p == ERROR_STATE_COUNT + MARKOV_STATE_COUNT || p == EXTENDED_PARAMETER_COUNT + MARKOV_STATE_COUNT
}
/// True when a parameter block of `p` states carries the extended model's geometry.
pub const fn has_geometry(p: usize) -> bool {
    p == EXTENDED_PARAMETER_COUNT || p == EXTENDED_PARAMETER_COUNT + MARKOV_STATE_COUNT
}
/// Where parameter state `state` of a block of `p` states sits in the longest layout
/// (27, geometry 10, Markov 6), for names: the paper model's Markov states come after 27
/// in the filter but are named as the extended model's.
pub const fn canonical_state(p: usize, state: usize) -> usize {
    if has_markov(p) && state >= markov_gyro(p) {
        EXTENDED_PARAMETER_COUNT + state - markov_gyro(p)
    } else {
        state
    }
}
/// Parameter states of the paper model with Markov bias states.
pub const PAPER_MARKOV_PARAMETER_COUNT: usize = ERROR_STATE_COUNT + MARKOV_STATE_COUNT;
/// Parameter states of the extended model with Markov bias states.
pub const EXTENDED_MARKOV_PARAMETER_COUNT: usize = EXTENDED_PARAMETER_COUNT + MARKOV_STATE_COUNT;

// The extension tiles its block too.
const _: () = assert!(LEVER_Y == LEVER_X + 3 && DELAY == LEVER_Y + 3 && CENTRE == DELAY + 1 && EXTENDED_PARAMETER_COUNT == CENTRE + 3);

// The groups tile the parameter block without gap or overlap.
const _: () = assert!(BA == BG + 3 && DKG == BA + 3 && DKA == DKG + 9 && DA == DKA + 9 && ERROR_STATE_COUNT == DA + 3);
