//! Inputs of `vgyro allan`: column files (CSV or whitespace separated, optionally
//! gzipped), raw little-endian f64 files, and board dumps decoded with the protocol crate
//! and converted to SI by [`vgyro::daemon::front_end::Processor`].
//!
//! Every reader returns [`Channels`]: equal-length rate (or angle) series, one per
//! channel, with the sample period. A row with a bad value (unparsable, missing, NaN or
//! infinite) is skipped whole, so the channels stay aligned, and reported with its file
//! and line; with `strict` it is an error instead.

use std::cell::Cell;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use vgyro::daemon::frame::RxFrame;
use vgyro::daemon::front_end::Processor;
use vgyro_protocol::Decoder;

mod parallel;

/// Input errors, each naming the file and the line or byte offset.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Line {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{path}: byte offset {offset}: {message}")]
    Offset {
        path: PathBuf,
        offset: u64,
        message: String,
    },
    #[error("{path}: {message}")]
    Other { path: PathBuf, message: String },
}

/// Channels read from one input.
#[derive(Debug, Clone)]
pub struct Channels {
    /// Channel names, e.g. `g0.x` or `x_stat_1.csv:c8`.
    pub names: Vec<String>,
    /// Gyro index of each channel (channels of one gyro share it), for the report.
    pub gyro: Vec<usize>,
    /// Axis label of each channel (`x`, `y`, `z`, or the column), for per-axis panels.
    pub axis: Vec<String>,
    /// The samples, one vector per channel, all of one length.
    pub data: Vec<Vec<f64>>,
    /// Sample period, s.
    pub tau0: f64,
}

/// How to read a column file.
#[derive(Debug, Clone)]
pub struct ColumnSpec {
    /// 1-based column numbers.
    pub columns: Vec<usize>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Leading lines to skip (headers).
    pub skip_rows: usize,
    /// Multiplier applied to every value (unit conversion).
    pub scale: f64,
    /// Force gzip decoding (otherwise by the `.gz` extension).
    pub gz: bool,
    /// Bad values are errors instead of skipped rows.
    pub strict: bool,
    /// Raw little-endian f64, `f64_columns` values per row, instead of text.
    pub f64le: bool,
    /// Values per row in an f64le file.
    pub f64_columns: usize,
    /// Threads for reading a plain one-column f64le file (1: the sequential reader).
    pub threads: usize,
}

/// Rows with bad values are warned about individually up to this many per file.
const MAX_ROW_WARNINGS: u64 = 20;

/// Where the rows of a file go when it is streamed: called with the rows read so far
/// (in `Channels::data`, with the channel layout) every few hundred thousand rows and once
/// at the end; it may take the rows (or swap in other buffers): what is left is cleared
/// after each call.
pub type Flush<'a> = &'a mut dyn FnMut(&mut Channels) -> Result<(), String>;

/// The rows of one file: kept (in memory), or handed on in blocks to a [`Flush`].
struct Rows<'f> {
    ch: Channels,
    flush: Option<Flush<'f>>,
    /// Rows per block handed on: 2^20 for one channel (four of the engine's 2^18-term
    /// blocks, which its threads share), else 2^19 values in all, 2^12..=2^18 rows (the
    /// channels are spread over the threads).
    every: usize,
    /// Rows handed on so far.
    handed: usize,
}

impl<'f> Rows<'f> {
    fn new(ch: Channels, flush: Option<Flush<'f>>) -> Rows<'f> {
        let every = match ch.data.len() {
            0 | 1 => 1 << 20,
            n => ((1usize << 19) / n).clamp(1 << 12, 1 << 18),
        };
        Rows {
            ch,
            flush,
            every,
            handed: 0,
        }
    }

    fn streaming(&self) -> bool {
        self.flush.is_some()
    }

    /// Hands the rows on once a block is full (streaming only).
    #[inline]
    fn check(&mut self, path: &Path) -> Result<(), InputError> {
        if self.flush.is_some() && self.ch.data.first().is_some_and(|c| c.len() >= self.every) {
            self.hand_on(path)?;
        }
        Ok(())
    }

    fn hand_on(&mut self, path: &Path) -> Result<(), InputError> {
        let n = self.ch.data.first().map_or(0, Vec::len);
        let Some(flush) = self.flush.as_mut() else {
            return Ok(());
        };
        if n == 0 {
            return Ok(());
        }
        flush(&mut self.ch).map_err(|message| InputError::Other {
            path: path.to_path_buf(),
            message,
        })?;
        self.handed += n;
        self.ch.data.iter_mut().for_each(Vec::clear);
        Ok(())
    }

    /// The channels (without data when streamed) and the number of rows read.
    fn finish(mut self, path: &Path) -> Result<(Channels, usize), InputError> {
        self.hand_on(path)?;
        let kept = self.ch.data.first().map_or(0, Vec::len);
        Ok((self.ch, self.handed + kept))
    }
}

/// A progress bar over `len` bytes that appears only after one second and only when
/// stderr is a terminal.
pub struct Progress {
    bar: ProgressBar,
    start: Instant,
    shown: bool,
    /// Bytes read from the file so far (before any decompression).
    bytes: Rc<Cell<u64>>,
}

impl Progress {
    pub fn new(len: u64, what: &str) -> Progress {
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
        if let Ok(style) =
            ProgressStyle::with_template("{msg} [{bar:40}] {bytes}/{total_bytes} ({eta} left)")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(what.to_string());
        Progress {
            bar,
            start: Instant::now(),
            shown: false,
            bytes: Rc::new(Cell::new(0)),
        }
    }

    /// Moves the bar to the byte count of the file reader.
    pub fn tick(&mut self) {
        let pos = self.bytes.get();
        self.set(pos);
    }

    pub fn set(&mut self, pos: u64) {
        if !self.shown && self.start.elapsed() > Duration::from_secs(1) {
            use std::io::IsTerminal;
            if std::io::stderr().is_terminal() {
                self.bar.set_draw_target(ProgressDrawTarget::stderr());
            }
            self.shown = true;
        }
        self.bar.set_position(pos);
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// A reader that counts the (compressed) bytes pulled from the file.
struct Counting<R> {
    inner: R,
    count: Rc<Cell<u64>>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.set(self.count.get() + n as u64);
        Ok(n)
    }
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> InputError + '_ {
    move |source| InputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn file_stem(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Gyro grouping of columns: a multiple of three columns is read as gyros of three axes
/// (x, y, z) each; otherwise every column is a gyro of its own.
fn layout(
    spec: &ColumnSpec,
    gyro_base: usize,
    stem: &str,
) -> (Vec<String>, Vec<usize>, Vec<String>) {
    let k = spec.columns.len();
    let triples = k.is_multiple_of(3);
    let mut names = Vec::with_capacity(k);
    let mut gyro = Vec::with_capacity(k);
    let mut axis = Vec::with_capacity(k);
    for (i, c) in spec.columns.iter().enumerate() {
        names.push(format!("{stem}:c{c}"));
        if triples {
            gyro.push(gyro_base + i / 3);
            axis.push(["x", "y", "z"][i % 3].to_string());
        } else {
            gyro.push(gyro_base + i);
            axis.push(format!("c{c}"));
        }
    }
    (names, gyro, axis)
}

/// Reads the requested columns of a text or f64le file. `gyro_base` numbers its gyros
/// after those of earlier files.
pub fn read_columns(
    path: &Path,
    spec: &ColumnSpec,
    gyro_base: usize,
) -> Result<Channels, InputError> {
    read_columns_to(path, spec, gyro_base, None)
}

/// [`read_columns`], streamed to `flush` when it is given (the returned channels then
/// have no data).
pub fn read_columns_to(
    path: &Path,
    spec: &ColumnSpec,
    gyro_base: usize,
    flush: Option<Flush<'_>>,
) -> Result<Channels, InputError> {
    let other = |message: String| InputError::Other {
        path: path.to_path_buf(),
        message,
    };
    if spec.columns.is_empty() || spec.columns.contains(&0) {
        return Err(other(
            "--column counts from 1 and needs at least one column".into(),
        ));
    }
    if !(spec.rate_hz.is_finite() && spec.rate_hz > 0.0) {
        return Err(other(format!("--rate {} Hz must be > 0", spec.rate_hz)));
    }
    let file = File::open(path).map_err(io_err(path))?;
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    let gz = spec.gz
        || path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    let stem = file_stem(path);
    let mut progress = Progress::new(len, &stem);
    let counting = Counting {
        inner: file,
        count: progress.bytes.clone(),
    };
    let (names, gyro, axis) = layout(spec, gyro_base, &stem);
    let reader: Box<dyn Read> = if gz {
        Box::new(flate2::read::MultiGzDecoder::new(counting))
    } else {
        Box::new(counting)
    };
    let mut rows = Rows::new(
        Channels {
            names,
            gyro,
            axis,
            data: vec![Vec::new(); spec.columns.len()],
            tau0: 1.0 / spec.rate_hz,
        },
        flush,
    );
    let parallel =
        if spec.f64le && !gz && spec.f64_columns == 1 && spec.columns == [1] && !rows.streaming() {
            parallel::read_f64le_parallel(path, len, spec)?
        } else {
            None
        };
    if let Some(column) = parallel {
        progress.set(len);
        rows.ch.data = vec![column];
    } else if spec.f64le {
        read_f64le(
            path,
            reader,
            spec,
            &mut progress,
            if gz { 0 } else { len },
            &mut rows,
        )?;
    } else {
        read_text(path, reader, spec, &mut progress, &mut rows)?;
    }
    progress.finish();
    let (ch, n) = rows.finish(path)?;
    if n < 3 {
        return Err(other(format!(
            "only {n} usable rows: too few for an Allan deviation"
        )));
    }
    Ok(ch)
}

fn read_text(
    path: &Path,
    reader: Box<dyn Read>,
    spec: &ColumnSpec,
    progress: &mut Progress,
    rows: &mut Rows<'_>,
) -> Result<(), InputError> {
    let mut r = BufReader::with_capacity(1 << 16, reader);
    let max_col = spec.columns.iter().copied().max().unwrap_or(1);
    let mut line = Vec::new();
    // Field spans (byte ranges into the trimmed line), reused across lines.
    let mut spans: Vec<(usize, usize)> = Vec::with_capacity(max_col + 1);
    let mut row = vec![0.0; spec.columns.len()];
    let (mut line_no, mut bad) = (0u64, 0u64);
    loop {
        line.clear();
        let n = r.read_until(b'\n', &mut line).map_err(io_err(path))?;
        if n == 0 {
            break;
        }
        line_no += 1;
        if line_no % 65_536 == 0 {
            progress.tick();
        }
        if line_no <= spec.skip_rows as u64 {
            continue;
        }
        let text = match std::str::from_utf8(&line) {
            Ok(t) => t.trim(),
            Err(_) => {
                row_problem(path, line_no, "not valid UTF-8 text", spec.strict, &mut bad)?;
                continue;
            }
        };
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        split_fields(text, &mut spans);
        let field = |k: usize| spans.get(k).map(|&(a, b)| &text[a..b]);
        let mut problem = None;
        for (slot, &c) in row.iter_mut().zip(&spec.columns) {
            match field(c - 1).map(|f| (f, f.parse::<f64>())) {
                Some((_, Ok(v))) if v.is_finite() => *slot = v * spec.scale,
                Some((f, _)) => {
                    problem = Some(format!("column {c}: bad value {f:?}"));
                    break;
                }
                None => {
                    problem = Some(format!(
                        "column {c}: missing (row has {} fields)",
                        spans.len()
                    ));
                    break;
                }
            }
        }
        if let Some(p) = problem {
            row_problem(path, line_no, &p, spec.strict, &mut bad)?;
            continue;
        }
        for (o, &v) in rows.ch.data.iter_mut().zip(&row) {
            o.push(v);
        }
        rows.check(path)?;
    }
    if bad > MAX_ROW_WARNINGS {
        tracing::warn!(
            "{}: {} rows with bad values skipped in all ({} not listed)",
            path.display(),
            bad,
            bad - MAX_ROW_WARNINGS
        );
    }
    Ok(())
}

/// Byte ranges of the fields of `text`: comma separated (each trimmed) when it has a
/// comma, else whitespace separated.
fn split_fields(text: &str, spans: &mut Vec<(usize, usize)>) {
    spans.clear();
    let base = text.as_ptr() as usize;
    let mut push = |f: &str| {
        let a = f.as_ptr() as usize - base;
        spans.push((a, a + f.len()));
    };
    if text.contains(',') {
        text.split(',').map(str::trim).for_each(&mut push);
    } else {
        text.split_whitespace().for_each(&mut push);
    }
}

fn row_problem(
    path: &Path,
    line: u64,
    message: &str,
    strict: bool,
    bad: &mut u64,
) -> Result<(), InputError> {
    if strict {
        return Err(InputError::Line {
            path: path.to_path_buf(),
            line,
            message: format!("{message} (--strict)"),
        });
    }
    *bad += 1;
    if *bad <= MAX_ROW_WARNINGS {
        tracing::warn!("{}: line {line}: {message}; row skipped", path.display());
    }
    Ok(())
}

/// Reads an f64le file; `expected_bytes` is its uncompressed size if known (0 if not).
fn read_f64le(
    path: &Path,
    mut reader: Box<dyn Read>,
    spec: &ColumnSpec,
    progress: &mut Progress,
    expected_bytes: u64,
    out: &mut Rows<'_>,
) -> Result<(), InputError> {
    let width = spec.f64_columns.max(1);
    if let Some(&c) = spec.columns.iter().find(|&&c| c > width) {
        return Err(InputError::Other {
            path: path.to_path_buf(),
            message: format!("column {c} > --f64-columns {width}"),
        });
    }
    let row_bytes = 8 * width;
    // Exact capacity from the file size when it is not compressed: no regrowth copies.
    let rows_hint = if expected_bytes > 0 && !out.streaming() {
        usize::try_from(expected_bytes / row_bytes as u64).unwrap_or(0)
    } else {
        0
    };
    out.ch
        .data
        .iter_mut()
        .for_each(|c| c.reserve_exact(rows_hint));
    // About 1 MiB per read, a whole number of rows.
    let mut buf = vec![0u8; row_bytes * (1usize << 17).div_ceil(width)];
    let mut have = 0usize;
    let (mut rows, mut bad) = (0u64, 0u64);
    loop {
        let n = reader.read(&mut buf[have..]).map_err(io_err(path))?;
        have += n;
        let full = have / row_bytes;
        let block = &buf[..full * row_bytes];
        let le = |b: &[u8]| {
            b.first_chunk::<8>()
                .map_or(f64::NAN, |a| f64::from_le_bytes(*a))
        };
        // Fast path, one column of a one-column file with every value finite: one decode
        // loop straight into the output (same values as the row loop).
        if width == 1 && spec.columns == [1] && block.chunks_exact(8).all(|b| le(b).is_finite()) {
            out.ch.data[0].extend(block.chunks_exact(8).map(|b| le(b) * spec.scale));
            rows += full as u64;
        } else {
            for rec in block.chunks_exact(row_bytes) {
                // Always 8 bytes (c <= width was checked); NaN is unreachable.
                let value = |c: usize| {
                    rec[8 * (c - 1)..]
                        .first_chunk::<8>()
                        .map_or(f64::NAN, |b| f64::from_le_bytes(*b))
                };
                let offset = rows * row_bytes as u64;
                rows += 1;
                if let Some(&c) = spec.columns.iter().find(|&&c| !value(c).is_finite()) {
                    let message = format!("row {}: column {c} is {}", rows, value(c));
                    if spec.strict {
                        return Err(InputError::Offset {
                            path: path.to_path_buf(),
                            offset,
                            message,
                        });
                    }
                    bad += 1;
                    if bad <= MAX_ROW_WARNINGS {
                        tracing::warn!(
                            "{}: byte offset {offset}: {message}; row skipped",
                            path.display()
                        );
                    }
                    continue;
                }
                for (o, &c) in out.ch.data.iter_mut().zip(&spec.columns) {
                    o.push(value(c) * spec.scale);
                }
            }
        }
        out.check(path)?;
        buf.copy_within(full * row_bytes..have, 0);
        have -= full * row_bytes;
        progress.tick();
        if n == 0 {
            break;
        }
    }
    if have != 0 {
        return Err(InputError::Offset {
            path: path.to_path_buf(),
            offset: rows * row_bytes as u64,
            message: format!("{have} trailing bytes do not make a whole row of {width} f64"),
        });
    }
    Ok(())
}

/// Decodes a board dump: every gyro and axis in the sensor frame, rad/s.
pub fn read_dump(path: &Path, config: &Path) -> Result<Channels, InputError> {
    read_dump_to(path, config, None)
}

/// Channel names, gyros and axes of a dump of `n_gyros` gyros.
fn dump_layout(n_gyros: usize) -> (Vec<String>, Vec<usize>, Vec<String>) {
    let mut names = Vec::new();
    let mut gyro = Vec::new();
    let mut axis = Vec::new();
    for g in 0..n_gyros {
        for a in ["x", "y", "z"] {
            names.push(format!("g{g}.{a}"));
            gyro.push(g);
            axis.push(a.to_string());
        }
    }
    (names, gyro, axis)
}

/// [`read_dump`], streamed to `flush` when it is given (the returned channels then have
/// no data).
pub fn read_dump_to(
    path: &Path,
    config: &Path,
    flush: Option<Flush<'_>>,
) -> Result<Channels, InputError> {
    let cfg = vgyro::config::Config::load(config).map_err(|e| InputError::Other {
        path: config.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut proc = Processor::new(&cfg.board).map_err(|message| InputError::Other {
        path: config.to_path_buf(),
        message,
    })?;
    let mut file = File::open(path).map_err(io_err(path))?;
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    let mut progress = Progress::new(len, &file_stem(path));
    let mut dec = Decoder::new();
    let mut buf = vec![0u8; 1 << 16];
    // The layout is set at the first sample (the descriptor gives the gyro count and rate).
    let mut rows = Rows::new(
        Channels {
            names: Vec::new(),
            gyro: Vec::new(),
            axis: Vec::new(),
            data: Vec::new(),
            tau0: 0.0,
        },
        flush,
    );
    let (mut n_gyros, mut rate_hz) = (0usize, 0.0f64);
    let (mut skipped_invalid, mut gaps, mut decode_errors) = (0u64, 0u64, 0u64);
    let mut consumed = 0u64;
    let mut take = |out: Result<vgyro_protocol::Frame, vgyro_protocol::DecodeError>,
                    offset: u64|
     -> Result<(), InputError> {
        let frame = match out {
            Ok(f) => f,
            Err(e) => {
                decode_errors += 1;
                if decode_errors <= MAX_ROW_WARNINGS {
                    tracing::warn!(
                        "{}: byte offset {}: frame rejected ({:?})",
                        path.display(),
                        e.offset,
                        e.kind
                    );
                }
                return Ok(());
            }
        };
        let rx = RxFrame {
            frame,
            host_ns: 0,
            offset,
            source: 0,
        };
        let Some(s) = proc.process(&rx).sample else {
            return Ok(());
        };
        if n_gyros == 0 {
            n_gyros = s.n_gyros;
            rate_hz = proc.scale().map_or(0.0, |sc| sc.sample_rate_hz);
            let (names, gyro, axis) = dump_layout(n_gyros);
            rows = Rows::new(
                Channels {
                    names,
                    gyro,
                    axis,
                    data: vec![Vec::new(); 3 * n_gyros],
                    tau0: 1.0 / rate_hz,
                },
                rows.flush.take(),
            );
            if rows.streaming() && !(rate_hz.is_finite() && rate_hz > 0.0) {
                return Err(InputError::Offset {
                    path: path.to_path_buf(),
                    offset: rx.offset,
                    message: format!("sample rate {rate_hz} Hz is not usable"),
                });
            }
        }
        if s.n_gyros != n_gyros {
            return Err(InputError::Offset {
                path: path.to_path_buf(),
                offset: rx.offset,
                message: format!("gyro count changed from {n_gyros} to {}", s.n_gyros),
            });
        }
        gaps += u64::from(s.gap);
        if (0..n_gyros).any(|i| !s.is_valid(i)) {
            skipped_invalid += 1;
            return Ok(());
        }
        for g in 0..n_gyros {
            for a in 0..3 {
                rows.ch.data[3 * g + a].push(s.gyro_sensor[g][a]);
            }
        }
        rows.check(path)
    };
    loop {
        let n = file.read(&mut buf).map_err(io_err(path))?;
        if n == 0 {
            break;
        }
        consumed += n as u64;
        progress.set(consumed);
        let mut rest = &buf[..n];
        loop {
            let (out, r) = dec.feed(rest);
            rest = r;
            match out {
                Some(out) => take(out, dec.last_frame_offset())?,
                None => break,
            }
        }
    }
    // The end of the dump (protocol/SPEC.md section 8.2): frames a false candidate near
    // the end was holding back.
    while let Some(out) = dec.finish() {
        take(out, dec.last_frame_offset())?;
    }
    progress.finish();
    if skipped_invalid > 0 {
        tracing::warn!(
            "{}: {skipped_invalid} samples with a saturated or invalid gyro skipped",
            path.display()
        );
    }
    if gaps > 0 {
        tracing::warn!(
            "{}: {gaps} gaps in board time; Allan deviations assume uniform sampling",
            path.display()
        );
    }
    let (ch, n) = rows.finish(path)?;
    if n_gyros == 0 || !(rate_hz.is_finite() && rate_hz > 0.0) || n < 3 {
        return Err(InputError::Other {
            path: path.to_path_buf(),
            message: "no usable gyro samples (is it a vgyro dump, with a descriptor?)".into(),
        });
    }
    Ok(ch)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hands its bytes out 1, 2, ..., 13 at a time, so rows are split across reads.
    struct Trickle {
        data: Vec<u8>,
        at: usize,
        step: usize,
    }

    impl Read for Trickle {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = (self.step % 13 + 1)
                .min(buf.len())
                .min(self.data.len() - self.at);
            self.step += 1;
            buf[..n].copy_from_slice(&self.data[self.at..self.at + n]);
            self.at += n;
            Ok(n)
        }
    }

    fn spec(f64le: bool, strict: bool) -> ColumnSpec {
        ColumnSpec {
            columns: vec![1, 3],
            rate_hz: 10.0,
            skip_rows: 1,
            scale: 2.0,
            gz: false,
            strict,
            f64le,
            f64_columns: 3,
            threads: 1,
        }
    }

    /// Reads `bytes` whole (kept) or trickled and streamed in blocks of `every` rows:
    /// the rows, their count and the number of blocks handed on.
    fn read(
        bytes: &[u8],
        spec: &ColumnSpec,
        every: Option<usize>,
    ) -> Result<(Vec<Vec<f64>>, usize, usize), InputError> {
        let path = Path::new("t.dat");
        let mut got: Vec<Vec<f64>> = vec![Vec::new(); spec.columns.len()];
        let mut blocks = 0usize;
        let (kept, n) = {
            let mut flush = |ch: &mut Channels| -> Result<(), String> {
                for (g, c) in got.iter_mut().zip(&ch.data) {
                    g.extend_from_slice(c);
                }
                blocks += 1;
                Ok(())
            };
            let reader: Box<dyn Read> = match every {
                Some(_) => Box::new(Trickle {
                    data: bytes.to_vec(),
                    at: 0,
                    step: 0,
                }),
                None => Box::new(std::io::Cursor::new(bytes.to_vec())),
            };
            let ch = Channels {
                names: vec!["a".into(), "b".into()],
                gyro: vec![0, 1],
                axis: vec!["c1".into(), "c3".into()],
                data: vec![Vec::new(); 2],
                tau0: 0.1,
            };
            let mut rows = Rows::new(ch, every.map(|_| &mut flush as Flush<'_>));
            if let Some(e) = every {
                rows.every = e;
            }
            let mut progress = Progress::new(0, "t");
            if spec.f64le {
                read_f64le(path, reader, spec, &mut progress, 0, &mut rows)?;
            } else {
                read_text(path, reader, spec, &mut progress, &mut rows)?;
            }
            let (ch, n) = rows.finish(path)?;
            (ch.data, n)
        };
        let data = if every.is_some() { got } else { kept };
        Ok((data, n, blocks))
    }

    #[test]
    fn streamed_rows_equal_kept_rows_for_any_split() {
        // Text with a header, a comment, a bad value and a short row in the middle.
        let mut text = String::from("a b c\n");
        let mut f64s = Vec::new();
        for k in 0..500 {
            match k {
                100 => text.push_str("1 2 x\n"),
                250 => text.push_str("# comment\n"),
                300 => text.push_str("5 6\n"),
                _ => text.push_str(&format!("{k}.5 {} {}e-3\n", k * 2, k * 3)),
            }
            let v = [
                k as f64,
                1.0,
                if k == 200 { f64::NAN } else { k as f64 * 0.25 },
            ];
            f64s.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        }
        for (bytes, f64le) in [(text.as_bytes(), false), (&f64s[..], true)] {
            let s = spec(f64le, false);
            let (kept, n, _) = read(bytes, &s, None).unwrap();
            // Text: 500 lines less the bad value, the comment and the short row; f64le:
            // 500 rows less the one with a NaN.
            assert_eq!(n, if f64le { 499 } else { 497 });
            assert_eq!(kept[0].len(), n);
            for every in [1usize, 7, 64, 10_000] {
                let (streamed, m, blocks) = read(bytes, &s, Some(every)).unwrap();
                assert_eq!((m, &streamed), (n, &kept), "f64le {f64le} every {every}");
                assert!(blocks >= n / every.max(1), "{blocks} blocks of {every}");
            }
            // --strict stops at the same place either way.
            let s = spec(f64le, true);
            let want = read(bytes, &s, None).map(|_| ()).unwrap_err().to_string();
            let got = read(bytes, &s, Some(7))
                .map(|_| ())
                .unwrap_err()
                .to_string();
            assert_eq!(got, want);
            assert!(
                want.contains(if f64le { "byte offset" } else { "t.dat:102:" }),
                "{want}"
            );
        }
    }
}
