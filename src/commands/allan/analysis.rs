//! The numbers of `vgyro allan`: per channel the chosen deviation curve, the noise-model
//! fit and the IEEE 952 read-offs (both on OADEV, the statistic the model
//! `sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2` is
//! written for), and, across gyros, Allan correlations for the noise report.
//!
//! Correlations (for `[fusion]` `r_corr`/`q_corr`): per axis, a [`StreamingCovariance`] over
//! the gyros' channels of that axis, read at the shortest tau (`m = 1`, white noise
//! dominates: `rho_n`) and at the longest octave tau that still has at least
//! [`MIN_INDEPENDENT_CLUSTERS`] non-overlapping cluster pairs (`M / (2m) >= 10`; drift
//! dominates: `rho_b`); the per-axis matrices are averaged over the axes.

use std::time::{Duration, Instant};

use vgyro::estimation::allan::{
    compute_threads, edf_for, fit_noise_model_edf, ieee952_readoff, AllanConfig, Data, DevPoint,
    NoiseFit, Readoff, StreamingCovariance,
};

use super::input::Channels;

/// `--data-type`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DataType {
    /// Angular rate samples (rad/s after `--scale`).
    Rate,
    /// Integrated angle samples (rad after `--scale`).
    Angle,
}

/// Drift correlation is read where at least this many independent cluster pairs remain.
pub const MIN_INDEPENDENT_CLUSTERS: usize = 10;

/// Everything computed for one channel.
#[derive(Debug, Clone)]
pub struct ChannelResult {
    pub name: String,
    /// Rate samples (angle points minus one for angle input).
    pub samples: usize,
    /// The requested statistic's curve.
    pub points: Vec<DevPoint>,
    /// OADEV octave curve the fit used (the same as `points` when those are OADEV); the
    /// plot marks the bias-instability read-off on it.
    #[cfg_attr(not(feature = "plots"), allow(dead_code))]
    pub fit_points: Vec<DevPoint>,
    pub fit: Option<NoiseFit>,
    pub readoff: Option<Readoff>,
    /// Why the fit or read-off failed, if it did.
    pub fit_error: Option<String>,
    /// Wall time of the deviation curves (engine only), for `--timing`.
    pub compute_time: Duration,
    /// Wall time of the noise fit and read-off, for `--timing`.
    pub fit_time: Duration,
}

/// Deviation curve, fit and read-off of one channel; the engine runs on up to `threads`
/// threads (same numbers for any count).
pub fn analyse_channel(
    name: &str,
    y: &[f64],
    tau0: f64,
    data_type: DataType,
    cfg: &AllanConfig,
    threads: usize,
) -> Result<ChannelResult, vgyro::estimation::allan::AllanError> {
    let data = match data_type {
        DataType::Rate => Data::Rate(y),
        DataType::Angle => Data::Angle(y),
    };
    let t0 = Instant::now();
    let points = compute_threads(data, tau0, cfg, threads)?;
    let fit_cfg = AllanConfig::oadev_octave();
    let same = cfg.statistic == fit_cfg.statistic
        && cfg.grid == fit_cfg.grid
        && cfg.max_m == fit_cfg.max_m
        && cfg.min_terms == fit_cfg.min_terms;
    let fit_points = if same {
        points.clone()
    } else {
        compute_threads(data, tau0, &fit_cfg, threads)?
    };
    let t1 = Instant::now();
    // The fit's weights take the edf of the noise its model says dominates at each tau,
    // not the per-tau identification's (fit.rs, "Whose edf"); the points keep theirs.
    let n_angle = match data_type {
        DataType::Rate => y.len() + 1,
        DataType::Angle => y.len(),
    };
    let edf_of = |p: &DevPoint, alpha: i32| edf_for(fit_cfg.statistic, alpha, p.m, n_angle).ok();
    let (fit, readoff, fit_error) = match (
        fit_noise_model_edf(&fit_points, edf_of),
        ieee952_readoff(&fit_points),
    ) {
        (Ok(f), Ok(r)) => (Some(f), Some(r), None),
        (f, r) => {
            let why = [f.err(), r.err()]
                .into_iter()
                .flatten()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join("; ");
            (None, None, Some(why))
        }
    };
    let fit_time = t1.elapsed();
    let samples = match data_type {
        DataType::Rate => y.len(),
        DataType::Angle => y.len().saturating_sub(1),
    };
    Ok(ChannelResult {
        name: name.to_string(),
        samples,
        points,
        fit_points,
        fit,
        readoff,
        fit_error,
        compute_time: t1 - t0,
        fit_time,
    })
}

/// Allan correlation matrices between gyros (see the module doc).
#[derive(Debug, Clone)]
pub struct Correlations {
    /// White-noise correlation matrix, row-major n x n.
    pub r_corr: Vec<f64>,
    /// Drift correlation matrix, row-major n x n.
    pub q_corr: Vec<f64>,
    /// tau of `r_corr`, s.
    pub tau_white_s: f64,
    /// tau of `q_corr`, s.
    pub tau_drift_s: f64,
    /// Rows used (the shortest channel's length).
    pub rows: usize,
}

impl Correlations {
    /// Mean of the off-diagonal entries (0 for a single gyro).
    pub fn mean_off_diagonal(m: &[f64], n: usize) -> f64 {
        if n < 2 {
            return 0.0;
        }
        let mut s = 0.0;
        for i in 0..n {
            for j in 0..n {
                if i != j {
                    s += m[i * n + j];
                }
            }
        }
        s / (n * (n - 1)) as f64
    }
}

/// Rate data of a channel as the covariance engine wants it (angle input differenced).
fn rates(y: &[f64], tau0: f64, data_type: DataType) -> Vec<f64> {
    match data_type {
        DataType::Rate => y.to_vec(),
        DataType::Angle => y.windows(2).map(|w| (w[1] - w[0]) / tau0).collect(),
    }
}

/// Correlations between gyros, per axis then averaged. `None` for a single gyro.
pub fn correlations(
    ch: &Channels,
    data_type: DataType,
) -> Result<Option<Correlations>, vgyro::estimation::allan::AllanError> {
    let mut gyros: Vec<usize> = ch.gyro.clone();
    gyros.sort_unstable();
    gyros.dedup();
    let n = gyros.len();
    if n < 2 {
        return Ok(None);
    }
    let mut axes: Vec<&String> = ch.axis.iter().collect();
    axes.sort();
    axes.dedup();
    let rows = ch.data.iter().map(Vec::len).min().unwrap_or(0);
    let rows = match data_type {
        DataType::Rate => rows,
        DataType::Angle => rows.saturating_sub(1),
    };
    let mut m_long = 1usize;
    while 2 * m_long * 2 * MIN_INDEPENDENT_CLUSTERS <= rows {
        m_long *= 2;
    }
    let ms = [1usize, m_long];
    let mut r_sum = vec![0.0; n * n];
    let mut q_sum = vec![0.0; n * n];
    let mut used_axes = 0usize;
    for axis in &axes {
        // Channel of each gyro on this axis (all gyros must have it).
        let idx: Vec<Option<usize>> = gyros
            .iter()
            .map(|g| (0..ch.names.len()).find(|&c| ch.gyro[c] == *g && &ch.axis[c] == *axis))
            .collect();
        let Some(idx) = idx.into_iter().collect::<Option<Vec<usize>>>() else {
            continue;
        };
        let series: Vec<Vec<f64>> = idx
            .iter()
            .map(|&c| {
                rates(
                    &ch.data[c][..rows + usize::from(data_type == DataType::Angle)],
                    ch.tau0,
                    data_type,
                )
            })
            .collect();
        let mut cov = StreamingCovariance::new(n, ch.tau0, &ms)?;
        let mut row = vec![0.0; n];
        for k in 0..rows {
            for (r, s) in row.iter_mut().zip(&series) {
                *r = s[k];
            }
            cov.push(&row)?;
        }
        let last = cov.cluster_sizes().len() - 1;
        for (sum, at) in [(&mut r_sum, 0usize), (&mut q_sum, last)] {
            for i in 0..n {
                for j in 0..n {
                    let rho = if i == j {
                        1.0
                    } else {
                        cov.correlation(at, i, j)?.unwrap_or(0.0)
                    };
                    sum[i * n + j] += rho;
                }
            }
        }
        used_axes += 1;
    }
    if used_axes == 0 {
        return Ok(None);
    }
    let k = used_axes as f64;
    Ok(Some(Correlations {
        r_corr: r_sum.iter().map(|v| v / k).collect(),
        q_corr: q_sum.iter().map(|v| v / k).collect(),
        tau_white_s: ch.tau0,
        tau_drift_s: m_long as f64 * ch.tau0,
        rows,
    }))
}
