//! `vgyro allan --stream`: the input is read once, in blocks, into one
//! [`StreamingDeviation`] per channel (and, for `--report`, one [`StreamingCovariance`] per
//! axis), so memory is bounded by the largest tau instead of the length of the log.
//!
//! The numbers are the in-memory ones with the same `--max-tau` (see
//! `vgyro::estimation::allan::stream` for why and to what precision): the same curve,
//! noise identification, EDF and bounds; the fit and read-off on the OADEV octave curve up
//! to the same largest tau. The drift correlation is read at the in-memory cluster size
//! (the largest octave m with ten independent cluster pairs) unless that is above the
//! largest tau, where it is read at the largest tau instead (said in a warning).
//!
//! Memory, per channel, `StreamingDeviation::memory_bound`: about `24 s m` bytes for rate
//! input (`s` = 2 for OADEV, 3 for OHDEV, `m` = largest tau / tau0), `12 s m` for angle
//! input, plus 2 MiB per identified tau; with `--report` and several gyros another
//! `16 (2 m + 1)` bytes per channel for the covariance. With `--max-tau` that is the
//! bound. Without it every channel starts at `m` = [`MAX_DEFAULT_M`] (2^21) under an equal
//! share of [`DEFAULT_BUDGET`] (160 MiB, less a quarter at most for the covariances): its
//! state grows with the run until the window is full, and when the run outgrows the share
//! the largest taus are dropped (never below m = 2^10), so a short log keeps every tau
//! the in-memory run has and a long one keeps as many as the budget holds (one rate
//! channel: all 22 octave taus to 2^21, 144 MiB), said in a warning.

use std::time::{Duration, Instant};

use anyhow::Context as _;

use vgyro::estimation::allan::{
    AllanConfig, AllanError, NoiseChoice, StreamingCovariance, StreamingDeviation, TauGrid,
};

use super::analysis::{self, ChannelInput, ChannelResult, Correlations, DataType};
use super::input::Channels;

/// Memory the default largest tau is chosen to fit, bytes.
pub const DEFAULT_BUDGET: usize = 160 << 20;

/// Largest default cluster size.
pub const MAX_DEFAULT_M: usize = 1 << 21;

/// Smallest default cluster size, whatever the channel count.
const MIN_DEFAULT_M: usize = 1 << 10;

/// Input files above this many bytes in all are streamed unless `--no-stream`.
pub const AUTO_BYTES: u64 = 1 << 30;

/// How to stream.
#[derive(Debug, Clone)]
pub struct Settings {
    pub cfg: AllanConfig,
    pub data_type: DataType,
    pub threads: usize,
    /// `--max-tau`, s.
    pub max_tau: Option<f64>,
    /// Compute the correlations (`--report`).
    pub correlations: bool,
}

/// The curves each channel's engine computes: the requested one, then the fit's if it
/// is another.
fn curves(cfg: &AllanConfig) -> Vec<AllanConfig> {
    if analysis::same_as_fit(cfg) {
        vec![cfg.clone()]
    } else {
        vec![cfg.clone(), analysis::fit_config(cfg)]
    }
}

/// Bytes of the streaming state of `ch` at largest cluster size `m` at most, whatever
/// the run length (the deviation engines and the covariances).
fn state_bytes(ch: &Channels, s: &Settings, m: usize) -> Result<usize, String> {
    let cfgs = curves(&AllanConfig {
        max_m: Some(m),
        ..s.cfg.clone()
    });
    let span = cfgs.iter().map(|c| c.statistic.span()).max().unwrap_or(2);
    let mut ids: Vec<usize> = Vec::new();
    for c in &cfgs {
        if c.noise != NoiseChoice::Auto {
            continue;
        }
        ids.extend(
            c.grid
                .cluster_sizes(ch.tau0, m)
                .map_err(|e| e.to_string())?,
        );
    }
    ids.sort_unstable();
    ids.dedup();
    let is_angle = s.data_type == DataType::Angle;
    let per_channel = StreamingDeviation::memory_bound(m, span, ids.len(), is_angle);
    Ok(per_channel * ch.names.len() + cov_bytes(ch, s, m))
}

/// Bytes of the covariances (`--report` with several gyros) up to cluster size `m`.
fn cov_bytes(ch: &Channels, s: &Settings, m: usize) -> usize {
    if s.correlations {
        16 * (2 * m + 1) * ch.names.len()
    } else {
        0
    }
}

/// The largest cluster size of `--max-tau`.
fn max_tau_m(tau: f64, tau0: f64) -> Result<usize, String> {
    let m = (tau / tau0 * (1.0 + 1e-12)).floor();
    if !(m >= 1.0 && m.is_finite()) {
        return Err(format!(
            "--max-tau {tau} s is below the sample period {tau0} s"
        ));
    }
    Ok(m as usize)
}

/// The largest cluster size of the covariances without `--max-tau`: the largest power
/// of two up to [`MAX_DEFAULT_M`] whose rings take at most a quarter of the budget.
fn default_cov_m(ch: &Channels, s: &Settings) -> usize {
    let mut m = MAX_DEFAULT_M;
    while m > MIN_DEFAULT_M && cov_bytes(ch, s, m) > DEFAULT_BUDGET / 4 {
        m /= 2;
    }
    m
}

/// Covariances per axis, fed the rate rows of the gyros of each axis.
struct StreamCorr {
    groups: Vec<Vec<usize>>,
    covs: Vec<StreamingCovariance>,
    /// Previous angle of every channel (angle input), once one is known.
    prev: Option<Vec<f64>>,
    is_angle: bool,
    tau0: f64,
    rows: usize,
    row: Vec<f64>,
}

impl StreamCorr {
    fn new(ch: &Channels, is_angle: bool, m_max: usize) -> Result<Option<StreamCorr>, String> {
        let groups = analysis::axis_groups(ch);
        let n = groups.first().map_or(0, Vec::len);
        if n < 2 {
            return Ok(None);
        }
        let ms = TauGrid::Octave
            .cluster_sizes(ch.tau0, m_max)
            .map_err(|e| e.to_string())?;
        let covs = groups
            .iter()
            .map(|_| StreamingCovariance::new(n, ch.tau0, &ms))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        Ok(Some(StreamCorr {
            groups,
            covs,
            prev: None,
            is_angle,
            tau0: ch.tau0,
            rows: 0,
            row: vec![0.0; n],
        }))
    }

    fn push(&mut self, data: &[Vec<f64>]) -> Result<(), String> {
        let len = data.first().map_or(0, Vec::len);
        for k in 0..len {
            if self.is_angle {
                let Some(prev) = self.prev.as_mut() else {
                    self.prev = Some(data.iter().map(|c| c[k]).collect());
                    continue;
                };
                for (g, cov) in self.groups.iter().zip(&mut self.covs) {
                    for (r, &c) in self.row.iter_mut().zip(g) {
                        *r = (data[c][k] - prev[c]) / self.tau0;
                    }
                    cov.push(&self.row).map_err(|e| e.to_string())?;
                }
                for (p, c) in prev.iter_mut().zip(data) {
                    *p = c[k];
                }
            } else {
                for (g, cov) in self.groups.iter().zip(&mut self.covs) {
                    for (r, &c) in self.row.iter_mut().zip(g) {
                        *r = data[c][k];
                    }
                    cov.push(&self.row).map_err(|e| e.to_string())?;
                }
            }
            self.rows += 1;
        }
        Ok(())
    }

    fn finish(self, m_max: usize) -> anyhow::Result<Option<Correlations>> {
        let want = analysis::drift_m(self.rows);
        let top = self
            .covs
            .first()
            .and_then(|c| c.cluster_sizes().last().copied())
            .unwrap_or(1);
        let m_long = want.min(top);
        if m_long < want {
            tracing::warn!(
                "drift correlation read at tau = {} s (the largest tau, m = {m_max}), not at \
                 {} s as in memory; raise --max-tau for that",
                m_long as f64 * self.tau0,
                want as f64 * self.tau0
            );
        }
        let n = self.row.len();
        Ok(analysis::correlations_from(
            &self.covs, n, m_long, self.tau0, self.rows,
        )?)
    }
}

/// One block into one channel's engine.
fn push((e, d): (&mut StreamingDeviation, &Vec<f64>)) -> Result<(), AllanError> {
    e.push(d)
}

/// The streaming state of one input: an engine per channel, the correlations.
pub struct Engines {
    engines: Vec<StreamingDeviation>,
    corr: Option<StreamCorr>,
    threads: usize,
    /// Largest cluster size asked for (`--max-tau`, else [`MAX_DEFAULT_M`]).
    max_m: usize,
    /// Largest cluster size of the covariances.
    cov_m: usize,
    compute: Duration,
}

impl Engines {
    /// Engines for the channels of `ch` (its layout; the data are not read).
    /// With `--max-tau` the cluster sizes are fixed (and so is the state's bound);
    /// without, every engine starts at [`MAX_DEFAULT_M`] under an equal share of
    /// [`DEFAULT_BUDGET`] (less the covariances'), which drops the largest taus only when
    /// the run grows past what they fit in.
    pub fn new(ch: &Channels, s: &Settings) -> Result<Engines, String> {
        let channels = ch.names.len().max(1);
        let (max_m, cov_m) = match s.max_tau {
            Some(tau) => {
                let m = max_tau_m(tau, ch.tau0)?;
                (m, m)
            }
            None => (MAX_DEFAULT_M, default_cov_m(ch, s)),
        };
        let share = DEFAULT_BUDGET.saturating_sub(cov_bytes(ch, s, cov_m)) / channels;
        let is_angle = s.data_type == DataType::Angle;
        let cfgs = curves(&s.cfg);
        let per_engine = if channels == 1 { s.threads } else { 1 };
        let engines = (0..ch.names.len())
            .map(|_| {
                let e = StreamingDeviation::new(ch.tau0, is_angle, &cfgs, max_m, per_engine)?;
                Ok(match s.max_tau {
                    Some(_) => e,
                    None => e.with_budget(share, MIN_DEFAULT_M),
                })
            })
            .collect::<Result<Vec<_>, AllanError>>()
            .map_err(|e| e.to_string())?;
        let corr = if s.correlations {
            StreamCorr::new(ch, is_angle, cov_m)?
        } else {
            None
        };
        match s.max_tau {
            Some(_) => tracing::info!(
                "streaming {} channel(s): largest tau {} s (m = {max_m}), state at most {} MiB",
                ch.names.len(),
                max_m as f64 * ch.tau0,
                state_bytes(ch, s, max_m)? >> 20
            ),
            None => tracing::info!(
                "streaming {} channel(s) in {} MiB: taus up to {} s (m = {max_m}) as far as \
                 the run's length fits in that",
                ch.names.len(),
                DEFAULT_BUDGET >> 20,
                max_m as f64 * ch.tau0,
            ),
        }
        Ok(Engines {
            engines,
            corr,
            threads: s.threads.max(1),
            max_m,
            cov_m,
            compute: Duration::ZERO,
        })
    }

    /// Feeds a block of rows (every channel's engine, the channels spread over threads).
    pub fn push(&mut self, ch: &Channels) -> Result<(), String> {
        let t0 = Instant::now();
        let n = self.engines.len();
        let threads = self.threads.min(n);
        let r: Result<(), AllanError> = if threads <= 1 {
            self.engines.iter_mut().zip(&ch.data).try_for_each(push)
        } else {
            let per = n.div_ceil(threads);
            std::thread::scope(|scope| {
                let handles: Vec<_> = self
                    .engines
                    .chunks_mut(per)
                    .zip(ch.data.chunks(per))
                    .map(|(es, ds)| scope.spawn(move || es.iter_mut().zip(ds).try_for_each(push)))
                    .collect();
                handles
                    .into_iter()
                    .try_for_each(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            })
        };
        r.map_err(|e| e.to_string())?;
        if let Some(c) = self.corr.as_mut() {
            c.push(&ch.data)?;
        }
        self.compute += t0.elapsed();
        Ok(())
    }

    /// The results of every channel of `ch` and the correlations (if asked for).
    pub fn finish(
        self,
        ch: &Channels,
        s: &Settings,
    ) -> anyhow::Result<(Vec<ChannelResult>, Option<Correlations>)> {
        let t0 = Instant::now();
        let mut results = Vec::with_capacity(self.engines.len());
        let share = self.compute / self.engines.len().max(1) as u32;
        for (name, e) in ch.names.iter().zip(self.engines) {
            let t = Instant::now();
            let samples = e.values();
            let cut = e.max_m();
            if s.max_tau.is_none() && cut < self.max_m {
                tracing::warn!(
                    "{name}: taus up to {} s only (m = {cut}): the {} MiB of streaming state \
                     hold no more for this run; --max-tau sets the largest tau (and the memory)",
                    cut as f64 * ch.tau0,
                    DEFAULT_BUDGET >> 20
                );
            }
            let cfg = AllanConfig {
                max_m: Some(cut),
                ..s.cfg.clone()
            };
            let mut curves = e
                .finish()
                .with_context(|| format!("channel {name}"))?
                .into_iter();
            let points = curves.next().context("no curve")?;
            let fit_points = curves.next().unwrap_or_else(|| points.clone());
            let r = analysis::analyse_channel(
                name,
                ChannelInput::Streamed {
                    points,
                    fit_points,
                    samples,
                    compute_time: share + t.elapsed(),
                },
                ch.tau0,
                s.data_type,
                &cfg,
                s.threads,
            )
            .with_context(|| format!("channel {name}"))?;
            results.push(r);
        }
        let corr = match self.corr {
            Some(c) => c.finish(self.cov_m)?,
            None => None,
        };
        tracing::debug!("streaming finish {:.3} s", t0.elapsed().as_secs_f64());
        Ok((results, corr))
    }
}
