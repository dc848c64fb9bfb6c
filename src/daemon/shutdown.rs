//! [`Shutdown`]: the one stop request every thread and task of a run shares, in place of a
//! `tokio::sync::watch` channel for the reader tasks and an `AtomicBool` per thread.
//!
//! It is set once ([`Shutdown::request`]) and never cleared. Threads poll it
//! ([`Shutdown::is_requested`]: one relaxed load, cheap enough for a per-chunk check in
//! the replay loop); tokio tasks await it ([`Shutdown::requested`], which wakes on the
//! request and resolves at once when it was already made). Clones share the request.
//! The order in which the threads then stop is [`crate::daemon::pipeline`]'s.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use tokio::sync::Notify;

/// A shared, one-way stop request (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct Shutdown(Arc<Inner>);

#[derive(Debug, Default)]
struct Inner {
    requested: AtomicBool,
    notify: Notify,
}

impl Shutdown {
    /// A request not made yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks every holder to stop; idempotent.
    pub fn request(&self) {
        self.0.requested.store(true, Ordering::Release);
        self.0.notify.notify_waiters();
    }

    /// Whether the stop was requested.
    pub fn is_requested(&self) -> bool {
        self.0.requested.load(Ordering::Acquire)
    }

    /// Resolves once the stop is requested (at once if it already was).
    pub async fn requested(&self) {
        loop {
            let notified = self.0.notify.notified();
            tokio::pin!(notified);
            // Registered before the flag is read, so a request between the two wakes it.
            notified.as_mut().enable();
            if self.is_requested() {
                return;
            }
            notified.await;
        }
    }

    /// The flag itself, for the simulated board's stream ([`crate::sim::board::run_pty`]),
    /// which sits below the daemon layer and takes a plain `&AtomicBool`.
    pub fn flag(&self) -> &AtomicBool {
        &self.0.requested
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_request_reaches_every_clone_threads_and_tasks() {
        let s = Shutdown::new();
        assert!(!s.is_requested());
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            // Tasks waiting before the request, on clones.
            let waiters: Vec<_> = (0..3)
                .map(|_| {
                    let c = s.clone();
                    tokio::spawn(async move { c.requested().await })
                })
                .collect();
            // A thread polling the flag.
            let polled = {
                let c = s.clone();
                std::thread::spawn(move || {
                    while !c.flag().load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                })
            };
            tokio::time::sleep(Duration::from_millis(20)).await;
            for w in &waiters {
                assert!(!w.is_finished(), "a waiter resolved before the request");
            }
            let requester = s.clone();
            std::thread::spawn(move || requester.request())
                .join()
                .unwrap();
            for w in waiters {
                tokio::time::timeout(Duration::from_secs(5), w)
                    .await
                    .expect("a waiter missed the request")
                    .unwrap();
            }
            polled.join().unwrap();
            // Awaited after the request: resolves at once; a second request is harmless.
            s.request();
            tokio::time::timeout(Duration::from_millis(100), s.requested())
                .await
                .expect("requested() after the request did not resolve");
        });
        assert!(s.is_requested());
    }
}
