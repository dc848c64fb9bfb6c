//! Confidence intervals: chi-square quantiles and equivalent degrees of freedom (EDF).
//!
//! Bounds (NIST SP 1065 eq. 45): with `edf` degrees of freedom and confidence `c`,
//! `sigma_low = sigma sqrt(edf / chi2_{(1+c)/2})`, `sigma_high = sigma sqrt(edf / chi2_{(1-c)/2})`.
//! Stable32 prints these as "Min Sigma" / "Max Sigma" at c = 0.683.
//!
//! Chi-square quantiles invert the regularised lower incomplete gamma `P(k/2, x/2)`:
//! Wilson–Hilferty start, then Halley steps. `ln Gamma` by Lanczos (g = 7, 9 terms).
//!
//! EDF: Greenhall & Riley, "Uncertainty of stability variances based on finite
//! differences" (2003/2004), the algorithm behind AllanTools `edf_greenhall`, for
//! d = 2 (Allan) and d = 3 (Hadamard), overlapped (stride S = m) or not (S = 1), modified
//! (F = 1) or not (F = m). `N` is the number of angle (phase) points. The simple NIST
//! SP 1065 Table 5 formulas are in [`edf_simple`].

use super::AllanError;

/// erf(1/sqrt 2): the one-sigma confidence level, 0.682689...
pub const ONE_SIGMA: f64 = 0.682_689_492_137_085_9;

/// ln Gamma(z) for z > 0 (Lanczos, relative error ~1e-15).
pub fn ln_gamma(z: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if z < 0.5 {
        // Reflection.
        let pi = std::f64::consts::PI;
        return (pi / (pi * z).sin()).ln() - ln_gamma(1.0 - z);
    }
    let z = z - 1.0;
    let mut a = C[0];
    let t = z + G + 0.5;
    for (i, &c) in C.iter().enumerate().skip(1) {
        a += c / (z + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (z + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma P(a, x) = gamma(a, x) / Gamma(a).
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_pre = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        // Series: P = e^{-x} x^a / Gamma(a+1) * sum x^n / ((a+1)...(a+n)).
        let mut term = 1.0 / a;
        let mut sum = term;
        let mut n = 1.0;
        while n < 10_000.0 {
            term *= x / (a + n);
            sum += term;
            if term.abs() < sum.abs() * 1e-17 {
                break;
            }
            n += 1.0;
        }
        (sum * ln_pre.exp()).clamp(0.0, 1.0)
    } else {
        // Continued fraction for Q (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        let mut i = 1.0;
        while i < 10_000.0 {
            let an = -i * (i - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
            i += 1.0;
        }
        (1.0 - ln_pre.exp() * h).clamp(0.0, 1.0)
    }
}

/// Standard normal quantile (Acklam's rational approximation, ~1e-9; used as a start).
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let pl = 0.024_25;
    if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -normal_quantile(1.0 - p)
    }
}

/// From this many degrees of freedom on, [`chi2_quantile`] is the Cornish–Fisher
/// expansion (its truncation error is below 1e-13 relative there; the incomplete-gamma
/// iteration would need O(sqrt k) terms per evaluation).
const CORNISH_FISHER_K: f64 = 1e4;

/// Cornish–Fisher expansion of the chi-square quantile at the normal quantile `z`
/// (Abramowitz & Stegun 26.4.18 with the terms through `k^{-3/2}`):
/// `x = k + sqrt(2k) z + 2/3 (z^2 - 1) + (z^3 - 7z) / (9 sqrt(2k))
///      - (6z^4 + 14z^2 - 32) / (405 k) + (9z^5 + 256z^3 - 433z) / (4860 k sqrt(2k))`.
/// The error is O(k^{-2}) absolute; the start `z` (~1e-9 relative) adds at most
/// `sqrt(2 / k) 1e-9` relative.
fn cornish_fisher(z: f64, k: f64) -> f64 {
    let s = (2.0 * k).sqrt();
    let (z2, z3) = (z * z, z * z * z);
    k + s * z + 2.0 / 3.0 * (z2 - 1.0) + (z3 - 7.0 * z) / (9.0 * s)
        - (6.0 * z2 * z2 + 14.0 * z2 - 32.0) / (405.0 * k)
        + (9.0 * z3 * z2 + 256.0 * z3 - 433.0 * z) / (4860.0 * k * s)
}

/// Student's t quantile with `nu` degrees of freedom: the x with P(t_nu <= x) = p.
/// For integer `nu` up to [`T_EXACT_NU`] by bisection on the exact distribution function
/// (Abramowitz & Stegun 26.7.3 and 26.7.4: finite sums in `theta = atan(x / sqrt(nu))`),
/// to 1e-12; beyond, and for non-integer `nu`, the Cornish–Fisher expansion about the
/// normal quantile (A&S 26.7.5, the terms through `nu^-4`), whose relative error at `p =
/// 0.9995` is 2.3e-3 at `nu = 6`, under 1e-5 from `nu = 20` and 1e-6 at 30 (against
/// SciPy's `t.ppf`). Returns NaN for `nu < 1` or `p` outside (0, 1).
pub fn student_t_quantile(p: f64, nu: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && nu >= 1.0 && nu.is_finite()) {
        return f64::NAN;
    }
    if nu.fract() == 0.0 && nu <= T_EXACT_NU {
        return student_t_exact(p, nu as u32);
    }
    let z = normal_quantile(p);
    let z2 = z * z;
    let g1 = (z2 + 1.0) * z / 4.0;
    let g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0;
    let g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0;
    let g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0;
    z + g1 / nu + g2 / (nu * nu) + g3 / nu.powi(3) + g4 / nu.powi(4)
}

/// Largest integer `nu` [`student_t_quantile`] inverts exactly.
pub const T_EXACT_NU: f64 = 30.0;

/// `A(theta | nu) = P(|t_nu| <= sqrt(nu) tan theta)` (A&S 26.7.3, even `nu`; 26.7.4, odd).
fn student_t_two_sided(theta: f64, nu: u32) -> f64 {
    let (s, c) = theta.sin_cos();
    let c2 = c * c;
    if nu.is_multiple_of(2) {
        // sin th (1 + 1/2 c^2 + 1.3/(2.4) c^4 + ... + 1.3...(nu-3)/(2.4...(nu-2)) c^(nu-2))
        let (mut term, mut sum) = (1.0, 1.0);
        for k in (2..nu).step_by(2) {
            term *= (k - 1) as f64 / k as f64 * c2;
            sum += term;
        }
        s * sum
    } else {
        // 2/pi (th + sin th (c + 2/3 c^3 + ... + 2.4...(nu-3)/(1.3...(nu-2)) c^(nu-2)))
        let mut inner = 0.0;
        if nu > 1 {
            let (mut term, mut sum) = (c, c);
            for k in (3..nu).step_by(2) {
                term *= (k - 1) as f64 / k as f64 * c2;
                sum += term;
            }
            inner = s * sum;
        }
        std::f64::consts::FRAC_2_PI * (theta + inner)
    }
}

fn student_t_exact(p: f64, nu: u32) -> f64 {
    if p < 0.5 {
        return -student_t_exact(1.0 - p, nu);
    }
    let target = 2.0 * p - 1.0;
    let (mut lo, mut hi) = (0.0_f64, std::f64::consts::FRAC_PI_2);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_two_sided(mid, nu) < target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    (nu as f64).sqrt() * (0.5 * (lo + hi)).tan()
}

/// Chi-square quantile: the x with P(chi2_k <= x) = p, for k > 0 degrees of freedom
/// (k need not be an integer). Returns NaN for p outside (0, 1) or k <= 0.
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && k > 0.0 && k.is_finite()) {
        return f64::NAN;
    }
    let z = normal_quantile(p);
    if k >= CORNISH_FISHER_K {
        return cornish_fisher(z, k);
    }
    let a = 0.5 * k;
    // Wilson–Hilferty start for chi2, in units of the gamma variable g = x / 2.
    let h = 2.0 / (9.0 * k);
    let wh = k * (1.0 - h + z * h.sqrt()).powi(3);
    let mut g = if wh > 0.0 && k > 0.5 {
        0.5 * wh
    } else {
        // Small-x branch: P(a, g) ~ g^a / Gamma(a + 1).
        ((p.ln() + ln_gamma(a + 1.0)) / a).exp()
    };
    let lg = ln_gamma(a);
    for _ in 0..200 {
        let f = gamma_p(a, g) - p;
        let dens = ((a - 1.0) * g.ln() - g - lg).exp();
        if dens <= 0.0 || !dens.is_finite() {
            break;
        }
        let t = f / dens;
        let halley = t / (1.0 - 0.5 * t * ((a - 1.0) / g - 1.0)).max(0.1);
        let mut next = g - halley;
        if next <= 0.0 {
            next = 0.5 * g;
        }
        let done = (next - g).abs() <= 1e-15 * g;
        g = next;
        if done {
            break;
        }
    }
    2.0 * g
}

/// Bounds `(low, high)` on a deviation `sigma` from `edf` degrees of freedom at confidence
/// `level` (e.g. 0.683), NIST SP 1065 eq. (45).
pub fn confidence_bounds(sigma: f64, edf: f64, level: f64) -> Result<(f64, f64), AllanError> {
    if !(level > 0.0 && level < 1.0) {
        return Err(AllanError::BadConfidence(level));
    }
    let p_lo = 0.5 * (1.0 - level);
    let chi_lo = chi2_quantile(p_lo, edf);
    let chi_hi = chi2_quantile(1.0 - p_lo, edf);
    Ok((sigma * (edf / chi_hi).sqrt(), sigma * (edf / chi_lo).sqrt()))
}

/// Simple EDF formulas (NIST SP 1065 Table 5) for the overlapping Allan variance,
/// `n` angle points, cluster size `m`.
pub fn edf_simple(n: usize, m: usize, alpha: i32) -> Result<f64, AllanError> {
    let n = n as f64;
    let m = m as f64;
    let edf = match alpha {
        2 => (n + 1.0) * (n - 2.0 * m) / (2.0 * (n - m)),
        1 => {
            let a = (n - 1.0) / (2.0 * m);
            let b = (2.0 * m + 1.0) * (n - 1.0) / 4.0;
            (a.ln() * b.ln()).sqrt().exp()
        }
        0 => {
            (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n)
                * (4.0 * m * m / (4.0 * m * m + 5.0))
        }
        -1 => {
            if m < 2.0 {
                2.0 * (n - 2.0) / (2.3 * n - 4.9)
            } else {
                5.0 * n * n / (4.0 * m * (n + 3.0 * m))
            }
        }
        -2 => {
            (n - 2.0) / (m * (n - 3.0).powi(2))
                * ((n - 1.0).powi(2) - 3.0 * m * (n - 1.0) + 4.0 * m * m)
        }
        other => return Err(AllanError::BadAlpha(other)),
    };
    Ok(edf)
}

/// Greenhall's sw(t, alpha), eq. (7).
fn sw(t: f64, alpha: i32) -> f64 {
    let lg = |p: i32| {
        if t == 0.0 {
            0.0
        } else {
            t.powi(p) * t.abs().ln()
        }
    };
    match alpha {
        2 => -t.abs(),
        1 => lg(2),
        0 => t.abs().powi(3),
        -1 => lg(4),
        -2 => t.abs().powi(5),
        -3 => lg(6),
        _ => t.abs().powi(7),
    }
}

/// sx(t, F, alpha), eq. (8); `f = None` means F = infinity.
fn sx(t: f64, f: Option<f64>, alpha: i32) -> f64 {
    match f {
        None => sw(t, alpha + 2),
        Some(f) => f * f * (2.0 * sw(t, alpha) - sw(t - 1.0 / f, alpha) - sw(t + 1.0 / f, alpha)),
    }
}

/// sz(t, F, alpha, d), eq. (9): binomial d-th difference of sx.
fn sz(t: f64, f: Option<f64>, alpha: i32, d: u32) -> f64 {
    let coef: &[f64] = match d {
        1 => &[2.0, -1.0],
        2 => &[6.0, -4.0, 1.0],
        _ => &[20.0, -15.0, 6.0, -1.0],
    };
    let mut s = coef[0] * sx(t, f, alpha);
    for (k, &c) in coef.iter().enumerate().skip(1) {
        let k = k as f64;
        s += c * (sx(t - k, f, alpha) + sx(t + k, f, alpha));
    }
    s
}

/// BasicSum, eq. (10).
fn basic_sum(j: f64, m_terms: f64, s: f64, f: Option<f64>, alpha: i32, d: u32) -> f64 {
    let mut sum = sz(0.0, f, alpha, d).powi(2);
    sum += (1.0 - j / m_terms) * sz(j / s, f, alpha, d).powi(2);
    let mut jj = 1.0;
    while jj < j {
        sum += 2.0 * (1.0 - jj / m_terms) * sz(jj / s, f, alpha, d).powi(2);
        jj += 1.0;
    }
    sum
}

/// Table 1 (modified variances, r > d + 1): (a0, a1).
fn table1(alpha: i32, d: u32) -> (f64, f64) {
    const T: [[(f64, f64); 3]; 7] = [
        [
            (2.0 / 3.0, 1.0 / 3.0),
            (7.0 / 9.0, 0.5),
            (22.0 / 25.0, 2.0 / 3.0),
        ],
        [(0.840, 0.345), (0.997, 0.616), (1.141, 0.843)],
        [(1.079, 0.368), (1.033, 0.607), (1.184, 0.848)],
        [(-1.0, -1.0), (1.048, 0.534), (1.180, 0.816)],
        [(-1.0, -1.0), (1.302, 0.535), (1.175, 0.777)],
        [(-1.0, -1.0), (-1.0, -1.0), (1.194, 0.703)],
        [(-1.0, -1.0), (-1.0, -1.0), (1.489, 0.702)],
    ];
    T[(2 - alpha) as usize][(d - 1) as usize]
}

/// Table 2 (unmodified variances, r > d + 1): (a0, a1).
fn table2(alpha: i32, d: u32) -> (f64, f64) {
    const T: [[(f64, f64); 3]; 7] = [
        [(1.5, 0.5), (35.0 / 18.0, 1.0), (231.0 / 100.0, 1.5)],
        [(78.6, 25.2), (790.0, 410.0), (9950.0, 6520.0)],
        [
            (2.0 / 3.0, 1.0 / 6.0),
            (2.0 / 3.0, 1.0 / 3.0),
            (7.0 / 9.0, 0.5),
        ],
        [(-1.0, -1.0), (0.852, 0.375), (0.997, 0.617)],
        [(-1.0, -1.0), (1.079, 0.368), (1.033, 0.607)],
        [(-1.0, -1.0), (-1.0, -1.0), (1.053, 0.553)],
        [(-1.0, -1.0), (-1.0, -1.0), (1.302, 0.535)],
    ];
    T[(2 - alpha) as usize][(d - 1) as usize]
}

/// Table 3 (unmodified, alpha = +1): (b0, b1).
fn table3(d: u32) -> (f64, f64) {
    [(6.0, 4.0), (15.23, 12.0), (47.8, 40.0)][(d - 1) as usize]
}

/// Greenhall–Riley EDF for a d-th difference variance (d = 2 Allan, 3 Hadamard) at cluster
/// size `m` over `n` angle points, noise exponent `alpha` (needs alpha + 2d > 1).
pub fn edf_greenhall(
    alpha: i32,
    d: u32,
    m: usize,
    n: usize,
    overlapping: bool,
    modified: bool,
) -> Result<f64, AllanError> {
    if !(1..=3).contains(&d) || !(-4..=2).contains(&alpha) || alpha + 2 * d as i32 <= 1 {
        return Err(AllanError::BadAlpha(alpha));
    }
    let mf = m as f64;
    let df = d as f64;
    let f_factor = if modified { 1.0 } else { mf };
    let s = if overlapping { mf } else { 1.0 };
    let l = mf / f_factor + mf * df;
    let m_terms = 1.0 + (s * (n as f64 - l) / mf).floor();
    if m_terms < 1.0 {
        return Err(AllanError::TooFewSamples {
            got: n,
            need: l as usize + 1,
        });
    }
    let j = m_terms.min((df + 1.0) * s);
    let j_max = 100.0;
    let r = m_terms / s;
    let inv = if modified {
        if j <= j_max {
            basic_sum(j, m_terms, s, Some(1.0), alpha, d)
                / (sz(0.0, Some(1.0), alpha, d).powi(2) * m_terms)
        } else if r > df + 1.0 {
            let (a0, a1) = table1(alpha, d);
            (a0 - a1 / r) / r
        } else {
            let mp = j_max / r;
            basic_sum(j_max, j_max, mp, Some(1.0), alpha, d)
                / (sz(0.0, Some(1.0), alpha, d).powi(2) * j_max)
        }
    } else if alpha <= 0 {
        if j <= j_max {
            let fp = if mf * (df + 1.0) <= j_max {
                Some(mf)
            } else {
                None
            };
            basic_sum(j, m_terms, s, fp, alpha, d) / (sz(0.0, fp, alpha, d).powi(2) * m_terms)
        } else if r > df + 1.0 {
            let (a0, a1) = table2(alpha, d);
            (a0 - a1 / r) / r
        } else {
            let mp = j_max / r;
            basic_sum(j_max, j_max, mp, None, alpha, d) / (sz(0.0, None, alpha, d).powi(2) * j_max)
        }
    } else if alpha == 1 {
        if j <= j_max {
            basic_sum(j, m_terms, s, Some(mf), 1, d) / (sz(0.0, Some(mf), 1, d).powi(2) * m_terms)
        } else if r > df + 1.0 {
            let (a0, a1) = table2(1, d);
            let (b0, b1) = table3(d);
            (a0 - a1 / r) / ((b0 + b1 * mf.ln()).powi(2) * r)
        } else {
            let mp = j_max / r;
            let (b0, b1) = table3(d);
            basic_sum(j_max, j_max, mp, Some(mp), 1, d) / ((b0 + b1 * mf.ln()).powi(2) * j_max)
        }
    } else {
        // alpha = +2, unmodified: case 4 for ceil(r) > d; below that (a handful of terms)
        // the same expression is used, clamped so the EDF stays >= 1.
        let a0 = binom(4 * d, 2 * d) / binom(2 * d, d).powi(2);
        let a1 = df / 2.0;
        ((a0 - a1 / r) / m_terms).max(f64::MIN_POSITIVE)
    };
    Ok((1.0 / inv).max(1.0))
}

fn binom(n: u32, k: u32) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn chi2_quantiles_match_known_values() {
        // Standard table values (e.g. NIST/SEMATECH e-Handbook chi-square table).
        let cases = [
            (0.95, 1.0, 3.841_458_820_694_124),
            (0.5, 1.0, 0.454_936_423_119_572_7),
            (0.95, 10.0, 18.307_038_053_275_146),
            (0.05, 10.0, 3.940_299_136_119_084),
            (0.99, 100.0, 135.806_723_171_026_7),
            // The attitude filter's innovation gates (1 and 3 dof; mpmath 1.3, 30 digits).
            (0.99, 1.0, 6.634_896_601_021_214),
            (0.999, 1.0, 10.827_566_170_662_731),
            (0.5, 3.0, 2.365_973_884_375_338),
            (0.95, 3.0, 7.814_727_903_251_178),
            (0.99, 3.0, 11.344_866_730_144_37),
            (0.999, 3.0, 16.266_236_196_238_13),
        ];
        for (p, k, want) in cases {
            let got = chi2_quantile(p, k);
            assert!(rel(got, want) < 1e-10, "p={p} k={k}: {got} vs {want}");
        }
        // Closed forms: k = 2 is exponential, -2 ln(1-p); k = 1 at erf(1/sqrt2) is 1.
        for p in [0.001f64, 0.158, 0.5, 0.9, 0.999] {
            let want = -2.0 * (1.0 - p).ln();
            assert!(rel(chi2_quantile(p, 2.0), want) < 1e-12);
        }
        assert!(rel(chi2_quantile(ONE_SIGMA, 1.0), 1.0) < 1e-10);
        // Large k stays near the mean.
        let big = chi2_quantile(0.5, 1e6);
        assert!(rel(big, 1e6 - 2.0 / 3.0) < 1e-9);
        assert!(chi2_quantile(0.0, 3.0).is_nan());
    }

    #[test]
    fn large_k_quantiles_match_reference_values() {
        // scipy.stats.chi2.ppf at the one-sigma tails and a far tail (Cornish–Fisher side).
        let p = 0.5 * (1.0 - ONE_SIGMA);
        let cases = [
            (p, 2e4, 19_800.003_334_823_487),
            (1.0 - p, 2e4, 20_199.996_668_139_538),
            (p, 1e5, 99_552.787_895_509_1),
            (1.0 - p, 1e5, 100_447.212_105_083_5),
            (p, 3.3e6, 3_297_430.953_743_775_4),
            (1.0 - p, 3.3e6, 3_302_569.046_256_242_3),
            (0.001, 5e4, 49_028.479_631_383_67),
        ];
        for (p, k, want) in cases {
            let got = chi2_quantile(p, k);
            assert!(rel(got, want) < 1e-11, "p={p} k={k}: {got} vs {want}");
        }
        // Both sides of the switch agree.
        let below = chi2_quantile(p, CORNISH_FISHER_K * (1.0 - 1e-12));
        let above = chi2_quantile(p, CORNISH_FISHER_K);
        assert!(rel(below, above) < 1e-10, "{below} vs {above}");
    }

    #[test]
    fn ln_gamma_matches_factorials() {
        assert!((ln_gamma(1.0)).abs() < 1e-14);
        assert!(rel(ln_gamma(11.0), (3_628_800f64).ln()) < 1e-14);
        assert!(rel(ln_gamma(0.5), std::f64::consts::PI.sqrt().ln()) < 1e-13);
    }

    #[test]
    fn greenhall_white_fm_tends_to_the_simple_formula() {
        // For white FM, overlapped Allan, the simple approximation is within ~10 % of
        // Greenhall (the exact EDF; checked against Stable32 in tests/integration/stable32.rs).
        let g = edf_greenhall(0, 2, 8, 10_001, true, false).unwrap();
        let s = edf_simple(10_001, 8, 0).unwrap();
        assert!(rel(g, s) < 0.12, "{g} vs {s}");
        // Non-overlapped m = 1 white FM Allan: edf close to the number of terms.
        let e = edf_greenhall(0, 2, 1, 1001, false, false).unwrap();
        assert!(e > 600.0 && e < 1000.0, "{e}");
    }

    #[test]
    fn student_t_quantiles_match_the_tables() {
        // t_nu(0.9995) (two-sided 0.001), and t_nu(0.975), from standard tables.
        for (nu, p, t) in [
            (1.0, 0.9995, 636.619),
            (2.0, 0.9995, 31.599),
            (3.0, 0.9995, 12.924),
            (4.0, 0.9995, 8.610),
            (5.0, 0.9995, 6.869),
            (6.0, 0.9995, 5.959),
            (6.5, 0.9995, 5.6528),
            (10.0, 0.9995, 4.587),
            (30.0, 0.9995, 3.646),
            (120.0, 0.9995, 3.3735),
            (10.0, 0.975, 2.228),
        ] {
            let q = student_t_quantile(p, nu);
            // The expansion (non-integer nu) to 1 %; the exact inversion to table digits.
            let tol = if nu.fract() != 0.0 { 1e-2 } else { 1e-4 };
            assert!((q / t - 1.0).abs() < tol, "nu {nu} p {p}: {q} vs {t}");
        }
        assert!(student_t_quantile(0.9995, 0.5).is_nan());
    }
}
