//! The SINS calibration pipeline's stages and links, by name.
//!
//! Stage `k` of [`STAGES`] stamps the slots [`StampSlot::enter`]`(k)` and
//! [`StampSlot::leave`]`(k)`; [`Link`] ties each link to its two ends, so the transport
//! options of a stage follow from the table:
//!
//! ```
//! use sinscal_pipeline::topology::{Link, Stage};
//!
//! assert_eq!(Link::Raw.name(), "raw");
//! assert_eq!((Link::Nav.from(), Link::Nav.to()), (Stage::Navigator, Stage::Estimator));
//! let opts = Link::Raw.receiver_options();   // peer "imu", stamps enter(1)
//! # let _ = opts;
//! ```

use crate::stamps::StampSlot;
use crate::transport::{ReceiverOptions, SenderOptions};

/// The four stages, in pipeline order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    /// The IMU source (simulator or recorded data).
    Imu,
    /// Sensor-error compensation.
    Compensator,
    /// Strapdown navigation.
    Navigator,
    /// The Kalman estimator.
    Estimator,
}

/// Stage names in pipeline order (the latency recorder's stage list).
pub const STAGES: [&str; 4] = ["imu", "compensator", "navigator", "estimator"];

impl Stage {
    /// All stages in pipeline order.
    pub const ALL: [Stage; 4] = [Stage::Imu, Stage::Compensator, Stage::Navigator, Stage::Estimator];

    /// Position in the pipeline, from 0.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The stage's name (also its iceoryx2 node name).
    pub const fn name(self) -> &'static str {
        STAGES[self.index()]
    }

    /// Slot stamped on arrival (`None` for the source).
    pub const fn enter_slot(self) -> Option<StampSlot> {
        StampSlot::enter(self.index())
    }

    /// Slot stamped on publishing (for the estimator: when done).
    pub const fn leave_slot(self) -> Option<StampSlot> {
        StampSlot::leave(self.index())
    }
}

/// The links between the stages.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Link {
    /// Raw IMU samples, imu -> compensator.
    Raw,
    /// Compensated samples, compensator -> navigator.
    Compensated,
    /// Navigation samples, navigator -> estimator.
    Nav,
    /// Parameter updates at pass boundaries, estimator -> compensator.
    Params,
    /// The estimator's verdict at each pass end, estimator -> imu: another pass (a sample
    /// naming it) or the end (end of stream), so the source runs as many passes as the
    /// calibration needs (`--passes auto`).
    Passes,
}

impl Link {
    /// All links.
    pub const ALL: [Link; 5] = [Link::Raw, Link::Compensated, Link::Nav, Link::Params, Link::Passes];

    /// The link name (last component of its service name).
    pub const fn name(self) -> &'static str {
        match self {
            Link::Raw => "raw",
            Link::Compensated => "compensated",
            Link::Nav => "nav",
            Link::Params => "params",
            Link::Passes => "passes",
        }
    }

    /// The sending stage.
    pub const fn from(self) -> Stage {
        match self {
            Link::Raw => Stage::Imu,
            Link::Compensated => Stage::Compensator,
            Link::Nav => Stage::Navigator,
            Link::Params | Link::Passes => Stage::Estimator,
        }
    }

    /// The receiving stage.
    pub const fn to(self) -> Stage {
        match self {
            Link::Raw => Stage::Compensator,
            Link::Compensated => Stage::Navigator,
            Link::Nav => Stage::Estimator,
            Link::Params => Stage::Compensator,
            Link::Passes => Stage::Imu,
        }
    }

    /// True for the feed-forward links, whose messages carry the latency stamps.
    pub const fn is_forward(self) -> bool {
        !matches!(self, Link::Params | Link::Passes)
    }

    /// Sender options: peer named, stamping the sender's leave slot on forward links.
    pub fn sender_options(self) -> SenderOptions {
        let stamp = if self.is_forward() { self.from().leave_slot() } else { None };
        SenderOptions::new().peer(self.to().name()).stamp(stamp)
    }

    /// Receiver options: peer named, stamping the receiver's enter slot on forward links.
    pub fn receiver_options(self) -> ReceiverOptions {
        let stamp = if self.is_forward() { self.to().enter_slot() } else { None };
        ReceiverOptions::new().peer(self.from().name()).stamp(stamp)
    }
}
