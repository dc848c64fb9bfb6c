//! The TOML configuration: raw serde structs (`deny_unknown_fields`), validated into typed
//! values before anything starts. Every key is documented with its unit in
//! `config/vgyro.toml`.
//!
//! This module assembles the sections; the sections that belong to one part of the daemon
//! are owned there, raw struct, validated type and validation side by side:
//! `[board]` ([`crate::daemon::board`]), `[[serial]]` ([`crate::daemon::source::serial`]),
//! `[udp]` ([`crate::outputs::udp`]), `[rerun]` ([`crate::outputs::telemetry`]),
//! `[online]` ([`crate::estimation::online`]), `[simulator]` ([`crate::sim`]). Each
//! returns a [`KeyError`] with the full dotted key; this module turns it into a
//! [`ConfigError`] with the file and line.
//!
//! Errors name the file, the key and the line: serde's parse errors carry a byte span that
//! is turned into a line; validation errors carry the dotted key path, which
//! [`locate_key`] finds in the text.

pub mod key;

pub use key::{line_of, locate_key, KeyError};

use crate::daemon::board::BoardConfig;
use crate::daemon::source::serial::SerialConfig;
use crate::estimation::mounting::Mat3;
use crate::sim::SimParams;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A configuration error with its location.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}:{line}: {message}")]
    Parse {
        file: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{}: key `{key}`: {message}", located(file, *line))]
    Invalid {
        file: PathBuf,
        line: usize,
        key: String,
        message: String,
    },
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    #[serde(default)]
    board: crate::daemon::board::BoardRaw,
    #[serde(default)]
    serial: Vec<crate::daemon::source::serial::SerialRaw>,
    #[serde(default)]
    run: RawRun,
    #[serde(default)]
    ring: RawRing,
    #[serde(default)]
    filter_thread: RawFilterThread,
    #[serde(default)]
    capture: RawCapture,
    #[serde(default)]
    simulator: Option<SimParams>,
    #[serde(default)]
    fusion: Option<RawFusion>,
    #[serde(default)]
    online: Option<crate::estimation::online::OnlineSettings>,
    #[serde(default)]
    attitude: Option<RawAttitude>,
    #[serde(default)]
    udp: Option<crate::outputs::udp::UdpConfigRaw>,
    #[serde(default)]
    rerun: Option<crate::outputs::telemetry::RerunConfigRaw>,
    #[serde(default)]
    mcap: Option<crate::outputs::mcap::McapConfigRaw>,
    ros2: Option<crate::outputs::ros2::Ros2ConfigRaw>,
}

/// `[attitude]`: the second-level filter. Every key is optional (defaults:
/// `AttitudeSettings::DEFAULT`); the gyro noise comes from the first level.
#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct RawAttitude {
    accel_noise_std_m_s2: Option<f64>,
    accel_adaptive: Option<bool>,
    accel_noise_time_constant_s: Option<f64>,
    accel_norm_gate_m_s2: Option<f64>,
    accel_gate_probability: Option<f64>,
    mag_noise_std_ut: Option<f64>,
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
/// A number, or one number per gyro.
#[derive(Debug, Deserialize, Clone)]
#[serde(untagged)]
enum PerGyro {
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
}

#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct RawFusion {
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
struct RawReport {
    fusion: RawFusion,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawRun {
    source: Option<String>,
    report_period_s: Option<f64>,
    health_period_s: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawRing {
    capacity_frames: Option<usize>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawFilterThread {
    cpu: Option<usize>,
    realtime_priority: Option<i32>,
    busy_poll: Option<bool>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawCapture {
    path: Option<PathBuf>,
}

/// Where `vgyro run` gets its bytes.
#[derive(Clone, Debug, PartialEq)]
pub enum RunSource {
    /// The configured serial ports.
    Serial,
    /// The built-in simulated board, written to a pseudo-terminal and read back through the
    /// real serial code path.
    Simulator,
}

/// The validated configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// The file it came from (for messages).
    pub file: PathBuf,
    pub board: BoardConfig,
    pub serial: Vec<SerialConfig>,
    pub source: RunSource,
    pub report_period_s: f64,
    pub ring_capacity: usize,
    pub filter_cpu: Option<usize>,
    pub filter_rt_priority: Option<i32>,
    /// The filter thread polls its rings instead of parking (`[filter_thread] busy_poll`).
    pub filter_busy_poll: bool,
    pub capture_path: Option<PathBuf>,
    /// The simulated board's parameters, validated against the board (N, mounting).
    pub simulator: Option<crate::sim::SimModel>,
    /// The first-level estimators; `None` when the file has no `[fusion]` table.
    pub fusion: Option<crate::daemon::estimators::FusionSettings>,
    /// Online noise identification; `None` when the file has no `[online]` table.
    pub online: Option<crate::estimation::online::OnlineSettings>,
    /// Retune the estimators from the online identification (`[fusion]
    /// retune_from_online`, default true when `[online]` is present).
    pub retune_from_online: bool,
    /// The second-level attitude filter; `None` without an `[attitude]` table.
    pub attitude: Option<crate::estimation::attitude::AttitudeSettings>,
    /// UDP forwarding of the outputs; `None` without a `[udp]` table.
    pub udp: Option<crate::outputs::udp::UdpConfig>,
    /// The Rerun viewer feed; `None` without a `[rerun]` table.
    pub rerun: Option<crate::outputs::telemetry::RerunSettings>,
    /// The MCAP recording's settings; `None` without an `[mcap]` table (`--mcap` then
    /// uses the defaults).
    pub mcap: Option<crate::outputs::mcap::McapSettings>,
    /// ROS 2 publishing; `None` without a `[ros2]` table (or with `enabled = false`).
    pub ros2: Option<crate::outputs::ros2::Ros2Settings>,
    /// Host time between health lines, s (`[run] health_period_s`).
    pub health_period_s: f64,
}

impl Config {
    /// Read and validate a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        Self::from_str_named(&text, path)
    }

    /// Parse and validate config text; `file` is used in messages.
    pub fn from_str_named(text: &str, file: &Path) -> Result<Config, ConfigError> {
        let raw: RawConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: file.to_path_buf(),
            line: e.span().map(|s| line_of(text, s.start)).unwrap_or(0),
            message: e.message().to_string(),
        })?;
        let invalid = |key: &str, message: String| ConfigError::Invalid {
            file: file.to_path_buf(),
            line: locate_key(text, key),
            key: key.to_string(),
            message,
        };
        validate(raw, file, &invalid)
    }

    /// Checks what `vgyro run` needs beyond a valid file: a port to read, or the
    /// simulator to play the board.
    pub fn check_runnable(&self) -> Result<(), ConfigError> {
        let message = match self.source {
            RunSource::Serial if self.serial.is_empty() => {
                "nothing to read: add a [[serial]] port, or a [simulator] section with [run] source = \"simulator\""
            }
            RunSource::Simulator if self.simulator.is_none() => {
                "source is simulator but the file has no [simulator] section"
            }
            _ => return Ok(()),
        };
        Err(ConfigError::Invalid {
            file: self.file.clone(),
            line: locate_key_or_table(&self.file),
            key: "run.source".into(),
            message: message.into(),
        })
    }
}

fn validate(
    raw: RawConfig,
    file: &Path,
    invalid: &dyn Fn(&str, String) -> ConfigError,
) -> Result<Config, ConfigError> {
    let board = raw
        .board
        .validate()
        .map_err(|e| invalid(&e.key, e.message))?;
    let serial = raw
        .serial
        .iter()
        .enumerate()
        .map(|(i, s)| s.validate(i).map_err(|e| invalid(&e.key, e.message)))
        .collect::<Result<Vec<_>, _>>()?;

    let source = match raw.run.source.as_deref() {
        None if serial.is_empty() && raw.simulator.is_some() => RunSource::Simulator,
        None | Some("serial") => RunSource::Serial,
        Some("simulator") => RunSource::Simulator,
        Some(other) => {
            return Err(invalid(
                "run.source",
                format!("`{other}`: expected serial or simulator"),
            ))
        }
    };
    if raw.run.source.as_deref() == Some("serial") && serial.is_empty() {
        return Err(invalid(
            "run.source",
            "source is serial but no [[serial]] port is configured".into(),
        ));
    }
    let report_period_s = raw.run.report_period_s.unwrap_or(1.0);
    if !(report_period_s.is_finite() && report_period_s > 0.0) {
        return Err(invalid("run.report_period_s", "must be > 0".into()));
    }
    let ring_capacity = raw.ring.capacity_frames.unwrap_or(4096);
    if !(2..=1 << 24).contains(&ring_capacity) {
        return Err(invalid(
            "ring.capacity_frames",
            "must be in 2..=16777216".into(),
        ));
    }

    let simulator = match raw.simulator {
        None => None,
        Some(p) => {
            let n = board.n_gyros.unwrap_or(3);
            let mounts: Vec<Mat3> = (0..n).map(|i| board.mounting_of(i)).collect();
            let model = p.validate(n, &mounts).map_err(|e| {
                let key = e.key.to_string();
                invalid(&key, e.to_string())
            })?;
            Some(model)
        }
    };
    if raw.run.source.as_deref() == Some("simulator") && simulator.is_none() {
        return Err(invalid(
            "run.source",
            "source is simulator but the file has no [simulator] section".into(),
        ));
    }

    let retune_requested = raw.fusion.as_ref().and_then(|f| f.retune_from_online);
    let fusion = match raw.fusion {
        None => None,
        Some(f) => Some(validate_fusion(f, &board, file, invalid)?),
    };
    if let Some(o) = &raw.online {
        // The settings are checked by building the identifier once, for any N.
        crate::estimation::online::OnlineNoise::new(board.n_gyros.unwrap_or(1), *o).map_err(
            |e| {
                let key = match &e {
                    crate::estimation::online::OnlineError::Setting { key, .. } => {
                        format!("online.{key}")
                    }
                    _ => "online".to_string(),
                };
                invalid(&key, e.to_string())
            },
        )?;
    }
    if retune_requested == Some(true) && raw.online.is_none() {
        return Err(invalid(
            "fusion.retune_from_online",
            "needs an [online] table".into(),
        ));
    }
    let retune_from_online = raw.online.is_some() && retune_requested.unwrap_or(true);
    let attitude = match raw.attitude {
        None => None,
        Some(_) if fusion.is_none() => {
            return Err(invalid(
                "attitude",
                "the attitude filter takes the first level's fused rate: add a [fusion] table"
                    .into(),
            ))
        }
        Some(a) => Some(validate_attitude(a, invalid)?),
    };
    let udp = match &raw.udp {
        None => None,
        Some(u) => Some(u.validate("udp").map_err(|e| invalid(&e.key, e.message))?),
    };

    let rerun = match &raw.rerun {
        None => None,
        Some(r) => Some(
            r.validate("rerun")
                .map_err(|e| invalid(&e.key, e.message))?,
        ),
    };
    let mcap = match &raw.mcap {
        None => None,
        Some(m) => Some(m.validate("mcap").map_err(|e| invalid(&e.key, e.message))?),
    };
    let ros2 = match &raw.ros2 {
        None => None,
        Some(r) => r.validate("ros2").map_err(|e| invalid(&e.key, e.message))?,
    };
    let health_period_s = raw.run.health_period_s.unwrap_or(10.0);
    if !(health_period_s.is_finite() && (0.1..=86_400.0).contains(&health_period_s)) {
        return Err(invalid(
            "run.health_period_s",
            format!("must be in [0.1, 86400] s, got {health_period_s}"),
        ));
    }

    Ok(Config {
        file: file.to_path_buf(),
        board,
        serial,
        source,
        report_period_s,
        ring_capacity,
        filter_cpu: raw.filter_thread.cpu,
        filter_rt_priority: raw.filter_thread.realtime_priority,
        filter_busy_poll: raw.filter_thread.busy_poll.unwrap_or(false),
        capture_path: raw.capture.path,
        simulator,
        fusion,
        online: raw.online,
        retune_from_online,
        attitude,
        udp,
        rerun,
        mcap,
        ros2,
        health_period_s,
    })
}

fn validate_attitude(
    a: RawAttitude,
    invalid: &dyn Fn(&str, String) -> ConfigError,
) -> Result<crate::estimation::attitude::AttitudeSettings, ConfigError> {
    use crate::estimation::attitude::{AttitudeFilter, AttitudeSettings, InitialAttitude};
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
        mag_noise_std_ut,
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
    if let Some(b) = a.initial_bias_std_deg_per_h {
        s.initial_bias_std_rad_s = b * crate::estimation::units::DEG_PER_H;
    }
    s.initial_attitude = match (a.initial_quaternion, a.triad_averaging_s) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                "attitude.initial_quaternion",
                "give `initial_quaternion` or `triad_averaging_s`, not both".into(),
            ))
        }
        (Some(q), None) => InitialAttitude::Quaternion { q },
        (None, Some(t)) => InitialAttitude::Triad { averaging_s: t },
        (None, None) => s.initial_attitude,
    };
    AttitudeFilter::new(s).map_err(|e| {
        let key = match &e {
            crate::estimation::attitude::AttitudeError::InvalidSetting { field, .. } => {
                format!("attitude.{field}")
            }
            _ => "attitude".to_string(),
        };
        invalid(&key, e.to_string())
    })?;
    Ok(s)
}

fn validate_fusion(
    f: RawFusion,
    board: &BoardConfig,
    file: &Path,
    invalid: &dyn Fn(&str, String) -> ConfigError,
) -> Result<crate::daemon::estimators::FusionSettings, ConfigError> {
    use crate::daemon::estimators::{FilterKind, FusionSettings};
    use crate::estimation::fusion::{
        ArrayNoise, Correlation, FilterInit, RateModel, DEFAULT_TIKHONOV,
    };
    // Noise from a report file, or inline; not both.
    let noise_src = match &f.noise_report {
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
                return Err(invalid(
                    &format!("fusion.{k}"),
                    "give the noise inline or through `noise_report`, not both".into(),
                ));
            }
            let path = file.parent().unwrap_or(Path::new(".")).join(rel);
            let text = std::fs::read_to_string(&path)
                .map_err(|e| invalid("fusion.noise_report", format!("{}: {e}", path.display())))?;
            let rep: RawReport = toml::from_str(&text).map_err(|e| ConfigError::Parse {
                file: path.clone(),
                line: e.span().map(|s| line_of(&text, s.start)).unwrap_or(0),
                message: e.message().to_string(),
            })?;
            rep.fusion
        }
        None => f.clone(),
    };
    let n = match (board.n_gyros, &noise_src.arw_deg_per_sqrt_h) {
        (Some(n), _) => n,
        (None, Some(PerGyro::Each(v))) => v.len(),
        (None, _) => {
            return Err(invalid(
                "board.n_gyros",
                "[fusion] needs the number of gyros (board.n_gyros or per-gyro arrays)".into(),
            ))
        }
    };
    let arw = noise_src
        .arw_deg_per_sqrt_h
        .as_ref()
        .ok_or_else(|| invalid("fusion.arw_deg_per_sqrt_h", "missing".into()))?
        .expand(n)
        .map_err(|e| invalid("fusion.arw_deg_per_sqrt_h", e))?;
    let rrw = noise_src
        .rrw_deg_per_h_per_sqrt_h
        .as_ref()
        .ok_or_else(|| invalid("fusion.rrw_deg_per_h_per_sqrt_h", "missing".into()))?
        .expand(n)
        .map_err(|e| invalid("fusion.rrw_deg_per_h_per_sqrt_h", e))?;
    if let Some(b) = &noise_src.bias_instability_deg_per_h {
        b.expand(n)
            .map_err(|e| invalid("fusion.bias_instability_deg_per_h", e))?;
    }
    let corr = |scalar: Option<f64>,
                full: &Option<Vec<Vec<f64>>>,
                sk: &str,
                fk: &str|
     -> Result<Correlation, ConfigError> {
        match (scalar, full) {
            (Some(_), Some(_)) => Err(invalid(
                &format!("fusion.{fk}"),
                format!("give `{sk}` or `{fk}`, not both"),
            )),
            (_, Some(m)) => {
                if m.len() != n || m.iter().any(|r| r.len() != n) {
                    return Err(invalid(
                        &format!("fusion.{fk}"),
                        format!("must be {n} x {n}"),
                    ));
                }
                Ok(Correlation::Matrix(m.iter().flatten().copied().collect()))
            }
            (s, None) => Ok(Correlation::Uniform(s.unwrap_or(0.0))),
        }
    };
    let rho_n = corr(noise_src.rho_n, &noise_src.r_corr, "rho_n", "r_corr")?;
    let rho_b = corr(noise_src.rho_b, &noise_src.q_corr, "rho_b", "q_corr")?;
    let noise = ArrayNoise::from_datasheet(&arw, &rrw, &rho_n, &rho_b)
        .map_err(|e| invalid("fusion", e.to_string()))?;
    let rate_model = match (f.bandwidth_hz, f.q_omega_rad2_per_s3) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                "fusion.q_omega_rad2_per_s3",
                "give `bandwidth_hz` or `q_omega_rad2_per_s3`, not both".into(),
            ))
        }
        (_, Some(q)) if !(q.is_finite() && q > 0.0) => {
            return Err(invalid("fusion.q_omega_rad2_per_s3", "must be > 0".into()))
        }
        (_, Some(q)) => RateModel::QOmega(q),
        (Some(b), None) if !(b.is_finite() && b > 0.0) => {
            return Err(invalid("fusion.bandwidth_hz", "must be > 0".into()))
        }
        (Some(b), None) => RateModel::BandwidthHz(b),
        (None, None) => RateModel::BandwidthHz(DEFAULT_BANDWIDTH_HZ),
    };
    let kind = match f.filter.as_deref() {
        None | Some("auto") => FilterKind::Auto,
        Some("aligned") => FilterKind::Aligned,
        Some("stacked") => FilterKind::Stacked,
        Some(o) => {
            return Err(invalid(
                "fusion.filter",
                format!("`{o}`: expected auto, aligned or stacked"),
            ))
        }
    };
    if kind == FilterKind::Aligned
        && (0..n).any(|i| board.mounting_of(i) != crate::estimation::mounting::IDENTITY)
    {
        return Err(invalid(
            "fusion.filter",
            "`aligned` needs every gyro mounted with the identity; use `stacked` or `auto`".into(),
        ));
    }
    let tikhonov = f.tikhonov.unwrap_or(DEFAULT_TIKHONOV);
    if !(tikhonov.is_finite() && tikhonov >= 0.0) {
        return Err(invalid("fusion.tikhonov", "must be >= 0".into()));
    }
    let d = FilterInit::default();
    let init = FilterInit {
        bias_std: f
            .initial_bias_std_deg_s
            .map(f64::to_radians)
            .unwrap_or(d.bias_std),
        rate_std: f
            .initial_rate_std_deg_s
            .map(f64::to_radians)
            .unwrap_or(d.rate_std),
    };
    if !(init.bias_std > 0.0 && init.rate_std > 0.0) {
        return Err(invalid(
            "fusion.initial_bias_std_deg_s",
            "initial standard deviations must be > 0".into(),
        ));
    }
    Ok(FusionSettings {
        noise,
        rate_model,
        kind,
        tikhonov,
        init,
    })
}

/// Tracking bandwidth of the Kalman virtual gyro when the config gives none, Hz.
pub const DEFAULT_BANDWIDTH_HZ: f64 = 10.0;

fn locate_key_or_table(file: &Path) -> usize {
    std::fs::read_to_string(file)
        .map(|t| locate_key(&t, "run.source"))
        .unwrap_or(0)
}

fn located(file: &Path, line: usize) -> String {
    if line == 0 {
        file.display().to_string()
    } else {
        format!("{}:{line}", file.display())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_key_finds_lines_in_tables_and_arrays() {
        let text = "[board]\nn_gyros = 3\n\n[[serial]]\nport = \"a\"\n[[serial]]\nport = \"b\"\nbaud = 0\n[simulator.motion]\nkind = \"x\"\n";
        assert_eq!(locate_key(text, "board.n_gyros"), 2);
        assert_eq!(locate_key(text, "serial[1].baud"), 8);
        assert_eq!(locate_key(text, "serial[0].port"), 5);
        assert_eq!(locate_key(text, "simulator.motion.kind"), 10);
        assert_eq!(locate_key(text, "board.missing"), 1);
        assert_eq!(locate_key(text, "nowhere.key"), 0);
    }

    #[test]
    fn unknown_key_is_reported_with_its_line() {
        let text = "[board]\nn_gyros = 3\nn_gyro = 4\n";
        let err = Config::from_str_named(text, Path::new("x.toml")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("x.toml:3:"), "{msg}");
        assert!(msg.contains("n_gyro"), "{msg}");
    }

    #[test]
    fn invalid_value_names_key_and_line() {
        let text = "[[serial]]\nport = \"/dev/ttyUSB0\"\nparity = \"mark\"\n";
        let err = Config::from_str_named(text, Path::new("y.toml")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "y.toml:3: key `serial[0].parity`: `mark`: expected none, odd or even"
        );
    }

    #[test]
    fn a_file_without_ports_or_simulator_is_not_runnable() {
        let cfg = Config::from_str_named("[board]\nn_gyros = 3\n", Path::new("w.toml")).unwrap();
        let err = cfg.check_runnable().unwrap_err();
        assert!(
            err.to_string().starts_with("w.toml: key `run.source`"),
            "{err}"
        );
        let cfg = Config::from_str_named("[simulator]\n", Path::new("v.toml")).unwrap();
        assert_eq!(cfg.source, RunSource::Simulator);
        assert!(cfg.check_runnable().is_ok());
    }

    #[test]
    fn serial_source_without_ports_is_rejected() {
        let err = Config::from_str_named("[run]\nsource = \"serial\"\n", Path::new("z.toml"))
            .unwrap_err();
        assert!(err.to_string().contains("run.source"), "{err}");
    }
}
