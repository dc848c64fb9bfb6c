//! The aligned-array virtual gyro: one Kalman filter per body axis (the seed's 4-state filter
//! for N = 3), `docs/MODELS.md` "First level".
//!
//! Per axis, with gyro i's reading `y_i` of that axis (rad/s):
//!
//! ```text
//! x = [b_1 .. b_N, omega]                       (N + 1 states; rad/s)
//! x_{k+1} = x_k + w_k,   Q_d = dt * blockdiag(Q_b, q_omega)
//! z_k = H x_k + v_k,     H = [ I_N | 1_N ],     R_d = R / dt
//! ```
//!
//! `dt` (board timestamps) drives the time update; `R_d = R / T_s` uses the fixed sample
//! period `T_s` (equal to dt without packet loss; see `seqkf.rs`).
//! The update whitens the cross-correlated `R_d` and runs exact sequential scalar Joseph
//! updates (`seqkf.rs`). A channel that is masked invalid or not finite (NaN, saturated and
//! flagged by the caller) is left out of that sample: H and R are reduced to the valid rows.
//! With no valid channel the step only predicts. `dt` comes from the board's timestamps; a gap
//! is just a larger `dt` (or an explicit `predict`). No allocation after construction.
//! The per-sample kernel is hand-written (`seqkf.rs`, with its side-by-side benchmark
//! against nalgebra's fixed-size types in the module doc).

use super::error::{FusionError, StepError};
use super::matrix::Mat;
use super::noise::ArrayNoise;
use super::seqkf::{check_sample_period, Core, FilterInit, Group, UpdateForm};
use super::{FusedRate, VirtualGyro};

/// The aligned per-axis model matrices at sample period `dt` (for analysis and tests).
#[derive(Debug, Clone, PartialEq)]
pub struct AxisModel {
    /// `[I_N | 1_N]`, N x (N + 1).
    pub h: Mat,
    /// `dt * blockdiag(Q_b, q_omega)`, (N + 1) x (N + 1).
    pub q_d: Mat,
    /// `R / dt`, N x N.
    pub r_d: Mat,
}

impl AxisModel {
    /// Builds `H`, `Q_d`, `R_d` for one axis.
    pub fn new(noise: &ArrayNoise, q_omega: f64, dt: f64) -> Self {
        let n = noise.n();
        let mut h = Mat::zeros(n, n + 1);
        let mut q_d = Mat::zeros(n + 1, n + 1);
        for i in 0..n {
            h[(i, i)] = 1.0;
            h[(i, n)] = 1.0;
            for j in 0..n {
                q_d[(i, j)] = dt * noise.q_b()[(i, j)];
            }
        }
        q_d[(n, n)] = dt * q_omega;
        Self {
            h,
            q_d,
            r_d: noise.r().scaled(1.0 / dt),
        }
    }
}

pub(crate) fn check_q_omega(q_omega: f64) -> Result<(), FusionError> {
    if q_omega.is_finite() && q_omega > 0.0 {
        Ok(())
    } else {
        Err(FusionError::NotPositive {
            param: "q_omega",
            value: q_omega,
        })
    }
}

/// One axis of the aligned array: N + 1 states.
#[derive(Debug, Clone)]
pub struct AxisFilter {
    core: Core,
    n: usize,
}

impl AxisFilter {
    /// Filter for `noise.n()` gyros with rate process noise `q_omega` [(rad/s)^2/s] and
    /// sensor sample period `sample_period` [s].
    pub fn new(
        noise: &ArrayNoise,
        q_omega: f64,
        sample_period: f64,
        init: &FilterInit,
    ) -> Result<Self, FusionError> {
        check_q_omega(q_omega)?;
        check_sample_period(sample_period)?;
        init.validate()?;
        let n = noise.n();
        let group = Group::new(
            (0..n).collect(),
            vec![[1.0, 0.0, 0.0]; n],
            noise.r().as_slice(),
        );
        Ok(Self {
            core: Core::new(
                n + 1,
                1,
                vec![group],
                noise.q_b().as_slice(),
                q_omega,
                sample_period,
                init,
                UpdateForm::Joseph,
            ),
            n,
        })
    }

    /// Number of gyros.
    pub fn n_gyros(&self) -> usize {
        self.n
    }

    /// Time update over `dt` seconds: `P += Q_d(dt)`.
    pub fn predict(&mut self, dt: f64) -> Result<(), StepError> {
        self.core.predict(dt)
    }

    /// Measurement update with `R_d = R / T_s`; `y[i]` is used when `valid[i]` and finite.
    /// Returns the number of channels used (0: nothing changed).
    pub fn update(&mut self, y: &[f64], valid: &[bool]) -> Result<usize, StepError> {
        check_len("y", self.n, y.len())?;
        check_len("valid", self.n, valid.len())?;
        let mask = valid
            .iter()
            .enumerate()
            .fold(0u32, |m, (i, &v)| if v { m | (1 << i) } else { m });
        Ok(self.core.update_group(0, mask, |g| y[g]))
    }

    /// `predict(dt)` then `update(..)`; returns (fused rate, its std), rad/s.
    pub fn step(&mut self, dt: f64, y: &[f64], valid: &[bool]) -> Result<(f64, f64), StepError> {
        check_len("y", self.n, y.len())?;
        check_len("valid", self.n, valid.len())?;
        self.predict(dt)?;
        self.update(y, valid)?;
        Ok((self.rate(), self.rate_std()))
    }

    /// Fused rate estimate `x[N]`, rad/s.
    pub fn rate(&self) -> f64 {
        self.core.x[self.n]
    }

    /// `sqrt(P[N][N])`, rad/s (grows with the unobservable common-mode bias).
    pub fn rate_std(&self) -> f64 {
        self.core.p[self.n * (self.n + 2)].sqrt()
    }

    /// Bias estimates `b_1 .. b_N`, rad/s.
    pub fn biases(&self) -> &[f64] {
        &self.core.x[..self.n]
    }

    /// Full state `[b_1 .. b_N, omega]`.
    pub fn state(&self) -> &[f64] {
        &self.core.x
    }

    /// Covariance, (N + 1) x (N + 1) row-major.
    pub fn covariance(&self) -> &[f64] {
        &self.core.p
    }

    /// Takes over the state and covariance of `other` (same number of gyros): how a
    /// retuned noise model replaces a running filter without a restart.
    pub fn take_state_of(&mut self, other: &AxisFilter) -> Result<(), FusionError> {
        self.core.take_state_of(&other.core)
    }
}

pub(crate) fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), StepError> {
    if expected == got {
        Ok(())
    } else {
        Err(StepError::Length {
            what,
            expected,
            got,
        })
    }
}

/// Three independent per-axis filters: the virtual gyro of an aligned array (all M_i = I).
#[derive(Debug, Clone)]
pub struct AlignedFilter {
    axes: [AxisFilter; 3],
}

impl AlignedFilter {
    /// The same noise model, `q_omega` and sample period on x, y and z.
    pub fn new(
        noise: &ArrayNoise,
        q_omega: f64,
        sample_period: f64,
        init: &FilterInit,
    ) -> Result<Self, FusionError> {
        let a = AxisFilter::new(noise, q_omega, sample_period, init)?;
        Ok(Self {
            axes: [a.clone(), a.clone(), a],
        })
    }

    /// From three per-axis filters (e.g. different noise per axis); gyro counts must agree.
    pub fn from_axes(axes: [AxisFilter; 3]) -> Result<Self, FusionError> {
        let n = axes[0].n_gyros();
        for a in &axes[1..] {
            if a.n_gyros() != n {
                return Err(FusionError::Length {
                    param: "axes",
                    expected: n,
                    got: a.n_gyros(),
                });
            }
        }
        Ok(Self { axes })
    }

    /// The filter of body axis `axis` (0 = x, 1 = y, 2 = z).
    pub fn axis(&self, axis: usize) -> &AxisFilter {
        &self.axes[axis]
    }

    /// Bias estimate of gyro `g`, per axis, rad/s.
    pub fn bias(&self, g: usize) -> [f64; 3] {
        [0, 1, 2].map(|a| self.axes[a].biases()[g])
    }

    /// Takes over the state and covariance of `other` on every axis (see
    /// [`AxisFilter::take_state_of`]).
    pub fn take_state_of(&mut self, other: &AlignedFilter) -> Result<(), FusionError> {
        for (a, o) in self.axes.iter_mut().zip(&other.axes) {
            a.take_state_of(o)?;
        }
        Ok(())
    }
}

impl VirtualGyro for AlignedFilter {
    fn n_gyros(&self) -> usize {
        self.axes[0].n_gyros()
    }

    fn predict(&mut self, dt: f64) -> Result<FusedRate, StepError> {
        for a in &mut self.axes {
            a.predict(dt)?;
        }
        Ok(self.rate())
    }

    fn step(
        &mut self,
        dt: f64,
        y: &[[f64; 3]],
        valid: &[[bool; 3]],
    ) -> Result<FusedRate, StepError> {
        let n = self.n_gyros();
        check_len("y", n, y.len())?;
        check_len("valid", n, valid.len())?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::Dt { dt });
        }
        for (axis, f) in self.axes.iter_mut().enumerate() {
            f.core.predict(dt)?;
            let mask = valid
                .iter()
                .enumerate()
                .fold(0u32, |m, (i, v)| if v[axis] { m | (1 << i) } else { m });
            f.core.update_group(0, mask, |g| y[g][axis]);
        }
        Ok(self.rate())
    }

    fn rate(&self) -> FusedRate {
        FusedRate {
            omega: [0, 1, 2].map(|a| self.axes[a].rate()),
            std: [0, 1, 2].map(|a| self.axes[a].rate_std()),
        }
    }
}
