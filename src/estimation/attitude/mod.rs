//! Second-level fusion: attitude and the virtual gyro's residual bias from the first
//! level's fused rate, the accelerometer and the magnetometer
//! (the project's filter notes, "Second level"). A pure multiplicative error-state
//! Kalman filter (MEKF): no I/O, no clocks; the caller passes `dt` from board time.
//!
//! # Conventions
//!
//! - Hamilton quaternion, scalar first `[w, x, y, z]`; `q` rotates body vectors into the
//!   navigation frame, `v_n = C(q) v_b`; navigation frame ENU (REP-103).
//! - Accelerometer at rest reads `+g` up: `y_a = C(q)' [0, 0, g]` (m/s^2).
//! - Field `m_n = F [cos I sin D, cos I cos D, -sin I]` (uT; dip `I` down positive,
//!   declination `D` east positive), the simulator's formula.
//! - Euler output ZYX, `C = Rz(yaw) Ry(pitch) Rx(roll)`, yaw counter-clockwise from East.
//!
//! # State and error
//!
//! Nominal `q_hat`, `b_hat` (rad/s); six error states `x = [dtheta (rad, body), db
//! (rad/s)]` with `q = q_hat (x) Exp(dtheta)` (a local, body-frame attitude error; the
//! note's error-quaternion vector part is `dtheta/2`) and `b = b_hat + db`. The virtual
//! gyro reads `omega_vg = omega + b + eta_v` with white `eta_v` (density `N_vg`,
//! rad/sqrt(s)) and `db/dt = eta_b` (density `K_vg`, rad/s/sqrt(s)).
//!
//! - prediction, its exact discretisation and `Q_d`: `filter.rs`;
//! - measurement models (`H = [[y_hat x] 0]`, the heading-only magnetometer), gates,
//!   Joseph update, injection and reset `G = I - [dtheta/2 x]` (applied), recovery:
//!   `update.rs`;
//! - the accelerometer's online noise estimate and the transported averages: `adapt.rs`;
//! - the body velocity fitted from the turns, whose centripetal acceleration `omega x v`
//!   is taken off the accelerometer's readings: `turns.rs`;
//! - TRIAD initialisation: `triad.rs`; settings and errors: `settings.rs`; outputs and
//!   flags: `output.rs`; quaternion and vector helpers: `estimation/math.rs` (nalgebra, shared with the simulator);
//!   6x6 algebra: nalgebra's `Matrix6`, `SMatrix` and `Cholesky` (on the stack); the gates' chi-square quantiles are
//!   [`crate::estimation::allan::chi2_quantile`].
//!
//! # Vibrating platforms: the accelerometer's noise is measured, not assumed
//!
//! On a quadrotor the specific force's norm has a std near 5 m/s^2 (rotor vibration), on a
//! vehicle or in a hand a few tenths to a few m/s^2; a fixed noise of 0.02 m/s^2 and a
//! 0.5 m/s^2 norm gate reject such an accelerometer in nearly every sample, and the tilt is
//! then the gyro's integral. With `accel_adaptive` (the default) the measurement noise is
//! estimated online by covariance matching (Mehra 1970, "On the identification of
//! variances and adaptive Kalman filtering", IEEE TAC 15:175-184; Mohamed & Schwarz 1999,
//! "Adaptive Kalman filtering for INS/GPS", J. Geodesy 73:193-203; the fading memory of
//! Sage & Husa 1969): the spread of the readings about their own mean carried along with
//! the gyro's rotation, with time constant `accel_noise_time_constant_s` (default 1 s),
//! which does not depend on the attitude estimate and so cannot feed back on its errors.
//! Its lag-1 correlation inflates the variance the update uses into the long-run one,
//! `s2 (1 + rho) / (1 - rho)` (Bayley & Hammersley 1946), so that time-correlated linear
//! acceleration is not averaged as if it were white. The gates stay for real outliers and
//! scale with the measured spread: one reading's norm (bursts), the transported mean's
//! norm (sustained linear acceleration, free fall), the chi-square test of the innovation.
//! Equations in `adapt.rs` and [`AttitudeFilter::update_accel`]. A turning vehicle's
//! centripetal acceleration is not noise and not an outlier: it is `omega x v`, with the
//! body velocity `v` fitted from how the readings vary with the rate (`turns.rs`) and
//! taken off each reading before any of this.
//!
//! # Start without rest, and absent sensors
//!
//! [`AttitudeFilter::step_sensors`] takes `Option`s: `None` is a sensor the board does not
//! have (or a sample without a reading), never a rejection. The automatic start averages
//! the accelerometer (and magnetometer) for `averaging_s`, carried along with the gyro, so
//! it holds during a manoeuvre, and gives the tilt a variance from the average's own
//! spread and from the part of its norm's mismatch with `g` that this spread does not
//! explain. Gyro + accelerometer + magnetometer: TRIAD. Gyro + accelerometer: yaw 0 with
//! the variance of an unknown angle, [`UNKNOWN_ANGLE_VAR`], flagged `YAW_UNOBSERVABLE`
//! for as long as no magnetometer aids. Gyro only: the identity with that variance on all
//! three axes, flagged `TILT_UNOBSERVABLE` and `YAW_UNOBSERVABLE`; the covariance grows
//! with the gyro's noise as the attitude is integrated.
//!
//! Both Jacobians (`Phi` by finite differences of the propagation of a perturbed state,
//! `H` by finite differences of the measurement function) are checked in this module's
//! tests.
//!
//! # Use
//!
//! ```text
//! let mut f = AttitudeFilter::new(AttitudeSettings::DEFAULT)?;
//! f.init_triad(accel_mean, mag_mean)?;             // or set_attitude(q), or let step() average
//! loop { let out = f.step_sensors(dt, omega_vg, accel_if_present, mag_if_fresh); }
//! ```
//!
//! Every rejection raises a bit in [`AttitudeFlags`] and bumps a counter in
//! [`AttitudeCounters`]; NaN or zero vectors are rejected, never propagated; an absent
//! sensor raises nothing but the `*_UNOBSERVABLE` flag of what it would have observed.

mod adapt;
mod filter;
mod output;

mod settings;
mod triad;
mod turns;
mod update;

pub use filter::{AttitudeFilter, Mat6, UNAIDED_AFTER_S, UNKNOWN_ANGLE_VAR};
pub use output::{AttitudeCounters, AttitudeFlags, AttitudeOutput, UpdateOutcome};
pub use settings::{AttitudeError, AttitudeSettings, InitialAttitude, TRIAD_MIN_ANGLE_DEG};

#[cfg(test)]
mod jacobian_tests;
