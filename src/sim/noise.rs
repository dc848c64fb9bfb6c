//! Gyro error processes of the array, in each gyro's sensor axes, SI units.
//!
//! Total bias of gyro i on one axis: `b_i = b_on_i + sum_j x_ij + r_i` with
//! - `b_on_i`: turn-on bias, constant, drawn once (std `turn_on_bias`), plus a fixed offset;
//! - `x_ij`: first-order Gauss-Markov processes with correlation times `T_j`
//!   (the [`FlickerBank`]), exact discretisation `x <- phi x + sqrt(1 - phi^2) sigma w`,
//!   `phi = exp(-dt / T_j)`, started in their stationary distribution;
//! - `r_i`: rate random walk, `r <- r + K_i sqrt(dt) w`, starting at 0.
//!
//! White rate noise: per-sample std `N_i / sqrt(dt)`. The white draws are coloured across
//! gyros by the Cholesky factor of R, the drift draws (RRW and every Gauss-Markov driver)
//! by that of Q, axis by axis, axes independent.
//!
//! Flicker model: one-sided PSD of flicker rate noise `S(f) = h / f` has Allan variance
//! `2 ln2 h`, so the floor `sigma = sqrt(2 ln2 / pi) B` needs `h = B^2 / pi`. A GM process of
//! variance `s^2` and time `T` has one-sided PSD `4 s^2 T / (1 + (2 pi f T)^2)`; log-spaced
//! times with spacing `D = ln(T_{j+1} / T_j)` and equal variances `s^2 = B^2 D / pi` sum to
//! `h / f` between `1 / (2 pi T_max)` and `1 / (2 pi T_min)`. The bank spans
//! `[tau_min / 10, 10 tau_max]` with two processes per decade, which keeps the closed-form
//! ADEV within 5 % of `0.664 B` over `[tau_min, tau_max]` (unit-tested below).

use super::model::SimModel;
use super::rng::{stream_id, Stream};
use crate::estimation::math::Vec3;

/// Correlation times and per-process variance of the bias-instability model.
#[derive(Clone, Debug, PartialEq)]
pub struct FlickerBank {
    /// Flat ADEV range, s.
    pub tau_min_s: f64,
    pub tau_max_s: f64,
    /// Correlation times T_j, s (empty when no gyro has B > 0).
    pub corr_times_s: Vec<f64>,
    /// Variance of each process per unit B^2: `D / pi`.
    pub var_per_b2: f64,
}

/// Processes per decade of correlation time.
const PER_DECADE: f64 = 2.0;
/// The bank extends this factor beyond each end of the flat range.
const EXTENSION: f64 = 10.0;

impl FlickerBank {
    pub fn new(tau_min_s: f64, tau_max_s: f64, enabled: bool) -> Self {
        let lo = (tau_min_s / EXTENSION).log10();
        let hi = (tau_max_s * EXTENSION).log10();
        let n = ((hi - lo) * PER_DECADE).ceil() as usize + 1;
        let d = (hi - lo) / (n - 1) as f64;
        let corr_times_s = if enabled {
            (0..n).map(|j| 10f64.powf(lo + j as f64 * d)).collect()
        } else {
            Vec::new()
        };
        Self {
            tau_min_s,
            tau_max_s,
            corr_times_s,
            var_per_b2: d * std::f64::consts::LN_10 / std::f64::consts::PI,
        }
    }

    /// Closed-form Allan deviation of the bank for bias instability `b` at `tau`
    /// (continuous time): `sqrt(sum_j gm_avar(b^2 var_per_b2, T_j, tau))`.
    pub fn model_adev(&self, b: f64, tau: f64) -> f64 {
        let s2 = b * b * self.var_per_b2;
        self.corr_times_s
            .iter()
            .map(|&t| gm_avar(s2, t, tau))
            .sum::<f64>()
            .sqrt()
    }
}

/// Allan variance of a first-order Gauss-Markov process with variance `s2` and
/// correlation time `t` at averaging time `tau`, u = tau / t:
/// `s2 (t / tau)^2 (2u - 3 + 4 e^-u - e^-2u)` (series for small u).
pub fn gm_avar(s2: f64, t: f64, tau: f64) -> f64 {
    let u = tau / t;
    let bracket = if u < 0.05 {
        u * u * u * (2.0 / 3.0 - u / 2.0 + 7.0 * u * u / 30.0 - u * u * u / 12.0)
    } else {
        2.0 * u - 3.0 + 4.0 * (-u).exp() - (-2.0 * u).exp()
    };
    s2 * bracket / (u * u)
}

/// `out = L w`, w standard normal: one correlated draw across the array.
fn correlated(stream: &mut Stream, l: &[Vec<f64>], w: &mut [f64], out: &mut [f64]) {
    for v in w.iter_mut() {
        *v = stream.normal();
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = l[i][..=i].iter().zip(w.iter()).map(|(a, b)| a * b).sum();
    }
}

/// State of all gyro error processes.
#[derive(Clone, Debug)]
pub struct ArrayNoise {
    n: usize,
    white_std: Vec<f64>,
    rrw_std: Vec<f64>,
    gm_sigma: Vec<f64>,
    gm_phi: Vec<f64>,
    gm_drive: Vec<f64>,
    l_white: Vec<Vec<f64>>,
    l_drift: Vec<Vec<f64>>,
    turn_on: Vec<Vec3>,
    /// `gm[(i * n_gm + j) * 3 + axis]`.
    gm: Vec<f64>,
    rrw: Vec<Vec3>,
    white_stream: Stream,
    flicker_stream: Stream,
    rrw_stream: Stream,
    w: Vec<f64>,
    c: Vec<f64>,
}

impl ArrayNoise {
    /// `turn_on` (already drawn by the caller, from the construction stream) includes the
    /// fixed offsets.
    pub fn new(model: &SimModel, seed: u64, turn_on: Vec<Vec3>) -> Self {
        let n = model.n_gyros;
        let dt = model.dt_s;
        let taus = &model.flicker.corr_times_s;
        let gm_phi: Vec<f64> = taus.iter().map(|t| (-dt / t).exp()).collect();
        let mut s = Self {
            n,
            white_std: model
                .gyros
                .iter()
                .map(|g| g.arw_rad_per_sqrt_s / dt.sqrt())
                .collect(),
            rrw_std: model
                .gyros
                .iter()
                .map(|g| g.rrw_rad_s_per_sqrt_s * dt.sqrt())
                .collect(),
            gm_sigma: model
                .gyros
                .iter()
                .map(|g| g.bias_instability_rad_s * model.flicker.var_per_b2.sqrt())
                .collect(),
            gm_drive: gm_phi.iter().map(|p| (1.0 - p * p).sqrt()).collect(),
            gm_phi,
            l_white: model.l_white.clone(),
            l_drift: model.l_drift.clone(),
            turn_on,
            gm: vec![0.0; n * taus.len() * 3],
            rrw: vec![[0.0; 3]; n],
            white_stream: Stream::new(seed, stream_id::WHITE),
            flicker_stream: Stream::new(seed, stream_id::FLICKER),
            rrw_stream: Stream::new(seed, stream_id::RRW),
            w: vec![0.0; n],
            c: vec![0.0; n],
        };
        // Stationary start of every Gauss-Markov process.
        let n_gm = s.gm_phi.len();
        for j in 0..n_gm {
            for a in 0..3 {
                correlated(&mut s.flicker_stream, &s.l_drift, &mut s.w, &mut s.c);
                for i in 0..n {
                    s.gm[(i * n_gm + j) * 3 + a] = s.gm_sigma[i] * s.c[i];
                }
            }
        }
        s
    }

    /// Current total bias of gyro `i`, sensor axes, rad/s.
    pub fn bias(&self, i: usize) -> Vec3 {
        let n_gm = self.gm_phi.len();
        let mut b = self.turn_on[i];
        for (a, ba) in b.iter_mut().enumerate() {
            *ba += self.rrw[i][a];
            for j in 0..n_gm {
                *ba += self.gm[(i * n_gm + j) * 3 + a];
            }
        }
        b
    }

    /// One white-noise draw for every gyro, rad/s, into `out[..n]`.
    #[allow(clippy::needless_range_loop)] // out[i][a]: gyro i, axis a
    pub fn white(&mut self, out: &mut [Vec3]) {
        for a in 0..3 {
            correlated(
                &mut self.white_stream,
                &self.l_white,
                &mut self.w,
                &mut self.c,
            );
            for i in 0..self.n {
                out[i][a] = self.white_std[i] * self.c[i];
            }
        }
    }

    /// Advances every drift process by one sample period.
    pub fn step_drift(&mut self) {
        let n_gm = self.gm_phi.len();
        for j in 0..n_gm {
            for a in 0..3 {
                correlated(
                    &mut self.flicker_stream,
                    &self.l_drift,
                    &mut self.w,
                    &mut self.c,
                );
                for i in 0..self.n {
                    let x = &mut self.gm[(i * n_gm + j) * 3 + a];
                    *x = self.gm_phi[j] * *x + self.gm_drive[j] * self.gm_sigma[i] * self.c[i];
                }
            }
        }
        for a in 0..3 {
            correlated(
                &mut self.rrw_stream,
                &self.l_drift,
                &mut self.w,
                &mut self.c,
            );
            for i in 0..self.n {
                self.rrw[i][a] += self.rrw_std[i] * self.c[i];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::units::BIAS_INSTABILITY_FLOOR;

    #[test]
    fn gm_avar_series_and_closed_form_agree_at_the_switch() {
        let (a, b) = (gm_avar(1.0, 1.0, 0.049_999), gm_avar(1.0, 1.0, 0.050_001));
        assert!((a - b).abs() / a < 1e-4);
        // Long tau: AVAR -> 2 s2 T / tau (the white-noise limit of a GM process).
        let v = gm_avar(2.0, 1.0, 1e4);
        assert!((v - 2.0 * 2.0 * 1.0 / 1e4).abs() / v < 1e-3);
        // Short tau: AVAR -> 2 s2 tau / (3 T), the random-walk limit K^2 tau / 3 with the
        // GM driver intensity K^2 = 2 s2 / T.
        let v = gm_avar(1.0, 1e4, 1.0);
        assert!((v - 2.0 / (3.0 * 1e4)).abs() / v < 1e-3);
    }

    #[test]
    fn flicker_bank_adev_is_flat_at_0_664_b_over_the_documented_range() {
        for (lo, hi) in [(1.0, 1000.0), (0.1, 10.0), (0.05, 20.0)] {
            let bank = FlickerBank::new(lo, hi, true);
            let b = 3.0;
            for k in 0..=30 {
                let tau = lo * (hi / lo).powf(k as f64 / 30.0);
                let r = bank.model_adev(b, tau) / (BIAS_INSTABILITY_FLOOR * b);
                assert!(
                    (r - 1.0).abs() < 0.05,
                    "range {lo}..{hi}: tau {tau} ratio {r}"
                );
            }
        }
    }
}
