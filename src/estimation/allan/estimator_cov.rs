//! Covariance of overlapping Allan (co)variance *estimates* across cluster sizes, for
//! white, random-walk and flicker rate noise: how much the points of one Allan curve, and
//! of the curves of two channels, err together.
//!
//! A fit over an Allan curve with 10 points per decade takes neighbouring points as
//! independent, but the overlapping estimates at `m` and `1.26 m` share most of their
//! data. For rate random walk at 8 h of 1 Hz data the ratio `b_ij / sqrt(b_ii b_jj)` of
//! matched fits errs three times as much as the independent-point covariance says
//! (`bench/rho_b_replica.py`, a numpy replica of the online estimator's pair fit on its
//! default grid up to 1000 s, 200 seeds: spread 0.065 against 0.022; this covariance
//! predicts 0.060 without its flicker part and 0.063 with it).
//!
//! Model. Rate samples `y` at period `tau0` are white (variance `n / tau0` per sample,
//! `AVAR = n / tau`) plus a random walk (increment variance `q tau0` per step, `AVAR ~ q
//! tau / 3`) plus flicker (`AVAR = 2 ln2 / pi g`, below), Gaussian, in contiguous runs that are independent of each other. The angle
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
//! with `c_xy = n_xy / tau0 W + q_xy tau0 R + g_xy F` (in rate units; `F` below) and
//! `n(delta)` the number of term pairs of one run at lag `delta`, summed over runs.
//! Expanding the products leaves six sums per pair of cluster sizes that do not depend on the channels ([`Sums`]); a
//! channel quadruple is then a few multiplications ([`EstimatorCovariance::cov`]).
//! This is the computation behind Greenhall's edf (C. A. Greenhall, W. J. Riley,
//! "Uncertainty of stability variances based on finite differences", PTTI 2003) carried
//! to two cluster sizes and two channels; F. Vernotte et al., "Uncertainty of the Allan
//! variance: the KLT approach" (IEEE UFFC 2016) shows the same strong correlation of
//! neighbouring overlapping estimates.
//!
//! Flicker (intensity `g`, AVAR `2 ln2 / pi g`) has no finite kernel of this kind. It is
//! taken as the bank of first-order Gauss-Markov processes of [`flicker_bank`] (the
//! covariance of consecutive means `c0` at lag 0, `b phi^(|k| - 1)` beyond), so
//! `c_xy` gains `g_xy F` with `F = W * c` (a convolution), computed by a forward and a
//! backward recursion per process inside `W`'s support and in closed form beyond it,
//! where each process's part decays geometrically and the term counts are linear
//! ([`geometric`]). `W` is symmetric about `l - k` (the kernels are antisymmetric under
//! reversal), and so are `F` and `n(delta)` (a run's term counts differ by `2 (l - k)`),
//! so the two tails are equal and one is computed. Quantization is not modelled.
//!
//! Cost: per pair of cluster sizes `O((m_k + m_l) P + P^2)` for the `P` processes of the
//! bank (35 for 8 h runs) times the distinct run lengths long enough for both; for the
//! online estimator's default grid (10 per decade up to 1000 s, 28 sizes) it is computed
//! once per estimate, whatever the number of gyros (`online_retune::per_second_cost_for_16_gyros`,
//! 3000 s: the estimate for 16 gyros took 290 ms without this covariance, 309 ms with white
//! and random walk, 358-391 ms with flicker and both tails, 322 ms with one tail and the
//! process pairs once), on the identification thread.

/// The channel-free sums of one pair of cluster sizes: white x white, white x random walk,
/// random walk x random walk, and the same with flicker, already divided by `4 m_k^2
/// m_l^2 T_k T_l` and scaled by `tau0` (`1 / tau0^2`, `1`, `tau0^2`; `1 / tau0`, `tau0`,
/// `1`), so that `Cov = ww (n n) + wr (n q) + rr (q q) + wf (n g) + rf (q g) + ff (g g)`
/// per Isserlis pairing ([`Sums::combine`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    pub ww: f64,
    pub wr: f64,
    pub rr: f64,
    /// White x flicker, random walk x flicker, flicker x flicker.
    pub wf: f64,
    pub rf: f64,
    pub ff: f64,
}

impl Sums {
    /// The covariance of two channel pairs (a, b) and (c, d) from the intensities of the
    /// pairs (a, c), (b, d), (a, d), (b, c) (Isserlis: `c_ac c_bd + c_ad c_bc`).
    pub fn combine(&self, [ac, bd, ad, bc]: [Intensity; 4]) -> f64 {
        let prod = |x: Intensity, y: Intensity| {
            self.ww * x.n * y.n
                + self.wr * (x.n * y.q + x.q * y.n)
                + self.rr * x.q * y.q
                + self.wf * (x.n * y.g + x.g * y.n)
                + self.rf * (x.q * y.g + x.g * y.q)
                + self.ff * x.g * y.g
        };
        prod(ac, bd) + prod(ad, bc)
    }

    fn add_scaled(&mut self, w: f64, s: &Sums) {
        self.ww += w * s.ww;
        self.wr += w * s.wr;
        self.rr += w * s.rr;
        self.wf += w * s.wf;
        self.rf += w * s.rf;
        self.ff += w * s.ff;
    }
}

/// Intensities of one channel pair: white `n` (AVAR `n / tau`), random walk `q` (AVAR
/// `q tau / 3`) and flicker `g` (AVAR `2 ln2 / pi g`, so `g = B^2`), rate units squared
/// times s, per s, and as is.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Intensity {
    pub n: f64,
    pub q: f64,
    pub g: f64,
}

/// Processes per decade of the flicker bank.
const FLICKER_PER_DECADE: f64 = 4.0;

/// The flicker model: first-order Gauss-Markov processes with correlation times spaced
/// evenly in log, four per decade from `tau0 / 100` to `100` times the longest run, each of
/// variance `g D / pi` (`D` = ln 10 / 4, the log spacing). A superposition of relaxation
/// processes with log-uniform time constants has a 1/f spectrum between its extremes (A.
/// van der Ziel, Physica 16, 1950), and this bank's AVAR is within 1.1 % of `2 ln2 / pi
/// g` from `tau0` to a thousandth of the longest time constant (the test below; the Monte
/// Carlo of `tests/integration/online_retune.rs` draws its flicker from a bank of the same
/// construction, 0.01 s to 3e6 s, which is this one for 8 h runs).
/// Returns, per process and per unit `g`, the covariance of `tau0` means: `c0` at lag 0
/// and `b phi^(|k| - 1)` at lag `k != 0`, as `(phi, b, c0)`.
pub fn flicker_bank(longest_run: usize, tau0: f64) -> Vec<(f64, f64, f64)> {
    let d = std::f64::consts::LN_10 / FLICKER_PER_DECADE;
    let (lo, hi) = (tau0 / 100.0, 100.0 * tau0 * longest_run.max(1) as f64);
    let count = ((hi / lo).log10() * FLICKER_PER_DECADE).ceil() as usize + 1;
    (0..count)
        .map(|j| {
            let tc = lo * 10f64.powf(j as f64 / FLICKER_PER_DECADE);
            let var = d / std::f64::consts::PI;
            let x = tau0 / tc;
            let phi = (-x).exp();
            // Means over tau0 of a process of variance var and correlation time tc: the
            // variance and the lag-1 covariance.
            let c0 = 2.0 * var * (x - 1.0 + phi) / (x * x);
            let b = var * (1.0 - phi).powi(2) / (x * x);
            (phi, b, c0)
        })
        .collect()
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

/// `runs`: (length, how many runs of it); `bank`: [`flicker_bank`].
fn pair_sums(
    mk: usize,
    ml: usize,
    runs: &[(usize, usize)],
    tau0: f64,
    bank: &[(f64, f64, f64)],
) -> Sums {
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
    let count = |d: i64| -> f64 {
        both.iter()
            .map(|&(a, b, c)| (a.min(b + d) - d.max(0)).max(0) * c)
            .sum::<i64>() as f64
    };
    let span = (hi - lo + 1) as usize;
    let wi: Vec<i64> = (lo..=hi).map(w).collect();
    let wv: Vec<f64> = wi.iter().map(|&v| v as f64).collect();
    // Flicker: F(delta) = sum_p [c0_p W(delta) + b_p sum_{j != delta} W(j)
    // phi_p^(|delta - j| - 1)], the sums over j < delta and j > delta by a forward and a
    // backward recursion; beyond [lo, hi] each process's part decays as phi_p per step.
    let mut fl = vec![0.0f64; span];
    let mut tails: Vec<(f64, f64)> = Vec::new(); // (phi, value at hi + 1)
    let mut fwd = vec![0.0f64; span];
    for &(phi, b, c0) in bank {
        // fwd[i] = sum_{j < i} W(j) phi^(i - 1 - j)
        let mut acc = 0.0;
        for (f, &wd) in fwd.iter_mut().zip(&wv) {
            *f = acc;
            acc = wd + phi * acc;
        }
        let right = acc; // at hi + 1
        let mut back = 0.0; // sum_{j > i} W(j) phi^(j - i - 1)
        for i in (0..span).rev() {
            fl[i] += c0 * wv[i] + b * (fwd[i] + back);
            back = wv[i] + phi * back;
        }
        tails.push((phi, b * right));
    }
    let (mut r_prev, mut r) = (0i128, 0i128); // R(lo - 1), R(lo)
    let mut s = Sums::default();
    for (i, d) in (lo..=hi).enumerate() {
        let wd = wv[i];
        let c = count(d);
        if c > 0.0 {
            let (rf, ff) = (r as f64, fl[i]);
            s.ww += c * wd * wd;
            s.wr += c * wd * rf;
            s.rr += c * rf * rf;
            s.wf += c * wd * ff;
            s.rf += c * rf * ff;
            s.ff += c * ff * ff;
        }
        // R(d + 1) = 2 R(d) - R(d - 1) - W(d).
        let next = 2 * r - r_prev - wi[i] as i128;
        (r_prev, r) = (r, next);
    }
    // Flicker beyond [lo, hi] (only ff: W and R are zero there): there it is `sum_p v_p
    // phi_p^j` at `j` steps past the edge, and the term counts are linear in `j` in at
    // most two pieces per run length, so `sum_j n(j) F(j)^2` is a sum over process pairs
    // of geometric sums in closed form ([`geometric`]).
    // The right tail only, doubled: the left one mirrors it (module doc).
    let edge: Vec<(f64, f64)> = tails.into_iter().filter(|&(_, v)| v != 0.0).collect();
    // Pieces (A + B j over j1..=j2) of n(delta) with delta = hi + 1 + j (delta >= 0:
    // n = min(a - delta, b), zero from a on).
    let d0 = hi + 1;
    let mut pieces: Vec<(f64, f64, i64, i64)> = Vec::new();
    for &(a, b, c) in &both {
        let c = c as f64;
        if a - b >= d0 {
            pieces.push((c * b as f64, 0.0, 0, a - b - d0));
        }
        let (s0, s1) = ((a - b + 1).max(d0), a - 1);
        if s1 >= s0 {
            // a - delta = a - d0 - j
            pieces.push((c * (a - d0) as f64, -c, s0 - d0, s1 - d0));
        }
    }
    for (ip, &(pp, vp)) in edge.iter().enumerate() {
        for (iq, &(pq, vq)) in edge.iter().enumerate().skip(ip) {
            let r = pp * pq;
            let t: f64 = pieces
                .iter()
                .map(|&(a0, a1, j1, j2)| {
                    let (g0, g1) = geometric(r, j1, j2);
                    a0 * g0 + a1 * g1
                })
                .sum();
            // Both tails; both orders of an unequal pair.
            let twice = if ip == iq { 2.0 } else { 4.0 };
            s.ff += twice * vp * vq * t;
        }
    }
    let (fk, fm) = (mk as f64, ml as f64);
    let norm = 4.0 * fk * fk * fm * fm * total_k as f64 * total_l as f64;
    Sums {
        ww: s.ww / norm / (tau0 * tau0),
        wr: s.wr / norm,
        rr: s.rr / norm * tau0 * tau0,
        wf: s.wf / norm / tau0,
        rf: s.rf / norm * tau0,
        ff: s.ff / norm,
    }
}

/// `(sum r^j, sum j r^j)` over `j1..=j2` (`0 <= r < 1`, `0 <= j1`): term by term for
/// short ranges, else in closed form, with `expm1` where `r` is near 1 and a Taylor series
/// in `n ln r` (below 2e-4) where even that would cancel.
fn geometric(r: f64, j1: i64, j2: i64) -> (f64, f64) {
    if j2 < j1 || r <= 0.0 {
        return if r <= 0.0 && j1 == 0 && j2 >= 0 {
            (1.0, 0.0)
        } else {
            (0.0, 0.0)
        };
    }
    let n = (j2 - j1 + 1) as f64;
    let base = r.powi(j1.min(i32::MAX as i64) as i32);
    if j2 - j1 < 256 {
        let (mut g0, mut g1, mut p) = (0.0, 0.0, base);
        for j in j1..=j2 {
            g0 += p;
            g1 += j as f64 * p;
            p *= r;
        }
        return (g0, g1);
    }
    // sum_{i < n} r^i and sum_{i < n} i r^i, then shifted by j1.
    let l = r.ln(); // < 0
    let one_minus_rn = -(n * l).exp_m1();
    let one_minus_r = -l.exp_m1();
    let s0 = one_minus_rn / one_minus_r;
    let s1 = if -l * n > 2e-4 {
        // r (1 - n r^(n-1) + (n-1) r^n) / (1-r)^2 = (r / (1 - r)) (s0 - n r^(n-1))
        r / one_minus_r * (s0 - n * ((n - 1.0) * l).exp())
    } else {
        // sum i e^(l i) = A1 + l A2 + l^2 A3 / 2 (relative error below (n l)^3 / 15).
        let a1 = n * (n - 1.0) / 2.0;
        let a2 = (n - 1.0) * n * (2.0 * n - 1.0) / 6.0;
        let a3 = a1 * a1;
        a1 + l * a2 + l * l * a3 / 2.0
    };
    (base * s0, base * (j1 as f64 * s0 + s1))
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
        let bank = flicker_bank(runs.last().map_or(0, |r| r.0), tau0);
        let l = ms.len();
        let mut sums = vec![Sums::default(); l * l];
        for a in 0..l {
            for b in a..l {
                let s = if ms[a] == 0 || ms[b] == 0 {
                    Sums::default()
                } else {
                    pair_sums(ms[a], ms[b], &runs, tau0, &bank)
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
                out.add_scaled(u[a] * v[b], &self.sums[ia * l + ib]);
            }
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bank's covariance of means at lag `k`, per unit g.
    fn bank_cov(bank: &[(f64, f64, f64)], k: usize) -> f64 {
        bank.iter()
            .map(|&(phi, b, c0)| {
                if k == 0 {
                    c0
                } else {
                    b * phi.powi(k as i32 - 1)
                }
            })
            .sum()
    }

    /// Brute force: the explicit covariance of the second differences of every run, from
    /// the samples' covariance (white: identity; random walk: `min(t, s) + 1`; flicker:
    /// the bank's covariance at every lag), and Isserlis over every pair of terms.
    fn brute(mk: usize, ml: usize, runs: &[usize], x: [Intensity; 4]) -> f64 {
        let longest = runs.iter().copied().max().unwrap_or(0);
        let bank = flicker_bank(longest, 1.0);
        let table: Vec<f64> = (0..=longest).map(|k| bank_cov(&bank, k)).collect();
        let flick = |k: usize| table[k];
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
                white + c.q * (i.min(j) + 1) as f64 + c.g * flick(i.abs_diff(j))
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
            Intensity {
                n: 1.3,
                q: 0.02,
                g: 0.4,
            },
            Intensity {
                n: 0.7,
                q: 0.05,
                g: 0.9,
            },
            Intensity {
                n: 0.2,
                q: -0.01,
                g: -0.2,
            },
            Intensity {
                n: -0.1,
                q: 0.004,
                g: 0.05,
            },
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
        // A run long enough for the tails' closed forms (pieces of 256 lags and more).
        let long = EstimatorCovariance::new(&[1, 2, 3], &[300, 290], 1.0);
        for (mk, ml) in [(1usize, 1usize), (1, 3), (3, 2)] {
            let want = brute(mk, ml, &[300, 290], x);
            let got = long.cov(mk, ml, x).unwrap();
            assert!(
                (got - want).abs() <= 1e-11 * want.abs(),
                "long runs, m {mk} {ml}: {got} vs {want}"
            );
        }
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
            (
                0,
                Intensity {
                    n: 1.0,
                    ..Default::default()
                },
            ),
            (
                -2,
                Intensity {
                    q: 1.0,
                    ..Default::default()
                },
            ),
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
    /// increment variance q tau0, flicker as is).
    #[test]
    fn tau0_scales_the_intensities() {
        let runs = [30usize];
        let a = EstimatorCovariance::new(&[2, 3], &runs, 0.5);
        let b = EstimatorCovariance::new(&[2, 3], &runs, 1.0);
        // Flicker's bank is in units of tau0 too, and its g is a variance per sample.
        let c = Intensity {
            n: 0.8,
            q: 0.3,
            g: 0.7,
        };
        let per_sample = Intensity {
            n: c.n / 0.5,
            q: c.q * 0.5,
            g: c.g,
        };
        let (x, y) = (
            a.cov(2, 3, [c; 4]).unwrap(),
            b.cov(2, 3, [per_sample; 4]).unwrap(),
        );
        assert!((x - y).abs() <= 1e-12 * y.abs(), "{x} vs {y}");
    }

    /// The flicker bank is 1/f noise where the estimator uses it: its AVAR (from the
    /// closed-form autocorrelation of the second-difference kernel, `2m - 3|d|` up to `m`,
    /// `|d| - 2m` beyond) is `2 ln2 / pi` per unit `g` to 1.2 % from 1 s to 1000 s for
    /// runs of 8 h (1.09 % at 1 s, the worst).
    #[test]
    fn the_flicker_bank_has_a_flat_allan_floor() {
        let bank = flicker_bank(28_800, 1.0);
        let c = |k: usize| bank_cov(&bank, k);
        let floor = 2.0 * std::f64::consts::LN_2 / std::f64::consts::PI;
        for m in [1usize, 3, 10, 100, 1000] {
            let w = |d: usize| -> f64 {
                let (m, d) = (m as f64, d as f64);
                if d <= m {
                    2.0 * m - 3.0 * d
                } else {
                    d - 2.0 * m
                }
            };
            let e: f64 = c(0) * w(0) + 2.0 * (1..2 * m).map(|d| w(d) * c(d)).sum::<f64>();
            let avar = e / (2.0 * (m * m) as f64);
            assert!(
                (avar / floor - 1.0).abs() < 0.012,
                "m {m}: {}",
                avar / floor
            );
        }
    }

    /// The closed forms of [`geometric`] against the sum term by term, r near 1 included.
    #[test]
    fn geometric_sums_match_the_plain_sum() {
        for r in [0.0, 0.3, 0.99, 0.9999, 1.0 - 1e-7, 1.0 - 1e-11] {
            for (j1, j2) in [(0i64, 0i64), (0, 10), (3, 300), (7, 5000), (100, 40_000)] {
                let (g0, g1) = geometric(r, j1, j2);
                let (mut w0, mut w1) = (0.0f64, 0.0f64);
                for j in j1..=j2 {
                    let p = if r == 0.0 && j == 0 {
                        1.0
                    } else {
                        r.powi(j as i32)
                    };
                    w0 += p;
                    w1 += j as f64 * p;
                }
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-300);
                assert!(
                    close(g0, w0) && close(g1, w1),
                    "r {r} {j1}..={j2}: {g0} {g1} vs {w0} {w1}"
                );
            }
        }
    }
}
