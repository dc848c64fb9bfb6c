//! Steady-state analysis of the aligned per-axis filter at sample period dt: what the
//! virtual gyro can deliver, and at what bandwidth (Bayard and Ploen; `docs/MODELS.md`, "First level").
//!
//! Reduction. With `s = b + 1 omega` (the N "apparent biases") the per-axis model is
//! `s_{k+1} = s_k + w_s`, `z = s + v`, with `Q_s = dt (Q_b + q_omega 1 1')`, `R_d = R / dt`:
//! fully observed, so its prior covariance `P` solves the N x N DARE
//! `P = P (I + R_d^-1 P)^-1 + Q_s`, found by the structure-preserving doubling algorithm
//! (quadratic convergence, even for the slow differential-bias modes). The common mode is
//! the unobservable direction of the original filter: its `P_omega,omega` grows without
//! bound, but the gain does not. In steady state (derived from the omega-s cross covariance
//! recursion `C = C S^-1 R_d + dt q_omega 1'`):
//!
//! ```text
//! S = P + R_d,  K_s = P S^-1,  K_omega = dt q_omega 1' P^-1,  K_b = K_s - 1 K_omega
//! growth of P_omega,omega per step = dt q_omega - K_omega S K_omega'
//! ```
//!
//! That difference cancels badly when q_omega >> q_v, so the growth is evaluated from the
//! closed loop instead: the error `T b - (1 - H) omega` of random-walk inputs grows at
//! `T(1) Q_b T(1)' + (1 - H(1))^2 q_omega` per second (asymptotically exact).
//!
//! Closed loop, fused output vs measurements: `T(zeta) = K_omega (I - A zeta^-1)^-1`,
//! `A = I - K_s`. A true rate common to all gyros gives `H(zeta) = T(zeta) 1`; DC gain
//! `H(1) = K_omega K_s^-1 1`. The -3 dB bandwidth is the lowest frequency where
//! `|H(e^{j w dt})| = |H(1)| / sqrt(2)` (relative to DC, so a DC gain below one is reported
//! separately). Equivalent output ARW: `sqrt(T(1) R T(1)')` (white density at DC, rad/sqrt(s));
//! referred to the input it is divided by the DC gain. White part of the rate error:
//! `sqrt(K_omega X K_omega')`, `X = A X A' + R_d` (the response to the white noise alone).
//! RRW of the virtual gyro (output drift on a static truth): `sqrt(T(1) Q_b T(1)')`; referred
//! to the input (divided by the DC gain) it equals the OLC floor `sqrt(1 / (1' Q_b^-1 1))`.
//!
//! Growth of `P_omega,omega`: it is the error variance, so it holds the scaled common-mode
//! drift `g beta` *and* the under-tracking `(1 - g) omega` of the random-walk rate, with
//! `g = q_omega / (q_omega + q_v)`, `q_v = 1 / (1' Q_b^-1 1)`: growth `= g^2 q_v + (1-g)^2
//! q_omega = q_omega q_v / (q_omega + q_v)`, which tends to the drift floor `q_v` only when
//! `q_omega >> q_v` (tested, also for unequal gyros).
//!
//! Improvement factors (reference / virtual gyro, > 1 is better): drift in RRW; white noise
//! "at equal bandwidth", meaning the reference is passed through a filter with the same
//! DC-normalised transfer function as the fused output, so the ratio of output white-noise
//! std equals the ratio of input-referred DC densities `N_ref / (ARW_out / DC gain)`.
//! References: the best single gyro (smallest N_i resp. K_i), the plain average, the OLC.

use serde::Serialize;

use super::error::FusionError;
use super::kalman::check_q_omega;
use nalgebra::Complex;

use super::matrix::{complex_solve, Mat};
use super::noise::{ArrayNoise, RateModel};
use super::olc::{optimal_weights, DEFAULT_TIKHONOV};

/// DC-gain deviation from 1 above which `Analysis::dc_gain_warning` is set (0.1 %).
pub const DC_GAIN_TOLERANCE: f64 = 1e-3;

/// Improvement factors of the fused output over reference estimators (ratio > 1: better).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Improvement {
    /// RRW ratio vs the best single gyro (`None` if the fused drift is zero).
    pub drift_vs_single: Option<f64>,
    pub drift_vs_average: Option<f64>,
    pub drift_vs_olc: Option<f64>,
    /// White-noise ratio at equal bandwidth (module doc) vs the best single gyro.
    pub white_vs_single: f64,
    pub white_vs_average: f64,
    pub white_vs_olc: f64,
}

/// The steady-state performance of the aligned per-axis filter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Analysis {
    pub n_gyros: usize,
    pub dt_s: f64,
    pub q_omega_rad2_per_s3: f64,
    /// Omega row of the steady-state gain (one entry per gyro).
    pub gain_rate_row: Vec<f64>,
    /// Bias rows of the gain, N x N row-major.
    pub gain_bias: Vec<f64>,
    /// Growth of P_omega,omega, (rad/s)^2 per second (the fused drift intensity).
    pub p_omega_growth_rad2_per_s3: f64,
    /// `1 / (1' Q_b^-1 1)` via the OLC weights, for comparison, (rad/s)^2/s.
    pub drift_floor_rad2_per_s3: f64,
    /// Std of the fused rate's response to the white noise alone, rad/s.
    pub rate_error_std_white_rad_per_s: f64,
    /// Output white-noise density at DC, rad/sqrt(s).
    pub arw_rad_per_sqrt_s: f64,
    /// The same referred to the input (divided by the DC gain), rad/sqrt(s).
    pub arw_input_referred_rad_per_sqrt_s: f64,
    /// Output drift for a static truth, `sqrt(T(1) Q_b T(1)')`, rad/s/sqrt(s).
    pub rrw_rad_per_s_per_sqrt_s: f64,
    /// The same referred to the input (divided by the DC gain), rad/s/sqrt(s).
    pub rrw_input_referred_rad_per_s_per_sqrt_s: f64,
    /// -3 dB bandwidth of the fused output relative to its DC gain; `None` if above Nyquist.
    pub bandwidth_hz: Option<f64>,
    /// Gain of the fused output for a constant true rate.
    pub dc_gain: f64,
    pub improvement: Improvement,
    /// Set when |DC gain - 1| > `DC_GAIN_TOLERANCE`: a message for the operator.
    pub dc_gain_warning: Option<String>,
}

/// Steady-state matrices of the reduced model.
struct Steady {
    n: usize,
    k_s: Mat,
    k_om: Vec<f64>,
}

fn riccati_err(reason: &'static str) -> FusionError {
    FusionError::Riccati { reason }
}

fn check_dt(dt: f64) -> Result<(), FusionError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(FusionError::NotPositive {
            param: "dt",
            value: dt,
        })
    }
}

/// The prior covariance `P` of the fully observed random walk `s_{k+1} = s_k + w`,
/// `z = s + v` (`Q_s`, `R_d`): `P = P (I + R_d^-1 P)^-1 + Q_s` by structure-preserving
/// doubling.
fn dare(r_d: &Mat, q_s: Mat) -> Result<Mat, FusionError> {
    let n = r_d.rows();
    let eye = Mat::identity(n);
    let mut a = eye.clone();
    let mut g = r_d.inverse().ok_or(riccati_err("R_d singular"))?;
    let mut h = q_s;
    let mut converged = false;
    for _ in 0..200 {
        let w = eye.add_scaled(1.0, &g.mul(&h));
        let winv = w.inverse().ok_or(riccati_err("doubling step singular"))?;
        let a_w = a.mul(&winv);
        let a1 = a_w.mul(&a);
        let g1 = g
            .add_scaled(1.0, &a_w.mul(&g).mul(&a.transpose()))
            .symmetrized();
        let h1 = h
            .add_scaled(1.0, &a.transpose().mul(&h).mul(&winv).mul(&a))
            .symmetrized();
        let change = h1.add_scaled(-1.0, &h).max_abs();
        let done = change <= 1e-15 * h1.max_abs() || a1.max_abs() < 1e-30;
        a = a1;
        g = g1;
        h = h1;
        if done {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(riccati_err("doubling did not converge"));
    }
    Ok(h)
}

/// The reduced DARE's `K_s = P (P + R_d)^-1` and `P^-1` (P checked positive definite).
fn gains(r_d: &Mat, q_s: Mat) -> Result<(Mat, Mat), FusionError> {
    let p = dare(r_d, q_s)?;
    let sinv = p
        .add_scaled(1.0, r_d)
        .inverse()
        .ok_or(riccati_err("innovation covariance singular"))?;
    let pinv = p
        .cholesky()
        .and_then(|_| p.inverse())
        .ok_or(riccati_err("prior covariance not positive definite"))?;
    Ok((p.mul(&sinv), pinv))
}

/// Solves the reduced DARE by doubling and derives the gains.
fn steady_state(noise: &ArrayNoise, q_omega: f64, dt: f64) -> Result<Steady, FusionError> {
    let n = noise.n();
    let r_d = noise.r().scaled(1.0 / dt);
    let mut q_s = noise.q_b().scaled(dt);
    for i in 0..n {
        for j in 0..n {
            q_s[(i, j)] += dt * q_omega;
        }
    }
    let (k_s, pinv) = gains(&r_d, q_s)?;
    let k_om: Vec<f64> = (0..n)
        .map(|j| dt * q_omega * (0..n).map(|i| pinv[(i, j)]).sum::<f64>())
        .collect();
    Ok(Steady { n, k_s, k_om })
}

impl Steady {
    /// `H(e^{j theta})` for a true rate common to all gyros.
    fn response(&self, theta: f64) -> Option<Complex<f64>> {
        let n = self.n;
        let (c, si) = (theta.cos(), -theta.sin());
        // X = I - A e^{-j theta}, A = I - K_s
        let mut x = vec![Complex::default(); n * n];
        for i in 0..n {
            for j in 0..n {
                let aij = if i == j { 1.0 } else { 0.0 } - self.k_s[(i, j)];
                let d = if i == j { 1.0 } else { 0.0 };
                x[i * n + j] = Complex::new(d - aij * c, -aij * si);
            }
        }
        let v = complex_solve(&x, &vec![Complex::new(1.0, 0.0); n], n)?;
        let (mut re, mut im) = (0.0, 0.0);
        for (k, vi) in self.k_om.iter().zip(&v) {
            re += k * vi.re;
            im += k * vi.im;
        }
        Some(Complex::new(re, im))
    }

    /// `T(1) = K_omega K_s^-1` and the DC gain `T(1) 1`.
    fn dc(&self) -> Result<(Vec<f64>, f64), FusionError> {
        let ksinv = self.k_s.inverse().ok_or(riccati_err("K_s singular"))?;
        let n = self.n;
        let t1: Vec<f64> = (0..n)
            .map(|j| (0..n).map(|i| self.k_om[i] * ksinv[(i, j)]).sum())
            .collect();
        let g = t1.iter().sum();
        Ok((t1, g))
    }

    /// Lowest frequency (Hz) where |H| falls to |H(1)|/sqrt(2); `None` below Nyquist.
    fn bandwidth(&self, dt: f64, dc: f64) -> Option<f64> {
        let target = dc.abs() / std::f64::consts::SQRT_2;
        first_below(dt, |th| self.response(th).map(|h| h.norm() < target))
    }

    /// `K_omega X K_omega'`, `X = A X A' + R_d` (Smith doubling).
    fn white_variance(&self, r_d: &Mat) -> Result<f64, FusionError> {
        let n = self.n;
        let mut a = Mat::identity(n).add_scaled(-1.0, &self.k_s);
        let mut x = r_d.clone();
        for _ in 0..200 {
            x = x.add_scaled(1.0, &a.mul(&x).mul(&a.transpose()));
            a = a.mul(&a);
            if a.max_abs() < 1e-17 {
                let mut v = 0.0;
                for i in 0..n {
                    for j in 0..n {
                        v += self.k_om[i] * x[(i, j)] * self.k_om[j];
                    }
                }
                return Ok(v);
            }
        }
        Err(riccati_err(
            "closed loop not stable (Lyapunov doubling diverged)",
        ))
    }
}

fn ratio(reference: f64, fused: f64) -> Option<f64> {
    (fused > 0.0).then(|| reference / fused)
}

impl Analysis {
    /// Analyses the aligned per-axis filter for `noise`, `q_omega` [(rad/s)^2/s], `dt` [s].
    pub fn compute(noise: &ArrayNoise, q_omega: f64, dt: f64) -> Result<Self, FusionError> {
        check_q_omega(q_omega)?;
        check_dt(dt)?;
        let st = steady_state(noise, q_omega, dt)?;
        let n = st.n;
        let (t1, dc_gain) = st.dc()?;
        // Error growth = T(1) Q_b T(1)' + (1 - g)^2 q_omega (module doc), free of the
        // cancellation in dt q_omega - K_omega S K_omega' when q_omega >> q_v.
        let growth = noise.q_b().quad(&t1) + (1.0 - dc_gain).powi(2) * q_omega;
        let r_d = noise.r().scaled(1.0 / dt);
        let white = st.white_variance(&r_d)?.max(0.0).sqrt();
        let arw = noise.r().quad(&t1).max(0.0).sqrt();
        let arw_in = arw / dc_gain;
        let bandwidth_hz = st.bandwidth(dt, dc_gain);

        let c = optimal_weights(noise, DEFAULT_TIKHONOV)?;
        let avg = vec![1.0 / n as f64; n];
        let floor = noise.q_b().quad(&c);
        let rrw = noise.q_b().quad(&t1).max(0.0).sqrt();
        let rrw_in = rrw / dc_gain;
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        let improvement = Improvement {
            drift_vs_single: ratio(min(noise.rrw()), rrw_in),
            drift_vs_average: ratio(noise.q_b().quad(&avg).sqrt(), rrw_in),
            drift_vs_olc: ratio(floor.sqrt(), rrw_in),
            white_vs_single: min(noise.arw()) / arw_in,
            white_vs_average: noise.r().quad(&avg).sqrt() / arw_in,
            white_vs_olc: noise.r().quad(&c).sqrt() / arw_in,
        };
        let dc_gain_warning = ((dc_gain - 1.0).abs() > DC_GAIN_TOLERANCE).then(|| {
            format!(
                "virtual-gyro DC gain is {dc_gain:.6} ({:+.3} %): q_omega = {q_omega:.3e} \
                 (rad/s)^2/s is small against the common-mode bias drift {floor:.3e} \
                 (rad/s)^2/s, so every constant rate, bias and drift is scaled by this factor \
                 and static data look better than they are; raise q_omega or the bandwidth",
                (dc_gain - 1.0) * 100.0
            )
        });
        let mut gain_bias = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                gain_bias.push(st.k_s[(i, j)] - st.k_om[j]);
            }
        }
        Ok(Self {
            n_gyros: n,
            dt_s: dt,
            q_omega_rad2_per_s3: q_omega,
            gain_rate_row: st.k_om.clone(),
            gain_bias,
            p_omega_growth_rad2_per_s3: growth,
            drift_floor_rad2_per_s3: floor,
            rate_error_std_white_rad_per_s: white,
            arw_rad_per_sqrt_s: arw,
            arw_input_referred_rad_per_sqrt_s: arw_in,
            rrw_rad_per_s_per_sqrt_s: rrw,
            rrw_input_referred_rad_per_s_per_sqrt_s: rrw_in,
            bandwidth_hz,
            dc_gain,
            improvement,
            dc_gain_warning,
        })
    }
}

/// The error of the aligned filter designed for one noise model when the gyros follow
/// another (e.g. the start-up model against the truth, or a retuned one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorUnderTruth {
    /// Variance of the fused rate's response to the true white noise, (rad/s)^2:
    /// `K_omega X K_omega'`, `X = A X A' + R_true / dt`.
    pub white_var_rad2_per_s2: f64,
    /// Intensity of the fused output's drift on a static truth, `T(1) Q_b,true T(1)'`,
    /// (rad/s)^2/s.
    pub drift_rad2_per_s3: f64,
    /// DC gain and -3 dB bandwidth of the design (they do not depend on the truth).
    pub dc_gain: f64,
    pub bandwidth_hz: Option<f64>,
}

impl ErrorUnderTruth {
    /// Error of the filter designed for `model` with `q_omega` at `dt` under `truth`
    /// (same gyro count).
    pub fn compute(
        model: &ArrayNoise,
        q_omega: f64,
        dt: f64,
        truth: &ArrayNoise,
    ) -> Result<Self, FusionError> {
        check_q_omega(q_omega)?;
        check_dt(dt)?;
        if truth.n() != model.n() {
            return Err(FusionError::Length {
                param: "truth",
                expected: model.n(),
                got: truth.n(),
            });
        }
        let st = steady_state(model, q_omega, dt)?;
        let (t1, dc_gain) = st.dc()?;
        let white = st.white_variance(&truth.r().scaled(1.0 / dt))?;
        Ok(Self {
            white_var_rad2_per_s2: white.max(0.0),
            drift_rad2_per_s3: truth.q_b().quad(&t1).max(0.0),
            dc_gain,
            bandwidth_hz: st.bandwidth(dt, dc_gain),
        })
    }
}

/// Bandwidth of the fused output for a given `q_omega`, or `None` above Nyquist.
fn bandwidth_for(noise: &ArrayNoise, q_omega: f64, dt: f64) -> Result<Option<f64>, FusionError> {
    let st = steady_state(noise, q_omega, dt)?;
    let (_, dc) = st.dc()?;
    Ok(st.bandwidth(dt, dc))
}

impl RateModel {
    /// `q_omega` [(rad/s)^2/s] for this model at sample period `dt`.
    ///
    /// `BandwidthHz(f_c)`: closed form for identical equicorrelated gyros (continuous time)
    /// `q_omega = (2 pi f_c N_eff)^2 - q_beta`, `N_eff^2 = N^2 (1 + (N-1) rho_n) / N`,
    /// `q_beta = K^2 (1 + (N-1) rho_b) / N`, used as the starting point (for general arrays
    /// with `N_eff^2 = 1 / (1' R^-1 1)`, `q_beta = 1 / (1' Q_b^-1 1)`); then `q_omega` is solved
    /// by bisection in log q so that the discrete filter's -3 dB bandwidth
    /// (`Analysis::bandwidth_hz`) equals `f_c` to 1e-9 relative. Errors if `f_c` is below the
    /// drift floor (the bandwidth as q_omega -> 0) or not reachable below Nyquist.
    pub fn resolve(&self, noise: &ArrayNoise, dt: f64) -> Result<f64, FusionError> {
        check_dt(dt)?;
        match *self {
            RateModel::QOmega(q) => {
                check_q_omega(q)?;
                Ok(q)
            }
            RateModel::BandwidthHz(f_c) => {
                if !(f_c.is_finite() && f_c > 0.0) {
                    return Err(FusionError::NotPositive {
                        param: "bandwidth_hz",
                        value: f_c,
                    });
                }
                let rinv = noise.r().inverse().ok_or(riccati_err("R singular"))?;
                let n_eff2 = 1.0 / rinv.as_slice().iter().sum::<f64>();
                let c = optimal_weights(noise, DEFAULT_TIKHONOV)?;
                let q_beta = noise.q_b().quad(&c);
                let w = 2.0 * std::f64::consts::PI * f_c;
                let scale = w * w * n_eff2;
                let guess = (scale - q_beta).max(1e-6 * scale);
                let bw = |q: f64| bandwidth_for(noise, q, dt);
                // Bandwidth grows with q_omega; `None` (above Nyquist) counts as +infinity.
                let below =
                    |q: f64| -> Result<bool, FusionError> { Ok(bw(q)?.is_some_and(|b| b < f_c)) };
                let mut hi = guess;
                for _ in 0..60 {
                    if !below(hi)? {
                        break;
                    }
                    hi *= 4.0;
                }
                let q_floor = 1e-12 * scale;
                let mut lo = guess;
                while !below(lo)? {
                    if lo <= q_floor {
                        return Err(FusionError::BandwidthBelowFloor {
                            requested_hz: f_c,
                            floor_hz: bw(lo)?.unwrap_or(f64::INFINITY),
                        });
                    }
                    lo = (lo / 4.0).max(q_floor);
                }
                let q = bisect_log(lo, hi, 1e-12, 200, below)?;
                match bw(q)? {
                    Some(b) if (b / f_c - 1.0).abs() < 1e-6 => Ok(q),
                    _ => Err(FusionError::BandwidthTooHigh {
                        requested_hz: f_c,
                        max_hz: bw(lo)?.unwrap_or(0.0),
                        dt,
                    }),
                }
            }
        }
    }
}

/// Steady state of the stacked filter (general mounting, `stacked.rs`), reduced as the
/// aligned one: with the 3N apparent biases `s = b + M omega` (`M`: 3N x 3, rows = each
/// gyro's sensing axes in the body frame), `Q_s = dt (Q_b (x) I_3 + q_omega M M')`,
/// `R_d = R (x) I_3 / dt` (channel `3 i + a`), `P` from the same DARE, `K_s = P S^-1` and
/// `K_omega = dt q_omega M' P^-1` (3 x 3N). The fused rate's response to a true body rate
/// is the 3 x 3 `H(zeta) = K_omega (I - A zeta^-1)^-1 M`, `A = I - K_s`; per body axis c the
/// DC gain is `H_cc(1)` and the -3 dB bandwidth the lowest frequency where `|H_cc| =
/// |H_cc(1)| / sqrt(2)`. With every `M_i = I` this is the aligned analysis on each axis
/// (tested).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StackedResponse {
    pub q_omega_rad2_per_s3: f64,
    /// Per body axis x, y, z: DC gain and -3 dB bandwidth (`None` above Nyquist).
    pub dc_gain: [f64; 3],
    pub bandwidth_hz: [Option<f64>; 3],
}

struct StackedSteady {
    n: usize,
    k_s: Mat,
    /// 3 x 3N.
    k_om: Mat,
    m: Mat,
}

fn stacked_steady(
    noise: &ArrayNoise,
    mounting: &[[[f64; 3]; 3]],
    q_omega: f64,
    dt: f64,
) -> Result<StackedSteady, FusionError> {
    let g = noise.n();
    if mounting.len() != g {
        return Err(FusionError::Length {
            param: "mounting",
            expected: g,
            got: mounting.len(),
        });
    }
    let n = 3 * g;
    let mut m = Mat::zeros(n, 3);
    for (i, mi) in mounting.iter().enumerate() {
        for a in 0..3 {
            for c in 0..3 {
                m[(3 * i + a, c)] = mi[a][c];
            }
        }
    }
    let (r, qb) = (noise.r(), noise.q_b());
    let mut r_d = Mat::zeros(n, n);
    let mut q_s = m.mul(&m.transpose()).scaled(dt * q_omega);
    for i in 0..g {
        for j in 0..g {
            for a in 0..3 {
                r_d[(3 * i + a, 3 * j + a)] = r[(i, j)] / dt;
                q_s[(3 * i + a, 3 * j + a)] += dt * qb[(i, j)];
            }
        }
    }
    let (k_s, pinv) = gains(&r_d, q_s)?;
    let k_om = m.transpose().mul(&pinv).scaled(dt * q_omega);
    Ok(StackedSteady { n, k_s, k_om, m })
}

impl StackedSteady {
    /// `H_cc(e^{j theta})`.
    fn response(&self, theta: f64, c: usize) -> Option<Complex<f64>> {
        let n = self.n;
        let (co, si) = (theta.cos(), -theta.sin());
        let mut x = vec![Complex::default(); n * n];
        for i in 0..n {
            for j in 0..n {
                let d = if i == j { 1.0 } else { 0.0 };
                let aij = d - self.k_s[(i, j)];
                x[i * n + j] = Complex::new(d - aij * co, -aij * si);
            }
        }
        let b: Vec<Complex<f64>> = (0..n).map(|i| Complex::new(self.m[(i, c)], 0.0)).collect();
        let v = complex_solve(&x, &b, n)?;
        let (mut re, mut im) = (0.0, 0.0);
        for (k, vi) in v.iter().enumerate() {
            re += self.k_om[(c, k)] * vi.re;
            im += self.k_om[(c, k)] * vi.im;
        }
        Some(Complex::new(re, im))
    }

    /// Per axis: DC gain `K_omega K_s^-1 M` (diagonal) and the -3 dB bandwidth.
    fn axes(&self, dt: f64) -> Result<([f64; 3], [Option<f64>; 3]), FusionError> {
        let ksinv = self.k_s.inverse().ok_or(riccati_err("K_s singular"))?;
        let h1 = self.k_om.mul(&ksinv).mul(&self.m);
        let dc = [0, 1, 2].map(|c| h1[(c, c)]);
        let mut bw = [None; 3];
        for c in 0..3 {
            let target = dc[c].abs() / std::f64::consts::SQRT_2;
            bw[c] = first_below(dt, |th| self.response(th, c).map(|h| h.norm() < target));
        }
        Ok((dc, bw))
    }
}

/// Lowest frequency, Hz, where `below(theta)` turns true (log scan from 1e-9 rad/sample
/// to pi, then bisection); `None` if it never does below Nyquist or a solve fails.
fn first_below(dt: f64, below: impl Fn(f64) -> Option<bool>) -> Option<f64> {
    let steps = 200;
    let (lo_exp, hi_exp) = (-9.0f64, std::f64::consts::PI.log10());
    let mut prev = 10f64.powf(lo_exp);
    if below(prev)? {
        return Some(prev / (2.0 * std::f64::consts::PI * dt));
    }
    for k in 1..=steps {
        let th = 10f64.powf(lo_exp + (hi_exp - lo_exp) * k as f64 / steps as f64);
        if below(th)? {
            let (mut lo, mut hi) = (prev, th);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if below(mid)? {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(0.5 * (lo + hi) / (2.0 * std::f64::consts::PI * dt));
        }
        prev = th;
    }
    None
}

impl StackedResponse {
    /// The stacked filter's response for `noise`, `mounting`, `q_omega` at `dt`.
    pub fn compute(
        noise: &ArrayNoise,
        mounting: &[[[f64; 3]; 3]],
        q_omega: f64,
        dt: f64,
    ) -> Result<Self, FusionError> {
        check_q_omega(q_omega)?;
        check_dt(dt)?;
        let st = stacked_steady(noise, mounting, q_omega, dt)?;
        let (dc_gain, bandwidth_hz) = st.axes(dt)?;
        Ok(Self {
            q_omega_rad2_per_s3: q_omega,
            dc_gain,
            bandwidth_hz,
        })
    }

    /// The slowest axis's bandwidth (`None` if every axis is above Nyquist).
    pub fn min_bandwidth_hz(&self) -> Option<f64> {
        self.bandwidth_hz.iter().flatten().copied().reduce(f64::min)
    }

    /// The DC gain farthest from 1.
    pub fn worst_dc_gain(&self) -> f64 {
        self.dc_gain
            .into_iter()
            .max_by(|a, b| (a - 1.0).abs().total_cmp(&(b - 1.0).abs()))
            .unwrap_or(f64::NAN)
    }

    /// `q_omega` for which the slowest body axis of the stacked filter has the -3 dB
    /// bandwidth `f_c` (to 1e-6 relative): bisection in log q from the aligned solution.
    pub fn solve(
        noise: &ArrayNoise,
        mounting: &[[[f64; 3]; 3]],
        f_c: f64,
        dt: f64,
    ) -> Result<f64, FusionError> {
        check_dt(dt)?;
        let guess = RateModel::BandwidthHz(f_c).resolve(noise, dt)?;
        let bw = |q: f64| -> Result<Option<f64>, FusionError> {
            Ok(Self::compute(noise, mounting, q, dt)?.min_bandwidth_hz())
        };
        // Below f_c <=> some axis is already under -3 dB at f_c (the response falls
        // monotonically through its -3 dB point): one DARE and three solves per step.
        let theta = 2.0 * std::f64::consts::PI * f_c * dt;
        let below = |q: f64| -> Result<bool, FusionError> {
            check_q_omega(q)?;
            let st = stacked_steady(noise, mounting, q, dt)?;
            let ksinv = st.k_s.inverse().ok_or(riccati_err("K_s singular"))?;
            let h1 = st.k_om.mul(&ksinv).mul(&st.m);
            for c in 0..3 {
                let h = st
                    .response(theta, c)
                    .ok_or(riccati_err("frequency response singular"))?;
                if h.norm() < h1[(c, c)].abs() / std::f64::consts::SQRT_2 {
                    return Ok(true);
                }
            }
            Ok(false)
        };
        let (mut lo, mut hi) = (guess, guess);
        for _ in 0..40 {
            if below(lo)? {
                break;
            }
            lo /= 4.0;
        }
        for _ in 0..40 {
            if !below(hi)? {
                break;
            }
            hi *= 4.0;
        }
        if !below(lo)? || below(hi)? {
            return Err(FusionError::BandwidthTooHigh {
                requested_hz: f_c,
                max_hz: bw(hi)?.unwrap_or(0.0),
                dt,
            });
        }
        bisect_log(lo, hi, 1e-6, 100, below)
    }
}

/// Geometric bisection of `[lo, hi]` (`below(lo)` true, `below(hi)` false) until
/// `hi / lo - 1 < rel` or `max_iter` steps: the crossing point.
fn bisect_log(
    mut lo: f64,
    mut hi: f64,
    rel: f64,
    max_iter: usize,
    below: impl Fn(f64) -> Result<bool, FusionError>,
) -> Result<f64, FusionError> {
    for _ in 0..max_iter {
        let mid = (lo * hi).sqrt();
        if below(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi / lo - 1.0 < rel {
            break;
        }
    }
    Ok((lo * hi).sqrt())
}
