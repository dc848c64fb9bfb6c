//! Covariance of overlapping Allan (co)variance *estimates* across cluster sizes, for
//! white and random-walk rate noise: how much the points of one Allan curve, and of the
//! curves of two channels, err together.
//!
//! A fit over an Allan curve with 10 points per decade takes neighbouring points as
//! independent, but the overlapping estimates at `m` and `1.26 m` share most of their
//! data. For rate random walk at 8 h of 1 Hz data the ratio `b_ij / sqrt(b_ii b_jj)` of
//! matched fits errs three times as much as the independent-point covariance says
//! (`bench/rho_b_replica.py`, a numpy replica of the online estimator's pair fit on its
//! default grid up to 1000 s, 200 seeds: spread 0.065 against 0.022; this covariance
//! predicts 0.060, the rest being flicker's, which it leaves out).
//!
//! Model. Rate samples `y` at period `tau0` are white (variance `n / tau0` per sample,
//! `AVAR = n / tau`) plus a random walk (increment variance `q tau0` per step, `AVAR ~ q
//! tau / 3`), Gaussian, in contiguous runs that are independent of each other. The angle
//! second difference at cluster size `m` is `d_m(t) = tau0 sum_u h_m(u) y(t + u)` with
//! `h_m = -1` on `[0, m)` and `+1` on `[m, 2m)`; for the random walk the same
//! difference is `sum_v g_m(v - t) e(v)` over the increments `e`, with `g_m(w) =
//! sum_{u >= w} h_m(u)` (a triangle of height `m`). So for cluster sizes `k`, `l`
//!
//! ```text
//! Cov(d_k(t), d_l(s)) = tau0^2 [ n/tau0 W(t - s) + q tau0 R(t - s) ]
//! W(delta) = sum_u h_k(u) h_l(u + delta),   R(delta) = sum_u g_k(u) g_l(u + delta)
//! ```
//!
//! and since `h(u) = g(u) - g(u + 1)`, `W(delta) = 2 R(delta) - R(delta - 1) - R(delta + 1)`:
//! `R` follows from `W` by a recurrence, exactly in integers. The estimate is `A_ab(k) =
//! sum_t d^a_k(t) d^b_k(t) / (2 tau_k^2 T_k)` over the `T_k` terms of every run, and
//! Isserlis' theorem gives
//!
//! ```text
//! Cov(A_ab(k), A_cd(l)) = sum_delta n(delta) [c_ac(delta) c_bd(delta) + c_ad(delta) c_bc(delta)]
//!                         / (4 m_k^2 m_l^2 T_k T_l)
//! ```
//!
//! with `c_xy = n_xy / tau0 W + q_xy tau0 R` (in rate units) and `n(delta)` the number of
//! term pairs of one run at lag `delta`, summed over runs. Expanding the products leaves
//! three sums per pair of cluster sizes that do not depend on the channels ([`Sums`]); a
//! channel quadruple is then a few multiplications ([`EstimatorCovariance::cov`]).
//! This is the computation behind Greenhall's edf (C. A. Greenhall, W. J. Riley,
//! "Uncertainty of stability variances based on finite differences", PTTI 2003) carried
//! to two cluster sizes and two channels; F. Vernotte et al., "Uncertainty of the Allan
//! variance: the KLT approach" (IEEE UFFC 2016) shows the same strong correlation of
//! neighbouring overlapping estimates.
//!
//! Not modelled: flicker (its second differences have no finite kernel of this kind) and
//! quantization. Where they carry part of the curve the covariance here is too small by
//! about their share, and a caller keeps a floor (`estimate.rs` keeps Fisher's).
//!
//! Cost: per pair of cluster sizes `O(m_k + m_l)` steps times the distinct run lengths
//! long enough for both; the online estimator's default grid (10 per decade up to 1000
//! s) is about 3 x 10^5 steps per distinct run length, once per estimate.

/// The channel-free sums of one pair of cluster sizes: white x white, white x random walk,
/// random walk x random walk, already divided by `4 m_k^2 m_l^2 T_k T_l` and scaled by
/// `tau0` (`1 / tau0^2`, `1`, `tau0^2`), so that `Cov = ww (n n) + wr (n q) + rr (q q)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    pub ww: f64,
    pub wr: f64,
    pub rr: f64,
}

impl Sums {
    /// The covariance of two channel pairs (a, b) and (c, d) from the intensities of the
    /// pairs (a, c), (b, d), (a, d), (b, c) (Isserlis: `c_ac c_bd + c_ad c_bc`).
    pub fn combine(&self, [ac, bd, ad, bc]: [Intensity; 4]) -> f64 {
        let ww = ac.n * bd.n + ad.n * bc.n;
        let wr = ac.n * bd.q + ac.q * bd.n + ad.n * bc.q + ad.q * bc.n;
        let rr = ac.q * bd.q + ad.q * bc.q;
        self.ww * ww + self.wr * wr + self.rr * rr
    }
}

/// Intensities of one channel pair: white `n` (AVAR `n / tau`) and random walk `q` (AVAR
/// `q tau / 3`), rate units squared times s and per s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Intensity {
    pub n: f64,
    pub q: f64,
}

/// [`Sums`] for every pair of a set of cluster sizes and run lengths (module doc).
#[derive(Debug, Clone)]
pub struct EstimatorCovariance {
    ms: Vec<usize>,
    /// Row-major `ms.len()^2`.
    sums: Vec<Sums>,
}

/// Overlap of the integer ranges `[p, p + a)` and `[q - delta, q - delta + b)`.
fn overlap(p: i64, a: i64, q: i64, b: i64, delta: i64) -> i64 {
    ((p + a).min(q - delta + b) - p.max(q - delta)).max(0)
}

/// `runs`: (length, how many runs of it).
fn pair_sums(mk: usize, ml: usize, runs: &[(usize, usize)], tau0: f64) -> Sums {
    let terms = |len: usize, m: usize| (len + 1).saturating_sub(2 * m) as i64;
    let (total_k, total_l): (i64, i64) = runs.iter().fold((0, 0), |(a, b), &(len, c)| {
        (a + terms(len, mk) * c as i64, b + terms(len, ml) * c as i64)
    });
    // Term counts of the runs long enough for both sizes (the others add no pair), and
    // how many runs have them.
    let both: Vec<(i64, i64, i64)> = runs
        .iter()
        .map(|&(len, c)| (terms(len, mk), terms(len, ml), c as i64))
        .filter(|&(a, b, _)| a > 0 && b > 0)
        .collect();
    if total_k == 0 || total_l == 0 || both.is_empty() {
        return Sums::default();
    }
    let (k, l) = (mk as i64, ml as i64);
    let w = |d: i64| {
        overlap(0, k, 0, l, d) - overlap(0, k, l, l, d) - overlap(k, k, 0, l, d)
            + overlap(k, k, l, l, d)
    };
    // W is zero outside [lo, hi]; R too (g_k is zero at 0 and from 2 m_k on).
    let (lo, hi) = (1 - 2 * k, 2 * l - 1);
    let (mut r_prev, mut r) = (0i128, 0i128); // R(lo - 1), R(lo)
    let (mut ww, mut wr, mut rr) = (0.0f64, 0.0f64, 0.0f64);
    for d in lo..=hi {
        let wd = w(d);
        let count: i64 = both
            .iter()
            .map(|&(a, b, c)| (a.min(b + d) - d.max(0)).max(0) * c)
            .sum();
        if count > 0 {
            let (c, wf, rf) = (count as f64, wd as f64, r as f64);
            ww += c * wf * wf;
            wr += c * wf * rf;
            rr += c * rf * rf;
        }
        // R(d + 1) = 2 R(d) - R(d - 1) - W(d).
        let next = 2 * r - r_prev - wd as i128;
        (r_prev, r) = (r, next);
    }
    let (fk, fl) = (mk as f64, ml as f64);
    let norm = 4.0 * fk * fk * fl * fl * total_k as f64 * total_l as f64;
    Sums {
        ww: ww / norm / (tau0 * tau0),
        wr: wr / norm,
        rr: rr / norm * tau0 * tau0,
    }
}

impl EstimatorCovariance {
    /// Sums for cluster sizes `ms` (any order, no repeats needed) over runs of `runs`
    /// samples each, at sample period `tau0` s. A run too short for a size adds no terms.
    pub fn new(ms: &[usize], runs: &[usize], tau0: f64) -> Self {
        let mut lengths = runs.to_vec();
        lengths.sort_unstable();
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for len in lengths {
            match runs.last_mut() {
                Some((l, c)) if *l == len => *c += 1,
                _ => runs.push((len, 1)),
            }
        }
        let l = ms.len();
        let mut sums = vec![Sums::default(); l * l];
        for a in 0..l {
            for b in a..l {
                let s = if ms[a] == 0 || ms[b] == 0 {
                    Sums::default()
                } else {
                    pair_sums(ms[a], ms[b], &runs, tau0)
                };
                sums[a * l + b] = s;
                sums[b * l + a] = s;
            }
        }
        Self {
            ms: ms.to_vec(),
            sums,
        }
    }

    /// The sums of cluster sizes `mk`, `ml` (`None` for a size not given to [`Self::new`]).
    pub fn sums(&self, mk: usize, ml: usize) -> Option<Sums> {
        let a = self.ms.iter().position(|&m| m == mk)?;
        let b = self.ms.iter().position(|&m| m == ml)?;
        Some(self.sums[a * self.ms.len() + b])
    }

    /// `Cov(A_ab(mk), A_cd(ml))` from the intensities of the channel pairs (a, c), (b, d),
    /// (a, d), (b, c).
    pub fn cov(&self, mk: usize, ml: usize, quad: [Intensity; 4]) -> Option<f64> {
        Some(self.sums(mk, ml)?.combine(quad))
    }

    /// `sum_kl u_k v_l S(m_k, m_l)` over cluster sizes `ms` (each given to [`Self::new`]):
    /// the sums of two linear combinations of points, e.g. a fit's gain row, for
    /// [`Sums::combine`]. `None` for a size not given to `new`.
    pub fn quadratic(&self, ms: &[usize], u: &[f64], v: &[f64]) -> Option<Sums> {
        let idx: Option<Vec<usize>> = ms
            .iter()
            .map(|m| self.ms.iter().position(|x| x == m))
            .collect();
        let idx = idx?;
        let l = self.ms.len();
        let mut out = Sums::default();
        for (a, &ia) in idx.iter().enumerate() {
            for (b, &ib) in idx.iter().enumerate() {
                let s = self.sums[ia * l + ib];
                let w = u[a] * v[b];
                out.ww += w * s.ww;
                out.wr += w * s.wr;
                out.rr += w * s.rr;
            }
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: the explicit covariance of the second differences of every run, from
    /// the samples' covariance (white: identity; random walk: `min(t, s) + 1`), and
    /// Isserlis over every pair of terms.
    fn brute(mk: usize, ml: usize, runs: &[usize], x: [Intensity; 4]) -> f64 {
        let mut num = 0.0;
        let (mut tk, mut tl) = (0usize, 0usize);
        for &len in runs {
            let kernel = |m: usize, t: usize| -> Vec<f64> {
                let mut h = vec![0.0; len];
                for u in 0..2 * m {
                    h[t + u] = if u < m { -1.0 } else { 1.0 };
                }
                h
            };
            let cy = |i: usize, j: usize, c: Intensity| {
                let white = if i == j { c.n } else { 0.0 };
                white + c.q * (i.min(j) + 1) as f64
            };
            let cd = |hk: &[f64], hl: &[f64], c: Intensity| {
                let mut s = 0.0;
                for (i, a) in hk.iter().enumerate().filter(|(_, a)| **a != 0.0) {
                    for (j, b) in hl.iter().enumerate().filter(|(_, b)| **b != 0.0) {
                        s += a * b * cy(i, j, c);
                    }
                }
                s
            };
            let (nk, nl) = (
                (len + 1).saturating_sub(2 * mk),
                (len + 1).saturating_sub(2 * ml),
            );
            tk += nk;
            tl += nl;
            for t in 0..nk {
                let hk = kernel(mk, t);
                for s in 0..nl {
                    let hl = kernel(ml, s);
                    let [ac, bd, ad, bc] = x.map(|c| cd(&hk, &hl, c));
                    num += ac * bd + ad * bc;
                }
            }
        }
        num / (4.0 * (mk * mk * ml * ml) as f64 * (tk * tl) as f64)
    }

    #[test]
    fn matches_the_brute_force_isserlis_sum() {
        let x = [
            Intensity { n: 1.3, q: 0.02 },
            Intensity { n: 0.7, q: 0.05 },
            Intensity { n: 0.2, q: -0.01 },
            Intensity { n: -0.1, q: 0.004 },
        ];
        let runs = [23usize, 40, 9, 23, 2];
        let ms = [1usize, 2, 3, 5, 8];
        let ec = EstimatorCovariance::new(&ms, &runs, 1.0);
        for &mk in &ms {
            for &ml in &ms {
                let want = brute(mk, ml, &runs, x);
                let got = ec.cov(mk, ml, x).unwrap();
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs().max(1e-12),
                    "m {mk} {ml}: {got} vs {want}"
                );
            }
        }
        assert_eq!(ec.sums(4, 1), None);
        // A quadratic form over the points is the sum of its covariances.
        let (u, v) = ([0.3, -1.0, 2.0], [1.5, 0.25, -0.5]);
        let sub = [2usize, 5, 8];
        let want: f64 = (0..3)
            .flat_map(|a| (0..3).map(move |b| (a, b)))
            .map(|(a, b)| u[a] * v[b] * ec.cov(sub[a], sub[b], x).unwrap())
            .sum();
        let got = ec.quadratic(&sub, &u, &v).unwrap().combine(x);
        assert!((got - want).abs() <= 1e-12 * want.abs(), "{got} vs {want}");
        assert_eq!(ec.quadratic(&[2, 4], &u, &v), None);
    }

    /// One noise alone on one long run: the variance is the overlapping estimator's of
    /// NIST SP 1065 (`AVAR^2 2 / edf`, its simple edf formulas for white FM and random-walk
    /// FM), within what those formulas approximate.
    #[test]
    fn one_noise_variance_matches_the_edf_formulas() {
        let len = 20_000usize;
        let ms = [10usize, 100, 1000];
        let ec = EstimatorCovariance::new(&ms, &[len], 1.0);
        for (alpha, c) in [
            (0, Intensity { n: 1.0, q: 0.0 }),
            (-2, Intensity { n: 0.0, q: 1.0 }),
        ] {
            for m in ms {
                let var = ec.cov(m, m, [c; 4]).unwrap(); // Var(A_aa) = Cov(A_aa, A_aa)
                let avar = c.n / m as f64 + c.q * (m as f64 / 3.0 + 1.0 / (6.0 * m as f64));
                let edf = crate::estimation::allan::edf_simple(len + 1, m, alpha).unwrap();
                let ratio = var / (avar * avar * 2.0 / edf);
                // The simple random-walk formula gives 7 % less variance than this sum at m
                // = 10 and 100 (a numpy Monte Carlo of 20,000 runs, N = 2000, m = 10:
                // 1.070 +- 0.011 of the formula, this sum 1.067).
                let tol = if alpha == 0 { 0.01 } else { 0.08 };
                assert!(
                    (ratio - 1.0).abs() < tol,
                    "alpha {alpha} m {m}: ratio {ratio}"
                );
            }
        }
    }

    /// The units: tau0 = 0.5 s with intensities per s gives the same covariance as the
    /// samples rescaled to tau0 = 1 (white variance per sample n / tau0, random-walk
    /// increment variance q tau0).
    #[test]
    fn tau0_scales_the_intensities() {
        let runs = [30usize];
        let a = EstimatorCovariance::new(&[2, 3], &runs, 0.5);
        let b = EstimatorCovariance::new(&[2, 3], &runs, 1.0);
        let c = Intensity { n: 0.8, q: 0.3 };
        let per_sample = Intensity {
            n: c.n / 0.5,
            q: c.q * 0.5,
        };
        let (x, y) = (
            a.cov(2, 3, [c; 4]).unwrap(),
            b.cov(2, 3, [per_sample; 4]).unwrap(),
        );
        assert!((x - y).abs() <= 1e-12 * y.abs(), "{x} vs {y}");
    }
}
