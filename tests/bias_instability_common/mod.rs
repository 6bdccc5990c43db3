//! The Monte Carlo of the bias-instability tests (`tests/bias_instability.rs`) and of the
//! measurement `examples/bias_instability_probe.rs`: the swinging turntable with every effect,
//! white noise and bias instability, judged with the full covariance of the 34 estimated
//! parameters (the 24 and the ten geometry states).
// Each includer uses only some of it.
#![allow(dead_code)]

use std::path::Path;

use sinscal::calibration::passes::Passes;
use sinscal::calibration::Calibration;
use sinscal::config::{Config, ModelName, NoiseConfig};
use sinscal::model::layout::GEOMETRY_STATE_COUNT;
use sinscal::report::CalibrationResult;

/// Parameters judged: the 24 and the ten geometry states.
pub const PARAMETERS: usize = 24 + GEOMETRY_STATE_COUNT;
/// The simulated bias instability: gyro deg/h, accelerometer ug, correlation s.
pub const GYRO_BIAS_INSTABILITY_DEG_PER_H: f64 = 0.003;
pub const ACCEL_BIAS_INSTABILITY_UG: f64 = 5.0;
pub const BIAS_CORRELATION_S: f64 = 1000.0;
/// The paper's scheme with dwells of this length instead of 600 s: the same rotations (every
/// parameter observable), a tenth of the data, so that the Monte Carlo stays cheap.
pub const SHORT_DWELL_S: f64 = 60.0;
/// Passes: the sigma is judged after the second (the first meets the full preset errors
/// with a first-order error model).
pub const PASSES: u32 = 2;

/// The swinging turntable with all three effects, navigation-grade white noise (as
/// `config/realistic.toml`, without the gyro pulse quantization) and the bias
/// instability; the filter models it when `markov`.
pub fn noisy_turntable(markov: bool, seed: u64) -> Config {
    let mut config = Config::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/turntable_swing.toml")).unwrap();
    if let Some(scheme) = config.scheme_data.as_mut() {
        scheme.dwell_s = SHORT_DWELL_S;
    }
    config.seed = seed;
    config.calibration.passes = Passes::Fixed(PASSES);
    config.filter.model = ModelName::Extended;
    config.noise = NoiseConfig {
        arw_deg_per_sqrt_h: 0.001,
        vrw_ug_per_sqrt_hz: 10.0,
        gyro_bias_instability_deg_per_h: GYRO_BIAS_INSTABILITY_DEG_PER_H,
        accel_bias_instability_ug: ACCEL_BIAS_INSTABILITY_UG,
        bias_correlation_time_s: BIAS_CORRELATION_S,
        ..NoiseConfig::default()
    };
    if markov {
        config.filter.gyro_bias_instability_deg_per_h = Some(GYRO_BIAS_INSTABILITY_DEG_PER_H);
        config.filter.accel_bias_instability_ug = Some(ACCEL_BIAS_INSTABILITY_UG);
        config.filter.bias_correlation_time_s = Some(BIAS_CORRELATION_S);
    }
    config.check_bias_instability().unwrap();
    config
}

/// One run's error over the 34 (result units, then SI geometry), its 1-sigma from the
/// reported covariance, and `e^T P^-1 e` over the full 34 x 34 covariance.
pub struct Run {
    pub error: [f64; PARAMETERS],
    pub sigma: [f64; PARAMETERS],
    pub nees: f64,
}

pub fn run(config: &Config) -> Run {
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let calibration = sinscal_pipeline::host::in_process::calibrate(&raw, Calibration::from_config(config).unwrap()).unwrap();
    let result = CalibrationResult { truth: Some(config.errors), ..CalibrationResult::from_calibration(&calibration).unwrap() };
    let (estimate, truth) = (result.estimate.to_array(), config.errors.to_array());
    let error_24: [f64; 24] = std::array::from_fn(|i| estimate[i] - truth[i]);
    let (geometry, _) = calibration.geometry().unwrap();
    let (geometry, geometry_truth) = (geometry.to_state(), config.geometry().to_state());
    let error_geometry: [f64; GEOMETRY_STATE_COUNT] = std::array::from_fn(|i| geometry[i] - geometry_truth[i]);
    let covariance = result.covariance.unwrap();
    let nees = covariance.nees_with_geometry(&error_24, &error_geometry).unwrap();
    let error = std::array::from_fn(|i| if i < 24 { error_24[i] } else { error_geometry[i - 24] });
    Run { error, sigma: std::array::from_fn(|i| covariance.matrix[i][i].sqrt()), nees }
}

/// The Monte Carlo's verdict: mean `e^T P^-1 e` and its 95 % band, and per parameter the
/// standard deviation of `error / sigma` over the seeds.
pub struct Verdict {
    pub mean_nees: f64,
    pub band: (f64, f64),
    pub normalized_std: [f64; PARAMETERS],
    pub normalized_mean: [f64; PARAMETERS],
}

impl Verdict {
    /// The mean of N independent chi-square(k) has mean k and variance 2k / N: the 95 %
    /// band is `k +- 1.96 sqrt(2k / N)`.
    pub fn of(runs: &[Run]) -> Self {
        let n = runs.len() as f64;
        let k = PARAMETERS as f64;
        let half = 1.96 * (2.0 * k / n).sqrt();
        let normalized = |i: usize| runs.iter().map(move |r| r.error[i] / r.sigma[i]);
        let normalized_mean: [f64; PARAMETERS] = std::array::from_fn(|i| normalized(i).sum::<f64>() / n);
        let normalized_std = std::array::from_fn(|i| (normalized(i).map(|v| (v - normalized_mean[i]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
        Verdict { mean_nees: runs.iter().map(|r| r.nees).sum::<f64>() / n, band: (k - half, k + half), normalized_std, normalized_mean }
    }

    pub fn honest_nees(&self) -> bool {
        (self.band.0..=self.band.1).contains(&self.mean_nees)
    }

    pub fn worst_std(&self) -> (f64, f64) {
        self.normalized_std.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), s| (lo.min(*s), hi.max(*s)))
    }

    pub fn describe(&self, name: &str) -> String {
        let (lo, hi) = self.worst_std();
        let names = sinscal::model::errors::PARAMETER_NAMES
            .iter()
            .map(|(n, _)| n.to_string())
            .chain(sinscal::model::geometry::GEOMETRY_STATE_NAMES.iter().map(|n| n.to_string()));
        let names: Vec<String> = names.collect();
        let outside: Vec<String> = names.iter().zip(self.normalized_std).filter(|(_, s)| !(0.8..=1.2).contains(s)).map(|(n, s)| format!("{n} {s:.2}")).collect();
        let offset: Vec<String> = names.iter().zip(self.normalized_mean).filter(|(_, m)| m.abs() > 1.0).map(|(n, m)| format!("{n} {m:.1}")).collect();
        format!(
            "{name}: mean e^T P^-1 e {:.2} (95 % band {:.2}..{:.2}); std(e/sigma) {lo:.2}..{hi:.2}; outside 0.8..1.2: {outside:?}; mean(e/sigma) beyond 1: {offset:?}",
            self.mean_nees, self.band.0, self.band.1
        )
    }
}

/// `seeds` runs of `config(seed)` on two threads.
pub fn monte_carlo(seeds: u64, config: impl Fn(u64) -> Config + Sync) -> Vec<Run> {
    const WORKERS: u64 = 2;
    let config = &config;
    std::thread::scope(|scope| {
        let workers: Vec<_> =
            (0..WORKERS).map(|worker| scope.spawn(move || (0..seeds).filter(|s| s % WORKERS == worker).map(|s| run(&config(1000 + s))).collect::<Vec<_>>())).collect();
        workers.into_iter().flat_map(|w| w.join().unwrap()).collect()
    })
}

/// The RLG's gyro pulse weight of `config/realistic.toml`, arcsec.
pub const GYRO_QUANTUM_ARCSEC: f64 = 0.466;
