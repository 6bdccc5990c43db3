//! Behaviour of the engine's parts against analytic answers: the simulator and the
//! mechanization agree, the coning correction works, the alignment and the filter do
//! what they claim on data with a known answer.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use sinscal::config::Config;
use sinscal::maths::attitude::{axis_rotation, quaternion_from_rotation_vector};
use sinscal::maths::earth::GravitySource;
use sinscal::maths::units::{ARCSEC, DEG, MICRO_G};
use sinscal::model::errors::{ParameterSet, SensorErrors};
use sinscal::navigation::alignment::{AlignmentMethod, CoarseAlignment};
use sinscal::navigation::mechanization::{body_rotation_vector, NavigationFrame, Strapdown};

fn config_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)
}

fn perfect(name: &str) -> Config {
    let mut config = Config::from_file(&config_path(name)).unwrap();
    config.errors = ParameterSet::default();
    config
}

/// An error-free, noise-free IMU on the full paper scheme with swing, started from the
/// true attitude: the simulator and the mechanization agree. In the local-level frame the
/// Schuler loop bounds the velocity a tilt gives, and |v| stays below 1e-5 m/s throughout; in
/// the calibration's frame, fixed at the site, nothing bounds it and the attitude algorithm's
/// residual tilt integrates as `g eps t` (measured 6.9e-5 m/s after the 3.2 h: a mean tilt of
/// 6e-10 rad), so there the bound is 1e-4 m/s.
#[test]
fn perfect_imu_navigates_the_swing_scheme_at_rest() {
    let config = perfect("swing.toml");
    for (frame, speed_limit) in [(NavigationFrame::LocalLevel, 1e-5), (NavigationFrame::SiteFixed, 1e-4)] {
        let simulator = config.simulator().unwrap();
        let (trajectory, trig) = (simulator.trajectory(), simulator.trajectory().trig());
        let truth_start = trajectory.state_at(0.0, &trig);
        let truth_end = trajectory.state_at(trajectory.timeline.duration_s(), &trig);
        let q_bn = UnitQuaternion::from_matrix(&truth_start.c_bn);
        let mut strapdown = Strapdown::new(config.earth(), frame, q_bn, Vector3::zeros());
        let mut worst_speed: f64 = 0.0;
        for sample in simulator {
            strapdown.update(&sample.dtheta_rad.into(), &sample.dvel_m_per_s.into(), sample.dt_s);
            worst_speed = worst_speed.max(strapdown.v_n().norm());
        }
        assert!(worst_speed < speed_limit, "{frame:?}: worst |v| = {worst_speed:e} m/s");
        let attitude_error = (strapdown.c_bn() * truth_end.c_bn.transpose() - Matrix3::identity()).amax();
        assert!(attitude_error < 1e-7, "{frame:?}: attitude error {attitude_error:e} rad");
    }
}

/// Classical coning, `C_b^i(t) = Rz(W t) Rx(a) Rz(-W t)`, has the closed-form rate
/// `w^b = W (C^T e_z - e_z) = W (-sin a sin Wt, sin a cos Wt, cos a - 1)`. Its increments
/// integrate in closed form too; the two-sample coning correction must reproduce the
/// attitude, and without it the error must be far larger.
#[test]
fn coning_correction_matches_closed_form() {
    let cone_half_angle = 1.0 * DEG;
    let w = std::f64::consts::TAU; // 1 Hz coning
    let dt = 0.01;
    let steps = 10_000;
    let attitude = |t: f64| axis_rotation(2, w * t) * axis_rotation(0, cone_half_angle) * axis_rotation(2, -w * t);
    let increment = |t0: f64, t1: f64| {
        let s = cone_half_angle.sin();
        Vector3::new(s * ((w * t1).cos() - (w * t0).cos()), s * ((w * t1).sin() - (w * t0).sin()), w * (cone_half_angle.cos() - 1.0) * (t1 - t0))
    };
    let run = |with_coning: bool| {
        let mut q = UnitQuaternion::from_matrix(&attitude(0.0));
        let mut previous = increment(-dt, 0.0);
        for k in 0..steps {
            let dtheta = increment(k as f64 * dt, (k + 1) as f64 * dt);
            let phi = if with_coning { body_rotation_vector(&dtheta, &previous) } else { dtheta };
            q = UnitQuaternion::new_normalize((q * quaternion_from_rotation_vector(&phi)).into_inner());
            previous = dtheta;
        }
        (q.to_rotation_matrix().into_inner() * attitude(steps as f64 * dt).transpose() - Matrix3::identity()).amax()
    };
    let corrected = run(true);
    let uncorrected = run(false);
    // Measured: 5.0e-8 rad with, 6.3e-5 rad without, after 100 s of 1 Hz coning at 1 deg
    // (far harsher than the 8 s swing). The residual is the algorithm's O((W dt)^2)-smaller
    // drift; the uncorrected one is the classical coning drift.
    assert!(corrected < 1e-7, "with coning correction: {corrected:e} rad");
    assert!(uncorrected > 500.0 * corrected, "without: {uncorrected:e} rad, with: {corrected:e} rad");
}

/// Both coarse alignments on the perfect IMU's data, swing and static: the
/// inertial-frame method works on both, the analytic one on the static base.
#[test]
fn coarse_alignment_finds_the_attitude_without_truth() {
    for (name, method, tolerance_rad) in
        [("static.toml", AlignmentMethod::Analytic, 1e-6), ("static.toml", AlignmentMethod::Inertial, 1e-5), ("swing.toml", AlignmentMethod::Inertial, 1e-5)]
    {
        let mut config = perfect(name);
        config.base.heading_deg = 37.0;
        let simulator = config.simulator().unwrap();
        let window_s = simulator.trajectory().timeline.initial_dwell_s();
        let truth = simulator.trajectory().state_at(window_s, &simulator.trajectory().trig()).c_bn;
        let mut alignment = CoarseAlignment::new(method, config.earth(), window_s);
        for sample in simulator {
            if alignment.is_complete() {
                break;
            }
            alignment.add(&sample.dtheta_rad.into(), &sample.dvel_m_per_s.into(), sample.dt_s);
        }
        let c_bn = alignment.attitude().unwrap().to_rotation_matrix().into_inner();
        let error = (c_bn * truth.transpose() - Matrix3::identity()).amax();
        assert!(error < tolerance_rad, "{name} {method:?}: {error:e} rad");
    }
}

/// The analytic method fails on a swing base, which is why the swing config uses the
/// inertial-frame one.
#[test]
fn analytic_alignment_fails_on_a_swing_base() {
    let error = analytic_alignment_error(&perfect("swing.toml"));
    assert!((error - Matrix3::identity()).amax() > 1e-3);
}

/// `C' C^T`: the analytic alignment's attitude over the scheme's first dwell against the truth.
fn analytic_alignment_error(config: &Config) -> Matrix3<f64> {
    let simulator = config.simulator().unwrap();
    let window_s = simulator.trajectory().timeline.initial_dwell_s();
    let truth = simulator.trajectory().state_at(window_s, &simulator.trajectory().trig()).c_bn;
    let mut alignment = CoarseAlignment::new(AlignmentMethod::Analytic, config.earth(), window_s);
    for sample in simulator.take_while(|s| s.time_s <= window_s + 1e-9) {
        alignment.add(&sample.dtheta_rad.into(), &sample.dvel_m_per_s.into(), sample.dt_s);
    }
    alignment.attitude().unwrap().to_rotation_matrix().into_inner() * truth.transpose()
}

/// A deflection of the vertical (the simulated plumb line tilted xi north, eta east of the
/// ellipsoid normal) tilts the alignment by just that: the aligned frame maps the plumb
/// line (eta, xi, 1) onto up, `C' C^T - I = [phi x]` with phi = (xi, -eta, .), so its (0, 2)
/// and (1, 2) entries are -eta and -xi. On the still base the analytic alignment is exact
/// to 0.2 arcsec. (tests/accuracy.rs shows what it does to the 24 parameters.)
#[test]
fn deflection_of_the_vertical_tilts_the_alignment() {
    const XI_ARCSEC: f64 = 5.0;
    const ETA_ARCSEC: f64 = -3.0;
    let mut config = perfect("static.toml");
    config.site.simulated_deflection_arcsec = [XI_ARCSEC, ETA_ARCSEC];
    let error = analytic_alignment_error(&config);
    let tilt_arcsec = [error[(0, 2)] / ARCSEC, error[(1, 2)] / ARCSEC];
    for (axis, (tilt, expected)) in tilt_arcsec.iter().zip([-ETA_ARCSEC, -XI_ARCSEC]).enumerate() {
        assert!((tilt - expected).abs() < 0.3, "tilt[{axis}] {tilt} arcsec, expected {expected} arcsec");
    }
}

/// One pass of the filter on the short scheme, with a single injected accelerometer
/// bias: it finds that bias and nothing else of note.
#[test]
fn filter_estimates_a_single_injected_bias() {
    let mut config = Config::from_toml_str(
        "scheme = \"schemes/short.toml\"\n[site]\nlatitude_deg = 34.0\n[navigation]\nalignment = \"analytic\"\n[calibration]\npasses = 1\n",
        &config_path("inline.toml"),
    )
    .unwrap();
    config.errors.accel_bias_ug = [0.0, 120.0, 0.0];
    let raw: Vec<_> = config.simulator().unwrap().collect();
    let calibration = sinscal_pipeline::host::in_process::calibrate(&raw, sinscal::calibration::Calibration::from_config(&config).unwrap()).unwrap();
    let estimate = calibration.estimate();
    let bias = estimate.accel_bias_ug[1];
    assert!((bias - 120.0).abs() < 0.5, "Ba_y = {bias} ug");
    let others = SensorErrors::from_parameters(&ParameterSet { accel_bias_ug: [estimate.accel_bias_ug[0], 0.0, estimate.accel_bias_ug[2]], ..estimate });
    assert!(others.accel_bias_m_per_s2.amax() < 0.5 * MICRO_G, "{estimate:?}");
    assert!(others.gyro_bias_rad_per_s.amax() < 1e-3 * sinscal::maths::units::DEG_PER_H, "{estimate:?}");
}

#[test]
fn bad_configs_name_the_field() {
    let path = config_path("inline.toml");
    let cases = [
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 95.0\n", "site.latitude_deg"),
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 30.0\nflavour = 1\n", "flavour"),
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = \"north\"\n", "latitude_deg"),
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 30.0\n[noise]\narw_deg_per_sqrt_h = -1.0\n", "noise.arw_deg_per_sqrt_h"),
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 30.0\n[calibration]\npasses = 0\n", "calibration.passes"),
        ("scheme = \"schemes/missing.toml\"\n[site]\nlatitude_deg = 30.0\n", "missing.toml"),
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 30.0\ngravity_m_s2 = 980.0\n", "site.gravity_m_s2"),
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 30.0\ngravity_anomaly_ug = 5000.0\n", "site.gravity_anomaly_ug"),
        ("scheme = \"schemes/paper.toml\"\n[site]\nlatitude_deg = 30.0\nsimulated_deflection_arcsec = [0.0, 400.0]\n", "site.simulated_deflection_arcsec[1]"),
    ];
    for (text, field) in cases {
        let message = Config::from_toml_str(text, &path).unwrap_err().to_string();
        assert!(message.contains(field) && message.contains("inline.toml"), "{message}");
    }
}

/// The gravity navigation runs on: normal gravity unless the config gives the site's, and a
/// gravity given outside the file (command line, recording header) over both; never the
/// simulator's anomaly. Alignment and mechanization take it from `Config::earth`.
#[test]
fn the_gravity_used_is_the_one_given_never_the_simulated_truth() {
    let text = "scheme = \"schemes/short.toml\"\n[site]\nlatitude_deg = 34.0\nheight_m = 400.0\ngravity_anomaly_ug = 60.0\n";
    let mut config = Config::from_toml_str(text, &config_path("inline.toml")).unwrap();
    let normal = sinscal::maths::earth::Earth::at(34.0 * DEG, 400.0).gravity_m_per_s2;
    assert_eq!((config.gravity().m_s2, config.gravity().source), (normal, GravitySource::NormalFormula));
    assert_eq!(config.earth().gravity_m_per_s2, normal, "the simulated anomaly reached navigation");
    let true_force = config.trajectory().unwrap().rest_force_n;
    assert!((true_force.z - normal - 60.0 * MICRO_G).abs() < 1e-12, "the simulated site is normal + anomaly");
    config.site.gravity_m_s2 = Some(9.7964);
    assert_eq!((config.gravity().m_s2, config.gravity().source), (9.7964, GravitySource::Config));
    config.set_gravity(9.7966, GravitySource::CommandLine).unwrap();
    assert_eq!((config.gravity().m_s2, config.gravity().source), (9.7966, GravitySource::CommandLine));
    assert_eq!(config.earth().gravity_m_per_s2, 9.7966);
    let message = config.set_gravity(9.0, GravitySource::RecordingHeader).unwrap_err().to_string();
    assert!(message.contains("recording header") && message.contains("normal gravity"), "{message}");
}

/// Accelerometers that read in g while declared m/s^2 (the short scheme, through the
/// library): the filter diverges in the first pass, and the run stops with an error that
/// names the pass and the data time instead of giving estimates around 1e13.
#[test]
fn accelerometers_in_g_read_as_m_per_s2_stop_the_run() {
    let config = Config::from_file(&config_path("short.toml")).unwrap();
    let in_g: Vec<_> = config
        .simulator()
        .unwrap()
        .map(|mut sample| {
            sample.dvel_m_per_s = sample.dvel_m_per_s.map(|v| v / sinscal::maths::units::STANDARD_GRAVITY_M_PER_S2);
            sample
        })
        .collect();
    let error = sinscal_pipeline::host::in_process::calibrate(&in_g, sinscal::calibration::Calibration::from_config(&config).unwrap()).unwrap_err();
    let message = error.root().to_string();
    let sinscal_pipeline::protocol::ProtocolError::Diverged(diverged) = error.root() else { panic!("not a divergence: {message}") };
    assert_eq!(diverged.pass, 0, "{message}");
    assert!(message.contains("diverged in pass 1 at data time") && message.contains("units"), "{message}");
}
