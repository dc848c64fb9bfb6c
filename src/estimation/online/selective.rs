//! The 68 % interval of a term that is reported as measured *because* its read-off came
//! out significant (issue 18 item 3). Pure; no I/O.
//!
//! # Why an ordinary `c +- s` is wrong there
//!
//! A read-off `c` (a noise coefficient, with standard error `s`) is reported as measured
//! only when `c > T s` ([`super::estimate`], step 3; `T = 2`). Where the data barely
//! resolve a term (the bias instability of a flicker-dominated gyro in 10 minutes, the
//! RRW of an RRW-dominated one), only the runs whose `c` came out high pass, so among the
//! measured runs `c` is biased up and `c +- s` covers the truth too rarely (Monte Carlo,
//! 100 seeds: RRW in 10 min measured in 3-10 of 300 gyro-runs, none covered) or, mixed
//! with the runs far above the threshold, at the wrong rate (bias instability: 0.76-0.81
//! with mean z +0.7). This is the winner's curse of a detection threshold (Zhong and
//! Prentice, Biostatistics 9(4), 2008; Ghosh, Zou and Wright, Am. J. Hum. Genet. 82(5),
//! 2008): the calibrated statement is conditional on the selection.
//!
//! # The construction
//!
//! In units of `s`, `z = c / s` is taken as normal with mean `theta >= 0` (a coefficient
//! is non-negative) and unit variance, seen only when `z > T`. Its density given the
//! selection is the truncated normal
//!
//! ```text
//! g(z; theta) = phi(z - theta) / Phi(theta - T),   z > T,
//! ```
//!
//! the conditional model of post-selection inference (Lee, Sun, Sun and Taylor, "Exact
//! post-selection inference, with application to the lasso", Ann. Statist. 44(3), 2016;
//! Fithian, Sun and Taylor, "Optimal inference after model selection", 2014). It is an
//! exponential family in `theta`, `log g = z theta - A(theta) + const(z)` with
//! `A(theta) = theta^2 / 2 + ln Phi(theta - T)` convex. The interval is Neyman's
//! construction with the likelihood-ratio ordering of Feldman and Cousins (Phys. Rev. D
//! 57, 3873, 1998), applied to `g`: for each `theta` the acceptance interval `[z1, z2]`
//! holds the `z` of largest `R = g(z; theta) / g(z; theta_hat(z))`, `theta_hat` the
//! maximum-likelihood `theta >= 0`, until it has probability 0.6827; the interval for an
//! observed `z` is every `theta` whose acceptance interval contains it. So
//!
//! - it covers the truth in 68.27 % of the *selected* runs, for every `theta >= 0` (the
//!   unit tests check it by simulation and against an independent SciPy computation);
//! - it is never empty and never leaves `theta >= 0` (the plain conditional interval of
//!   Lee et al. is empty just above the threshold once `theta >= 0` is imposed: that is
//!   what the ordering repairs, as it does for an unconditional bound);
//! - above `z = 9` it is `z +- 1` (the selection no longer matters: `Phi(-7)` is 1e-12).
//!
//! `theta_hat` needs no root-finding: `A'(theta) = theta + lambda(theta - T)` (`lambda =
//! phi / Phi`, the inverse Mills ratio) is increasing, so the points with `theta_hat = h >
//! 0` are `z = A'(h)`, and `z <= A'(0)` has `theta_hat = 0`. The belt is tabulated once
//! per process on `theta` in steps of [`STEP`] up to [`THETA_MAX`] (43 ms in a release
//! build here, at the first estimate) and read by linear interpolation.
//!
//! An interval that reaches zero says the term may be absent. [`super::estimate`] writes
//! it `0 +- top` rather than by its midpoint: the conditional maximum-likelihood `theta`
//! is 0 for every `z <= A'(0) = 2.37`, and the midpoint form's `3 sigma` (from `-top` to
//! `2 top`) is far narrower than the selection's own 99.7 % interval (in the Monte Carlo
//! of the 40 min RRW, seeds 0-99, it put the truth outside 3 sigma in 6 of 300 gyro-runs,
//! every one of them such an interval; written `0 +- top`, in 1). [`super::retune`] takes it as no evidence
//! to move the parameter either way, and its drift check as a K of up to `3 top`.

use std::sync::OnceLock;

/// The detection threshold in sigmas: measured when the coefficient exceeds `T` of its
/// standard errors (`1 / MAX_REL_SIGMA` of [`super::estimate`]).
pub(crate) const T: f64 = 2.0;
/// Confidence of the interval: erf(1/sqrt 2).
const LEVEL: f64 = crate::estimation::allan::ONE_SIGMA;
/// Grid of the tabulated belt, in sigmas.
const STEP: f64 = 0.02;
/// Largest tabulated `theta`; above `THETA_MAX - 1` the interval is `z +- 1`.
const THETA_MAX: f64 = 10.0;

fn cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

fn pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// `(A'(h), A(h))` for `h >= 0`: `A'(h) = h + lambda(h - T)` is the `z` whose
/// maximum-likelihood `theta` is `h`, and `A(h) = h^2 / 2 + ln Phi(h - T)` (`h >= 0`, so
/// `Phi(h - T) >= Phi(-T)`: no underflow).
fn a_and_prime(h: f64) -> (f64, f64) {
    let p = cdf(h - T);
    (h + pdf(h - T) / p, 0.5 * h * h + p.ln())
}

/// Bisection of a monotone `f` on `[lo, hi]` for `f = 0` (44 halvings: below 1e-12 of
/// the bracket).
fn bisect(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    let f_lo = f(lo);
    for _ in 0..44 {
        let mid = 0.5 * (lo + hi);
        if (f(mid) > 0.0) == (f_lo > 0.0) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The acceptance interval `[z1, z2]` of `theta` at the level `LEVEL`.
fn belt(theta: f64) -> (f64, f64) {
    let (z0, a0) = a_and_prime(0.0);
    let (_, a_theta) = a_and_prime(theta);
    // ln R at the point z = A'(h) whose theta_hat is h.
    let log_r = |h: f64| {
        let (z, a_h) = a_and_prime(h);
        (z * (theta - h) - a_theta + a_h, z)
    };
    // Parametrised by the right end's `theta_hat`, `h2 > theta` (right of the mode
    // `z = A'(theta)`, where R = 1, ln R falls with h): its level `lk = ln R(z2)`, and the
    // left end at the same level: left of the mode with h down to 0, then, where
    // theta_hat = 0 (z from A'(0) down to T), on `ln R = z theta - A(theta) + A(0)`, a line.
    let ends = |h2: f64| {
        let (lk, z2) = log_r(h2);
        let z1 = if theta > 0.0 && log_r(0.0).0 < lk {
            log_r(bisect(0.0, theta, |h| log_r(h).0 - lk)).1
        } else if theta > 0.0 {
            ((lk + a_theta - a0) / theta).clamp(T, z0)
        } else {
            T
        };
        (z1, z2)
    };
    let norm = cdf(theta - T);
    // The probability grows with h2; 6 sigmas right of theta hold more than the level.
    let h2 = bisect(theta, theta + 6.0, |h2| {
        let (z1, z2) = ends(h2);
        (cdf(z2 - theta) - cdf(z1 - theta)) / norm - LEVEL
    });
    ends(h2)
}

/// The tabulated belt: `z1`, `z2` at `theta = k STEP`.
fn table() -> &'static [(f64, f64)] {
    static TABLE: OnceLock<Vec<(f64, f64)>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let n = (THETA_MAX / STEP).round() as usize;
        (0..=n).map(|k| belt(k as f64 * STEP)).collect()
    })
}

/// The `theta` where the tabulated, non-decreasing `end` of the belt crosses `z`, by
/// linear interpolation; `None` when `z` is beyond the table.
fn crossing(tab: &[(f64, f64)], z: f64, end: impl Fn(&(f64, f64)) -> f64) -> Option<f64> {
    let k = tab.partition_point(|b| end(b) < z);
    if k == 0 {
        return Some(0.0);
    }
    let (e0, e1) = (end(tab.get(k - 1)?), end(tab.get(k)?));
    let f = if e1 > e0 { (z - e0) / (e1 - e0) } else { 0.0 };
    Some(((k - 1) as f64 + f) * STEP)
}

/// The selection-adjusted 68.27 % interval `[lo, hi]` of `theta`, in sigmas, for an
/// observed `z > T` (the module doc). `z <= T` is outside the construction's domain and
/// is treated as just above the threshold.
fn interval(z: f64) -> (f64, f64) {
    let z = z.max(T);
    if z >= THETA_MAX - 1.0 {
        return (z - 1.0, z + 1.0);
    }
    let tab = table();
    // lo: the smallest theta whose z2 reaches z; hi: the largest whose z1 does not pass it.
    let lo = crossing(tab, z, |b| b.1).unwrap_or(z - 1.0);
    let hi = match tab.partition_point(|b| b.0 <= z) {
        k if k >= tab.len() => z + 1.0,
        // Every theta up to index k - 1 has z1 <= z: interpolate z1 between k - 1 and k.
        k => {
            let (e0, e1) = (tab[k - 1].0, tab[k].0);
            let f = if e1 > e0 { (z - e0) / (e1 - e0) } else { 0.0 };
            ((k - 1) as f64 + f) * STEP
        }
    };
    (lo.max(0.0), hi.max(lo))
}

/// [`interval`] for a coefficient `c` with standard error `s`, in the coefficient's units;
/// `s = 0` (no error) gives `[c, c]`.
pub(crate) fn coefficient_interval(c: f64, s: f64) -> (f64, f64) {
    if s > 0.0 {
        let (lo, hi) = interval(c / s);
        (lo * s, hi * s)
    } else {
        (c, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_coefficient_without_error_is_its_own_interval() {
        assert_eq!(coefficient_interval(3.0, 0.0), (3.0, 3.0));
        let (lo, hi) = coefficient_interval(30.0, 1.5);
        assert!(
            (lo - 28.5).abs() < 1e-9 && (hi - 31.5).abs() < 1e-9,
            "{lo} {hi}"
        );
    }

    #[test]
    fn far_above_the_threshold_it_is_the_plain_interval() {
        for z in [8.5, 8.99, 9.0, 40.0] {
            let (lo, hi) = interval(z);
            assert!((lo - (z - 1.0)).abs() < 2e-3, "z {z}: lo {lo}");
            assert!((hi - (z + 1.0)).abs() < 2e-3, "z {z}: hi {hi}");
        }
    }

    /// Against an independent computation (SciPy 1.x: `scipy.stats.norm`, the maximum
    /// likelihood `theta >= 0` by `brentq` at each `z`, the level by `brentq` on a grid of
    /// 0.02 in theta: `bench/selective_reference.py`), within that grid.
    #[test]
    fn the_belt_matches_an_independent_computation() {
        for (z, lo, hi) in [
            (2.1, 0.0, 0.9),
            (2.3, 0.0, 2.22),
            (2.6, 0.32, 3.16),
            (3.0, 1.10, 3.82),
            (3.5, 1.92, 4.44),
            (4.0, 2.68, 4.98),
            (5.0, 3.94, 5.98),
        ] {
            let (l, h) = interval(z);
            assert!((l - lo).abs() < 0.03, "z {z}: lo {l} against {lo}");
            assert!((h - hi).abs() < 0.03, "z {z}: hi {h} against {hi}");
        }
    }

    #[test]
    fn the_interval_grows_with_z_and_is_never_empty() {
        let mut last = (0.0, 0.0);
        for k in 0..=600 {
            let z = T + 1e-6 + k as f64 * 0.01;
            let (lo, hi) = interval(z);
            assert!(hi > lo || (lo == 0.0 && hi >= 0.0), "z {z}: [{lo}, {hi}]");
            assert!(lo >= last.0 - 1e-9 && hi >= last.1 - 1e-9, "z {z}");
            last = (lo, hi);
        }
    }

    /// The property it is for: among the draws `z ~ N(theta, 1)` that pass `z > T`, the
    /// interval covers `theta` in 68.27 % of them, for small and large `theta` alike
    /// (the plain `z +- 1` never covers a `theta <= T - 1`: every selected `z` is above
    /// `theta + 1`).
    #[test]
    fn it_covers_the_truth_in_68_percent_of_the_selected_draws() {
        use crate::sim::rng::Stream;
        let mut rng = Stream::new(11, 0);
        for theta in [0.0, 0.5, 1.0, 2.0, 3.0, 5.0] {
            let (mut n, mut covered, mut plain) = (0usize, 0usize, 0usize);
            while n < 20_000 {
                let z = theta + rng.normal();
                if z <= T {
                    continue;
                }
                n += 1;
                let (lo, hi) = interval(z);
                covered += usize::from(lo <= theta && theta <= hi);
                plain += usize::from((z - theta).abs() <= 1.0);
            }
            let (rate, plain) = (covered as f64 / n as f64, plain as f64 / n as f64);
            assert!(
                (rate - LEVEL).abs() < 0.015,
                "theta {theta}: coverage {rate}"
            );
            if theta <= T - 1.0 {
                assert!(plain == 0.0, "theta {theta}: plain coverage {plain}");
            }
        }
    }
}
