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
//!
//! # The noise at the filter's time scale
//!
//! `r_d` is what one second of readings shows. The attitude error depends on the
//! accelerometer's error at the filter's own averaging time `T_f` (seconds to a minute on a
//! moving platform), which on a vehicle (turns), a multirotor (thrust and drag) or a walking
//! person (gait) is not what one second shows. [`Scales`] measures it, again without the
//! attitude estimate: transported means `ybar_T` at `T` = 1, 2, 4, 8, 16, 32 s and
//! `ybar_L` at `L` = 128 s, and the fading average (time constant 4 L) of the squared
//! difference `D_T = |P (ybar_T - ybar_L)|^2 / 2` per axis across the vertical (`P`
//! projects out the long mean's direction: only that part tilts the estimate). For a white
//! reading of per-axis variance `v_a`, a white rotation error of density `S` (rad^2/s) in
//! the transport and a residual bias `b` (rad/s), with the exact weights of the means
//! (`W(m)`: the weight of the readings older than rotation increment m),
//!
//! ```text
//! E D_T = v_a (w_TT + w_LL - 2 w_TL) + g^2 S dt sum_m (W_T(m) - W_L(m))^2
//!       + g^2 b^2 dt^2 (sum_m (W_T(m) - W_L(m)))^2
//! ```
//!
//! (`w_TL`: the sum of the products of the two means' weights; in steady state the first
//! coefficient is `dt (L - T)^2 / (2 T L (T + L))`.) Once per second of board time the
//! three are fitted non-negative by least squares relative to each `D_T`; then each
//! scale's white-equivalent is what its `D_T` leaves after the gyro and bias terms over
//! the white coefficient, `v(T)`. A white reading gives `v(T) = v_a` at every scale
//! (tested). The gyro and bias terms are nuisances: they keep the gyro's drift over the
//! long window (a residual bias of 50 deg/h turns the means by a degree in 128 s) from
//! being read as accelerometer noise (tested), and the filter's gyro model stays as
//! configured. The limit: against the gyro's transport, a slow accelerometer error and a
//! gyro drift look alike (both make the difference grow with `T`), so the fit takes part of
//! a correlated error for drift. An error correlated over 2 s, whose low-frequency
//! white-equivalent is `2 sigma^2 tau / dt`, reads 0.3-0.55 of it at 1-16 s (tested): the
//! reported covariance is then still too small, by less than before. This is the reasoning of the Allan variance (IEEE Std 952-1997, annex C:
//! each noise term by how its cluster variance scales with the averaging time), applied
//! to the accelerometer against the gyro's transport.
//!
//! `v(T_f)` enters only the covariance the filter reports (`update.rs`, "The reported
//! covariance"), not its gains, and only where the data resolve it from the update's own
//! `r_d` (the rule of the online identification's "measured": a term is resolved when it
//! is what the data show and lies outside two of its own standard errors):
//!
//! - the readings' one-second spread is at least twice the sensor's own noise,
//!   `s2 >= 2 sigma_0^2`: the platform adds at least as much as the sensor. At the floor
//!   the differences are mostly the gyro's drift (on the simulated consumer board the gyro
//!   term is 50 to 1000 times the white one), and what is left after subtracting it is
//!   not resolved;
//! - `|ln(v(T_f) / r_d)| > 2 / sqrt(n)`, `n = min(t, 4 L) / T_f`: a variance from `n`
//!   independent windows on each of two axes has a relative standard error of about
//!   `1 / sqrt(n)` (chi-square with `2 n` degrees of freedom).
//!
//! Otherwise the reported covariance is the filter's own, and a model that is right stays
//! as it is (the model-matched NEES tests still hold).
//!
//! Since the first condition is the only way in, the statistics run only while it can hold:
//! once the spread has stayed under `2 sigma_0^2` for a whole long window
//! ([`SCALES_QUIET_S`] = `L`) they are reset and neither transported nor fed until the
//! spread is back above it, when they start again as at power-up (4 s before a fit). A
//! quiet board pays for them in its first two minutes only (the hour's replay of the demo
//! board: about 5 % of the time, README), and a platform that starts to vibrate is
//! described by its vibration alone, not diluted by the quiet spell before it.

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
    /// The rotation is given as `back = C(Exp(phi))`.
    pub fn transport_by(&mut self, back: &math::Mat3) {
        if self.n == 0 {
            return;
        }
        self.mean = math::mat_t_vec(back, &self.mean);
        if let Some(d) = self.last_d {
            self.last_d = Some(math::mat_t_vec(back, &d));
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

/// Averaging times of [`Scales`]' short means, s.
pub(super) const SCALES_S: [f64; 6] = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0];
/// Averaging time of [`Scales`]' long (reference) mean, s.
pub(super) const LONG_SCALE_S: f64 = 128.0;
/// Time constant of the fading sums of [`Scales`], s: four long windows.
const SCALES_FADE_S: f64 = 4.0 * LONG_SCALE_S;
/// Board time with the one-second spread under twice the sensor's noise after which
/// [`Scales`] stop (module doc), s: one long window.
pub(super) const SCALES_QUIET_S: f64 = LONG_SCALE_S;
/// Board time between two fits of [`Scales`], s.
const REFIT_S: f64 = 1.0;
const NS: usize = SCALES_S.len();
/// `1 / T` of the short means, then of the long one, 1/s.
const INV_SCALES: [f64; NS + 1] = {
    let mut inv = [1.0 / LONG_SCALE_S; NS + 1];
    let mut j = 0;
    while j < NS {
        inv[j] = 1.0 / SCALES_S[j];
        j += 1;
    }
    inv
};

/// The accelerometer's white-equivalent noise across the vertical at several averaging
/// times, from the consistency of gyro-transported means (module doc, "The noise at the
/// filter's time scale"). Fixed size; no allocation.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Scales {
    /// The short means, then the long one, in the current body axes.
    means: [Vec3; NS + 1],
    /// Readings averaged in.
    n: u64,
    /// Per mean (the short ones, then the long one): its sum of squared weights `w`, and
    /// over the rotation increments m since the first reading `sum_m W(m)^2` and
    /// `sum_m W(m)` (`W(m)`: the weight of the readings older than increment m).
    w2: [f64; NS + 1],
    x2: [f64; NS + 1],
    y1: [f64; NS + 1],
    /// Per short scale, the same products with the long mean's weights.
    w2_cross: [f64; NS],
    x2_cross: [f64; NS],
    /// Fading averages per short scale: the per-axis `|ybar_T - ybar_L|^2` across the
    /// vertical, and its coefficients for a white reading, a white gyro and a bias.
    sum_d2: [f64; NS],
    coef: [[f64; 3]; NS],
    /// The last fit's white-equivalent per scale (not positive: none yet), and the board
    /// time since the fit.
    white: [f64; NS],
    since_fit_s: f64,
    /// Board time averaged, s.
    t_s: f64,
}

impl Scales {
    /// Carries every mean into the body axes after a rotation with `back = C(Exp(phi))`.
    pub fn transport_by(&mut self, back: &math::Mat3) {
        if self.n == 0 {
            return;
        }
        for m in self.means.iter_mut() {
            *m = math::mat_t_vec(back, m);
        }
    }

    /// Averages in accelerometer reading `y` (m/s^2), `dt` (s) after the previous one.
    // The weights are indexed as the module doc writes them (mean j, long mean NS).
    #[allow(clippy::needless_range_loop)]
    pub fn add(&mut self, y: &Vec3, dt: f64) {
        if !(dt > 0.0 && dt.is_finite() && math::is_finite(y)) {
            return;
        }
        let k = self.n + 1;
        let first = 1.0 / k as f64;
        let a: [f64; NS + 1] = std::array::from_fn(|j| first.max((dt * INV_SCALES[j]).min(1.0)));
        for j in 0..=NS {
            let b = 1.0 - a[j];
            let d = math::sub(y, &self.means[j]);
            self.means[j] = math::add(&self.means[j], &math::scale(&d, a[j]));
            self.w2[j] = b * b * self.w2[j] + a[j] * a[j];
            if self.n > 0 {
                self.x2[j] = b * b * (self.x2[j] + 1.0);
                self.y1[j] = b * (self.y1[j] + 1.0);
            }
        }
        let bl = 1.0 - a[NS];
        for j in 0..NS {
            let b = 1.0 - a[j];
            self.w2_cross[j] = b * bl * self.w2_cross[j] + a[j] * a[NS];
            if self.n > 0 {
                self.x2_cross[j] = b * bl * (self.x2_cross[j] + 1.0);
            }
        }
        self.n = k;
        let long = self.means[NS];
        let g2 = math::dot(&long, &long);
        if g2 <= 0.0 || !g2.is_finite() {
            return;
        }
        let up = math::scale(&long, 1.0 / g2.sqrt());
        let fade = first.max((dt * (1.0 / SCALES_FADE_S)).min(1.0));
        for j in 0..NS {
            // Only the part across the vertical tilts the estimate.
            let d = math::sub(&self.means[j], &long);
            let d = math::sub(&d, &math::scale(&up, math::dot(&d, &up)));
            let c = [
                self.w2[j] + self.w2[NS] - 2.0 * self.w2_cross[j],
                g2 * dt * (self.x2[j] + self.x2[NS] - 2.0 * self.x2_cross[j]),
                g2 * dt * dt * (self.y1[j] - self.y1[NS]).powi(2),
            ];
            self.sum_d2[j] += fade * (math::dot(&d, &d) / 2.0 - self.sum_d2[j]);
            for (s, c) in self.coef[j].iter_mut().zip(c) {
                *s += fade * (c - *s);
            }
        }
        self.since_fit_s += dt;
        self.t_s += dt;
        if self.since_fit_s >= REFIT_S {
            self.refit();
        }
    }

    /// Whether short scale `j` has a difference yet (its reading count passed its
    /// averaging time).
    fn has_difference(&self, j: usize) -> bool {
        self.sum_d2[j] > 0.0 && self.coef[j][0] > 1e-12
    }

    /// The fit of the module doc: non-negative `(v_a, S, b^2)` by relative least squares
    /// over the scales with a difference (the best of the column subsets whose solution
    /// is non-negative); then each scale's white-equivalent, what its difference leaves
    /// after the gyro and bias terms over a white reading's coefficient.
    fn refit(&mut self) {
        self.since_fit_s = 0.0;
        let rows = (0..NS).filter(|&j| self.has_difference(j)).count();
        if rows < 3 {
            self.white = [f64::NAN; NS];
            return;
        }
        // Normal equations of the rows scaled by 1 / sum_d2 against a target of ones.
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = nalgebra::Vector3::<f64>::zeros();
        for j in (0..NS).filter(|&j| self.has_difference(j)) {
            let r = nalgebra::Vector3::from(self.coef[j]) / self.sum_d2[j];
            ata += r * r.transpose();
            atb += r;
        }
        let mut best: Option<(nalgebra::Vector3<f64>, f64)> = None;
        for mask in 1u8..8 {
            let on = |c: usize| mask & (1 << c) != 0;
            let mut m = ata;
            let mut rhs = atb;
            for c in (0..3).filter(|&c| !on(c)) {
                m.row_mut(c).fill(0.0);
                m.column_mut(c).fill(0.0);
                m[(c, c)] = 1.0;
                rhs[c] = 0.0;
            }
            let Some(x) = m.lu().solve(&rhs) else {
                continue;
            };
            if x.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                continue;
            }
            // |A x - 1|^2 = x' A'A x - 2 x' A'1 + rows.
            let res = x.dot(&(ata * x)) - 2.0 * x.dot(&atb) + rows as f64;
            if best.is_none_or(|(_, r)| res < r) {
                best = Some((x, res));
            }
        }
        let Some((x, _)) = best else {
            self.white = [f64::NAN; NS];
            return;
        };
        for j in 0..NS {
            let c = &self.coef[j];
            self.white[j] = if self.has_difference(j) {
                ((self.sum_d2[j] - c[1] * x[1] - c[2] * x[2]) / c[0]).max(0.0)
            } else {
                f64::NAN
            };
        }
    }

    /// The accelerometer's white-equivalent per-axis variance (m^2/s^4) across the
    /// vertical at averaging time `t` (s), from the last fit: log-log interpolated between
    /// the scales with a difference, held beyond them. `None` before the first fit or
    /// when every scale is zero.
    pub fn accel_var_at(&self, t: f64) -> Option<f64> {
        let mut prev: Option<(f64, f64)> = None;
        let x = t.max(f64::MIN_POSITIVE).ln();
        for j in (0..NS).filter(|&j| self.white[j] > 0.0) {
            let p = (SCALES_S[j].ln(), self.white[j].ln());
            match prev {
                None if x <= p.0 => return Some(p.1.exp()),
                Some(a) if x <= p.0 => {
                    return Some((a.1 + (p.1 - a.1) * (x - a.0) / (p.0 - a.0)).exp());
                }
                _ => prev = Some(p),
            }
        }
        prev.map(|p| p.1.exp())
    }

    /// The number of independent windows of `t` (s) behind [`accel_var_at`](Self::accel_var_at):
    /// the board time averaged (at most the fading window) over `t`.
    pub fn windows_at(&self, t: f64) -> f64 {
        self.t_s.min(SCALES_FADE_S) / t.max(SCALES_S[0])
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
    fn the_scales_stop_after_a_quiet_long_window_and_start_again_with_vibration() {
        use super::super::{AttitudeFilter, AttitudeSettings, InitialAttitude};
        let mut s = AttitudeSettings::DEFAULT;
        s.initial_attitude = InitialAttitude::Quaternion {
            q: math::IDENTITY_Q,
        };
        let mut f = AttitudeFilter::new(s).unwrap();
        let g = f.d.gravity;
        let mut rng = Stream::new(3, 1);
        let dt = 0.005;
        let mut run = |f: &mut AttitudeFilter, seconds: f64, sigma: f64| {
            for _ in 0..(seconds / dt).round() as usize {
                f.predict(dt, [0.0; 3]);
                let y = [
                    sigma * rng.normal(),
                    sigma * rng.normal(),
                    g + sigma * rng.normal(),
                ];
                f.update_accel(y);
            }
        };
        // The sensor's own noise (0.02 m/s^2): quiet.
        run(&mut f, LONG_SCALE_S - 2.0, 0.02);
        assert!(f.scales_running() && f.accel_scales.n > 0);
        run(&mut f, 4.0, 0.02);
        assert!(!f.scales_running());
        assert_eq!(f.accel_scales.n, 0);
        // Vibration, 10x the sensor's noise: back within the one-second spread's time
        // constant, fed from a fresh start.
        run(&mut f, 3.0, 0.2);
        assert!(f.scales_running());
        assert!(
            f.accel_scales.n > 0 && f.accel_scales.n < 600,
            "{}",
            f.accel_scales.n
        );
    }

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
            t.transport_by(&math::to_dcm(&math::qexp(&phi)));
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

    /// Gravity seen by a body spinning at 20 deg/s about x plus a per-axis error from
    /// `err`, `secs` seconds at 100 Hz; `gyro_err(rng)`: a rotation error added to the
    /// transport (rad per step).
    fn scales_after(
        secs: f64,
        mut err: impl FnMut(&mut Stream) -> Vec3,
        gyro_step_std: f64,
    ) -> Scales {
        let mut sc = Scales::default();
        let mut rng = Stream::new(11, 4);
        let dt = 0.01;
        let w = [20f64.to_radians(), 0.0, 0.0];
        let mut q = math::IDENTITY_Q;
        for _ in 0..(secs / dt) as usize {
            let phi = math::scale(&w, dt);
            q = math::qmul(&q, &math::qexp(&phi));
            let noise = [0, 1, 2].map(|_| gyro_step_std * rng.normal());
            sc.transport_by(&math::to_dcm(&math::qexp(&math::add(&phi, &noise))));
            let g = math::mat_t_vec(&math::to_dcm(&q), &[0.0, 0.0, 9.8]);
            let e = err(&mut rng);
            sc.add(&math::add(&g, &e), dt);
        }
        sc
    }

    #[test]
    fn white_readings_give_their_variance_at_every_scale() {
        let sigma = 0.3;
        let sc = scales_after(600.0, |r| [0, 1, 2].map(|_| sigma * r.normal()), 0.0);
        for t in SCALES_S {
            let v = sc.accel_var_at(t).unwrap();
            assert!((v / (sigma * sigma) - 1.0).abs() < 0.2, "T {t}: {v}");
        }
    }

    #[test]
    fn a_correlated_error_is_seen_above_its_per_reading_variance_but_only_in_part() {
        // AR(1) with a 2 s correlation time, 1 m/s^2 per reading: its white-equivalent
        // sigma^2 (1 + rho) / (1 - rho) ~ 2 sigma^2 tau / dt = 400. The differences show it
        // (sum_d2 over the white coefficient rises to 0.8 of it at 32 s), but the fit takes
        // the part that grows with T for gyro drift: v(T) is 0.3-0.55 of it at 1-16 s and
        // falls at 32 s (the limit stated in the module doc). Asserted as it is, so that a
        // change of the fit shows here.
        let (dt, tau) = (0.01f64, 2.0);
        let rho = (-dt / tau).exp();
        let s = (1.0 - rho * rho).sqrt();
        let mut e = [0.0; 3];
        let sc = scales_after(
            1200.0,
            |r| {
                for v in e.iter_mut() {
                    *v = rho * *v + s * r.normal();
                }
                e
            },
            0.0,
        );
        let long_run = (1.0 + rho) / (1.0 - rho);
        let raw = sc.sum_d2[5] / sc.coef[5][0];
        assert!((raw / long_run - 0.84).abs() < 0.1, "raw v(32 s) {raw}");
        for t in [1.0, 4.0, 16.0] {
            let v = sc.accel_var_at(t).unwrap() / long_run;
            assert!((0.25..0.6).contains(&v), "v({t} s) / long-run {v}");
        }
        let v1 = sc.accel_var_at(1.0).unwrap();
        assert!(
            v1 > 100.0,
            "v(1 s) {v1}: far above the per-reading variance of 1"
        );
    }

    #[test]
    fn a_gyro_error_in_the_transport_is_not_taken_for_the_accelerometer() {
        // A white rotation error of 1e-9 rad^2/s (ARW 0.11 deg/sqrt(h)) in the transport
        // makes |ybar_32 - ybar_128| about four times what the white readings give; the
        // fit's gyro term takes it, and v(32 s) stays the readings' variance.
        let sigma = 0.1;
        let gyro = (1e-9f64 * 0.01).sqrt();
        let sc = scales_after(1200.0, |r| [0, 1, 2].map(|_| sigma * r.normal()), gyro);
        let v = sc.accel_var_at(32.0).unwrap();
        assert!((v / (sigma * sigma) - 1.0).abs() < 0.35, "v(32 s) {v}");
        let raw = sc.sum_d2[5] / sc.coef[5][0];
        assert!(
            raw > 2.0 * sigma * sigma,
            "the gyro error was too small to test: {raw}"
        );
    }
}
