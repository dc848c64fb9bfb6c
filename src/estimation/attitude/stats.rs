//! Chi-square quantiles for the innovation gates (computed once, at construction).
//!
//! Upper tails in closed form (Abramowitz & Stegun 26.4.4-5), `s = sqrt(x / 2)`:
//!
//! ```text
//! Q(x; 1) = erfc(s)
//! Q(x; 3) = erfc(s) + sqrt(2 x / pi) exp(-x / 2)
//! ```
//!
//! `erfc` from the Maclaurin series of `erf` below 2 (absolute error ~1e-15) and the
//! Laplace continued fraction from 2 on (relative error < 1e-13 with 120 terms). The quantile
//! `x_p` with `P(X <= x_p) = p` is found by bisection on the tail (monotone).

/// `erfc(x)` for `x >= 0`.
fn erfc(x: f64) -> f64 {
    if x < 2.0 {
        // erf(x) = 2/sqrt(pi) sum_n (-1)^n x^(2n+1) / (n! (2n+1)).
        let (x2, mut term, mut sum) = (x * x, x, x);
        for n in 1..120 {
            term *= -x2 / n as f64;
            let t = term / (2 * n + 1) as f64;
            sum += t;
            if t.abs() < 1e-18 * sum.abs() {
                break;
            }
        }
        1.0 - 2.0 / std::f64::consts::PI.sqrt() * sum
    } else {
        // erfc(x) = exp(-x^2)/sqrt(pi) / (x + (1/2)/(x + 1/(x + (3/2)/(x + ...)))).
        let mut f = x;
        for k in (1..=120).rev() {
            f = x + 0.5 * k as f64 / f;
        }
        (-x * x).exp() / (std::f64::consts::PI.sqrt() * f)
    }
}

/// `P(X > x)` for `X ~ chi-square(dof)`, `dof` 1 or 3.
fn upper_tail(x: f64, dof: u32) -> f64 {
    let s = (0.5 * x).sqrt();
    match dof {
        1 => erfc(s),
        _ => erfc(s) + (2.0 * x / std::f64::consts::PI).sqrt() * (-0.5 * x).exp(),
    }
}

/// The `p` quantile of chi-square with `dof` (1 or 3) degrees of freedom, `p` in (0, 1).
pub fn chi2_quantile(p: f64, dof: u32) -> f64 {
    let tail = 1.0 - p;
    let (mut lo, mut hi) = (0.0f64, 2000.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if upper_tail(mid, dof) > tail {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_the_printed_tables() {
        // Reference values: NIST/SEMATECH e-Handbook, table of the chi-square distribution.
        let cases = [
            (0.95, 1, 3.841),
            (0.99, 1, 6.635),
            (0.999, 1, 10.828),
            (0.50, 3, 2.366),
            (0.95, 3, 7.815),
            (0.99, 3, 11.345),
            (0.999, 3, 16.266),
        ];
        for (p, k, x) in cases {
            let q = chi2_quantile(p, k);
            assert!((q - x).abs() < 6e-4, "p {p} dof {k}: {q} vs {x}");
        }
        // chi2(1) quantile = (normal quantile of (1 + p) / 2)^2: 1.959964^2 at p = 0.95.
        assert!((chi2_quantile(0.95, 1) - 1.959_963_985_f64.powi(2)).abs() < 1e-8);
    }

    #[test]
    fn erfc_is_continuous_across_the_branch_and_matches_known_values() {
        // erfc(1), erfc(2), erfc(2.5), erfc(3) to 16 digits (A&S table 7.1, Wolfram).
        for (x, v) in [
            (1.0, 0.157_299_207_050_285_1),
            (2.0, 4.677_734_981_047_266e-3),
            (2.5, 4.069_520_174_449_59e-4),
            (3.0, 2.209_049_699_858_544e-5),
        ] {
            assert!(
                ((erfc(x) - v) / v).abs() < 1e-12,
                "erfc({x}) = {} vs {v}",
                erfc(x)
            );
        }
        let (below, above) = (erfc(2.0 - 1e-13), erfc(2.0));
        assert!(((below - above) / above).abs() < 1e-12);
    }
}
