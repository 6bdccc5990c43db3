//! `sinscal calibrate`: the configured scheme simulated, or a recording, over any transport.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::args::{check_speed, AlignmentArg, ConfigOverrides, ReadArgs, SiteArgs, Transport};
use crate::replay::{self, ReplayRequest};
use crate::stages::{Replayed, SampleSource, Silent, Simulated};
use crate::supervise::{self, PipelineRun, Source};
use crate::threads::ThreadsOptions;
use sinscal::calibration::Calibration;
use sinscal::config::Config;
use sinscal::recording::RecordingReader;
use sinscal::report::CalibrationResult;

use crate::commands::output::*;

#[derive(Args)]
pub struct CalibrateArgs {
    /// Run configuration (TOML): the simulated case, or the filter tuning for a replay.
    #[arg(long, default_value = "config/swing.toml")]
    config: PathBuf,
    /// How the stages exchange samples.
    #[arg(long, value_enum, default_value_t = Transport::Iceoryx2)]
    transport: Transport,
    /// Number of passes (overrides the config).
    #[arg(long)]
    passes: Option<u32>,
    /// Write the result (SPEC section 8 schema) to this JSON file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// iceoryx2: pipeline name (default: unique to this run).
    #[arg(long)]
    pipeline: Option<String>,
    /// iceoryx2: busy-poll instead of sleeping on events.
    #[arg(long)]
    spin: bool,
    /// Write the latency histograms as an HdrHistogram interval log.
    #[arg(long)]
    hlog: Option<PathBuf>,
    /// iceoryx2: also record the raw samples to this file (sinscal-record).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Calibrate this recording (CSV or binary) instead of a simulation.
    #[arg(long)]
    replay: Option<PathBuf>,
    #[command(flatten)]
    read: ReadArgs,
    #[command(flatten)]
    site: SiteArgs,
    /// Replay: alignment window, s (default: the still stretch found in the data).
    #[arg(long)]
    align_seconds: Option<f64>,
    /// Replay: alignment method (default: inertial, which works on still and swinging bases).
    #[arg(long, value_enum)]
    alignment: Option<AlignmentArg>,
    /// Replay: angle random walk for the filter, deg/sqrt(h) (default: estimated from the data).
    #[arg(long)]
    arw: Option<f64>,
    /// Replay: velocity random walk for the filter, ug/sqrt(Hz) (default: estimated from the data).
    #[arg(long)]
    vrw: Option<f64>,
    /// Replay over iceoryx2: pace at the recorded rate, as a live IMU would.
    #[arg(long)]
    realtime: bool,
    /// With --realtime: this many times faster than recorded (0.001 to 10000; default 1).
    #[arg(long, requires = "realtime", allow_negative_numbers = true)]
    speed: Option<f64>,
}

/// What the run's data are. One value per run, so the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
pub enum Data {
    Simulated,
    Replayed { reader: RecordingReader, resolved: replay::ResolvedReplay },
}

pub fn calibrate(args: CalibrateArgs) -> Result<()> {
    let started = Instant::now();
    check_calibrate_options(&args)?;
    let speed = args.speed.unwrap_or(1.0);
    check_writable("--json", args.json.as_deref())?;
    check_writable("--hlog", args.hlog.as_deref())?;
    let data = match &args.replay {
        None => Data::Simulated,
        Some(path) => {
            let mut reader = replay::open(path, &args.read)?;
            let request = ReplayRequest {
                latitude: args.site.latitude,
                height: args.site.height,
                align_seconds: args.align_seconds,
                arw: args.arw,
                vrw: args.vrw,
                alignment: args.alignment,
                passes: args.passes,
                read: args.read.options()?,
                gravity: args.site.gravity,
            };
            let resolved = replay::resolve(path, &mut reader, &request)?;
            for line in &resolved.report {
                eprintln!("{line}");
            }
            Data::Replayed { reader, resolved }
        }
    };
    let overrides = match &data {
        Data::Simulated => ConfigOverrides { passes: args.passes, gravity: args.site.gravity, ..ConfigOverrides::default() },
        Data::Replayed { resolved, .. } => resolved.overrides.clone(),
    };
    let config = overrides.load(&args.config)?;
    if args.record.is_some() && args.transport != Transport::Iceoryx2 {
        bail!("--record taps the iceoryx2 raw link: use --transport iceoryx2, or `sinscal simulate` to write a recording");
    }
    if args.realtime && (args.replay.is_none() || args.transport != Transport::Iceoryx2) {
        bail!("--realtime paces a replay over iceoryx2: give --replay FILE and --transport iceoryx2");
    }
    // A simulated run knows its truth; the estimator never sees it.
    let truth = match &data {
        Data::Simulated => Some(config.errors),
        Data::Replayed { .. } => None,
    };
    let mut result = match args.transport {
        Transport::Iceoryx2 => {
            let (source, samples_per_pass) = match &data {
                Data::Simulated => (Source::Simulator, config.simulator()?.sample_count()),
                Data::Replayed { resolved, .. } => {
                    (Source::Replay { recording: resolved.recording.clone(), read: args.read.clone(), realtime: args.realtime, speed }, resolved.samples)
                }
            };
            let late_threshold_us = args.realtime.then(|| 1e6 / (config.sample_rate_hz * speed));
            let outcome = supervise::run(&PipelineRun {
                source,
                record: args.record.clone(),
                config: args.config.clone(),
                overrides,
                passes: config.calibration.passes,
                pipeline: args.pipeline.clone(),
                spin: args.spin,
                max_samples: None,
                pace_hz: None,
                baseline: false,
                late_threshold_us,
                hlog: args.hlog.clone(),
                show_progress: std::io::stderr().is_terminal(),
                samples_per_pass,
            })?;
            outcome.result
        }
        Transport::Threads | Transport::InProcess => {
            // Streamed for every pass (the simulator re-created, the file read again).
            let mut source: Box<dyn SampleSource> = match data {
                Data::Simulated => Box::new(Simulated::new(config.simulator()?, None)),
                Data::Replayed { reader, .. } => Box::new(Replayed::new(reader, None)),
            };
            calibrate_here(&config, source.as_mut(), args.transport, args.hlog.as_deref())?
        }
    };
    result.truth = truth;
    result.wall_seconds = started.elapsed().as_secs_f64();
    result.transport = args.transport.name().to_string();
    // This process knows where the gravity came from (a service only sees `--gravity`).
    result.gravity = Some(config.gravity());
    print_result(&result);
    if let Some(path) = args.json {
        let text = result.to_json()?;
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// Options that apply to one transport only are refused with another, not ignored.
pub fn check_calibrate_options(args: &CalibrateArgs) -> Result<()> {
    let iceoryx2_only = [("--pipeline", args.pipeline.is_some()), ("--spin", args.spin)];
    for (flag, given) in iceoryx2_only {
        if given && args.transport != Transport::Iceoryx2 {
            bail!("{flag} applies to --transport iceoryx2 only, not {}", args.transport.name());
        }
    }
    if args.hlog.is_some() && args.transport == Transport::InProcess {
        bail!("--hlog: --transport in-process has no hops to log: use iceoryx2 or threads");
    }
    if let Some(speed) = args.speed {
        check_speed(speed)?;
    }
    Ok(())
}

/// Calibrate the samples of `source` in this process, in one loop or one thread per stage.
pub fn calibrate_here(config: &Config, source: &mut dyn SampleSource, transport: Transport, hlog: Option<&Path>) -> Result<CalibrationResult> {
    let mut calibration = Calibration::from_config(config)?;
    if transport == Transport::Threads {
        let (outcome, _) = crate::threads::run(source, config.navigator_settings()?, calibration, ThreadsOptions::default(), &mut Silent)?;
        return outcome.into_result(transport.name(), hlog, false);
    }
    let (mut samples, mut data_seconds) = (0, 0.0);
    while !calibration.is_done() {
        let pass = calibration.passes_done() as u32;
        (samples, data_seconds) = (0, 0.0);
        let stream = source.pass(pass)?.inspect(|sample| {
            if let Ok(sample) = sample {
                samples += 1;
                data_seconds += sample.dt_s;
            }
        });
        let estimate = calibration.run_pass_streaming(stream).with_context(|| format!("calibration pass {} failed", pass + 1))?;
        calibration.end_pass(estimate)?;
    }
    Ok(CalibrationResult { samples, data_seconds, ..CalibrationResult::from_calibration(&calibration).context("no pass ran")? })
}
