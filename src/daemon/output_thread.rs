//! The output thread: takes the filter thread's [`Output`]s from a bounded channel and
//! writes them where they go (the replay CSV, the MCAP recording, the per-second log
//! lines, the health line),
//! so that no file or terminal write ever happens on the filter thread.
//!
//! Nothing here is urgent (the UDP datagrams leave from the filter thread itself), so the
//! thread is not woken per sample: it sleeps until the filter thread unparks it (a board
//! second closed, the channel half full, the end of the stream), the next health line is
//! due, or [`IDLE_MAX`] has passed, and then takes everything waiting. A wake-up per
//! sample cost about 0.8 % of a core at 200 Hz here (bench/soak.py).

use crate::daemon::front_end::SecondStats;
use crate::daemon::histogram::LogHistogram;
use crate::daemon::rows::{CsvOut, Output};
use crate::outputs::mcap::McapOut;
use crate::outputs::telemetry::{HealthTracker, VisualMsg};
use crossbeam_channel::{Receiver, TryRecvError};

use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Output thread settings.
#[derive(Debug, Default)]
pub struct SinkSettings {
    /// Write one row per sample here (`{source}` in the path: one file per board).
    pub csv: Option<PathBuf>,
    /// Boards the run reads (a shared CSV gets a `source` column when more than one).
    pub n_sources: usize,
    /// Log one line per board second at info level (every `report_every` seconds).
    pub log_seconds: bool,
    pub report_every: u64,
    /// The filter runs the first-level estimators (adds their CSV columns).
    pub fusion: bool,
    /// The filter runs the attitude filter (adds its CSV columns).
    pub attitude: bool,
    /// Record the rows to this MCAP file with these settings.
    pub mcap: Option<(PathBuf, crate::outputs::mcap::McapSettings)>,
    /// The periodic health line (and its copy to the viewer feed).
    pub health: Option<HealthSettings>,
}

/// Where the health line's counters come from, and how often it is written.
#[derive(Clone)]
pub struct HealthSettings {
    pub sources: Vec<std::sync::Arc<crate::daemon::source::ingest::SourceCounters>>,
    pub filter: std::sync::Arc<crate::outputs::telemetry::FilterHealth>,
    /// Host time between lines.
    pub period: std::time::Duration,
    pub visual: Option<crate::outputs::telemetry::VisualProducer>,
    /// The web viewer's URL, named in every health line when it is served.
    pub web_viewer_url: Option<String>,
}

impl std::fmt::Debug for HealthSettings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HealthSettings")
            .field("sources", &self.sources.len())
            .field("period", &self.period)
            .finish()
    }
}

/// What the output thread saw.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SinkSummary {
    pub rows: u64,
    pub seconds: u64,
    pub first_t_s: Option<f64>,
    pub last_t_s: Option<f64>,
    pub last_second: Option<SecondStats>,
    /// Mean of the plain average over the whole run, rad/s.
    pub average_mean: [f64; 3],
    /// Latency from host receive (the read of the port) to the sample leaving the filter
    /// thread (its UDP datagram sent) over every row of the run, microseconds: p99 and
    /// p99.9 (upper edges of [`LogHistogram`] buckets: at most 12.5 % high) and the
    /// largest (exact).
    pub latency_us_p99: f64,
    pub latency_us_p999: f64,
    pub latency_us_max: f64,
    /// Why the CSV output stopped early (a full disk: logged once; the rows before it
    /// stay in the file, the thread goes on with the log and health lines).
    pub csv_error: Option<String>,
    /// Rows not written to the CSV after it stopped.
    pub csv_rows_lost: u64,
    /// Messages written to the MCAP recording.
    pub mcap_messages: u64,
    /// Why the MCAP recording stopped early (logged once; what it holds up to its last
    /// written chunk stays readable).
    pub mcap_error: Option<String>,
    /// Rows not recorded after it stopped.
    pub mcap_rows_lost: u64,
}

/// Longest sleep of the output thread without a wake-up from the filter.
pub const IDLE_MAX: Duration = Duration::from_millis(200);

/// Spawns the output thread.
pub fn spawn(
    rx: Receiver<Output>,
    settings: SinkSettings,
) -> std::io::Result<JoinHandle<std::io::Result<SinkSummary>>> {
    std::thread::Builder::new()
        .name("vgyro-output".into())
        .spawn(move || run(rx, settings))
}

fn run(rx: Receiver<Output>, settings: SinkSettings) -> std::io::Result<SinkSummary> {
    let mut csv = match &settings.csv {
        Some(p) => Some(CsvOut::open(
            p,
            settings.n_sources,
            settings.fusion,
            settings.attitude,
        )?),
        None => None,
    };
    let mut mcap = match &settings.mcap {
        Some((p, m)) => Some(McapOut::create(
            p,
            m,
            settings.n_sources,
            settings.attitude,
            settings.health.as_ref().map(|h| {
                HealthTracker::new(
                    h.sources.clone(),
                    h.filter.clone(),
                    crate::daemon::frame::host_now_ns(),
                )
            }),
        )?),
        None => None,
    };
    let mut s = SinkSummary::default();
    let mut sum = [0.0f64; 3];
    let mut n_avg = 0u64;
    // Every row's lag, in fixed memory (a daemon that runs for months must not grow this).
    let mut lat = Box::<LogHistogram>::default();
    // Per-second mean of the fused rate and the latest attitude, for the log line.
    let mut fused_sum = [0.0f64; 3];
    let mut fused_n = 0u32;
    let mut last_rpy = [f64::NAN; 3];
    let mut health = settings.health.as_ref().map(|h| {
        let now = std::time::Instant::now();
        (
            HealthTracker::new(
                h.sources.clone(),
                h.filter.clone(),
                crate::daemon::frame::host_now_ns(),
            )
            .with_web_viewer_url(h.web_viewer_url.clone()),
            now + h.period,
        )
    });
    loop {
        let msg = match rx.try_recv() {
            Ok(m) => Some(m),
            Err(TryRecvError::Disconnected) => break,
            Err(TryRecvError::Empty) => {
                let until = health.as_ref().map_or(IDLE_MAX, |(_, d)| {
                    d.saturating_duration_since(Instant::now()).min(IDLE_MAX)
                });
                std::thread::park_timeout(until);
                None
            }
        };
        if let (Some((tracker, deadline)), Some(h)) = (health.as_mut(), &settings.health) {
            let now = Instant::now();
            if now >= *deadline {
                health_line(tracker, h);
                *deadline = (*deadline + h.period).max(now);
            }
        }
        let Some(msg) = msg else { continue };
        match msg {
            Output::Sample(r) => {
                if let Some((tracker, _)) = health.as_mut() {
                    tracker.record_lag(r.emitted_ns.saturating_sub(r.host_ns));
                }
                if r.est.fused.iter().all(|v| v.is_finite()) {
                    for (a, v) in fused_sum.iter_mut().zip(r.est.fused) {
                        *a += v;
                    }
                    fused_n += 1;
                }
                last_rpy = r.est.att.rpy;
                s.rows += 1;
                s.first_t_s.get_or_insert(r.t_s);
                s.last_t_s = Some(r.t_s);
                if r.average.iter().all(|v| v.is_finite()) {
                    for (acc, v) in sum.iter_mut().zip(r.average) {
                        *acc += v;
                    }
                    n_avg += 1;
                }
                lat.record(r.emitted_ns.saturating_sub(r.host_ns));
                if let Some(w) = csv.as_mut() {
                    if let Err(e) = w.write(&r) {
                        csv_failed(&mut csv, &mut s, e);
                    }
                } else if s.csv_error.is_some() {
                    s.csv_rows_lost += 1;
                }
                if let Some(m) = mcap.as_mut() {
                    if let Err(e) = m.write(&r) {
                        s.mcap_messages = m.messages;
                        mcap = None;
                        mcap_failed(&mut s, e);
                    }
                } else if s.mcap_error.is_some() {
                    s.mcap_rows_lost += 1;
                }
            }
            Output::Gyros(g) => {
                if let Some(m) = mcap.as_mut() {
                    if let Err(e) = m.write_gyros(&g) {
                        s.mcap_messages = m.messages;
                        mcap = None;
                        mcap_failed(&mut s, e);
                    }
                }
            }
            Output::Second { source, stats } => {
                if let Some(m) = mcap.as_mut() {
                    let drops = settings.health.as_ref().and_then(|h| h.visual.as_ref());
                    if let Err(e) = m.write_second(source, drops.map_or(0, |v| v.dropped())) {
                        s.mcap_messages = m.messages;
                        mcap = None;
                        mcap_failed(&mut s, e);
                    }
                }
                s.seconds += 1;
                if settings.log_seconds
                    && settings.report_every > 0
                    && stats.second % settings.report_every == 0
                {
                    let deg = |v: f64| v.to_degrees();
                    let fused = if fused_n > 0 {
                        fused_sum.map(|v| v / f64::from(fused_n))
                    } else {
                        [f64::NAN; 3]
                    };
                    tracing::info!(
                        source,
                        second = stats.second,
                        samples = stats.samples,
                        gaps = stats.gaps,
                        invalid = stats.invalid_gyro_samples,
                        avg_x_deg_s = format_args!("{:+.4}", deg(stats.average_mean[0])),
                        avg_y_deg_s = format_args!("{:+.4}", deg(stats.average_mean[1])),
                        avg_z_deg_s = format_args!("{:+.4}", deg(stats.average_mean[2])),
                        std_x_deg_s = format_args!("{:.4}", deg(stats.average_std[0])),
                        fused_x_deg_s = format_args!("{:+.4}", deg(fused[0])),
                        fused_y_deg_s = format_args!("{:+.4}", deg(fused[1])),
                        fused_z_deg_s = format_args!("{:+.4}", deg(fused[2])),
                        roll_deg = format_args!("{:+.3}", deg(last_rpy[0])),
                        pitch_deg = format_args!("{:+.3}", deg(last_rpy[1])),
                        yaw_deg = format_args!("{:+.3}", deg(last_rpy[2])),
                        "second"
                    );
                }
                fused_sum = [0.0; 3];
                fused_n = 0;
                s.last_second = Some(stats);
            }
        }
    }
    if let (Some((tracker, _)), Some(h)) = (health.as_mut(), &settings.health) {
        health_line(tracker, h);
    }
    if let Some(w) = csv.as_mut() {
        if let Err(e) = w.flush() {
            csv_failed(&mut csv, &mut s, e);
        }
    }
    if let Some(m) = mcap.take() {
        match m.finish() {
            Ok(n) => s.mcap_messages = n,
            Err(e) => mcap_failed(&mut s, e),
        }
    }
    if n_avg > 0 {
        s.average_mean = sum.map(|v| v / n_avg as f64);
    }
    if lat.n > 0 {
        s.latency_us_p99 = lat.quantile(0.99) as f64 / 1e3;
        s.latency_us_p999 = lat.quantile(0.999) as f64 / 1e3;
        s.latency_us_max = lat.max as f64 / 1e3;
    }
    Ok(s)
}

/// The CSV cannot be written (a full disk): logged once, the output stops, the rows
/// already written stay.
fn csv_failed(csv: &mut Option<CsvOut>, s: &mut SinkSummary, e: std::io::Error) {
    // The error names the file.
    tracing::error!(error = %e, rows = s.rows, "CSV output stopped; the daemon goes on without it");
    s.csv_error = Some(e.to_string());
    s.csv_rows_lost += 1;
    if let Some(c) = csv.take() {
        c.abandon();
    }
}

/// The MCAP recording cannot be written (a full disk): logged once, the recording stops;
/// its chunks already written stay readable.
fn mcap_failed(s: &mut SinkSummary, e: std::io::Error) {
    // The error names the file.
    tracing::error!(error = %e, rows = s.rows, "MCAP recording stopped; the daemon goes on without it");
    s.mcap_error = Some(e.to_string());
    s.mcap_rows_lost += 1;
}

/// Closes a health period: the log line and its copy to the viewer feed.
fn health_line(tracker: &mut HealthTracker, h: &HealthSettings) {
    let drops = h.visual.as_ref().map_or(0, |v| v.dropped());
    let snap = tracker.snapshot(crate::daemon::frame::host_now_ns(), drops);
    snap.log();
    crate::daemon::notify::status(&snap.status_line());
    if let Some(v) = &h.visual {
        v.push(VisualMsg::Health(Box::new(snap)));
    }
}
