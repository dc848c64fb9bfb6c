//! The filter thread's pure front end: raw frames to SI samples on the board's own
//! timeline. No I/O, no clocks: everything it knows of time comes from the board
//! timestamps in the frames, so a replay is bit-for-bit reproducible.
//!
//! Per sample frame it
//! - applies the descriptor's scale factors (or the config's fallback scale for a capture
//!   that starts without one; without either, samples wait for the next descriptor and are
//!   counted as `no_descriptor`);
//! - unwraps the 32-bit microsecond board clock into a 64-bit timeline (consecutive
//!   difference modulo 2^32, so one wrap every 71.6 minutes is seamless); a repeated
//!   timestamp is counted (`clock_anomalies`) and the sample skipped; dt larger than 1.5
//!   nominal periods is flagged as a gap;
//! - detects a **board reset** (power cycle, re-plug of a board that reboots, firmware
//!   restart) by the rule of protocol/SPEC.md section 7.1 ([`vgyro_protocol::is_board_reset`]): board time went
//!   back, or jumped forward by 1 s or more while the sequence counter disagrees with
//!   the jump. A reset starts a new timeline segment instead of dropping samples: the
//!   segment is appended at the next whole second of the timeline (the board's own time
//!   across the outage is unknown; the host receive times say when it was), its first
//!   sample is marked `gap` and `reset`, and the filter thread restarts the estimators of
//!   that source. Counted as `board_resets`, logged at WARN;
//! - marks each gyro valid unless its status bit says saturated or a value is not finite;
//! - rotates every gyro into the body frame (`M_i^-1 y_i`) and forms the plain average of
//!   the valid gyros, the baseline every other estimator is compared against;
//! - decimates to 1 Hz on board time ([`SecondStats`]: means of every gyro channel, the
//!   average, the accelerometer, and the second's counters).

use crate::daemon::board::BoardConfig;
use crate::daemon::frame::RxFrame;
use crate::estimation::mounting::{self, Mat3};
use vgyro_protocol::t_us_delta;
use vgyro_protocol::{is_board_reset, Descriptor, Frame, Sample, TimestampUnwrapper, MAX_GYROS};

/// Scale factors in force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scale {
    pub n_gyros: usize,
    pub gyro_rad_s_per_count: [f64; MAX_GYROS],
    pub accel_m_s2_per_count: f64,
    pub mag_ut_per_count: f64,
    pub temp_c_per_count: f64,
    pub temp_offset_c: f64,
    pub sample_rate_hz: f64,
    /// The descriptor's rate field, mHz (the board-reset rule's integer rate).
    pub sample_rate_mhz: u32,
    /// The board has an accelerometer (descriptor `accel_scale != 0`, SPEC.md 4.1);
    /// without one the samples' acceleration is NaN.
    pub has_accel: bool,
    /// The board has a magnetometer (`mag_scale != 0`); without one no sample is
    /// `mag_fresh` and the field is NaN.
    pub has_mag: bool,
}

impl Scale {
    /// Scale factors of a descriptor, or why they cannot be used: a field outside the
    /// plausible ranges of protocol/SPEC.md section 4.1 (a sample rate of 0 or 4.3 MHz, a
    /// NaN or zero gyro scale, ...). A zero accelerometer or magnetometer scale says the
    /// sensor is absent.
    pub fn from_descriptor(d: &Descriptor) -> Result<Scale, String> {
        d.check().map_err(|e| e.to_string())?;
        Ok(Self::from_descriptor_unchecked(d))
    }

    fn from_descriptor_unchecked(d: &Descriptor) -> Scale {
        let mut g = [0.0; MAX_GYROS];
        for (o, s) in g.iter_mut().zip(d.gyro_scale.iter()) {
            *o = f64::from(*s);
        }
        Scale {
            n_gyros: usize::from(d.n_gyros),
            gyro_rad_s_per_count: g,
            accel_m_s2_per_count: f64::from(d.accel_scale),
            mag_ut_per_count: f64::from(d.mag_scale),
            temp_c_per_count: f64::from(d.temp_scale),
            temp_offset_c: f64::from(d.temp_offset),
            sample_rate_hz: f64::from(d.sample_rate_mhz) / 1000.0,
            sample_rate_mhz: d.sample_rate_mhz,
            has_accel: d.accel_scale != 0.0,
            has_mag: d.mag_scale != 0.0,
        }
    }
}

/// One sample in SI units on the board timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SiSample {
    /// Board time since the first sample of the stream, s.
    pub t_s: f64,
    /// Unwrapped board time, us (first sample's raw timestamp as origin of the unwrap).
    pub t_board_us: u64,
    pub host_ns: u64,
    pub seq: u16,
    /// Time since the previous sample, s (the nominal period for the first one).
    pub dt_s: f64,
    /// dt exceeded 1.5 nominal periods: samples are missing before this one (also set
    /// on the first sample of a segment after a board reset).
    pub gap: bool,
    /// First sample of a new timeline segment after a board reset ([`vgyro_protocol::is_board_reset`]): the
    /// estimators restart, `dt_s` is the nominal period.
    pub reset: bool,
    pub n_gyros: usize,
    /// Bit i set: gyro i is usable in this sample.
    pub valid_mask: u16,
    /// Each gyro's rate in its own sensor axes, rad/s.
    pub gyro_sensor: [[f64; 3]; MAX_GYROS],
    /// Each gyro's rate rotated into the body frame, rad/s.
    pub gyro_body: [[f64; 3]; MAX_GYROS],
    pub accel_m_s2: [f64; 3],
    pub accel_saturated: bool,
    pub mag_ut: [f64; 3],
    pub mag_fresh: bool,
    pub mag_saturated: bool,
    pub temp_c: Option<f64>,
    /// Plain average of the valid gyros in the body frame, rad/s (NaN when none is valid).
    pub average: [f64; 3],
}

impl SiSample {
    pub fn n_valid(&self) -> usize {
        self.valid_mask.count_ones() as usize
    }
    pub fn is_valid(&self, i: usize) -> bool {
        self.valid_mask & (1 << i) != 0
    }
}

/// One second of board time, decimated.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SecondStats {
    /// Index of the second since the start of the stream.
    pub second: u64,
    pub samples: u64,
    pub gaps: u64,
    /// Gyro samples excluded (saturated or non-finite), summed over gyros.
    pub invalid_gyro_samples: u64,
    /// This second opens a timeline segment after a board reset (its samples are not
    /// continuous with the previous second's).
    pub board_reset: bool,
    pub n_gyros: usize,
    /// Mean of each gyro channel in its sensor axes, rad/s (what the online Allan engine
    /// is fed).
    pub gyro_mean: Vec<[f64; 3]>,
    /// Mean of the plain average, rad/s.
    pub average_mean: [f64; 3],
    /// Standard deviation of the plain average over the second, rad/s.
    pub average_std: [f64; 3],
    pub accel_mean: [f64; 3],
    /// Standard deviation of the accelerometer over the second, m/s^2.
    pub accel_std: [f64; 3],
}

/// Counters of the front end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ProcessCounters {
    pub samples: u64,
    pub descriptors: u64,
    /// Descriptors rejected because their scale factors are unusable (NaN, 0).
    pub bad_descriptors: u64,
    /// Samples skipped because no scale factors were known yet.
    pub no_descriptor: u64,
    /// Samples skipped because their gyro count disagrees with the descriptor or config.
    pub n_mismatch: u64,
    /// Samples skipped because their timestamp repeated the previous one's.
    pub clock_anomalies: u64,
    /// Board resets seen ([`vgyro_protocol::is_board_reset`]): each starts a new timeline segment.
    pub board_resets: u64,
    /// Board clock wraps seen (2^32 us).
    pub clock_wraps: u64,
    pub gaps: u64,
    pub invalid_gyro_samples: u64,
}

/// Result of one frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Step {
    pub sample: Option<SiSample>,
    /// Emitted when this frame closed a second of board time.
    pub second: Option<SecondStats>,
}

#[derive(Clone, Debug, Default)]
struct SecondAcc {
    second: u64,
    board_reset: bool,
    n: u64,
    gaps: u64,
    invalid: u64,
    gyro_sum: [[f64; 3]; MAX_GYROS],
    gyro_n: [u64; MAX_GYROS],
    avg_sum: [f64; 3],
    avg_sq: [f64; 3],
    avg_n: u64,
    accel_sum: [f64; 3],
    accel_sq: [f64; 3],
}

/// The front end of the filter thread for one source.
pub struct Processor {
    board: BoardConfig,
    scale: Option<Scale>,
    fallback: Option<Scale>,
    minv: [Mat3; MAX_GYROS],
    /// The board clock, unwrapped (the protocol's rule), with reset segments placed by
    /// [`TimestampUnwrapper::restart_at`].
    clock: TimestampUnwrapper,
    last_seq: u16,
    t_unwrapped: u64,
    t_first: u64,
    acc: Option<SecondAcc>,
    counters: ProcessCounters,
    warned_mismatch: bool,
}

impl Processor {
    /// `board` gives the mounting, the expected N and the fallback scale.
    pub fn new(board: &BoardConfig) -> Result<Processor, String> {
        let mut minv = [mounting::IDENTITY; MAX_GYROS];
        for (i, m) in minv.iter_mut().enumerate() {
            let mi = board.mounting_of(i);
            *m = mounting::inverse(&mi).ok_or_else(|| format!("gyro {i}: singular mounting"))?;
        }
        let fallback = board.fallback_scale.map(|f| Scale {
            n_gyros: board.n_gyros.unwrap_or(0),
            gyro_rad_s_per_count: [f.gyro_rad_s_per_count; MAX_GYROS],
            accel_m_s2_per_count: f.accel_m_s2_per_count,
            mag_ut_per_count: f.mag_ut_per_count,
            temp_c_per_count: 0.01,
            temp_offset_c: 0.0,
            sample_rate_hz: f.sample_rate_hz,
            sample_rate_mhz: (f.sample_rate_hz * 1000.0)
                .round()
                .clamp(0.0, u32::MAX as f64) as u32,
            has_accel: f.accel_m_s2_per_count > 0.0,
            has_mag: f.mag_ut_per_count > 0.0,
        });
        Ok(Processor {
            board: board.clone(),
            scale: None,
            fallback,
            minv,
            clock: TimestampUnwrapper::new(),
            last_seq: 0,
            t_unwrapped: 0,
            t_first: 0,
            acc: None,
            counters: ProcessCounters::default(),
            warned_mismatch: false,
        })
    }

    pub fn counters(&self) -> &ProcessCounters {
        &self.counters
    }

    /// The scale factors in force (descriptor, else fallback).
    pub fn scale(&self) -> Option<&Scale> {
        self.scale.as_ref().or(self.fallback.as_ref())
    }

    /// Handles one frame.
    pub fn process(&mut self, rx: &RxFrame) -> Step {
        match &rx.frame {
            Frame::Descriptor(d) => {
                self.counters.descriptors += 1;
                let s = match Scale::from_descriptor(d) {
                    Ok(s) => s,
                    Err(why) => {
                        self.counters.bad_descriptors += 1;
                        if self.counters.bad_descriptors == 1 {
                            tracing::error!(reason = %why, "descriptor rejected: its scale factors are not usable");
                        }
                        return Step::default();
                    }
                };
                if self.scale.as_ref() != Some(&s) {
                    tracing::info!(
                        n_gyros = s.n_gyros,
                        rate_hz = s.sample_rate_hz,
                        board_id = d.board_id,
                        fw = ?d.fw_version,
                        "board descriptor"
                    );
                }
                self.scale = Some(s);
                Step::default()
            }
            Frame::Sample(smp) => self.sample(smp, rx.host_ns),
        }
    }

    /// Closes the current second (end of stream); emits it only if it holds samples.
    pub fn finish(&mut self) -> Option<SecondStats> {
        let n = self.scale().map(|s| s.n_gyros).unwrap_or(0);
        self.acc
            .take()
            .filter(|a| a.n > 0)
            .map(|a| close_second(&a, n))
    }

    fn sample(&mut self, smp: &Sample, host_ns: u64) -> Step {
        let Some(scale) = self.scale().copied() else {
            self.counters.no_descriptor += 1;
            return Step::default();
        };
        let n = usize::from(smp.n_gyros);
        let expect = self.board.n_gyros.unwrap_or(scale.n_gyros);
        if n != expect || (scale.n_gyros != 0 && n != scale.n_gyros) || n == 0 || n > MAX_GYROS {
            self.counters.n_mismatch += 1;
            if !self.warned_mismatch {
                self.warned_mismatch = true;
                tracing::error!(
                    frame_n_gyros = n,
                    descriptor_n_gyros = scale.n_gyros,
                    config_n_gyros = ?self.board.n_gyros,
                    "gyro count mismatch: samples skipped"
                );
            }
            return Step::default();
        }
        let nominal_dt = 1.0 / scale.sample_rate_hz;
        let mut reset = false;
        let mut closed_by_reset = None;
        let (dt_s, gap) = match self.clock.last() {
            None => {
                self.t_first = self.clock.unwrap(smp.t_us);
                self.t_unwrapped = self.t_first;
                (nominal_dt, false)
            }
            Some((last, _)) => {
                let diff = t_us_delta(last, smp.t_us);
                if diff == 0 {
                    self.counters.clock_anomalies += 1;
                    return Step::default();
                }
                if is_board_reset(
                    diff,
                    smp.seq.wrapping_sub(self.last_seq),
                    scale.sample_rate_mhz,
                ) {
                    reset = true;
                    self.counters.board_resets += 1;
                    // The new segment opens at the next whole second of the timeline, so
                    // that no board second mixes two segments.
                    let since_first = self.t_unwrapped - self.t_first;
                    let next_second = (since_first / 1_000_000 + 1) * 1_000_000;
                    tracing::warn!(
                        resets = self.counters.board_resets,
                        last_t_us = last,
                        t_us = smp.t_us,
                        last_seq = self.last_seq,
                        seq = smp.seq,
                        segment_t_s = next_second as f64 * 1e-6,
                        "board reset: its clock and sequence start over; a new timeline \
                         segment starts, the estimators restart"
                    );
                    self.t_unwrapped = self.t_first + next_second;
                    self.clock.restart_at(smp.t_us, self.t_unwrapped);
                    closed_by_reset = self
                        .acc
                        .take()
                        .filter(|a| a.n > 0)
                        .map(|a| close_second(&a, n));
                    (nominal_dt, true)
                } else {
                    if smp.t_us < last {
                        self.counters.clock_wraps += 1;
                    }
                    self.t_unwrapped = self.clock.unwrap(smp.t_us);
                    let dt = f64::from(diff) * 1e-6;
                    (dt, dt > 1.5 * nominal_dt)
                }
            }
        };
        self.last_seq = smp.seq;
        self.counters.samples += 1;
        if gap {
            self.counters.gaps += 1;
        }

        let mut out = SiSample {
            t_s: (self.t_unwrapped - self.t_first) as f64 * 1e-6,
            t_board_us: self.t_unwrapped,
            host_ns,
            seq: smp.seq,
            dt_s,
            gap,
            reset,
            n_gyros: n,
            valid_mask: 0,
            gyro_sensor: [[0.0; 3]; MAX_GYROS],
            gyro_body: [[0.0; 3]; MAX_GYROS],
            accel_m_s2: if scale.has_accel {
                smp.accel.map(|c| f64::from(c) * scale.accel_m_s2_per_count)
            } else {
                [f64::NAN; 3]
            },
            accel_saturated: smp.status.accel_saturated(),
            mag_ut: if scale.has_mag {
                smp.mag.map(|c| f64::from(c) * scale.mag_ut_per_count)
            } else {
                [f64::NAN; 3]
            },
            mag_fresh: scale.has_mag && smp.status.mag_fresh(),
            mag_saturated: smp.status.mag_saturated(),
            temp_c: smp
                .status
                .temp_valid()
                .then(|| f64::from(smp.temp) * scale.temp_c_per_count + scale.temp_offset_c),
            average: [f64::NAN; 3],
        };
        let mut sum = [0.0; 3];
        for i in 0..n {
            let y = smp.gyro[i].map(|c| f64::from(c) * scale.gyro_rad_s_per_count[i]);
            out.gyro_sensor[i] = y;
            let body = mounting::mul_vec(&self.minv[i], y);
            out.gyro_body[i] = body;
            if !smp.status.gyro_saturated(i) && body.iter().all(|v| v.is_finite()) {
                out.valid_mask |= 1 << i;
                for k in 0..3 {
                    sum[k] += body[k];
                }
            } else {
                self.counters.invalid_gyro_samples += 1;
            }
        }
        let nv = out.n_valid();
        if nv > 0 {
            out.average = sum.map(|s| s / nv as f64);
        }
        let second = self.accumulate(&out);
        Step {
            sample: Some(out),
            second: closed_by_reset.or(second),
        }
    }

    fn accumulate(&mut self, s: &SiSample) -> Option<SecondStats> {
        let sec = (s.t_board_us - self.t_first) / 1_000_000;
        let mut closed = None;
        if self.acc.as_ref().is_some_and(|a| a.second != sec) {
            if let Some(a) = self.acc.take() {
                closed = Some(close_second(&a, s.n_gyros));
            }
        }
        let a = self.acc.get_or_insert_with(|| SecondAcc {
            second: sec,
            board_reset: s.reset,
            ..Default::default()
        });
        a.n += 1;
        a.gaps += u64::from(s.gap);
        for i in 0..s.n_gyros {
            if s.is_valid(i) {
                for k in 0..3 {
                    a.gyro_sum[i][k] += s.gyro_sensor[i][k];
                }
                a.gyro_n[i] += 1;
            } else {
                a.invalid += 1;
            }
        }
        if s.average.iter().all(|v| v.is_finite()) {
            for k in 0..3 {
                a.avg_sum[k] += s.average[k];
                a.avg_sq[k] += s.average[k] * s.average[k];
            }
            a.avg_n += 1;
        }
        for k in 0..3 {
            a.accel_sum[k] += s.accel_m_s2[k];
            a.accel_sq[k] += s.accel_m_s2[k] * s.accel_m_s2[k];
        }
        closed
    }
}

fn close_second(a: &SecondAcc, n_gyros: usize) -> SecondStats {
    let nan3 = [f64::NAN; 3];
    let gyro_mean = (0..n_gyros)
        .map(|i| {
            if a.gyro_n[i] == 0 {
                nan3
            } else {
                a.gyro_sum[i].map(|v| v / a.gyro_n[i] as f64)
            }
        })
        .collect();
    let (average_mean, average_std) = if a.avg_n == 0 {
        (nan3, nan3)
    } else {
        let n = a.avg_n as f64;
        let mean = a.avg_sum.map(|v| v / n);
        let mut std = [0.0; 3];
        for k in 0..3 {
            std[k] = (a.avg_sq[k] / n - mean[k] * mean[k]).max(0.0).sqrt();
        }
        (mean, std)
    };
    SecondStats {
        second: a.second,
        samples: a.n,
        gaps: a.gaps,
        invalid_gyro_samples: a.invalid,
        board_reset: a.board_reset,
        n_gyros,
        gyro_mean,
        average_mean,
        average_std,
        accel_mean: a.accel_sum.map(|v| v / a.n as f64),
        accel_std: std::array::from_fn(|k| {
            let m = a.accel_sum[k] / a.n as f64;
            (a.accel_sq[k] / a.n as f64 - m * m).max(0.0).sqrt()
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vgyro_protocol::Status;

    /// 2^-10 rad/s per count: exact in f32, so the expected values are exact too.
    const LSB: f64 = 1.0 / 1024.0;

    fn board(n: usize) -> BoardConfig {
        BoardConfig {
            n_gyros: Some(n),
            mounting: vec![],
            fallback_scale: None,
            nominal_rate_hz: 200.0,
        }
    }

    fn desc(n: u8) -> RxFrame {
        let mut gyro_scale = [0.0; MAX_GYROS];
        for g in gyro_scale.iter_mut().take(usize::from(n)) {
            *g = LSB as f32;
        }
        RxFrame {
            frame: Frame::Descriptor(Descriptor {
                n_gyros: n,
                mag_divider: 1,
                sample_rate_mhz: 200_000,
                board_id: 7,
                fw_version: (1, 0, 0),
                accel_scale: 0.001,
                mag_scale: 0.1,
                temp_scale: 0.01,
                temp_offset: 25.0,
                gyro_scale,
            }),
            host_ns: 0,
            offset: 0,
            source: 0,
        }
    }

    fn smp(seq: u16, t_us: u32, gyro: &[[i16; 3]], status: u32) -> RxFrame {
        let mut g = [[0i16; 3]; MAX_GYROS];
        g[..gyro.len()].copy_from_slice(gyro);
        RxFrame {
            frame: Frame::Sample(Sample {
                seq,
                t_us,
                n_gyros: gyro.len() as u8,
                status: Status(status),
                temp: 0,
                accel: [0, 0, 9807],
                mag: [0; 3],
                gyro: g,
            }),
            host_ns: 0,
            offset: 0,
            source: 0,
        }
    }

    #[test]
    fn samples_wait_for_a_descriptor_then_scale_and_average() {
        let mut p = Processor::new(&board(2)).unwrap();
        assert!(p
            .process(&smp(0, 0, &[[1, 2, 3], [3, 4, 5]], 0))
            .sample
            .is_none());
        assert_eq!(p.counters().no_descriptor, 1);
        p.process(&desc(2));
        let s = p
            .process(&smp(1, 5000, &[[1, 2, 3], [3, 4, 5]], 0))
            .sample
            .unwrap();
        assert_eq!(s.average, [2.0 * LSB, 3.0 * LSB, 4.0 * LSB]);
        assert!((s.accel_m_s2[2] - 9.807).abs() < 1e-6);
    }

    #[test]
    fn fallback_scale_decodes_a_capture_without_descriptor_at_once() {
        let mut b = board(2);
        b.fallback_scale = Some(crate::daemon::board::FallbackScale {
            gyro_rad_s_per_count: LSB,
            accel_m_s2_per_count: 0.001,
            mag_ut_per_count: 0.1,
            sample_rate_hz: 200.0,
        });
        let mut p = Processor::new(&b).unwrap();
        let s = p
            .process(&smp(0, 0, &[[1, 2, 3], [3, 4, 5]], 0))
            .sample
            .unwrap();
        assert_eq!(s.average, [2.0 * LSB, 3.0 * LSB, 4.0 * LSB]);
        assert_eq!(p.counters().no_descriptor, 0);
        // A descriptor, when it comes, takes over.
        p.process(&desc(2));
        assert_eq!(p.scale().unwrap().gyro_rad_s_per_count[0], LSB);
    }

    #[test]
    fn saturated_gyro_is_excluded_from_the_average() {
        let mut p = Processor::new(&board(2)).unwrap();
        p.process(&desc(2));
        let s = p
            .process(&smp(0, 0, &[[32767, 32767, 0], [10, 20, 30]], 1))
            .sample
            .unwrap();
        assert_eq!(s.valid_mask, 0b10);
        assert_eq!(s.average, [10.0 * LSB, 20.0 * LSB, 30.0 * LSB]);
        assert_eq!(p.counters().invalid_gyro_samples, 1);
    }

    #[test]
    fn board_clock_wrap_is_unwrapped_and_gaps_flagged() {
        let mut p = Processor::new(&board(1)).unwrap();
        p.process(&desc(1));
        let t0 = u32::MAX - 4_999; // wraps between the 1st and 2nd sample
        let a = p.process(&smp(0, t0, &[[0; 3]], 0)).sample.unwrap();
        let b = p
            .process(&smp(1, t0.wrapping_add(5000), &[[0; 3]], 0))
            .sample
            .unwrap();
        assert_eq!(a.t_s, 0.0);
        assert!((b.t_s - 0.005).abs() < 1e-12 && !b.gap);
        assert_eq!(p.counters().clock_wraps, 1);
        let c = p
            .process(&smp(3, t0.wrapping_add(15000), &[[0; 3]], 0))
            .sample
            .unwrap();
        assert!(c.gap && (c.dt_s - 0.01).abs() < 1e-12);
        // a repeated timestamp is skipped and counted
        assert!(p
            .process(&smp(4, t0.wrapping_add(15000), &[[0; 3]], 0))
            .sample
            .is_none());
        assert_eq!(p.counters().clock_anomalies, 1);
        assert_eq!(p.counters().board_resets, 0);
    }

    /// Feeds `n` samples at 200 Hz from (`seq0`, `t0`) and returns every output.
    fn run(p: &mut Processor, seq0: u16, t0: u32, n: u32) -> (Vec<SiSample>, Vec<SecondStats>) {
        let (mut samples, mut seconds) = (Vec::new(), Vec::new());
        for k in 0..n {
            let f = smp(
                seq0.wrapping_add(k as u16),
                t0.wrapping_add(k * 5000),
                &[[1, 0, 0]],
                0,
            );
            let st = p.process(&f);
            samples.extend(st.sample);
            seconds.extend(st.second);
        }
        (samples, seconds)
    }

    /// The regression of the board that resets: every sample after a reset used to be
    /// skipped until the new clock passed the old one (2,301 of 2,500 lost after 10 s).
    #[test]
    fn board_reset_after_a_short_uptime_starts_a_segment_and_loses_nothing() {
        let mut p = Processor::new(&board(1)).unwrap();
        p.process(&desc(1));
        let (a, sec_a) = run(&mut p, 17, 1_000_000, 2000); // 10 s, last at t_s 9.995
        let (b, sec_b) = run(&mut p, 0, 40, 500); // rebooted: clock and seq start over
        assert_eq!(a.len() + b.len(), 2500, "nothing skipped");
        assert_eq!(p.counters().board_resets, 1);
        assert_eq!(p.counters().clock_anomalies, 0);
        assert!(b[0].reset && b[0].gap && !b[1].reset && !b[1].gap);
        assert!(a.iter().all(|s| !s.reset));
        // the segment opens at the next whole second, on a timeline that never goes back
        assert!((b[0].t_s - 10.0).abs() < 1e-9, "{}", b[0].t_s);
        assert!((b[1].t_s - 10.005).abs() < 1e-9);
        assert_eq!(b[0].dt_s, 0.005);
        // seconds 0..9 closed by the first segment; the reset opens second 10
        assert_eq!(sec_a.len(), 9);
        assert_eq!(sec_b[0].second, 9);
        assert!(!sec_b[0].board_reset && sec_b[0].samples == 200);
        assert_eq!(sec_b[1].second, 10);
        assert!(sec_b[1].board_reset && sec_b[1].samples == 200);
    }

    /// After more than 2^31 us of uptime the rebooted clock lies *ahead* of the old one
    /// (modulo 2^32): it used to be taken as a forward jump of minutes fed to the filters.
    #[test]
    fn board_reset_after_a_long_uptime_is_told_by_the_sequence_counter() {
        let mut p = Processor::new(&board(1)).unwrap();
        p.process(&desc(1));
        // 2.5e9 us (41.7 min) of uptime: seq has run 500,000 samples (mod 2^16)
        let seq_before = (500_000u32 % 65536) as u16;
        let (a, _) = run(&mut p, seq_before, 2_500_000_000, 10);
        let (b, _) = run(&mut p, 0, 0, 10);
        assert_eq!(a.len() + b.len(), 20);
        assert_eq!(p.counters().board_resets, 1);
        assert!(b[0].reset && b[0].dt_s == 0.005);
        assert!(b[0].t_s < 2.0, "no jump of minutes: {}", b[0].t_s);
    }

    #[test]
    fn a_pulled_cable_is_a_gap_not_a_reset() {
        let mut p = Processor::new(&board(1)).unwrap();
        p.process(&desc(1));
        let (_, _) = run(&mut p, 65000, 4_000_000_000, 100);
        // 5 s out (1000 samples lost) on a board that kept running, across the 2^32 wrap
        // and the 2^16 sequence wrap
        let t = 4_000_000_000u32.wrapping_add(100 * 5000 + 5_000_000);
        let (b, _) = run(&mut p, 65000u16.wrapping_add(1100), t, 10);
        assert_eq!(p.counters().board_resets, 0);
        assert!(b[0].gap && !b[0].reset && (b[0].dt_s - 5.005).abs() < 1e-9);
        // and a minutes-long outage whose counter wrapped several times
        let t2 = t.wrapping_add(45_000 + 600_000_000); // 10 minutes later
        let (c, _) = run(
            &mut p,
            65000u16.wrapping_add(1109 + 120_000u32 as u16),
            t2,
            2,
        );
        assert_eq!(p.counters().board_resets, 0);
        assert!(c[0].gap && !c[0].reset);
        assert_eq!(p.counters().clock_wraps, 1);
    }

    #[test]
    fn descriptor_with_nan_or_zero_scale_is_rejected() {
        let mut p = Processor::new(&board(1)).unwrap();
        let mut d = desc(1);
        if let Frame::Descriptor(x) = &mut d.frame {
            x.gyro_scale[0] = f32::NAN;
        }
        p.process(&d);
        assert_eq!(p.counters().bad_descriptors, 1);
        assert!(p.process(&smp(0, 0, &[[1, 1, 1]], 0)).sample.is_none());
        let mut d = desc(1);
        if let Frame::Descriptor(x) = &mut d.frame {
            x.sample_rate_mhz = 0;
        }
        p.process(&d);
        assert_eq!(p.counters().bad_descriptors, 2);
        assert_eq!(p.counters().no_descriptor, 1);
    }

    /// SPEC.md 4.1: a zero accelerometer or magnetometer scale is an absent sensor, not a
    /// reading of zero; an implausible rate is a bad descriptor.
    #[test]
    fn absent_sensors_and_implausible_descriptors() {
        let mut p = Processor::new(&board(1)).unwrap();
        let mut d = desc(1);
        if let Frame::Descriptor(x) = &mut d.frame {
            x.accel_scale = 0.0;
            x.mag_scale = 0.0;
        }
        p.process(&d);
        assert_eq!(p.counters().bad_descriptors, 0);
        let s = p
            .process(&smp(0, 0, &[[1, 1, 1]], Status::MAG_FRESH))
            .sample
            .unwrap();
        assert!(s.accel_m_s2.iter().all(|v| v.is_nan()));
        assert!(!s.mag_fresh && s.mag_ut.iter().all(|v| v.is_nan()));
        let mut d = desc(1);
        if let Frame::Descriptor(x) = &mut d.frame {
            x.sample_rate_mhz = u32::MAX;
        }
        p.process(&d);
        assert_eq!(p.counters().bad_descriptors, 1);
        // the previous descriptor stays in force
        assert_eq!(p.scale().unwrap().sample_rate_hz, 200.0);
    }

    #[test]
    fn mismatched_gyro_count_is_skipped() {
        let mut p = Processor::new(&board(3)).unwrap();
        p.process(&desc(3));
        assert!(p.process(&smp(0, 0, &[[0; 3]; 2], 0)).sample.is_none());
        assert_eq!(p.counters().n_mismatch, 1);
    }

    #[test]
    fn decimation_closes_each_board_second() {
        let mut p = Processor::new(&board(1)).unwrap();
        p.process(&desc(1));
        let mut seconds = Vec::new();
        for k in 0..450u32 {
            let st = p.process(&smp(k as u16, k * 5000, &[[k as i16 % 2, 0, 0]], 0));
            seconds.extend(st.second);
        }
        seconds.extend(p.finish());
        assert_eq!(
            seconds.iter().map(|s| s.samples).collect::<Vec<_>>(),
            vec![200, 200, 50]
        );
        assert!((seconds[0].gyro_mean[0][0] - 0.5 * LSB).abs() < 1e-15);
        assert!((seconds[0].average_std[0] - 0.5 * LSB).abs() < 1e-15);
    }

    #[test]
    fn inverted_gyro_is_rotated_into_the_body_frame() {
        let mut b = board(2);
        b.mounting = vec![
            mounting::IDENTITY,
            [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
        ];
        let mut p = Processor::new(&b).unwrap();
        p.process(&desc(2));
        let s = p
            .process(&smp(0, 0, &[[100, 200, 300], [-100, -200, 300]], 0))
            .sample
            .unwrap();
        assert_eq!(s.average, [100.0 * LSB, 200.0 * LSB, 300.0 * LSB]);
    }
}
