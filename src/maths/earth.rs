//! The Earth model: WGS-84 ellipsoid, normal gravity, Earth rate, and the
//! navigation-frame rates of an ENU frame at a point (docs/src/conventions.md).
//!
//! ```
//! use sinscal::maths::earth::Earth;
//! let earth = Earth::at(45f64.to_radians(), 0.0);
//! assert!((earth.gravity_m_per_s2 - 9.806199).abs() < 1e-5);
//! ```

use nalgebra::Vector3;

/// Earth rotation rate relative to inertial space, rad/s (WGS-84).
pub const EARTH_RATE_RAD_PER_S: f64 = 7.292115e-5;
/// WGS-84 semi-major axis, m.
pub const SEMI_MAJOR_AXIS_M: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
pub const ECCENTRICITY_SQUARED: f64 = 0.006_694_379_990_13;
/// WGS-84 normal gravity at the equator, m/s^2.
pub const EQUATORIAL_GRAVITY_M_PER_S2: f64 = 9.780_325_335_9;
/// Somigliana's constant k = (b g_p) / (a g_e) - 1 for WGS-84.
pub const SOMIGLIANA_K: f64 = 0.001_931_852_652_41;
/// Free-air gradient of normal gravity, (m/s^2) per m of height.
pub const FREE_AIR_GRADIENT_PER_S2: f64 = 3.086e-6;
/// One milligal, m/s^2: the unit of gravity anomalies (1 mGal = 1.02 ug).
pub const MILLIGAL_M_S2: f64 = 1e-5;
/// A typical gravity anomaly, m/s^2: 50 mGal. Anomalies of tens of
/// mGal are common on land; mountains reach 100 mGal and more.
pub const TYPICAL_GRAVITY_ANOMALY_M_S2: f64 = 50e-5;
/// Largest departure of a given gravity from normal gravity at the site accepted, m/s^2
/// (1000 mGal: about twice the largest anomalies observed on Earth), so a typing slip or
/// a value in the wrong unit is refused rather than calibrated into every Ka.
pub const MAX_GRAVITY_ANOMALY_M_S2: f64 = 0.01;
/// Range of surface gravity accepted where the site is not known (a recording's header),
/// m/s^2: normal gravity spans 9.780 to 9.832 on the ellipsoid, less 0.06 at 20 km.
pub const GRAVITY_RANGE_M_S2: std::ops::RangeInclusive<f64> = 9.7..=9.9;

/// Largest latitude accepted: the ENU equations divide by cos L.
pub const MAX_LATITUDE_DEG: f64 = 89.0;
/// Largest |height| accepted, m: every land site (the Dead Sea shore at -430 m, Everest at
/// 8849 m) and a high-altitude balloon, while a height that is a typo or a unit slip (feet,
/// millimetres) is refused. Within it the linear free-air term of normal gravity leaves out
/// at most 3 g h^2 / a^2 = 3e-4 m/s^2, well inside [`MAX_GRAVITY_ANOMALY_M_S2`].
pub const MAX_HEIGHT_M: f64 = 20_000.0;
/// Why a latitude is refused (the config, recordings and the command line say the same).
pub const LATITUDE_RANGE_REASON: &str = "must be within +-89 deg";
/// Why a height is refused.
pub const HEIGHT_RANGE_REASON: &str = "must be within +-20000 m";

/// The one range check of a site latitude, deg: finite and within [`MAX_LATITUDE_DEG`].
pub fn latitude_in_range(latitude_deg: f64) -> bool {
    latitude_deg.is_finite() && latitude_deg.abs() <= MAX_LATITUDE_DEG
}

/// The one range check of a site height, m: finite and within [`MAX_HEIGHT_M`].
pub fn height_in_range(height_m: f64) -> bool {
    height_m.is_finite() && height_m.abs() <= MAX_HEIGHT_M
}

/// WGS-84 normal gravity at latitude `latitude_rad` and height `height_m`, m/s^2:
/// `g = g_e (1 + k sin^2 L) / sqrt(1 - e^2 sin^2 L) - 3.086e-6 h` (docs/src/conventions.md).
pub fn normal_gravity_m_s2(latitude_rad: f64, height_m: f64) -> f64 {
    let sin_l = latitude_rad.sin();
    let sin2_l = sin_l * sin_l;
    EQUATORIAL_GRAVITY_M_PER_S2 * (1.0 + SOMIGLIANA_K * sin2_l) / (1.0 - ECCENTRICITY_SQUARED * sin2_l).sqrt() - FREE_AIR_GRADIENT_PER_S2 * height_m
}

/// Where the gravity that navigation uses came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum GravitySource {
    /// Only the normal-gravity formula: the site's anomaly is unknown and goes into every Ka.
    #[serde(rename = "normal formula (WGS-84)")]
    NormalFormula,
    /// `[site] gravity_m_s2` of the config.
    #[serde(rename = "config")]
    Config,
    /// `--gravity` on the command line.
    #[serde(rename = "command line")]
    CommandLine,
    /// The gravity field of the recording's header (or its CSV `# gravity_m_s2:` comment).
    #[serde(rename = "recording header")]
    RecordingHeader,
}

impl std::fmt::Display for GravitySource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GravitySource::NormalFormula => "normal formula (WGS-84)",
            GravitySource::Config => "config",
            GravitySource::CommandLine => "command line",
            GravitySource::RecordingHeader => "recording header",
        })
    }
}

/// The gravity magnitude navigation runs on, where it came from, and the normal gravity
/// at the same site for comparison.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gravity {
    pub m_s2: f64,
    pub source: GravitySource,
    /// WGS-84 normal gravity at the site, m/s^2.
    pub normal_m_s2: f64,
}

impl Gravity {
    /// The relative change of every accelerometer scale factor an error `dg` in the assumed
    /// gravity makes, ppm: the accelerometers are scaled against gravity, so `dKa = dg / g`.
    pub fn scale_factor_shift_ppm(&self, dg_m_s2: f64) -> f64 {
        dg_m_s2 / self.m_s2 * 1e6
    }

    /// The gravity used and its source, in one short line (a simulation's: its data were made
    /// with the same gravity, so no anomaly is in them).
    pub fn summary(&self) -> String {
        let used = format!("gravity: {:.7} m/s^2 ({})", self.m_s2, self.source);
        if self.source == GravitySource::NormalFormula {
            used
        } else {
            self.describe()
        }
    }

    /// One line for the user of real data: the gravity used and its source; when it is only
    /// the normal formula, what that costs the accelerometer scale factors.
    pub fn describe(&self) -> String {
        let used = format!("gravity: {:.7} m/s^2 ({})", self.m_s2, self.source);
        if self.source == GravitySource::NormalFormula {
            format!(
                "{used}; no measured gravity was given, so every accelerometer scale factor Ka carries the site's anomaly dg as dg/g: \
                 a typical {:.0} mGal anomaly moves every Ka by {:.1} ppm (give the site's gravity: --gravity M_S2 or [site] gravity_m_s2)",
                TYPICAL_GRAVITY_ANOMALY_M_S2 / MILLIGAL_M_S2,
                self.scale_factor_shift_ppm(TYPICAL_GRAVITY_ANOMALY_M_S2)
            )
        } else {
            let dg = self.m_s2 - self.normal_m_s2;
            format!("{used}, {:+.1} mGal ({:+.1} ug) from normal gravity", dg / MILLIGAL_M_S2, dg / crate::maths::units::MICRO_G)
        }
    }
}

/// Everything the navigation equations need to know about a fixed point on Earth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Earth {
    /// Geodetic latitude L, rad.
    pub latitude_rad: f64,
    /// Height above the ellipsoid h, m.
    pub height_m: f64,
    /// Gravity magnitude g, m/s^2: normal gravity (Somigliana's formula with a free-air
    /// term) unless a measured one was given ([`Earth::with_gravity`]).
    pub gravity_m_per_s2: f64,
    /// Meridian radius of curvature R_M, m.
    pub meridian_radius_m: f64,
    /// Prime-vertical radius of curvature R_N, m.
    pub normal_radius_m: f64,
    /// Earth rate in the ENU frame, `w_ie^n = (0, W cos L, W sin L)`, rad/s.
    pub w_ie_n: Vector3<f64>,
    /// `tan L`, computed once: the transport rate needs it at every sample.
    tan_latitude: f64,
}

impl Earth {
    /// The Earth model at latitude `latitude_rad` and height `height_m`.
    ///
    /// `g = g_e (1 + k sin^2 L) / sqrt(1 - e^2 sin^2 L) - 3.086e-6 h`.
    pub fn at(latitude_rad: f64, height_m: f64) -> Self {
        let sin_l = latitude_rad.sin();
        let sin2_l = sin_l * sin_l;
        let one_minus_e2_sin2 = 1.0 - ECCENTRICITY_SQUARED * sin2_l;
        let gravity_m_per_s2 = normal_gravity_m_s2(latitude_rad, height_m);
        let normal_radius_m = SEMI_MAJOR_AXIS_M / one_minus_e2_sin2.sqrt();
        let meridian_radius_m = normal_radius_m * (1.0 - ECCENTRICITY_SQUARED) / one_minus_e2_sin2;
        Earth {
            latitude_rad,
            height_m,
            gravity_m_per_s2,
            meridian_radius_m,
            normal_radius_m,
            w_ie_n: Vector3::new(0.0, EARTH_RATE_RAD_PER_S * latitude_rad.cos(), EARTH_RATE_RAD_PER_S * sin_l),
            tan_latitude: latitude_rad.tan(),
        }
    }

    /// The same site with a measured gravity magnitude in place of normal gravity (a
    /// gravimeter survey or a gravity model of the site): alignment and mechanization
    /// then run on the gravity the accelerometers really see.
    pub fn with_gravity(self, gravity_m_per_s2: f64) -> Self {
        Earth { gravity_m_per_s2, ..self }
    }

    /// The same site navigated in the plumb-line frame of a deflection of the vertical
    /// with north component `xi_rad`. An alignment levels on the plumb line (and takes its
    /// heading from the horizontal Earth rate), so the frame it finds sees the Earth rate
    /// at the astronomic latitude `L + xi`: `w_ie^n = (0, W cos(L + xi), W sin(L + xi))`
    /// to first order. With the geodetic `L` instead, the difference `W xi` (3.6e-4 deg/h
    /// for 5 arcsec) is a rate error the filter partly takes for gyro biases.
    pub fn with_deflection_north(self, xi_rad: f64) -> Self {
        let astronomic_rad = self.latitude_rad + xi_rad;
        Earth { w_ie_n: Vector3::new(0.0, EARTH_RATE_RAD_PER_S * astronomic_rad.cos(), EARTH_RATE_RAD_PER_S * astronomic_rad.sin()), ..self }
    }

    /// Gravity vector in ENU, `g^n = (0, 0, -g)`.
    pub fn g_n(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.gravity_m_per_s2)
    }

    /// Transport rate of the ENU frame for ground velocity `v_n`:
    /// `w_en^n = (-v_N / (R_M + h), v_E / (R_N + h), v_E tan L / (R_N + h))`.
    pub fn w_en_n(&self, v_n: &Vector3<f64>) -> Vector3<f64> {
        let r_m = self.meridian_radius_m + self.height_m;
        let r_n = self.normal_radius_m + self.height_m;
        Vector3::new(-v_n.y / r_m, v_n.x / r_n, v_n.x * self.tan_latitude / r_n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// WGS-84 normal gravity on the ellipsoid: the published equatorial and polar values
    /// (NIMA TR8350.2, 9.7803253359 and 9.8321849378 m/s^2) and the 45 deg value of
    /// Somigliana's closed form evaluated separately in 30-digit decimal arithmetic.
    #[test]
    fn normal_gravity_matches_published_values() {
        let cases = [(0.0, 9.780_325_335_9), (45.0, 9.806_197_769_4), (90.0, 9.832_184_937_8)];
        for (latitude_deg, published) in cases {
            let earth = Earth::at(f64::to_radians(latitude_deg), 0.0);
            assert!((earth.gravity_m_per_s2 - published).abs() < 1e-9, "latitude {latitude_deg}: {} vs {published}", earth.gravity_m_per_s2);
        }
    }

    #[test]
    fn gravity_falls_with_height() {
        let low = Earth::at(0.5, 0.0).gravity_m_per_s2;
        let high = Earth::at(0.5, 1000.0).gravity_m_per_s2;
        assert!((low - high - 3.086e-3).abs() < 1e-12);
    }

    #[test]
    fn earth_rate_components() {
        let earth = Earth::at(30f64.to_radians(), 0.0);
        assert!(earth.w_ie_n.x == 0.0);
        assert!((earth.w_ie_n.norm() - EARTH_RATE_RAD_PER_S).abs() < 1e-18);
        assert!((earth.w_ie_n.z - EARTH_RATE_RAD_PER_S * 0.5).abs() < 1e-18);
    }
}
