//! From the three per-axis [`SegmentedCovariance`] accumulators to a [`NoiseEstimate`]:
//! per gyro and axis ARW `N`, bias instability `B`, RRW `K` (SI), the same pooled over the
//! three axes (what the filter's [`ArrayNoise`](crate::estimation::fusion::ArrayNoise) holds: one N_i,
//! K_i per gyro), and the cross-gyro correlations.
//!
//! Usable cluster sizes: those with more than `2m` pooled terms (Stable32's `m <= M/4` for
//! one run). Auto-curves are fitted with [`fit_noise`] twice: first with white-FM edf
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
//! (the flicker column only when both gyros show a bias-instability estimate). It is fitted
//! by weighted least squares with `Var(AVAR_ij) = (AVAR_ii AVAR_jj + AVAR_ij^2) / edf`
//! (Wishart, model values), and `rho_n = a / (N_i N_j)`, `rho_b = b / (K_i K_j)` with the
//! pooled auto-fit coefficients; their sigmas ignore the (much smaller) uncertainty of N
//! and K, and are optimistic for rho_b (the overlapping points are strongly correlated;
//! over seeds the spread of rho_b from 1 h is ~3x the reported sigma). A pair whose K is not measured gets `rho_b = 0`, sigma infinite. At 1 Hz the white
//! part of the 1 s means has the same correlation as the raw samples (averaging is linear),
//! so rho_n is identifiable from 1 Hz data; the raw Allan correlation at the shortest and
//! longest usable tau are reported too, per axis.

use super::segments::SegmentedCovariance;
use crate::estimation::allan::{confidence_bounds, fit_noise, DevPoint, Estimate, NoiseFit};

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
            })
        })
        .collect()
}

fn model_terms(c: &[f64; 5], tau: f64) -> [f64; 5] {
    [
        3.0 * c[0] / (tau * tau),
        c[1] / tau,
        TWO_LN2_OVER_PI * c[2],
        c[3] * tau / 3.0,
        c[4] * tau * tau / 2.0,
    ]
}

/// Index into the edf triple of the term dominating at `tau` under coefficients `c`.
fn dominant(c: &[f64; 5], tau: f64) -> usize {
    let t = model_terms(c, tau);
    let best = (0..5).max_by(|&a, &b| t[a].total_cmp(&t[b])).unwrap_or(1);
    match best {
        2 => 1,
        3 | 4 => 2,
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

/// Two-pass fit of an auto curve (see the module doc).
fn fit_auto(pts: &[Point], level: f64) -> Option<NoiseFit> {
    let first = fit_noise(&dev_points(pts, |_| 0, level)).ok()?;
    let c = first.coeffs;
    fit_noise(&dev_points(pts, |p| dominant(&c, p.tau), level))
        .ok()
        .or(Some(first))
}

fn terms_of(fit: &NoiseFit) -> TermEstimates {
    TermEstimates {
        arw: fit.params.n,
        bias_instability: fit.params.b,
        rrw: fit.params.k,
    }
}

/// Weighted LS of `y = X beta` for up to three columns; returns (beta, covariance) with
/// the covariance inflated by the reduced chi-square when above 1.
fn wls(rows: &[([f64; 3], f64, f64)], cols: usize) -> Option<([f64; 3], [[f64; 3]; 3])> {
    if rows.len() < cols || cols == 0 {
        return None;
    }
    // Column scaling for conditioning.
    let mut scale = [1.0; 3];
    for (c, s) in scale.iter_mut().enumerate().take(cols) {
        let n2: f64 = rows.iter().map(|(x, _, w)| (x[c] * w).powi(2)).sum();
        if n2 <= 0.0 {
            return None;
        }
        *s = n2.sqrt();
    }
    let mut ata = [[0.0; 3]; 3];
    let mut atb = [0.0; 3];
    for (x, y, w) in rows {
        for a in 0..cols {
            let xa = x[a] * w / scale[a];
            atb[a] += xa * y * w;
            for b in 0..cols {
                ata[a][b] += xa * x[b] * w / scale[b];
            }
        }
    }
    let inv = invert(&ata, cols)?;
    let mut beta = [0.0; 3];
    for a in 0..cols {
        beta[a] = (0..cols).map(|b| inv[a][b] * atb[b]).sum::<f64>() / scale[a];
    }
    let chi2: f64 = rows
        .iter()
        .map(|(x, y, w)| {
            let fit: f64 = (0..cols).map(|c| x[c] * beta[c]).sum();
            ((y - fit) * w).powi(2)
        })
        .sum();
    let dof = rows.len() - cols;
    let inflate = if dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    };
    let mut cov = [[0.0; 3]; 3];
    for a in 0..cols {
        for b in 0..cols {
            cov[a][b] = inv[a][b] * inflate / (scale[a] * scale[b]);
        }
    }
    Some((beta, cov))
}

/// Gauss-Jordan inverse of the leading `n x n` block (n <= 3); `None` if near singular.
fn invert(a: &[[f64; 3]; 3], n: usize) -> Option<[[f64; 3]; 3]> {
    let mut m = *a;
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate().take(n) {
        row[i] = 1.0;
    }
    for c in 0..n {
        let piv = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[piv][c].abs() < 1e-12 {
            return None;
        }
        m.swap(c, piv);
        inv.swap(c, piv);
        let d = m[c][c];
        for j in 0..n {
            m[c][j] /= d;
            inv[c][j] /= d;
        }
        for i in 0..n {
            if i != c {
                let f = m[i][c];
                for j in 0..n {
                    m[i][j] -= f * m[c][j];
                    inv[i][j] -= f * inv[c][j];
                }
            }
        }
    }
    Some(inv)
}

fn model_avar(fit: &NoiseFit, tau: f64) -> f64 {
    model_terms(&fit.coeffs, tau).iter().sum()
}

/// Matched fits of pair (i, j): the design `[1/tau, tau/3 (, 2ln2/pi)]` with one set of
/// weights, applied to the auto curves of i and j and to their cross curve. Returns
/// `(rho_n, sigma, rho_b, sigma)`; a rho is NaN when an auto coefficient is not positive.
fn fit_pair(
    pii: &[Point],
    pjj: &[Point],
    pij: &[Point],
    fi: &NoiseFit,
    fj: &NoiseFit,
) -> Option<(f64, f64, f64, f64)> {
    let flicker = matches!(fi.params.b, Estimate::Estimate { .. })
        && matches!(fj.params.b, Estimate::Estimate { .. });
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
    let (bij, cov) = wls(&rows(pij), cols)?;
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
    let (rn, sn) = ratio(0);
    let (rb, sb) = ratio(1);
    Some((rn, sn, rb, sb))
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
    for g in 0..n {
        let mut axes = Vec::with_capacity(3);
        for acc in accs {
            let pts = curve(&[acc], &idxs, g, g);
            axes.push(terms_of(&fit_auto(&pts, level)?));
        }
        let pts = curve(&all, &idxs, g, g);
        let fit = fit_auto(&pts, level)?;
        gyros.push(GyroNoise {
            axes: [axes[0], axes[1], axes[2]],
            pooled: terms_of(&fit),
            fit,
        });
        pooled_pts.push(pts);
    }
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
            let Some((rn, sn, rb, sb)) = fit_pair(&pooled_pts[i], &pooled_pts[j], &pts, fi, fj)
            else {
                continue;
            };
            if rn.is_finite() {
                rho_n[i * n + j] = rn;
                rho_n_sigma[i * n + j] = sn;
            }
            let k_measured = matches!(fi.params.k, Estimate::Estimate { .. })
                && matches!(fj.params.k, Estimate::Estimate { .. });
            if rb.is_finite() && k_measured {
                rho_b[i * n + j] = rb;
                rho_b_sigma[i * n + j] = sb;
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

    #[test]
    fn dominant_term_follows_the_crossover() {
        // N^2 = 1, K^2 = 3: N^2/tau = K^2 tau/3 at tau = 1.
        let c = [0.0, 1.0, 0.0, 3.0, 0.0];
        assert_eq!(dominant(&c, 0.5), 0);
        assert_eq!(dominant(&c, 2.0), 2);
    }
}
