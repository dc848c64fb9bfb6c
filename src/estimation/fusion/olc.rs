//! Fixed linear combinations of the raw gyro outputs: the optimal linear combination (OLC,
//! Vaccaro & Zaki 2017) and the plain average (`docs/MODELS.md`, "First level").
//!
//! Aligned array, one axis: `omega_hat = c' y` with
//!
//! ```text
//! c = Q^-1 1 / (1' Q^-1 1),   Q = Q_b + eps * (tr(Q_b) / N) * I      (Tikhonov)
//! fused drift intensity c' Q_b c  (= 1 / (1' Q_b^-1 1) when Q_b is invertible)
//! fused white intensity c' R c
//! ```
//!
//! `eps` ([`DEFAULT_TIKHONOV`] = 1e-6) keeps the inverse finite at the singular limit
//! rho_b -> -1/(N-1) and bounds the extreme +/- weights of a near-singular, unequal `Q_b`
//! (the role of V&Z's pseudo-inverse, their Eq. 54). If `Q_b = 0` (no drift in the model) the
//! white-noise intensity `R` takes its place, giving the ARW-optimal weights `R^-1 1 / ...`.
//!
//! General mounting: weighted least squares over all valid channels,
//! `omega_hat = (M' W M)^-1 M' W y`, with `W = blockdiag over sensor axes of Q_v^-1`, `Q_v` the
//! regularised `Q` restricted to the valid gyros of that sensor axis. With every `M_i = I`
//! this is exactly the per-axis OLC above. The plain average uses `W = I`
//! (ordinary least squares; the arithmetic mean for an aligned array).
//!
//! Excluded channels: the weights are re-solved over the valid channels (so they again sum to
//! one per axis), in preallocated buffers, only when the validity mask changes.
//! The reported std is the white part only, `sqrt(c_v' R c_v / T_s)`, rad/s.

use super::error::{FusionError, StepError};
use super::kalman::check_len;
use super::matrix::{cholesky_in_place, lower_inverse_in_place, Mat};
use super::noise::ArrayNoise;
use super::seqkf::check_sample_period;
use super::stacked::check_mounting;
use super::{FusedRate, VirtualGyro};

/// Default Tikhonov factor, relative to the mean diagonal `tr(Q_b) / N`.
pub const DEFAULT_TIKHONOV: f64 = 1e-6;

/// Which fixed combination.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weighting {
    /// Minimum-drift weights from `Q_b`, Tikhonov factor `tikhonov` (see module doc).
    Optimal { tikhonov: f64 },
    /// Equal weights (ordinary least squares).
    Average,
}

/// The regularised matrix whose inverse weights the channels: `Q_b + eps tr/N I`
/// (or `R` when `Q_b = 0`).
fn weight_matrix(noise: &ArrayNoise, tikhonov: f64) -> Mat {
    let n = noise.n();
    let base = if noise.q_b().trace() > 0.0 {
        noise.q_b()
    } else {
        noise.r()
    };
    base.add_scaled(tikhonov * base.trace() / n as f64, &Mat::identity(n))
}

/// Aligned OLC weights `c = Q^-1 1 / (1' Q^-1 1)` with Tikhonov `tikhonov` (module doc).
pub fn optimal_weights(noise: &ArrayNoise, tikhonov: f64) -> Result<Vec<f64>, FusionError> {
    let q = weight_matrix(noise, tikhonov);
    let inv = q.inverse().ok_or(FusionError::NotDefinite {
        param: "q_b (regularised)",
        kind: "definite",
        min_eigenvalue: q.sym_eigenvalues()[0],
    })?;
    let n = noise.n();
    let u: Vec<f64> = (0..n).map(|i| (0..n).map(|j| inv[(i, j)]).sum()).collect();
    let s: f64 = u.iter().sum();
    Ok(u.iter().map(|v| v / s).collect())
}

/// A fixed combination of all channels, for any mounting; allocation-free per sample.
#[derive(Debug, Clone)]
pub struct FixedCombination {
    n: usize,
    mounting: Vec<[[f64; 3]; 3]>,
    /// Matrix whose valid sub-block is inverted (n x n); identity for the average.
    q: Vec<f64>,
    r: Vec<f64>,
    cached_mask: u64,
    observable: bool,
    /// coef[axis * 3n + 3g + a]: weight of channel (g, a) in body axis `axis`.
    coef: Vec<f64>,
    /// Per axis, c' R c over the valid channels (continuous; divide by dt).
    var: [f64; 3],
    linv: Vec<f64>,
    u: Vec<[f64; 3]>,
    idx: Vec<usize>,
    last: FusedRate,
    sample_period: f64,
}

impl FixedCombination {
    /// Combination for `noise` with mounting matrices `mounting` (use identities for aligned).
    pub fn new(
        noise: &ArrayNoise,
        mounting: &[[[f64; 3]; 3]],
        weighting: Weighting,
        sample_period: f64,
    ) -> Result<Self, FusionError> {
        check_sample_period(sample_period)?;
        let n = noise.n();
        check_mounting(n, mounting)?;
        let q = match weighting {
            Weighting::Optimal { tikhonov } => {
                if !(tikhonov.is_finite() && tikhonov >= 0.0) {
                    return Err(FusionError::NotPositive {
                        param: "tikhonov",
                        value: tikhonov,
                    });
                }
                weight_matrix(noise, tikhonov)
            }
            Weighting::Average => Mat::identity(n),
        };
        let mut s = Self {
            n,
            mounting: mounting.to_vec(),
            q: q.as_slice().to_vec(),
            r: noise.r().as_slice().to_vec(),
            cached_mask: 0,
            observable: false,
            coef: vec![0.0; 9 * n],
            var: [0.0; 3],
            linv: vec![0.0; n * n],
            u: vec![[0.0; 3]; n],
            idx: vec![0; n],
            last: FusedRate::default(),
            sample_period,
        };
        s.solve(all_valid(n));
        if !s.observable {
            return Err(FusionError::Unobservable);
        }
        Ok(s)
    }

    /// Aligned array (all `M_i = I`).
    pub fn aligned(
        noise: &ArrayNoise,
        weighting: Weighting,
        sample_period: f64,
    ) -> Result<Self, FusionError> {
        let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        Self::new(noise, &vec![eye; noise.n()], weighting, sample_period)
    }

    /// Current coefficients: `coef[axis * 3N + 3 g + a]` weights channel a of gyro g.
    pub fn coefficients(&self) -> &[f64] {
        &self.coef
    }

    /// Re-solves the weights for channel mask `mask` (bit 3g + a). Allocation-free.
    fn solve(&mut self, mask: u64) {
        let n = self.n;
        self.cached_mask = mask;
        self.coef.iter_mut().for_each(|c| *c = 0.0);
        let mut g3 = [[0.0; 3]; 3];
        // Pass 1: per sensor axis, L^-1 of the valid block and U = L^-1 M_v; G += U'U.
        // Pass 2 needs L^-1 again, so the coefficient assembly recomputes it per axis.
        for pass in 0..2 {
            let ginv = if pass == 1 {
                match crate::estimation::math::inverse(&g3) {
                    Some(gi) => gi,
                    None => {
                        self.observable = false;
                        return;
                    }
                }
            } else {
                [[0.0; 3]; 3]
            };
            for a in 0..3 {
                let m = self.whiten_axis(mask, a);
                if pass == 0 {
                    for u in &self.u[..m] {
                        for (grow, ui) in g3.iter_mut().zip(u) {
                            for (gij, uj) in grow.iter_mut().zip(u) {
                                *gij += ui * uj;
                            }
                        }
                    }
                    continue;
                }
                // (M'W)[c][j] = sum_r U[r][c] Linv[r][j];  coef = G^-1 M'W.
                for j in 0..m {
                    let mut mw = [0.0; 3];
                    for r in j..m {
                        let l = self.linv[r * m + j];
                        for (c, v) in mw.iter_mut().enumerate() {
                            *v += self.u[r][c] * l;
                        }
                    }
                    let ch = 3 * self.idx[j] + a;
                    for (axis, gi) in ginv.iter().enumerate() {
                        let w: f64 = gi.iter().zip(&mw).map(|(g, m)| g * m).sum();
                        self.coef[axis * 3 * n + ch] = w;
                    }
                }
            }
        }
        for axis in 0..3 {
            let c = &self.coef[axis * 3 * n..(axis + 1) * 3 * n];
            let mut v = 0.0;
            for a in 0..3 {
                for g in 0..n {
                    for h in 0..n {
                        v += c[3 * g + a] * self.r[g * n + h] * c[3 * h + a];
                    }
                }
            }
            self.var[axis] = v;
        }
        self.observable = true;
    }

    /// Fills `idx` with the valid gyros of sensor axis `a`, `linv` with L^-1 of their `q`
    /// block and `u` with L^-1 M_v; returns their count.
    fn whiten_axis(&mut self, mask: u64, a: usize) -> usize {
        let n = self.n;
        let mut m = 0;
        for g in 0..n {
            if mask & (1 << (3 * g + a)) != 0 {
                self.idx[m] = g;
                m += 1;
            }
        }
        for i in 0..m {
            for j in 0..m {
                self.linv[i * m + j] = self.q[self.idx[i] * n + self.idx[j]];
            }
        }
        if !cholesky_in_place(&mut self.linv[..m * m], m) {
            return 0;
        }
        lower_inverse_in_place(&mut self.linv[..m * m], m);
        for r in 0..m {
            let mut u = [0.0; 3];
            for j in 0..=r {
                let l = self.linv[r * m + j];
                for (uc, mc) in u.iter_mut().zip(self.mounting[self.idx[j]][a]) {
                    *uc += l * mc;
                }
            }
            self.u[r] = u;
        }
        m
    }
}

fn all_valid(n: usize) -> u64 {
    (1u64 << (3 * n)) - 1
}

impl VirtualGyro for FixedCombination {
    fn n_gyros(&self) -> usize {
        self.n
    }

    /// Stateless (`dt` is only checked). Errors with
    /// `NoValidChannels` when the valid channels do not determine omega.
    fn step(
        &mut self,
        dt: f64,
        y: &[[f64; 3]],
        valid: &[[bool; 3]],
    ) -> Result<FusedRate, StepError> {
        let n = self.n;
        check_len("y", n, y.len())?;
        check_len("valid", n, valid.len())?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::Dt { dt });
        }
        let mut mask = 0u64;
        for g in 0..n {
            for a in 0..3 {
                if valid[g][a] && y[g][a].is_finite() {
                    mask |= 1 << (3 * g + a);
                }
            }
        }
        if mask != self.cached_mask {
            self.solve(mask);
        }
        if !self.observable {
            return Err(StepError::NoValidChannels);
        }
        let mut out = FusedRate::default();
        for axis in 0..3 {
            let c = &self.coef[axis * 3 * n..(axis + 1) * 3 * n];
            let mut w = 0.0;
            for g in 0..n {
                for a in 0..3 {
                    if mask & (1 << (3 * g + a)) != 0 {
                        w += c[3 * g + a] * y[g][a];
                    }
                }
            }
            out.omega[axis] = w;
            out.std[axis] = (self.var[axis] / self.sample_period).sqrt();
        }
        self.last = out;
        Ok(out)
    }

    /// No state: returns the last output.
    fn predict(&mut self, dt: f64) -> Result<FusedRate, StepError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::Dt { dt });
        }
        Ok(self.last)
    }

    fn rate(&self) -> FusedRate {
        self.last
    }
}
