//! What leaves the daemon besides the CSV rows ([`crate::daemon::rows`]): side by side,
//! each owning its configuration section.
//!
//! - [`udp`]: the fused rate and attitude as datagrams (`[udp]`, binary or JSON, SPEC.md
//!   section 12), sent from the filter thread.
//! - [`mcap`]: an MCAP recording (`[mcap]`, `--mcap`), ROS 2 profile, written on the output
//!   thread.
//! - [`ros2`]: ROS 2 publishing over DDS (`[ros2]`, RustDDS on its own thread, the `ros2`
//!   feature).
//! - [`ros2_msgs`]: the ROS 2 messages both MCAP and DDS carry (fields, stamps, CDR).
//! - [`telemetry`]: the Rerun viewer feed (`[rerun]`: entities, blueprint, spawn / connect /
//!   serve / .rrd sinks, its own thread) and the health counters.

pub mod mcap;
pub mod ros2;
pub mod ros2_msgs;
pub mod telemetry;
pub mod udp;
