//! Angle error growth over the static runs: every estimator's rate error (estimate minus
//! truth, body frame, rad/s) integrated per axis from the end of the warm-up,
//! `theta(t) = sum e_k dt`, its RMS over the three axes and the seeds at checkpoints
//! `t` = 1, 2, 5, 10, ... s (up to the run length), and the prediction from the noise model.
//!
//! Prediction for a fixed combination `x = w' z` (`1' w = 1`) of the per-axis model
//! `z = 1 omega + b + v`, `db/dt = w_b` (`docs/MODELS.md`), with the integration
//! starting at `t0` (the warm-up):
//!
//! ```text
//! E theta(t)^2 = B^2 t^2 + K^2 t^3 / 3 + N^2 t
//! B^2 = bias_std^2 w'w + w' Q_b w t0     (constant bias at t0: turn-on + drift so far)
//! K^2 = w' Q_b w                         (random walk of the bias, rad^2/s^3)
//! N^2 = w' R w                           (white noise, rad^2/s)
//! ```
//!
//! The turn-on bias is deterministic within a run (a ramp `w'b(t0) t`), random over seeds,
//! so the RMS over seeds follows the same formula. Weights: single gyro `e_0`, plain average
//! `1/N`, OLC the optimal weights of `crate::estimation::fusion::optimal_weights` (the bank's). The
//! low-passed rows (unit DC gain, time constant 16 ms at 10 Hz) share their input's
//! prediction for `t >= 1 s`.
//!
//! Kalman virtual gyro: the same formula with the filter's equivalent output densities from
//! [`Analysis`] (`N = arw_rad_per_sqrt_s = sqrt(T(1) R T(1)')`,
//! `K = rrw_rad_per_s_per_sqrt_s = sqrt(T(1) Q_b T(1)')`, both at DC) and, as turn-on term,
//! its unobservable common mode scaled by the DC gain `g`:
//! `B^2 = g^2 / (1' P_b0^-1 1) + K^2 t0 = g^2 bias_std^2 / N + K^2 t0`. This is not the
//! filter's own `P_omega,omega` (a rate variance, not an angle variance).
//!
//! The model is the scenario's `[fusion]` noise model (the truth in the model-matched
//! scenarios); it has no flicker (bias instability), no count quantization and, for the
//! stacked (general-mounting) filter, is the aligned per-axis model.

use serde::Serialize;

use super::{Est, N_EST};
use crate::daemon::estimators::FusionSettings;
use crate::estimation::fusion::matrix::Mat;
use crate::estimation::fusion::{optimal_weights, Analysis};
use crate::estimation::units::DEG;

/// The checkpoint grid, s after the warm-up.
pub const GRID_S: [f64; 13] = [
    1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0,
];

/// The checkpoints of a static run of `static_s` seconds.
pub fn checkpoints(static_s: f64) -> Vec<f64> {
    GRID_S
        .iter()
        .copied()
        .filter(|&t| t <= static_s + 1e-9)
        .collect()
}

/// The three terms of the predicted angle error (SI).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AngleModel {
    /// Std of the constant bias at the start of the integration, rad/s.
    pub bias_rad_s: f64,
    /// Random walk of the bias seen by the estimate, rad/s/sqrt(s).
    pub rrw_rad_per_s_per_sqrt_s: f64,
    /// White noise density of the estimate at DC, rad/sqrt(s).
    pub arw_rad_per_sqrt_s: f64,
}

impl AngleModel {
    /// Predicted RMS angle error after `t` seconds of integration, rad.
    pub fn rms_rad(&self, t: f64) -> f64 {
        let (b, k, n) = (
            self.bias_rad_s,
            self.rrw_rad_per_s_per_sqrt_s,
            self.arw_rad_per_sqrt_s,
        );
        (b * b * t * t + k * k * t * t * t / 3.0 + n * n * t).sqrt()
    }

    /// A fixed combination with weights `w` (module doc), integration from `t0_s`.
    pub fn fixed(settings: &FusionSettings, w: &[f64], t0_s: f64) -> AngleModel {
        let qb = quad(settings.noise.q_b(), w);
        let ww: f64 = w.iter().map(|v| v * v).sum();
        AngleModel {
            bias_rad_s: (settings.init.bias_std.powi(2) * ww + qb * t0_s).sqrt(),
            rrw_rad_per_s_per_sqrt_s: qb.sqrt(),
            arw_rad_per_sqrt_s: quad(settings.noise.r(), w).sqrt(),
        }
    }

    /// The Kalman virtual gyro (module doc), integration from `t0_s`.
    pub fn kalman(a: &Analysis, settings: &FusionSettings, t0_s: f64) -> AngleModel {
        let k = a.rrw_rad_per_s_per_sqrt_s;
        let common = a.dc_gain.powi(2) * settings.init.bias_std.powi(2) / a.n_gyros as f64;
        AngleModel {
            bias_rad_s: (common + k * k * t0_s).sqrt(),
            rrw_rad_per_s_per_sqrt_s: k,
            arw_rad_per_sqrt_s: a.arw_rad_per_sqrt_s,
        }
    }

    /// The prediction for estimator `e` (`None` if the OLC weights cannot be formed).
    pub fn of(e: Est, a: &Analysis, settings: &FusionSettings, t0_s: f64) -> Option<AngleModel> {
        let n = settings.noise.n();
        let w: Vec<f64> = match e {
            Est::Kalman => return Some(AngleModel::kalman(a, settings, t0_s)),
            Est::Single | Est::SingleLp => (0..n).map(|i| f64::from(i == 0)).collect(),
            Est::Average | Est::AverageLp => vec![1.0 / n as f64; n],
            Est::Olc | Est::OlcLp => optimal_weights(&settings.noise, settings.tikhonov).ok()?,
        };
        Some(AngleModel::fixed(settings, &w, t0_s))
    }
}

/// `w' M w`.
fn quad(m: &Mat, w: &[f64]) -> f64 {
    let mut s = 0.0;
    for (i, wi) in w.iter().enumerate() {
        for (j, wj) in w.iter().enumerate() {
            s += wi * m[(i, j)] * wj;
        }
    }
    s
}

/// One checkpoint of one estimator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AnglePoint {
    /// Integration time, s after the warm-up.
    pub t_s: f64,
    /// RMS over axes and seeds of the integrated angle error, deg.
    pub measured_deg: f64,
    /// The model's RMS, deg.
    pub predicted_deg: Option<f64>,
}

/// Angle error growth of one estimator.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AngleGrowth {
    pub model: Option<AngleModel>,
    /// Independent (run, axis) angles per checkpoint: `measured^2 / predicted^2` is
    /// `chi2(samples) / samples` under the model.
    pub samples: usize,
    pub points: Vec<AnglePoint>,
}

/// Sums of squared angle errors at the checkpoints, accumulated over runs and axes.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleStats {
    /// Time of the first integrated sample (the warm-up), s.
    pub t0_s: f64,
    pub checkpoints_s: Vec<f64>,
    /// `[estimator][checkpoint]` sum of `theta^2` over axes and runs, rad^2.
    pub sum_sq: [Vec<f64>; N_EST],
    /// `[estimator]` sum of `theta^2` at the end of the runs, rad^2.
    pub end_sum_sq: [f64; N_EST],
    /// Number of (run, axis) pairs summed.
    pub count: usize,
}

impl AngleStats {
    pub fn new(t0_s: f64, static_s: f64) -> AngleStats {
        let checkpoints_s = checkpoints(static_s);
        let m = checkpoints_s.len();
        AngleStats {
            t0_s,
            checkpoints_s,
            sum_sq: std::array::from_fn(|_| vec![0.0; m]),
            end_sum_sq: [0.0; N_EST],
            count: 0,
        }
    }

    /// One run's angle error per estimator and axis, sampled at the checkpoints
    /// (`traj[e][j][a]`) and at the end (`end[e][a]`), rad.
    pub fn add_run(&mut self, traj: &[Vec<[f64; 3]>], end: &[[f64; 3]; N_EST]) {
        for e in 0..N_EST {
            for (j, th) in traj[e].iter().enumerate().take(self.checkpoints_s.len()) {
                self.sum_sq[e][j] += th.iter().map(|v| v * v).sum::<f64>();
            }
            self.end_sum_sq[e] += end[e].iter().map(|v| v * v).sum::<f64>();
        }
        self.count += 3;
    }

    /// RMS at the end of the runs, deg, per estimator.
    pub fn end_rms_deg(&self) -> [f64; N_EST] {
        let c = self.count.max(1) as f64;
        self.end_sum_sq.map(|s| (s / c).sqrt() / DEG)
    }

    /// RMS at checkpoint `j` of estimator `e`, rad.
    pub fn rms_rad(&self, e: Est, j: usize) -> f64 {
        (self.sum_sq[e.index()][j] / self.count.max(1) as f64).sqrt()
    }

    /// Measured and predicted growth of estimator `e`.
    pub fn growth(&self, e: Est, model: Option<AngleModel>) -> AngleGrowth {
        let points = self
            .checkpoints_s
            .iter()
            .enumerate()
            .map(|(j, &t)| AnglePoint {
                t_s: t,
                measured_deg: self.rms_rad(e, j) / DEG,
                predicted_deg: model.map(|m| m.rms_rad(t) / DEG),
            })
            .collect();
        AngleGrowth {
            model,
            samples: self.count,
            points,
        }
    }
}
