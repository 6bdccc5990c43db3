//! Real recordings (not written by this project) from `../shared/realdata`, relative to the
//! workspace root: calibrated from their still poses, compensated, and scored here with the
//! two figures of `score.py` (computed in this test: the spread of |f| over the still poses,
//! and the error of the gravity direction carried from pose to pose by the integrated gyros),
//! against the peers' figures. Skipped, with a message, when the folder is absent.

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use sinscal::calibration::multipose::{fit, MultiPoseSettings};
use sinscal::calibration::poses::{detect, DetectionSettings, Pose};
use sinscal::maths::units::{DEG, STANDARD_GRAVITY_M_PER_S2};
use sinscal::recording::{read_recording, ReadOptions};
use sinscal::stages::compensator::Compensator;
use sinscal::stages::messages::ImuSample;

fn realdata() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipped: {} is absent (the real recordings are not part of the repository)", dir.display());
        None
    }
}

/// `score.py`'s still poses: 1 s windows whose variances stay under 8x the quietest 1 %'s,
/// runs of at least 1.5 s trimmed 0.25 s at each end (and the detector's steady-rate check,
/// which score.py does not have): the scorer's settings, not the calibration's.
fn scoring_poses(samples: &[ImuSample]) -> Vec<Pose> {
    let settings = DetectionSettings { window_s: 1.0, threshold_factor: 8.0, quiet_quantile: 0.01, min_pose_s: 1.5, trim_s: 0.25, gyros_judge: true };
    detect(samples, &settings, "scoring").unwrap()
}

/// `(accel_norm_spread_m_s2, gravity_prediction_deg)` over the poses starting after `from_s`.
fn score(samples: &[ImuSample], from_s: f64) -> (f64, f64, usize) {
    let poses: Vec<Pose> = scoring_poses(samples).into_iter().filter(|p| samples[p.start].time_s >= from_s).collect();
    assert!(poses.len() >= 3, "{} poses to score", poses.len());
    let means: Vec<Vector3<f64>> = poses.iter().map(|p| p.means(samples).1).collect();
    let norms: Vec<f64> = means.iter().map(|m| m.norm()).collect();
    let mean_norm = norms.iter().sum::<f64>() / norms.len() as f64;
    let spread = (norms.iter().map(|n| (n - mean_norm).powi(2)).sum::<f64>() / norms.len() as f64).sqrt();
    let mut squares = 0.0;
    for (pair, u) in poses.windows(2).zip(means.windows(2)) {
        let mut q = UnitQuaternion::identity();
        for s in &samples[pair[0].end - pair[0].len() / 2..pair[1].start + pair[1].len() / 2] {
            q *= UnitQuaternion::from_scaled_axis(Vector3::from(s.dtheta_rad));
        }
        let predicted = q.inverse() * u[0].normalize();
        squares += predicted.dot(&u[1].normalize()).clamp(-1.0, 1.0).acos().powi(2);
    }
    (spread, (squares / (poses.len() - 1) as f64).sqrt() / DEG, poses.len())
}

/// Calibrate on the samples up to `until_s`, compensate all, score from `from_s`.
fn calibrate_and_score(samples: &[ImuSample], until_s: f64, from_s: f64) -> (f64, f64, usize) {
    let training: Vec<ImuSample> = samples.iter().copied().filter(|s| s.time_s <= until_s).collect();
    let poses = detect(&training, &DetectionSettings::default(), "training").unwrap();
    let settings = MultiPoseSettings { gravity_m_per_s2: STANDARD_GRAVITY_M_PER_S2, gyro_g_sensitivity: true, poses_still_for_gyros: true };
    let result = fit(&training, &poses, &settings).unwrap();
    let mut compensator = Compensator::new(result.errors).with_gyro_g_sensitivity(result.gyro_g_sensitivity);
    let compensated: Vec<ImuSample> = samples.iter().map(|s| compensator.process_checked(s).unwrap()).collect();
    score(&compensated, from_s)
}

#[test]
fn ferraris_session_beats_imucal_in_sample() {
    let Some(dir) = realdata() else { return };
    let recording = read_recording(&dir.join("imucal_ferraris/ferraris_session_si.csv"), &ReadOptions::default()).unwrap();
    let raw = score(&recording.samples, f64::NEG_INFINITY);
    println!("as recorded: {raw:?}");
    let (spread, gravity_deg, poses) = calibrate_and_score(&recording.samples, f64::INFINITY, f64::NEG_INFINITY);
    println!("in-sample: accel_norm_spread_m_s2 {spread:.5} gravity_prediction_deg {gravity_deg:.4} over {poses} poses");
    // imucal 2.6's FerrarisCalibration on its own section list: 0.00310 m/s^2, 0.669 deg.
    assert!(spread <= 0.0031 && gravity_deg <= 0.669, "{spread} m/s^2, {gravity_deg} deg");
}

#[test]
fn ferraris_session_held_out_after_67_s() {
    let Some(dir) = realdata() else { return };
    let recording = read_recording(&dir.join("imucal_ferraris/ferraris_session_si.csv"), &ReadOptions::default()).unwrap();
    let (spread, gravity_deg, poses) = calibrate_and_score(&recording.samples, 67.0, 67.0);
    println!("held out (calibrated on 0-67 s, scored after): accel_norm_spread_m_s2 {spread:.5} gravity_prediction_deg {gravity_deg:.4} over {poses} poses");
    // imu_tk's held-out figures on the kept-back recording: 0.00133 m/s^2, 1.56 deg; the
    // uncalibrated file scores 0.58 m/s^2 and 3.1 deg on these poses.
    assert!(spread <= 0.00133 && gravity_deg <= 1.56, "{spread} m/s^2, {gravity_deg} deg");
}

/// The MPU6050 recording (raw counts at the datasheet's scales): its 3 s hand-placed waits
/// leave too few poses of 2 s after trimming, and the fit says so with the count it needs,
/// instead of a number with a sigma.
#[test]
fn mpu6050_recording_with_too_few_poses_is_refused_naming_what_is_needed() {
    let Some(dir) = realdata() else { return };
    let options =
        ReadOptions { gyro_units: Some("counts:0:131:deg/s".parse().unwrap()), accel_units: Some("counts:0:16384:g".parse().unwrap()), ..ReadOptions::default() };
    let recording = read_recording(&dir.join("mpu6050/example_data_calibration.csv"), &options).unwrap();
    let poses = detect(&recording.samples, &DetectionSettings::default(), "mpu6050").unwrap();
    let settings = MultiPoseSettings { gravity_m_per_s2: STANDARD_GRAVITY_M_PER_S2, gyro_g_sensitivity: true, poses_still_for_gyros: true };
    match fit(&recording.samples, &poses, &settings) {
        Err(error) => assert!(error.to_string().contains("record at least"), "{error}"),
        Ok(_) => panic!("{} poses fitted: the recording was expected to be too short of poses", poses.len()),
    }
}

/// The same MPU6050 recording with its poses found by the accelerometers alone (what
/// `calibrate --scheme detect` falls back to when the gyro-quiet poses are too few): 10
/// poses, and the compensated file scores far better than as recorded (0.145 m/s^2 and
/// 47.8 deg on the scorer's 4 poses).
#[test]
fn mpu6050_recording_calibrates_on_accelerometer_poses() {
    let Some(dir) = realdata() else { return };
    let options =
        ReadOptions { gyro_units: Some("counts:0:131:deg/s".parse().unwrap()), accel_units: Some("counts:0:16384:g".parse().unwrap()), ..ReadOptions::default() };
    let recording = read_recording(&dir.join("mpu6050/example_data_calibration.csv"), &options).unwrap();
    let raw = score(&recording.samples, f64::NEG_INFINITY);
    let accel_only = DetectionSettings { gyros_judge: false, ..DetectionSettings::default() };
    let poses = detect(&recording.samples, &accel_only, "mpu6050").unwrap();
    assert_eq!(poses.len(), 10, "{poses:?}");
    let settings = MultiPoseSettings { gravity_m_per_s2: STANDARD_GRAVITY_M_PER_S2, gyro_g_sensitivity: true, poses_still_for_gyros: false };
    let result = fit(&recording.samples, &poses, &settings).unwrap();
    let mut compensator = Compensator::new(result.errors).with_gyro_g_sensitivity(result.gyro_g_sensitivity);
    let compensated: Vec<ImuSample> = recording.samples.iter().map(|s| compensator.process_checked(s).unwrap()).collect();
    let (spread, gravity_deg, scored) = score(&compensated, f64::NEG_INFINITY);
    println!("as recorded {raw:?}; calibrated in-sample: {spread:.5} m/s^2, {gravity_deg:.4} deg over {scored} poses");
    assert!(raw.0 > 0.1 && raw.1 > 10.0, "{raw:?}");
    assert!(spread <= 0.002 && gravity_deg <= 0.3, "{spread} m/s^2, {gravity_deg} deg");
}

/// PSINS's ring-laser-gyro record, read as written (pulses, no time column): a parked vehicle
/// with people moving. Its Allan curves still fall at the longest tau (allantools: 1.7, 2.1,
/// 0.18 deg/h at 200 s), the record is disturbed, and it has no rotation to calibrate from.
#[test]
fn psins_laser_gyro_record_is_read_and_judged_plainly() {
    let Some(dir) = realdata() else { return };
    let recording = read_recording(&dir.join("psins_lasergyro/lasergyro.imu"), &ReadOptions::default()).unwrap();
    assert_eq!(recording.samples.len(), 184_718);
    assert_eq!(recording.metadata.sample_rate_hz, 100.0);
    assert_eq!(recording.metadata.latitude_deg, Some(34.246048));
    assert_eq!(recording.metadata.height_m, Some(380.0));
    let sensors = sinscal::calibration::allan::analyse(&recording.samples).unwrap();
    for gyro in &sensors[..3] {
        assert!(!gyro.terms.floor_reached, "{}: {:?}", gyro.sensor, gyro.terms);
        let at_most_deg_per_h = gyro.terms.bias_instability / sinscal::maths::units::DEG_PER_H;
        assert!(at_most_deg_per_h < 3.0, "{}: {at_most_deg_per_h} deg/h, not the first-minimum bump's 40-60", gyro.sensor);
    }
    let disturbed = sinscal::calibration::allan::disturbance(&recording.samples).expect("the record is disturbed");
    assert!(disturbed.windows > 50, "{disturbed:?}");
    let error = sinscal::calibration::window::detect_alignment_window(&recording.samples).unwrap_err().to_string();
    assert!(error.contains("no rotation in the record"), "{error}");
}
