//! What the data alone tell: the alignment window and the sensor noise.

mod recording_common;

use recording_common::*;

#[test]
fn alignment_window_is_found_on_static_and_swing_bases() {
    for name in ["static.toml", "swing.toml", "realistic.toml"] {
        let config = config(name);
        let dwell = config.timeline().unwrap().initial_dwell_s();
        assert_eq!(dwell, 600.0);
        let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
        let window = detect_alignment_window(&samples).unwrap();
        eprintln!("{name}: alignment window {window:.3} s (scheme dwell {dwell} s)");
        assert!(window <= dwell && window > dwell - 1.5, "{name}: {window}");
    }
}

#[test]
fn alignment_window_errors_when_there_is_no_still_start_or_no_rotation() {
    let config = config("swing.toml");
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
    let message = detect_alignment_window(&samples[..5_000]).unwrap_err().to_string();
    assert!(message.contains("50 s long") && message.contains("at least 60 s"), "{message}");
    let message = detect_alignment_window(&samples[..59_000]).unwrap_err().to_string();
    assert!(message.contains("no rotation in the record") && message.contains("nothing in it can be calibrated"), "{message}");
    // Starting 30 s before the first turn: the still stretch is too short.
    let message = detect_alignment_window(&samples[57_000..]).unwrap_err().to_string();
    assert!(message.contains("still stretch at the start is only") || message.contains("no still stretch"), "{message}");
    // Starting inside the turn: no still start.
    let message = detect_alignment_window(&samples[60_200..]).unwrap_err().to_string();
    assert!(message.contains("no still stretch at the start"), "{message}");
    assert!(detect_alignment_window(&[]).is_err());
}

/// Noise-free data: rounding only on a static base (the simulator's interval bounds
/// `k dt` carry rounding of about 1e-15 s, which shows as 1e-14 m/s steps in `dvel`); on
/// the swing base what the third
/// differences leave of the swing, about 1e-3 of navigation-grade noise (ARW 2.9e-7
/// rad/sqrt(s), VRW 9.8e-5 m/s/sqrt(s)) or less.
#[test]
fn noise_estimate_is_near_zero_without_noise() {
    let samples: Vec<ImuSample> = config("static.toml").simulator().unwrap().take(FIRST_700_S).collect();
    let noise = estimate_noise(&samples, detect_alignment_window(&samples).unwrap()).unwrap();
    eprintln!("noise-free static: ARW {:e} rad/sqrt(s), VRW {:e} m/s/sqrt(s)", noise.arw_rad_per_sqrt_s, noise.vrw_m_per_s_per_sqrt_s);
    assert!(noise.arw_rad_per_sqrt_s < 1e-12 && noise.vrw_m_per_s_per_sqrt_s < 1e-10, "{noise:?}");
    let samples: Vec<ImuSample> = config("swing.toml").simulator().unwrap().take(FIRST_700_S).collect();
    let window = detect_alignment_window(&samples).unwrap();
    let noise = estimate_noise(&samples, window).unwrap();
    eprintln!("noise-free swing: ARW {:e} rad/sqrt(s), VRW {:e} m/s/sqrt(s)", noise.arw_rad_per_sqrt_s, noise.vrw_m_per_s_per_sqrt_s);
    assert!(noise.arw_rad_per_sqrt_s < 1e-3 * 2.9e-7 && noise.vrw_m_per_s_per_sqrt_s < 1e-3 * 9.8e-5, "{noise:?}");
    let floored = noise.floored(1e-4 * DEG_PER_SQRT_H, MICRO_G_PER_SQRT_HZ);
    assert_eq!(floored.arw_rad_per_sqrt_s, 1e-4 * DEG_PER_SQRT_H);
    assert_eq!(floored.vrw_m_per_s_per_sqrt_s, MICRO_G_PER_SQRT_HZ);
    assert!(estimate_noise(&samples[..50], 10.0).is_err());
    assert!(estimate_noise(&samples, f64::NAN).is_err());
}

/// The realistic profile: ARW 0.001 deg/sqrt(h), VRW 10 ug/sqrt(Hz), gyro pulses of
/// 0.466 arcsec, on the swing base. The VRW comes out within 10 % of truth; the pulse
/// weight is detected exactly, and since it dominates the gyro differences (the raw figure
/// would be `sqrt(N^2 + 3.5 q^2 / (12 dt))`, 42 x the ARW) the ARW is reported as not
/// separable rather than guessed; with the quantization switched off, the ARW itself comes
/// out within 10 %.
#[test]
fn noise_estimate_matches_the_realistic_profile() {
    let true_arw = 0.001 * std::f64::consts::PI / 180.0 / 60.0;
    let true_vrw = 10.0 * 9.80665e-6;
    let dt = 0.01;
    let mut config = config("realistic.toml");
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
    let window = detect_alignment_window(&samples).unwrap();
    let noise = estimate_noise(&samples, window).unwrap();
    let q = 0.466 * ARCSEC;
    let arw_with_pulses = (true_arw * true_arw + 3.5 * q * q / (12.0 * dt)).sqrt();
    eprintln!(
        "realistic: window {window:.2} s; VRW {:.4e} (true {true_vrw:.4e}); ARW {:.4e} (true {true_arw:.4e}, with 0.466\" pulses predicted {arw_with_pulses:.4e}) [{}]",
        noise.vrw_m_per_s_per_sqrt_s, noise.arw_rad_per_sqrt_s, noise.method
    );
    assert!((noise.vrw_m_per_s_per_sqrt_s / true_vrw - 1.0).abs() < 0.1, "{noise:?}");
    for axis in noise.vrw_axes_m_per_s_per_sqrt_s {
        assert!((axis / true_vrw - 1.0).abs() < 0.1, "{noise:?}");
    }
    assert!(arw_with_pulses > 40.0 * true_arw);
    for quantum in noise.gyro_quantum_rad {
        let quantum = quantum.expect("the pulse weight is detected on every gyro");
        assert!((quantum / q - 1.0).abs() < 1e-9, "{noise:?}");
    }
    assert!(!noise.arw_separable, "{noise:?}");

    config.noise.gyro_quantum_arcsec = 0.0;
    let samples: Vec<ImuSample> = config.simulator().unwrap().take(FIRST_700_S).collect();
    let noise = estimate_noise(&samples, window).unwrap();
    eprintln!("realistic without pulses: ARW {:.4e} (true {true_arw:.4e})", noise.arw_rad_per_sqrt_s);
    assert_eq!(noise.gyro_quantum_rad, [None; 3]);
    assert!(noise.arw_separable);
    assert!((noise.arw_rad_per_sqrt_s / true_arw - 1.0).abs() < 0.1, "{noise:?}");
    for axis in noise.arw_axes_rad_per_sqrt_s {
        assert!((axis / true_arw - 1.0).abs() < 0.1, "{noise:?}");
    }
}
