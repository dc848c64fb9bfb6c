//! Typed errors of the fusion module: configuration and analysis errors (`FusionError`),
//! which name the offending parameter, and per-sample errors (`StepError`), which are cheap
//! and allocation-free.

use thiserror::Error;

/// Errors building a noise model, a filter, a combination or an analysis.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum FusionError {
    #[error("gyro count {n} out of range 1..={max}")]
    GyroCount { n: usize, max: usize },
    #[error("{param}: expected {expected} values, got {got}")]
    Length {
        param: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{param}[{index}] = {value} is not finite")]
    NonFinite {
        param: &'static str,
        index: usize,
        value: f64,
    },
    #[error("{param}[{index}] = {value} must be {requirement}")]
    OutOfRange {
        param: &'static str,
        index: usize,
        value: f64,
        requirement: &'static str,
    },
    #[error("{param} = {value} outside the allowed range [{lo}, {hi}] for {n} gyros ({why})")]
    Correlation {
        param: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
        n: usize,
        why: &'static str,
    },
    #[error("{param}: entry ({i}, {j}) = {value} breaks {why}")]
    MatrixEntry {
        param: &'static str,
        i: usize,
        j: usize,
        value: f64,
        why: &'static str,
    },
    #[error("{param} is not positive {kind}: smallest eigenvalue {min_eigenvalue:e}")]
    NotDefinite {
        param: &'static str,
        kind: &'static str,
        min_eigenvalue: f64,
    },
    #[error("{param} = {value} must be a finite number > 0")]
    NotPositive { param: &'static str, value: f64 },
    #[error(
        "rate bandwidth {requested_hz} Hz is below the drift floor {floor_hz} Hz \
         (the common-mode bias drift alone already sets that corner)"
    )]
    BandwidthBelowFloor { requested_hz: f64, floor_hz: f64 },
    #[error("rate bandwidth {requested_hz} Hz is above the reachable {max_hz} Hz at dt = {dt} s")]
    BandwidthTooHigh {
        requested_hz: f64,
        max_hz: f64,
        dt: f64,
    },
    #[error("mounting matrix of gyro {gyro} is singular or not finite")]
    Mounting { gyro: usize },
    #[error("the valid channels do not determine the body rate (M' W M singular)")]
    Unobservable,
    #[error("Riccati analysis failed: {reason}")]
    Riccati { reason: &'static str },
}

/// Errors of one filter step. `Copy`, so the per-sample path never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[non_exhaustive]
pub enum StepError {
    #[error("dt = {dt} s must be finite and > 0")]
    Dt { dt: f64 },
    #[error("{what}: expected {expected} gyros, got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("no valid channel determines the body rate in this sample")]
    NoValidChannels,
}
