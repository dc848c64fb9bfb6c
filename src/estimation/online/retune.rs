//! Guard rails between an online [`NoiseEstimate`](super::NoiseEstimate) and the filter's
//! [`ArrayNoise`]: what [`OnlineNoise::retune`](super::OnlineNoise::retune) may change.
//!
//! Scale terms (ARW N_i, RRW K_i, pooled over axes), with `r = max_step_ratio`:
//!
//! ```text
//! measured (Estimate)            target = value
//! measured, interval from zero   target = current      (the term may be absent)
//! upper bound U, current > U     target = U            (move down only, to the bound)
//! upper bound U, current <= U    target = current      (a bound never raises a value)
//! new = clamp(target, current / r, current * r)        (bounded change per retune)
//! ```
//!
//! A zero current K (drift modelled off) steps to `target / r`, then ratio-bounded. A
//! measured interval that starts at zero (written `0 +- top`, `value <= sigma`,
//! [`Estimate::reaches_zero`]: a read-off just above its detection threshold,
//! [`super::selective`]) does not say the term is there, and its top is a 68 % limit, too
//! weak to lower a parameter to: it moves nothing.
//!
//! Correlations, per pair i < j: if the fitted sigma is at most `max_rho_sigma`,
//! `new = current + clamp(est - current, -max_rho_step, max_rho_step)`, else unchanged.
//! The new matrix is then projected onto the correlation matrices with smallest eigenvalue
//! at least `min_eigenvalue` ([`nearest_correlation`]): eigenvalue clipping `C = V
//! max(Lambda, eps) V'`, then `D^-1/2 C D^-1/2` to restore the unit diagonal. That keeps R
//! positive definite and Q_b positive semi-definite for every N (for a uniform matrix it is
//! `rho > -1/(N-1)`, shifted by eps). The projection has priority over the step bound.
//!
//! Drift check. The fused rate's long-term drift is set by the first level's DC weights,
//! which are the minimum-drift weights `Q_b^-1 1 / (1' Q_b^-1 1)` of its drift model
//! (`optimal_weights`; `tests/integration/online_retune.rs` checks the drift they give
//! against `ErrorUnderTruth`, to 1e-4: Tikhonov and discretisation). Stepping some K_i and not others (a K that is only bounded is never
//! raised, and each moves by at most `r` per retune) can invert their order: a gyro whose
//! K is not yet resolved stays at the start-up value while the resolved ones climb, and
//! the weights then lean on the gyro that drifts most (in a Monte Carlo with a start-up K
//! of 1 deg/h/sqrt(h) and true K of 30, 42, 60, single runs reached 3.8 times the
//! start-up design's drift). So the new drift model (every K_i and rho_b) is applied only
//! if its weights do not raise the fused drift `w' Q_ref w` against the current model's,
//! under a reference `Q_ref`: each K_i at its measured value, a bounded one at its bound
//! (the largest the data allow, the pessimistic case for leaning on it; unbounded: the
//! larger of old and new), one whose interval starts at zero at the top of its 99.73 %
//! interval (`GyroNoise::rrw_limit`), the new rho_b. Otherwise the drift model is kept as it is
//! (`Why::DriftHeld`) and the white model still moves. A hold is a no-regression rule,
//! not an optimisation: it never moves the weights towards a model the data do not
//! support over the current one.

use crate::estimation::allan::Estimate;
use crate::estimation::fusion::matrix::sym_eigen;
use crate::estimation::fusion::{optimal_weights, ArrayNoise, Correlation, DEFAULT_TIKHONOV};

/// Why a parameter got its new value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Why {
    /// Set to the measured value.
    Measured,
    /// Moved towards the measured value (or bound) by the largest allowed step.
    StepLimited,
    /// Only an upper bound was measured, below the current value: lowered to it.
    LoweredToBound,
    /// Only an upper bound was measured, above the current value: kept.
    KeptUnderBound,
    /// Measured with an interval that starts at zero (the term may be absent): kept.
    KeptUnresolved,
    /// The drift model (every K_i and rho_b) was kept: the new one would have raised the
    /// fused drift under the estimate (module doc, "Drift check").
    DriftHeld,
}

/// Old and new value of one gyro's scale parameter, SI.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ParamChange {
    pub gyro: usize,
    pub old: f64,
    pub new: f64,
    pub why: Why,
}

/// What one retune did (for the logs).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RetuneEvent {
    /// Board seconds pushed when it happened.
    pub at_s: u64,
    /// Stationary seconds in the estimate.
    pub stationary_s: usize,
    /// ARW N_i, rad/sqrt(s).
    pub arw: Vec<ParamChange>,
    /// RRW K_i, rad/s/sqrt(s).
    pub rrw: Vec<ParamChange>,
    /// White-noise correlation matrix before and after, n x n row-major.
    pub rho_n_old: Vec<f64>,
    pub rho_n_new: Vec<f64>,
    /// Drift correlation matrix before and after.
    pub rho_b_old: Vec<f64>,
    pub rho_b_new: Vec<f64>,
    /// Pairs (i < j, both matrices) left unchanged for a too-uncertain estimate.
    pub rho_pairs_held: usize,
    /// Pairs moved by the full `max_rho_step` (not yet at the estimate).
    pub rho_pairs_step_limited: usize,
    /// The PSD projection changed the white / drift matrix.
    pub rho_n_projected: bool,
    pub rho_b_projected: bool,
    /// The drift model was kept (module doc, "Drift check"): the fused drift intensity
    /// under the reference model with the new drift model and with the old one,
    /// (rad/s)^2/s.
    pub drift_held: bool,
    pub drift_new_rad2_per_s3: f64,
    pub drift_old_rad2_per_s3: f64,
}

/// Limits applied by a retune (part of [`super::OnlineSettings`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rails {
    pub max_step_ratio: f64,
    pub max_rho_step: f64,
    pub max_rho_sigma: f64,
    pub min_eigenvalue: f64,
}

/// One scale parameter through the rails of the module doc.
pub fn guarded_scale(gyro: usize, current: f64, est: Estimate, ratio: f64) -> ParamChange {
    let (target, bound_why) = match est {
        e if e.reaches_zero() => (current, Some(Why::KeptUnresolved)),
        Estimate::Estimate { value, .. } => (value, None),
        Estimate::UpperBound(u) if current > u => (u, Some(Why::LoweredToBound)),
        Estimate::UpperBound(_) => (current, Some(Why::KeptUnderBound)),
    };
    let (new, limited) = if current > 0.0 {
        let lo = current / ratio;
        let hi = current * ratio;
        let v = target.clamp(lo, hi);
        (v, v != target)
    } else if target > 0.0 {
        (target / ratio, true)
    } else {
        (0.0, false)
    };
    let why = if limited {
        Why::StepLimited
    } else {
        bound_why.unwrap_or(Why::Measured)
    };
    ParamChange {
        gyro,
        old: current,
        new,
        why,
    }
}

/// Eigen-decomposition of a symmetric `n x n` row-major matrix (nalgebra's
/// `SymmetricEigen` through [`sym_eigen`](crate::estimation::fusion::matrix::sym_eigen)):
/// (eigenvalues, eigenvectors as columns of a row-major matrix).
pub fn sym_eigen_rows(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    match sym_eigen(nalgebra::DMatrix::from_row_slice(n, n, a)) {
        Some(e) => (
            e.eigenvalues.iter().copied().collect(),
            (0..n * n).map(|k| e.eigenvectors[(k / n, k % n)]).collect(),
        ),
        // Not finite: NaN, which the `ArrayNoise` validation after the projection refuses.
        None => (vec![f64::NAN; n], vec![f64::NAN; n * n]),
    }
}

/// Projects a symmetric matrix with unit diagonal onto correlation matrices whose smallest
/// eigenvalue is at least about `min_eigenvalue` (module doc). Returns the matrix (exactly
/// symmetric, exact unit diagonal, entries in [-1, 1]) and whether it changed.
pub fn nearest_correlation(c: &[f64], n: usize, min_eigenvalue: f64) -> (Vec<f64>, bool) {
    let mut sym = c.to_vec();
    for i in 0..n {
        for j in 0..i {
            let v = 0.5 * (c[i * n + j] + c[j * n + i]);
            sym[i * n + j] = v;
            sym[j * n + i] = v;
        }
        sym[i * n + i] = 1.0;
    }
    let (lambda, v) = sym_eigen_rows(&sym, n);
    if lambda.iter().all(|&l| l >= min_eigenvalue) {
        return (sym, false);
    }
    let clipped: Vec<f64> = lambda.iter().map(|&l| l.max(min_eigenvalue)).collect();
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            out[i * n + j] = (0..n)
                .map(|k| v[i * n + k] * clipped[k] * v[j * n + k])
                .sum();
        }
    }
    let d: Vec<f64> = (0..n).map(|i| out[i * n + i].sqrt()).collect();
    for i in 0..n {
        for j in 0..n {
            out[i * n + j] = if i == j {
                1.0
            } else {
                (out[i * n + j] / (d[i] * d[j])).clamp(-1.0, 1.0)
            };
        }
    }
    for i in 0..n {
        for j in 0..i {
            out[j * n + i] = out[i * n + j];
        }
    }
    (out, true)
}

/// Step-bounded move of every off-diagonal pair; returns (matrix, held, step-limited).
fn step_corr(
    cur: &[f64],
    est: &[f64],
    sigma: &[f64],
    n: usize,
    r: &Rails,
) -> (Vec<f64>, usize, usize) {
    let mut out = cur.to_vec();
    let (mut held, mut limited) = (0, 0);
    for i in 0..n {
        for j in i + 1..n {
            let k = i * n + j;
            if !(sigma[k].is_finite() && sigma[k] <= r.max_rho_sigma && est[k].is_finite()) {
                held += 1;
                continue;
            }
            let d = est[k] - cur[k];
            let step = d.clamp(-r.max_rho_step, r.max_rho_step);
            if step != d {
                limited += 1;
            }
            out[k] = cur[k] + step;
            out[j * n + i] = out[k];
        }
    }
    (out, held, limited)
}

/// The drift check of the module doc: `(hold, drift_new, drift_old)`, the fused drift
/// intensities `w' Q_ref w` of the minimum-drift weights ([`optimal_weights`]) of the new
/// and the current drift model under the reference model (`k_est`: each gyro's pooled
/// RRW estimate and [`GyroNoise::rrw_limit`](super::GyroNoise::rrw_limit)). `None` when a
/// model cannot be built (then nothing is held).
fn drift_check(
    current: &ArrayNoise,
    k_est: &[(Estimate, f64)],
    arw_new: &[f64],
    rrw_new: &[f64],
    cb_new: &[f64],
) -> Option<(bool, f64, f64)> {
    let n = current.n();
    let k_ref: Vec<f64> = (0..n)
        .map(|g| match k_est[g].0 {
            // An interval from zero: the top of its 99.73 % interval, the pessimistic case
            // (its 68 % top is too weak: it let the weights lean on a gyro that drifts).
            e if e.reaches_zero() => k_est[g].1,
            Estimate::Estimate { value, .. } => value,
            Estimate::UpperBound(u) if u.is_finite() => u,
            Estimate::UpperBound(_) => current.rrw()[g].max(rrw_new[g]),
        })
        .collect();
    if k_ref.iter().all(|&k| k <= 0.0) {
        return None;
    }
    let cb = Correlation::Matrix(cb_new.to_vec());
    let reference = ArrayNoise::new(arw_new, &k_ref, &Correlation::Uniform(0.0), &cb).ok()?;
    let new = ArrayNoise::new(arw_new, rrw_new, &Correlation::Uniform(0.0), &cb).ok()?;
    let drift = |m: &ArrayNoise| -> Option<f64> {
        Some(
            reference
                .q_b()
                .quad(&optimal_weights(m, DEFAULT_TIKHONOV).ok()?),
        )
    };
    let (d_new, d_old) = (drift(&new)?, drift(current)?);
    Some((d_new > d_old * (1.0 + DRIFT_TOLERANCE), d_new, d_old))
}

/// Relative rise of the fused drift under the reference model that the drift check lets
/// pass (rounding only).
const DRIFT_TOLERANCE: f64 = 1e-9;

/// The guarded new noise model and its log entry; `None` when the result fails the
/// `ArrayNoise` validation (cannot happen after the projection, kept as a last guard).
pub(crate) fn apply(
    current: &ArrayNoise,
    est: &super::NoiseEstimate,
    rails: &Rails,
    at_s: u64,
) -> Option<(ArrayNoise, RetuneEvent)> {
    let n = current.n();
    let arw: Vec<ParamChange> = (0..n)
        .map(|g| {
            guarded_scale(
                g,
                current.arw()[g],
                est.gyros[g].pooled.arw,
                rails.max_step_ratio,
            )
        })
        .collect();
    let rrw: Vec<ParamChange> = (0..n)
        .map(|g| {
            guarded_scale(
                g,
                current.rrw()[g],
                est.gyros[g].pooled.rrw,
                rails.max_step_ratio,
            )
        })
        .collect();
    let cn_old = current.corr_n().as_slice().to_vec();
    let cb_old = current.corr_b().as_slice().to_vec();
    let (cn, held_n, lim_n) = step_corr(&cn_old, &est.rho_n, &est.rho_n_sigma, n, rails);
    let (cb, held_b, lim_b) = step_corr(&cb_old, &est.rho_b, &est.rho_b_sigma, n, rails);
    let (cn, proj_n) = nearest_correlation(&cn, n, rails.min_eigenvalue);
    let (cb, proj_b) = nearest_correlation(&cb, n, rails.min_eigenvalue);
    let arw_new: Vec<f64> = arw.iter().map(|c| c.new).collect();
    let rrw_new: Vec<f64> = rrw.iter().map(|c| c.new).collect();
    let k_est: Vec<(Estimate, f64)> = est
        .gyros
        .iter()
        .map(|g| (g.pooled.rrw, g.rrw_limit))
        .collect();
    let check = drift_check(current, &k_est, &arw_new, &rrw_new, &cb);
    let (drift_held, drift_new, drift_old) = check.unwrap_or((false, f64::NAN, f64::NAN));
    let (rrw, cb) = if drift_held {
        let kept = rrw
            .iter()
            .map(|c| ParamChange {
                new: c.old,
                why: Why::DriftHeld,
                ..*c
            })
            .collect();
        (kept, cb_old.clone())
    } else {
        (rrw, cb)
    };
    let noise = ArrayNoise::new(
        &arw_new,
        &rrw.iter().map(|c: &ParamChange| c.new).collect::<Vec<_>>(),
        &Correlation::Matrix(cn.clone()),
        &Correlation::Matrix(cb.clone()),
    )
    .ok()?;
    let event = RetuneEvent {
        at_s,
        stationary_s: est.stationary_s,
        arw,
        rrw,
        rho_n_old: cn_old,
        rho_n_new: cn,
        rho_b_old: cb_old,
        rho_b_new: cb,
        // A held drift model moved no rho_b pair, whatever its step would have been.
        rho_pairs_held: held_n + if drift_held { 0 } else { held_b },
        rho_pairs_step_limited: lim_n + if drift_held { 0 } else { lim_b },
        rho_n_projected: proj_n,
        rho_b_projected: proj_b && !drift_held,
        drift_held,
        drift_new_rad2_per_s3: drift_new,
        drift_old_rad2_per_s3: drift_old,
    };
    Some((noise, event))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_steps_are_bounded_and_bounds_only_lower() {
        let e = |v| Estimate::Estimate {
            value: v,
            sigma: 0.0,
        };
        // 3x too high, ratio 1.5: one step down to 2/1.5 of the old value... i.e. old / 1.5.
        let c = guarded_scale(0, 3.0, e(1.0), 1.5);
        assert_eq!((c.new, c.why), (2.0, Why::StepLimited));
        let c = guarded_scale(0, 1.2, e(1.0), 1.5);
        assert_eq!((c.new, c.why), (1.0, Why::Measured));
        let c = guarded_scale(0, 1.0, e(10.0), 2.0);
        assert_eq!((c.new, c.why), (2.0, Why::StepLimited));
        // An upper bound above the current value never raises it.
        let c = guarded_scale(0, 1.0, Estimate::UpperBound(5.0), 2.0);
        assert_eq!((c.new, c.why), (1.0, Why::KeptUnderBound));
        // Below it: lowered to the bound, still step-bounded.
        let c = guarded_scale(0, 1.0, Estimate::UpperBound(0.8), 2.0);
        assert_eq!((c.new, c.why), (0.8, Why::LoweredToBound));
        let c = guarded_scale(0, 1.0, Estimate::UpperBound(0.1), 2.0);
        assert_eq!((c.new, c.why), (0.5, Why::StepLimited));
        // From zero: approach from below.
        let c = guarded_scale(0, 0.0, e(4.0), 2.0);
        assert_eq!((c.new, c.why), (2.0, Why::StepLimited));
        let c = guarded_scale(0, 0.0, Estimate::UpperBound(4.0), 2.0);
        assert_eq!(c.new, 0.0);
        // Measured, but with an interval from zero ([0, 0.6], written 0 +- 0.6): neither
        // raised nor lowered.
        let from_zero = Estimate::Estimate {
            value: 0.0,
            sigma: 0.6,
        };
        for current in [0.1, 1.0] {
            let c = guarded_scale(0, current, from_zero, 2.0);
            assert_eq!((c.new, c.why), (current, Why::KeptUnresolved));
        }
    }

    #[test]
    fn the_drift_model_is_held_when_it_would_lean_on_an_unresolved_gyro() {
        let e = |v| {
            (
                Estimate::Estimate {
                    value: v,
                    sigma: 0.0,
                },
                v,
            )
        };
        let arw = [1e-4; 3];
        let zero = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let start = ArrayNoise::new(
            &arw,
            &[1e-6; 3],
            &Correlation::Uniform(0.0),
            &Correlation::Uniform(0.0),
        )
        .unwrap();
        // Gyros 0 and 1 measured at 30e-6 and stepped to 1.5e-6; gyro 2 only bounded at
        // 60e-6 and kept at 1e-6: the new weights would lean on gyro 2.
        let k_est = [e(30e-6), e(42e-6), (Estimate::UpperBound(60e-6), 60e-6)];
        let (held, d_new, d_old) =
            drift_check(&start, &k_est, &arw, &[1.5e-6, 1.5e-6, 1e-6], &zero).unwrap();
        assert!(held && d_new > d_old, "{d_new} {d_old}");
        // The same with gyro 2 measured just above its threshold, 0 +- 20e-6 (its 68 %
        // interval starts at zero): taken at its 3-sigma limit, 60e-6, it is held too; at
        // its 68 % top it would not be.
        let from_zero = Estimate::Estimate {
            value: 0.0,
            sigma: 20e-6,
        };
        let k_est = [e(30e-6), e(42e-6), (from_zero, 60e-6)];
        let (held, d_new, d_old) =
            drift_check(&start, &k_est, &arw, &[1.5e-6, 1.5e-6, 1e-6], &zero).unwrap();
        assert!(held && d_new > d_old, "{d_new} {d_old}");
        let k_est = [e(30e-6), e(42e-6), (from_zero, 20e-6)];
        let (held, ..) = drift_check(&start, &k_est, &arw, &[1.5e-6, 1.5e-6, 1e-6], &zero).unwrap();
        assert!(!held, "at the 68 % top the check would let it through");
        // All three measured and stepped together: the weights stay equal, not held.
        let k_est = [e(30e-6), e(42e-6), e(60e-6)];
        let (held, d_new, d_old) = drift_check(&start, &k_est, &arw, &[1.5e-6; 3], &zero).unwrap();
        assert!(!held && (d_new / d_old - 1.0).abs() < 1e-9);
        // The order of the truth: leaning on the least drifting gyro passes.
        let (held, d_new, d_old) =
            drift_check(&start, &k_est, &arw, &[1.5e-6, 1.5e-6, 2.25e-6], &zero).unwrap();
        assert!(!held && d_new < d_old);
    }

    #[test]
    fn correlation_steps_hold_uncertain_pairs() {
        let rails = Rails {
            max_step_ratio: 1.5,
            max_rho_step: 0.1,
            max_rho_sigma: 0.15,
            min_eigenvalue: 1e-3,
        };
        let cur = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let est = [1.0, 0.5, 0.05, 0.5, 1.0, -0.3, 0.05, -0.3, 1.0];
        let sig = [0.0, 0.05, 0.05, 0.05, 0.0, 0.5, 0.05, 0.5, 0.0];
        let (out, held, lim) = step_corr(&cur, &est, &sig, 3, &rails);
        assert_eq!((held, lim), (1, 1));
        assert!((out[1] - 0.1).abs() < 1e-15 && out[3] == out[1]);
        assert!((out[2] - 0.05).abs() < 1e-15);
        assert_eq!(out[5], 0.0);
    }

    #[test]
    fn eigen_decomposition_reconstructs() {
        // Equicorrelated 3x3, rho: eigenvalues 1 + 2 rho and 1 - rho (twice).
        let r = 0.4;
        let c = [1.0, r, r, r, 1.0, r, r, r, 1.0];
        let (mut l, _) = sym_eigen_rows(&c, 3);
        l.sort_by(f64::total_cmp);
        assert!((l[0] - 0.6).abs() < 1e-12 && (l[1] - 0.6).abs() < 1e-12);
        assert!((l[2] - 1.8).abs() < 1e-12);
    }

    #[test]
    fn projection_makes_an_indefinite_matrix_a_valid_correlation() {
        // Pairwise fine, jointly indefinite (eigenvalues -0.8, 1.9, 1.9 roughly).
        #[rustfmt::skip]
        let bad = [ 1.0, 0.9, -0.9,
                    0.9, 1.0,  0.9,
                   -0.9, 0.9,  1.0];
        let (c, changed) = nearest_correlation(&bad, 3, 1e-3);
        assert!(changed);
        let (l, _) = sym_eigen_rows(&c, 3);
        let min = l.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(min > 0.0, "{min}");
        for i in 0..3 {
            assert_eq!(c[i * 3 + i], 1.0);
        }
        // ArrayNoise accepts it as a positive-definite white-noise correlation.
        let ok = ArrayNoise::new(
            &[1e-4; 3],
            &[1e-6; 3],
            &Correlation::Matrix(c.clone()),
            &Correlation::Matrix(c),
        );
        assert!(ok.is_ok(), "{ok:?}");
        // Uniform rho = -0.5 (N = 3, the singular limit) is lifted above -1/(N-1).
        let lim = [1.0, -0.5, -0.5, -0.5, 1.0, -0.5, -0.5, -0.5, 1.0];
        let (c, changed) = nearest_correlation(&lim, 3, 1e-3);
        assert!(changed && c[1] > -0.5 && c[1] < -0.49, "{}", c[1]);
        // A valid matrix is returned unchanged.
        let good = [1.0, 0.3, 0.3, 1.0];
        assert_eq!(nearest_correlation(&good, 2, 1e-3), (good.to_vec(), false));
    }
}
