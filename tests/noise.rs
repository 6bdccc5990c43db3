//! `sinscal::calibration::allan` on a simulated still recording of known noise: the white
//! noise (ARW, VRW) comes back within 10 %, the Gauss-Markov bias's correlation time and
//! sigma within 35 %.

use std::path::Path;

use sinscal::calibration::allan::{analyse, AllanError, SENSORS};
use sinscal::config::Config;
use sinscal::messages::ImuSample;
use sinscal::units::{DEG_PER_H, DEG_PER_SQRT_H, MICRO_G, MICRO_G_PER_SQRT_HZ};

fn still() -> (Config, Vec<ImuSample>) {
    let config = Config::from_file(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/noise_still.toml"))).unwrap();
    let samples: Vec<ImuSample> = config.simulator().unwrap().collect();
    (config, samples)
}

fn within(what: &str, got: f64, want: f64, tolerance: f64) {
    assert!(((got - want) / want).abs() <= tolerance, "{what}: {got} against {want} (tolerance {tolerance})");
}

#[test]
fn the_allan_deviation_recovers_the_simulated_noise() {
    let (config, samples) = still();
    let n = config.noise;
    let sensors = analyse(&samples).unwrap();
    assert_eq!(sensors.len(), SENSORS.len());
    for s in &sensors {
        let gyro = s.sensor.starts_with("gyro");
        let (white, sigma) = if gyro {
            (n.arw_deg_per_sqrt_h * DEG_PER_SQRT_H, n.gyro_bias_instability_deg_per_h * DEG_PER_H)
        } else {
            (n.vrw_ug_per_sqrt_hz * MICRO_G_PER_SQRT_HZ, n.accel_bias_instability_ug * MICRO_G)
        };
        within(&format!("{} white", s.sensor), s.terms.white, white, 0.10);
        let t = s.terms.correlation_time_s.unwrap_or_else(|| panic!("{}: no Gauss-Markov bias seen: {:?}", s.sensor, s.terms));
        within(&format!("{} correlation time", s.sensor), t, n.bias_correlation_time_s, 0.35);
        within(&format!("{} Gauss-Markov sigma", s.sensor), s.terms.gauss_markov_sigma.unwrap(), sigma, 0.35);
        assert!(s.terms.floor_reached, "{}: {:?}", s.sensor, s.terms);
    }
}

#[test]
fn white_noise_alone_shows_no_bias_terms() {
    let (mut config, _) = still();
    config.noise.gyro_bias_instability_deg_per_h = 0.0;
    config.noise.accel_bias_instability_ug = 0.0;
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(100_000).collect();
    for s in analyse(&samples).unwrap() {
        let white = if s.sensor.starts_with("gyro") { config.noise.arw_deg_per_sqrt_h * DEG_PER_SQRT_H } else { config.noise.vrw_ug_per_sqrt_hz * MICRO_G_PER_SQRT_HZ };
        within(&format!("{} white", s.sensor), s.terms.white, white, 0.10);
        assert_eq!(s.terms.correlation_time_s, None, "{}: {:?}", s.sensor, s.terms);
    }
}

#[test]
fn bad_recordings_are_refused_with_the_reason() {
    let (_, samples) = still();
    assert!(matches!(analyse(&samples[..10]), Err(AllanError::TooShort { samples: 10, .. })));
    let mut uneven = samples[..5000].to_vec();
    uneven[1234].dt_s *= 1.5;
    let error = analyse(&uneven).unwrap_err();
    assert!(matches!(error, AllanError::IrregularStep { index: 1234, .. }), "{error}");
    let mut turning = samples[..5000].to_vec();
    for s in &mut turning[2000..2500] {
        s.dtheta_rad[2] += 10f64.to_radians() * s.dt_s;
    }
    let error = analyse(&turning).unwrap_err();
    assert!(error.to_string().contains("not a still recording") && error.to_string().contains("deg/s"), "{error}");
    let mut broken = samples[..5000].to_vec();
    broken[42].dvel_m_per_s[0] = f64::NAN;
    assert!(matches!(analyse(&broken), Err(AllanError::NotFinite { index: 42, .. })));
}
