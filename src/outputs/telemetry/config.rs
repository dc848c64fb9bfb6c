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
    /// Serve Rerun's web viewer on this HTTP port, pointed at the serve sink (implies
    /// it: port [`IMPLIED_SERVE_PORT`] when `serve_port` is absent).
    pub web_viewer_port: Option<u16>,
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

/// gRPC port of the serve sink that `web_viewer_port` (or `--web-viewer`) starts when
/// `serve_port` is not set: Rerun's 9876 is the spawned viewer's.
pub const IMPLIED_SERVE_PORT: u16 = 9877;

/// HTTP port of `--web-viewer` without a value (Rerun's own default).
pub const WEB_VIEWER_PORT_DEFAULT: u16 = 9090;

/// The binary serves the web viewer (`--features web-viewer`).
pub const WEB_VIEWER_BUILT: bool = cfg!(feature = "web-viewer");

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
    /// HTTP port of the web viewer pointed at this server, when served.
    pub web_viewer_port: Option<u16>,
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
        let serve_port = match (self.serve_port, self.web_viewer_port) {
            (Some(p), _) => Some(p),
            (None, Some(_)) => Some(IMPLIED_SERVE_PORT),
            (None, None) => None,
        };
        let serve = match serve_port {
            None => {
                if self.serve_bind.is_some() || self.serve_memory_limit_mib.is_some() {
                    return Err(err(
                        "serve_port",
                        "serve_bind and serve_memory_limit_mib need serve_port (or web_viewer_port)"
                            .into(),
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
                let mut serve = ServeSettings {
                    bind,
                    port,
                    memory_limit_bytes,
                    web_viewer_port: None,
                };
                if let Some(w) = self.web_viewer_port {
                    serve
                        .add_web_viewer(w)
                        .map_err(|m| err("web_viewer_port", m))?;
                }
                Some(serve)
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

impl ServeSettings {
    /// Serves the web viewer on HTTP port `port`, beside this gRPC server (same address).
    pub fn add_web_viewer(&mut self, port: u16) -> Result<(), String> {
        if !WEB_VIEWER_BUILT {
            return Err(
                "this vgyro was built without the web viewer (cargo build --release --features web-viewer)"
                    .into(),
            );
        }
        if port == 0 {
            return Err("must be 1..=65535".into());
        }
        if port == self.port {
            return Err(format!("{port} is also the gRPC port (serve_port)"));
        }
        self.web_viewer_port = Some(port);
        Ok(())
    }

    /// The address a browser elsewhere reaches this machine by: the bind address, or the
    /// host name when bound to all interfaces.
    fn public_host(&self) -> String {
        match self.bind.parse::<std::net::IpAddr>() {
            Ok(ip) if ip.is_unspecified() => host_name().unwrap_or_else(|| "127.0.0.1".into()),
            Ok(std::net::IpAddr::V6(ip)) => format!("[{ip}]"),
            _ => self.bind.clone(),
        }
    }

    /// What a person opens: the web viewer with this server's address in its `url`
    /// parameter (the page itself connects to the gRPC server).
    pub fn web_viewer_url(&self) -> Option<String> {
        let w = self.web_viewer_port?;
        let host = self.public_host();
        Some(format!(
            "http://{host}:{w}/?url=rerun%2Bhttp://{host}:{}/proxy",
            self.port
        ))
    }
}

/// This machine's name (Linux: the kernel's), for a URL another machine can open.
fn host_name() -> Option<String> {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname").ok()?;
    let name = name.trim();
    (!name.is_empty()).then(|| name.to_string())
}

impl RerunSettings {
    /// `--web-viewer PORT`: the web viewer, and the serve sink it needs (on
    /// [`IMPLIED_SERVE_PORT`], 127.0.0.1, when the config has none).
    pub fn add_web_viewer(&mut self, port: u16) -> Result<(), String> {
        let serve = self.serve.get_or_insert_with(|| ServeSettings {
            bind: "127.0.0.1".into(),
            port: IMPLIED_SERVE_PORT,
            memory_limit_bytes: 16 << 20,
            web_viewer_port: None,
        });
        serve.add_web_viewer(port)
    }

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
        assert_eq!(serve.web_viewer_port, None);
        assert_eq!(serve.web_viewer_url(), None);
    }

    #[cfg(feature = "web-viewer")]
    #[test]
    fn web_viewer_implies_serve() {
        let s = parse("web_viewer_port = 9090").unwrap().serve.unwrap();
        assert_eq!(
            (s.bind.as_str(), s.port, s.web_viewer_port),
            ("127.0.0.1", IMPLIED_SERVE_PORT, Some(9090))
        );
        assert_eq!(
            s.web_viewer_url().unwrap(),
            "http://127.0.0.1:9090/?url=rerun%2Bhttp://127.0.0.1:9877/proxy"
        );
        let s = parse("web_viewer_port = 8080\nserve_port = 7000\nserve_bind = \"::1\"")
            .unwrap()
            .serve
            .unwrap();
        assert_eq!(
            s.web_viewer_url().unwrap(),
            "http://[::1]:8080/?url=rerun%2Bhttp://[::1]:7000/proxy"
        );
        // All interfaces: the URL names this machine.
        let s = parse("web_viewer_port = 8080\nserve_bind = \"0.0.0.0\"")
            .unwrap()
            .serve
            .unwrap();
        let url = s.web_viewer_url().unwrap();
        assert!(!url.contains("0.0.0.0"), "{url}");
        // The command line adds it to a config without one.
        let mut r = parse("").unwrap();
        r.add_web_viewer(9090).unwrap();
        assert_eq!(r.serve.unwrap().web_viewer_port, Some(9090));
        for (text, key) in [
            ("web_viewer_port = 0", "rerun.web_viewer_port"),
            (
                "web_viewer_port = 9000\nserve_port = 9000",
                "rerun.web_viewer_port",
            ),
            (
                "web_viewer_port = 9000\nserve_bind = \"host\"",
                "rerun.serve_bind",
            ),
        ] {
            assert_eq!(parse(text).unwrap_err().key, key, "{text}");
        }
    }

    #[cfg(not(feature = "web-viewer"))]
    #[test]
    fn web_viewer_needs_the_feature() {
        let e = parse("web_viewer_port = 9090").unwrap_err();
        assert_eq!(e.key, "rerun.web_viewer_port");
        assert!(e.message.contains("--features web-viewer"), "{}", e.message);
        assert!(parse("").unwrap().add_web_viewer(9090).is_err());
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
