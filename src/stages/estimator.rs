//! The estimator stage: navigation samples in, and at the end of a pass the estimated
//! residual sensor errors with their 1-sigma. It never sees the simulator's truth:
//! only what the navigator publishes.
//!
//! Per navigating sample: form the mid-interval attitude
//! `q_b^n(mid) = q(-zeta/2) q_b^n(k-1) q(dtheta_k/2)`, where the interval's error
//! increments are centred (on the paper's swing case the end-of-interval attitude gives
//! the same accuracy, 8.4e-5 % against 8.5e-5 %: the difference is second order at
//! 10 deg/s and 100 Hz), add the sample to the filter's block, and every
//! `measurement_interval_samples` propagate the filter and update it with the velocity.
//! The extended model needs the body rate at sample boundaries (`dw/dt`, and `w_nb^b` in the
//! off-centre velocity): centred estimates ([`crate::stages::rate`]), so it runs `h` samples behind.
//!
//! A run that diverges stops with an [`EstimatorError`] naming the pass, the data time and
//! the likely cause, never a result. After every update the estimator checks:
//! - the state and covariance are finite (no NaN, no infinity);
//! - no parameter estimate is beyond [`EXPLODED_ESTIMATE_SIGMAS`](crate::stages::divergence::EXPLODED_ESTIMATE_SIGMAS) of its initial 1-sigma,
//!   and no parameter variance has grown (it can only shrink: there is no process noise
//!   on the parameters) beyond [`GROWN_SIGMA_FACTOR`](crate::stages::divergence::GROWN_SIGMA_FACTOR) of its initial 1-sigma;
//! - the time-averaged normalised innovation squared (Bar-Shalom's consistency test),
//!   `mean NIS = (1/W) sum_{k in window} nu_k^T S_k^-1 nu_k` over consecutive windows of
//!   [`NIS_WINDOW_MEASUREMENTS`](crate::stages::divergence::NIS_WINDOW_MEASUREMENTS) updates, is not above [`NIS_DIVERGENCE_LIMIT`](crate::stages::divergence::NIS_DIVERGENCE_LIMIT) in
//!   [`NIS_DIVERGED_WINDOWS`](crate::stages::divergence::NIS_DIVERGED_WINDOWS) windows in a row. For a consistent filter `W mean NIS` is
//!   chi-square with `3 W` degrees of freedom (mean 3); the limit is far beyond any chance
//!   value, and one outlier, however large, spoils only one window: only innovations far
//!   beyond their covariance for a sustained stretch trip it.

use std::collections::VecDeque;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::filter::{
    BiasInstability, BodyMotion, ExtendedParameterCovariance, ExtensionTuning, FilterTuning, ParameterCovariance, ThermalCovariance, ThermalCrossCovariance,
    ThermalTuning,
};
use crate::filter::{CalibrationFilter, ExtendedFilter, ExtendedMarkovFilter, PaperMarkovFilter};
use crate::filter::{ExtendedThermalFilter, ExtendedThermalMarkovFilter, PaperThermalFilter, PaperThermalMarkovFilter};
use crate::maths::attitude::{quaternion_from_rotation_vector, skew};
use crate::maths::earth::Earth;
use crate::model::errors::SensorErrors;
use crate::model::geometry::ImuGeometry;
use crate::model::layout::ERROR_STATE_COUNT;
use crate::model::layout::{GEOMETRY_STATE_COUNT, THERMAL_STATE_COUNT};
use crate::model::thermal::{TemperatureSpan, TemperatureTally};
use crate::navigation::mechanization::CALIBRATION_FRAME;
use crate::stages::adequacy::{AdequacyMonitor, AdequacyReport};
use crate::stages::compensator::rate_at_end;
use crate::stages::divergence::{Divergence, NisWindow};
use crate::stages::messages::NavSample;
use crate::stages::model_filter::ModelFilter;
use crate::stages::navigator::quaternion_from_array;
use crate::stages::rate::CentredRate;

/// Which error model the filter carries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FilterModel {
    /// The paper's 33 states.
    Paper,
    /// The 33 plus inner lever arms, accelerometer delay and rotation-centre offset
    /// ([`crate::filter::ExtendedFilter`]), with their initial 1-sigma.
    Extended(ExtensionTuning),
}

/// How the estimator runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorSettings {
    pub earth: Earth,
    pub tuning: FilterTuning,
    /// Samples per propagation block and velocity measurement.
    pub measurement_interval_samples: u32,
    /// Measure during rotations too (the true velocity is zero throughout, so this holds).
    pub measure_while_rotating: bool,
    /// With `measure_while_rotating` off, a block whose rate exceeds this is not measured, rad/s.
    pub rotation_threshold_rad_per_s: f64,
    /// The paper's model or the extended one.
    pub model: FilterModel,
    /// Gauss-Markov bias states on top of either model; `None`: constant biases only.
    pub bias_instability: Option<BiasInstability>,
    /// Thermal states on top of either model, when the data carry the IMU's temperature;
    /// `None`: parameters independent of temperature.
    pub thermal: Option<ThermalTuning>,
    /// Extended model: half window of the centred rate estimate ([`crate::stages::rate`]), samples;
    /// the estimator runs this many samples behind its input.
    pub rate_half_window_samples: usize,
}

/// The likely cause of a divergence, for the user.
const LIKELY_CAUSE: &str =
    "the sensor errors are far beyond what the filter allows ([filter.initial_sigma] in the config; e.g. a MEMS-grade gyro bias on an RLG preset), \
or errors the first-order model cannot follow across one turn or dwell (MEMS-grade scale factors of thousands of ppm turn the attitude \
by a degree a half turn: shorter dwells and turns would work), \
or the data's units or axes are not what was declared (a recording: --accel-units, --gyro-units, --axes), \
or effects the 33-state model leaves out (accelerometers centimetres off the turntable's axis, inner lever arms: \
the paper's model cannot calibrate such an IMU; [filter] model = \"extended\" or --model extended can)";

/// The estimator stopped: the filter diverged.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("the filter diverged in pass {pass_number} at data time {time_s:.2} s: {divergence}; likely cause: {LIKELY_CAUSE}", pass_number = pass + 1)]
pub struct EstimatorError {
    /// Pass, from 0.
    pub pass: u32,
    /// Data time of the navigation sample that showed it, s.
    pub time_s: f64,
    pub divergence: Divergence,
}

/// What one pass of the estimator concludes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassEstimate {
    /// Estimated residual errors of the data as compensated in this pass.
    pub residual: SensorErrors,
    /// 1-sigma of the 27 parameter states (Bg, Ba, dKg, dKa, Da), SI.
    pub sigma_state: [f64; ERROR_STATE_COUNT],
    /// Their full covariance, SI (the parameters are correlated: Ba with Da at about -0.98).
    pub covariance_state: ParameterCovariance,
    /// Navigation samples the filter used.
    pub samples: u64,
    /// Velocity measurements applied.
    pub measurements: u64,
    /// The largest time-averaged NIS of any full window (0 if none completed).
    pub worst_mean_nis: f64,
    /// The extended model's geometry states; `None` with the paper model.
    pub geometry: Option<GeometryEstimate>,
    /// The thermal states; `None` without a temperature.
    pub thermal: Option<ThermalEstimate>,
    /// The temperature of the samples the filter used (`None` when they have none).
    pub temperature: Option<TemperatureSpan>,
    /// Whether the model fits these data ([`crate::stages::adequacy`]).
    pub adequacy: AdequacyReport,
}

/// What one pass of the extended model concludes about the geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeometryEstimate {
    /// Estimated residual geometry of the data as compensated in this pass.
    pub residual: ImuGeometry,
    /// 1-sigma of the ten geometry states, SI.
    pub sigma_state: [f64; GEOMETRY_STATE_COUNT],
    /// Covariance of all 37 parameter states (the 27, then the ten), SI.
    pub covariance_state: ExtendedParameterCovariance,
}

/// What one pass concludes about the thermal states.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThermalEstimate {
    /// Estimated residual change per C of the data as compensated in this pass (the
    /// thermal block's order, [`crate::model::layout`]), SI per C.
    pub residual: [f64; THERMAL_STATE_COUNT],
    /// Their 1-sigma.
    pub sigma_state: [f64; THERMAL_STATE_COUNT],
    /// Their covariance.
    pub covariance_state: ThermalCovariance,
    /// The covariance of the parameter states (the 27, then the geometry's ten; rows the
    /// model does not have zero) with them.
    pub cross_covariance_state: ThermalCrossCovariance,
}

/// The filter the settings ask for, chosen once.
fn model_filter(settings: &EstimatorSettings) -> Box<dyn ModelFilter> {
    let (earth, tuning, markov, thermal) = (settings.earth, &settings.tuning, settings.bias_instability.as_ref(), settings.thermal.as_ref());
    let extension = match &settings.model {
        FilterModel::Paper => None,
        FilterModel::Extended(extension) => Some(extension),
    };
    match (extension.is_some(), thermal.is_some(), markov.is_some()) {
        (false, false, false) => Box::new(CalibrationFilter::new(earth, tuning)),
        (true, false, false) => Box::new(ExtendedFilter::for_model(earth, tuning, extension, None, None)),
        (false, false, true) => Box::new(PaperMarkovFilter::for_model(earth, tuning, None, None, markov)),
        (true, false, true) => Box::new(ExtendedMarkovFilter::for_model(earth, tuning, extension, None, markov)),
        (false, true, false) => Box::new(PaperThermalFilter::for_model(earth, tuning, None, thermal, None)),
        (true, true, false) => Box::new(ExtendedThermalFilter::for_model(earth, tuning, extension, thermal, None)),
        (false, true, true) => Box::new(PaperThermalMarkovFilter::for_model(earth, tuning, None, thermal, markov)),
        (true, true, true) => Box::new(ExtendedThermalMarkovFilter::for_model(earth, tuning, extension, thermal, markov)),
    }
}

/// The Kalman estimator host.
#[derive(Clone, Debug)]
pub struct Estimator {
    settings: EstimatorSettings,
    /// The filter of the settings' model, chosen once ([`model_filter`]).
    filter: Box<dyn ModelFilter>,
    previous: Option<(UnitQuaternion<f64>, Vector3<f64>)>,
    /// Extended model: the last two samples' mean rates, newest first (the compensator's
    /// extrapolated rate at the end of each interval, [`rate_at_end`]).
    previous_rate: Option<[Vector3<f64>; 2]>,
    /// The centred rate estimate and the interval means it reads (the last `2h`).
    rate: CentredRate,
    means: VecDeque<Vector3<f64>>,
    /// Samples waiting for the `h` samples after them.
    pending: VecDeque<NavSample>,
    /// The centred rate at the previous boundary, and the compensator's rate minus it there.
    previous_boundary: Option<(Vector3<f64>, Vector3<f64>)>,
    /// `sum_k C_b^n(mid) e_i e_i^T ([d_k x] rho_i)`, `d_k` the change over sample k of the
    /// compensator's rate minus the centred one: the velocity (ENU, m/s) by which the
    /// compensator's size-effect correction differs from the one the filter models.
    size_effect_gap_n: Vector3<f64>,
    /// The accumulated geometry the compensator applies (body, m): its inner lever arms and
    /// the rotation-centre offset whose velocity the measurement removes.
    applied: ImuGeometry,
    samples_in_block: u32,
    block_is_rotating: bool,
    samples: u64,
    measurements: u64,
    pass: u32,
    nis: NisWindow,
    adequacy: AdequacyMonitor,
    /// Innovation `nu = z - H x` of the last velocity update, m/s (ENU).
    last_innovation: Vector3<f64>,
    /// 1-sigma of every state at the start, for the explosion checks.
    initial_sigma: Vec<f64>,
    /// The temperatures of the samples used.
    temperature: TemperatureTally,
}

impl Estimator {
    /// An estimator at the start of a pass (parameter states at zero).
    pub fn new(settings: EstimatorSettings) -> Self {
        let filter = model_filter(&settings);
        Estimator {
            initial_sigma: filter.sigma(),
            filter,
            settings,
            previous: None,
            previous_rate: None,
            rate: CentredRate::new(settings.rate_half_window_samples),
            means: VecDeque::new(),
            pending: VecDeque::new(),
            previous_boundary: None,
            size_effect_gap_n: Vector3::zeros(),
            applied: ImuGeometry::default(),
            samples_in_block: 0,
            block_is_rotating: false,
            samples: 0,
            measurements: 0,
            pass: 0,
            nis: NisWindow::default(),
            adequacy: AdequacyMonitor::default(),
            last_innovation: Vector3::zeros(),
            temperature: TemperatureTally::default(),
        }
    }

    /// The same estimator, for pass `pass` (from 0; named in its errors).
    pub fn for_pass(self, pass: u32) -> Self {
        Estimator { pass, ..self }
    }

    /// The same estimator for data compensated with `geometry` (the accumulated estimate,
    /// extended model): the velocity of its rotation-centre offset is taken out of every
    /// measurement, and its inner lever arms set the compensator's size-effect term.
    pub fn with_applied_geometry(self, geometry: ImuGeometry) -> Self {
        Estimator { applied: geometry, ..self }
    }

    /// The same estimator with its 27 paper parameter states starting from `mean` with
    /// covariance `covariance` (SI) instead of zero and the tuning's diagonal: the original
    /// prior carried into the coordinates of a later pass (see [`crate::calibration`]). The
    /// extended model's geometry states keep their own prior. The divergence checks measure
    /// against this prior.
    pub fn with_parameter_prior(mut self, mean: &[f64; ERROR_STATE_COUNT], covariance: &ParameterCovariance) -> Self {
        self.filter.set_parameter_prior(mean, covariance);
        self.initial_sigma = self.filter.sigma();
        self
    }

    /// The same estimator with its thermal states (if any) starting from `mean` (SI per C)
    /// instead of zero: the original prior of the total change per C, carried into the
    /// coordinates of a later pass (the residual's prior mean is minus what the compensator
    /// already applies), so that the prior counts once, however many passes run.
    pub fn with_thermal_prior_mean(mut self, mean: &[f64; THERMAL_STATE_COUNT]) -> Self {
        self.filter.set_thermal_prior_mean(mean);
        self
    }

    /// True between propagation blocks (no sample accumulated since the last propagation):
    /// the only instants at which [`Self::feed_back`] is exact.
    pub fn at_block_boundary(&self) -> bool {
        self.samples_in_block == 0
    }

    /// End the current propagation block now (a shorter one, without a measurement), so that
    /// a feedback can happen at a sample index every stage knows from the data times alone.
    pub fn end_block(&mut self) {
        if self.previous.is_some() && self.samples_in_block > 0 {
            self.filter.propagate();
            self.samples_in_block = 0;
            self.block_is_rotating = false;
        }
    }

    /// True once the estimator has taken a navigating sample (the alignment is over).
    pub fn is_navigating(&self) -> bool {
        self.previous.is_some()
    }

    /// Close the loop (see [`crate::calibration`]): the compensator now applies the
    /// current estimate `r^` of the 27 parameter states, whose new coordinates are
    /// `r' = T (r - r^)` (`T` = `transform`, the change of fold). The states become zero
    /// and the covariance `P <- T_full P T_full^T` with `T_full` = `T` on the 27 and the
    /// identity elsewhere (the navigation-error, geometry and Gauss-Markov states keep their
    /// coordinates). With `navigation`, the navigation errors `phi`, `dv` are handed back
    /// for the navigator to remove ([`crate::stages::navigator::Navigator::correct`]), their states
    /// zeroed (a shift of the mean: the covariance stays), and the last navigation sample
    /// this estimator remembers is corrected the same way. Call only
    /// [`Self::at_block_boundary`].
    pub fn feed_back(&mut self, transform: &ParameterCovariance, navigation: bool) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.adequacy.change_coordinates(transform, &self.running_parameters().0);
        let navigation_errors = self.filter.change_coordinates(transform, navigation);
        if let (Some((phi, dv)), Some((q, v))) = (navigation_errors, self.previous.as_mut()) {
            *q = quaternion_from_rotation_vector(&phi) * *q;
            *v -= dv;
        }
        navigation_errors
    }

    /// The divergence checks after an update with normalised innovation squared `nis`.
    fn check(&mut self, nis: f64) -> Result<(), Divergence> {
        self.filter.check(&self.initial_sigma)?;
        self.nis.add(nis)
    }

    /// The running estimate and 1-sigma of the 27 paper parameter states (SI), either model.
    pub fn running_parameters(&self) -> ([f64; ERROR_STATE_COUNT], [f64; ERROR_STATE_COUNT]) {
        self.filter.running_parameters()
    }

    /// The running covariance of the 27 paper parameter states (SI), either model.
    pub fn running_covariance(&self) -> ParameterCovariance {
        self.filter.running_covariance()
    }

    /// Velocity measurements applied so far in this pass (a history records a row each time it grows).
    pub fn measurements(&self) -> u64 {
        self.measurements
    }

    /// The innovation `nu = z - H x` of the last velocity update, ENU, m/s: what the
    /// filter's prediction did not explain (the velocity residual).
    pub fn last_innovation_m_per_s(&self) -> [f64; 3] {
        self.last_innovation.into()
    }

    /// Process one navigation sample; an error when the filter has diverged.
    ///
    /// Extended model: the sample is processed once the `h` after it have arrived (the rate
    /// at its end is centred, [`crate::stages::rate`]); before the first sample the rate is taken as
    /// constant, and [`Self::finish`] takes it as constant after the last.
    pub fn process(&mut self, nav: &NavSample) -> Result<(), EstimatorError> {
        if nav.navigating == 0 {
            return Ok(());
        }
        if !self.filter.has_geometry() {
            return self.process_sample(nav, None, true);
        }
        let mean = Vector3::from(nav.dtheta_rad) / nav.dt_s;
        if self.means.is_empty() {
            self.means.extend(std::iter::repeat_n(mean, self.rate.len() / 2 - 1));
        }
        self.means.push_back(mean);
        self.pending.push_back(*nav);
        if self.means.len() < self.rate.len() {
            return Ok(());
        }
        self.process_oldest(true)
    }

    /// Process the oldest pending sample with the rate at its end from the full window.
    fn process_oldest(&mut self, measure: bool) -> Result<(), EstimatorError> {
        let rate_end = self.rate.at_middle(self.means.iter());
        self.means.pop_front();
        match self.pending.pop_front() {
            Some(nav) => self.process_sample(&nav, Some(rate_end), measure),
            None => Ok(()),
        }
    }

    /// One sample; `rate_end` (extended model) the centred rate at its end.
    fn process_sample(&mut self, nav: &NavSample, rate_end: Option<Vector3<f64>>, measure: bool) -> Result<(), EstimatorError> {
        let q_bn = quaternion_from_array(&nav.q_bn);
        let v_n = Vector3::from(nav.v_n_m_per_s);
        let Some((q_previous, v_previous)) = self.previous.replace((q_bn, v_n)) else {
            return Ok(()); // the first navigating sample is the starting point
        };
        let dt = nav.dt_s;
        // The thermal states' coupling: the sample's temperature from the reference (a run has
        // thermal states only when every sample has a temperature; one without couples nothing).
        let temperature_offset_c = self.settings.thermal.map_or(0.0, |t| nav.temperature_c - t.reference_c);
        let temperature_offset_c = if temperature_offset_c.is_finite() { temperature_offset_c } else { 0.0 };
        self.temperature.add(nav.temperature_c);
        let dtheta = Vector3::from(nav.dtheta_rad);
        let w_ib_b = dtheta / dt;
        let f_b = Vector3::from(nav.dvel_m_per_s) / dt;
        let zeta = CALIBRATION_FRAME.turn(&self.settings.earth, &v_previous, dt);
        let q_mid = quaternion_from_rotation_vector(&(-0.5 * zeta)) * q_previous * quaternion_from_rotation_vector(&(0.5 * dtheta));
        let c_bn_mid = q_mid.to_rotation_matrix().into_inner();
        let w_in_n = self.settings.earth.w_ie_n + CALIBRATION_FRAME.w_en_n(&self.settings.earth, &v_n);
        // Extended model: `dw/dt` between the centred rates at the interval's ends; the
        // compensator's size effect used its own extrapolated rates, and the difference of the
        // velocity it removed is carried to the measurement (module doc of `crate::stages::rate`).
        if let Some(rate_end) = rate_end {
            let previous = self.previous_rate.unwrap_or([w_ib_b; 2]);
            self.previous_rate = Some([w_ib_b, previous[0]]);
            let gap = rate_at_end(&w_ib_b, &previous) - rate_end;
            let (rate_start, gap_start) = self.previous_boundary.replace((rate_end, gap)).unwrap_or((rate_end, gap));
            let change = gap - gap_start;
            let g = &self.applied;
            // Accelerometer i senses only component i of `change x rho_i` (x and y; z is the reference point).
            let (rho_x, rho_y) = (&g.inner_lever_arm_x_m, &g.inner_lever_arm_y_m);
            let body = Vector3::new(change.y * rho_x.z - change.z * rho_x.y, change.z * rho_y.x - change.x * rho_y.z, 0.0);
            self.size_effect_gap_n += c_bn_mid * body;
            let motion = BodyMotion { w_dot_rad_per_s2: (rate_end - rate_start) / dt, w_nb_rad_per_s: w_ib_b - c_bn_mid.transpose() * w_in_n };
            self.filter.accumulate_moving(&c_bn_mid, &w_ib_b, &f_b, Some(&motion), temperature_offset_c, dt);
        } else {
            self.filter.accumulate_moving(&c_bn_mid, &w_ib_b, &f_b, None, temperature_offset_c, dt);
        }
        self.samples += 1;
        self.samples_in_block += 1;
        self.block_is_rotating |= w_ib_b.norm() > self.settings.rotation_threshold_rad_per_s;
        if self.samples_in_block >= self.settings.measurement_interval_samples {
            self.filter.propagate();
            if measure && (self.settings.measure_while_rotating || !self.block_is_rotating) {
                let updated = match rate_end {
                    Some(rate_end) => {
                        // The reference point moves at C_b^n (w_nb^b x l) about the rotation centre.
                        let c_bn = q_bn.to_rotation_matrix().into_inner();
                        let h_centre: Matrix3<f64> = c_bn * skew(&(rate_end - c_bn.transpose() * w_in_n));
                        let offset_velocity_n = h_centre * self.applied.rotation_centre_offset_m;
                        let z = v_n + self.size_effect_gap_n - offset_velocity_n;
                        let (innovation, updated) = self.filter.update_off_centre(&z, &offset_velocity_n, &h_centre);
                        self.last_innovation = innovation;
                        updated
                    }
                    None => {
                        let (innovation, updated) = self.filter.update_velocity(&v_n);
                        self.last_innovation = innovation;
                        updated
                    }
                };
                let checked = updated.map_err(Divergence::from).and_then(|nis| self.check(nis).map(|()| nis));
                let nis = checked.map_err(|divergence| EstimatorError { pass: self.pass, time_s: nav.time_s, divergence })?;
                self.measurements += 1;
                let whitened = self.filter.whitened_innovation();
                if self.adequacy.after_update(nav.time_s, nis, &whitened) {
                    let (estimate, _) = self.running_parameters();
                    self.adequacy.snapshot(nav.time_s, estimate, self.running_covariance());
                }
            }
            self.samples_in_block = 0;
            self.block_is_rotating = false;
        }
        Ok(())
    }

    /// End the pass: the residual estimate and its 1-sigma.
    ///
    /// Extended model: the last `h` samples, still waiting for the samples after them, are
    /// propagated (the rate after the end taken as constant) but not measured.
    pub fn finish(mut self) -> PassEstimate {
        while let Some(last) = self.means.back().copied().filter(|_| !self.pending.is_empty()) {
            self.means.push_back(last);
            // Without a measurement the filter cannot diverge.
            let _ = self.process_oldest(false);
        }
        if self.previous.is_some() {
            self.filter.propagate();
        }
        let (residual, sigma_state, covariance_state) = self.filter.paper_estimate();
        let geometry = self.filter.geometry_estimate().map(|(residual, sigma_state, covariance_state)| GeometryEstimate { residual, sigma_state, covariance_state });
        let thermal = self.filter.thermal_estimate().map(|(residual, sigma_state, covariance_state, cross_covariance_state)| ThermalEstimate {
            residual,
            sigma_state,
            covariance_state,
            cross_covariance_state,
        });
        let adequacy = self.adequacy.finish(&self.running_parameters().0, &covariance_state);
        PassEstimate {
            residual,
            sigma_state,
            covariance_state,
            samples: self.samples,
            measurements: self.measurements,
            worst_mean_nis: self.nis.worst_mean,
            geometry,
            thermal,
            temperature: self.temperature.span(),
            adequacy,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::layout::NAV_STATE_COUNT;

    fn settings() -> EstimatorSettings {
        let config = crate::config::Config::from_file(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/short.toml")).unwrap();
        config.estimator_settings()
    }

    /// Samples taken while the navigator still aligns carry no information: the pass ends
    /// with no residual and the prior sigma.
    #[test]
    fn aligning_samples_leave_the_prior() {
        let settings = settings();
        let mut estimator = Estimator::new(settings);
        for seq in 0..500 {
            estimator.process(&NavSample { seq, time_s: (seq + 1) as f64 * 0.01, dt_s: 0.01, ..NavSample::default() }).unwrap();
        }
        let estimate = estimator.finish();
        assert_eq!((estimate.samples, estimate.measurements), (0, 0));
        assert_eq!(estimate.residual.to_state(), [0.0; ERROR_STATE_COUNT]);
        let prior = settings.tuning.initial_covariance();
        let prior_sigma: [f64; ERROR_STATE_COUNT] = std::array::from_fn(|i| prior[(NAV_STATE_COUNT + i, NAV_STATE_COUNT + i)].sqrt());
        assert_eq!(estimate.sigma_state, prior_sigma);
    }

    /// A velocity error far beyond what the filter predicts is a divergence naming the
    /// pass and the time, not a silently absorbed measurement.
    #[test]
    fn a_velocity_jump_is_reported_as_a_divergence() {
        let settings = settings();
        let mut estimator = Estimator::new(settings).for_pass(2);
        let earth = settings.earth;
        let dt = 0.01;
        let mut error = None;
        for seq in 0..20_000u64 {
            let v_e = if seq > 1000 { 50.0 } else { 0.0 };
            let nav = NavSample {
                seq,
                time_s: (seq + 1) as f64 * dt,
                dt_s: dt,
                navigating: 1,
                q_bn: [1.0, 0.0, 0.0, 0.0],
                v_n_m_per_s: [v_e, 0.0, 0.0],
                dtheta_rad: (earth.w_ie_n * dt).into(),
                dvel_m_per_s: [0.0, 0.0, earth.gravity_m_per_s2 * dt],
                ..NavSample::default()
            };
            if let Err(e) = estimator.process(&nav) {
                error = Some(e);
                break;
            }
        }
        let error = error.expect("the jump is a divergence");
        assert_eq!(error.pass, 2);
        assert!(error.time_s > 10.0, "{error}");
    }
}
