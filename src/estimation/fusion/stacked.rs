//! The stacked virtual gyro for general mounting (inverted, rotated or skewed triads):
//!
//! ```text
//! x = [b_1(3) .. b_N(3), omega(3)]        3N + 3 states (<= 51), rad/s
//! y_i = M_i omega + b_i + n_i             M_i: 3 x 3, rows = gyro i's sensing axes in body frame
//! H = [ I_3N | M ],  M = [M_1; ..; M_N],  F = I
//! Q_d = dt * blockdiag(Q_b (x) per sensor axis, q_omega I_3),  R_d = R / T_s per sensor axis
//! ```
//!
//! Noise convention: channel a (sensor axis a = 0, 1, 2) of gyro i is correlated with
//! channel a of gyro j through `R[i][j]` and `Q_b[i][j]` (the array's `ArrayNoise`), and
//! independent of the other sensor axes. Bias state `b_i[a]` lives at index `3 i + a`, omega
//! at `3N .. 3N + 3`.
//!
//! Cost: the three sensor-axis groups are whitened with the fixed Cholesky factor of `R`
//! (recomputed only when a validity mask changes) and processed as exact sequential scalar
//! updates, each whitened row touching at most N + 3 states, with the symmetric covariance
//! form (`seqkf.rs`). With every `M_i = I` this filter splits into three `AxisFilter`s and
//! gives the same estimates (tested).
//! The per-sample kernel is hand-written (`seqkf.rs`, with its side-by-side benchmark
//! against nalgebra's fixed-size types in the module doc).

use super::error::{FusionError, StepError};
use super::kalman::{check_len, check_q_omega};
use super::matrix::Mat;
use super::noise::ArrayNoise;
use super::seqkf::{check_sample_period, Core, FilterInit, Group, UpdateForm};
use super::{FusedRate, VirtualGyro};

/// Virtual gyro of an array of N triads with arbitrary mounting matrices.
#[derive(Debug, Clone)]
pub struct StackedFilter {
    core: Core,
    n: usize,
}

/// Checks mounting matrices: finite, and `M' M` invertible (omega observable).
pub(crate) fn check_mounting(n: usize, mounting: &[[[f64; 3]; 3]]) -> Result<(), FusionError> {
    if mounting.len() != n {
        return Err(FusionError::Length {
            param: "mounting",
            expected: n,
            got: mounting.len(),
        });
    }
    let mut mtm = Mat::zeros(3, 3);
    for (gyro, m) in mounting.iter().enumerate() {
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(FusionError::Mounting { gyro });
        }
        for row in m {
            for i in 0..3 {
                for j in 0..3 {
                    mtm[(i, j)] += row[i] * row[j];
                }
            }
        }
    }
    let ev = mtm.sym_eigenvalues();
    if ev[0].is_nan() || ev[0] <= 1e-9 * ev[2] {
        return Err(FusionError::Unobservable);
    }
    Ok(())
}

impl StackedFilter {
    /// `mounting[i]` = M_i (row a: sensing axis a of gyro i, unit vector in body frame).
    pub fn new(
        noise: &ArrayNoise,
        mounting: &[[[f64; 3]; 3]],
        q_omega: f64,
        sample_period: f64,
        init: &FilterInit,
    ) -> Result<Self, FusionError> {
        check_q_omega(q_omega)?;
        check_sample_period(sample_period)?;
        init.validate()?;
        let n = noise.n();
        check_mounting(n, mounting)?;
        let groups = (0..3)
            .map(|a| {
                Group::new(
                    (0..n).map(|g| 3 * g + a).collect(),
                    mounting.iter().map(|m| m[a]).collect(),
                    noise.r().as_slice(),
                )
            })
            .collect();
        Ok(Self {
            core: Core::new(
                3 * n + 3,
                3,
                groups,
                noise.q_b().as_slice(),
                q_omega,
                sample_period,
                init,
                UpdateForm::Symmetric,
            ),
            n,
        })
    }

    /// Bias estimate of gyro `g` in its own sensor frame, rad/s.
    /// Takes over the state and covariance of `other` (same gyros): how a retuned
    /// noise model replaces a running filter without a restart.
    pub fn take_state_of(&mut self, other: &StackedFilter) -> Result<(), FusionError> {
        self.core.take_state_of(&other.core)
    }

    pub fn bias(&self, g: usize) -> [f64; 3] {
        [0, 1, 2].map(|a| self.core.x[3 * g + a])
    }

    /// Full state `[b_1(3) .. b_N(3), omega(3)]`.
    pub fn state(&self) -> &[f64] {
        &self.core.x
    }

    /// Covariance, (3N + 3) x (3N + 3) row-major.
    pub fn covariance(&self) -> &[f64] {
        &self.core.p
    }
}

impl VirtualGyro for StackedFilter {
    fn n_gyros(&self) -> usize {
        self.n
    }

    fn predict(&mut self, dt: f64) -> Result<FusedRate, StepError> {
        self.core.predict(dt)?;
        Ok(self.rate())
    }

    fn step(
        &mut self,
        dt: f64,
        y: &[[f64; 3]],
        valid: &[[bool; 3]],
    ) -> Result<FusedRate, StepError> {
        check_len("y", self.n, y.len())?;
        check_len("valid", self.n, valid.len())?;
        self.core.predict(dt)?;
        for a in 0..3 {
            let mask = valid
                .iter()
                .enumerate()
                .fold(0u32, |m, (i, v)| if v[a] { m | (1 << i) } else { m });
            self.core.update_group(a, mask, |g| y[g][a]);
        }
        Ok(self.rate())
    }

    fn rate(&self) -> FusedRate {
        let (n, o) = (self.core.n, self.core.om0);
        FusedRate {
            omega: [0, 1, 2].map(|c| self.core.x[o + c]),
            std: [0, 1, 2].map(|c| self.core.p[(o + c) * n + o + c].sqrt()),
        }
    }
}
