//! Raw serde structs of the `[simulator]` TOML section. Units live in the key names; every
//! key has a default, so `[simulator]` alone describes a plausible 200 Hz board at rest.
//! [`SimParams::validate`](crate::sim::SimParams::validate) (in `model.rs`) turns them
//! into a typed, SI [`SimModel`](crate::sim::SimModel).
//!
//! Frames: gyro noise keys are per sensing axis of each gyro; rate and disturbance
//! vectors are in the body frame; the navigation frame is ENU.

use serde::Deserialize;

/// The `[simulator]` section.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Master seed of every random stream (the caller may override it). Default 1.
    pub seed: u64,
    /// Sample rate, Hz; dt = 1 / sample_rate_hz exactly. Must be a whole number of mHz.
    /// Default 200.
    pub sample_rate_hz: f64,
    /// The magnetometer is sampled every `mag_divider` frames (1..=255). Default 1.
    pub mag_divider: u32,
    /// Board clock at the first sample, us (wraps at 2^32). Default 0.
    pub t0_us: u32,
    /// Board id reported in the descriptor. Default 0x5649_4D31 ("VIM1").
    pub board_id: u32,
    /// Gyro full scale, deg/s: 32767 counts = full scale. Default 250.
    pub gyro_full_scale_deg_s: f64,
    /// Accelerometer full scale, standard g (9.80665 m/s^2). Default 8.
    pub accel_full_scale_g: f64,
    /// Magnetometer full scale, uT. Default 1000.
    pub mag_full_scale_ut: f64,
    /// Probability that a frame is not sent (seq and time still advance). Default 0.
    pub drop_probability: f64,

    /// Angle random walk N, deg/sqrt(h). Default 0.5.
    pub arw_deg_per_sqrt_h: f64,
    /// Bias instability B (flicker floor, ADEV = 0.664 B), deg/h. Default 10.
    pub bias_instability_deg_per_h: f64,
    /// Lower end of the tau range over which the flicker ADEV is flat, s. Default 1.
    pub bias_instability_tau_min_s: f64,
    /// Upper end of the tau range over which the flicker ADEV is flat, s. Default 1000.
    pub bias_instability_tau_max_s: f64,
    /// Rate random walk K, deg/h/sqrt(h). Default 3.
    pub rrw_deg_per_h_per_sqrt_h: f64,
    /// Angle quantization Q of the board's integrated angle, arcsec (0 = off). Default 0.
    pub quantization_arcsec: f64,
    /// Std of each gyro's constant turn-on bias, per axis, deg/h. Default 100.
    pub turn_on_bias_deg_per_h: f64,
    /// Std of each gyro's scale-factor error, per axis, ppm. Default 1000.
    pub scale_factor_ppm: f64,
    /// Std of each gyro's random misalignment (rotation vector, per axis), mrad. Default 1.
    pub misalignment_mrad: f64,
    /// Cross-gyro correlation of white rate noise, same on every axis,
    /// in [-1/(N-1), 1]. Default 0.
    pub rho_n: f64,
    /// Cross-gyro correlation of bias drift (RRW and flicker drivers), in [-1/(N-1), 1].
    /// Default 0.
    pub rho_b: f64,
    /// Full N x N white-noise correlation matrix (unit diagonal, PSD); overrides `rho_n`.
    pub r_corr: Option<Vec<Vec<f64>>>,
    /// Full N x N drift correlation matrix (unit diagonal, PSD); overrides `rho_b`.
    pub q_corr: Option<Vec<Vec<f64>>>,
    /// Per-gyro overrides, `[[simulator.gyro]]` with `index` (0-based).
    pub gyro: Vec<GyroOverride>,

    /// Board temperature, mean, degC. Default 25.
    pub temperature_c: f64,
    /// Amplitude of the slow temperature sine, degC. Default 0.
    pub temperature_amplitude_c: f64,
    /// Period of the temperature sine, s. Default 3600.
    pub temperature_period_s: f64,

    /// Accelerometer white-noise density, ug/sqrt(Hz); per-sample std = density *
    /// sqrt(sample_rate_hz) (same convention as N / sqrt(dt)). Default 100.
    pub accel_noise_ug_per_sqrt_hz: f64,
    /// Magnetometer noise, std per fresh sample and axis, uT. Default 0.3.
    pub mag_noise_ut: f64,
    /// A constant field error in the sensor axes (what a hard- and soft-iron calibration
    /// leaves), drawn per seed with this std per axis, uT. Default 0.
    pub mag_residual_ut: f64,
    /// Local gravity, m/s^2 (the accelerometer at rest reads +g up). Default 9.80665.
    pub gravity_m_s2: f64,
    /// Total intensity of the local magnetic field, uT. Default 50.
    pub mag_intensity_ut: f64,
    /// Magnetic dip (inclination), deg, positive = field points down. Default 60.
    pub mag_dip_deg: f64,
    /// Magnetic declination, deg, positive = magnetic north east of true north. Default 0.
    pub mag_declination_deg: f64,

    /// Initial roll (about body x), deg. Default 0.
    pub initial_roll_deg: f64,
    /// Initial pitch (about body y), deg. Default 0.
    pub initial_pitch_deg: f64,
    /// Initial yaw (about Up, counter-clockwise from East; 0 = body x East), deg. Default 0.
    pub initial_yaw_deg: f64,

    /// Motion profile, `[simulator.motion]`. Default static.
    pub motion: MotionParams,
    /// Linear-acceleration bursts, `[[simulator.accel_burst]]` (accelerometer only).
    pub accel_burst: Vec<AccelBurst>,
    /// Magnetic anomalies, `[[simulator.mag_anomaly]]` (magnetometer only).
    pub mag_anomaly: Vec<MagAnomaly>,

    // Platform effects (issue 14): every one is off by default, and with all of them off
    // the simulator draws exactly what it drew before they existed.
    /// The board has a magnetometer. `false`: the magnetometer channel reads 0 and is never
    /// fresh (a gyro + accelerometer board). Default true.
    pub magnetometer: bool,
    /// Sampling instant of every gyro relative to the frame's nominal instant `k dt`, us
    /// (per gyro: `[[simulator.gyro]] sample_offset_us`); |offset| <= dt. Default 0.
    pub gyro_sample_offset_us: f64,
    /// Sampling instant of the accelerometer relative to `k dt`, us; |offset| <= dt.
    /// Default 0.
    pub accel_sample_offset_us: f64,
    /// Std of the white jitter of every sensor's sampling instant (each gyro and the
    /// accelerometer, drawn independently per frame), us; <= dt / 10. Default 0.
    pub sample_jitter_us: f64,
    /// Std of the white jitter of the board's timestamp of each frame (the instant it
    /// stamps, not the instant the sensors sample), us; <= dt / 10. Default 0.
    pub timestamp_jitter_us: f64,
    /// Rate error of the board clock, ppm: frame k is stamped `k dt (1 + ppm 1e-6)` while
    /// the sensors sample at `k dt`; |ppm| <= 1000. Default 0.
    pub clock_drift_ppm: f64,
    /// Position of the accelerometer relative to the centre of rotation, body frame, m
    /// (centripetal `omega x (omega x r)` and tangential `alpha x r` acceleration). Default 0.
    pub accel_lever_arm_m: [f64; 3],
    /// Std of each gyro's bias temperature coefficient, per axis, deg/s per degC (bias
    /// `k (T - temperature_c)`). Default 0.
    pub bias_temp_coeff_deg_s_per_c: f64,
    /// Std of every entry of each gyro's g-sensitivity matrix G (bias `G f`, f the specific
    /// force at the gyro in g), deg/s per g. Default 0.
    pub g_sensitivity_deg_s_per_g: f64,
    /// Self-heating after power-on: the temperature rises by this much, degC, as
    /// `1 - exp(-t / temperature_warmup_time_s)`. Default 0.
    pub temperature_warmup_c: f64,
    /// Time constant of the warm-up, s. Default 300.
    pub temperature_warmup_time_s: f64,
    /// Vibration of the frame, `[simulator.vibration]`. Default none.
    pub vibration: Option<VibrationParams>,
    /// Linear acceleration of the platform, `[simulator.linear_accel]`. Default none
    /// (pure rotation about the centre of rotation).
    pub linear_accel: Option<LinearAccelParams>,
    /// Occasional outlier bursts, `[simulator.outliers]`. Default none.
    pub outliers: Option<OutlierParams>,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            seed: 1,
            sample_rate_hz: 200.0,
            mag_divider: 1,
            t0_us: 0,
            board_id: 0x5649_4D31,
            gyro_full_scale_deg_s: 250.0,
            accel_full_scale_g: 8.0,
            mag_full_scale_ut: 1000.0,
            drop_probability: 0.0,
            arw_deg_per_sqrt_h: 0.5,
            bias_instability_deg_per_h: 10.0,
            bias_instability_tau_min_s: 1.0,
            bias_instability_tau_max_s: 1000.0,
            rrw_deg_per_h_per_sqrt_h: 3.0,
            quantization_arcsec: 0.0,
            turn_on_bias_deg_per_h: 100.0,
            scale_factor_ppm: 1000.0,
            misalignment_mrad: 1.0,
            rho_n: 0.0,
            rho_b: 0.0,
            r_corr: None,
            q_corr: None,
            gyro: Vec::new(),
            temperature_c: 25.0,
            temperature_amplitude_c: 0.0,
            temperature_period_s: 3600.0,
            accel_noise_ug_per_sqrt_hz: 100.0,
            mag_noise_ut: 0.3,
            mag_residual_ut: 0.0,
            gravity_m_s2: crate::estimation::units::STANDARD_GRAVITY,
            mag_intensity_ut: 50.0,
            mag_dip_deg: 60.0,
            mag_declination_deg: 0.0,
            initial_roll_deg: 0.0,
            initial_pitch_deg: 0.0,
            initial_yaw_deg: 0.0,
            motion: MotionParams::Static,
            accel_burst: Vec::new(),
            mag_anomaly: Vec::new(),
            magnetometer: true,
            gyro_sample_offset_us: 0.0,
            accel_sample_offset_us: 0.0,
            sample_jitter_us: 0.0,
            timestamp_jitter_us: 0.0,
            clock_drift_ppm: 0.0,
            accel_lever_arm_m: [0.0; 3],
            bias_temp_coeff_deg_s_per_c: 0.0,
            g_sensitivity_deg_s_per_g: 0.0,
            temperature_warmup_c: 0.0,
            temperature_warmup_time_s: 300.0,
            vibration: None,
            linear_accel: None,
            outliers: None,
        }
    }
}

impl SimParams {
    /// A board with every error source off (no noise, no bias, no scale or misalignment
    /// error, no drops): the starting point of exact tests.
    pub fn ideal() -> Self {
        Self {
            arw_deg_per_sqrt_h: 0.0,
            bias_instability_deg_per_h: 0.0,
            rrw_deg_per_h_per_sqrt_h: 0.0,
            turn_on_bias_deg_per_h: 0.0,
            scale_factor_ppm: 0.0,
            misalignment_mrad: 0.0,
            accel_noise_ug_per_sqrt_hz: 0.0,
            mag_noise_ut: 0.0,
            ..Self::default()
        }
    }
}

/// `[[simulator.gyro]]`: overrides of the array-wide values for gyro `index` (0-based).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroOverride {
    pub index: usize,
    pub gyro_full_scale_deg_s: Option<f64>,
    pub arw_deg_per_sqrt_h: Option<f64>,
    pub bias_instability_deg_per_h: Option<f64>,
    pub rrw_deg_per_h_per_sqrt_h: Option<f64>,
    pub quantization_arcsec: Option<f64>,
    pub turn_on_bias_deg_per_h: Option<f64>,
    pub scale_factor_ppm: Option<f64>,
    pub misalignment_mrad: Option<f64>,
    /// A fixed bias added to the random turn-on bias, sensor axes x, y, z, deg/h.
    pub bias_offset_deg_per_h: Option<[f64; 3]>,
    /// Position of this gyro relative to the centre of rotation, body frame, m (the
    /// specific force its g-sensitivity sees). Default [0, 0, 0].
    pub lever_arm_m: Option<[f64; 3]>,
    /// This gyro's sampling instant relative to `k dt`, us (overrides
    /// `gyro_sample_offset_us`).
    pub sample_offset_us: Option<f64>,
    /// A fixed bias temperature coefficient, sensor axes, deg/s per degC (replaces the
    /// random one).
    pub bias_temp_coeff_deg_s_per_c: Option<[f64; 3]>,
    /// A fixed g-sensitivity matrix, rows sensor axes, columns body-frame specific force,
    /// deg/s per g (replaces the random one).
    pub g_sensitivity_deg_s_per_g: Option<[[f64; 3]; 3]>,
}

/// An axis: `"x"`, `"y"`, `"z"`, `"-x"`, `"-y"`, `"-z"` or a (normalized) body vector.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum AxisParam {
    Name(String),
    Vector([f64; 3]),
}

/// `[simulator.motion]`, tagged by `kind`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum MotionParams {
    /// At rest at the initial attitude.
    #[default]
    Static,
    /// Rate-table steps; overlapping steps add.
    Steps { steps: Vec<RateStep> },
    /// `omega(t) = amplitude_deg_s sin(2 pi frequency_hz t + phase_deg) * axis`.
    Sine {
        axis: AxisParam,
        amplitude_deg_s: f64,
        frequency_hz: f64,
        #[serde(default)]
        phase_deg: f64,
    },
    /// Band-limited random rate: on each body axis a sum of `components` sinusoids with
    /// frequencies uniform in (0, bandwidth_hz], random phases, rms `rms_deg_s` per axis.
    Random {
        rms_deg_s: f64,
        bandwidth_hz: f64,
        #[serde(default = "default_components")]
        components: usize,
    },
    /// As `random`, with its own rms on each body axis (x, y, z), deg/s (a vehicle turns
    /// about z far more than it rolls), and frequencies uniform in [low_hz, bandwidth_hz]
    /// (a lower edge bounds the attitude excursion, ~ rms / (2 pi low_hz) per component).
    #[serde(rename = "random_axes")]
    RandomAxes {
        rms_deg_s: [f64; 3],
        #[serde(default)]
        low_hz: f64,
        bandwidth_hz: f64,
        #[serde(default = "default_components")]
        components: usize,
    },
}

fn default_components() -> usize {
    16
}

/// One rate-table step: either `axis` + `rate_deg_s`, or `rate_vector_deg_s`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateStep {
    pub start_s: f64,
    pub duration_s: f64,
    pub axis: Option<AxisParam>,
    pub rate_deg_s: Option<f64>,
    /// Body rate vector, deg/s.
    pub rate_vector_deg_s: Option<[f64; 3]>,
}

/// Linear acceleration added to the accelerometer's specific force (not to the attitude).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelBurst {
    pub start_s: f64,
    pub duration_s: f64,
    pub magnitude_m_s2: f64,
    /// Body-frame direction (normalized). Default [1, 0, 0].
    #[serde(default = "default_direction")]
    pub direction: [f64; 3],
}

fn default_direction() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}

/// How the sensor turns the frame's vibration (generated at `internal_rate_hz`) into
/// samples at the output rate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AntiAliasParam {
    /// Point sampling at the sampling instant: an ADC without an anti-alias filter; every
    /// component above Nyquist folds into the band unattenuated.
    #[default]
    None,
    /// A first-order low-pass at `cutoff_hz`, run at the internal rate, then point sampled.
    FirstOrder,
    /// The mean over the output period ending at the sampling instant (an integrating or
    /// strapdown-integration output, e.g. delta-angle / delta-velocity sensors): a sinc
    /// response with zeros at multiples of the output rate.
    Average,
}

/// `[simulator.vibration]`: vibration of the frame, the same at every sensor (rigid
/// frame), seen by the accelerometer (linear) and by every gyro (angular, through its
/// mounting). Broadband white noise plus rotor harmonics, generated at
/// `internal_rate_hz`, then filtered per `filter` and sampled at each sensor's instant.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VibrationParams {
    /// Rate at which the vibration is generated, Hz (>= 2 x sample rate and >= 4 x the
    /// highest harmonic). Default 4000.
    #[serde(default = "default_internal_rate")]
    pub internal_rate_hz: f64,
    /// `none` (default), `first_order` or `average`.
    #[serde(default)]
    pub filter: AntiAliasParam,
    /// Corner of the first-order filter, Hz (`filter = "first_order"` only).
    pub cutoff_hz: Option<f64>,
    /// One-sided density of the broadband linear vibration over [0, internal_rate_hz / 2],
    /// per body axis, m/s^2/sqrt(Hz). Default 0.
    #[serde(default)]
    pub accel_density_m_s2_per_sqrt_hz: [f64; 3],
    /// The same for the angular vibration, deg/s/sqrt(Hz). Default 0.
    #[serde(default)]
    pub gyro_density_deg_s_per_sqrt_hz: [f64; 3],
    /// Relative std of the rotor speed (a first-order Gauss-Markov factor on every
    /// harmonic's frequency), dimensionless. Default 0.
    #[serde(default)]
    pub speed_wander: f64,
    /// Correlation time of the rotor-speed wander, s. Default 1.
    #[serde(default = "default_wander_time")]
    pub speed_wander_time_s: f64,
    /// Rotor harmonics, `[[simulator.vibration.harmonic]]`.
    #[serde(default)]
    pub harmonic: Vec<HarmonicParams>,
}

fn default_internal_rate() -> f64 {
    4000.0
}

fn default_wander_time() -> f64 {
    1.0
}

/// One harmonic: `A sin(theta(t) + psi)` per axis, `d theta / dt = 2 pi f (1 + wander)`,
/// random phases `psi`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HarmonicParams {
    /// Frequency at the nominal rotor speed, Hz.
    pub frequency_hz: f64,
    /// Peak linear acceleration per body axis, m/s^2. Default 0.
    #[serde(default)]
    pub accel_amplitude_m_s2: [f64; 3],
    /// Peak angular rate per body axis, deg/s. Default 0.
    #[serde(default)]
    pub gyro_amplitude_deg_s: [f64; 3],
}

/// `[simulator.linear_accel]`: the platform's linear acceleration (what the accelerometer
/// sees besides gravity; the attitude is unchanged).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearAccelParams {
    /// Velocity constant in the body frame, m/s (a vehicle's forward speed): transport
    /// acceleration `omega x v` (centripetal in turns). Default 0.
    #[serde(default)]
    pub body_velocity_m_s: [f64; 3],
    /// Band-limited random acceleration, rms per body axis, m/s^2 (sum of `components`
    /// sinusoids per axis, frequencies uniform in (0, bandwidth_hz]). Default 0.
    #[serde(default)]
    pub random_rms_m_s2: [f64; 3],
    /// Bandwidth of the random acceleration, Hz. Default 1.
    #[serde(default = "default_linear_bandwidth")]
    pub random_bandwidth_hz: f64,
    /// Lower edge of the random acceleration's band, Hz (frequencies uniform in
    /// `[random_low_hz, random_bandwidth_hz]`). Default 0.
    #[serde(default)]
    pub random_low_hz: f64,
    /// The random acceleration along `body_velocity_m_s` is the derivative of the speed:
    /// the body velocity is `v0 + e0 int_0^t (e0 . a) dt` (`e0` its direction), so a
    /// vehicle's speed changes with its longitudinal acceleration instead of being held.
    /// Needs `random_low_hz > 0` (a bounded speed) and a non-zero `body_velocity_m_s`.
    /// Default false.
    #[serde(default)]
    pub speed_from_accel: bool,
    #[serde(default = "default_components")]
    pub components: usize,
    /// Thrust coupling c in [0, 1] of a multirotor holding altitude: the gravity part of
    /// the specific force becomes `(1 - c) C' g_up + c [0, 0, g / C_zz]` (thrust along
    /// body z whose vertical component carries the weight; tilting accelerates the
    /// platform horizontally). Default 0.
    #[serde(default)]
    pub thrust_fraction: f64,
    /// Linear drag of that horizontal motion, 1/s (rotor drag, linear in the velocity:
    /// Martin & Salaun, "The true role of accelerometer feedback in quadrotor control",
    /// ICRA 2010; Leishman et al., "Quadrotors and accelerometers", IEEE Control Systems
    /// 34(1), 2014): the horizontal acceleration is `c a_T - k v`, `dv/dt` of it, so a held
    /// tilt ends in a steady velocity, not an ever faster one, and the specific force's
    /// long-run average is gravity again. Default 0 (no drag: the velocity grows as long as
    /// the tilt is held).
    #[serde(default)]
    pub drag_per_s: f64,
}

fn default_linear_bandwidth() -> f64 {
    1.0
}

/// `[simulator.outliers]`: bursts of wild readings (shocks, bus glitches). Bursts start as
/// a Poisson process and last a geometric number of frames.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutlierParams {
    /// Mean number of bursts per second (accelerometer and gyro bursts each), 1/s.
    pub rate_per_s: f64,
    /// Mean burst length, frames (>= 1). Default 3.
    #[serde(default = "default_burst_len")]
    pub mean_burst_frames: f64,
    /// Size of an accelerometer outlier (random direction, held for the burst), m/s^2
    /// (0: the accelerometer has none). Default 0.
    #[serde(default)]
    pub accel_magnitude_m_s2: f64,
    /// Size of a gyro outlier (one random gyro, random direction), deg/s (0: none).
    /// Default 0.
    #[serde(default)]
    pub gyro_magnitude_deg_s: f64,
}

fn default_burst_len() -> f64 {
    3.0
}

/// Extra magnetic field seen by the magnetometer (not by the attitude).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagAnomaly {
    pub start_s: f64,
    pub duration_s: f64,
    /// Body-frame extra field, uT.
    pub field_ut: [f64; 3],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        simulator: SimParams,
    }

    #[test]
    fn an_empty_section_gives_the_defaults() {
        let f: File = toml::from_str("[simulator]\n").unwrap();
        assert_eq!(f.simulator, SimParams::default());
        assert_eq!(f.simulator.sample_rate_hz, 200.0);
        assert_eq!(f.simulator.motion, MotionParams::Static);
    }

    #[test]
    fn every_motion_kind_and_disturbance_parses() {
        let text = r#"
            [simulator]
            seed = 7
            rho_b = -0.2
            r_corr = [[1.0, 0.5], [0.5, 1.0]]
            [[simulator.gyro]]
            index = 1
            arw_deg_per_sqrt_h = 0.2
            bias_offset_deg_per_h = [10.0, 0.0, -5.0]
            [simulator.motion]
            kind = "steps"
            steps = [
              { start_s = 1.0, duration_s = 2.0, axis = "z", rate_deg_s = 90.0 },
              { start_s = 4.0, duration_s = 1.0, rate_vector_deg_s = [1.0, 2.0, 3.0] },
              { start_s = 6.0, duration_s = 1.0, axis = [1.0, 1.0, 0.0], rate_deg_s = 5.0 },
            ]
            [[simulator.accel_burst]]
            start_s = 3.0
            duration_s = 0.5
            magnitude_m_s2 = 4.0
            [[simulator.mag_anomaly]]
            start_s = 3.0
            duration_s = 0.5
            field_ut = [20.0, 0.0, 0.0]
        "#;
        let f: File = toml::from_str(text).unwrap();
        let p = f.simulator;
        assert_eq!(p.seed, 7);
        assert_eq!(p.gyro[0].index, 1);
        assert_eq!(p.accel_burst[0].direction, [1.0, 0.0, 0.0]);
        match &p.motion {
            MotionParams::Steps { steps } => {
                assert_eq!(steps.len(), 3);
                assert_eq!(steps[0].axis, Some(AxisParam::Name("z".into())));
                assert_eq!(steps[2].axis, Some(AxisParam::Vector([1.0, 1.0, 0.0])));
            }
            other => panic!("{other:?}"),
        }
        let sine: File = toml::from_str(
            "[simulator.motion]\nkind = \"sine\"\naxis = \"x\"\namplitude_deg_s = 30.0\nfrequency_hz = 0.5\n",
        )
        .unwrap();
        assert!(
            matches!(sine.simulator.motion, MotionParams::Sine { phase_deg, .. } if phase_deg == 0.0)
        );
        let random: File = toml::from_str(
            "[simulator.motion]\nkind = \"random\"\nrms_deg_s = 20.0\nbandwidth_hz = 2.0\n",
        )
        .unwrap();
        assert!(matches!(
            random.simulator.motion,
            MotionParams::Random { components: 16, .. }
        ));
    }

    #[test]
    fn unknown_keys_are_rejected() {
        assert!(toml::from_str::<File>("[simulator]\nsample_rate = 100.0\n").is_err());
        assert!(toml::from_str::<File>(
            "[simulator.motion]\nkind = \"sine\"\naxis = \"x\"\namplitude_deg_s = 1.0\nfrequency_hz = 1.0\nfoo = 1\n"
        )
        .is_err());
        assert!(toml::from_str::<File>("[simulator.motion]\nkind = \"spin\"\n").is_err());
        assert!(toml::from_str::<File>("[[simulator.gyro]]\nindex = 0\narw = 1.0\n").is_err());
    }
}
