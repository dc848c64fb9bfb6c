//! vgyro: a daemon that turns an array of N cheap MEMS gyroscopes into one better
//! "virtual gyro", live, next to the hardware.
//!
//! # Data path and threads
//!
//! ```text
//!  serial port(s) --bytes--> reader task per port (tokio, AsyncFd, reconnect w/ backoff)
//!  dump file ------bytes--> replay thread (paced by board time, or as fast as possible)
//!        |                        \--raw bytes--> capture thread (tee, bounded, flushed)
//!        v
//!  Ingest: streaming decoder (vgyro-protocol) -> RxFrame { frame, host receive time }
//!        |
//!        v  one lock-free SPSC ring per source (rtrb); full: drop + count (live) or
//!        |  wait (replay); the producer unparks the filter thread
//!  filter thread "vgyro-filter" (optionally pinned, SCHED_FIFO, busy-polling)
//!        Processor: scale factors, board-clock unwrap, dt, gaps, validity, mounting,
//!                   plain average, 1 Hz decimation
//!        EstimatorBank: optimal fixed combination, Kalman virtual gyro (first level),
//!                   attitude error-state filter on the fused rate (second level)
//!        Identifier: 1 Hz means -> streaming Allan covariance; every period a copy
//!                   goes to the "vgyro-identify" thread (SCHED_IDLE live: never
//!                   beside the filter at its priority), whose fit comes back as a
//!                   guarded retune of the estimators (never waited for, live)
//!        UdpOutput: each sample's datagram, sent right here (batches, destinations,
//!                   non-blocking sockets: never waits; SIGHUP hands it new ones)
//!        |
//!        v  bounded channel; full: drop + count (live) or wait (replay); the output
//!        |  thread is woken per board second or half-full channel, not per sample
//!  output thread "vgyro-output": replay CSV, MCAP recording, per-second log lines,
//!                                health line
//!
//!  filter thread --decimated samples, fits--+   output thread --health---+
//!                                           v                            v
//!        bounded viewer queue (drop oldest + count live; wait in a replay)
//!        |
//!        v
//!  Rerun thread "vgyro-rerun": column sends -> spawn / connect / serve / .rrd sinks
//!
//!  filter thread --every sample + its gyros--> bounded ROS 2 queue (drop + count live;
//!        |                                     wait in a replay; one wake-up per pass)
//!        v
//!  ROS 2 thread "vgyro-ros2" ([ros2]): Imu, gyro<i>, 1 Hz health -> DDS writers
//!        (RustDDS; the messages are outputs::ros2_msgs, the MCAP recording's too)
//! ```
//!
//! The output thread also writes the health line (frames/s, CRC errors, gaps, drops,
//! step p99, output lag) every `[run] health_period_s` and hands it to the viewer feed.
//!
//! Per sample, two threads wake: the reader (its port readable) and the filter (the
//! ring). Each further hand-off cost about 0.5-0.8 % of a core at 200 Hz on the 2-core
//! test VM, which is why the datagrams leave from the filter thread, the output thread
//! takes its rows in bulk and the ROS 2 publisher is woken once per pass of the filter
//! thread. `[[serial]] min_read_interval_ms` batches on wake-up: one read, and one
//! chain of wake-ups, per interval instead of per frame, for up to that much latency.
//!
//! The reader never blocks on the filter; the filter never blocks on an output in live
//! mode; every drop is counted. Replays lose nothing, so their output is reproducible
//! bit for bit: the estimators take dt from board timestamps, never from host clocks.
//!
//! # Layout
//!
//! The folders follow the data path; each layer imports only the layers below it
//! (checked by `tests/integration/layering.rs`, which reads the `crate::` paths):
//!
//! ```text
//!  commands (binary: src/commands, one module per subcommand)
//!    |
//!  daemon/ --------------+----------------+          import/   eval/ -- plot/
//!    source, ring,       |                |            |         |
//!    front_end, threads  v                v            |         |
//!    pipeline,       outputs/         config           |         |
//!    shutdown,         udp, mcap,      (assembles the  |         |
//!    estimators/       ros2,           sections, whose |         |
//!      config          ros2_msgs,      owners use only |         |
//!      ([fusion],      telemetry       config::key)    |         |
//!       [attitude])      |                             |         |
//!                        v                             v         v
//!  sim/ (model pure; board = its byte stream) ---> estimation/ (pure: no I/O)
//!                                                  fusion, attitude, allan, online,
//!                                                  math (nalgebra), mounting, units
//! ```
//!
//! - [`daemon`]: the live data path and its threads (sources, ring, front end,
//!   estimator bank, filter / identification / output threads, capture, pipeline,
//!   systemd notifications).
//! - [`estimation`]: the pure core: [`estimation::fusion`] (first level, the virtual gyro),
//!   [`estimation::attitude`] (second level), [`estimation::allan`] (Allan-variance engine),
//!   [`estimation::online`] (online identification and guarded retune), [`estimation::math`]
//!   (the one math layer on nalgebra, which the simulator uses too), mounting, units.
//! - [`outputs`]: [`outputs::udp`] (datagrams), [`outputs::mcap`] (ROS 2 MCAP recording),
//!   [`outputs::ros2`] (ROS 2 over DDS) and [`outputs::telemetry`] (Rerun viewer feed, health
//!   counters), side by side; [`outputs::ros2_msgs`] the messages MCAP and DDS share.
//! - [`sim`]: the pure simulated-board model (truth for every accuracy test) and
//!   [`sim::board`], its byte stream on a file, stdout or a pseudo-terminal.
//! - [`config`]: the TOML file: it assembles the sections, each owned (raw serde struct,
//!   validated type, validation) by the module that uses it, which depends only on the
//!   leaf [`config::key`]; `[fusion]` and `[attitude]` are in
//!   [`daemon::estimators::config`], since the pure core imports nothing outside itself.
//!   Errors name file, line, the full key and the value in its unit.
//! - [`import`]: logs a user already has (CSV per unit, CSV with several triads, ROS 2
//!   MCAP bags) aligned onto one grid and written as a dump with its `.meta.toml`.
//! - [`eval`]: the accuracy benchmark against known truth; `plot` (feature `plots`, on by
//!   default): its charts and `vgyro allan --plot`'s, on `plotters` (SVG; PNG through
//!   resvg). The daemon never draws, and `--no-default-features` builds it without them.
//!
//! The wire format lives in the `vgyro-protocol` crate (`protocol/SPEC.md`).
#![deny(unsafe_code)]

pub mod config;
pub mod daemon;
pub mod estimation;
pub mod eval;
pub mod import;
pub mod outputs;
#[cfg(feature = "plots")]
pub mod plot;
pub mod sim;
