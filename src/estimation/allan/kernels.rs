//! Inner loops of the batch deviations: sums of squared differences of angle, over a
//! plain `f64` phase array (see [`super::integrate::phase_from_rate`]) or, for
//! ill-conditioned runs, over the compensated `hi + lo` angle.
//!
//! Terms (angle points `x`, cluster size `m`):
//! - second difference `d2_k = (x_{k+2m} - x_{k+m}) - (x_{k+m} - x_k)` (ADEV, OADEV, MDEV);
//! - third difference `d3_k = ((x_{k+3m} - x_{k+2m}) - (x_{k+2m} - x_{k+m})) -
//!   ((x_{k+2m} - x_{k+m}) - (x_{k+m} - x_k))` (HDEV, OHDEV).
//!
//! The overlapping statistics (every k) dominate the cost, `N` terms per tau. They are
//! summed block by block for every cluster size at once ([`overlapping_sums`]): a block of
//! [`BLOCK`] consecutive k touches the regions `x[k0 + j m ..][..BLOCK]`, and on an octave
//! grid the region at offset `2m` of one tau is the region at offset `m` of the next, so each
//! block is read from memory about once per distinct offset instead of three times per tau.
//! Inside a block the squares go to [`LANES`] independent accumulators (the compiler turns
//! them into SIMD), and block sums are added in block order. All terms are positive, so the
//! plain blocked sum has relative error below `(BLOCK / LANES + blocks) eps`, about 5e-13 at
//! `N = 10^7`, far inside the 1e-9 the engine promises. Blocks of 2^15 terms (256 KiB per
//! region, a few regions live in L2) leave only the offsets `>= BLOCK` (cluster sizes from
//! 2^14 on) to stream from memory once each; the sums run on AVX2 where the CPU has it.

use super::integrate::{diff2, diff3, Angle, KahanSum};

/// Terms per block of the blocked sums.
pub(crate) const BLOCK: usize = 1 << 15;
/// Independent accumulators in a block.
const LANES: usize = 16;

/// Elements ahead of the farthest stream that [`block_sum`] asks the cache to fetch.
const PREFETCH: usize = 512;

/// A hint to fetch the cache line at `p` (never faults, whatever `p` is).
#[inline(always)]
fn prefetch(p: *const f64) {
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    // SAFETY: a prefetch is only a hint: it never dereferences `p` architecturally and
    // cannot fault, for any address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast::<i8>())
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Sum of `d2_k^2` (span 2) or `d3_k^2` (span 3) over `k in lo..hi` at cluster size `m`
/// (the caller guarantees `hi + span m <= x.len()`).
#[inline(always)]
fn block_sum(x: &[f64], m: usize, span: usize, lo: usize, hi: usize) -> f64 {
    let len = hi - lo;
    let a = &x[lo..hi];
    let b = &x[lo + m..lo + m + len];
    let c = &x[lo + 2 * m..lo + 2 * m + len];
    let mut acc = [0.0f64; LANES];
    let mut tail = 0.0;
    if span == 2 {
        let (ac, bc, cc) = (
            a.chunks_exact(LANES),
            b.chunks_exact(LANES),
            c.chunks_exact(LANES),
        );
        let rest = ac
            .remainder()
            .iter()
            .zip(bc.remainder())
            .zip(cc.remainder());
        let ahead = c.as_ptr().wrapping_add(PREFETCH);
        for (j, ((a, b), c)) in ac.zip(bc).zip(cc).enumerate() {
            prefetch(ahead.wrapping_add(j * LANES));
            prefetch(ahead.wrapping_add(j * LANES + 8));
            for l in 0..LANES {
                let d = (c[l] - b[l]) - (b[l] - a[l]);
                acc[l] += d * d;
            }
        }
        for ((a, b), c) in rest {
            let d = (c - b) - (b - a);
            tail += d * d;
        }
    } else {
        let e = &x[lo + 3 * m..lo + 3 * m + len];
        let (ac, bc, cc, ec) = (
            a.chunks_exact(LANES),
            b.chunks_exact(LANES),
            c.chunks_exact(LANES),
            e.chunks_exact(LANES),
        );
        let rest = ac
            .remainder()
            .iter()
            .zip(bc.remainder())
            .zip(cc.remainder())
            .zip(ec.remainder());
        for (((a, b), c), e) in ac.zip(bc).zip(cc).zip(ec) {
            for l in 0..LANES {
                let (d1, d2, d3) = (b[l] - a[l], c[l] - b[l], e[l] - c[l]);
                let d = (d3 - d2) - (d2 - d1);
                acc[l] += d * d;
            }
        }
        for (((a, b), c), e) in rest {
            let (d1, d2, d3) = (b - a, c - b, e - c);
            let d = (d3 - d2) - (d2 - d1);
            tail += d * d;
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// The blocked order of the overlapping sums over `n` points: block by block of [`BLOCK`]
/// term indices, every `m` of `ms` in each, `block` adding the terms `k0..k1` at `m`
/// (cut at each m's last term); one definition for the batch and the streaming kernels.
/// A macro, not a function taking a closure: the closure would not be inlined into the
/// AVX2 builds (and so would be compiled without AVX2).
macro_rules! blockwise {
    ($n:expr, $ms:expr, $span:expr, $range:expr, |$m:ident, $k0:ident, $k1:ident| $block:expr) => {{
        let (n, ms, span, range): (usize, &[usize], usize, std::ops::Range<usize>) =
            ($n, $ms, $span, $range);
        let mut out = vec![0.0; ms.len()];
        let mut start = range.start;
        while start < range.end {
            let end = (start + BLOCK).min(range.end);
            for (o, &$m) in out.iter_mut().zip(ms) {
                let terms = n.saturating_sub(span * $m);
                if start < terms {
                    let ($k0, $k1) = (start, end.min(terms));
                    *o += $block;
                }
            }
            start = end;
        }
        out
    }};
}

/// Overlapping sums for every `m` in `ms` over the term indices `range` (a whole number of
/// [`BLOCK`]s from a block boundary, as the caller splits the work): entry `i` is the sum of
/// the squared span-`span` differences at `ms[i]` over the k in `range` that have a term.
/// Runs the AVX2 build of the same code where the CPU has it (bit-identical: the same
/// operations in the same order, Rust never contracts a multiply and an add).
pub(crate) fn overlapping_sums(
    x: &[f64],
    ms: &[usize],
    span: usize,
    range: std::ops::Range<usize>,
) -> Vec<f64> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: the CPU reports AVX2, the only feature `overlapping_sums_avx2` enables.
        return unsafe { overlapping_sums_avx2(x, ms, span, range) };
    }
    overlapping_sums_impl(x, ms, span, range)
}

/// [`overlapping_sums_impl`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn overlapping_sums_avx2(
    x: &[f64],
    ms: &[usize],
    span: usize,
    range: std::ops::Range<usize>,
) -> Vec<f64> {
    overlapping_sums_impl(x, ms, span, range)
}

/// The portable body of [`overlapping_sums`].
#[inline(always)]
fn overlapping_sums_impl(
    x: &[f64],
    ms: &[usize],
    span: usize,
    range: std::ops::Range<usize>,
) -> Vec<f64> {
    blockwise!(x.len(), ms, span, range, |m, k0, k1| block_sum(
        x, m, span, k0, k1
    ))
}

/// [`block_sum`] over a compensated angle kept as two arrays, `hi + lo` (see
/// [`overlapping_sums_dd`]): each difference is `(hi_b - hi_a) + (lo_b - lo_a)`.
#[inline(always)]
fn block_sum_dd(hi: &[f64], lo: &[f64], m: usize, span: usize, k0: usize, k1: usize) -> f64 {
    let mut acc = [0.0f64; LANES];
    let mut tail = 0.0;
    let len = k1 - k0;
    let at = |j: usize| k0 + j * m..k0 + j * m + len;
    let (ha, hb, hc) = (&hi[at(0)], &hi[at(1)], &hi[at(2)]);
    let (la, lb, lc) = (&lo[at(0)], &lo[at(1)], &lo[at(2)]);
    let full = len - len % LANES;
    let ahead = hc.as_ptr().wrapping_add(PREFETCH);
    let ahead_lo = lc.as_ptr().wrapping_add(PREFETCH);
    if span == 2 {
        let mut j = 0;
        while j < full {
            prefetch(ahead.wrapping_add(j));
            prefetch(ahead.wrapping_add(j + 8));
            prefetch(ahead_lo.wrapping_add(j));
            prefetch(ahead_lo.wrapping_add(j + 8));
            let (a, b, c) = (&ha[j..j + LANES], &hb[j..j + LANES], &hc[j..j + LANES]);
            let (p, q, r) = (&la[j..j + LANES], &lb[j..j + LANES], &lc[j..j + LANES]);
            for l in 0..LANES {
                let d = ((c[l] - b[l]) - (b[l] - a[l])) + ((r[l] - q[l]) - (q[l] - p[l]));
                acc[l] += d * d;
            }
            j += LANES;
        }
        for j in full..len {
            let d = ((hc[j] - hb[j]) - (hb[j] - ha[j])) + ((lc[j] - lb[j]) - (lb[j] - la[j]));
            tail += d * d;
        }
    } else {
        let (he, le) = (&hi[at(3)], &lo[at(3)]);
        let d3 = |j: usize| {
            let (h1, h2, h3) = (hb[j] - ha[j], hc[j] - hb[j], he[j] - hc[j]);
            let (l1, l2, l3) = (lb[j] - la[j], lc[j] - lb[j], le[j] - lc[j]);
            ((h3 - h2) - (h2 - h1)) + ((l3 - l2) - (l2 - l1))
        };
        let mut j = 0;
        while j < full {
            for (l, a) in acc.iter_mut().enumerate() {
                let d = d3(j + l);
                *a += d * d;
            }
            j += LANES;
        }
        for j in full..len {
            let d = d3(j);
            tail += d * d;
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// [`overlapping_sums`] over the compensated angle `hi[k] + lo[k]` (two arrays of one
/// length), for the streaming engine (`super::stream`): the same blocks, cutoff and
/// order of additions, each squared difference formed as the difference of the `hi` parts
/// plus the difference of the `lo` parts. The `hi` differences are exact where two points
/// are within a factor of two of each other (Sterbenz) and otherwise carry one rounding of
/// the (small) difference itself, not of the angle, so a long biased run keeps its
/// precision without removing the mean first.
pub(crate) fn overlapping_sums_dd(
    hi: &[f64],
    lo: &[f64],
    ms: &[usize],
    span: usize,
    range: std::ops::Range<usize>,
) -> Vec<f64> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: the CPU reports AVX2, the only feature `overlapping_sums_dd_avx2` enables.
        return unsafe { overlapping_sums_dd_avx2(hi, lo, ms, span, range) };
    }
    overlapping_sums_dd_impl(hi, lo, ms, span, range)
}

/// [`overlapping_sums_dd_impl`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn overlapping_sums_dd_avx2(
    hi: &[f64],
    lo: &[f64],
    ms: &[usize],
    span: usize,
    range: std::ops::Range<usize>,
) -> Vec<f64> {
    overlapping_sums_dd_impl(hi, lo, ms, span, range)
}

/// The portable body of [`overlapping_sums_dd`].
#[inline(always)]
fn overlapping_sums_dd_impl(
    hi: &[f64],
    lo: &[f64],
    ms: &[usize],
    span: usize,
    range: std::ops::Range<usize>,
) -> Vec<f64> {
    let n = hi.len().min(lo.len());
    blockwise!(n, ms, span, range, |m, k0, k1| block_sum_dd(
        hi, lo, m, span, k0, k1
    ))
}

/// Non-overlapping sum (stride `m`) of squared span-`span` differences, compensated.
pub(crate) fn strided_sum(x: &[f64], m: usize, span: usize, terms: usize) -> f64 {
    let mut acc = KahanSum::default();
    for t in 0..terms {
        let k = t * m;
        let d = if span == 2 {
            (x[k + 2 * m] - x[k + m]) - (x[k + m] - x[k])
        } else {
            let (d1, d2, d3) = (
                x[k + m] - x[k],
                x[k + 2 * m] - x[k + m],
                x[k + 3 * m] - x[k + 2 * m],
            );
            (d3 - d2) - (d2 - d1)
        };
        acc.add(d * d);
    }
    acc.value()
}

/// MVAR numerator: `sum_j (sum_{i=j}^{j+m-1} d2_i)^2` over `terms` windows, with the
/// sliding window and the outer sum compensated.
pub(crate) fn modified_sum(x: &[f64], m: usize, terms: usize) -> f64 {
    let d2 = |i: usize| (x[i + 2 * m] - x[i + m]) - (x[i + m] - x[i]);
    let mut window = KahanSum::default();
    for i in 0..m {
        window.add(d2(i));
    }
    let mut acc = KahanSum::default();
    for j in 0..terms {
        if j > 0 {
            window.add(d2(j + m - 1));
            window.add(-d2(j - 1));
        }
        let w = window.value();
        acc.add(w * w);
    }
    acc.value()
}

/// The same sums over the compensated angle (fallback for ill-conditioned runs): `stride`
/// 1 (overlapping) or `m`; `modified` selects the MVAR window sum (span 2, stride 1).
pub(crate) fn angle_sum(
    x: &[Angle],
    m: usize,
    span: usize,
    stride: usize,
    modified: bool,
    terms: usize,
) -> f64 {
    let mut acc = KahanSum::default();
    if modified {
        let d2 = |i: usize| diff2(x[i], x[i + m], x[i + 2 * m]);
        let mut window = KahanSum::default();
        for i in 0..m {
            window.add(d2(i));
        }
        for j in 0..terms {
            if j > 0 {
                window.add(d2(j + m - 1));
                window.add(-d2(j - 1));
            }
            let w = window.value();
            acc.add(w * w);
        }
        return acc.value();
    }
    for t in 0..terms {
        let k = t * stride;
        let d = if span == 2 {
            diff2(x[k], x[k + m], x[k + 2 * m])
        } else {
            diff3(x[k], x[k + m], x[k + 2 * m], x[k + 3 * m])
        };
        acc.add(d * d);
    }
    acc.value()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pseudo-random walk (the simulator's seeded generator), reproducible.
    fn walk(n: usize) -> Vec<f64> {
        let mut s = crate::sim::rng::Stream::new(0x9E37_79B9_7F4A_7C15, 0);
        let mut acc = 0.0;
        (0..n)
            .map(|_| {
                acc += s.uniform() - 0.5;
                acc
            })
            .collect()
    }

    #[test]
    fn blocked_sums_match_compensated_reference() {
        // Several blocks plus a ragged tail; cluster sizes below, at and above BLOCK.
        let x = walk(3 * BLOCK + 1234);
        let ms = [1usize, 2, 7, 64, BLOCK, BLOCK + 3, 4400];
        for span in [2usize, 3] {
            let n = x.len();
            let half = (n / BLOCK / 2) * BLOCK;
            let a = overlapping_sums(&x, &ms, span, 0..half);
            let b = overlapping_sums(&x, &ms, span, half..n);
            for (i, &m) in ms.iter().enumerate() {
                let terms = n - span * m;
                let angle: Vec<Angle> = x.iter().map(|&hi| Angle { hi, lo: 0.0 }).collect();
                let want = angle_sum(&angle, m, span, 1, false, terms);
                let got = a[i] + b[i];
                assert!(
                    ((got - want) / want).abs() < 1e-13,
                    "span {span} m {m}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn hand_computed_terms() {
        // x = 0 1 4 6 11: d2 at m = 1 is 2 -1 3 (sum sq 14), d3 is -3 4 (sum sq 25).
        let x = [0.0, 1.0, 4.0, 6.0, 11.0];
        assert_eq!(overlapping_sums(&x, &[1], 2, 0..5), vec![14.0]);
        assert_eq!(overlapping_sums(&x, &[1], 3, 0..5), vec![25.0]);
        // Non-overlapping m = 2: one term x4 - 2 x2 + x0 = 3.
        assert_eq!(strided_sum(&x, 2, 2, 1), 9.0);
        // MVAR window m = 1 is d2 itself.
        assert_eq!(modified_sum(&x, 1, 3), 14.0);
    }
}
