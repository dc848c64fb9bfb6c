//! Platform effects of the simulated board (issue 14): what makes a real platform's
//! sensors differ from a rate table's. All off by default; with all off the simulator
//! takes the same draws, in the same order, as before they existed (they draw from their
//! own substreams, `rng::stream_id::{EFFECTS, TIMING, VIBRATION, LINEAR, OUTLIERS}`).
//!
//! Per frame k (nominal instant `t = k dt`), gyro i samples at `s_i = t + o_i + e_i` and
//! the accelerometer at `s_a = t + o_a + e_a` (offsets `o`, white jitter `e ~ N(0,
//! sigma_j^2)`, clamped to 5 sigma_j); the board still stamps the frame `t`. Then, with
//! `omega`, `alpha = d omega / dt` at the sensor's instant, `q_s = q(t) Exp(omega (s - t))`
//! (first order in the offset), `r` the sensor's position relative to the centre of
//! rotation, body frame. The board's clock stamps frame k at `k dt (1 + d 1e-6) + e_t`
//! (clock rate error d in ppm, white stamp jitter e_t clamped to 5 sigma, rounded to
//! whole us), so the host's dt is off while the samples are not:
//!
//! ```text
//! specific force  f(s, r) = f_g + a_lin + omega x v_b + omega x (omega x r) + alpha x r
//!   f_g   = (1 - c) C(q_s)' [0, 0, g] + c [0, 0, g / C_zz(q_s)] - C(q_s)' k v_d
//!                                                     (thrust coupling c, drag k)
//!   dv_d/dt = c a_T(q) - k v_d,   a_T = g [C_xz / C_zz, C_yz / C_zz, 0]
//!   a_lin = sum_k c_k sin(w_k s + phi_k) per body axis             (random linear accel)
//! accelerometer   y_a = f(s_a, r_a) + a_vib(s_a) + bursts + outliers + v_a
//! gyro i          y_i = (I + S_i) M_i R_i' (omega(s_i) + w_vib(s_i)) + b_i + n_i
//!                       + k_i (T(t) - T_0) + G_i f_i / g0 + outliers
//!   f_i = f(s_i, r_i) + a_vib(s_i)       (the specific force where gyro i sits)
//! temperature     T(t) = T_0 + W (1 - exp(-t / tau_W)) + A sin(2 pi t / P)
//! ```
//!
//! `a_T` is the horizontal acceleration (navigation frame) that a thrust along body z,
//! carrying the weight, gives at attitude `q`; `c a_T - k v_d` the platform's horizontal
//! acceleration with a linear rotor drag `k` (per frame, exactly discretised with `q` held:
//! `v_d <- e^(-k dt) v_d + (1 - e^(-k dt)) / k c a_T`; `v_d` from 0). The gravity part is
//! then `C' (g_up + c a_T - k v_d)`: with `k = 0` a held tilt accelerates the platform for
//! ever, with `k > 0` it settles at `v_d = c a_T / k` and the accelerometer reads gravity.
//!
//! `k_i` (deg/s per degC, sensor axes) and `G_i` (deg/s per g, rows sensor axes, columns
//! body specific force) are drawn per gyro from N(0, std^2) (3 + 9 draws per gyro from
//! the effects stream, always, in gyro order) unless fixed per gyro. The truth bias of gyro
//! i adds `k_i (T - T_0) + G_i f_i / g0` with `f_i` without vibration: the slow part a
//! filter can estimate; the vibration's share stays an error. The angular vibration is
//! sensed but left out of the true attitude: its angle is at most `A / (2 pi f)` per
//! harmonic (0.016 deg for 5 deg/s at 50 Hz), while its aliases are what the gyros report.
//!
//! Outliers: accelerometer and gyro bursts are independent processes; each frame outside a
//! burst starts one with probability `1 - exp(-rate dt)`; a burst lasts `L` frames,
//! `P(L = n) = (1 - p) p^(n-1)`, `p = 1 - 1 / mean_burst_frames`, and adds a constant
//! vector of the configured size in a uniformly random direction (gyro bursts: to one
//! uniformly chosen gyro, sensor axes).

use super::model::{err, finite, non_negative, positive, SimParamError};
use super::params::{AntiAliasParam, LinearAccelParams, OutlierParams, SimParams, VibrationParams};
use super::rng::Stream;
use super::vibration::{AntiAlias, Harmonic, VibrationModel};
use crate::estimation::math::{self, cross, Mat3, Quat, Vec3};
use crate::estimation::units::{DEG, STANDARD_GRAVITY};

/// Linear acceleration of the platform, SI.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearModel {
    pub body_velocity_m_s: Vec3,
    pub random_rms_m_s2: Vec3,
    pub random_bandwidth_hz: f64,
    pub random_low_hz: f64,
    pub speed_from_accel: bool,
    pub components: usize,
    pub thrust_fraction: f64,
    pub drag_per_s: f64,
}

/// Outlier bursts, SI.
#[derive(Clone, Debug, PartialEq)]
pub struct OutlierModel {
    pub rate_per_s: f64,
    pub mean_burst_frames: f64,
    pub accel_magnitude_m_s2: f64,
    pub gyro_magnitude_rad_s: f64,
}

/// The board-wide platform effects, SI.
#[derive(Clone, Debug, PartialEq)]
pub struct Effects {
    pub magnetometer: bool,
    pub accel_sample_offset_s: f64,
    pub sample_jitter_std_s: f64,
    pub timestamp_jitter_std_s: f64,
    pub clock_drift_ppm: f64,
    pub accel_lever_arm_m: Vec3,
    /// Std of the random bias temperature coefficients, rad/s per degC.
    pub bias_temp_coeff_std: f64,
    /// Std of the random g-sensitivity entries, rad/s per (m/s^2).
    pub g_sensitivity_std: f64,
    pub temperature_warmup_c: f64,
    pub temperature_warmup_time_s: f64,
    pub vibration: Option<VibrationModel>,
    pub linear: Option<LinearModel>,
    pub outliers: Option<OutlierModel>,
}

impl Effects {
    /// Anything that touches the per-sample physics (the magnetometer switch and the
    /// temperature warm-up aside).
    pub fn any(&self, gyros: &[super::GyroModel]) -> bool {
        self.accel_sample_offset_s != 0.0
            || self.sample_jitter_std_s > 0.0
            || self.timestamp_jitter_std_s > 0.0
            || self.clock_drift_ppm != 0.0
            || self.accel_lever_arm_m != [0.0; 3]
            || self.bias_temp_coeff_std > 0.0
            || self.g_sensitivity_std > 0.0
            || self.vibration.is_some()
            || self.linear.is_some()
            || self.outliers.is_some()
            || gyros.iter().any(|g| {
                g.sample_offset_s != 0.0
                    || g.lever_arm_m != [0.0; 3]
                    || g.bias_temp_coeff_rad_s_per_c.is_some()
                    || g.g_sensitivity_rad_s_per_m_s2.is_some()
            })
    }
}

fn finite3(key: &str, v: [f64; 3]) -> Result<Vec3, SimParamError> {
    for c in v {
        finite(key, c)?;
    }
    Ok(v)
}

fn non_negative3(key: &str, v: [f64; 3]) -> Result<Vec3, SimParamError> {
    for c in v {
        non_negative(key, c)?;
    }
    Ok(v)
}

/// Checks a sampling offset (us) against the sample period and converts it to s.
pub(super) fn offset_s(key: &str, us: f64, dt: f64) -> Result<f64, SimParamError> {
    let s = finite(key, us)? * 1e-6;
    if s.abs() > dt {
        return err(
            key,
            format!("|{us}| us exceeds the sample period {} us", dt * 1e6),
        );
    }
    Ok(s)
}

fn vibration(v: &VibrationParams, sample_rate_hz: f64) -> Result<VibrationModel, SimParamError> {
    let key = |k: &str| format!("simulator.vibration.{k}");
    let fi = positive(&key("internal_rate_hz"), v.internal_rate_hz)?;
    if fi < 2.0 * sample_rate_hz || fi > 1e6 {
        return err(
            key("internal_rate_hz"),
            format!(
                "{fi} Hz must be in [2 x sample rate = {} Hz, 1e6]",
                2.0 * sample_rate_hz
            ),
        );
    }
    let filter = match (v.filter, v.cutoff_hz) {
        (AntiAliasParam::None, None) => AntiAlias::None,
        (AntiAliasParam::Average, None) => AntiAlias::Average {
            window: (fi / sample_rate_hz).round().max(1.0) as usize,
        },
        (AntiAliasParam::FirstOrder, Some(fc)) => {
            let fc = positive(&key("cutoff_hz"), fc)?;
            if fc >= fi / 2.0 {
                return err(
                    key("cutoff_hz"),
                    format!(
                        "{fc} Hz must be below half the internal rate ({} Hz)",
                        fi / 2.0
                    ),
                );
            }
            AntiAlias::FirstOrder { cutoff_hz: fc }
        }
        (AntiAliasParam::FirstOrder, None) => {
            return err(key("cutoff_hz"), "filter = \"first_order\" needs cutoff_hz")
        }
        (_, Some(_)) => {
            return err(
                key("cutoff_hz"),
                "only filter = \"first_order\" takes a cutoff",
            )
        }
    };
    let wander = non_negative(&key("speed_wander"), v.speed_wander)?;
    if wander > 0.2 {
        return err(key("speed_wander"), format!("{wander} is above 0.2 (20 %)"));
    }
    let wander_t = positive(&key("speed_wander_time_s"), v.speed_wander_time_s)?;
    let mut harmonics = Vec::with_capacity(v.harmonic.len());
    for (k, h) in v.harmonic.iter().enumerate() {
        let hk = |n: &str| format!("simulator.vibration.harmonic[{k}].{n}");
        let f = positive(&hk("frequency_hz"), h.frequency_hz)?;
        if 4.0 * f * (1.0 + 4.0 * wander) > fi {
            return err(
                hk("frequency_hz"),
                format!(
                    "{f} Hz (with 4 x the speed wander) needs internal_rate_hz >= 4 x its \
                     highest frequency = {} Hz",
                    4.0 * f * (1.0 + 4.0 * wander)
                ),
            );
        }
        harmonics.push(Harmonic {
            frequency_hz: f,
            accel_amplitude_m_s2: non_negative3(
                &hk("accel_amplitude_m_s2"),
                h.accel_amplitude_m_s2,
            )?,
            gyro_amplitude_rad_s: math::scale(
                &non_negative3(&hk("gyro_amplitude_deg_s"), h.gyro_amplitude_deg_s)?,
                DEG,
            ),
        });
    }
    Ok(VibrationModel {
        internal_rate_hz: fi,
        filter,
        accel_density: non_negative3(
            &key("accel_density_m_s2_per_sqrt_hz"),
            v.accel_density_m_s2_per_sqrt_hz,
        )?,
        gyro_density: math::scale(
            &non_negative3(
                &key("gyro_density_deg_s_per_sqrt_hz"),
                v.gyro_density_deg_s_per_sqrt_hz,
            )?,
            DEG,
        ),
        speed_wander: wander,
        speed_wander_time_s: wander_t,
        harmonics,
    })
}

fn linear(l: &LinearAccelParams) -> Result<LinearModel, SimParamError> {
    let key = |k: &str| format!("simulator.linear_accel.{k}");
    if !(1..=1024).contains(&l.components) {
        return err(
            key("components"),
            format!("{} is outside 1..=1024", l.components),
        );
    }
    let c = finite(&key("thrust_fraction"), l.thrust_fraction)?;
    if !(0.0..=1.0).contains(&c) {
        return err(key("thrust_fraction"), format!("{c} is outside [0, 1]"));
    }
    let band = positive(&key("random_bandwidth_hz"), l.random_bandwidth_hz)?;
    let low = non_negative(&key("random_low_hz"), l.random_low_hz)?;
    if low >= band {
        return err(
            key("random_low_hz"),
            format!("{low} Hz is not below random_bandwidth_hz ({band} Hz)"),
        );
    }
    let v0 = finite3(&key("body_velocity_m_s"), l.body_velocity_m_s)?;
    if l.speed_from_accel && !(low > 0.0 && math::norm(&v0) > 0.0) {
        return err(
            key("speed_from_accel"),
            "needs random_low_hz > 0 (a bounded speed) and a non-zero body_velocity_m_s",
        );
    }
    Ok(LinearModel {
        body_velocity_m_s: v0,
        random_rms_m_s2: non_negative3(&key("random_rms_m_s2"), l.random_rms_m_s2)?,
        random_bandwidth_hz: band,
        random_low_hz: low,
        speed_from_accel: l.speed_from_accel,
        components: l.components,
        thrust_fraction: c,
        drag_per_s: non_negative(&key("drag_per_s"), l.drag_per_s)?,
    })
}

fn outliers(o: &OutlierParams, rate_hz: f64) -> Result<OutlierModel, SimParamError> {
    let key = |k: &str| format!("simulator.outliers.{k}");
    let r = non_negative(&key("rate_per_s"), o.rate_per_s)?;
    if r > rate_hz {
        return err(
            key("rate_per_s"),
            format!("{r} bursts/s is above the frame rate {rate_hz} Hz"),
        );
    }
    let m = finite(&key("mean_burst_frames"), o.mean_burst_frames)?;
    if !(1.0..=1e6).contains(&m) {
        return err(key("mean_burst_frames"), format!("{m} is outside [1, 1e6]"));
    }
    Ok(OutlierModel {
        rate_per_s: r,
        mean_burst_frames: m,
        accel_magnitude_m_s2: non_negative(&key("accel_magnitude_m_s2"), o.accel_magnitude_m_s2)?,
        gyro_magnitude_rad_s: non_negative(&key("gyro_magnitude_deg_s"), o.gyro_magnitude_deg_s)?
            * DEG,
    })
}

impl SimParams {
    /// The board-wide effects of `[simulator]`, SI (`dt` the sample period, s).
    pub(super) fn validate_effects(&self, dt: f64) -> Result<Effects, SimParamError> {
        let p = self;
        let jitter = non_negative("simulator.sample_jitter_us", p.sample_jitter_us)? * 1e-6;
        if jitter > dt / 10.0 {
            return err(
                "simulator.sample_jitter_us",
                format!(
                    "{} us exceeds a tenth of the sample period",
                    p.sample_jitter_us
                ),
            );
        }
        let stamp = non_negative("simulator.timestamp_jitter_us", p.timestamp_jitter_us)? * 1e-6;
        if stamp > dt / 10.0 {
            return err(
                "simulator.timestamp_jitter_us",
                format!(
                    "{} us exceeds a tenth of the sample period",
                    p.timestamp_jitter_us
                ),
            );
        }
        let ppm = finite("simulator.clock_drift_ppm", p.clock_drift_ppm)?;
        if ppm.abs() > 1000.0 {
            return err(
                "simulator.clock_drift_ppm",
                format!("|{ppm}| is above 1000 ppm"),
            );
        }
        let warm_t = positive(
            "simulator.temperature_warmup_time_s",
            p.temperature_warmup_time_s,
        )?;
        Ok(Effects {
            magnetometer: p.magnetometer,
            accel_sample_offset_s: offset_s(
                "simulator.accel_sample_offset_us",
                p.accel_sample_offset_us,
                dt,
            )?,
            sample_jitter_std_s: jitter,
            timestamp_jitter_std_s: stamp,
            clock_drift_ppm: ppm,
            accel_lever_arm_m: finite3("simulator.accel_lever_arm_m", p.accel_lever_arm_m)?,
            bias_temp_coeff_std: non_negative(
                "simulator.bias_temp_coeff_deg_s_per_c",
                p.bias_temp_coeff_deg_s_per_c,
            )? * DEG,
            g_sensitivity_std: non_negative(
                "simulator.g_sensitivity_deg_s_per_g",
                p.g_sensitivity_deg_s_per_g,
            )? * DEG
                / STANDARD_GRAVITY,
            temperature_warmup_c: finite("simulator.temperature_warmup_c", p.temperature_warmup_c)?,
            temperature_warmup_time_s: warm_t,
            vibration: p
                .vibration
                .as_ref()
                .map(|v| vibration(v, 1.0 / dt))
                .transpose()?,
            linear: p.linear_accel.as_ref().map(linear).transpose()?,
            outliers: p
                .outliers
                .as_ref()
                .map(|o| outliers(o, 1.0 / dt))
                .transpose()?,
        })
    }
}

/// The fixed parameters of the effects for one seed: per-gyro constants and the random
/// linear-acceleration components.
#[derive(Clone, Debug)]
pub struct EffectConstants {
    /// Per gyro: bias temperature coefficient (rad/s per degC, sensor axes).
    pub temp_coeff: Vec<Vec3>,
    /// Per gyro: g-sensitivity (rad/s per m/s^2; rows sensor axes, columns body).
    pub g_sens: Vec<Mat3>,
    /// Per body axis: (amplitude m/s^2, angular frequency rad/s, phase).
    pub linear: [Vec<(f64, f64, f64)>; 3],
}

impl EffectConstants {
    /// Draws from the effects stream (3 + 9 normals per gyro, in gyro order) and the
    /// linear stream (per axis `components` pairs of uniforms: frequency, phase).
    pub fn draw(
        fx: &Effects,
        gyros: &[super::GyroModel],
        effects: &mut Stream,
        linear_stream: &mut Stream,
    ) -> EffectConstants {
        let mut temp_coeff = Vec::with_capacity(gyros.len());
        let mut g_sens = Vec::with_capacity(gyros.len());
        for g in gyros {
            let k: Vec3 = std::array::from_fn(|_| fx.bias_temp_coeff_std * effects.normal());
            let m: Mat3 = std::array::from_fn(|_| {
                std::array::from_fn(|_| fx.g_sensitivity_std * effects.normal())
            });
            temp_coeff.push(g.bias_temp_coeff_rad_s_per_c.unwrap_or(k));
            g_sens.push(g.g_sensitivity_rad_s_per_m_s2.unwrap_or(m));
        }
        let mut lin: [Vec<(f64, f64, f64)>; 3] = Default::default();
        if let Some(l) = &fx.linear {
            for (axis, rms) in lin.iter_mut().zip(l.random_rms_m_s2) {
                let amp = rms * (2.0 / l.components as f64).sqrt();
                for _ in 0..l.components {
                    let f = l.random_low_hz
                        + (l.random_bandwidth_hz - l.random_low_hz)
                            * (1.0 - linear_stream.uniform());
                    let phase = 2.0 * std::f64::consts::PI * linear_stream.uniform();
                    axis.push((amp, 2.0 * std::f64::consts::PI * f, phase));
                }
            }
        }
        EffectConstants {
            temp_coeff,
            g_sens,
            linear: lin,
        }
    }

    /// The body velocity at `t`, m/s: `v0`, or with `speed_from_accel` `v0 + e0 int_0^t
    /// (e0 . a) dt`, the integral of each component in closed form,
    /// `int_0^t c sin(w s + p) ds = c (cos p - cos(w t + p)) / w`.
    pub fn body_velocity(&self, l: &LinearModel, t: f64) -> Vec3 {
        let v0 = l.body_velocity_m_s;
        let speed = math::norm(&v0);
        if !l.speed_from_accel || speed <= 0.0 {
            return v0;
        }
        let e0 = math::scale(&v0, 1.0 / speed);
        let dv: f64 = (0..3)
            .map(|a| {
                e0[a]
                    * self.linear[a]
                        .iter()
                        .map(|(c, w, p)| c * (p.cos() - (w * t + p).cos()) / w)
                        .sum::<f64>()
            })
            .sum();
        math::add(&v0, &math::scale(&e0, dv))
    }

    /// The random linear acceleration at `t`, body frame, m/s^2.
    pub fn linear_accel(&self, t: f64) -> Vec3 {
        std::array::from_fn(|a| {
            self.linear[a]
                .iter()
                .map(|(c, w, p)| c * (w * t + p).sin())
                .sum()
        })
    }
}

/// The rigid-body acceleration of a point at `r` (body frame, m) relative to the centre
/// of rotation: `omega x (omega x r) + alpha x r`, m/s^2, body frame.
pub fn lever_arm_accel(omega: &Vec3, alpha: &Vec3, r: &Vec3) -> Vec3 {
    math::add(&cross(omega, &cross(omega, r)), &cross(alpha, r))
}

/// The horizontal acceleration `a_T = g [C_xz, C_yz, 0] / max(C_zz, 0.2)` (navigation
/// frame, m/s^2) of a thrust along body z whose vertical part carries the weight.
pub fn thrust_accel(q: &Quat, g: f64) -> Vec3 {
    let c = math::to_dcm(q);
    let czz = c[2][2].max(0.2);
    [g * c[0][2] / czz, g * c[1][2] / czz, 0.0]
}

/// The gravity part of the specific force with thrust coupling `c` (module doc), body
/// frame: `(1 - c) C(q)' [0, 0, g] + c [0, 0, g / max(C_zz, 0.2)]` (the floor keeps the
/// thrust finite past 78 deg of tilt).
pub fn gravity_part(q: &Quat, g: f64, c: f64) -> Vec3 {
    let up = math::rotate_nav_to_body(q, &[0.0, 0.0, g]);
    if c == 0.0 {
        return up;
    }
    let czz = math::to_dcm(q)[2][2].max(0.2);
    let thrust = [0.0, 0.0, g / czz];
    std::array::from_fn(|a| (1.0 - c) * up[a] + c * thrust[a])
}
