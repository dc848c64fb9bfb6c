//! The service manager's side of the daemon: systemd's notification protocol
//! (sd_notify(3), through the `sd-notify` crate) for `Type=notify` units.
//!
//! - `READY=1` once the filter thread runs and every `[[serial]]` port has been opened or
//!   has failed its first open attempt ([`ready`], sent by `pipeline::run`). Readiness
//!   cannot wait for a cable: a daemon whose board is unplugged at boot is up, logs the
//!   port it waits for, and says so in `STATUS=`.
//! - `WATCHDOG=1` every half `WatchdogSec=`, but only while the filter thread makes
//!   progress ([`WatchdogGate`]): its loop bumps a counter on every pass, idle passes
//!   included (it wakes at least every few milliseconds), so a wedged filter thread stops
//!   the pings and systemd restarts the daemon. A quiet port does not.
//! - `STATUS=` the health line, every `[run] health_period_s` (the output thread).
//! - `STOPPING=1` when a stop begins.
//!
//! Without `NOTIFY_SOCKET` (not under systemd, or `Type=simple`) every call is a no-op.
//! Errors sending a notification are logged once and otherwise ignored: the daemon's
//! work does not depend on the service manager listening.

use sd_notify::NotifyState;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

static SEND_ERROR_LOGGED: AtomicBool = AtomicBool::new(false);

fn send(states: &[NotifyState]) {
    if let Err(e) = sd_notify::notify(false, states) {
        if !SEND_ERROR_LOGGED.swap(true, Ordering::Relaxed) {
            tracing::warn!(error = %e, "systemd notification not sent (NOTIFY_SOCKET)");
        }
    }
}

/// `READY=1` with a status line.
pub fn ready(status: &str) {
    send(&[NotifyState::Ready, NotifyState::Status(status)]);
}

/// `STATUS=...`
pub fn status(status: &str) {
    send(&[NotifyState::Status(status)]);
}

/// `STOPPING=1`
pub fn stopping() {
    send(&[NotifyState::Stopping, NotifyState::Status("stopping")]);
}

/// `WATCHDOG=1`
pub fn ping() {
    send(&[NotifyState::Watchdog]);
}

/// The interval between watchdog pings when the unit sets `WatchdogSec=` (systemd passes
/// `WATCHDOG_USEC` and `WATCHDOG_PID`): half the timeout, as sd_watchdog_enabled(3)
/// recommends. `None` without a watchdog.
pub fn watchdog_interval() -> Option<Duration> {
    let mut usec = 0;
    (sd_notify::watchdog_enabled(false, &mut usec) && usec > 0)
        .then(|| Duration::from_micros(usec / 2))
}

/// Decides each watchdog period whether the filter thread made progress since the last.
#[derive(Debug, Default)]
pub struct WatchdogGate {
    last: Option<u64>,
    /// Consecutive periods without progress.
    pub stalled_periods: u32,
}

impl WatchdogGate {
    /// `progress` is the filter thread's pass counter now; true: ping.
    pub fn check(&mut self, progress: u64) -> bool {
        let moved = self.last.is_none_or(|l| progress != l);
        self.last = Some(progress);
        if moved {
            self.stalled_periods = 0;
        } else {
            self.stalled_periods += 1;
        }
        moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gate_pings_only_on_progress() {
        let mut g = WatchdogGate::default();
        assert!(g.check(0), "the first period pings");
        assert!(g.check(5));
        assert!(!g.check(5), "no pass of the filter loop: no ping");
        assert!(!g.check(5));
        assert_eq!(g.stalled_periods, 2);
        assert!(g.check(6));
        assert_eq!(g.stalled_periods, 0);
    }

    #[test]
    fn no_watchdog_without_the_environment() {
        // WATCHDOG_PID must name this process: a variable inherited from a parent's unit
        // does not arm the watchdog here.
        if std::env::var_os("WATCHDOG_USEC").is_none() {
            assert_eq!(watchdog_interval(), None);
        }
    }
}
