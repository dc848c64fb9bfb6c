//! The dedicated filter thread: a named `std::thread` that drains every source's ring,
//! runs the front end ([`Processor`]) and the estimators at the board rate, sends each
//! sample's UDP datagram itself (non-blocking sockets: [`crate::outputs::udp::sender`]), and hands
//! the results to the output thread through a bounded channel.
//!
//! Why the datagrams leave from here: every thread hand-off per sample costs a wake-up,
//! and at 200 Hz each one was about 0.5-0.8 % of a core on the 2-core test VM
//! (bench/soak.py, perf: the context switch). Sending from the filter thread removes the
//! hop and its latency; a non-blocking send never waits for the network, and what can
//! block (files, the terminal, the viewer) stays on other threads. The output thread is
//! not woken per sample either: it is unparked for a closed board second, a channel half
//! full, and the end, and takes everything waiting.
//!
//! It never waits on an output in live mode: a full output channel drops the message and
//! counts it ([`FullPolicy::Drop`]); replay uses [`FullPolicy::Wait`] so that every row is
//! written. When every ring is empty it parks (readers unpark it after each push, and
//! [`IDLE`], or a partial UDP batch's deadline, bounds the sleep). It exits when every
//! producer is gone and every ring is drained, which is how shutdown drains the ring.
//!
//! With `[filter_thread] busy_poll` it polls instead of parking (latency of a spin, one
//! core busy). On request it pins itself to one CPU (`sched_setaffinity`) and raises its priority to
//! `SCHED_FIFO`; when the OS refuses, it logs a warning and runs as it is.

use crate::daemon::board::BoardConfig;
use crate::daemon::estimators::{Estimates, EstimatorBank, FusionSettings};
use crate::daemon::front_end::{ProcessCounters, Processor};
use crate::daemon::histogram::LogHistogram;
use crate::daemon::identify_thread::{FitResult, Identifier};
use crate::daemon::ring::{FullPolicy, RingConsumer};
use crate::daemon::rows::{EstimateRow, GyroRow, Output};
use crate::outputs::telemetry::{
    FilterHealth, FitTelemetry, VisualMsg, VisualProducer, VisualSample,
};
use crossbeam_channel::{Sender, TrySendError};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Longest park of the filter thread when its rings are empty (bounds how long a SIGHUP
/// reload waits while no data comes; a push, and a producer's end, unpark it at once).
/// Each wake-up costs about 75 us of CPU on the 2-core test VM: at 20 ms this timeout
/// alone was 0.37 % of a core in an idle daemon (README, "Many boards").
pub const IDLE: Duration = Duration::from_millis(100);

/// Filter thread settings.
#[derive(Debug)]
pub struct FilterSettings {
    pub board: BoardConfig,
    pub output_policy: FullPolicy,
    pub cpu: Option<usize>,
    pub rt_priority: Option<i32>,
    pub fusion: Option<FusionSettings>,
    pub online: Option<crate::estimation::online::OnlineSettings>,
    pub retune_from_online: bool,
    pub attitude: Option<crate::estimation::attitude::AttitudeSettings>,
    /// Poll the rings instead of parking when they are empty: the hand-off latency drops
    /// from the OS wake-up time to microseconds, at the price of one busy core.
    pub busy_poll: bool,
    /// Set (e.g. by SIGUSR1) to restart the attitude filters; the filter thread clears it.
    pub reset_attitude: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// The viewer feed: samples decimated to `visual_period_s` of board time, and every
    /// online fit. `None` without a Rerun sink.
    pub visual: Option<VisualProducer>,
    pub visual_period_s: f64,
    /// Counters for the health line and the telemetry, published once per board second.
    pub health: Option<Arc<FilterHealth>>,
    /// The UDP output: each sample's datagram leaves from here, right after its
    /// estimates (non-blocking sockets; see [`crate::outputs::udp::sender`]).
    pub udp: Option<crate::outputs::udp::UdpOutput>,
    /// Send each sample's gyros to the output thread too ([`Output::Gyros`], for the MCAP
    /// recording's raw topics).
    pub raw_gyros: bool,
    /// The ROS 2 publisher's queue (`[ros2]`): every sample, with its gyros.
    pub ros2: Option<crate::outputs::ros2::Ros2Producer>,
    /// The output thread, unparked when it has work that should not wait (a closed board
    /// second, the channel half full, the end); plain samples wait for it.
    pub output_thread: Option<std::thread::Thread>,
}

/// What the filter thread reports when it ends.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct FilterSummary {
    pub per_source: Vec<ProcessCounters>,
    /// Frames the rings dropped (full), per source.
    pub ring_drops: Vec<u64>,
    /// Outputs dropped because the output channel was full.
    pub output_drops: u64,
    /// Online noise fits completed, and retunes of the estimators applied.
    pub online_fits: u64,
    pub retunes: u64,
    /// The noise model in force at the end, per source (datasheet units; empty without
    /// `[fusion]`): ARW deg/sqrt(h) and RRW deg/h/sqrt(h) per gyro.
    pub final_arw_deg_per_sqrt_h: Vec<Vec<f64>>,
    pub final_rrw_deg_per_h_per_sqrt_h: Vec<Vec<f64>>,
    /// Filter step time percentiles, ns.
    pub step_ns_p50: u64,
    pub step_ns_p99: u64,
    /// What the UDP output did (moved to [`crate::daemon::pipeline::RunSummary::udp`]).
    #[serde(skip)]
    pub udp: Option<crate::outputs::udp::UdpSummary>,
}

/// Spawns the filter thread over `rings` (index = source id). Give the returned thread
/// handle to the producers ([`crate::daemon::ring::RingProducer::set_consumer_thread`]).
pub fn spawn(
    rings: Vec<RingConsumer>,
    settings: FilterSettings,
    out: Sender<Output>,
) -> std::io::Result<JoinHandle<FilterSummary>> {
    let mut processors = Vec::with_capacity(rings.len());
    for _ in &rings {
        processors.push(
            Processor::new(&settings.board)
                .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?,
        );
    }
    std::thread::Builder::new()
        .name("vgyro-filter".into())
        .spawn(move || run(rings, processors, settings, out))
}

fn run(
    mut rings: Vec<RingConsumer>,
    mut processors: Vec<Processor>,
    mut settings: FilterSettings,
    out: Sender<Output>,
) -> FilterSummary {
    let mut udp = settings.udp.take();
    let output_thread = settings.output_thread.take();
    let wake_output = || {
        if let Some(t) = &output_thread {
            t.unpark();
        }
    };
    let half_full = out.capacity().map_or(usize::MAX, |c| (c / 2).max(1));
    apply_scheduling(&settings);
    let mut banks: Vec<BankState> = rings.iter().map(|_| BankState::Pending).collect();
    let mut identifiers: Vec<Option<Identifier>> = rings.iter().map(|_| None).collect();
    let mut retunes = 0u64;
    let mut output_drops = 0u64;
    let send = |msg: Output, drops: &mut u64| {
        let urgent = matches!(msg, Output::Second { .. });
        match settings.output_policy {
            FullPolicy::Wait => {
                if out.len() >= half_full {
                    wake_output();
                }
                // The receiver is gone only when the sink failed; nothing left to do then.
                let _ = out.send(msg);
            }
            FullPolicy::Drop => {
                if let Err(TrySendError::Full(_)) = out.try_send(msg) {
                    *drops += 1;
                    if *drops == 1 || (*drops).is_multiple_of(1000) {
                        tracing::warn!(
                            dropped_total = *drops,
                            "output channel full: outputs dropped"
                        );
                    }
                }
            }
        }
        if urgent || out.len() >= half_full {
            wake_output();
        }
    };
    let mut step_hist = LogHistogram::default();
    // The step times of the current board second, for the health p99.
    let mut window_hist = LogHistogram::default();
    let mut next_visual: Vec<f64> = rings.iter().map(|_| f64::NEG_INFINITY).collect();
    // Board and host time of each source's latest sample (a fit's time stamp).
    let mut last_time: Vec<(f64, u64)> = rings.iter().map(|_| (0.0, 0)).collect();
    let visual = settings.visual.as_ref();
    loop {
        if let Some(h) = &settings.health {
            h.passes.fetch_add(1, Ordering::Relaxed);
        }
        let mut any = false;
        for (src, ring) in rings.iter_mut().enumerate() {
            while let Some(rx) = ring.pop() {
                any = true;
                let t0 = std::time::Instant::now();
                if let Some(flag) = &settings.reset_attitude {
                    // A plain load per frame; the swap (a write) only when set.
                    if flag.load(std::sync::atomic::Ordering::Relaxed)
                        && flag.swap(false, std::sync::atomic::Ordering::Relaxed)
                    {
                        for b in banks.iter_mut() {
                            if let BankState::Running(b) = b {
                                b.reset_attitude();
                            }
                        }
                        tracing::info!("attitude filter reset");
                    }
                }
                let step = processors[src].process(&rx);
                // A closed second first: its fused-rate mean must not include the sample
                // that opened the next one.
                if let Some(stats) = &step.second {
                    if let BankState::Running(b) = &mut banks[src] {
                        b.close_second();
                    }
                    if let Some(o) = &settings.online {
                        feed_identifier(
                            (src, identifiers.len()),
                            &mut identifiers[src],
                            o,
                            &banks[src],
                            stats,
                            settings.output_policy == FullPolicy::Wait,
                        );
                        if let Some(mut r) = identifiers[src].as_mut().and_then(Identifier::poll) {
                            let n = apply_fit(
                                src,
                                &mut r,
                                &mut banks[src],
                                settings.retune_from_online,
                            );
                            retunes += n;
                            send_fit(visual, src, &r, last_time[src], n > 0, &banks[src]);
                        }
                    }
                    if let Some(h) = &settings.health {
                        publish_health(h, &processors, &window_hist, output_drops, retunes, &banks);
                        window_hist = LogHistogram::default();
                    }
                }
                if let Some(s) = step.sample {
                    let est = match &settings.fusion {
                        None => Estimates::NAN,
                        Some(fs) => bank_step(
                            &mut banks[src],
                            fs,
                            settings.attitude.as_ref(),
                            &settings.board,
                            &processors[src],
                            &s,
                        ),
                    };
                    let row = EstimateRow {
                        source: src as u8,
                        t_s: s.t_s,
                        t_board_us: s.t_board_us,
                        host_ns: s.host_ns,
                        seq: s.seq,
                        average: s.average,
                        est,
                        accel: s.accel_m_s2,
                        n_valid: s.n_valid() as u8,
                        gap: s.gap,
                        emitted_ns: 0,
                    };
                    let step_ns = t0.elapsed().as_nanos() as u64;
                    step_hist.record(step_ns);
                    window_hist.record(step_ns);
                    last_time[src] = (s.t_s, s.host_ns);
                    if let Some(v) = visual {
                        let next = &mut next_visual[src];
                        if s.t_s + 1e-9 >= *next {
                            v.push(VisualMsg::Sample(VisualSample {
                                row,
                                n_gyros: s.n_gyros as u8,
                                valid_mask: s.valid_mask,
                                gyro_body: s.gyro_body,
                                mag_ut: s.mag_ut,
                            }));
                            let p = settings.visual_period_s;
                            *next = if next.is_finite() && *next + p > s.t_s {
                                *next + p
                            } else {
                                s.t_s + p
                            };
                        }
                    }
                    let mut row = row;
                    if let Some(u) = udp.as_mut() {
                        u.send(&crate::outputs::udp::UdpSample::from_rate_row(&row));
                    }
                    let gyros = GyroRow {
                        n_gyros: s.n_gyros as u8,
                        valid_mask: s.valid_mask,
                        gyro_body: s.gyro_body,
                    };
                    if let Some(p) = &settings.ros2 {
                        p.push(crate::outputs::ros2::Ros2Sample { row, gyros });
                    }
                    row.emitted_ns = crate::daemon::frame::host_now_ns();
                    send(Output::Sample(row), &mut output_drops);
                    if settings.raw_gyros {
                        send(Output::Gyros(gyros), &mut output_drops);
                    }
                }
                if let Some(stats) = step.second {
                    send(
                        Output::Second {
                            source: src as u8,
                            stats,
                        },
                        &mut output_drops,
                    );
                }
            }
        }
        if let Some(p) = &settings.ros2 {
            // One wake-up of the publisher per pass (`outputs::ros2`'s module doc).
            p.wake();
        }
        for (src, id) in identifiers.iter_mut().enumerate() {
            if let Some(mut r) = id.as_mut().and_then(Identifier::poll) {
                let n = apply_fit(src, &mut r, &mut banks[src], settings.retune_from_online);
                retunes += n;
                send_fit(visual, src, &r, last_time[src], n > 0, &banks[src]);
            }
        }
        if let Some(u) = udp.as_mut() {
            // A reload (SIGHUP), and a partial batch whose max_delay is over.
            u.apply_pending();
            u.poll(std::time::Instant::now());
        }
        if !any {
            if rings.iter().all(|r| r.is_finished()) {
                break;
            }
            if settings.busy_poll {
                std::hint::spin_loop();
            } else {
                let mut sleep = IDLE;
                if let Some(d) = udp.as_ref().and_then(|u| u.deadline()) {
                    sleep = sleep.min(d.saturating_duration_since(std::time::Instant::now()));
                }
                std::thread::park_timeout(sleep);
            }
        }
    }
    for (src, id) in identifiers.iter_mut().enumerate() {
        if let Some(mut r) = id.as_mut().and_then(Identifier::finish) {
            let n = apply_fit(src, &mut r, &mut banks[src], settings.retune_from_online);
            retunes += n;
            send_fit(visual, src, &r, last_time[src], n > 0, &banks[src]);
        }
    }
    if let Some(h) = &settings.health {
        publish_health(h, &processors, &window_hist, output_drops, retunes, &banks);
    }
    for (src, p) in processors.iter_mut().enumerate() {
        if let Some(stats) = p.finish() {
            send(
                Output::Second {
                    source: src as u8,
                    stats,
                },
                &mut output_drops,
            );
        }
    }
    let summary = FilterSummary {
        per_source: processors.iter().map(|p| *p.counters()).collect(),
        ring_drops: rings.iter().map(|r| r.dropped()).collect(),
        output_drops,
        online_fits: identifiers.iter().flatten().map(|i| i.fits).sum(),
        final_arw_deg_per_sqrt_h: banks
            .iter()
            .filter_map(|b| match b {
                BankState::Running(b) => Some(
                    b.noise()
                        .arw()
                        .iter()
                        .map(|v| v / crate::estimation::units::DEG_PER_SQRT_H)
                        .collect(),
                ),
                _ => None,
            })
            .collect(),
        final_rrw_deg_per_h_per_sqrt_h: banks
            .iter()
            .filter_map(|b| match b {
                BankState::Running(b) => Some(
                    b.noise()
                        .rrw()
                        .iter()
                        .map(|v| v / crate::estimation::units::DEG_PER_H_PER_SQRT_H)
                        .collect(),
                ),
                _ => None,
            })
            .collect(),
        retunes,
        step_ns_p50: step_hist.quantile(0.5),
        step_ns_p99: step_hist.quantile(0.99),
        udp: udp.map(crate::outputs::udp::UdpOutput::finish),
    };
    // The channel closes: wake the output thread to see it.
    drop(out);
    if let Some(t) = &output_thread {
        t.unpark();
    }
    summary
}

/// Feeds one second to the source's identifier (created at its first second).
fn feed_identifier(
    (src, sources): (usize, usize),
    id: &mut Option<Identifier>,
    settings: &crate::estimation::online::OnlineSettings,
    bank: &BankState,
    s: &crate::daemon::front_end::SecondStats,
    deterministic: bool,
) {
    if id.is_none() && s.n_gyros > 0 {
        match Identifier::new(s.n_gyros, *settings, deterministic, (src, sources)) {
            Ok(i) => *id = Some(i),
            Err(e) => tracing::error!(error = %e, "online identification disabled"),
        }
    }
    let Some(i) = id.as_mut() else { return };
    let (rate, running) = match bank {
        BankState::Running(b) => (b.last_second_rate(), Some(b)),
        _ => (s.average_mean, None),
    };
    i.push_second(s, rate, || running.map(|b| b.retune_plan()));
}

/// Hands a fit to the viewer feed (a copy: once per fit period).
fn send_fit(
    visual: Option<&VisualProducer>,
    src: usize,
    r: &FitResult,
    (t_s, host_ns): (f64, u64),
    retuned: bool,
    bank: &BankState,
) {
    let (bandwidth_hz, dc_gain) = match bank {
        BankState::Running(b) => (b.bandwidth_hz().unwrap_or(f64::NAN), b.dc_gain()),
        _ => (f64::NAN, f64::NAN),
    };
    if let Some(v) = visual {
        v.push(VisualMsg::Fit(Box::new(FitTelemetry {
            source: src as u8,
            t_s,
            host_ns,
            estimate: r.estimate.clone(),
            curves: r.curves.clone(),
            retuned,
            bandwidth_hz,
            dc_gain,
        })));
    }
}

/// Publishes the counters of every source (summed) and the step p99 of the window.
fn publish_health(
    h: &FilterHealth,
    processors: &[Processor],
    window: &LogHistogram,
    output_drops: u64,
    retunes: u64,
    banks: &[BankState],
) {
    // The first running bank's bandwidth and DC gain (after its last retune).
    if let Some(b) = banks.iter().find_map(|b| match b {
        BankState::Running(b) => Some(b),
        _ => None,
    }) {
        h.set_filter_response(b.bandwidth_hz().unwrap_or(f64::NAN), b.dc_gain());
    }
    let mut c = ProcessCounters::default();
    for p in processors {
        let pc = p.counters();
        c.gaps += pc.gaps;
        c.invalid_gyro_samples += pc.invalid_gyro_samples;
        c.board_resets += pc.board_resets;
    }
    h.gaps.store(c.gaps, Ordering::Relaxed);
    h.board_resets.store(c.board_resets, Ordering::Relaxed);
    h.invalid_gyro_samples
        .store(c.invalid_gyro_samples, Ordering::Relaxed);
    h.output_drops.store(output_drops, Ordering::Relaxed);
    h.retunes.store(retunes, Ordering::Relaxed);
    if window.n > 0 {
        h.step_p99_ns
            .store(window.quantile(0.99), Ordering::Relaxed);
    }
}

/// Logs a fit and applies its retune; returns 1 when the estimators were retuned.
fn apply_fit(src: usize, r: &mut FitResult, bank: &mut BankState, retune: bool) -> u64 {
    crate::daemon::identify_thread::log_fit(src, r);
    let (Some(noise), Some(next), BankState::Running(b), true) =
        (&r.retuned, r.bank.take(), bank, retune)
    else {
        return 0;
    };
    // Built on the identification thread; here only the state changes hands.
    let adopted = next.and_then(|next| b.adopt(*next).map_err(|e| e.to_string()));
    match adopted {
        Ok(()) => {
            let arw: Vec<String> = noise
                .arw()
                .iter()
                .map(|v| format!("{:.4}", v / crate::estimation::units::DEG_PER_SQRT_H))
                .collect();
            let rrw: Vec<String> = noise
                .rrw()
                .iter()
                .map(|v| format!("{:.3}", v / crate::estimation::units::DEG_PER_H_PER_SQRT_H))
                .collect();
            let a = &b.analysis;
            tracing::info!(
                source = src,
                arw_deg_per_sqrt_h = %arw.join(","),
                rrw_deg_per_h_per_sqrt_h = %rrw.join(","),
                q_omega = b.q_omega,
                rate_model = b.rate_model_label(),
                filter = if b.stacked { "stacked" } else { "aligned" },
                bandwidth_hz = ?b.bandwidth_hz(),
                dc_gain = b.dc_gain(),
                drift_model_held = r.event.as_ref().is_some_and(|e| e.drift_held),
                "estimators retuned from the online noise estimate"
            );
            if let Some(w) = &a.dc_gain_warning {
                tracing::warn!(source = src, "{w}");
            }
            1
        }
        Err(e) => {
            tracing::warn!(source = src, error = %e, "retune refused");
            0
        }
    }
}

/// The estimator bank of one source, built at its first sample.
enum BankState {
    Pending,
    Running(Box<EstimatorBank>),
    /// The bank cannot be built for this board (logged once).
    Failed,
}

fn bank_step(
    state: &mut BankState,
    fs: &FusionSettings,
    att: Option<&crate::estimation::attitude::AttitudeSettings>,
    board: &BoardConfig,
    p: &Processor,
    s: &crate::daemon::front_end::SiSample,
) -> Estimates {
    if let BankState::Pending = state {
        *state = match build_bank(fs, att, board, p, s.n_gyros) {
            Ok(b) => BankState::Running(Box::new(b)),
            Err(e) => {
                tracing::error!(error = %e, "first-level estimators disabled");
                BankState::Failed
            }
        };
    }
    if s.reset {
        if let BankState::Running(b) = state {
            if let Err(e) = b.restart() {
                tracing::error!(error = %e, "estimators could not restart after a board reset");
                *state = BankState::Failed;
            }
        }
    }
    match state {
        BankState::Running(b) => b.step(s),
        _ => Estimates::NAN,
    }
}

fn build_bank(
    fs: &FusionSettings,
    att: Option<&crate::estimation::attitude::AttitudeSettings>,
    board: &BoardConfig,
    p: &Processor,
    n: usize,
) -> Result<EstimatorBank, String> {
    if fs.noise.n() != n {
        return Err(format!(
            "[fusion] describes {} gyros, the board sends {n}",
            fs.noise.n()
        ));
    }
    let rate = p
        .scale()
        .map(|s| s.sample_rate_hz)
        .unwrap_or(board.nominal_rate_hz);
    let mounting: Vec<_> = (0..n).map(|i| board.mounting_of(i)).collect();
    let mut bank = EstimatorBank::new(fs, &mounting, 1.0 / rate).map_err(|e| e.to_string())?;
    if let Some(a) = att {
        bank.with_attitude(a).map_err(|e| e.to_string())?;
    }
    let a = &bank.analysis;
    tracing::info!(
        filter = if bank.stacked { "stacked" } else { "aligned" },
        q_omega = bank.q_omega,
        bandwidth_hz = ?bank.bandwidth_hz(),
        dc_gain = bank.dc_gain(),
        stacked_axes_bandwidth_hz = ?bank.stacked_response.as_ref().map(|r| r.bandwidth_hz),
        stacked_axes_dc_gain = ?bank.stacked_response.as_ref().map(|r| r.dc_gain),
        "Kalman virtual gyro"
    );
    if let Some(w) = &a.dc_gain_warning {
        tracing::warn!("{w}");
    }
    Ok(bank)
}

fn apply_scheduling(s: &FilterSettings) {
    #[allow(unsafe_code)]
    if let Some(cpu) = s.cpu {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes inside it;
        // sched_setaffinity(0, ...) applies to the calling thread only.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc != 0 {
            tracing::warn!(cpu, error = %std::io::Error::last_os_error(), "cannot pin the filter thread");
        } else {
            tracing::info!(cpu, "filter thread pinned");
        }
    }
    #[allow(unsafe_code)]
    if let Some(prio) = s.rt_priority {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: sched_setscheduler(0, ...) reads `param` and applies to this thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc != 0 {
            tracing::warn!(priority = prio, error = %std::io::Error::last_os_error(), "cannot raise the filter thread's priority (needs CAP_SYS_NICE)");
        } else {
            tracing::info!(priority = prio, "filter thread runs SCHED_FIFO");
        }
    }
}

/// The `[filter_thread]` table as written (`config/vgyro.toml` documents it).
#[derive(Debug, serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FilterThreadRaw {
    cpu: Option<usize>,
    realtime_priority: Option<i32>,
    busy_poll: Option<bool>,
}

/// Validated `[filter_thread]` settings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FilterThreadConfig {
    /// Pin the thread to this CPU.
    pub cpu: Option<usize>,
    /// Run it `SCHED_FIFO` at this priority.
    pub realtime_priority: Option<i32>,
    /// Poll the rings instead of parking.
    pub busy_poll: bool,
}

impl FilterThreadRaw {
    /// The validated table; errors name the key under `filter_thread.`. A CPU must fit a
    /// `cpu_set_t` (`CPU_SETSIZE`, 1024 on Linux); `SCHED_FIFO` priorities are 1..=99 on
    /// Linux (sched(7)).
    pub fn validate(&self) -> Result<FilterThreadConfig, crate::config::key::KeyError> {
        use crate::config::key::KeyError;
        let max_cpu = libc::CPU_SETSIZE as usize - 1;
        if let Some(cpu) = self.cpu.filter(|&c| c > max_cpu) {
            return Err(KeyError::new(
                "filter_thread.cpu",
                format!("{cpu} is outside 0..={max_cpu}"),
            ));
        }
        if let Some(p) = self.realtime_priority.filter(|p| !(1..=99).contains(p)) {
            return Err(KeyError::new(
                "filter_thread.realtime_priority",
                format!("{p} is outside the SCHED_FIFO priorities 1..=99"),
            ));
        }
        Ok(FilterThreadConfig {
            cpu: self.cpu,
            realtime_priority: self.realtime_priority,
            busy_poll: self.busy_poll.unwrap_or(false),
        })
    }
}
#[cfg(test)]
mod config_tests {
    use super::*;

    #[test]
    fn errors_name_the_full_key_and_the_value() {
        for (text, key, message) in [
            (
                "realtime_priority = 0",
                "filter_thread.realtime_priority",
                "0 is outside the SCHED_FIFO priorities 1..=99",
            ),
            (
                "cpu = 4096",
                "filter_thread.cpu",
                "4096 is outside 0..=1023",
            ),
        ] {
            let raw: FilterThreadRaw = toml::from_str(text).unwrap();
            let e = raw.validate().unwrap_err();
            assert_eq!(
                (e.key.as_str(), e.message.as_str()),
                (key, message),
                "{text}"
            );
        }
        let ok = toml::from_str::<FilterThreadRaw>("cpu = 1\nrealtime_priority = 50")
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!(
            (ok.cpu, ok.realtime_priority, ok.busy_poll),
            (Some(1), Some(50), false)
        );
    }
}
