//! Angle ("phase") from rate samples, and the finite differences of angle that every
//! Allan-type statistic is built from.
//!
//! Angle `x_k = x_{k-1} + tau0 y_k` grows without bound on a biased gyro; its second
//! difference over a cluster is tiny by comparison. Two representations keep it exact:
//! - The batch path ([`phase_from_rate`]) removes the mean rate first: it stores
//!   `x_k = sum_{i<=k} (tau0 y_i - c)` with `c = tau0 mean(y)`, which has the same second
//!   and third differences as the true angle (a linear angle has none). The running sum is
//!   kept as `hi + lo` (TwoDiff for each increment, TwoSum into `hi`, the errors summed in
//!   `lo`) and rounded to one `f64` per point, so each point carries one rounding of the
//!   *residual* angle `|x_k|`, not of the full angle. Its condition number
//!   `kappa = eps max|x_k| / rms(d2 at m = 1)` bounds the per-term relative error;
//!   the batch code falls back to the compensated representation below when it is large.
//! - The streaming path and the fallback keep each angle as `hi + lo` with `hi = fl(x)` and
//!   `lo` the exact rounding error (Knuth TwoSum), and take differences as
//!   `(hi_a - hi_b) + (lo_a - lo_b)`, so long runs keep full precision.

use std::sync::{Mutex, PoisonError};

use super::parallel::run_tasks;

/// One angle value as an unevaluated sum `hi + lo` (rad, or s for clock phase).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Angle {
    pub hi: f64,
    pub lo: f64,
}

impl Angle {
    /// `self + inc` with the rounding error carried in `lo` (TwoSum).
    #[inline]
    pub fn add(self, inc: f64) -> Angle {
        let s = self.hi + inc;
        let bb = s - self.hi;
        let err = (self.hi - (s - bb)) + (inc - bb);
        let lo = self.lo + err;
        // Renormalise so that |lo| stays below ulp(hi).
        let hi2 = s + lo;
        let lo2 = lo - (hi2 - s);
        Angle { hi: hi2, lo: lo2 }
    }

    /// `self - other`, accurate when the two are close.
    #[inline]
    pub fn sub(self, other: Angle) -> f64 {
        (self.hi - other.hi) + (self.lo - other.lo)
    }
}

/// Integrate rate samples into angle with a leading zero: `M` samples give `M + 1` points.
pub(crate) fn integrate_rate(rate: &[f64], tau0: f64) -> Vec<Angle> {
    let mut out = Vec::with_capacity(rate.len() + 1);
    let mut x = Angle::default();
    out.push(x);
    for &y in rate {
        x = x.add(tau0 * y);
        out.push(x);
    }
    out
}

/// Samples per integration chain of [`phase_from_rate`]; fixed, so that the phase does
/// not depend on the thread count.
pub(crate) const PHASE_SUB: usize = 1 << 15;

/// Chains integrated side by side by one thread (independent dependency chains: the
/// TwoSum of one sample needs the running sum of the previous one).
const CHAINS: usize = 8;

/// Groups of [`CHAINS`] chains per task of [`run_tasks`] (2^20 samples per task).
const TASK_GROUPS: usize = 4;

/// TwoSum: `a + b = s + e` exactly.
#[inline(always)]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// Sum of two unevaluated sums `hi + lo`, renormalised.
#[inline]
fn dd_add(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let (s, e) = two_sum(a.0, b.0);
    two_sum(s, e + a.1 + b.1)
}

/// Lanes of [`chunk_sum`].
const SUM_LANES: usize = 8;

/// `sum tau0 y` over a chain as an unevaluated `hi + lo`: [`SUM_LANES`] interleaved
/// TwoSum chains (vectorised), combined at the end. `hi + lo` is not finite if a sample
/// is not (or the sum overflows).
fn chunk_sum_impl(rate: &[f64], tau0: f64) -> (f64, f64) {
    let (mut hi, mut lo) = ([0.0f64; SUM_LANES], [0.0f64; SUM_LANES]);
    let quads = rate.chunks_exact(SUM_LANES);
    let rest = quads.remainder();
    for q in quads {
        for l in 0..SUM_LANES {
            let (s, e) = two_sum(hi[l], tau0 * q[l]);
            hi[l] = s;
            lo[l] += e;
        }
    }
    fold_lanes(&hi, &lo, rest, tau0)
}

/// Adds the lanes' double-double sums in lane order, then the remainder samples.
fn fold_lanes(hi: &[f64], lo: &[f64], rest: &[f64], tau0: f64) -> (f64, f64) {
    let mut acc = (0.0, 0.0);
    for (&h, &l) in hi.iter().zip(lo) {
        acc = dd_add(acc, (h, l));
    }
    for &y in rest {
        acc = dd_add(acc, (tau0 * y, 0.0));
    }
    acc
}

/// [`chunk_sum_impl`] with AVX2 vectors: lane `l` of the two vectors is lane `l` of
/// the portable code and every operation is the same (Rust never contracts a multiply and
/// an add), so the result is bit-identical.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_sum_avx2(rate: &[f64], tau0: f64) -> (f64, f64) {
    use std::arch::x86_64::*;
    let t = _mm256_set1_pd(tau0);
    let (mut h0, mut h1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let (mut l0, mut l1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let octs = rate.chunks_exact(SUM_LANES);
    let rest = octs.remainder();
    let two_sum_v = |h: __m256d, b: __m256d| {
        let s = _mm256_add_pd(h, b);
        let bb = _mm256_sub_pd(s, h);
        let e = _mm256_add_pd(_mm256_sub_pd(h, _mm256_sub_pd(s, bb)), _mm256_sub_pd(b, bb));
        (s, e)
    };
    for q in octs {
        #[allow(unsafe_code)]
        // SAFETY: `q` has SUM_LANES = 8 elements: two unaligned loads of 4.
        let (y0, y1) = unsafe {
            (
                _mm256_loadu_pd(q.as_ptr()),
                _mm256_loadu_pd(q.as_ptr().add(4)),
            )
        };
        let (s0, e0) = two_sum_v(h0, _mm256_mul_pd(t, y0));
        let (s1, e1) = two_sum_v(h1, _mm256_mul_pd(t, y1));
        (h0, h1) = (s0, s1);
        l0 = _mm256_add_pd(l0, e0);
        l1 = _mm256_add_pd(l1, e1);
    }
    let (mut hi, mut lo) = ([0.0f64; SUM_LANES], [0.0f64; SUM_LANES]);
    #[allow(unsafe_code)]
    // SAFETY: `hi` and `lo` have 8 elements: two unaligned stores of 4 each.
    unsafe {
        _mm256_storeu_pd(hi.as_mut_ptr(), h0);
        _mm256_storeu_pd(hi.as_mut_ptr().add(4), h1);
        _mm256_storeu_pd(lo.as_mut_ptr(), l0);
        _mm256_storeu_pd(lo.as_mut_ptr().add(4), l1);
    }
    fold_lanes(&hi, &lo, rest, tau0)
}

/// [`chunk_sum_impl`] on the widest vectors the CPU has.
fn chunk_sum(rate: &[f64], tau0: f64) -> (f64, f64) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: the CPU reports AVX2, the only feature `chunk_sum_avx2` enables.
        return unsafe { chunk_sum_avx2(rate, tau0) };
    }
    chunk_sum_impl(rate, tau0)
}

/// State of one integration chain: the running mean-removed phase `hi + lo`, the
/// mean-removed increment of the previous sample, `max |x|` and the sum of squared
/// differences of consecutive increments (the second difference at m = 1).
#[derive(Debug, Clone, Copy)]
struct Chain {
    hi: f64,
    lo: f64,
    prev: f64,
    amax: f64,
    d1_sq: f64,
}

impl Chain {
    /// One sample `y`: returns the rounded phase point.
    #[inline(always)]
    fn step(&mut self, y: f64, tau0: f64, c: f64) -> f64 {
        let inc = tau0 * y;
        // TwoDiff: inc - c = s + e exactly.
        let s = inc - c;
        let bb = s - inc;
        let e = (inc - (s - bb)) + (-c - bb);
        // TwoSum: hi + s = t + err exactly.
        let (t, err) = two_sum(self.hi, s);
        self.hi = t;
        self.lo += err + e;
        let x = self.hi + self.lo;
        self.amax = self.amax.max(x.abs());
        let d = s - self.prev;
        self.d1_sq += d * d;
        self.prev = s;
        x
    }
}

/// Integrates [`CHAINS`] chains of `sub` samples each side by side: chain `l` is
/// `rate[l sub..][..sub]` into `out[l sub..][..sub]` from `chains[l]`.
fn phase_chains_scalar(
    rate: &[f64],
    out: &mut [f64],
    sub: usize,
    tau0: f64,
    c: f64,
    chains: &mut [Chain; CHAINS],
) {
    let r: [&[f64]; CHAINS] = std::array::from_fn(|l| &rate[l * sub..(l + 1) * sub]);
    let mut it = out.chunks_exact_mut(sub);
    let o: [&mut [f64]; CHAINS] = std::array::from_fn(|_| it.next().unwrap_or_default());
    for k in 0..sub {
        for l in 0..CHAINS {
            o[l][k] = chains[l].step(r[l][k], tau0, c);
        }
    }
}

/// Four chains of [`Chain::step`] in the lanes of AVX2 vectors (bit-identical: the same
/// operations per lane; `max` differs from `f64::max` only for NaN, which a finite sum
/// excludes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn phase_chains4_avx2(r: [&[f64]; 4], o: [&mut [f64]; 4], tau0: f64, c: f64, ch: &mut [Chain]) {
    use std::arch::x86_64::*;
    let get = |f: fn(&Chain) -> f64| _mm256_set_pd(f(&ch[3]), f(&ch[2]), f(&ch[1]), f(&ch[0]));
    let (mut hi, mut lo, mut prev) = (get(|s| s.hi), get(|s| s.lo), get(|s| s.prev));
    let (mut amax, mut d1) = (get(|s| s.amax), get(|s| s.d1_sq));
    let (tv, cv, ncv) = (_mm256_set1_pd(tau0), _mm256_set1_pd(c), _mm256_set1_pd(-c));
    let sign = _mm256_set1_pd(-0.0);
    let [o0, o1, o2, o3] = o;
    let ins = r[0].iter().zip(r[1]).zip(r[2]).zip(r[3]);
    let outs = o0
        .iter_mut()
        .zip(o1.iter_mut())
        .zip(o2.iter_mut())
        .zip(o3.iter_mut());
    let mut tmp = [0.0f64; 4];
    for ((((y0, y1), y2), y3), (((p0, p1), p2), p3)) in ins.zip(outs) {
        let y = _mm256_set_pd(*y3, *y2, *y1, *y0);
        let inc = _mm256_mul_pd(tv, y);
        let s = _mm256_sub_pd(inc, cv);
        let bb = _mm256_sub_pd(s, inc);
        let e = _mm256_add_pd(
            _mm256_sub_pd(inc, _mm256_sub_pd(s, bb)),
            _mm256_sub_pd(ncv, bb),
        );
        let t = _mm256_add_pd(hi, s);
        let bb2 = _mm256_sub_pd(t, hi);
        let err = _mm256_add_pd(
            _mm256_sub_pd(hi, _mm256_sub_pd(t, bb2)),
            _mm256_sub_pd(s, bb2),
        );
        hi = t;
        lo = _mm256_add_pd(lo, _mm256_add_pd(err, e));
        let x = _mm256_add_pd(hi, lo);
        amax = _mm256_max_pd(amax, _mm256_andnot_pd(sign, x));
        let d = _mm256_sub_pd(s, prev);
        d1 = _mm256_add_pd(d1, _mm256_mul_pd(d, d));
        prev = s;
        #[allow(unsafe_code)]
        // SAFETY: `tmp` has 4 elements.
        unsafe {
            _mm256_storeu_pd(tmp.as_mut_ptr(), x)
        };
        (*p0, *p1, *p2, *p3) = (tmp[0], tmp[1], tmp[2], tmp[3]);
    }
    let mut put = |v: __m256d, f: fn(&mut Chain) -> &mut f64| {
        #[allow(unsafe_code)]
        // SAFETY: `tmp` has 4 elements.
        unsafe {
            _mm256_storeu_pd(tmp.as_mut_ptr(), v)
        };
        for (s, &t) in ch.iter_mut().zip(&tmp) {
            *f(s) = t;
        }
    };
    put(hi, |s| &mut s.hi);
    put(lo, |s| &mut s.lo);
    put(prev, |s| &mut s.prev);
    put(amax, |s| &mut s.amax);
    put(d1, |s| &mut s.d1_sq);
}

/// [`phase_chains_scalar`] on AVX2 vectors where the CPU has them (same result).
fn phase_chains(
    rate: &[f64],
    out: &mut [f64],
    sub: usize,
    tau0: f64,
    c: f64,
    chains: &mut [Chain; CHAINS],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        for (q, ch) in chains.chunks_mut(4).enumerate() {
            let base = 4 * q * sub;
            let r: [&[f64]; 4] = std::array::from_fn(|l| &rate[base + l * sub..][..sub]);
            let mut it = out[base..base + 4 * sub].chunks_exact_mut(sub);
            let o: [&mut [f64]; 4] = std::array::from_fn(|_| it.next().unwrap_or_default());
            #[allow(unsafe_code)]
            // SAFETY: the CPU reports AVX2, the only feature `phase_chains4_avx2` enables.
            unsafe {
                phase_chains4_avx2(r, o, tau0, c, ch)
            };
        }
        return;
    }
    phase_chains_scalar(rate, out, sub, tau0, c, chains);
}

/// Points kept per decimated phase point: [`RatePhase::dec`] holds `x_0, x_D, x_2D, ...`.
pub(crate) const DECIMATION: usize = 8;

/// The batch phase of rate data.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RatePhase {
    /// Mean-removed phase `x_0..x_M`.
    pub x: Vec<f64>,
    /// Every [`DECIMATION`]-th point of `x` (`dec[j] = x[j D]`), gathered while each block
    /// of `x` is still in cache; the noise identification at large m reads it.
    pub dec: Vec<f64>,
    /// Condition number of the rounded points (see the module doc).
    pub kappa: f64,
}

/// Mean-removed angle of rate samples (see the module doc): `M` samples give `M + 1`
/// points with `x_0 = 0`, with its decimation and the condition number `kappa` of the
/// rounded points; `None` if the sum of the increments is not finite (a non-finite
/// sample, or overflow).
///
/// Two passes over fixed chains of [`PHASE_SUB`] samples, in tasks of [`run_tasks`] on
/// up to `threads` threads: the compensated sum of every chain gives the mean `c` and, as
/// exact `hi + lo` prefix sums of `sum (tau0 y - c)`, the phase at the start of every
/// chain; then every chain is integrated from its start, [`CHAINS`] of them side by side.
/// The result does not depend on `threads`.
pub(crate) fn phase_from_rate(rate: &[f64], tau0: f64, threads: usize) -> Option<RatePhase> {
    phase_chunked(rate, tau0, threads, PHASE_SUB)
}

/// [`phase_from_rate`] with chains of `sub` samples.
fn phase_chunked(rate: &[f64], tau0: f64, threads: usize, sub: usize) -> Option<RatePhase> {
    let sub = sub.max(1);
    let per_task = sub * CHAINS * TASK_GROUPS;
    let pieces: Vec<&[f64]> = rate.chunks(per_task).collect();
    let sums: Vec<(f64, f64)> = run_tasks(&pieces, threads, |r| {
        r.chunks(sub)
            .map(|c| chunk_sum(c, tau0))
            .collect::<Vec<_>>()
    })
    .into_iter()
    .flatten()
    .collect();
    let total = sums.iter().fold((0.0, 0.0), |a, &b| dd_add(a, b));
    if !(total.0 + total.1).is_finite() {
        return None;
    }
    let c = (total.0 + total.1) / rate.len().max(1) as f64;
    // Phase before each chain: prefix sums of S_j - n_j c, n_j c = p + pe exactly.
    let mut starts = Vec::with_capacity(sums.len());
    let mut x = (0.0, 0.0);
    for (r, &s) in rate.chunks(sub).zip(&sums) {
        starts.push(x);
        let n = r.len() as f64;
        let p = n * c;
        let pe = n.mul_add(c, -p);
        x = dd_add(x, dd_add(s, (-p, -pe)));
    }
    let chain_at = |j: usize| {
        let first = j * sub;
        Chain {
            hi: starts[j].0,
            lo: starts[j].1,
            // The first sample of the run has no predecessor: its term is s - s = 0.
            prev: tau0 * rate[first.saturating_sub(1)] - c,
            amax: 0.0,
            d1_sq: 0.0,
        }
    };
    let mut out = vec![0.0f64; rate.len() + 1];
    let tasks: Vec<(usize, Mutex<&mut [f64]>)> = out[1..]
        .chunks_mut(per_task)
        .map(Mutex::new)
        .enumerate()
        .collect();
    let stats = run_tasks(&tasks, threads, |(t, slot)| {
        let mut o = slot.lock().unwrap_or_else(PoisonError::into_inner);
        let (mut amax, mut d1_sq) = (0.0f64, 0.0f64);
        let base = t * per_task;
        let (r_task, o_task) = (pieces[*t], &mut **o);
        let group = sub * CHAINS;
        // Local index of the first point x_{jD} of the task (o_task[i] is x_{1 + base + i}).
        let first = (DECIMATION - (1 + base) % DECIMATION) % DECIMATION;
        let mut dec = Vec::with_capacity(r_task.len() / DECIMATION + 1);
        for (g, (rg, og)) in r_task
            .chunks(group)
            .zip(o_task.chunks_mut(group))
            .enumerate()
        {
            let j0 = (base + g * group) / sub;
            if rg.len() == group {
                let mut ch: [Chain; CHAINS] = std::array::from_fn(|l| chain_at(j0 + l));
                phase_chains(rg, og, sub, tau0, c, &mut ch);
                for s in &ch {
                    amax = amax.max(s.amax);
                    d1_sq += s.d1_sq;
                }
            } else {
                for (l, (rc, oc)) in rg.chunks(sub).zip(og.chunks_mut(sub)).enumerate() {
                    let mut s = chain_at(j0 + l);
                    for (o, &y) in oc.iter_mut().zip(rc) {
                        *o = s.step(y, tau0, c);
                    }
                    amax = amax.max(s.amax);
                    d1_sq += s.d1_sq;
                }
            }
            let lo = g * group;
            let from = (first + DECIMATION - lo % DECIMATION) % DECIMATION;
            dec.extend(og.iter().skip(from).step_by(DECIMATION));
        }
        (amax, d1_sq, dec)
    });
    drop(tasks);
    let amax = stats.iter().fold(0.0f64, |a, s| a.max(s.0));
    let d1_sq: f64 = stats.iter().map(|s| s.1).sum();
    let mut dec = Vec::with_capacity(rate.len() / DECIMATION + 1);
    dec.push(out[0]);
    for s in &stats {
        dec.extend_from_slice(&s.2);
    }
    let rms_d1 = (d1_sq / (rate.len().saturating_sub(1).max(1)) as f64).sqrt();
    let kappa = if amax == 0.0 {
        0.0
    } else if rms_d1 > 0.0 {
        f64::EPSILON * amax / rms_d1
    } else {
        f64::INFINITY
    };
    Some(RatePhase { x: out, dec, kappa })
}

/// Second difference `x_{k+2m} - 2 x_{k+m} + x_k` from the three angles.
#[inline]
pub(crate) fn diff2(x0: Angle, x1: Angle, x2: Angle) -> f64 {
    x2.sub(x1) - x1.sub(x0)
}

/// Third difference `x_{k+3m} - 3 x_{k+2m} + 3 x_{k+m} - x_k` from the four angles.
#[inline]
pub(crate) fn diff3(x0: Angle, x1: Angle, x2: Angle, x3: Angle) -> f64 {
    let d1 = x1.sub(x0);
    let d2 = x2.sub(x1);
    let d3 = x3.sub(x2);
    (d3 - d2) - (d2 - d1)
}

/// Compensated sum (TwoSum error accumulation; as accurate as Kahan–Neumaier).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct KahanSum {
    sum: f64,
    comp: f64,
}

impl KahanSum {
    /// Add `v`, carrying the exact rounding error (branch-free TwoSum).
    #[inline]
    pub fn add(&mut self, v: f64) {
        let t = self.sum + v;
        let bp = t - self.sum;
        self.comp += (self.sum - (t - bp)) + (v - bp);
        self.sum = t;
    }

    #[inline]
    pub fn value(&self) -> f64 {
        self.sum + self.comp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compensated_integration_keeps_small_differences() {
        // Large constant rate plus a tiny alternating part: the second difference at m = 1
        // is +-2e-11 (up to the rounding of each increment tau0*y, ~2e-15) however large the
        // angle gets; plain f64 integration would be off by ulp(2e6) ~ 5e-10.
        let n = 200_000;
        let rate: Vec<f64> = (0..n)
            .map(|k| 1.0e3 + if k % 2 == 0 { 1e-9 } else { -1e-9 })
            .collect();
        let x = integrate_rate(&rate, 0.01);
        let d = diff2(x[n - 2], x[n - 1], x[n]);
        assert!((d.abs() - 2e-11).abs() < 1e-14, "d = {d}");
        // The mean-removed f64 phase keeps them too, and is well conditioned.
        let RatePhase { x: p, kappa, .. } = phase_from_rate(&rate, 0.01, 1).unwrap();
        assert_eq!(p.len(), n + 1);
        let d = (p[n] - p[n - 1]) - (p[n - 1] - p[n - 2]);
        assert!((d.abs() - 2e-11).abs() < 1e-14, "d = {d}");
        assert!(kappa < 1e-12, "kappa = {kappa}");
        // A pure rate ramp: the residual angle is a parabola of ~eps M^2 / 8 relative size
        // against the constant second difference, and kappa says so.
        let ramp: Vec<f64> = (0..n).map(|k| 1e-3 * k as f64).collect();
        let kappa = phase_from_rate(&ramp, 0.01, 1).unwrap().kappa;
        let expect = f64::EPSILON * (n as f64).powi(2) / 8.0;
        assert!(
            (kappa / expect - 1.0).abs() < 0.01,
            "kappa = {kappa} vs {expect}"
        );
    }

    #[test]
    fn chunked_phase_keeps_the_exact_differences_for_any_threads() {
        // Biased rate with a small pseudo-random part, several ragged chunks: the second
        // differences of the chunked phase must equal the exact ones,
        // `sum_{j<m} (inc_{k+m+j} - inc_{k+j})` with `inc = tau0 y` (each difference of two
        // close increments is exact), to rounding of the small residual phase.
        let n = 10_007;
        let mut rng = crate::sim::rng::Stream::new(0x2545_F491_4F6C_DD1D, 0);
        let rate: Vec<f64> = (0..n)
            .map(|_| 1.0e3 + 1e-6 * (rng.uniform() - 0.5))
            .collect();
        let inc: Vec<f64> = rate.iter().map(|y| 0.01 * y).collect();
        // Chains of 1000 (one group of side-by-side chains, then single ones) and of 100
        // (several tasks).
        let one_all = phase_chunked(&rate, 0.01, 1, 1000).unwrap();
        let small_all = phase_chunked(&rate, 0.01, 1, 100).unwrap();
        for threads in [2, 3] {
            assert_eq!(phase_chunked(&rate, 0.01, threads, 1000).unwrap(), one_all);
            assert_eq!(phase_chunked(&rate, 0.01, threads, 100).unwrap(), small_all);
        }
        // The decimation is every DECIMATION-th point, whatever the chain length.
        for sub in [1000, 100, 7] {
            let p = phase_chunked(&rate, 0.01, 2, sub).unwrap();
            let want: Vec<f64> = p.x.iter().step_by(DECIMATION).copied().collect();
            assert_eq!(p.dec, want, "sub {sub}");
        }
        let (one, small) = (one_all.x, small_all.x);
        let amax = one.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (a, b) in one.iter().zip(&small) {
            assert!((a - b).abs() <= 1e-12 * amax, "{a} vs {b}");
        }
        assert_eq!(one.len(), n + 1);
        assert_eq!(one[0], 0.0);
        for m in [1usize, 37, 999, 1000, 2100] {
            let (mut worst, mut ss) = (0.0f64, 0.0f64);
            for k in 0..=n - 2 * m {
                let want: f64 = (0..m).map(|j| inc[k + m + j] - inc[k + j]).sum();
                let got = (one[k + 2 * m] - one[k + m]) - (one[k + m] - one[k]);
                worst = worst.max((got - want).abs());
                ss += want * want;
            }
            let rms = (ss / (n + 1 - 2 * m) as f64).sqrt();
            assert!(worst < 1e-9 * rms, "m {m}: worst {worst:e} vs rms {rms:e}");
        }
        // A non-finite sample makes the sum non-finite.
        let mut bad = rate.clone();
        bad[5000] = f64::NAN;
        assert!(phase_chunked(&bad, 0.01, 2, 1000).is_none());
    }

    #[test]
    fn kahan_sum_is_exact_for_a_hard_case() {
        let mut s = KahanSum::default();
        for v in [1.0, 1e100, 1.0, -1e100] {
            s.add(v);
        }
        assert_eq!(s.value(), 2.0);
    }
}
