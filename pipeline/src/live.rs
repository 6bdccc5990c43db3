//! Live views of a running pipeline: the estimator's running estimate with its sigma, and the
//! pipeline's health (per-stage latency percentiles, late samples, progress), each on an
//! iceoryx2 publish-subscribe service of its own, `sinscal/<pipeline>/live/estimate` and
//! `sinscal/<pipeline>/live/health`, with fixed-size payloads.
//!
//! Unlike the pipeline's links these are lossy by design, so that a viewer can never slow
//! or stop the pipeline: safe overflow is on (a subscriber whose buffer is full, because it
//! is slow, stopped or dead, has its oldest sample overwritten; the publisher never waits),
//! the publisher keeps the last sample as history for a viewer that attaches later, and the
//! publisher does not wait for any subscriber. A viewer's node is named [`OBSERVER_NODE`]:
//! the supervisor does not count it as a node of the pipeline, so a monitor may attach
//! before, during or after a run, and vanish at any time. Every payload also has a serde
//! form (JSON, field names as here), which `sinscal-bridge` republishes off the machine.

use core::fmt::Debug;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{ipc, Node, ServiceName, ZeroCopySend};
use iceoryx2::service::port_factory::PortFactory;
use serde::{Deserialize, Serialize};

use crate::error::TransportError;
use crate::names::PipelineName;

/// Link name of the running estimate.
pub const ESTIMATE_LINK: &str = "live/estimate";
/// Link name of the pipeline's health.
pub const HEALTH_LINK: &str = "live/health";
/// Node name of a viewer (`sinscal monitor`): not a stage, never waited for or blamed.
pub const OBSERVER_NODE: &str = "observer";
/// Parameters in a live estimate (the result's 24, in `PARAMETER_NAMES` order, report units).
pub const LIVE_PARAMETERS: usize = 24;
/// The latency series of a health sample, in this order.
pub const HEALTH_SERIES: [&str; 7] =
    ["hop:imu->compensator", "stage:compensator", "hop:compensator->navigator", "stage:navigator", "hop:navigator->estimator", "stage:estimator", "end_to_end"];
/// Samples a viewer's buffer holds (the newest win).
pub const VIEWER_BUFFER: usize = 4;
/// Viewers a live service admits at once.
pub const MAX_VIEWERS: usize = 8;

/// What every live sample starts with.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("sinscal::LiveHeader")]
pub struct LiveHeader {
    /// Counts the publisher's samples, from 0.
    pub seq: u64,
    /// `CLOCK_MONOTONIC` when published, ns.
    pub published_ns: u64,
    /// The pass running, from 0.
    pub pass: u32,
    /// Passes configured.
    pub passes: u32,
    /// Passes finished.
    pub passes_done: u32,
    /// Explicit padding.
    pub reserved: u32,
}

/// The running estimate: the accumulated parameter set with the current pass's residual
/// folded in, and the current filter's 1-sigma (between passes: the last pass's).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("sinscal::LiveEstimate")]
pub struct LiveEstimate {
    /// Sequence, time and pass.
    pub header: LiveHeader,
    /// Data time of the last sample filtered, s.
    pub data_time_s: f64,
    /// The estimate, report units (deg/h, ppm, arcsec, ug, ug/g^2).
    pub estimate: [f64; LIVE_PARAMETERS],
    /// Its 1-sigma, the same units.
    pub sigma: [f64; LIVE_PARAMETERS],
}

impl Default for LiveEstimate {
    fn default() -> Self {
        Self { header: LiveHeader::default(), data_time_s: 0.0, estimate: [0.0; LIVE_PARAMETERS], sigma: [0.0; LIVE_PARAMETERS] }
    }
}

/// Percentiles of one latency series over the last interval, ns.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("sinscal::SeriesPercentiles")]
pub struct SeriesPercentiles {
    /// Samples in the interval.
    pub count: u64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest.
    pub max_ns: u64,
}

/// The pipeline's health over the last interval.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("sinscal::Health")]
pub struct Health {
    /// Sequence, time and pass.
    pub header: LiveHeader,
    /// Samples of the pass filtered.
    pub samples_done: u64,
    /// The pass's length (0: not known).
    pub samples_per_pass: u64,
    /// Samples later than the threshold end to end so far.
    pub late_samples: u64,
    /// The threshold, ns (0: lateness not counted).
    pub late_threshold_ns: u64,
    /// The series of [`HEALTH_SERIES`], over the interval since the last health sample.
    pub series: [SeriesPercentiles; HEALTH_SERIES.len()],
}

fn service_name(pipeline: &PipelineName, link: &str) -> Result<ServiceName, TransportError> {
    let name = pipeline.service_name(link)?;
    ServiceName::new(&name).map_err(|e| TransportError::iceoryx("name service", link, e))
}

/// The publishing end of a live service (never blocks, see the module docs).
pub struct LivePublisher<T: Debug + ZeroCopySend + Copy + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    link: String,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LivePublisher<T> {
    /// Opens (or creates) `link` of `pipeline` on `node` and its publisher.
    pub fn new(node: &Node<ipc::Service>, pipeline: &PipelineName, link: &str) -> Result<Self, TransportError> {
        let service = node
            .service_builder(&service_name(pipeline, link)?)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .history_size(1)
            .subscriber_max_buffer_size(VIEWER_BUFFER)
            .subscriber_max_borrowed_samples(1)
            .max_publishers(1)
            .max_subscribers(MAX_VIEWERS)
            .max_nodes(MAX_VIEWERS + 1)
            .open_or_create()
            .map_err(|e| TransportError::iceoryx("open live service", link, e))?;
        let publisher = service.publisher_builder().max_loaned_samples(1).create().map_err(|e| TransportError::iceoryx("create live publisher", link, e))?;
        Ok(Self { publisher, link: link.to_owned() })
    }

    /// Publishes a copy of `value` to whoever listens (nobody is fine).
    pub fn publish(&self, value: &T) -> Result<(), TransportError> {
        self.publisher.send_copy(*value).map_err(|e| TransportError::iceoryx("publish live sample", &self.link, e))?;
        Ok(())
    }
}

/// A viewer's end of a live service.
pub struct LiveSubscriber<T: Debug + ZeroCopySend + Copy + 'static> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    link: String,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LiveSubscriber<T> {
    /// Opens `link` of `pipeline` on `node`; `Ok(None)` while no pipeline has created it.
    pub fn open(node: &Node<ipc::Service>, pipeline: &PipelineName, link: &str) -> Result<Option<Self>, TransportError> {
        let service = match node.service_builder(&service_name(pipeline, link)?).publish_subscribe::<T>().enable_safe_overflow(true).open() {
            Ok(service) => service,
            Err(iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::DoesNotExist) => return Ok(None),
            Err(e) => return Err(TransportError::iceoryx("open live service", link, e)),
        };
        let subscriber = service.subscriber_builder().buffer_size(VIEWER_BUFFER).create().map_err(|e| TransportError::iceoryx("create live subscriber", link, e))?;
        Ok(Some(Self { subscriber, service, link: link.to_owned() }))
    }

    /// The newest sample waiting, if any (older ones are dropped).
    pub fn latest(&self) -> Result<Option<T>, TransportError> {
        let mut latest = None;
        while let Some(sample) = self.subscriber.receive().map_err(|e| TransportError::iceoryx("receive live sample", &self.link, e))? {
            latest = Some(*sample.payload());
        }
        Ok(latest)
    }

    /// True while the service has a publisher (the pipeline's estimator).
    pub fn has_publisher(&self) -> bool {
        self.service.dynamic_config().number_of_publishers() > 0
    }
}
