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
//! running means of `A`, `z`, `A'A`, `A'z` and `z'z`:
//!
//! ```text
//! S_AA = E[A'A] - E[A]' E[A],   S_Az = E[A'z] - E[A]' E[z],   S_zz = E[z'z] - E[z]' E[z]
//! v_hat = (S_AA + eps I)^-1 S_Az,   s_e^2 = (S_zz - S_Az' v_hat) / 3
//! Sigma_v = s_e^2 / n (S_AA + eps I)^-1,   n = min(t, 2 T) / (1 s),   eps = s_e^2 / (n V^2)
//! ```
//!
//! (`n`: the independent samples of the window (an exponential window holds about
//! `2 T`), one per second, the accelerometer's
//! noise time constant by default and the time scale of the fastest turns; the
//! residual is correlated over that, and counting every reading would make `Sigma_v`
//! hundreds of times too small. `eps`: a ridge, the prior `v ~ N(0, V^2 I)` with `V` =
//! [`PRIOR_SPEED_M_S`], which keeps the axis the rate does not excite, the one along a
//! steady rotation, at zero.) `E[A'A] = E[|omega|^2 I - omega omega']` does not depend on
//! the attitude. The accelerometer update then takes `y - omega x v_hat` (in every gate,
//! the spread's statistics and the update), component by component where resolved: the
//! body-axis component `v_i` is kept when `v_i^2 / [Sigma_v]_ii > t_nu(0.9995)^2`, outside
//! its two-sided 99.9 % interval about zero (the rule of the online identification's
//! "measured"; Student's t with `nu = 3 n - 6`, since `s_e^2` is estimated too, and no test
//! before `n = 4`), and set to zero otherwise (the body
//! axes, not the principal directions of `S_AA`: on a platform turning about one axis the
//! other two have equal eigenvalues, and their eigenvectors would mix a real forward
//! speed into a spurious sideways one). A platform whose
//! turns carry no steady velocity (a hand, a hovering rotor) is not corrected by a fit to
//! noise, and on a car the poorly excited vertical component (it needs roll and pitch
//! rates) does not ride along with the forward speed.
//!
//! Only readings that pass the norm gates enter the fit (a pothole or a knock is not a
//! turn). Fixed size; no allocation; a few 3 x 3 products per reading, and the solve
//! ten times a second of board time ([`SOLVE_EVERY_S`]).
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
/// One independent residual per this much board time, s (module doc).
const INDEPENDENT_S: f64 = 1.0;
/// A component of the velocity is used once it is outside this two-sided probability's
/// interval about zero.
const RESOLVED_P: f64 = 0.999;
/// Fewest independent samples (`n`) before any component is tested.
const MIN_SAMPLES: f64 = 4.0;
/// Board time between two solutions of the fit, s: the window is tens of seconds, so the
/// velocity is refreshed ten times a second rather than at every reading.
const SOLVE_EVERY_S: f64 = 0.1;

/// The running sums of the regression (module doc) and its last solution.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Turns {
    n: u64,
    t_s: f64,
    m_a: Matrix3<f64>,
    m_z: Vector3<f64>,
    m_aa: Matrix3<f64>,
    m_az: Vector3<f64>,
    m_zz: f64,
    since_solve_s: f64,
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
        self.m_zz += (z.dot(&z) - self.m_zz) * a;
        self.n = k;
        self.t_s += dt;
        self.since_solve_s += dt;
        if self.since_solve_s >= SOLVE_EVERY_S {
            self.since_solve_s = 0.0;
            self.v_hat = self.solve(tau);
        }
    }

    /// The fit (module doc); `Some` only where resolved. The exponential window holds
    /// about `2 T` of board time once full.
    fn solve(&self, tau: f64) -> Option<Vec3> {
        let s_aa = self.m_aa - self.m_a.tr_mul(&self.m_a);
        let s_az = self.m_az - self.m_a.tr_mul(&self.m_z);
        let s_zz = self.m_zz - self.m_z.dot(&self.m_z);
        let n = self.t_s.min(2.0 * tau) / INDEPENDENT_S;
        if n < MIN_SAMPLES {
            return None;
        }
        // The residual's variance is itself estimated, from nu = 3 n - 6 degrees of
        // freedom (three axes, minus the intercept and the velocity): Student's t.
        let t = student_t_quantile(0.5 + 0.5 * RESOLVED_P, 3.0 * n - 6.0);
        let threshold = t * t;
        // s_e^2 first without the ridge (the ridge depends on it), then with it.
        let fit = |eps: f64| {
            let v = (s_aa + Matrix3::identity() * eps).cholesky()?.solve(&s_az);
            let s2 = ((s_zz - s_az.dot(&v)) / 3.0).max(0.0);
            Some((v, s2))
        };
        let scale = s_aa.trace() / 3.0;
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        let (_, s2) = fit(1e-9 * scale)?;
        let eps = s2 / (n * PRIOR_SPEED_M_S * PRIOR_SPEED_M_S) + 1e-12 * scale;
        let (v, s2) = fit(eps)?;
        if s2 <= 0.0 || !s2.is_finite() {
            return None;
        }
        // Per body axis: v_i has variance s_e^2 / n [(S_AA + eps I)^-1]_ii; kept where
        // resolved, zero elsewhere.
        let inv = (s_aa + Matrix3::identity() * eps).try_inverse()?;
        let mut kept = [0.0; 3];
        let mut any = false;
        for i in 0..3 {
            let m2 = v[i] * v[i] * n / (s2 * inv[(i, i)]);
            if m2 > threshold && m2.is_finite() {
                kept[i] = v[i];
                any = true;
            }
        }
        any.then_some(kept)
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
        // The rate never leaves body z: the velocity along it is kept at zero by the ridge.
        assert!(v[2].abs() < 1e-3, "{v:?}");
    }

    #[test]
    fn no_velocity_is_not_resolved_and_nothing_is_corrected() {
        let t = run(0.0, 0.3, 2f64.to_radians(), 120.0);
        assert!(t.velocity().is_none(), "{:?}", t.velocity());
        assert!(t.centripetal(&[0.0, 0.0, 0.2]).is_none());
    }

    #[test]
    fn nothing_before_four_independent_samples() {
        let t = run(12.0, 0.3, 0.0, 3.9);
        assert!(t.velocity().is_none());
        let t = run(12.0, 0.3, 0.0, 30.0);
        assert!(t.velocity().is_some());
    }
}
