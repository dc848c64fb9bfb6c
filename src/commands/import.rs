//! `vgyro import`: the command line of [`vgyro::import`]: parses the options into a
//! [`Request`], shows a progress bar on long inputs, prints the warnings about bad rows
//! (file and line) and the summary (text, or `--json`: the same structure as the
//! `.meta.toml`).

use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use vgyro::estimation::units::DEG;
use vgyro::import::align::{GridOptions, Span};
use vgyro::import::csv::{ColRef, CsvSpec, Delimiter, TimeSource, UnitColumns};
use vgyro::import::{self, ImportError, Input, Pick, Request, UnitNames};

const AFTER_HELP: &str = "\
Units are counted from 1 in the order of the files (or topics). One file with several
triads per row: repeat --gyro-cols (and --accel-cols, --mag-cols) once per unit.
Columns are header names or 1-based indices.

Examples:
  # four Xsens DOT logs on one clock, accelerometers averaged:
  vgyro import --out flight.bin --time-col time --time-unit s \\
      --gyro-cols Gyr_X,Gyr_Y,Gyr_Z --gyro-unit deg/s \\
      --accel-cols Acc_X,Acc_Y,Acc_Z --accel-unit m/s2 IMU_1.csv.gz IMU_2.csv.gz ...
  # one CSV, two triads per row, no time column:
  vgyro import --out two.bin --rate 200 --gyro-cols 1,2,3 --gyro-cols 4,5,6 \\
      --gyro-unit rad/s log.csv
  # a ROS 2 bag:
  vgyro import --out bag.bin --mcap run.mcap --topic /imu0 --topic /imu1
Then: vgyro replay flight.bin --config F --output-csv out.csv, vgyro allan flight.bin
--config F (F: a config with [board] n_gyros = N).";

/// Arguments of `vgyro import`.
#[derive(clap::Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// The dump to write; its metadata goes to NAME.meta.toml beside it.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite the dump and its metadata.
    #[arg(long)]
    pub force: bool,
    /// Grid rate, Hz (default: the units' median measured rate); required without a
    /// time column, where row k is at k / rate.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Time column (name or 1-based index).
    #[arg(long, value_name = "NAME|K")]
    pub time_col: Option<String>,
    /// s, ms, us or ns.
    #[arg(long, default_value = "s")]
    pub time_unit: String,
    /// Gyro columns X,Y,Z; repeat for several units in one file.
    #[arg(long = "gyro-cols", value_name = "X,Y,Z")]
    pub gyro_cols: Vec<String>,
    /// deg/s or rad/s.
    #[arg(long)]
    pub gyro_unit: Option<String>,
    /// Accelerometer columns X,Y,Z (once for every unit, or once per unit).
    #[arg(long = "accel-cols", value_name = "X,Y,Z")]
    pub accel_cols: Vec<String>,
    /// m/s2 or g.
    #[arg(long, default_value = "m/s2")]
    pub accel_unit: String,
    /// Take the accelerometer from unit K (1-based) instead of averaging the units'.
    #[arg(long, value_name = "K")]
    pub accel_from: Option<usize>,
    /// Magnetometer columns X,Y,Z (once for every unit, or once per unit).
    #[arg(long = "mag-cols", value_name = "X,Y,Z")]
    pub mag_cols: Vec<String>,
    /// Factor from the file's magnetometer numbers to microtesla.
    #[arg(long, default_value_t = 1.0)]
    pub mag_scale: f64,
    /// Take the magnetometer from unit K (1-based) instead of averaging.
    #[arg(long, value_name = "K")]
    pub mag_from: Option<usize>,
    /// Per-unit clock offsets, s, added to each unit's times (comma-separated, in unit
    /// order; missing ones are 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub offset_s: Vec<f64>,
    /// overlap (where every unit has data) or union (where any has; the others flagged).
    #[arg(long, default_value = "overlap")]
    pub span: String,
    /// Start the grid this long after the start of the span, s.
    #[arg(long, default_value_t = 0.0)]
    pub start_s: f64,
    /// Length of the grid, s (default: to the end of the span).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// auto, comma, tab, semicolon or whitespace.
    #[arg(long, default_value = "auto")]
    pub delimiter: String,
    /// Data rows to skip after the header (e.g. a placeholder row).
    #[arg(long, default_value_t = 0)]
    pub skip_rows: u64,
    /// Fixed gyro resolution per count, in --gyro-unit (default: from the data, so
    /// nothing saturates); values beyond 32767 counts are flagged saturated.
    #[arg(long)]
    pub gyro_lsb: Option<f64>,
    /// Fixed accelerometer resolution per count, in --accel-unit.
    #[arg(long)]
    pub accel_lsb: Option<f64>,
    /// A bad row (NaN, Infinity, text, short) is an error instead of a warning.
    #[arg(long)]
    pub strict: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// A ROS 2 bag in MCAP storage (sensor_msgs/msg/Imu, CDR) instead of CSV files.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// With --mcap: a topic per unit, in order.
    #[arg(long = "topic")]
    pub topics: Vec<String>,
    /// CSV files, one per unit (gzip by `.gz`).
    pub files: Vec<PathBuf>,
}

fn usage(option: &str, what: impl Into<String>) -> anyhow::Error {
    ImportError::usage(option, what).into()
}

fn triad(option: &str, s: &str) -> anyhow::Result<[ColRef; 3]> {
    let v: Vec<ColRef> = s.split(',').map(ColRef::parse).collect();
    match <[ColRef; 3]>::try_from(v) {
        Ok(t)
            if t.iter()
                .all(|c| !matches!(c, ColRef::Name(n) if n.is_empty())) =>
        {
            Ok(t)
        }
        _ => Err(usage(
            option,
            format!("{s:?}: expected three columns X,Y,Z"),
        )),
    }
}

/// Per-unit column groups: given once (every unit) or once per unit.
fn per_unit(option: &str, v: &[String], n: usize) -> anyhow::Result<Vec<Option<[ColRef; 3]>>> {
    match v.len() {
        0 => Ok(vec![None; n]),
        1 => Ok(vec![Some(triad(option, &v[0])?); n]),
        k if k == n => v.iter().map(|s| triad(option, s).map(Some)).collect(),
        k => Err(usage(
            option,
            format!("given {k} times for {n} units (give it once or once per unit)"),
        )),
    }
}

fn pick(option: &str, k: Option<usize>) -> anyhow::Result<Pick> {
    match k {
        None => Ok(Pick::Average),
        Some(0) => Err(usage(option, "units are counted from 1")),
        Some(k) => Ok(Pick::Unit(k - 1)),
    }
}

/// The command line for the metadata: the arguments as given, the output by its name,
/// without `--force` (which says nothing about the data).
fn command_line() -> String {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut out = vec!["vgyro".to_string()];
    let mut it = args.into_iter();
    let name = |p: &str| {
        std::path::Path::new(p)
            .file_name()
            .map_or(p.to_string(), |f| f.to_string_lossy().into_owned())
    };
    while let Some(a) = it.next() {
        if a == "--out" {
            out.push(a);
            if let Some(v) = it.next() {
                out.push(name(&v));
            }
        } else if a == "--force" {
            continue;
        } else if let Some(v) = a.strip_prefix("--out=") {
            out.push(format!("--out={}", name(v)));
        } else {
            out.push(a);
        }
    }
    out.iter()
        .map(|a| {
            if a.is_empty()
                || a.chars()
                    .any(|c| !(c.is_ascii_alphanumeric() || "-_./,=:+%@".contains(c)))
            {
                format!("'{}'", a.replace('\'', "'\\''"))
            } else {
                a.clone()
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn request(a: &Args) -> anyhow::Result<Request> {
    let span = match a.span.as_str() {
        "overlap" => Span::Overlap,
        "union" => Span::Union,
        o => return Err(usage("--span", format!("{o}: expected overlap or union"))),
    };
    if !(a.start_s.is_finite() && a.start_s >= 0.0) {
        return Err(usage("--start-s", "must be >= 0"));
    }
    if a.duration_s.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
        return Err(usage("--duration-s", "must be > 0"));
    }
    if a.offset_s.iter().any(|o| !o.is_finite()) {
        return Err(usage("--offset-s", "must be finite"));
    }
    let grid = GridOptions {
        rate_hz: a.rate,
        span,
        start_s: a.start_s,
        duration_s: a.duration_s,
        offsets_s: a.offset_s.clone(),
    };
    let (gyro_to, gyro_name) = match a.gyro_unit.as_deref() {
        Some("deg/s") => (DEG, "deg/s"),
        Some("rad/s") => (1.0, "rad/s"),
        None if a.mcap.is_some() => (1.0, "rad/s"),
        None => return Err(usage("--gyro-unit", "give deg/s or rad/s")),
        Some(o) => {
            return Err(usage(
                "--gyro-unit",
                format!("{o}: expected deg/s or rad/s"),
            ))
        }
    };
    let accel_to = match a.accel_unit.as_str() {
        "m/s2" | "m/s^2" => 1.0,
        "g" => 9.80665,
        o => return Err(usage("--accel-unit", format!("{o}: expected m/s2 or g"))),
    };
    let lsb = |option: &str, v: Option<f64>, k: f64| -> anyhow::Result<Option<f64>> {
        match v {
            Some(x) if !(x.is_finite() && x > 0.0) => Err(usage(option, "must be > 0")),
            x => Ok(x.map(|x| x * k)),
        }
    };
    let input = if let Some(bag) = &a.mcap {
        if !a.files.is_empty() || !a.gyro_cols.is_empty() || a.time_col.is_some() {
            return Err(usage("--mcap", "takes --topic, not FILEs or columns"));
        }
        if a.topics.is_empty() {
            return Err(usage("--topic", "give one topic per unit"));
        }
        Input::Mcap {
            path: bag.clone(),
            topics: a.topics.clone(),
        }
    } else {
        if a.files.is_empty() {
            return Err(usage("FILE", "give one CSV per unit (or --mcap BAG)"));
        }
        if !a.topics.is_empty() {
            return Err(usage("--topic", "needs --mcap"));
        }
        if a.gyro_cols.is_empty() {
            return Err(usage("--gyro-cols", "give the gyro columns X,Y,Z"));
        }
        if a.files.len() > 1 && a.gyro_cols.len() > 1 {
            return Err(usage(
                "--gyro-cols",
                "repeat it only with one file (several triads per row)",
            ));
        }
        let n = a.gyro_cols.len().max(a.files.len());
        let gyro: Vec<[ColRef; 3]> = if a.gyro_cols.len() == 1 {
            vec![triad("--gyro-cols", &a.gyro_cols[0])?; n]
        } else {
            a.gyro_cols
                .iter()
                .map(|s| triad("--gyro-cols", s))
                .collect::<anyhow::Result<_>>()?
        };
        let accel = per_unit("--accel-cols", &a.accel_cols, n)?;
        let mag = per_unit("--mag-cols", &a.mag_cols, n)?;
        let groups: Vec<UnitColumns> = (0..n)
            .map(|i| UnitColumns {
                gyro: gyro[i].clone(),
                accel: accel[i].clone(),
                mag: mag[i].clone(),
            })
            .collect();
        // one file per unit: every file has the same groups (the unit's own)
        let groups = if a.files.len() > 1 {
            vec![groups[0].clone()]
        } else {
            groups
        };
        if a.files.len() > 1 && (a.accel_cols.len() > 1 || a.mag_cols.len() > 1) {
            return Err(usage(
                "--accel-cols",
                "with one file per unit, give the columns once (the same in every file)",
            ));
        }
        let to_s = match a.time_unit.as_str() {
            "s" => 1.0,
            "ms" => 1e-3,
            "us" => 1e-6,
            "ns" => 1e-9,
            o => {
                return Err(usage(
                    "--time-unit",
                    format!("{o}: expected s, ms, us or ns"),
                ))
            }
        };
        let time = match (&a.time_col, a.rate) {
            (Some(c), _) => TimeSource::Column {
                col: ColRef::parse(c),
                to_s,
            },
            (None, Some(r)) if r.is_finite() && r > 0.0 => TimeSource::Rate(r),
            (None, _) => return Err(usage("--time-col", "give a time column, or --rate HZ")),
        };
        let delimiter = match a.delimiter.as_str() {
            "auto" => Delimiter::Auto,
            "comma" | "," => Delimiter::Comma,
            "tab" => Delimiter::Tab,
            "semicolon" | ";" => Delimiter::Semicolon,
            "whitespace" | "space" => Delimiter::Whitespace,
            o => {
                return Err(usage(
                    "--delimiter",
                    format!("{o}: expected auto, comma, tab, semicolon or whitespace"),
                ))
            }
        };
        if !(a.mag_scale.is_finite() && a.mag_scale > 0.0) {
            return Err(usage("--mag-scale", "must be > 0"));
        }
        Input::Csv {
            files: a.files.clone(),
            spec: CsvSpec {
                delimiter,
                time,
                gyro_to_rad_s: gyro_to,
                accel_to_m_s2: accel_to,
                mag_to_ut: a.mag_scale,
                skip_rows: a.skip_rows,
                strict: a.strict,
            },
            groups,
            names: UnitNames {
                time: if a.time_col.is_some() {
                    a.time_unit.clone()
                } else {
                    "s".into()
                },
                gyro: gyro_name.into(),
                accel: a.accel_unit.clone(),
            },
        }
    };
    Ok(Request {
        input,
        grid,
        accel_from: pick("--accel-from", a.accel_from)?,
        mag_from: pick("--mag-from", a.mag_from)?,
        gyro_lsb_rad_s: lsb("--gyro-lsb", a.gyro_lsb, gyro_to)?,
        accel_lsb_m_s2: lsb("--accel-lsb", a.accel_lsb, accel_to)?,
        strict: a.strict,
        out: a.out.clone(),
        force: a.force,
        command: command_line(),
    })
}

/// Warnings shown per source before they are only counted.
const WARN_PER_SOURCE: usize = 20;

pub fn run(a: Args) -> anyhow::Result<()> {
    let req = request(&a)?;
    let mut bar: Option<ProgressBar> = None;
    let mut progress = |done: u64, total: u64| {
        let b = bar.get_or_insert_with(|| {
            // a bar only for inputs that take a while to read
            let b = if total >= 32 << 20 {
                ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
            } else {
                ProgressBar::hidden()
            };
            if let Ok(s) = ProgressStyle::with_template("{bar:40} {bytes}/{total_bytes} {eta}") {
                b.set_style(s);
            }
            b
        });
        b.set_position(done);
    };
    let result = import::import(&req, &mut progress);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let o = result?;
    let mut shown = std::collections::HashMap::<&str, usize>::new();
    for w in &o.warnings {
        let c = shown.entry(w.source.as_str()).or_default();
        *c += 1;
        if *c <= WARN_PER_SOURCE {
            tracing::warn!("{}: line {}: {}; row flagged", w.source, w.line, w.reason);
        }
    }
    for (s, c) in shown {
        if c > WARN_PER_SOURCE {
            tracing::warn!("{s}: {} more bad rows not shown", c - WARN_PER_SOURCE);
        }
    }
    let m = &o.meta;
    if a.json {
        println!("{}", serde_json::to_string_pretty(m)?);
        return Ok(());
    }
    println!(
        "{} units, {} samples at {} Hz ({:.3} s) into {} ({} bytes); metadata {}",
        m.units.len(),
        m.grid.samples,
        m.grid.rate_hz,
        m.grid.duration_s,
        a.out.display(),
        m.dump.written.bytes,
        o.meta_path.display()
    );
    println!(
        "unit    rows    used flagged outside between skipped  start_s   rate_hz gaps flagged_samples  lsb_deg_s  quant_deg_s  noise_deg_s(x,y,z)"
    );
    for u in &m.units {
        let al = &u.alignment;
        let n = u.gyro_scale.measured_noise_std.map(|v| v / DEG);
        println!(
            "{:>4} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8.4} {:>9.4} {:>4} {:>15} {:>10.3e} {:>12.3e}  {:.3e},{:.3e},{:.3e}  {}",
            u.unit,
            u.rows.rows,
            al.samples_used,
            u.rows.bad + u.rows.non_monotonic,
            al.outside_overlap,
            al.between_grid_points,
            u.rows.skipped,
            al.first_s,
            al.measured_rate_hz,
            al.gaps,
            u.flagged_samples,
            u.gyro_scale.scale / DEG,
            u.gyro_scale.quantisation_std / DEG,
            n[0],
            n[1],
            n[2],
            u.label
        );
    }
    println!(
        "rows: {} = {} used + {} flagged + {} outside the overlap + {} between grid points + {} skipped",
        m.rows.rows, m.rows.used, m.rows.flagged, m.rows.outside_overlap, m.rows.between_grid_points, m.rows.skipped
    );
    for (name, s) in [("accelerometer", &m.accel), ("magnetometer", &m.mag)] {
        match &s.scale {
            None => println!("{name}: absent (descriptor scale 0)"),
            Some(c) => println!(
                "{name}: {}, {} usable / {} not, lsb {:.3e}, {} saturated",
                s.from, s.usable_samples, s.unusable_samples, c.scale, c.saturated
            ),
        }
    }
    Ok(())
}
