//! Allan-variance engine: the pure numerical core behind `vgyro allan` and the filter
//! thread's online noise retuning. No I/O, no clocks; threads only where asked for
//! ([`compute_threads`]).
//!
//! Conventions (`docs/MODELS.md`, "Overlapping Allan variance"):
//! - Rate ("frequency") samples `y_1..y_M` at period `tau0` [s] are integrated to angle
//!   ("phase") `x_k = tau0 (y_1 + ... + y_k)` with a leading `x_0 = 0`, so `M` rate samples
//!   give `N = M + 1` angle points and OADEV at cluster size `m` has `M + 1 - 2m` terms
//!   (as Stable32 and AllanTools do).
//! - `tau = m tau0`. Deviations are in the unit of the rate input (rad/s for a gyro).
//! - Noise types use the frequency-PSD exponent `alpha` of Stable32:
//!   +2 white PM (quantization), +1 flicker PM, 0 white FM (ARW), -1 flicker FM (bias
//!   instability), -2 random-walk FM (RRW).
//!
//! Layout:
//! - [`taus`]: tau grids (octave, decade, N per decade, all, explicit).
//! - [`deviation`]: batch ADEV, OADEV, MDEV, TDEV, HDEV, OHDEV with confidence intervals.
//! - `kernels`: the blocked, vectorisable sums of squared angle differences.
//! - `parallel`: scoped-thread task runner of [`compute_threads`] (the only threads here;
//!   results do not depend on the thread count).
//! - [`confidence`]: chi-square quantiles and equivalent degrees of freedom (Greenhall).
//! - [`noise_id`]: lag-1 autocorrelation noise identification (Riley & Greenhall).
//! - [`stream`]: [`StreamingDeviation`], the batch curves (OADEV/OHDEV) of a run of any
//!   length fed in blocks, in memory bounded by the largest tau.
//! - [`streaming`]: [`StreamingAllan`], OADEV/OHDEV one sample at a time.
//! - [`covariance`]: [`StreamingCovariance`], Allan covariance of every channel pair.
//! - [`estimator_cov`]: [`EstimatorCovariance`], how the overlapping estimates at two
//!   cluster sizes, of two channel pairs, err together (white and random-walk rate noise).
//! - [`fit`]: weighted non-negative least-squares noise fit and IEEE 952 read-offs.

pub mod confidence;
pub mod covariance;
pub mod deviation;
pub mod estimator_cov;
pub mod fit;
mod integrate;
mod kernels;
pub mod noise_id;
mod parallel;
pub mod readoff;
pub mod stream;
pub mod streaming;
pub mod taus;

pub use confidence::{
    chi2_quantile, confidence_bounds, edf_greenhall, edf_simple, student_t_quantile, ONE_SIGMA,
};
pub use covariance::StreamingCovariance;
pub use deviation::{
    compute, compute_threads, edf_for, AllanConfig, Data, DevPoint, NoiseChoice, Statistic,
};
pub use estimator_cov::{EstimatorCovariance, Intensity};
pub use fit::{
    dominant_alpha, fit_noise, fit_noise_model_edf, model_terms, Estimate, NoiseFit, NoiseParams,
};
pub use noise_id::{autocorr_noise_id, NoiseId};
pub use readoff::{ieee952_readoff, Readoff};
pub use stream::StreamingDeviation;
pub use streaming::StreamingAllan;
pub use taus::{stable32_max_m, TauGrid};

/// Errors of the Allan engine, each naming the offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AllanError {
    /// The sample period must be finite and positive.
    #[error("sample period tau0 = {0} s is not finite and positive")]
    BadTau0(f64),
    /// An explicit tau is outside what the data can support.
    #[error("tau = {tau_s} s (m = {m}) is outside the valid range m = 1..={max_m}")]
    TauOutOfRange { tau_s: f64, m: i64, max_m: usize },
    /// A tau value that is not a finite number.
    #[error("tau = {0} s is not a finite positive number")]
    BadTau(f64),
    /// Too few samples for any term.
    #[error("{got} samples is too few (need at least {need})")]
    TooFewSamples { got: usize, need: usize },
    /// A non-finite input sample.
    #[error("sample {index} is not finite ({value})")]
    NonFinite { index: usize, value: f64 },
    /// Noise exponent outside the supported set.
    #[error("noise exponent alpha = {0} is not supported here (use -2..=2)")]
    BadAlpha(i32),
    /// Channel count mismatch in a multi-channel update.
    #[error("expected {expected} channels, got {got}")]
    ChannelCount { expected: usize, got: usize },
    /// Channel index out of range.
    #[error("channel index {index} out of range (have {channels})")]
    ChannelIndex { index: usize, channels: usize },
    /// Confidence level outside (0, 1).
    #[error("confidence level {0} is not in (0, 1)")]
    BadConfidence(f64),
    /// The noise fit had no usable points.
    #[error("noise fit needs at least {need} valid points, got {got}")]
    FitPoints { got: usize, need: usize },
    /// Grid parameter invalid (e.g. zero points per decade).
    #[error("invalid tau grid: {0}")]
    BadGrid(String),
}
