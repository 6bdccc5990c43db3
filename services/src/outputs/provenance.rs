//! The provenance of a calibration result (the result's `provenance` object): what a reader of
//! the JSON needs to know where the numbers came from.

use std::path::Path;

use anyhow::Result;

use sinscal::config::{Config, ModelName};
use sinscal::model::thermal::MAX_THERMAL_ALIGNMENT_S;
use sinscal::report::{Provenance, ProvenanceAlignment, ProvenanceInput, ProvenanceNoise, ProvenanceSite};

use crate::outputs::result_file::sha256_file;

/// The paper's model the filter estimates.
pub const MODEL: &str = "paper-24: the 24 parameters of the sensor error model (Bg, Kg, Mg, Ba, Ka, Ma, Da), 33-state Kalman filter";

/// The model `config` has the filter estimate: the paper's, or the extended one, and the
/// Gauss-Markov bias states with their assumed instability when configured.
pub fn model_description(config: &Config) -> String {
    let model = match config.filter.model {
        ModelName::Paper => MODEL.to_string(),
        ModelName::Extended => {
            "extended-34: the paper's 24 and inner lever arms Lx, Ly, accelerometer delay tau, rotation-centre offset l, 43-state Kalman filter".into()
        }
    };
    let f = &config.filter;
    match f.bias_correlation_time_s {
        Some(tau) => format!(
            "{model}; plus 6 Gauss-Markov bias states (gyro {} deg/h, accelerometer {} ug, correlation {tau} s)",
            f.gyro_bias_instability_deg_per_h.unwrap_or(0.0),
            f.accel_bias_instability_ug.unwrap_or(0.0)
        ),
        None => model,
    }
}

/// What the command line gave for a replay (a simulated run gives nothing of it).
#[derive(Clone, Copy, Debug, Default)]
pub struct Given {
    pub align_seconds: bool,
    pub arw: bool,
    pub vrw: bool,
}

/// The provenance of a run on `config` (already carrying every override), from the
/// recording `recording` (with what the command line gave) or simulated.
pub fn provenance(config_path: &Path, config: &Config, recording: Option<(&Path, Given)>) -> Result<Provenance> {
    let config_sha256 = if config_path.is_file() { Some(sha256_file(config_path)?) } else { None };
    let input = match recording {
        Some((path, _)) => {
            ProvenanceInput { kind: "recording".into(), path: path.display().to_string(), sha256: Some(sha256_file(path)?), config: config_path.display().to_string() }
        }
        None => ProvenanceInput { kind: "simulation".into(), path: config_path.display().to_string(), sha256: config_sha256, config: config_path.display().to_string() },
    };
    let gravity = config.gravity();
    let settings = config.navigator_settings()?;
    let given = recording.map(|(_, given)| given);
    // With thermal states the default window is cut to `MAX_THERMAL_ALIGNMENT_S` (a replay's
    // found stretch by the replay, the scheme's dwell by the config).
    let thermal = config.filter.thermal && config.has_temperature();
    let cut = format!("cut to {MAX_THERMAL_ALIGNMENT_S} s with thermal states");
    let alignment_source = match given {
        Some(given) if given.align_seconds => "command line".to_string(),
        Some(_) if thermal && settings.align_seconds == MAX_THERMAL_ALIGNMENT_S => format!("found in the data (the still stretch before the first rotation), {cut}"),
        Some(_) => "found in the data (the still stretch before the first rotation)".to_string(),
        None if config.navigation.align_seconds.is_some() => "config [navigation] align_seconds".to_string(),
        None if thermal && config.timeline()?.initial_dwell_s() > MAX_THERMAL_ALIGNMENT_S => format!("the scheme's initial dwell, {cut}"),
        None => "the scheme's initial dwell".to_string(),
    };
    let tuning = config.estimator_settings().tuning;
    let noise_source = |given_here: bool, from_filter: Option<f64>, simulated: f64, value: f64, floor: f64| -> String {
        match given {
            Some(_) if given_here => "command line".into(),
            Some(_) if value <= floor => "the floor (the estimate from the still stretch was below it)".into(),
            Some(_) => "estimated from the still stretch (third differences)".into(),
            None if from_filter.is_some() => "config [filter]".into(),
            None if simulated > 0.0 => "config [noise] (the simulated IMU's)".into(),
            None => "the floor (noise-free data)".into(),
        }
    };
    let arw = tuning.arw_rad_per_sqrt_s / sinscal::maths::units::DEG_PER_SQRT_H;
    let vrw = tuning.vrw_m_per_s_per_sqrt_s / sinscal::maths::units::MICRO_G_PER_SQRT_HZ;
    let (arw_floor, vrw_floor) = (sinscal::config::FILTER_ARW_FLOOR_DEG_PER_SQRT_H, sinscal::config::FILTER_VRW_FLOOR_UG_PER_SQRT_HZ);
    let arw_source = noise_source(given.is_some_and(|g| g.arw), config.filter.arw_deg_per_sqrt_h, config.noise.arw_deg_per_sqrt_h, arw, arw_floor);
    let vrw_source = noise_source(given.is_some_and(|g| g.vrw), config.filter.vrw_ug_per_sqrt_hz, config.noise.vrw_ug_per_sqrt_hz, vrw, vrw_floor);
    Ok(Provenance {
        tool: "sinscal".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        command: std::env::args().collect(),
        input,
        site: ProvenanceSite { latitude_deg: config.site.latitude_deg, height_m: config.site.height_m, gravity_m_s2: gravity.m_s2, gravity_source: gravity.source },
        alignment: ProvenanceAlignment { method: settings.alignment, seconds: settings.align_seconds, source: alignment_source },
        noise: ProvenanceNoise {
            arw_deg_per_sqrt_h: arw,
            vrw_ug_per_sqrt_hz: vrw,
            source: if arw_source == vrw_source { arw_source } else { format!("ARW: {arw_source}; VRW: {vrw_source}") },
        },
        model: model_description(config),
        passes: config.calibration.passes,
    })
}
