//! `vgyro simulate`: the simulated board's byte stream to a file, stdout or a pseudo-terminal.

use anyhow::Context;
use std::path::PathBuf;
use vgyro::config::Config;
use vgyro::daemon::source::replay::Pacing;
use vgyro::sim::board::Unplug;

use super::cli::{pacing, UsageError};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long)]
    pub config: PathBuf,
    #[arg(long)]
    pub duration_s: f64,
    /// Seed (default: `simulator.seed` from the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Dump file, or `-` for stdout. Omit with --pty.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Ground truth CSV.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Write to a new pseudo-terminal and print its path.
    #[arg(long)]
    pub pty: bool,
    /// With --pty: maintain a stable symlink to the pty here.
    #[arg(long)]
    pub pty_link: Option<PathBuf>,
    /// Pace in real time (default for --pty).
    #[arg(long)]
    pub realtime: bool,
    /// Pace at this multiple of real time.
    #[arg(long)]
    pub speed: Option<f64>,
    /// With --pty: pull the cable at this board time, s.
    #[arg(long)]
    pub unplug_at_s: Option<f64>,
    #[arg(long, default_value_t = 1.0)]
    pub unplug_for_s: f64,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let Args {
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
    } = a;
    let cfg = Config::load(&config)?;
    let model = cfg
        .simulator
        .clone()
        .ok_or_else(|| UsageError(format!("{}: no [simulator] section", config.display())))?;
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
        // Runs for --duration-s; the process ends on SIGINT/SIGTERM (no handler).
        let stop = vgyro::daemon::shutdown::Shutdown::new();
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
            stop.flag(),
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
        vgyro::sim::board::write_stream(&model, seed, duration_s, speed, &mut lock, truth_w)?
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
