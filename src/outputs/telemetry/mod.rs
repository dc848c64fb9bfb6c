//! Live telemetry for people: the Rerun viewer feed, and the health counters it shares
//! with the log.
//!
//! # Data path
//!
//! ```text
//!  filter thread --VisualMsg::Sample (decimated to visual_rate_hz by board time),
//!                  VisualMsg::Fit (each online noise fit)------------------------+
//!  output thread --VisualMsg::Health (every health period, host time)-----------+
//!                                                                                v
//!            VisualQueue: bounded (crossbeam ArrayQueue), live: drop the oldest and
//!            count it; replay: the producer waits, so a recording is complete
//!                                                                                |
//!  Rerun thread "vgyro-rerun": column buffers per entity, one `send_columns` per
//!            entity per flush (every `flush_period_ms`, 500 by default, of host time,
//!            or 512 rows); between flushes it sleeps (nothing wakes it per message)
//!            -> RecordingStream -> sinks: spawned viewer / connect (ViewerLink: probes
//!            the port, a gRPC client only while a viewer listens) / serve (gRPC server
//!            with a memory limit) / save (.rrd file); several at once
//! ```
//!
//! The filter and UDP stay at the full board rate; only this feed is decimated. A slow or
//! absent viewer can block at most the Rerun thread (Rerun's own channels apply
//! backpressure), never the filter: the queue in front of it drops. Memory with no viewer
//! is bounded three times over: this queue (`queue_capacity` messages), the batcher's
//! bytes in flight (8 MiB), and each viewer link's backlog (`backlog_mib`, oldest dropped
//! and counted, see [`link`]); the serve sink is bounded by its own `memory_limit`.
//!
//! Entities and timelines are listed in [`entities`]; the viewer layout in [`blueprint`].
//! Two timelines: `board_time` (duration since the stream's first sample, from the board
//! clock) and `host_time` (the host receive time as a wall-clock timestamp).

pub mod blueprint;
mod columns;
pub mod config;
pub mod entities;
pub mod health;
pub mod link;
mod noise_view;
pub mod queue;
mod thread;

pub use config::{RerunConfigRaw, RerunSettings, ServeSettings, SpawnSettings};
pub use health::{FilterHealth, HealthSnapshot, HealthTracker};
pub use queue::{visual_queue, VisualConsumer, VisualProducer};
pub use thread::{spawn, RerunSummary};

use crate::daemon::rows::EstimateRow;
use crate::estimation::online::NoiseEstimate;
use vgyro_protocol::MAX_GYROS;

/// One decimated sample for the viewer: the estimates plus what only the viewer shows
/// (each gyro's raw rate, the magnetometer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisualSample {
    pub row: EstimateRow,
    pub n_gyros: u8,
    /// Bit i set: gyro i was valid.
    pub valid_mask: u16,
    /// Each gyro's rate rotated into the body frame, rad/s.
    pub gyro_body: [[f64; 3]; MAX_GYROS],
    /// Magnetometer, body frame, uT.
    pub mag_ut: [f64; 3],
}

/// One gyro axis's Allan deviation from the online accumulators.
#[derive(Clone, Debug, PartialEq)]
pub struct AllanCurve {
    pub gyro: usize,
    /// 0, 1, 2: sensor x, y, z.
    pub axis: usize,
    pub taus_s: Vec<f64>,
    /// Allan deviation of the rate, rad/s.
    pub adev_rad_s: Vec<f64>,
}

/// An online noise fit, as the viewer shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct FitTelemetry {
    pub source: u8,
    /// Board time of the source's latest sample when the fit came back, s.
    pub t_s: f64,
    pub host_ns: u64,
    pub estimate: Option<NoiseEstimate>,
    pub curves: Vec<AllanCurve>,
    pub retuned: bool,
    /// The Kalman virtual gyro in force after this fit (and its retune, if any): -3 dB
    /// bandwidth, Hz (NaN above Nyquist or without estimators), and DC gain (NaN without).
    pub bandwidth_hz: f64,
    pub dc_gain: f64,
}

/// What the Rerun thread is fed.
#[derive(Clone, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum VisualMsg {
    /// Unboxed: the filter thread does not allocate per sample.
    Sample(VisualSample),
    Fit(Box<FitTelemetry>),
    Health(Box<HealthSnapshot>),
}
