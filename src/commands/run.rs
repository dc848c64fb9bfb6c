//! `vgyro run`: the daemon on the configured ports, or on the built-in simulated board.

use std::path::PathBuf;
use vgyro::config::Config;
use vgyro::daemon::pipeline::{self, RunOptions};
use vgyro::sim::board::Unplug;

use super::cli::{duration, OutputArgs};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, default_value = "config/vgyro.toml")]
    pub config: PathBuf,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Write one row per sample to this CSV.
    #[arg(long)]
    pub output_csv: Option<PathBuf>,
    /// Tee the raw bytes into this capture file.
    #[arg(long)]
    pub capture: Option<PathBuf>,
    /// Overwrite an existing capture file.
    #[arg(long)]
    pub force: bool,
    /// Print the run summary as JSON on stdout at the end.
    #[arg(long)]
    pub json: bool,
    /// Built-in simulator: seed override.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Built-in simulator: pull the cable at this board time, s (tests and demos).
    #[arg(long)]
    pub sim_unplug_at_s: Option<f64>,
    /// Built-in simulator: keep it unplugged this long, s.
    #[arg(long, default_value_t = 1.0)]
    pub sim_unplug_for_s: f64,
    #[command(flatten)]
    pub outputs: OutputArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let Args {
        config,
        duration_s,
        output_csv,
        capture,
        force,
        json,
        seed,
        sim_unplug_at_s,
        sim_unplug_for_s,
        outputs,
    } = a;
    let cfg = Config::load(&config)?;
    cfg.check_runnable()?;
    let opts = RunOptions {
        duration: duration(duration_s)?,
        outputs: outputs.options(output_csv, true)?,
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
