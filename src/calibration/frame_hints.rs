//! Hints that a recording's axes or gyro units were declared wrong, from its still stretch:
//! what an IMU at rest must sense (gravity up the body z axis when level, the Earth's rotation)
//! against what the data say. They name the likely mistake and how to declare it; they refuse
//! nothing (the units check does that), since a tilted mount or a poor gyro can explain them.

use crate::calibration::window::StillLevels;
use crate::maths::earth::EARTH_RATE_RAD_PER_S;
use crate::maths::units::DEG_PER_H;

/// A still z accelerometer reading below this fraction of -g points the body z axis down:
/// an FRD or NED body frame, where this program's is x-right, y-forward, z-up.
pub const Z_DOWN_FRACTION_OF_G: f64 = 0.8;

/// A still gyro magnitude below this fraction of the Earth's rate is no gyro at rest on Earth
/// (a bias cancelling the Earth's rate exactly is unlikely): rates in rad/s declared as deg/s
/// read 57.3 times too small.
pub const EARTH_RATE_FRACTION_TOO_SMALL: f64 = 0.1;

/// The hints for the still stretch measured by `levels` (the alignment window, as the units
/// check measured it) at a site of gravity `gravity_m_s2`, one sentence each; empty when the
/// data look as declared.
///
/// With `f` the mean specific force and `|w|` the vector-mean rate magnitude over the window:
/// `f_z < -0.8 g` says z points down; `|w| < 0.1 w_ie` says the gyros read far less than the
/// Earth's rate.
pub fn frame_hints(levels: &StillLevels, gravity_m_s2: f64) -> Vec<String> {
    let f_b = levels.mean_specific_force_m_per_s2;
    let w_norm = levels.rate_rad_per_s;
    let mut hints = Vec::new();
    if f_b[2] < -Z_DOWN_FRACTION_OF_G * gravity_m_s2 {
        hints.push(format!(
            "warning: the axes look like FRD/NED: at rest the z accelerometer reads {:.3} m/s^2, about -g: the body z axis points down, as in FRD/NED axes; \
             this program's body axes are x-right, y-forward, z-up: give --axes frd (or the mapping that fits, e.g. --axes x=+y,y=+x,z=-z)",
            f_b[2]
        ));
    }
    if w_norm < EARTH_RATE_FRACTION_TOO_SMALL * EARTH_RATE_RAD_PER_S {
        hints.push(format!(
            "warning: the gyro units look like rad/s declared as deg/s: at rest the gyros read {:.3} deg/h, under a tenth of the Earth's rate ({:.2} deg/h) that every gyro at rest senses: \
             rates in rad/s declared as deg/s read 57.3 times too small; check --gyro-units",
            w_norm / DEG_PER_H,
            EARTH_RATE_RAD_PER_S / DEG_PER_H
        ));
    }
    hints
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::window::still_levels;
    use crate::stages::messages::{ImuSample, NO_TEMPERATURE_C};

    const G: f64 = 9.8;
    const DT_S: f64 = 0.01;

    /// The levels of `n` still samples of specific force `f_b` and rate `w_b`.
    fn still(f_b: [f64; 3], w_b: [f64; 3], n: u64) -> StillLevels {
        let samples: Vec<ImuSample> = (0..n)
            .map(|seq| ImuSample {
                seq,
                time_s: (seq + 1) as f64 * DT_S,
                dt_s: DT_S,
                dtheta_rad: w_b.map(|w| w * DT_S),
                dvel_m_per_s: f_b.map(|f| f * DT_S),
                temperature_c: NO_TEMPERATURE_C,
            })
            .collect();
        still_levels(&samples, n as f64 * DT_S).unwrap()
    }

    /// The Earth's rate at 34 deg latitude in a level, north-facing body (x east, y north, z up).
    fn earth_rate_level() -> [f64; 3] {
        let latitude = 34f64.to_radians();
        [0.0, EARTH_RATE_RAD_PER_S * latitude.cos(), EARTH_RATE_RAD_PER_S * latitude.sin()]
    }

    #[test]
    fn a_level_imu_at_rest_in_the_declared_frame_and_units_gets_no_hint() {
        assert!(frame_hints(&still([0.01, -0.02, G], earth_rate_level(), 1000), G).is_empty());
    }

    #[test]
    fn z_reading_minus_g_at_rest_is_said_to_look_like_frd() {
        let hints = frame_hints(&still([0.0, 0.0, -G], earth_rate_level(), 1000), G);
        assert_eq!(hints.len(), 1, "{hints:?}");
        assert!(hints[0].contains("FRD/NED") && hints[0].contains("--axes frd"), "{}", hints[0]);
    }

    #[test]
    fn rates_57_times_too_small_are_said_to_look_like_rad_per_s_declared_as_deg_per_s() {
        let read_as_deg_per_s = earth_rate_level().map(|w| w.to_radians());
        let hints = frame_hints(&still([0.0, 0.0, G], read_as_deg_per_s, 1000), G);
        assert_eq!(hints.len(), 1, "{hints:?}");
        assert!(hints[0].contains("rad/s declared as deg/s") && hints[0].contains("0.263 deg/h"), "{}", hints[0]);
    }
}
