//! The threads host: the four stage loops in four threads of this process, joined by
//! crossbeam bounded channels behind the same transport interface as iceoryx2.

use std::thread;

use anyhow::{anyhow, Context, Result};
use sinscal::calibration::Calibration;
use sinscal::messages::ImuSample;
use sinscal::navigator::NavigatorSettings;
use sinscal_pipeline::topology::Link;
use sinscal_pipeline::transport::threads::{channel, ChannelReceiver, ChannelSender};
use sinscal_pipeline::transport::Message;

use crate::stages::{run_compensator, run_estimator, run_navigator, run_source, EstimatorOutcome, Progress, DEFAULT_IDLE_TIMEOUT};

/// Messages a feed-forward link holds before its sender blocks.
pub const LINK_CAPACITY: usize = 1024;

fn link<T: Message>(link: Link, capacity: usize) -> (ChannelSender<T>, ChannelReceiver<T>) {
    channel(link.name(), capacity, link.sender_options(), link.receiver_options())
}

/// Run a whole calibration with one thread per stage.
pub fn run(raw: &[ImuSample], navigator: NavigatorSettings, calibration: Calibration, progress: &mut dyn Progress) -> Result<EstimatorOutcome> {
    let passes = calibration.passes();
    let (mut raw_tx, mut raw_rx) = link(Link::Raw, LINK_CAPACITY);
    let (mut compensated_tx, mut compensated_rx) = link(Link::Compensated, LINK_CAPACITY);
    let (mut nav_tx, mut nav_rx) = link(Link::Nav, LINK_CAPACITY);
    let (mut params_tx, mut params_rx) = link(Link::Params, 2);
    thread::scope(|scope| {
        let source = thread::Builder::new()
            .name("imu".into())
            .spawn_scoped(scope, move || run_source(raw, passes, &mut raw_tx))?;
        let compensator = thread::Builder::new()
            .name("compensator".into())
            .spawn_scoped(scope, move || run_compensator(&mut raw_rx, &mut params_rx, &mut compensated_tx, DEFAULT_IDLE_TIMEOUT))?;
        let navigator = thread::Builder::new()
            .name("navigator".into())
            .spawn_scoped(scope, move || run_navigator(navigator, &mut compensated_rx, &mut nav_tx, DEFAULT_IDLE_TIMEOUT))?;
        let outcome = run_estimator(calibration, &mut nav_rx, &mut params_tx, DEFAULT_IDLE_TIMEOUT, progress);
        // Report the first stage that failed, upstream first: its failure explains the rest.
        for (name, handle) in [("imu", source), ("compensator", compensator), ("navigator", navigator)] {
            handle.join().map_err(|_| anyhow!("stage {name} panicked"))?.with_context(|| format!("stage {name} failed"))?;
        }
        outcome.context("stage estimator failed")
    })
}
