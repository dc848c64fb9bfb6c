//! The centripetal acceleration of a turning platform, measured from the turns.
//!
//! In body axes the specific force of a platform moving with velocity `v` (body frame,
//! m/s) is
//!
//! ```text
//! f = C' r_a + dv/dt + omega x v  (+ the lever arm's omega x (omega x r) + alpha x r)
//! ```
//!
//! (`r_a = [0, 0, g]`, `C = C(q)`). On a ground vehicle `v` is the forward speed, steady
//! over seconds, and `omega x v` is every turn's centripetal acceleration: 2.1 m/s^2 at
//! 10 deg/s and 12 m/s, an apparent vertical tilted by 12 deg for as long as the turn
//! lasts. It passes the norm gates (`|f|` is `g` to 2 %) and, being slow, it is not in
//! the one-second spread the update is weighted with, so the update follows it. No sensor
//! here measures `v` (no GNSS, no odometer), but the turns do: the term is linear in `v`,
//! with the gyro's rate as the regressor (the centripetal compensation that filters with a
//! measured speed apply, e.g. the GPS-speed correction of Premerlani and Bizard,
//! "Direction Cosine Matrix IMU: Theory", 2009; here the velocity is estimated, not
//! given).
//!
//! # Regression
//!
//! In the navigation axes of the estimate, `C_hat = C(q_hat)`:
//!
//! ```text
//! z_k = C_hat y_k - r_a = A_k v + c + e_k,    A_k = C_hat [omega_k x]
//! ```
//!
//! `c` is an intercept fixed in the navigation axes: the estimate's own tilt error (it
//! turns the apparent vertical, `r_a x dtheta_n`) and the mean linear acceleration. The
//! intercept is what keeps the regression from reading the estimate's error as a velocity:
//! `v` is identified from how `z` varies with the rate, not from `z`'s mean, so a tilt
//! error slow against the window is not fitted, and the correction cannot feed back on
//! the error it leaves. The fit is exponentially weighted least squares with time
//! constant `T` (`accel_turn_time_constant_s`), weights `a_k = max(1/k, dt/T)` on the
//! running means of `A`, `z`, `A'A` and `A'z`:
//!
//! ```text
//! S_AA = E[A'A] - E[A]' E[A],   S_Az = E[A'z] - E[A]' E[z]
//! v_hat = (S_AA + eps I)^-1 S_Az
//! ```
//!
//! `E[A'A] = E[|omega|^2 I - omega omega']` does not depend on the attitude. The
//! accelerometer update then takes `y - omega x v_hat` (in every gate, the spread's
//! statistics and the update), component by component where resolved.
//!
//! # When a component is resolved
//!
//! The error of the fit is `S^-1` times the window's mean of the score `g_k = A~_k' e_k`
//! (`A~`, `z~`: centred on the running means; `S = S_AA + eps I`). The score is neither
//! isotropic nor white: on a car the forward axis carries the speed changes (1 m/s^2),
//! the lateral one a tenth of that in variance, and the accelerations and the rates are
//! correlated over seconds. So its covariance is measured, not modelled: over blocks of
//! [`BLOCK_S`] of board time the score of the residual at `v`, `A~' (z~ - A~ v)`, has the
//! block mean `P - Q v` (`P`, `Q`: the block means of `A~' z~` and `A~' A~`); the outer
//! products of `P` and the columns of `Q` are averaged over the blocks with the window's
//! weights, so that `M = E[(P - Q v)(P - Q v)']` is formed at the solution itself, and
//!
//! ```text
//! Sigma_v = S^-1 M S^-1 / n_b,   n_b = min(blocks closed, floor(2 T / B)),
//! eps = (tr M / tr S_AA) / (n_b V^2)
//! ```
//!
//! the heteroscedasticity- and autocorrelation-robust ("sandwich") covariance of least
//! squares with the blocks as clusters (White, "A heteroskedasticity-consistent covariance
//! matrix estimator", Econometrica 48, 1980; Cameron and Miller, "A practitioner's guide to
//! cluster-robust inference", J. Human Resources 50, 2015). An exponential window holds
//! about `2 T`, so `n_b` blocks. `eps` is a ridge, the prior `v ~ N(0, V^2 I)` with `V` =
//! [`PRIOR_SPEED_M_S`], which keeps the axis the rate does not excite (the one along a
//! steady rotation) at zero. The body-axis component `v_i` is kept when `v_i^2 /
//! [Sigma_v]_ii > t_nu(0.9995)^2`, outside its two-sided 99.9 % interval about zero (the
//! rule of the online identification's "measured"; Student's t with `nu = n_b - 1`, as
//! Cameron and Miller advise for few clusters, exact for the few blocks of the first
//! seconds, so a velocity is used as soon as it stands out of them: from the second
//! block, where `nu = 1` asks for 637 standard errors), and set to zero otherwise. The
//! body axes, not the principal directions of `S_AA`: on a platform turning about one
//! axis the other two have equal eigenvalues, and their eigenvectors would mix a real
//! forward speed into a spurious sideways one. A platform
//! whose turns carry no steady velocity (a hand) is not corrected by a fit to noise, and on a car the poorly excited components (sideways, vertical) do not
//! ride along with the forward speed.
//!
//! A reading enters the fit when it passes the per-reading norm gate either as read or
//! corrected (a pothole or a knock is not a turn; a stale `v_hat` cannot lock out the
//! readings that would correct it). `set_attitude` and a tilt recovery restart the fit
//! (its sums are in the old navigation axes). Fixed size; no allocation; a few 3 x 3
//! products per reading, thirteen per 2 s block, and the solve ten times a second of
//! board time ([`SOLVE_EVERY_S`]).
//!
//! # Limits
//!
//! The velocity must be steady over `T` in the body axes: a car's forward speed is,
//! between its speed changes; the sideslip and the speed changes (`dv/dt`, the
//! longitudinal acceleration) are left in the residual, where the update's adaptive noise
//! sees them as before. A platform that translates without turning (a hovering rotor
//! drifting sideways) gives no regressor, so nothing is corrected. The lever arm's terms
//! are quadratic in the rate and are not modelled.

use crate::estimation::allan::student_t_quantile;
use crate::estimation::math::{self, Mat3, Vec3};
use nalgebra::{Matrix3, Vector3};

/// Prior std of each body-axis velocity component, m/s (the ridge of the fit): a road
/// vehicle or a small aircraft, 50 m/s = 180 km/h.
pub(super) const PRIOR_SPEED_M_S: f64 = 50.0;
/// The score's block length `B`, s (module doc): long enough that the blocks of the
/// vehicle's kind of accelerations (0.02-0.5 Hz) hold the test's level. Measured by
/// `correlated_anisotropic_accelerations_are_not_taken_for_a_velocity` at zero speed:
/// 1 s blocks resolved a velocity in 3.3 % of the solves, 2 s under 1 % (0.3 % nominal);
/// 4 s, in an earlier form of the test (seven blocks before the first), held 0 % but
/// kept the vehicle uncorrected for its first 28 s.
const BLOCK_S: f64 = 2.0;
/// A component of the velocity is used once it is outside this two-sided probability's
/// interval about zero.
const RESOLVED_P: f64 = 0.999;
/// Fewest blocks (`n_b`) before any component is tested: `nu = 1`, where the 99.9 %
/// interval is +-637 standard errors (Student's t is exact here: `student_t_quantile`
/// inverts the distribution itself for small integer `nu`).
const MIN_BLOCKS: f64 = 2.0;
/// The shortest window that reaches [`MIN_BLOCKS`], s (`2 T = 2 B`).
pub(super) const MIN_WINDOW_S: f64 = 0.5 * MIN_BLOCKS * BLOCK_S;
/// Board time between two solutions of the fit, s: the window is tens of seconds, so the
/// velocity is refreshed ten times a second rather than at every reading.
const SOLVE_EVERY_S: f64 = 0.1;

/// The running sums of the regression (module doc) and its last solution.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Turns {
    n: u64,
    m_a: Matrix3<f64>,
    m_z: Vector3<f64>,
    m_aa: Matrix3<f64>,
    m_az: Vector3<f64>,
    since_solve_s: f64,
    /// The current block's integrals of `A~' z~` and `A~' A~`, and its length, s.
    p_block: Vector3<f64>,
    q_block: Matrix3<f64>,
    block_s: f64,
    /// Blocks closed, and over them (the window's weights) the means of `P P'`, of
    /// `P Q_j'` and of `Q_j Q_l'` (`P`, `Q`: a block's means; `Q_j` the column j), from
    /// which `M(v) = E[(P - Q v)(P - Q v)']` is formed at the solution itself.
    blocks: u64,
    m_pp: Matrix3<f64>,
    m_pq: [Matrix3<f64>; 3],
    m_qq: [[Matrix3<f64>; 3]; 3],
    /// The fitted velocity, m/s, body axes, when resolved.
    v_hat: Option<Vec3>,
}

impl Turns {
    /// Fits in one reading `y` (m/s^2, body) taken `dt` (s) after the last one, with the
    /// corrected rate `omega` (rad/s, body), the estimate's `c = C(q_hat)` and gravity `g`
    /// (m/s^2); `tau`: the window `T`, s.
    pub fn add(&mut self, y: &Vec3, omega: &Vec3, c: &Mat3, g: f64, dt: f64, tau: f64) {
        if !(dt > 0.0 && dt.is_finite() && math::is_finite(y) && math::is_finite(omega)) {
            return;
        }
        let c = math::na_mat(c);
        let w = math::na_vec(omega).cross_matrix();
        let a_k = c * w;
        let z = c * math::na_vec(y) - Vector3::new(0.0, 0.0, g);
        let k = self.n + 1;
        let a = (1.0 / k as f64).max((dt / tau).min(1.0));
        self.m_a += (a_k - self.m_a) * a;
        self.m_z += (z - self.m_z) * a;
        self.m_aa += (w.tr_mul(&w) - self.m_aa) * a;
        self.m_az += (a_k.tr_mul(&z) - self.m_az) * a;
        let a_c = a_k - self.m_a;
        self.p_block += a_c.tr_mul(&(z - self.m_z)) * dt;
        self.q_block += a_c.tr_mul(&a_c) * dt;
        self.block_s += dt;
        if self.block_s >= BLOCK_S {
            let (p, q) = (self.p_block / self.block_s, self.q_block / self.block_s);
            self.blocks += 1;
            let b = (1.0 / self.blocks as f64).max((BLOCK_S / tau).min(1.0));
            self.m_pp += (p * p.transpose() - self.m_pp) * b;
            for j in 0..3 {
                let qj = q.column(j);
                self.m_pq[j] += (p * qj.transpose() - self.m_pq[j]) * b;
                for l in 0..3 {
                    self.m_qq[j][l] += (qj * q.column(l).transpose() - self.m_qq[j][l]) * b;
                }
            }
            self.p_block = Vector3::zeros();
            self.q_block = Matrix3::zeros();
            self.block_s = 0.0;
        }
        self.n = k;
        self.since_solve_s += dt;
        if self.since_solve_s >= SOLVE_EVERY_S {
            self.since_solve_s = 0.0;
            self.v_hat = self.solve(tau);
        }
    }

    /// The fit (module doc); `Some` only where resolved.
    fn solve(&self, tau: f64) -> Option<Vec3> {
        let s_aa = self.m_aa - self.m_a.tr_mul(&self.m_a);
        let s_az = self.m_az - self.m_a.tr_mul(&self.m_z);
        let scale = s_aa.trace();
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        let n_b = (2.0 * tau / BLOCK_S).floor().min(self.blocks as f64);
        if n_b < MIN_BLOCKS {
            return None;
        }
        // The least-squares solution first (the ridge's prior alone), then M at it, then
        // the ridge from M.
        let v0 = (s_aa + Matrix3::identity() * 1e-12 * scale).try_inverse()? * s_az;
        let m = self.score_cov(&v0);
        let eps = m.trace() / scale / (n_b * PRIOR_SPEED_M_S * PRIOR_SPEED_M_S) + 1e-12 * scale;
        let inv = (s_aa + Matrix3::identity() * eps).try_inverse()?;
        let v = inv * s_az;
        if !v.iter().all(|x| x.is_finite()) {
            return None;
        }
        let m = self.score_cov(&v);
        let t = student_t_quantile(0.5 + 0.5 * RESOLVED_P, n_b - 1.0);
        let threshold = t * t;
        let cov = inv * m * inv / n_b;
        let mut kept = [0.0; 3];
        let mut any = false;
        for i in 0..3 {
            // A noise-free fit has cov 0 and m2 infinite: resolved.
            let m2 = v[i] * v[i] / cov[(i, i)];
            if m2 > threshold {
                kept[i] = v[i];
                any = true;
            }
        }
        any.then_some(kept)
    }

    /// `M(v) = E[(P - Q v)(P - Q v)']` over the closed blocks (the score's covariance at
    /// `v`, module doc).
    fn score_cov(&self, v: &Vector3<f64>) -> Matrix3<f64> {
        let mut m = self.m_pp;
        for j in 0..3 {
            let cross = self.m_pq[j] * v[j];
            m -= cross + cross.transpose();
            for l in 0..3 {
                m += self.m_qq[j][l] * (v[j] * v[l]);
            }
        }
        m
    }

    /// The centripetal acceleration `omega x v_hat` to take off a reading, m/s^2 (body),
    /// when the velocity is resolved.
    pub fn centripetal(&self, omega: &Vec3) -> Option<Vec3> {
        self.v_hat.map(|v| math::cross(omega, &v))
    }

    /// The fitted velocity, m/s, body axes, when resolved.
    pub fn velocity(&self) -> Option<Vec3> {
        self.v_hat
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Stream;

    /// A platform turning about its body z with a varying rate, level, moving forward at
    /// `speed`; the readings are `C' r_a + omega x v` plus white noise of std `sigma` and
    /// a constant tilt error of the estimate (`tilt_rad` about nav x).
    fn run(speed: f64, sigma: f64, tilt_rad: f64, seconds: f64) -> Turns {
        let (dt, g) = (0.01, 9.81);
        let mut t = Turns::default();
        let mut rng = Stream::new(7, 3);
        let mut yaw = 0.0_f64;
        let v = [speed, 0.0, 0.0];
        let steps = (seconds / dt) as usize;
        for k in 0..steps {
            let s = k as f64 * dt;
            let omega = [0.0, 0.0, 0.2 * (0.3 * s).sin() + 0.1 * (1.1 * s).sin()];
            yaw += omega[2] * dt;
            let q = math::from_euler_zyx(0.0, 0.0, yaw);
            let c_true = math::to_dcm(&q);
            let mut y = math::mat_t_vec(&c_true, &[0.0, 0.0, g]);
            y = math::add(&y, &math::cross(&omega, &v));
            for a in y.iter_mut() {
                *a += sigma * rng.normal();
            }
            let q_hat = math::qmul(&math::qexp(&[tilt_rad, 0.0, 0.0]), &q);
            t.add(&y, &omega, &math::to_dcm(&q_hat), g, dt, 20.0);
        }
        t
    }

    #[test]
    fn a_steady_forward_speed_is_found_from_the_turns_despite_a_tilt_error() {
        let t = run(12.0, 0.3, 2f64.to_radians(), 120.0);
        let v = t.velocity().expect("resolved");
        assert!((v[0] - 12.0).abs() < 0.3, "{v:?}");
        assert!(v[1].abs() < 0.3, "{v:?}");
        // The rate never leaves body z, so nothing in the data moves the velocity along it
        // (S_Az is exactly zero there; the ridge makes the solve possible).
        assert!(v[2].abs() < 1e-3, "{v:?}");
    }

    #[test]
    fn no_velocity_is_not_resolved_and_nothing_is_corrected() {
        let t = run(0.0, 0.3, 2f64.to_radians(), 120.0);
        assert!(t.velocity().is_none(), "{:?}", t.velocity());
        assert!(t.centripetal(&[0.0, 0.0, 0.2]).is_none());
    }

    #[test]
    fn nothing_before_two_blocks() {
        let t = run(12.0, 0.3, 0.0, 3.9);
        assert!(t.velocity().is_none());
        let t = run(12.0, 0.3, 0.0, 30.0);
        assert!(t.velocity().is_some());
    }

    /// Sums of `components` sinusoids with frequencies uniform in [0.02, 0.5] Hz and
    /// random phases, scaled to `rms`: the vehicle scenario's kind of signal.
    struct Band(Vec<(f64, f64, f64)>);

    impl Band {
        fn new(rng: &mut Stream, rms: f64) -> Band {
            let k = 16;
            let amp = rms * (2.0 / k as f64).sqrt();
            Band(
                (0..k)
                    .map(|_| {
                        let f = 0.02 + 0.48 * rng.uniform();
                        (
                            amp,
                            2.0 * std::f64::consts::PI * f,
                            std::f64::consts::TAU * rng.uniform(),
                        )
                    })
                    .collect(),
            )
        }
        fn at(&self, t: f64) -> f64 {
            self.0.iter().map(|(a, w, p)| a * (w * t + p).sin()).sum()
        }
    }

    /// Fraction of the solves from 30 s on with a component resolved, and the worst
    /// forward-speed error over them, for a level platform turning at 2 / 2 / 10 deg/s rms
    /// with a linear acceleration of 1.0 / 0.3 / 0.5 m/s^2 rms per body axis (both in
    /// 0.02-0.5 Hz, correlated over seconds, anisotropic) and forward speed `speed`.
    fn correlated(speed: f64, seed: u64) -> (f64, f64) {
        let (dt, g) = (0.01, 9.81);
        let mut rng = Stream::new(seed, 5);
        let rate: Vec<Band> = [2.0, 2.0, 10.0]
            .iter()
            .map(|r: &f64| Band::new(&mut rng, r.to_radians()))
            .collect();
        let acc: Vec<Band> = [1.0, 0.3, 0.5]
            .iter()
            .map(|r| Band::new(&mut rng, *r))
            .collect();
        let mut t = Turns::default();
        let mut q = math::IDENTITY_Q;
        let (mut solves, mut resolved, mut worst) = (0usize, 0usize, 0.0_f64);
        for k in 0..30_000 {
            let s = k as f64 * dt;
            let omega: Vec3 = std::array::from_fn(|a| rate[a].at(s));
            q = math::qmul(&q, &math::qexp(&math::scale(&omega, dt)));
            let c = math::to_dcm(&q);
            let mut y = math::mat_t_vec(&c, &[0.0, 0.0, g]);
            y = math::add(&y, &math::cross(&omega, &[speed, 0.0, 0.0]));
            for a in 0..3 {
                y[a] += acc[a].at(s) + 0.05 * rng.normal();
            }
            t.add(&y, &omega, &c, g, dt, 20.0);
            if s >= 30.0 && k % 10 == 0 {
                solves += 1;
                if let Some(v) = t.velocity() {
                    resolved += 1;
                    worst = worst.max((v[0] - speed).abs());
                }
            }
        }
        (resolved as f64 / solves as f64, worst)
    }

    #[test]
    fn correlated_anisotropic_accelerations_are_not_taken_for_a_velocity() {
        // The test's nominal level is 0.1 % per component; correlated, anisotropic errors
        // break a pooled white-noise variance (a helper's model had up to 7 % of the
        // solves resolved at zero speed with it).
        let mut total = 0.0;
        for seed in 0..5 {
            let (f, _) = correlated(0.0, seed);
            total += f;
        }
        assert!(
            total / 5.0 < 0.01,
            "resolved at zero speed in {:.3} of solves",
            total / 5.0
        );
        // ... and a forward speed among them is still found.
        for seed in 0..5 {
            let (f, worst) = correlated(12.0, seed);
            assert!(f > 0.9, "seed {seed}: resolved in {f:.3} of solves");
            assert!(worst < 2.0, "seed {seed}: speed off by {worst} m/s");
        }
    }
}
