//! Noise-model fit of a measured (overlapping) Allan variance curve.
//!
//! Model (`docs/MODELS.md`, "Units and noise terms"), SI units:
//!
//! `sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2`
//!
//! linear in `c = (Q^2, N^2, B^2, K^2, R^2) >= 0`. Weighted least squares with
//! `Var(AVAR_i) = 2 AVAR_i^2 / edf_i` (chi-square with edf degrees of freedom), iterated
//! with the model's AVAR in place of the noisy measured one (IRLS, 4 passes). Non-negativity
//! is exact: with 5 terms every passive set is tried and the best feasible one kept (the
//! NNLS optimum is the unconstrained fit on its passive set). Coefficient covariance is
//! `(A^T W A)^{-1}`, inflated by the reduced chi-square when above 1 (overlapping points
//! are correlated). A term is an [`Estimate::Estimate`] when its coefficient exceeds twice
//! its standard error, otherwise an [`Estimate::UpperBound`] of `sqrt(c + 2 sigma_c)`.

use super::deviation::DevPoint;
use super::AllanError;
use crate::estimation::units;

/// A noise parameter: measured with a standard error, or only bounded from above.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Estimate {
    /// Value and 1-sigma standard error, SI.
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

fn basis(tau: f64) -> [f64; 5] {
    [
        3.0 / (tau * tau),
        1.0 / tau,
        TWO_LN2_OVER_PI,
        tau / 3.0,
        tau * tau / 2.0,
    ]
}

/// Weighted LS on the columns in `set` (bit mask). Returns (coeffs, covariance, chi2) or
/// None if rank deficient.
// Index loops keep the Householder algebra readable as written in textbooks.
#[allow(clippy::needless_range_loop)]
fn solve_subset(rows: &[([f64; 5], f64, f64)], set: u32) -> Option<([f64; 5], [[f64; 5]; 5], f64)> {
    let cols: Vec<usize> = (0..5).filter(|j| set & (1 << j) != 0).collect();
    let p = cols.len();
    let n = rows.len();
    if p == 0 || n < p {
        return None;
    }
    // Weighted, column-scaled design.
    let mut a = vec![vec![0.0; p]; n];
    let mut b = vec![0.0; n];
    for (i, (f, y, w)) in rows.iter().enumerate() {
        for (c, &j) in cols.iter().enumerate() {
            a[i][c] = f[j] * w;
        }
        b[i] = y * w;
    }
    let mut scale = vec![0.0; p];
    for c in 0..p {
        scale[c] = (0..n).map(|i| a[i][c] * a[i][c]).sum::<f64>().sqrt();
        if scale[c] <= 0.0 {
            return None;
        }
        for row in a.iter_mut() {
            row[c] /= scale[c];
        }
    }
    // Householder QR.
    for c in 0..p {
        let norm = (c..n).map(|i| a[i][c] * a[i][c]).sum::<f64>().sqrt();
        if norm < 1e-12 {
            return None;
        }
        let alpha = if a[c][c] > 0.0 { -norm } else { norm };
        let mut v: Vec<f64> = (c..n).map(|i| a[i][c]).collect();
        v[0] -= alpha;
        let vnorm2: f64 = v.iter().map(|x| x * x).sum();
        if vnorm2 == 0.0 {
            continue;
        }
        for cc in c..p {
            let dot: f64 = (c..n).map(|i| v[i - c] * a[i][cc]).sum();
            let f = 2.0 * dot / vnorm2;
            for i in c..n {
                a[i][cc] -= f * v[i - c];
            }
        }
        let dot: f64 = (c..n).map(|i| v[i - c] * b[i]).sum();
        let f = 2.0 * dot / vnorm2;
        for i in c..n {
            b[i] -= f * v[i - c];
        }
    }
    // Back substitution and R^{-1}.
    let mut rinv = vec![vec![0.0; p]; p];
    for c in (0..p).rev() {
        if a[c][c].abs() < 1e-10 {
            return None;
        }
        rinv[c][c] = 1.0 / a[c][c];
        for r in (0..c).rev() {
            let s: f64 = (r + 1..=c).map(|k| a[r][k] * rinv[k][c]).sum();
            rinv[r][c] = -s / a[r][r];
        }
    }
    let mut x = vec![0.0; p];
    for r in (0..p).rev() {
        let s: f64 = (r + 1..p).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    let chi2: f64 = b[p..].iter().map(|v| v * v).sum();
    let mut coeffs = [0.0; 5];
    let mut cov = [[0.0; 5]; 5];
    for (c, &j) in cols.iter().enumerate() {
        coeffs[j] = x[c] / scale[c];
        for (c2, &j2) in cols.iter().enumerate() {
            let s: f64 = (0..p).map(|k| rinv[c][k] * rinv[c2][k]).sum();
            cov[j][j2] = s / (scale[c] * scale[c2]);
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
