//! [`AttitudeSettings`] (units in every field name, a [`AttitudeSettings::DEFAULT`]
//! constant, as in xioTechnologies/Fusion), their validation into the filter's derived
//! constants, and [`AttitudeError`].
//!
//! Reference vectors in the navigation frame (ENU), the same formulas as the simulator:
//!
//! ```text
//! r_a = [0, 0, g]                                   (m/s^2; the accelerometer at rest reads +g up)
//! r_m = F [cos I sin D, cos I cos D, -sin I]        (uT; dip I down positive, declination D east positive)
//! ```
//!
//! Magnetometer calibration, applied to every raw reading: `m_cal = S (m_raw - h)` with the
//! hard-iron offset `h` (uT) and the soft-iron matrix `S` (dimensionless).

use crate::estimation::allan::chi2_quantile;
use crate::estimation::math::{self, Mat3, Quat, Vec3};
use crate::estimation::units::{
    DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H, STANDARD_GRAVITY,
};

/// How the filter gets its first attitude.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum InitialAttitude {
    /// [`AttitudeFilter::step`](super::AttitudeFilter::step) averages the accelerometer (and
    /// magnetometer) over `averaging_s` seconds of board time, carried along with the gyro's
    /// rotation (no rest needed), then runs TRIAD (tilt only, yaw 0 and unobservable, when
    /// no magnetometer sample arrived; the identity, all unobservable, without an
    /// accelerometer). The direct API waits for
    /// [`init_triad`](super::AttitudeFilter::init_triad) or
    /// [`set_attitude`](super::AttitudeFilter::set_attitude).
    Triad { averaging_s: f64 },
    /// Start at this attitude (body -> ENU, `[w, x, y, z]`, normalised on validation).
    Quaternion { q: Quat },
}

/// Settings of the attitude filter. Angles the user types are in degrees, noise terms SI.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeSettings {
    /// White rate noise density of the virtual gyro (its ARW `N_vg`), rad/s/sqrt(Hz) =
    /// rad/sqrt(s).
    pub gyro_noise_density_rad_per_sqrt_s: f64,
    /// Rate random walk of the virtual gyro's bias `K_vg`, rad/s/sqrt(s).
    pub gyro_bias_random_walk_rad_s_per_sqrt_s: f64,
    /// Std of the residual bias at initialisation, per axis, rad/s.
    pub initial_bias_std_rad_s: f64,
    /// Std of roll and pitch after `set_attitude`, `init_triad`, `init_tilt`, a
    /// configured quaternion and a tilt recovery, deg (the automatic start computes its
    /// own from the data).
    pub initial_tilt_std_deg: f64,
    /// Std of yaw after a TRIAD start (also the automatic one), `set_attitude`, a
    /// configured quaternion and a yaw recovery, deg. Without a magnetometer yaw starts with
    /// the variance of an unknown angle instead.
    pub initial_yaw_std_deg: f64,
    /// Accelerometer noise, std per sample and axis, m/s^2: the sensor's own white noise
    /// (its datasheet's noise density times sqrt(sample rate / 2)). With
    /// `accel_adaptive` it is the floor under the estimated vibration; without, the
    /// whole measurement noise.
    pub accel_noise_std_m_s2: f64,
    /// `true` (default): the accelerometer's measurement noise is estimated online from
    /// the specific force's spread about its gyro-transported mean (`adapt.rs`) and the
    /// gates scale with it; `false`: the fixed `accel_noise_std_m_s2` and norm gate.
    pub accel_adaptive: bool,
    /// Time constant of that estimate and of the transported mean (the initial averages
    /// too), s.
    pub accel_noise_time_constant_s: f64,
    /// The accelerometer is used only while `| |y_a| - g | <` this, m/s^2 (adaptive: or
    /// `sqrt(chi2_1(p))` times the estimated per-sample spread, whichever is larger; and
    /// the transported mean's norm within this plus three of its own std of `g`).
    pub accel_norm_gate_m_s2: f64,
    /// Probability of the chi-square(3) innovation gate of the accelerometer, in (0, 1).
    pub accel_gate_probability: f64,
    /// Window of the fit of the body velocity from the turns, s (`turns.rs`): the
    /// accelerometer update takes the turns' centripetal acceleration `omega x v_hat` off
    /// its readings where the fit resolves `v_hat`. 0 disables the correction; otherwise
    /// at least 2 s (the fit needs two 2 s blocks in its `2 T` window).
    pub accel_turn_time_constant_s: f64,
    /// Magnetometer noise after calibration, std per sample and axis, uT.
    pub mag_noise_std_ut: f64,
    /// The magnetometer is used only while `| |m_cal| - F | <` this, uT.
    pub mag_norm_gate_ut: f64,
    /// ... and while its dip (against the estimated vertical) is within this of the
    /// reference dip, deg.
    pub mag_dip_gate_deg: f64,
    /// Probability of the magnetometer's chi-square gate (1 dof heading-only, 3 dof full).
    pub mag_gate_probability: f64,
    /// Std per sensor axis of the magnetometer's constant calibration residual (the hard
    /// iron a calibration leaves, in the calibrated field), uT. Not estimated: the filter
    /// carries its cross-covariance with the error (a Schmidt consider parameter,
    /// `update.rs`, "The magnetometer's residual"), so the heading it reports is no surer
    /// than the field is known. 0: the field is exact.
    pub mag_residual_std_ut: f64,
    /// `true` (default): the magnetometer corrects yaw only (a scalar heading innovation,
    /// gain restricted to rotations about the vertical); `false`: full 3D vector update.
    pub mag_heading_only: bool,
    /// Local gravity, m/s^2.
    pub gravity_m_s2: f64,
    /// Total intensity of the reference field `F`, uT.
    pub mag_intensity_ut: f64,
    /// Reference dip (inclination) `I`, deg, positive = field points down; |I| <= 89.
    pub mag_dip_deg: f64,
    /// Declination `D`, deg, positive = magnetic north east of true north.
    pub mag_declination_deg: f64,
    /// Hard-iron offset `h`, uT, sensor axes.
    pub mag_hard_iron_ut: [f64; 3],
    /// Soft-iron matrix `S` (row major, dimensionless, non-singular).
    pub mag_soft_iron: [[f64; 3]; 3],
    /// After this long (board time, s) without an accepted update of a sensor, the next
    /// reading that passes the attitude-independent gates is used even if it fails the
    /// chi-square gate: tilt (accelerometer) or yaw (magnetometer) is realigned to it and
    /// the covariance inflated by the correction. 0 disables recovery.
    pub recovery_timeout_s: f64,
    /// How the first attitude is obtained.
    pub initial_attitude: InitialAttitude,
}

impl AttitudeSettings {
    /// Chosen on principles, not fitted to any data set:
    /// - gyro noise: a four-gyro consumer array (ARW 0.3 deg/sqrt(h) / 2); the pipeline
    ///   replaces both gyro terms by the first level's own figures;
    /// - `accel_noise_std_m_s2 = 0.02`: consumer accelerometers have noise densities of 70
    ///   (TDK ICM-42688-P datasheet) to 180 ug/sqrt(Hz) (Bosch BMI160 datasheet); at 100 to
    ///   200 Hz, `sigma = n g sqrt(f / 2)` is 0.005 to 0.018 m/s^2 per sample, rounded up. With `accel_adaptive` it is only the floor:
    ///   what a platform adds (vibration, linear acceleration) is measured, so nothing
    ///   about the platform has to be known in advance;
    /// - `accel_noise_time_constant_s = 1`: the estimate averages `2 tau / dt` readings
    ///   (240 at 120 Hz: a relative std of sqrt(2 / (3 x 240)) = 5 % on the variance) and
    ///   follows a change of regime (take-off, a manoeuvre, a road surface) within about a
    ///   second; rotor and engine vibration (tens to hundreds of Hz, aliased or not) is many
    ///   periods inside it; the same second as the initial average;
    /// - `accel_norm_gate_m_s2 = 0.5`: on a quiet board, a reading 0.5 m/s^2 off `g` is
    ///   linear acceleration; with vibration the gate widens with the measured spread
    ///   (`sqrt(chi2_1(0.999)) = 3.3` sigma) so that it keeps rejecting only outliers;
    /// - gates at probability 0.999: one good reading in a thousand refused;
    /// - `accel_turn_time_constant_s = 20`: the exponential window holds about 40 s,
    ///   twenty of the 2 s blocks the fit's covariance is measured over (`turns.rs`),
    ///   enough for a few turns at city speeds; a step in speed is 63 % followed after
    ///   20 s and 78 % after 30 s.
    ///   The fit corrects only components it resolves at 99.9 %, so a platform with no
    ///   steady body velocity (a hand) is left as it was, and a slowly flying rotor gets a
    ///   small correction (the seven real quadrotor flights: each roll and pitch within
    ///   0.12 deg of the fit off);
    /// - a 0.3 uT magnetometer (inflated to 0.5 uT for the residuals that vary with the
    ///   attitude), the simulator's default field (50 uT, dip 60 deg, declination 0): set
    ///   the local field;
    /// - `mag_residual_std_ut = 0`: the field taken as exact, since a residual the data do
    ///   not have costs accuracy (0.5 uT assumed on the clean simulated manoeuvre: yaw RMS
    ///   0.024 -> 0.19 deg). Set it from your calibration's residual (after a hard- and
    ///   soft-iron calibration such as Gebre-Egziabher, Elkaim, Powell and Parkinson,
    ///   "Calibration of strapdown magnetometers in magnetic field domain", J. Aerospace
    ///   Engineering 19(2), 2006): 0.5 uT, 1 % of a 50 uT field, is about 1 deg of heading
    ///   at dip 60 deg. Left at 0 with 0.5 uT in the simulated field, the attitude NEES of
    ///   the vehicle and the hand-held was 41 and 19 (`docs/attitude/DISCUSSION.md`);
    /// - `initial_tilt_std_deg`, `initial_yaw_std_deg`: for [`InitialAttitude::Quaternion`],
    ///   `set_attitude` and the recoveries; the automatic start computes its tilt variance
    ///   from the data, and its yaw variance without a magnetometer is an unknown angle's.
    pub const DEFAULT: Self = Self {
        gyro_noise_density_rad_per_sqrt_s: 0.15 * DEG_PER_SQRT_H,
        gyro_bias_random_walk_rad_s_per_sqrt_s: 10.0 * DEG_PER_H_PER_SQRT_H,
        initial_bias_std_rad_s: 720.0 * DEG_PER_H,
        initial_tilt_std_deg: 2.0,
        initial_yaw_std_deg: 10.0,
        accel_noise_std_m_s2: 0.02,
        accel_adaptive: true,
        accel_noise_time_constant_s: 1.0,
        accel_norm_gate_m_s2: 0.5,
        accel_gate_probability: 0.999,
        accel_turn_time_constant_s: 20.0,
        mag_noise_std_ut: 0.5,
        mag_residual_std_ut: 0.0,
        mag_norm_gate_ut: 10.0,
        mag_dip_gate_deg: 10.0,
        mag_gate_probability: 0.999,
        mag_heading_only: true,
        gravity_m_s2: STANDARD_GRAVITY,
        mag_intensity_ut: 50.0,
        mag_dip_deg: 60.0,
        mag_declination_deg: 0.0,
        mag_hard_iron_ut: [0.0; 3],
        mag_soft_iron: math::I3,
        recovery_timeout_s: 15.0,
        initial_attitude: InitialAttitude::Triad { averaging_s: 1.0 },
    };
}

impl Default for AttitudeSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Errors of the attitude filter (construction and initialisation; per-sample rejections
/// are flags, never errors).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AttitudeError {
    #[error("invalid attitude setting `{field}`: {reason}")]
    InvalidSetting { field: &'static str, reason: String },
    #[error("`{what}` is not a finite non-zero vector: {value:?}")]
    InvalidVector { what: &'static str, value: [f64; 3] },
    #[error("`{what}` is not a finite non-zero quaternion: {value:?}")]
    InvalidQuaternion { what: &'static str, value: [f64; 4] },
    #[error(
        "accelerometer norm {norm_m_s2} m/s^2 is not gravity {gravity_m_s2} m/s^2 \
         within the norm gate: not at rest"
    )]
    AccelNotAtRest { norm_m_s2: f64, gravity_m_s2: f64 },
    #[error(
        "magnetometer disturbed: norm {norm_ut} uT (reference {reference_ut}), \
         dip {dip_deg} deg (reference {reference_dip_deg})"
    )]
    MagDisturbed {
        norm_ut: f64,
        reference_ut: f64,
        dip_deg: f64,
        reference_dip_deg: f64,
    },
    #[error(
        "TRIAD is degenerate: gravity and field are {angle_deg} deg apart \
         (need at least {min_deg} deg): no horizontal field, yaw unobservable"
    )]
    DegenerateTriad { angle_deg: f64, min_deg: f64 },
}

/// Smallest angle between gravity and the field that TRIAD accepts, deg.
pub const TRIAD_MIN_ANGLE_DEG: f64 = 5.0;

/// Validated settings and the constants derived from them (SI).
#[derive(Clone, Copy, Debug)]
pub(super) struct Derived {
    pub n2: f64,
    pub k2: f64,
    pub bias_var: f64,
    pub tilt_var: f64,
    pub yaw_var: f64,
    pub accel_var: f64,
    pub accel_gate: f64,
    pub accel_chi2: f64,
    /// `sqrt(chi2_1(accel_gate_probability))`: the per-sample norm gate in sigmas.
    pub accel_norm_sigmas: f64,
    pub accel_tau_s: f64,
    /// `accel_turn_time_constant_s`, `None` when 0.
    pub turn_tau_s: Option<f64>,
    pub mag_var: f64,
    /// `mag_residual_std_ut^2`, uT^2 per axis.
    pub mag_residual_var: f64,
    pub mag_gate: f64,
    pub dip_gate_rad: f64,
    pub mag_chi2_1: f64,
    pub mag_chi2_3: f64,
    pub gravity: f64,
    pub r_a: Vec3,
    pub r_m: Vec3,
    pub r_m_norm: f64,
    pub dip_rad: f64,
    pub hard_iron: Vec3,
    pub soft_iron: Mat3,
    pub recovery_s: f64,
    /// `Some` for [`InitialAttitude::Quaternion`] (normalised).
    pub q0: Option<Quat>,
    pub averaging_s: f64,
}

fn check(field: &'static str, ok: bool, v: f64, rule: &str) -> Result<f64, AttitudeError> {
    if ok && v.is_finite() {
        Ok(v)
    } else {
        Err(AttitudeError::InvalidSetting {
            field,
            reason: format!("{v} must be {rule}"),
        })
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<f64, AttitudeError> {
    check(field, v >= 0.0, v, "finite and >= 0")
}

fn positive(field: &'static str, v: f64) -> Result<f64, AttitudeError> {
    check(field, v > 0.0, v, "finite and > 0")
}

fn probability(field: &'static str, v: f64) -> Result<f64, AttitudeError> {
    check(field, v > 0.0 && v < 1.0, v, "in (0, 1)")
}

impl AttitudeSettings {
    pub(super) fn derive(&self) -> Result<Derived, AttitudeError> {
        let n = non_negative(
            "gyro_noise_density_rad_per_sqrt_s",
            self.gyro_noise_density_rad_per_sqrt_s,
        )?;
        let k = non_negative(
            "gyro_bias_random_walk_rad_s_per_sqrt_s",
            self.gyro_bias_random_walk_rad_s_per_sqrt_s,
        )?;
        let b0 = non_negative("initial_bias_std_rad_s", self.initial_bias_std_rad_s)?;
        let tilt = positive("initial_tilt_std_deg", self.initial_tilt_std_deg)? * DEG;
        let yaw = positive("initial_yaw_std_deg", self.initial_yaw_std_deg)? * DEG;
        let sa = positive("accel_noise_std_m_s2", self.accel_noise_std_m_s2)?;
        let ga = positive("accel_norm_gate_m_s2", self.accel_norm_gate_m_s2)?;
        let tau_a = positive(
            "accel_noise_time_constant_s",
            self.accel_noise_time_constant_s,
        )?;
        let pa = probability("accel_gate_probability", self.accel_gate_probability)?;
        let tau_turn = check(
            "accel_turn_time_constant_s",
            self.accel_turn_time_constant_s == 0.0
                || self.accel_turn_time_constant_s >= super::turns::MIN_WINDOW_S,
            self.accel_turn_time_constant_s,
            &format!("0 (off) or >= {} s", super::turns::MIN_WINDOW_S),
        )?;
        let sm = positive("mag_noise_std_ut", self.mag_noise_std_ut)?;
        let sc = non_negative("mag_residual_std_ut", self.mag_residual_std_ut)?;
        let gm = positive("mag_norm_gate_ut", self.mag_norm_gate_ut)?;
        let gd = positive("mag_dip_gate_deg", self.mag_dip_gate_deg)? * DEG;
        let pm = probability("mag_gate_probability", self.mag_gate_probability)?;
        let g = positive("gravity_m_s2", self.gravity_m_s2)?;
        let f = positive("mag_intensity_ut", self.mag_intensity_ut)?;
        let dip_deg = self.mag_dip_deg;
        check(
            "mag_dip_deg",
            dip_deg.abs() <= 89.0,
            dip_deg,
            "in [-89, 89]",
        )?;
        let decl = check(
            "mag_declination_deg",
            self.mag_declination_deg.abs() <= 180.0,
            self.mag_declination_deg,
            "in [-180, 180]",
        )? * DEG;
        for v in self.mag_hard_iron_ut {
            check("mag_hard_iron_ut", true, v, "finite")?;
        }
        for v in self.mag_soft_iron.iter().flatten() {
            check("mag_soft_iron", true, *v, "finite")?;
        }
        let d = math::det(&self.mag_soft_iron);
        check(
            "mag_soft_iron",
            d.abs() > 1e-9,
            d,
            "a determinant away from 0",
        )?;
        let recovery = non_negative("recovery_timeout_s", self.recovery_timeout_s)?;
        let (q0, averaging_s) = match self.initial_attitude {
            InitialAttitude::Triad { averaging_s } => (
                None,
                non_negative("initial_attitude.averaging_s", averaging_s)?,
            ),
            InitialAttitude::Quaternion { q } => match math::qnormalize(&q) {
                Some(q) => (Some(q), 0.0),
                None => {
                    return Err(AttitudeError::InvalidQuaternion {
                        what: "initial_attitude.q",
                        value: q,
                    })
                }
            },
        };
        let dip = dip_deg * DEG;
        let h = f * dip.cos();
        Ok(Derived {
            n2: n * n,
            k2: k * k,
            bias_var: b0 * b0,
            tilt_var: tilt * tilt,
            yaw_var: yaw * yaw,
            accel_var: sa * sa,
            accel_gate: ga,
            accel_chi2: chi2_quantile(pa, 3.0),
            accel_norm_sigmas: chi2_quantile(pa, 1.0).sqrt(),
            accel_tau_s: tau_a,
            turn_tau_s: (tau_turn > 0.0).then_some(tau_turn),
            mag_var: sm * sm,
            mag_residual_var: sc * sc,
            mag_gate: gm,
            dip_gate_rad: gd,
            mag_chi2_1: chi2_quantile(pm, 1.0),
            mag_chi2_3: chi2_quantile(pm, 3.0),
            gravity: g,
            r_a: [0.0, 0.0, g],
            r_m: [h * decl.sin(), h * decl.cos(), -f * dip.sin()],
            r_m_norm: f,
            dip_rad: dip,
            hard_iron: self.mag_hard_iron_ut,
            soft_iron: self.mag_soft_iron,
            recovery_s: recovery,
            q0,
            averaging_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_the_field_matches_its_definition() {
        let d = AttitudeSettings::DEFAULT.derive().unwrap();
        // F = 50, I = 60 deg, D = 0: [0, 25, -43.30127...].
        assert!(d.r_m[0].abs() < 1e-12);
        assert!((d.r_m[1] - 25.0).abs() < 1e-12);
        assert!((d.r_m[2] + 25.0 * 3f64.sqrt()).abs() < 1e-12);
        assert!((d.accel_chi2 - 16.266).abs() < 1e-3);
    }

    #[test]
    fn each_bad_field_is_named() {
        let mut s = AttitudeSettings::DEFAULT;
        s.accel_noise_std_m_s2 = f64::NAN;
        let e = s.derive().unwrap_err();
        assert!(matches!(
            e,
            AttitudeError::InvalidSetting {
                field: "accel_noise_std_m_s2",
                ..
            }
        ));
        let mut s = AttitudeSettings::DEFAULT;
        s.mag_soft_iron = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
        assert!(matches!(
            s.derive().unwrap_err(),
            AttitudeError::InvalidSetting {
                field: "mag_soft_iron",
                ..
            }
        ));
        let mut s = AttitudeSettings::DEFAULT;
        s.mag_dip_deg = 89.5;
        assert!(s.derive().unwrap_err().to_string().contains("mag_dip_deg"));
        let mut s = AttitudeSettings::DEFAULT;
        s.accel_gate_probability = 1.0;
        assert!(s.derive().is_err());
        let mut s = AttitudeSettings::DEFAULT;
        s.initial_attitude = InitialAttitude::Quaternion { q: [0.0; 4] };
        assert!(matches!(
            s.derive().unwrap_err(),
            AttitudeError::InvalidQuaternion { .. }
        ));
    }
}
