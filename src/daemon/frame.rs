//! What a reader hands to the filter thread: a decoded frame with the host's monotonic
//! receive time beside the board's own timestamp, so later stages can show both timelines
//! and measure latency.

use std::sync::OnceLock;
use std::time::Instant;
use vgyro_protocol::Frame;

/// A decoded frame as it travels through the ring.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RxFrame {
    pub frame: Frame,
    /// Host monotonic time when the read that completed this frame returned, ns since
    /// the process's clock epoch ([`host_now_ns`]).
    pub host_ns: u64,
    /// Stream offset of the frame's first byte in its source.
    pub offset: u64,
    /// Index of the source (serial port or replay file) it came from.
    pub source: u8,
}

fn epoch() -> &'static Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    EPOCH.get_or_init(Instant::now)
}

/// Host monotonic time in ns since the first call in this process.
pub fn host_now_ns() -> u64 {
    epoch().elapsed().as_nanos() as u64
}
