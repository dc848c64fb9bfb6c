//! What the filter thread emits, and the CSV form of it.
//!
//! One [`EstimateRow`] per board sample (every estimator's output on one timeline) and one
//! [`SecondStats`] per board second. The CSV columns are `t_s` (then `source`, the board's
//! index from 0, when the run reads more than one board into one file), then per-estimate
//! columns `<estimate>_<axis>_rad_s`, then bookkeeping columns; floats are written in
//! Rust's shortest round-trip form, so a golden file compares exactly. A CSV path holding
//! `{source}` gives one file per board instead ([`CsvOut`]).

use crate::daemon::estimators::Estimates;
use crate::daemon::front_end::SecondStats;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Per-sample outputs of the filter thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateRow {
    pub source: u8,
    pub t_s: f64,
    pub t_board_us: u64,
    pub host_ns: u64,
    pub seq: u16,
    /// Plain average of the valid gyros, body frame, rad/s.
    pub average: [f64; 3],
    /// Kalman virtual gyro, optimal fixed combination, attitude (NaN where absent).
    pub est: Estimates,
    /// Accelerometer, body frame, m/s^2.
    pub accel: [f64; 3],
    pub n_valid: u8,
    pub gap: bool,
    /// Host time when the filter thread was done with this sample (its UDP datagram,
    /// if any, sent), ns on the clock of `host_ns`.
    pub emitted_ns: u64,
}

/// The gyros of one sample, turned into the body frame by their mounting (the raw topics
/// of the MCAP recording and the ROS 2 publisher, `crate::outputs::ros2_msgs`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GyroRow {
    pub n_gyros: u8,
    /// Bit `i`: gyro `i` is valid in this sample.
    pub valid_mask: u16,
    /// rad/s, body frame; only the first `n_gyros` are meaningful.
    pub gyro_body: [[f64; 3]; vgyro_protocol::MAX_GYROS],
}

/// A message from the filter thread to the outputs.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    Sample(EstimateRow),
    /// The gyros of the [`Output::Sample`] sent just before it (only when an output
    /// records them: [`crate::daemon::filter_thread::FilterSettings::raw_gyros`]).
    Gyros(GyroRow),
    Second {
        source: u8,
        stats: SecondStats,
    },
}

/// CSV header line (without newline); `fusion` adds the first-level estimators' columns,
/// `attitude` the second level's: `corrected_*_rad_s`, `qw,qx,qy,qz` (body -> ENU),
/// `roll_rad,pitch_rad,yaw_rad`, `bias_*_rad_s`, the 6x6 covariance diagonal
/// (`att_var_*_rad2`: attitude error, body axes, the reported covariance of
/// `estimation::attitude`; `bias_var_*_rad2_s2`), `att_flags`.
pub fn csv_header(fusion: bool, attitude: bool, source: bool) -> String {
    let mut h = String::from(if source { "t_s,source" } else { "t_s" });
    let mut cols = vec!["average"];
    if fusion {
        cols.extend(["fused", "olc"]);
    }
    for est in cols {
        for axis in ["x", "y", "z"] {
            h.push_str(&format!(",{est}_{axis}_rad_s"));
        }
    }
    if fusion {
        for axis in ["x", "y", "z"] {
            h.push_str(&format!(",fused_{axis}_std_rad_s"));
        }
    }
    if attitude {
        h.push_str(",corrected_x_rad_s,corrected_y_rad_s,corrected_z_rad_s,qw,qx,qy,qz");
        h.push_str(",roll_rad,pitch_rad,yaw_rad,bias_x_rad_s,bias_y_rad_s,bias_z_rad_s");
        h.push_str(",att_var_x_rad2,att_var_y_rad2,att_var_z_rad2");
        h.push_str(",bias_var_x_rad2_s2,bias_var_y_rad2_s2,bias_var_z_rad2_s2,att_flags");
    }
    h.push_str(",n_valid,gap");
    h
}

/// Whether the shortest digits of `x` could be a tie between two candidates, the one case
/// where ryu (half to even) and the standard library (half up) choose differently. A tie
/// needs `x` exactly halfway between two shortest decimals, so `x = M 2^q` (`M` odd) must
/// have an exact decimal expansion (`M 5^-q`, `q < 0`) one digit longer than its shortest
/// form, at most 18 digits; this is true for few values (large ones with `q >= -3`, or
/// short mantissas), never for a gyro's full-mantissa rates. The estimate of the expansion's
/// length errs by less than one digit; 20 leaves room.
fn may_tie(x: f64) -> bool {
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    let (m, q) = if biased == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), biased - 1075)
    };
    if m == 0 {
        return false;
    }
    let tz = m.trailing_zeros() as i32;
    let (m, q) = (m >> tz, q + tz);
    let m_bits = f64::from(64 - m.leading_zeros());
    let log10_2 = std::f64::consts::LOG10_2;
    q < 0 && m_bits * log10_2 + f64::from(-q) * (1.0 - log10_2) < 20.0
}

/// Appends `x` exactly as `format!("{x}")` writes it: the shortest digits that read back
/// to `x`, in plain decimal (never an exponent), `-0`, `NaN`, `inf`, `-inf`. The digits are
/// ryu's (Adams, "Ryu: fast float-to-string conversion", PLDI 2018), which, like the
/// standard library's Grisu with its Dragon4 fallback, are the shortest that round-trip
/// and the closest of those to `x`; only the layout is redone here, and the rare values
/// whose digits could be a tie ([`may_tie`]) go to the standard formatter. The CSV writer
/// formats 35 floats a row and was the replay's bottleneck with the standard formatter
/// (README, Performance; the equality with `format!` is tested on random bit patterns).
pub fn push_f64(out: &mut Vec<u8>, x: f64) {
    if may_tie(x) {
        // Writing to a Vec cannot fail.
        let _ = write!(out, "{x}");
        return;
    }
    if !x.is_finite() {
        out.extend_from_slice(if x.is_nan() {
            b"NaN"
        } else if x > 0.0 {
            b"inf"
        } else {
            b"-inf"
        });
        return;
    }
    let mut buf = ryu::Buffer::new();
    let s = buf.format_finite(x).as_bytes();
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    // ryu writes `d.ddd`, `ddd.0`, `0.000ddd` or `d.ddde-7` / `de30`.
    let (mantissa, exp) = match s.iter().position(|&c| c == b'e') {
        Some(i) => {
            let e = std::str::from_utf8(&s[i + 1..])
                .ok()
                .and_then(|e| e.parse::<i32>().ok())
                .unwrap_or(0);
            (&s[..i], e)
        }
        None => (s, 0),
    };
    let int_len = mantissa
        .iter()
        .position(|&c| c == b'.')
        .unwrap_or(mantissa.len());
    let mut digits = [0u8; 24];
    let mut n = 0;
    // The decimal point's position in `digits`, leading zeros stripped.
    let mut point = int_len as i32 + exp;
    for &c in mantissa.iter().filter(|&&c| c != b'.') {
        if n == 0 && c == b'0' {
            point -= 1;
        } else if n < digits.len() {
            digits[n] = c;
            n += 1;
        }
    }
    while n > 0 && digits[n - 1] == b'0' {
        n -= 1;
    }
    if neg {
        out.push(b'-');
    }
    let digits = &digits[..n];
    if digits.is_empty() {
        out.push(b'0');
    } else if point <= 0 {
        out.extend_from_slice(b"0.");
        out.resize(out.len() + point.unsigned_abs() as usize, b'0');
        out.extend_from_slice(digits);
    } else if point as usize >= digits.len() {
        out.extend_from_slice(digits);
        out.resize(out.len() + (point as usize - digits.len()), b'0');
    } else {
        out.extend_from_slice(&digits[..point as usize]);
        out.push(b'.');
        out.extend_from_slice(&digits[point as usize..]);
    }
}

/// Appends `,x` for each `x`.
fn push_floats(out: &mut Vec<u8>, xs: &[f64]) {
    for &x in xs {
        out.push(b',');
        push_f64(out, x);
    }
}

/// Appends one CSV row with its newline (columns as [`csv_header`]) to `out`.
pub fn write_csv_row(
    out: &mut Vec<u8>,
    r: &EstimateRow,
    fusion: bool,
    attitude: bool,
    source: bool,
) {
    // Writing to a Vec cannot fail: the `io::Result`s of `write!` below are always `Ok`.
    push_f64(out, r.t_s);
    if source {
        let _ = write!(out, ",{}", r.source);
    }
    push_floats(out, &r.average);
    if fusion {
        let e = &r.est;
        push_floats(out, &e.fused);
        push_floats(out, &e.olc);
        push_floats(out, &e.fused_std);
    }
    if attitude {
        let a = &r.est.att;
        push_floats(out, &a.corrected);
        push_floats(out, &a.q);
        push_floats(out, &a.rpy);
        push_floats(out, &a.bias);
        push_floats(out, &a.cov_diag);
        let _ = write!(out, ",{}", a.flags);
    }
    let _ = writeln!(out, ",{},{}", r.n_valid, u8::from(r.gap));
}

/// The placeholder of a per-board CSV path.
pub const SOURCE_PLACEHOLDER: &str = "{source}";

/// The run's CSV output: one file for every board (with a `source` column when there is
/// more than one), or, when the path holds `{source}`, one file per board, opened at its
/// first row (`out-{source}.csv` -> `out-0.csv`, `out-1.csv`, ...).
pub struct CsvOut {
    path: PathBuf,
    fusion: bool,
    attitude: bool,
    per_board: bool,
    with_source: bool,
    files: Vec<Option<BufWriter<std::fs::File>>>,
    /// One row's text, reused.
    line: Vec<u8>,
}

impl CsvOut {
    /// Opens the single file at once (an unwritable path fails before any data flows);
    /// per-board files are created when their board's first row arrives.
    pub fn open(
        path: &Path,
        n_sources: usize,
        fusion: bool,
        attitude: bool,
    ) -> std::io::Result<CsvOut> {
        let per_board = path.to_string_lossy().contains(SOURCE_PLACEHOLDER);
        let mut out = CsvOut {
            path: path.to_path_buf(),
            fusion,
            attitude,
            per_board,
            with_source: !per_board && n_sources > 1,
            files: Vec::new(),
            line: Vec::with_capacity(1024),
        };
        if !per_board {
            let w = out.create(path)?;
            out.files.push(Some(w));
        }
        Ok(out)
    }

    /// The file of board `source`.
    pub fn path_of(&self, source: u8) -> PathBuf {
        if self.per_board {
            PathBuf::from(
                self.path
                    .to_string_lossy()
                    .replace(SOURCE_PLACEHOLDER, &source.to_string()),
            )
        } else {
            self.path.clone()
        }
    }

    fn create(&self, p: &Path) -> std::io::Result<BufWriter<std::fs::File>> {
        let f = std::fs::File::create(p)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", p.display())))?;
        let mut w = BufWriter::with_capacity(1 << 16, f);
        writeln!(
            w,
            "{}",
            csv_header(self.fusion, self.attitude, self.with_source)
        )?;
        Ok(w)
    }

    /// Writes one row; an error names the file (the path is only formatted then: this
    /// runs once per sample).
    pub fn write(&mut self, r: &EstimateRow) -> std::io::Result<()> {
        let k = if self.per_board {
            usize::from(r.source)
        } else {
            0
        };
        if self.files.len() <= k {
            self.files.resize_with(k + 1, || None);
        }
        if self.files[k].is_none() {
            let w = self.create(&self.path_of(r.source))?;
            self.files[k] = Some(w);
        }
        self.line.clear();
        write_csv_row(
            &mut self.line,
            r,
            self.fusion,
            self.attitude,
            self.with_source,
        );
        let r2 = match self.files[k].as_mut() {
            Some(w) => w.write_all(&self.line),
            None => Ok(()),
        };
        r2.map_err(|e| self.named(r.source, e))
    }

    /// Flushes every file.
    pub fn flush(&mut self) -> std::io::Result<()> {
        let mut failed = None;
        for (k, w) in self.files.iter_mut().enumerate() {
            if let Some(w) = w {
                if let Err(e) = w.flush() {
                    failed = Some((k, e));
                    break;
                }
            }
        }
        match failed {
            Some((k, e)) => Err(self.named(k as u8, e)),
            None => Ok(()),
        }
    }

    /// `e` with the path of board `source`'s file in front.
    fn named(&self, source: u8, e: std::io::Error) -> std::io::Error {
        std::io::Error::new(e.kind(), format!("{}: {e}", self.path_of(source).display()))
    }

    /// Drops every file without flushing (after a write error: the rest cannot be written
    /// either; what is on disk stays).
    pub fn abandon(self) {
        for w in self.files.into_iter().flatten() {
            let _ = w.into_parts();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::push_f64;
    use crate::sim::rng::SplitMix64;

    fn check(x: f64) {
        let mut out = Vec::new();
        push_f64(&mut out, x);
        assert_eq!(
            std::str::from_utf8(&out).ok(),
            Some(format!("{x}").as_str()),
            "{x:e} ({:#x})",
            x.to_bits()
        );
    }

    /// `push_f64` writes what `format!("{x}")` writes: every special value, powers of ten
    /// and their neighbours across the whole range, integers, and a million random bit
    /// patterns (every exponent) and random values of a gyro's scale.
    #[test]
    fn push_f64_is_the_standard_display() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.5,
            1e-5,
            1e-7,
            1e15,
            1e16,
            1e17,
            123456789012345680.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            check(x);
        }
        for e in -324..=308 {
            let p = format!("1e{e}").parse::<f64>().unwrap_or(0.0);
            for x in [
                p,
                f64::from_bits(p.to_bits() + 1),
                f64::from_bits(p.to_bits().saturating_sub(1)),
            ] {
                check(x);
                check(-x);
            }
        }
        for i in -1000..1000 {
            check(f64::from(i));
            check(f64::from(i) * 0.25);
        }
        // Ties (ryu and the standard library round them differently): a large value, and
        // every short mantissa at every exponent where its expansion is short.
        check(f64::from_bits(0x4303_785f_ce2b_7172));
        for m in (1u64..4096).step_by(2) {
            for q in -60..0 {
                check(m as f64 * 2f64.powi(q));
            }
        }
        let mut r = SplitMix64::new(42);
        for _ in 0..1_000_000 {
            let x = f64::from_bits(r.next_u64());
            check(x);
            let y = (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            check(y * 1e-2);
        }
    }
}
