//! Health: the counters a user checks first, one log line per health period
//! (`[run] health_period_s`, host time) and the same numbers in the telemetry
//! (`/health/...` in Rerun).
//!
//! Sources: the readers' [`SourceCounters`] (frames, CRC errors, resyncs, garbage, ring
//! drops, disconnects), the filter thread's [`FilterHealth`] (gaps, invalid gyro samples,
//! dropped outputs, the step time p99 over its last board second), and the output
//! thread's own lag (host receive time to the sample's outputs sent: its UDP datagram out
//! of the filter thread; p99 over the period).
//! [`HealthTracker`] turns the cumulative counters into per-period rates.

use crate::daemon::source::ingest::{CountersSnapshot, SourceCounters};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Counters the filter thread publishes (relaxed atomics, written once per board second
/// and on each dropped output).
#[derive(Debug, Default)]
pub struct FilterHealth {
    pub gaps: AtomicU64,
    /// Board resets (new timeline segments), all sources.
    pub board_resets: AtomicU64,
    pub invalid_gyro_samples: AtomicU64,
    pub output_drops: AtomicU64,
    /// p99 of the filter step over the last closed board second, ns.
    pub step_p99_ns: AtomicU64,
    /// Passes of the filter thread's loop, idle ones included (the systemd watchdog pings
    /// only while this moves, `crate::daemon::notify`).
    pub passes: AtomicU64,
    pub retunes: AtomicU64,
    /// -3 dB bandwidth of the Kalman virtual gyro in force (after the last retune), Hz,
    /// as `f64::to_bits` (NaN: none yet, or above Nyquist).
    pub bandwidth_hz_bits: AtomicU64,
    /// Its DC gain, as `f64::to_bits` (NaN: none yet).
    pub dc_gain_bits: AtomicU64,
}

impl FilterHealth {
    /// Publishes the virtual gyro's bandwidth (Hz) and DC gain.
    pub fn set_filter_response(&self, bandwidth_hz: f64, dc_gain: f64) {
        self.bandwidth_hz_bits
            .store(bandwidth_hz.to_bits(), Ordering::Relaxed);
        self.dc_gain_bits
            .store(dc_gain.to_bits(), Ordering::Relaxed);
    }
}

/// One health period.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct HealthSnapshot {
    /// Length of the period, s (host time).
    pub period_s: f64,
    /// Host time at the end of the period, ns (the process's monotonic clock).
    pub host_ns: u64,
    /// Frames decoded per second over the period, all sources.
    pub frames_per_s: f64,
    /// Cumulative counters, all sources.
    pub frames: u64,
    pub crc_errors: u64,
    pub decode_errors: u64,
    pub resyncs: u64,
    pub garbage_bytes: u64,
    pub seq_gaps: u64,
    pub ring_drops: u64,
    pub disconnects: u64,
    /// Board-time gaps the filter saw (samples missing), cumulative.
    pub gaps: u64,
    /// Board resets seen (each starts a new timeline segment), cumulative.
    pub board_resets: u64,
    pub invalid_gyro_samples: u64,
    pub output_drops: u64,
    pub retunes: u64,
    /// Bandwidth of the Kalman virtual gyro in force, Hz (0 before a bank runs; NaN
    /// above Nyquist), and its DC gain (0 before a bank runs).
    pub bandwidth_hz: f64,
    pub dc_gain: f64,
    /// Filter step time p99 over its last board second, us.
    pub filter_step_p99_us: f64,
    /// Host receive -> outputs sent (the filter thread's UDP send), p99 over the period,
    /// ms (NaN without samples).
    pub output_lag_p99_ms: f64,
    /// Messages the viewer feed dropped (its queue full), cumulative.
    pub visual_drops: u64,
    /// Where a browser shows the live view (`[rerun] web_viewer_port`), when served.
    pub web_viewer_url: Option<Arc<str>>,
}

/// Turns cumulative counters into per-period snapshots.
pub struct HealthTracker {
    sources: Vec<Arc<SourceCounters>>,
    filter: Arc<FilterHealth>,
    last_frames: u64,
    last_ns: u64,
    lag_ns: Vec<u64>,
    web_viewer_url: Option<Arc<str>>,
}

/// Most lag samples kept per period.
const LAG_SAMPLES: usize = 4096;

impl HealthTracker {
    pub fn new(sources: Vec<Arc<SourceCounters>>, filter: Arc<FilterHealth>, now_ns: u64) -> Self {
        HealthTracker {
            sources,
            filter,
            last_frames: 0,
            last_ns: now_ns,
            lag_ns: Vec::with_capacity(LAG_SAMPLES),
            web_viewer_url: None,
        }
    }

    /// Every health line names the web viewer's URL (a person who missed the start-up
    /// line finds it in `systemctl status` or the latest log lines).
    pub fn with_web_viewer_url(mut self, url: Option<String>) -> Self {
        self.web_viewer_url = url.map(Arc::from);
        self
    }

    /// One sample's lag (host receive to its outputs sent), ns.
    pub fn record_lag(&mut self, ns: u64) {
        if self.lag_ns.len() < LAG_SAMPLES {
            self.lag_ns.push(ns);
        }
    }

    /// Closes the period ending at `now_ns`.
    pub fn snapshot(&mut self, now_ns: u64, visual_drops: u64) -> HealthSnapshot {
        let mut total = CountersSnapshot::default();
        for s in &self.sources {
            let c = s.snapshot();
            total.frames += c.frames;
            total.crc_errors += c.crc_errors;
            total.decode_errors += c.decode_errors;
            total.resyncs += c.resyncs;
            total.garbage_bytes += c.garbage_bytes;
            total.seq_gaps += c.seq_gaps;
            total.ring_drops += c.ring_drops;
            total.disconnects += c.disconnects;
        }
        let period_s = now_ns.saturating_sub(self.last_ns) as f64 * 1e-9;
        let frames_per_s = if period_s > 0.0 {
            total.frames.saturating_sub(self.last_frames) as f64 / period_s
        } else {
            0.0
        };
        let lag = if self.lag_ns.is_empty() {
            f64::NAN
        } else {
            self.lag_ns.sort_unstable();
            let i = ((self.lag_ns.len() as f64 * 0.99).ceil() as usize).clamp(1, self.lag_ns.len());
            self.lag_ns[i - 1] as f64 * 1e-6
        };
        self.lag_ns.clear();
        self.last_frames = total.frames;
        self.last_ns = now_ns;
        let f = &self.filter;
        HealthSnapshot {
            period_s,
            host_ns: now_ns,
            frames_per_s,
            frames: total.frames,
            crc_errors: total.crc_errors,
            decode_errors: total.decode_errors,
            resyncs: total.resyncs,
            garbage_bytes: total.garbage_bytes,
            seq_gaps: total.seq_gaps,
            ring_drops: total.ring_drops,
            disconnects: total.disconnects,
            gaps: f.gaps.load(Ordering::Relaxed),
            board_resets: f.board_resets.load(Ordering::Relaxed),
            invalid_gyro_samples: f.invalid_gyro_samples.load(Ordering::Relaxed),
            output_drops: f.output_drops.load(Ordering::Relaxed),
            retunes: f.retunes.load(Ordering::Relaxed),
            bandwidth_hz: f64::from_bits(f.bandwidth_hz_bits.load(Ordering::Relaxed)),
            dc_gain: f64::from_bits(f.dc_gain_bits.load(Ordering::Relaxed)),
            filter_step_p99_us: f.step_p99_ns.load(Ordering::Relaxed) as f64 * 1e-3,
            output_lag_p99_ms: lag,
            visual_drops,
            web_viewer_url: self.web_viewer_url.clone(),
        }
    }
}

impl HealthSnapshot {
    /// The health line in a few words, for systemd's `STATUS=` (`systemctl status vgyro`).
    pub fn status_line(&self) -> String {
        let mut s = format!(
            "{:.1} frames/s; crc {} gaps {} resets {} drops {} disconnects {}; lag p99 {:.2} ms",
            self.frames_per_s,
            self.crc_errors,
            self.gaps,
            self.board_resets,
            self.ring_drops + self.output_drops + self.visual_drops,
            self.disconnects,
            self.output_lag_p99_ms
        );
        if let Some(url) = &self.web_viewer_url {
            s.push_str("; view ");
            s.push_str(url);
        }
        s
    }

    /// The one-line summary in the log.
    pub fn log(&self) {
        tracing::info!(
            frames_per_s = format_args!("{:.1}", self.frames_per_s),
            crc_errors = self.crc_errors,
            resyncs = self.resyncs,
            gaps = self.gaps,
            board_resets = self.board_resets,
            ring_drops = self.ring_drops,
            output_drops = self.output_drops,
            viewer_drops = self.visual_drops,
            disconnects = self.disconnects,
            step_p99_us = format_args!("{:.1}", self.filter_step_p99_us),
            output_lag_p99_ms = format_args!("{:.2}", self.output_lag_p99_ms),
            retunes = self.retunes,
            bandwidth_hz = format_args!("{:.3}", self.bandwidth_hz),
            dc_gain = format_args!("{:.6}", self.dc_gain),
            web_viewer = self.web_viewer_url.as_deref().unwrap_or("-"),
            "health"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_are_per_period_and_counters_cumulative() {
        let src = Arc::new(SourceCounters::default());
        let filt = Arc::new(FilterHealth::default());
        let mut h = HealthTracker::new(vec![src.clone()], filt.clone(), 0);
        src.frames.store(400, Ordering::Relaxed);
        src.crc_errors.store(3, Ordering::Relaxed);
        filt.gaps.store(2, Ordering::Relaxed);
        filt.step_p99_ns.store(1500, Ordering::Relaxed);
        for v in 1..=100u64 {
            h.record_lag(v * 1_000_000);
        }
        let s = h.snapshot(2_000_000_000, 5);
        assert_eq!(s.frames_per_s, 200.0);
        assert_eq!((s.crc_errors, s.gaps, s.visual_drops), (3, 2, 5));
        assert_eq!(s.filter_step_p99_us, 1.5);
        assert_eq!(s.output_lag_p99_ms, 99.0);
        src.frames.store(500, Ordering::Relaxed);
        let s = h.snapshot(3_000_000_000, 5);
        assert_eq!(s.frames_per_s, 100.0);
        assert_eq!(s.frames, 500);
        assert!(s.output_lag_p99_ms.is_nan());
    }

    #[test]
    fn the_status_line_names_the_web_viewer_only_when_it_is_served() {
        let filt = Arc::new(FilterHealth::default());
        let mut plain = HealthTracker::new(Vec::new(), filt.clone(), 0);
        assert!(!plain.snapshot(1, 0).status_line().contains("view"));
        let url = "http://robot:9090/?url=rerun%2Bhttp://robot:9877/proxy";
        let mut served =
            HealthTracker::new(Vec::new(), filt, 0).with_web_viewer_url(Some(url.into()));
        let line = served.snapshot(1, 0).status_line();
        assert!(line.ends_with(&format!("; view {url}")), "{line}");
    }
}
