//! What the filter thread emits, and the CSV form of it.
//!
//! One [`EstimateRow`] per board sample (every estimator's output on one timeline) and one
//! [`SecondStats`] per board second. The CSV columns are `t_s`, then per-estimate columns
//! `<estimate>_<axis>_rad_s`, then bookkeeping columns; floats are written in Rust's
//! shortest round-trip form, so a golden file compares exactly.

use crate::estimators::Estimates;
use crate::process::SecondStats;
use std::io::Write;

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

/// A message from the filter thread to the outputs.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    Sample(EstimateRow),
    Second { source: u8, stats: SecondStats },
}

/// CSV header line (without newline); `fusion` adds the first-level estimators' columns,
/// `attitude` the second level's: `corrected_*_rad_s`, `qw,qx,qy,qz` (body -> ENU),
/// `roll_rad,pitch_rad,yaw_rad`, `bias_*_rad_s`, the 6x6 covariance diagonal
/// (`att_var_*_rad2`: attitude error, body axes; `bias_var_*_rad2_s2`), `att_flags`.
pub fn csv_header(fusion: bool, attitude: bool) -> String {
    let mut h = String::from("t_s");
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
) -> std::io::Result<()> {
    let [ax, ay, az] = r.average;
    write!(w, "{},{ax},{ay},{az}", r.t_s)?;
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
