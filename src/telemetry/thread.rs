//! The Rerun thread "vgyro-rerun": builds the recording stream with its sinks, sends the
//! blueprint and the static data, then turns [`VisualMsg`]s into column sends.
//!
//! Rows are buffered per entity and sent with `send_columns` (two time columns, one
//! component column) every [`FLUSH_PERIOD`] of host time or [`FLUSH_ROWS`] rows, whichever
//! comes first, so a bulk replay costs one chunk per entity per 512 rows instead of a
//! `log` call per value. Rows with a non-finite value (an estimator not started yet) are
//! left out of their entity. Online fits and events are logged row by row (once per
//! fit). The recording is flushed and closed (the `.rrd` footer written) when the queue
//! ends.

use super::blueprint::blueprint;
use super::entities as ent;
use super::link::{LinkStats, SharedLink, ViewerLink};
use super::{FitTelemetry, HealthSnapshot, RerunSettings, VisualConsumer, VisualMsg, VisualSample};
use crate::attitude::AttitudeFlags;
use crate::units::{DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
use rerun::log::{ChunkBatcherConfig, TimeColumn};
use rerun::sink::LogSink;
use rerun::RecordingStream;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Longest time rows wait in a column buffer (host time). Every flush costs one chunk per
/// entity in every sink (~30 entities): 4 flushes a second keep the daemon's CPU down
/// while the viewer lags the board by at most this.
pub const FLUSH_PERIOD: Duration = Duration::from_millis(250);
/// Most rows buffered per entity before a send.
pub const FLUSH_ROWS: usize = 512;
/// The application id every vgyro recording carries (the blueprint must match it).
pub const APP_ID: &str = "vgyro";
/// Sleep of the Rerun thread when its queue is empty (the queue holds 20 s at 50 Hz).
const IDLE: Duration = Duration::from_millis(20);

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
    std::thread::Builder::new()
        .name("vgyro-rerun".into())
        .spawn(move || run(rec, links, queue))
        .map_err(|e| format!("cannot start the Rerun thread: {e}"))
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
    if let Some(port) = s.spawn {
        let opts = rerun::SpawnOptions {
            port,
            memory_limit: "25%".into(),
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
            // Rows logged one by one (fits, statics) only: the columns bypass it.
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

/// One entity's column buffer.
struct Series {
    path: String,
    width: usize,
    t: Vec<f64>,
    host: Vec<i64>,
    v: Vec<f64>,
}

impl Series {
    fn new(path: String, width: usize) -> Self {
        Series {
            path,
            width,
            t: Vec::new(),
            host: Vec::new(),
            v: Vec::new(),
        }
    }

    fn push(&mut self, t: f64, host: i64, vals: &[f64]) {
        if vals.len() == self.width && vals.iter().all(|v| v.is_finite()) {
            self.t.push(t);
            self.host.push(host);
            self.v.extend_from_slice(vals);
        }
    }

    fn send(&mut self, rec: &RecordingStream) -> u64 {
        let n = self.t.len();
        if n == 0 {
            return 0;
        }
        let cols =
            rerun::Scalars::new(self.v.drain(..)).columns(std::iter::repeat_n(self.width, n));
        let times = times(&mut self.t, &mut self.host);
        match cols {
            Ok(c) => log_err(rec.send_columns(self.path.as_str(), times, c)),
            Err(e) => tracing::warn!(path = %self.path, error = %e, "rerun: cannot serialise"),
        }
        1
    }
}

fn times(t: &mut Vec<f64>, host: &mut Vec<i64>) -> [TimeColumn; 2] {
    [
        TimeColumn::new_duration_secs("board_time", t.drain(..)),
        TimeColumn::new_timestamp_nanos_since_epoch("host_time", host.drain(..)),
    ]
}

fn log_err<E: std::fmt::Display>(r: Result<(), E>) {
    if let Err(e) = r {
        tracing::warn!(error = %e, "rerun: send failed");
    }
}

/// Column buffers of one source.
struct SourceBufs {
    prefix: String,
    scalars: Vec<Series>,
    gyros: Vec<Series>,
    quat_t: Vec<f64>,
    quat_host: Vec<i64>,
    quats: Vec<[f32; 4]>,
    vec_t: Vec<f64>,
    vec_host: Vec<i64>,
    accel: Vec<[f32; 3]>,
    mag: Vec<[f32; 3]>,
    statics: bool,
}

/// Indices into `SourceBufs::scalars`, with their paths and widths.
const SCALARS: [(&str, usize); 13] = [
    (ent::AVERAGE, 3),
    (ent::OLC, 3),
    (ent::KALMAN, 3),
    (ent::KALMAN_STD, 3),
    (ent::CORRECTED, 3),
    (ent::RPY, 3),
    (ent::RPY_STD, 3),
    (ent::BIAS, 3),
    (ent::BIAS_STD, 3),
    (ent::REJECTED, 2),
    (ent::ACCEL, 3),
    (ent::MAG, 3),
    (ent::FRAMES_PER_S, 1),
];
const HEALTH_COUNTERS: usize = SCALARS.len();
const HEALTH_TIMING: usize = SCALARS.len() + 1;

impl SourceBufs {
    fn new(source: u8) -> Self {
        let prefix = ent::prefix(source);
        let mut scalars: Vec<Series> = SCALARS
            .iter()
            .map(|(p, w)| Series::new(format!("{prefix}{p}"), *w))
            .collect();
        scalars.push(Series::new(
            format!("{prefix}{}", ent::COUNTERS),
            ent::COUNTER_NAMES.len(),
        ));
        scalars.push(Series::new(format!("{prefix}{}", ent::TIMING), 2));
        SourceBufs {
            prefix,
            scalars,
            gyros: Vec::new(),
            quat_t: Vec::new(),
            quat_host: Vec::new(),
            quats: Vec::new(),
            vec_t: Vec::new(),
            vec_host: Vec::new(),
            accel: Vec::new(),
            mag: Vec::new(),
            statics: false,
        }
    }

    fn rows(&self) -> usize {
        self.scalars[0].t.len().max(self.quats.len())
    }

    fn push(&mut self, s: &VisualSample, host: i64) {
        let r = &s.row;
        let t = r.t_s;
        let deg = |v: [f64; 3]| v.map(f64::to_degrees);
        let a = &r.est.att;
        // Rejected or invalid this sample (recovery bits excluded).
        let accel_bad = AttitudeFlags::ACCEL_REJECTED_NORM.0
            | AttitudeFlags::ACCEL_REJECTED_CHI2.0
            | AttitudeFlags::ACCEL_INVALID.0;
        let mag_bad = AttitudeFlags::MAG_REJECTED_NORM.0
            | AttitudeFlags::MAG_REJECTED_DIP.0
            | AttitudeFlags::MAG_REJECTED_CHI2.0
            | AttitudeFlags::MAG_INVALID.0;
        let rejected = [
            f64::from(u8::from(a.flags & accel_bad != 0)),
            f64::from(u8::from(a.flags & mag_bad != 0)),
        ];
        let std3 = |v: &[f64]| [v[0].sqrt(), v[1].sqrt(), v[2].sqrt()];
        let rows: [[f64; 3]; 9] = [
            deg(r.average),
            deg(r.est.olc),
            deg(r.est.fused),
            deg(r.est.fused_std),
            deg(a.corrected),
            deg(a.rpy),
            deg(std3(&a.cov_diag[..3])),
            a.bias.map(|v| v / DEG_PER_H),
            std3(&a.cov_diag[3..]).map(|v| v / DEG_PER_H),
        ];
        for (i, v) in rows.iter().enumerate() {
            self.scalars[i].push(t, host, v);
        }
        if a.q.iter().all(|v| v.is_finite()) {
            self.scalars[9].push(t, host, &rejected);
            let [w, x, y, z] = a.q;
            self.quat_t.push(t);
            self.quat_host.push(host);
            self.quats.push([x as f32, y as f32, z as f32, w as f32]);
        }
        self.scalars[10].push(t, host, &r.accel);
        self.scalars[11].push(t, host, &s.mag_ut);
        if r.accel.iter().chain(&s.mag_ut).all(|v| v.is_finite()) {
            self.vec_t.push(t);
            self.vec_host.push(host);
            self.accel.push(r.accel.map(|v| (v / 10.0) as f32));
            self.mag.push(s.mag_ut.map(|v| (v / 50.0) as f32));
        }
        let n = usize::from(s.n_gyros);
        while self.gyros.len() < n {
            let i = self.gyros.len();
            self.gyros
                .push(Series::new(format!("{}{}", self.prefix, ent::gyro(i)), 3));
            self.statics = false;
        }
        for (i, g) in self.gyros.iter_mut().enumerate().take(n) {
            if s.valid_mask & (1 << i) != 0 {
                g.push(t, host, &deg(s.gyro_body[i]));
            }
        }
    }

    fn send(&mut self, rec: &RecordingStream) -> u64 {
        let mut sends = 0;
        for s in self.scalars.iter_mut().chain(self.gyros.iter_mut()) {
            sends += s.send(rec);
        }
        if !self.quats.is_empty() {
            let tf = rerun::Transform3D::update_fields()
                .with_many_quaternion(self.quats.drain(..).map(rerun::Quaternion::from_xyzw))
                .columns_of_unit_batches();
            let times = times(&mut self.quat_t, &mut self.quat_host);
            match tf {
                Ok(c) => {
                    log_err(rec.send_columns(format!("{}{}", self.prefix, ent::BODY), times, c))
                }
                Err(e) => tracing::warn!(error = %e, "rerun: cannot serialise the attitude"),
            }
            sends += 1;
        }
        if !self.accel.is_empty() {
            for (path, v) in [
                (ent::BODY_ACCEL, &mut self.accel),
                (ent::BODY_MAG, &mut self.mag),
            ] {
                let cols = rerun::Arrows3D::update_fields()
                    .with_vectors(v.drain(..))
                    .columns_of_unit_batches();
                let mut t = self.vec_t.clone();
                let mut h = self.vec_host.clone();
                match cols {
                    Ok(c) => log_err(rec.send_columns(
                        format!("{}{path}", self.prefix),
                        times(&mut t, &mut h),
                        c,
                    )),
                    Err(e) => tracing::warn!(error = %e, "rerun: cannot serialise a vector"),
                }
                sends += 1;
            }
            self.vec_t.clear();
            self.vec_host.clear();
        }
        sends
    }

    /// Series names and colours, the body model: static, sent once per connection.
    fn log_statics(&mut self, rec: &RecordingStream) {
        let xyz = rerun::SeriesLines::new()
            .with_names(["x", "y", "z"])
            .with_colors([[230, 60, 60], [60, 180, 75], [70, 110, 230]]);
        for (i, s) in self.scalars.iter().enumerate() {
            let names: Vec<String> = match i {
                9 => vec!["accel rejected".into(), "mag rejected".into()],
                12 => vec!["frames/s".into()],
                HEALTH_COUNTERS => ent::COUNTER_NAMES.iter().map(|s| s.to_string()).collect(),
                HEALTH_TIMING => vec!["filter step p99 us".into(), "output lag p99 ms".into()],
                _ => {
                    log_err(rec.log_static(s.path.as_str(), &xyz));
                    continue;
                }
            };
            log_err(rec.log_static(
                s.path.as_str(),
                &rerun::SeriesLines::new().with_names(names),
            ));
        }
        for g in &self.gyros {
            log_err(rec.log_static(g.path.as_str(), &xyz));
        }
        let p = &self.prefix;
        log_err(rec.log_static(
            format!("{p}/world"),
            &rerun::ViewCoordinates::RIGHT_HAND_Z_UP(),
        ));
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_BOX),
                &rerun::Boxes3D::from_half_sizes([[1.0, 0.6, 0.15]])
                    .with_colors([[200, 200, 200]])
                    .with_labels(["body"]),
            ),
        );
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_AXES),
                &rerun::Arrows3D::from_vectors([[1.5, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 1.5]])
                    .with_colors([[230, 60, 60], [60, 180, 75], [70, 110, 230]])
                    .with_labels(["x", "y", "z"]),
            ),
        );
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_ACCEL),
                &rerun::Arrows3D::update_fields()
                    .with_colors([[240, 200, 40]])
                    .with_labels(["accel"]),
            ),
        );
        log_err(
            rec.log_static(
                format!("{p}{}", ent::BODY_MAG),
                &rerun::Arrows3D::update_fields()
                    .with_colors([[200, 60, 220]])
                    .with_labels(["mag"]),
            ),
        );
        self.statics = true;
    }
}

/// Horizontal stretch of the Allan view: x = ALLAN_X log10(tau / s), so the four decades
/// of tau fill a wide panel (the grid carries the labels).
const ALLAN_X: f32 = 2.0;

/// The decade grid of the Allan view: tau from 1 s to 1e4 s, ADEV from 0.1 to 1000 deg/h.
/// A 2D view's y axis points down, so y = -log10(ADEV / (deg/h)) puts large deviations at
/// the top, as on paper.
fn log_allan_grid(rec: &RecordingStream) {
    let mut strips = Vec::new();
    for d in 0..=4 {
        let x = ALLAN_X * d as f32;
        strips.push(vec![[x, -3.0], [x, 1.0]]);
    }
    for d in -1..=3 {
        let y = -d as f32;
        strips.push(vec![[0.0, y], [4.0 * ALLAN_X, y]]);
    }
    let labels_x = (0..=4).map(|d| ([ALLAN_X * d as f32, 1.3], format!("{} s", pow10(d))));
    let labels_y = (-1..=3).map(|d| ([-0.8, -d as f32], format!("{} deg/h", pow10(d))));
    let (pos, text): (Vec<[f32; 2]>, Vec<String>) = labels_x.chain(labels_y).unzip();
    log_err(
        rec.log_static(
            ent::ALLAN_GRID,
            &rerun::LineStrips2D::new(strips)
                .with_colors([[90, 90, 90]])
                .with_radii([0.005]),
        ),
    );
    log_err(
        rec.log_static(
            format!("{}/labels", ent::ALLAN_GRID),
            &rerun::Points2D::new(pos)
                .with_labels(text)
                .with_radii([0.01]),
        ),
    );
}

/// The current noise model as a markdown table (the "Noise model" panel).
fn noise_table(e: &crate::online::NoiseEstimate, t_s: f64, retuned: bool) -> String {
    use crate::allan::Estimate;
    let fmt = |v: &Estimate, unit: f64| match *v {
        Estimate::Estimate { value, sigma } => format!("{:.4} ± {:.4}", value / unit, sigma / unit),
        Estimate::UpperBound(b) => format!("< {:.4}", b / unit),
    };
    let mut s = format!(
        "#### Online noise estimate at board time {t_s:.0} s\n\n{} stationary seconds in {} run(s){}.\n\n\
         | gyro | ARW deg/sqrt(h) | bias instability deg/h | RRW deg/h/sqrt(h) |\n|---|---|---|---|\n",
        e.stationary_s,
        e.runs,
        if retuned { "; the estimators were retuned from it" } else { "" }
    );
    for (i, g) in e.gyros.iter().enumerate() {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            i + 1,
            fmt(&g.pooled.arw, DEG_PER_SQRT_H),
            fmt(&g.pooled.bias_instability, DEG_PER_H),
            fmt(&g.pooled.rrw, DEG_PER_H_PER_SQRT_H)
        ));
    }
    let n = e.gyros.len();
    if n > 1 && e.rho_n.len() == n * n && e.rho_b.len() == n * n {
        s.push_str("\n| pair | rho_n | rho_b |\n|---|---|---|\n");
        for (i, j) in ent::pairs(n) {
            let k = i * n + j;
            s.push_str(&format!(
                "| {}-{} | {:.3} ± {:.3} | {:.3} ± {:.3} |\n",
                i + 1,
                j + 1,
                e.rho_n[k],
                e.rho_n_sigma.get(k).copied().unwrap_or(f64::NAN),
                e.rho_b[k],
                e.rho_b_sigma.get(k).copied().unwrap_or(f64::NAN)
            ));
        }
    }
    s
}

/// 10^d as a short label: 0.1, 1, 10, 100, 1e3, 1e4.
fn pow10(d: i32) -> String {
    match d {
        -1 => "0.1".into(),
        0..=2 => format!("{}", 10i64.pow(d as u32)),
        _ => format!("1e{d}"),
    }
}

struct State {
    rec: RecordingStream,
    links: Links,
    epochs: Vec<u64>,
    sources: Vec<SourceBufs>,
    host_offset_ns: i64,
    last_t: f64,
    /// Gyros whose noise series have names (static, logged at the first fit).
    noise_named: usize,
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
        let p = ent::prefix(f.source);
        let rec = &self.rec;
        if let Some(e) = &f.estimate {
            let n = e.gyros.len();
            if self.noise_named < n {
                self.noise_named = n;
                let names = |what: &str| {
                    rerun::SeriesLines::new().with_names((1..=n).map(|g| format!("g{g} {what}")))
                };
                log_err(rec.log_static(format!("{p}{}", ent::ARW), &names("ARW deg/sqrt(h)")));
                log_err(
                    rec.log_static(format!("{p}{}", ent::BIAS_INSTABILITY), &names("BI deg/h")),
                );
                log_err(rec.log_static(format!("{p}{}", ent::RRW), &names("RRW deg/h/sqrt(h)")));
                for path in [ent::RHO_N, ent::RHO_B] {
                    let pn = ent::pairs(n)
                        .into_iter()
                        .map(|(i, j)| format!("g{}-g{}", i + 1, j + 1));
                    log_err(rec.log_static(
                        format!("{p}{path}"),
                        &rerun::SeriesLines::new().with_names(pn),
                    ));
                }
            }
            let per = |unit: f64, pick: &dyn Fn(&crate::online::GyroNoise) -> f64| {
                rerun::Scalars::new(e.gyros.iter().map(|g| pick(g) / unit))
            };
            log_err(rec.log(
                format!("{p}{}", ent::ARW),
                &per(DEG_PER_SQRT_H, &|g| g.pooled.arw.value()),
            ));
            log_err(rec.log(
                format!("{p}{}", ent::BIAS_INSTABILITY),
                &per(DEG_PER_H, &|g| g.pooled.bias_instability.value()),
            ));
            log_err(rec.log(
                format!("{p}{}", ent::RRW),
                &per(DEG_PER_H_PER_SQRT_H, &|g| g.pooled.rrw.value()),
            ));
            log_err(rec.log(
                format!("{p}{}", ent::NOISE_TABLE),
                &rerun::TextDocument::from_markdown(noise_table(e, f.t_s, f.retuned)),
            ));
            for (path, m) in [(ent::RHO_N, &e.rho_n), (ent::RHO_B, &e.rho_b)] {
                if m.len() == n * n && n > 1 {
                    let v = ent::pairs(n).into_iter().map(|(i, j)| m[i * n + j]);
                    log_err(rec.log(format!("{p}{path}"), &rerun::Scalars::new(v)));
                }
            }
        }
        let mut by_gyro: Vec<Vec<&super::AllanCurve>> = Vec::new();
        for c in &f.curves {
            if by_gyro.len() <= c.gyro {
                by_gyro.resize(c.gyro + 1, Vec::new());
            }
            by_gyro[c.gyro].push(c);
        }
        const AXIS: [[u8; 3]; 3] = [[230, 60, 60], [60, 180, 75], [70, 110, 230]];
        for (g, curves) in by_gyro.iter().enumerate() {
            let mut strips = Vec::new();
            let mut colors = Vec::new();
            let mut labels = Vec::new();
            for c in curves {
                let pts: Vec<[f32; 2]> = c
                    .taus_s
                    .iter()
                    .zip(&c.adev_rad_s)
                    .filter(|(t, a)| **t > 0.0 && **a > 0.0 && a.is_finite())
                    .map(|(t, a)| [ALLAN_X * t.log10() as f32, -(a / DEG_PER_H).log10() as f32])
                    .collect();
                if pts.len() >= 2 {
                    strips.push(pts);
                    colors.push(AXIS[c.axis.min(2)]);
                    labels.push(format!("g{} {}", g + 1, ["x", "y", "z"][c.axis.min(2)]));
                }
            }
            if !strips.is_empty() {
                log_err(
                    rec.log(
                        format!("{p}{}", ent::allan(g)),
                        &rerun::LineStrips2D::new(strips)
                            .with_colors(colors)
                            .with_labels(labels)
                            .with_radii([0.01]),
                    ),
                );
            }
        }
        if f.retuned {
            log_err(
                rec.log(
                    format!("{p}{}", ent::EVENTS),
                    &rerun::TextLog::new("estimators retuned from the online noise estimate")
                        .with_level(rerun::TextLogLevel::INFO),
                ),
            );
        }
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
            h.visual_drops + viewer_drops,
            h.disconnects,
        ]
        .map(|v| v as f64);
        let src = self.source(0);
        src.scalars[12].push(t, host, &[h.frames_per_s]);
        src.scalars[HEALTH_COUNTERS].push(t, host, &counters);
        let lag = if h.output_lag_p99_ms.is_finite() {
            h.output_lag_p99_ms
        } else {
            0.0
        };
        src.scalars[HEALTH_TIMING].push(t, host, &[h.filter_step_p99_us, lag]);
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
            tracing::info!("rerun: viewer connection retried; static data sent again");
            for s in &mut self.sources {
                s.statics = false;
            }
            self.noise_named = 0;
            log_allan_grid(&self.rec);
        }
    }
}

fn run(rec: RecordingStream, links: Links, queue: VisualConsumer) -> RerunSummary {
    let now_unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    let host_offset_ns = now_unix - crate::frame::host_now_ns() as i64;
    log_allan_grid(&rec);
    let mut st = State {
        rec,
        epochs: vec![0; links.len()],
        links,
        sources: Vec::new(),
        host_offset_ns,
        last_t: 0.0,
        noise_named: 0,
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
        if last_send.elapsed() >= FLUSH_PERIOD {
            st.send_all();
            st.check_links();
            last_send = Instant::now();
        }
        if !got {
            if queue.is_finished() {
                break;
            }
            std::thread::sleep(IDLE);
        }
    }
    st.send_all();
    if let Err(e) = st.rec.flush_with_timeout(Duration::from_secs(2)) {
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
