//! Noise identification by the lag-1 autocorrelation method (Riley & Greenhall, "Power
//! law noise identification using the lag 1 autocorrelation", 2004; Stable32's
//! "Auto" noise ID; AllanTools `autocorr_noise_id`).
//!
//! At averaging factor m: rate data are averaged in blocks of m and a line is removed;
//! angle data are decimated by m and a quadratic is removed. Then, with `r1` the lag-1
//! autocorrelation and `delta = r1 / (1 + r1)`, the series is differenced `d` times until
//! `delta < 0.25` (or `d = dmax`: 2 for Allan, 3 for Hadamard), and
//! `alpha = -round(2 delta) - 2 d` (+2 for angle data). Needs at least 30 points.
//!
//! Bounded cost: at every m only the first [`MAX_POINTS`] (2^18) averaged or decimated
//! points are used. The identification only picks the integer alpha for the confidence
//! intervals, and with `L` points the lag-1 autocorrelation has a standard error of about
//! `1 / sqrt L` (0.002 at 2^18), while the ideal `delta` of adjacent power-law noises
//! differ by 0.5 and the thresholds sit halfway between them: the bound changes the
//! identified type only where two noises cross over and `delta` is within a few 0.002 of a
//! threshold (where either answer is as good). It cuts the work at small m from `N / m`
//! points per pass to 2^18; the Stable32 reference sets are all shorter than the bound.

use super::AllanError;

/// Result of one identification.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NoiseId {
    /// Integer noise exponent alpha (clamped to -4..=2).
    pub alpha: i32,
    /// The continuous estimate `-2 (delta + d)` (+2 for angle data).
    pub alpha_cont: f64,
    /// Number of differences taken.
    pub d: u32,
}

/// Minimum series length (after averaging/decimation) for the method.
pub const MIN_POINTS: usize = 30;

/// Largest series length (after averaging/decimation) used: the first `MAX_POINTS`
/// points at each m (see the module doc).
pub const MAX_POINTS: usize = 1 << 18;

/// Sums of the `K` components of `f(k)` over `k in 0..len`, each in two interleaved
/// partial sums (independent dependency chains) combined at the end: one pass.
#[inline]
fn sums<const K: usize>(len: usize, f: impl Fn(usize) -> [f64; K]) -> [f64; K] {
    let (mut even, mut odd) = ([0.0f64; K], [0.0f64; K]);
    let mut k = 0;
    while k + 1 < len {
        let (a, b) = (f(k), f(k + 1));
        for c in 0..K {
            even[c] += a[c];
            odd[c] += b[c];
        }
        k += 2;
    }
    if k < len {
        for (e, v) in even.iter_mut().zip(f(k)) {
            *e += v;
        }
    }
    for (e, o) in even.iter_mut().zip(odd) {
        *e += o;
    }
    even
}

/// Lag-1 autocorrelation of the series `v(0..len)`, `len >= 2`, in one pass: the sums of
/// `a_k = v_k - mu0` (`mu0` an estimate of the mean), of `a_k^2` and of `a_k a_{k+1}`, then
/// the exact centring about the mean `mu0 + delta`, `delta = sum a / len`:
/// `den = sum a^2 - len delta^2`,
/// `num = sum_{k<len-1} a_k a_{k+1} - delta (2 sum a - a_0 - a_{len-1}) + (len - 1) delta^2`.
/// With `mu0` close to the mean, `delta` is tiny and the correction loses nothing.
fn lag1_acf(len: usize, mu0: f64, v: impl Fn(usize) -> f64) -> f64 {
    // Two interleaved sets of (sum a, sum a^2, sum a_k a_{k+1}) over k < len - 1.
    let (mut s0, mut s1) = ([0.0f64; 3], [0.0f64; 3]);
    let first = v(0) - mu0;
    let mut prev = first;
    let mut k = 1;
    while k + 1 < len {
        let (c0, c1) = (v(k) - mu0, v(k + 1) - mu0);
        s0[0] += prev;
        s0[1] += prev * prev;
        s0[2] += prev * c0;
        s1[0] += c0;
        s1[1] += c0 * c0;
        s1[2] += c0 * c1;
        prev = c1;
        k += 2;
    }
    if k < len {
        let c0 = v(k) - mu0;
        s0[0] += prev;
        s0[1] += prev * prev;
        s0[2] += prev * c0;
        prev = c0;
    }
    let sum_a = s0[0] + s1[0] + prev;
    let sum_aa = s0[1] + s1[1] + prev * prev;
    let sum_ab = s0[2] + s1[2];
    let n = len as f64;
    let delta = sum_a / n;
    let den = sum_aa - n * delta * delta;
    let num = sum_ab - delta * (2.0 * sum_a - first - prev) + (n - 1.0) * delta * delta;
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Lag-1 autocorrelation of the `d`-th difference (`d <= 3`) of `r(0..len)`:
/// `D^d r_k = D^{d-1} r_{k+1} - D^{d-1} r_k`, evaluated on the fly. The mean of a
/// difference telescopes, `mean D^d r = (D^{d-1} r_last - D^{d-1} r_0) / len_d`, which
/// gives `mu0`; `r` itself (a least-squares residual with intercept) has mean 0.
fn lag1_acf_diffed(len: usize, d: u32, r: impl Fn(usize) -> f64) -> f64 {
    let len = len - d as usize;
    let n = len as f64;
    let d1 = |k: usize| r(k + 1) - r(k);
    let d2 = |k: usize| d1(k + 1) - d1(k);
    match d {
        0 => lag1_acf(len, 0.0, &r),
        1 => lag1_acf(len, (r(len) - r(0)) / n, d1),
        2 => lag1_acf(len, (d1(len) - d1(0)) / n, d2),
        _ => lag1_acf(len, (d2(len) - d2(0)) / n, |k| d2(k + 1) - d2(k)),
    }
}

/// Coefficients of the least-squares polynomial of degree `deg` (1 or 2) in the scaled
/// abscissa `t_k = (k - h) / h`, `h = (len - 1) / 2` (in [-1, 1], well conditioned),
/// with `h` and `1 / h`.
#[allow(clippy::needless_range_loop)]
fn trend(len: usize, deg: usize, v: &impl Fn(usize) -> f64) -> ([f64; 3], f64, f64) {
    let half = (len as f64 - 1.0) / 2.0;
    let inv = if half > 0.0 { 1.0 / half } else { 0.0 };
    if len <= deg {
        return ([0.0; 3], half, inv);
    }
    let p = deg + 1;
    // One pass: moments sum t^j (j = 0..2 deg) and sums t^i v (i = 0..deg).
    let s: [f64; 8] = if deg == 1 {
        let [s0, s1, s2, b0, b1] = sums(len, |k| {
            let t = (k as f64 - half) * inv;
            let vk = v(k);
            [1.0, t, t * t, vk, t * vk]
        });
        [s0, s1, s2, 0.0, 0.0, b0, b1, 0.0]
    } else {
        sums(len, |k| {
            let t = (k as f64 - half) * inv;
            let t2 = t * t;
            let vk = v(k);
            [1.0, t, t2, t2 * t, t2 * t2, vk, t * vk, t2 * vk]
        })
    };
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for i in 0..p {
        atb[i] = s[5 + i];
        ata[i][..p].copy_from_slice(&s[i..i + p]);
    }
    (solve_small(ata, atb, p), half, inv)
}

/// The leading `p x p` (p = 2 or 3) system by nalgebra's LU with partial pivoting; zeros
/// when singular (a constant series: no trend to remove).
fn solve_small(a: [[f64; 3]; 3], b: [f64; 3], p: usize) -> [f64; 3] {
    let x = nalgebra::DMatrix::from_fn(p, p, |i, j| a[i][j])
        .lu()
        .solve(&nalgebra::DVector::from_fn(p, |i, _| b[i]));
    let mut out = [0.0; 3];
    if let Some(x) = x {
        out[..p].copy_from_slice(x.as_slice());
    }
    out
}

/// The identification on the series `v(0..len)` (already averaged or decimated): detrend
/// (line for rate, quadratic for angle), then difference until `delta < 0.25` or `dmax`.
/// Nothing is materialised: the detrended, differenced series is evaluated on the fly.
fn identify(len: usize, v: impl Fn(usize) -> f64, is_angle: bool, dmax: u32) -> Option<NoiseId> {
    if len < MIN_POINTS {
        return None;
    }
    let deg = if is_angle { 2 } else { 1 };
    let (coef, half, inv) = trend(len, deg, &v);
    let resid = |k: usize| {
        let tk = (k as f64 - half) * inv;
        let fit = coef[0] + tk * (coef[1] + tk * coef[2]);
        v(k) - fit
    };
    let mut d = 0u32;
    loop {
        let r1 = lag1_acf_diffed(len, d, resid);
        let delta = r1 / (1.0 + r1);
        if delta < 0.25 || d >= dmax {
            let add = if is_angle { 2.0 } else { 0.0 };
            let alpha_cont = -2.0 * (delta + d as f64) + add;
            let alpha = (-(2.0 * delta).round() - 2.0 * d as f64 + add) as i32;
            return Some(NoiseId {
                alpha: alpha.clamp(-4, 2),
                alpha_cont,
                d,
            });
        }
        d += 1;
    }
}

/// Identify the noise exponent at averaging factor `m`. `is_angle` selects the angle
/// ("phase") path; `dmax` is 2 for Allan-family and 3 for Hadamard-family statistics.
/// Returns `Ok(None)` when fewer than [`MIN_POINTS`] points remain after averaging.
pub fn autocorr_noise_id(
    data: &[f64],
    m: usize,
    is_angle: bool,
    dmax: u32,
) -> Result<Option<NoiseId>, AllanError> {
    if m == 0 {
        return Err(AllanError::BadGrid("averaging factor 0".into()));
    }
    if is_angle {
        let len = data.len().div_ceil(m).min(MAX_POINTS);
        Ok(identify(len, |k| data[k * m], true, dmax))
    } else {
        let x: Vec<f64> = data
            .chunks_exact(m)
            .take(MAX_POINTS)
            .map(|c| c.iter().sum::<f64>() / m as f64)
            .collect();
        Ok(identify(x.len(), |k| x[k], false, dmax))
    }
}

/// The same identification from the batch phase `x` (angle points, `x_0` first) at
/// cluster size `m`, reading `x_{im}` as `base[i * stride]` (`base` is `x` itself with
/// `stride = m`, or a decimated copy from [`decimate`]). For rate data the block means of
/// the rate are `(x_{(i+1)m} - x_{im}) / (m tau0)` plus a constant, and the lag-1
/// autocorrelation after removing a line ignores both the scale and the constant, so the
/// block differences of `x` are used as they are (no averaging pass over the rate). For
/// angle data `x` is the data, decimated by `m`.
pub(crate) fn noise_id_from_phase(
    n_points: usize,
    base: &[f64],
    stride: usize,
    m: usize,
    is_angle: bool,
    dmax: u32,
) -> Option<NoiseId> {
    if m == 0 || n_points == 0 {
        return None;
    }
    if is_angle {
        let len = n_points.div_ceil(m).min(MAX_POINTS);
        identify(len, |k| base[k * stride], true, dmax)
    } else {
        let blocks = ((n_points - 1) / m).min(MAX_POINTS);
        identify(
            blocks,
            |k| base[(k + 1) * stride] - base[k * stride],
            false,
            dmax,
        )
    }
}

/// Strides at or above this read one cache line per point; such cluster sizes get a
/// decimated copy.
const COPY_STRIDE: usize = 8;

/// [`noise_id_from_phase`] on the whole phase `x` at cluster size `m`; at strides of
/// [`COPY_STRIDE`] or more it first copies the `MAX_POINTS + 1` points (at most)
/// `x_0, x_m, x_2m, ...` that the identification reads, so that its passes touch few cache
/// lines (each identification makes its own copy: they run as independent tasks).
pub(crate) fn noise_id_at(x: &[f64], m: usize, is_angle: bool, dmax: u32) -> Option<NoiseId> {
    if m == 0 {
        return None;
    }
    if m >= COPY_STRIDE {
        let xd: Vec<f64> = x.iter().step_by(m).take(MAX_POINTS + 1).copied().collect();
        noise_id_from_phase(x.len(), &xd, 1, m, is_angle, dmax)
    } else {
        noise_id_from_phase(x.len(), x, m, m, is_angle, dmax)
    }
}

/// [`noise_id_at`] from the decimated phase `dec` (`dec[j] = x_{jD}`, `D` =
/// [`super::integrate::DECIMATION`], from the phase integration) for `m` a multiple of
/// `D`, `n_points` the length of the whole phase: the same points, so the same result,
/// without reading the whole 80 MB phase at a large stride.
pub(crate) fn noise_id_decimated(
    n_points: usize,
    dec: &[f64],
    m: usize,
    is_angle: bool,
    dmax: u32,
) -> Option<NoiseId> {
    let stride = m / super::integrate::DECIMATION;
    if stride == 0 {
        return None;
    }
    if stride >= COPY_STRIDE {
        let xd: Vec<f64> = dec
            .iter()
            .step_by(stride)
            .take(MAX_POINTS + 1)
            .copied()
            .collect();
        noise_id_from_phase(n_points, &xd, 1, m, is_angle, dmax)
    } else {
        noise_id_from_phase(n_points, dec, stride, m, is_angle, dmax)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::sim::rng::Stream;

    #[test]
    fn identifies_white_fm_and_random_walk_fm() {
        let mut rng = Stream::new(0x1234_5678, 0);
        let white: Vec<f64> = (0..5000).map(|_| rng.normal()).collect();
        let id = autocorr_noise_id(&white, 4, false, 2).unwrap().unwrap();
        assert_eq!(id.alpha, 0);
        let mut acc = 0.0;
        let walk: Vec<f64> = (0..5000)
            .map(|_| {
                acc += rng.normal();
                acc
            })
            .collect();
        let id = autocorr_noise_id(&walk, 4, false, 2).unwrap().unwrap();
        assert_eq!(id.alpha, -2);
        // The same random walk read as angle is white FM (its rate is white).
        let id = autocorr_noise_id(&walk, 4, true, 2).unwrap().unwrap();
        assert_eq!(id.alpha, 0);
        // White rate read as angle: white PM.
        let id = autocorr_noise_id(&white, 1, true, 2).unwrap().unwrap();
        assert_eq!(id.alpha, 2);
        assert!(autocorr_noise_id(&white, 200, false, 2).unwrap().is_none());
    }

    #[test]
    fn only_the_first_max_points_are_used() {
        // White rate for the first MAX_POINTS samples, then a strong random walk: with the
        // bound, m = 1 sees white FM (alpha 0); the whole series would read as RWFM (-2).
        let mut rng = Stream::new(0x9E37_79B9, 0);
        let mut acc = 0.0;
        let y: Vec<f64> = (0..3 * MAX_POINTS)
            .map(|k| {
                if k < MAX_POINTS {
                    rng.normal()
                } else {
                    acc += 10.0 * rng.normal();
                    acc
                }
            })
            .collect();
        assert_eq!(
            autocorr_noise_id(&y, 1, false, 2).unwrap().unwrap().alpha,
            0
        );
        let tail = &y[MAX_POINTS..];
        assert_eq!(
            autocorr_noise_id(tail, 1, false, 2).unwrap().unwrap().alpha,
            -2
        );
        // The phase path (block differences of x) and its decimated copies agree.
        let mut x = vec![0.0];
        for v in &y {
            x.push(x[x.len() - 1] + v);
        }
        let id = noise_id_from_phase(x.len(), &x, 1, 1, false, 2).unwrap();
        assert_eq!(id.alpha, 0);
        // The copying path reads the same points as the strided one, also where the copy
        // is capped (more than 8 MAX_POINTS samples at m = 8).
        for m in [8, 64] {
            let direct = noise_id_from_phase(x.len(), &x, m, m, false, 2);
            assert!(direct.is_some());
            assert_eq!(noise_id_at(&x, m, false, 2), direct, "m {m}");
        }
        let long: Vec<f64> = (0..8 * MAX_POINTS + 1000)
            .scan(0.0, |acc, _| {
                *acc += rng.normal();
                Some(*acc)
            })
            .collect();
        // The decimated phase gives the same answers as the whole one.
        let dec: Vec<f64> = long.iter().step_by(8).copied().collect();
        for m in [8usize, 16, 64, 512, 4096] {
            for is_angle in [false, true] {
                assert_eq!(
                    noise_id_decimated(long.len(), &dec, m, is_angle, 2),
                    noise_id_at(&long, m, is_angle, 2),
                    "m {m} angle {is_angle}"
                );
            }
        }
        for is_angle in [false, true] {
            let direct = noise_id_from_phase(long.len(), &long, 8, 8, is_angle, 2);
            assert!(direct.is_some());
            assert_eq!(noise_id_at(&long, 8, is_angle, 2), direct);
        }
    }
}
