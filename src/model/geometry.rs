//! Where the accelerometers sit and when they sample, relative to the gyros: the geometry the
//! simulator applies, the compensator removes and the extended filter estimates (ten states
//! after the paper's 24 parameters).

use nalgebra::Vector3;

use crate::model::layout::GEOMETRY_STATE_COUNT;

/// Where the accelerometers sit and when they sample, relative to the gyros: the effects of
/// a real IMU on a real turntable that the paper's model leaves out. All zero: the paper's
/// ideal IMU, which turns about the point its accelerometers measure at.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuGeometry {
    /// Position of accelerometer x relative to accelerometer z (the reference point), body axes, m.
    pub inner_lever_arm_x_m: Vector3<f64>,
    /// Position of accelerometer y relative to accelerometer z, body axes, m.
    pub inner_lever_arm_y_m: Vector3<f64>,
    /// Accelerometer samples late relative to the gyros' (negative: ahead), s.
    pub accel_delay_s: f64,
    /// The reference point relative to the centre the turntable and the base rotate about,
    /// body axes, m. Its true velocity is `C_b^n (w_nb^b x l)`, not zero.
    pub rotation_centre_offset_m: Vector3<f64>,
}

/// Names of the geometry states as the result table and covariance print them (after `Da_z`).
pub const GEOMETRY_STATE_NAMES: [&str; GEOMETRY_STATE_COUNT] = ["Lx_x", "Lx_y", "Lx_z", "Ly_x", "Ly_y", "Ly_z", "tau", "l_x", "l_y", "l_z"];

impl ImuGeometry {
    /// The ten values in filter-state order, SI.
    pub fn to_state(&self) -> [f64; GEOMETRY_STATE_COUNT] {
        let (x, y, l) = (self.inner_lever_arm_x_m, self.inner_lever_arm_y_m, self.rotation_centre_offset_m);
        [x[0], x[1], x[2], y[0], y[1], y[2], self.accel_delay_s, l[0], l[1], l[2]]
    }

    /// Inverse of [`Self::to_state`].
    pub fn from_state(v: &[f64; GEOMETRY_STATE_COUNT]) -> Self {
        ImuGeometry {
            inner_lever_arm_x_m: Vector3::new(v[0], v[1], v[2]),
            inner_lever_arm_y_m: Vector3::new(v[3], v[4], v[5]),
            accel_delay_s: v[6],
            rotation_centre_offset_m: Vector3::new(v[7], v[8], v[9]),
        }
    }

    /// The accumulated geometry after a pass estimated `residual` (what the data compensated
    /// with `self` still showed): every entry adds.
    pub fn fold(&self, residual: &ImuGeometry) -> ImuGeometry {
        let (a, b) = (self.to_state(), residual.to_state());
        ImuGeometry::from_state(&std::array::from_fn(|i| a[i] + b[i]))
    }

    /// True when nothing is off the ideal (all zero).
    pub fn is_ideal(&self) -> bool {
        *self == ImuGeometry::default()
    }

    /// Positions of the three accelerometers from the rotation centre, body axes, m.
    pub(crate) fn accelerometer_positions_m(&self) -> [Vector3<f64>; 3] {
        let l = self.rotation_centre_offset_m;
        [l + self.inner_lever_arm_x_m, l + self.inner_lever_arm_y_m, l]
    }

    /// The accelerometers' positions when one is off the rotation centre (the size and
    /// off-centre effects), else `None`.
    pub(crate) fn lever_arms_m(&self) -> Option<[Vector3<f64>; 3]> {
        let positions = self.accelerometer_positions_m();
        positions.iter().any(|r| *r != Vector3::zeros()).then_some(positions)
    }
}
