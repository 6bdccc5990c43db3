//! The one table of the filter's state layout (SPEC section 5): which state is where.
//!
//! The state vector is `x = [e; p]`: the 6 navigation errors `e = [phi (3); dv (3)]`, then the
//! 27 sensor-error states `p = [Bg (3); Ba (3); dKg (9, row-major); dKa (9, row-major); Da (3)]`.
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

// The groups tile the parameter block without gap or overlap.
const _: () = assert!(BA == BG + 3 && DKG == BA + 3 && DKA == DKG + 9 && DA == DKA + 9 && ERROR_STATE_COUNT == DA + 3);
