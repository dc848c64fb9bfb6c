//! Noise-model fit of a measured (overlapping) Allan variance curve.
//!
//! Model (`docs/MODELS.md`, "Units and noise terms"), SI units:
//!
//! `sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2`
//!
//! linear in `c = (Q^2, N^2, B^2, K^2, R^2) >= 0`. Weighted least squares (nalgebra's QR) with
//! `Var(AVAR_i) = 2 AVAR_i^2 / edf_i` (chi-square with edf degrees of freedom), iterated
//! with the model's AVAR in place of the noisy measured one (IRLS, 4 passes). Non-negativity
//! is exact: with 5 terms every passive set is tried and the best feasible one kept (the
//! NNLS optimum is the unconstrained fit on its passive set). Coefficient covariance is
//! `(A^T W A)^{-1}`, inflated by the reduced chi-square when above 1 (overlapping points
//! are correlated). A term is an [`Estimate::Estimate`] when its coefficient exceeds twice
//! its standard error, otherwise an [`Estimate::UpperBound`] of `sqrt(c + 2 sigma_c)`.
//!
//! Whose edf. [`fit_noise`] weights each point by the edf it carries, i.e. by the noise
//! type identified at that tau. [`fit_noise_model_edf`] (what `vgyro allan` and the online
//! identification use) takes the edf of the noise type the *model* says dominates there:
//! a first fit with white-FM edf everywhere, then a second with, at each tau, the edf of
//! the largest term of the first fit (Q: white PM, alpha 2; N: white FM, 0; B: flicker
//! FM, -1; K and R: random-walk FM, -2). The lag-1 identification at a long tau rests on
//! few points (48 block means at m = 1024 of 50,000 samples, where `r1` has a standard
//! error near 0.14) and one misread type changes that point's edf several-fold: white FM
//! read as white PM gave its tau a far narrower interval, and the weighted fit followed
//! it, 21 % low in ARW on a column of pure white noise. The identified types still give
//! the curve's plotted intervals, as in Stable32; only the fit's weights follow the model
//! (the edf is a property of the noise, and the fit is the noise model: Greenhall & Riley,
//! "Uncertainty of stability variances based on finite differences", PTTI 2003).

use nalgebra::{DMatrix, DVector};

use super::deviation::DevPoint;
use super::AllanError;
use crate::estimation::units;

/// A noise parameter: measured with a standard error, or only bounded from above.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Estimate {
    /// Value and 1-sigma standard error, SI. The online identification reports its
    /// selection-adjusted 68 % interval this way, by midpoint and half-width, or as
    /// `0 +- top` when the interval starts at zero ([`Estimate::reaches_zero`];
    /// `src/estimation/online/selective.rs`).
    Estimate { value: f64, sigma: f64 },
    /// The data cannot show this term; the value is an upper bound (~2 sigma), SI.
    UpperBound(f64),
}

impl Estimate {
    /// The value or the bound.
    pub fn value(&self) -> f64 {
        match *self {
            Estimate::Estimate { value, .. } => value,
            Estimate::UpperBound(v) => v,
        }
    }

    /// Measured with a 68 % interval that starts at zero (`value <= sigma`): the term may
    /// be absent (the online identification's read-offs just above their detection
    /// threshold, `src/estimation/online/selective.rs`).
    pub fn reaches_zero(&self) -> bool {
        matches!(*self, Estimate::Estimate { value, sigma } if value <= sigma)
    }

    /// The largest value the estimate allows at 68 %: `value + sigma`, or the bound.
    pub fn top(&self) -> f64 {
        match *self {
            Estimate::Estimate { value, sigma } => value + sigma,
            Estimate::UpperBound(v) => v,
        }
    }

    /// Scale value, sigma and bound by `1 / unit` (e.g. SI to datasheet units).
    pub fn in_units(&self, unit: f64) -> Estimate {
        match *self {
            Estimate::Estimate { value, sigma } => Estimate::Estimate {
                value: value / unit,
                sigma: sigma / unit,
            },
            Estimate::UpperBound(v) => Estimate::UpperBound(v / unit),
        }
    }
}

/// The five IEEE 952 noise terms in SI units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NoiseParams {
    /// Quantization Q, rad.
    pub q: Estimate,
    /// Angle random walk N, rad/sqrt(s).
    pub n: Estimate,
    /// Bias instability B, rad/s.
    pub b: Estimate,
    /// Rate random walk K, rad/s/sqrt(s).
    pub k: Estimate,
    /// Rate ramp R, rad/s^2.
    pub r: Estimate,
}

impl NoiseParams {
    /// ARW in deg/sqrt(h).
    pub fn arw_deg_per_sqrt_h(&self) -> Estimate {
        self.n.in_units(units::DEG_PER_SQRT_H)
    }
    /// Bias instability in deg/h.
    pub fn bias_instability_deg_per_h(&self) -> Estimate {
        self.b.in_units(units::DEG_PER_H)
    }
    /// RRW in deg/h/sqrt(h).
    pub fn rrw_deg_per_h_per_sqrt_h(&self) -> Estimate {
        self.k.in_units(units::DEG_PER_H_PER_SQRT_H)
    }
    /// Quantization in arcsec.
    pub fn quantization_arcsec(&self) -> Estimate {
        self.q.in_units(units::ARCSEC)
    }
    /// Rate ramp in deg/h^2.
    pub fn ramp_deg_per_h2(&self) -> Estimate {
        self.r.in_units(units::DEG_PER_H2)
    }
    /// Kalibr `gyroscope_noise_density`, rad/s/sqrt(Hz): numerically N.
    pub fn gyroscope_noise_density(&self) -> f64 {
        self.n.value()
    }
    /// Kalibr `gyroscope_random_walk`, rad/s^2/sqrt(Hz): numerically K.
    pub fn gyroscope_random_walk(&self) -> f64 {
        self.k.value()
    }
    /// Per-sample white-noise standard deviation at period `dt` s: N / sqrt(dt), rad/s.
    pub fn white_std_per_sample(&self, dt: f64) -> f64 {
        self.n.value() / dt.sqrt()
    }
    /// Per-sample bias random-walk increment std at period `dt` s: K sqrt(dt), rad/s.
    pub fn bias_walk_std_per_sample(&self, dt: f64) -> f64 {
        self.k.value() * dt.sqrt()
    }
}

/// Result of [`fit_noise`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NoiseFit {
    /// The terms, SI.
    pub params: NoiseParams,
    /// Fitted coefficients (Q^2, N^2, B^2, K^2, R^2), zero where inactive.
    pub coeffs: [f64; 5],
    /// Their covariance (zero rows/columns for inactive terms).
    pub covariance: [[f64; 5]; 5],
    /// Weighted residual sum of squares.
    pub chi2: f64,
    /// Points used.
    pub points: usize,
}

const TWO_LN2_OVER_PI: f64 = 2.0 * std::f64::consts::LN_2 / std::f64::consts::PI;

/// Each term's share of the model AVAR at `tau` for coefficients `c` = (Q^2, N^2, B^2,
/// K^2, R^2), SI.
pub fn model_terms(c: &[f64; 5], tau: f64) -> [f64; 5] {
    [
        3.0 * c[0] / (tau * tau),
        c[1] / tau,
        TWO_LN2_OVER_PI * c[2],
        c[3] * tau / 3.0,
        c[4] * tau * tau / 2.0,
    ]
}

/// Power-law noise exponent alpha (rate data) of the term that dominates the model `c` at
/// `tau`: 2 (Q, white PM), 0 (N, white FM), -1 (B, flicker FM), -2 (K and R: random-walk
/// FM, the lowest alpha the Allan variance's edf covers).
pub fn dominant_alpha(c: &[f64; 5], tau: f64) -> i32 {
    let t = model_terms(c, tau);
    let best = (0..5).max_by(|&a, &b| t[a].total_cmp(&t[b])).unwrap_or(1);
    [2, 0, -1, -2, -2][best]
}

fn basis(tau: f64) -> [f64; 5] {
    [
        3.0 / (tau * tau),
        1.0 / tau,
        TWO_LN2_OVER_PI,
        tau / 3.0,
        tau * tau / 2.0,
    ]
}

/// Weighted LS on the columns in `set` (bit mask), by nalgebra's Householder QR of the
/// weighted design with unit-norm columns. Returns (coeffs, covariance, chi2) or None if
/// rank deficient (a diagonal entry of R below 1e-10).
fn solve_subset(rows: &[([f64; 5], f64, f64)], set: u32) -> Option<([f64; 5], [[f64; 5]; 5], f64)> {
    let cols: Vec<usize> = (0..5).filter(|j| set & (1 << j) != 0).collect();
    let p = cols.len();
    let n = rows.len();
    if p == 0 || n < p {
        return None;
    }
    // Weighted, column-scaled design.
    let mut a = DMatrix::from_fn(n, p, |i, c| rows[i].0[cols[c]] * rows[i].2);
    let mut b = DVector::from_fn(n, |i, _| rows[i].1 * rows[i].2);
    let mut scale = vec![0.0; p];
    for (c, sc) in scale.iter_mut().enumerate() {
        *sc = a.column(c).norm();
        if *sc <= 0.0 {
            return None;
        }
        a.column_mut(c).unscale_mut(*sc);
    }
    let qr = a.qr();
    let r = qr.r();
    if r.diagonal().iter().any(|d| d.abs() < 1e-10) {
        return None;
    }
    qr.q_tr_mul(&mut b);
    let x = r.solve_upper_triangular(&b.rows(0, p))?;
    let rinv = r.solve_upper_triangular(&DMatrix::identity(p, p))?;
    let chi2 = b.rows(p, n - p).norm_squared();
    let cov_scaled = &rinv * rinv.transpose();
    let mut coeffs = [0.0; 5];
    let mut cov = [[0.0; 5]; 5];
    for (c, &j) in cols.iter().enumerate() {
        coeffs[j] = x[c] / scale[c];
        for (c2, &j2) in cols.iter().enumerate() {
            cov[j][j2] = cov_scaled[(c, c2)] / (scale[c] * scale[c2]);
        }
    }
    Some((coeffs, cov, chi2))
}

/// Best non-negative fit over all passive sets.
/// (coefficients, covariance, chi2, passive set).
type Solution = ([f64; 5], [[f64; 5]; 5], f64, u32);

fn nnls(rows: &[([f64; 5], f64, f64)]) -> Option<Solution> {
    let mut best: Option<Solution> = None;
    for set in 1u32..32 {
        if let Some((c, cov, chi2)) = solve_subset(rows, set) {
            if c.iter().all(|&v| v >= 0.0) && best.as_ref().is_none_or(|b| chi2 < b.2) {
                best = Some((c, cov, chi2, set));
            }
        }
    }
    best
}

/// The fit with the edf of the noise the model says dominates at each tau (module doc,
/// "Whose edf"): `edf_of(point, alpha)` gives a point's edf for noise exponent `alpha`
/// (e.g. [`super::deviation::edf_for`] with the curve's statistic and length), `None`
/// where it has none (the point is then left out). Falls back to the first, white-FM pass
/// when the second has too few points.
pub fn fit_noise_model_edf(
    points: &[DevPoint],
    edf_of: impl Fn(&DevPoint, i32) -> Option<f64>,
) -> Result<NoiseFit, AllanError> {
    let with_alpha = |alpha_at: &dyn Fn(&DevPoint) -> i32| -> Vec<DevPoint> {
        points
            .iter()
            .filter_map(|p| {
                let alpha = alpha_at(p);
                let edf = edf_of(p, alpha)?;
                Some(DevPoint { alpha, edf, ..*p })
            })
            .collect()
    };
    let first = fit_noise(&with_alpha(&|_| 0))?;
    let c = first.coeffs;
    Ok(fit_noise(&with_alpha(&|p| dominant_alpha(&c, p.tau_s))).unwrap_or(first))
}

/// Fit the five-term model to an Allan-deviation curve (uses `deviation`, `edf`, `tau_s`).
pub fn fit_noise(points: &[DevPoint]) -> Result<NoiseFit, AllanError> {
    let pts: Vec<&DevPoint> = points
        .iter()
        .filter(|p| p.deviation > 0.0 && p.deviation.is_finite() && p.edf > 0.0 && p.tau_s > 0.0)
        .collect();
    if pts.len() < 2 {
        return Err(AllanError::FitPoints {
            got: pts.len(),
            need: 2,
        });
    }
    let avar: Vec<f64> = pts.iter().map(|p| p.deviation * p.deviation).collect();
    let mut model = avar.clone();
    let mut result = None;
    for _ in 0..4 {
        let rows: Vec<([f64; 5], f64, f64)> = pts
            .iter()
            .zip(&avar)
            .zip(&model)
            .map(|((p, &y), &mdl)| {
                // Model AVAR for the weight, floored at a tenth of the measured value.
                let s = (2.0 / p.edf).sqrt() * mdl.max(0.1 * y);
                (basis(p.tau_s), y, 1.0 / s)
            })
            .collect();
        let Some(fit) = nnls(&rows) else { break };
        model = pts
            .iter()
            .map(|p| basis(p.tau_s).iter().zip(&fit.0).map(|(f, c)| f * c).sum())
            .collect();
        result = Some((fit, rows));
    }
    let Some(((coeffs, mut cov, chi2, set), rows)) = result else {
        return Err(AllanError::FitPoints {
            got: pts.len(),
            need: 2,
        });
    };
    let dof = pts.len().saturating_sub(set.count_ones() as usize);
    let inflate = if dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    };
    for row in cov.iter_mut() {
        for v in row.iter_mut() {
            *v *= inflate;
        }
    }
    let term = |j: usize| -> Estimate {
        let (c, var) = if set & (1 << j) != 0 {
            (coeffs[j], cov[j][j])
        } else {
            // Inactive: refit with this term free to find how large it could be.
            match solve_subset(&rows, set | (1 << j)) {
                Some((c2, cov2, _)) => (c2[j].max(0.0), cov2[j][j] * inflate),
                None => (0.0, 0.0),
            }
        };
        let sc = var.max(0.0).sqrt();
        if set & (1 << j) != 0 && c > 2.0 * sc && c > 0.0 {
            let value = c.sqrt();
            Estimate::Estimate {
                value,
                sigma: sc / (2.0 * value),
            }
        } else {
            Estimate::UpperBound((c + 2.0 * sc).sqrt())
        }
    };
    let params = NoiseParams {
        q: term(0),
        n: term(1),
        b: term(2),
        k: term(3),
        r: term(4),
    };
    Ok(NoiseFit {
        params,
        coeffs,
        covariance: cov,
        chi2,
        points: pts.len(),
    })
}
