//! [`AttitudeFilter`]: state, construction, initialisation, prediction and outputs (the
//! measurement updates are in `update.rs`).
//!
//! Prediction over `dt` (s) with the virtual gyro's rate `omega_vg` (rad/s, body), held
//! constant over the interval, `u = omega_vg - b_hat`, `phi = u dt`:
//!
//! ```text
//! q_hat <- q_hat (x) Exp(phi),      b_hat <- b_hat
//! Phi = [[ Exp(-phi), -J_r(phi) dt ],      Exp(-phi) = C(Exp(phi))'
//!        [ 0,          I           ]]
//! J_r(phi) = I - (1 - cos a)/a^2 [phi x] + (a - sin a)/a^3 [phi x]^2,   a = |phi|
//! Q_d = [[ (N^2 dt + K^2 dt^3 / 3) I,  -K^2 dt^2 / 2 I ],
//!        [ -K^2 dt^2 / 2 I,             K^2 dt I       ]]
//! P <- Phi P Phi' + Q_d
//! ```
//!
//! Derivation. The true attitude obeys `dq/dt = q (x) [0, omega]/2` with
//! `omega = omega_vg - b - eta_v`; with `q = q_hat (x) Exp(dtheta)`, `b = b_hat + db`, the
//! continuous error dynamics are `d dtheta/dt = -[u x] dtheta - db - eta_v`,
//! `d db/dt = eta_b` (`eta_v`, `eta_b` white with intensities `N^2`, `K^2`). For constant
//! `u` the transition is exact: `dtheta(t + dt) = Exp(-u dt) dtheta(t) - int_0^dt Exp(-u s)
//! ds db`, and `int_0^dt Exp(-u s) ds = J_r(u dt) dt` (the right Jacobian of SO(3)); the
//! same blocks follow from linearising `Log(Exp(-phi) (x) Exp(dtheta) (x) Exp(phi - db dt))`,
//! which the unit test does by finite differences. `Q_d = int_0^dt Phi(s) G Q_c G' Phi(s)'
//! ds` with `G = diag(-I, I)`, `Q_c = diag(N^2 I, K^2 I)`: the `N^2` term is exact
//! (`Exp(-u s)` is orthogonal and the noise isotropic); the `K^2` terms take
//! `J_r(u s) s ~= s I`, a relative error `O(|u| dt)` on terms already `O(dt^2)` smaller.
//!
//! Not initialised, the filter propagates nothing and every update returns
//! [`UpdateOutcome::NotInitialised`](super::UpdateOutcome::NotInitialised).
//!
//! The covariance algebra is nalgebra's, on the stack (`Matrix6`, `SMatrix<M, 6>`,
//! `Cholesky`), not the hand-written 6x6 loops it replaced: one math layer for the
//! project, at a cost measured side by side (`cargo bench -p vgyro-bench -- filter`, the
//! bench binaries of 9bd4a4a and of this code run alternately four times each, release
//! build, 2026-12-18, 2-core VM under load ~3): one N = 3 step of both levels (mag every
//! 2nd sample) p50 2.10-2.14 us before, 2.20-2.21 us after, +0.1 us (+5 %), 1 % of the
//! 10 us budget; the first level alone 0.85 -> 0.86 us (unchanged code, the noise floor).
// Matrix code indexed as the equations are written (P[i][j], K[i][m] H[m][j]).
#![allow(clippy::needless_range_loop)]

use super::adapt::{Scales, Transported};
use super::output::{AttitudeCounters, AttitudeFlags, AttitudeOutput};
use super::turns::Turns;
use crate::estimation::math::{self, Mat3, Quat, Vec3};
use nalgebra::{Matrix3, Matrix6, SMatrix};

/// The 6x6 error covariance (nalgebra, on the stack): `dtheta` body axes then `db`.
pub type Mat6 = Matrix6<f64>;
/// A 6 x 3 block: the error's cross-covariance with the magnetometer's residual.
pub type Mat6x3 = SMatrix<f64, 6, 3>;
use super::settings::{AttitudeError, AttitudeSettings, Derived};
use super::triad;

/// The 6-state multiplicative error-state Kalman filter (`dtheta`, `db`). Fixed size;
/// no allocation after construction.
#[derive(Clone, Debug)]
pub struct AttitudeFilter {
    pub(super) settings: AttitudeSettings,
    pub(super) d: Derived,
    pub(super) q: Quat,
    pub(super) b: Vec3,
    /// The covariance the gains are computed from (the filter's own noise model).
    pub(super) p: Mat6,
    /// The covariance of this estimator's error under the measured accelerometer noise
    /// (`update.rs`, "The reported covariance"): same transition, process noise and gains
    /// as `p`, the accelerometer's white-equivalent noise at the filter's time scale in
    /// the Joseph form. What [`covariance`](Self::covariance) and the outputs report.
    /// Carried only once an update has used a noise other than its own (`rep_apart`);
    /// until then it equals `p`, and `p` is reported (no second propagation).
    pub(super) p_rep: Mat6,
    pub(super) rep_apart: bool,
    /// `E[e c']` of the error with the magnetometer's constant residual `c` (`update.rs`,
    /// "The magnetometer's residual"); zero until the first accepted magnetometer update
    /// with `mag_residual_std_ut > 0` (`xc_live`). One for `p` and `p_rep`: its recursion
    /// holds only the gain, the models and the transition, which they share.
    pub(super) p_xc: Mat6x3,
    pub(super) xc_live: bool,
    pub(super) initialised: bool,
    pub(super) rate: Vec3,
    pub(super) flags: AttitudeFlags,
    pub(super) counters: AttitudeCounters,
    /// Board time since the last accepted (or recovering) update of each sensor, s.
    pub(super) since_accel_s: f64,
    pub(super) since_mag_s: f64,
    /// Whether each sensor has aided the attitude since initialisation (TRIAD counts).
    pub(super) accel_aided: bool,
    pub(super) mag_aided: bool,
    /// The accelerometer's and the calibrated magnetometer's transported statistics
    /// (`adapt.rs`), run from the first sample on, through initialisation and after.
    pub(super) accel_stats: Transported,
    pub(super) mag_stats: Transported,
    /// The accelerometer's multi-scale statistics (readings that reached the update, and
    /// every valid one while averaging towards initialisation).
    pub(super) accel_scales: Scales,
    /// The fit of the body velocity from the turns (`turns.rs`), whose centripetal
    /// acceleration the accelerometer update takes off its readings.
    pub(super) turns: Turns,
    /// Board time (accepted accelerometer updates) since the one-second spread was last at
    /// least twice the sensor's noise; the statistics stop past `SCALES_QUIET_S` (adapt.rs).
    pub(super) scales_quiet_s: f64,
    /// `dt` of the last prediction (or averaging step), s.
    pub(super) last_dt: f64,
    /// Board time averaged towards initialisation, s.
    avg_t_s: f64,
}

/// Slack on accumulated board time (a sum of `dt`s) when it is compared with a duration, s.
pub(super) const TIME_TOLERANCE_S: f64 = 1e-9;

/// Variance of an angle about which nothing is known, rad^2: a uniform angle on
/// `[-pi, pi)` has variance `pi^2 / 3` (std 103.9 deg).
pub const UNKNOWN_ANGLE_VAR: f64 = std::f64::consts::PI * std::f64::consts::PI / 3.0;

/// Without recovery (`recovery_timeout_s = 0`), a sensor not accepted for this long (board
/// time, s) no longer counts as aiding (the `*_UNOBSERVABLE` flags).
pub const UNAIDED_AFTER_S: f64 = 15.0;

/// `J_r(phi)`, the right Jacobian of SO(3) (series below |phi| = 1e-4: error < 1e-17).
pub(super) fn right_jacobian(phi: &Vec3) -> Mat3 {
    let a2 = math::dot(phi, phi);
    let (c1, c2) = if a2 < 1e-8 {
        (0.5 - a2 / 24.0, 1.0 / 6.0 - a2 / 120.0)
    } else {
        let a = a2.sqrt();
        ((1.0 - a.cos()) / a2, (a - a.sin()) / (a2 * a))
    };
    let s = math::na_vec(phi).cross_matrix();
    math::from_na_mat(&(Matrix3::identity() - s * c1 + s * s * c2))
}

/// `(p + p') / 2`.
pub(super) fn symmetrized(p: &Mat6) -> Mat6 {
    (p + p.transpose()) * 0.5
}

/// The two blocks of `Phi = [[A, G], [0, I]]` of one prediction with corrected rate `u`
/// (rad/s) over `dt` (s), whose rotation `dq = exp(u dt)` the caller has: `A = R(dq)'`,
/// `G = -J_r(u dt) dt`.
pub(super) fn transition_blocks(u: &Vec3, dt: f64, dq: &Quat) -> (Matrix3<f64>, Matrix3<f64>) {
    let a = math::na_mat(&math::transpose(&math::to_dcm(dq)));
    let g = math::na_mat(&right_jacobian(&math::scale(u, dt))) * -dt;
    (a, g)
}

/// `Phi` of one prediction with corrected rate `u` (rad/s) over `dt` (s), dense (the
/// Jacobian tests; the filter propagates by blocks, [`propagated_covariance`]).
#[cfg(test)]
pub(super) fn transition(u: &Vec3, dt: f64) -> Mat6 {
    let (a, g) = transition_blocks(u, dt, &math::qexp(&math::scale(u, dt)));
    let mut f = Mat6::identity();
    f.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
    f.fixed_view_mut::<3, 3>(0, 3).copy_from(&g);
    f
}

/// `Phi P Phi'` for `Phi = [[A, G], [0, I]]`, by blocks: with `X = A Ptt + G Pbt` and
/// `Y = A Ptb + G Pbb`, the result is `[[X A' + Y G', Y], [Y', Pbb]]`. Six 3x3 products
/// (162 multiplications) in place of two 6x6 ones (432); the bias block is untouched.
/// Equal to the dense product up to rounding (`jacobian_tests.rs`).
pub(super) fn propagated_covariance(p: &Mat6, a: &Matrix3<f64>, g: &Matrix3<f64>) -> Mat6 {
    let x = a * p.fixed_view::<3, 3>(0, 0) + g * p.fixed_view::<3, 3>(3, 0);
    let y = a * p.fixed_view::<3, 3>(0, 3) + g * p.fixed_view::<3, 3>(3, 3);
    let mut out = *p;
    out.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(x * a.transpose() + y * g.transpose()));
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&y);
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&y.transpose());
    out
}

impl AttitudeFilter {
    /// A filter from validated `settings`; initialised at once for
    /// [`InitialAttitude::Quaternion`](super::InitialAttitude::Quaternion).
    pub fn new(settings: AttitudeSettings) -> Result<Self, AttitudeError> {
        let d = settings.derive()?;
        let mut f = Self {
            settings,
            d,
            q: math::IDENTITY_Q,
            b: [0.0; 3],
            p: Mat6::zeros(),
            p_rep: Mat6::zeros(),
            rep_apart: false,
            p_xc: Mat6x3::zeros(),
            xc_live: false,
            initialised: false,
            rate: [0.0; 3],
            flags: AttitudeFlags::NONE,
            counters: AttitudeCounters::default(),
            since_accel_s: 0.0,
            since_mag_s: 0.0,
            accel_aided: false,
            mag_aided: false,
            accel_stats: Transported::default(),
            mag_stats: Transported::default(),
            accel_scales: Scales::default(),
            turns: Turns::default(),
            scales_quiet_s: 0.0,
            last_dt: 0.0,
            avg_t_s: 0.0,
        };
        f.reset();
        Ok(f)
    }

    /// Back to the state `new` built (counters kept: they are lifetime totals).
    pub fn reset(&mut self) {
        self.q = math::IDENTITY_Q;
        self.b = [0.0; 3];
        self.rate = [0.0; 3];
        self.flags = AttitudeFlags::NONE;
        self.accel_stats.reset();
        self.mag_stats.reset();
        self.accel_scales.reset();
        self.turns.reset();
        self.scales_quiet_s = 0.0;
        self.avg_t_s = 0.0;
        self.last_dt = 0.0;
        self.initialised = false;
        self.p = self.initial_covariance(&math::IDENTITY_Q, self.d.tilt_var, self.d.yaw_var);
        self.p_rep = self.p;
        self.rep_apart = false;
        self.p_xc = Mat6x3::zeros();
        self.xc_live = false;
        if let Some(q0) = self.d.q0 {
            self.start_at(q0);
        }
    }

    /// `P0`: roll and pitch variance `tilt_var`, yaw `yaw_var` (rad^2, navigation axes,
    /// rotated into the body frame: `P_tt = C' diag(s_t^2, s_t^2, s_y^2) C`), bias
    /// `initial_bias_std` per axis, no correlation.
    fn initial_covariance(&self, q: &Quat, tilt_var: f64, yaw_var: f64) -> Mat6 {
        let c = math::to_dcm(q);
        let dvar = [tilt_var, tilt_var, yaw_var];
        let mut p = Mat6::zeros();
        for i in 0..3 {
            for j in 0..3 {
                p[(i, j)] = (0..3).map(|k| c[k][i] * dvar[k] * c[k][j]).sum();
            }
            p[(i + 3, i + 3)] = self.d.bias_var;
        }
        p
    }

    fn start_at(&mut self, q: Quat) {
        self.start_with(q, self.d.tilt_var, self.d.yaw_var, true, true);
    }

    /// Starts at `q` with roll/pitch variance `tilt_var` and yaw variance `yaw_var`
    /// (rad^2, navigation axes); `accel_aided` / `mag_aided`: whether that attitude came
    /// from the sensor (else the flags say unobservable until it aids).
    fn start_with(
        &mut self,
        q: Quat,
        tilt_var: f64,
        yaw_var: f64,
        accel_aided: bool,
        mag_aided: bool,
    ) {
        self.q = q;
        let p0 = self.initial_covariance(&q, tilt_var, yaw_var);
        // Attitude block and its correlations from P0; the bias block is kept.
        for i in 0..6 {
            for j in 0..6 {
                if i < 3 || j < 3 {
                    self.p[(i, j)] = p0[(i, j)];
                    self.p_rep[(i, j)] = p0[(i, j)];
                }
            }
        }
        // The new attitude is not correlated with the residual (an approximation where
        // the start used the magnetometer: a TRIAD's yaw carries the residual's share).
        self.p_xc.fixed_view_mut::<3, 3>(0, 0).fill(0.0);
        self.initialised = true;
        self.since_accel_s = 0.0;
        self.since_mag_s = 0.0;
        self.accel_aided = accel_aided;
        self.mag_aided = mag_aided;
        self.avg_t_s = 0.0;
    }

    /// Sets the attitude (body -> ENU, normalised) with the initial attitude covariance;
    /// the bias estimate and its covariance are kept.
    pub fn set_attitude(&mut self, q: Quat) -> Result<(), AttitudeError> {
        let q = math::qnormalize(&q).ok_or(AttitudeError::InvalidQuaternion {
            what: "q",
            value: q,
        })?;
        self.start_at(q);
        // The fit's sums are in the old navigation axes (turns.rs).
        self.turns.reset();
        Ok(())
    }

    /// `m_cal = S (m_raw - h)`.
    pub(super) fn calibrate(&self, raw: &Vec3) -> Vec3 {
        math::mat_vec(&self.d.soft_iron, &math::sub(raw, &self.d.hard_iron))
    }

    /// TRIAD from an accelerometer mean (m/s^2) and a raw magnetometer mean (uT), both
    /// taken at rest; both are gated like single readings (norm; dip of the field against
    /// the measured vertical). Then as [`set_attitude`](Self::set_attitude).
    pub fn init_triad(&mut self, accel_mean: Vec3, mag_mean: Vec3) -> Result<(), AttitudeError> {
        self.check_at_rest(&accel_mean)?;
        let m = self.calibrate(&mag_mean);
        self.check_field(&accel_mean, &m, &mag_mean)?;
        let q = triad::triad(&accel_mean, &m, &self.d.r_a, &self.d.r_m)?;
        self.start_at(q);
        Ok(())
    }

    /// The calibrated field `m` against its reference: norm, and dip against the vertical
    /// `a` (`raw`: for the error message).
    fn check_field(&self, a: &Vec3, m: &Vec3, raw: &Vec3) -> Result<(), AttitudeError> {
        let n = math::norm(m);
        if !(math::is_finite(m) && n > 0.0) {
            return Err(AttitudeError::InvalidVector {
                what: "mag",
                value: *raw,
            });
        }
        let a_hat = math::scale(a, 1.0 / math::norm(a));
        let dip = (-math::dot(m, &a_hat) / n).clamp(-1.0, 1.0).asin();
        if (n - self.d.r_m_norm).abs() >= self.d.mag_gate
            || (dip - self.d.dip_rad).abs() >= self.d.dip_gate_rad
        {
            return Err(AttitudeError::MagDisturbed {
                norm_ut: n,
                reference_ut: self.d.r_m_norm,
                dip_deg: dip.to_degrees(),
                reference_dip_deg: self.d.dip_rad.to_degrees(),
            });
        }
        Ok(())
    }

    /// Roll and pitch from an accelerometer mean at rest, yaw 0 with the variance of an
    /// unknown angle, [`UNKNOWN_ANGLE_VAR`] (for boards without a magnetometer; flagged
    /// `YAW_UNOBSERVABLE`).
    pub fn init_tilt(&mut self, accel_mean: Vec3) -> Result<(), AttitudeError> {
        self.check_at_rest(&accel_mean)?;
        let q = triad::tilt_only(&accel_mean)?;
        self.start_with(q, self.d.tilt_var, UNKNOWN_ANGLE_VAR, true, false);
        Ok(())
    }

    fn check_at_rest(&self, a: &Vec3) -> Result<(), AttitudeError> {
        let n = math::norm(a);
        if !(math::is_finite(a) && n > 0.0) {
            return Err(AttitudeError::InvalidVector {
                what: "accel",
                value: *a,
            });
        }
        if (n - self.d.gravity).abs() >= self.d.accel_gate {
            return Err(AttitudeError::AccelNotAtRest {
                norm_m_s2: n,
                gravity_m_s2: self.d.gravity,
            });
        }
        Ok(())
    }

    /// Replaces the virtual gyro's noise figures (e.g. from a running Allan fit):
    /// `N_vg` in rad/sqrt(s), `K_vg` in rad/s/sqrt(s).
    pub fn set_gyro_noise(
        &mut self,
        arw_rad_per_sqrt_s: f64,
        rrw_rad_s_per_sqrt_s: f64,
    ) -> Result<(), AttitudeError> {
        let mut s = self.settings;
        s.gyro_noise_density_rad_per_sqrt_s = arw_rad_per_sqrt_s;
        s.gyro_bias_random_walk_rad_s_per_sqrt_s = rrw_rad_s_per_sqrt_s;
        let d = s.derive()?;
        self.settings = s;
        self.d.n2 = d.n2;
        self.d.k2 = d.k2;
        Ok(())
    }

    /// Propagates over `dt` (s, from board timestamps) with the virtual gyro's rate
    /// `omega_vg` (rad/s, body), and carries the accelerometer's transported mean along
    /// (`adapt.rs`). Returns the flags raised: empty when propagated, `GYRO_INVALID`
    /// (skipped: `dt` not finite or <= 0, or a rate not finite) or `NOT_INITIALISED`.
    pub fn predict(&mut self, dt: f64, omega_vg: Vec3) -> AttitudeFlags {
        self.flags.0 &= !AttitudeFlags::GYRO_INVALID.0;
        if !(dt.is_finite() && dt > 0.0 && math::is_finite(&omega_vg)) {
            self.flags |= AttitudeFlags::GYRO_INVALID;
            self.counters.gyro_invalid += 1;
            return AttitudeFlags::GYRO_INVALID;
        }
        if !self.initialised {
            return AttitudeFlags::NOT_INITIALISED;
        }
        let u = math::sub(&omega_vg, &self.b);
        self.rate = u;
        let phi = math::scale(&u, dt);
        self.last_dt = dt;
        let dq = math::qexp(&phi);
        let back = math::to_dcm(&dq);
        self.accel_stats.transport_by(&back);
        if self.scales_running() {
            self.accel_scales.transport_by(&back);
        }
        if let Some(q) = math::qnormalize(&math::qmul(&self.q, &dq)) {
            self.q = q;
        }
        let (a, g) = transition_blocks(&u, dt, &dq);
        let (n2, k2) = (self.d.n2, self.d.k2);
        let (qtt, qtb, qbb) = (
            n2 * dt + k2 * dt * dt * dt / 3.0,
            -k2 * dt * dt / 2.0,
            k2 * dt,
        );
        let propagate = |p: &Mat6| {
            let mut p = propagated_covariance(p, &a, &g);
            for i in 0..3 {
                p[(i, i)] += qtt;
                p[(i, i + 3)] += qtb;
                p[(i + 3, i)] += qtb;
                p[(i + 3, i + 3)] += qbb;
            }
            symmetrized(&p)
        };
        self.p = propagate(&self.p);
        if self.rep_apart {
            self.p_rep = propagate(&self.p_rep);
        }
        if self.xc_live {
            // The residual is constant: `P_xc <- Phi P_xc` (the bias rows unchanged).
            let x = &self.p_xc;
            let top = a * x.fixed_view::<3, 3>(0, 0) + g * x.fixed_view::<3, 3>(3, 0);
            self.p_xc.fixed_view_mut::<3, 3>(0, 0).copy_from(&top);
        }
        self.since_accel_s += dt;
        self.since_mag_s += dt;
        self.counters.predictions += 1;
        AttitudeFlags::NONE
    }

    /// One sample of a board with an accelerometer: [`step_sensors`](Self::step_sensors)
    /// with `Some(accel)`.
    pub fn step(
        &mut self,
        dt: f64,
        omega_vg: Vec3,
        accel: Vec3,
        mag: Option<Vec3>,
    ) -> AttitudeOutput {
        self.step_sensors(dt, omega_vg, Some(accel), mag)
    }

    /// One sample: `predict`, then `update_accel` when the board has an accelerometer
    /// reading (`accel`, m/s^2; `None`: absent, nothing is rejected or counted) and
    /// `update_mag` when `mag` (raw, uT) is a fresh reading.
    ///
    /// Before initialisation with [`InitialAttitude::Triad`](super::InitialAttitude) it
    /// averages for `averaging_s` of board time, without assuming rest: the readings are
    /// carried along with the gyro's rotation (`adapt.rs`), so the averages are the specific
    /// force and the field in the current body axes even during a manoeuvre. Then:
    /// - accelerometer and magnetometer: TRIAD; tilt variance from the average's own
    ///   spread (below), yaw std `initial_yaw_std_deg`;
    /// - accelerometer only: roll and pitch from it, yaw 0 with [`UNKNOWN_ANGLE_VAR`],
    ///   flagged `YAW_UNOBSERVABLE`;
    /// - gyro only: the identity with [`UNKNOWN_ANGLE_VAR`] on every axis, flagged
    ///   `TILT_UNOBSERVABLE` and `YAW_UNOBSERVABLE`.
    ///
    /// The tilt variance of an accelerometer start, per navigation axis (rad^2), with `ybar`
    /// the transported mean, `w` its sum of squared weights, `r_d` the long-run variance of
    /// one reading (at least `sigma_0^2`, the sensor noise):
    ///
    /// ```text
    /// var_tilt = w r_d / |ybar|^2  +  max(0, (|ybar| - g)^2 - w r_d) / g^2
    /// ```
    ///
    /// the first term the noise of the mean, the second the mean linear acceleration: the
    /// norm's mismatch sees its component along the vertical, and `(|ybar| - g)^2 - w r_d`
    /// estimates that component's square without the noise's share (an unbiased moment);
    /// an acceleration of unknown direction has as much per horizontal axis (isotropy), and
    /// a horizontal acceleration `a` tilts the mean by `a / g`. A mean far from `g` (outside `g/2 .. 3g/2`: free fall, a bad sensor) or a
    /// disturbed field raises `TRIAD_REJECTED` and starts the average again. Flags describe
    /// this step only.
    pub fn step_sensors(
        &mut self,
        dt: f64,
        omega_vg: Vec3,
        accel: Option<Vec3>,
        mag: Option<Vec3>,
    ) -> AttitudeOutput {
        self.flags = AttitudeFlags::NONE;
        if !self.initialised {
            if self.d.q0.is_none() {
                self.average(dt, &omega_vg, accel.as_ref(), mag.as_ref());
            }
            return self.output();
        }
        self.predict(dt, omega_vg);
        if let Some(a) = accel {
            self.update_accel(a);
        }
        if let Some(m) = mag {
            self.update_mag(m);
        }
        self.output()
    }

    fn average(&mut self, dt: f64, omega: &Vec3, accel: Option<&Vec3>, mag: Option<&Vec3>) {
        let dt_ok = dt.is_finite() && dt > 0.0;
        if dt_ok && math::is_finite(omega) {
            let phi = math::scale(&math::sub(omega, &self.b), dt);
            let back = math::to_dcm(&math::qexp(&phi));
            self.accel_stats.transport_by(&back);
            self.mag_stats.transport_by(&back);
            self.accel_scales.transport_by(&back);
        }
        let (step_dt, tau) = (if dt_ok { dt } else { 0.0 }, self.d.accel_tau_s);
        if let Some(a) = accel.filter(|a| math::is_finite(a) && math::norm(a) > 0.0) {
            self.accel_stats
                .add(a, step_dt, tau, self.d.accel_chi2, self.d.accel_var);
            self.accel_scales.add(a, step_dt);
        }
        if let Some(m) = mag.filter(|m| math::is_finite(m)) {
            let m = self.calibrate(m);
            self.mag_stats
                .add(&m, step_dt, tau, self.d.accel_chi2, self.d.mag_var);
        }
        if dt_ok {
            self.avg_t_s += dt;
            self.last_dt = dt;
        }
        if self.avg_t_s < self.d.averaging_s - TIME_TOLERANCE_S {
            return;
        }
        if self.initialise_from_averages().is_err() {
            self.flags |= AttitudeFlags::TRIAD_REJECTED;
            self.counters.triad_rejected += 1;
            self.accel_stats.reset();
            self.mag_stats.reset();
            self.avg_t_s = 0.0;
        } else if math::is_finite(omega) {
            self.rate = math::sub(omega, &self.b);
        }
    }

    /// The accelerometer's per-axis noise variances in use, m^2/s^4: `(per sample, for the
    /// gates; long-run, for the update)`: `max(sigma_0^2, s2)` and `max(sigma_0^2, s2 (1 +
    /// rho) / (1 - rho))` when adaptive (the measured spread holds the sensor's own noise;
    /// its datasheet value is the floor), `sigma_0^2` twice when not.
    pub(super) fn accel_noise_vars(&self) -> (f64, f64) {
        let v0 = self.d.accel_var;
        if !self.settings.accel_adaptive {
            return (v0, v0);
        }
        let st = &self.accel_stats;
        (
            v0.max(st.s2),
            v0.max(st.long_run_var(self.last_dt, self.d.accel_tau_s)),
        )
    }

    fn initialise_from_averages(&mut self) -> Result<(), AttitudeError> {
        if self.accel_stats.n == 0 {
            let q = self.d.q0.unwrap_or(math::IDENTITY_Q);
            self.start_with(q, UNKNOWN_ANGLE_VAR, UNKNOWN_ANGLE_VAR, false, false);
            return Ok(());
        }
        let a = self.accel_stats.mean;
        let n = math::norm(&a);
        let g = self.d.gravity;
        if !(n.is_finite() && n > 0.5 * g && n < 1.5 * g) {
            return Err(AttitudeError::AccelNotAtRest {
                norm_m_s2: n,
                gravity_m_s2: g,
            });
        }
        // The measured spread whether or not the update adapts: it is what the mean holds.
        let st = &self.accel_stats;
        let r_d = self
            .d
            .accel_var
            .max(st.long_run_var(self.last_dt, self.d.accel_tau_s));
        let mean_var = st.w2 * r_d;
        let accel_sq = ((n - g) * (n - g) - mean_var).max(0.0);
        let tilt_var = mean_var / (n * n) + accel_sq / (g * g);
        if self.mag_stats.n > 0 {
            let m = self.mag_stats.mean;
            self.check_field(&a, &m, &m)?;
            let q = triad::triad(&a, &m, &self.d.r_a, &self.d.r_m)?;
            self.start_with(q, tilt_var, self.d.yaw_var, true, true);
        } else {
            let q = triad::tilt_only(&a)?;
            self.start_with(q, tilt_var, UNKNOWN_ANGLE_VAR, true, false);
        }
        Ok(())
    }

    /// The current state as an [`AttitudeOutput`].
    pub fn output(&self) -> AttitudeOutput {
        let (roll, pitch, yaw) = math::to_euler_zyx(&self.q);
        let mut flags = self.flags;
        if !self.initialised {
            flags |= AttitudeFlags::NOT_INITIALISED;
        } else {
            let window = if self.d.recovery_s > 0.0 {
                self.d.recovery_s
            } else {
                UNAIDED_AFTER_S
            };
            if !self.accel_aided || self.since_accel_s >= window - TIME_TOLERANCE_S {
                flags |= AttitudeFlags::TILT_UNOBSERVABLE;
            }
            if !self.mag_aided || self.since_mag_s >= window - TIME_TOLERANCE_S {
                flags |= AttitudeFlags::YAW_UNOBSERVABLE;
            }
        }
        AttitudeOutput {
            q: self.q,
            roll_rad: roll,
            pitch_rad: pitch,
            yaw_rad: yaw,
            rate_rad_s: self.rate,
            bias_rad_s: self.b,
            covariance_diagonal: std::array::from_fn(|i| self.covariance()[(i, i)]),
            flags,
            counters: self.counters,
            initialised: self.initialised,
            accel_noise_std_m_s2: self.accel_noise_vars().0.sqrt(),
        }
    }

    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Attitude body -> ENU, `[w, x, y, z]`.
    pub fn quaternion(&self) -> Quat {
        self.q
    }

    /// The body velocity fitted from the turns (`turns.rs`), m/s, body axes: its resolved
    /// components, the others zero; `None` while none is resolved or the fit is off.
    pub fn turn_velocity(&self) -> Option<Vec3> {
        self.turns.velocity()
    }

    /// Residual bias estimate `b_hat`, rad/s.
    pub fn bias(&self) -> Vec3 {
        self.b
    }

    /// The full 6x6 error covariance (`dtheta` body axes rad^2, then `db` (rad/s)^2) of
    /// this estimator under the measured accelerometer noise (`update.rs`, "The reported
    /// covariance").
    pub fn covariance(&self) -> &Mat6 {
        if self.rep_apart {
            &self.p_rep
        } else {
            &self.p
        }
    }

    /// The covariance the gains are computed from: the filter's own noise model.
    pub fn gain_covariance(&self) -> &Mat6 {
        &self.p
    }

    /// Attitude error covariance about the navigation axes (E, N, U), rad^2:
    /// `C P_tt C'` (the error `C dtheta` applied on the left, `q = Exp(C dtheta) (x) q_hat`),
    /// from [`covariance`](Self::covariance).
    pub fn attitude_covariance_nav(&self) -> Mat3 {
        let c = math::na_mat(&math::to_dcm(&self.q));
        let p = self.covariance();
        math::from_na_mat(&(c * p.fixed_view::<3, 3>(0, 0) * c.transpose()))
    }

    pub fn flags(&self) -> AttitudeFlags {
        self.flags
    }

    pub fn counters(&self) -> AttitudeCounters {
        self.counters
    }

    pub fn settings(&self) -> &AttitudeSettings {
        &self.settings
    }
}
