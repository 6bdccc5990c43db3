//! A turn-on transient: sensor biases that settle after power-on, as an RLG's and its
//! accelerometers' do while the block and the electronics warm up. The paper's model has
//! constant biases; this is what a real calibration run started right after turn-on meets.
//!
//! Per axis the bias above its settled value (the settled value is the preset `Bg`, `Ba`):
//! `b(t) = b_0 exp(-t / tau)`, `t` from the start of the recording. The simulator applies
//! the model to the mean over each sample interval `(t_0, t_1]`, as the error model of
//! the sensor error model does (docs/src/design.md), and that mean is exact:
//! `(1 / (t_1 - t_0)) int b(t) dt = b_0 tau (exp(-t_0 / tau) - exp(-t_1 / tau)) / (t_1 - t_0)`.

use nalgebra::Vector3;

/// The transient's size and time constant, SI. Zero: biases constant from the start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TurnOnTransient {
    /// Gyro bias above its settled value at turn-on (`t = 0`), rad/s.
    pub gyro_bias_rad_per_s: Vector3<f64>,
    /// Accelerometer bias above its settled value at turn-on, m/s^2.
    pub accel_bias_m_per_s2: Vector3<f64>,
    /// Time constant of the decay, s; 0 for no transient.
    pub time_constant_s: f64,
}

impl TurnOnTransient {
    /// True when there is nothing to add.
    pub fn is_none(&self) -> bool {
        self.time_constant_s <= 0.0 || (self.gyro_bias_rad_per_s == Vector3::zeros() && self.accel_bias_m_per_s2 == Vector3::zeros())
    }

    /// The mean of `exp(-t / tau)` over `(start_s, end_s]`: the factor that turns the
    /// turn-on values into the interval's mean bias.
    pub fn mean_decay(&self, start_s: f64, end_s: f64) -> f64 {
        mean_exponential_decay(self.time_constant_s, start_s, end_s)
    }

    /// The mean extra gyro bias (rad/s) and accelerometer bias (m/s^2) over `(start_s, end_s]`.
    pub fn mean_over(&self, start_s: f64, end_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let decay = self.mean_decay(start_s, end_s);
        (self.gyro_bias_rad_per_s * decay, self.accel_bias_m_per_s2 * decay)
    }
}

/// The mean of `exp(-t / tau)` over `(start_s, end_s]`, exact (0 for `tau <= 0`: no decay to follow).
pub fn mean_exponential_decay(tau: f64, start_s: f64, end_s: f64) -> f64 {
    if tau <= 0.0 {
        return 0.0;
    }
    // exp(-a) - exp(-b) = exp(-a) (1 - exp(-(b - a))), with exp_m1 keeping the short
    // interval's difference exact to rounding.
    let span = end_s - start_s;
    (-start_s / tau).exp() * -(-span / tau).exp_m1() * tau / span
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The interval means add up to the integral over the whole span, `tau (1 - exp(-T / tau))`,
    /// and the first mean is close to the value at turn-on.
    #[test]
    fn interval_means_integrate_the_exponential() {
        let transient = TurnOnTransient { gyro_bias_rad_per_s: Vector3::new(1.0, 0.0, 0.0), accel_bias_m_per_s2: Vector3::zeros(), time_constant_s: 900.0 };
        let dt = 0.01;
        let samples = 300_000;
        let sum: f64 = (0..samples).map(|k| transient.mean_decay(k as f64 * dt, (k + 1) as f64 * dt) * dt).sum();
        let exact = 900.0 * -(-(samples as f64) * dt / 900.0).exp_m1();
        assert!((sum - exact).abs() < 1e-9 * exact, "{sum} vs {exact}");
        let first = transient.mean_over(0.0, dt).0.x;
        assert!((first - 1.0).abs() < dt / 900.0, "{first}");
        assert!(!transient.is_none());
        assert!(TurnOnTransient::default().is_none());
    }
}
