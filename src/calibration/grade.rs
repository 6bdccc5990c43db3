//! The IMU's grade, found from its still poses: whether its gyros can see the Earth rate.
//!
//! Over the longest pose (length `T`), the gyro noise gives the pose mean a sigma
//! `sigma_mean = sigma_sample sqrt(dt / T)` (white noise), and the mean rate is the bias plus
//! the Earth rate `W`. The grades, in this order:
//!
//! - **mems**: the Earth rate is lost: `|mean| > MEMS_BIAS_EARTH_RATES * W` (a bias that
//!   large wanders by more than W between poses) or `sigma_mean > W / MEMS_NOISE_FRACTION`;
//! - **navigation**: the angle random walk `sigma_sample sqrt(dt)` is below
//!   [`NAVIGATION_ARW_RAD_PER_SQRT_S`] (0.005 deg/sqrt(h), a ring-laser gyro's);
//! - **tactical** otherwise.

use crate::calibration::poses::{means_of, Pose};
use crate::maths::earth::EARTH_RATE_RAD_PER_S;
use crate::maths::units::DEG_PER_SQRT_H;
use crate::stages::messages::ImuSample;

/// A still mean rate beyond this many Earth rates is a MEMS gyro's bias.
pub const MEMS_BIAS_EARTH_RATES: f64 = 10.0;
/// The pose mean's noise sigma must be below `W` over this for the Earth rate to be seen.
pub const MEMS_NOISE_FRACTION: f64 = 3.0;
/// Angle random walk below this is a navigation-grade gyro's, rad/sqrt(s).
pub const NAVIGATION_ARW_RAD_PER_SQRT_S: f64 = 0.005 * DEG_PER_SQRT_H;

/// An IMU grade.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grade {
    Mems,
    Tactical,
    Navigation,
}

impl Grade {
    pub fn name(self) -> &'static str {
        match self {
            Grade::Mems => "mems",
            Grade::Tactical => "tactical",
            Grade::Navigation => "navigation",
        }
    }
}

/// The grade found and why, in words with the figures.
#[derive(Clone, Debug, PartialEq)]
pub struct FoundGrade {
    pub grade: Grade,
    pub reason: String,
}

/// The grade of the gyros from the longest of `poses` (MEMS when there is none: nothing
/// shows the Earth rate).
pub fn of_poses(samples: &[ImuSample], poses: &[Pose]) -> FoundGrade {
    let Some(pose) = poses.iter().max_by_key(|p| p.len()) else {
        return FoundGrade { grade: Grade::Mems, reason: "no still pose shows the Earth rate".into() };
    };
    let (rates, _) = means_of(&samples[pose.start..pose.end]);
    let n = rates.len() as f64;
    let mean = rates.iter().sum::<nalgebra::Vector3<f64>>() / n;
    let variance = rates.iter().map(|w| (w - mean).norm_squared()).sum::<f64>() / (3.0 * (n - 1.0).max(1.0));
    let dt = samples[pose.start..pose.end].iter().map(|s| s.dt_s).sum::<f64>() / n;
    let arw = (variance * dt).sqrt();
    let sigma_mean = (variance / n).sqrt();
    let w = EARTH_RATE_RAD_PER_S;
    let figures = format!(
        "the longest still pose ({:.1} s): mean rate {:.1}x the Earth rate, noise of its mean {:.2}x, angle random walk {:.3} deg/sqrt(h)",
        n * dt,
        mean.norm() / w,
        sigma_mean / w,
        arw / DEG_PER_SQRT_H
    );
    let grade = if mean.norm() > MEMS_BIAS_EARTH_RATES * w || sigma_mean > w / MEMS_NOISE_FRACTION {
        Grade::Mems
    } else if arw < NAVIGATION_ARW_RAD_PER_SQRT_S {
        Grade::Navigation
    } else {
        Grade::Tactical
    };
    FoundGrade { grade, reason: figures }
}
