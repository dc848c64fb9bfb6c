//! [`ViewerLink`]: a gRPC client sink (to a spawned or running viewer) whose memory stays
//! bounded when the viewer is not there, and which reconnects when it comes back.
//!
//! Rerun's own `GrpcSink` queues 100 messages and then blocks its caller while it is still
//! connecting, and once a connection has failed it never tries again (the data is then
//! silently discarded). The link wraps one:
//! - connected: messages go straight through (backlog first, in order);
//! - connecting or disconnected: messages wait in a backlog of at most `backlog_bytes`;
//!   when it is full the *oldest* are dropped and counted ([`LinkStats::dropped`]);
//! - disconnected: every [`RETRY`] a fresh `GrpcSink` is made; the recording's
//!   `SetStoreInfo` and the last blueprint are sent to it first, then the backlog, and
//!   [`LinkStats::epoch`] is bumped so the Rerun thread logs its static data again.
//!
//! Nothing here blocks longer than Rerun's own backpressure on a connected but slow viewer.

use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_uri::ProxyUri;
use rerun::log::LogMsg;
use rerun::sink::{GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};
use rerun::SizeBytes as _;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Time between reconnection attempts after a connection failed.
pub const RETRY: Duration = Duration::from_secs(2);

/// What a link reports (shared with the Rerun thread).
#[derive(Debug, Default)]
pub struct LinkStats {
    /// Messages dropped from the backlog (viewer away too long), cumulative.
    pub dropped: AtomicU64,
    /// Bytes held in the backlog now.
    pub backlog_bytes: AtomicU64,
    /// Incremented on every new connection attempt after a failure.
    pub epoch: AtomicU64,
    pub connected: AtomicBool,
}

struct State {
    sink: GrpcSink,
    store_infos: Vec<LogMsg>,
    blueprint: Option<(Vec<LogMsg>, BlueprintActivationCommand)>,
    backlog: VecDeque<(LogMsg, u64)>,
    backlog_bytes: u64,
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
                sink: GrpcSink::new(uri),
                store_infos: Vec::new(),
                blueprint: None,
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

    /// Forwards the backlog when connected; reconnects when the connection failed.
    fn service(&self, st: &mut State) -> bool {
        match st.sink.status() {
            GrpcSinkConnectionState::Connected => {
                self.stats.connected.store(true, Ordering::Relaxed);
                while let Some((m, size)) = st.backlog.pop_front() {
                    st.backlog_bytes -= size;
                    st.sink.send(m);
                }
                self.stats.backlog_bytes.store(0, Ordering::Relaxed);
                true
            }
            GrpcSinkConnectionState::Connecting { .. } => false,
            GrpcSinkConnectionState::Disconnected(_) => {
                self.stats.connected.store(false, Ordering::Relaxed);
                let now = Instant::now();
                match st.failed_at {
                    None => st.failed_at = Some(now),
                    Some(t) if now.duration_since(t) >= RETRY => {
                        st.failed_at = None;
                        st.sink = GrpcSink::new(self.uri.clone());
                        for m in &st.store_infos {
                            st.sink.send(m.clone());
                        }
                        if let Some((msgs, cmd)) = &st.blueprint {
                            st.sink.send_blueprint(msgs.clone(), cmd.clone());
                        }
                        self.stats.epoch.fetch_add(1, Ordering::Relaxed);
                    }
                    Some(_) => {}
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

impl LogSink for ViewerLink {
    fn send(&self, msg: LogMsg) {
        let mut st = self.lock();
        if let LogMsg::SetStoreInfo(_) = &msg {
            st.store_infos.push(msg.clone());
        }
        if self.service(&mut st) {
            st.sink.send(msg);
        } else {
            self.hold(&mut st, msg);
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        let mut st = self.lock();
        if self.service(&mut st) {
            st.sink.flush_blocking(timeout)
        } else {
            Err(SinkFlushError::failed(format!(
                "viewer at {} not connected; {} messages held",
                self.uri,
                st.backlog.len()
            )))
        }
    }

    fn send_blueprint(&self, blueprint: Vec<LogMsg>, activation_cmd: BlueprintActivationCommand) {
        let mut st = self.lock();
        st.blueprint = Some((blueprint.clone(), activation_cmd.clone()));
        if self.service(&mut st) {
            st.sink.send_blueprint(blueprint, activation_cmd);
        } else {
            // Sent on connection: the blueprint store's messages, then the activation.
            for m in blueprint {
                self.hold(&mut st, m);
            }
            self.hold(&mut st, LogMsg::BlueprintActivationCommand(activation_cmd));
        }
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
    fn send_blueprint(&self, blueprint: Vec<LogMsg>, activation_cmd: BlueprintActivationCommand) {
        self.0.send_blueprint(blueprint, activation_cmd);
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
    fn a_bad_address_is_an_error() {
        assert!(ViewerLink::new("http://x", 1).is_err());
    }
}
