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
//!
//! The virtual gyro on the same data (docs/real/RESULTS.md; the bounds and their
//! derivations are in each test's doc): the ten units as one N = 10 board through `vgyro
//! import` and `vgyro replay` (config/real/ansfl_static.toml) reach the sqrt(N) limit and
//! the Kalman is not worse than the OLC or the average at the same bandwidth; and on two
//! flights of the ANSFL quadrotor set (`ansfl_quadrotor_mimu/` beside the array in the same
//! data folder) the fused rate follows the average with the lag and gain of its configured
//! bandwidth.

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

// ---------------------------------------------------------------------------------------
// The virtual gyro on the same array, and the fused rate on a quadrotor flight
// (docs/real/RESULTS.md; bench/real_gyro.py prints the full tables).

const RATE_HZ: f64 = 120.0;
/// Left out of every statistic: the Kalman's covariance settles from its initial values.
const SETTLE_S: f64 = 1.0;
/// The OADEV points whose slope -1/2 line gives the ARW at the fused rate's bandwidth
/// (octave taus 0.27, 0.53, 1.07 s): at 16x and more the Kalman's time constant
/// 1/(2 pi 10 Hz) = 16 ms.
const BAND_TAUS: (f64, f64) = (0.25, 1.1);
const ARW_UNIT: f64 = 180.0 / std::f64::consts::PI * 60.0;

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn work_dir(tag: &str) -> PathBuf {
    let w = std::env::temp_dir().join(format!("vgyro-ansfl-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&w).unwrap_or_else(|e| panic!("{}: {e}", w.display()));
    w
}

fn vgyro(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(BIN)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{BIN}: {e}"));
    assert!(
        out.status.success(),
        "vgyro {:?}: {}",
        args,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap_or_else(|e| panic!("vgyro {args:?}: {e}"))
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// A replay's `--output-csv` as named columns.
fn read_replay(path: &std::path::Path) -> std::collections::HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .unwrap_or_else(|| panic!("{}: empty", path.display()))
        .split(',')
        .collect();
    let mut cols = vec![Vec::new(); header.len()];
    for (k, line) in lines.enumerate() {
        for (c, s) in cols.iter_mut().zip(line.split(',')) {
            c.push(
                s.parse::<f64>()
                    .unwrap_or_else(|e| panic!("{}: line {}: {s:?}: {e}", path.display(), k + 2)),
            );
        }
    }
    header.into_iter().map(String::from).zip(cols).collect()
}

/// `vgyro replay DUMP --config CONFIG --output-csv CSV`, read back.
fn replay(
    dump: &std::path::Path,
    config: &std::path::Path,
    csv: &std::path::Path,
) -> std::collections::HashMap<String, Vec<f64>> {
    vgyro(&[
        os("replay"),
        dump.as_os_str(),
        os("--config"),
        config.as_os_str(),
        os("--output-csv"),
        csv.as_os_str(),
    ]);
    read_replay(csv)
}

/// The samples of a replay column `v` at t >= SETTLE_S.
fn settled(c: &std::collections::HashMap<String, Vec<f64>>, v: &[f64]) -> Vec<f64> {
    col(c, "t_s")
        .iter()
        .zip(v)
        .filter(|(t, _)| **t >= SETTLE_S)
        .map(|(_, x)| *x)
        .collect()
}

fn col<'a>(c: &'a std::collections::HashMap<String, Vec<f64>>, name: &str) -> &'a [f64] {
    c.get(name)
        .unwrap_or_else(|| panic!("replay CSV: no column {name}"))
}

/// The Kalman's steady-state rate update as a filter of the plain average. With every gyro
/// aligned and the same noise the rate gains are equal (alpha / N each) and each gyro's
/// bias gains sum to zero over the gyros (the common-mode bias is unobservable), so the mean
/// bias estimate is constant and the fused rate is w_k = (1 - alpha) w_(k-1) + alpha (mean
/// y_k - const): this first-order low-pass, alpha the sum of `gain_rate_row`. A NaN input
/// (no valid gyro) holds the state, as the Kalman's prediction does.
fn kalman_lowpass(x: &[f64], alpha: f64) -> Vec<f64> {
    let mut acc = x.iter().copied().find(|v| v.is_finite()).unwrap_or(0.0);
    x.iter()
        .map(|&v| {
            if v.is_finite() {
                acc += alpha * (v - acc);
            }
            acc
        })
        .collect()
}

/// `vgyro analyze --config CONFIG --json`.
fn analyze(config: &std::path::Path) -> Value {
    json(&vgyro(&[
        os("analyze"),
        os("--config"),
        config.as_os_str(),
        os("--json"),
    ]))
}

fn alpha_of(analyze: &Value) -> f64 {
    analyze["gain_rate_row"]
        .as_array()
        .unwrap_or_else(|| panic!("analyze: no gain_rate_row: {analyze}"))
        .iter()
        .map(|g| g.as_f64().unwrap_or_else(|| panic!("gain {g}")))
        .sum()
}

fn rms_about_mean(x: &[f64]) -> f64 {
    let v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

/// ARW (deg/sqrt(h)) of one `vgyro allan --json` channel: the slope -1/2 line through its
/// OADEV points in BAND_TAUS (the geometric mean of sigma(tau) sqrt(tau)).
fn band_arw(ch: &Value) -> f64 {
    let f = |k: &str| -> Vec<f64> {
        ch[k]
            .as_array()
            .unwrap_or_else(|| panic!("{}: no {k}", ch["name"]))
            .iter()
            .map(|v| v.as_f64().unwrap_or_else(|| panic!("{k}: {v}")))
            .collect()
    };
    let logs: Vec<f64> = f("taus_s")
        .into_iter()
        .zip(f("deviation"))
        .filter(|(t, _)| (BAND_TAUS.0..=BAND_TAUS.1).contains(t))
        .map(|(t, d)| (d * t.sqrt()).ln())
        .collect();
    assert!(
        logs.len() >= 2,
        "{}: {} band points",
        ch["name"],
        logs.len()
    );
    (logs.iter().sum::<f64>() / logs.len() as f64).exp() * ARW_UNIT
}

/// The N = 10 board (`vgyro import` of the ten files, `vgyro replay` with
/// config/real/ansfl_static.toml): the Kalman virtual gyro against the sqrt(N) limit and
/// against the OLC and the plain average at one bandwidth.
///
/// Every estimate's ARW is read the same way, on the same taus (`band_arw`): the units'
/// from the dump (full band), the fused rate as it leaves the Kalman (10 Hz), the average
/// and the OLC through the Kalman's own low-pass (`kalman_lowpass`, alpha from `vgyro
/// analyze`), so all three have the fused rate's bandwidth. Bounds, per axis:
/// - fused ARW / (mean unit ARW / sqrt(10)) within 0.83 .. 1.12. The model: the units'
///   white noise is uncorrelated (the report measures |rho_n| < 0.001) so the average, and
///   the Kalman with it (`vgyro analyze`: 1.00x the average), reach 1 / sqrt(N) of a
///   unit; the drift that lifts sigma(tau) near 1 s is uncorrelated too (|rho_b| < 0.002)
///   and falls by sqrt(N) alike. The fused rate's 10 Hz low-pass lowers a white sigma(tau)
///   at 0.27 s by up to 5 % (first-order low-pass, time constant 16 ms: AVAR falls by
///   ~1.5 T / tau), so the ratio's expectation is 0.95 .. 1; each OADEV point over 119 s
///   has a relative sampling error 1 / sqrt(2 (T / tau - 1)) = 3-7 %, about 4 % for the
///   band's mean: three sigma is 12 %. A Kalman that did not average (a weight on one
///   gyro) would give ~3.2 and a double-counted gain ~0.7.
/// - fused ARW below half the best unit's: the model's 1 / sqrt(10) = 0.32 of the mean
///   unit, the best unit is at most 10 % below the mean (the datasheet spread the ARW check
///   above allows is wider, but not between units of one array), plus the 12 %.
/// - Kalman not worse than OLC or average at equal bandwidth: rms about the mean of the
///   fused rate at most 1.001 x that of the low-passed average and OLC. The model says they
///   are the same signal up to a constant (the lowpass above) once the covariance has
///   settled, and below it across a sample where a unit is flagged (unit 1 at 108.33 s):
///   the average of the other nine jumps by the dropped unit's bias (3 deg/s), the Kalman
///   uses their estimated biases. 0.1 % is rounding; a Kalman worse than the average shows.
#[test]
fn ansfl_array_virtual_gyro_reaches_sqrt_n() {
    let Some(dir) = data_dir() else {
        return;
    };
    let work = work_dir("static");
    let dump = work.join("n10.bin");
    let config = repo("config/real/ansfl_static.toml");
    let mut args: Vec<&std::ffi::OsStr> = ["import", "--out"].iter().map(os).collect();
    args.push(dump.as_os_str());
    for a in [
        "--force",
        "--time-col",
        "Time",
        "--time-unit",
        "s",
        "--skip-rows",
        "1",
        "--gyro-cols",
        "w_x,w_y,w_z",
        "--gyro-unit",
        "deg/s",
    ] {
        args.push(os(a));
    }
    let files: Vec<PathBuf> = (1..=10)
        .map(|i| dir.join(format!("x_stat_{i}.csv.gz")))
        .collect();
    args.extend(files.iter().map(|f| f.as_os_str()));
    vgyro(&args);
    let an = analyze(&config);
    let alpha = alpha_of(&an);
    let units = json(&vgyro(&[
        os("allan"),
        dump.as_os_str(),
        os("--config"),
        config.as_os_str(),
        os("--json"),
    ]));
    let units = units["channels"]
        .as_array()
        .unwrap_or_else(|| panic!("{units}"));
    assert_eq!(units.len(), 30);
    let csv = work.join("n10.csv");
    let c = replay(&dump, &config, &csv);
    let cut = |v: &[f64]| settled(&c, v);
    // fused, low-passed average, low-passed OLC, per axis: nine columns for `vgyro allan`.
    let mut series: Vec<Vec<f64>> = Vec::new();
    for a in ["x", "y", "z"] {
        series.push(cut(col(&c, &format!("fused_{a}_rad_s"))));
        for est in ["average", "olc"] {
            series.push(cut(&kalman_lowpass(
                col(&c, &format!("{est}_{a}_rad_s")),
                alpha,
            )));
        }
    }
    let table = work.join("series.csv");
    let mut text = String::from("fx,ax,ox,fy,ay,oy,fz,az,oz\n");
    for k in 0..series[0].len() {
        let row: Vec<String> = series.iter().map(|s| format!("{:e}", s[k])).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    std::fs::write(&table, text).unwrap_or_else(|e| panic!("{}: {e}", table.display()));
    let est = json(&vgyro(&[
        os("allan"),
        os("--input"),
        table.as_os_str(),
        os("--column"),
        os("1,2,3,4,5,6,7,8,9"),
        os("--rate"),
        os("120"),
        os("--skip-rows"),
        os("1"),
        os("--json"),
    ]));
    let est = est["channels"]
        .as_array()
        .unwrap_or_else(|| panic!("{est}"));
    assert_eq!(est.len(), 9);
    let n = 10.0f64;
    for (i, a) in ["x", "y", "z"].iter().enumerate() {
        let unit: Vec<f64> = (0..10).map(|u| band_arw(&units[3 * u + i])).collect();
        let mean_unit = unit.iter().sum::<f64>() / n;
        let best = unit.iter().copied().fold(f64::INFINITY, f64::min);
        let (fused, avg, olc) = (
            band_arw(&est[3 * i]),
            band_arw(&est[3 * i + 1]),
            band_arw(&est[3 * i + 2]),
        );
        let limit = mean_unit / n.sqrt();
        let (rf, ra, ro) = (
            rms_about_mean(&series[3 * i]),
            rms_about_mean(&series[3 * i + 1]),
            rms_about_mean(&series[3 * i + 2]),
        );
        eprintln!(
            "{a}: ARW [deg/sqrt(h), at 10 Hz] fused {fused:.4}, average {avg:.4}, OLC {olc:.4}; \
             mean unit / sqrt(10) {limit:.4}, best unit {best:.4}; rms [rad/s] fused {rf:.4e}, \
             average {ra:.4e}, OLC {ro:.4e}"
        );
        let ratio = fused / limit;
        assert!(
            (0.83..=1.12).contains(&ratio),
            "{a}: fused ARW {fused} vs mean unit / sqrt(10) {limit}: ratio {ratio}"
        );
        assert!(
            fused < 0.5 * best,
            "{a}: fused ARW {fused} vs best unit {best}"
        );
        assert!(
            rf <= 1.001 * ra && rf <= 1.001 * ro,
            "{a}: fused rms {rf} vs average {ra}, OLC {ro} at the same bandwidth"
        );
    }
}

/// Cross-spectral transfer of `y` on `x` (H1 = S_xy / S_xx) and the coherence at the
/// frequency `f_hz`: Hann windows of `SEG` samples, 50 % overlap, each segment's mean
/// removed, the DFT evaluated at `f_hz` directly.
const SEG: usize = 512;

fn transfer_at(x: &[f64], y: &[f64], f_hz: f64) -> ((f64, f64), f64) {
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, (0.0, 0.0));
    let w: Vec<f64> = (0..SEG)
        .map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / (SEG - 1) as f64).cos())
        .collect();
    let mut s = 0;
    while s + SEG <= x.len() {
        let dft = |v: &[f64]| -> (f64, f64) {
            let m = v.iter().sum::<f64>() / SEG as f64;
            v.iter()
                .zip(&w)
                .enumerate()
                .fold((0.0, 0.0), |(re, im), (k, (x, w))| {
                    let ph = -2.0 * std::f64::consts::PI * f_hz * k as f64 / RATE_HZ;
                    (re + w * (x - m) * ph.cos(), im + w * (x - m) * ph.sin())
                })
        };
        let fx = dft(&x[s..s + SEG]);
        let fy = dft(&y[s..s + SEG]);
        sxx += fx.0 * fx.0 + fx.1 * fx.1;
        syy += fy.0 * fy.0 + fy.1 * fy.1;
        // conj(X) Y
        sxy.0 += fx.0 * fy.0 + fx.1 * fy.1;
        sxy.1 += fx.0 * fy.1 - fx.1 * fy.0;
        s += SEG / 2;
    }
    let h = (sxy.0 / sxx, sxy.1 / sxx);
    (h, (sxy.0 * sxy.0 + sxy.1 * sxy.1) / (sxx * syy))
}

/// The first-order low-pass of `kalman_lowpass` at `f_hz`: alpha / (1 - (1 - alpha) z^-1).
fn lowpass_response(alpha: f64, f_hz: f64) -> (f64, f64) {
    let ph = -2.0 * std::f64::consts::PI * f_hz / RATE_HZ;
    let (dr, di) = (1.0 - (1.0 - alpha) * ph.cos(), -(1.0 - alpha) * ph.sin());
    let d2 = dr * dr + di * di;
    (alpha * dr / d2, -alpha * di / d2)
}

/// Lag (s) from the phase slope, phase = -2 pi f lag, weighted least squares through the
/// origin over the Welch bins in 0.25 .. 2 Hz (weights: the coherence, or 1 for the model).
fn phase_slope_lag(h_at: impl Fn(f64) -> ((f64, f64), f64)) -> f64 {
    let df = RATE_HZ / SEG as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for m in 1..SEG / 2 {
        let f = m as f64 * df;
        if !(0.25..=2.0).contains(&f) {
            continue;
        }
        let ((re, im), w) = h_at(f);
        let om = 2.0 * std::f64::consts::PI * f;
        num += w * om * im.atan2(re);
        den += w * om * om;
    }
    -num / den
}

/// Two quadrotor flights (the ANSFL quadrotor set beside the static array, Hurwitz & Klein,
/// arXiv:2310.13452, CC-BY-4.0: four DOTs on one board, imported and replayed as
/// bench/real_attitude.py does, with config/real/ansfl_quadrotor.toml), the fused rate
/// against the plain average, per axis, t >= 1 s. Bounds, all from the configured
/// bandwidth f_c (10 Hz) and `vgyro analyze` on the same config, none from these flights:
/// - lag (phase slope over 0.25-2 Hz) within 10 % of the model's over the same bins (the
///   Kalman's steady state as the first-order low-pass `kalman_lowpass`: 12.5 ms), and not
///   above 1 / (2 pi f_c) = 15.9 ms, the low-frequency delay of a continuous first-order
///   low-pass of that bandwidth (a sampled one with the same -3 dB point delays less). The
///   coherence is ~1 (the fused rate is a filter of the average), so the 10 % is for the
///   departure from steady state, not for noise; no lag (an unfiltered output) or a
///   second-order lag fails.
/// - |H| at 1 Hz within 0.03 of the model's (0.995), |H| at f_c within 0.03 of 1 / sqrt(2)
///   (the definition of the bandwidth `vgyro analyze` reports): a 5 Hz or 20 Hz filter
///   would give 0.45 or 0.89 at 10 Hz.
/// - the least-squares gain of the fused rate on the low-passed average within 1 +- 0.01
///   (`vgyro analyze`'s DC gain is 1.000000 and the model exact in steady state).
#[test]
fn quadrotor_fused_rate_lag_and_gain_at_the_configured_bandwidth() {
    let Some(static_dir) = data_dir() else {
        return;
    };
    let gyro = static_dir
        .parent()
        .unwrap_or_else(|| panic!("{}: no parent", static_dir.display()));
    let flights = gyro.join("ansfl_quadrotor_mimu");
    assert!(
        flights.is_dir(),
        "{}: no ansfl_quadrotor_mimu/ beside ansfl_xsens_dot_array/",
        gyro.display()
    );
    let config = repo("config/real/ansfl_quadrotor.toml");
    let an = analyze(&config);
    let alpha = alpha_of(&an);
    let f_c = an["bandwidth_hz"]
        .as_f64()
        .unwrap_or_else(|| panic!("analyze: no bandwidth_hz: {an}"));
    let dt = an["dt_s"].as_f64().unwrap_or_else(|| panic!("{an}"));
    assert!(
        (dt * RATE_HZ - 1.0).abs() < 1e-9,
        "{}: dt {dt}",
        config.display()
    );
    let model_lag = phase_slope_lag(|f| (lowpass_response(alpha, f), 1.0));
    let first_order_lag = 1.0 / (2.0 * std::f64::consts::PI * f_c);
    let model_1hz = {
        let (re, im) = lowpass_response(alpha, 1.0);
        re.hypot(im)
    };
    let work = work_dir("quad");
    for name in ["horizontal_path_1", "vertical_path_7"] {
        let folder = flights.join(name);
        let dump = work.join(format!("{name}.bin"));
        let files: Vec<PathBuf> = (1..=4)
            .map(|i| folder.join(format!("IMU_{i}.csv.gz")))
            .collect();
        let mut args: Vec<&std::ffi::OsStr> = vec![os("import"), os("--out"), dump.as_os_str()];
        args.extend(crate::common::FLIGHT_IMPORT_ARGS.iter().map(os));
        args.extend(files.iter().map(|f| f.as_os_str()));
        vgyro(&args);
        let csv = work.join(format!("{name}.csv"));
        let c = replay(&dump, &config, &csv);
        let cut = |v: &[f64]| settled(&c, v);
        for a in ["x", "y", "z"] {
            let avg_full = col(&c, &format!("average_{a}_rad_s"));
            assert!(
                avg_full.iter().all(|v| v.is_finite()),
                "{name} {a}: a sample without average"
            );
            let avg = cut(avg_full);
            let fused = cut(col(&c, &format!("fused_{a}_rad_s")));
            let lag = phase_slope_lag(|f| transfer_at(&avg, &fused, f));
            let mag = |f: f64| {
                let ((re, im), coh) = transfer_at(&avg, &fused, f);
                (re.hypot(im), coh)
            };
            let (h1, coh1) = mag(1.0);
            let (hc, cohc) = mag(f_c);
            let lp = cut(&kalman_lowpass(avg_full, alpha));
            let (ml, mf) = (
                lp.iter().sum::<f64>() / lp.len() as f64,
                fused.iter().sum::<f64>() / fused.len() as f64,
            );
            let (sxy, sxx) = lp
                .iter()
                .zip(&fused)
                .fold((0.0, 0.0), |(sxy, sxx), (x, y)| {
                    (sxy + (x - ml) * (y - mf), sxx + (x - ml) * (x - ml))
                });
            let gain = sxy / sxx;
            eprintln!(
                "{name} {a}: lag {:.2} ms (model {:.2}, first-order bound {:.2}); |H| {h1:.3} \
                 at 1 Hz (model {model_1hz:.3}, coherence {coh1:.3}), {hc:.3} at {f_c:.2} Hz \
                 (coherence {cohc:.3}); gain on the low-passed average {gain:.5}",
                lag * 1e3,
                model_lag * 1e3,
                first_order_lag * 1e3
            );
            assert!(
                (lag / model_lag - 1.0).abs() <= 0.10 && lag <= first_order_lag,
                "{name} {a}: lag {lag} s, model {model_lag}, first-order {first_order_lag}"
            );
            assert!((h1 - model_1hz).abs() <= 0.03, "{name} {a}: |H(1 Hz)| {h1}");
            assert!(
                (hc - std::f64::consts::FRAC_1_SQRT_2).abs() <= 0.03,
                "{name} {a}: |H({f_c:.2} Hz)| {hc}"
            );
            assert!((gain - 1.0).abs() <= 0.01, "{name} {a}: gain {gain}");
        }
    }
}
