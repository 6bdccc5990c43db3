//! The IMU's temperature over a simulated run: a warm-up, the block heating from its
//! turn-on temperature towards a settled one, `T(t) = T_s + (T_0 - T_s) exp(-t / tau)`, as an
//! IMU's does from its own dissipation or in a thermal chamber stepped to a new setting.
//!
//! Each sample carries the mean temperature over its interval `(t_0, t_1]`, exact:
//! `T_s + (T_0 - T_s) tau (exp(-t_0 / tau) - exp(-t_1 / tau)) / (t_1 - t_0)`
//! ([`crate::motion::transient::mean_exponential_decay`]), and the simulator applies the error
//! model at that temperature ([`crate::model::thermal`]) to the interval's means, the
//! convention of the sensor error model (docs/src/design.md).

use crate::motion::transient::mean_exponential_decay;

/// A warm-up (module doc), deg C and s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WarmUp {
    /// `T_0`, the temperature at `t = 0`, deg C.
    pub start_c: f64,
    /// `T_s`, the temperature it settles at, deg C.
    pub settled_c: f64,
    /// `tau`, s (> 0).
    pub time_constant_s: f64,
}

impl WarmUp {
    /// The mean temperature over `(start_s, end_s]`, deg C.
    pub fn mean_over(&self, start_s: f64, end_s: f64) -> f64 {
        self.settled_c + (self.start_c - self.settled_c) * mean_exponential_decay(self.time_constant_s, start_s, end_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The interval means start at the turn-on temperature, end near the settled one, and
    /// a long interval's mean is the closed-form integral's.
    #[test]
    fn the_mean_temperature_follows_the_exponential() {
        let warm_up = WarmUp { start_c: 20.0, settled_c: 35.0, time_constant_s: 900.0 };
        assert!((warm_up.mean_over(0.0, 0.01) - 20.0).abs() < 15.0 * 0.01 / 900.0);
        assert!((warm_up.mean_over(20_000.0, 20_000.01) - 35.0).abs() < 1e-8);
        let exact = 35.0 - 15.0 * 900.0 * -(-1800.0f64 / 900.0).exp_m1() / 1800.0;
        assert!((warm_up.mean_over(0.0, 1800.0) - exact).abs() < 1e-12, "{}", warm_up.mean_over(0.0, 1800.0));
    }
}
