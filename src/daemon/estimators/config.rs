//! The `[fusion]` and `[attitude]` tables: raw serde structs ([`FusionRaw`],
//! [`AttitudeRaw`], unknown keys are errors) validated into the settings the
//! [`EstimatorBank`](super::EstimatorBank) runs ([`FusionSettings`] and
//! [`AttitudeSettings`]). They sit here, in the daemon layer beside their user, because
//! the pure core (`estimation/`) imports nothing outside itself; the core's own checks
//! (`ArrayNoise::from_datasheet`, `AttitudeFilter::new`) still run, and their errors are
//! turned back into the key and unit the user wrote.
//!
//! Every error is a [`KeyError`] with the full dotted key (`fusion.arw_deg_per_sqrt_h`,
//! `attitude.initial_bias_std_deg_per_h`) and the value in the key's unit, e.g.
//! `-0.5 deg/sqrt(h) must be finite and > 0`. A noise model read from a report
//! (`fusion.noise_report`) is checked the same way, with the report's file and line
//! ([`FusionConfigError::Report`]). `config/vgyro.toml` documents every key.

use super::{FilterKind, FusionSettings};
use crate::config::key::{line_of, locate_key, KeyError};
use crate::daemon::board::BoardConfig;
use crate::estimation::attitude::{
    AttitudeError, AttitudeFilter, AttitudeSettings, InitialAttitude,
};
use crate::estimation::fusion::{
    ArrayNoise, Correlation, FilterInit, FusionError, RateModel, DEFAULT_TIKHONOV,
};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Tracking bandwidth of the Kalman virtual gyro when the config gives none, Hz.
pub const DEFAULT_BANDWIDTH_HZ: f64 = 10.0;

/// A number, or one number per gyro.
#[derive(Debug, Deserialize, Clone)]
#[serde(untagged)]
pub enum PerGyro {
    One(f64),
    Each(Vec<f64>),
}

impl PerGyro {
    fn expand(&self, n: usize) -> Result<Vec<f64>, String> {
        match self {
            PerGyro::One(v) => Ok(vec![*v; n]),
            PerGyro::Each(v) if v.len() == n => Ok(v.clone()),
            PerGyro::Each(v) => Err(format!("{} values for {n} gyros", v.len())),
        }
    }

    /// The key of value `i`: `fusion.arw_deg_per_sqrt_h` for one number,
    /// `fusion.arw_deg_per_sqrt_h[i]` for an array.
    fn key_of(&self, key: &str, i: usize) -> String {
        match self {
            PerGyro::One(_) => key.to_string(),
            PerGyro::Each(_) => format!("{key}[{i}]"),
        }
    }
}

/// The `[fusion]` table as written.
#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
pub struct FusionRaw {
    noise_report: Option<PathBuf>,
    arw_deg_per_sqrt_h: Option<PerGyro>,
    bias_instability_deg_per_h: Option<PerGyro>,
    rrw_deg_per_h_per_sqrt_h: Option<PerGyro>,
    rho_n: Option<f64>,
    rho_b: Option<f64>,
    r_corr: Option<Vec<Vec<f64>>>,
    q_corr: Option<Vec<Vec<f64>>>,
    bandwidth_hz: Option<f64>,
    q_omega_rad2_per_s3: Option<f64>,
    filter: Option<String>,
    tikhonov: Option<f64>,
    initial_bias_std_deg_s: Option<f64>,
    initial_rate_std_deg_s: Option<f64>,
    retune_from_online: Option<bool>,
}

/// The `[fusion]` table of a noise report written by `vgyro allan --report`.
#[derive(Debug, Deserialize)]
struct ReportRaw {
    fusion: FusionRaw,
}

/// Why a `[fusion]` table is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FusionConfigError {
    /// A key of the configuration file itself.
    #[error("{0}")]
    Key(KeyError),
    /// The noise report `fusion.noise_report` names: unreadable (`line` 0), not TOML,
    /// or a key in it invalid (`key` set); `line` is the report's.
    #[error(
        "{}:{line}: {}{message}",
        path.display(),
        key.as_ref().map(|k| format!("key `{k}`: ")).unwrap_or_default()
    )]
    Report {
        path: PathBuf,
        line: usize,
        key: Option<String>,
        message: String,
    },
}

impl From<KeyError> for FusionConfigError {
    fn from(e: KeyError) -> Self {
        FusionConfigError::Key(e)
    }
}

fn key_err(key: impl Into<String>, message: impl Into<String>) -> KeyError {
    KeyError::new(key, message)
}

/// Checks each value of a per-gyro key in the user's unit.
fn check_per_gyro(
    spec: &PerGyro,
    values: &[f64],
    key: &str,
    unit: &str,
    strictly_positive: bool,
) -> Result<(), KeyError> {
    for (i, &v) in values.iter().enumerate() {
        let ok = v.is_finite() && if strictly_positive { v > 0.0 } else { v >= 0.0 };
        if !ok {
            let rule = if strictly_positive { "> 0" } else { ">= 0" };
            return Err(key_err(
                spec.key_of(key, i),
                format!("{v} {unit} must be finite and {rule}"),
            ));
        }
    }
    Ok(())
}

impl FusionRaw {
    /// Whether the table asks for retuning from the online identification.
    pub fn retune_from_online(&self) -> Option<bool> {
        self.retune_from_online
    }

    /// The validated settings for `board`; `config_file` resolves a relative
    /// `noise_report`.
    pub fn validate(
        &self,
        board: &BoardConfig,
        config_file: &Path,
    ) -> Result<FusionSettings, FusionConfigError> {
        let f = self;
        let noise = match &f.noise_report {
            Some(rel) => {
                let inline = [
                    ("arw_deg_per_sqrt_h", f.arw_deg_per_sqrt_h.is_some()),
                    (
                        "rrw_deg_per_h_per_sqrt_h",
                        f.rrw_deg_per_h_per_sqrt_h.is_some(),
                    ),
                    ("rho_n", f.rho_n.is_some()),
                    ("rho_b", f.rho_b.is_some()),
                    ("r_corr", f.r_corr.is_some()),
                    ("q_corr", f.q_corr.is_some()),
                ];
                if let Some((k, _)) = inline.iter().find(|(_, set)| *set) {
                    return Err(key_err(
                        format!("fusion.{k}"),
                        "give the noise inline or through `noise_report`, not both",
                    )
                    .into());
                }
                let path = config_file.parent().unwrap_or(Path::new(".")).join(rel);
                let text = std::fs::read_to_string(&path).map_err(|e| {
                    key_err(
                        "fusion.noise_report",
                        format!("`{}`: {}: {e}", rel.display(), path.display()),
                    )
                })?;
                let report = |line, key, message| FusionConfigError::Report {
                    path: path.clone(),
                    line,
                    key,
                    message,
                };
                let rep: ReportRaw = toml::from_str(&text).map_err(|e| {
                    report(
                        e.span().map(|s| line_of(&text, s.start)).unwrap_or(0),
                        None,
                        e.message().to_string(),
                    )
                })?;
                rep.fusion.noise(board).map_err(|e| {
                    report(
                        locate_key(&text, &e.key),
                        Some(e.key.clone()),
                        e.message.clone(),
                    )
                })?
            }
            None => f.noise(board)?,
        };
        let rate_model = match (f.bandwidth_hz, f.q_omega_rad2_per_s3) {
            (Some(_), Some(_)) => {
                return Err(key_err(
                    "fusion.q_omega_rad2_per_s3",
                    "give `bandwidth_hz` or `q_omega_rad2_per_s3`, not both",
                )
                .into())
            }
            (_, Some(q)) if !(q.is_finite() && q > 0.0) => {
                return Err(key_err(
                    "fusion.q_omega_rad2_per_s3",
                    format!("{q} rad^2/s^3 must be finite and > 0"),
                )
                .into())
            }
            (_, Some(q)) => RateModel::QOmega(q),
            (Some(b), None) if !(b.is_finite() && b > 0.0) => {
                return Err(key_err(
                    "fusion.bandwidth_hz",
                    format!("{b} Hz must be finite and > 0"),
                )
                .into())
            }
            (Some(b), None) => RateModel::BandwidthHz(b),
            (None, None) => RateModel::BandwidthHz(DEFAULT_BANDWIDTH_HZ),
        };
        let kind = match f.filter.as_deref() {
            None | Some("auto") => FilterKind::Auto,
            Some("aligned") => FilterKind::Aligned,
            Some("stacked") => FilterKind::Stacked,
            Some(o) => {
                return Err(key_err(
                    "fusion.filter",
                    format!("`{o}`: expected auto, aligned or stacked"),
                )
                .into())
            }
        };
        let n = noise.n();
        if kind == FilterKind::Aligned
            && (0..n).any(|i| board.mounting_of(i) != crate::estimation::mounting::IDENTITY)
        {
            return Err(key_err(
                "fusion.filter",
                "`aligned` needs every gyro mounted with the identity; use `stacked` or `auto`",
            )
            .into());
        }
        let tikhonov = f.tikhonov.unwrap_or(DEFAULT_TIKHONOV);
        if !(tikhonov.is_finite() && tikhonov >= 0.0) {
            return Err(key_err(
                "fusion.tikhonov",
                format!("{tikhonov} must be finite and >= 0"),
            )
            .into());
        }
        let d = FilterInit::default();
        let std_deg_s = |key: &str, v: Option<f64>, default_rad_s: f64| match v {
            None => Ok(default_rad_s),
            Some(v) if v.is_finite() && v > 0.0 => Ok(v.to_radians()),
            Some(v) => Err(key_err(
                format!("fusion.{key}"),
                format!("{v} deg/s must be finite and > 0"),
            )),
        };
        let init = FilterInit {
            bias_std: std_deg_s(
                "initial_bias_std_deg_s",
                f.initial_bias_std_deg_s,
                d.bias_std,
            )?,
            rate_std: std_deg_s(
                "initial_rate_std_deg_s",
                f.initial_rate_std_deg_s,
                d.rate_std,
            )?,
        };
        Ok(FusionSettings {
            noise,
            rate_model,
            kind,
            tikhonov,
            init,
        })
    }

    /// The noise model of this table (inline keys, or a report's), in datasheet units.
    fn noise(&self, board: &BoardConfig) -> Result<ArrayNoise, KeyError> {
        const ARW: &str = "fusion.arw_deg_per_sqrt_h";
        const RRW: &str = "fusion.rrw_deg_per_h_per_sqrt_h";
        const BI: &str = "fusion.bias_instability_deg_per_h";
        let n = match (board.n_gyros, &self.arw_deg_per_sqrt_h) {
            (Some(n), _) => n,
            (None, Some(PerGyro::Each(v))) => v.len(),
            (None, _) => {
                return Err(key_err(
                    "board.n_gyros",
                    "[fusion] needs the number of gyros (board.n_gyros or per-gyro arrays)",
                ))
            }
        };
        // A per-gyro key: present (unless optional), one value or N, each in range.
        let per_gyro = |spec: &Option<PerGyro>, key: &str, unit: &str, strictly_positive| {
            let spec = spec.as_ref().ok_or_else(|| key_err(key, "missing"))?;
            let values = spec.expand(n).map_err(|e| key_err(key, e))?;
            check_per_gyro(spec, &values, key, unit, strictly_positive).map(|()| values)
        };
        let arw = per_gyro(&self.arw_deg_per_sqrt_h, ARW, "deg/sqrt(h)", true)?;
        let rrw = per_gyro(&self.rrw_deg_per_h_per_sqrt_h, RRW, "deg/h/sqrt(h)", false)?;
        if self.bias_instability_deg_per_h.is_some() {
            per_gyro(&self.bias_instability_deg_per_h, BI, "deg/h", false)?;
        }
        let corr = |scalar: Option<f64>,
                    full: &Option<Vec<Vec<f64>>>,
                    sk: &str,
                    fk: &str|
         -> Result<Correlation, KeyError> {
            match (scalar, full) {
                (Some(_), Some(_)) => Err(key_err(
                    format!("fusion.{fk}"),
                    format!("give `{sk}` or `{fk}`, not both"),
                )),
                (_, Some(m)) => {
                    if m.len() != n || m.iter().any(|r| r.len() != n) {
                        let rows: Vec<String> = m.iter().map(|r| r.len().to_string()).collect();
                        return Err(key_err(
                            format!("fusion.{fk}"),
                            format!(
                                "must be {n} x {n}, got {} rows of [{}] values",
                                m.len(),
                                rows.join(", ")
                            ),
                        ));
                    }
                    Ok(Correlation::Matrix(m.iter().flatten().copied().collect()))
                }
                (s, None) => Ok(Correlation::Uniform(s.unwrap_or(0.0))),
            }
        };
        let rho_n = corr(self.rho_n, &self.r_corr, "rho_n", "r_corr")?;
        let rho_b = corr(self.rho_b, &self.q_corr, "rho_b", "q_corr")?;
        ArrayNoise::from_datasheet(&arw, &rrw, &rho_n, &rho_b).map_err(|e| {
            // The values were checked in the user's units above; what is left is the
            // correlations (dimensionless) and the gyro count.
            let key = match &e {
                FusionError::GyroCount { .. } => "board.n_gyros",
                FusionError::Correlation { param, .. }
                | FusionError::MatrixEntry { param, .. }
                | FusionError::NotDefinite { param, .. }
                | FusionError::Length { param, .. } => match *param {
                    "rho_n" if self.r_corr.is_some() => "fusion.r_corr",
                    "rho_n" => "fusion.rho_n",
                    "rho_b" if self.q_corr.is_some() => "fusion.q_corr",
                    "rho_b" => "fusion.rho_b",
                    "arw" => ARW,
                    _ => RRW,
                },
                FusionError::NonFinite { param, .. } | FusionError::OutOfRange { param, .. }
                    if *param == "arw" =>
                {
                    ARW
                }
                _ => RRW,
            };
            key_err(key, e.to_string())
        })
    }
}

/// `[attitude]`: the second-level filter. Every key is optional (defaults:
/// `AttitudeSettings::DEFAULT`); the gyro noise comes from the first level.
#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
pub struct AttitudeRaw {
    accel_noise_std_m_s2: Option<f64>,
    accel_adaptive: Option<bool>,
    accel_noise_time_constant_s: Option<f64>,
    accel_norm_gate_m_s2: Option<f64>,
    accel_gate_probability: Option<f64>,
    accel_turn_time_constant_s: Option<f64>,
    mag_noise_std_ut: Option<f64>,
    mag_residual_std_ut: Option<f64>,
    mag_norm_gate_ut: Option<f64>,
    mag_dip_gate_deg: Option<f64>,
    mag_gate_probability: Option<f64>,
    mag_heading_only: Option<bool>,
    gravity_m_s2: Option<f64>,
    mag_intensity_ut: Option<f64>,
    mag_dip_deg: Option<f64>,
    mag_declination_deg: Option<f64>,
    mag_hard_iron_ut: Option<[f64; 3]>,
    mag_soft_iron: Option<[[f64; 3]; 3]>,
    recovery_timeout_s: Option<f64>,
    initial_bias_std_deg_per_h: Option<f64>,
    initial_tilt_std_deg: Option<f64>,
    initial_yaw_std_deg: Option<f64>,
    /// Average the accelerometer and magnetometer this long at rest, then TRIAD, s.
    triad_averaging_s: Option<f64>,
    /// Or start at this attitude, body -> ENU, [w, x, y, z].
    initial_quaternion: Option<[f64; 4]>,
}

impl AttitudeRaw {
    /// The validated settings; errors name the key under `attitude.`.
    pub fn validate(&self) -> Result<AttitudeSettings, KeyError> {
        let a = self;
        let mut s = AttitudeSettings::DEFAULT;
        macro_rules! set {
            ($($key:ident),*) => { $( if let Some(v) = a.$key { s.$key = v; } )* };
        }
        set!(
            accel_noise_std_m_s2,
            accel_adaptive,
            accel_noise_time_constant_s,
            accel_norm_gate_m_s2,
            accel_gate_probability,
            accel_turn_time_constant_s,
            mag_noise_std_ut,
            mag_residual_std_ut,
            mag_norm_gate_ut,
            mag_dip_gate_deg,
            mag_gate_probability,
            mag_heading_only,
            gravity_m_s2,
            mag_intensity_ut,
            mag_dip_deg,
            mag_declination_deg,
            mag_hard_iron_ut,
            mag_soft_iron,
            recovery_timeout_s,
            initial_tilt_std_deg,
            initial_yaw_std_deg
        );
        // The keys whose unit differs from the core's field are checked here, in the
        // user's unit (the core would report rad/s under its own field name).
        if let Some(b) = a.initial_bias_std_deg_per_h {
            if !(b.is_finite() && b >= 0.0) {
                return Err(key_err(
                    "attitude.initial_bias_std_deg_per_h",
                    format!("{b} deg/h must be finite and >= 0"),
                ));
            }
            s.initial_bias_std_rad_s = b * crate::estimation::units::DEG_PER_H;
        }
        s.initial_attitude = match (a.initial_quaternion, a.triad_averaging_s) {
            (Some(_), Some(_)) => {
                return Err(key_err(
                    "attitude.initial_quaternion",
                    "give `initial_quaternion` or `triad_averaging_s`, not both",
                ))
            }
            (Some(q), None) => {
                let norm2: f64 = q.iter().map(|c| c * c).sum();
                if !(norm2.is_finite() && norm2 > 0.0) {
                    return Err(key_err(
                        "attitude.initial_quaternion",
                        format!("{q:?} is not a finite non-zero quaternion"),
                    ));
                }
                InitialAttitude::Quaternion { q }
            }
            (None, Some(t)) if !(t.is_finite() && t >= 0.0) => {
                return Err(key_err(
                    "attitude.triad_averaging_s",
                    format!("{t} s must be finite and >= 0"),
                ))
            }
            (None, Some(t)) => InitialAttitude::Triad { averaging_s: t },
            (None, None) => s.initial_attitude,
        };
        AttitudeFilter::new(s).map_err(|e| match e {
            // The remaining fields are the user's keys, in the keys' units.
            AttitudeError::InvalidSetting { field, reason } => {
                key_err(format!("attitude.{field}"), reason)
            }
            e => key_err("attitude", e.to_string()),
        })?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board(n: usize) -> BoardConfig {
        BoardConfig {
            n_gyros: Some(n),
            mounting: Vec::new(),
            fallback_scale: None,
            nominal_rate_hz: 200.0,
        }
    }

    fn fusion(text: &str) -> Result<FusionSettings, FusionConfigError> {
        let raw: FusionRaw = toml::from_str(text).unwrap();
        raw.validate(&board(3), Path::new("c.toml"))
    }

    fn key_error(r: Result<FusionSettings, FusionConfigError>) -> KeyError {
        match r {
            Err(FusionConfigError::Key(k)) => k,
            other => panic!("expected a key error, got {other:?}"),
        }
    }

    const NOISE: &str = "arw_deg_per_sqrt_h = 0.3\nrrw_deg_per_h_per_sqrt_h = 3.0\n";

    #[test]
    fn fusion_errors_name_the_full_key_and_the_value_in_its_unit() {
        let cases = [
            (
                "arw_deg_per_sqrt_h = -0.5\nrrw_deg_per_h_per_sqrt_h = 3.0\n".to_string(),
                "fusion.arw_deg_per_sqrt_h",
                "-0.5 deg/sqrt(h) must be finite and > 0",
            ),
            (
                "arw_deg_per_sqrt_h = [0.3, 0.3, 0.0]\nrrw_deg_per_h_per_sqrt_h = 3.0\n"
                    .to_string(),
                "fusion.arw_deg_per_sqrt_h[2]",
                "0 deg/sqrt(h) must be finite and > 0",
            ),
            (
                "arw_deg_per_sqrt_h = 0.3\nrrw_deg_per_h_per_sqrt_h = -2.5\n".to_string(),
                "fusion.rrw_deg_per_h_per_sqrt_h",
                "-2.5 deg/h/sqrt(h) must be finite and >= 0",
            ),
            (
                format!("{NOISE}bandwidth_hz = -3.0\n"),
                "fusion.bandwidth_hz",
                "-3 Hz must be finite and > 0",
            ),
            (
                format!("{NOISE}q_omega_rad2_per_s3 = 0.0\n"),
                "fusion.q_omega_rad2_per_s3",
                "0 rad^2/s^3 must be finite and > 0",
            ),
            (
                format!("{NOISE}tikhonov = -0.01\n"),
                "fusion.tikhonov",
                "-0.01 must be finite and >= 0",
            ),
            (
                format!("{NOISE}initial_rate_std_deg_s = -4.0\n"),
                "fusion.initial_rate_std_deg_s",
                "-4 deg/s must be finite and > 0",
            ),
            (
                format!("{NOISE}rho_n = 1.5\n"),
                "fusion.rho_n",
                "rho_n = 1.5 outside",
            ),
            (
                format!("{NOISE}r_corr = [[1.0, 0.2], [0.2, 1.0]]\n"),
                "fusion.r_corr",
                "must be 3 x 3, got 2 rows of [2, 2] values",
            ),
            (
                format!("{NOISE}filter = \"kalman\"\n"),
                "fusion.filter",
                "`kalman`: expected auto, aligned or stacked",
            ),
        ];
        for (text, key, message) in cases {
            let e = key_error(fusion(&text));
            assert_eq!(e.key, key, "{text}: {e}");
            assert!(e.message.contains(message), "{text}: {e}");
        }
        assert!(fusion(NOISE).is_ok());
    }

    #[test]
    fn a_bad_value_in_a_noise_report_names_the_report_and_its_line() {
        let dir = std::env::temp_dir().join(format!("vgyro-fusion-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let report = dir.join("noise.toml");
        std::fs::write(
            &report,
            "[fusion]\narw_deg_per_sqrt_h = 0.3\nrrw_deg_per_h_per_sqrt_h = -1.0\n",
        )
        .unwrap();
        let raw: FusionRaw = toml::from_str("noise_report = \"noise.toml\"\n").unwrap();
        let e = raw.validate(&board(3), &dir.join("c.toml")).unwrap_err();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(
            e,
            FusionConfigError::Report {
                path: report,
                line: 3,
                key: Some("fusion.rrw_deg_per_h_per_sqrt_h".into()),
                message: "-1 deg/h/sqrt(h) must be finite and >= 0".into(),
            }
        );
    }

    #[test]
    fn attitude_errors_name_the_full_key_and_the_value_in_its_unit() {
        let cases = [
            (
                "initial_bias_std_deg_per_h = -10.0",
                "attitude.initial_bias_std_deg_per_h",
                "-10 deg/h must be finite and >= 0",
            ),
            (
                "accel_noise_std_m_s2 = -0.02",
                "attitude.accel_noise_std_m_s2",
                "-0.02 must be finite and > 0",
            ),
            (
                "mag_dip_deg = 95.0",
                "attitude.mag_dip_deg",
                "95 must be in [-89, 89]",
            ),
            (
                "triad_averaging_s = -1.0",
                "attitude.triad_averaging_s",
                "-1 s must be finite and >= 0",
            ),
            (
                "initial_quaternion = [0.0, 0.0, 0.0, 0.0]",
                "attitude.initial_quaternion",
                "[0.0, 0.0, 0.0, 0.0] is not a finite non-zero quaternion",
            ),
        ];
        for (text, key, message) in cases {
            let raw: AttitudeRaw = toml::from_str(text).unwrap();
            let e = raw.validate().unwrap_err();
            assert_eq!(e.key, key, "{text}: {e}");
            assert_eq!(e.message, message, "{text}: {e}");
        }
        let raw: AttitudeRaw = toml::from_str("mag_dip_deg = 60.0").unwrap();
        assert!(raw.validate().is_ok());
    }
}
