//! `sinscal::calibration::allan` on a simulated still recording of known noise: the white
//! noise (ARW, VRW) comes back within 10 %, the Gauss-Markov bias's correlation time and
//! sigma within 35 %.

use std::path::Path;

use sinscal::calibration::allan::{analyse, disturbance, AllanError, SENSORS};
use sinscal::config::Config;
use sinscal::maths::units::{DEG_PER_H, DEG_PER_SQRT_H, MICRO_G, MICRO_G_PER_SQRT_HZ};
use sinscal::stages::messages::ImuSample;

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
        // A Gauss-Markov curve falls again beyond its hump: the floor is the curve's lowest
        // point, the last one, and only an upper bound.
        let lowest = s.curve.iter().map(|p| p.adev).fold(f64::INFINITY, f64::min);
        within(&format!("{} floor", s.sensor), s.terms.bias_instability * sinscal::calibration::allan::FLICKER_FLOOR_FACTOR, lowest, 1e-12);
        assert_eq!(s.terms.floor_reached, s.curve.last().unwrap().adev > lowest, "{}: {:?}", s.sensor, s.terms);
    }
    assert_eq!(disturbance(&samples), None, "a simulated still record is not disturbed");
}

#[test]
fn bursts_of_rotation_mark_the_record_disturbed() {
    let (_, samples) = still();
    let mut bumped = samples[..200_000].to_vec();
    // Three 2 s knocks of 0.05 deg/s about y, far below the stillness limit of 2 deg/s.
    for start_s in [300.0, 900.0, 1500.0] {
        let first = (start_s / bumped[0].dt_s) as usize;
        for s in &mut bumped[first..first + 200] {
            s.dtheta_rad[1] += 0.05f64.to_radians() * s.dt_s;
        }
    }
    let found = disturbance(&bumped).expect("the knocks are seen");
    assert_eq!(found.sensor, "gyro_y");
    assert!((4..=9).contains(&found.windows), "{found:?}");
    assert!((found.largest_rad_per_s.to_degrees() - 0.05).abs() < 0.01, "{found:?}");
    assert!([300.0, 900.0, 1500.0].iter().any(|t| (found.time_s - t).abs() <= 3.0), "{found:?}");
}

#[test]
fn white_noise_alone_never_reaches_a_floor() {
    let (mut config, _) = still();
    config.noise.gyro_bias_instability_deg_per_h = 0.0;
    config.noise.accel_bias_instability_ug = 0.0;
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(100_000).collect();
    let sensors = analyse(&samples).unwrap();
    // White noise falls as tau^-1/2 over the whole curve; scatter may leave a point or two
    // near the end lower than the last, but most sensors end at their lowest point.
    let not_reached = sensors.iter().filter(|s| !s.terms.floor_reached).count();
    assert!(not_reached >= 4, "{:?}", sensors.iter().map(|s| (s.sensor, s.terms.floor_reached, s.terms.floor_tau_s)).collect::<Vec<_>>());
    for s in &sensors {
        assert!(s.terms.floor_tau_s >= 0.1 * s.curve.last().unwrap().tau_s, "{}: floor at {} s", s.sensor, s.terms.floor_tau_s);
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
