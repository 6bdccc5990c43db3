//! `sinscal noise FILE`: the overlapping Allan deviation of each sensor of a long still
//! recording and the noise terms read from it ([`sinscal::calibration::allan`]), for the
//! filter's tuning: a table, `--json OUT`, `--plot DIR` (log-log figures).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde_json::{json, Value};

use crate::options::recording::ReadArgs;
use crate::outputs::noise_units::{units, ACCEL_UNITS, GYRO_UNITS, SQRT_HOUR};
use crate::outputs::tables::{check_writable, check_writable_dir};
use sinscal::calibration::allan::{analyse, disturbance, SensorNoise, DISTURBANCE_SIGMAS};

#[derive(Args)]
pub struct NoiseArgs {
    /// A still recording (CSV or binary), an hour or more for the bias instability.
    file: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
    /// Write the figures and every curve (JSON) here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the Allan deviation figures (SVG and PNG, log-log) into this directory.
    #[arg(long)]
    plot: Option<PathBuf>,
}

fn optional(value: Option<f64>, scale: f64) -> Value {
    value.map_or(Value::Null, |v| json!(v * scale))
}

/// One sensor in the JSON: its terms in report units (the units in the key names) and its curve.
fn sensor_json(s: &SensorNoise) -> Value {
    let u = units(s.sensor);
    let t = &s.terms;
    let mut out = json!({
        u.white.2: t.white * u.white.0,
        format!("bias_instability_{}", u.rate.2): t.bias_instability * u.rate.0,
        "floor_tau_s": t.floor_tau_s,
        "floor_reached": t.floor_reached,
        "correlation_time_s": t.correlation_time_s,
        format!("gauss_markov_sigma_{}", u.rate.2): optional(t.gauss_markov_sigma, u.rate.0),
        u.walk.2: optional(t.rate_random_walk, u.walk.0),
        u.quantum.2: optional(t.quantization, u.quantum.0),
        "curve": s.curve.iter().map(|p| json!({"tau_s": p.tau_s, format!("adev_{}", u.rate.2): p.adev * u.rate.0, "clusters": p.clusters})).collect::<Vec<_>>(),
    });
    if s.sensor.starts_with("accel") {
        // VRW in the navigation unit too: (m/s)/sqrt(s) x 60 = (m/s)/sqrt(h).
        out["vrw_m_per_s_per_sqrt_h"] = json!(t.white * SQRT_HOUR);
    }
    out
}

/// RMS over three axes.
fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.collect();
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// The filter's Gauss-Markov keys when every sensor shows one: the RMS sigma of the gyros
/// (deg/h) and of the accelerometers (ug), and the median correlation time (the filter has one).
fn gauss_markov(sensors: &[SensorNoise]) -> Option<(f64, f64, f64)> {
    let sigmas: Option<Vec<f64>> = sensors.iter().map(|s| s.terms.gauss_markov_sigma.map(|v| v * units(s.sensor).rate.0)).collect();
    let mut times: Vec<f64> = sensors.iter().map(|s| s.terms.correlation_time_s).collect::<Option<_>>()?;
    let sigmas = sigmas?;
    times.sort_by(f64::total_cmp);
    Some((rms(sigmas[..3].iter().copied()), rms(sigmas[3..].iter().copied()), (times[2] + times[3]) / 2.0))
}

/// An averaging time as written in the table: whole seconds from 10 s, two significant
/// digits below (0.02, 1.5).
fn tau_text(tau_s: f64) -> String {
    if tau_s >= 10.0 {
        format!("{tau_s:.0}")
    } else {
        format!("{}", (tau_s * 100.0).round() / 100.0)
    }
}

fn text(value: Option<f64>, scale: f64) -> String {
    value.map_or("-".into(), |v| format!("{:.4}", v * scale))
}

pub fn run(args: NoiseArgs) -> Result<()> {
    check_writable("--json", args.json.as_deref())?;
    check_writable_dir("--plot", args.plot.as_deref())?;
    let options = args.read.options()?;
    let recording = sinscal::recording::read_recording(&args.file, &options)?;
    let sensors = analyse(&recording.samples).with_context(|| format!("{}", args.file.display()))?;
    println!(
        "{}: {} samples, {:.0} s at {} Hz; overlapping Allan deviation, {} to {:.0} s",
        args.file.display(),
        recording.samples.len(),
        recording.duration_s(),
        recording.metadata.sample_rate_hz,
        sensors[0].curve[0].tau_s,
        sensors[0].curve.last().map_or(0.0, |p| p.tau_s)
    );
    println!(
        "{:<8} {:>22} {:>18} {:>9} {:>12} {:>16} {:>22}",
        "sensor", "white (ARW / VRW)", "bias instability", "at tau s", "corr. time s", "Gauss-Markov", "rate random walk"
    );
    for s in &sensors {
        let (u, t) = (units(s.sensor), &s.terms);
        let floor = if t.floor_reached { tau_text(t.floor_tau_s) } else { format!(">{}", tau_text(t.floor_tau_s)) };
        println!(
            "{:<8} {:>22} {:>18} {:>9} {:>12} {:>16} {:>22}",
            s.sensor,
            format!("{:.5} {}", t.white * u.white.0, u.white.1),
            format!("{:.4} {}", t.bias_instability * u.rate.0, u.rate.1),
            floor,
            text(t.correlation_time_s, 1.0),
            format!("{} {}", text(t.gauss_markov_sigma, u.rate.0), u.rate.1),
            format!("{} {}", text(t.rate_random_walk, u.walk.0), u.walk.1),
        );
    }
    let arw = rms(sensors[..3].iter().map(|s| s.terms.white * GYRO_UNITS.white.0));
    let vrw = rms(sensors[3..].iter().map(|s| s.terms.white * ACCEL_UNITS.white.0));
    let mut filter = json!({"arw_deg_per_sqrt_h": arw, "vrw_ug_per_sqrt_hz": vrw});
    println!("bias instability: the curve's floor (its lowest point) / 0.664, at tau s; the plots mark the floor");
    let falling: Vec<&str> = sensors.iter().filter(|s| !s.terms.floor_reached).map(|s| s.sensor).collect();
    if !falling.is_empty() {
        println!(
            "floor not reached on {} ('>'): the curve still falls at the longest tau, so the figure is at most that (a longer record shows the floor; a Gauss-Markov bias, where one is seen, falls for ever past its hump: use its sigma and time)",
            falling.join(", ")
        );
    }
    let disturbed = disturbance(&recording.samples);
    if let Some(d) = &disturbed {
        println!(
            "disturbed record: {} of {} 1 s windows have a gyro's mean rate more than {DISTURBANCE_SIGMAS} robust sigmas from the median (largest {:.4} deg/s, {} at t = {:.0} s); \
             the bursts lift the curve and are not sensor noise: the figures are upper bounds, cut a quiet stretch for better ones",
            d.windows,
            d.of_windows,
            d.largest_rad_per_s.to_degrees(),
            d.sensor,
            d.time_s
        );
    }
    let mut keys = format!("arw_deg_per_sqrt_h = {arw:.5}, vrw_ug_per_sqrt_hz = {vrw:.3}");
    match gauss_markov(&sensors) {
        Some((gyro, accel, correlation)) => {
            keys += &format!(", gyro_bias_instability_deg_per_h = {gyro:.4}, accel_bias_instability_ug = {accel:.3}, bias_correlation_time_s = {correlation:.1}");
            filter["gyro_bias_instability_deg_per_h"] = json!(gyro);
            filter["accel_bias_instability_ug"] = json!(accel);
            filter["bias_correlation_time_s"] = json!(correlation);
        }
        None => keys += " (no Gauss-Markov bias seen on every sensor: leave the filter's bias-instability keys out)",
    }
    println!("for the filter (RMS over the axes), config [filter]: {keys}");
    if let Some(dir) = &args.plot {
        let written = crate::outputs::plots::write_allan(dir, &sensors)?;
        eprintln!("wrote {}", written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "));
    }
    if let Some(path) = &args.json {
        let mut by_sensor = serde_json::Map::new();
        for s in &sensors {
            by_sensor.insert(s.sensor.to_string(), sensor_json(s));
        }
        let out = json!({
            "recording": args.file.display().to_string(),
            "samples": recording.samples.len(),
            "sample_rate_hz": recording.metadata.sample_rate_hz,
            "duration_s": recording.duration_s(),
            "filter": filter,
            "disturbance": disturbed.map(|d| json!({
                "windows": d.windows,
                "of_windows": d.of_windows,
                "largest_deg_per_s": d.largest_rad_per_s.to_degrees(),
                "sensor": d.sensor,
                "time_s": d.time_s,
            })),
            "sensors": by_sensor,
        });
        sinscal::output_file::write_output(path, serde_json::to_string_pretty(&out)?).with_context(|| format!("--json {}: cannot write", path.display()))?;
    }
    Ok(())
}
