//! The source's taps: the recorder (keeps the first pass) and the baseline hop (a bare
//! receiver, to show what the pipeline adds to one hop).

use std::time::Duration;

use sinscal::report::LatencySummary;
use sinscal::stages::messages::ImuSample;

use crate::latency::LatencyRecorder;
use crate::protocol::envelope::kind_of;
use crate::protocol::{receive, ProtocolError};
use crate::transport::Receiver;
use crate::wire::{MessageKind, RawBatchMsg};

/// Stage names of the baseline hop's latency recorder.
pub const BASELINE_STAGES: [&str; 2] = ["imu", "baseline"];

/// The recording tap: keeps the samples of the first pass the source publishes.
pub fn run_recorder<R: Receiver<RawBatchMsg> + ?Sized>(rx: &mut R, idle_timeout: Duration) -> Result<Vec<ImuSample>, ProtocolError> {
    let mut samples = Vec::new();
    loop {
        let message = receive(rx, idle_timeout)?;
        match kind_of(&message, rx.link())? {
            MessageKind::Sample if message.stamps.pass == 0 => samples.extend_from_slice(message.payload.as_slice()),
            MessageKind::EndOfStream => return Ok(samples),
            _ => {}
        }
    }
}

/// The baseline hop's latency from its recorder.
pub fn baseline_hop(latency: &LatencyRecorder) -> LatencySummary {
    let key = format!("hop:{}->{}", BASELINE_STAGES[0], BASELINE_STAGES[1]);
    latency.report().0.remove(&key).unwrap_or_default()
}

/// The baseline receiver: takes every message off its link, does no work, and records
/// the hop latency (the link stamps the arrival).
pub fn run_baseline<R: Receiver<RawBatchMsg> + ?Sized>(rx: &mut R, idle_timeout: Duration) -> Result<LatencyRecorder, ProtocolError> {
    let mut latency = LatencyRecorder::new(&BASELINE_STAGES)?;
    loop {
        let message = receive(rx, idle_timeout)?;
        match kind_of(&message, rx.link())? {
            MessageKind::Sample => {
                for _ in message.payload.as_slice() {
                    latency.record(message.stamps());
                }
            }
            MessageKind::EndOfStream => return Ok(latency),
            _ => {}
        }
    }
}
