//! What leaves the daemon besides the CSV rows ([`crate::daemon::rows`]): side by side,
//! each owning its configuration section.
//!
//! - [`udp`]: the fused rate and attitude as datagrams (`[udp]`, binary or JSON, SPEC.md
//!   section 12), sent from the filter thread.
//! - [`mcap`]: an MCAP recording (`[mcap]`, `--mcap`), ROS 2 profile, written on the output
//!   thread.
//! - [`telemetry`]: the Rerun viewer feed (`[rerun]`: entities, blueprint, spawn / connect /
//!   serve / .rrd sinks, its own thread) and the health counters.

pub mod mcap;
pub mod telemetry;
pub mod udp;
