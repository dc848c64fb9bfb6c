//! The attitude filter on real, vibrating flights: the seven ANSFL quadrotor flights (four
//! Xsens DOTs at 120 Hz on a DJI Phantom 4, no magnetometer; Hurwitz & Klein,
//! arXiv:2310.13452, CC-BY-4.0), each through `vgyro import` (one N = 4 board, unit 1's
//! accelerometer) and `vgyro replay` with `config/real/ansfl_quadrotor.toml` (the board, the
//! sensor's noise, an empty `[attitude]`: every attitude setting at its default).
//!
//! The data directory comes from `VGYRO_GYRO_DATA_DIR`: the `gyro/` folder holding
//! `ansfl_quadrotor_mimu/`, or that folder itself. Unset: skipped with a message, except
//! under CI (`CI` set), where it fails. The baselines (Madgwick and Mahony from PyPI `ahrs`,
//! Fusion from `imufusion`, default gains) come from `bench/real_attitude.py`: without
//! python3 and those packages that part is skipped, and under CI it fails.
//!
//! Error: roll and pitch (ZYX) of the replay minus unit 1's on-board `Euler_X`, `Euler_Y`,
//! the estimate interpolated onto the DOT's times, a constant offset (the mean error)
//! removed, RMS over t >= 2 s. The bounds (issue 14): mean roll and mean pitch over the
//! seven flights each at most 2.0 deg, no flight above 5 deg, and both means below
//! Madgwick's and Mahony's on the same inputs. The flags tell the truth about the sensors:
//! no magnetometer, so yaw is flagged unobservable on every initialised sample and no
//! magnetometer bit is ever raised (absent, not rejected); the accelerometer aids (tilt not
//! flagged unobservable after the start) and is used in most samples.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use vgyro::estimation::attitude::AttitudeFlags;

const BIN: &str = env!("CARGO_BIN_EXE_vgyro");
const FLIGHTS: [&str; 7] = [
    "horizontal_path_1",
    "horizontal_path_2",
    "horizontal_path_3",
    "horizontal_path_5",
    "horizontal_path_6",
    "vertical_path_7",
    "vertical_path_8",
];
const SKIP_S: f64 = 2.0;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn under_ci() -> bool {
    std::env::var_os("CI").is_some()
}

fn data_dir() -> Option<PathBuf> {
    let Some(dir) = std::env::var_os("VGYRO_GYRO_DATA_DIR") else {
        assert!(
            !under_ci(),
            "VGYRO_GYRO_DATA_DIR is not set under CI: point it at shared/data/gyro"
        );
        eprintln!("skipping attitude_real: set VGYRO_GYRO_DATA_DIR to shared/data/gyro to run it");
        return None;
    };
    let dir = PathBuf::from(dir);
    let nested = dir.join("ansfl_quadrotor_mimu");
    let dir = if nested.is_dir() { nested } else { dir };
    assert!(
        dir.join(FLIGHTS[0]).join("IMU_1.csv.gz").is_file(),
        "{}: no {}/IMU_1.csv.gz",
        dir.display(),
        FLIGHTS[0]
    );
    Some(dir)
}

/// A CSV (gzip or not) as its header and rows of numbers.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut text = String::new();
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if path.extension().is_some_and(|x| x == "gz") {
        flate2::read::GzDecoder::new(f).read_to_string(&mut text)
    } else {
        std::io::BufReader::new(f).read_to_string(&mut text)
    }
    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (header, rows)
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

/// Linear interpolation of `(t, v)` (t increasing) at `x`; NaN outside.
fn interp(t: &[f64], v: &[f64], x: f64) -> f64 {
    if t.is_empty() || x < t[0] || x > t[t.len() - 1] {
        return f64::NAN;
    }
    let k = t.partition_point(|&s| s <= x).clamp(1, t.len() - 1);
    let (t0, t1) = (t[k - 1], t[k]);
    let a = if t1 > t0 { (x - t0) / (t1 - t0) } else { 0.0 };
    v[k - 1] + a * (v[k] - v[k - 1])
}

/// RMS of `e` after removing its mean.
fn rms_offset(e: &[f64]) -> f64 {
    let n = e.len() as f64;
    let m = e.iter().sum::<f64>() / n;
    (e.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n).sqrt()
}

fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

struct Flight {
    roll: f64,
    pitch: f64,
    samples: usize,
    flags_seen: u32,
    yaw_unobservable: usize,
    tilt_unobservable_late: usize,
    accel_rejected: usize,
}

fn run_flight(dir: &Path, name: &str, work: &Path) -> Flight {
    let folder = dir.join(name);
    let dump = work.join(format!("{name}.bin"));
    let files: Vec<PathBuf> = (1..=4)
        .map(|i| folder.join(format!("IMU_{i}.csv.gz")))
        .collect();
    let out = Command::new(BIN)
        .args(["import", "--out"])
        .arg(&dump)
        .args(crate::common::FLIGHT_IMPORT_ARGS)
        .args(&files)
        .output()
        .expect("vgyro import");
    assert!(
        out.status.success(),
        "{name}: import: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = work.join(format!("{name}.csv"));
    let out = Command::new(BIN)
        .arg("replay")
        .arg(&dump)
        .arg("--config")
        .arg(root().join("config/real/ansfl_quadrotor.toml"))
        .arg("--output-csv")
        .arg(&csv)
        .output()
        .expect("vgyro replay");
    assert!(
        out.status.success(),
        "{name}: replay: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (h, rows) = read_csv(&csv);
    let (ct, cr, cp, cf) = (
        column(&h, "t_s"),
        column(&h, "roll_rad"),
        column(&h, "pitch_rad"),
        column(&h, "att_flags"),
    );
    let t: Vec<f64> = rows.iter().map(|r| r[ct]).collect();
    let roll: Vec<f64> = rows.iter().map(|r| r[cr].to_degrees()).collect();
    let pitch: Vec<f64> = rows.iter().map(|r| r[cp].to_degrees()).collect();
    let mut f = Flight {
        roll: 0.0,
        pitch: 0.0,
        samples: 0,
        flags_seen: 0,
        yaw_unobservable: 0,
        tilt_unobservable_late: 0,
        accel_rejected: 0,
    };
    let accel_rejects = AttitudeFlags::ACCEL_REJECTED_NORM
        | AttitudeFlags::ACCEL_REJECTED_CHI2
        | AttitudeFlags::ACCEL_REJECTED_SUSTAINED
        | AttitudeFlags::ACCEL_INVALID;
    for (k, r) in rows.iter().enumerate() {
        let flags = AttitudeFlags(r[cf] as u32);
        f.flags_seen |= flags.0;
        if flags.contains(AttitudeFlags::NOT_INITIALISED) {
            continue;
        }
        f.samples += 1;
        f.yaw_unobservable += usize::from(flags.contains(AttitudeFlags::YAW_UNOBSERVABLE));
        if t[k] >= SKIP_S {
            f.tilt_unobservable_late +=
                usize::from(flags.contains(AttitudeFlags::TILT_UNOBSERVABLE));
        }
        f.accel_rejected += usize::from(flags.0 & accel_rejects.0 != 0);
    }
    // The reference: unit 1's on-board attitude, on the import grid's origin (its first
    // time, the files' common start).
    let (hi, imu) = read_csv(&files[0]);
    let (it, ix, iy) = (
        column(&hi, "time"),
        column(&hi, "Euler_X"),
        column(&hi, "Euler_Y"),
    );
    let t0 = imu[0][it];
    let (mut er, mut ep) = (Vec::new(), Vec::new());
    for r in &imu {
        let tr = r[it] - t0;
        if tr < SKIP_S {
            continue;
        }
        let (a, b) = (interp(&t, &roll, tr), interp(&t, &pitch, tr));
        if a.is_finite() && b.is_finite() {
            er.push(wrap_deg(a - r[ix]));
            ep.push(wrap_deg(b - r[iy]));
        }
    }
    assert!(er.len() > 1000, "{name}: {} compared samples", er.len());
    f.roll = rms_offset(&er);
    f.pitch = rms_offset(&ep);
    f
}

/// Madgwick / Mahony / Fusion means from bench/real_attitude.py, or `None` when python3 and
/// its packages are not there (outside CI). Also returns the script's own vgyro means.
fn baselines(dir: &Path, work: &Path) -> Option<serde_json::Value> {
    let json = work.join("real.json");
    let out = Command::new("python3")
        .arg(root().join("bench/real_attitude.py"))
        .arg("--data")
        .arg(dir)
        .arg("--vgyro")
        .arg(BIN)
        .arg("--json")
        .arg(&json)
        .output();
    let ok = matches!(&out, Ok(o) if o.status.success());
    if !ok {
        let why = match &out {
            Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
            Err(e) => e.to_string(),
        };
        assert!(
            !under_ci(),
            "bench/real_attitude.py failed under CI (needs python3 with numpy, ahrs, imufusion): {why}"
        );
        eprintln!("skipping the baseline comparison: bench/real_attitude.py failed: {why}");
        return None;
    }
    let text = std::fs::read_to_string(&json).unwrap_or_else(|e| panic!("{e}"));
    Some(serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}")))
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn default_attitude_beats_the_baselines_on_the_quadrotor_flights() {
    let Some(dir) = data_dir() else {
        return;
    };
    let work = std::env::temp_dir().join(format!("vgyro-attitude-real-{}", std::process::id()));
    std::fs::create_dir_all(&work).unwrap_or_else(|e| panic!("{}: {e}", work.display()));
    let mut sums = (0.0, 0.0);
    for name in FLIGHTS {
        let f = run_flight(&dir, name, &work);
        println!(
            "{name:18} roll {:5.2} pitch {:5.2} deg; accel rejected in {:.1} % of {} samples",
            f.roll,
            f.pitch,
            100.0 * f.accel_rejected as f64 / f.samples as f64,
            f.samples
        );
        assert!(
            f.roll <= 5.0 && f.pitch <= 5.0,
            "{name}: {} / {}",
            f.roll,
            f.pitch
        );
        // No magnetometer: absent, never rejected; yaw unobservable throughout.
        assert_eq!(
            f.flags_seen & AttitudeFlags::MAG_ALL.0,
            0,
            "{name}: magnetometer flags raised without a magnetometer"
        );
        assert_eq!(f.yaw_unobservable, f.samples, "{name}");
        assert_eq!(f.tilt_unobservable_late, 0, "{name}");
        // The accelerometer is used, not gated away (it was rejected in 99 % of the samples
        // with the fixed 0.5 m/s^2 norm gate).
        assert!(
            (f.accel_rejected as f64) < 0.5 * f.samples as f64,
            "{name}: {} of {} rejected",
            f.accel_rejected,
            f.samples
        );
        sums.0 += f.roll;
        sums.1 += f.pitch;
    }
    let n = FLIGHTS.len() as f64;
    let (mr, mp) = (sums.0 / n, sums.1 / n);
    println!("mean roll {mr:.2} pitch {mp:.2} deg");
    assert!(mr <= 2.0 && mp <= 2.0, "mean {mr} / {mp} deg");
    if let Some(b) = baselines(&dir, &work) {
        let mean = |n: &str, i: usize| {
            b["mean"][n]["dot"][i]
                .as_f64()
                .unwrap_or_else(|| panic!("no mean for {n}"))
        };
        // The script scores vgyro the same way: the two computations agree.
        assert!(
            (mean("vgyro", 0) - mr).abs() < 0.05,
            "{} vs {mr}",
            mean("vgyro", 0)
        );
        assert!(
            (mean("vgyro", 1) - mp).abs() < 0.05,
            "{} vs {mp}",
            mean("vgyro", 1)
        );
        for base in ["madgwick", "mahony"] {
            println!(
                "{base}: mean roll {:.2} pitch {:.2} deg",
                mean(base, 0),
                mean(base, 1)
            );
            assert!(mr < mean(base, 0), "{base} roll {} <= {mr}", mean(base, 0));
            assert!(mp < mean(base, 1), "{base} pitch {} <= {mp}", mean(base, 1));
        }
        // The reported covariance is not over-confident on any flight: the RMS of the roll
        // and pitch error against the DOT's attitude over the reported std stays below 1.5
        // (0.12-1.16 measured, docs/real/RESULTS.md; the reference's own error only adds).
        for name in FLIGHTS {
            for i in 0..2 {
                let z = b["flights"][name]["vgyro_z"]["rms_z"][i]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{name}: no rms_z"));
                assert!(z < 1.5, "{name}: RMS error / reported std {z} (axis {i})");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&work);
}
