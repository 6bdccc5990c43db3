//! `sinscal latency`: the pipeline paced in real time, per-hop, per-stage and end-to-end latency.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::options::overrides::ConfigOverrides;
use crate::options::transport::Transport;
use crate::service::pipeline_run::{self, PipelineRun, Source};
use crate::service::realtime::RtCli;
use sinscal::calibration::passes::Passes;
use sinscal::calibration::Calibration;
use sinscal::report::LatencySummary;
use sinscal_pipeline::host::threads::{self, ThreadsOptions};
use sinscal_pipeline::protocol::{baseline_hop, write_hlog, Pacing, Silent, Simulated};

use crate::outputs::tables::*;

#[derive(Args)]
pub struct LatencyArgs {
    /// Sample rate, Hz: the source publishes one sample per period.
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Length of the run, s.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// How the stages exchange samples (iceoryx2 or threads).
    #[arg(long, value_enum, default_value_t = Transport::Iceoryx2)]
    transport: Transport,
    /// Run configuration (TOML); its sample rate is replaced by --rate-hz.
    #[arg(long, default_value = "config/swing.toml")]
    config: PathBuf,
    /// Write the latency result (JSON) here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the HdrHistogram interval log here.
    #[arg(long)]
    hlog: Option<PathBuf>,
    /// iceoryx2: write each late sample's stamps here (one tab-separated line each:
    /// `seq pass` and every stage's in/out `CLOCK_MONOTONIC` ns), for `benches/rt_trace.sh`.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// iceoryx2: busy-poll instead of sleeping on events.
    #[arg(long)]
    spin: bool,
    /// iceoryx2: name the pipeline (default: one of this process), e.g. to watch it with
    /// `sinscal monitor` or bridge it with `sinscal-bridge`.
    #[arg(long)]
    pipeline: Option<String>,
    #[command(flatten)]
    rt: RtCli,
}

/// Alignment window of a latency run: long enough to align, short enough that most of
/// the run exercises navigation and the filter.
pub const LATENCY_ALIGN_FRACTION: f64 = 0.1;

/// The `sinscal latency` result.
#[derive(serde::Serialize)]
pub struct LatencyResult {
    rate_hz: f64,
    seconds: f64,
    transport: String,
    samples: u64,
    late_samples: u64,
    late_threshold_ns: u64,
    latency_ns: BTreeMap<String, LatencySummary>,
}

pub fn latency(args: LatencyArgs) -> Result<()> {
    check_writable("--json", args.json.as_deref())?;
    check_writable("--hlog", args.hlog.as_deref())?;
    check_writable("--trace", args.trace.as_deref())?;
    if !(args.rate_hz.is_finite() && (1.0..=20_000.0).contains(&args.rate_hz)) {
        bail!("--rate-hz {}: must be in [1, 20000]", args.rate_hz);
    }
    if !(args.seconds.is_finite() && args.seconds >= 1.0 && args.seconds <= 3600.0) {
        bail!("--seconds {}: must be in [1, 3600]", args.seconds);
    }
    let overrides = ConfigOverrides {
        passes: Some(Passes::Fixed(1)),
        sample_rate_hz: Some(args.rate_hz),
        align_seconds: Some(args.seconds * LATENCY_ALIGN_FRACTION),
        ..ConfigOverrides::default()
    };
    let config = overrides.load(&args.config)?;
    let samples = (args.rate_hz * args.seconds).round() as u64;
    if samples > config.simulator()?.sample_count() {
        bail!("--seconds {}: longer than the scheme of {}", args.seconds, args.config.display());
    }
    let period_us = 1e6 / args.rate_hz;
    let (latency_ns, late_samples, baseline_hop) = match args.transport {
        Transport::Iceoryx2 => {
            let outcome = pipeline_run::run(&PipelineRun {
                source: Source::Simulator,
                record: None,
                config: args.config.clone(),
                overrides,
                passes: Passes::Fixed(1),
                precalibrates: sinscal::calibration::Calibration::precalibrates(&config),
                pipeline: args.pipeline.clone(),
                spin: args.spin,
                max_samples: Some(samples),
                pace_hz: Some(args.rate_hz),
                baseline: true,
                late_threshold_us: Some(period_us),
                hlog: args.hlog.clone(),
                late_trace: args.trace.clone(),
                progress: None,
                samples_per_pass: samples,
                history: None,
                rt: args.rt.request()?,
            })?;
            let baseline = outcome.baseline.context("the baseline hop reported nothing")?;
            (outcome.result.latency_ns, outcome.result.late_samples.unwrap_or(0), baseline.hop)
        }
        Transport::Threads if args.trace.is_some() => bail!("--trace applies to --transport iceoryx2 only (one process per stage)"),
        Transport::Threads if args.rt.rt => bail!("--rt applies to --transport iceoryx2 only (one process per stage)"),
        Transport::Threads => {
            let mut source = Simulated::new(config.simulator()?, Some(samples));
            let options =
                ThreadsOptions { pacing: Pacing::RealTime { rate_hz: args.rate_hz }, baseline: true, late_threshold: Some(Duration::from_secs_f64(period_us * 1e-6)) };
            let (mut outcome, baseline) = threads::run(&mut source, config.navigator_settings()?, Calibration::from_config(&config)?, options, &mut Silent)?;
            if let Some(path) = &args.hlog {
                write_hlog(path, &mut outcome.latency)?;
            }
            let baseline = baseline.context("the baseline hop reported nothing")?;
            let hop = baseline_hop(&baseline);
            (outcome.latency.report().0, outcome.late_samples, hop)
        }
        Transport::InProcess => bail!("--transport in-process has no hops to measure: use iceoryx2 or threads"),
    };
    let mut latency_ns = latency_ns;
    latency_ns.insert("baseline_hop".to_string(), baseline_hop);
    let result = LatencyResult {
        rate_hz: args.rate_hz,
        seconds: args.seconds,
        transport: args.transport.name().to_string(),
        samples,
        late_samples,
        late_threshold_ns: (period_us * 1e3) as u64,
        latency_ns,
    };
    println!(
        "{} Hz for {} s over {}: {} samples, {} later than one period ({:.0} us) end to end",
        result.rate_hz, result.seconds, result.transport, result.samples, result.late_samples, period_us
    );
    print_stdout(&latency_text(&result.latency_ns, Some(&baseline_hop)))?;
    if let Some(path) = args.json {
        sinscal::output_file::write_output(&path, serde_json::to_string_pretty(&result)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
