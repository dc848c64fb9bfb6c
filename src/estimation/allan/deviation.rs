//! Batch deviations over rate or angle data, each O(N) per tau, with confidence bounds.
//!
//! With angle points `x_0..x_{N-1}` (`N = M + 1` for `M` rate samples), `tau = m tau0`:
//! - ADEV (non-overlapping): `AVAR = sum_{k = 0, m, 2m..} (x_{k+2m} - 2x_{k+m} + x_k)^2 / (2 tau^2 n)`,
//!   `n = floor((N-1)/m) - 1` terms.
//! - OADEV: the same over every k, `n = N - 2m` terms.
//! - MDEV: `MVAR = sum_j (sum_{i=j}^{j+m-1} (x_{i+2m} - 2x_{i+m} + x_i))^2 / (2 m^2 tau^2 n)`,
//!   `n = N - 3m + 1`; TDEV = `tau MDEV / sqrt 3` (unit: rate unit x s, i.e. rad).
//! - HDEV (non-overlapping): `HVAR = sum (x_{k+3m} - 3x_{k+2m} + 3x_{k+m} - x_k)^2 / (6 tau^2 n)`,
//!   `n = floor((N-1)/m) - 2`; OHDEV the same over every k, `n = N - 3m`.
//!
//! Confidence bounds use the Greenhall EDF for the noise type (identified or given).
//!
//! Cost: rate data are integrated once to a mean-removed `f64` phase
//! ([`super::integrate::phase_from_rate`], in chunks over the threads; angle data are
//! used in place), then every tau is
//! one pass of [`super::kernels`], and the automatic noise ID reads the same phase
//! ([`super::noise_id`]; at m >= 8 its decimation, gathered during the integration). [`compute_threads`] spreads these independent tasks over threads
//! with identical results. When the rounded phase is ill conditioned (`kappa >`
//! [`KAPPA_MAX`]) the compensated `hi + lo` angle is used instead (slower, exact).

use std::borrow::Cow;

use super::confidence::{confidence_bounds, edf_greenhall, ONE_SIGMA};
use super::integrate::{integrate_rate, phase_from_rate, Angle, DECIMATION};
use super::kernels::{angle_sum, modified_sum, overlapping_sums, strided_sum, BLOCK};
use super::noise_id::{autocorr_noise_id, noise_id_at, noise_id_decimated, NoiseId};
use super::parallel::run_tasks;
use super::taus::TauGrid;
use super::AllanError;

/// Largest condition number of the rounded `f64` phase: the per-term relative error of a
/// squared difference is at most about `4 kappa`, so this keeps it below 1e-9.
pub const KAPPA_MAX: f64 = 2.5e-10;

/// Term indices per task of the blocked overlapping sums.
pub(crate) const CHUNK: usize = 8 * BLOCK;

/// Input data: rate ("frequency") samples or angle ("phase") points, both at period tau0.
#[derive(Debug, Clone, Copy)]
pub enum Data<'a> {
    /// Rate samples y_1..y_M (e.g. rad/s), integrated with a leading zero.
    Rate(&'a [f64]),
    /// Angle points x_0..x_{N-1} (e.g. rad).
    Angle(&'a [f64]),
}

/// Which statistic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Statistic {
    /// Non-overlapping Allan deviation.
    Adev,
    /// Overlapping Allan deviation.
    Oadev,
    /// Modified Allan deviation.
    Mdev,
    /// Time deviation, tau MDEV / sqrt 3.
    Tdev,
    /// Non-overlapping Hadamard deviation.
    Hdev,
    /// Overlapping Hadamard deviation.
    Ohdev,
}

impl Statistic {
    /// Number of angle points one term spans minus one, in units of m (2 or 3).
    pub fn span(self) -> usize {
        match self {
            Statistic::Adev | Statistic::Oadev => 2,
            _ => 3,
        }
    }

    /// Difference order d for the EDF (2 Allan family, 3 Hadamard).
    fn d(self) -> u32 {
        match self {
            Statistic::Hdev | Statistic::Ohdev => 3,
            _ => 2,
        }
    }

    /// Number of terms at cluster size m over n angle points (0 if none).
    pub fn n_terms(self, n: usize, m: usize) -> usize {
        if m == 0 || n == 0 {
            return 0;
        }
        let intervals = (n - 1) / m;
        match self {
            Statistic::Adev => intervals.saturating_sub(1),
            Statistic::Hdev => intervals.saturating_sub(2),
            Statistic::Oadev => n.saturating_sub(2 * m),
            Statistic::Ohdev => n.saturating_sub(3 * m),
            Statistic::Mdev | Statistic::Tdev => (n + 1).saturating_sub(3 * m),
        }
    }
}

/// Noise-type choice for the confidence intervals.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum NoiseChoice {
    /// Lag-1 autocorrelation ID per tau; where the series is too short (< 30 points)
    /// the previous tau's alpha is carried forward (0 if none yet).
    Auto,
    /// One alpha for every tau.
    Fixed(i32),
    /// Alpha per cluster size `(m, alpha)`; m not listed fall back to `Auto`.
    PerM(Vec<(usize, i32)>),
}

/// Settings of a batch run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AllanConfig {
    /// Statistic to compute.
    pub statistic: Statistic,
    /// Tau grid.
    pub grid: TauGrid,
    /// Largest cluster size; `None` = the largest with at least one term.
    pub max_m: Option<usize>,
    /// Points with fewer terms are dropped (1 keeps all).
    pub min_terms: usize,
    /// Noise type for the confidence bounds.
    pub noise: NoiseChoice,
    /// Confidence level of the bounds, e.g. 0.683 (Stable32) or [`ONE_SIGMA`].
    pub confidence: f64,
}

impl AllanConfig {
    /// OADEV on an octave grid, automatic noise ID, one-sigma bounds.
    pub fn oadev_octave() -> AllanConfig {
        AllanConfig {
            statistic: Statistic::Oadev,
            grid: TauGrid::Octave,
            max_m: None,
            min_terms: 1,
            noise: NoiseChoice::Auto,
            confidence: ONE_SIGMA,
        }
    }
}

/// One point of a deviation curve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DevPoint {
    /// tau = m tau0, s.
    pub tau_s: f64,
    /// Cluster size (averaging factor).
    pub m: usize,
    /// The deviation, in the rate unit (TDEV: rate unit x s).
    pub deviation: f64,
    /// Number of terms in the sum.
    pub n_terms: usize,
    /// Noise exponent used for the bounds.
    pub alpha: i32,
    /// Equivalent degrees of freedom.
    pub edf: f64,
    /// Lower confidence bound on the deviation.
    pub ci_low: f64,
    /// Upper confidence bound on the deviation.
    pub ci_high: f64,
}

/// Phase prepared once for many taus.
enum Phase<'a> {
    /// Plain `f64` angle: angle data as given, or mean-removed integrated rate.
    Plain(Cow<'a, [f64]>),
    /// Compensated angle, for rate data whose rounded phase is ill conditioned.
    Compensated(Vec<Angle>),
}

/// Data prepared once for many taus: the phase plus the raw series for noise ID.
struct Prepared<'a> {
    phase: Phase<'a>,
    /// Every [`DECIMATION`]-th point of a plain phase made from rate data.
    dec: Option<Vec<f64>>,
    raw: &'a [f64],
    is_angle: bool,
}

impl Prepared<'_> {
    /// Number of angle points.
    fn len(&self) -> usize {
        match &self.phase {
            Phase::Plain(x) => x.len(),
            Phase::Compensated(x) => x.len(),
        }
    }
}

/// The first non-finite sample, as the error.
fn check_finite(raw: &[f64]) -> Result<(), AllanError> {
    match raw.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(AllanError::NonFinite { index, value }),
        None => Ok(()),
    }
}

/// The phase of `data`; rate data are integrated on up to `threads` threads (the phase
/// does not depend on the count), and their finiteness is checked by the same pass.
fn prepare<'a>(data: Data<'a>, tau0: f64, threads: usize) -> Result<Prepared<'a>, AllanError> {
    if !(tau0.is_finite() && tau0 > 0.0) {
        return Err(AllanError::BadTau0(tau0));
    }
    let (raw, is_angle) = match data {
        Data::Rate(r) => (r, false),
        Data::Angle(a) => (a, true),
    };
    let (phase, dec) = if is_angle {
        check_finite(raw)?;
        (Phase::Plain(Cow::Borrowed(raw)), None)
    } else {
        match phase_from_rate(raw, tau0, threads) {
            Some(p) if p.kappa <= KAPPA_MAX => (Phase::Plain(Cow::Owned(p.x)), Some(p.dec)),
            rejected => {
                // Ill conditioned, or a sum that is not finite: a non-finite sample
                // (the error) or overflow (left to the compensated path).
                drop(rejected);
                check_finite(raw)?;
                (Phase::Compensated(integrate_rate(raw, tau0)), None)
            }
        }
    };
    Ok(Prepared {
        phase,
        dec,
        raw,
        is_angle,
    })
}

/// The variance from the sum of squared differences over `terms` terms at cluster size m.
fn normalise(stat: Statistic, sum: f64, m: usize, tau0: f64, terms: usize) -> f64 {
    let tau = m as f64 * tau0;
    let n = terms as f64;
    match stat {
        Statistic::Adev | Statistic::Oadev => sum / (2.0 * tau * tau * n),
        Statistic::Hdev | Statistic::Ohdev => sum / (6.0 * tau * tau * n),
        Statistic::Mdev | Statistic::Tdev => {
            let mf = m as f64;
            let mvar = sum / (2.0 * mf * mf * tau * tau * n);
            if stat == Statistic::Tdev {
                tau * tau * mvar / 3.0
            } else {
                mvar
            }
        }
    }
}

/// Sum of squared differences of `stat` at cluster size `m` over its `terms` terms.
fn sum_at(stat: Statistic, phase: &Phase<'_>, m: usize, terms: usize) -> f64 {
    let span = stat.span();
    let modified = matches!(stat, Statistic::Mdev | Statistic::Tdev);
    let overlapping = matches!(stat, Statistic::Oadev | Statistic::Ohdev);
    match phase {
        Phase::Plain(x) if modified => modified_sum(x, m, terms),
        Phase::Plain(x) if overlapping => overlapping_sums(x, &[m], span, 0..terms)[0],
        Phase::Plain(x) => strided_sum(x, m, span, terms),
        Phase::Compensated(x) => {
            let stride = if overlapping || modified { 1 } else { m };
            angle_sum(x, m, span, stride, modified, terms)
        }
    }
}

/// The variance (not deviation) and term count at cluster size `m`; `None` if no term.
fn variance_at(stat: Statistic, p: &Prepared<'_>, m: usize, tau0: f64) -> Option<(f64, usize)> {
    let terms = stat.n_terms(p.len(), m);
    if terms == 0 {
        return None;
    }
    let sum = sum_at(stat, &p.phase, m, terms);
    Some((normalise(stat, sum, m, tau0, terms), terms))
}

/// Deviation and term count of one statistic at one cluster size (no bounds).
pub fn deviation_at(
    stat: Statistic,
    data: Data<'_>,
    tau0: f64,
    m: usize,
) -> Result<Option<(f64, usize)>, AllanError> {
    let p = prepare(data, tau0, 1)?;
    Ok(variance_at(stat, &p, m, tau0).map(|(v, n)| (v.sqrt(), n)))
}

/// Greenhall EDF of `stat` at cluster size `m` over `n_angle` angle points.
pub fn edf_for(stat: Statistic, alpha: i32, m: usize, n_angle: usize) -> Result<f64, AllanError> {
    let (overlapping, modified) = match stat {
        Statistic::Adev | Statistic::Hdev => (false, false),
        Statistic::Oadev | Statistic::Ohdev => (true, false),
        Statistic::Mdev | Statistic::Tdev => (true, true),
    };
    edf_greenhall(alpha, stat.d(), m, n_angle, overlapping, modified)
}

/// Compute a deviation curve with confidence bounds (on the caller's thread).
pub fn compute(data: Data<'_>, tau0: f64, cfg: &AllanConfig) -> Result<Vec<DevPoint>, AllanError> {
    compute_threads(data, tau0, cfg, 1)
}

/// One unit of work of [`compute_threads`].
enum Task {
    /// Blocked overlapping sums of every cluster size over a range of term indices.
    Sums(std::ops::Range<usize>),
    /// The sum at the `i`-th cluster size.
    One(usize),
    /// Noise identification at the `i`-th cluster size.
    Id(usize),
}

/// Result of one [`Task`].
enum Done {
    Sums(Vec<f64>),
    One(f64),
    Id(Result<Option<NoiseId>, AllanError>),
}

/// [`compute`] with the per-tau sums and noise identifications spread over up to
/// `threads` threads (see [`super::parallel`]); the result is identical for any count.
pub fn compute_threads(
    data: Data<'_>,
    tau0: f64,
    cfg: &AllanConfig,
    threads: usize,
) -> Result<Vec<DevPoint>, AllanError> {
    let p = prepare(data, tau0, threads)?;
    let n = p.len();
    let stat = cfg.statistic;
    if n < stat.span() + 1 {
        return Err(AllanError::TooFewSamples {
            got: p.raw.len(),
            need: stat.span() + 1,
        });
    }
    let ms = run_cluster_sizes(cfg, tau0, n)?;
    let given = given_alphas(cfg, &ms);
    let dmax = id_dmax(stat);

    // Tasks, the costliest first: noise ID at small m (a few passes over N / m points),
    // then the deviation sums, then the remaining (short) noise IDs.
    let blocked =
        matches!(p.phase, Phase::Plain(_)) && matches!(stat, Statistic::Oadev | Statistic::Ohdev);
    let ids: Vec<usize> = (0..ms.len()).filter(|&i| given[i].is_none()).collect();
    let (early, late): (Vec<usize>, Vec<usize>) = ids.into_iter().partition(|&i| ms[i] < 16);
    let mut tasks: Vec<Task> = early.into_iter().map(Task::Id).collect();
    if blocked {
        let total = ms.first().map_or(0, |&m| stat.n_terms(n, m));
        tasks.extend(
            (0..total)
                .step_by(CHUNK)
                .map(|a| Task::Sums(a..(a + CHUNK).min(total))),
        );
    } else {
        tasks.extend((0..ms.len()).map(Task::One));
    }
    tasks.extend(late.into_iter().map(Task::Id));
    let done = run_tasks(&tasks, threads, |t| match t {
        Task::Sums(range) => match &p.phase {
            Phase::Plain(x) => Done::Sums(overlapping_sums(x, &ms, stat.span(), range.clone())),
            Phase::Compensated(_) => Done::Sums(Vec::new()),
        },
        Task::One(i) => Done::One(sum_at(stat, &p.phase, ms[*i], stat.n_terms(n, ms[*i]))),
        Task::Id(i) => Done::Id(match &p.phase {
            Phase::Plain(x) => Ok(match &p.dec {
                Some(dec) if ms[*i].is_multiple_of(DECIMATION) => {
                    noise_id_decimated(x.len(), dec, ms[*i], p.is_angle, dmax)
                }
                _ => noise_id_at(x, ms[*i], p.is_angle, dmax),
            }),
            Phase::Compensated(_) => autocorr_noise_id(p.raw, ms[*i], p.is_angle, dmax),
        }),
    });
    let mut sums = vec![0.0; ms.len()];
    let mut ids: Vec<Option<NoiseId>> = vec![None; ms.len()];
    for (t, d) in tasks.iter().zip(done) {
        match (t, d) {
            (Task::Sums(_), Done::Sums(part)) => {
                for (s, v) in sums.iter_mut().zip(part) {
                    *s += v;
                }
            }
            (Task::One(i), Done::One(v)) => sums[*i] = v,
            (Task::Id(i), Done::Id(r)) => ids[*i] = r?,
            _ => {}
        }
    }

    assemble(
        stat,
        &ms,
        &sums,
        &ids,
        &given,
        n,
        tau0,
        cfg.confidence,
        threads,
    )
}

/// Cluster sizes of a run of `cfg` over `n` angle points: the grid cut at the configured
/// and at the natural largest m, without the points that have fewer than `min_terms` terms.
pub(crate) fn run_cluster_sizes(
    cfg: &AllanConfig,
    tau0: f64,
    n: usize,
) -> Result<Vec<usize>, AllanError> {
    let stat = cfg.statistic;
    let natural_max = (n - 1) / stat.span();
    let max_m = cfg.max_m.map_or(natural_max, |v| v.min(natural_max));
    let min_terms = cfg.min_terms.max(1);
    Ok(cfg
        .grid
        .cluster_sizes(tau0, max_m)?
        .into_iter()
        .filter(|&m| stat.n_terms(n, m) >= min_terms)
        .collect())
}

/// The noise exponent `cfg` gives at each cluster size (`None`: identify it).
pub(crate) fn given_alphas(cfg: &AllanConfig, ms: &[usize]) -> Vec<Option<i32>> {
    ms.iter()
        .map(|&m| match &cfg.noise {
            NoiseChoice::Fixed(a) => Some(*a),
            NoiseChoice::PerM(list) => list.iter().find(|(mm, _)| *mm == m).map(|&(_, a)| a),
            NoiseChoice::Auto => None,
        })
        .collect()
}

/// Largest number of differences of the noise identification for `stat`.
pub(crate) fn id_dmax(stat: Statistic) -> u32 {
    if stat.d() == 3 {
        3
    } else {
        2
    }
}

/// The curve from the sums of squared differences at cluster sizes `ms` over `n` angle
/// points, with the identified (`ids`) or given alphas and their confidence bounds: the
/// one definition of alpha, EDF and bounds for the batch and the streaming engine.
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(
    stat: Statistic,
    ms: &[usize],
    sums: &[f64],
    ids: &[Option<NoiseId>],
    given: &[Option<i32>],
    n: usize,
    tau0: f64,
    confidence: f64,
    threads: usize,
) -> Result<Vec<DevPoint>, AllanError> {
    let alpha_lo = if stat.d() == 3 { -4 } else { -2 };
    // Alphas in tau order (an unidentified tau carries the previous one forward), then
    // the bounds of every tau as independent tasks (the chi-square quantiles at large
    // EDF are the costly part).
    let mut last_alpha: Option<i32> = None;
    let mut points = Vec::with_capacity(ms.len());
    for (i, &m) in ms.iter().enumerate() {
        let terms = stat.n_terms(n, m);
        let var = normalise(stat, sums[i], m, tau0, terms);
        let alpha = match given[i] {
            Some(a) => a,
            None => match ids[i] {
                Some(id) => id.alpha,
                None => last_alpha.unwrap_or(0),
            },
        }
        .clamp(alpha_lo, 2);
        last_alpha = Some(alpha);
        points.push(DevPoint {
            tau_s: m as f64 * tau0,
            m,
            deviation: var.sqrt(),
            n_terms: terms,
            alpha,
            edf: 0.0,
            ci_low: 0.0,
            ci_high: 0.0,
        });
    }
    let bounds = run_tasks(&points, threads, |pt| -> Result<_, AllanError> {
        let edf = edf_for(stat, pt.alpha, pt.m, n)?;
        let (lo, hi) = confidence_bounds(pt.deviation, edf, confidence)?;
        Ok((edf, lo, hi))
    });
    for (pt, b) in points.iter_mut().zip(bounds) {
        (pt.edf, pt.ci_low, pt.ci_high) = b?;
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn term_counts() {
        // M = 10 rate samples -> N = 11 angle points.
        assert_eq!(Statistic::Oadev.n_terms(11, 2), 7); // M + 1 - 2m
        assert_eq!(Statistic::Adev.n_terms(11, 2), 4);
        assert_eq!(Statistic::Mdev.n_terms(11, 2), 6);
        assert_eq!(Statistic::Hdev.n_terms(11, 2), 3);
        assert_eq!(Statistic::Ohdev.n_terms(11, 2), 5);
        assert_eq!(Statistic::Oadev.n_terms(11, 6), 0);
    }
}
