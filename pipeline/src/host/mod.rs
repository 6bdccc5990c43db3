//! The hosts of the protocol, one file each: where the four stages run and over which
//! transport.
//!
//! - [`in_process`]: all four in this thread, polled round-robin over
//!   [`crate::transport::local`] queues (`--transport in-process`);
//! - [`threads`]: a thread per stage over crossbeam channels (`--transport threads`);
//! - [`processes`]: one stage in this process over iceoryx2, its link ends opened in the
//!   order the readiness handshake needs (the `sinscal-<service>` binaries);
//! - [`supervised`]: starting, watching and stopping those processes (`--transport iceoryx2`).

pub mod in_process;
pub mod processes;
pub mod supervised;
pub mod threads;
