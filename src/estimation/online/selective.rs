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
//! 100 seeds: RRW in 10 min measured in 3 of 300 gyro-runs on one seed set and 10 on
//! another, none covered) or, mixed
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
//! - above `z = 9` it is `z +- 1`: the selection no longer matters (the table meets it
//!   there to 1e-4, the unit tests check it).
//!
//! `theta_hat` needs no root-finding: `A'(theta) = theta + lambda(theta - T)` (`lambda =
//! phi / Phi`, the inverse Mills ratio) is increasing, so the points with `theta_hat = h >
//! 0` are `z = A'(h)`, and `z <= A'(0)` has `theta_hat = 0`. The belt is tabulated once
//! per process on `theta` in steps of [`STEP`] (59 ms in a release build here, at
//! the first estimate) and read by linear interpolation. A second belt at 99.73 % (`3
//! sigma`, 93 ms, built only when first asked for) gives the largest value the data allow, for
//! the retune's drift check ([`coefficient_limit`]).
//!
//! An interval that reaches zero (here for `z` up to 2.45) says the term may be absent.
//! [`super::estimate`] writes it `0 +- top` rather than by its midpoint: the conditional
//! maximum-likelihood `theta` is 0 for every `z <= A'(0) = 2.37`, and the midpoint form's
//! `3 sigma` (from `-top` to `2 top`) is far narrower than the selection's own 99.7 %
//! interval (in the Monte Carlo of the 40 min RRW, seeds 0-99, it put the truth outside
//! 3 sigma in 6 of 300 gyro-runs, every one of them such an interval; written `0 +- top`,
//! in 1). [`super::retune`] takes it as no evidence to move the parameter either way, and
//! its drift check takes such a K at the top of its 99.73 % interval.

use std::sync::OnceLock;

/// The detection threshold in sigmas: measured when the coefficient exceeds `T` of its
/// standard errors (`1 / MAX_REL_SIGMA` of [`super::estimate`]).
pub(crate) const T: f64 = 2.0;
/// Grid of the tabulated belts, in sigmas.
const STEP: f64 = 0.02;

/// A confidence level and its belt's extent.
struct Level {
    /// Probability of each acceptance interval.
    p: f64,
    /// Far above the threshold the interval is `z +- half`.
    half: f64,
    /// Largest tabulated `theta`, `2 half + T + 5 + half`: from `z >= theta_max - half` on,
    /// `z +- half` is used, and every `theta` of that interval has its acceptance interval
    /// starting 5 sigmas or more above `T`, where the selection changes probabilities by
    /// `Phi(-5)`, 3e-7.
    theta_max: f64,
}

/// The reported interval: erf(1/sqrt 2).
const ONE: Level = Level {
    p: crate::estimation::allan::ONE_SIGMA,
    half: 1.0,
    theta_max: 10.0,
};
/// The `3 sigma` limit of the retune's drift check: erf(3/sqrt 2).
const THREE: Level = Level {
    p: 0.997_300_203_936_739_8,
    half: 3.0,
    theta_max: 16.0,
};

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

/// The acceptance interval `[z1, z2]` of `theta` at probability `p`.
fn belt(theta: f64, p: f64) -> (f64, f64) {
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
    // The probability grows with h2; 8 sigmas right of theta hold more than either level.
    let h2 = bisect(theta, theta + 8.0, |h2| {
        let (z1, z2) = ends(h2);
        (cdf(z2 - theta) - cdf(z1 - theta)) / norm - p
    });
    ends(h2)
}

/// The tabulated belt of `level`: `z1`, `z2` at `theta = k STEP`, once per process.
fn table(level: &Level, cell: &'static OnceLock<Vec<(f64, f64)>>) -> &'static [(f64, f64)] {
    cell.get_or_init(|| {
        let n = (level.theta_max / STEP).round() as usize;
        (0..=n).map(|k| belt(k as f64 * STEP, level.p)).collect()
    })
}

/// The `theta` where the tabulated, non-decreasing `end` of the belt reaches `z`, by
/// linear interpolation between the rows around it.
fn crossing(tab: &[(f64, f64)], z: f64, end: impl Fn(&(f64, f64)) -> f64, above: f64) -> f64 {
    match tab.partition_point(|b| end(b) < z) {
        0 => 0.0,
        k if k >= tab.len() => above,
        k => {
            let (e0, e1) = (end(&tab[k - 1]), end(&tab[k]));
            let f = if e1 > e0 { (z - e0) / (e1 - e0) } else { 0.0 };
            ((k - 1) as f64 + f) * STEP
        }
    }
}

/// The selection-adjusted interval `[lo, hi]` of `theta` at `level`, in sigmas, for an
/// observed `z > T` (the module doc). `z <= T` (outside the construction's domain) and NaN
/// are taken as just above the threshold.
fn interval_at(z: f64, level: &Level, cell: &'static OnceLock<Vec<(f64, f64)>>) -> (f64, f64) {
    let z = z.max(T);
    if z >= level.theta_max - level.half {
        return (z - level.half, z + level.half);
    }
    let tab = table(level, cell);
    // lo: the smallest theta whose z2 reaches z. hi: the largest whose z1 does not pass z;
    // z1 stays at T for the smallest theta, so hi is where z1 first exceeds z.
    let lo = crossing(tab, z, |b| b.1, z - level.half);
    let hi = crossing(tab, z, |b| b.0, z + level.half);
    debug_assert!(hi >= lo, "z {z}: [{lo}, {hi}]");
    (lo.max(0.0), hi)
}

static ONE_TABLE: OnceLock<Vec<(f64, f64)>> = OnceLock::new();
static THREE_TABLE: OnceLock<Vec<(f64, f64)>> = OnceLock::new();

/// The 68.27 % interval of `theta` in sigmas.
fn interval(z: f64) -> (f64, f64) {
    interval_at(z, &ONE, &ONE_TABLE)
}

/// The reported 68.27 % interval for a coefficient `c` with standard error `s`, in the
/// coefficient's units; `s = 0` (no error) gives `[c, c]`.
pub(crate) fn coefficient_interval(c: f64, s: f64) -> (f64, f64) {
    if s > 0.0 {
        let (lo, hi) = interval(c / s);
        (lo * s, hi * s)
    } else {
        (c, c)
    }
}

/// The upper end of the 99.73 % (`3 sigma`) interval of the same construction, in the
/// coefficient's units: the largest the data allow, for the retune's drift check. Its
/// table is built only when first asked for.
pub(crate) fn coefficient_limit(c: f64, s: f64) -> f64 {
    if s > 0.0 {
        interval_at(c / s, &THREE, &THREE_TABLE).1 * s
    } else {
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_coefficient_without_error_is_its_own_interval() {
        assert_eq!(coefficient_interval(3.0, 0.0), (3.0, 3.0));
        assert_eq!(coefficient_limit(3.0, 0.0), 3.0);
        let (lo, hi) = coefficient_interval(30.0, 1.5);
        assert!(
            (lo - 28.5).abs() < 1e-9 && (hi - 31.5).abs() < 1e-9,
            "{lo} {hi}"
        );
    }

    /// Just below the switch to `z +- half` the table already gives it (so the switch is
    /// seamless), and well inside the table it does not (so the selection matters there).
    #[test]
    fn far_above_the_threshold_the_table_becomes_the_plain_interval() {
        for (level, cell) in [(&ONE, &ONE_TABLE), (&THREE, &THREE_TABLE)] {
            let z = level.theta_max - level.half - 1e-9;
            let (lo, hi) = interval_at(z, level, cell);
            assert!((lo - (z - level.half)).abs() < 1e-4, "z {z}: lo {lo}");
            assert!((hi - (z + level.half)).abs() < 1e-4, "z {z}: hi {hi}");
            let z = T + 0.5;
            let (lo, _) = interval_at(z, level, cell);
            assert!(lo < z - level.half - 0.1 || lo == 0.0, "z {z}: lo {lo}");
        }
    }

    /// The belt's ends against an independent computation: `bench/selective_reference.py`
    /// (SciPy: the maximum-likelihood `theta >= 0` by `brentq` at every `z`, both ends and
    /// the level by nested `brentq`), printed to 16 digits by its `--belt` option.
    #[test]
    fn the_belt_matches_an_independent_computation() {
        for (theta, p, z1, z2) in [
            (0.0, ONE.p, 2.0, 2.446_184_446_560_112_6),
            (0.5, ONE.p, 2.058_135_507_698_51, 2.697_510_877_885_788_4),
            (1.0, ONE.p, 2.108_544_301_709_321, 2.951_460_690_115_273_3),
            (2.0, ONE.p, 2.250_254_183_637_348, 3.556_028_593_029_551),
            (3.5, ONE.p, 2.778_329_378_310_753_7, 4.637_471_682_555_389),
            (0.0, THREE.p, 2.0, 3.840_385_148_234_583_7),
            (1.0, THREE.p, 2.0, 4.333_802_813_570_431),
            (3.0, THREE.p, 2.0, 5.837_775_065_702_25),
        ] {
            let (a, b) = belt(theta, p);
            assert!(
                (a - z1).abs() < 1e-8,
                "theta {theta} p {p}: z1 {a} against {z1}"
            );
            assert!(
                (b - z2).abs() < 1e-8,
                "theta {theta} p {p}: z2 {b} against {z2}"
            );
        }
    }

    /// Monotone in z, and never empty: checked before `interval_at` clamps `lo` at 0.
    #[test]
    fn the_interval_grows_with_z_and_is_never_empty() {
        for (level, cell) in [(&ONE, &ONE_TABLE), (&THREE, &THREE_TABLE)] {
            let tab = table(level, cell);
            let mut last = (0.0, 0.0);
            for k in 0..=1400 {
                let z = T + 1e-6 + k as f64 * 0.01;
                let lo = crossing(tab, z, |b| b.1, z - level.half);
                let hi = crossing(tab, z, |b| b.0, z + level.half);
                assert!(hi >= lo && hi > 0.0, "z {z}: [{lo}, {hi}]");
                assert!(lo >= last.0 - 1e-9 && hi >= last.1 - 1e-9, "z {z}");
                last = (lo, hi);
            }
        }
    }

    /// The property it is for: among the draws `z ~ N(theta, 1)` that pass `z > T`, the
    /// interval covers `theta` in 68.27 % of them (and the 3 sigma one in 99.73 %), for
    /// small and large `theta` alike. (The plain `z +- 1` covers none at `theta <= 1`
    /// and 81 % at `theta = 3`.)
    #[test]
    fn it_covers_the_truth_in_68_percent_of_the_selected_draws() {
        use crate::sim::rng::Stream;
        let mut rng = Stream::new(11, 0);
        for theta in [0.0, 0.5, 1.0, 2.0, 3.0, 5.0] {
            let (mut n, mut covered, mut outside_3) = (0usize, 0usize, 0usize);
            while n < 20_000 {
                let z = theta + rng.normal();
                if z <= T {
                    continue;
                }
                n += 1;
                let (lo, hi) = interval(z);
                covered += usize::from(lo <= theta && theta <= hi);
                outside_3 += usize::from(coefficient_limit(z, 1.0) < theta);
            }
            let rate = covered as f64 / n as f64;
            assert!(
                (rate - ONE.p).abs() < 0.015,
                "theta {theta}: coverage {rate}"
            );
            // One side of a 99.73 % interval: at most 0.27 % (about 54 of 20,000).
            assert!(
                outside_3 <= 90,
                "theta {theta}: {outside_3} above the 3 sigma limit"
            );
        }
    }
}
