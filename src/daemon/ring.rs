//! The hand-off between reader and filter thread: one lock-free single-producer,
//! single-consumer ring (`rtrb`) per source, so readers never contend with each other.
//!
//! The reader never blocks: with [`FullPolicy::Drop`] (live ports) a push into a full ring
//! drops the frame and counts it; with [`FullPolicy::Wait`] (replay, where every frame
//! must arrive so the output is reproducible) it yields, then sleeps, until there is room. After a push
//! the producer unparks the filter thread, which parks with a timeout when every ring is
//! empty. The choice of `rtrb` over crossbeam's `ArrayQueue` and `crossbeam-channel` is
//! measured in `bench/` (see the README).

use crate::daemon::frame::RxFrame;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::Thread;

/// What a producer does when its ring is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FullPolicy {
    /// Drop the frame and count it (live sources).
    Drop,
    /// Wait for room (replay).
    Wait,
}

/// Producer side of one source's ring.
pub struct RingProducer {
    inner: rtrb::Producer<RxFrame>,
    policy: FullPolicy,
    consumer_thread: Option<Thread>,
    dropped: Arc<AtomicU64>,
}

impl Drop for RingProducer {
    /// Abandons the ring, then wakes the consumer, so the filter thread sees the end at
    /// once instead of at its next idle timeout (the fields would drop after this body:
    /// the consumer could wake, still see the ring held, and sleep on).
    fn drop(&mut self) {
        let (stand_in, _) = rtrb::RingBuffer::new(1);
        drop(std::mem::replace(&mut self.inner, stand_in));
        if let Some(t) = &self.consumer_thread {
            t.unpark();
        }
    }
}

/// Consumer side of one source's ring.
pub struct RingConsumer {
    inner: rtrb::Consumer<RxFrame>,
    dropped: Arc<AtomicU64>,
}

/// Creates a ring of `capacity` frames.
pub fn ring(capacity: usize, policy: FullPolicy) -> (RingProducer, RingConsumer) {
    let (p, c) = rtrb::RingBuffer::new(capacity);
    let dropped = Arc::new(AtomicU64::new(0));
    (
        RingProducer {
            inner: p,
            policy,
            consumer_thread: None,
            dropped: dropped.clone(),
        },
        RingConsumer { inner: c, dropped },
    )
}

impl RingProducer {
    /// The thread to unpark after each push (the filter thread).
    pub fn set_consumer_thread(&mut self, t: Thread) {
        self.consumer_thread = Some(t);
    }

    /// Pushes a frame; returns false when it was dropped (ring full under
    /// [`FullPolicy::Drop`], or the consumer is gone).
    pub fn push(&mut self, f: RxFrame) -> bool {
        let mut item = f;
        let mut waits = 0u32;
        loop {
            match self.inner.push(item) {
                Ok(()) => {
                    if let Some(t) = &self.consumer_thread {
                        t.unpark();
                    }
                    return true;
                }
                Err(rtrb::PushError::Full(back)) => {
                    if self.policy == FullPolicy::Drop || self.inner.is_abandoned() {
                        self.dropped.fetch_add(1, Ordering::Relaxed);
                        return false;
                    }
                    item = back;
                    if let Some(t) = &self.consumer_thread {
                        t.unpark();
                    }
                    // A full ring holds milliseconds of work: after a few yields, sleep
                    // rather than spin, so a replay does not take the filter's core.
                    waits += 1;
                    if waits < 8 {
                        std::thread::yield_now();
                    } else {
                        std::thread::sleep(std::time::Duration::from_micros(200));
                    }
                }
            }
        }
    }

    /// Frames dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl RingConsumer {
    /// Next frame, if any.
    pub fn pop(&mut self) -> Option<RxFrame> {
        self.inner.pop().ok()
    }

    /// True when the producer is gone and nothing is left to read.
    pub fn is_finished(&self) -> bool {
        self.inner.is_abandoned() && self.inner.is_empty()
    }

    /// Frames the producer dropped because this ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// The `[ring]` table as written (`config/vgyro.toml` documents it).
#[derive(Debug, serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RingRaw {
    capacity_frames: Option<usize>,
}

/// Validated `[ring]` settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RingConfig {
    /// Capacity of each reader -> filter ring, frames.
    pub capacity_frames: usize,
}

/// Most frames a ring holds (`[ring] capacity_frames`): 2^24, about 23 h at 200 Hz.
pub const MAX_CAPACITY_FRAMES: usize = 1 << 24;

impl RingRaw {
    /// The validated table; errors name the key under `ring.`.
    pub fn validate(&self) -> Result<RingConfig, crate::config::key::KeyError> {
        let capacity_frames = self.capacity_frames.unwrap_or(4096);
        if !(2..=MAX_CAPACITY_FRAMES).contains(&capacity_frames) {
            return Err(crate::config::key::KeyError::new(
                "ring.capacity_frames",
                format!("{capacity_frames} frames is outside 2..={MAX_CAPACITY_FRAMES}"),
            ));
        }
        Ok(RingConfig { capacity_frames })
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use vgyro_protocol::{Frame, Sample, Status, MAX_GYROS};

    fn frame(seq: u16) -> RxFrame {
        RxFrame {
            frame: Frame::Sample(Sample {
                seq,
                t_us: 0,
                n_gyros: 1,
                status: Status(0),
                temp: 0,
                accel: [0; 3],
                mag: [0; 3],
                gyro: [[0; 3]; MAX_GYROS],
            }),
            host_ns: 0,
            offset: 0,
            source: 0,
        }
    }

    #[test]
    fn full_ring_drops_and_counts_under_drop_policy() {
        let (mut p, mut c) = ring(4, FullPolicy::Drop);
        for i in 0..10 {
            p.push(frame(i));
        }
        assert_eq!(p.dropped(), 6);
        assert_eq!(c.dropped(), 6);
        let seqs: Vec<u16> = std::iter::from_fn(|| c.pop())
            .map(|f| match f.frame {
                Frame::Sample(s) => s.seq,
                _ => unreachable!(),
            })
            .collect();
        assert_eq!(seqs, vec![0, 1, 2, 3]);
    }

    #[test]
    fn wait_policy_delivers_everything_to_a_slow_consumer() {
        let (mut p, mut c) = ring(2, FullPolicy::Wait);
        let consumer = std::thread::spawn(move || {
            let mut got = Vec::new();
            while !c.is_finished() {
                if let Some(f) = c.pop() {
                    if let Frame::Sample(s) = f.frame {
                        got.push(s.seq);
                    }
                    std::thread::sleep(std::time::Duration::from_micros(50));
                }
            }
            got
        });
        for i in 0..200 {
            assert!(p.push(frame(i)));
        }
        drop(p);
        let got = consumer.join().unwrap();
        assert_eq!(got, (0..200).collect::<Vec<_>>());
    }

    #[test]
    fn a_producer_s_end_wakes_the_parked_consumer_at_once() {
        let (mut p, c) = ring(4, FullPolicy::Drop);
        let (tx, rx) = crossbeam_channel::bounded(1);
        let consumer = std::thread::spawn(move || {
            let _ = tx.send(std::thread::current());
            let t0 = std::time::Instant::now();
            // As the filter thread: sleep until woken (10 s here, far past its timeout).
            while !c.is_finished() && t0.elapsed() < std::time::Duration::from_secs(30) {
                std::thread::park_timeout(std::time::Duration::from_secs(10));
            }
            t0.elapsed()
        });
        p.set_consumer_thread(rx.recv().unwrap());
        drop(p);
        let waited = consumer.join().unwrap();
        assert!(waited < std::time::Duration::from_secs(5), "{waited:?}");
    }

    #[test]
    fn abandoned_consumer_does_not_hang_a_waiting_producer() {
        let (mut p, c) = ring(1, FullPolicy::Wait);
        assert!(p.push(frame(0)));
        drop(c);
        assert!(!p.push(frame(1)));
    }
}

#[cfg(test)]
mod config_tests {
    use super::*;

    #[test]
    fn capacity_errors_name_the_full_key_and_the_value() {
        let raw: RingRaw = toml::from_str("capacity_frames = 1").unwrap();
        let e = raw.validate().unwrap_err();
        assert_eq!(e.key, "ring.capacity_frames");
        assert_eq!(e.message, "1 frames is outside 2..=16777216");
        let raw: RingRaw = toml::from_str("").unwrap();
        assert_eq!(raw.validate().unwrap().capacity_frames, 4096);
    }
}
