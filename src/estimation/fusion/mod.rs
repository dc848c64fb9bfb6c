//! First-level fusion: N gyros of one type into one "virtual gyro"
//! (`docs/MODELS.md`, "First level"; Bayard and Ploen, Vaccaro and Zaki in its References).
//!
//! Model, SI units, gyro i with mounting matrix M_i (rows: its sensing axes in body frame):
//!
//! ```text
//! y_i = M_i omega + b_i + n_i     E[n_i n_j'] = R[i][j] I_3 delta(t)   (ARW, rad^2/s)
//! d b_i / dt = w_i                E[w_i w_j'] = Q_b[i][j] I_3 delta(t) (RRW, (rad/s)^2/s)
//! d omega / dt = w_omega          intensity q_omega per axis           ((rad/s)^2/s)
//! discrete: Q_d = dt * blockdiag(Q_b, q_omega),  R_d = R / T_s
//! ```
//!
//! `dt` is the time since the previous sample (board timestamps), `T_s` the sensors' fixed
//! sample period given at construction; they are equal unless packets were lost (`seqkf.rs`).
//!
//! ```text
//! ```
//!
//! Layout:
//! - `noise.rs`: [`ArrayNoise`] (validated R, Q_b from ARW/RRW and correlations), [`RateModel`];
//! - `kalman.rs`: [`AxisFilter`] (N + 1 states, one axis) and [`AlignedFilter`] (three of them);
//! - `stacked.rs`: [`StackedFilter`], general mounting, 3N + 3 states;
//! - `olc.rs`: [`FixedCombination`], the optimal linear combination (Vaccaro & Zaki) and the
//!   plain average, for any mounting;
//! - `riccati.rs`: [`Analysis`], the steady-state filter: gain, drift, ARW, bandwidth, DC gain,
//!   improvement factors; and `RateModel::resolve`;
//! - `seqkf.rs`: the allocation-free whitened sequential Kalman update shared by the filters;
//! - `matrix.rs`: small dense linear algebra.
//!
//! All estimators are pure (no I/O, no clocks): the caller passes `dt` from the board's
//! timestamps. The per-sample `step` never allocates.
//!
//! Validity convention: `valid[g][a]` flags channel `a` (sensor axis) of gyro `g`; a channel
//! is used only if flagged valid *and* its value is finite, so NaN never enters a filter.
//! Mark a saturated channel invalid; to drop a whole gyro, pass `[false; 3]`.

mod error;
mod kalman;
pub mod matrix;
mod noise;
mod olc;
mod riccati;
mod seqkf;
mod stacked;

pub use error::{FusionError, StepError};
pub use kalman::{AlignedFilter, AxisFilter, AxisModel};
pub use noise::{ArrayNoise, Correlation, RateModel, MAX_GYROS};
pub use olc::{optimal_weights, FixedCombination, Weighting, DEFAULT_TIKHONOV};
pub use riccati::{Analysis, ErrorUnderTruth, Improvement, StackedResponse, DC_GAIN_TOLERANCE};
pub use seqkf::{FilterInit, UpdateForm};
pub use stacked::StackedFilter;

/// One fused output sample: body rate and its standard deviation per axis, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct FusedRate {
    pub omega: [f64; 3],
    pub std: [f64; 3],
}

/// Common shape of the virtual-gyro estimators, called once per sample by the filter thread.
pub trait VirtualGyro {
    /// Number of gyros in the array.
    fn n_gyros(&self) -> usize;

    /// One sample: time update over `dt` (s, from board timestamps, > 0), then measurement
    /// update with `y[g]` (gyro g's three channels, rad/s, in its sensor frame) where
    /// `valid[g][a]` and finite. With no valid channel a filter only predicts.
    fn step(
        &mut self,
        dt: f64,
        y: &[[f64; 3]],
        valid: &[[bool; 3]],
    ) -> Result<FusedRate, StepError>;

    /// Time update only, across a gap of `dt` seconds.
    fn predict(&mut self, dt: f64) -> Result<FusedRate, StepError>;

    /// The current fused rate.
    fn rate(&self) -> FusedRate;
}
