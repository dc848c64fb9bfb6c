//! From the three per-axis [`SegmentedCovariance`] accumulators to a [`NoiseEstimate`]:
//! per gyro and axis ARW `N`, bias instability `B`, RRW `K` (SI), the same pooled over the
//! three axes (what the filter's [`ArrayNoise`](crate::estimation::fusion::ArrayNoise) holds: one N_i,
//! K_i per gyro), and the cross-gyro correlations.
//!
//! Usable cluster sizes: those with more than `2m` pooled terms (Stable32's `m <= M/4` for
//! one run).
//!
//! Measured or bound (issue 18). The five-term fit alone over-claims: overlapping Allan
//! points are strongly correlated, so its covariance is optimistic (a Monte Carlo over 50
//! seeds covered the truth with its 68 % intervals in 13-53 % of the runs), and a long-tau
//! rise of flicker or of a few noisy points becomes a "measured" RRW. So each of N, B, K
//! (what the filter model can use) goes through this rule, per curve:
//!
//! 1. Start from the terms the fit gives a positive coefficient; refit only those by
//!    weighted least squares (model weights `Var(AVAR) = 2 AVAR^2 / edf`); a term that
//!    comes out negative leaves the model, and the refit repeats. Every term left is in
//!    the model whether it is resolved or not: an unresolved term is a nuisance whose
//!    fitted share is still subtracted from the others' read-offs (dropping it would
//!    hand its share to its neighbours: a flicker floor half the ARW/RRW crossover's AVAR
//!    read as 1 sigma more RRW, a cross flicker as a lower rho_n).
//! 2. Read-off (IEEE Std 952-1997 Annex C; El-Sheimy, Hou and Niu, IEEE Trans. Instrum.
//!    Meas. 57(1), 2008): among the Allan points where the term has at least half of the
//!    model AVAR (its contribution exceeds all the others') and at least 9 independent
//!    clusters (relative ADEV error `1 / sqrt(2 (M - 1))` <= 25 %), take the one where
//!    the coefficient `(AVAR - others) / basis` has the smallest relative standard error.
//!    That error is propagated to first order (GUM, JCGM 100:2008 5.1) through the
//!    refit: its coefficients are linear in the Allan points (`c = G y` at the refit's
//!    weights), so the read-off `(AVAR_p - sum_o basis_o c_o) / basis` is `h . y`, of
//!    variance `sum_k h_k^2 var_k` with `var_k = AVAR_model^2 2 / edf` (edf: NIST SP 1065
//!    for the dominant term's alpha, summed over runs and pooled axes; the points taken
//!    as independent). This holds the subtracted terms' errors and their correlation with
//!    the point itself, which the refit used too. (Until stop 28 each subtracted term's
//!    standard error at its own best point was added in quadrature instead: the error of
//!    the 40 min ARW of the flicker-dominated gyro correlated +0.12 to +0.27 with that of
//!    the flicker subtracted from it, and its sigma came out 2-6 % small.) A term
//!    outside the model (its coefficient came out negative) is subtracted as zero and
//!    adds `(bound basis)^2 / 3` at the point read, a value anywhere between zero and its
//!    bound (step 4), not propagated through the refit. That is wide when the term lies
//!    far below the others (the 40 min BI of the flicker-dominated gyro covers 0.76, its
//!    RRW bounded only by the flicker floor); propagating it through the refit too
//!    (`h . basis_o`, the first-order rule for a term present at that level) made it 0.78.
//!    Two narrower limits were worse: the unconstrained three-term fit's `max(c, 0) + 3
//!    sigma` (when below the bound) brought that BI to 0.71, and let single retunes of
//!    the RRW-dominated gyro reach 1.15 x the start-up filter's drift (40 min); the fit's
//!    standard error alone let flicker be "measured" in 10 and 40 min of the
//!    RRW-dominated gyro (54 and 5 of 600 runs, the latter 2.9 sigmas
//!    high). Subtracting the RRW it cannot be told from with its error is what keeps
//!    flicker from being "measured" in 10 min of an RRW-dominated gyro.
//! 3. The term is *measured* when that coefficient exceeds twice its standard error. Its
//!    interval is then the one conditional on that selection ([`super::selective`]: the
//!    truncated-normal model of post-selection inference with the Feldman-Cousins
//!    ordering): near the threshold only the runs that came out high pass, and `c +- s`
//!    would cover the truth too rarely among them (Monte Carlo: the 10 min RRW of an
//!    RRW-dominated gyro measured in 3 and 10 of 300 runs on two seed sets, none covered). The coefficient's interval
//!    `[lo, hi]` is reported by its square roots as `value +- sigma`; one that starts at
//!    zero (the term may be absent) as `0 +- sqrt(hi)`, which the retune does not act on.
//! 4. Otherwise it is an *upper bound*: the smallest, over the points, of the 95 % upper
//!    confidence limit of the AVAR divided by the term's basis (no other term is
//!    subtracted, so a misfit cannot push the bound below the data).
//!
//! Correlations follow their terms: the pair's design has the flicker column whenever
//! both gyros' models hold flicker (resolved or not, as in step 1); rho_n (rho_b) is
//! reported only when N (K) is measured for both gyros (an interval from zero counts:
//! the correlation's own sigma then decides whether a retune moves it), otherwise 0 with an infinite
//! sigma. rho_n is read off at one Allan point, as the auto terms are: at the point where
//! white noise dominates both auto curves most clearly (tau = 1 s in practice), the
//! correlation of the three white parts `AVAR - others` (auto: the models' flicker and
//! RRW; cross: the pair fit's). rho_b is the pair fit's `b_ij / sqrt(b_ii b_jj)`. Each sigma
//! is the larger of the pair fit's and Fisher's at the best point: Fisher's z of a
//! Wishart with `edf` degrees of freedom has variance `1 / (edf - 2)`, so `(1 - rho^2) /
//! (s sqrt(edf - 2))` with `s` the term's share, and the subtracted terms' errors
//! added in quadrature (cross: the pair fit's standard deviations; auto: each term's
//! standard error at its own best point, outside the model its bound over `sqrt(3)`,
//! `rho / 2` of each relative error). The single point replaced the fit
//! ratio for rho_n because the fit's error at 2 h and more was 20 % above its sigma
//! (coverage 0.55-0.59), the point's is not. rho_b's fit sigma is propagated through the
//! three matched fits with the covariance of the Allan points across tau and between
//! the curves ([`EstimatorCovariance`]: Isserlis' theorem for white, random-walk and
//! flicker noise, the last as a bank of Gauss-Markov processes). Neighbouring
//! overlapping points share most of their data, and with them taken as independent the
//! fit sigma was a third of the spread at 8 h and Fisher's bound (rms z 1.22, coverage
//! 0.58); with the correlation it is the larger one from 40 min on (8 h: rms z 1.07,
//! coverage 0.63; without flicker in the covariance 1.13 and 0.62). Fisher's stays as a
//! floor. The retune ([`super::retune`]) moves
//! a scale parameter to a measured value, lowers it to a bound that is below it, never
//! raises it to a bound, and moves a correlation only when its sigma is small enough.
//! How well this is calibrated, and where it is not yet: `tests/integration/online_retune.rs`,
//! `mc_identification_coverage`. Auto-curves are fitted with [`fit_noise_model_edf`]: twice, first with white-FM edf
//! everywhere, then with the edf of the term that the first fit says dominates at each tau
//! (alpha 0 ARW, -1 BI, -2 RRW). Pooling over axes averages the three AVARs and adds their
//! edf (axes are independent in the model).
//!
//! Correlations. The Allan covariance of gyros i, j has the same shape as the variance,
//!
//! ```text
//! AVAR_ij(tau) = a_ij / tau + (2 ln2 / pi) g_ij + b_ij tau / 3,
//! a_ij = rho_n N_i N_j,  b_ij = rho_b K_i K_j
//! ```
//!
//! (the flicker column when both gyros' models hold flicker). It is fitted
//! by weighted least squares with `Var(AVAR_ij) = (AVAR_ii AVAR_jj + AVAR_ij^2) / edf`
//! (Wishart, model values), the same design and weights applied to the two auto curves,
//! and `rho_b = b_ij / sqrt(b_ii b_jj)`. A pair whose K is not measured gets `rho_b = 0`,
//! sigma infinite. At 1 Hz the white
//! part of the 1 s means has the same correlation as the raw samples (averaging is linear),
//! so rho_n is identifiable from 1 Hz data; the raw Allan correlation at the shortest and
//! longest usable tau are reported too, per axis.

use super::segments::SegmentedCovariance;
use super::selective;
use crate::estimation::allan::{
    confidence_bounds, dominant_alpha, fit_noise_model_edf, model_terms, DevPoint, Estimate,
    EstimatorCovariance, Intensity, NoiseFit,
};

const TWO_LN2_OVER_PI: f64 = 2.0 * std::f64::consts::LN_2 / std::f64::consts::PI;

/// ARW, bias instability and RRW of one channel, SI (rad/sqrt(s), rad/s, rad/s/sqrt(s)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TermEstimates {
    pub arw: Estimate,
    pub bias_instability: Estimate,
    pub rrw: Estimate,
}

/// One gyro's noise, per sensor axis and pooled over the axes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GyroNoise {
    /// Sensor axes x, y, z.
    pub axes: [TermEstimates; 3],
    /// Pooled over the three axes (the retune's input).
    pub pooled: TermEstimates,
    /// The pooled five-term fit (coefficients and covariance).
    pub fit: NoiseFit,
    /// The largest pooled RRW the data allow, SI: the top of the selection-adjusted
    /// 99.73 % interval when the RRW is measured, else its bound (the retune's drift
    /// check takes a K whose 68 % interval starts at zero at this).
    pub rrw_limit: f64,
}

/// The current online noise estimate of one board (telemetry and logs).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NoiseEstimate {
    /// Stationary seconds accepted.
    pub stationary_s: usize,
    /// Contiguous stationary runs they came in.
    pub runs: usize,
    /// Per gyro.
    pub gyros: Vec<GyroNoise>,
    /// Shortest usable tau, s, and the raw Allan correlation there, per axis (n x n).
    pub tau_short_s: f64,
    pub corr_short: [Vec<f64>; 3],
    /// Longest usable tau, s, and the raw Allan correlation there, per axis (n x n).
    pub tau_long_s: f64,
    pub corr_long: [Vec<f64>; 3],
    /// Model-fitted white-noise correlation (pooled over axes), n x n row-major, and sigma.
    pub rho_n: Vec<f64>,
    pub rho_n_sigma: Vec<f64>,
    /// Model-fitted drift correlation (pooled over axes), n x n row-major, and sigma.
    pub rho_b: Vec<f64>,
    pub rho_b_sigma: Vec<f64>,
}

/// One usable tau of one (possibly pooled) auto or cross curve.
#[derive(Clone, Copy)]
struct Point {
    tau: f64,
    m: usize,
    avar: f64,
    /// edf for alpha 0, -1, -2.
    edf: [f64; 3],
    /// Non-overlapping clusters of length tau in the time span, summed over runs.
    clusters: f64,
}

fn usable(acc: &SegmentedCovariance) -> Vec<usize> {
    acc.cluster_sizes()
        .iter()
        .enumerate()
        .filter(|&(idx, &m)| acc.terms(idx) > 2 * m)
        .map(|(idx, _)| idx)
        .collect()
}

fn curve(accs: &[&SegmentedCovariance], idxs: &[usize], i: usize, j: usize) -> Vec<Point> {
    let tau0 = 1.0;
    idxs.iter()
        .filter_map(|&idx| {
            let m = accs[0].cluster_sizes()[idx];
            let mut avar = 0.0;
            let mut edf = [0.0; 3];
            // Clusters of the time span (one axis: pooling the axes adds edf, not time; a
            // real drift, e.g. thermal, is common to the axes). terms = samples - 2m + 1
            // per run, so samples / m is about terms / m + 2 per run.
            let a0 = accs[0];
            let clusters = a0.terms(idx) as f64 / m as f64 + 2.0 * a0.runs().max(1) as f64;
            for a in accs {
                avar += a.avar(idx, i, j)?;
                for (e, alpha) in edf.iter_mut().zip([0, -1, -2]) {
                    *e += a.edf(idx, alpha);
                }
            }
            Some(Point {
                tau: m as f64 * tau0,
                m,
                avar: avar / accs.len() as f64,
                edf,
                clusters,
            })
        })
        .collect()
}

/// Index into a point's edf triple (alpha 0, -1, -2) of the term dominating at `tau`
/// under coefficients `c`; a quantization-dominated tau (none at 1 Hz) takes white FM's.
fn dominant(c: &[f64; 5], tau: f64) -> usize {
    edf_index(dominant_alpha(c, tau))
}

fn edf_index(alpha: i32) -> usize {
    match alpha {
        -1 => 1,
        -2 => 2,
        _ => 0,
    }
}

fn dev_points(pts: &[Point], alpha_of: impl Fn(&Point) -> usize, level: f64) -> Vec<DevPoint> {
    pts.iter()
        .filter(|p| p.avar > 0.0 && p.avar.is_finite())
        .filter_map(|p| {
            let a = alpha_of(p);
            let edf = p.edf[a];
            let dev = p.avar.sqrt();
            let (ci_low, ci_high) = confidence_bounds(dev, edf, level).ok()?;
            Some(DevPoint {
                tau_s: p.tau,
                m: p.m,
                deviation: dev,
                n_terms: 0,
                alpha: [0, -1, -2][a],
                edf,
                ci_low,
                ci_high,
            })
        })
        .collect()
}

/// Two-pass fit of an auto curve (see the module doc), with the edf of the term the model
/// says dominates ([`fit_noise_model_edf`]).
fn fit_auto(pts: &[Point], level: f64) -> Option<NoiseFit> {
    fit_noise_model_edf(&dev_points(pts, |_| 0, level), |dp, alpha| {
        pts.iter()
            .find(|p| p.m == dp.m)
            .map(|p| p.edf[edf_index(alpha)])
    })
    .ok()
}

fn terms_of(fit: &NoiseFit) -> TermEstimates {
    TermEstimates {
        arw: fit.params.n,
        bias_instability: fit.params.b,
        rrw: fit.params.k,
    }
}

/// The filter-model terms N, B, K: their index in the five-term coefficients and the
/// index of their alpha in a point's edf triple.
const TERMS: [(usize, usize); 3] = [(1, 0), (2, 1), (3, 2)];

/// Smallest share of the model AVAR a term must have at the point that measures it.
const MIN_SHARE: f64 = 0.5;
/// Largest relative standard error of a measured coefficient (c > 2 sigma_c: the
/// threshold of [`selective`]).
const MAX_REL_SIGMA: f64 = 1.0 / selective::T;
/// Fewest independent clusters at the point that measures a term: with M clusters the
/// Allan deviation's relative error is about `1 / sqrt(2 (M - 1))` (IEEE Std 952-1997
/// Annex C), 25 % at M = 9.
const MIN_CLUSTERS: f64 = 9.0;
/// Confidence of the Allan-point intervals behind an upper bound.
const BOUND_LEVEL: f64 = 0.95;

/// Value of term `t` (0 N, 1 B, 2 K) in the model AVAR at `tau` for coefficients `c`.
fn term_avar(c: &[f64; 5], t: usize, tau: f64) -> f64 {
    model_terms(c, tau)[TERMS[t].0]
}

/// The basis of term `t` (0 N, 1 B, 2 K) at `tau`: its AVAR per unit coefficient.
fn term_basis(t: usize, tau: f64) -> f64 {
    [1.0 / tau, TWO_LN2_OVER_PI, tau / 3.0][t]
}

/// How a read-off's error propagates (module doc, step 2): the refit's coefficients are
/// linear in the Allan points, `c = G y` (weighted least squares at the refit model's
/// weights), so a read-off `(y_p - sum_o basis_o(tau_p) c_o) / b` is `h . y` and its
/// variance `sum_k h_k^2 var_k`, with `var_k = AVAR_model^2 2 / edf` the point's own;
/// a term outside the model, `out_sd[o]` (a standard deviation of coefficient `o` about
/// 0), adds `(out_sd[o] basis_o(tau_p))^2`, at the point read only.
struct Propagation {
    /// The model's terms (0 N, 1 B, 2 K), one row of `gain` each.
    cols: Vec<usize>,
    /// `cols x points`.
    gain: nalgebra::DMatrix<f64>,
    var: Vec<f64>,
    out_sd: [f64; 3],
}

impl Propagation {
    fn new(pts: &[Point], c: &[f64; 5], set: u8, out_sd: [f64; 3]) -> Option<Self> {
        let cols: Vec<usize> = (0..3).filter(|t| set & (1 << t) != 0).collect();
        let var: Vec<f64> = pts.iter().map(|p| point_var(p, c)).collect();
        let x = nalgebra::DMatrix::from_fn(pts.len(), cols.len(), |k, j| {
            term_basis(cols[j], pts[k].tau)
        });
        let (gain, _) = wls_gain(&x, &var)?;
        Some(Self {
            cols,
            gain,
            var,
            out_sd,
        })
    }

    /// Variance of the read-off of term `t` at point `p` (in AVAR units, before the
    /// division by the basis).
    fn read_off_var(&self, pts: &[Point], t: usize, p: usize) -> f64 {
        let tau = pts[p].tau;
        let h: Vec<f64> = (0..pts.len())
            .map(|k| {
                let through_fit: f64 = self
                    .cols
                    .iter()
                    .enumerate()
                    .filter(|&(_, &o)| o != t)
                    .map(|(j, &o)| term_basis(o, tau) * self.gain[(j, k)])
                    .sum();
                f64::from(u8::from(k == p)) - through_fit
            })
            .collect();
        let inside: f64 = h.iter().zip(&self.var).map(|(h, v)| h * h * v).sum();
        // A term outside the model enters at the point read only (module doc, step 2).
        let outside: f64 = (0..3)
            .filter(|&o| o != t && !self.cols.contains(&o))
            .map(|o| (self.out_sd[o] * term_basis(o, tau)).powi(2))
            .sum();
        inside + outside
    }
}

/// The own variance of a point's AVAR under the model `c`, `AVAR_model^2 2 / edf` (edf of
/// the dominant term; the model floored at a tenth of the data, as in the refit).
fn point_var(p: &Point, c: &[f64; 5]) -> f64 {
    let m: f64 = model_terms(c, p.tau).iter().sum::<f64>().max(0.1 * p.avar);
    let edf = p.edf[dominant(c, p.tau)].max(1.0);
    m * m * 2.0 / edf
}

/// Read-off of term `t` at its most informative Allan point (module doc, "Measured or
/// bound"): among the points where the model `c` gives the term at least `min_share` of
/// the AVAR, the one where the coefficient `(AVAR - others) / basis` has the smallest
/// relative standard error. That error is propagated through the refit by `prop`
/// ([`Propagation`]), or is the point's own alone when `prop` is `None`. `None` when no
/// point has the term dominant.
fn read_off(
    pts: &[Point],
    c: &[f64; 5],
    t: usize,
    prop: Option<&Propagation>,
    min_share: f64,
) -> Option<(f64, f64)> {
    pts.iter()
        .enumerate()
        .filter_map(|(k, p)| {
            let total: f64 = model_terms(c, p.tau).iter().sum();
            let share = term_avar(c, t, p.tau) / total;
            let edf = p.edf[dominant(c, p.tau)];
            if !(share >= min_share && share > 0.0 && edf > 0.0 && p.clusters >= MIN_CLUSTERS) {
                return None;
            }
            let var = match prop {
                Some(prop) => prop.read_off_var(pts, t, k),
                None => point_var(p, c),
            };
            let others = total - term_avar(c, t, p.tau);
            let b = term_basis(t, p.tau);
            let coef = (p.avar - others) / b;
            let sigma = var.sqrt() / b;
            Some((sigma / term_avar(c, t, p.tau) * b, coef, sigma))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, coef, sigma)| (coef, sigma))
}

/// Weighted least squares of the terms in `set` (bits of 0 N, 1 B, 2 K) with weights from
/// the model `c` (IRLS, three passes); `Err(Some(t))` when term `t` comes out negative
/// (the most negative relative to its basis at the longest tau), `Err(None)` if singular.
fn refit(pts: &[Point], c: &[f64; 5], set: u8) -> Result<[f64; 5], Option<usize>> {
    let cols: Vec<usize> = (0..3).filter(|t| set & (1 << t) != 0).collect();
    if cols.is_empty() {
        return Ok([0.0; 5]);
    }
    let mut model = *c;
    for _ in 0..3 {
        let rows: Vec<([f64; 3], f64, f64)> = pts
            .iter()
            .map(|p| {
                let basis = [1.0 / p.tau, TWO_LN2_OVER_PI, p.tau / 3.0];
                let mut x = [0.0; 3];
                for (k, &t) in cols.iter().enumerate() {
                    x[k] = basis[t];
                }
                (x, p.avar, 1.0 / point_var(p, &model).sqrt())
            })
            .collect();
        let (beta, _) = wls(&rows, cols.len()).ok_or(None)?;
        let negative = cols
            .iter()
            .enumerate()
            .filter(|&(k, _)| beta[k] <= 0.0)
            .min_by(|a, b| beta[a.0].total_cmp(&beta[b.0]))
            .map(|(_, &t)| t);
        if let Some(t) = negative {
            return Err(Some(t));
        }
        let mut next = [0.0; 5];
        for (k, &t) in cols.iter().enumerate() {
            next[TERMS[t].0] = beta[k];
        }
        model = next;
    }
    Ok(model)
}

/// Upper bound of term `t` (its sqrt, SI): every term is non-negative, so at every point
/// the term is at most the upper `BOUND_LEVEL` limit of the measured AVAR (nothing is
/// subtracted: a misfit of the other terms cannot push the bound below the data).
fn upper_bound(pts: &[Point], c: &[f64; 5], t: usize) -> f64 {
    let basis = |tau: f64| [1.0 / tau, TWO_LN2_OVER_PI, tau / 3.0][t];
    let coef = pts
        .iter()
        .filter_map(|p| {
            let edf = p.edf[dominant(c, p.tau)];
            let (_, hi) = confidence_bounds(p.avar.max(0.0).sqrt(), edf, BOUND_LEVEL).ok()?;
            Some(hi * hi / basis(p.tau))
        })
        .fold(f64::INFINITY, f64::min);
    if coef.is_finite() {
        coef.sqrt()
    } else {
        f64::INFINITY
    }
}

/// The measured-or-bound rule of the module doc on one curve: N, B, K, the coefficients
/// (Q and R zero) of the refit on the model's terms (resolved or not), the standard
/// deviation of each coefficient as a subtracted term in the pair fits' sigmas (in the
/// model: its own error at its best point, [`point_var`]; outside: step 2's uniform), and
/// K's 99.73 % limit. When the refit's gain cannot be formed (singular design) every
/// term is reported as a bound.
fn resolve(pts: &[Point], fit: &NoiseFit) -> (TermEstimates, [f64; 5], [f64; 3], f64) {
    let mut set: u8 = (0..3)
        .filter(|&t| fit.coeffs[TERMS[t].0] > 0.0)
        .fold(0, |s, t| s | (1 << t));
    let c = loop {
        match refit(pts, &fit.coeffs, set) {
            Ok(next) => break next,
            // A negative coefficient: that term is not in the data.
            Err(Some(t)) => set &= !(1 << t),
            // Singular: keep the shortest-tau term only, or nothing.
            Err(None) => match (0..3).find(|t| set & (1 << t) != 0) {
                Some(t) if set != 1 << t => set = 1 << t,
                _ => break [0.0; 5],
            },
        }
    };
    // Every term of the model stays in it, resolved or not: an unresolved term is a
    // nuisance whose fitted share is still subtracted from the others' read-offs, with
    // the error of the refit that gave it (`Propagation`).
    let in_model = |t: usize| set & (1 << t) != 0;
    // Each bound once (its chi-square quantiles are the costly part of a fit).
    let bounds: [std::cell::OnceCell<f64>; 3] = Default::default();
    let bound = |t: usize| *bounds[t].get_or_init(|| upper_bound(pts, &c, t));
    // A term's standard deviation as a subtracted term: outside the model (subtracted
    // as 0), anywhere between 0 and its bound (uniform, RMS about 0 `bound / sqrt(3)`);
    // in the model, for the pair fits' sigmas only, its own standard error at its best
    // point, dominant or not (at most the coefficient itself).
    let sd = [0, 1, 2].map(|t| {
        let coef = c[TERMS[t].0];
        if in_model(t) {
            read_off(pts, &c, t, None, 0.0).map_or(coef, |(_, s)| s.min(coef))
        } else {
            bound(t).powi(2) / 3f64.sqrt()
        }
    });
    let out_sd = [0, 1, 2].map(|t| if in_model(t) { 0.0 } else { sd[t] });
    let prop = Propagation::new(pts, &c, set, out_sd);
    let ro = [0, 1, 2].map(|t| {
        let prop = prop.as_ref()?;
        in_model(t).then(|| read_off(pts, &c, t, Some(prop), MIN_SHARE))?
    });
    // The read-offs that pass the detection threshold (step 3).
    let selected = ro.map(|r| r.filter(|&(v, s)| v > 0.0 && s / v < MAX_REL_SIGMA));
    let est = |t: usize| -> Estimate {
        match selected[t] {
            Some((coef, s)) => {
                // Selected because coef > T s: the interval conditional on that
                // (`selective`), in the coefficient, then its square roots.
                let (lo, hi) = selective::coefficient_interval(coef, s);
                let (lo, hi) = (lo.sqrt(), hi.sqrt());
                if lo > 0.0 {
                    Estimate::Estimate {
                        value: 0.5 * (lo + hi),
                        sigma: 0.5 * (hi - lo),
                    }
                } else {
                    // An interval from zero, [0, hi], written 0 +- hi (`selective`).
                    Estimate::Estimate {
                        value: 0.0,
                        sigma: hi,
                    }
                }
            }
            _ => Estimate::UpperBound(bound(t)),
        }
    };
    let terms = TermEstimates {
        arw: est(0),
        bias_instability: est(1),
        rrw: est(2),
    };
    let rrw_limit = match selected[2] {
        Some((coef, s)) => selective::coefficient_limit(coef, s).sqrt(),
        None => bound(2),
    };
    (terms, c, sd, rrw_limit)
}

/// The five-term fit, then the rule: the fit's terms and coefficients replaced by the
/// resolved ones (what the pair fits and the retune see).
fn fit_resolved(pts: &[Point], level: f64) -> Option<(NoiseFit, [f64; 3], f64)> {
    let mut fit = fit_auto(pts, level)?;
    let (terms, c, sd, rrw_limit) = resolve(pts, &fit);
    fit.params.n = terms.arw;
    fit.params.b = terms.bias_instability;
    fit.params.k = terms.rrw;
    fit.params.q = Estimate::UpperBound(fit.params.q.value());
    fit.params.r = Estimate::UpperBound(fit.params.r.value());
    fit.coeffs = c;
    Some((fit, sd, rrw_limit))
}

/// Weighted LS of `y = X beta` for up to three columns (rows `(x, y, 1 / sd)`); returns
/// (beta, covariance) with the covariance inflated by the reduced chi-square when above 1.
fn wls(rows: &[([f64; 3], f64, f64)], cols: usize) -> Option<([f64; 3], [[f64; 3]; 3])> {
    if rows.len() < cols || cols == 0 {
        return None;
    }
    let (x, var) = design(rows, cols);
    let (gain, normal_inv) = wls_gain(&x, &var)?;
    let y = nalgebra::DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
    let b = &gain * &y;
    let chi2: f64 = rows
        .iter()
        .enumerate()
        .map(|(k, (_, y, w))| ((y - (x.row(k) * &b)[0]) * w).powi(2))
        .sum();
    let dof = rows.len() - cols;
    let inflate = if dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    };
    let mut beta = [0.0; 3];
    let mut cov = [[0.0; 3]; 3];
    for i in 0..cols {
        beta[i] = b[i];
        for j in 0..cols {
            cov[i][j] = normal_inv[(i, j)] * inflate;
        }
    }
    Some((beta, cov))
}

/// The design matrix (first `cols` columns) and the variances of rows `(x, y, 1 / sd)`.
fn design(rows: &[([f64; 3], f64, f64)], cols: usize) -> (nalgebra::DMatrix<f64>, Vec<f64>) {
    let x = nalgebra::DMatrix::from_fn(rows.len(), cols, |k, j| rows[k].0[j]);
    let var = rows.iter().map(|r| 1.0 / (r.2 * r.2)).collect();
    (x, var)
}

/// Weighted least squares of design `x` with `W = diag(1 / var)`: the gain `G = (X' W
/// X)^-1 X' W` (the coefficients are `G y`) and `(X' W X)^-1`. The columns are scaled to
/// unit weighted norm for the inverse (the basis values span 10 decades), which is by
/// nalgebra's LU with partial pivoting; `None` if a pivot is below 1e-12 (near singular)
/// or a value is not finite.
fn wls_gain(
    x: &nalgebra::DMatrix<f64>,
    var: &[f64],
) -> Option<(nalgebra::DMatrix<f64>, nalgebra::DMatrix<f64>)> {
    let (n, cols) = x.shape();
    let xtw = nalgebra::DMatrix::from_fn(cols, n, |j, k| x[(k, j)] / var[k]);
    let d = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_fn(cols, |j, _| {
        1.0 / (0..n)
            .map(|k| x[(k, j)] * x[(k, j)] / var[k])
            .sum::<f64>()
            .sqrt()
    }));
    let lu = (&d * &xtw * x * &d).lu();
    if lu
        .u()
        .diagonal()
        .iter()
        .any(|p| !p.is_finite() || p.abs() < 1e-12)
    {
        return None;
    }
    let normal_inv = &d * lu.try_inverse()? * &d;
    let gain = &normal_inv * xtw;
    (gain.iter().chain(normal_inv.iter()).all(|v| v.is_finite())).then_some((gain, normal_inv))
}

fn model_avar(fit: &NoiseFit, tau: f64) -> f64 {
    model_terms(&fit.coeffs, tau).iter().sum()
}

/// A pair's matched fits ([`fit_pair`]).
struct PairFit {
    /// The fit sigma of rho_n (infinity when an auto coefficient is not positive; rho_n
    /// itself is read off at one point, [`white_read_off`]).
    sn: f64,
    /// rho_b and its fit sigma.
    rb: f64,
    sb: f64,
    /// Standard deviation of each cross coefficient, design order (white, RRW, flicker;
    /// flicker 0 when the design has no flicker column).
    cross_sd: [f64; 3],
    /// `sqrt(c_i c_j)` of the auto coefficients, white and RRW.
    den: [f64; 2],
    /// The cross coefficients, design order.
    cross: [f64; 3],
}

/// Matched fits of pair (i, j): the design `[1/tau, tau/3 (, 2ln2/pi)]` with one set of
/// weights, applied to the auto curves of i and j and to their cross curve.
fn fit_pair(
    (pii, pjj, pij): (&[Point], &[Point], &[Point]),
    fi: &NoiseFit,
    fj: &NoiseFit,
    ec: &std::cell::OnceCell<PooledCovariance>,
    make_ec: impl FnOnce() -> PooledCovariance,
) -> Option<PairFit> {
    // The flicker column whenever both models hold a flicker term, resolved or not: a
    // cross flicker left out of the design is split between the other two columns.
    let flicker = fi.coeffs[2] > 0.0 && fj.coeffs[2] > 0.0;
    let cols = if flicker { 3 } else { 2 };
    let rows = |pts: &[Point]| -> Vec<([f64; 3], f64, f64)> {
        pts.iter()
            .zip(pij)
            .map(|(p, c)| {
                let (si, sj) = (model_avar(fi, p.tau), model_avar(fj, p.tau));
                let a = dominant(&fi.coeffs, p.tau).max(dominant(&fj.coeffs, p.tau));
                let var = (si * sj + c.avar * c.avar) / p.edf[a].max(1.0);
                let x = [
                    1.0 / p.tau,
                    p.tau / 3.0,
                    if flicker { TWO_LN2_OVER_PI } else { 0.0 },
                ];
                (x, p.avar, 1.0 / var.sqrt())
            })
            .collect()
    };
    if pii.len() != pij.len() || pjj.len() != pij.len() {
        return None;
    }
    let (bi, _) = wls(&rows(pii), cols)?;
    let (bj, _) = wls(&rows(pjj), cols)?;
    let cross_rows = rows(pij);
    let (bij, cov) = wls(&cross_rows, cols)?;
    let ratio = |k: usize| -> (f64, f64) {
        let den = bi[k] * bj[k];
        if den.is_nan() || den <= 0.0 {
            return (f64::NAN, f64::INFINITY);
        }
        let den = den.sqrt();
        let rho = (bij[k] / den).clamp(-1.0, 1.0);
        // sigma of the raw ratio, times (1 - rho^2) / sqrt(1 + rho^2): the sample-
        // correlation shrinkage (numerator and denominators share the same paths).
        let s = cov[k][k].max(0.0).sqrt() / den;
        (rho, s * (1.0 - rho * rho) / (1.0 + rho * rho).sqrt())
    };
    let (_, sn) = ratio(0);
    let (rb, _) = ratio(1);
    // The covariance is built at the first pair whose rho_b needs it (not for one gyro).
    let sb = if bi[1] > 0.0 && bj[1] > 0.0 && rb.is_finite() {
        let ec = ec.get_or_init(make_ec);
        rho_b_fit_sigma(pij, &cross_rows, cols, [&bi, &bj, &bij], rb, ec)
    } else {
        f64::INFINITY
    };
    let sd = |k: usize| {
        if k < cols {
            cov[k][k].max(0.0).sqrt()
        } else {
            0.0
        }
    };
    let den = |k: usize| (bi[k] * bj[k]).max(0.0).sqrt();
    Some(PairFit {
        sn,
        rb,
        sb,
        cross_sd: [sd(0), sd(1), sd(2)],
        den: [den(0), den(1)],
        cross: [bij[0], bij[1], if flicker { bij[2] } else { 0.0 }],
    })
}

/// The covariance of the pooled Allan estimates across tau ([`EstimatorCovariance`]) and
/// the number of axes pooled (independent, so the covariance of their mean is `1 / axes`
/// of one axis's).
struct PooledCovariance {
    cov: EstimatorCovariance,
    axes: f64,
}

/// Standard deviation of `rho_b = b_ij / sqrt(b_ii b_jj)` by first-order propagation
/// through the matched fits (`b = G y` for the three curves, one gain), with the
/// covariance of the Allan points across tau and between the three curves
/// ([`EstimatorCovariance`]: white, random walk and flicker at the pair fit's
/// coefficients). Taking
/// the points as independent made this sigma a third of the spread at 8 h (module doc).
/// The pooled coefficients stand for every axis (the model's axes are alike), and unlike
/// the independent-point sigma it has no reduced chi-square inflation: a misfit is left
/// to Fisher's floor. Infinite when an auto RRW coefficient is not positive or the gain
/// cannot be formed.
fn rho_b_fit_sigma(
    pts: &[Point],
    rows: &[([f64; 3], f64, f64)],
    cols: usize,
    [bi, bj, bij]: [&[f64; 3]; 3],
    rb: f64,
    ec: &PooledCovariance,
) -> f64 {
    let (kii, kjj) = (bi[1], bj[1]);
    if !(kii > 0.0 && kjj > 0.0 && rb.is_finite()) {
        return f64::INFINITY;
    }
    let (x, var) = design(rows, cols);
    let Some((gain, _)) = wls_gain(&x, &var) else {
        return f64::INFINITY;
    };
    // Intensities of the channel pairs (i, i), (j, j), (i, j): white, random walk and,
    // when the design has its column, flicker (design order: white, RRW, flicker).
    let auto = |b: &[f64; 3]| Intensity {
        n: b[0].max(0.0),
        q: b[1].max(0.0),
        g: if cols > 2 { b[2].max(0.0) } else { 0.0 },
    };
    let (ii, jj) = (auto(bi), auto(bj));
    let within = |v: f64, a: f64, b: f64| v.clamp(-(a * b).sqrt(), (a * b).sqrt());
    let cross = Intensity {
        n: within(bij[0], ii.n, jj.n),
        q: within(bij[1], ii.q, jj.q),
        g: if cols > 2 {
            within(bij[2], ii.g, jj.g)
        } else {
            0.0
        },
    };
    // Channel 0 = i, 1 = j; curves ii, jj, ij and the gradient of rho_b in their RRW
    // coefficient.
    let pair = |a: usize, b: usize| match (a, b) {
        (0, 0) => ii,
        (1, 1) => jj,
        _ => cross,
    };
    let curves = [(0, 0), (1, 1), (0, 1)];
    let grad = [
        -rb / (2.0 * kii),
        -rb / (2.0 * kjj),
        1.0 / (kii * kjj).sqrt(),
    ];
    // One gain for the three curves: the channel-free sums of its RRW row once.
    let g: Vec<f64> = (0..pts.len()).map(|k| gain[(1, k)]).collect();
    let ms: Vec<usize> = pts.iter().map(|p| p.m).collect();
    let Some(sums) = ec.cov.quadratic(&ms, &g, &g) else {
        return f64::INFINITY;
    };
    let mut v = 0.0;
    for (x, &(a, b)) in curves.iter().enumerate() {
        for (y, &(c, d)) in curves.iter().enumerate() {
            let quad = [pair(a, c), pair(b, d), pair(a, d), pair(b, c)];
            v += grad[x] * grad[y] * sums.combine(quad);
        }
    }
    let s = (v / ec.axes).max(0.0).sqrt();
    if s.is_finite() {
        s
    } else {
        f64::INFINITY
    }
}

/// The points where term `t` (0 N, 2 K) has at least `MIN_SHARE` of both auto models,
/// with `MIN_CLUSTERS` clusters: (index, the smaller share, the edf of the dominant term).
fn pair_points<'a>(
    pts: &'a [Point],
    fi: &'a NoiseFit,
    fj: &'a NoiseFit,
    t: usize,
) -> impl Iterator<Item = (usize, f64, f64)> + 'a {
    pts.iter().enumerate().filter_map(move |(k, p)| {
        let share = |f: &NoiseFit| {
            let total: f64 = model_terms(&f.coeffs, p.tau).iter().sum();
            term_avar(&f.coeffs, t, p.tau) / total
        };
        let s = share(fi).min(share(fj));
        let a = dominant(&fi.coeffs, p.tau).max(dominant(&fj.coeffs, p.tau));
        let edf = p.edf[a];
        (s >= MIN_SHARE && edf > 0.0 && p.clusters >= MIN_CLUSTERS).then_some((k, s, edf))
    })
}

/// Read-off standard error of a correlation of term `t` (0 N, 2 K) of gyros i, j: Fisher's
/// `(1 - rho^2) / sqrt(n)` with `n` the effective sample count `edf`, discounted by the
/// term's share (module doc), and, added in quadrature, the error of the other cross
/// terms subtracted there (their fit standard deviations times their basis, over the
/// term's `sqrt(c_i c_j)` basis) and of the auto curves' subtracted terms (`sd`:
/// [`resolve`]'s standard deviations; `rho / 2` of each relative error). At point `at`
/// (where rho_n was read off), or, with `None`, the point of [`pair_points`] with the
/// smallest total (rho_b, which comes from the whole fit).
fn pair_sigma(
    pts: &[Point],
    (fi, sdi): (&NoiseFit, &[f64; 3]),
    (fj, sdj): (&NoiseFit, &[f64; 3]),
    pair: &PairFit,
    (t, rho): (usize, f64),
    at: Option<usize>,
) -> f64 {
    // Design columns: white 1 / tau, RRW tau / 3, flicker 2 ln2 / pi.
    let col = if t == 0 { 0 } else { 1 };
    let den = pair.den[col];
    if den <= 0.0 {
        return f64::INFINITY;
    }
    pair_points(pts, fi, fj, t)
        .filter(|&(k, _, _)| at.is_none_or(|a| a == k))
        .map(|(k, s, edf)| {
            let tau = pts[k].tau;
            // Fisher's z of a Wishart with `edf` degrees of freedom (`edf + 1` samples,
            // mean removed): Var z = 1 / (edf - 2), mapped back by its slope.
            let fisher = if edf > 2.0 {
                (1.0 - rho * rho) / (edf - 2.0).sqrt() / s
            } else {
                f64::INFINITY
            };
            let x = [1.0 / tau, tau / 3.0, TWO_LN2_OVER_PI];
            let sub: f64 = (0..3)
                .filter(|&c| c != col)
                .map(|c| (pair.cross_sd[c] * x[c]).powi(2))
                .sum::<f64>()
                .sqrt()
                / (den * x[col]);
            // The auto curves' subtracted terms: rho / 2 of each relative error.
            let auto = |f: &NoiseFit, sd: &[f64; 3]| {
                let e: f64 = (0..3)
                    .filter(|&o| o != t)
                    .map(|o| (sd[o] * term_basis(o, tau)).powi(2))
                    .sum();
                0.5 * rho * e.sqrt() / term_avar(&f.coeffs, t, tau)
            };
            fisher.hypot(sub).hypot(auto(fi, sdi)).hypot(auto(fj, sdj))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Read-off of rho_n at one Allan point (module doc): at the point of [`pair_points`]
/// where Fisher's relative error `sqrt(2 / edf) / share` is smallest, the white parts
/// `AVAR - others` of the two auto curves and of the cross curve (others: the auto
/// models' flicker and RRW, the cross fit's), and their correlation, with the point's
/// index. `None` when a white part is not positive or no point qualifies.
fn white_read_off(
    pii: &[Point],
    pjj: &[Point],
    pij: &[Point],
    (fi, fj): (&NoiseFit, &NoiseFit),
    pair: &PairFit,
) -> Option<(f64, usize)> {
    let best = pair_points(pii, fi, fj, 0)
        .filter(|&(k, _, _)| k < pij.len())
        .min_by(|a, b| ((2.0 / a.2).sqrt() / a.1).total_cmp(&((2.0 / b.2).sqrt() / b.1)))?
        .0;
    let tau = pij[best].tau;
    let white = |pts: &[Point], f: &NoiseFit| {
        pts[best].avar - model_avar(f, tau) + term_avar(&f.coeffs, 0, tau)
    };
    let (wi, wj) = (white(pii, fi), white(pjj, fj));
    let wij = pij[best].avar - pair.cross[1] * tau / 3.0 - pair.cross[2] * TWO_LN2_OVER_PI;
    (wi > 0.0 && wj > 0.0).then(|| ((wij / (wi * wj).sqrt()).clamp(-1.0, 1.0), best))
}

fn raw_corr(acc: &SegmentedCovariance, idx: usize, n: usize) -> Vec<f64> {
    let mut c = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let v = match (
                acc.avar(idx, i, j),
                acc.avar(idx, i, i),
                acc.avar(idx, j, j),
            ) {
                (Some(cij), Some(cii), Some(cjj)) if cii > 0.0 && cjj > 0.0 => {
                    cij / (cii * cjj).sqrt()
                }
                _ => f64::NAN,
            };
            c[i * n + j] = if i == j { 1.0 } else { v };
        }
    }
    c
}

/// The full estimate, or `None` while fewer than two taus are usable or a fit fails.
pub(crate) fn estimate(
    accs: &[SegmentedCovariance; 3],
    n: usize,
    level: f64,
) -> Option<NoiseEstimate> {
    let idxs = usable(&accs[0]);
    if idxs.len() < 3 {
        return None;
    }
    let all: Vec<&SegmentedCovariance> = accs.iter().collect();
    let mut gyros = Vec::with_capacity(n);
    let mut pooled_pts = Vec::with_capacity(n);
    let mut pooled_sd = Vec::with_capacity(n);
    for g in 0..n {
        let mut axes = Vec::with_capacity(3);
        for acc in accs {
            let pts = curve(&[acc], &idxs, g, g);
            axes.push(terms_of(&fit_resolved(&pts, level)?.0));
        }
        let pts = curve(&all, &idxs, g, g);
        let (fit, sd, rrw_limit) = fit_resolved(&pts, level)?;
        pooled_sd.push(sd);
        gyros.push(GyroNoise {
            axes: [axes[0], axes[1], axes[2]],
            pooled: terms_of(&fit),
            fit,
            rrw_limit,
        });
        pooled_pts.push(pts);
    }
    let ms: Vec<usize> = idxs.iter().map(|&i| accs[0].cluster_sizes()[i]).collect();
    let pooled_cov = std::cell::OnceCell::new();
    let make_ec = || PooledCovariance {
        cov: EstimatorCovariance::new(&ms, &accs[0].run_lengths(), 1.0),
        axes: accs.len() as f64,
    };
    let mut rho_n = vec![0.0; n * n];
    let mut rho_b = vec![0.0; n * n];
    let mut rho_n_sigma = vec![f64::INFINITY; n * n];
    let mut rho_b_sigma = vec![f64::INFINITY; n * n];
    for i in 0..n {
        let d = i * n + i;
        (rho_n[d], rho_b[d], rho_n_sigma[d], rho_b_sigma[d]) = (1.0, 1.0, 0.0, 0.0);
        for j in i + 1..n {
            let (fi, fj) = (&gyros[i].fit, &gyros[j].fit);
            let pts = curve(&all, &idxs, i, j);
            let curves = (&pooled_pts[i][..], &pooled_pts[j][..], &pts[..]);
            let Some(pair) = fit_pair(curves, fi, fj, &pooled_cov, make_ec) else {
                continue;
            };
            let measured = |t: usize| {
                let m = |f: &NoiseFit| {
                    let e = [f.params.n, f.params.b, f.params.k][t];
                    matches!(e, Estimate::Estimate { .. })
                };
                m(fi) && m(fj)
            };
            let pi = &pooled_pts[i];
            let read = white_read_off(&pooled_pts[i], &pooled_pts[j], &pts, (fi, fj), &pair);
            let rb = pair.rb;
            let sigma = |t: usize, rho: f64, fit_sigma: f64, at: Option<usize>| {
                let (gi, gj) = ((fi, &pooled_sd[i]), (fj, &pooled_sd[j]));
                fit_sigma.max(pair_sigma(pi, gi, gj, &pair, (t, rho), at))
            };
            if let (Some((rn, at)), true) = (read, measured(0)) {
                rho_n[i * n + j] = rn;
                rho_n_sigma[i * n + j] = sigma(0, rn, pair.sn, Some(at));
            }
            if rb.is_finite() && measured(2) {
                rho_b[i * n + j] = rb;
                rho_b_sigma[i * n + j] = sigma(2, rb, pair.sb, None);
            }
            for (m, s) in [
                (&mut rho_n, &mut rho_n_sigma),
                (&mut rho_b, &mut rho_b_sigma),
            ] {
                m[j * n + i] = m[i * n + j];
                s[j * n + i] = s[i * n + j];
            }
        }
    }
    let short = idxs[0];
    let long = idxs[idxs.len() - 1];
    let cs = accs[0].cluster_sizes();
    Some(NoiseEstimate {
        stationary_s: accs[0].samples(),
        runs: accs[0].runs(),
        gyros,
        tau_short_s: cs[short] as f64,
        corr_short: [0, 1, 2].map(|a| raw_corr(&accs[a], short, n)),
        tau_long_s: cs[long] as f64,
        corr_long: [0, 1, 2].map(|a| raw_corr(&accs[a], long, n)),
        rho_n,
        rho_n_sigma,
        rho_b,
        rho_b_sigma,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wls_recovers_an_exact_two_term_model() {
        // y = 2/tau + 0.5 tau/3, unit weights: exact recovery.
        let rows: Vec<([f64; 3], f64, f64)> = [1.0, 2.0, 5.0, 10.0, 30.0]
            .iter()
            .map(|&t: &f64| ([1.0 / t, t / 3.0, 0.0], 2.0 / t + 0.5 * t / 3.0, 1.0))
            .collect();
        let (beta, _) = wls(&rows, 2).unwrap();
        assert!((beta[0] - 2.0).abs() < 1e-12 && (beta[1] - 0.5).abs() < 1e-12);
    }

    /// The read-off's sigma through the refit (`Propagation`) against the spread of the
    /// read-off when the Allan points scatter independently by their stated variance and
    /// the refit is redone on every draw: a full model, and one without flicker (gain
    /// rows not in term order).
    #[test]
    fn read_off_sigma_is_propagated_through_the_refit() {
        // Octave taus 1..512 s, 48000 s pooled; SI coefficients.
        let points = |c: &[f64; 5]| -> Vec<Point> {
            (0..10)
                .map(|k| {
                    let m = 1usize << k;
                    let tau = m as f64;
                    let clusters = 48000.0 / tau;
                    Point {
                        tau,
                        m,
                        avar: model_terms(c, tau).iter().sum(),
                        edf: [0.667 * clusters, 0.9 * clusters, 1.2 * clusters],
                        clusters,
                    }
                })
                .collect()
        };
        let mut rng = crate::sim::rng::Stream::new(7, 1);
        // `subtracting`: the terms whose read-off subtracts enough that the point's own
        // error alone is more than 10 % short.
        let mut check = |c: [f64; 5], set: u8, terms: &[usize], subtracting: &[usize]| {
            let truth = points(&c);
            let prop = Propagation::new(&truth, &c, set, [0.0; 3]).unwrap();
            for &t in terms {
                let (_, predicted) = read_off(&truth, &c, t, Some(&prop), MIN_SHARE).unwrap();
                let at = (0..truth.len())
                    .find(|&k| {
                        let var = prop.read_off_var(&truth, t, k);
                        (var.sqrt() / term_basis(t, truth[k].tau) - predicted).abs()
                            < 1e-9 * predicted
                    })
                    .unwrap();
                let draws: Vec<f64> = (0..4000)
                    .map(|_| {
                        let pts: Vec<Point> = truth
                            .iter()
                            .map(|p| Point {
                                avar: p.avar + point_var(p, &c).sqrt() * rng.normal(),
                                ..*p
                            })
                            .collect();
                        let fit = refit(&pts, &c, set).unwrap();
                        let p = &pts[at];
                        let others: f64 = model_terms(&fit, p.tau).iter().sum::<f64>()
                            - term_avar(&fit, t, p.tau);
                        (p.avar - others) / term_basis(t, p.tau)
                    })
                    .collect();
                let mean = draws.iter().sum::<f64>() / draws.len() as f64;
                let sd = (draws.iter().map(|d| (d - mean).powi(2)).sum::<f64>()
                    / (draws.len() - 1) as f64)
                    .sqrt();
                // 4000 draws: the sd is known to about 1.1 %.
                assert!(
                    (sd / predicted - 1.0).abs() < 0.05,
                    "set {set:b} term {t}: spread {sd:e}, propagated {predicted:e}"
                );
                let own = point_var(&truth[at], &c).sqrt() / term_basis(t, truth[at].tau);
                println!(
                    "set {set:b} term {t}: spread / propagated {:.4}, / own {:.4}",
                    sd / predicted,
                    sd / own
                );
                if subtracting.contains(&t) {
                    assert!(
                        sd / own > 1.1,
                        "set {set:b} term {t}: own {own:e}, spread {sd:e}"
                    );
                }
            }
        };
        // N^2 = 1e-8, B^2 = 1e-8, K^2 = 3e-11.
        check([0.0, 1e-8, 1e-8, 3e-11, 0.0], 0b111, &[0, 1, 2], &[0, 1]);
        // No flicker in the model (gain rows N, K).
        check([0.0, 1e-8, 0.0, 3e-11, 0.0], 0b101, &[0, 2], &[]);
    }

    #[test]
    fn dominant_term_follows_the_crossover() {
        // N^2 = 1, K^2 = 3: N^2/tau = K^2 tau/3 at tau = 1.
        let c = [0.0, 1.0, 0.0, 3.0, 0.0];
        assert_eq!(dominant(&c, 0.5), 0);
        assert_eq!(dominant(&c, 2.0), 2);
    }
}
