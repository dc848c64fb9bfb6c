//! ROS 2 publishing over DDS (`[ros2]`, off by default): the virtual gyro as
//! `sensor_msgs/msg/Imu` on `rt<prefix>/imu`, each gyro on `rt<prefix>/gyro<i>`, and a
//! `diagnostic_msgs/msg/DiagnosticArray` on `rt<prefix>/health` every
//! `health_period_s` (1 s), for any ROS 2 node or DDS participant on the network, with no
//! ROS installation on this host. The messages (fields, covariances, stamps) are
//! [`crate::outputs::ros2_msgs`], the same bytes the MCAP recording holds.
//!
//! The DDS side is RustDDS (Atostek's RTPS implementation in Rust,
//! <https://github.com/Atostek/RustDDS>), on the publisher's own thread
//! (`publisher.rs`, the `ros2` cargo feature): the filter thread only hands each sample to
//! a bounded queue ([`Ros2Producer::push`]; full, the sample is dropped and counted in
//! the run summary and the health message, like the viewer feed; a replay waits
//! instead). Topic names follow the ROS 2 DDS mapping (`rt` before the ROS name, types as
//! `pkg::msg::dds_::Name_`, ROS 2 design article "Topic and Service name mapping to DDS").
//! QoS by default is the sensor-data profile: best effort, keep last 5, volatile.
//!
//! Wake-ups: a push does not wake the publisher. The filter thread wakes it once at the
//! end of each pass over its rings ([`Ros2Producer::wake`]), or after [`WAKE_EVERY`]
//! samples of one pass, so a read that carried several frames (`[[serial]]
//! min_read_interval_ms`, or a busy moment) costs the publisher one wake-up, not one per
//! frame; the price is the rest of that pass (microseconds per sample). A replay's full
//! queue wakes it before waiting for room.

pub mod config;
#[cfg(feature = "ros2")]
mod publisher;

pub use config::{Reliability, Ros2ConfigRaw, Ros2Settings};

use crate::daemon::ring::FullPolicy;
use crate::daemon::rows::{EstimateRow, GyroRow};
use crossbeam_channel::{Receiver, Sender, TrySendError};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// Samples pushed in one pass of the filter thread before it wakes the publisher anyway.
pub const WAKE_EVERY: usize = 32;

/// Longest sleep of the publisher without a wake-up (a safety net: pushes and the
/// queue's close wake it; the health period bounds it too). Each timed wake-up costs
/// CPU: at 100 ms they were 0.08 % of a core in an idle daemon.
pub const PARK_MAX: std::time::Duration = std::time::Duration::from_secs(1);

/// One sample for the publisher.
#[derive(Clone, Copy, Debug)]
pub struct Ros2Sample {
    pub row: EstimateRow,
    pub gyros: GyroRow,
}

/// The filter thread's end of the publisher's queue.
#[derive(Debug)]
pub struct Ros2Producer {
    tx: Sender<Ros2Sample>,
    dropped: Arc<AtomicU64>,
    policy: FullPolicy,
    /// The publisher thread, once it runs.
    consumer: Arc<OnceLock<std::thread::Thread>>,
    /// Samples pushed since the last wake-up.
    pending: AtomicUsize,
}

impl Ros2Producer {
    /// Queues a sample: dropped and counted when the queue is full (live), or waits for
    /// room (replay). A publisher that has ended takes nothing: that is counted too.
    /// The publisher is woken after [`WAKE_EVERY`] pushes, or by [`Self::wake`].
    pub fn push(&self, s: Ros2Sample) {
        let lost = match self.tx.try_send(s) {
            Ok(()) => false,
            Err(TrySendError::Disconnected(_)) => true,
            Err(TrySendError::Full(s)) => match self.policy {
                FullPolicy::Drop => true,
                FullPolicy::Wait => {
                    self.unpark();
                    self.tx.send(s).is_err()
                }
            },
        };
        if lost {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        } else if self.pending.fetch_add(1, Ordering::Relaxed) + 1 >= WAKE_EVERY {
            self.wake();
        }
    }

    /// Wakes the publisher if anything was pushed since it was last woken (the filter
    /// thread calls it at the end of each pass).
    pub fn wake(&self) {
        if self.pending.swap(0, Ordering::Relaxed) > 0 {
            self.unpark();
        }
    }

    fn unpark(&self) {
        if let Some(t) = self.consumer.get() {
            t.unpark();
        }
    }
}

impl Drop for Ros2Producer {
    /// The publisher sees the queue close (and publishes what is left) at once.
    fn drop(&mut self) {
        // Closes the queue first (the fields would drop after this body, so the publisher
        // could wake, still see a sender, and sleep on), then wakes the publisher.
        drop(std::mem::replace(
            &mut self.tx,
            crossbeam_channel::bounded(0).0,
        ));
        self.unpark();
    }
}

/// The publisher's end (read by `publisher.rs` only, so unread without the feature).
#[cfg_attr(not(feature = "ros2"), allow(dead_code))]
pub struct Ros2Consumer {
    rx: Receiver<Ros2Sample>,
    dropped: Arc<AtomicU64>,
    consumer: Arc<OnceLock<std::thread::Thread>>,
}

#[cfg_attr(not(feature = "ros2"), allow(dead_code))]
impl Ros2Consumer {
    /// Registers the calling thread as the one [`Ros2Producer::wake`] unparks. Call it
    /// before the first drain of the queue (a push before it is found by that drain).
    fn register(&self) {
        let _ = self.consumer.set(std::thread::current());
    }
}

/// The queue between the filter thread and the publisher.
pub fn ros2_queue(capacity: usize, policy: FullPolicy) -> (Ros2Producer, Ros2Consumer) {
    let (tx, rx) = crossbeam_channel::bounded(capacity.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let consumer = Arc::new(OnceLock::new());
    (
        Ros2Producer {
            tx,
            dropped: dropped.clone(),
            policy,
            consumer: consumer.clone(),
            pending: AtomicUsize::new(0),
        },
        Ros2Consumer {
            rx,
            dropped,
            consumer,
        },
    )
}

/// What the publisher did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Ros2Summary {
    /// DDS samples written (Imu, gyros and health).
    pub samples_written: u64,
    /// Filter samples the queue dropped (full).
    pub queue_drops: u64,
    /// Writes RustDDS refused, and the first refusal.
    pub write_errors: u64,
    pub first_write_error: Option<String>,
}

/// What the publisher needs besides its settings.
pub struct Ros2Context {
    pub n_sources: usize,
    /// The filter runs the attitude level (the health message says whether it estimates).
    pub attitude: bool,
    pub sources: Vec<Arc<crate::daemon::source::ingest::SourceCounters>>,
    pub filter: Arc<crate::outputs::telemetry::FilterHealth>,
}

/// Starts the publisher: its DDS participant, topics and writers are set up before this
/// returns, so a bad setting fails the start.
#[cfg(feature = "ros2")]
pub fn spawn(
    settings: &Ros2Settings,
    ctx: Ros2Context,
    queue: Ros2Consumer,
) -> Result<std::thread::JoinHandle<Ros2Summary>, String> {
    publisher::spawn(settings.clone(), ctx, queue)
}

/// Without the `ros2` feature a `[ros2]` table is an error, not silence.
#[cfg(not(feature = "ros2"))]
pub fn spawn(
    _settings: &Ros2Settings,
    _ctx: Ros2Context,
    _queue: Ros2Consumer,
) -> Result<std::thread::JoinHandle<Ros2Summary>, String> {
    Err(
        "[ros2]: this vgyro was built without the `ros2` feature (cargo build --features ros2)"
            .into(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> Ros2Context {
        Ros2Context {
            n_sources: 1,
            attitude: false,
            sources: Vec::new(),
            filter: Arc::default(),
        }
    }

    #[test]
    fn a_full_live_queue_drops_and_counts() {
        let (p, c) = ros2_queue(16, FullPolicy::Drop);
        for _ in 0..20 {
            p.push(sample());
        }
        assert_eq!(c.rx.len(), 16);
        assert_eq!(c.dropped.load(Ordering::Relaxed), 4);
    }

    fn sample() -> Ros2Sample {
        Ros2Sample {
            row: crate::daemon::rows::EstimateRow {
                source: 0,
                t_s: 0.0,
                t_board_us: 0,
                host_ns: 0,
                seq: 0,
                average: [0.0; 3],
                est: crate::daemon::estimators::Estimates::NAN,
                accel: [0.0; 3],
                n_valid: 0,
                gap: false,
                emitted_ns: 0,
            },
            gyros: GyroRow::default(),
        }
    }

    /// A publisher stand-in: drains the queue, sleeping up to 10 s between wake-ups,
    /// until it closes; returns the samples taken, and when (after `t0`) each wake-up
    /// first found something.
    fn consumer(c: Ros2Consumer) -> std::thread::JoinHandle<(usize, Vec<std::time::Duration>)> {
        let (ready_tx, ready_rx) = crossbeam_channel::bounded(1);
        let h = std::thread::spawn(move || {
            c.register();
            let _ = ready_tx.send(std::time::Instant::now());
            let t0 = std::time::Instant::now();
            let (mut n, mut woken) = (0, Vec::new());
            loop {
                let mut first = true;
                loop {
                    match c.rx.try_recv() {
                        Ok(_) => {
                            n += 1;
                            if first {
                                woken.push(t0.elapsed());
                                first = false;
                            }
                        }
                        Err(crossbeam_channel::TryRecvError::Empty) => break,
                        Err(crossbeam_channel::TryRecvError::Disconnected) => return (n, woken),
                    }
                }
                std::thread::park_timeout(std::time::Duration::from_secs(10));
            }
        });
        ready_rx.recv().expect("consumer started");
        h
    }

    #[test]
    fn the_publisher_is_woken_per_pass_and_at_the_close_not_left_asleep() {
        let (p, c) = ros2_queue(1024, FullPolicy::Drop);
        let h = consumer(c);
        let t0 = std::time::Instant::now();
        // A pass of three samples, then its wake-up.
        for _ in 0..3 {
            p.push(sample());
        }
        p.wake();
        // WAKE_EVERY samples of one pass wake it without the end of the pass.
        std::thread::sleep(std::time::Duration::from_millis(50));
        for _ in 0..WAKE_EVERY {
            p.push(sample());
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        drop(p);
        let (n, woken) = h.join().expect("consumer");
        let waited = t0.elapsed();
        assert_eq!(n, 3 + WAKE_EVERY);
        assert_eq!(woken.len(), 2, "{woken:?}");
        // Each wake-up came at once, not at the 10 s park timeout; so did the close.
        assert!(waited < std::time::Duration::from_secs(5), "{waited:?}");
    }

    #[test]
    fn a_full_replay_queue_wakes_the_publisher_before_waiting() {
        let (p, c) = ros2_queue(4, FullPolicy::Wait);
        let h = consumer(c);
        let t0 = std::time::Instant::now();
        // Never woken by a pass: only a full queue wakes it (then it drains, and parks
        // again for up to 10 s).
        for _ in 0..40 {
            p.push(sample());
        }
        drop(p);
        let (n, _) = h.join().expect("consumer");
        assert_eq!(n, 40);
        assert!(t0.elapsed() < std::time::Duration::from_secs(5));
    }

    #[cfg(not(feature = "ros2"))]
    #[test]
    fn without_the_feature_the_table_is_an_error_that_says_how_to_get_it() {
        let (_p, c) = ros2_queue(16, FullPolicy::Drop);
        let e = spawn(&Ros2Settings::default(), ctx(), c).expect_err("no DDS in this build");
        assert!(e.contains("--features ros2"), "{e}");
    }

    #[cfg(feature = "ros2")]
    #[test]
    fn a_publisher_starts_and_ends_with_its_queue() {
        let (p, c) = ros2_queue(16, FullPolicy::Drop);
        let settings = Ros2Settings {
            // A domain no test subscribes to; loopback only.
            domain_id: 231,
            interfaces: vec![std::net::Ipv4Addr::LOCALHOST.into()],
            ..Ros2Settings::default()
        };
        let h = spawn(&settings, ctx(), c).expect("starts");
        drop(p);
        let s = h.join().expect("joins");
        // The health message at the end.
        assert_eq!(s.samples_written, 1);
        assert_eq!(s.queue_drops, 0);
    }
}
