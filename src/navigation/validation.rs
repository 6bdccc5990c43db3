//! Proving a calibration by navigating with it: free-inertial navigation of a validation
//! recording from its own alignment, once on the raw samples and once compensated, with the
//! navigation errors over time against a reference that needs no truth on a still base.
//!
//! * **Alignment**: the coarse alignment of [`crate::navigation::alignment`] over the recording's still
//!   start, never the true attitude. On a still base the alignment's tilt and heading errors
//!   cancel the sensor errors exactly (the accelerometer bias tilts the levelling so that the
//!   specific force it reads is gravity): a recording that stays at its alignment attitude
//!   tests nothing. After a turn to another attitude they no longer cancel.
//! * **Navigation** ([`FreeInertial`]): the strapdown mechanization of
//!   [`crate::navigation::mechanization`], free in the horizontal: the north and east distances
//!   `n' = v_N`, `e' = v_E` are integrated (trapezoid) and the Earth model (Earth rate,
//!   gravity, radii) follows the latitude the navigator believes it is at. The vertical
//!   channel is held (height fixed at the surveyed value, `v_U = 0`), as navigation
//!   engineers do for a still test: free, it diverges in minutes and says nothing about the
//!   calibration.
//! * **Reference**: the base does not travel, so the true position is the starting one and
//!   the true velocity zero (the IMU turns about its own centre). The attitude drift is the
//!   rotation of the attitude error since navigation started, `angle(E(t) E(t0)^T)` with
//!   `E = C_b^n(navigated) C_b^n(true)^T`, when the true attitude is known (a simulated
//!   recording); without truth, the rotation of the navigated attitude since the IMU last
//!   stopped moving (on a still base the true attitude is constant between motions), measured
//!   only over still stretches.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::maths::earth::{normal_gravity_m_s2, Earth};
use crate::maths::units::{ARCSEC, DEG};
use crate::model::errors::NoRealRoot;
use crate::motion::trajectory::{Trajectory, TrajectoryTrig};
use crate::navigation::alignment::{AlignmentError, CoarseAlignment};
use crate::navigation::mechanization::{NavigationFrame, Strapdown};
use crate::stages::messages::ImuSample;
use crate::stages::navigator::NavigatorSettings;

/// Length of the blocks the error series is sampled at and the still test is made over, s.
pub const SERIES_INTERVAL_S: f64 = 1.0;

/// A block whose mean rate is above this is motion, rad/s (0.02 deg/s, 72 deg/h: five times
/// the Earth rate, 150 times a 0.466 arcsec pulse per second, far below a 10 deg/s turn).
pub const STILL_RATE_THRESHOLD_RAD_PER_S: f64 = 0.02 * DEG;

/// Why a navigation check could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NavigationCheckError {
    /// The compensation of sample `index` has no real root (the caller's compensator found it).
    #[error("sample {index} (time {time_s} s): {root}: the calibration's Da does not fit this recording's specific force")]
    NoRealRoot { index: u64, time_s: f64, root: NoRealRoot },
    #[error("alignment failed: {0}")]
    Alignment(#[from] AlignmentError),
    #[error("the recording is too short to align and navigate: {data_s:.2} s of data, the alignment window alone is {align_s:.2} s (and at least {SERIES_INTERVAL_S} s of navigation is needed after it)")]
    TooShort { data_s: f64, align_s: f64 },
}

/// The navigation state of a [`FreeInertial`] navigator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeInertialState {
    /// `C_b^n`.
    pub c_bn: Matrix3<f64>,
    /// ENU velocity, m/s (Up held at zero).
    pub v_n_m_per_s: Vector3<f64>,
    /// Distance travelled north and east since navigation started, m.
    pub north_m: f64,
    pub east_m: f64,
}

#[derive(Clone, Debug)]
enum Phase {
    Aligning(CoarseAlignment),
    Navigating { strapdown: Strapdown, north_m: f64, east_m: f64 },
}

/// Alignment over the still start, then free-inertial navigation with the height held.
#[derive(Clone, Debug)]
pub struct FreeInertial {
    site: Earth,
    /// The given gravity's departure from normal gravity at the site (the anomaly), m/s^2,
    /// carried along as the position drifts.
    gravity_anomaly_m_s2: f64,
    /// North deflection of the vertical in the site's Earth rate, rad (kept as it drifts).
    deflection_north_rad: f64,
    phase: Phase,
}

impl FreeInertial {
    /// A navigator aligning over the first `settings.align_seconds` of its samples.
    pub fn new(settings: &NavigatorSettings) -> Self {
        let site = settings.earth;
        let astronomic_rad = site.w_ie_n.z.atan2(site.w_ie_n.y);
        FreeInertial {
            site,
            gravity_anomaly_m_s2: site.gravity_m_per_s2 - normal_gravity_m_s2(site.latitude_rad, site.height_m),
            deflection_north_rad: astronomic_rad - site.latitude_rad,
            phase: Phase::Aligning(CoarseAlignment::new(settings.alignment, site, settings.align_seconds)),
        }
    }

    /// The Earth model at `north_m` north of the site, at the site's height.
    fn earth_at(&self, north_m: f64) -> Earth {
        let latitude_rad = self.site.latitude_rad + north_m / (self.site.meridian_radius_m + self.site.height_m);
        let height_m = self.site.height_m;
        Earth::at(latitude_rad, height_m)
            .with_gravity(normal_gravity_m_s2(latitude_rad, height_m) + self.gravity_anomaly_m_s2)
            .with_deflection_north(self.deflection_north_rad)
    }

    /// One sample of increments; the state once navigating, `None` while aligning.
    pub fn process(&mut self, sample: &ImuSample) -> Result<Option<FreeInertialState>, AlignmentError> {
        let dtheta = Vector3::from(sample.dtheta_rad);
        let dvel = Vector3::from(sample.dvel_m_per_s);
        match &mut self.phase {
            Phase::Aligning(alignment) => {
                alignment.add(&dtheta, &dvel, sample.dt_s);
                if !alignment.is_complete() {
                    return Ok(None);
                }
                let (previous_dtheta, previous_dvel) = alignment.last_increments();
                let strapdown = Strapdown::new(self.site, NavigationFrame::LocalLevel, alignment.attitude()?, Vector3::zeros())
                    .with_previous_increments(previous_dtheta, previous_dvel);
                self.phase = Phase::Navigating { strapdown, north_m: 0.0, east_m: 0.0 };
            }
            Phase::Navigating { strapdown, north_m, east_m } => {
                let v_before = strapdown.v_n();
                strapdown.update(&dtheta, &dvel, sample.dt_s);
                strapdown.hold_vertical_channel();
                let v_mean = 0.5 * (v_before + strapdown.v_n());
                *north_m += v_mean.y * sample.dt_s;
                *east_m += v_mean.x * sample.dt_s;
                let north = *north_m;
                let earth = self.earth_at(north);
                if let Phase::Navigating { strapdown, .. } = &mut self.phase {
                    strapdown.set_earth(earth);
                }
            }
        }
        Ok(match &self.phase {
            Phase::Aligning(_) => None,
            Phase::Navigating { strapdown, north_m, east_m } => {
                Some(FreeInertialState { c_bn: strapdown.c_bn(), v_n_m_per_s: strapdown.v_n(), north_m: *north_m, east_m: *east_m })
            }
        })
    }
}

/// The angle of the rotation matrix `m`, rad: `atan2(|vee(m - m^T)| / 2, (tr m - 1) / 2)`,
/// accurate at small angles (where `acos` of the trace is not).
pub fn rotation_angle_rad(m: &Matrix3<f64>) -> f64 {
    let vee = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]);
    (0.5 * vee.norm()).atan2(0.5 * (m.trace() - 1.0))
}

/// How the attitude drift of a check was measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttitudeReference {
    /// Against the simulator's true attitude: the change of the attitude error since navigation started.
    Truth,
    /// No truth: the rotation of the navigated attitude since the IMU last stopped moving, over still stretches only.
    StillSinceLastMotion,
}

/// One navigation's errors, sampled every [`SERIES_INTERVAL_S`] (at the times of
/// [`NavigationCheck::times_s`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorSeries {
    /// North and east position errors, m.
    pub north_m: Vec<f64>,
    pub east_m: Vec<f64>,
    /// Horizontal position error `sqrt(north^2 + east^2)`, m.
    pub horizontal_position_m: Vec<f64>,
    /// Magnitude of the velocity error, m/s (horizontal: the Up channel is held).
    pub velocity_m_s: Vec<f64>,
    /// Attitude drift, arcsec; `None` where it cannot be measured (in motion, without truth).
    pub attitude_drift_arcsec: Vec<Option<f64>>,
}

/// The figures of one navigation over the whole recording (maxima over every sample for
/// position and velocity, over every block for the attitude).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavigationSummary {
    pub max_horizontal_position_error_m: f64,
    pub final_horizontal_position_error_m: f64,
    pub max_velocity_error_m_s: f64,
    pub final_velocity_error_m_s: f64,
    /// `None` when it could not be measured (no truth and never still after alignment).
    pub max_attitude_drift_arcsec: Option<f64>,
    /// The raw navigation's maximum horizontal position error over this one's (1 for raw;
    /// `None` when this one's is zero).
    pub position_error_ratio: Option<f64>,
}

/// The outcome of a navigation check: both navigations' error series and summaries, ready
/// for a table, a plot or a report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavigationCheck {
    /// Time of each series point, s from the start of the recording (end of the block).
    pub times_s: Vec<f64>,
    pub raw: ErrorSeries,
    pub compensated: ErrorSeries,
    pub raw_summary: NavigationSummary,
    pub compensated_summary: NavigationSummary,
    pub attitude_reference: AttitudeReference,
    /// When navigation started (the end of the alignment window), s from the start.
    pub navigation_start_s: f64,
    pub align_seconds: f64,
}

impl NavigationCheck {
    /// Indices of the series points nearest to every `interval_s` of navigation, and the last.
    pub fn rows_every(&self, interval_s: f64) -> Vec<usize> {
        let mut rows = Vec::new();
        let mut next_s = self.navigation_start_s + interval_s;
        for (index, &t) in self.times_s.iter().enumerate() {
            if t + 1e-9 >= next_s {
                rows.push(index);
                while next_s <= t + 1e-9 {
                    next_s += interval_s;
                }
            }
        }
        if let Some(last) = self.times_s.len().checked_sub(1) {
            if rows.last() != Some(&last) {
                rows.push(last);
            }
        }
        rows
    }
}

/// The true motion a simulated recording was made on.
#[derive(Clone, Debug)]
pub struct Truth {
    pub trajectory: Trajectory,
    /// The measuring point relative to the rotation centre, body axes, m: its true velocity
    /// is `C_b^n (w_nb^b x l)` (zero when the IMU turns about its own centre).
    pub rotation_centre_offset_m: Vector3<f64>,
}

/// One navigation and its running figures.
#[derive(Clone, Debug)]
struct Channel {
    navigator: FreeInertial,
    series: ErrorSeries,
    max_position_m: f64,
    max_velocity_m_s: f64,
    max_attitude_arcsec: Option<f64>,
    last: Option<(FreeInertialState, f64, f64)>,
    /// `E(t0)` with truth; the attitude at the last still start without.
    attitude_reference: Option<Matrix3<f64>>,
    /// Without truth: the drift at the end of the last block, committed once the next block is still too.
    pending_drift_arcsec: Option<f64>,
}

impl Channel {
    fn new(settings: &NavigatorSettings) -> Self {
        Channel {
            navigator: FreeInertial::new(settings),
            series: ErrorSeries::default(),
            max_position_m: 0.0,
            max_velocity_m_s: 0.0,
            max_attitude_arcsec: None,
            last: None,
            attitude_reference: None,
            pending_drift_arcsec: None,
        }
    }

    fn process(&mut self, sample: &ImuSample, v_true_n: &Vector3<f64>) -> Result<bool, AlignmentError> {
        let Some(state) = self.navigator.process(sample)? else { return Ok(false) };
        let position_m = state.north_m.hypot(state.east_m);
        let velocity_m_s = (state.v_n_m_per_s - v_true_n).norm();
        self.max_position_m = self.max_position_m.max(position_m);
        self.max_velocity_m_s = self.max_velocity_m_s.max(velocity_m_s);
        self.last = Some((state, position_m, velocity_m_s));
        Ok(true)
    }

    fn commit_drift(&mut self, drift_arcsec: f64) {
        self.max_attitude_arcsec = Some(self.max_attitude_arcsec.map_or(drift_arcsec, |m| m.max(drift_arcsec)));
    }

    /// The series point at a block end; `c_true` the true attitude, or `still` (no truth)
    /// the number of consecutive still blocks up to this one.
    fn block_end(&mut self, c_true: Option<&Matrix3<f64>>, still_blocks: u32) {
        let Some((state, position_m, velocity_m_s)) = self.last else { return };
        let drift = match c_true {
            Some(c_true) => {
                let error = state.c_bn * c_true.transpose();
                let reference = *self.attitude_reference.get_or_insert(error);
                let drift = rotation_angle_rad(&(error * reference.transpose())) / ARCSEC;
                self.commit_drift(drift);
                Some(drift)
            }
            // The first still block after a motion may hold the end of a turn and the one
            // before a motion its start: the reference is taken at the end of the second
            // still block, and a block's drift counts once the block after it is still.
            None => {
                if still_blocks == 0 {
                    (self.attitude_reference, self.pending_drift_arcsec) = (None, None);
                } else if still_blocks == 2 {
                    self.attitude_reference = Some(state.c_bn);
                }
                if let Some(pending) = self.pending_drift_arcsec.take() {
                    self.commit_drift(pending);
                }
                let drift = self.attitude_reference.map(|reference| rotation_angle_rad(&(state.c_bn * reference.transpose())) / ARCSEC);
                self.pending_drift_arcsec = drift.filter(|_| still_blocks > 2);
                drift
            }
        };
        let s = &mut self.series;
        s.north_m.push(state.north_m);
        s.east_m.push(state.east_m);
        s.horizontal_position_m.push(position_m);
        s.velocity_m_s.push(velocity_m_s);
        s.attitude_drift_arcsec.push(drift);
    }

    fn summary(&self, raw_max_position_m: f64) -> NavigationSummary {
        let (final_position_m, final_velocity_m_s) = self.last.map_or((0.0, 0.0), |(_, position_m, velocity_m_s)| (position_m, velocity_m_s));
        NavigationSummary {
            max_horizontal_position_error_m: self.max_position_m,
            final_horizontal_position_error_m: final_position_m,
            max_velocity_error_m_s: self.max_velocity_m_s,
            final_velocity_error_m_s: final_velocity_m_s,
            max_attitude_drift_arcsec: self.max_attitude_arcsec,
            position_error_ratio: (self.max_position_m > 0.0).then(|| raw_max_position_m / self.max_position_m),
        }
    }
}

/// Runs the raw and the compensated navigation side by side over a stream of samples, each
/// raw and as the calibration under test compensates it (the caller's compensator: this
/// check sits below the pipeline's stages); nothing is held but the error series.
///
/// ```
/// use sinscal::navigation::alignment::AlignmentMethod;
/// use sinscal::maths::earth::Earth;
/// use sinscal::stages::messages::ImuSample;
/// use sinscal::stages::navigator::NavigatorSettings;
/// use sinscal::navigation::validation::NavigationChecker;
/// let earth = Earth::at(0.6, 0.0);
/// let settings = NavigatorSettings { earth, alignment: AlignmentMethod::Analytic, align_seconds: 60.0 };
/// let mut checker = NavigationChecker::new(settings, None);
/// let dt = 0.01;
/// for seq in 0..12_000 {
///     let sample = ImuSample { seq, time_s: (seq + 1) as f64 * dt, dt_s: dt,
///         dtheta_rad: [0.0, earth.w_ie_n.y * dt, earth.w_ie_n.z * dt], dvel_m_per_s: [0.0, 0.0, earth.gravity_m_per_s2 * dt], ..ImuSample::default() };
///     checker.push(&sample, &sample).unwrap(); // a perfect IMU: compensated = raw
/// }
/// let check = checker.finish().unwrap();
/// assert!(check.raw_summary.max_horizontal_position_error_m < 1e-3);
/// ```
#[derive(Clone, Debug)]
pub struct NavigationChecker {
    settings: NavigatorSettings,
    /// The truth and its trajectory's constant sines and cosines ([`Trajectory::trig`]).
    truth: Option<(Truth, TrajectoryTrig)>,
    raw: Channel,
    compensated: Channel,
    times_s: Vec<f64>,
    navigation_start_s: Option<f64>,
    block_dtheta: Vector3<f64>,
    block_s: f64,
    still_blocks: u32,
    data_s: f64,
}

impl NavigationChecker {
    /// A check of a calibration on samples aligned and navigated with `settings`, against
    /// `truth` if the recording was simulated.
    pub fn new(settings: NavigatorSettings, truth: Option<Truth>) -> Self {
        NavigationChecker {
            raw: Channel::new(&settings),
            compensated: Channel::new(&settings),
            settings,
            truth: truth.map(|truth| {
                let trig = truth.trajectory.trig();
                (truth, trig)
            }),
            times_s: Vec::new(),
            navigation_start_s: None,
            block_dtheta: Vector3::zeros(),
            block_s: 0.0,
            still_blocks: 0,
            data_s: 0.0,
        }
    }

    /// One raw sample and the same sample compensated.
    pub fn push(&mut self, raw: &ImuSample, compensated: &ImuSample) -> Result<(), NavigationCheckError> {
        self.data_s += raw.dt_s;
        let truth_state = self.truth.as_ref().map(|(truth, trig)| (truth, truth.trajectory.state_at(raw.time_s, trig)));
        let v_true_n = truth_state.as_ref().map_or(Vector3::zeros(), |(truth, state)| {
            let w_nb_b = state.w_ib_b - state.c_bn.transpose() * truth.trajectory.earth.w_ie_n;
            state.c_bn * w_nb_b.cross(&truth.rotation_centre_offset_m)
        });
        let navigating = self.raw.process(raw, &v_true_n)?;
        self.compensated.process(compensated, &v_true_n)?;
        if !navigating {
            return Ok(());
        }
        let start_s = *self.navigation_start_s.get_or_insert(raw.time_s);
        if raw.time_s == start_s {
            return Ok(());
        }
        self.block_dtheta += Vector3::from(raw.dtheta_rad);
        self.block_s += raw.dt_s;
        if self.block_s < SERIES_INTERVAL_S - 1e-9 {
            return Ok(());
        }
        let still = self.block_dtheta.norm() / self.block_s < STILL_RATE_THRESHOLD_RAD_PER_S;
        self.still_blocks = if still { self.still_blocks.saturating_add(1) } else { 0 };
        (self.block_dtheta, self.block_s) = (Vector3::zeros(), 0.0);
        let c_true = truth_state.map(|(_, state)| state.c_bn);
        self.raw.block_end(c_true.as_ref(), self.still_blocks);
        self.compensated.block_end(c_true.as_ref(), self.still_blocks);
        self.times_s.push(raw.time_s);
        Ok(())
    }

    /// The check, once every sample has been pushed.
    pub fn finish(self) -> Result<NavigationCheck, NavigationCheckError> {
        let (Some(navigation_start_s), false) = (self.navigation_start_s, self.times_s.is_empty()) else {
            return Err(NavigationCheckError::TooShort { data_s: self.data_s, align_s: self.settings.align_seconds });
        };
        let raw_max = self.raw.max_position_m;
        Ok(NavigationCheck {
            times_s: self.times_s,
            raw_summary: self.raw.summary(raw_max),
            compensated_summary: self.compensated.summary(raw_max),
            raw: self.raw.series,
            compensated: self.compensated.series,
            attitude_reference: if self.truth.is_some() { AttitudeReference::Truth } else { AttitudeReference::StillSinceLastMotion },
            navigation_start_s,
            align_seconds: self.settings.align_seconds,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maths::attitude::axis_rotation;

    #[test]
    fn rotation_angle_is_accurate_small_and_large() {
        for angle in [1e-9, 1e-5, 0.3, 2.0, 3.1] {
            let m = axis_rotation(1, angle);
            assert!((rotation_angle_rad(&m) - angle).abs() < 1e-15 + 1e-12 * angle, "{angle}");
        }
    }

    /// A constant east accelerometer error on a still, level IMU navigated free: the north
    /// tilt it leaves after a (truthful) alignment is zero, so the position error follows
    /// the Schuler law `b / w_s^2 (1 - cos w_s t)` east; at a quarter period it is `b R / g`.
    #[test]
    fn a_specific_force_error_gives_the_schuler_position_error() {
        let earth = Earth::at(34f64.to_radians(), 0.0);
        let settings = NavigatorSettings { earth, alignment: crate::navigation::alignment::AlignmentMethod::Analytic, align_seconds: 60.0 };
        let mut navigator = FreeInertial::new(&settings);
        let (dt, b) = (0.01, 1e-4);
        let schuler_rad_per_s = (earth.gravity_m_per_s2 / (earth.normal_radius_m + earth.height_m)).sqrt();
        let quarter_s = std::f64::consts::FRAC_PI_2 / schuler_rad_per_s;
        let mut state = None;
        let n = ((60.0 + quarter_s) / dt).round() as u64;
        for seq in 0..n {
            let bias = if seq < 6000 { 0.0 } else { b };
            let sample = ImuSample {
                seq,
                time_s: (seq + 1) as f64 * dt,
                dt_s: dt,
                dtheta_rad: [0.0, earth.w_ie_n.y * dt, earth.w_ie_n.z * dt],
                dvel_m_per_s: [bias * dt, 0.0, earth.gravity_m_per_s2 * dt],
                ..ImuSample::default()
            };
            state = navigator.process(&sample).unwrap().or(state);
        }
        let state = state.unwrap();
        let expected = b / schuler_rad_per_s.powi(2);
        // Earth-rate coupling (Foucault) turns part of it north over 21 minutes: a few percent.
        assert!((state.east_m - expected).abs() < 0.05 * expected, "east {} m, expected {expected} m", state.east_m);
    }
}
