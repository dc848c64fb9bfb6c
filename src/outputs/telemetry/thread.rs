//! The Rerun thread "vgyro-rerun": builds the recording stream with its sinks, sends the
//! blueprint and the static data, then turns [`VisualMsg`]s into column sends.
//!
//! Rows are buffered per entity and sent with `send_columns` (two time columns, one
//! component column) every `[rerun] flush_period_ms` of host time or [`FLUSH_ROWS`] rows, whichever
//! comes first, so a bulk replay costs one chunk per entity per 512 rows instead of a
//! `log` call per value. Rows with a non-finite value (an estimator not started yet) are
//! left out of their entity. Online fits and events are logged row by row (once per
//! fit). The recording is flushed and closed (the `.rrd` footer written) when the queue
//! ends.

use super::blueprint::blueprint;
use super::columns::{SourceBufs, HEALTH_COUNTERS, HEALTH_LAG, HEALTH_STEP};
use super::link::{LinkStats, SharedLink, ViewerLink};
use super::noise_view::{log_allan_grid, log_fit};
use super::{FitTelemetry, HealthSnapshot, RerunSettings, VisualConsumer, VisualMsg};
use rerun::log::ChunkBatcherConfig;
use rerun::sink::LogSink;
use rerun::RecordingStream;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Most rows buffered per entity before a send.
pub const FLUSH_ROWS: usize = 512;
/// The application id every vgyro recording carries (the blueprint must match it).
pub const APP_ID: &str = "vgyro";

/// What the Rerun thread did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RerunSummary {
    pub samples: u64,
    pub fits: u64,
    pub health: u64,
    /// Column sends.
    pub column_sends: u64,
    /// Messages the queue in front of the thread dropped.
    pub queue_drops: u64,
    /// Messages the viewer links dropped from their backlogs.
    pub viewer_drops: u64,
    /// Reconnections of the viewer links.
    pub reconnects: u64,
    /// Bytes the viewer links still held at the end (not delivered).
    pub viewer_backlog_bytes: u64,
}

/// Builds the recording stream (sink errors are reported here, before anything runs)
/// and starts the thread over `queue`.
pub fn spawn(
    settings: &RerunSettings,
    queue: VisualConsumer,
) -> Result<JoinHandle<RerunSummary>, String> {
    let (rec, links) = open(settings)?;
    // After the gRPC server is up (in `open`): a page that loads connects at once.
    let web = web_viewer(settings)?;
    std::thread::Builder::new()
        .name("vgyro-rerun".into())
        .spawn({
            let period = settings.flush_period;
            move || {
                // The page stays served as long as the recording it shows (dropped here,
                // after `run`).
                let _web = web;
                run(rec, links, queue, period)
            }
        })
        .map_err(|e| format!("cannot start the Rerun thread: {e}"))
}

/// The web viewer's HTTP server (stops when dropped), when `web_viewer_port` is set.
#[cfg(feature = "web-viewer")]
type WebServer = Option<re_web_viewer_server::WebViewerServer>;
#[cfg(not(feature = "web-viewer"))]
type WebServer = Option<std::convert::Infallible>;

/// Serves the web viewer (Rerun's Wasm viewer, built into the binary) and prints its URL.
fn web_viewer(s: &RerunSettings) -> Result<WebServer, String> {
    let Some(sv) = s.serve.as_ref().filter(|sv| sv.web_viewer_port.is_some()) else {
        return Ok(None);
    };
    #[cfg(feature = "web-viewer")]
    {
        use re_web_viewer_server::{WebViewerServer, WebViewerServerPort};
        let port = sv.web_viewer_port.unwrap_or_default();
        let server = WebViewerServer::new(&sv.bind, WebViewerServerPort(port)).map_err(|e| {
            format!(
                "rerun.web_viewer_port: cannot serve the web viewer on {}:{port}: {e}",
                sv.bind
            )
        })?;
        let url = sv.web_viewer_url().unwrap_or_default();
        tracing::info!(%url, "rerun: web viewer served; open {url}");
        Ok(Some(server))
    }
    #[cfg(not(feature = "web-viewer"))]
    Err(format!(
        "rerun.web_viewer_port: this vgyro was built without the web viewer (port {:?})",
        sv.web_viewer_port
    ))
}

type Links = Vec<(Arc<ViewerLink>, Arc<LinkStats>)>;

fn open(s: &RerunSettings) -> Result<(RecordingStream, Links), String> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    let mut links: Links = Vec::new();
    let mut link = |url: &str, sinks: &mut Vec<Box<dyn LogSink>>| -> Result<(), String> {
        let (l, st) = ViewerLink::new(url, s.backlog_bytes)?;
        let l = Arc::new(l);
        sinks.push(Box::new(SharedLink(l.clone())));
        links.push((l, st));
        Ok(())
    };
    // Order: links, server, file. Feeding the file first looked safer (Rerun feeds and
    // flushes the sinks in order, and only a link can stall) but kept ~15 MiB more
    // resident (bench/soak.py, 3 min A/B); shutdown is bounded by the join deadline
    // in the pipeline either way.
    if let Some(sp) = &s.spawn {
        let port = sp.port;
        let opts = rerun::SpawnOptions {
            port,
            memory_limit: "25%".into(),
            executable_path: sp.executable.clone(),
            ..Default::default()
        };
        let info = rerun::spawn(&opts)
            .map_err(|e| format!("rerun.spawn: cannot start the viewer on port {port}: {e}"))?;
        link(
            &format!("rerun+http://127.0.0.1:{}/proxy", info.port),
            &mut sinks,
        )?;
    }
    if let Some(url) = &s.connect {
        link(url, &mut sinks).map_err(|e| format!("rerun.connect: {e}"))?;
    }
    if let Some(sv) = &s.serve {
        // The server binds on its own thread and only logs a failure there: check first.
        let addr = format!("{}:{}", sv.bind, sv.port);
        std::net::TcpListener::bind(&addr)
            .map_err(|e| format!("rerun.serve_port: cannot serve on {addr}: {e}"))?;
        let opts = rerun::ServerOptions {
            memory_limit: rerun::MemoryLimit::from_bytes(sv.memory_limit_bytes),
            // The server answers browsers only from the origins it allows (localhost,
            // 127.0.0.1 and rerun.io by default): allow the page served beside it, under
            // whatever name or address the person typed for this machine.
            cors_allowed_origins: sv
                .web_viewer_port
                .map(|p| vec![format!("http://*:{p}")])
                .unwrap_or_default(),
            ..Default::default()
        };
        let sink = rerun::grpc_server::GrpcServerSink::new(&sv.bind, sv.port, opts)
            .map_err(|e| format!("rerun.serve_bind: {e}"))?;
        sinks.push(Box::new(sink));
    }
    if let Some(p) = &s.save {
        let opts = rerun::sink::FileSinkOptions {
            write_footer: s.save_footer,
        };
        let f = rerun::sink::FileSink::with_options(p, opts)
            .map_err(|e| format!("{}: {e}", p.display()))?;
        sinks.push(Box::new(f));
    }
    let rec = rerun::RecordingStreamBuilder::new(APP_ID)
        .batcher_config(ChunkBatcherConfig {
            // Rows logged one by one (fits, statics); column chunks pass straight through.
            flush_tick: Duration::from_millis(200),
            flush_num_bytes: 1 << 20,
            flush_num_rows: u64::MAX,
            chunk_max_rows_if_unsorted: 8192,
            max_bytes_in_flight: 8 << 20,
        })
        .with_blueprint(blueprint())
        .set_sinks(sinks)
        .map_err(|e| format!("cannot open the Rerun recording: {e}"))?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    Ok((rec, links))
}

struct State {
    rec: RecordingStream,
    links: Links,
    epochs: Vec<u64>,
    sources: Vec<SourceBufs>,
    host_offset_ns: i64,
    last_t: f64,
    /// Per source, gyros whose noise series have names (static, logged at a fit).
    noise_named: Vec<usize>,
    summary: RerunSummary,
}

impl State {
    fn host(&self, host_ns: u64) -> i64 {
        self.host_offset_ns.saturating_add(host_ns as i64)
    }

    fn source(&mut self, s: u8) -> &mut SourceBufs {
        while self.sources.len() <= usize::from(s) {
            let k = self.sources.len() as u8;
            self.sources.push(SourceBufs::new(k));
        }
        &mut self.sources[usize::from(s)]
    }

    fn set_time(&self, t: f64, host_ns: u64) {
        self.rec.set_duration_secs("board_time", t);
        self.rec
            .set_timestamp_nanos_since_epoch("host_time", self.host(host_ns));
    }

    fn fit(&mut self, f: &FitTelemetry) {
        self.set_time(f.t_s, f.host_ns);
        let k = usize::from(f.source);
        if self.noise_named.len() <= k {
            self.noise_named.resize(k + 1, 0);
        }
        log_fit(&self.rec, f, &mut self.noise_named[k]);
        self.summary.fits += 1;
    }

    fn health(&mut self, h: &HealthSnapshot) {
        let viewer_drops: u64 = self
            .links
            .iter()
            .map(|(_, s)| s.dropped.load(Ordering::Relaxed))
            .sum();
        let host = self.host(h.host_ns);
        let t = self.last_t;
        let counters = [
            h.crc_errors,
            h.resyncs,
            h.gaps,
            h.ring_drops,
            h.output_drops,
            h.visual_drops,
            viewer_drops,
            h.disconnects,
            h.board_resets,
        ]
        .map(|v| v as f64);
        let src = self.source(0);
        src.scalars[12].push(t, host, &[h.frames_per_s]);
        src.scalars[HEALTH_COUNTERS].push(t, host, &counters);
        src.scalars[HEALTH_STEP].push(t, host, &[h.filter_step_p99_us]);
        // No samples in the period (a pulled cable): no lag row rather than a made-up 0.
        src.scalars[HEALTH_LAG].push(t, host, &[h.output_lag_p99_ms]);
        self.summary.health += 1;
    }

    fn send_all(&mut self) {
        for s in &mut self.sources {
            if !s.statics {
                s.log_statics(&self.rec);
            }
            self.summary.column_sends += s.send(&self.rec);
        }
    }

    fn check_links(&mut self) {
        let mut reconnected = false;
        for (i, (l, st)) in self.links.iter().enumerate() {
            l.poll();
            let e = st.epoch.load(Ordering::Relaxed);
            if e != self.epochs[i] {
                self.epochs[i] = e;
                reconnected = true;
                self.summary.reconnects += 1;
            }
        }
        if reconnected {
            tracing::info!("rerun: a viewer connected that may lack the static data; sent again");
            for s in &mut self.sources {
                s.statics = false;
            }
            self.noise_named.clear();
            log_allan_grid(&self.rec);
        }
    }
}

fn run(
    rec: RecordingStream,
    links: Links,
    queue: VisualConsumer,
    flush_period: Duration,
) -> RerunSummary {
    let now_unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    let host_offset_ns = now_unix - crate::daemon::frame::host_now_ns() as i64;
    log_allan_grid(&rec);
    let mut st = State {
        rec,
        epochs: vec![0; links.len()],
        links,
        sources: Vec::new(),
        host_offset_ns,
        last_t: 0.0,
        noise_named: Vec::new(),
        summary: RerunSummary::default(),
    };
    let mut last_send = Instant::now();
    loop {
        let mut got = false;
        while let Some(m) = queue.pop() {
            got = true;
            match m {
                VisualMsg::Sample(s) => {
                    let host = st.host(s.row.host_ns);
                    if s.row.source == 0 {
                        st.last_t = s.row.t_s;
                    }
                    st.source(s.row.source).push(&s, host);
                    st.summary.samples += 1;
                }
                VisualMsg::Fit(f) => st.fit(&f),
                VisualMsg::Health(h) => st.health(&h),
            }
            if st.sources.iter().any(|s| s.rows() >= FLUSH_ROWS) {
                st.send_all();
                last_send = Instant::now();
            }
        }
        if last_send.elapsed() >= flush_period {
            st.send_all();
            st.check_links();
            last_send = Instant::now();
        }
        if !got {
            if queue.is_finished() {
                break;
            }
            // Until the next flush: the queue holds 20 s at 50 Hz, and its end wakes us.
            queue.wait(flush_period.saturating_sub(last_send.elapsed()));
        }
    }
    st.send_all();
    if let Err(e) = st.rec.flush_with_timeout(Duration::from_millis(300)) {
        tracing::warn!(error = %e, "rerun: not everything reached the sinks");
    }
    st.summary.queue_drops = queue.dropped();
    st.summary.viewer_drops = st
        .links
        .iter()
        .map(|(_, s)| s.dropped.load(Ordering::Relaxed))
        .sum();
    st.summary.viewer_backlog_bytes = st
        .links
        .iter()
        .map(|(_, s)| s.backlog_bytes.load(Ordering::Relaxed))
        .sum();
    // Dropping the stream closes the sinks: the .rrd gets its footer.
    drop(st.rec);
    st.summary
}
