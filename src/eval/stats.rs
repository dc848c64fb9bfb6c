//! Statistics of error records: pooled Allan deviation, the white + drift fit, sine fits.
//!
//! Pooling: the overlapping Allan variance of `R` independent records of equal length
//! (three axes, several seeds) is averaged at each cluster size; its EDF is the sum of
//! theirs (independent records), and the one-sigma bounds come from the chi-square
//! distribution with that EDF (`allan::confidence_bounds`).
//!
//! Drift fit: weighted least squares of `AVAR(tau) = A / tau + C tau / 3` over
//! `tau >= tau_min`, weights `edf / (2 model^2)` (the chi-square variance of an AVAR
//! estimate), iterated with the model in place of the data (3 passes); `N = sqrt(A)`,
//! `K = sqrt(C)`, standard errors from `(X' W X)^-1` propagated through the square root.
//! Valid for white + random-walk rate error at tau well above the filter's time constant.

use crate::estimation::allan::{self, AllanConfig, Data, DevPoint, ONE_SIGMA};

/// OADEV (octave grid, automatic noise ID, one-sigma bounds) of one rate record.
pub fn oadev(record: &[f64], tau0: f64) -> Result<Vec<DevPoint>, allan::AllanError> {
    allan::compute(Data::Rate(record), tau0, &AllanConfig::oadev_octave())
}

/// Pools curves of independent equal-length records (module doc): AVAR averaged, EDF
/// summed, bounds recomputed. Cluster sizes missing from any curve are dropped.
pub fn pool(curves: &[Vec<DevPoint>]) -> Result<Vec<DevPoint>, allan::AllanError> {
    let Some(first) = curves.first() else {
        return Ok(Vec::new());
    };
    let mut out = Vec::with_capacity(first.len());
    for p in first {
        let same: Vec<&DevPoint> = curves
            .iter()
            .filter_map(|c| c.iter().find(|q| q.m == p.m))
            .collect();
        if same.len() != curves.len() {
            continue;
        }
        let avar = same.iter().map(|q| q.deviation * q.deviation).sum::<f64>() / same.len() as f64;
        let edf: f64 = same.iter().map(|q| q.edf).sum();
        let mut q = *p;
        q.deviation = avar.sqrt();
        q.edf = edf;
        q.n_terms = same.iter().map(|q| q.n_terms).sum();
        if q.deviation > 0.0 && edf > 0.0 {
            let (lo, hi) = allan::confidence_bounds(q.deviation, edf, ONE_SIGMA)?;
            q.ci_low = lo;
            q.ci_high = hi;
        }
        out.push(q);
    }
    Ok(out)
}

/// White (`n`, rad/sqrt(s)) and random-walk (`k`, rad/s/sqrt(s)) terms with standard errors.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct DriftFit {
    pub n: f64,
    pub n_sigma: f64,
    pub k: f64,
    pub k_sigma: f64,
    pub points: usize,
}

/// Weighted fit of `AVAR = A/tau + C tau/3` over points with `tau >= tau_min` (module doc).
pub fn fit_white_rrw(points: &[DevPoint], tau_min: f64) -> Option<DriftFit> {
    let pts: Vec<&DevPoint> = points
        .iter()
        .filter(|p| p.tau_s >= tau_min && p.deviation > 0.0 && p.edf > 0.0)
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let mut model: Vec<f64> = pts.iter().map(|p| p.deviation * p.deviation).collect();
    let mut coef = (0.0, 0.0, [[0.0; 2]; 2]);
    for _ in 0..3 {
        let (mut s11, mut s12, mut s22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (p, m) in pts.iter().zip(&model) {
            let w = p.edf / (2.0 * m * m);
            let (x1, x2) = (1.0 / p.tau_s, p.tau_s / 3.0);
            let y = p.deviation * p.deviation;
            s11 += w * x1 * x1;
            s12 += w * x1 * x2;
            s22 += w * x2 * x2;
            b1 += w * x1 * y;
            b2 += w * x2 * y;
        }
        let det = s11 * s22 - s12 * s12;
        if !(det.is_finite() && det > 0.0) {
            return None;
        }
        let a = (s22 * b1 - s12 * b2) / det;
        let c = (s11 * b2 - s12 * b1) / det;
        let cov = [[s22 / det, -s12 / det], [-s12 / det, s11 / det]];
        let (a, c) = (a.max(0.0), c.max(0.0));
        coef = (a, c, cov);
        model = pts
            .iter()
            .map(|p| (a / p.tau_s + c * p.tau_s / 3.0).max(1e-300))
            .collect();
    }
    let (a, c, cov) = coef;
    let (n, k) = (a.sqrt(), c.sqrt());
    let half = |v: f64, var: f64| {
        if v > 0.0 {
            var.sqrt() / (2.0 * v)
        } else {
            var.sqrt().sqrt()
        }
    };
    Some(DriftFit {
        n,
        n_sigma: half(n, cov[0][0]),
        k,
        k_sigma: half(k, cov[1][1]),
        points: pts.len(),
    })
}

/// Least-squares fit of `y = A sin(2 pi f t) + B cos(2 pi f t) + C`; returns `(A, B, C)`.
pub fn sine_fit(t: &[f64], y: &[f64], f: f64) -> Option<(f64, f64, f64)> {
    let w = 2.0 * std::f64::consts::PI * f;
    let mut m = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for (&ti, &yi) in t.iter().zip(y) {
        let x = [(w * ti).sin(), (w * ti).cos(), 1.0];
        for i in 0..3 {
            b[i] += x[i] * yi;
            for j in 0..3 {
                m[i][j] += x[i] * x[j];
            }
        }
    }
    solve3(m, b).map(|v| (v[0], v[1], v[2]))
}

/// `m x = b` by nalgebra's LU with partial pivoting; `None` when singular.
fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let x = nalgebra::Matrix3::from_fn(|i, j| m[i][j])
        .lu()
        .solve(&nalgebra::Vector3::from(b))?;
    Some([x[0], x[1], x[2]])
}

/// Root mean square (NaN for an empty slice).
pub fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Mean (NaN for an empty slice).
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Frequency where `gain(f) / dc` first falls below `1/sqrt(2)`, interpolated in log f
/// between the sweep points (sorted by f); `None` if it never does.
pub fn crossing_3db(sweep: &[(f64, f64)], dc: f64) -> Option<f64> {
    let target = dc.abs() / std::f64::consts::SQRT_2;
    for w in sweep.windows(2) {
        let ((f0, g0), (f1, g1)) = (w[0], w[1]);
        if g0 >= target && g1 < target {
            let u = (g0 - target) / (g0 - g1);
            return Some((f0.ln() + u * (f1.ln() - f0.ln())).exp());
        }
    }
    match sweep.first() {
        Some(&(f0, g0)) if g0 < target => Some(f0),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(tau: f64, avar: f64, edf: f64) -> DevPoint {
        DevPoint {
            tau_s: tau,
            m: 1,
            deviation: avar.sqrt(),
            n_terms: 100,
            alpha: 0,
            edf,
            ci_low: 0.0,
            ci_high: 0.0,
        }
    }

    #[test]
    fn drift_fit_recovers_an_exact_curve() {
        let (n, k) = (1e-4, 2e-6);
        let pts: Vec<DevPoint> = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0]
            .iter()
            .map(|&t| point(t, n * n / t + k * k * t / 3.0, 50.0))
            .collect();
        let f = fit_white_rrw(&pts, 1.0).unwrap();
        assert!((f.n / n - 1.0).abs() < 1e-9, "{f:?}");
        assert!((f.k / k - 1.0).abs() < 1e-9, "{f:?}");
        // Fewer degrees of freedom give a larger standard error.
        let loose: Vec<DevPoint> = pts.iter().map(|p| DevPoint { edf: 5.0, ..*p }).collect();
        assert!(fit_white_rrw(&loose, 1.0).unwrap().k_sigma > f.k_sigma);
    }

    #[test]
    fn sine_fit_and_crossing() {
        let t: Vec<f64> = (0..1000).map(|i| i as f64 * 0.01).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&x| 2.0 * (3.0 * x).sin() - 0.5 * (3.0 * x).cos() + 0.25)
            .collect();
        let (a, b, c) = sine_fit(&t, &y, 3.0 / (2.0 * std::f64::consts::PI)).unwrap();
        assert!((a - 2.0).abs() < 1e-9 && (b + 0.5).abs() < 1e-9 && (c - 0.25).abs() < 1e-9);
        // Gain 1 at 1 Hz, 0.5 at 10 Hz: crossing of 0.7071 at exp(ln10 * 0.2929/0.5).
        let f = crossing_3db(&[(1.0, 1.0), (10.0, 0.5)], 1.0).unwrap();
        let want = (10f64.ln() * (1.0 - std::f64::consts::FRAC_1_SQRT_2) / 0.5).exp();
        assert!((f - want).abs() < 1e-12);
        assert_eq!(crossing_3db(&[(1.0, 1.0), (10.0, 0.9)], 1.0), None);
    }
}
