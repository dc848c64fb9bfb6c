//! [`ViewerLink`]: a gRPC client sink (to a spawned or running viewer) whose memory stays
//! bounded when the viewer is not there, and which reconnects when it comes back.
//!
//! Rerun's own `GrpcSink` queues 100 messages and then blocks its caller while it is still
//! connecting, and once a connection has failed it never tries again (the data is then
//! silently discarded). The link wraps one:
//! - connected: messages go straight through (backlog first, in order);
//! - connecting or disconnected: messages wait in a backlog of at most `backlog_bytes`;
//!   when it is full the *oldest* are dropped and counted ([`LinkStats::dropped`]);
//!   the stores' `SetStoreInfo`s and the blueprint are kept aside (never dropped);
//! - no `GrpcSink` exists while the viewer is away: every [`RETRY`] a probe thread tries a
//!   plain TCP connection to the viewer's port, and only when that is accepted is a
//!   `GrpcSink` made. Rerun's client, left connecting, retries every 100 ms on a runtime
//!   of its own (0.7 % of a core here, for nobody), and once a connection has failed it
//!   never tries again. A client still connecting after [`GIVE_UP`] (something else on
//!   the port) is dropped and the probing starts over;
//! - on connection: the store infos and the blueprint first, then the backlog in order;
//!   when the viewer may lack the static data (a viewer after another, or the backlog
//!   dropped some), [`LinkStats::epoch`] is bumped so the Rerun thread logs it again.
//!
//! A connected but stalled viewer can still block the sender in Rerun's client (its queue
//! of 100 messages has no time limit); a flush waits at most 250 ms, a client is always
//! dropped on a thread of its own (Rerun's flushes on drop), and the pipeline joins the
//! Rerun thread with a deadline, so shutdown never hangs on a viewer.

use rerun::external::re_uri::ProxyUri;
use rerun::log::LogMsg;
use rerun::sink::{GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};
use rerun::SizeBytes as _;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Time between two probes of an absent viewer.
pub const RETRY: Duration = Duration::from_secs(1);
/// Longest a probe's TCP connection attempt waits.
const PROBE_TIMEOUT: Duration = Duration::from_millis(800);
/// A gRPC client not connected after this long is given up (and the probing resumes).
pub const GIVE_UP: Duration = Duration::from_secs(10);

/// What a link reports (shared with the Rerun thread).
#[derive(Debug, Default)]
pub struct LinkStats {
    /// Messages dropped from the backlog (viewer away too long), cumulative.
    pub dropped: AtomicU64,
    /// Bytes held in the backlog now.
    pub backlog_bytes: AtomicU64,
    /// Incremented when a viewer connects that may lack the static data (a new viewer
    /// after another, or after the backlog dropped messages).
    pub epoch: AtomicU64,
    pub connected: AtomicBool,
    /// gRPC clients made (one per probe that found the port open).
    pub clients: AtomicU64,
}

/// A probe's outcome, written by its thread.
const PROBE_PENDING: u8 = 0;
const PROBE_OPEN: u8 = 1;
const PROBE_CLOSED: u8 = 2;

struct State {
    /// `None` while the viewer is away (probed, not connected to).
    sink: Option<GrpcSink>,
    /// The probe in flight, if any.
    probe: Option<Arc<std::sync::atomic::AtomicU8>>,
    /// The current sink has been sent the store infos and the blueprint.
    primed: bool,
    /// Some sink was.
    ever_primed: bool,
    /// What every viewer needs and the backlog never drops, in arrival order: the
    /// stores' `SetStoreInfo`s, the blueprint store's messages and its activation.
    persistent: Vec<LogMsg>,
    backlog: VecDeque<(LogMsg, u64)>,
    backlog_bytes: u64,
    /// When the last probe failed or client was given up (the next probe is [`RETRY`]
    /// later).
    failed_at: Option<Instant>,
}

/// See the module doc.
pub struct ViewerLink {
    uri: ProxyUri,
    limit: u64,
    state: Mutex<State>,
    stats: Arc<LinkStats>,
}

impl ViewerLink {
    /// A link to `url` (`rerun+http://host:port/proxy`) holding at most `backlog_bytes`.
    pub fn new(url: &str, backlog_bytes: u64) -> Result<(ViewerLink, Arc<LinkStats>), String> {
        let uri: ProxyUri = url
            .parse()
            .map_err(|e| format!("`{url}` is not a viewer address: {e}"))?;
        let stats = Arc::new(LinkStats::default());
        let link = ViewerLink {
            uri: uri.clone(),
            limit: backlog_bytes,
            state: Mutex::new(State {
                sink: None,
                probe: None,
                primed: false,
                ever_primed: false,
                persistent: Vec::new(),
                backlog: VecDeque::new(),
                backlog_bytes: 0,
                failed_at: None,
            }),
            stats: stats.clone(),
        };
        Ok((link, stats))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A panic while holding the lock leaves plain data behind; go on with it.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Forwards the backlog when connected (after the store infos and the blueprint, which
    /// never wait in the backlog, so that dropping old data never drops them); while no
    /// client runs, probes the port every [`RETRY`] and starts one when it is open.
    /// Returns whether messages can go straight to the sink.
    fn service(&self, st: &mut State) -> bool {
        let now = Instant::now();
        let status = st.sink.as_ref().map(GrpcSink::status);
        match status {
            Some(GrpcSinkConnectionState::Connected) => {
                self.stats.connected.store(true, Ordering::Relaxed);
                let Some(sink) = st.sink.as_ref() else {
                    return false;
                };
                if !st.primed {
                    for m in &st.persistent {
                        sink.send(m.clone());
                    }
                    st.primed = true;
                    // A new viewer, or old data (static data among it) dropped: the
                    // Rerun thread logs its static data again.
                    if st.ever_primed || self.stats.dropped.load(Ordering::Relaxed) > 0 {
                        self.stats.epoch.fetch_add(1, Ordering::Relaxed);
                    }
                    st.ever_primed = true;
                }
                while let Some((m, size)) = st.backlog.pop_front() {
                    st.backlog_bytes -= size;
                    sink.send(m);
                }
                self.stats.backlog_bytes.store(0, Ordering::Relaxed);
                true
            }
            Some(GrpcSinkConnectionState::Connecting { started }) => {
                if now.duration_since(started) >= GIVE_UP {
                    tracing::debug!(uri = %self.uri, "rerun: viewer port open but no gRPC; probing again");
                    retire(st.sink.take());
                    st.failed_at = Some(now);
                }
                false
            }
            Some(GrpcSinkConnectionState::Disconnected(_)) => {
                self.stats.connected.store(false, Ordering::Relaxed);
                retire(st.sink.take());
                st.failed_at = Some(now);
                false
            }
            None => {
                self.stats.connected.store(false, Ordering::Relaxed);
                match st.probe.as_ref().map(|p| p.load(Ordering::Acquire)) {
                    Some(PROBE_OPEN) => {
                        st.probe = None;
                        self.stats.clients.fetch_add(1, Ordering::Relaxed);
                        st.sink = Some(GrpcSink::new(self.uri.clone()));
                        st.primed = false;
                    }
                    Some(PROBE_PENDING) => {}
                    Some(_) => {
                        st.probe = None;
                        st.failed_at = Some(now);
                    }
                    None => {
                        if st.failed_at.is_none_or(|t| now.duration_since(t) >= RETRY) {
                            st.probe = probe(&self.uri);
                            if st.probe.is_none() {
                                st.failed_at = Some(now);
                            }
                        }
                    }
                }
                false
            }
        }
    }

    fn hold(&self, st: &mut State, msg: LogMsg) {
        let size = msg.total_size_bytes();
        st.backlog.push_back((msg, size));
        st.backlog_bytes += size;
        while st.backlog_bytes > self.limit {
            match st.backlog.pop_front() {
                Some((_, s)) => {
                    st.backlog_bytes -= s;
                    self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                }
                None => break,
            }
        }
        self.stats
            .backlog_bytes
            .store(st.backlog_bytes, Ordering::Relaxed);
    }
}

/// Starts a thread that tries a TCP connection to the viewer's port (the name resolved
/// there too, so a slow resolver never holds up the Rerun thread).
fn probe(uri: &ProxyUri) -> Option<Arc<std::sync::atomic::AtomicU8>> {
    use std::net::ToSocketAddrs as _;
    let host = uri.origin.format_host();
    let host = host
        .trim_start_matches('[')
        .trim_end_matches(']')
        .to_string();
    let port = uri.origin.port;
    let out = Arc::new(std::sync::atomic::AtomicU8::new(PROBE_PENDING));
    let o = out.clone();
    std::thread::Builder::new()
        .name("vgyro-rerun-probe".into())
        .spawn(move || {
            let open = (host.as_str(), port)
                .to_socket_addrs()
                .is_ok_and(|mut addrs| {
                    addrs.any(|a| std::net::TcpStream::connect_timeout(&a, PROBE_TIMEOUT).is_ok())
                });
            o.store(
                if open { PROBE_OPEN } else { PROBE_CLOSED },
                Ordering::Release,
            );
        })
        .ok()?;
    Some(out)
}

/// Messages every viewer needs: never dropped, sent first on each connection.
fn is_persistent(msg: &LogMsg) -> bool {
    match msg {
        LogMsg::SetStoreInfo(_) | LogMsg::BlueprintActivationCommand(_) => true,
        LogMsg::ArrowMsg(store, _) => store.is_blueprint(),
    }
}

/// Drops a gRPC client off the caller's thread: Rerun's client flushes on drop and waits
/// (in 1 s steps while still connecting, without limit on a stalled viewer).
fn retire(sink: Option<GrpcSink>) {
    if let Some(s) = sink {
        let _ = std::thread::Builder::new()
            .name("vgyro-rerun-retire".into())
            .spawn(move || drop(s));
    }
}

/// Longest a flush waits for a viewer.
const FLUSH_LIMIT: Duration = Duration::from_millis(250);

impl LogSink for ViewerLink {
    fn send(&self, msg: LogMsg) {
        let mut st = self.lock();
        let direct = self.service(&mut st);
        if is_persistent(&msg) {
            st.persistent.push(msg.clone());
            // Not connected: it goes out first when a connection comes up.
            if !direct {
                return;
            }
        }
        match (&st.sink, direct) {
            (Some(sink), true) => sink.send(msg),
            _ => self.hold(&mut st, msg),
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        let mut st = self.lock();
        match (self.service(&mut st), &st.sink) {
            (true, Some(sink)) => sink.flush_blocking(timeout.min(FLUSH_LIMIT)),
            _ => Err(SinkFlushError::failed(format!(
                "viewer at {} not connected; {} messages held",
                self.uri,
                st.backlog.len()
            ))),
        }
    }
}

impl Drop for ViewerLink {
    fn drop(&mut self) {
        let sink = self.lock().sink.take();
        retire(sink);
    }
}

/// A shared handle, so that the Rerun thread can [`ViewerLink::poll`] the link that the
/// recording stream owns.
#[derive(Clone)]
pub struct SharedLink(pub Arc<ViewerLink>);

impl LogSink for SharedLink {
    fn send(&self, msg: LogMsg) {
        self.0.send(msg);
    }
    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        self.0.flush_blocking(timeout)
    }
}

impl ViewerLink {
    /// Services the link without a message (the Rerun thread calls it when idle), so a
    /// backlog drains and a reconnect happens even when nothing new is logged.
    pub fn poll(&self) {
        let mut st = self.lock();
        self.service(&mut st);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unreachable_url() -> String {
        // A port nobody listens on: bind one, learn it, close it.
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        drop(l);
        format!("rerun+http://127.0.0.1:{port}/proxy")
    }

    #[test]
    fn backlog_is_bounded_and_drops_the_oldest() {
        let (link, stats) = ViewerLink::new(&unreachable_url(), 64 * 1024).unwrap();
        let (rec, _storage) = rerun::RecordingStreamBuilder::new("vgyro_link_test")
            .memory()
            .unwrap();
        // Real messages of a realistic size: chunks from a memory recording.
        for i in 0..200 {
            rec.set_duration_secs("t", i as f64);
            rec.log("x", &rerun::Scalars::new((0..64).map(|k| k as f64)))
                .unwrap();
        }
        rec.flush_blocking().unwrap();
        let msgs = _storage.take();
        assert!(msgs.len() > 1);
        let one = msgs.iter().map(|m| m.total_size_bytes()).max().unwrap();
        for _ in 0..200 {
            for m in &msgs {
                link.send(m.clone());
            }
        }
        let held = stats.backlog_bytes.load(Ordering::Relaxed);
        assert!(held <= 64 * 1024, "held {held}");
        assert!(held + one > 64 * 1024 / 2, "held {held}, one message {one}");
        assert!(stats.dropped.load(Ordering::Relaxed) > 0);
        assert!(!stats.connected.load(Ordering::Relaxed));
    }

    #[test]
    fn no_client_until_the_port_opens() {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        drop(l);
        let (link, stats) =
            ViewerLink::new(&format!("rerun+http://127.0.0.1:{port}/proxy"), 1 << 20).unwrap();
        let polls = |until: Duration| {
            let t = Instant::now();
            while t.elapsed() < until {
                link.poll();
                if stats.clients.load(Ordering::Relaxed) > 0 {
                    return true;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            false
        };
        // Nobody there: probes only, no gRPC client (and none of its runtime's retries).
        assert!(!polls(RETRY * 2 + Duration::from_millis(500)));
        // Something accepts on the port: the next probe makes a client.
        let _l = std::net::TcpListener::bind(("127.0.0.1", port)).unwrap();
        assert!(polls(RETRY * 3), "no client after the port opened");
        assert_eq!(stats.clients.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn a_bad_address_is_an_error() {
        assert!(ViewerLink::new("http://x", 1).is_err());
    }
}
