//! `sinscal calibrate --replay FILE --scheme detect` (or `--poses LIST.json`): a recording
//! calibrated from its still poses, no scheme needed. The grade is found from the data; a
//! MEMS grade is fitted from the poses ([`sinscal::calibration::multipose`]); navigation and
//! tactical grades go on to the systematic filter, as without `--scheme`.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;

use sinscal::calibration::grade::{self, Grade};
use sinscal::calibration::multipose::{self, MultiPoseError, MultiPoseFit, MultiPoseSettings, G_SENSITIVITY_AT, PARAMETER_COUNT, PARAMETER_NAMES};
use sinscal::calibration::poses::{self, DetectionSettings, Pose};
use sinscal::maths::earth::{height_in_range, latitude_in_range, HEIGHT_RANGE_REASON, LATITUDE_RANGE_REASON};
use sinscal::maths::earth::{normal_gravity_m_s2, Gravity, GravitySource, MAX_GRAVITY_ANOMALY_M_S2};
use sinscal::maths::units::{ARCSEC, DEG, DEG_PER_H, MICRO_G, MICRO_S2_PER_M, PPM, STANDARD_GRAVITY_M_PER_S2};
use sinscal::model::covariance::ResultCovariance;
use sinscal::model::errors::{self, ParameterSet, G_SENSITIVITY_UNIT};
use sinscal::model::thermal::TemperatureSpan;
use sinscal::recording::RecordingMetadata;
use sinscal::report::CalibrationResult;
use sinscal::stages::messages::ImuSample;

use crate::options::recording::ReadArgs;

/// `--scheme`: how the poses and the motion between them are known.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SchemeArg {
    /// Found in the data: the still poses and the motion between them.
    Detect,
}

/// `--grade`: the IMU's grade, when the one found from the data is not wanted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum GradeArg {
    Mems,
    Tactical,
    Navigation,
}

impl From<GradeArg> for Grade {
    fn from(g: GradeArg) -> Grade {
        match g {
            GradeArg::Mems => Grade::Mems,
            GradeArg::Tactical => Grade::Tactical,
            GradeArg::Navigation => Grade::Navigation,
        }
    }
}

/// What the pose-based path decided: a finished MEMS result, or the grade that goes on to the filter.
pub enum Outcome {
    Fitted(Box<CalibrationResult>),
    Filter(Vec<String>),
}

/// The site gravity for the fit: given, else normal gravity at a given site, else standard gravity.
/// The gravity the fit holds `|f|` to: the one given, else the recording's, else normal gravity
/// at the site (given or the recording's; standard gravity where no site is known), with the
/// same range checks as a replay's site and gravity.
fn gravity_of(request: &PoseRequest, recording: &RecordingMetadata) -> Result<Gravity> {
    let latitude_deg = request.latitude_deg.or(recording.latitude_deg);
    let height_m = request.height_m.or(recording.height_m).unwrap_or(0.0);
    if let Some(latitude) = latitude_deg.filter(|l| !latitude_in_range(*l)) {
        bail!("--latitude {latitude}: {LATITUDE_RANGE_REASON}");
    }
    if !height_in_range(height_m) {
        bail!("--height {height_m}: {HEIGHT_RANGE_REASON}");
    }
    let chosen = request.gravity_m_s2.map(|g| (g, GravitySource::CommandLine)).or(recording.gravity_m_s2.map(|g| (g, GravitySource::RecordingHeader)));
    let Some(latitude_deg) = latitude_deg else {
        let (m_s2, source) = chosen.unwrap_or((STANDARD_GRAVITY_M_PER_S2, GravitySource::NormalFormula));
        return Ok(Gravity { m_s2, source, normal_m_s2: STANDARD_GRAVITY_M_PER_S2 });
    };
    let normal = normal_gravity_m_s2(latitude_deg * DEG, height_m);
    let (m_s2, source) = chosen.unwrap_or((normal, GravitySource::NormalFormula));
    if (m_s2 - normal).abs() > MAX_GRAVITY_ANOMALY_M_S2 {
        bail!("gravity {m_s2} m/s^2 ({source}): must be within {MAX_GRAVITY_ANOMALY_M_S2} m/s^2 (1000 mGal) of normal gravity at the site, {normal:.6} m/s^2");
    }
    Ok(Gravity { m_s2, source, normal_m_s2: normal })
}

/// The request of the pose-based path.
pub struct PoseRequest<'a> {
    pub recording: &'a Path,
    pub read: &'a ReadArgs,
    pub poses: Option<&'a Path>,
    pub grade: Option<GradeArg>,
    pub latitude_deg: Option<f64>,
    pub height_m: Option<f64>,
    pub gravity_m_s2: Option<f64>,
}

/// Find the poses and the grade; fit a MEMS grade.
pub fn run(request: &PoseRequest, say: &mut dyn FnMut(&str)) -> Result<Outcome> {
    let started = Instant::now();
    let origin = request.recording.display().to_string();
    let recording = crate::service::replay::load(request.recording, request.read)?;
    let samples: &[ImuSample] = &recording.samples;
    let poses: Vec<Pose> = match request.poses {
        None => poses::detect(samples, &DetectionSettings::default(), &origin)?,
        Some(list) => {
            let text = std::fs::read_to_string(list).with_context(|| format!("cannot read the section list {}", list.display()))?;
            poses::from_section_list(&text, &list.display().to_string(), samples)?
        }
    };
    let how = if request.poses.is_some() { "from the section list" } else { "found in the data" };
    let dt = poses::median_interval_s(samples).unwrap_or(0.0);
    say(&format!("sinscal: {} still poses {how}: {}", poses.len(), spans(&poses, dt)));
    let found = grade::of_poses(samples, &poses);
    let grade = match request.grade {
        Some(g) => {
            say(&format!("sinscal: grade {} (--grade; the data look {}: {})", Grade::from(g).name(), found.grade.name(), found.reason));
            Grade::from(g)
        }
        None => {
            say(&format!("sinscal: grade {} (found from the data: {}; --grade overrides)", found.grade.name(), found.reason));
            found.grade
        }
    };
    if grade != Grade::Mems {
        return Ok(Outcome::Filter(vec![format!("grade {}: the systematic filter with the Earth rate, as without --scheme", grade.name())]));
    }
    let gravity = gravity_of(request, &recording.metadata)?;
    let settings = MultiPoseSettings { gravity_m_per_s2: gravity.m_s2, gyro_g_sensitivity: true, poses_still_for_gyros: true };
    let fit = match multipose::fit(samples, &poses, &settings) {
        // Too few poses with quiet gyros: a hand-placed MEMS sensor's gyros may wobble while
        // its specific force holds still. The accelerometers alone then find the poses (as
        // imu_tk does), said so; never when the user gave the poses.
        Err(too_few @ (MultiPoseError::TooFewResiduals { .. } | MultiPoseError::TooFewPoses { .. })) if request.poses.is_none() => {
            let accel_only = poses::detect(samples, &DetectionSettings { gyros_judge: false, ..DetectionSettings::default() }, &origin)?;
            if accel_only.len() <= poses.len() {
                return Err(anyhow::Error::new(too_few).context(format!("{origin}: the multi-pose fit")));
            }
            say(&format!(
                "sinscal: {too_few}; the accelerometers alone find {} still poses (the gyros move in some of them, so the gyro bias and the carried gravity are judged over a wobble): {}",
                accel_only.len(),
                spans(&accel_only, dt)
            ));
            multipose::fit(samples, &accel_only, &MultiPoseSettings { poses_still_for_gyros: false, ..settings })
        }
        other => other,
    }
    .with_context(|| format!("{origin}: the multi-pose fit"))?;
    say(&format!(
        "sinscal: multi-pose fit over {} poses (no Earth rate: a MEMS gyro cannot see it): rms |f| - g {:.5} m/s^2, still rate {:.4} deg/s, gravity carried {:.3} deg",
        fit.poses,
        fit.residual_rms[0],
        fit.residual_rms[1] / DEG,
        fit.residual_rms[2] / DEG
    ));
    let mut result = result_of(&fit, samples, gravity);
    result.wall_seconds = started.elapsed().as_secs_f64();
    Ok(Outcome::Fitted(Box::new(result)))
}

/// The poses' time spans as said to the user (`0.2-37.4 s, ...`), `dt` the sample interval.
fn spans(poses: &[Pose], dt: f64) -> String {
    poses.iter().map(|p| format!("{:.1}-{:.1} s", p.start as f64 * dt, p.end as f64 * dt)).collect::<Vec<_>>().join(", ")
}

/// Each fit parameter's result unit (SI per result unit).
fn unit_of(k: usize) -> f64 {
    match PARAMETER_NAMES[k].split('_').next() {
        Some("Ba") => MICRO_G,
        Some("Ka") | Some("Kg") => PPM,
        Some("Ma") | Some("Mg") => ARCSEC,
        Some("Da") => MICRO_S2_PER_M,
        Some("Bg") => DEG_PER_H,
        _ => G_SENSITIVITY_UNIT,
    }
}

/// The fit as an ordinary calibration result (result units); NOT CALIBRATED parameters are
/// zero, with the largest size the model describes as their sigma.
fn result_of(fit: &MultiPoseFit, samples: &[ImuSample], gravity: Gravity) -> CalibrationResult {
    let mut estimate = fit.errors.to_parameters();
    let sigma_si: [f64; PARAMETER_COUNT] = std::array::from_fn(|k| fit.covariance[(k, k)].max(0.0).sqrt());
    let mut sigma_24 = [0.0; 24];
    let names: Vec<&str> = errors::PARAMETER_NAMES.iter().map(|(n, _)| *n).collect();
    let mut observability = BTreeMap::new();
    let mut unobservable = Vec::new();
    for k in 0..PARAMETER_COUNT {
        let name = PARAMETER_NAMES[k];
        let position = names.iter().position(|n| *n == name);
        let unit_name = position.map_or("deg/h/g", |i| errors::PARAMETER_NAMES[i].1);
        let sigma = if fit.free[k] { sigma_si[k] / unit_of(k) } else { errors::model_limit(unit_name) };
        if let Some(i) = position {
            sigma_24[i] = sigma;
        }
        observability.insert(name.to_string(), if fit.free[k] { fit.observability[k] } else { 1.0 });
        if !fit.free[k] {
            unobservable.push(name.to_string());
        }
    }
    let g_rows = |m: &nalgebra::Matrix3<f64>| std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)] / G_SENSITIVITY_UNIT));
    let mut sigma = ParameterSet::from_array(&sigma_24);
    let g_free = fit.free[G_SENSITIVITY_AT..].iter().any(|f| *f);
    if g_free {
        estimate.gyro_g_sensitivity_deg_per_h_per_g = Some(g_rows(&fit.gyro_g_sensitivity));
        let g_sigma = nalgebra::Matrix3::from_fn(|i, j| {
            if fit.free[G_SENSITIVITY_AT + 3 * i + j] {
                sigma_si[G_SENSITIVITY_AT + 3 * i + j]
            } else {
                errors::model_limit("deg/h/g") * G_SENSITIVITY_UNIT
            }
        });
        sigma.gyro_g_sensitivity_deg_per_h_per_g = Some(g_rows(&g_sigma));
    }
    // The covariance over the fitted parameters, result units.
    let kept: Vec<usize> = (0..PARAMETER_COUNT).filter(|&k| fit.free[k]).collect();
    let covariance = ResultCovariance {
        parameters: kept.iter().map(|&k| PARAMETER_NAMES[k].to_string()).collect(),
        matrix: kept.iter().map(|&i| kept.iter().map(|&j| fit.covariance[(i, j)] / (unit_of(i) * unit_of(j))).collect()).collect(),
    };
    let data_seconds = samples.iter().map(|s| s.dt_s).sum();
    CalibrationResult {
        estimate,
        sigma,
        truth: None,
        passes: vec![estimate],
        samples: samples.len() as u64,
        data_seconds,
        wall_seconds: 0.0,
        transport: "none (multi-pose least squares in this process)".into(),
        latency_ns: BTreeMap::new(),
        late_samples: None,
        gravity: Some(gravity),
        covariance: Some(covariance),
        observability,
        unobservable,
        convergence: Vec::new(),
        online: None,
        temperature: TemperatureSpan::of(samples.iter().map(|s| s.temperature_c)),
        provenance: None,
        adequacy: None,
    }
}
