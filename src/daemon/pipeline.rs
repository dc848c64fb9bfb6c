//! Assembles the threads of `vgyro run` and `vgyro replay` (the diagram in `lib.rs`):
//! sources -> rings -> filter thread -> output channel -> output thread.
//!
//! Shutdown order: the sources stop (SIGINT/SIGTERM or the run's duration requests the
//! readers' [`Shutdown`]; a replay stops at the end of its dump), which drops their ring
//! producers; the built-in simulated board is stopped after its reader (its own
//! [`Shutdown`]); the filter thread drains the rings and exits; that closes the output
//! channel, the output thread flushes and exits; captures are flushed last.

use crate::config::Config;
use crate::daemon::capture::CaptureTx;
use crate::daemon::filter_thread::{self, FilterSettings, FilterSummary};
use crate::daemon::output_thread::{self, SinkSettings, SinkSummary};
use crate::daemon::ring::{ring, FullPolicy, RingProducer};
use crate::daemon::rows::Output;
use crate::daemon::run_config::RunSource;
use crate::daemon::shutdown::Shutdown;
use crate::daemon::source::ingest::{CountersSnapshot, Ingest, SourceCounters};
use crate::daemon::source::replay::{replay_file, Chunking, Pacing};
use crate::daemon::source::serial::SerialConfig;
use crate::daemon::source::serial::{read_port, ByteSink};
use crate::sim::board::{PtyBoard, SimSummary, Unplug};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Errors of a pipeline run, with what they concern.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Setup(String),
}

/// Summary of a whole run.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RunSummary {
    pub sources: Vec<CountersSnapshot>,
    pub filter: FilterSummary,
    pub output: SinkSummary,
    pub simulator: Option<SimSummary>,
    /// The raw capture (`--capture`, `[capture] path`), when one was written.
    pub capture: Option<crate::daemon::capture::CaptureSummary>,
    pub udp: Option<crate::outputs::udp::UdpSummary>,
    pub rerun: Option<crate::outputs::telemetry::RerunSummary>,
    /// The ROS 2 publisher (`[ros2]`), when it ran.
    pub ros2: Option<crate::outputs::ros2::Ros2Summary>,
}

/// Outputs of a run.
#[derive(Clone, Debug, Default)]
pub struct OutputOptions {
    pub csv: Option<PathBuf>,
    pub log_seconds: bool,
    /// UDP forwarding; overrides the config's `[udp]` when set (`--udp`).
    pub udp: Option<crate::outputs::udp::UdpConfig>,
    /// Also save the Rerun recording here (`--rrd`), beside the config's `[rerun]` sinks.
    pub rrd: Option<PathBuf>,
    /// `--viewer`: a live view beside the config's sinks.
    pub viewer: Option<Viewer>,
    /// `--web-viewer PORT`: serve the web viewer on this HTTP port (and the gRPC server
    /// it shows, when the config has none).
    pub web_viewer: Option<u16>,
    /// `--mcap`: record to this MCAP file (overrides `[mcap] path`).
    pub mcap: Option<PathBuf>,
}

/// The live view asked for on the command line (`--viewer [URL]`).
#[derive(Clone, Debug, PartialEq)]
pub enum Viewer {
    /// Start the viewer (`rerun` on PATH, or `[rerun] spawn_executable`) and stream to it.
    Spawn,
    /// Stream to the viewer at this `rerun+http://HOST:PORT/proxy` URL.
    Connect(String),
}

/// Capacity of the filter -> output channel, messages.
const OUTPUT_CHANNEL: usize = 8192;

struct Threads {
    producers: Vec<RingProducer>,
    filter: std::thread::JoinHandle<FilterSummary>,
    sink: std::thread::JoinHandle<std::io::Result<SinkSummary>>,
    /// The reload handle of the filter thread's UDP output.
    udp: Option<crate::outputs::udp::UdpControl>,
    /// The filter thread's counters (its loop passes feed the systemd watchdog).
    filter_health: Arc<crate::outputs::telemetry::FilterHealth>,
    rerun: Option<std::thread::JoinHandle<crate::outputs::telemetry::RerunSummary>>,
    ros2: Option<std::thread::JoinHandle<crate::outputs::ros2::Ros2Summary>>,
}

fn start_threads(
    cfg: &Config,
    counters: &[Arc<SourceCounters>],
    policy: FullPolicy,
    outputs: &OutputOptions,
    reset_attitude: Option<Arc<AtomicBool>>,
) -> Result<Threads, PipelineError> {
    let n_sources = counters.len();
    // The viewer feed, when a Rerun sink is configured (or --rrd given). Its sinks are
    // opened here, so a bad path or a busy port fails before any data flows.
    let mut rr = cfg.rerun.clone().unwrap_or_default();
    if let Some(p) = &outputs.rrd {
        rr.save = Some(p.clone());
    }
    match &outputs.viewer {
        Some(Viewer::Spawn) if rr.spawn.is_none() => {
            rr.spawn = Some(crate::outputs::telemetry::SpawnSettings {
                port: 9876,
                executable: None,
            });
        }
        Some(Viewer::Connect(url)) => rr.connect = Some(url.clone()),
        _ => {}
    }
    if let Some(port) = outputs.web_viewer {
        rr.add_web_viewer(port)
            .map_err(|e| PipelineError::Setup(format!("--web-viewer {port}: {e}")))?;
    }
    // A replay is bounded: its .rrd gets the footer. The daemon runs for months: Rerun
    // would hold the footer's chunk manifest in memory the whole time, so it writes none
    // (`rerun rrd optimize IN -o OUT` adds it).
    rr.save_footer = policy == FullPolicy::Wait;
    let (visual, rerun) = if rr.any_sink() {
        let (p, c) = crate::outputs::telemetry::visual_queue(rr.queue_capacity, policy);
        let h = crate::outputs::telemetry::spawn(&rr, c).map_err(PipelineError::Setup)?;
        (Some(p), Some(h))
    } else {
        (None, None)
    };
    let filter_health = Arc::new(crate::outputs::telemetry::FilterHealth::default());
    let (ros2_queue, ros2) = match &cfg.ros2 {
        Some(r) => {
            let (p, c) = crate::outputs::ros2::ros2_queue(r.queue_capacity, policy);
            let ctx = crate::outputs::ros2::Ros2Context {
                n_sources,
                attitude: cfg.attitude.is_some(),
                sources: counters.to_vec(),
                filter: filter_health.clone(),
            };
            let h = crate::outputs::ros2::spawn(r, ctx, c).map_err(PipelineError::Setup)?;
            (Some(p), Some(h))
        }
        None => (None, None),
    };
    let mut producers = Vec::new();
    let mut consumers = Vec::new();
    for _ in 0..n_sources {
        let (p, c) = ring(cfg.ring.capacity_frames, policy);
        producers.push(p);
        consumers.push(c);
    }
    let (tx, rx) = crossbeam_channel::bounded::<Output>(OUTPUT_CHANNEL);
    // The live daemon always has a sender (with no destination when none is configured),
    // so that a reload can add one; a replay only when asked.
    let udp_cfg = outputs.udp.clone().or(cfg.udp.clone());
    let (udp, udp_control) = match (udp_cfg, policy) {
        (Some(u), _) => {
            let (o, c) = crate::outputs::udp::udp_output(u);
            (Some(o), Some(c))
        }
        (None, FullPolicy::Drop) => {
            let (o, c) = crate::outputs::udp::udp_output(
                crate::outputs::udp::UdpConfig::with_destinations(Vec::new()),
            );
            (Some(o), Some(c))
        }
        (None, FullPolicy::Wait) => (None, None),
    };
    let mcap = {
        let s = cfg.mcap.clone().unwrap_or_default();
        outputs.mcap.clone().or(s.path.clone()).map(|p| (p, s))
    };
    let raw_gyros = mcap.as_ref().is_some_and(|(_, m)| m.raw_gyros);
    let sink = output_thread::spawn(
        rx,
        SinkSettings {
            csv: outputs.csv.clone(),
            n_sources,
            log_seconds: outputs.log_seconds,
            report_every: (cfg.run.report_period_s.round() as u64).max(1),
            fusion: cfg.fusion.is_some(),
            attitude: cfg.attitude.is_some(),
            mcap,
            health: Some(output_thread::HealthSettings {
                sources: counters.to_vec(),
                filter: filter_health.clone(),
                period: Duration::from_secs_f64(cfg.run.health_period_s),
                visual: visual.clone(),
                web_viewer_url: rr.serve.as_ref().and_then(|s| s.web_viewer_url()),
            }),
        },
    )?;
    let filter = filter_thread::spawn(
        consumers,
        FilterSettings {
            board: cfg.board.clone(),
            output_policy: policy,
            cpu: cfg.filter_thread.cpu,
            rt_priority: cfg.filter_thread.realtime_priority,
            fusion: cfg.fusion.clone(),
            online: cfg.online,
            retune_from_online: cfg.retune_from_online,
            attitude: cfg.attitude,
            busy_poll: cfg.filter_thread.busy_poll,
            reset_attitude: reset_attitude.clone(),
            visual,
            visual_period_s: 1.0 / rr.visual_rate_hz,
            health: Some(filter_health.clone()),
            udp,
            raw_gyros,
            ros2: ros2_queue,
            output_thread: Some(sink.thread().clone()),
        },
        tx,
    )?;
    for p in producers.iter_mut() {
        p.set_consumer_thread(filter.thread().clone());
    }
    Ok(Threads {
        producers,
        filter,
        sink,
        udp: udp_control,
        filter_health,
        rerun,
        ros2,
    })
}

type Joined = (
    FilterSummary,
    SinkSummary,
    Option<crate::outputs::udp::UdpSummary>,
    Option<crate::outputs::telemetry::RerunSummary>,
    Option<crate::outputs::ros2::Ros2Summary>,
);

/// Joins filter, output, ROS 2 and Rerun threads, in the order the data flows (the Rerun
/// and ROS 2 threads end when the filter and output threads have dropped their feeds).
fn join(t: Threads) -> Result<Joined, PipelineError> {
    let Threads {
        filter,
        sink,
        rerun,
        ros2,
        ..
    } = t;
    let mut f = filter
        .join()
        .map_err(|_| PipelineError::Setup("filter thread panicked".into()))?;
    let s = sink
        .join()
        .map_err(|_| PipelineError::Setup("output thread panicked".into()))??;
    let u = f.udp.take();
    let ros2 = match ros2 {
        Some(h) => Some(
            h.join()
                .map_err(|_| PipelineError::Setup("ROS 2 publisher thread panicked".into()))?,
        ),
        None => None,
    };
    let r = match rerun {
        Some(h) => join_rerun(h)?,
        None => None,
    };
    Ok((f, s, u, r, ros2))
}

/// Longest the Rerun thread may take to close its sinks once its feed has ended.
const RERUN_CLOSE: Duration = Duration::from_millis(700);

/// Joins the Rerun thread, or leaves it behind after [`RERUN_CLOSE`]: a viewer that
/// stalls mid-stream must not keep the daemon from stopping (the `.rrd` is flushed
/// before anything that can stall).
fn join_rerun(
    h: std::thread::JoinHandle<crate::outputs::telemetry::RerunSummary>,
) -> Result<Option<crate::outputs::telemetry::RerunSummary>, PipelineError> {
    let t0 = std::time::Instant::now();
    while !h.is_finished() {
        if t0.elapsed() >= RERUN_CLOSE {
            tracing::warn!(
                "the Rerun sinks did not close in time (a stalled viewer?); left behind"
            );
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    h.join()
        .map(Some)
        .map_err(|_| PipelineError::Setup("Rerun thread panicked".into()))
}

/// Replays `dump` through the whole pipeline.
pub fn replay(
    cfg: &Config,
    dump: &Path,
    pacing: Pacing,
    chunking: Chunking,
    outputs: &OutputOptions,
) -> Result<RunSummary, PipelineError> {
    // Fail on an unreadable dump before any thread starts.
    std::fs::metadata(dump)
        .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", dump.display())))?;
    let counters = Arc::new(SourceCounters::default());
    let mut t = start_threads(
        cfg,
        std::slice::from_ref(&counters),
        FullPolicy::Wait,
        outputs,
        None,
    )?;
    let mut producers = std::mem::take(&mut t.producers);
    let Some(p) = producers.pop() else {
        return Err(PipelineError::Setup("no ring".into()));
    };
    let mut ingest = Ingest::new(&dump.display().to_string(), 0, p, counters.clone());
    // A replay ends with its dump; nothing requests an earlier stop.
    let res = replay_file(dump, &mut ingest, pacing, chunking, &Shutdown::new());
    drop(ingest);
    let (filter, output, udp, rerun, ros2) = join(t)?;
    res?;
    Ok(RunSummary {
        sources: vec![counters.snapshot()],
        filter,
        output,
        simulator: None,
        capture: None,
        udp,
        rerun,
        ros2,
    })
}

/// Options of `vgyro run`.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    pub duration: Option<Duration>,
    pub outputs: OutputOptions,
    /// Tee the raw bytes here (overrides `[capture] path`).
    pub capture: Option<PathBuf>,
    pub overwrite_capture: bool,
    /// Built-in simulator only: pull the cable once (tests and demos).
    pub unplug: Option<Unplug>,
    /// Built-in simulator only: seed override.
    pub seed: Option<u64>,
}

struct Tee {
    ingest: Ingest,
    capture: Option<CaptureTx>,
}

impl ByteSink for Tee {
    fn bytes(&mut self, bytes: &[u8], host_ns: u64) {
        if let Some(c) = &self.capture {
            c.write(bytes);
        }
        self.ingest.bytes(bytes, host_ns);
    }
    fn connected(&mut self) {
        self.ingest.connected();
    }
    fn disconnected(&mut self) {
        self.ingest.disconnected();
    }
}

/// Runs the daemon until SIGINT/SIGTERM or the optional duration.
pub fn run(cfg: &Config, opts: &RunOptions) -> Result<RunSummary, PipelineError> {
    // `shutdown` stops the reader tasks; `stop_board` the simulated board, once they are
    // done (stopping it first would look like a pulled cable to them).
    let shutdown = Shutdown::new();
    let stop_board = Shutdown::new();
    // The built-in simulated board, on a pseudo-terminal read through the serial path.
    let (ports, board_thread) = match cfg.run.source {
        RunSource::Serial => (cfg.serial.clone(), None),
        RunSource::Simulator => {
            let model = cfg
                .simulator
                .clone()
                .ok_or_else(|| PipelineError::Setup("no [simulator] section".into()))?;
            let dir = std::env::temp_dir().join(format!("vgyro-sim-{}", std::process::id()));
            std::fs::create_dir_all(&dir)?;
            let link = dir.join("board");
            let mut pty = PtyBoard::open(Some(&link))?;
            let path = pty.path();
            tracing::info!(port = %path, "built-in simulated board on a pseudo-terminal");
            let seed = opts.seed.unwrap_or(model.seed);
            let stop = stop_board.clone();
            let unplug = opts.unplug;
            let h = std::thread::Builder::new()
                .name("vgyro-simboard".into())
                .spawn(move || {
                    let r = crate::sim::board::run_pty(
                        &model,
                        seed,
                        None,
                        Some(1.0),
                        &mut pty,
                        unplug,
                        stop.flag(),
                    );
                    drop(pty);
                    let _ = std::fs::remove_dir_all(&dir);
                    r
                })?;
            (vec![SerialConfig::with_defaults(&path)], Some(h))
        }
    };

    let capture_path = opts.capture.clone().or(cfg.capture.path.clone());
    let capture = match &capture_path {
        Some(p) => Some(crate::daemon::capture::start(p, opts.overwrite_capture)?),
        None => None,
    };
    let reset_attitude = Arc::new(AtomicBool::new(false));
    let counters: Vec<Arc<SourceCounters>> = ports
        .iter()
        .map(|_| Arc::new(SourceCounters::default()))
        .collect();
    let mut t = start_threads(
        cfg,
        &counters,
        FullPolicy::Drop,
        &opts.outputs,
        Some(reset_attitude.clone()),
    )?;
    let udp_handle = t.udp.clone();

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let capture_tx = capture.as_ref().map(|(tx, _)| tx.clone());
    rt.block_on(async {
        let mut tasks = Vec::new();
        for (i, (port, p)) in ports
            .iter()
            .zip(std::mem::take(&mut t.producers))
            .enumerate()
        {
            let mut tee = Tee {
                ingest: Ingest::new(&port.port, i as u8, p, counters[i].clone()),
                capture: capture_tx.clone(),
            };
            let port = port.clone();
            let stop = shutdown.clone();
            tasks.push(tokio::spawn(async move {
                read_port(port, stop, &mut tee).await;
            }));
        }
        tokio::spawn(service_manager(
            ports.iter().map(|p| p.port.clone()).collect(),
            counters.clone(),
            t.filter_health.clone(),
        ));
        let duration = opts.duration;
        let usr1 = reset_attitude.clone();
        tokio::spawn(async move {
            use tokio::signal::unix::{signal, SignalKind};
            if let Ok(mut s) = signal(SignalKind::user_defined1()) {
                while s.recv().await.is_some() {
                    tracing::info!("SIGUSR1: resetting the attitude filter");
                    usr1.store(true, Ordering::Relaxed);
                }
            }
        });
        let reload = udp_handle
            .clone()
            .map(|h| (h, cfg.file.clone(), opts.outputs.udp.is_some()));
        tokio::spawn(async move {
            use tokio::signal::unix::{signal, SignalKind};
            let Some((handle, file, pinned)) = reload else {
                return;
            };
            let Ok(mut s) = signal(SignalKind::hangup()) else {
                return;
            };
            while s.recv().await.is_some() {
                reload_outputs(&handle, &file, pinned);
            }
        });
        wait_for_stop(duration).await;
        crate::daemon::notify::stopping();
        tracing::info!("stopping: draining the ring");
        shutdown.request();
        for t in tasks {
            let _ = t.await;
        }
    });
    // Dropping the runtime ends the signal tasks.
    drop(rt);
    drop(capture_tx);
    drop(udp_handle);
    stop_board.request();
    let (filter, output, udp, rerun, ros2) = join(t)?;
    let capture = match capture {
        Some((tx, h)) => {
            drop(tx);
            let c = h
                .join()
                .map_err(|_| PipelineError::Setup("capture thread panicked".into()))?;
            tracing::info!(
                bytes = c.bytes,
                dropped_bytes = c.dropped_bytes,
                "capture flushed"
            );
            Some(c)
        }
        None => None,
    };
    let simulator = match board_thread {
        Some(h) => Some(
            h.join()
                .map_err(|_| PipelineError::Setup("simulator thread panicked".into()))??,
        ),
        None => None,
    };
    Ok(RunSummary {
        sources: counters.iter().map(|c| c.snapshot()).collect(),
        filter,
        output,
        simulator,
        capture,
        udp,
        rerun,
        ros2,
    })
}

/// Longest `READY=1` waits for the ports' first open attempts.
const READY_WAIT: Duration = Duration::from_secs(1);

/// systemd's side (`crate::daemon::notify`): `READY=1` once every port is open or its first
/// attempt failed (at most [`READY_WAIT`]; the filter thread already runs), then the
/// watchdog pings while the filter thread's loop moves.
async fn service_manager(
    ports: Vec<String>,
    counters: Vec<Arc<SourceCounters>>,
    filter: Arc<crate::outputs::telemetry::FilterHealth>,
) {
    let t0 = tokio::time::Instant::now();
    let open = |c: &Arc<SourceCounters>| c.connects.load(Ordering::Relaxed) > 0;
    while !counters.iter().all(open) && t0.elapsed() < READY_WAIT {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let waiting: Vec<&str> = ports
        .iter()
        .zip(&counters)
        .filter(|(_, c)| !open(c))
        .map(|(p, _)| p.as_str())
        .collect();
    let status = if waiting.is_empty() {
        format!("reading {} port(s)", ports.len())
    } else {
        format!("up; waiting for serial port {}", waiting.join(", "))
    };
    crate::daemon::notify::ready(&status);
    let Some(every) = crate::daemon::notify::watchdog_interval() else {
        return;
    };
    tracing::info!(
        ping_ms = every.as_millis() as u64,
        "systemd watchdog: pinging while the filter thread makes progress"
    );
    let mut gate = crate::daemon::notify::WatchdogGate::default();
    let mut tick = tokio::time::interval(every);
    loop {
        tick.tick().await;
        if gate.check(filter.passes.load(Ordering::Relaxed)) {
            crate::daemon::notify::ping();
        } else if gate.stalled_periods == 1 {
            tracing::error!(
                "the filter thread made no progress for a watchdog period: pings withheld, \
                 systemd will restart the daemon"
            );
        }
    }
}

/// SIGHUP: re-reads the config file and hands its `[udp]` table to the sender (no table:
/// no destinations). A file that does not load is logged and the old outputs stay.
/// Destinations given on the command line (`--udp`) are kept as they are.
fn reload_outputs(handle: &crate::outputs::udp::UdpControl, file: &Path, pinned: bool) {
    if pinned {
        tracing::info!("SIGHUP: UDP destinations come from --udp; nothing to reload");
        return;
    }
    match Config::load(file) {
        Ok(c) => {
            let u = c
                .udp
                .unwrap_or_else(|| crate::outputs::udp::UdpConfig::with_destinations(Vec::new()));
            tracing::info!(
                destinations = u.destinations.len(),
                "SIGHUP: outputs reloaded"
            );
            handle.reconfigure(u);
        }
        Err(e) => tracing::error!(error = %e, "SIGHUP: config not reloaded, outputs unchanged"),
    }
}

/// Resolves on SIGINT, SIGTERM or after `duration` (when given), whichever comes first.
pub async fn wait_for_stop(duration: Option<Duration>) {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).ok();
    let mut int = signal(SignalKind::interrupt()).ok();
    let sleep = async {
        match duration {
            Some(d) => tokio::time::sleep(d).await,
            None => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = sleep => {}
        _ = async { match term.as_mut() { Some(s) => { s.recv().await; } None => std::future::pending::<()>().await } } => {
            tracing::info!("SIGTERM");
        }
        _ = async { match int.as_mut() { Some(s) => { s.recv().await; } None => std::future::pending::<()>().await } } => {
            tracing::info!("SIGINT");
        }
    }
}
