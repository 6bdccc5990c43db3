//! One bare iceoryx2 hop's latency at a fixed rate: publish -> receive, across processes.
//!
//! ```text
//! cargo run --release -p sinscal-pipeline --example hop_latency -- [--spin] [--rate HZ] [--seconds S]
//! ```
//!
//! The process re-executes itself as the receiver (`--child`), then publishes at `--rate`
//! (default 1000 Hz) for `--seconds` (default 10), stamping each message as it leaves; the
//! receiver stamps it on arrival and records the hop in a histogram, then prints the
//! summary as JSON, which the publisher prints as a table. By default the receiver sleeps in
//! an iceoryx2 WaitSet between messages; `--spin` busy-polls instead.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sinscal::stages::messages::ImuSample;
use sinscal_pipeline::iox::{IoxEnv, IoxOptions};
use sinscal_pipeline::latency::{LatencyRecorder, LatencyReport};
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::stamps::{StampSlot, Stamps};
use sinscal_pipeline::transport::ipc::IpcContext;
use sinscal_pipeline::transport::{Receiver, ReceiverOptions, Sender, SenderOptions, WaitMode};
use sinscal_pipeline::wire::{MessageKind, RawImuMsg};

const LINK: &str = "hop";
const STAGES: [&str; 2] = ["publisher", "subscriber"];
const DEFAULT_RATE_HZ: f64 = 1000.0;
const DEFAULT_SECONDS: f64 = 10.0;
const RECV_TIMEOUT: Duration = Duration::from_secs(10);

type BoxError = Box<dyn std::error::Error>;

struct Args {
    child: Option<PipelineName>,
    spin: bool,
    rate_hz: f64,
    seconds: f64,
}

fn parse_args() -> Result<Args, BoxError> {
    let mut args = Args { child: None, spin: false, rate_hz: DEFAULT_RATE_HZ, seconds: DEFAULT_SECONDS };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{arg} needs a value"));
        match arg.as_str() {
            "--child" => args.child = Some(PipelineName::new(&value()?)?),
            "--spin" => args.spin = true,
            "--rate" => args.rate_hz = value()?.parse()?,
            "--seconds" => args.seconds = value()?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    Ok(args)
}

fn slot(stage: usize, enter: bool) -> Option<StampSlot> {
    if enter {
        StampSlot::enter(stage)
    } else {
        StampSlot::leave(stage)
    }
}

/// The receiving process: records every hop, prints the report as JSON.
fn receive(pipeline: &PipelineName, spin: bool) -> Result<(), BoxError> {
    let env = IoxEnv::new(pipeline, &IoxOptions::new())?;
    let ctx = IpcContext::new(&env, STAGES[1])?;
    let wait = if spin { WaitMode::Spin } else { WaitMode::Event };
    let mut rx = ctx.receiver::<RawImuMsg>(LINK, ReceiverOptions::new().peer(STAGES[0]).stamp(slot(1, true)).wait(wait))?;
    let mut recorder = LatencyRecorder::new(&STAGES)?;
    let done = slot(1, false).ok_or("no slot")?;
    while let Some(msg) = rx.recv(RECV_TIMEOUT)? {
        if msg.kind() == Ok(MessageKind::EndOfStream) {
            break;
        }
        let mut stamps = *msg.stamps();
        stamps.stamp(done);
        recorder.record(&stamps);
    }
    println!("{}", serde_json::to_string(&recorder.report())?);
    Ok(())
}

/// The publishing process: spawns the receiver, publishes at the rate, prints the report.
fn publish(args: &Args) -> Result<(), BoxError> {
    let pipeline = PipelineName::unique();
    let env = IoxEnv::new(&pipeline, &IoxOptions::new())?;
    let mut child_cmd = Command::new(std::env::current_exe()?);
    child_cmd.args(["--child", pipeline.as_str()]).stdout(Stdio::piped());
    if args.spin {
        child_cmd.arg("--spin");
    }
    let child = child_cmd.spawn()?;

    let ctx = IpcContext::new(&env, STAGES[0])?;
    let mut tx = ctx.sender::<RawImuMsg>(LINK, SenderOptions::new().peer(STAGES[1]).stamp(slot(0, false)))?;
    tx.wait_connected()?;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let count = (args.rate_hz * args.seconds).round() as u64;
    let start = Instant::now();
    for seq in 0..count {
        let due = start + period * u32::try_from(seq)?;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        tx.send(&RawImuMsg::sample(Stamps::new(seq, 0), ImuSample { seq, ..Default::default() }))?;
    }
    tx.send(&RawImuMsg::control(MessageKind::EndOfStream, Stamps::new(count, 0)))?;
    tx.finish()?;

    let output = child.wait_with_output()?;
    if !output.status.success() {
        return Err(format!("receiver failed: {}", output.status).into());
    }
    let report: LatencyReport = serde_json::from_slice(&output.stdout)?;
    let mode = if args.spin { "spin" } else { "WaitSet wake-up" };
    println!("one hop, {count} messages at {} Hz, receiver: {mode}", args.rate_hz);
    print!("{}", report.to_table(None));
    drop((tx, ctx));
    env.remove_all()?;
    Ok(())
}

fn main() -> Result<(), BoxError> {
    let args = parse_args()?;
    match &args.child {
        Some(pipeline) => receive(pipeline, args.spin),
        None => publish(&args),
    }
}
