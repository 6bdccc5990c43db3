//! A measurement, printed (it checks nothing; `tests/bias_instability.rs` does): the Monte
//! Carlo of the bias-instability tests with and without the Gauss-Markov states, for any
//! seed count and variant:
//!
//! ```text
//! SEEDS=20 [VARIANT=clean|quantized|quantized-unaware|white] [DWELL=S] [PASSES=P] cargo run --release --example bias_instability_probe
//! ```
//!
//! `quantized` adds the realistic case's 0.466 arcsec gyro pulses (and tells the filter their
//! weight), `quantized-unaware` the pulses alone, `clean` no noise, `white` no bias instability.

#[path = "../tests/bias_instability_common/mod.rs"]
mod bias_instability_common;

use bias_instability_common::{monte_carlo, noisy_turntable, Verdict, GYRO_QUANTUM_ARCSEC};
use sinscal::calibration::passes::Passes;
use sinscal::config::NoiseConfig;

fn main() {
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
