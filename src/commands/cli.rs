//! What several subcommands share: the usage error (exit code 2), the output flags of
//! `run` and `replay`, and the parsing of durations, read sizes, pacing and `--viewer`.

use std::path::PathBuf;
use std::time::Duration;
use vgyro::daemon::pipeline::{self, OutputOptions};
use vgyro::daemon::source::replay::{Chunking, Pacing};

/// An error that is the user's to fix (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// `flag` asks for a chart: an error in a build without the `plots` feature (checked
/// before any work, so that `vgyro eval --plots` does not fail after minutes of runs).
pub fn check_plots_built(flag: &str, path: Option<&std::path::Path>) -> Result<(), UsageError> {
    match path {
        Some(p) if !cfg!(feature = "plots") => Err(UsageError(format!(
            "{flag} {}: this vgyro was built without plots (the `plots` feature, on by \
             default: cargo build --release, or --features plots)",
            p.display()
        ))),
        _ => Ok(()),
    }
}

/// The outputs `run` and `replay` add beside the config's: UDP, Rerun, MCAP, live views.
#[derive(clap::Args, Debug)]
pub struct OutputArgs {
    #[command(flatten)]
    pub udp: UdpArgs,
    /// Also save the Rerun recording to this .rrd file (beside any `[rerun]` sinks).
    #[arg(long, value_name = "OUT.rrd")]
    pub rrd: Option<PathBuf>,
    /// Record the estimates to this MCAP file (ROS 2 profile; overrides `[mcap] path`).
    #[arg(long, value_name = "OUT.mcap")]
    pub mcap: Option<PathBuf>,
    /// Show the live view: alone, spawn the Rerun viewer (`rerun` on PATH, pip install
    /// rerun-sdk==0.36.3); with a URL (rerun+http://HOST:PORT/proxy), stream to that
    /// viewer. Beside any `[rerun]` sinks.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "spawn")]
    pub viewer: Option<String>,
    /// Serve the live view as a web page on this HTTP port (default 9090), for a
    /// browser; with `[rerun] serve_port`'s gRPC server (9877 when not set), on
    /// `serve_bind` (127.0.0.1 by default). Needs a build with `--features web-viewer`.
    #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "9090")]
    pub web_viewer: Option<u16>,
}

impl OutputArgs {
    /// The pipeline's output options with `csv` and the per-second log lines.
    pub fn options(
        &self,
        csv: Option<PathBuf>,
        log_seconds: bool,
    ) -> anyhow::Result<OutputOptions> {
        Ok(OutputOptions {
            csv,
            log_seconds,
            udp: self.udp.config()?,
            rrd: self.rrd.clone(),
            viewer: viewer_arg(self.viewer.as_deref())?,
            web_viewer: self.web_viewer,
            mcap: self.mcap.clone(),
        })
    }
}

/// UDP forwarding from the command line; overrides the config's `[udp]` table.
#[derive(clap::Args, Debug)]
pub struct UdpArgs {
    /// Send the outputs to this address (IP:PORT, [IPv6%iface]:PORT); repeatable.
    #[arg(long = "udp", value_name = "ADDR")]
    pub destinations: Vec<String>,
    /// binary (SPEC.md section 12) or json (PlotJuggler, ROS sensor_msgs/Imu names).
    #[arg(long, value_name = "FORMAT", default_value = "binary")]
    pub udp_format: String,
}

impl UdpArgs {
    pub fn config(&self) -> anyhow::Result<Option<vgyro::outputs::udp::UdpConfig>> {
        if self.destinations.is_empty() {
            return Ok(None);
        }
        let format = match self.udp_format.as_str() {
            "binary" => vgyro::outputs::udp::UdpFormat::Binary,
            "json" => vgyro::outputs::udp::UdpFormat::Json,
            o => {
                return Err(UsageError(format!("--udp-format {o}: expected binary or json")).into())
            }
        };
        let raw = vgyro::outputs::udp::UdpConfigRaw {
            destinations: self.destinations.clone(),
            format: Some(format),
            broadcast: Some(true),
            ..Default::default()
        };
        raw.validate("--udp")
            .map(Some)
            .map_err(|e| UsageError(format!("{}: {}", e.key, e.message)).into())
    }
}

/// `--duration-s`: none, or a duration >= 0.
pub fn duration(s: Option<f64>) -> anyhow::Result<Option<Duration>> {
    match s {
        None => Ok(None),
        Some(v) if v.is_finite() && v >= 0.0 => Ok(Some(Duration::from_secs_f64(v))),
        Some(v) => Err(UsageError(format!("--duration-s {v}: must be >= 0")).into()),
    }
}

/// `--chunk`: a read size in bytes, or `random:SEED:MAX`.
pub fn parse_chunk(s: &str) -> anyhow::Result<Chunking> {
    if let Some(rest) = s.strip_prefix("random:") {
        let (seed, max) = rest
            .split_once(':')
            .ok_or_else(|| UsageError(format!("--chunk {s}: expected random:SEED:MAX")))?;
        let seed = seed
            .parse()
            .map_err(|_| UsageError(format!("--chunk {s}: bad seed")))?;
        let max: usize = max
            .parse()
            .map_err(|_| UsageError(format!("--chunk {s}: bad max")))?;
        if max == 0 {
            return Err(UsageError(format!("--chunk {s}: max must be > 0")).into());
        }
        return Ok(Chunking::Random { seed, max });
    }
    match s.parse::<usize>() {
        Ok(n) if n > 0 => Ok(Chunking::Fixed(n)),
        _ => Err(UsageError(format!(
            "--chunk {s}: expected a byte count > 0 or random:SEED:MAX"
        ))
        .into()),
    }
}

/// `--realtime` / `--speed X`: as fast as possible, real time or a multiple of it.
pub fn pacing(realtime: bool, speed: Option<f64>) -> anyhow::Result<Pacing> {
    match (realtime, speed) {
        (_, Some(s)) if !(s.is_finite() && s > 0.0) => {
            Err(UsageError(format!("--speed {s}: must be > 0")).into())
        }
        (_, Some(s)) => Ok(Pacing::Speed(s)),
        (true, None) => Ok(Pacing::Speed(1.0)),
        (false, None) => Ok(Pacing::Fast),
    }
}

/// `--viewer` (spawn) or `--viewer URL` (connect).
pub fn viewer_arg(v: Option<&str>) -> anyhow::Result<Option<pipeline::Viewer>> {
    match v {
        None => Ok(None),
        Some("spawn") => Ok(Some(pipeline::Viewer::Spawn)),
        Some(u) if u.starts_with("rerun+http://") || u.starts_with("rerun+https://") => {
            Ok(Some(pipeline::Viewer::Connect(u.to_string())))
        }
        Some(u) => Err(UsageError(format!(
            "--viewer {u}: give no value (spawn the viewer) or a rerun+http://HOST:PORT/proxy URL"
        ))
        .into()),
    }
}
