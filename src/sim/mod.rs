//! Deterministic model of the MEMS gyro-array board: the source of truth of every accuracy
//! test (models and units from `docs/MODELS.md`).
//!
//! Data path: `[simulator]` TOML -> [`SimParams`] (raw serde, `params.rs`) ->
//! [`SimParams::validate`] -> [`SimModel`] (typed, SI, `model.rs`) -> [`Simulator`] ->
//! one [`SimStep`] per frame: the raw-count [`Sample`] the board would send, the [`Truth`]
//! behind it, and whether the frame is dropped. Pure: no I/O, no clocks.
//!
//! Conventions: Hamilton quaternion, scalar first, `q` rotates body vectors into ENU
//! (`estimation/math.rs`, shared with the attitude filter). Sample `k` (from 0) is taken at `t_k = k dt`, `dt = 1 / sample_rate_hz`;
//! board time `t_us = t0_us + round(k dt 1e6)` (wrapping u32), `seq = k mod 2^16`.
//!
//! Measurement of gyro i (its sensor axes), at the instant `t_k`:
//!
//! ```text
//! y_i = (I + S_i) M_i R_i' omega + b_i + n_i
//! ```
//!
//! `M_i` the nominal mounting (caller), `R_i = C(Exp(delta_i))` its misalignment error
//! (`delta_i ~ N(0, misalignment^2 I)`), `S_i = diag` scale errors (`~ N(0, ppm^2)`),
//! `b_i` the total bias (`noise.rs`: turn-on + flicker + RRW), `n_i` white (per-sample std
//! `N / sqrt(dt)`, correlated across gyros by R). Then angle quantization (if Q > 0) and
//! counts (`sensors.rs`, saturation sets status bit i).
//!
//! Accelerometer: `f_b = C(q)' [0, 0, g] + a_burst + v_a` (m/s^2, specific force at rest is
//! +g up) with the platform effects off. The platform effects (`effects.rs`, all off by
//! default, their own random substreams) add vibration generated at a high internal rate
//! and sampled through the sensor's front end (`vibration.rs`), lever-arm and linear
//! accelerations, per-sensor sampling instants and jitter, the board clock's drift and
//! stamp jitter, temperature and g-sensitivity biases, outlier bursts and the absence of a
//! magnetometer. Magnetometer: `m_b = C(q)' m_n + m_anomaly + v_m` (uT), a
//! fresh sample every `mag_divider` frames (`k mod mag_divider == 0`, status `MAG_FRESH`),
//! else the last one repeated. Temperature `T = T0 + A sin(2 pi t / P)`, 0.01 degC/count.
//!
//! Random draws come from independent substreams of the seed (`rng.rs`), one per purpose.
//!
//! [`board`] is the one part with I/O: the model's frames as a byte stream on a file,
//! stdout or a pseudo-terminal (`vgyro simulate`, the built-in demo board).

pub mod board;
mod effects;
mod model;
mod motion;
mod noise;
mod params;

pub mod rng;
mod sensors;
mod truth;
pub mod vibration;

pub use effects::{gravity_part, lever_arm_accel, Effects, LinearModel, OutlierModel};
pub use model::{
    cholesky_psd, Disturbance, GyroModel, Motion, SimModel, SimParamError, Step, I16_FULL_SCALE,
    TEMP_SCALE_C_PER_COUNT,
};
pub use noise::{gm_avar, FlickerBank};
pub use params::{
    AccelBurst, AntiAliasParam, AxisParam, GyroOverride, HarmonicParams, LinearAccelParams,
    MagAnomaly, MotionParams, OutlierParams, RateStep, SimParams, VibrationParams,
};
pub use sensors::{to_counts, AngleQuantizer};
pub use truth::{truth_csv_header, write_truth_row};
pub use vibration::{alias_hz, front_end_gain, AntiAlias, Harmonic, VibrationModel};

use crate::estimation::math::{self, Mat3, Quat, Vec3};
use motion::Trajectory;
use noise::ArrayNoise;
use rng::{stream_id, Stream};
use vgyro_protocol::{Descriptor, Sample, Status, MAX_GYROS};

/// Firmware version the simulated board reports.
pub const SIM_FW_VERSION: (u8, u8, u16) = (0, 1, 0);

/// What was true at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth {
    /// Time since the first sample, s (`k dt`).
    pub t_s: f64,
    /// Body rate, body frame, rad/s.
    pub omega_rad_s: [f64; 3],
    /// Attitude, `[w, x, y, z]`, body -> ENU.
    pub q: [f64; 4],
    /// Each gyro's total bias (turn-on + flicker + RRW), its own sensor axes, rad/s;
    /// entries past `n_gyros` are 0.
    pub bias_rad_s: [[f64; 3]; MAX_GYROS],
    pub n_gyros: usize,
}

/// One simulated frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimStep {
    /// The frame in raw counts.
    pub sample: Sample,
    pub truth: Truth,
    /// The frame is lost (the caller does not send it); seq and time advanced anyway.
    pub dropped: bool,
    /// Gyro readings before angle quantization and count rounding, rad/s, sensor axes.
    pub gyro_rad_s: [[f64; 3]; MAX_GYROS],
    /// Accelerometer reading before count rounding, m/s^2, body frame.
    pub accel_m_s2: [f64; 3],
    /// Magnetometer reading before count rounding (held between fresh samples), uT.
    pub mag_ut: [f64; 3],
    /// Board temperature, degC (before count rounding).
    pub temp_c: f64,
    /// An outlier burst is on the accelerometer in this frame.
    pub accel_outlier: bool,
    /// The gyro an outlier burst is on in this frame.
    pub gyro_outlier: Option<usize>,
}

/// The effects' terms of one frame (`Simulator::fx_frame`).
#[derive(Clone, Copy, Debug)]
struct FxFrame {
    /// Per gyro: the body rate at its sampling instant plus the angular vibration, rad/s.
    rate: [Vec3; MAX_GYROS],
    /// Per gyro, sensor axes: temperature and g-sensitivity bias and outliers, rad/s.
    extra: [Vec3; MAX_GYROS],
    /// The part of `extra` that belongs to the true bias (no vibration, no outliers).
    extra_truth: [Vec3; MAX_GYROS],
    /// The accelerometer's specific force with vibration and outliers, m/s^2.
    accel: Vec3,
    /// The jitter of this frame's board timestamp, us.
    stamp_jitter_us: f64,
    accel_outlier: bool,
    gyro_outlier: Option<usize>,
}

/// The board simulator. `next_sample` yields frames 0, 1, 2, ...
#[derive(Clone, Debug)]
pub struct Simulator {
    model: SimModel,
    traj: Trajectory,
    noise: ArrayNoise,
    m_true: Vec<Mat3>,
    quant: Vec<[AngleQuantizer; 3]>,
    accel_stream: Stream,
    mag_stream: Stream,
    drop_stream: Stream,
    white: [[f64; 3]; MAX_GYROS],
    k: u64,
    q: Quat,
    t_prev: f64,
    mag_hold: ([i16; 3], bool, Vec3),
    /// The magnetometer's constant field error for this seed, uT, sensor axes.
    mag_residual: Vec3,
    /// Frames until the next fresh magnetometer sample (fresh when 0, i.e. k mod divider == 0).
    mag_countdown: u8,
    /// The platform effects' state (`effects.rs`); `None` when every effect is off, and
    /// then the frame is computed exactly as before the effects existed.
    fx: Option<Box<FxState>>,
}

/// One outlier process: frames left in the current burst, its vector and (gyro) unit.
#[derive(Clone, Debug, Default)]
struct Burst {
    left: u64,
    value: Vec3,
    unit: usize,
}

impl Burst {
    /// Advances one frame (draws: uniform; on a new burst uniform, 3 normals, uniform);
    /// whether the burst is on in this frame.
    fn step(&mut self, s: &mut Stream, p_start: f64, mean_len: f64, size: f64, n: usize) -> bool {
        if self.left == 0 && s.uniform() < p_start {
            let u = 1.0 - s.uniform();
            let p = 1.0 - 1.0 / mean_len;
            self.left = if p <= 0.0 {
                1
            } else {
                1 + (u.ln() / p.ln()).floor().min(1e9) as u64
            };
            let d: Vec3 = std::array::from_fn(|_| s.normal());
            let norm = math::norm(&d).max(1e-12);
            self.value = math::scale(&d, size / norm);
            self.unit = ((s.uniform() * n as f64) as usize).min(n.saturating_sub(1));
        }
        if self.left > 0 && size > 0.0 {
            self.left -= 1;
            true
        } else {
            self.left = self.left.saturating_sub(1);
            false
        }
    }
}

/// State of the platform effects of one simulated board.
#[derive(Clone, Debug)]
struct FxState {
    consts: effects::EffectConstants,
    timing: Stream,
    vib: Option<vibration::VibrationGen>,
    outlier_stream: Stream,
    accel_burst: Burst,
    gyro_burst: Burst,
    /// `v_d`: the horizontal velocity the thrust coupling has built up against the drag,
    /// m/s, navigation frame (`effects.rs`).
    drag_velocity: Vec3,
}

impl Simulator {
    /// A board drawn from `model` with `seed` (pass `model.seed` unless overridden).
    pub fn new(model: &SimModel, seed: u64) -> Simulator {
        let mut cons = Stream::new(seed, stream_id::CONSTRUCTION);
        let mut m_true = Vec::with_capacity(model.n_gyros);
        let mut turn_on = Vec::with_capacity(model.n_gyros);
        for g in &model.gyros {
            // Fixed draw order per gyro: misalignment (3), scale (3), turn-on bias (3).
            let mut d = [0.0; 9];
            for v in d.iter_mut() {
                *v = cons.normal();
            }
            let delta = math::scale(&[d[0], d[1], d[2]], g.misalignment_std_rad);
            let r = math::to_dcm(&math::qexp(&delta));
            let mut m = math::mat_mul(&g.mounting, &math::transpose(&r));
            for (a, row) in m.iter_mut().enumerate() {
                let s = 1.0 + g.scale_factor_std * d[3 + a];
                for v in row.iter_mut() {
                    *v *= s;
                }
            }
            m_true.push(m);
            let b: Vec3 = std::array::from_fn(|a| {
                g.turn_on_bias_std_rad_s * d[6 + a] + g.bias_offset_rad_s[a]
            });
            turn_on.push(b);
        }
        let fx = model.effects.any(&model.gyros).then(|| {
            let mut es = Stream::new(seed, stream_id::EFFECTS);
            let mut ls = Stream::new(seed, stream_id::LINEAR);
            Box::new(FxState {
                consts: effects::EffectConstants::draw(
                    &model.effects,
                    &model.gyros,
                    &mut es,
                    &mut ls,
                ),
                timing: Stream::new(seed, stream_id::TIMING),
                vib: model
                    .effects
                    .vibration
                    .as_ref()
                    .map(|v| vibration::VibrationGen::new(v, seed, -2.0 * model.dt_s)),
                outlier_stream: Stream::new(seed, stream_id::OUTLIERS),
                accel_burst: Burst::default(),
                gyro_burst: Burst::default(),
                drag_velocity: [0.0; 3],
            })
        });
        Simulator {
            fx,
            traj: Trajectory::new(&model.motion, seed, model.dt_s),
            noise: ArrayNoise::new(model, seed, turn_on),
            m_true,
            quant: vec![[AngleQuantizer::default(); 3]; model.n_gyros],
            accel_stream: Stream::new(seed, stream_id::ACCEL),
            mag_stream: Stream::new(seed, stream_id::MAG),
            mag_residual: {
                let mut s = Stream::new(seed, stream_id::MAG_RESIDUAL);
                std::array::from_fn(|_| model.mag_residual_std_ut * s.normal())
            },
            drop_stream: Stream::new(seed, stream_id::DROP),
            white: [[0.0; 3]; MAX_GYROS],
            k: 0,
            q: model.q0,
            t_prev: 0.0,
            mag_hold: ([0; 3], false, [0.0; 3]),
            mag_countdown: 0,
            model: model.clone(),
        }
    }

    pub fn model(&self) -> &SimModel {
        &self.model
    }

    /// The true measurement matrix of gyro i, `(I + S_i) M_i R_i'` (tests, diagnostics).
    pub fn true_gyro_matrix(&self, i: usize) -> Mat3 {
        self.m_true[i]
    }

    /// Gyro i's bias temperature coefficient, rad/s per degC, sensor axes (0 with the
    /// effects off).
    pub fn bias_temp_coeff(&self, i: usize) -> Vec3 {
        self.fx
            .as_ref()
            .and_then(|f| f.consts.temp_coeff.get(i).copied())
            .unwrap_or([0.0; 3])
    }

    /// Gyro i's g-sensitivity matrix, rad/s per m/s^2 (rows sensor axes, columns body).
    pub fn g_sensitivity(&self, i: usize) -> Mat3 {
        self.fx
            .as_ref()
            .and_then(|f| f.consts.g_sens.get(i).copied())
            .unwrap_or([[0.0; 3]; 3])
    }

    /// Board temperature at `t`, degC: `T0 + W (1 - exp(-t / tau_W)) + A sin(2 pi t / P)`.
    fn temperature(&self, t: f64) -> f64 {
        let m = &self.model;
        let mut temp_c = m.temperature_c
            + m.temperature_amplitude_c
                * (2.0 * std::f64::consts::PI * t / m.temperature_period_s).sin();
        let fx = &m.effects;
        if fx.temperature_warmup_c != 0.0 {
            temp_c += fx.temperature_warmup_c * (1.0 - (-t / fx.temperature_warmup_time_s).exp());
        }
        temp_c
    }

    /// The specific force (without vibration) at body position `r`, sampled at `s` by a
    /// sensor of the frame whose nominal instant is `t` with attitude `q` (module doc of
    /// `effects.rs`), m/s^2, body frame.
    fn specific_force(&self, q: &Quat, t: f64, s: f64, r: &Vec3) -> Vec3 {
        let m = &self.model;
        let w = self.traj.rate(s);
        let alpha = self.traj.rate_dot(s);
        let qs = if s == t {
            *q
        } else {
            math::qmul(q, &math::qexp(&math::scale(&w, s - t)))
        };
        let c = m.effects.linear.as_ref().map_or(0.0, |l| l.thrust_fraction);
        let mut f = effects::gravity_part(&qs, m.gravity_m_s2, c);
        if let (Some(l), Some(fx)) = (&m.effects.linear, &self.fx) {
            f = math::add(&f, &fx.consts.linear_accel(s));
            f = math::add(&f, &math::cross(&w, &fx.consts.body_velocity(l, s)));
            if l.drag_per_s > 0.0 {
                let drag = math::scale(&fx.drag_velocity, -l.drag_per_s);
                f = math::add(&f, &math::rotate_nav_to_body(&qs, &drag));
            }
        }
        math::add(&f, &effects::lever_arm_accel(&w, &alpha, r))
    }

    /// One jittered sampling instant `t + offset + e`, `e ~ N(0, sigma^2)` clamped to
    /// 5 sigma (one draw from the timing stream when sigma > 0).
    fn instant(&mut self, t: f64, offset: f64) -> f64 {
        let sigma = self.model.effects.sample_jitter_std_s;
        let e = match self.fx.as_mut() {
            Some(fx) if sigma > 0.0 => {
                (sigma * fx.timing.normal()).clamp(-5.0 * sigma, 5.0 * sigma)
            }
            _ => 0.0,
        };
        t + offset + e
    }

    /// The vibration a sensor sampling at `s` sees (zero without vibration).
    fn vibration_at(&mut self, s: f64) -> vibration::VibrationSample {
        match self.fx.as_mut().and_then(|f| f.vib.as_mut()) {
            Some(v) => v.at(s),
            None => vibration::VibrationSample::default(),
        }
    }

    /// The board's descriptor frame.
    pub fn descriptor(&self) -> Descriptor {
        let m = &self.model;
        let mut gyro_scale = [0.0f32; MAX_GYROS];
        for (s, g) in gyro_scale.iter_mut().zip(&m.gyros) {
            *s = g.scale_rad_s_per_count as f32;
        }
        Descriptor {
            n_gyros: m.n_gyros as u8,
            mag_divider: m.mag_divider,
            sample_rate_mhz: (m.sample_rate_hz * 1000.0).round() as u32,
            board_id: m.board_id,
            fw_version: SIM_FW_VERSION,
            accel_scale: m.accel_scale_m_s2_per_count as f32,
            mag_scale: m.mag_scale_ut_per_count as f32,
            temp_scale: TEMP_SCALE_C_PER_COUNT as f32,
            temp_offset: 0.0,
            gyro_scale,
        }
    }

    /// The next frame.
    pub fn next_sample(&mut self) -> SimStep {
        let k = self.k;
        let dt = self.model.dt_s;
        let t = k as f64 * dt;
        if k > 0 {
            self.q = self.traj.advance(&self.q, self.t_prev, t);
        }
        self.t_prev = t;
        let fxf = self.fx_frame(t);
        let m = &self.model;
        let omega = self.traj.rate(t);
        let mut status = Status::TEMP_VALID;

        // Gyros.
        self.noise.white(&mut self.white);
        let mut gyro = [[0i16; 3]; MAX_GYROS];
        let mut gyro_rad_s = [[0.0; 3]; MAX_GYROS];
        let mut bias_rad_s = [[0.0; 3]; MAX_GYROS];
        for i in 0..m.n_gyros {
            let g = &m.gyros[i];
            let b = self.noise.bias(i);
            let ideal = match &fxf {
                Some(f) => math::mat_vec(&self.m_true[i], &f.rate[i]),
                None => math::mat_vec(&self.m_true[i], &omega),
            };
            let mut sat = false;
            for a in 0..3 {
                let mut y = ideal[a] + b[a] + self.white[i][a];
                if let Some(f) = &fxf {
                    y += f.extra[i][a];
                }
                gyro_rad_s[i][a] = y;
                let yq = if g.quantization_rad > 0.0 {
                    self.quant[i][a].apply(y, dt, g.quantization_rad)
                } else {
                    y
                };
                let (c, s) = to_counts(yq, g.scale_rad_s_per_count);
                gyro[i][a] = c;
                sat |= s;
            }
            if sat {
                status |= 1 << i;
            }
            bias_rad_s[i] = match &fxf {
                Some(f) => math::add(&b, &f.extra_truth[i]),
                None => b,
            };
        }
        self.noise.step_drift();

        // Accelerometer.
        let mut f = match &fxf {
            Some(x) => x.accel,
            None => math::rotate_nav_to_body(&self.q, &[0.0, 0.0, m.gravity_m_s2]),
        };
        for d in m.accel_bursts.iter().filter(|d| d.active(t)) {
            f = math::add(&f, &d.value);
        }
        let mut accel = [0i16; 3];
        for a in 0..3 {
            f[a] += m.accel_noise_std_m_s2 * self.accel_stream.normal();
            let (c, s) = to_counts(f[a], m.accel_scale_m_s2_per_count);
            accel[a] = c;
            if s {
                status |= Status::ACCEL_SATURATED;
            }
        }

        // Magnetometer.
        if !m.effects.magnetometer {
            // No magnetometer: zeros, never fresh.
        } else if self.mag_countdown == 0 {
            self.mag_countdown = m.mag_divider - 1;
            let mut b = math::rotate_nav_to_body(&self.q, &m.mag_field_n_ut);
            for d in m.mag_anomalies.iter().filter(|d| d.active(t)) {
                b = math::add(&b, &d.value);
            }
            b = math::add(&b, &self.mag_residual);
            let mut counts = [0i16; 3];
            let mut sat = false;
            for a in 0..3 {
                b[a] += m.mag_noise_std_ut * self.mag_stream.normal();
                let (c, s) = to_counts(b[a], m.mag_scale_ut_per_count);
                counts[a] = c;
                sat |= s;
            }
            self.mag_hold = (counts, sat, b);
            status |= Status::MAG_FRESH;
        } else {
            self.mag_countdown -= 1;
        }
        if self.mag_hold.1 {
            status |= Status::MAG_SATURATED;
        }

        // Temperature.
        let temp_c = self.temperature(t);
        let (temp, _) = to_counts(temp_c, TEMP_SCALE_C_PER_COUNT);

        let dropped = self.drop_stream.uniform() < m.drop_probability;
        let offset_us = match &fxf {
            Some(x) => {
                let nominal = (k as f64) * 1e6 / m.sample_rate_hz;
                (nominal * (1.0 + m.effects.clock_drift_ppm * 1e-6) + x.stamp_jitter_us)
                    .round()
                    .max(0.0) as u64
            }
            None => ((k as f64) * 1e6 / m.sample_rate_hz).round() as u64,
        };
        let sample = Sample {
            seq: k as u16,
            t_us: m.t0_us.wrapping_add(offset_us as u32),
            n_gyros: m.n_gyros as u8,
            status: Status(status),
            temp,
            accel,
            mag: self.mag_hold.0,
            gyro,
        };
        let truth = Truth {
            t_s: t,
            omega_rad_s: omega,
            q: self.q,
            bias_rad_s,
            n_gyros: m.n_gyros,
        };
        self.k += 1;
        SimStep {
            sample,
            truth,
            dropped,
            gyro_rad_s,
            accel_m_s2: f,
            mag_ut: self.mag_hold.2,
            temp_c,
            accel_outlier: fxf.as_ref().is_some_and(|x| x.accel_outlier),
            gyro_outlier: fxf.as_ref().and_then(|x| x.gyro_outlier),
        }
    }

    /// The effects' terms of the frame at `t` (`None` when every effect is off). Draw
    /// order: outliers (accelerometer process, gyro process), then per gyro in order and
    /// then the accelerometer: jitter, vibration; then the timestamp jitter.
    fn fx_frame(&mut self, t: f64) -> Option<FxFrame> {
        self.fx.as_ref()?;
        let n = self.model.n_gyros;
        let dt = self.model.dt_s;
        let dtemp = self.temperature(t) - self.model.temperature_c;
        let q = self.q;
        let (mut accel_outlier, mut gyro_outlier) = (None, None);
        if let (Some(o), Some(fx)) = (self.model.effects.outliers.clone(), self.fx.as_mut()) {
            let p = 1.0 - (-o.rate_per_s * dt).exp();
            let s = &mut fx.outlier_stream;
            if fx
                .accel_burst
                .step(s, p, o.mean_burst_frames, o.accel_magnitude_m_s2, 1)
            {
                accel_outlier = Some(fx.accel_burst.value);
            }
            if fx
                .gyro_burst
                .step(s, p, o.mean_burst_frames, o.gyro_magnitude_rad_s, n)
            {
                gyro_outlier = Some((fx.gyro_burst.unit, fx.gyro_burst.value));
            }
        }
        let mut out = FxFrame {
            rate: [[0.0; 3]; MAX_GYROS],
            extra: [[0.0; 3]; MAX_GYROS],
            extra_truth: [[0.0; 3]; MAX_GYROS],
            accel: [0.0; 3],
            stamp_jitter_us: 0.0,
            accel_outlier: accel_outlier.is_some(),
            gyro_outlier: gyro_outlier.map(|(i, _)| i),
        };
        for i in 0..n {
            let (offset, r) = (
                self.model.gyros[i].sample_offset_s,
                self.model.gyros[i].lever_arm_m,
            );
            let s = self.instant(t, offset);
            let v = self.vibration_at(s);
            let f_slow = self.specific_force(&q, t, s, &r);
            let f = math::add(&f_slow, &v.accel_m_s2);
            let (k_t, g_s) = match self.fx.as_ref() {
                Some(fx) => (fx.consts.temp_coeff[i], fx.consts.g_sens[i]),
                None => ([0.0; 3], [[0.0; 3]; 3]),
            };
            let thermal = math::scale(&k_t, dtemp);
            out.rate[i] = math::add(&self.traj.rate(s), &v.gyro_rad_s);
            out.extra[i] = math::add(&thermal, &math::mat_vec(&g_s, &f));
            out.extra_truth[i] = math::add(&thermal, &math::mat_vec(&g_s, &f_slow));
            if let Some((u, val)) = gyro_outlier {
                if u == i {
                    out.extra[i] = math::add(&out.extra[i], &val);
                }
            }
        }
        let fx = &self.model.effects;
        let (offset, r) = (fx.accel_sample_offset_s, fx.accel_lever_arm_m);
        let s = self.instant(t, offset);
        let v = self.vibration_at(s);
        out.accel = math::add(&self.specific_force(&q, t, s, &r), &v.accel_m_s2);
        if let Some(val) = accel_outlier {
            out.accel = math::add(&out.accel, &val);
        }
        let sigma = self.model.effects.timestamp_jitter_std_s;
        if let Some(fx) = self.fx.as_mut().filter(|_| sigma > 0.0) {
            out.stamp_jitter_us =
                1e6 * (sigma * fx.timing.normal()).clamp(-5.0 * sigma, 5.0 * sigma);
        }
        if let Some(v) = self.fx.as_mut().and_then(|f| f.vib.as_mut()) {
            v.discard_before(t - dt);
        }
        let drag = self
            .model
            .effects
            .linear
            .as_ref()
            .map_or((0.0, 0.0), |l| (l.thrust_fraction, l.drag_per_s));
        if let (Some(fx), (c, k)) = (self.fx.as_mut(), drag) {
            if k > 0.0 {
                // Exact for a_T held over the frame (effects.rs).
                let a = math::scale(&effects::thrust_accel(&q, self.model.gravity_m_s2), c);
                let e = (-k * dt).exp();
                let gain = (1.0 - e) / k;
                fx.drag_velocity = std::array::from_fn(|i| e * fx.drag_velocity[i] + gain * a[i]);
            }
        }
        Some(out)
    }
}
