//! The TOML configuration: raw serde structs (`deny_unknown_fields`), validated into typed
//! values before anything starts. Every key is documented with its unit in
//! `config/vgyro.toml`.
//!
//! This module only assembles the sections; each is owned by the part of the crate that
//! uses it, raw struct, validated type and validation side by side: `[board]`
//! ([`crate::daemon::board`]), `[[serial]]` ([`crate::daemon::source::serial`]), `[run]`
//! ([`crate::daemon::run_config`]), `[ring]` ([`crate::daemon::ring`]), `[filter_thread]`
//! ([`crate::daemon::filter_thread`]), `[capture]` ([`crate::daemon::capture`]),
//! `[fusion]` and `[attitude]` ([`crate::daemon::estimators::config`]), `[udp]`
//! ([`crate::outputs::udp`]), `[rerun]` ([`crate::outputs::telemetry`]), `[mcap]`
//! ([`crate::outputs::mcap`]), `[online]` ([`crate::estimation::online`]), `[simulator]`
//! ([`crate::sim`]). Each returns a [`KeyError`] with the full dotted key and the value
//! as written, in the key's unit; this module turns it into a [`ConfigError`] with the
//! file and line, and checks what spans sections (`[attitude]` needs `[fusion]`,
//! `fusion.retune_from_online` needs `[online]`).
//!
//! Errors name the file, the key and the line: serde's parse errors carry a byte span that
//! is turned into a line; validation errors carry the dotted key path, which
//! [`locate_key`] finds in the text.

pub mod key;

pub use key::{line_of, locate_key, KeyError};

use crate::daemon::board::BoardConfig;
use crate::daemon::capture::CaptureConfig;
use crate::daemon::estimators::config::FusionConfigError;
use crate::daemon::filter_thread::FilterThreadConfig;
use crate::daemon::ring::RingConfig;
pub use crate::daemon::run_config::{RunConfig, RunSource};
use crate::daemon::source::serial::SerialConfig;
use crate::estimation::mounting::Mat3;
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
    run: crate::daemon::run_config::RunRaw,
    #[serde(default)]
    ring: crate::daemon::ring::RingRaw,
    #[serde(default)]
    filter_thread: crate::daemon::filter_thread::FilterThreadRaw,
    #[serde(default)]
    capture: crate::daemon::capture::CaptureRaw,
    #[serde(default)]
    simulator: Option<crate::sim::SimParams>,
    #[serde(default)]
    fusion: Option<crate::daemon::estimators::config::FusionRaw>,
    #[serde(default)]
    online: Option<crate::estimation::online::OnlineSettings>,
    #[serde(default)]
    attitude: Option<crate::daemon::estimators::config::AttitudeRaw>,
    #[serde(default)]
    udp: Option<crate::outputs::udp::UdpConfigRaw>,
    #[serde(default)]
    rerun: Option<crate::outputs::telemetry::RerunConfigRaw>,
    #[serde(default)]
    mcap: Option<crate::outputs::mcap::McapConfigRaw>,
    ros2: Option<crate::outputs::ros2::Ros2ConfigRaw>,
}

/// The validated configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// The file it came from (for messages).
    pub file: PathBuf,
    pub board: BoardConfig,
    pub serial: Vec<SerialConfig>,
    /// `[run]`: the source and the log periods.
    pub run: RunConfig,
    pub ring: RingConfig,
    pub filter_thread: FilterThreadConfig,
    pub capture: CaptureConfig,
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
        let invalid = |e: KeyError| ConfigError::Invalid {
            file: file.to_path_buf(),
            line: locate_key(text, &e.key),
            key: e.key,
            message: e.message,
        };
        validate(raw, file, &invalid)
    }

    /// Checks what `vgyro run` needs beyond a valid file: a port to read, or the
    /// simulator to play the board.
    pub fn check_runnable(&self) -> Result<(), ConfigError> {
        let message = match self.run.source {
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
    invalid: &dyn Fn(KeyError) -> ConfigError,
) -> Result<Config, ConfigError> {
    let board = raw.board.validate().map_err(invalid)?;
    let serial = raw
        .serial
        .iter()
        .enumerate()
        .map(|(i, s)| s.validate(i).map_err(invalid))
        .collect::<Result<Vec<_>, _>>()?;
    let run = raw
        .run
        .validate(serial.len(), raw.simulator.is_some())
        .map_err(invalid)?;
    let ring = raw.ring.validate().map_err(invalid)?;
    let filter_thread = raw.filter_thread.validate().map_err(invalid)?;
    let capture = raw.capture.validate().map_err(invalid)?;

    let simulator = match raw.simulator {
        None => None,
        Some(p) => {
            let n = board.n_gyros.unwrap_or(3);
            let mounts: Vec<Mat3> = (0..n).map(|i| board.mounting_of(i)).collect();
            let model = p
                .validate(n, &mounts)
                .map_err(|e| invalid(KeyError::new(e.key.to_string(), e.to_string())))?;
            Some(model)
        }
    };

    let retune_requested = raw.fusion.as_ref().and_then(|f| f.retune_from_online());
    let fusion = match &raw.fusion {
        None => None,
        Some(f) => Some(f.validate(&board, file).map_err(|e| match e {
            FusionConfigError::Key(e) => invalid(e),
            FusionConfigError::Report {
                path,
                line,
                key: Some(key),
                message,
            } => ConfigError::Invalid {
                file: path,
                line,
                key,
                message,
            },
            FusionConfigError::Report {
                path,
                line,
                key: None,
                message,
            } => ConfigError::Parse {
                file: path,
                line,
                message,
            },
        })?),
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
                invalid(KeyError::new(key, e.to_string()))
            },
        )?;
    }
    if retune_requested == Some(true) && raw.online.is_none() {
        return Err(invalid(KeyError::new(
            "fusion.retune_from_online",
            "needs an [online] table",
        )));
    }
    let retune_from_online = raw.online.is_some() && retune_requested.unwrap_or(true);
    let attitude = match &raw.attitude {
        None => None,
        Some(_) if fusion.is_none() => {
            return Err(invalid(KeyError::new(
                "attitude",
                "the attitude filter takes the first level's fused rate: add a [fusion] table",
            )))
        }
        Some(a) => Some(a.validate().map_err(invalid)?),
    };
    let udp = match &raw.udp {
        None => None,
        Some(u) => Some(u.validate("udp").map_err(invalid)?),
    };
    let rerun = match &raw.rerun {
        None => None,
        Some(r) => Some(r.validate("rerun").map_err(invalid)?),
    };
    let mcap = match &raw.mcap {
        None => None,
        Some(m) => Some(m.validate("mcap").map_err(invalid)?),
    };
    let ros2 = match &raw.ros2 {
        None => None,
        Some(r) => r.validate("ros2").map_err(invalid)?,
    };

    Ok(Config {
        file: file.to_path_buf(),
        board,
        serial,
        run,
        ring,
        filter_thread,
        capture,
        simulator,
        fusion,
        online: raw.online,
        retune_from_online,
        attitude,
        udp,
        rerun,
        mcap,
        ros2,
    })
}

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
    fn a_read_interval_past_the_tty_buffer_names_its_key_and_line() {
        let text = "[[serial]]\nport = \"/dev/ttyUSB0\"\nmin_read_interval_ms = 51\n";
        let err = Config::from_str_named(text, Path::new("z.toml")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "z.toml:3: key `serial[0].min_read_interval_ms`: 51 ms is more than 50 ms (the tty layer buffers 4 KiB)"
        );
        let ok = "[[serial]]\nport = \"/dev/ttyUSB0\"\nmin_read_interval_ms = 50\n";
        let cfg = Config::from_str_named(ok, Path::new("z.toml")).unwrap();
        assert_eq!(cfg.serial[0].min_read_interval_ms, 50);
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
        assert_eq!(cfg.run.source, RunSource::Simulator);
        assert!(cfg.check_runnable().is_ok());
    }

    #[test]
    fn serial_source_without_ports_is_rejected() {
        let err = Config::from_str_named("[run]\nsource = \"serial\"\n", Path::new("z.toml"))
            .unwrap_err();
        assert!(err.to_string().contains("run.source"), "{err}");
    }
}
