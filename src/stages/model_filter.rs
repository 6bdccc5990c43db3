//! The filter of either model, chosen once per estimator (`Estimator::new`): the paper's 33
//! states or the extended model's 43, each with or without the thermal states and the
//! Gauss-Markov bias states, behind one trait object. Every method is the same generic code for each state count, monomorphised,
//! so the arithmetic and its order are the concrete filter's: the dispatch changes no bit.

use nalgebra::{Matrix3, Vector3};

use crate::filter::update::OffCentreRows;
use crate::filter::{BodyMotion, CalibrationFilter, ExtendedParameterCovariance, FilterError, ParameterCovariance, ThermalCovariance, ThermalCrossCovariance};
use crate::model::errors::SensorErrors;
use crate::model::geometry::ImuGeometry;
use crate::model::layout::ERROR_STATE_COUNT;
use crate::model::layout::{self, GEOMETRY_STATE_COUNT};
use crate::model::layout::{EXTENDED_PARAMETER_COUNT, EXTENSION, NAV_STATE_COUNT, THERMAL_STATE_COUNT};
use crate::stages::divergence::{check_filter, Divergence};

/// What the estimator asks of its filter, whichever model it carries.
pub(crate) trait ModelFilter: std::fmt::Debug {
    /// A copy in a box (an estimator is cloned whole).
    fn clone_box(&self) -> Box<dyn ModelFilter>;
    /// True when the filter carries the extended model's geometry.
    fn has_geometry(&self) -> bool;
    /// 1-sigma of every state.
    fn sigma(&self) -> Vec<f64>;
    /// The 27 paper parameter states start from `mean` with `covariance` (SI).
    fn set_parameter_prior(&mut self, mean: &[f64; ERROR_STATE_COUNT], covariance: &ParameterCovariance);
    /// The thermal states (if any) start from `mean` (SI per C), their covariance kept.
    fn set_thermal_prior_mean(&mut self, mean: &[f64; THERMAL_STATE_COUNT]);
    /// Adds a sample, with the body's motion (extended model) and its temperature offset
    /// `T - T_ref` (thermal states), to the block ([`CalibrationFilter::accumulate_moving`]).
    fn accumulate_moving(&mut self, c_bn_mid: &Matrix3<f64>, w_ib_b: &Vector3<f64>, f_b: &Vector3<f64>, motion: Option<&BodyMotion>, temperature_offset_c: f64, dt: f64);
    /// Propagates over the block.
    fn propagate(&mut self);
    /// The velocity update (`H = [0 I 0]`): the innovation, and the NIS or why it failed.
    fn update_velocity(&mut self, v_n: &Vector3<f64>) -> (Vector3<f64>, Result<f64, FilterError>);
    /// The velocity update with the rotation-centre offset's rows, linearised about the running
    /// estimate of the offset: `z` the measured velocity, `offset_velocity_n` the applied
    /// offset's velocity, `h_centre` its rows.
    fn update_off_centre(&mut self, z: &Vector3<f64>, offset_velocity_n: &Vector3<f64>, h_centre: &Matrix3<f64>) -> (Vector3<f64>, Result<f64, FilterError>);
    /// The last update's whitened innovation.
    fn whitened_innovation(&self) -> Vector3<f64>;
    /// The closed-loop change of coordinates of the 27 parameter states (see
    /// [`crate::stages::estimator::Estimator::feed_back`]); with `navigation`, the navigation errors
    /// `phi`, `dv`, their states zeroed.
    fn change_coordinates(&mut self, transform: &ParameterCovariance, navigation: bool) -> Option<(Vector3<f64>, Vector3<f64>)>;
    /// The divergence checks against the initial 1-sigma of every state.
    fn check(&self, initial_sigma: &[f64]) -> Result<(), Divergence>;
    /// The running estimate and 1-sigma of the 27 paper parameter states (SI).
    fn running_parameters(&self) -> ([f64; ERROR_STATE_COUNT], [f64; ERROR_STATE_COUNT]);
    /// The running covariance of the 27 paper parameter states (SI).
    fn running_covariance(&self) -> ParameterCovariance;
    /// The paper's part of the estimate: residual, 1-sigma and covariance of the 27.
    fn paper_estimate(&self) -> (SensorErrors, [f64; ERROR_STATE_COUNT], ParameterCovariance);
    /// The geometry part (extended model): residual, 1-sigma of the ten, covariance of all 37.
    fn geometry_estimate(&self) -> Option<(ImuGeometry, [f64; GEOMETRY_STATE_COUNT], ExtendedParameterCovariance)>;
    /// The thermal part (with a temperature): residual, 1-sigma and covariance of the twelve,
    /// and the covariance of the parameter states before them (27, or 37 with the geometry;
    /// the rows past them zero) with them.
    fn thermal_estimate(&self) -> Option<([f64; THERMAL_STATE_COUNT], [f64; THERMAL_STATE_COUNT], ThermalCovariance, ThermalCrossCovariance)>;
}

impl Clone for Box<dyn ModelFilter> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// The first 27 of a parameter vector.
fn paper_part<const P: usize>(v: &[f64; P]) -> [f64; ERROR_STATE_COUNT] {
    std::array::from_fn(|i| v[i])
}

impl<const N: usize, const P: usize> ModelFilter for CalibrationFilter<N, P> {
    fn clone_box(&self) -> Box<dyn ModelFilter> {
        Box::new(self.clone())
    }

    fn has_geometry(&self) -> bool {
        layout::has_geometry(P)
    }

    fn sigma(&self) -> Vec<f64> {
        CalibrationFilter::sigma(self).iter().copied().collect()
    }

    fn set_parameter_prior(&mut self, mean: &[f64; ERROR_STATE_COUNT], covariance: &ParameterCovariance) {
        self.x.fixed_rows_mut::<ERROR_STATE_COUNT>(NAV_STATE_COUNT).copy_from_slice(mean);
        self.p.fixed_view_mut::<ERROR_STATE_COUNT, ERROR_STATE_COUNT>(NAV_STATE_COUNT, NAV_STATE_COUNT).copy_from(covariance);
    }

    fn set_thermal_prior_mean(&mut self, mean: &[f64; THERMAL_STATE_COUNT]) {
        if layout::has_thermal(P) {
            self.x.fixed_rows_mut::<THERMAL_STATE_COUNT>(NAV_STATE_COUNT + layout::thermal(P)).copy_from_slice(mean);
        }
    }

    fn accumulate_moving(&mut self, c_bn_mid: &Matrix3<f64>, w_ib_b: &Vector3<f64>, f_b: &Vector3<f64>, motion: Option<&BodyMotion>, temperature_offset_c: f64, dt: f64) {
        CalibrationFilter::accumulate_moving(self, c_bn_mid, w_ib_b, f_b, motion, temperature_offset_c, dt)
    }

    fn propagate(&mut self) {
        CalibrationFilter::propagate(self)
    }

    fn update_velocity(&mut self, v_n: &Vector3<f64>) -> (Vector3<f64>, Result<f64, FilterError>) {
        let innovation = v_n - self.x.fixed_rows::<3>(layout::DV).into_owned();
        (innovation, self.update(v_n))
    }

    fn update_off_centre(&mut self, z: &Vector3<f64>, offset_velocity_n: &Vector3<f64>, h_centre: &Matrix3<f64>) -> (Vector3<f64>, Result<f64, FilterError>) {
        let centre = self.x.fixed_rows::<3>(layout::NAV_STATE_COUNT + layout::CENTRE).into_owned();
        let rows = OffCentreRows { attitude: -crate::maths::attitude::skew(&(offset_velocity_n + h_centre * centre)), centre: *h_centre };
        let innovation = z - self.x.fixed_rows::<3>(layout::DV).into_owned() - rows.centre * centre - rows.attitude * self.x.fixed_rows::<3>(layout::PHI).into_owned();
        (innovation, CalibrationFilter::update_off_centre(self, z, Some(&rows)))
    }

    fn whitened_innovation(&self) -> Vector3<f64> {
        self.whitened_innovation
    }

    fn change_coordinates(&mut self, transform: &ParameterCovariance, navigation: bool) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.x.fixed_rows_mut::<ERROR_STATE_COUNT>(NAV_STATE_COUNT).fill(0.0);
        let rows = transform * self.p.fixed_rows::<ERROR_STATE_COUNT>(NAV_STATE_COUNT);
        self.p.fixed_rows_mut::<ERROR_STATE_COUNT>(NAV_STATE_COUNT).copy_from(&rows);
        let columns = self.p.fixed_columns::<ERROR_STATE_COUNT>(NAV_STATE_COUNT) * transform.transpose();
        self.p.fixed_columns_mut::<ERROR_STATE_COUNT>(NAV_STATE_COUNT).copy_from(&columns);
        self.p = 0.5 * (self.p + self.p.transpose());
        navigation.then(|| {
            let errors = (self.x.fixed_rows::<3>(layout::PHI).into_owned(), self.x.fixed_rows::<3>(layout::DV).into_owned());
            self.x.fixed_rows_mut::<NAV_STATE_COUNT>(0).fill(0.0);
            errors
        })
    }

    fn check(&self, initial_sigma: &[f64]) -> Result<(), Divergence> {
        check_filter(self, initial_sigma)
    }

    fn running_parameters(&self) -> ([f64; ERROR_STATE_COUNT], [f64; ERROR_STATE_COUNT]) {
        (paper_part(&self.parameter_estimate()), paper_part(&self.parameter_sigma()))
    }

    fn running_covariance(&self) -> ParameterCovariance {
        self.parameter_covariance().fixed_view::<ERROR_STATE_COUNT, ERROR_STATE_COUNT>(0, 0).into_owned()
    }

    fn paper_estimate(&self) -> (SensorErrors, [f64; ERROR_STATE_COUNT], ParameterCovariance) {
        let covariance = self.parameter_covariance().fixed_view::<ERROR_STATE_COUNT, ERROR_STATE_COUNT>(0, 0).into_owned();
        (SensorErrors::from_state(&paper_part(&self.parameter_estimate())), paper_part(&self.parameter_sigma()), covariance)
    }

    fn geometry_estimate(&self) -> Option<(ImuGeometry, [f64; GEOMETRY_STATE_COUNT], ExtendedParameterCovariance)> {
        if !layout::has_geometry(P) {
            return None;
        }
        let (estimate, sigma) = (self.parameter_estimate(), self.parameter_sigma());
        let extension = |v: &[f64; P]| -> [f64; GEOMETRY_STATE_COUNT] { std::array::from_fn(|i| v[EXTENSION + i]) };
        let covariance = self.parameter_covariance().fixed_view::<EXTENDED_PARAMETER_COUNT, EXTENDED_PARAMETER_COUNT>(0, 0).into_owned();
        Some((ImuGeometry::from_state(&extension(&estimate)), extension(&sigma), covariance))
    }

    fn thermal_estimate(&self) -> Option<([f64; THERMAL_STATE_COUNT], [f64; THERMAL_STATE_COUNT], ThermalCovariance, ThermalCrossCovariance)> {
        if !layout::has_thermal(P) {
            return None;
        }
        let first = layout::thermal(P);
        let (estimate, sigma) = (self.parameter_estimate(), self.parameter_sigma());
        let block = |v: &[f64; P]| -> [f64; THERMAL_STATE_COUNT] { std::array::from_fn(|i| v[first + i]) };
        let covariance = self.p.fixed_view::<THERMAL_STATE_COUNT, THERMAL_STATE_COUNT>(NAV_STATE_COUNT + first, NAV_STATE_COUNT + first).into_owned();
        let cross = ThermalCrossCovariance::from_fn(|i, j| if i < first { self.p[(NAV_STATE_COUNT + i, NAV_STATE_COUNT + first + j)] } else { 0.0 });
        Some((block(&estimate), block(&sigma), covariance, cross))
    }
}
