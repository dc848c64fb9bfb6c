//! The filter thread's side of online noise identification ([`crate::estimation::online`]).
//!
//! Once per board second the filter thread pushes the decimated means into
//! [`OnlineNoise`] (tens of microseconds even for 16 gyros). The fit itself is slow (a
//! weighted least-squares per gyro and axis, up to a second for 16 gyros), so it never
//! runs on the filter thread: every `retune_period_s` a copy of the accumulators goes to
//! the `vgyro-identify` thread through a one-slot channel (skipped while the previous
//! fit is still running), and the result comes back through another. The filter thread
//! polls for it without waiting, logs the estimates, and, when `[fusion]
//! retune_from_online` is on, retunes the estimators with the guarded new noise model.
//! The retuned estimators are built here too ([`RetunePlan::build`]: the Riccati and
//! bandwidth solves, ~0.15 s for the stacked filter of 8 gyros), so the filter thread
//! only hands its state over to them ([`EstimatorBank::adopt`]).
//!
//! The fitting thread lowers its own scheduling at start ([`background_scheduling`]): it
//! would otherwise inherit the filter thread's `SCHED_FIFO` and CPU pin.
//!
//! A replay must give the same output every time, so there (`deterministic`) a fit
//! submitted at board second S is waited for at second S + 1 and applied then, whatever
//! the speed of the machine; live, it is applied whenever it is ready.

use crate::daemon::estimators::{EstimatorBank, RetunePlan};
use crate::daemon::front_end::SecondStats;
use crate::estimation::fusion::ArrayNoise;
use crate::estimation::online::{
    NoiseEstimate, OnlineNoise, OnlineSettings, RetuneEvent, SecondInput,
};
use crossbeam_channel::{bounded, Receiver, Sender, TryRecvError, TrySendError};
use std::thread::JoinHandle;

struct Job {
    online: OnlineNoise,
    /// The estimators in force (their noise model guards the retune), when running.
    current: Option<RetunePlan>,
}

/// What one fit produced.
pub struct FitResult {
    pub estimate: Option<NoiseEstimate>,
    /// The guarded new noise model, when a retune was due and possible.
    pub retuned: Option<ArrayNoise>,
    /// The estimators built for it (or why they could not be), for
    /// [`EstimatorBank::adopt`].
    pub bank: Option<Result<Box<EstimatorBank>, String>>,
    pub event: Option<RetuneEvent>,
    /// Each gyro axis's Allan deviation from the accumulators the fit used (telemetry).
    pub curves: Vec<crate::outputs::telemetry::AllanCurve>,
}

/// Online identification of one board.
pub struct Identifier {
    online: OnlineNoise,
    period_s: u32,
    since_fit: u32,
    /// Seconds the first fit waits beyond its period, so that the boards of one daemon
    /// fit in different seconds (see [`Identifier::new`]).
    delay_s: u32,
    busy: bool,
    jobs: Option<Sender<Job>>,
    results: Receiver<FitResult>,
    worker: Option<JoinHandle<()>>,
    /// Fits done.
    pub fits: u64,
    deterministic: bool,
    ready: Option<FitResult>,
}

impl Identifier {
    /// Starts identification for `n` gyros (and its fitting thread). Board `source` of
    /// `sources` has its fits `source / sources` of a period after board 0's: with every
    /// board's fit due in the same second, eight boards of 16 gyros dropped output rows in
    /// that second (README, "Many boards"); board 0 (and a one-board daemon) is unchanged.
    pub fn new(
        n: usize,
        settings: OnlineSettings,
        deterministic: bool,
        (source, sources): (usize, usize),
    ) -> Result<Identifier, String> {
        let online = OnlineNoise::new(n, settings).map_err(|e| e.to_string())?;
        let (jtx, jrx) = bounded::<Job>(1);
        let (rtx, rrx) = bounded::<FitResult>(1);
        let worker = std::thread::Builder::new()
            .name("vgyro-identify".into())
            .spawn(move || {
                background_scheduling(deterministic);
                for mut job in jrx.iter() {
                    let estimate = job.online.estimate();
                    let retuned = job
                        .current
                        .as_ref()
                        .and_then(|c| job.online.retune(c.noise()));
                    let event = retuned
                        .as_ref()
                        .and_then(|_| job.online.last_event().cloned());
                    let bank = match (&job.current, &retuned) {
                        (Some(plan), Some(noise)) => {
                            Some(plan.build(noise).map(Box::new).map_err(|e| e.to_string()))
                        }
                        _ => None,
                    };
                    let res = FitResult {
                        estimate,
                        retuned,
                        bank,
                        event,
                        curves: allan_curves(&job.online),
                    };
                    if rtx.send(res).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| e.to_string())?;
        Ok(Identifier {
            online,
            period_s: settings.retune_period_s.max(1),
            since_fit: 0,
            delay_s: (u64::from(settings.retune_period_s.max(1)) * source as u64
                / sources.max(1) as u64) as u32,
            busy: false,
            jobs: Some(jtx),
            results: rrx,
            worker: Some(worker),
            fits: 0,
            deterministic,
            ready: None,
        })
    }

    /// Stationary seconds accepted so far.
    pub fn stationary_s(&self) -> usize {
        self.online.stationary_s()
    }

    /// Feeds one board second; `rate_mean` is the body rate over it (fused, else the
    /// average). `current` gives the estimators in force (called only when a fit starts),
    /// for the guarded retune and its new estimators. A fit is started when one is due
    /// and none is running.
    pub fn push_second(
        &mut self,
        s: &SecondStats,
        rate_mean: [f64; 3],
        current: impl FnOnce() -> Option<RetunePlan>,
    ) {
        let n = s.n_gyros.min(self.online.n_gyros());
        let mut valid = [false; vgyro_protocol::MAX_GYROS];
        for (i, v) in valid.iter_mut().enumerate().take(n) {
            *v = s.gyro_mean[i].iter().all(|x| x.is_finite());
        }
        // A gyro that was excluded for part of the second has a mean of fewer samples:
        // the whole second is then not used (the counts must be equal across gyros).
        // A second that opens a segment after a board reset is not continuous with the
        // one before (new turn-on biases): it closes the Allan run.
        if s.invalid_gyro_samples > 0 || s.board_reset {
            valid.iter_mut().for_each(|v| *v = false);
        }
        let input = SecondInput {
            gyro_mean: &s.gyro_mean[..n],
            valid: &valid[..n],
            accel_mean: s.accel_mean,
            accel_std: s.accel_std,
            rate_mean,
        };
        if self.deterministic && self.busy {
            if let Ok(r) = self.results.recv() {
                self.ready = Some(r);
            }
            self.busy = false;
            self.fits += 1;
        }
        if self.online.push_second(&input).is_err() {
            return;
        }
        self.since_fit += 1;
        if self.since_fit >= self.period_s
            && !self.busy
            && self.online.stationary_s() >= self.online.settings().min_stationary_s as usize
        {
            if self.delay_s > 0 {
                // This board's first fit: its share of a period after board 0's (every
                // board reaches the stationary minimum in the same second).
                self.since_fit = self.period_s.saturating_sub(self.delay_s);
                self.delay_s = 0;
            } else if let Some(tx) = &self.jobs {
                match tx.try_send(Job {
                    online: self.online.clone(),
                    current: current(),
                }) {
                    Ok(()) => {
                        self.busy = true;
                        self.since_fit = 0;
                    }
                    Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {}
                }
            }
        }
    }

    /// A finished fit, if one is waiting (never blocks).
    pub fn poll(&mut self) -> Option<FitResult> {
        if self.deterministic {
            return self.ready.take();
        }
        match self.results.try_recv() {
            Ok(r) => {
                self.busy = false;
                self.fits += 1;
                Some(r)
            }
            Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => None,
        }
    }

    /// Waits for a running fit (end of a replay), then stops the fitting thread.
    pub fn finish(&mut self) -> Option<FitResult> {
        let last = if let Some(r) = self.ready.take() {
            Some(r)
        } else if self.busy {
            self.results.recv().ok().inspect(|_| {
                self.busy = false;
                self.fits += 1;
            })
        } else {
            None
        };
        self.jobs = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
        last
    }
}

impl Drop for Identifier {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// Puts the calling fitting thread in the background. It is spawned by the filter
/// thread and would inherit its scheduling: with `[filter_thread] realtime_priority` a
/// fit of 16 gyros (hundreds of milliseconds of CPU) ran `SCHED_FIFO` beside the filter
/// thread and starved the readers and the output thread on a 2-core machine (eight
/// boards of 16 gyros at 1 kHz: one second in four minutes with a 34 ms p99 lag, in a
/// fit second; README, "Many boards"). Live, the fit runs `SCHED_IDLE` (only on CPU time
/// nothing else wants: a fit is due once a period, the live path every millisecond);
/// a replay, whose filter thread waits for each fit, runs it `SCHED_OTHER`. Either way
/// its CPU affinity is the process's (the main thread's), not a pinned filter thread's
/// CPU. Lowering a policy needs no privilege (sched(7)); a refusal is logged and the
/// fit runs as it is.
fn background_scheduling(deterministic: bool) {
    let policy = if deterministic {
        libc::SCHED_OTHER
    } else {
        libc::SCHED_IDLE
    };
    let param = libc::sched_param { sched_priority: 0 };
    #[allow(unsafe_code)]
    // SAFETY: sched_setscheduler(0, ...) reads `param` and applies to the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, policy, &param) };
    if rc != 0 {
        tracing::warn!(error = %std::io::Error::last_os_error(), "cannot lower the fitting thread's scheduling");
    }
    #[allow(unsafe_code)]
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity fills it with
    // the main thread's mask (its id is the process id); sched_setaffinity(0, ...)
    // applies that mask to the calling thread only.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let size = std::mem::size_of::<libc::cpu_set_t>();
        if libc::sched_getaffinity(libc::getpid(), size, &mut set) == 0 {
            libc::sched_setaffinity(0, size, &set)
        } else {
            -1
        }
    };
    if rc != 0 {
        tracing::warn!(error = %std::io::Error::last_os_error(), "cannot reset the fitting thread's CPU affinity");
    }
}

/// The auto Allan deviations of every gyro and axis (tau0 = 1 s), at the cluster sizes
/// with at least one term.
fn allan_curves(
    online: &crate::estimation::online::OnlineNoise,
) -> Vec<crate::outputs::telemetry::AllanCurve> {
    let ms = online.cluster_sizes();
    let mut out = Vec::new();
    for gyro in 0..online.n_gyros() {
        for axis in 0..3 {
            let mut c = crate::outputs::telemetry::AllanCurve {
                gyro,
                axis,
                taus_s: Vec::new(),
                adev_rad_s: Vec::new(),
            };
            for (idx, &m) in ms.iter().enumerate() {
                if let Some((avar, terms)) = online.avar(axis, idx, gyro, gyro) {
                    if terms > 0 && avar.is_finite() && avar >= 0.0 {
                        c.taus_s.push(m as f64);
                        c.adev_rad_s.push(avar.sqrt());
                    }
                }
            }
            out.push(c);
        }
    }
    out
}

/// Logs a fit: per-gyro ARW, bias instability, RRW in datasheet units, the correlations.
pub fn log_fit(source: usize, r: &FitResult) {
    use crate::estimation::units::{DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
    if let Some(e) = &r.estimate {
        for (i, g) in e.gyros.iter().enumerate() {
            let p = &g.pooled;
            tracing::info!(
                source,
                gyro = i,
                arw_deg_per_sqrt_h = format_args!("{}", fmt_est(&p.arw, DEG_PER_SQRT_H)),
                bias_instability_deg_per_h =
                    format_args!("{}", fmt_est(&p.bias_instability, DEG_PER_H)),
                rrw_deg_per_h_per_sqrt_h =
                    format_args!("{}", fmt_est(&p.rrw, DEG_PER_H_PER_SQRT_H)),
                stationary_s = e.stationary_s,
                "online noise estimate"
            );
        }
        let n = e.gyros.len();
        let mean_off = |m: &[f64]| {
            let mut s = 0.0;
            let mut k = 0;
            for i in 0..n {
                for j in 0..n {
                    if i != j {
                        s += m[i * n + j];
                        k += 1;
                    }
                }
            }
            if k == 0 {
                0.0
            } else {
                s / k as f64
            }
        };
        tracing::info!(
            source,
            rho_n_mean = format_args!("{:.3}", mean_off(&e.rho_n)),
            rho_b_mean = format_args!("{:.3}", mean_off(&e.rho_b)),
            runs = e.runs,
            "online correlation estimate"
        );
    }
}

fn fmt_est(e: &crate::estimation::allan::Estimate, unit: f64) -> String {
    match e {
        crate::estimation::allan::Estimate::Estimate { value, sigma } => {
            format!("{:.4}+-{:.4}", value / unit, sigma / unit)
        }
        crate::estimation::allan::Estimate::UpperBound(b) => format!("<{:.4}", b / unit),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;
    use std::time::{Duration, Instant};

    /// Each thread of this process named `name`: its id and scheduling policy (field 41
    /// of /proc/self/task/TID/stat, proc(5)).
    fn threads_named(name: &str) -> HashMap<u32, i32> {
        let mut out = HashMap::new();
        let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
            return out;
        };
        for e in dir.flatten() {
            let Ok(tid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let base = e.path();
            let comm = std::fs::read_to_string(base.join("comm")).unwrap_or_default();
            if comm.trim() != name {
                continue;
            }
            let stat = std::fs::read_to_string(base.join("stat")).unwrap_or_default();
            // The command may hold spaces: the fields after it start past the last ')'.
            let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
            if let Some(policy) = rest
                .split_whitespace()
                .nth(41 - 3)
                .and_then(|v| v.parse().ok())
            {
                out.insert(tid, policy);
            }
        }
        out
    }

    #[test]
    fn a_live_fit_runs_in_the_background_whatever_the_filter_thread_runs() {
        let before = threads_named("vgyro-identify");
        let seen = std::thread::spawn(move || {
            // As the filter thread with `realtime_priority` (needs CAP_SYS_NICE: CI runs
            // as root; without it the inherited policy is SCHED_OTHER and the check
            // below still holds).
            let param = libc::sched_param { sched_priority: 1 };
            #[allow(unsafe_code)]
            // SAFETY: applies to this test thread only.
            let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            let id =
                Identifier::new(3, OnlineSettings::default(), false, (0, 1)).expect("identifier");
            let t0 = Instant::now();
            let mut new = HashMap::new();
            while t0.elapsed() < Duration::from_secs(5) {
                new = threads_named("vgyro-identify");
                new.retain(|tid, _| !before.contains_key(tid));
                if new.values().any(|&p| p == libc::SCHED_IDLE) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            drop(id);
            new
        })
        .join()
        .expect("test thread");
        let new = seen;
        assert!(
            new.values().any(|&p| p == libc::SCHED_IDLE),
            "no fitting thread went SCHED_IDLE: {new:?}"
        );
        assert!(
            new.values().all(|&p| p != libc::SCHED_FIFO),
            "a fitting thread kept SCHED_FIFO: {new:?}"
        );
    }
}
