//! The calibration loop (the paper's Steps 1-7; docs/src/design.md, "Passes and the fold").
//!
//! A pass runs the same raw data through compensator -> navigator -> estimator; at its
//! end the estimated residual is folded into the accumulated parameter set, which the
//! next pass's compensator applies, with navigation re-aligned. Within a pass the data
//! flow is feed-forward, so any host (in-process, threads, processes) gives the same bits.
//!
//! **The prior stays anchored** (an iterated filter): the total error `p` has the prior
//! `N(0, P_0)` in every pass. The fold is affine in the residual `r`,
//! `p = fold(A, r) = A + J r`, so pass `k` (compensated with the accumulated `A`) starts
//! its parameter states at the residual that means zero total error, `r_0 = -J^-1 A`,
//! with covariance `J^-1 P_0 J^-T`; its posterior `P_r` maps back as `J P_r J^T`. Restarting
//! each pass at `N(0, P_0)` on the residual instead lets the prior count once per pass, so
//! weakly observable parameters drift towards the no-prior solution while their sigma
//! still holds the prior (measured: NEES 6,567 on a z-only scheme after 3 passes).
//!
//! **Passes until converged** ([`Passes::Auto`]): after each pass, every parameter's
//! change of the accumulated estimate is compared with its 1-sigma; below
//! [`CONVERGED_FRACTION_OF_SIGMA`] for all 24 the calibration is done; a run that has
//! not converged after [`AUTO_MAX_PASSES`] passes stops with
//! [`CalibrationError::NotConverged`] naming what still moves.
//!
//! This module holds the state across passes and the per-sample steps (the closed-loop step,
//! the fold at a pass end); the loop over the samples is the pipeline's protocol, the one
//! implementation every host runs (`sinscal_pipeline::host::in_process::calibrate` in one
//! thread):
//!
//! ```no_run
//! use sinscal::calibration::Calibration;
//! use sinscal::config::Config;
//! let config = Config::from_file(std::path::Path::new("config/static.toml")).unwrap();
//! let raw: Vec<_> = config.simulator().unwrap().collect();
//! let calibration = sinscal_pipeline::host::in_process::calibrate(&raw, Calibration::from_config(&config).unwrap()).unwrap();
//! println!("{:?}", calibration.estimate());
//! ```

pub mod allan;
pub mod feedback;
pub mod figures;
pub mod frame_hints;
pub mod grade;
pub mod history;
pub mod multipose;
pub mod noise;
pub mod passes;
pub mod plan;
pub mod poses;
pub mod precalibration;
pub mod window;

use nalgebra::SVector;

use crate::calibration::plan::{observability_ratios, prior_parameter_sigma};
use crate::filter::{ExtendedParameterCovariance, ParameterCovariance};
use crate::model::covariance::ResultCovariance;
use crate::model::errors::{ParameterSet, SensorErrors, PARAMETER_NAMES};
use crate::model::geometry::{ImuGeometry, GEOMETRY_STATE_NAMES};
use crate::model::layout::GEOMETRY_STATE_COUNT;
use crate::model::layout::NAV_STATE_COUNT;
use crate::model::layout::THERMAL_STATE_COUNT;
use crate::model::layout::{ERROR_STATE_COUNT, PINNED_ACCEL_MATRIX_ENTRIES};
use crate::model::thermal::{ThermalGroups, ThermalModel, ThermalTerm, ThermalTerms, THERMAL_STATE_NAMES};
use crate::stages::compensator::Compensator;
use crate::stages::estimator::{Estimator, EstimatorError, EstimatorSettings, FilterModel, GeometryEstimate, PassEstimate, ThermalEstimate};
use crate::stages::navigator::{Navigator, NavigatorSettings};
use feedback::{Feedback, FeedbackStep};
use passes::{change_in_sigmas, describe_moving, moving_parameters, Passes, AUTO_MAX_PASSES, CONVERGED_FRACTION_OF_SIGMA};
use precalibration::{GyroBiasPrecalibration, PrecalibrationError, PrecalibrationEstimate, PrecalibrationPlan};

/// Why a calibration stopped.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Diverged(#[from] EstimatorError),
    /// The fold of a pass's residual into the accumulated set left a NaN or infinity.
    #[error("the filter diverged in pass {pass_number}: the accumulated estimate of {parameter} is {value} after the fold", pass_number = pass + 1)]
    NotFinite { pass: u32, parameter: &'static str, value: f64 },
    /// The gyro-bias prior is too large for the small-angle error model: refused before any
    /// pass, since pass 1 would diverge.
    #[error("[filter.initial_sigma] gyro_bias_deg_per_h = {sigma_deg_per_h}: a gyro bias of that size turns the first alignment's heading by up to \
atan(bias / (Earth rate cos latitude)) = {heading_deg:.0} deg (limit {MAX_ALIGNMENT_HEADING_ERROR_DEG} deg), far past the small-angle error model of the 33-state filter, \
so pass 1 would diverge (measured: 2 deg/h converges in 6 passes, 4.5 deg/h diverges in pass 1); what would work: the coarse gyro-bias pre-calibration \
from the dwells ([calibration] gyro_bias_precalibration = \"auto\" or \"on\"; it is off here), an external heading reference for the alignment, or \
gyro_bias_deg_per_h at most {max_deg_per_h:.1} deg/h at this latitude")]
    BeyondSmallAngle { sigma_deg_per_h: f64, heading_deg: f64, max_deg_per_h: f64 },
    /// Even after the gyro-bias pre-calibration the predicted residual bias is too large.
    #[error("[filter.initial_sigma] gyro_bias_deg_per_h = {sigma_deg_per_h}: the gyro-bias pre-calibration from the scheme's dwells would leave a residual bias of {residual_deg_per_h:.2} deg/h (1-sigma, \
from the angle random walk over the dwells and the scale-factor and misalignment prior times the Earth rate), which still turns the first alignment's heading by {heading_deg:.0} deg \
(limit {MAX_ALIGNMENT_HEADING_ERROR_DEG} deg, at most {max_deg_per_h:.1} deg/h at this latitude); what would work: longer or more dwells (the residual falls as 1/sqrt(dwell time)), \
a tighter scale-factor and misalignment prior, or an external heading reference for the alignment")]
    BeyondPrecalibration { sigma_deg_per_h: f64, residual_deg_per_h: f64, heading_deg: f64, max_deg_per_h: f64 },
    #[error(transparent)]
    Precalibration(#[from] PrecalibrationError),
    /// `--passes auto` reached [`AUTO_MAX_PASSES`] with parameters still moving.
    #[error("the calibration did not converge in {passes} passes (--passes auto): {moving} still moved by more than {percent} % of its 1-sigma in the last pass; \
likely cause: sensor errors far beyond [filter.initial_sigma] or the small-angle error model (a MEMS-grade IMU: shorter dwells or a coarse pre-calibration), \
or a scheme that leaves them unobservable (`sinscal plan --scheme FILE`)", moving = describe_moving(moving), percent = CONVERGED_FRACTION_OF_SIGMA * 100.0)]
    NotConverged { passes: u32, moving: Vec<(&'static str, f64)> },
}

/// Largest heading error, deg, a one-sigma gyro bias of the prior may give the first
/// alignment (gyrocompassing reads the heading from the Earth rate, so a bias `b` turns it by
/// `atan(b / (W cos L))`): beyond it the filter's small-angle model does not hold in pass 1.
/// Measured on the paper's swing scheme with the tactical grade's other errors: biases of
/// 2 deg/h (9 deg) converge, 4.5 deg/h (20 deg) diverge.
pub const MAX_ALIGNMENT_HEADING_ERROR_DEG: f64 = 15.0;

/// Offset of dKa in the 27 states ([`SensorErrors::to_state`]), for its pinned entries.
const DKA_STATE_OFFSET: usize = 15;

/// The fold's Jacobian at the accumulated set `accumulated`: `fold(A, r) = A + J r` holds
/// exactly (every term of the fold is linear in the residual), so column `j` is
/// `fold(A, e_j) - A`. The pinned states are kept apart with unit columns and rows, which
/// makes `J` invertible and leaves their zero prior untouched.
pub fn fold_jacobian(accumulated: &SensorErrors) -> ParameterCovariance {
    let base = SVector::<f64, ERROR_STATE_COUNT>::from(accumulated.fold(&SensorErrors::zero()).to_state());
    let mut jacobian = ParameterCovariance::zeros();
    for state in 0..ERROR_STATE_COUNT {
        let mut unit = [0.0; ERROR_STATE_COUNT];
        unit[state] = 1.0;
        jacobian.set_column(state, &(SVector::<f64, ERROR_STATE_COUNT>::from(accumulated.fold(&SensorErrors::from_state(&unit)).to_state()) - base));
    }
    for pinned in PINNED_ACCEL_MATRIX_ENTRIES.map(|entry| DKA_STATE_OFFSET + entry) {
        jacobian.row_mut(pinned).fill(0.0);
        jacobian.column_mut(pinned).fill(0.0);
        jacobian[(pinned, pinned)] = 1.0;
    }
    jacobian
}

/// `(m + m^T) / 2`: a covariance after a congruence, symmetric again to the last bit.
fn symmetric<const N: usize>(m: nalgebra::SMatrix<f64, N, N>) -> nalgebra::SMatrix<f64, N, N> {
    0.5 * (m + m.transpose())
}

/// The state of a calibration across passes.
#[derive(Clone, Debug)]
pub struct Calibration {
    navigator: NavigatorSettings,
    estimator: EstimatorSettings,
    passes: Passes,
    accumulated: SensorErrors,
    /// The extended model's accumulated geometry (zero with the paper model).
    accumulated_geometry: ImuGeometry,
    /// The accumulated thermal states (change per C of the biases and scale factors, SI;
    /// zero without a temperature), about [`EstimatorSettings::thermal`]'s reference.
    accumulated_thermal: [f64; THERMAL_STATE_COUNT],
    history: Vec<ParameterSet>,
    /// The last pass's estimate with its covariance mapped through the fold: the
    /// covariance of the accumulated estimate (the total error), SI states.
    last_pass: Option<PassEstimate>,
    /// Per pass, each parameter's change in that pass over its 1-sigma after it.
    changes: Vec<[f64; 24]>,
    /// `--passes auto` found the estimate converged.
    converged: bool,
    /// What the first pass feeds back, and when (data times, s: the dwell ends).
    feedback: Feedback,
    feedback_times_s: Vec<f64>,
    /// The gyro-bias pre-calibration to run before the first pass (`None`: none).
    precalibration_plan: Option<PrecalibrationPlan>,
    /// Its result, once run (folded into `accumulated`, not a filter pass: not in `history`).
    precalibration: Option<PrecalibrationEstimate>,
}

impl Calibration {
    /// A calibration that starts from a perfect-IMU parameter set.
    pub fn new(navigator: NavigatorSettings, estimator: EstimatorSettings, passes: Passes) -> Self {
        Calibration {
            navigator,
            estimator,
            passes,
            accumulated: SensorErrors::zero(),
            accumulated_geometry: ImuGeometry::default(),
            accumulated_thermal: [0.0; THERMAL_STATE_COUNT],
            history: Vec::new(),
            last_pass: None,
            changes: Vec::new(),
            converged: false,
            feedback: Feedback::None,
            feedback_times_s: Vec::new(),
            precalibration_plan: None,
            precalibration: None,
        }
    }

    /// The same calibration, running the gyro-bias pre-calibration `plan` before its first pass.
    pub fn with_precalibration(self, plan: PrecalibrationPlan) -> Self {
        Calibration { precalibration_plan: Some(plan), ..self }
    }

    /// True while the gyro-bias pre-calibration ("pass 0") is still to run.
    pub fn needs_precalibration(&self) -> bool {
        self.precalibration_plan.is_some() && self.precalibration.is_none() && self.history.is_empty()
    }

    /// The per-sample pre-calibration of pass 0 (fed the navigation samples), if it is to run.
    pub fn precalibrator(&self) -> Option<GyroBiasPrecalibration> {
        self.precalibration_plan.clone().filter(|_| self.needs_precalibration()).map(GyroBiasPrecalibration::new)
    }

    /// The pre-calibration's result, once run.
    pub fn precalibration(&self) -> Option<&PrecalibrationEstimate> {
        self.precalibration.as_ref()
    }

    /// Seeds the first pass's compensator with the pre-calibration's gyro biases (the filter's
    /// prior stays the original one, anchored: [`Self::estimator`] maps it through the fold).
    pub fn end_precalibration(&mut self, estimate: PrecalibrationEstimate) {
        self.accumulated.gyro_bias_rad_per_s = estimate.gyro_bias_rad_per_s;
        self.precalibration = Some(estimate);
    }

    /// The same calibration, feeding back `feedback` in its first pass at the data times
    /// `times_s` (each before the first sample that starts at or after it; the estimator
    /// ends its propagation block there).
    pub fn with_feedback(self, feedback: Feedback, times_s: Vec<f64>) -> Self {
        Calibration { feedback, feedback_times_s: times_s, ..self }
    }

    /// What the first pass feeds back.
    pub fn feedback(&self) -> Feedback {
        self.feedback
    }

    /// Passes configured.
    pub fn passes(&self) -> Passes {
        self.passes
    }

    /// Passes finished so far.
    pub fn passes_done(&self) -> usize {
        self.history.len()
    }

    /// True once every configured pass has run, or (auto) the estimate has converged.
    pub fn is_done(&self) -> bool {
        match self.passes {
            Passes::Fixed(passes) => self.history.len() as u32 >= passes,
            Passes::Auto => self.converged,
        }
    }

    /// The compensator of the next pass.
    pub fn compensator(&self) -> Compensator {
        let compensator = Compensator::new(self.accumulated).with_geometry(self.accumulated_geometry);
        match self.estimator.thermal {
            Some(t) => compensator.with_linear_thermal(t.reference_c, &self.accumulated_thermal),
            None => compensator,
        }
    }

    /// The accumulated thermal states (SI per C, the thermal block's order; zero without a temperature).
    pub fn accumulated_thermal(&self) -> &[f64; THERMAL_STATE_COUNT] {
        &self.accumulated_thermal
    }

    /// A calibration resumed with these accumulated thermal states (a pipeline stage that received them).
    pub fn set_accumulated_thermal(&mut self, thermal: [f64; THERMAL_STATE_COUNT]) {
        self.accumulated_thermal = thermal;
    }

    /// The reference temperature of the thermal states, deg C (`None` without a temperature).
    pub fn thermal_reference_c(&self) -> Option<f64> {
        self.estimator.thermal.map(|t| t.reference_c)
    }

    /// The temperature of the data the last pass used (`None` when they have none).
    pub fn temperature(&self) -> Option<crate::model::thermal::TemperatureSpan> {
        self.last_pass?.temperature
    }

    /// `sigma_posterior / sigma_prior` of the twelve thermal states in the last pass.
    pub fn thermal_observability(&self) -> Option<[f64; THERMAL_STATE_COUNT]> {
        let (Some(tuning), Some(t)) = (self.estimator.thermal, self.last_pass?.thermal) else { return None };
        let prior = tuning.sigma();
        Some(std::array::from_fn(|i| t.sigma_state[i] / prior[i]))
    }

    /// The accumulated thermal estimate with the 1-sigma and covariance of the last pass (SI per C).
    pub fn thermal(&self) -> Option<([f64; THERMAL_STATE_COUNT], ThermalEstimate)> {
        Some((self.accumulated_thermal, self.last_pass?.thermal?))
    }

    /// The navigator's settings (a host's navigator stage is made from them).
    pub fn navigator_settings(&self) -> NavigatorSettings {
        self.navigator
    }

    /// A fresh navigator for the next pass.
    pub fn navigator(&self) -> Navigator {
        Navigator::new(self.navigator)
    }

    /// A fresh estimator for the next pass, its parameter states starting from the
    /// original prior carried through the fold (`r_0 = -J^-1 A`, `J^-1 P_0 J^-T`).
    pub fn estimator(&self) -> Estimator {
        let estimator = Estimator::new(self.estimator).for_pass(self.history.len() as u32).with_applied_geometry(self.accumulated_geometry);
        // The thermal states' prior anchored as the 27's: their fold's Jacobian is I.
        let estimator = estimator.with_thermal_prior_mean(&self.accumulated_thermal.map(|k| -k));
        if self.history.is_empty() && self.precalibration.is_none() {
            return estimator; // A = 0, J = I: the prior as it is
        }
        let Some(inverse) = fold_jacobian(&self.accumulated).try_inverse() else { return estimator };
        let prior = self.estimator.tuning.initial_covariance().fixed_view::<ERROR_STATE_COUNT, ERROR_STATE_COUNT>(NAV_STATE_COUNT, NAV_STATE_COUNT).into_owned();
        let prior = inverse * prior * inverse.transpose();
        let mean = -(inverse * SVector::<f64, ERROR_STATE_COUNT>::from(self.accumulated.to_state()));
        estimator.with_parameter_prior(&mean.into(), &(0.5 * (prior + prior.transpose())))
    }

    /// The accumulated geometry (the compensator's and the estimator's, SI; zero with the paper model).
    pub fn accumulated_geometry(&self) -> &ImuGeometry {
        &self.accumulated_geometry
    }

    /// A calibration resumed with this accumulated geometry (a pipeline stage that received it).
    pub fn set_accumulated_geometry(&mut self, geometry: ImuGeometry) {
        self.accumulated_geometry = geometry;
    }

    /// True when the filter carries the extended model.
    pub fn is_extended(&self) -> bool {
        matches!(self.estimator.model, FilterModel::Extended(_))
    }

    /// The accumulated geometry estimate, and its 1-sigma from the last pass (extended model only).
    pub fn geometry(&self) -> Option<(ImuGeometry, ImuGeometry)> {
        let last = self.last_pass?.geometry?;
        Some((self.accumulated_geometry, ImuGeometry::from_state(&last.sigma_state)))
    }

    /// The accumulated parameter set (the compensator's, SI).
    pub fn accumulated(&self) -> &SensorErrors {
        &self.accumulated
    }

    /// Fold a finished pass into the accumulated parameter set; an error (and nothing
    /// kept) if the result, or its 1-sigma, is not finite.
    ///
    /// With [`Passes::Auto`], the pass that leaves every parameter's change below
    /// [`CONVERGED_FRACTION_OF_SIGMA`] of its sigma ends the calibration; the
    /// [`AUTO_MAX_PASSES`]-th that does not is a [`CalibrationError::NotConverged`].
    pub fn end_pass(&mut self, estimate: PassEstimate) -> Result<(), CalibrationError> {
        let pass = self.history.len() as u32;
        let jacobian = fold_jacobian(&self.accumulated);
        let accumulated = self.accumulated.fold(&estimate.residual);
        let geometry = estimate.geometry.map_or(self.accumulated_geometry, |g| self.accumulated_geometry.fold(&g.residual));
        let covariance = symmetric(jacobian * estimate.covariance_state * jacobian.transpose());
        let sigma_state: [f64; ERROR_STATE_COUNT] = covariance.diagonal().map(|v| v.max(0.0).sqrt()).into();
        let sigma = SensorErrors::from_state(&sigma_state).to_parameters().to_array();
        let geometry_sigma = estimate.geometry.map_or([0.0; GEOMETRY_STATE_COUNT], |g| g.sigma_state);
        let values = accumulated
            .to_parameters()
            .to_array()
            .into_iter()
            .zip(PARAMETER_NAMES.map(|(name, _)| name))
            .chain(sigma.into_iter().zip(PARAMETER_NAMES.map(|(name, _)| name)));
        let values = values.chain(geometry.to_state().into_iter().chain(geometry_sigma).zip(GEOMETRY_STATE_NAMES.into_iter().chain(GEOMETRY_STATE_NAMES)));
        // The thermal states add, as the geometry does: their fold's Jacobian is I to first order.
        let mut thermal = self.accumulated_thermal;
        if let Some(t) = &estimate.thermal {
            for (k, r) in thermal.iter_mut().zip(t.residual) {
                *k += r;
            }
        }
        let thermal_sigma = estimate.thermal.map_or([0.0; THERMAL_STATE_COUNT], |t| t.sigma_state);
        let values = values.chain(thermal.into_iter().chain(thermal_sigma).zip(THERMAL_STATE_NAMES.into_iter().chain(THERMAL_STATE_NAMES)));
        if let Some((value, name)) = values.into_iter().find(|(v, _)| !v.is_finite()) {
            return Err(CalibrationError::NotFinite { pass, parameter: name, value });
        }
        let before = self.accumulated.to_parameters();
        self.accumulated = accumulated;
        self.accumulated_geometry = geometry;
        self.accumulated_thermal = thermal;
        self.history.push(self.estimate_with(estimate.geometry.is_some()));
        // The extended covariance through the fold: the geometry adds (its Jacobian is I).
        let mut extended_jacobian = ExtendedParameterCovariance::identity();
        extended_jacobian.fixed_view_mut::<ERROR_STATE_COUNT, ERROR_STATE_COUNT>(0, 0).copy_from(&jacobian);
        self.last_pass = Some(PassEstimate {
            sigma_state,
            covariance_state: covariance,
            geometry: estimate
                .geometry
                .map(|g| GeometryEstimate { covariance_state: symmetric(extended_jacobian * g.covariance_state * extended_jacobian.transpose()), ..g }),
            thermal: estimate.thermal.map(|t| ThermalEstimate { cross_covariance_state: extended_jacobian * t.cross_covariance_state, ..t }),
            ..estimate
        });
        let change = change_in_sigmas(&before, &self.accumulated.to_parameters(), &ParameterSet::from_array(&sigma));
        self.changes.push(change);
        if self.passes == Passes::Auto {
            let moving = moving_parameters(&change);
            self.converged = moving.is_empty();
            if !self.converged && pass + 1 >= AUTO_MAX_PASSES {
                return Err(CalibrationError::NotConverged { passes: pass + 1, moving });
            }
        }
        Ok(())
    }

    /// Per pass, each parameter's change in that pass over its 1-sigma after it
    /// ([`PARAMETER_NAMES`] order).
    pub fn changes_in_sigmas(&self) -> &[[f64; 24]] {
        &self.changes
    }

    /// 1-sigma of the 27 states of the accumulated estimate after the last pass (mapped
    /// through the fold), SI (the parameter update's `sigma`).
    pub fn last_sigma_state(&self) -> Option<[f64; crate::model::layout::ERROR_STATE_COUNT]> {
        Some(self.last_pass?.sigma_state)
    }

    /// The accumulated estimate in report units.
    pub fn estimate(&self) -> ParameterSet {
        self.estimate_with(self.last_pass.is_some_and(|p| p.geometry.is_some()))
    }

    fn estimate_with(&self, geometry: bool) -> ParameterSet {
        let mut set = self.accumulated.to_parameters();
        if geometry {
            set = set.with_geometry(&self.accumulated_geometry);
        }
        if let Some(reference_c) = self.thermal_reference_c() {
            set.thermal = Some(ThermalModel::linear(reference_c, &self.accumulated_thermal).to_terms(ThermalGroups::FILTER));
        }
        set
    }

    /// 1-sigma of the estimate from the last pass's filter, report units.
    pub fn sigma(&self) -> Option<ParameterSet> {
        let last = self.last_pass?;
        let sigma = SensorErrors::from_state(&last.sigma_state).to_parameters();
        let sigma = ParameterSet::from_array(&sigma.to_array().map(f64::abs));
        let mut sigma = match last.geometry {
            Some(g) => sigma.with_geometry(&ImuGeometry::from_state(&g.sigma_state)),
            None => sigma,
        };
        if let Some(t) = last.thermal {
            sigma.thermal = Some(ThermalTerms { per_c: Some(ThermalTerm::of_filter_states(&t.sigma_state)), ..ThermalTerms::default() });
        }
        Some(sigma)
    }

    /// Covariance of the estimate from the last pass's filter (mapped through the fold),
    /// result units, in [`PARAMETER_NAMES`](crate::model::errors::PARAMETER_NAMES) order.
    pub fn covariance(&self) -> Option<ResultCovariance> {
        let last = self.last_pass?;
        let covariance = match last.geometry {
            Some(g) => ResultCovariance::from_extended_state(&g.covariance_state),
            None => ResultCovariance::from_state(&last.covariance_state),
        };
        Some(match last.thermal {
            Some(t) => covariance.with_thermal(&t.cross_covariance_state, &t.covariance_state),
            None => covariance,
        })
    }

    /// `sigma_posterior / sigma_prior` of the 24 parameters in the last pass (see [`crate::calibration::plan`]).
    pub fn observability(&self) -> Option<[f64; 24]> {
        Some(observability_ratios(&self.last_pass?.sigma_state, &prior_parameter_sigma(&self.estimator.tuning)))
    }

    /// `sigma_posterior / sigma_prior` of the ten geometry states in the last pass (extended model).
    pub fn geometry_observability(&self) -> Option<[f64; GEOMETRY_STATE_COUNT]> {
        let (FilterModel::Extended(extension), Some(g)) = (self.estimator.model, self.last_pass?.geometry) else { return None };
        let prior = self.estimator.tuning.extended_initial_covariance(&extension).diagonal();
        Some(std::array::from_fn(|i| g.sigma_state[i] / prior[crate::model::layout::NAV_STATE_COUNT + crate::model::layout::EXTENSION + i].sqrt()))
    }

    /// The adequacy checks of the last pass ([`crate::stages::adequacy`]).
    pub fn adequacy(&self) -> Option<crate::stages::adequacy::AdequacyReport> {
        Some(self.last_pass?.adequacy)
    }

    /// The estimate after each pass.
    pub fn history(&self) -> &[ParameterSet] {
        &self.history
    }

    /// True when this pass feeds back: the first, with a feedback configured. Later passes
    /// linearise about the previous pass's estimate while their prior stays anchored at the
    /// original one, so their running estimate starts at "no error" for whatever the data
    /// so far has not seen: folding it in would undo the previous passes' compensation.
    pub fn closes_loop(&self) -> bool {
        self.history.is_empty() && self.feedback != Feedback::None && !self.feedback_times_s.is_empty()
    }

    /// One closed-loop step inside a pass, at a block boundary ([`Estimator::end_block`]): the compensator's set `A`
    /// becomes `A' = fold(A, r^)` (`r^` the running estimate), the estimator's parameter
    /// states move to the new coordinates `r' = J(A')^-1 J(A) (r - r^)` (exact: the fold is
    /// affine in the residual), and with [`Feedback::Navigation`] the navigator removes the
    /// estimated attitude and velocity errors.
    pub fn close_loop(&self, compensator: &mut Compensator, navigator: &mut Navigator, estimator: &mut Estimator) {
        let Some(step) = self.feedback_step(compensator.errors(), estimator) else { return };
        if let Some((phi, dv)) = step.navigation {
            navigator.correct(&phi, &dv);
        }
        compensator.set_errors(step.errors);
    }

    /// The estimator's half of [`Self::close_loop`] against the applied set `applied`: what
    /// the compensator applies next and what the navigator removes (`None`: the fold has
    /// no inverse, nothing changes). A pipeline carries its result to the other stages.
    pub fn feedback_step(&self, applied: &SensorErrors, estimator: &mut Estimator) -> Option<FeedbackStep> {
        let next = applied.fold(&SensorErrors::from_state(&estimator.running_parameters().0));
        let inverse = fold_jacobian(&next).try_inverse()?;
        let transform = inverse * fold_jacobian(applied);
        let navigation = estimator.feed_back(&transform, self.feedback == Feedback::Navigation);
        Some(FeedbackStep { errors: next, navigation })
    }

    /// The data times at which this pass feeds back ([`Self::closes_loop`]; else none).
    pub fn feedback_due_s(&self) -> &[f64] {
        if self.closes_loop() {
            &self.feedback_times_s
        } else {
            &[]
        }
    }

    /// A pass's estimate, made against the set `applied` the compensator ended the pass
    /// with, as a residual of the set the pass started with (what [`Self::end_pass`] folds):
    /// `r_0 = J(A_0)^-1 (fold(A_f, r_f) - A_0)`, covariance through `J(A_0)^-1 J(A_f)`.
    /// Unchanged when the pass did not feed back.
    pub fn relative_to_pass_start(&self, applied: &SensorErrors, estimate: PassEstimate) -> PassEstimate {
        if applied == &self.accumulated {
            return estimate;
        }
        let Some(inverse) = fold_jacobian(&self.accumulated).try_inverse() else { return estimate };
        let state = |e: &SensorErrors| SVector::<f64, ERROR_STATE_COUNT>::from(e.to_state());
        let residual = inverse * (state(&applied.fold(&estimate.residual)) - state(&self.accumulated));
        let map = inverse * fold_jacobian(applied);
        let covariance_state = symmetric(map * estimate.covariance_state * map.transpose());
        let mut extended_map = ExtendedParameterCovariance::identity();
        extended_map.fixed_view_mut::<ERROR_STATE_COUNT, ERROR_STATE_COUNT>(0, 0).copy_from(&map);
        let geometry = estimate.geometry.map(|g| GeometryEstimate { covariance_state: symmetric(extended_map * g.covariance_state * extended_map.transpose()), ..g });
        let thermal = estimate.thermal.map(|t| ThermalEstimate { cross_covariance_state: extended_map * t.cross_covariance_state, ..t });
        PassEstimate {
            residual: SensorErrors::from_state(&residual.into()),
            sigma_state: covariance_state.diagonal().map(|v| v.max(0.0).sqrt()).into(),
            covariance_state,
            geometry,
            thermal,
            ..estimate
        }
    }
}
