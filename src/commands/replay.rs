//! `vgyro replay`: a dump through the whole pipeline, as fast as possible or paced.

use std::path::PathBuf;
use vgyro::config::Config;
use vgyro::daemon::pipeline;

use super::cli::{pacing, parse_chunk, OutputArgs};

#[derive(clap::Args, Debug)]
pub struct Args {
    pub dump: PathBuf,
    #[arg(long)]
    pub config: PathBuf,
    #[arg(long)]
    pub output_csv: Option<PathBuf>,
    /// Pace in real time.
    #[arg(long)]
    pub realtime: bool,
    /// Pace at this multiple of real time (default: as fast as possible).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Read size in bytes, or `random:SEED:MAX` for seeded random read sizes.
    #[arg(long, default_value = "65536")]
    pub chunk: String,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub outputs: OutputArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let Args {
        dump,
        config,
        output_csv,
        realtime,
        speed,
        chunk,
        json,
        outputs,
    } = a;
    let cfg = Config::load(&config)?;
    let chunking = parse_chunk(&chunk)?;
    let t0 = std::time::Instant::now();
    let s = pipeline::replay(
        &cfg,
        &dump,
        pacing(realtime, speed)?,
        chunking,
        &outputs.options(output_csv, false)?,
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
    if let Some(e) = &s.output.mcap_error {
        anyhow::bail!(
            "the MCAP recording is incomplete ({} rows lost): {e}",
            s.output.mcap_rows_lost
        );
    }
    Ok(())
}
