//! Online statistics of a body-frame reading of a navigation-fixed vector (the
//! accelerometer's `+g`, the magnetometer's field), carried along with the body's rotation:
//! the vibration level that weights the accelerometer update, and the longer averages that
//! initialise the filter without assuming rest.
//!
//! # The transported mean
//!
//! A vector fixed in the navigation frame reads `y_k = C_k' r + e_k` in the body frame. With
//! the corrected rate `u` over `dt` (`phi = u dt`, the same rotation the prediction applies,
//! `C_k = C_{k-1} Exp(phi)`), last sample's estimate is carried into the new body axes before
//! the new reading is averaged in:
//!
//! ```text
//! ybar <- Exp(-phi) ybar                         (transport: C(Exp(phi))' ybar)
//! d_k   = y_k - ybar                             (deviation, before the reading is used)
//! ybar <- ybar + a_k d_k,   a_k = max(1/k, dt/tau)
//! w_k   = (1 - a_k)^2 w_{k-1} + a_k^2            (sum of squared weights: var(ybar) = w sigma^2)
//! ```
//!
//! So `ybar` is the plain mean of the first `tau/dt` readings, then an exponential average
//! with time constant `tau` (s), and a rotation of the body does not smear it: during a
//! manoeuvre it stays the (slowly varying) specific force in body axes. Its deviations hold
//! what the averaging removes: vibration, sensor noise and linear acceleration faster than
//! `tau`. None of this depends on the attitude estimate, so the noise estimate cannot feed
//! back on the filter's own errors (an innovation-based estimate would grow with the
//! attitude error it should correct).
//!
//! # Noise per sample and its correlation
//!
//! Per-axis variance about the mean (isotropic), with the mean's own variance removed
//! (`var(d) = sigma^2 (1 + w_{k-1})` for white `e`), and the lag-1 autocovariance:
//!
//! ```text
//! s2 <- s2 + b_k (min(|d_k|^2 / 3, c r_s (1 + w_{k-1})) / (1 + w_{k-1}) - s2)
//! c1 <- c1 + b_k ((d_k . Exp(-phi) d_{k-1}) / 3 / (1 + w_{k-1}) - c1),   b_k = max(1/(k-1), dt/tau)
//! rho = clamp(c1 / s2, 0, 1 - dt/tau)
//! ```
//!
//! (`c`: the winsorising factor, the chi-square(3) gate quantile of the accelerometer, so
//! that one burst cannot blow the estimate up; a real change of vibration level still
//! raises it by up to `c` per sample.) This is covariance matching (Mehra 1970; Mohamed &
//! Schwarz 1999, "Adaptive Kalman filtering for INS/GPS", J. Geodesy 73:193-203, their
//! residual-based estimate with a fading window, as in Sage & Husa 1969) on the residual
//! about the transported mean.
//!
//! A Kalman update treats its measurement noise as white. Vibration sampled at the board rate
//! nearly is; linear acceleration is not. Samples of a first-order autoregressive sequence
//! with lag-1 correlation `rho` carry the information of `(1 - rho)/(1 + rho)` as many
//! independent ones (the effective number of observations, Bayley & Hammersley 1946,
//! J. R. Stat. Soc. Suppl. 8:184-197), so the update uses the long-run variance
//!
//! ```text
//! r_d = max(sigma_0^2, s2 (1 + rho) / (1 - rho))
//! ```
//!
//! (`sigma_0`: the sensor's own white noise from its datasheet, a floor: the measured
//! spread already holds it), and the per-sample gates use `r_s = max(sigma_0^2, s2)`, the
//! spread one sample actually has. `rho` is capped at `1 - dt/tau`:
//! nothing longer than the averaging window is measured. The mean's variance, for the
//! initial attitude, is `w r_d` per axis.

use crate::estimation::math::{self, Vec3};

/// The transported mean and spread of one vector sensor (module doc).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Transported {
    /// `ybar`, in the current body axes.
    pub mean: Vec3,
    /// `w`: sum of the squared weights of `ybar`.
    pub w2: f64,
    /// Readings averaged in, `k`.
    pub n: u64,
    /// `s2`, per-axis variance of one reading about the mean.
    pub s2: f64,
    /// `c1`, per-axis lag-1 autocovariance.
    pub c1: f64,
    last_d: Option<Vec3>,
}

impl Transported {
    /// Carries the mean (and the last deviation) into the body axes after a rotation
    /// `phi = u dt` (rad).
    pub fn transport(&mut self, phi: &Vec3) {
        if self.n == 0 {
            return;
        }
        let back = math::to_dcm(&math::qexp(phi));
        self.mean = math::mat_t_vec(&back, &self.mean);
        if let Some(d) = self.last_d {
            self.last_d = Some(math::mat_t_vec(&back, &d));
        }
    }

    /// Averages in reading `y` taken `dt` (s) after the previous one, time constant
    /// `tau` (s), winsorising factor `c` on the per-axis variance `max(v0, s2)` (`v0`: the
    /// sensor's own noise variance).
    pub fn add(&mut self, y: &Vec3, dt: f64, tau: f64, c: f64, v0: f64) {
        let floor = if tau > 0.0 && dt > 0.0 {
            (dt / tau).min(1.0)
        } else {
            0.0
        };
        if self.n == 0 {
            *self = Self {
                mean: *y,
                w2: 1.0,
                n: 1,
                ..Self::default()
            };
            return;
        }
        let k = self.n + 1;
        let d = math::sub(y, &self.mean);
        let b = (1.0 / (k - 1) as f64).max(floor);
        let inflate = 1.0 + self.w2;
        let mut d2 = math::dot(&d, &d) / 3.0;
        let spread = v0.max(self.s2);
        if self.n >= 2 && spread > 0.0 {
            d2 = d2.min(c * spread * inflate);
        }
        self.s2 += b * (d2 / inflate - self.s2);
        if let Some(prev) = self.last_d {
            let lag = math::dot(&d, &prev) / 3.0 / inflate;
            let bound = c * spread;
            self.c1 += b * (lag.clamp(-bound, bound) - self.c1);
        }
        self.last_d = Some(d);
        let a = (1.0 / k as f64).max(floor);
        self.mean = math::add(&self.mean, &math::scale(&d, a));
        self.w2 = (1.0 - a) * (1.0 - a) * self.w2 + a * a;
        self.n = k;
    }

    /// `rho`, clamped to `[0, 1 - dt/tau]`.
    pub fn rho(&self, dt: f64, tau: f64) -> f64 {
        if self.s2 <= 0.0 || self.n < 3 {
            return 0.0;
        }
        let cap = if tau > 0.0 && dt > 0.0 {
            1.0 - (dt / tau).min(1.0)
        } else {
            0.0
        };
        (self.c1 / self.s2).clamp(0.0, cap.max(0.0))
    }

    /// `s2 (1 + rho) / (1 - rho)`: the long-run (white-equivalent) variance per axis.
    pub fn long_run_var(&self, dt: f64, tau: f64) -> f64 {
        let rho = self.rho(dt, tau);
        self.s2 * (1.0 + rho) / (1.0 - rho)
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Stream;

    #[test]
    fn white_noise_gives_its_variance_and_no_correlation() {
        let mut t = Transported::default();
        let mut rng = Stream::new(7, 1);
        let (dt, tau, sigma) = (0.01, 5.0, 2.0);
        for _ in 0..20_000 {
            let y = [
                sigma * rng.normal(),
                sigma * rng.normal(),
                9.8 + sigma * rng.normal(),
            ];
            t.add(&y, dt, tau, 16.0, 0.0);
        }
        // 500 samples in the window: relative std of s2 about sqrt(2/1500) = 3.7 %.
        assert!((t.s2 / (sigma * sigma) - 1.0).abs() < 0.15, "{}", t.s2);
        assert!(t.rho(dt, tau) < 0.1, "{}", t.rho(dt, tau));
        assert!((t.mean[2] - 9.8).abs() < 0.5);
    }

    #[test]
    fn a_rotation_does_not_show_as_spread_and_correlation_does() {
        // Gravity seen by a body spinning at 90 deg/s about x, exact readings plus an AR(1)
        // disturbance with rho = 0.9: the transported mean follows the rotation, s2 is the
        // disturbance's variance, rho its correlation.
        let mut t = Transported::default();
        let mut rng = Stream::new(3, 2);
        let (dt, tau) = (0.005, 10.0);
        let w = [90f64.to_radians(), 0.0, 0.0];
        let mut q = math::IDENTITY_Q;
        let mut e = [0.0; 3];
        let rho = 0.9f64;
        let s = (1.0 - rho * rho).sqrt();
        for _ in 0..40_000 {
            let phi = math::scale(&w, dt);
            q = math::qmul(&q, &math::qexp(&phi));
            t.transport(&phi);
            for v in e.iter_mut() {
                *v = rho * *v + s * rng.normal();
            }
            let g = math::mat_t_vec(&math::to_dcm(&q), &[0.0, 0.0, 9.8]);
            t.add(&math::add(&g, &e), dt, tau, 16.0, 0.0);
        }
        assert!((t.s2 - 1.0).abs() < 0.25, "s2 {}", t.s2);
        assert!(
            (t.rho(dt, tau) - rho).abs() < 0.05,
            "rho {}",
            t.rho(dt, tau)
        );
        let g = math::mat_t_vec(&math::to_dcm(&q), &[0.0, 0.0, 9.8]);
        assert!(
            math::norm(&math::sub(&t.mean, &g)) < 0.5,
            "{:?} {g:?}",
            t.mean
        );
    }
}
