//! The bounded queue in front of the Rerun thread.
//!
//! Several producers (the filter thread, the output thread), one consumer. Live, a full
//! queue drops its *oldest* message (`ArrayQueue::force_push`) and counts it, so the
//! viewer shows the latest state and no producer ever waits. In a replay
//! ([`FullPolicy::Wait`]) a producer sleeps 100 us at a time until there is room, so the
//! recording has every decimated sample; it gives up when the consumer is gone.
//!
//! The consumer sees the end of the stream when every producer has been dropped and the
//! queue is empty. It sleeps in [`VisualConsumer::wait`] between its flushes; nothing
//! wakes it per message (a wake-up per sample is what the queue saves the filter), only
//! the last producer's drop and, in a replay, a producer that finds the queue full.

use super::VisualMsg;
use crate::daemon::ring::FullPolicy;
use crossbeam_queue::ArrayQueue;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

struct Shared {
    q: ArrayQueue<VisualMsg>,
    dropped: AtomicU64,
    producers: AtomicUsize,
    consumer_alive: AtomicBool,
    /// The thread that last waited in [`VisualConsumer::wait`].
    consumer: std::sync::OnceLock<std::thread::Thread>,
}

impl Shared {
    fn wake_consumer(&self) {
        if let Some(t) = self.consumer.get() {
            t.unpark();
        }
    }
}

/// A producer's handle; clone it for another thread.
pub struct VisualProducer {
    shared: Arc<Shared>,
    policy: FullPolicy,
}

/// The Rerun thread's end.
pub struct VisualConsumer {
    shared: Arc<Shared>,
}

/// A queue of `capacity` messages (at least 1).
pub fn visual_queue(capacity: usize, policy: FullPolicy) -> (VisualProducer, VisualConsumer) {
    let shared = Arc::new(Shared {
        q: ArrayQueue::new(capacity.max(1)),
        dropped: AtomicU64::new(0),
        producers: AtomicUsize::new(1),
        consumer_alive: AtomicBool::new(true),
        consumer: std::sync::OnceLock::new(),
    });
    (
        VisualProducer {
            shared: shared.clone(),
            policy,
        },
        VisualConsumer { shared },
    )
}

impl VisualProducer {
    /// Queues `msg` (see the module doc for what happens when the queue is full).
    pub fn push(&self, msg: VisualMsg) {
        let s = &self.shared;
        match self.policy {
            FullPolicy::Drop => {
                if s.q.force_push(msg).is_some() {
                    s.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
            FullPolicy::Wait => {
                let mut msg = msg;
                loop {
                    match s.q.push(msg) {
                        Ok(()) => return,
                        Err(m) => {
                            if !s.consumer_alive.load(Ordering::Acquire) {
                                s.dropped.fetch_add(1, Ordering::Relaxed);
                                return;
                            }
                            msg = m;
                            s.wake_consumer();
                            std::thread::sleep(Duration::from_micros(100));
                        }
                    }
                }
            }
        }
    }

    /// Messages dropped so far (queue full, or no consumer).
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

impl std::fmt::Debug for VisualProducer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VisualProducer")
            .field("policy", &self.policy)
            .field("dropped", &self.dropped())
            .finish()
    }
}

impl Clone for VisualProducer {
    fn clone(&self) -> Self {
        self.shared.producers.fetch_add(1, Ordering::AcqRel);
        VisualProducer {
            shared: self.shared.clone(),
            policy: self.policy,
        }
    }
}

impl Drop for VisualProducer {
    fn drop(&mut self) {
        if self.shared.producers.fetch_sub(1, Ordering::AcqRel) == 1 {
            self.shared.wake_consumer();
        }
    }
}

impl VisualConsumer {
    pub fn pop(&self) -> Option<VisualMsg> {
        self.shared.q.pop()
    }

    /// Sleeps until `timeout` has passed, the last producer is dropped, or (replay) a
    /// producer finds the queue full. May return early.
    pub fn wait(&self, timeout: Duration) {
        let me = std::thread::current();
        let registered = self.shared.consumer.get_or_init(|| me.clone());
        if registered.id() != me.id() {
            // Another thread consumes now (not how the Rerun thread works): poll.
            std::thread::sleep(timeout.min(Duration::from_millis(1)));
            return;
        }
        if self.shared.producers.load(Ordering::Acquire) == 0 || self.shared.q.is_full() {
            return;
        }
        std::thread::park_timeout(timeout);
    }

    /// Every producer is gone and nothing is left to pop.
    pub fn is_finished(&self) -> bool {
        self.shared.producers.load(Ordering::Acquire) == 0 && self.shared.q.is_empty()
    }

    /// Messages the producers dropped so far.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for VisualConsumer {
    fn drop(&mut self) {
        self.shared.consumer_alive.store(false, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::outputs::telemetry::HealthSnapshot;

    fn msg(i: u64) -> VisualMsg {
        VisualMsg::Health(Box::new(HealthSnapshot {
            period_s: i as f64,
            ..HealthSnapshot::default()
        }))
    }

    fn period(m: VisualMsg) -> f64 {
        match m {
            VisualMsg::Health(h) => h.period_s,
            _ => f64::NAN,
        }
    }

    #[test]
    fn live_queue_drops_the_oldest_and_counts() {
        let (p, c) = visual_queue(4, FullPolicy::Drop);
        for i in 0..10 {
            p.push(msg(i));
        }
        assert_eq!(p.dropped(), 6);
        let got: Vec<f64> = std::iter::from_fn(|| c.pop()).map(period).collect();
        assert_eq!(got, vec![6.0, 7.0, 8.0, 9.0]);
        assert!(!c.is_finished());
        drop(p);
        assert!(c.is_finished());
    }

    #[test]
    fn replay_queue_waits_for_the_consumer_and_loses_nothing() {
        let (p, c) = visual_queue(2, FullPolicy::Wait);
        let p2 = p.clone();
        let h = std::thread::spawn(move || {
            for i in 0..200 {
                p2.push(msg(i));
            }
        });
        drop(p);
        let mut got = Vec::new();
        while !c.is_finished() {
            match c.pop() {
                Some(m) => got.push(period(m)),
                None => std::thread::yield_now(),
            }
        }
        h.join().unwrap();
        assert_eq!(got, (0..200).map(|i| i as f64).collect::<Vec<_>>());
        assert_eq!(c.dropped(), 0);
    }

    #[test]
    fn waiting_producer_gives_up_when_the_consumer_is_gone() {
        let (p, c) = visual_queue(1, FullPolicy::Wait);
        p.push(msg(0));
        drop(c);
        p.push(msg(1));
        assert_eq!(p.dropped(), 1);
    }
}
