//! Per-message time stamps, comparable across processes.
//!
//! Every message carries a [`Stamps`] block: the end-to-end sequence number of the sample,
//! the pass it belongs to, and a small fixed array of `CLOCK_MONOTONIC` readings in
//! nanoseconds. `CLOCK_MONOTONIC` is one clock for the whole machine, so a stamp taken in
//! the source process can be subtracted from one taken in the estimator process.
//!
//! # Slot layout
//!
//! Stages are numbered along the pipeline from 0 (the source). Stage `k` writes the slot
//! [`StampSlot::enter`]`(k)` = `2k - 1` when a message arrives (the source has none) and
//! [`StampSlot::leave`]`(k)` = `2k` when it publishes (for the last stage: when it is done
//! with the message). With [`MAX_STAMPS`] = 8 slots a pipeline has up to four stages; the
//! four-stage SINS pipeline uses slots 0..=6:
//!
//! | slot | meaning |
//! |---|---|
//! | 0 | source publishes |
//! | 1, 2 | stage 1 receives, publishes |
//! | 3, 4 | stage 2 receives, publishes |
//! | 5, 6 | stage 3 receives, is done |
//!
//! A slot holding [`UNSTAMPED`] (0) was never written.
//!
//! ```
//! use sinscal_pipeline::stamps::{StampSlot, Stamps};
//!
//! let mut stamps = Stamps::new(42, 1);
//! stamps.stamp(StampSlot::leave(0).expect("stage 0 has a leave slot"));
//! stamps.stamp(StampSlot::enter(1).expect("stage 1 has an enter slot"));
//! let hop = stamps
//!     .elapsed_ns(StampSlot::leave(0).unwrap(), StampSlot::enter(1).unwrap())
//!     .expect("both stamped");
//! assert!(hop < 1_000_000_000);
//! ```

/// Number of time stamp slots every message carries.
pub const MAX_STAMPS: usize = 8;

/// Value of a slot that was never stamped.
pub const UNSTAMPED: u64 = 0;

/// Number of stages the slot layout can describe completely (enter and leave slots).
pub const MAX_STAGES: usize = MAX_STAMPS / 2;

/// The current `CLOCK_MONOTONIC` reading in nanoseconds.
///
/// The same clock in every process of the machine, so readings from different processes
/// can be compared. Never returns [`UNSTAMPED`].
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC is always supported on
    // Linux, so the call cannot fail (and if it did, `ts` stays zeroed, handled below).
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    const NS_PER_S: u64 = 1_000_000_000;
    let ns = (ts.tv_sec as u64).saturating_mul(NS_PER_S).saturating_add(ts.tv_nsec as u64);
    ns.max(UNSTAMPED + 1)
}

/// Index of one time stamp slot, always `< MAX_STAMPS`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StampSlot(u8);

impl StampSlot {
    /// The slot with this index, if it exists.
    pub const fn new(index: usize) -> Option<Self> {
        if index < MAX_STAMPS {
            Some(Self(index as u8))
        } else {
            None
        }
    }

    /// The slot stage `stage` stamps when a message arrives (`None` for the source, stage 0,
    /// and for stages beyond the layout).
    pub const fn enter(stage: usize) -> Option<Self> {
        if stage == 0 {
            None
        } else {
            Self::new(2 * stage - 1)
        }
    }

    /// The slot stage `stage` stamps when it publishes a message (or, for the last stage,
    /// when it is done with it).
    pub const fn leave(stage: usize) -> Option<Self> {
        Self::new(2 * stage)
    }

    /// The index into [`Stamps::t_ns`].
    pub const fn index(self) -> usize {
        self.0 as usize
    }
}

/// Sequence number, pass and monotonic time stamps of one message.
///
/// `#[repr(C)]`, `Copy`, fixed size: travels inside every envelope.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stamps {
    /// End-to-end sequence number of the sample, set by the source (the transport keeps its
    /// own per-link counter for continuity checks, see `Envelope::link_seq`).
    pub seq: u64,
    /// Calibration pass the message belongs to, from 0.
    pub pass: u32,
    /// Explicit padding so the layout has no hidden bytes.
    pub reserved: u32,
    /// `CLOCK_MONOTONIC` readings in ns, by [`StampSlot`]; [`UNSTAMPED`] where not written.
    pub t_ns: [u64; MAX_STAMPS],
}

impl Stamps {
    /// Stamps for sample `seq` of pass `pass`, with no time stamp written yet.
    pub const fn new(seq: u64, pass: u32) -> Self {
        Self { seq, pass, reserved: 0, t_ns: [UNSTAMPED; MAX_STAMPS] }
    }

    /// Writes the current monotonic time into `slot` and returns it.
    pub fn stamp(&mut self, slot: StampSlot) -> u64 {
        let now = monotonic_now_ns();
        self.t_ns[slot.index()] = now;
        now
    }

    /// Writes `t_ns` into `slot` (for replaying or synthesising stamps).
    pub fn stamp_at(&mut self, slot: StampSlot, t_ns: u64) {
        self.t_ns[slot.index()] = t_ns;
    }

    /// The time in `slot`, if it was stamped.
    pub fn get(&self, slot: StampSlot) -> Option<u64> {
        match self.t_ns[slot.index()] {
            UNSTAMPED => None,
            t => Some(t),
        }
    }

    /// `to - from` in ns, if both are stamped; a negative difference (impossible with one
    /// monotonic clock) reads as 0.
    pub fn elapsed_ns(&self, from: StampSlot, to: StampSlot) -> Option<u64> {
        Some(self.get(to)?.saturating_sub(self.get(from)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slot_layout_covers_four_stages() {
        assert_eq!(StampSlot::enter(0), None);
        assert_eq!(StampSlot::leave(0).map(StampSlot::index), Some(0));
        assert_eq!(StampSlot::enter(3).map(StampSlot::index), Some(5));
        assert_eq!(StampSlot::leave(3).map(StampSlot::index), Some(6));
        assert_eq!(StampSlot::leave(MAX_STAGES), None);
    }

    #[test]
    fn monotonic_clock_advances() {
        let a = monotonic_now_ns();
        let b = monotonic_now_ns();
        assert!(b >= a && a != UNSTAMPED);
    }

    #[test]
    fn unstamped_slots_give_no_elapsed_time() {
        let mut s = Stamps::new(0, 0);
        let (a, b) = (StampSlot::leave(0).unwrap(), StampSlot::enter(1).unwrap());
        assert_eq!(s.elapsed_ns(a, b), None);
        s.stamp_at(a, 100);
        s.stamp_at(b, 250);
        assert_eq!(s.elapsed_ns(a, b), Some(150));
        assert_eq!(s.elapsed_ns(b, a), Some(0));
    }
}
