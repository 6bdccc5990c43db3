//! Axes and units of recordings map onto the body frame and SI as declared.

mod recording_common;

use recording_common::*;

#[test]
fn axis_maps_parse_from_presets_and_assignments() {
    assert_eq!("identity".parse::<AxisMap>().unwrap(), AxisMap::IDENTITY);
    assert_eq!("x=+x,y=+y,z=+z".parse::<AxisMap>().unwrap(), AxisMap::IDENTITY);
    assert_eq!("FRD".parse::<AxisMap>().unwrap(), "x=+y, y=x, z=-z".parse().unwrap());
    assert_eq!("flu".parse::<AxisMap>().unwrap(), "x=-y,y=+x,z=+z".parse().unwrap());
    assert_eq!("z=-z,x=+y,y=+x".parse::<AxisMap>().unwrap(), AxisMap::FRD, "any order");
    assert_eq!(AxisMap::FRD.to_string(), "x=+y,y=+x,z=-z");
    assert_eq!(AxisMap::FLU.to_string().parse::<AxisMap>().unwrap(), AxisMap::FLU);
    for (text, reason) in [
        ("x=+y,y=+y,z=+z", "source axis y used twice: not a permutation"),
        ("x=+x,y=+y,z=-z", "reflection"),
        ("x=+y,y=+x,z=+z", "reflection"),
        ("x=+x,y=+y", "2 assignment(s)"),
        ("x=+x,x=+y,z=+z", "axis x assigned twice"),
        ("x=+w,y=+y,z=+z", "`x=+w` is not"),
        ("north-east-down", "expected a preset"),
    ] {
        let message = text.parse::<AxisMap>().unwrap_err().to_string();
        assert!(message.starts_with("axes `") && message.contains(reason), "{text}: {message}");
    }
}

#[test]
fn units_parse_and_reject_nonsense() {
    assert_eq!("deg/h".parse::<GyroUnit>().unwrap(), GyroUnit::DegPerH);
    assert_eq!("pulses:0.466".parse::<GyroUnit>().unwrap(), GyroUnit::Pulses { arcsec_per_pulse: 0.466 });
    assert_eq!("m/s^2".parse::<AccelUnit>().unwrap(), AccelUnit::MPerS2);
    assert_eq!("G".parse::<AccelUnit>().unwrap(), AccelUnit::G);
    assert_eq!("pulses:1e-4".parse::<AccelUnit>().unwrap(), AccelUnit::Pulses { m_per_s_per_pulse: 1e-4 });
    for text in ["furlongs", "pulses:-1", "pulses:abc", "pulses:inf", ""] {
        assert!(text.parse::<GyroUnit>().is_err(), "{text}");
        assert!(text.parse::<AccelUnit>().is_err(), "{text}");
    }
    for unit in ["rad/s", "deg/s", "deg/h", "rad", "deg", "pulses:0.5"] {
        assert_eq!(unit.parse::<GyroUnit>().unwrap().to_string(), unit);
    }
    // Units must match the header's form.
    let options = ReadOptions { gyro_units: Some(GyroUnit::Rad), ..ReadOptions::default() };
    let message = read_with(&format!("{RATES}\n0.01,0,0,0,0,0,9.8\n"), &options).unwrap_err().to_string();
    assert!(message.contains("line 1") && message.contains("gyro units `rad` are for the increments form, but the header is the rates form"), "{message}");
}

#[test]
fn rate_units_convert_to_si_increments() {
    let options = ReadOptions { gyro_units: Some(GyroUnit::DegPerS), accel_units: Some(AccelUnit::G), ..ReadOptions::default() };
    let recording = read_with(&format!("{RATES}\n0.01,10,0,-1,0,0,1\n0.02,10,0,-1,0,0.5,1\n"), &options).unwrap();
    let s = recording.samples[1];
    assert_eq!(s.dt_s, 0.01);
    assert_eq!(s.dtheta_rad, [10.0 * DEG * 0.01, 0.0, -DEG * 0.01]);
    assert_eq!(s.dvel_m_per_s, [0.0, 0.5 * STANDARD_GRAVITY_M_PER_S2 * 0.01, STANDARD_GRAVITY_M_PER_S2 * 0.01]);
    let options = ReadOptions { gyro_units: Some(GyroUnit::DegPerH), ..ReadOptions::default() };
    let recording = read_with(&format!("{RATES}\n0.01,15,0,0,0,0,9.8\n0.02,15,0,0,0,0,9.8\n"), &options).unwrap();
    assert_eq!(recording.samples[0].dtheta_rad[0], 15.0 * DEG_PER_H * 0.01);
    assert!(recording.metadata.source.contains("gyro deg/h"), "{}", recording.metadata.source);
}

#[test]
fn pulse_units_convert_to_si_increments() {
    let options = ReadOptions { gyro_units: Some("pulses:0.466".parse().unwrap()), accel_units: Some("pulses:0.0001".parse().unwrap()), ..ReadOptions::default() };
    let recording = read_with(&format!("{INCREMENTS}\n0.01,3,-1,0,2,0,981\n0.02,3,-1,0,2,0,980\n"), &options).unwrap();
    let s = recording.samples[0];
    assert_eq!(s.dtheta_rad, [3.0 * 0.466 * ARCSEC, -0.466 * ARCSEC, 0.0]);
    assert_eq!(s.dvel_m_per_s, [2.0 * 0.0001, 0.0, 981.0 * 0.0001]);
    let options = ReadOptions { gyro_units: Some(GyroUnit::Deg), ..ReadOptions::default() };
    let recording = read_with(&format!("{INCREMENTS}\n0.01,0.1,0,0,0,0,0.098\n0.02,0.1,0,0,0,0,0.098\n"), &options).unwrap();
    assert_eq!(recording.samples[1].dtheta_rad[0], 0.1 * DEG);
}

/// A level, still IMU facing North at latitude L: in FRD (forward = North, right = East,
/// down) the gyros read `W (cos L, 0, -sin L)` and the accelerometers `(0, 0, -g)`; in FLU
/// `W (cos L, 0, sin L)` and `(0, 0, g)`. Mapped, both must give the body frame's
/// `(0, W cos L, W sin L)` and `(0, 0, g)`.
#[test]
fn axis_presets_map_a_still_imu_onto_the_body_frame() {
    let latitude = 34.0 * DEG;
    let (w, g) = (EARTH_RATE_RAD_PER_S, 9.7966);
    let (wn, wu) = (w * latitude.cos(), w * latitude.sin());
    for (preset, gyro, accel) in [("frd", [wn, 0.0, -wu], [0.0, 0.0, -g]), ("flu", [wn, 0.0, wu], [0.0, 0.0, g])] {
        let row = |t: f64| format!("{t},{},{},{},{},{},{}\n", gyro[0], gyro[1], gyro[2], accel[0], accel[1], accel[2]);
        let text = format!("{RATES}\n{}{}", row(0.01), row(0.02));
        let options = ReadOptions { axes: preset.parse().unwrap(), ..ReadOptions::default() };
        let recording = read_with(&text, &options).unwrap();
        let s = recording.samples[1];
        let rate = s.dtheta_rad.map(|v| v / s.dt_s);
        let force = s.dvel_m_per_s.map(|v| v / s.dt_s);
        for (got, want) in rate.iter().zip([0.0, wn, wu]) {
            assert!((got - want).abs() < 1e-18, "{preset}: rate {rate:?}");
        }
        for (got, want) in force.iter().zip([0.0, 0.0, g]) {
            assert!((got - want).abs() < 1e-12, "{preset}: force {force:?}");
        }
        assert_eq!(recording.metadata.axes, SINSCAL_BODY_AXES);
        assert!(recording.metadata.source.contains(&options.axes.to_string()));
    }
}
