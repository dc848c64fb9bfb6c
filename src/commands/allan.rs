//! `vgyro allan`: offline Allan-deviation analysis of a board dump or of column files,
//! with the IEEE 952 noise-model fit, a plot and a noise report for `[fusion]`.
//!
//! Inputs ([`input`]): a dump decoded with the board config (every gyro and axis, sensor
//! frame, rad/s), or `--input` files (text columns, gzip by `.gz`, or raw f64le). The
//! numbers ([`analysis`]) come from [`vgyro::estimation::allan`]; outputs are a table or `--json`
//! ([`output`]), `--plot` (`plot`, feature `plots`) and `--report` ([`report`]).

mod analysis;
mod input;
mod output;
#[cfg(feature = "plots")]
mod plot;
mod report;
mod streamed;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context as _;

use analysis::DataType;
use input::{Channels, ColumnSpec};
use vgyro::estimation::allan::{AllanConfig, Statistic, TauGrid};

/// `--deviation`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Deviation {
    /// Overlapping Allan deviation.
    Oadev,
    /// Non-overlapping Allan deviation.
    Adev,
    /// Modified Allan deviation.
    Mdev,
    /// Hadamard deviation.
    Hdev,
    /// Overlapping Hadamard deviation.
    Ohdev,
}

/// `--input-format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum InputFormat {
    /// CSV or whitespace-separated text columns.
    Text,
    /// Raw little-endian f64, `--f64-columns` values per row.
    F64le,
}

const AFTER_HELP: &str = "\
Units: deviations are in the input's unit after --scale; give rate in rad/s (deg/s input:
--scale 0.017453292519943295) so the datasheet units (deg/sqrt(h), deg/h, deg/h/sqrt(h))
are right. Three, six, ... columns per file are read as gyros of three axes (x, y, z);
any other count makes every column a gyro of its own. Several --input files are gyros of
one array (correlations for --report use their common length).

Examples:
  vgyro allan dump.bin --config config/demo.toml --plot allan.png --report noise.toml
  # ANSFL Xsens DOT array (gzipped CSV `Time,phi,theta,psi,f_x,f_y,f_z,w_x,w_y,w_z,`,
  # w_* in deg/s at 120 Hz; skip the header and the all-zero first row):
  vgyro allan --input x_stat_1.csv.gz --column 8,9,10 --rate 120 --skip-rows 2 \\
      --scale 0.017453292519943295
  # all ten units' z axis on one plot:
  vgyro allan --input x_stat_{1..10}.csv.gz --column 10 --rate 120 --skip-rows 2 \\
      --scale 0.017453292519943295 --plot docs/ansfl_allan.png";

/// Arguments of `vgyro allan`.
#[derive(clap::Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Board dump (raw byte stream) to analyse; needs --config.
    pub dump: Option<PathBuf>,
    /// Config file for decoding a dump (board section: gyro count, fallback scale).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Column file(s) instead of a dump (repeat or list several).
    #[arg(long, num_args = 1..)]
    pub input: Vec<PathBuf>,
    /// Columns to read, counted from 1 (e.g. 8,9,10).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub column: Vec<usize>,
    /// Sample rate of --input files, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Leading lines to skip (headers); lines starting with '#' are always skipped.
    #[arg(long, default_value_t = 0)]
    pub skip_rows: usize,
    /// Multiply every value by this (unit conversion).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Gunzip the input (automatic for a .gz extension).
    #[arg(long)]
    pub gz: bool,
    /// A bad value is an error (default: the row is skipped with a warning).
    #[arg(long)]
    pub strict: bool,
    /// Format of --input files.
    #[arg(long, value_enum, default_value_t = InputFormat::Text)]
    pub input_format: InputFormat,
    /// Values per row of an f64le file.
    #[arg(long, default_value_t = 1)]
    pub f64_columns: usize,
    /// Whether samples are rates or integrated angles.
    #[arg(long, value_enum, default_value_t = DataType::Rate)]
    pub data_type: DataType,
    /// Statistic.
    #[arg(long, value_enum, default_value_t = Deviation::Oadev)]
    pub deviation: Deviation,
    /// Tau grid: octave, decade, all, or a comma-separated list of seconds.
    #[arg(long, default_value = "octave")]
    pub taus: String,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the log-log plot (.png or .svg).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// One plot panel per axis instead of every channel on one chart.
    #[arg(long)]
    pub plot_per_axis: bool,
    /// Write the fitted noise model as a TOML `[fusion]` table (config `noise_report`).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Threads for the deviation engine (0: every core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print the time spent loading, computing, fitting and writing to stderr.
    #[arg(long)]
    pub timing: bool,
    /// Stream the input: read it once in blocks, in memory bounded by the largest tau
    /// instead of the length (OADEV and OHDEV only). Automatic above 1 GiB of input.
    /// State per channel: about 24 s m bytes (rate input; 12 s m for angle input; s = 2
    /// for OADEV, 3 for OHDEV, m = max tau / sample period) plus 2 MiB per tau (noise
    /// identification), plus 32 m bytes per channel with --report and several gyros.
    #[arg(long, conflicts_with = "no_stream")]
    pub stream: bool,
    /// Read the whole input into memory even above 1 GiB.
    #[arg(long)]
    pub no_stream: bool,
    /// Largest tau of every curve and of the fit, s. Default: every tau the data have
    /// (in memory); streamed, every tau up to 2^21 sample periods that the run's length
    /// lets the channels' state keep under 160 MiB (a warning says when taus are dropped;
    /// one rate channel keeps all of them: 144 MiB).
    #[arg(long)]
    pub max_tau: Option<f64>,
}

fn grid(taus: &str) -> anyhow::Result<TauGrid> {
    Ok(match taus {
        "octave" => TauGrid::Octave,
        "decade" => TauGrid::Decade,
        "all" => TauGrid::All,
        list => TauGrid::Explicit(
            list.split(',')
                .map(|t| {
                    t.trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite() && *v > 0.0)
                        .with_context(|| {
                            format!("--taus: {t:?} is not a positive number of seconds")
                        })
                })
                .collect::<anyhow::Result<Vec<f64>>>()?,
        ),
    })
}

/// `--threads`: 0 is every core.
fn resolve_threads(threads: usize) -> usize {
    match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
}

fn column_spec(args: &Args) -> anyhow::Result<ColumnSpec> {
    let rate_hz = args.rate.context("--input needs --rate HZ")?;
    Ok(ColumnSpec {
        columns: args.column.clone(),
        rate_hz,
        skip_rows: args.skip_rows,
        scale: args.scale,
        gz: args.gz,
        strict: args.strict,
        f64le: args.input_format == InputFormat::F64le,
        f64_columns: args.f64_columns,
        threads: resolve_threads(args.threads),
    })
}

/// Whether to stream: `--stream`, or more than [`streamed::AUTO_BYTES`] of input files
/// without `--no-stream`.
fn streaming(args: &Args) -> bool {
    if args.stream || args.no_stream {
        return args.stream;
    }
    let files = args.dump.iter().chain(&args.input);
    let bytes: u64 = files
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .sum();
    if bytes > streamed::AUTO_BYTES {
        tracing::info!(
            "{} MiB of input: streaming (--no-stream reads it all into memory)",
            bytes >> 20
        );
        return true;
    }
    false
}

/// Streams every input (a dump, or each --input file in turn) through the engines:
/// the channels' layout (no data), their results, the correlations and the sources.
fn load_streamed(
    args: &Args,
    settings: &streamed::Settings,
) -> anyhow::Result<(
    Channels,
    Vec<analysis::ChannelResult>,
    Option<analysis::Correlations>,
    String,
)> {
    let mut inputs: Vec<(PathBuf, bool)> = Vec::new();
    match (&args.dump, args.input.is_empty()) {
        (Some(_), false) => anyhow::bail!("give a dump or --input, not both"),
        (None, true) => {
            anyhow::bail!("nothing to analyse: give a dump (with --config) or --input FILE")
        }
        (Some(dump), true) => inputs.push((dump.clone(), true)),
        (None, false) => inputs.extend(args.input.iter().map(|p| (p.clone(), false))),
    }
    let mut settings = settings.clone();
    if settings.correlations && inputs.len() > 1 {
        tracing::warn!(
            "streamed, correlations are computed between the gyros of one input only; \
             several --input files get none (--no-stream computes them)"
        );
        settings.correlations = false;
    }
    let spec = if args.input.is_empty() {
        None
    } else {
        Some(column_spec(args)?)
    };
    let mut all: Option<Channels> = None;
    let mut results = Vec::new();
    let mut corr = None;
    for (path, is_dump) in &inputs {
        let (read, fed) = read_ahead(args, path, *is_dump, spec.as_ref(), &all, &settings)?;
        // An engine error first: it is what stopped the reader.
        let e = fed.map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let ch = read?;
        let e = e.context("no rows were read")?;
        let (r, c) = e
            .finish(&ch, &settings)
            .with_context(|| path.display().to_string())?;
        results.extend(r);
        corr = corr.or(c);
        append(&mut all, ch);
    }
    let names: Vec<String> = inputs.iter().map(|p| p.0.display().to_string()).collect();
    let ch = all.context("no input")?;
    Ok((ch, results, corr, names.join(", ")))
}

/// What [`read_ahead`] returns: the reader's result (the channel layout) and the engines'.
type ReadAhead = (
    Result<Channels, input::InputError>,
    Result<Option<streamed::Engines>, String>,
);

/// Streams one input file (`is_dump`: a board dump) into new engines: it is read and
/// decoded on a thread of its own a block ahead of the engines (at most two blocks in
/// flight, their buffers handed back to the reader), so reading and computing overlap.
/// An engine error stops the reader.
fn read_ahead(
    args: &Args,
    path: &std::path::Path,
    is_dump: bool,
    spec: Option<&ColumnSpec>,
    all: &Option<Channels>,
    settings: &streamed::Settings,
) -> anyhow::Result<ReadAhead> {
    let cfg = match is_dump {
        true => Some(
            args.config
                .as_ref()
                .context("a dump needs --config (the board's gyro count and scale)")?,
        ),
        false => None,
    };
    let spec = match is_dump {
        true => None,
        false => Some(spec.context("--input needs --rate HZ")?),
    };
    let base = all
        .as_ref()
        .map_or(0, |c| c.gyro.iter().max().map_or(0, |g| g + 1));
    let (tx, rx) = std::sync::mpsc::sync_channel::<Channels>(1);
    let (back_tx, back_rx) = std::sync::mpsc::channel::<Vec<Vec<f64>>>();
    Ok(std::thread::scope(|scope| {
        let reader = scope.spawn(move || {
            let mut flush = |ch: &mut Channels| -> Result<(), String> {
                let mut spare = back_rx.try_recv().unwrap_or_default();
                spare.iter_mut().for_each(Vec::clear);
                spare.resize_with(ch.data.len(), Vec::new);
                std::mem::swap(&mut spare, &mut ch.data);
                let block = Channels {
                    names: ch.names.clone(),
                    gyro: ch.gyro.clone(),
                    axis: ch.axis.clone(),
                    data: spare,
                    tau0: ch.tau0,
                };
                tx.send(block)
                    .map_err(|_| "stopped: the engines failed".to_string())
            };
            let sink = Some(&mut flush as input::Flush<'_>);
            match (cfg, spec) {
                (Some(cfg), _) => input::read_dump_to(path, cfg, sink),
                (None, Some(spec)) => input::read_columns_to(path, spec, base, sink),
                (None, None) => Err(input::InputError::Other {
                    path: path.to_path_buf(),
                    message: "no dump config and no column spec".into(),
                }),
            }
        });
        let fed = (move || {
            let mut engines: Option<streamed::Engines> = None;
            for block in rx {
                if engines.is_none() {
                    engines = Some(streamed::Engines::new(&block, settings)?);
                }
                if let Some(e) = engines.as_mut() {
                    e.push(&block)?;
                }
                let _ = back_tx.send(block.data);
            }
            Ok(engines)
        })();
        let read = reader
            .join()
            .unwrap_or_else(|p| std::panic::resume_unwind(p));
        (read, fed)
    }))
}

/// The channels of one more input file after those of the files before.
fn append(all: &mut Option<Channels>, c: Channels) {
    match all {
        None => *all = Some(c),
        Some(a) => {
            a.names.extend(c.names);
            a.gyro.extend(c.gyro);
            a.axis.extend(c.axis);
            a.data.extend(c.data);
        }
    }
}

/// This process's peak resident memory so far (`VmHWM`, Linux), KiB.
fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn load(args: &Args) -> anyhow::Result<(Channels, String)> {
    match (&args.dump, args.input.is_empty()) {
        (Some(_), false) => anyhow::bail!("give a dump or --input, not both"),
        (None, true) => {
            anyhow::bail!("nothing to analyse: give a dump (with --config) or --input FILE")
        }
        (Some(dump), true) => {
            let cfg = args
                .config
                .as_ref()
                .context("a dump needs --config (the board's gyro count and scale)")?;
            Ok((input::read_dump(dump, cfg)?, dump.display().to_string()))
        }
        (None, false) => {
            let spec = column_spec(args)?;
            let mut all: Option<Channels> = None;
            for path in &args.input {
                let base = all
                    .as_ref()
                    .map_or(0, |c| c.gyro.iter().max().map_or(0, |g| g + 1));
                append(&mut all, input::read_columns(path, &spec, base)?);
            }
            let names: Vec<String> = args.input.iter().map(|p| p.display().to_string()).collect();
            let ch = all.context("no input files")?;
            Ok((ch, names.join(", ")))
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    super::cli::check_plots_built("--plot", args.plot.as_deref())?;
    let statistic = match args.deviation {
        Deviation::Oadev => Statistic::Oadev,
        Deviation::Adev => Statistic::Adev,
        Deviation::Mdev => Statistic::Mdev,
        Deviation::Hdev => Statistic::Hdev,
        Deviation::Ohdev => Statistic::Ohdev,
    };
    let stat_name = format!("{:?}", args.deviation).to_lowercase();
    let cfg = AllanConfig {
        statistic,
        grid: grid(&args.taus)?,
        ..AllanConfig::oadev_octave()
    };
    let cfg = AllanConfig {
        max_m: match args.max_tau {
            Some(t) if !(t.is_finite() && t > 0.0) => {
                anyhow::bail!("--max-tau {t} must be a positive number of seconds")
            }
            _ => None,
        },
        ..cfg
    };
    let threads = resolve_threads(args.threads);
    let t_start = Instant::now();
    let stream = streaming(&args);
    let (ch, sources, results, stream_corr, load_time) = if stream {
        let settings = streamed::Settings {
            cfg: cfg.clone(),
            data_type: args.data_type,
            threads,
            max_tau: args.max_tau,
            correlations: args.report.is_some(),
        };
        let (ch, results, corr, sources) = load_streamed(&args, &settings)?;
        for r in &results {
            if let Some(e) = &r.fit_error {
                tracing::warn!("{}: noise fit failed: {e}", r.name);
            }
        }
        let engine: Duration = results.iter().map(|r| r.compute_time).sum();
        let load_time = t_start.elapsed().saturating_sub(engine);
        (ch, sources, results, Some(corr), load_time)
    } else {
        let (ch, sources) = load(&args)?;
        let load_time = t_start.elapsed();
        let cfg = AllanConfig {
            max_m: args
                .max_tau
                .map(|t| ((t / ch.tau0 * (1.0 + 1e-12)).floor() as usize).max(1)),
            ..cfg.clone()
        };
        let mut results = Vec::with_capacity(ch.data.len());
        for (name, y) in ch.names.iter().zip(&ch.data) {
            let r = analysis::analyse_channel(
                name,
                analysis::ChannelInput::Samples(y),
                ch.tau0,
                args.data_type,
                &cfg,
                threads,
            )
            .with_context(|| format!("{sources}: channel {name}"))?;
            if let Some(e) = &r.fit_error {
                tracing::warn!("{name}: noise fit failed: {e}");
            }
            results.push(r);
        }
        (ch, sources, results, None, load_time)
    };
    let t_out = Instant::now();
    if args.json {
        let doc = output::document(&results, ch.tau0, &stat_name);
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print!("{}", output::table(&results, ch.tau0, &stat_name));
    }
    if args.timing {
        let compute: Duration = results.iter().map(|r| r.compute_time).sum();
        let fit: Duration = results.iter().map(|r| r.fit_time).sum();
        let samples: usize = results.iter().map(|r| r.samples).sum();
        eprintln!(
            "timing: load {:.3} s, compute {:.3} s, fit {:.3} s, output {:.3} s \
             ({samples} samples, {} channel(s), {threads} thread(s){}{})",
            load_time.as_secs_f64(),
            compute.as_secs_f64(),
            fit.as_secs_f64(),
            t_out.elapsed().as_secs_f64(),
            results.len(),
            if stream { ", streamed" } else { "" },
            peak_rss_kib().map_or(String::new(), |k| format!(
                ", peak RSS {:.1} MiB",
                k as f64 / 1024.0
            ))
        );
    }
    #[cfg(feature = "plots")]
    if let Some(path) = &args.plot {
        let with_fit = matches!(args.deviation, Deviation::Oadev | Deviation::Adev);
        plot::write_plot(
            path,
            &ch,
            &results,
            &stat_name,
            with_fit,
            args.plot_per_axis,
        )?;
        tracing::info!("plot written to {}", path.display());
    }
    if let Some(path) = &args.report {
        let corr = match stream_corr {
            Some(c) => c,
            None => analysis::correlations(&ch, args.data_type).context("correlations")?,
        };
        let text = report::report_toml(&sources, &ch, &results, corr.as_ref())
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        std::fs::write(path, text)
            .with_context(|| format!("cannot write report {}", path.display()))?;
        tracing::info!("noise report written to {}", path.display());
    }
    Ok(())
}
