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
/// (`att_var_*_rad2`: attitude error, body axes; `bias_var_*_rad2_s2`), `att_flags`.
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

/// Writes one CSV row (columns as [`csv_header`]).
pub fn write_csv_row(
    w: &mut impl Write,
    r: &EstimateRow,
    fusion: bool,
    attitude: bool,
    source: bool,
) -> std::io::Result<()> {
    let [ax, ay, az] = r.average;
    if source {
        write!(w, "{},{},{ax},{ay},{az}", r.t_s, r.source)?;
    } else {
        write!(w, "{},{ax},{ay},{az}", r.t_s)?;
    }
    if fusion {
        let e = &r.est;
        let [fx, fy, fz] = e.fused;
        let [ox, oy, oz] = e.olc;
        let [sx, sy, sz] = e.fused_std;
        write!(w, ",{fx},{fy},{fz},{ox},{oy},{oz},{sx},{sy},{sz}")?;
    }
    if attitude {
        let a = &r.est.att;
        let [cx, cy, cz] = a.corrected;
        let [qw, qx, qy, qz] = a.q;
        let [ro, pi, ya] = a.rpy;
        let [bx, by, bz] = a.bias;
        let [v0, v1, v2, v3, v4, v5] = a.cov_diag;
        write!(
            w,
            ",{cx},{cy},{cz},{qw},{qx},{qy},{qz},{ro},{pi},{ya},{bx},{by},{bz}\
             ,{v0},{v1},{v2},{v3},{v4},{v5},{}",
            a.flags
        )?;
    }
    writeln!(w, ",{},{}", r.n_valid, u8::from(r.gap))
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
        let (fusion, attitude, with_source) = (self.fusion, self.attitude, self.with_source);
        let r2 = match self.files[k].as_mut() {
            Some(w) => write_csv_row(w, r, fusion, attitude, with_source),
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
