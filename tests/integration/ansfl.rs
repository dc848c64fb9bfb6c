//! `vgyro allan` on real data: the ANSFL array of 10 Xsens DOT IMUs at rest
//! (Engelsman, Stolero, Klein, arXiv:2206.05937; read in place from `VGYRO_GYRO_DATA_DIR`; gzipped CSV, `w_x,w_y,w_z` in columns 8-10,
//! deg/s at 120 Hz, header plus an all-zero first row, ~120 s per unit).
//!
//! The data directory comes from `VGYRO_GYRO_DATA_DIR`: either the `gyro/` folder holding
//! `ansfl_xsens_dot_array/` or that folder itself. Unset: the test is skipped with a
//! message, except under CI (`CI` set), where it fails.
//!
//! Checks:
//! - the corrupt row of `x_stat_1` (t = 108.341667 s, NaN/Infinity; file line 13003) is
//!   skipped with a warning naming its line;
//! - per axis, the fitted ARW against the independent estimate `std(w) sqrt(dt)` computed
//!   here from the raw file. Every noise term adds variance at the sample period, so that
//!   estimate bounds N from above (to its sampling error, 1/sqrt(2 x 14 459) = 0.6%: the
//!   upper side allows 3%); the lower side allows 10% for short-tau noise the fit assigns
//!   to quantization or other short-tau terms (unit 7 y shows 6%, its fit finds a
//!   quantization term; unit 6 x 4%; the other 28 axes agree within 2%). At 120 Hz the
//!   OADEV is white up to ~2 s;
//! - per axis, ARW lies in 0.5 .. 1.2 x the datasheet 0.42 deg/sqrt(h). The datasheet is
//!   a typical value and these units measure better (0.26-0.37 deg/sqrt(h) per axis, unit
//!   means 0.28-0.32 when this was written), so the band allows down to half the spec
//!   and 20% above it, enough for unit-to-unit spread and not for a unit or scale error
//!   (deg vs rad would be off by 57x, a wrong rate by sqrt(rate ratio)).

use std::io::Read as _;
use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_vgyro");
const DEG_TO_RAD: &str = "0.017453292519943295";
const DATASHEET_ARW_DEG_PER_SQRT_H: f64 = 0.42;

fn data_dir() -> Option<PathBuf> {
    let Some(root) = std::env::var_os("VGYRO_GYRO_DATA_DIR") else {
        assert!(
            std::env::var_os("CI").is_none(),
            "VGYRO_GYRO_DATA_DIR is not set under CI: point it at the folder of the gyro data sets"
        );
        eprintln!(
            "skipping ansfl: set VGYRO_GYRO_DATA_DIR to the folder of the gyro data sets to run it"
        );
        return None;
    };
    let root = PathBuf::from(root);
    let nested = root.join("ansfl_xsens_dot_array");
    let dir = if nested.is_dir() { nested } else { root };
    assert!(
        dir.join("x_stat_1.csv.gz").is_file(),
        "{}: no x_stat_1.csv.gz",
        dir.display()
    );
    Some(dir)
}

/// Independent ARW per axis from the raw file: sample std of w (deg/s) times sqrt(dt),
/// in deg/sqrt(h) (deg/s * sqrt(s) * 60 = deg/sqrt(h)).
fn arw_from_std(path: &std::path::Path) -> [f64; 3] {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut text = String::new();
    flate2::read::GzDecoder::new(f)
        .read_to_string(&mut text)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut cols: [Vec<f64>; 3] = Default::default();
    for line in text.lines().skip(2) {
        let v: Vec<f64> = line
            .split(',')
            .skip(7)
            .take(3)
            .filter_map(|s| s.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .collect();
        if v.len() == 3 {
            for (c, x) in cols.iter_mut().zip(v) {
                c.push(x);
            }
        }
    }
    cols.map(|c| {
        let n = c.len() as f64;
        let mean = c.iter().sum::<f64>() / n;
        let var = c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        var.sqrt() * (1.0f64 / 120.0).sqrt() * 60.0
    })
}

#[test]
fn ansfl_array_arw_per_unit() {
    let Some(dir) = data_dir() else {
        return;
    };
    let files: Vec<PathBuf> = (1..=10)
        .map(|i| dir.join(format!("x_stat_{i}.csv.gz")))
        .collect();
    let out = Command::new(BIN)
        .arg("allan")
        .arg("--input")
        .args(&files)
        .args(["--column", "8,9,10", "--rate", "120", "--skip-rows", "2"])
        .args(["--scale", DEG_TO_RAD, "--json"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("x_stat_1.csv.gz: line 13003:") && err.contains("row skipped"),
        "no warning for the corrupt row: {err}"
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
    let chans = v["channels"].as_array().unwrap_or_else(|| panic!("{v}"));
    assert_eq!(chans.len(), 30);
    let band = (
        0.5 * DATASHEET_ARW_DEG_PER_SQRT_H,
        1.2 * DATASHEET_ARW_DEG_PER_SQRT_H,
    );
    let mut report = String::new();
    for (u, file) in files.iter().enumerate() {
        let truth = arw_from_std(file);
        let mut line = format!("unit {:>2}:", u + 1);
        for (a, t) in truth.iter().enumerate() {
            let c = &chans[3 * u + a];
            let arw = c
                .pointer("/fit/arw/deg_per_sqrt_h/value")
                .and_then(Value::as_f64)
                .unwrap_or_else(|| panic!("no ARW for {}", c["name"]));
            line.push_str(&format!(" {}={arw:.3} (std {t:.3})", ["x", "y", "z"][a]));
            assert!(
                arw / t > 0.90 && arw / t < 1.03,
                "{}: fitted ARW {arw} vs white-noise std estimate {t}",
                c["name"]
            );
            assert!(
                arw > band.0 && arw < band.1,
                "{}: ARW {arw} deg/sqrt(h) outside {band:?}",
                c["name"]
            );
        }
        report.push_str(&line);
        report.push('\n');
    }
    eprintln!("ANSFL ARW [deg/sqrt(h)], datasheet 0.42:\n{report}");
    // x_stat_1 has 14462 lines: header, placeholder, 14460 rows of which one is corrupt.
    assert_eq!(chans[0]["samples"], 14_459);
}
