//! Validation of the raw `[simulator]` parameters into a typed [`SimModel`] in SI units.
//!
//! Conversions use `crate::estimation::units`: N [rad/sqrt(s)] = arw_deg_per_sqrt_h * DEG_PER_SQRT_H,
//! B [rad/s] = bias_instability_deg_per_h * DEG_PER_H, K [rad/s/sqrt(s)] =
//! rrw_deg_per_h_per_sqrt_h * DEG_PER_H_PER_SQRT_H, Q [rad] = quantization_arcsec * ARCSEC.
//!
//! Correlations: R (white noise) and Q (drift) are N x N correlation matrices, the same on
//! every axis, axes independent. From scalars, R = (1 - rho_n) I + rho_n 1 1', which is PSD
//! iff rho_n is in [-1/(N-1), 1]; both ends (semi-definite) are accepted. Their lower
//! Cholesky factors (semi-definite tolerant) colour the draws:
//! `n = diag(N_i / sqrt(dt)) L_R w`, `w ~ N(0, I)`.
//!
//! Magnetic field in ENU from total intensity F, dip I (down positive) and declination D
//! (east positive): `m_n = F [cos I sin D, cos I cos D, -sin I]` (uT).

use super::noise::FlickerBank;
use super::params::{AxisParam, SimParams};
use crate::estimation::math::{self, Mat3, Quat, Vec3};
use crate::estimation::units::{
    ARCSEC, DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H, STANDARD_GRAVITY,
};
use vgyro_protocol::MAX_GYROS;

/// Largest count magnitude; `+-I16_FULL_SCALE` counts = full scale.
pub const I16_FULL_SCALE: f64 = 32767.0;
/// Temperature scale of the simulated board, degC per count (offset 0 degC).
pub const TEMP_SCALE_C_PER_COUNT: f64 = 0.01;

/// A rejected `[simulator]` value: `key` is the TOML path (e.g. `simulator.rho_b`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("invalid `{key}`: {reason}")]
pub struct SimParamError {
    pub key: String,
    pub reason: String,
}

pub(super) fn err<T>(
    key: impl Into<String>,
    reason: impl Into<String>,
) -> Result<T, SimParamError> {
    Err(SimParamError {
        key: key.into(),
        reason: reason.into(),
    })
}

/// Typed model of one gyro triad, SI.
#[derive(Clone, Debug, PartialEq)]
pub struct GyroModel {
    /// Nominal mounting M_i (rows: sensing axes in the body frame), from the caller.
    pub mounting: Mat3,
    /// Full scale, rad/s (32767 counts).
    pub full_scale_rad_s: f64,
    /// rad/s per count, exactly the f32 value sent in the descriptor.
    pub scale_rad_s_per_count: f64,
    /// ARW N, rad/sqrt(s).
    pub arw_rad_per_sqrt_s: f64,
    /// Bias instability B, rad/s.
    pub bias_instability_rad_s: f64,
    /// RRW K, rad/s/sqrt(s).
    pub rrw_rad_s_per_sqrt_s: f64,
    /// Angle quantization Q, rad (0 = off).
    pub quantization_rad: f64,
    /// Std of the turn-on bias, rad/s.
    pub turn_on_bias_std_rad_s: f64,
    /// Fixed bias added to the turn-on bias, rad/s, sensor axes.
    pub bias_offset_rad_s: Vec3,
    /// Std of the scale-factor error, dimensionless.
    pub scale_factor_std: f64,
    /// Std of the misalignment rotation vector, rad per axis.
    pub misalignment_std_rad: f64,
    /// Position relative to the centre of rotation, body frame, m.
    pub lever_arm_m: Vec3,
    /// Sampling instant relative to the frame's nominal instant, s.
    pub sample_offset_s: f64,
    /// A fixed bias temperature coefficient, rad/s per degC, sensor axes (else random).
    pub bias_temp_coeff_rad_s_per_c: Option<Vec3>,
    /// A fixed g-sensitivity matrix, rad/s per m/s^2 (else random).
    pub g_sensitivity_rad_s_per_m_s2: Option<Mat3>,
}

/// Typed motion profile, SI.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    Static,
    Steps(Vec<Step>),
    Sine {
        axis: Vec3,
        amplitude_rad_s: f64,
        frequency_hz: f64,
        phase_rad: f64,
    },
    /// Band-limited random rate; rms per body axis.
    Random {
        rms_rad_s: Vec3,
        /// Lower edge of the frequencies, Hz (0 for `random`).
        low_hz: f64,
        bandwidth_hz: f64,
        components: usize,
    },
}

/// A body rate `rate_rad_s` held on `[start_s, end_s)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub start_s: f64,
    pub end_s: f64,
    pub rate_rad_s: Vec3,
}

/// A body-frame vector added to a sensor reading on `[start_s, end_s)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Disturbance {
    pub start_s: f64,
    pub end_s: f64,
    pub value: Vec3,
}

impl Disturbance {
    pub fn active(&self, t: f64) -> bool {
        t >= self.start_s && t < self.end_s
    }
}

/// The validated simulator model (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct SimModel {
    /// The configured seed (`Simulator::new` takes the seed to use explicitly).
    pub seed: u64,
    pub n_gyros: usize,
    pub sample_rate_hz: f64,
    pub dt_s: f64,
    pub mag_divider: u8,
    pub t0_us: u32,
    pub board_id: u32,
    pub drop_probability: f64,
    pub gyros: Vec<GyroModel>,
    /// White-noise correlation matrix R and its lower Cholesky factor.
    pub r_corr: Vec<Vec<f64>>,
    pub l_white: Vec<Vec<f64>>,
    /// Drift correlation matrix Q and its lower Cholesky factor.
    pub q_corr: Vec<Vec<f64>>,
    pub l_drift: Vec<Vec<f64>>,
    /// The Gauss-Markov bank of the bias-instability model.
    pub flicker: FlickerBank,
    /// m/s^2 per count (the f32 value of the descriptor).
    pub accel_scale_m_s2_per_count: f64,
    /// Accelerometer noise, per-sample std, m/s^2.
    pub accel_noise_std_m_s2: f64,
    /// uT per count (the f32 value of the descriptor).
    pub mag_scale_ut_per_count: f64,
    /// Magnetometer noise, std per fresh sample, uT.
    pub mag_noise_std_ut: f64,
    /// Std per axis of the per-seed constant field error, uT.
    pub mag_residual_std_ut: f64,
    pub gravity_m_s2: f64,
    /// Local field in ENU, uT.
    pub mag_field_n_ut: Vec3,
    /// Initial attitude, body -> ENU.
    pub q0: Quat,
    pub temperature_c: f64,
    pub temperature_amplitude_c: f64,
    pub temperature_period_s: f64,
    pub motion: Motion,
    /// Linear accelerations, m/s^2, body frame.
    pub accel_bursts: Vec<Disturbance>,
    /// Extra magnetic fields, uT, body frame.
    pub mag_anomalies: Vec<Disturbance>,
    /// Platform effects (`effects.rs`): vibration, lever arm, timing, temperature and
    /// g-sensitivity, linear acceleration, outliers.
    pub effects: super::effects::Effects,
}

pub(super) fn finite(key: &str, v: f64) -> Result<f64, SimParamError> {
    if v.is_finite() {
        Ok(v)
    } else {
        err(key, format!("must be a finite number, got {v}"))
    }
}

pub(super) fn non_negative(key: &str, v: f64) -> Result<f64, SimParamError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        err(key, format!("must be finite and >= 0, got {v}"))
    }
}

pub(super) fn positive(key: &str, v: f64) -> Result<f64, SimParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        err(key, format!("must be finite and > 0, got {v}"))
    }
}

fn unit_vector(key: &str, v: [f64; 3]) -> Result<Vec3, SimParamError> {
    let n = math::norm(&v);
    if !(n.is_finite() && n > 0.0) {
        return err(key, format!("must be a finite non-zero vector, got {v:?}"));
    }
    Ok(math::scale(&v, 1.0 / n))
}

pub(super) fn axis(key: &str, a: &AxisParam) -> Result<Vec3, SimParamError> {
    match a {
        AxisParam::Vector(v) => unit_vector(key, *v),
        AxisParam::Name(s) => Ok(match s.as_str() {
            "x" | "+x" => [1.0, 0.0, 0.0],
            "y" | "+y" => [0.0, 1.0, 0.0],
            "z" | "+z" => [0.0, 0.0, 1.0],
            "-x" => [-1.0, 0.0, 0.0],
            "-y" => [0.0, -1.0, 0.0],
            "-z" => [0.0, 0.0, -1.0],
            other => {
                return err(
                    key,
                    format!("unknown axis {other:?} (use x, y, z, -x, -y, -z or a vector)"),
                )
            }
        }),
    }
}

/// Lower Cholesky factor of a symmetric positive semi-definite matrix; zero pivots
/// (within 1e-12) give zero columns. `Err(j)` names the first pivot that shows the
/// matrix is not PSD.
///
/// Not nalgebra's `Cholesky`, which refuses a zero pivot: a simulated array may have
/// perfectly correlated gyros (`rho = 1`, a singular but valid correlation matrix), whose
/// noise is drawn through this factor's zero columns. Run once per simulator, at
/// validation.
pub fn cholesky_psd(a: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, usize> {
    let n = a.len();
    let mut l = vec![vec![0.0; n]; n];
    for j in 0..n {
        let d = a[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
        if d < -1e-9 {
            return Err(j);
        }
        if d <= 1e-12 {
            for i in j + 1..n {
                let r = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
                if r.abs() > 1e-7 {
                    return Err(j);
                }
            }
            continue;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        for i in j + 1..n {
            let r = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            l[i][j] = r / ljj;
        }
    }
    Ok(l)
}

/// A correlation matrix and its lower Cholesky factor.
type CorrelationAndFactor = (Vec<Vec<f64>>, Vec<Vec<f64>>);

/// Correlation matrix from a scalar or a full matrix, with its Cholesky factor.
#[allow(clippy::needless_range_loop)] // symmetric-matrix checks read best indexed
fn correlation(
    key_rho: &str,
    key_mat: &str,
    rho: f64,
    mat: Option<&Vec<Vec<f64>>>,
    n: usize,
) -> Result<CorrelationAndFactor, SimParamError> {
    let r = match mat {
        Some(m) => {
            if m.len() != n || m.iter().any(|row| row.len() != n) {
                return err(
                    key_mat,
                    format!("must be a {n} x {n} matrix (N = {n} gyros)"),
                );
            }
            for i in 0..n {
                for j in 0..n {
                    let v = finite(key_mat, m[i][j])?;
                    if i == j && (v - 1.0).abs() > 1e-9 {
                        return err(key_mat, format!("diagonal [{i}][{i}] must be 1, got {v}"));
                    }
                    if (v - m[j][i]).abs() > 1e-9 {
                        return err(key_mat, format!("not symmetric at [{i}][{j}]"));
                    }
                    if v.abs() > 1.0 {
                        return err(
                            key_mat,
                            format!("entry [{i}][{j}] = {v} is outside [-1, 1]"),
                        );
                    }
                }
            }
            m.clone()
        }
        None => {
            let rho = finite(key_rho, rho)?;
            let lo = if n > 1 { -1.0 / (n as f64 - 1.0) } else { -1.0 };
            if rho < lo - 1e-12 || rho > 1.0 {
                return err(
                    key_rho,
                    format!("{rho} is outside [{lo}, 1] (PSD limit -1/(N-1) for N = {n})"),
                );
            }
            (0..n)
                .map(|i| (0..n).map(|j| if i == j { 1.0 } else { rho }).collect())
                .collect()
        }
    };
    let key = if mat.is_some() { key_mat } else { key_rho };
    let l = cholesky_psd(&r).or_else(|j| {
        err(
            key,
            format!("correlation matrix is not positive semi-definite (pivot {j})"),
        )
    })?;
    Ok((r, l))
}

impl SimParams {
    /// Checks every value and converts to SI. `mounting[i]` is gyro i's nominal mounting
    /// matrix M_i (rows: sensing axes in the body frame, each a unit vector).
    pub fn validate(&self, n_gyros: usize, mounting: &[Mat3]) -> Result<SimModel, SimParamError> {
        let p = self;
        if !(1..=MAX_GYROS).contains(&n_gyros) {
            return err("n_gyros", format!("{n_gyros} is outside 1..={MAX_GYROS}"));
        }
        if mounting.len() != n_gyros {
            return err(
                "mounting",
                format!("{} matrices given for {n_gyros} gyros", mounting.len()),
            );
        }
        for (i, m) in mounting.iter().enumerate() {
            for (r, row) in m.iter().enumerate() {
                let n = math::norm(row);
                if !(n.is_finite() && (n - 1.0).abs() < 1e-6) {
                    return err(
                        format!("mounting[{i}]"),
                        format!("row {r} is not a unit vector"),
                    );
                }
            }
        }
        let rate = positive("simulator.sample_rate_hz", p.sample_rate_hz)?;
        let mhz = rate * 1000.0;
        if rate > 1e6 || (mhz - mhz.round()).abs() > 1e-6 {
            return err(
                "simulator.sample_rate_hz",
                format!("{rate} must be <= 1e6 and a whole number of mHz"),
            );
        }
        let dt = 1.0 / rate;
        let mag_divider = match u8::try_from(p.mag_divider) {
            Ok(d) if d >= 1 => d,
            _ => {
                return err(
                    "simulator.mag_divider",
                    format!("{} is outside 1..=255", p.mag_divider),
                )
            }
        };
        let dp = p.drop_probability;
        if !(dp.is_finite() && (0.0..1.0).contains(&dp)) {
            return err(
                "simulator.drop_probability",
                format!("{dp} is outside [0, 1)"),
            );
        }

        let mut gyros = Vec::with_capacity(n_gyros);
        for m in mounting {
            let fs = positive("simulator.gyro_full_scale_deg_s", p.gyro_full_scale_deg_s)? * DEG;
            gyros.push(GyroModel {
                mounting: *m,
                full_scale_rad_s: fs,
                scale_rad_s_per_count: 0.0,
                arw_rad_per_sqrt_s: non_negative(
                    "simulator.arw_deg_per_sqrt_h",
                    p.arw_deg_per_sqrt_h,
                )? * DEG_PER_SQRT_H,
                bias_instability_rad_s: non_negative(
                    "simulator.bias_instability_deg_per_h",
                    p.bias_instability_deg_per_h,
                )? * DEG_PER_H,
                rrw_rad_s_per_sqrt_s: non_negative(
                    "simulator.rrw_deg_per_h_per_sqrt_h",
                    p.rrw_deg_per_h_per_sqrt_h,
                )? * DEG_PER_H_PER_SQRT_H,
                quantization_rad: non_negative(
                    "simulator.quantization_arcsec",
                    p.quantization_arcsec,
                )? * ARCSEC,
                turn_on_bias_std_rad_s: non_negative(
                    "simulator.turn_on_bias_deg_per_h",
                    p.turn_on_bias_deg_per_h,
                )? * DEG_PER_H,
                bias_offset_rad_s: [0.0; 3],
                scale_factor_std: non_negative("simulator.scale_factor_ppm", p.scale_factor_ppm)?
                    * 1e-6,
                misalignment_std_rad: non_negative(
                    "simulator.misalignment_mrad",
                    p.misalignment_mrad,
                )? * 1e-3,
                lever_arm_m: [0.0; 3],
                sample_offset_s: super::effects::offset_s(
                    "simulator.gyro_sample_offset_us",
                    p.gyro_sample_offset_us,
                    dt,
                )?,
                bias_temp_coeff_rad_s_per_c: None,
                g_sensitivity_rad_s_per_m_s2: None,
            });
        }
        let mut seen = [false; MAX_GYROS];
        for (k, o) in p.gyro.iter().enumerate() {
            let key = |name: &str| format!("simulator.gyro[{k}].{name}");
            if o.index >= n_gyros {
                return err(
                    key("index"),
                    format!("{} is not below N = {n_gyros}", o.index),
                );
            }
            if seen[o.index] {
                return err(
                    key("index"),
                    format!("gyro {} is overridden twice", o.index),
                );
            }
            seen[o.index] = true;
            let g = &mut gyros[o.index];
            if let Some(v) = o.gyro_full_scale_deg_s {
                g.full_scale_rad_s = positive(&key("gyro_full_scale_deg_s"), v)? * DEG;
            }
            if let Some(v) = o.arw_deg_per_sqrt_h {
                g.arw_rad_per_sqrt_s =
                    non_negative(&key("arw_deg_per_sqrt_h"), v)? * DEG_PER_SQRT_H;
            }
            if let Some(v) = o.bias_instability_deg_per_h {
                g.bias_instability_rad_s =
                    non_negative(&key("bias_instability_deg_per_h"), v)? * DEG_PER_H;
            }
            if let Some(v) = o.rrw_deg_per_h_per_sqrt_h {
                g.rrw_rad_s_per_sqrt_s =
                    non_negative(&key("rrw_deg_per_h_per_sqrt_h"), v)? * DEG_PER_H_PER_SQRT_H;
            }
            if let Some(v) = o.quantization_arcsec {
                g.quantization_rad = non_negative(&key("quantization_arcsec"), v)? * ARCSEC;
            }
            if let Some(v) = o.turn_on_bias_deg_per_h {
                g.turn_on_bias_std_rad_s =
                    non_negative(&key("turn_on_bias_deg_per_h"), v)? * DEG_PER_H;
            }
            if let Some(v) = o.scale_factor_ppm {
                g.scale_factor_std = non_negative(&key("scale_factor_ppm"), v)? * 1e-6;
            }
            if let Some(v) = o.misalignment_mrad {
                g.misalignment_std_rad = non_negative(&key("misalignment_mrad"), v)? * 1e-3;
            }
            if let Some(v) = o.bias_offset_deg_per_h {
                for c in v {
                    finite(&key("bias_offset_deg_per_h"), c)?;
                }
                g.bias_offset_rad_s = math::scale(&v, DEG_PER_H);
            }
            if let Some(v) = o.lever_arm_m {
                for c in v {
                    finite(&key("lever_arm_m"), c)?;
                }
                g.lever_arm_m = v;
            }
            if let Some(v) = o.sample_offset_us {
                g.sample_offset_s = super::effects::offset_s(&key("sample_offset_us"), v, dt)?;
            }
            if let Some(v) = o.bias_temp_coeff_deg_s_per_c {
                for c in v {
                    finite(&key("bias_temp_coeff_deg_s_per_c"), c)?;
                }
                g.bias_temp_coeff_rad_s_per_c = Some(math::scale(&v, DEG));
            }
            if let Some(m) = o.g_sensitivity_deg_s_per_g {
                let k = DEG / STANDARD_GRAVITY;
                let mut out = [[0.0; 3]; 3];
                for (r, row) in m.iter().enumerate() {
                    for (c, v) in row.iter().enumerate() {
                        out[r][c] = finite(&key("g_sensitivity_deg_s_per_g"), *v)? * k;
                    }
                }
                g.g_sensitivity_rad_s_per_m_s2 = Some(out);
            }
        }
        for g in &mut gyros {
            g.scale_rad_s_per_count = f64::from((g.full_scale_rad_s / I16_FULL_SCALE) as f32);
        }

        let (r_corr, l_white) = correlation(
            "simulator.rho_n",
            "simulator.r_corr",
            p.rho_n,
            p.r_corr.as_ref(),
            n_gyros,
        )?;
        let (q_corr, l_drift) = correlation(
            "simulator.rho_b",
            "simulator.q_corr",
            p.rho_b,
            p.q_corr.as_ref(),
            n_gyros,
        )?;

        let tau_min = positive(
            "simulator.bias_instability_tau_min_s",
            p.bias_instability_tau_min_s,
        )?;
        let tau_max = positive(
            "simulator.bias_instability_tau_max_s",
            p.bias_instability_tau_max_s,
        )?;
        if tau_min < dt {
            return err(
                "simulator.bias_instability_tau_min_s",
                format!("{tau_min} s is shorter than the sample period {dt} s"),
            );
        }
        if tau_max <= tau_min {
            return err(
                "simulator.bias_instability_tau_max_s",
                format!("{tau_max} s must exceed bias_instability_tau_min_s = {tau_min} s"),
            );
        }
        let any_flicker = gyros.iter().any(|g| g.bias_instability_rad_s > 0.0);
        let flicker = FlickerBank::new(tau_min, tau_max, any_flicker);

        let accel_fs =
            positive("simulator.accel_full_scale_g", p.accel_full_scale_g)? * STANDARD_GRAVITY;
        let mag_fs = positive("simulator.mag_full_scale_ut", p.mag_full_scale_ut)?;
        let accel_noise = non_negative(
            "simulator.accel_noise_ug_per_sqrt_hz",
            p.accel_noise_ug_per_sqrt_hz,
        )? * 1e-6
            * STANDARD_GRAVITY
            * rate.sqrt();
        let mag_noise = non_negative("simulator.mag_noise_ut", p.mag_noise_ut)?;
        let mag_residual = non_negative("simulator.mag_residual_ut", p.mag_residual_ut)?;

        let temp = finite("simulator.temperature_c", p.temperature_c)?;
        let temp_amp = non_negative(
            "simulator.temperature_amplitude_c",
            p.temperature_amplitude_c,
        )?;
        if (temp.abs() + temp_amp) / TEMP_SCALE_C_PER_COUNT > I16_FULL_SCALE {
            return err(
                "simulator.temperature_c",
                "temperature range exceeds +-327 degC",
            );
        }
        let temp_period = positive("simulator.temperature_period_s", p.temperature_period_s)?;

        let gravity = non_negative("simulator.gravity_m_s2", p.gravity_m_s2)?;
        let f = non_negative("simulator.mag_intensity_ut", p.mag_intensity_ut)?;
        let dip = finite("simulator.mag_dip_deg", p.mag_dip_deg)?;
        if dip.abs() > 90.0 {
            return err(
                "simulator.mag_dip_deg",
                format!("{dip} is outside [-90, 90]"),
            );
        }
        let decl = finite("simulator.mag_declination_deg", p.mag_declination_deg)? * DEG;
        let (dip, h) = (dip * DEG, f * (dip * DEG).cos());
        let mag_field_n_ut = [h * decl.sin(), h * decl.cos(), -f * dip.sin()];

        let q0 = math::from_euler_zyx(
            finite("simulator.initial_roll_deg", p.initial_roll_deg)? * DEG,
            finite("simulator.initial_pitch_deg", p.initial_pitch_deg)? * DEG,
            finite("simulator.initial_yaw_deg", p.initial_yaw_deg)? * DEG,
        );

        let motion = super::motion::validate_motion(&p.motion)?;
        let mut accel_bursts = Vec::new();
        for (k, b) in p.accel_burst.iter().enumerate() {
            let key = |name: &str| format!("simulator.accel_burst[{k}].{name}");
            let start = finite(&key("start_s"), b.start_s)?;
            let dur = non_negative(&key("duration_s"), b.duration_s)?;
            let mag = finite(&key("magnitude_m_s2"), b.magnitude_m_s2)?;
            let dir = unit_vector(&key("direction"), b.direction)?;
            accel_bursts.push(Disturbance {
                start_s: start,
                end_s: start + dur,
                value: math::scale(&dir, mag),
            });
        }
        let mut mag_anomalies = Vec::new();
        for (k, a) in p.mag_anomaly.iter().enumerate() {
            let key = |name: &str| format!("simulator.mag_anomaly[{k}].{name}");
            let start = finite(&key("start_s"), a.start_s)?;
            let dur = non_negative(&key("duration_s"), a.duration_s)?;
            for c in a.field_ut {
                finite(&key("field_ut"), c)?;
            }
            mag_anomalies.push(Disturbance {
                start_s: start,
                end_s: start + dur,
                value: a.field_ut,
            });
        }

        Ok(SimModel {
            seed: p.seed,
            n_gyros,
            sample_rate_hz: rate,
            dt_s: dt,
            mag_divider,
            t0_us: p.t0_us,
            board_id: p.board_id,
            drop_probability: dp,
            gyros,
            r_corr,
            l_white,
            q_corr,
            l_drift,
            flicker,
            accel_scale_m_s2_per_count: f64::from((accel_fs / I16_FULL_SCALE) as f32),
            accel_noise_std_m_s2: accel_noise,
            mag_scale_ut_per_count: f64::from((mag_fs / I16_FULL_SCALE) as f32),
            mag_noise_std_ut: mag_noise,
            mag_residual_std_ut: mag_residual,
            gravity_m_s2: gravity,
            mag_field_n_ut,
            q0,
            temperature_c: temp,
            temperature_amplitude_c: temp_amp,
            temperature_period_s: temp_period,
            motion,
            accel_bursts,
            mag_anomalies,
            effects: p.validate_effects(dt)?,
        })
    }
}
