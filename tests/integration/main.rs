//! vgyro's integration tests, as one test crate (one link of the library, rerun and tokio
//! instead of one per file). Each module is named after what it pins; run one with
//! `cargo test --release --test integration <module>::`.
//!
//! Tests that need a tool or a data set from outside the repository (the Rerun viewer,
//! Python packages, `systemd-analyze`, the real data under `VGYRO_GYRO_DATA_DIR`, the
//! Stable32 tables under `VGYRO_STABLE32_DIR`) fail when `CI` is set and it is missing;
//! outside CI they say what they skipped.
//!
//! `tests/rerun_memory.rs` stays a crate of its own: it measures its own process's
//! resident memory, which other tests running beside it would disturb.
#![allow(clippy::needless_range_loop)]

mod common;
#[path = "../../fuzz/checks.rs"]
mod fuzz_checks;

mod allan_cli;
mod allan_engine;
mod allan_stream;
mod ansfl;
mod attitude_eval;
mod attitude_filter;
mod attitude_real;
mod bad_input;
mod config_docs;
mod daemon_outputs;
mod e2e_pty;
mod eval_accept;
mod fault_soak;
mod filter_outputs;
mod fusion_filter;
mod fuzz_corpus;
mod import;
mod layering;
mod mcap_out;
mod no_alloc;
mod online_pipeline;
mod online_retune;
mod replay_golden;
mod rerun_rrd;
#[cfg(feature = "ros2")]
mod ros2_dds;
mod sim_model;
mod stable32;
mod udp_output;
#[cfg(feature = "web-viewer")]
mod web_viewer;
