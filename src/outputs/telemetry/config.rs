//! `[rerun]`: where the viewer feed goes. Every key is optional; a table with no sink
//! key configures nothing to send. Keys and units are documented in `config/vgyro.toml`.

use crate::config::key::KeyError;
use serde::Deserialize;
use std::path::PathBuf;

/// The raw `[rerun]` table.
#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
pub struct RerunConfigRaw {
    /// Start a viewer (`rerun` on PATH) and stream to it.
    pub spawn: Option<bool>,
    /// Port the spawned viewer listens on.
    pub spawn_port: Option<u16>,
    /// The viewer binary to spawn (default: `rerun` on PATH).
    pub spawn_executable: Option<String>,
    /// Stream to a running viewer, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    pub connect: Option<String>,
    /// Serve gRPC on this port for viewers that connect later (`rerun --connect`).
    pub serve_port: Option<u16>,
    pub serve_bind: Option<String>,
    /// History the serve sink keeps for late viewers, MiB (oldest dropped first).
    pub serve_memory_limit_mib: Option<f64>,
    /// Write the recording to this `.rrd` file (relative to the working directory).
    pub save: Option<PathBuf>,
    /// Samples per second sent to the viewer, Hz (by board time).
    pub visual_rate_hz: Option<f64>,
    /// Longest time rows wait on the Rerun thread before they are sent, ms (host time).
    pub flush_period_ms: Option<f64>,
    /// Capacity of the queue in front of the Rerun thread, messages.
    pub queue_capacity: Option<usize>,
    /// Most data a viewer link holds while its viewer is away, MiB.
    pub backlog_mib: Option<f64>,
}

/// Default of `flush_period_ms`: every flush costs one chunk per entity (~20) in every
/// sink, so this sets most of the Rerun side's CPU (bench/soak.py).
pub const FLUSH_PERIOD_MS_DEFAULT: u64 = 500;

/// The spawn sink: a viewer started by the daemon.
#[derive(Debug, Clone, PartialEq)]
pub struct SpawnSettings {
    pub port: u16,
    /// Path of the viewer binary; `None`: `rerun` on PATH.
    pub executable: Option<String>,
}

/// The serve sink.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeSettings {
    pub bind: String,
    pub port: u16,
    pub memory_limit_bytes: u64,
}

/// Validated `[rerun]` (plus `--rrd` from the command line).
#[derive(Debug, Clone, PartialEq)]
pub struct RerunSettings {
    pub spawn: Option<SpawnSettings>,
    pub connect: Option<String>,
    pub serve: Option<ServeSettings>,
    pub save: Option<PathBuf>,
    pub visual_rate_hz: f64,
    /// Rows are sent (one chunk per entity) at least this often; also how often the
    /// viewer links are serviced.
    pub flush_period: std::time::Duration,
    pub queue_capacity: usize,
    pub backlog_bytes: u64,
    /// Write the `.rrd` footer (the chunk manifest) at the end. Rerun keeps the manifest
    /// in memory until then, about 3 MiB a minute at the default rates, so the daemon
    /// (`vgyro run`, unbounded) writes none and a replay (bounded) does. Not a config key:
    /// set by the pipeline.
    pub save_footer: bool,
}

impl Default for RerunSettings {
    fn default() -> Self {
        RerunSettings {
            spawn: None,
            connect: None,
            serve: None,
            save: None,
            visual_rate_hz: 50.0,
            flush_period: std::time::Duration::from_millis(FLUSH_PERIOD_MS_DEFAULT),
            queue_capacity: 1024,
            backlog_bytes: 4 << 20,
            save_footer: true,
        }
    }
}

fn mib(key: &str, v: f64) -> Result<u64, KeyError> {
    if v.is_finite() && v > 0.0 && v <= 1e6 {
        Ok((v * 1024.0 * 1024.0) as u64)
    } else {
        Err(KeyError {
            key: key.into(),
            message: format!("must be in (0, 1e6] MiB, got {v}"),
        })
    }
}

impl RerunConfigRaw {
    /// Validates the table; `prefix` is the table's key (`rerun`).
    pub fn validate(&self, prefix: &str) -> Result<RerunSettings, KeyError> {
        let key = |k: &str| format!("{prefix}.{k}");
        let err = |k: &str, m: String| KeyError {
            key: key(k),
            message: m,
        };
        let d = RerunSettings::default();
        let visual_rate_hz = self.visual_rate_hz.unwrap_or(d.visual_rate_hz);
        if !(visual_rate_hz.is_finite() && visual_rate_hz > 0.0 && visual_rate_hz <= 10_000.0) {
            return Err(err(
                "visual_rate_hz",
                format!("must be in (0, 10000] Hz, got {visual_rate_hz}"),
            ));
        }
        let flush_ms = self
            .flush_period_ms
            .unwrap_or(FLUSH_PERIOD_MS_DEFAULT as f64);
        if !(flush_ms.is_finite() && (20.0..=10_000.0).contains(&flush_ms)) {
            return Err(err(
                "flush_period_ms",
                format!("must be in [20, 10000] ms, got {flush_ms}"),
            ));
        }
        let flush_period = std::time::Duration::from_secs_f64(flush_ms / 1e3);
        let queue_capacity = self.queue_capacity.unwrap_or(d.queue_capacity);
        if !(16..=1 << 20).contains(&queue_capacity) {
            return Err(err(
                "queue_capacity",
                format!("must be in 16..=1048576 messages, got {queue_capacity}"),
            ));
        }
        let backlog_bytes = match self.backlog_mib {
            Some(v) => mib(&key("backlog_mib"), v)?,
            None => d.backlog_bytes,
        };
        if let Some(url) = &self.connect {
            if !(url.starts_with("rerun+http://") || url.starts_with("rerun+https://"))
                || !url.ends_with("/proxy")
            {
                return Err(err(
                    "connect",
                    format!(
                        "`{url}` is not a viewer address like rerun+http://127.0.0.1:9876/proxy"
                    ),
                ));
            }
        }
        let serve = match self.serve_port {
            None => {
                if self.serve_bind.is_some() || self.serve_memory_limit_mib.is_some() {
                    return Err(err(
                        "serve_port",
                        "serve_bind and serve_memory_limit_mib need serve_port".into(),
                    ));
                }
                None
            }
            Some(0) => return Err(err("serve_port", "must be 1..=65535".into())),
            Some(port) => {
                let bind = self
                    .serve_bind
                    .clone()
                    .unwrap_or_else(|| "127.0.0.1".into());
                if bind.parse::<std::net::IpAddr>().is_err() {
                    return Err(err("serve_bind", format!("`{bind}` is not an IP address")));
                }
                let memory_limit_bytes = mib(
                    &key("serve_memory_limit_mib"),
                    self.serve_memory_limit_mib.unwrap_or(16.0),
                )?;
                Some(ServeSettings {
                    bind,
                    port,
                    memory_limit_bytes,
                })
            }
        };
        let spawn = match (self.spawn, self.spawn_port) {
            (Some(true), p) => Some(SpawnSettings {
                port: p.unwrap_or(9876),
                executable: self.spawn_executable.clone(),
            }),
            (_, Some(_)) => return Err(err("spawn_port", "needs spawn = true".into())),
            _ => {
                if self.spawn_executable.is_some() {
                    return Err(err("spawn_executable", "needs spawn = true".into()));
                }
                None
            }
        };
        if let Some(e) = self.spawn_executable.as_deref() {
            if e.is_empty() {
                return Err(err("spawn_executable", "is empty".into()));
            }
        }
        Ok(RerunSettings {
            spawn,
            connect: self.connect.clone(),
            serve,
            save: self.save.clone(),
            visual_rate_hz,
            flush_period,
            queue_capacity,
            backlog_bytes,
            save_footer: true,
        })
    }
}

impl RerunSettings {
    /// Some sink is configured.
    pub fn any_sink(&self) -> bool {
        self.spawn.is_some()
            || self.connect.is_some()
            || self.serve.is_some()
            || self.save.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<RerunSettings, KeyError> {
        toml::from_str::<RerunConfigRaw>(s)
            .unwrap()
            .validate("rerun")
    }

    #[test]
    fn defaults_and_sinks() {
        let s = parse("").unwrap();
        assert!(!s.any_sink());
        assert_eq!((s.visual_rate_hz, s.queue_capacity), (50.0, 1024));
        let s = parse("spawn = true\nserve_port = 9877\nsave = \"a.rrd\"").unwrap();
        assert_eq!(s.spawn.map(|s| (s.port, s.executable)), Some((9876, None)));
        let serve = s.serve.unwrap();
        assert_eq!(
            (serve.bind.as_str(), serve.port, serve.memory_limit_bytes),
            ("127.0.0.1", 9877, 16 << 20)
        );
    }

    #[test]
    fn bad_values_name_their_key() {
        for (text, key) in [
            ("visual_rate_hz = 0.0", "rerun.visual_rate_hz"),
            ("queue_capacity = 1", "rerun.queue_capacity"),
            ("flush_period_ms = 5.0", "rerun.flush_period_ms"),
            ("connect = \"http://x\"", "rerun.connect"),
            (
                "serve_port = 9877\nserve_bind = \"nowhere\"",
                "rerun.serve_bind",
            ),
            ("serve_memory_limit_mib = 3.0", "rerun.serve_port"),
            ("backlog_mib = -1.0", "rerun.backlog_mib"),
            ("spawn_port = 1", "rerun.spawn_port"),
            ("spawn_executable = \"/x/rerun\"", "rerun.spawn_executable"),
            (
                "spawn = true\nspawn_executable = \"\"",
                "rerun.spawn_executable",
            ),
        ] {
            assert_eq!(parse(text).unwrap_err().key, key, "{text}");
        }
    }
}
