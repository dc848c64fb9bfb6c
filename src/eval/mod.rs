//! The accuracy benchmark behind `vgyro eval`: the simulated board (known truth) run
//! in-process through the very code the filter thread runs, and every estimator's
//! *error* (estimate minus truth, body frame, rad/s) analysed
//! (`docs/MODELS.md`, "First level").
//!
//! Data path, per sample, no bytes: [`crate::sim::Simulator`] -> `SimStep.sample` wrapped
//! as an [`crate::daemon::frame::RxFrame`] -> [`crate::daemon::front_end::Processor`] (SI, dt, validity; the
//! descriptor frame first) -> [`crate::daemon::estimators::EstimatorBank::step`], beside the
//! single-gyro baseline (gyro 0 rotated to body, `SiSample::gyro_body[0]`) and the plain
//! average (`SiSample::average`); compared with `SimStep.truth.omega_rad_s`.
//!
//! Estimators ([`Est`]), each with its bandwidth and DC gain reported:
//! - at the sensors' own bandwidth (Nyquist, DC gain 1): `single`, `average`, `olc`;
//! - at equal bandwidth: the same three passed through a first-order low-pass
//!   `y_k = a y_{k-1} + (1 - a) x_k` with unit DC gain and the Kalman filter's -3 dB
//!   bandwidth `f_c` (`Analysis::bandwidth_hz`), `a = (2 - c) - sqrt((2 - c)^2 - 1)`,
//!   `c = cos(2 pi f_c dt)` ([`LowPass`]). For identical equicorrelated gyros the
//!   steady-state Kalman filter is exactly this low-pass of the average times its DC gain
//!   `g = q_omega / (q_omega + q_v)` (filters.md), so `average_lp` is its twin at `g = 1`;
//! - `kalman`: the virtual gyro (aligned or stacked filter), DC gain `g`.
//!
//! Measures ([`scenario`]): the overlapping Allan deviation of the error, pooled over the
//! three axes and several seeds (AVAR averaged, EDF summed), with IEEE 952 read-offs (ARW,
//! bias instability, RRW, with their confidence) and a weighted fit
//! `AVAR = N^2 / tau + K^2 tau / 3` over `tau >= 1 s` (the drift `K`, referred to the input by
//! dividing by the DC gain); angle error `integral(e dt)` growth at checkpoints beside the
//! noise model's `B^2 t^2 + K^2 t^3 / 3 + N^2 t` ([`angle`]); tracking on rate-table
//! steps and sines (RMS error, gain by least squares, measured -3 dB bandwidth, DC gain from
//! a 10 deg/s step as `(mean during - mean before) / 10 deg/s`, which cancels the bias);
//! consistency over a Monte Carlo of seeds: measured error variance against the filter's
//! own `P_omega,omega(t)` and the Riccati prediction
//! `P(t) = sigma_white^2 + 1 / (1' P_b0^-1 1) + growth t` (white part, unobservable
//! turn-on common mode, drift), and the average NEES with its two-sided 95 % chi-square
//! bounds on `3 M` degrees of freedom.
//!
//! Layout: [`lowpass`] (the equal-bandwidth filter), [`angle`] (angle error growth and its
//! prediction), [`rig`] (one simulated board and its
//! estimators), [`stats`] (pooled Allan, drift fit, sine fit), [`scenario`] (the experiments
//! and their result types), [`claim`] (the seed's 35 -> 1.07 deg/h reproduced),
//! [`report`] (markdown tables), `plots` (the charts, feature `plots`).

pub mod angle;
pub mod claim;
pub mod lowpass;
#[cfg(feature = "plots")]
pub mod plots;
pub mod report;
pub mod rig;
pub mod scenario;
pub mod stats;

pub use lowpass::LowPass;
pub use rig::{Rig, Row};
pub use scenario::{run_scenario, EvalOptions, Scenario, ScenarioResult};

use std::path::PathBuf;

/// The estimators compared, in table order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Est {
    Single,
    Average,
    Olc,
    SingleLp,
    AverageLp,
    OlcLp,
    Kalman,
}

/// Number of estimators.
pub const N_EST: usize = 7;

impl Est {
    pub const ALL: [Est; N_EST] = [
        Est::Single,
        Est::Average,
        Est::Olc,
        Est::SingleLp,
        Est::AverageLp,
        Est::OlcLp,
        Est::Kalman,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    /// Short name used in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Est::Single => "single gyro",
            Est::Average => "plain average",
            Est::Olc => "optimal fixed comb.",
            Est::SingleLp => "single gyro, LP",
            Est::AverageLp => "plain average, LP",
            Est::OlcLp => "optimal fixed comb., LP",
            Est::Kalman => "Kalman virtual gyro",
        }
    }
}

/// Errors of the benchmark, each with its context.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("{file}: needs a [{section}] table")]
    MissingSection {
        file: PathBuf,
        section: &'static str,
    },
    #[error("scenario {scenario}: {source}")]
    Fusion {
        scenario: String,
        source: crate::estimation::fusion::FusionError,
    },
    #[error("scenario {scenario}: Allan analysis of {what}: {source}")]
    Allan {
        scenario: String,
        what: String,
        source: crate::estimation::allan::AllanError,
    },
    #[error("scenario {scenario}: {message}")]
    Run { scenario: String, message: String },
    #[cfg(feature = "plots")]
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}
