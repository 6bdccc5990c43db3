//! Gauss-Markov bias states (issue 10): with white noise, bias instability and every
//! turntable effect (inner lever arms, accelerometer delay, off-centre measuring point) on a
//! swinging base, the extended model's sigma is honest only when the filter models the bias
//! instability. Judged by Monte Carlo over noise seeds with the full covariance of the 34
//! estimated parameters (the 24 and the ten geometry states). Release mode.

use std::path::Path;

use sinscal::calibration::Calibration;
use sinscal::config::{Config, ModelName, NoiseConfig, Passes};
use sinscal::report::CalibrationResult;
use sinscal::simulator::GEOMETRY_STATE_COUNT;

/// Parameters judged: the 24 and the ten geometry states.
const PARAMETERS: usize = 24 + GEOMETRY_STATE_COUNT;
/// The simulated bias instability (the case): gyro deg/h, accelerometer ug, correlation s.
const GYRO_BIAS_INSTABILITY_DEG_PER_H: f64 = 0.003;
const ACCEL_BIAS_INSTABILITY_UG: f64 = 5.0;
const BIAS_CORRELATION_S: f64 = 1000.0;
/// The paper's scheme with dwells of this length instead of 600 s: the same rotations (every
/// parameter observable), a tenth of the data, so that the Monte Carlo stays cheap.
const SHORT_DWELL_S: f64 = 60.0;
/// Passes: the sigma is judged after the second (the first meets the full preset errors
/// with a first-order error model).
const PASSES: u32 = 2;

/// The swinging turntable with all three effects, navigation-grade white noise (as
/// `config/realistic.toml`, without the gyro pulse quantization: see [`probe`]) and the bias
/// instability; the filter models it when `markov`.
fn noisy_turntable(markov: bool, seed: u64) -> Config {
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
struct Run {
    error: [f64; PARAMETERS],
    sigma: [f64; PARAMETERS],
    nees: f64,
}

fn run(config: &Config) -> Run {
    let mut calibration = Calibration::from_config(config).unwrap();
    let raw: Vec<_> = config.simulator().unwrap().collect();
    calibration.run_in_process(&raw).unwrap();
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
struct Verdict {
    mean_nees: f64,
    band: (f64, f64),
    normalized_std: [f64; PARAMETERS],
    normalized_mean: [f64; PARAMETERS],
}

impl Verdict {
    /// The mean of N independent chi-square(k) has mean k and variance 2k / N: the 95 %
    /// band is `k +- 1.96 sqrt(2k / N)`.
    fn of(runs: &[Run]) -> Self {
        let n = runs.len() as f64;
        let k = PARAMETERS as f64;
        let half = 1.96 * (2.0 * k / n).sqrt();
        let normalized = |i: usize| runs.iter().map(move |r| r.error[i] / r.sigma[i]);
        let normalized_mean: [f64; PARAMETERS] = std::array::from_fn(|i| normalized(i).sum::<f64>() / n);
        let normalized_std = std::array::from_fn(|i| (normalized(i).map(|v| (v - normalized_mean[i]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
        Verdict { mean_nees: runs.iter().map(|r| r.nees).sum::<f64>() / n, band: (k - half, k + half), normalized_std, normalized_mean }
    }

    fn honest_nees(&self) -> bool {
        (self.band.0..=self.band.1).contains(&self.mean_nees)
    }

    fn worst_std(&self) -> (f64, f64) {
        self.normalized_std.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), s| (lo.min(*s), hi.max(*s)))
    }

    fn describe(&self, name: &str) -> String {
        let (lo, hi) = self.worst_std();
        let names = sinscal::errors::PARAMETER_NAMES.iter().map(|(n, _)| n.to_string()).chain(sinscal::simulator::GEOMETRY_STATE_NAMES.iter().map(|n| n.to_string()));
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
fn monte_carlo(seeds: u64, config: impl Fn(u64) -> Config + Sync) -> Vec<Run> {
    const WORKERS: u64 = 2;
    let config = &config;
    std::thread::scope(|scope| {
        let workers: Vec<_> =
            (0..WORKERS).map(|worker| scope.spawn(move || (0..seeds).filter(|s| s % WORKERS == worker).map(|s| run(&config(1000 + s))).collect::<Vec<_>>())).collect();
        workers.into_iter().flat_map(|w| w.join().unwrap()).collect()
    })
}

/// The RLG's gyro pulse weight of `config/realistic.toml`, arcsec.
const GYRO_QUANTUM_ARCSEC: f64 = 0.466;

/// A measurement, printed: `SEEDS=20 [VARIANT=clean|quantized|white] [DWELL=S] [PASSES=P] cargo test
/// --release --test bias_instability -- --ignored --nocapture probe`, with and without the
/// Gauss-Markov states. `quantized` adds the realistic case's 0.466 arcsec gyro pulses (and tells the filter
/// their weight), `quantized-unaware` the pulses alone.
#[test]
#[ignore]
fn probe() {
    let seeds: u64 = std::env::var("SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(4);
    let variant = std::env::var("VARIANT").unwrap_or_default();
    let dwell: Option<f64> = std::env::var("DWELL").ok().and_then(|s| s.parse().ok());
    let passes: Option<u32> = std::env::var("PASSES").ok().and_then(|s| s.parse().ok());
    for markov in [true, false] {
        let runs = monte_carlo(seeds, |seed| {
            let mut config = noisy_turntable(markov, seed);
            if let Some(passes) = passes {
                config.calibration.passes = Passes::Fixed(passes);
            }
            if let (Some(d), Some(scheme)) = (dwell, config.scheme_data.as_mut()) {
                scheme.dwell_s = d;
            }
            match variant.as_str() {
                "clean" => config.noise = NoiseConfig::default(),
                "quantized" => {
                    config.noise.gyro_quantum_arcsec = GYRO_QUANTUM_ARCSEC;
                    config.filter.gyro_quantum_arcsec = GYRO_QUANTUM_ARCSEC;
                }
                "quantized-unaware" => config.noise.gyro_quantum_arcsec = GYRO_QUANTUM_ARCSEC,
                "white" => {
                    config.noise.gyro_bias_instability_deg_per_h = 0.0;
                    config.noise.accel_bias_instability_ug = 0.0;
                }
                _ => {}
            }
            config
        });
        eprintln!("{}", Verdict::of(&runs).describe(&format!("markov {markov}")));
    }
}

/// Twenty seeds: with the Gauss-Markov states the mean e^T P^-1 e over the 34 lies inside
/// its chi-square 95 % band; without them (six seeds suffice) it lies far above: the
/// constant-bias model attributes the wandering bias to the 34 and claims too small a sigma.
#[test]
fn gauss_markov_states_make_the_sigma_honest_under_bias_instability() {
    const SEEDS: u64 = 20;
    const SEEDS_WITHOUT: u64 = 6;
    let with = Verdict::of(&monte_carlo(SEEDS, |seed| noisy_turntable(true, seed)));
    eprintln!("{}", with.describe("with Gauss-Markov states"));
    assert!(with.honest_nees(), "{}", with.describe("with Gauss-Markov states"));
    // The per-parameter spread over 20 seeds: the sample standard deviation of 20 unit
    // normals is 1 +- 0.16 (1 sigma), so over 34 parameters the 0.8..1.2 band alone would
    // fail by chance; 0.55..1.45 is about 3 sigma of that spread.
    let (lo, hi) = with.worst_std();
    assert!(lo > 0.55 && hi < 1.45, "{}", with.describe("with Gauss-Markov states"));
    let without = Verdict::of(&monte_carlo(SEEDS_WITHOUT, |seed| noisy_turntable(false, seed)));
    eprintln!("{}", without.describe("without Gauss-Markov states"));
    assert!(without.mean_nees > without.band.1, "{}", without.describe("without Gauss-Markov states"));
}

/// The same case with the RLG's 0.466 arcsec gyro pulses (and the filter told their weight):
/// twenty seeds inside the band, and no parameter biased: the mean of e/sigma over the seeds
/// is within 1 for all 34 (its sample spread is 1/sqrt(20) = 0.22). With the off-centre
/// velocity's rate extrapolated from the last three quantized means (before `crate::rate`)
/// this was 356.5, with Lx_z, Ly_z, l_z at +14.6, +14.3, -16.2 sigma.
#[test]
fn the_sigma_stays_honest_with_gyro_pulse_quantization() {
    const SEEDS: u64 = 20;
    let verdict = Verdict::of(&monte_carlo(SEEDS, |seed| {
        let mut config = noisy_turntable(true, seed);
        config.noise.gyro_quantum_arcsec = GYRO_QUANTUM_ARCSEC;
        config.filter.gyro_quantum_arcsec = GYRO_QUANTUM_ARCSEC;
        config
    }));
    let describe = verdict.describe("quantized, with Gauss-Markov states");
    eprintln!("{describe}");
    assert!(verdict.honest_nees(), "{describe}");
    let (lo, hi) = verdict.worst_std();
    assert!(lo > 0.55 && hi < 1.45, "{describe}");
    assert!(verdict.normalized_mean.iter().all(|m| m.abs() < 1.0), "{describe}");
}
