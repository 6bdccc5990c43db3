//! `sinscal-bridge`: the live views of a running pipeline off the machine, on Zenoh.
//!
//! The bridge subscribes to a pipeline's live services on iceoryx2 (see
//! [`sinscal_pipeline::live`]: safe overflow, so the estimator never waits for the bridge) and
//! republishes every new sample on Zenoh, each sealed with the shared key of `--zenoh-key`
//! ([`crate::service::bridge::seal`]: only a holder of the key reads it, and a sample not sealed with it
//! is refused), the `body` of the sealed envelope being JSON (the serde form of the live types):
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
//!
//! Read-only for the network: the bridge declares no subscriber and no queryable, its
//! access control drops every put, delete, query and reply that comes in over TCP (so a
//! remote client cannot put a sample that the bridge would route to a monitor, nor query the
//! queryable zenoh's session keeps for itself on `@/<zid>/session/**`), and Zenoh's admin
//! space is off. The threat model is in
//! docs/src/bridge-security.md.

pub mod key;
pub mod seal;

use std::path::PathBuf;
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

use crate::service::bridge::key::ZenohKey;
use crate::service::bridge::seal::Sealer;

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

/// What the bridge's access control drops when it comes in over TCP: everything a remote
/// could write or ask, on every key expression including the admin space's `@/**`. Remote
/// monitors only declare subscribers, which stay allowed.
const BRIDGE_ACCESS_CONTROL: &str = r#"{
  enabled: true,
  default_permission: "allow",
  rules: [{
    id: "no-remote-writes-or-queries",
    messages: ["put", "delete", "query", "reply", "declare_queryable", "liveliness_query"],
    flows: ["ingress"],
    permission: "deny",
    key_exprs: ["**", "@/**"],
  }],
  subjects: [{ id: "tcp-peers", link_protocols: ["tcp"] }],
  policies: [{ rules: ["no-remote-writes-or-queries"], subjects: ["tcp-peers"] }],
}"#;

/// The Zenoh configuration of `role`, listening on `listen` and connecting to `connect`,
/// without multicast scouting (nothing is announced on the network beyond the endpoints) and
/// without the admin space; the bridge's with [`BRIDGE_ACCESS_CONTROL`].
pub fn zenoh_config(role: Role, listen: &[String], connect: &[String]) -> Result<zenoh::Config> {
    let mut config = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        config.insert_json5(key, &value).map_err(|e| anyhow!("{}", zenoh_error_text(&e))).with_context(|| format!("zenoh setting {key} = {value}"))
    };
    set("scouting/multicast/enabled", "false".into())?;
    set("adminspace/enabled", "false".into())?;
    set("listen/endpoints", endpoints(listen, "--zenoh-listen")?)?;
    match role {
        Role::Bridge => {
            set("mode", "\"peer\"".into())?;
            set("connect/endpoints", endpoints(connect, "--zenoh-connect")?)?;
            set("connect/timeout_ms", "0".into())?;
            set("connect/exit_on_failure", "false".into())?;
            set("access_control", BRIDGE_ACCESS_CONTROL.into())?;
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
        zenoh::config::EndPoint::try_from(endpoint.clone())
            .map_err(|e| anyhow!("{option} {endpoint:?}: not a Zenoh endpoint (e.g. tcp/127.0.0.1:7447): {}", zenoh_error_text(&e)))?;
    }
    Ok(serde_json::to_string(endpoints)?)
}

/// Opens a Zenoh session for `role`, the error naming the endpoints.
pub fn open_session(role: Role, listen: &[String], connect: &[String]) -> Result<zenoh::Session> {
    let config = zenoh_config(role, listen, connect)?;
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow!("{}", zenoh_error_text(&e)))
        .with_context(|| format!("opening a Zenoh session (listen {listen:?}, connect {connect:?})"))
}

/// A Zenoh error's text without the source locations zenoh writes into it (` at
/// /home/.../.cargo/registry/src/.../file.rs:123.`): they say nothing to a user.
pub fn zenoh_error_text(error: &dyn std::fmt::Display) -> String {
    let mut text = error.to_string();
    while let Some(rs) = text.find(".rs:") {
        let Some(at) = text[..rs].rfind(" at ") else { break };
        let digits = text[rs + 4..].find(|c: char| !c.is_ascii_digit()).map_or(text.len(), |end| rs + 4 + end);
        let end = if text[digits..].starts_with('.') { digits + 1 } else { digits };
        text.replace_range(at..end, "");
    }
    text
}

#[derive(Args, Clone, Debug)]
pub struct BridgeArgs {
    /// The pipeline to bridge (its `--pipeline` name).
    #[arg(long)]
    pub pipeline: String,
    /// The shared key file that seals every sample (required: nothing is sent in the clear).
    /// Make one with `sinscal zenoh-key new FILE` and give the same file to `sinscal monitor
    /// --zenoh-key`; it must be mode 0600 and yours.
    #[arg(long = "zenoh-key", value_name = "FILE")]
    pub key: PathBuf,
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
                .map_err(|e| anyhow!("{}", zenoh_error_text(&e)))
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
    /// Publishes `value` sealed by `sealer`; a failure is said, never fatal (the views are
    /// advisory).
    fn put<T: Serialize>(&mut self, sealer: &mut Sealer, publisher: &zenoh::pubsub::Publisher<'_>, value: &T) {
        let started = Instant::now();
        let outcome = sealer.seal(publisher.key_expr().as_str(), value).and_then(|sealed| publisher.put(sealed).wait().map_err(|e| anyhow!("{}", zenoh_error_text(&e))));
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
    let mut sealer = Sealer::new(&ZenohKey::read(&args.key).context("--zenoh-key")?)?;
    let session = open_session(Role::Bridge, &args.listen, &args.connect)?;
    let outlets = Outlets::new(&session, &pipeline)?;
    let options = IoxOptions::new().log_level(iceoryx2::prelude::LogLevel::Fatal).signal_handling(SignalHandling::Untouched);
    let env = IoxEnv::new(&pipeline, &options)?;
    let ctx = IpcContext::new(&env, OBSERVER_NODE)?;
    eprintln!(
        "sinscal-bridge: pipeline {pipeline} -> Zenoh {}/** sealed with the key {} (listen {:?}, connect {:?})",
        key(&pipeline, "").trim_end_matches('/'),
        args.key.display(),
        args.listen,
        args.connect
    );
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
            stats.put(&mut sealer, &outlets.health, &health);
            last_health = Some(health);
        }
        if let (Some(estimate), Some(_)) = (run.last.as_ref(), republish) {
            stats.put(&mut sealer, &outlets.estimate, estimate);
        }
        let mut ended = false;
        if let Some(subscriber) = &run.estimate {
            if let Some(estimate) = subscriber.latest()? {
                stats.put(&mut sealer, &outlets.estimate, &estimate);
                let header = estimate.header;
                run.last = Some(estimate);
                if !run.result_sent && header.passes > 0 && header.passes_done >= header.passes {
                    stats.put(&mut sealer, &outlets.result, &BridgeResult { pipeline: pipeline.to_string(), completed: true, estimate: run.last });
                    run.result_sent = true;
                }
            }
            let live = subscriber.has_publisher();
            ended = run.seen_publisher && !live;
            run.seen_publisher |= live;
        }
        if ended {
            if !run.result_sent {
                stats.put(&mut sealer, &outlets.result, &BridgeResult { pipeline: pipeline.to_string(), completed: false, estimate: run.last });
            }
            eprintln!("sinscal-bridge: pipeline {pipeline} ended; {} puts ({} failed), the longest took {} us", stats.puts, stats.failed, stats.longest.as_micros());
            if args.once {
                // Let the session flush the result before it closes.
                std::thread::sleep(Duration::from_millis(200));
                return Ok(());
            }
            run = Run::new();
            sealer.new_run()?;
        }
        std::thread::sleep(republish.map_or(POLL, |every| every.min(POLL)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_error_text_drops_the_source_locations() {
        let text = "Can not create a new TCP listener bound to 127.0.0.1:7447: Address in use at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/zenoh-link-tcp-1.10.2/src/unicast.rs:412. - Caused by x at /a/b.rs:7.";
        assert_eq!(zenoh_error_text(&text), "Can not create a new TCP listener bound to 127.0.0.1:7447: Address in use - Caused by x");
        assert_eq!(zenoh_error_text(&"no location here: a.rs"), "no location here: a.rs");
    }

    #[test]
    fn the_bridge_configuration_parses_with_its_access_control_and_no_admin_space() {
        let config = zenoh_config(Role::Bridge, &["tcp/127.0.0.1:7447".into()], &[]).unwrap();
        assert_eq!(config.get_json("adminspace/enabled").unwrap(), "false");
        assert_eq!(config.get_json("access_control/enabled").unwrap(), "true");
        assert_eq!(zenoh_config(Role::Monitor, &[], &["tcp/127.0.0.1:7447".into()]).unwrap().get_json("adminspace/enabled").unwrap(), "false");
    }
}
