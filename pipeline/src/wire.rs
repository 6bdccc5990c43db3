//! The message types that travel between pipeline stages.
//!
//! Every message is an [`Envelope`]: a fixed header (time stamps, the transport's per-link
//! sequence number, the message kind, an error code) followed by a fixed-size payload.
//! Control messages (start / end of pass, end of stream, error) travel on the same link as
//! the samples, so they stay ordered with them.
//!
//! | link | message | payload |
//! |---|---|---|
//! | `raw`: source -> compensator (and the taps) | [`RawBatchMsg`] | [`Batch`] of raw [`ImuSample`]s |
//! | `compensated`: compensator -> navigator | [`CompensatedBatchMsg`] | [`Batch`] of compensated [`ImuSample`]s |
//! | `nav`: navigator -> estimator | [`NavBatchMsg`] | [`Batch`] of [`NavSample`]s |
//! | `params`: estimator -> compensator | [`ParameterMsg`] | [`ParameterUpdate`] (a pass's set, or a first-pass correction) |
//! | `passes`: estimator -> source | [`ParameterMsg`] | whether another pass is wanted |
//!
//! A single sample in an envelope, [`RawImuMsg`], is what the transports' own tests and the
//! bare-hop example (`examples/hop_latency.rs`) send; the stages always send batches.
//!
//! # Zero-copy marker
//!
//! iceoryx2 needs [`ZeroCopySend`] on whatever it places in shared memory. The core types
//! [`ImuSample`] and [`NavSample`] live in the `sinscal` crate and do not implement it (and
//! the orphan rule forbids implementing a foreign trait for a foreign type here). Instead of
//! mirroring them field by field, this crate defines the local marker trait
//! [`WirePayload`], implements it (unsafely, with the layout argument) for the core types,
//! and implements [`ZeroCopySend`] for `Envelope<T: WirePayload>`. The type name each
//! envelope reports to iceoryx2 comes from [`WirePayload::ENVELOPE_TYPE_NAME`], so every
//! binary agrees on the type's identity. [`ParameterUpdate`] is defined here and derives
//! [`ZeroCopySend`] directly.
//!
//! ```
//! use sinscal::stages::messages::ImuSample;
//! use sinscal_pipeline::stamps::Stamps;
//! use sinscal_pipeline::wire::{MessageKind, RawImuMsg};
//!
//! let msg = RawImuMsg::sample(Stamps::new(7, 0), ImuSample { seq: 7, ..Default::default() });
//! assert_eq!(msg.kind(), Ok(MessageKind::Sample));
//! let eos = RawImuMsg::control(MessageKind::EndOfStream, Stamps::new(8, 0));
//! assert!(eos.is_control());
//! ```

use core::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;
use sinscal::stages::messages::{ImuSample, NavSample};

use crate::stamps::Stamps;

/// Number of sensor-error filter states a parameter update carries (the core's
/// `SensorErrors::to_state()` order; the one table is `sinscal::model::layout`).
pub const PARAMETER_STATES: usize = sinscal::model::layout::ERROR_STATE_COUNT;

/// Number of geometry states a parameter update carries (the extended model's lever arms,
/// accelerometer delay and rotation-centre offset, `ImuGeometry::to_state()` order; zero
/// with the paper model).
pub const GEOMETRY_STATES: usize = sinscal::model::layout::GEOMETRY_STATE_COUNT;
/// Number of thermal states a parameter update carries (biases and scale factors per C).
pub const THERMAL_STATES: usize = sinscal::model::layout::THERMAL_STATE_COUNT;

/// What an envelope carries.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MessageKind {
    /// A data sample: the payload is valid.
    Sample = 0,
    /// The pass in `stamps.pass` starts; no payload.
    StartOfPass = 1,
    /// The pass in `stamps.pass` ended; no payload.
    EndOfPass = 2,
    /// No more messages will follow on this link; no payload.
    EndOfStream = 3,
    /// The upstream stage failed; `error_code` says why; no payload.
    Error = 4,
    /// A closed-loop feedback is due before the next sample (compensator -> navigator ->
    /// estimator, in the first pass at each dwell end); no payload.
    Boundary = 5,
    /// The estimator's answer to a [`MessageKind::Boundary`]: on the parameter link a
    /// [`ParameterUpdate`] (its `feedback` flags say what changed); on the compensated link
    /// the navigation correction as one sample, `dtheta_rad` = `phi` (rad) and
    /// `dvel_m_per_s` = `dv` (m/s).
    Correction = 6,
}

impl MessageKind {
    const ALL: [MessageKind; 7] = [
        MessageKind::Sample,
        MessageKind::StartOfPass,
        MessageKind::EndOfPass,
        MessageKind::EndOfStream,
        MessageKind::Error,
        MessageKind::Boundary,
        MessageKind::Correction,
    ];

    /// The kind with this wire value.
    pub fn from_wire(value: u32) -> Result<Self, UnknownKind> {
        Self::ALL.into_iter().find(|k| *k as u32 == value).ok_or(UnknownKind(value))
    }
}

/// An envelope's kind field held a value no [`MessageKind`] has (a corrupted or foreign
/// message).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown message kind {0} on the wire")]
pub struct UnknownKind(pub u32);

/// Marker for fixed-size payload types that may be placed in shared memory inside an
/// [`Envelope`].
///
/// # Safety
///
/// The implementing type must be `#[repr(C)]` (or `#[repr(transparent)]`), contain no
/// pointers, references or other process-local resources, have every bit pattern its
/// sender writes readable by its receiver, accept every bit pattern as a value (plain
/// integers and floats: no `bool`, enum or `char` fields; an iceoryx2 loan starts as
/// whatever bytes its shared-memory chunk holds), and have the same layout in every binary
/// that uses [`Self::ENVELOPE_TYPE_NAME`].
pub unsafe trait WirePayload: Copy + Debug + Default + Send + 'static {
    /// Name iceoryx2 uses to identify `Envelope<Self>` across processes; unique per payload
    /// type.
    const ENVELOPE_TYPE_NAME: &'static str;
}

// SAFETY: ImuSample is #[repr(C)], Copy, made of u64 and f64 fields only (no padding, no
// pointers; see sinscal::stages::messages), so any process can read what another wrote.
unsafe impl WirePayload for ImuSample {
    const ENVELOPE_TYPE_NAME: &'static str = "sinscal::Envelope<ImuSample, with temperature>";
}

/// Most samples one batch message carries.
pub const MAX_BATCH: usize = 32;

/// A fixed-size batch of up to [`MAX_BATCH`] consecutive samples: the first `count` of
/// `items` are valid. In batch mode the source fills batches, which divides the per-message
/// cost of every hop (wake-ups, iceoryx2 bookkeeping) by up to [`MAX_BATCH`]; paced in real
/// time it sends each sample alone, as it arrives.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct Batch<T> {
    /// Valid items at the front of `items`.
    pub count: u32,
    /// Explicit padding so the layout has no hidden bytes.
    pub reserved: u32,
    /// The samples, in order.
    pub items: [T; MAX_BATCH],
}

impl<T: Copy + Default> Default for Batch<T> {
    fn default() -> Self {
        Batch { count: 0, reserved: 0, items: [T::default(); MAX_BATCH] }
    }
}

impl<T: Copy + Default> Batch<T> {
    /// The valid items.
    pub fn as_slice(&self) -> &[T] {
        &self.items[..(self.count as usize).min(MAX_BATCH)]
    }

    /// Empties the batch (the items stay as they are, past `count`).
    pub fn clear(&mut self) {
        self.count = 0;
    }

    /// True when no more item fits.
    pub fn is_full(&self) -> bool {
        self.count as usize >= MAX_BATCH
    }

    /// Appends `item`; returns false (and drops nothing) when full.
    pub fn push(&mut self, item: T) -> bool {
        if self.is_full() {
            return false;
        }
        self.items[self.count as usize] = item;
        self.count += 1;
        true
    }
}

// SAFETY: Batch<ImuSample> is #[repr(C)]: two u32 then an array of ImuSample, itself
// WirePayload (plain u64/f64 fields, no padding, no pointers).
unsafe impl WirePayload for Batch<ImuSample> {
    const ENVELOPE_TYPE_NAME: &'static str = "sinscal::Envelope<Batch<ImuSample with temperature, 32>>";
}

// SAFETY: as above, with NavSample: #[repr(C)], Copy, made of u64, u32 (with explicit
// padding) and f64 fields only, no pointers; see sinscal::stages::messages.
unsafe impl WirePayload for Batch<NavSample> {
    const ENVELOPE_TYPE_NAME: &'static str = "sinscal::Envelope<Batch<NavSample with temperature, 32>>";
}

/// Parameter corrections from the estimator, folded into the compensator's parameter set at
/// the start of pass `pass`; as a [`MessageKind::Correction`], the closed loop's new set and
/// navigation correction inside pass `pass`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("sinscal::ParameterUpdate with thermal")]
pub struct ParameterUpdate {
    /// The pass these corrections apply to.
    pub pass: u32,
    /// What a [`MessageKind::Correction`] changes: [`FEEDBACK_PARAMETERS`] (`state` is the
    /// set to apply from the next sample on), [`FEEDBACK_NAVIGATION`] (`navigation` holds
    /// the errors to remove); 0 elsewhere (and for a feedback instant still in the alignment).
    pub feedback: u32,
    /// The 27 sensor-error states (SI units), as `SensorErrors::to_state()` orders them.
    pub state: [f64; PARAMETER_STATES],
    /// 1-sigma of each state from the filter's covariance, same order and units.
    pub sigma: [f64; PARAMETER_STATES],
    /// The accumulated geometry (SI, `ImuGeometry::to_state()` order; zero with the paper model).
    pub geometry: [f64; GEOMETRY_STATES],
    /// The accumulated thermal states (SI per C, the layout's thermal block order; zero
    /// without a temperature).
    pub thermal: [f64; THERMAL_STATES],
    /// The thermal states' reference temperature, deg C.
    pub thermal_reference_c: f64,
    /// A correction's attitude error `phi` (rad, 0..3) and velocity error `dv` (m/s, 3..6).
    pub navigation: [f64; 6],
}

/// [`ParameterUpdate::feedback`]: the parameter set changes.
pub const FEEDBACK_PARAMETERS: u32 = 1;
/// [`ParameterUpdate::feedback`]: the navigator removes `navigation`.
pub const FEEDBACK_NAVIGATION: u32 = 2;

impl Default for ParameterUpdate {
    fn default() -> Self {
        Self {
            pass: 0,
            feedback: 0,
            state: [0.0; PARAMETER_STATES],
            sigma: [0.0; PARAMETER_STATES],
            geometry: [0.0; GEOMETRY_STATES],
            thermal: [0.0; THERMAL_STATES],
            thermal_reference_c: 0.0,
            navigation: [0.0; 6],
        }
    }
}

// SAFETY: #[repr(C)], Copy, u32 and f64 fields only, no pointers (the ZeroCopySend derive
// above checks the fields too).
unsafe impl WirePayload for ParameterUpdate {
    const ENVELOPE_TYPE_NAME: &'static str = "sinscal::Envelope<ParameterUpdate with thermal>";
}

/// One message on a link: header plus payload.
///
/// The transport owns `link_seq` (it numbers the messages it sends on a link and checks
/// continuity on receipt) and the stamp slots configured for the sender and the receiver;
/// the stage owns everything else.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Envelope<T> {
    /// Sequence number, pass and time stamps.
    pub stamps: Stamps,
    /// Per-link message counter, written by the sending transport, from 0.
    pub link_seq: u64,
    /// [`MessageKind`] as its wire value; read it with [`Envelope::kind`].
    kind: u32,
    /// Application error code when `kind` is [`MessageKind::Error`], else 0.
    pub error_code: u32,
    /// The payload; meaningful only for [`MessageKind::Sample`].
    pub payload: T,
}

impl<T: WirePayload> Envelope<T> {
    /// A data sample.
    pub fn sample(stamps: Stamps, payload: T) -> Self {
        Self::with_kind(MessageKind::Sample, stamps, payload)
    }

    /// A control message of `kind` (its payload is the default value).
    pub fn control(kind: MessageKind, stamps: Stamps) -> Self {
        Self::with_kind(kind, stamps, T::default())
    }

    /// An error report carrying `code`.
    pub fn error(code: u32, stamps: Stamps) -> Self {
        Self { error_code: code, ..Self::control(MessageKind::Error, stamps) }
    }

    fn with_kind(kind: MessageKind, stamps: Stamps, payload: T) -> Self {
        Self { stamps, link_seq: 0, kind: kind as u32, error_code: 0, payload }
    }

    /// Writes the header of a message built in place (a transport loan): `kind`, `stamps`,
    /// no error code; the sending transport writes `link_seq`. The payload is left as it is:
    /// the caller writes it for a [`MessageKind::Sample`].
    pub fn set_header(&mut self, kind: MessageKind, stamps: Stamps) {
        self.stamps = stamps;
        self.kind = kind as u32;
        self.error_code = 0;
    }

    /// What this envelope carries.
    pub fn kind(&self) -> Result<MessageKind, UnknownKind> {
        MessageKind::from_wire(self.kind)
    }

    /// True for anything but a data sample (including an unknown kind).
    pub fn is_control(&self) -> bool {
        self.kind() != Ok(MessageKind::Sample)
    }
}

// SAFETY: Envelope is #[repr(C)]; its header fields are plain integers (Stamps is #[repr(C)]
// integers only) laid out without hidden padding (80 + 8 + 4 + 4 bytes), and its payload is
// a WirePayload, whose contract requires the same of it. The type name is unique per payload
// type (WirePayload::ENVELOPE_TYPE_NAME).
unsafe impl<T: WirePayload> ZeroCopySend for Envelope<T> {
    unsafe fn type_name() -> &'static str {
        T::ENVELOPE_TYPE_NAME
    }
}

/// A batch of raw IMU samples, source -> compensator (and to the taps).
pub type RawBatchMsg = Envelope<Batch<ImuSample>>;
/// A batch of compensated samples, compensator -> navigator.
pub type CompensatedBatchMsg = Envelope<Batch<ImuSample>>;
/// A batch of navigation samples, navigator -> estimator.
pub type NavBatchMsg = Envelope<Batch<NavSample>>;
/// One raw IMU sample in an envelope: what the transports' tests and the bare-hop example send.
pub type RawImuMsg = Envelope<ImuSample>;
/// Parameter update, estimator -> compensator (at pass boundaries).
pub type ParameterMsg = Envelope<ParameterUpdate>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_header_has_no_hidden_padding() {
        const HEADER_BYTES: usize = 96;
        assert_eq!(core::mem::size_of::<Stamps>(), 80);
        assert_eq!(core::mem::size_of::<RawImuMsg>(), HEADER_BYTES + core::mem::size_of::<ImuSample>());
        assert_eq!(core::mem::size_of::<NavBatchMsg>(), HEADER_BYTES + core::mem::size_of::<Batch<NavSample>>());
    }

    #[test]
    fn kinds_round_trip_and_unknown_is_reported() {
        for kind in MessageKind::ALL {
            assert_eq!(MessageKind::from_wire(kind as u32), Ok(kind));
        }
        assert_eq!(MessageKind::from_wire(99), Err(UnknownKind(99)));
        let err = NavBatchMsg::error(17, Stamps::new(0, 0));
        assert_eq!((err.kind(), err.error_code), (Ok(MessageKind::Error), 17));
    }

    #[test]
    fn type_names_are_distinct() {
        // SAFETY: type_name is only unsafe because implementors promise layout equality.
        let names = unsafe {
            [
                <RawImuMsg as ZeroCopySend>::type_name(),
                <RawBatchMsg as ZeroCopySend>::type_name(),
                <NavBatchMsg as ZeroCopySend>::type_name(),
                <ParameterMsg as ZeroCopySend>::type_name(),
            ]
        };
        for (i, name) in names.iter().enumerate() {
            assert!(!names[i + 1..].contains(name), "{name} twice");
        }
    }
}
