//! Gauss-Markov bias states: with white noise, bias instability and every
//! turntable effect (inner lever arms, accelerometer delay, off-centre measuring point) on a
//! swinging base, the extended model's sigma is honest only when the filter models the bias
//! instability. Judged by Monte Carlo over noise seeds with the full covariance of the 34
//! estimated parameters (the 24 and the ten geometry states). Release mode.

mod bias_instability_common;

use bias_instability_common::{monte_carlo, noisy_turntable, Verdict, GYRO_QUANTUM_ARCSEC};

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
