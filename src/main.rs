//! The `vgyro` command line. Errors are typed in the library and turned into messages
//! here; exit codes: 0 success, 1 runtime failure, 2 bad usage or bad configuration.

mod commands;

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::time::Duration;
use vgyro::config::{Config, ConfigError};
use vgyro::daemon::pipeline::{self, OutputOptions, RunOptions};
use vgyro::daemon::source::replay::{Chunking, Pacing};
use vgyro::daemon::source::serial::SerialConfig;
use vgyro::sim::board::Unplug;

#[derive(Parser)]
#[command(
    name = "vgyro",
    version,
    about = "Gyro-array daemon: N MEMS gyros -> one virtual gyro"
)]
struct Cli {
    /// Log level (error, warn, info, debug, trace); RUST_LOG overrides it.
    #[arg(long, global = true, default_value = "info")]
    log_level: String,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the daemon on the configured ports (or the built-in simulated board).
    Run {
        #[arg(long, default_value = "config/vgyro.toml")]
        config: PathBuf,
        /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
        #[arg(long)]
        duration_s: Option<f64>,
        /// Write one row per sample to this CSV.
        #[arg(long)]
        output_csv: Option<PathBuf>,
        /// Tee the raw bytes into this capture file.
        #[arg(long)]
        capture: Option<PathBuf>,
        /// Overwrite an existing capture file.
        #[arg(long)]
        force: bool,
        /// Print the run summary as JSON on stdout at the end.
        #[arg(long)]
        json: bool,
        /// Built-in simulator: seed override.
        #[arg(long)]
        seed: Option<u64>,
        /// Built-in simulator: pull the cable at this board time, s (tests and demos).
        #[arg(long)]
        sim_unplug_at_s: Option<f64>,
        /// Built-in simulator: keep it unplugged this long, s.
        #[arg(long, default_value_t = 1.0)]
        sim_unplug_for_s: f64,
        #[command(flatten)]
        udp: UdpArgs,
        /// Also save the Rerun recording to this .rrd file (beside any `[rerun]` sinks).
        #[arg(long, value_name = "OUT.rrd")]
        rrd: Option<PathBuf>,
        /// Record the estimates to this MCAP file (ROS 2 profile; overrides `[mcap] path`).
        #[arg(long, value_name = "OUT.mcap")]
        mcap: Option<PathBuf>,
        /// Show the live view: alone, spawn the Rerun viewer (`rerun` on PATH, pip install
        /// rerun-sdk==0.36.3); with a URL (rerun+http://HOST:PORT/proxy), stream to that
        /// viewer. Beside any `[rerun]` sinks.
        #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "spawn")]
        viewer: Option<String>,
        /// Serve the live view as a web page on this HTTP port (default 9090), for a
        /// browser; with `[rerun] serve_port`'s gRPC server (9877 when not set), on
        /// `serve_bind` (127.0.0.1 by default). Needs a build with `--features web-viewer`.
        #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "9090")]
        web_viewer: Option<u16>,
    },
    /// Generate a simulated board's byte stream (and its ground truth).
    Simulate {
        #[arg(long)]
        config: PathBuf,
        #[arg(long)]
        duration_s: f64,
        /// Seed (default: `simulator.seed` from the config).
        #[arg(long)]
        seed: Option<u64>,
        /// Dump file, or `-` for stdout. Omit with --pty.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Ground truth CSV.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Write to a new pseudo-terminal and print its path.
        #[arg(long)]
        pty: bool,
        /// With --pty: maintain a stable symlink to the pty here.
        #[arg(long)]
        pty_link: Option<PathBuf>,
        /// Pace in real time (default for --pty).
        #[arg(long)]
        realtime: bool,
        /// Pace at this multiple of real time.
        #[arg(long)]
        speed: Option<f64>,
        /// With --pty: pull the cable at this board time, s.
        #[arg(long)]
        unplug_at_s: Option<f64>,
        #[arg(long, default_value_t = 1.0)]
        unplug_for_s: f64,
    },
    /// Record the raw bytes of a serial port into a dump file.
    Record {
        #[arg(long)]
        port: String,
        #[arg(long)]
        out: PathBuf,
        /// Take the port's settings from the `[[serial]]` entry with this port in a config.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        baud: Option<u32>,
        #[arg(long)]
        duration_s: Option<f64>,
        /// Overwrite an existing file.
        #[arg(long)]
        force: bool,
    },
    /// Replay a dump through the whole pipeline.
    Replay {
        dump: PathBuf,
        #[arg(long)]
        config: PathBuf,
        #[arg(long)]
        output_csv: Option<PathBuf>,
        /// Pace in real time.
        #[arg(long)]
        realtime: bool,
        /// Pace at this multiple of real time (default: as fast as possible).
        #[arg(long)]
        speed: Option<f64>,
        /// Read size in bytes, or `random:SEED:MAX` for seeded random read sizes.
        #[arg(long, default_value = "65536")]
        chunk: String,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        udp: UdpArgs,
        /// Also save the Rerun recording to this .rrd file (beside any `[rerun]` sinks).
        #[arg(long, value_name = "OUT.rrd")]
        rrd: Option<PathBuf>,
        /// Record the estimates to this MCAP file (ROS 2 profile; overrides `[mcap] path`).
        #[arg(long, value_name = "OUT.mcap")]
        mcap: Option<PathBuf>,
        /// Show the live view: alone, spawn the Rerun viewer (`rerun` on PATH, pip install
        /// rerun-sdk==0.36.3); with a URL (rerun+http://HOST:PORT/proxy), stream to that
        /// viewer. Beside any `[rerun]` sinks.
        #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "spawn")]
        viewer: Option<String>,
        /// Serve the live view as a web page on this HTTP port (default 9090), for a
        /// browser; with `[rerun] serve_port`'s gRPC server (9877 when not set), on
        /// `serve_bind` (127.0.0.1 by default). Needs a build with `--features web-viewer`.
        #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "9090")]
        web_viewer: Option<u16>,
    },
    /// Allan deviation analysis of a dump or a column file, with a noise-model fit.
    Allan(commands::allan::Args),
    /// Solve the Riccati equation for the configured array and print the theory.
    Analyze(commands::analyze::Args),
    /// Accuracy benchmark against known truth on the simulated board.
    Eval(commands::eval::Args),
    /// Decode and print the UDP output (binary or JSON) arriving at ADDR.
    Listen(commands::listen::Args),
    /// Import logs (a CSV per unit, CSV column groups, a ROS 2 MCAP bag) into a dump.
    Import(Box<commands::import::Args>),
    /// Decode a dump and print its counters and a summary.
    Inspect {
        dump: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

/// UDP forwarding from the command line; overrides the config's `[udp]` table.
#[derive(clap::Args, Debug)]
struct UdpArgs {
    /// Send the outputs to this address (IP:PORT, [IPv6%iface]:PORT); repeatable.
    #[arg(long = "udp", value_name = "ADDR")]
    destinations: Vec<String>,
    /// binary (SPEC.md section 12) or json (PlotJuggler, ROS sensor_msgs/Imu names).
    #[arg(long, value_name = "FORMAT", default_value = "binary")]
    udp_format: String,
}

impl UdpArgs {
    fn config(&self) -> anyhow::Result<Option<vgyro::outputs::udp::UdpConfig>> {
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

/// An error that is the user's to fix (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct UsageError(String);

fn main() {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .or_else(|_| tracing_subscriber::EnvFilter::try_new(&cli.log_level))
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Colour only on a terminal, and never with NO_COLOR set (https://no-color.org): a
    // log file or the systemd journal gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr())
        && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .init();
    if let Err(e) = real_main(cli) {
        let code = if e.downcast_ref::<ConfigError>().is_some()
            || e.downcast_ref::<UsageError>().is_some()
            || e.downcast_ref::<vgyro::import::ImportError>()
                .is_some_and(vgyro::import::ImportError::is_usage)
        {
            2
        } else {
            1
        };
        // The cause chain, each cause once: most of our errors already name their
        // source in their own message (`path: No such file or directory`).
        let mut msg = e.to_string();
        for cause in e.chain().skip(1) {
            let c = cause.to_string();
            if !msg.contains(&c) {
                msg.push_str(": ");
                msg.push_str(&c);
            }
        }
        eprintln!("vgyro: {msg}");
        std::process::exit(code);
    }
}

fn duration(s: Option<f64>) -> anyhow::Result<Option<Duration>> {
    match s {
        None => Ok(None),
        Some(v) if v.is_finite() && v >= 0.0 => Ok(Some(Duration::from_secs_f64(v))),
        Some(v) => Err(UsageError(format!("--duration-s {v}: must be >= 0")).into()),
    }
}

fn parse_chunk(s: &str) -> anyhow::Result<Chunking> {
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

fn pacing(realtime: bool, speed: Option<f64>) -> anyhow::Result<Pacing> {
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
fn viewer_arg(v: Option<&str>) -> anyhow::Result<Option<pipeline::Viewer>> {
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

fn real_main(cli: Cli) -> anyhow::Result<()> {
    match cli.cmd {
        Cmd::Run {
            config,
            duration_s,
            output_csv,
            capture,
            force,
            json,
            seed,
            sim_unplug_at_s,
            sim_unplug_for_s,
            udp,
            rrd,
            mcap,
            viewer,
            web_viewer,
        } => {
            let cfg = Config::load(&config)?;
            cfg.check_runnable()?;
            let opts = RunOptions {
                duration: duration(duration_s)?,
                outputs: OutputOptions {
                    csv: output_csv,
                    log_seconds: true,
                    udp: udp.config()?,
                    rrd,
                    viewer: viewer_arg(viewer.as_deref())?,
                    web_viewer,
                    mcap,
                },
                capture,
                overwrite_capture: force,
                unplug: sim_unplug_at_s.map(|at_s| Unplug {
                    at_s,
                    for_s: sim_unplug_for_s,
                }),
                seed,
            };
            let s = pipeline::run(&cfg, &opts)?;
            tracing::info!(
                frames = s.sources.iter().map(|c| c.frames).sum::<u64>(),
                rows = s.output.rows,
                ring_drops = s.filter.ring_drops.iter().sum::<u64>(),
                disconnects = s.sources.iter().map(|c| c.disconnects).sum::<u64>(),
                "stopped"
            );
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            }
            Ok(())
        }
        Cmd::Simulate {
            config,
            duration_s,
            seed,
            out,
            truth,
            pty,
            pty_link,
            realtime,
            speed,
            unplug_at_s,
            unplug_for_s,
        } => {
            let cfg = Config::load(&config)?;
            let model = cfg.simulator.clone().ok_or_else(|| {
                UsageError(format!("{}: no [simulator] section", config.display()))
            })?;
            let seed = seed.unwrap_or(model.seed);
            if !(duration_s.is_finite() && duration_s > 0.0) {
                return Err(UsageError(format!("--duration-s {duration_s}: must be > 0")).into());
            }
            let pace = pacing(realtime, speed)?;
            let speed = match pace {
                Pacing::Fast => None,
                Pacing::Speed(s) => Some(s),
            };
            let mut truth_file = match &truth {
                Some(p) => Some(std::io::BufWriter::new(
                    std::fs::File::create(p).with_context(|| format!("{}", p.display()))?,
                )),
                None => None,
            };
            let truth_w = truth_file.as_mut().map(|w| w as &mut dyn std::io::Write);
            if pty {
                if out.is_some() {
                    return Err(UsageError("--pty and --out exclude each other".into()).into());
                }
                let mut board = vgyro::sim::board::PtyBoard::open(pty_link.as_deref())?;
                println!("{}", board.path());
                let stop = std::sync::atomic::AtomicBool::new(false);
                let s = vgyro::sim::board::run_pty(
                    &model,
                    seed,
                    Some(duration_s),
                    Some(speed.unwrap_or(1.0)),
                    &mut board,
                    unplug_at_s.map(|at_s| Unplug {
                        at_s,
                        for_s: unplug_for_s,
                    }),
                    &stop,
                )?;
                tracing::info!(
                    samples = s.samples,
                    dropped_on_wire = s.dropped_on_wire,
                    "simulation done"
                );
                return Ok(());
            }
            let out = out.ok_or_else(|| UsageError("give --out FILE, --out - or --pty".into()))?;
            let s = if out.as_os_str() == "-" {
                let stdout = std::io::stdout();
                let mut lock = stdout.lock();
                vgyro::sim::board::write_stream(
                    &model, seed, duration_s, speed, &mut lock, truth_w,
                )?
            } else {
                let mut f = std::io::BufWriter::new(
                    std::fs::File::create(&out).with_context(|| format!("{}", out.display()))?,
                );
                vgyro::sim::board::write_stream(&model, seed, duration_s, speed, &mut f, truth_w)?
            };
            if let Some(mut t) = truth_file {
                std::io::Write::flush(&mut t)?;
            }
            tracing::info!(
                samples = s.samples,
                bytes = s.bytes,
                dropped_by_model = s.dropped_by_model,
                "simulation written"
            );
            Ok(())
        }
        Cmd::Record {
            port,
            out,
            config,
            baud,
            duration_s,
            force,
        } => {
            let mut pc = match &config {
                Some(c) => {
                    let cfg = Config::load(c)?;
                    cfg.serial
                        .iter()
                        .find(|s| s.port == port)
                        .cloned()
                        .unwrap_or_else(|| SerialConfig::with_defaults(&port))
                }
                None => SerialConfig::with_defaults(&port),
            };
            if let Some(b) = baud {
                pc.baud = b;
            }
            let s = commands::record::record(&pc, &out, duration(duration_s)?, force)?;
            eprintln!(
                "recorded {} bytes to {}: {} frames ({} samples), {} CRC errors, {} garbage bytes, {} missing, {} disconnects",
                s.bytes_written,
                out.display(),
                s.decoder.frames,
                s.decoder.samples,
                s.decoder.crc_errors,
                s.decoder.garbage_bytes,
                s.decoder.seq_gaps,
                s.disconnects
            );
            Ok(())
        }
        Cmd::Replay {
            dump,
            config,
            output_csv,
            realtime,
            speed,
            chunk,
            json,
            udp,
            rrd,
            mcap,
            viewer,
            web_viewer,
        } => {
            let cfg = Config::load(&config)?;
            let chunking = parse_chunk(&chunk)?;
            let t0 = std::time::Instant::now();
            let s = pipeline::replay(
                &cfg,
                &dump,
                pacing(realtime, speed)?,
                chunking,
                &OutputOptions {
                    csv: output_csv,
                    log_seconds: false,
                    udp: udp.config()?,
                    rrd,
                    viewer: viewer_arg(viewer.as_deref())?,
                    web_viewer,
                    mcap,
                },
            )?;
            let wall = t0.elapsed().as_secs_f64();
            let board_s = match (s.output.first_t_s, s.output.last_t_s) {
                (Some(a), Some(b)) => b - a,
                _ => 0.0,
            };
            tracing::info!(
                rows = s.output.rows,
                board_s,
                wall_s = wall,
                speedup = board_s / wall.max(1e-9),
                crc_errors = s.sources[0].crc_errors,
                "replay done"
            );
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            }
            // A replay is a batch job: a CSV cut short (a full disk) fails it, after the
            // summary.
            if let Some(e) = &s.output.csv_error {
                anyhow::bail!(
                    "the CSV is incomplete ({} rows lost): {e}",
                    s.output.csv_rows_lost
                );
            }
            Ok(())
        }
        Cmd::Allan(a) => commands::allan::run(a),
        Cmd::Analyze(a) => commands::analyze::run(a),
        Cmd::Eval(a) => commands::eval::run(a),
        Cmd::Listen(a) => commands::listen::run(a),
        Cmd::Import(a) => commands::import::run(*a),
        Cmd::Inspect { dump, json } => {
            let r = commands::inspect::inspect(&dump)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{r}");
            }
            Ok(())
        }
    }
}
