//! Measurement updates of [`AttitudeFilter`]: gating, the Joseph-form correction,
//! injection and reset, and recovery after long rejections.
//!
//! Vector model (accelerometer, full 3D magnetometer), reference `r` in ENU:
//!
//! ```text
//! y = C(q)' r + v,   y_hat = C(q_hat)' r,   q = q_hat (x) Exp(dtheta)
//! C(q)' = (I + [dtheta x])' C(q_hat)' => y ~= y_hat - dtheta x y_hat = y_hat + [y_hat x] dtheta
//! H = [ [y_hat x]  0_3x3 ],  R = sigma^2 I
//! ```
//!
//! Heading-only magnetometer (default). With `v = C(q_hat) m_cal` (the field in ENU by the
//! estimate), the innovation is the angle about Up from the horizontal part of `v` to that
//! of `r_m`: `z = atan2(v_x r_y - v_y r_x, v_x r_x + v_y r_y)`. Since
//! `v ~= r - phi x r` with `phi = C(q_hat) dtheta` (the error about the navigation axes),
//!
//! ```text
//! z ~= phi_z - r_z (r_x phi_x + r_y phi_y) / |r_h|^2
//! H = [ h_n' C(q_hat)  0 ],  h_n = [-r_z r_x / |r_h|^2, -r_z r_y / |r_h|^2, 1],
//! R = sigma_m^2 / |r_h|^2   (rad^2; |r_h| = F cos I)
//! ```
//!
//! The tilt columns of `h_n` are real (a tilt error leaks `tan(dip)` times into the
//! computed heading) and are kept so that `S` and the Joseph update stay honest. The gain's
//! attitude part is then restricted to rotations about Up: `K_t <- c c' K_t` with
//! `c = C(q_hat)' e_up`, so the correction `q_hat (x) Exp(c k)` equals `Exp(k e_up) (x) q_hat`:
//! roll and pitch are untouched, exactly. Each row of a Kalman gain is the optimal gain
//! of its own state, so dropping the tilt rows (about the navigation axes) leaves the yaw
//! and bias rows optimal, and the Joseph form `P = (I - K H) P (I - K H)' + K R K'` is the
//! right covariance for any gain.
//!
//! After each update: `q_hat <- q_hat (x) Exp(dtheta)`, `b_hat <- b_hat + db`, then the
//! reset `P <- G P G'` with `G = diag(I - [dtheta/2 x], I)` (applied: the new error is
//! measured from the corrected `q_hat`, `Exp(dtheta_hat + e) = Exp(dtheta_hat) Exp(J_r e)`,
//! `J_r ~= I - [dtheta_hat/2 x]`).
//!
//! # The reported covariance
//!
//! The gains come from `P`, propagated and updated with the filter's own noise model
//! (`r_d` for the accelerometer). On a moving platform that model is not the error the
//! estimate has: the accelerometer's error at the filter's time scale is larger (turns,
//! thrust and drag) or smaller (a gait line that averages out) than one second of readings
//! shows. A second covariance `P_rep` is carried with the same transition, process noise
//! and gain `K`, and in the Joseph form the accelerometer's white-equivalent variance at
//! the update's time scale (`adapt.rs`, "The noise at the filter's time scale"):
//!
//! ```text
//! P_rep <- (I - K H) P_rep (I - K H)' + K (v(T_f) I) K',   T_f = dt / k,  k = tr(K_t H_t) / 2
//! ```
//!
//! (`k`: the per-sample gain on the tilt; `K_t H_t` has it on each horizontal axis and none
//! along the vertical). For any gain the Joseph form is the error covariance under the
//! noise put into it: the sensitivity analysis of a suboptimal filter (Gelb, "Applied
//! Optimal Estimation", MIT Press 1974, section 7.2; Maybeck, "Stochastic Models,
//! Estimation and Control" vol. 1, 1979, section 6.4). `P_rep` is what
//! [`covariance`](AttitudeFilter::covariance) and the outputs report; the gates and the
//! gains keep `P`, so the estimate is the same as without it. Until the multi-scale
//! statistics have a fit (4 s of readings) `v = r_d`, and for about one long window (128 s)
//! they underestimate errors slower than the readings seen so far.
//!
//! # The magnetometer's residual
//!
//! A calibration leaves part of the hard and soft iron behind: a field error `c` that is
//! constant in the sensor axes, `m_cal = C(q)' r + c + v`. Treated as white noise it
//! would average out over the hundreds of readings of the filter's time scale, and the
//! reported heading would be as sure as the noise allows while being wrong by
//! `|c_h| / |r_h|` (1 deg for 0.5 uT of a 25 uT horizontal field). `c` is not estimated (it
//! is observable only through turns, and a wrong estimate of it would bias the heading):
//! it is a consider parameter (Schmidt, "Application of state-space methods to navigation
//! problems", Advances in Control Systems 3, 1966; Brown and Hwang, "Introduction to
//! Random Signals and Applied Kalman Filtering", 4th ed., 2012, section 9.4), with
//! `P_cc = sigma_c^2 I` fixed and the cross-covariance `P_xc` (6 x 3) carried:
//!
//! ```text
//! predict:  P_xc <- Phi P_xc
//! update:   z = H x + H_c c + v,  H_c = I (vector) or h_c' = [r_y, -r_x, 0] C(q_hat) / |r_h|^2 (heading)
//!           S = H P H' + H P_xc H_c' + H_c P_xc' H' + sigma_c^2 H_c H_c' + R
//!           K = (P H' + P_xc H_c') S^-1   (then restricted, heading-only), A = I - K H
//!           P    <- A P A' - A P_xc H_c' K' - K H_c P_xc' A' + K (sigma_c^2 H_c H_c' + R) K'
//!           P_xc <- A P_xc - sigma_c^2 K H_c
//! ```
//!
//! The first line of the update is the Joseph form with `R + sigma_c^2 H_c H_c'` less the
//! two cross terms, right for any gain (the restricted one included); the accelerometer
//! (`H_c = 0`) only moves `P_xc` by `A`. With `sigma_c = 0` the cross-covariance stays zero
//! and the filter is the one without it. `P_rep` shares `P_xc`: its recursion holds only
//! `K`, the models and the transition, which `P` and `P_rep` share (the accelerometer's
//! reported noise enters `P_rep` alone). The update is tested against the dense augmented
//! 9-state form, and the filter's own path against a 9-state reference run beside it.
//!
//! Gates, in order: invalid (non-finite, zero), then the attitude-independent norm test,
//! then (magnetometer) the dip of `v` against the reference dip, then the chi-square test of
//! `nis = nu' S^-1 nu`. Recovery: past `recovery_timeout_s` without an accepted update, a
//! reading that passes every gate but chi-square realigns the attitude (tilt by the minimal
//! rotation taking `y_hat` onto the measured vertical; yaw by `z`) and re-initialises the
//! covariance about the realigned navigation axes (`initial_tilt_std` about E and N, or
//! `initial_yaw_std` about U, correlations dropped), as a fresh TRIAD would. The norm gate is never
//! bypassed: it does not depend on the estimate, while a diverged estimate can make the
//! chi-square gate reject the truth forever.
// Matrix code indexed as the equations are written (P[i][j], K[i][m] H[m][j]).
#![allow(clippy::needless_range_loop)]

use super::adapt::SCALES_QUIET_S;
use super::filter::{symmetrized, Mat6, Mat6x3};
use super::filter::{AttitudeFilter, TIME_TOLERANCE_S};
use super::output::{AttitudeFlags, UpdateOutcome};
use crate::estimation::math::{self, Mat3, Vec3};
use nalgebra::{Cholesky, SMatrix, SVector};

/// The measurement noise of an update in the reported covariance's Joseph form.
#[derive(Clone, Copy)]
enum Report {
    /// The update's own `R` (the magnetometer).
    AsUpdate,
    /// The accelerometer's measured white-equivalent noise.
    AccelMeasured,
}

/// Why [`AttitudeFilter::correct`] did not correct.
enum Refused {
    /// The chi-square gate, with the NIS.
    Gate(f64),
    /// `S` not positive definite (cannot happen with a valid P; never propagated).
    Singular,
}

impl AttitudeFilter {
    /// Accelerometer update with `y_a` (m/s^2, body). Reference `[0, 0, g]`.
    ///
    /// Adaptive (`accel_adaptive`, default): with the per-sample variance `r_s = max(sigma_0^2,
    /// s2)` and the long-run `r_d` of `adapt.rs`, estimated from the readings before this
    /// one (the reading is then averaged in, accepted or not: the estimate does not depend
    /// on the attitude), the gates are, in order:
    ///
    /// ```text
    /// | |y_a| - g | < max(gate, sqrt(chi2_1(p)) sqrt(r_s))           one reading (bursts)
    /// | |ybar| - g | < gate + 3 sqrt(w r_d)                          the transported mean
    ///                                                                (sustained acceleration, free fall)
    /// nu' (H P H' + r_s I)^-1 nu < chi2_3(p)                          innovation
    /// ```
    ///
    /// and the update uses `R = r_d I`. Not adaptive: the norm gate `gate`, the chi-square
    /// gate and the update all with `R = sigma_0^2 I`.
    pub fn update_accel(&mut self, y_a: Vec3) -> UpdateOutcome {
        self.flags.0 &= !AttitudeFlags::ACCEL_ALL.0;
        if !self.initialised {
            return UpdateOutcome::NotInitialised;
        }
        if !(math::is_finite(&y_a) && math::norm(&y_a) > 0.0) {
            return self.reject_accel(AttitudeFlags::ACCEL_INVALID, None);
        }
        // The turns' centripetal acceleration off the reading, where resolved (turns.rs).
        let raw = y_a;
        // (None unless the fit runs, i.e. `accel_turn_time_constant_s > 0`.)
        let y_a = self
            .turns
            .centripetal(&self.rate)
            .map_or(raw, |a| math::sub(&raw, &a));
        let n = math::norm(&y_a);
        if !(n > 0.0 && n.is_finite()) {
            return self.reject_accel(AttitudeFlags::ACCEL_INVALID, None);
        }
        let (r_s, r_d) = self.accel_noise_vars();
        let adaptive = self.settings.accel_adaptive;
        let (dt, tau) = (self.last_dt, self.d.accel_tau_s);
        self.accel_stats
            .add(&y_a, dt, tau, self.d.accel_chi2, self.d.accel_var);
        let g = self.d.gravity;
        let gate = if adaptive {
            self.d.accel_gate.max(self.d.accel_norm_sigmas * r_s.sqrt())
        } else {
            self.d.accel_gate
        };
        // The fit takes a reading that passes the per-reading norm gate as read or as
        // corrected, so that a stale velocity cannot lock out the turns that would correct
        // it (turns.rs).
        let c = math::to_dcm(&self.q);
        if let Some(tau) = self.d.turn_tau_s {
            if (n - g).abs() < gate || (math::norm(&raw) - g).abs() < gate {
                self.turns.add(&raw, &self.rate, &c, g, dt, tau);
            }
        }
        if (n - g).abs() >= gate {
            return self.reject_accel(AttitudeFlags::ACCEL_REJECTED_NORM, None);
        }
        if adaptive {
            let st = &self.accel_stats;
            let mean_std = (st.w2 * r_d).sqrt();
            if (math::norm(&st.mean) - g).abs() >= self.d.accel_gate + 3.0 * mean_std {
                return self.reject_accel(AttitudeFlags::ACCEL_REJECTED_SUSTAINED, None);
            }
        }
        let y_hat = math::mat_t_vec(&c, &self.d.r_a);
        let nu = math::sub(&y_a, &y_hat);
        let h = vector_h(&y_hat);
        let result = self.correct_split(&nu, &h, &diag3(r_s), &diag3(r_d), self.d.accel_chi2);
        match result {
            Ok(nis) => {
                self.feed_scales(&y_a, dt);
                self.since_accel_s = 0.0;
                self.accel_aided = true;
                self.counters.accel_accepted += 1;
                UpdateOutcome::Accepted { nis }
            }
            Err(Refused::Gate(nis)) if self.recovery_due(self.since_accel_s) => {
                let angle = self.recover_tilt(&y_a, &y_hat);
                self.since_accel_s = 0.0;
                self.accel_aided = true;
                self.flags |= AttitudeFlags::ACCEL_RECOVERY;
                self.counters.accel_recoveries += 1;
                UpdateOutcome::Recovered {
                    nis,
                    correction_rad: angle,
                }
            }
            Err(Refused::Gate(nis)) => {
                self.reject_accel(AttitudeFlags::ACCEL_REJECTED_CHI2, Some(nis))
            }
            Err(Refused::Singular) => self.reject_accel(AttitudeFlags::ACCEL_INVALID, None),
        }
    }

    /// Magnetometer update with a fresh raw reading `y_m` (uT, sensor = body axes);
    /// calibrated here (`m_cal = S (y_m - h)`). Call only when the sample is new.
    pub fn update_mag(&mut self, y_m: Vec3) -> UpdateOutcome {
        self.flags.0 &= !AttitudeFlags::MAG_ALL.0;
        if !self.initialised {
            return UpdateOutcome::NotInitialised;
        }
        if !math::is_finite(&y_m) {
            return self.reject_mag(AttitudeFlags::MAG_INVALID, None);
        }
        let m = self.calibrate(&y_m);
        let n = math::norm(&m);
        if !(n > 0.0 && n.is_finite()) {
            return self.reject_mag(AttitudeFlags::MAG_INVALID, None);
        }
        if (n - self.d.r_m_norm).abs() >= self.d.mag_gate {
            return self.reject_mag(AttitudeFlags::MAG_REJECTED_NORM, None);
        }
        let c = math::to_dcm(&self.q);
        let v = math::mat_vec(&c, &m);
        let vh = v[0].hypot(v[1]);
        let dip = (-v[2]).atan2(vh);
        if (dip - self.d.dip_rad).abs() >= self.d.dip_gate_rad {
            return self.reject_mag(AttitudeFlags::MAG_REJECTED_DIP, None);
        }
        if vh <= 1e-9 * n {
            return self.reject_mag(AttitudeFlags::MAG_INVALID, None);
        }
        let r = self.d.r_m;
        let rh2 = r[0] * r[0] + r[1] * r[1];
        let z = heading_innovation(&c, &m, &r);
        let consider = self.d.mag_residual_var > 0.0;
        let result = if self.settings.mag_heading_only {
            let h = [heading_h(&c, &r)];
            let up = c[2];
            let rr = [[self.d.mag_var / rh2]];
            let hc = consider.then(|| heading_hc(&c, &r));
            self.correct(&[z], &h, &rr, self.d.mag_chi2_1, Some(up), hc)
        } else {
            let y_hat = math::mat_t_vec(&c, &r);
            let nu = math::sub(&m, &y_hat);
            let rr = diag3(self.d.mag_var);
            let hc = consider.then(SMatrix::<f64, 3, 3>::identity);
            self.correct(&nu, &vector_h(&y_hat), &rr, self.d.mag_chi2_3, None, hc)
        };
        match result {
            Ok(nis) => {
                self.since_mag_s = 0.0;
                self.mag_aided = true;
                self.counters.mag_accepted += 1;
                UpdateOutcome::Accepted { nis }
            }
            Err(Refused::Gate(nis)) if self.recovery_due(self.since_mag_s) => {
                self.recover_yaw(z, &c[2]);
                self.since_mag_s = 0.0;
                self.mag_aided = true;
                self.flags |= AttitudeFlags::MAG_RECOVERY;
                self.counters.mag_recoveries += 1;
                UpdateOutcome::Recovered {
                    nis,
                    correction_rad: z.abs(),
                }
            }
            Err(Refused::Gate(nis)) => self.reject_mag(AttitudeFlags::MAG_REJECTED_CHI2, Some(nis)),
            Err(Refused::Singular) => self.reject_mag(AttitudeFlags::MAG_INVALID, None),
        }
    }

    fn recovery_due(&self, since_s: f64) -> bool {
        self.d.recovery_s > 0.0 && since_s >= self.d.recovery_s - TIME_TOLERANCE_S
    }

    fn reject_accel(&mut self, why: AttitudeFlags, nis: Option<f64>) -> UpdateOutcome {
        self.flags |= why;
        let c = &mut self.counters;
        match why {
            AttitudeFlags::ACCEL_REJECTED_NORM => c.accel_rejected_norm += 1,
            AttitudeFlags::ACCEL_REJECTED_CHI2 => c.accel_rejected_chi2 += 1,
            AttitudeFlags::ACCEL_REJECTED_SUSTAINED => c.accel_rejected_sustained += 1,
            _ => c.accel_invalid += 1,
        }
        UpdateOutcome::Rejected { flags: why, nis }
    }

    fn reject_mag(&mut self, why: AttitudeFlags, nis: Option<f64>) -> UpdateOutcome {
        self.flags |= why;
        let c = &mut self.counters;
        match why {
            AttitudeFlags::MAG_REJECTED_NORM => c.mag_rejected_norm += 1,
            AttitudeFlags::MAG_REJECTED_DIP => c.mag_rejected_dip += 1,
            AttitudeFlags::MAG_REJECTED_CHI2 => c.mag_rejected_chi2 += 1,
            _ => c.mag_invalid += 1,
        }
        UpdateOutcome::Rejected { flags: why, nis }
    }

    /// Gated Joseph-form update with innovation `nu`, `H` (M x 6), `R` (M x M); with
    /// `up = Some(c)` the attitude gain is restricted to rotations about the body vector `c`;
    /// `hc`: the innovation's sensitivity to the magnetometer's residual (M x 3), if it is
    /// considered. Returns the NIS.
    fn correct<const M: usize>(
        &mut self,
        nu: &[f64; M],
        h: &[[f64; 6]; M],
        r: &[[f64; M]; M],
        chi2: f64,
        up: Option<Vec3>,
        hc: Option<SMatrix<f64, M, 3>>,
    ) -> Result<f64, Refused> {
        self.correct_with(nu, h, r, r, chi2, up, hc, Report::AsUpdate)
    }

    /// As [`correct`](Self::correct) without the gain restriction, gated with `r_gate`
    /// (the spread of one reading) and updated with `r_upd` (its long-run, correlation-
    /// inflated variance).
    fn correct_split<const M: usize>(
        &mut self,
        nu: &[f64; M],
        h: &[[f64; 6]; M],
        r_gate: &[[f64; M]; M],
        r_upd: &[[f64; M]; M],
        chi2: f64,
    ) -> Result<f64, Refused> {
        self.correct_with(
            nu,
            h,
            r_gate,
            r_upd,
            chi2,
            None,
            None,
            Report::AccelMeasured,
        )
    }

    // The two noise matrices, the gate, the gain restriction, the residual's sensitivity
    // and the reported noise are each one of the update's own choices; a struct for them
    // would be built per call.
    #[allow(clippy::too_many_arguments)]
    fn correct_with<const M: usize>(
        &mut self,
        nu: &[f64; M],
        h: &[[f64; 6]; M],
        r_gate: &[[f64; M]; M],
        r: &[[f64; M]; M],
        chi2: f64,
        up: Option<Vec3>,
        hc: Option<SMatrix<f64, M, 3>>,
        report: Report,
    ) -> Result<f64, Refused> {
        let nu = SVector::<f64, M>::from(*nu);
        // Every model here observes the attitude only: H = [H_t 0].
        debug_assert!(h.iter().all(|row| row[3..].iter().all(|&v| v == 0.0)));
        let ht = SMatrix::<f64, M, 3>::from_fn(|i, j| h[i][j]);
        let na_r = |r: &[[f64; M]; M]| SMatrix::<f64, M, M>::from_fn(|i, j| r[i][j]);
        // P H' = P[:, 0..3] H_t' (6 x M) and S = H P H' + R; with the residual considered,
        // P H' + P_xc H_c' and S = H (P H' + P_xc H_c') + H_c P_xc' H' + sigma_c^2 H_c H_c' + R.
        let c_var = self.d.mag_residual_var;
        let mut pht = self.p.fixed_view::<6, 3>(0, 0) * ht.transpose();
        let mut hph = ht * pht.fixed_view::<3, M>(0, 0);
        if let Some(hc) = &hc {
            let pxc_hc = self.p_xc * hc.transpose();
            let cross = ht * pxc_hc.fixed_view::<3, M>(0, 0);
            pht += pxc_hc;
            hph += cross + cross.transpose() + hc * hc.transpose() * c_var;
        }
        let chol = Cholesky::new(hph + na_r(r_gate)).ok_or(Refused::Singular)?;
        let nis = nu.dot(&chol.solve(&nu));
        if !nis.is_finite() {
            return Err(Refused::Singular);
        }
        if nis > chi2 {
            return Err(Refused::Gate(nis));
        }
        self.xc_live |= hc.is_some();
        let chol = if r == r_gate {
            chol
        } else {
            Cholesky::new(hph + na_r(r)).ok_or(Refused::Singular)?
        };
        // K = P H' S^-1 = (S^-1 H P)' (S and P symmetric).
        let mut k = chol.solve(&pht.transpose()).transpose();
        if let Some(c) = up {
            let c = math::na_vec(&c);
            for j in 0..M {
                let along = c.dot(&k.fixed_view::<3, 1>(0, j));
                k.fixed_view_mut::<3, 1>(0, j).copy_from(&(c * along));
            }
        }
        let dx: [f64; 6] = (k * nu).into();
        let r = na_r(r);
        let r_rep = match report {
            Report::AsUpdate => r,
            Report::AccelMeasured => {
                // The per-sample gain on the tilt: `K_t H_t` has it twice on the
                // horizontal plane and none along the measured vertical.
                let gain = 0.5 * (k.fixed_view::<3, M>(0, 0) * ht).trace();
                SMatrix::<f64, M, M>::identity() * self.accel_report_var(gain)
            }
        };
        if r_rep != r && !self.rep_apart {
            self.p_rep = self.p;
            self.rep_apart = true;
        }
        if self.xc_live {
            let hc = hc.as_ref();
            if self.rep_apart {
                self.p_rep = schmidt(&self.p_rep, &self.p_xc, &k, &ht, hc, &r_rep, c_var).0;
            }
            (self.p, self.p_xc) = schmidt(&self.p, &self.p_xc, &k, &ht, hc, &r, c_var);
        } else {
            if self.rep_apart {
                self.p_rep = joseph(&self.p_rep, &k, &ht, &r_rep);
            }
            self.p = joseph(&self.p, &k, &ht, &r);
        }
        self.inject(&dx);
        Ok(nis)
    }

    /// `q_hat <- q_hat (x) Exp(dtheta)`, `b_hat <- b_hat + db`, `P <- G P G'`.
    fn inject(&mut self, dx: &[f64; 6]) {
        let dtheta = [dx[0], dx[1], dx[2]];
        if let Some(q) = math::qnormalize(&math::qmul(&self.q, &math::qexp(&dtheta))) {
            self.q = q;
        }
        for a in 0..3 {
            self.b[a] += dx[a + 3];
        }
        self.p = reset_covariance(&self.p, &dtheta);
        if self.rep_apart {
            self.p_rep = reset_covariance(&self.p_rep, &dtheta);
        }
        if self.xc_live {
            let top = reset_block(&dtheta) * self.p_xc.fixed_view::<3, 3>(0, 0);
            self.p_xc.fixed_view_mut::<3, 3>(0, 0).copy_from(&top);
        }
    }

    /// An accepted reading into the multi-scale statistics while they run (adapt.rs: they
    /// stop, reset, after a long window with the spread under twice the sensor's noise).
    fn feed_scales(&mut self, y_a: &Vec3, dt: f64) {
        if self.vibrating() {
            self.scales_quiet_s = 0.0;
        } else if self.scales_running() {
            self.scales_quiet_s += dt;
            if !self.scales_running() {
                self.accel_scales.reset();
            }
        }
        if self.scales_running() {
            self.accel_scales.add(y_a, dt);
        }
    }

    pub(super) fn scales_running(&self) -> bool {
        self.scales_quiet_s < SCALES_QUIET_S
    }

    /// The readings' one-second spread is at least twice the sensor's own noise: the one
    /// condition under which the multi-scale statistics are used (adapt.rs).
    fn vibrating(&self) -> bool {
        self.accel_stats.s2 >= 2.0 * self.d.accel_var
    }

    /// The accelerometer's per-axis variance (m^2/s^4) in the reported covariance for an
    /// update whose per-sample tilt gain is `gain`: the multi-scale white-equivalent at
    /// the update's time scale `dt / gain` (`adapt.rs`), at least the sensor's own, where
    /// it is resolved from the update's own long-run variance; else that one.
    pub(super) fn accel_report_var(&self, gain: f64) -> f64 {
        let fallback = self.accel_noise_vars().1;
        if !(gain > 0.0 && self.last_dt > 0.0) {
            return fallback;
        }
        // Resolved (adapt.rs): the readings' one-second spread is at least twice the
        // sensor's own noise, and the white-equivalent lies outside two relative standard
        // errors of the update's own.
        if !self.vibrating() {
            return fallback;
        }
        let t_f = self.last_dt / gain;
        let sc = &self.accel_scales;
        match sc.accel_var_at(t_f) {
            Some(v) if (v / fallback).ln().abs() > 2.0 / sc.windows_at(t_f).sqrt() => {
                v.max(self.d.accel_var)
            }
            _ => fallback,
        }
    }

    /// Realigns the tilt to the measured vertical; returns the rotation angle (rad).
    fn recover_tilt(&mut self, y_a: &Vec3, y_hat: &Vec3) -> f64 {
        // The fit of the turns is in the old navigation axes: it starts again.
        self.turns.reset();
        let a = math::scale(y_a, 1.0 / math::norm(y_a));
        let e = math::scale(y_hat, 1.0 / math::norm(y_hat));
        // Rotation R(phi) with R(phi) a = e: the new y_hat = R(phi)' e = a.
        let mut axis = math::cross(&a, &e);
        let s = math::norm(&axis);
        let angle = s.atan2(math::dot(&a, &e));
        if s < 1e-12 {
            if angle < 1e-6 {
                return 0.0;
            }
            // Upside down: any axis orthogonal to a.
            let t = if a[0].abs() < 0.9 {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 1.0, 0.0]
            };
            axis = math::cross(&a, &t);
        }
        let axis = math::scale(&axis, 1.0 / math::norm(&axis));
        self.inject_rotation(&math::scale(&axis, angle));
        self.reinit_nav_axes([true, true, false], self.d.tilt_var);
        angle
    }

    /// Realigns yaw by `z` (rad) about Up (`up`: Up in body axes).
    fn recover_yaw(&mut self, z: f64, up: &Vec3) {
        self.inject_rotation(&math::scale(up, z));
        self.reinit_nav_axes([false, false, true], self.d.yaw_var);
    }

    /// Re-initialises the error about the chosen navigation axes (E, N, U): in
    /// `P_n = T P T'`, `T = diag(C(q_hat), I)`, their rows and columns are zeroed and their
    /// variance set to `var` (rad^2), then `P = T' P_n T`. Zeroing a row and column of a PSD
    /// matrix keeps it PSD.
    fn reinit_nav_axes(&mut self, axes: [bool; 3], var: f64) {
        let mut t = Mat6::identity();
        t.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&math::na_mat(&math::to_dcm(&self.q)));
        let reinit = |p: &Mat6| {
            let mut pn = t * p * t.transpose();
            for (i, _) in axes.iter().enumerate().filter(|(_, on)| **on) {
                pn.row_mut(i).fill(0.0);
                pn.column_mut(i).fill(0.0);
                pn[(i, i)] = var;
            }
            // P = T' P_n T.
            symmetrized(&(t.transpose() * pn * t))
        };
        self.p = reinit(&self.p);
        if self.rep_apart {
            self.p_rep = reinit(&self.p_rep);
        }
        // The realigned axes lose their correlation with the residual too.
        let c = t.fixed_view::<3, 3>(0, 0).into_owned();
        let mut nav = c * self.p_xc.fixed_view::<3, 3>(0, 0);
        for (i, _) in axes.iter().enumerate().filter(|(_, on)| **on) {
            nav.row_mut(i).fill(0.0);
        }
        self.p_xc
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(c.transpose() * nav));
    }

    fn inject_rotation(&mut self, dtheta: &Vec3) {
        self.inject(&[dtheta[0], dtheta[1], dtheta[2], 0.0, 0.0, 0.0]);
    }
}

/// The heading innovation `z` (rad): the angle about Up from the horizontal part of
/// `v = C m` to that of `r`.
pub(super) fn heading_innovation(c: &Mat3, m: &Vec3, r: &Vec3) -> f64 {
    let v = math::mat_vec(c, m);
    (v[0] * r[1] - v[1] * r[0]).atan2(v[0] * r[0] + v[1] * r[1])
}

/// `H = [h_n' C, 0]` of the heading innovation, `h_n = [-r_z r_x, -r_z r_y, |r_h|^2] / |r_h|^2`.
pub(super) fn heading_h(c: &Mat3, r: &Vec3) -> [f64; 6] {
    let rh2 = r[0] * r[0] + r[1] * r[1];
    let h_n = [-r[2] * r[0] / rh2, -r[2] * r[1] / rh2, 1.0];
    let hb = math::mat_t_vec(c, &h_n);
    [hb[0], hb[1], hb[2], 0.0, 0.0, 0.0]
}

/// `H_c = [r_y, -r_x, 0] C / |r_h|^2`: the heading innovation's sensitivity to a field
/// error in the sensor axes (module doc, "The magnetometer's residual").
pub(super) fn heading_hc(c: &Mat3, r: &Vec3) -> SMatrix<f64, 1, 3> {
    let rh2 = r[0] * r[0] + r[1] * r[1];
    let row = math::mat_t_vec(c, &[r[1] / rh2, -r[0] / rh2, 0.0]);
    SMatrix::<f64, 1, 3>::new(row[0], row[1], row[2])
}

/// `H = [[y_hat x] 0]`.
pub(super) fn vector_h(y_hat: &Vec3) -> [[f64; 6]; 3] {
    let s = math::skew(y_hat);
    std::array::from_fn(|i| [s[i][0], s[i][1], s[i][2], 0.0, 0.0, 0.0])
}

fn diag3(v: f64) -> [[f64; 3]; 3] {
    [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, v]]
}

/// The Joseph form `(I - K H) P (I - K H)' + K R K'` for `H = [H_t 0]`, by blocks: with
/// `L = K H_t` (6 x 3), `A P = P - L P[0..3, :]` and `A P A' = A P - (A P)[:, 0..3] L'`
/// (two 6x3-by-3x6 products where the dense form takes two 6x6-by-6x6 ones). Equal to the
/// dense form up to rounding (tested below).
pub(super) fn joseph<const M: usize>(
    p: &Mat6,
    k: &SMatrix<f64, 6, M>,
    ht: &SMatrix<f64, M, 3>,
    r: &SMatrix<f64, M, M>,
) -> Mat6 {
    let l = k * ht;
    let ap = p - l * p.fixed_view::<3, 6>(0, 0);
    let apa = ap - ap.fixed_view::<6, 3>(0, 0) * l.transpose();
    apa + k * r * k.transpose()
}

/// The update of `P` and `P_xc` with the magnetometer's residual considered (module doc,
/// "The magnetometer's residual"), for any gain `K`; `hc = None`: the innovation does not
/// see the residual (the accelerometer).
pub(super) fn schmidt<const M: usize>(
    p: &Mat6,
    p_xc: &Mat6x3,
    k: &SMatrix<f64, 6, M>,
    ht: &SMatrix<f64, M, 3>,
    hc: Option<&SMatrix<f64, M, 3>>,
    r: &SMatrix<f64, M, M>,
    c_var: f64,
) -> (Mat6, Mat6x3) {
    // A P_xc = P_xc - K H_t P_xc[0..3, :].
    let a_pxc = p_xc - k * (ht * p_xc.fixed_view::<3, 3>(0, 0));
    match hc {
        None => (joseph(p, k, ht, r), a_pxc),
        Some(hc) => {
            let cross = a_pxc * hc.transpose() * k.transpose();
            let r_all = r + hc * hc.transpose() * c_var;
            let p = joseph(p, k, ht, &r_all) - cross - cross.transpose();
            (symmetrized(&p), a_pxc - k * hc * c_var)
        }
    }
}

/// The attitude block of the reset's `G`, `I - [dtheta/2 x]`.
fn reset_block(dtheta: &Vec3) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::identity() - math::na_vec(dtheta).cross_matrix() * 0.5
}

/// `G P G'`, `G = diag(I - [dtheta/2 x], I)`, symmetrised.
pub(super) fn reset_covariance(p: &Mat6, dtheta: &Vec3) -> Mat6 {
    let mut g = Mat6::identity();
    g.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&reset_block(dtheta));
    symmetrized(&(g * p * g.transpose()))
}
