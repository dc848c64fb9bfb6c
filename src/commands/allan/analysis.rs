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

/// What a channel's curves come from.
pub enum ChannelInput<'a> {
    /// The whole series, for the batch engine.
    Samples(&'a [f64]),
    /// Curves the streaming engine computed (`samples`: input values; `compute_time`:
    /// its time).
    Streamed {
        points: Vec<DevPoint>,
        fit_points: Vec<DevPoint>,
        samples: usize,
        compute_time: Duration,
    },
}

/// The OADEV octave configuration of the fit, cut where `cfg` is cut (`--max-tau`).
pub fn fit_config(cfg: &AllanConfig) -> AllanConfig {
    AllanConfig {
        max_m: cfg.max_m,
        ..AllanConfig::oadev_octave()
    }
}

/// Whether the requested curve is the fit's curve (then it is computed once).
pub fn same_as_fit(cfg: &AllanConfig) -> bool {
    let fit_cfg = fit_config(cfg);
    cfg.statistic == fit_cfg.statistic
        && cfg.grid == fit_cfg.grid
        && cfg.max_m == fit_cfg.max_m
        && cfg.min_terms == fit_cfg.min_terms
}

/// Deviation curve, fit and read-off of one channel; the batch engine runs on up to
/// `threads` threads (same numbers for any count).
pub fn analyse_channel(
    name: &str,
    input: ChannelInput<'_>,
    tau0: f64,
    data_type: DataType,
    cfg: &AllanConfig,
    threads: usize,
) -> Result<ChannelResult, vgyro::estimation::allan::AllanError> {
    let t0 = Instant::now();
    let (points, fit_points, y_len, streamed_time) = match input {
        ChannelInput::Samples(y) => {
            let data = match data_type {
                DataType::Rate => Data::Rate(y),
                DataType::Angle => Data::Angle(y),
            };
            let points = compute_threads(data, tau0, cfg, threads)?;
            let fit_points = if same_as_fit(cfg) {
                points.clone()
            } else {
                compute_threads(data, tau0, &fit_config(cfg), threads)?
            };
            (points, fit_points, y.len(), None)
        }
        ChannelInput::Streamed {
            points,
            fit_points,
            samples,
            compute_time,
        } => (points, fit_points, samples, Some(compute_time)),
    };
    let t1 = Instant::now();
    // The fit's weights take the edf of the noise its model says dominates at each tau,
    // not the per-tau identification's (fit.rs, "Whose edf"); the points keep theirs.
    let n_angle = match data_type {
        DataType::Rate => y_len + 1,
        DataType::Angle => y_len,
    };
    let fit_statistic = fit_config(cfg).statistic;
    let edf_of = |p: &DevPoint, alpha: i32| edf_for(fit_statistic, alpha, p.m, n_angle).ok();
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
        DataType::Rate => y_len,
        DataType::Angle => y_len.saturating_sub(1),
    };
    Ok(ChannelResult {
        name: name.to_string(),
        samples,
        points,
        fit_points,
        fit,
        readoff,
        fit_error,
        compute_time: streamed_time.unwrap_or(t1 - t0),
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

/// The gyros' channels grouped by axis: per axis (sorted) that every gyro has, the
/// channel of each gyro (sorted by gyro).
pub fn axis_groups(ch: &Channels) -> Vec<Vec<usize>> {
    let mut gyros: Vec<usize> = ch.gyro.clone();
    gyros.sort_unstable();
    gyros.dedup();
    let mut axes: Vec<&String> = ch.axis.iter().collect();
    axes.sort();
    axes.dedup();
    axes.iter()
        .filter_map(|axis| {
            gyros
                .iter()
                .map(|g| (0..ch.names.len()).find(|&c| ch.gyro[c] == *g && &ch.axis[c] == *axis))
                .collect::<Option<Vec<usize>>>()
        })
        .collect()
}

/// Cluster size of the drift correlation over `rows` rate rows: the largest octave m
/// with at least [`MIN_INDEPENDENT_CLUSTERS`] non-overlapping cluster pairs.
pub fn drift_m(rows: usize) -> usize {
    let mut m_long = 1usize;
    while 2 * m_long * 2 * MIN_INDEPENDENT_CLUSTERS <= rows {
        m_long *= 2;
    }
    m_long
}

/// The correlation matrices from one covariance engine per axis (each over the `n`
/// gyros of that axis), read at `m = 1` and at `m_long` (one of their cluster sizes).
pub fn correlations_from(
    covs: &[StreamingCovariance],
    n: usize,
    m_long: usize,
    tau0: f64,
    rows: usize,
) -> Result<Option<Correlations>, vgyro::estimation::allan::AllanError> {
    let mut r_sum = vec![0.0; n * n];
    let mut q_sum = vec![0.0; n * n];
    for cov in covs {
        let sizes = cov.cluster_sizes();
        let (Some(white), Some(drift)) = (
            sizes.iter().position(|&m| m == 1),
            sizes.iter().position(|&m| m == m_long),
        ) else {
            return Err(vgyro::estimation::allan::AllanError::BadGrid(format!(
                "correlations need cluster sizes 1 and {m_long}"
            )));
        };
        for (sum, at) in [(&mut r_sum, white), (&mut q_sum, drift)] {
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
    }
    if covs.is_empty() {
        return Ok(None);
    }
    let k = covs.len() as f64;
    Ok(Some(Correlations {
        r_corr: r_sum.iter().map(|v| v / k).collect(),
        q_corr: q_sum.iter().map(|v| v / k).collect(),
        tau_white_s: tau0,
        tau_drift_s: m_long as f64 * tau0,
        rows,
    }))
}

/// Correlations between gyros, per axis then averaged. `None` for a single gyro.
pub fn correlations(
    ch: &Channels,
    data_type: DataType,
) -> Result<Option<Correlations>, vgyro::estimation::allan::AllanError> {
    let groups = axis_groups(ch);
    let n = groups.first().map_or(0, Vec::len);
    if n < 2 {
        return Ok(None);
    }
    let rows = ch.data.iter().map(Vec::len).min().unwrap_or(0);
    let rows = match data_type {
        DataType::Rate => rows,
        DataType::Angle => rows.saturating_sub(1),
    };
    let m_long = drift_m(rows);
    let ms = [1usize, m_long];
    let mut covs = Vec::with_capacity(groups.len());
    for idx in &groups {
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
        covs.push(cov);
    }
    correlations_from(&covs, n, m_long, ch.tau0, rows)
}
