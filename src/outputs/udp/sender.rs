//! The UDP output, run by the filter thread itself, right after each sample's estimates:
//! one socket per destination, batching (`samples_per_datagram`, or whatever is waiting
//! after `max_delay`), one encoding per datagram sent to every destination.
//!
//! It used to be a thread of its own behind a channel, fed by the output thread; those
//! two hand-offs cost a thread wake-up each per sample (together about 1.3 % of a core at
//! 200 Hz here, `bench/soak.py`). The sockets are non-blocking, so a send never waits for
//! the network: a full socket buffer or an unreachable destination is a failed send,
//! counted per destination and logged once per burst (a burst starts at an error after
//! [`BURST_QUIET`] without one, and is reminded of at most every [`BURST_REMIND`]).
//! Sockets are connected (so a closed port reports `ECONNREFUSED`); a destination whose
//! socket cannot be opened (no route, no interface) is retried at most once per
//! [`REOPEN_EVERY`].
//!
//! [`UdpControl::reconfigure`] (SIGHUP) hands new settings and destinations to the filter
//! thread through a control channel, without losing samples; unchanged destinations keep
//! their socket and counters.

use super::config::{Destination, DestinationKind, UdpConfig, UdpFormat};
use super::format::{encode_binary, encode_json};
use super::UdpSample;
use crossbeam_channel::{Receiver, Sender};
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// An error after this long without one starts a new burst (and is logged).
pub const BURST_QUIET: Duration = Duration::from_secs(2);
/// A burst longer than this is logged again, with the count since the last log line.
pub const BURST_REMIND: Duration = Duration::from_secs(10);
/// A destination without a socket is reopened at most this often.
pub const REOPEN_EVERY: Duration = Duration::from_secs(1);

#[derive(Default)]
struct Counters {
    samples: AtomicU64,
    datagrams: AtomicU64,
    bytes: AtomicU64,
    send_errors: AtomicU64,
    error_logs: AtomicU64,
    reconfigures: AtomicU64,
}

/// Totals of the sender, all destinations together.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct UdpCountersSnapshot {
    /// Samples handed to the output.
    pub samples: u64,
    /// Datagrams sent successfully (one per destination).
    pub datagrams: u64,
    pub bytes: u64,
    /// Failed sends, and sends skipped for want of a socket.
    pub send_errors: u64,
    /// Log lines written about send errors (one per burst, plus reminders).
    pub error_logs: u64,
    pub reconfigures: u64,
}

impl Counters {
    fn snapshot(&self) -> UdpCountersSnapshot {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        UdpCountersSnapshot {
            samples: g(&self.samples),
            datagrams: g(&self.datagrams),
            bytes: g(&self.bytes),
            send_errors: g(&self.send_errors),
            error_logs: g(&self.error_logs),
            reconfigures: g(&self.reconfigures),
        }
    }
}

/// Per-destination totals.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DestinationSummary {
    pub destination: String,
    pub datagrams: u64,
    pub errors: u64,
    /// Error bursts (each logged once).
    pub bursts: u64,
}

/// What the output did, returned when it is finished.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct UdpSummary {
    pub totals: UdpCountersSnapshot,
    /// Every destination it ever had, in the order they were added.
    pub destinations: Vec<DestinationSummary>,
}

/// The reload side (SIGHUP): cheap to clone, never blocks.
#[derive(Clone)]
pub struct UdpControl {
    ctl: Sender<UdpConfig>,
    counters: Arc<Counters>,
}

impl std::fmt::Debug for UdpControl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpControl").finish_non_exhaustive()
    }
}

impl UdpControl {
    /// Replaces the settings and destinations; they take effect at the owner's next
    /// [`UdpOutput::apply_pending`] (the filter thread calls it between two samples, and
    /// at least every [`crate::daemon::filter_thread::IDLE`] when no data comes). Never blocks.
    pub fn reconfigure(&self, cfg: UdpConfig) {
        // The control channel is unbounded; it only fails once the output is gone.
        let _ = self.ctl.send(cfg);
    }

    pub fn counters(&self) -> UdpCountersSnapshot {
        self.counters.snapshot()
    }
}

/// The UDP output and its control handle.
pub fn udp_output(cfg: UdpConfig) -> (UdpOutput, UdpControl) {
    let (ctl, ctl_rx) = crossbeam_channel::unbounded();
    let counters = Arc::new(Counters::default());
    (
        UdpOutput {
            w: Worker::new(cfg, counters.clone()),
            ctl: ctl_rx,
        },
        UdpControl { ctl, counters },
    )
}

/// See the module doc. Owned by the thread that sends (the filter thread).
pub struct UdpOutput {
    w: Worker,
    ctl: Receiver<UdpConfig>,
}

impl std::fmt::Debug for UdpOutput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpOutput")
            .field("destinations", &self.w.dests.len())
            .finish_non_exhaustive()
    }
}

impl UdpOutput {
    /// Adds one sample to the batch; sends the batch when it is full.
    pub fn send(&mut self, s: &UdpSample) {
        self.w.c.samples.fetch_add(1, Ordering::Relaxed);
        self.w.push(*s);
    }

    /// When the batch waiting now must leave (`max_delay` after its first sample).
    pub fn deadline(&self) -> Option<Instant> {
        self.w.first_at.map(|t| t + self.w.cfg.max_delay)
    }

    /// Sends the waiting batch if its deadline is at or before `now`.
    pub fn poll(&mut self, now: Instant) {
        if self.deadline().is_some_and(|d| d <= now) {
            self.w.flush();
        }
    }

    /// Applies every reconfiguration [`UdpControl::reconfigure`] sent since the last call
    /// (what is batched leaves first, under the old settings).
    pub fn apply_pending(&mut self) {
        while let Ok(cfg) = self.ctl.try_recv() {
            self.w.reconfigure(cfg);
        }
    }

    /// Sends what is batched and returns the totals.
    pub fn finish(mut self) -> UdpSummary {
        self.apply_pending();
        self.w.finish()
    }
}

/// Socket options that a destination's socket depends on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct SockOpts {
    ttl: u32,
    mloop: bool,
    broadcast: bool,
}

fn open_socket(d: &Destination, o: SockOpts) -> std::io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let addr = d.addr;
    let s = Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP))?;
    let local: SocketAddr = match addr {
        SocketAddr::V4(_) => (std::net::Ipv4Addr::UNSPECIFIED, 0).into(),
        SocketAddr::V6(_) => (std::net::Ipv6Addr::UNSPECIFIED, 0).into(),
    };
    s.bind(&local.into())?;
    s.set_nonblocking(true)?;
    match addr {
        SocketAddr::V4(_) => {
            if o.broadcast || d.kind == DestinationKind::Broadcast {
                s.set_broadcast(true)?;
            }
            if d.kind == DestinationKind::Multicast {
                s.set_multicast_ttl_v4(o.ttl)?;
                s.set_multicast_loop_v4(o.mloop)?;
            }
        }
        SocketAddr::V6(a) => {
            if d.kind == DestinationKind::Multicast {
                s.set_multicast_hops_v6(o.ttl)?;
                s.set_multicast_loop_v6(o.mloop)?;
                if a.scope_id() != 0 {
                    s.set_multicast_if_v6(a.scope_id())?;
                }
            }
        }
    }
    s.connect(&addr.into())?;
    Ok(s.into())
}

struct Dest {
    /// Order of creation (for the summary).
    id: u64,
    d: Destination,
    sock: Option<UdpSocket>,
    opened_at: Option<Instant>,
    /// Why the last open failed (for the log line of the sends it makes fail).
    open_error: String,
    sum: DestinationSummary,
    last_error: Option<Instant>,
    last_log: Option<Instant>,
    errors_since_log: u64,
}

impl Dest {
    fn new(id: u64, d: Destination, o: SockOpts, now: Instant) -> Self {
        let mut x = Dest {
            id,
            sum: DestinationSummary {
                destination: d.text.clone(),
                ..Default::default()
            },
            d,
            sock: None,
            opened_at: None,
            open_error: String::new(),
            last_error: None,
            last_log: None,
            errors_since_log: 0,
        };
        x.open(o, now);
        x
    }

    /// Opens the socket; on failure the error is returned for the send path to count.
    fn open(&mut self, o: SockOpts, now: Instant) -> Option<std::io::Error> {
        self.opened_at = Some(now);
        match open_socket(&self.d, o) {
            Ok(s) => {
                self.sock = Some(s);
                None
            }
            Err(e) => {
                self.open_error = e.to_string();
                Some(e)
            }
        }
    }

    fn send(&mut self, buf: &[u8], o: SockOpts, now: Instant, c: &Counters) {
        if self.sock.is_none() {
            let due = self.opened_at.is_none_or(|t| now - t >= REOPEN_EVERY);
            let e = if due { self.open(o, now) } else { None };
            if self.sock.is_none() {
                let e = e.unwrap_or_else(|| {
                    std::io::Error::other(format!("no socket: {}", self.open_error))
                });
                self.error(&e, "open", now, c);
                return;
            }
        }
        let Some(sock) = &self.sock else { return };
        match sock.send(buf) {
            Ok(n) => {
                self.sum.datagrams += 1;
                c.datagrams.fetch_add(1, Ordering::Relaxed);
                c.bytes.fetch_add(n as u64, Ordering::Relaxed);
                if let Some(t) = self.last_error {
                    if now - t >= BURST_QUIET {
                        tracing::info!(
                            destination = %self.d,
                            errors = self.errors_since_log,
                            "UDP destination recovered"
                        );
                        self.last_error = None;
                        self.errors_since_log = 0;
                    }
                }
            }
            Err(e) => self.error(&e, "send", now, c),
        }
    }

    fn error(&mut self, e: &std::io::Error, what: &str, now: Instant, c: &Counters) {
        self.sum.errors += 1;
        self.errors_since_log += 1;
        c.send_errors.fetch_add(1, Ordering::Relaxed);
        let new_burst = self.last_error.is_none_or(|t| now - t >= BURST_QUIET);
        self.last_error = Some(now);
        if new_burst {
            self.sum.bursts += 1;
            c.error_logs.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(
                destination = %self.d,
                error = %e,
                "UDP {what} failed; further errors of this burst are counted, not logged"
            );
            self.last_log = Some(now);
            self.errors_since_log = 1;
        } else if self.last_log.is_none_or(|t| now - t >= BURST_REMIND) {
            c.error_logs.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(
                destination = %self.d,
                error = %e,
                errors = self.errors_since_log,
                "UDP {what} still failing"
            );
            self.last_log = Some(now);
            self.errors_since_log = 0;
        }
    }
}

struct Worker {
    cfg: UdpConfig,
    dests: Vec<Dest>,
    retired: Vec<(u64, DestinationSummary)>,
    next_id: u64,
    pending: Vec<UdpSample>,
    first_at: Option<Instant>,
    seq: u32,
    buf: Vec<u8>,
    c: Arc<Counters>,
}

impl Worker {
    fn new(cfg: UdpConfig, c: Arc<Counters>) -> Self {
        let now = Instant::now();
        let o = opts(&cfg);
        let dests = cfg
            .destinations
            .iter()
            .enumerate()
            .map(|(i, d)| Dest::new(i as u64, d.clone(), o, now))
            .collect();
        Worker {
            next_id: cfg.destinations.len() as u64,
            cfg,
            dests,
            retired: Vec::new(),
            pending: Vec::new(),
            first_at: None,
            seq: 0,
            buf: Vec::with_capacity(2048),
            c,
        }
    }

    fn finish(mut self) -> UdpSummary {
        self.flush();
        let mut all = std::mem::take(&mut self.retired);
        all.extend(self.dests.iter().map(|d| (d.id, d.sum.clone())));
        all.sort_by_key(|(id, _)| *id);
        UdpSummary {
            totals: self.c.snapshot(),
            destinations: all.into_iter().map(|(_, s)| s).collect(),
        }
    }

    fn push(&mut self, s: UdpSample) {
        self.pending.push(s);
        self.first_at.get_or_insert_with(Instant::now);
        if self.pending.len() >= self.cfg.samples_per_datagram {
            self.flush();
        }
    }

    fn flush(&mut self) {
        let per = self.cfg.samples_per_datagram.max(1);
        let pending = std::mem::take(&mut self.pending);
        self.first_at = None;
        let o = opts(&self.cfg);
        for chunk in pending.chunks(per) {
            match self.cfg.format {
                UdpFormat::Binary => encode_binary(self.seq, chunk, &mut self.buf),
                UdpFormat::Json => encode_json(chunk, self.cfg.json_batch, &mut self.buf),
            }
            self.seq = self.seq.wrapping_add(1);
            let now = Instant::now();
            for d in self.dests.iter_mut() {
                d.send(&self.buf, o, now, &self.c);
            }
        }
        self.pending = pending;
        self.pending.clear();
    }

    fn reconfigure(&mut self, cfg: UdpConfig) {
        // What is batched leaves with the settings it was batched under.
        self.flush();
        let old_o = opts(&self.cfg);
        let o = opts(&cfg);
        let now = Instant::now();
        let mut old = std::mem::take(&mut self.dests);
        let mut added = Vec::new();
        for d in &cfg.destinations {
            match old.iter().position(|x| x.d.addr == d.addr) {
                Some(i) => {
                    let mut x = old.swap_remove(i);
                    if o != old_o {
                        x.sock = None;
                        x.open(o, now);
                    }
                    x.d = d.clone();
                    self.dests.push(x);
                }
                None => {
                    added.push(d.text.clone());
                    self.dests.push(Dest::new(self.next_id, d.clone(), o, now));
                    self.next_id += 1;
                }
            }
        }
        let removed: Vec<String> = old.iter().map(|x| x.d.text.clone()).collect();
        self.retired.extend(old.into_iter().map(|x| (x.id, x.sum)));
        self.cfg = cfg;
        self.c.reconfigures.fetch_add(1, Ordering::Relaxed);
        tracing::info!(
            destinations = self.dests.len(),
            added = ?added,
            removed = ?removed,
            format = ?self.cfg.format,
            samples_per_datagram = self.cfg.samples_per_datagram,
            "UDP output reconfigured"
        );
    }
}

fn opts(c: &UdpConfig) -> SockOpts {
    SockOpts {
        ttl: c.multicast_ttl,
        mloop: c.multicast_loop,
        broadcast: c.broadcast,
    }
}
