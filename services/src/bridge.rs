//! `sinscal-bridge`: the live views of a running pipeline off the machine, on Zenoh.
//!
//! The bridge subscribes to a pipeline's live services on iceoryx2 (see
//! [`sinscal_pipeline::live`]: safe overflow, so the estimator never waits for the bridge) and
//! republishes every new sample on Zenoh, as JSON (the serde form of the live types):
//!
//! | key expression | payload |
//! |---|---|
//! | `sinscal/<pipeline>/estimate` | a [`LiveEstimate`]: `header`, `data_time_s`, `estimate` and `sigma` (24 each, `PARAMETER_NAMES` order, report units) |
//! | `sinscal/<pipeline>/health` | a [`Health`]: `header`, `samples_done`, `samples_per_pass`, `late_samples`, `late_threshold_ns`, `series` (the 7 of `HEALTH_SERIES`, percentiles in ns) |
//! | `sinscal/<pipeline>/result` | a [`BridgeResult`], once per run: the final estimate when the last pass is done, or `completed: false` when the pipeline went away before |
//!
//! Every Zenoh publisher uses congestion control Drop: a slow, stalled or vanished remote
//! loses samples (the next estimate replaces them) and never holds the bridge, and the bridge
//! cannot hold the pipeline whatever Zenoh does.

use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};
use sinscal_pipeline::iox::{IoxEnv, IoxOptions, SignalHandling};
use sinscal_pipeline::live::{Health, LiveEstimate, LiveSubscriber, ESTIMATE_LINK, HEALTH_LINK, OBSERVER_NODE};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::transport::ipc::IpcContext;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// First chunk of every key expression the bridge publishes.
pub const KEY_ROOT: &str = "sinscal";
/// How often the bridge looks for new live samples (the estimator publishes about 1 Hz; a
/// short poll catches the final estimate before the estimator's process goes).
const POLL: Duration = Duration::from_millis(10);

/// The key expression of `topic` (`estimate`, `health`, `result`) of `pipeline`.
pub fn key(pipeline: &PipelineName, topic: &str) -> String {
    format!("{KEY_ROOT}/{pipeline}/{topic}")
}

/// The end of a run, on `sinscal/<pipeline>/result`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BridgeResult {
    /// The pipeline's name.
    pub pipeline: String,
    /// True when every configured pass finished (`estimate` is then the calibration's result).
    pub completed: bool,
    /// The last estimate the bridge saw (the final one when `completed`).
    pub estimate: Option<LiveEstimate>,
}

/// How a Zenoh session takes part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The bridge: a peer that listens for monitors and keeps retrying its `connect`
    /// endpoints in the background (a router that is not there yet never holds it).
    Bridge,
    /// A monitor: a client of one endpoint, refused at once when nobody answers there.
    Monitor,
}

/// The Zenoh configuration of `role`, listening on `listen` and connecting to `connect`,
/// without multicast scouting (nothing is announced on the network beyond the endpoints).
pub fn zenoh_config(role: Role, listen: &[String], connect: &[String]) -> Result<zenoh::Config> {
    let mut config = zenoh::Config::default();
    let mut set = |key: &str, value: String| config.insert_json5(key, &value).map_err(|e| anyhow!("{e}")).with_context(|| format!("zenoh setting {key} = {value}"));
    set("scouting/multicast/enabled", "false".into())?;
    set("listen/endpoints", endpoints(listen, "--zenoh-listen")?)?;
    match role {
        Role::Bridge => {
            set("mode", "\"peer\"".into())?;
            set("connect/endpoints", endpoints(connect, "--zenoh-connect")?)?;
            set("connect/timeout_ms", "0".into())?;
            set("connect/exit_on_failure", "false".into())?;
        }
        Role::Monitor => {
            set("mode", "\"client\"".into())?;
            set("connect/endpoints", endpoints(connect, "--zenoh")?)?;
        }
    }
    Ok(config)
}

/// `endpoints` as a JSON list, each checked to be a Zenoh endpoint (`tcp/HOST:PORT`, ...).
fn endpoints(endpoints: &[String], option: &str) -> Result<String> {
    for endpoint in endpoints {
        zenoh::config::EndPoint::try_from(endpoint.clone()).map_err(|e| anyhow!("{option} {endpoint:?}: not a Zenoh endpoint (e.g. tcp/127.0.0.1:7447): {e}"))?;
    }
    Ok(serde_json::to_string(endpoints)?)
}

/// Opens a Zenoh session for `role`, the error naming the endpoints.
pub fn open_session(role: Role, listen: &[String], connect: &[String]) -> Result<zenoh::Session> {
    let config = zenoh_config(role, listen, connect)?;
    zenoh::open(config).wait().map_err(|e| anyhow!("{e}")).with_context(|| format!("opening a Zenoh session (listen {listen:?}, connect {connect:?})"))
}

#[derive(Args, Clone, Debug)]
pub struct BridgeArgs {
    /// The pipeline to bridge (its `--pipeline` name).
    #[arg(long)]
    pub pipeline: String,
    /// Zenoh endpoint to listen on for remote monitors, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long = "zenoh-listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh endpoint (a router or a peer) to connect to, e.g. tcp/10.0.0.2:7447 (repeatable).
    #[arg(long = "zenoh-connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Exit when the pipeline's run ends (default: wait for the next run of the same name).
    #[arg(long)]
    pub once: bool,
    /// Also put the latest estimate and health again at this rate, Hz (a load for
    /// `benches/zenoh_stall.sh`: fills a stalled remote's buffers in seconds).
    #[arg(long, hide = true)]
    pub republish_hz: Option<f64>,
}

/// One Zenoh publisher per topic, all with congestion control Drop.
struct Outlets<'a> {
    estimate: zenoh::pubsub::Publisher<'a>,
    health: zenoh::pubsub::Publisher<'a>,
    result: zenoh::pubsub::Publisher<'a>,
}

impl<'a> Outlets<'a> {
    fn new(session: &'a zenoh::Session, pipeline: &PipelineName) -> Result<Self> {
        let declare = |topic: &str| {
            session
                .declare_publisher(key(pipeline, topic))
                .congestion_control(CongestionControl::Drop)
                .wait()
                .map_err(|e| anyhow!("{e}"))
                .with_context(|| format!("declaring the Zenoh publisher {}", key(pipeline, topic)))
        };
        Ok(Outlets { estimate: declare("estimate")?, health: declare("health")?, result: declare("result")? })
    }
}

/// How the bridge's puts went: with congestion control Drop none of them may wait for a
/// slow remote, so the longest one stays short however long a subscriber stalls.
#[derive(Default)]
struct PutStats {
    puts: u64,
    failed: u64,
    longest: Duration,
}

impl PutStats {
    /// Publishes `value` as JSON; a failure is said, never fatal (the views are advisory).
    fn put<T: Serialize>(&mut self, publisher: &zenoh::pubsub::Publisher<'_>, value: &T) {
        let started = Instant::now();
        let outcome = serde_json::to_vec(value).map_err(anyhow::Error::from).and_then(|json| publisher.put(json).wait().map_err(|e| anyhow!("{e}")));
        self.longest = self.longest.max(started.elapsed());
        self.puts += 1;
        if let Err(error) = outcome {
            self.failed += 1;
            tracing::warn!("sinscal-bridge: {} not sent: {error:#}", publisher.key_expr());
        }
    }
}

/// The live subscriptions of one run, opened once the estimator has created them.
struct Run {
    estimate: Option<LiveSubscriber<LiveEstimate>>,
    health: Option<LiveSubscriber<Health>>,
    last: Option<LiveEstimate>,
    seen_publisher: bool,
    result_sent: bool,
}

impl Run {
    fn new() -> Self {
        Run { estimate: None, health: None, last: None, seen_publisher: false, result_sent: false }
    }
}

/// Runs the bridge until the pipeline ends (`--once`) or for ever.
pub fn run(args: BridgeArgs) -> Result<()> {
    let pipeline = PipelineName::new(&args.pipeline).context("--pipeline")?;
    if args.listen.is_empty() && args.connect.is_empty() {
        anyhow::bail!("give --zenoh-listen ENDPOINT (remote monitors connect here) or --zenoh-connect ENDPOINT (a router or peer)");
    }
    let session = open_session(Role::Bridge, &args.listen, &args.connect)?;
    let outlets = Outlets::new(&session, &pipeline)?;
    let options = IoxOptions::new().log_level(iceoryx2::prelude::LogLevel::Fatal).signal_handling(SignalHandling::Untouched);
    let env = IoxEnv::new(&pipeline, &options)?;
    let ctx = IpcContext::new(&env, OBSERVER_NODE)?;
    eprintln!("sinscal-bridge: pipeline {pipeline} -> Zenoh {}/** (listen {:?}, connect {:?})", key(&pipeline, "").trim_end_matches('/'), args.listen, args.connect);
    let mut run = Run::new();
    let mut stats = PutStats::default();
    let republish = args.republish_hz.filter(|hz| hz.is_finite() && *hz > 0.0).map(|hz| Duration::from_secs_f64(1.0 / hz));
    let mut last_health = None;
    loop {
        if run.estimate.is_none() {
            run.estimate = LiveSubscriber::open(ctx.node(), &pipeline, ESTIMATE_LINK)?;
        }
        if run.health.is_none() {
            run.health = LiveSubscriber::open(ctx.node(), &pipeline, HEALTH_LINK)?;
        }
        let fresh = run.health.as_ref().map(LiveSubscriber::latest).transpose()?.flatten();
        if let Some(health) = fresh.or(republish.and(last_health)) {
            stats.put(&outlets.health, &health);
            last_health = Some(health);
        }
        if let (Some(estimate), Some(_)) = (run.last.as_ref(), republish) {
            stats.put(&outlets.estimate, estimate);
        }
        let mut ended = false;
        if let Some(subscriber) = &run.estimate {
            if let Some(estimate) = subscriber.latest()? {
                stats.put(&outlets.estimate, &estimate);
                let header = estimate.header;
                run.last = Some(estimate);
                if !run.result_sent && header.passes > 0 && header.passes_done >= header.passes {
                    stats.put(&outlets.result, &BridgeResult { pipeline: pipeline.to_string(), completed: true, estimate: run.last });
                    run.result_sent = true;
                }
            }
            let live = subscriber.has_publisher();
            ended = run.seen_publisher && !live;
            run.seen_publisher |= live;
        }
        if ended {
            if !run.result_sent {
                stats.put(&outlets.result, &BridgeResult { pipeline: pipeline.to_string(), completed: false, estimate: run.last });
            }
            eprintln!("sinscal-bridge: pipeline {pipeline} ended; {} puts ({} failed), the longest took {} us", stats.puts, stats.failed, stats.longest.as_micros());
            if args.once {
                // Let the session flush the result before it closes.
                std::thread::sleep(Duration::from_millis(200));
                return Ok(());
            }
            run = Run::new();
        }
        std::thread::sleep(republish.map_or(POLL, |every| every.min(POLL)));
    }
}
