//! `vgyro import` end to end: logs written here (CSV dialects, clocks started apart,
//! dropped and bad rows, a unit that stops early, an MCAP bag from an independent Python
//! encoder) are imported with the binary, and the dump is decoded with the
//! `vgyro-protocol` decoder and compared with the numbers that went in: to half a count,
//! plus the linear-interpolation error bound `h^2 max|f''| / 8` where the grid falls
//! between samples. The real golden (`tests/data/quad_h1.bin`, a 10 s cut of a CC-BY-4.0
//! quadrotor flight, see tests/data/README.md) is replayed whole, byte by byte and in
//! random chunks against `tests/golden/quad_h1.csv`; `VGYRO_BLESS=1` rewrites that golden.
//!
//! Data that cannot be checked in are read in place from `VGYRO_GYRO_DATA_DIR` (the
//! `gyro/` folder of the shared reference data): the quadrotor flight the golden was cut
//! from (the import must reproduce the checked-in dump byte for byte) and the static
//! Xsens DOT array (no licence; the per-unit ARW of the imported dump must agree with
//! `vgyro allan` on the CSV files themselves). Unset: those tests say so and return,
//! except under CI (`CI` set), where they fail. The MCAP test needs a Python with `mcap`
//! and `mcap-ros2-support` (`VGYRO_PYTHON`, default `python3`): missing, it fails under
//! CI and is skipped with a note otherwise.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use vgyro::config::Config;
use vgyro::daemon::frame::RxFrame;
use vgyro::daemon::front_end::Processor;
use vgyro::daemon::pipeline::{self, OutputOptions};
use vgyro::daemon::source::replay::{Chunking, Pacing};
use vgyro_protocol::{Decoder, Descriptor, Frame, Sample};

const BIN: &str = env!("CARGO_BIN_EXE_vgyro");
const DEG: f64 = std::f64::consts::PI / 180.0;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vgyro-import-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .current_dir(dir)
        .arg("import")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{BIN}: {e}"))
}

/// Runs an import that must succeed; returns its `--json` summary and stderr.
fn import_ok(dir: &Path, args: &[&str]) -> (Value, String) {
    let mut a = args.to_vec();
    a.push("--json");
    let o = run(dir, &a);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "vgyro import {args:?}: {err}");
    let v: Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {err}"));
    // every row of every unit accounted for exactly once
    let r = &v["rows"];
    let sum: u64 = [
        "used",
        "flagged",
        "outside_overlap",
        "between_grid_points",
        "skipped",
    ]
    .iter()
    .map(|k| r[k].as_u64().unwrap())
    .sum();
    assert_eq!(r["rows"].as_u64().unwrap(), sum, "{r}");
    (v, err)
}

struct Dump {
    desc: Descriptor,
    samples: Vec<Sample>,
    descriptors: usize,
}

fn decode(path: &Path) -> Dump {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut dec = Decoder::new();
    let (mut desc, mut samples, mut descriptors) = (None, Vec::new(), 0);
    dec.feed_all(&bytes, |f| match f {
        Ok(Frame::Descriptor(d)) => {
            descriptors += 1;
            desc = Some(d);
        }
        Ok(Frame::Sample(s)) => samples.push(s),
        Err(e) => panic!("{}: {e:?}", path.display()),
    });
    let s = dec.stats();
    assert_eq!(s.crc_errors + s.garbage_bytes, 0);
    Dump {
        desc: desc.expect("a descriptor"),
        samples,
        descriptors,
    }
}

impl Dump {
    fn gyro(&self, k: usize, i: usize) -> [f64; 3] {
        let s = f64::from(self.desc.gyro_scale[i]);
        self.samples[k].gyro[i].map(|c| f64::from(c) * s)
    }
    fn accel(&self, k: usize) -> [f64; 3] {
        let s = f64::from(self.desc.accel_scale);
        self.samples[k].accel.map(|c| f64::from(c) * s)
    }
    fn flagged(&self, i: usize) -> Vec<usize> {
        (0..self.samples.len())
            .filter(|&k| self.samples[k].status.gyro_saturated(i))
            .collect()
    }
    fn t_s(&self, k: usize) -> f64 {
        f64::from(self.samples[k].t_us.wrapping_sub(self.samples[0].t_us)) * 1e-6
    }
}

/// The test signal, rad/s: smooth, different on each axis, nowhere periodic in 5 ms.
fn rate(t: f64) -> [f64; 3] {
    [
        0.5 * (2.0 * std::f64::consts::PI * 1.3 * t).sin(),
        0.3 * (2.0 * std::f64::consts::PI * 0.7 * t).cos(),
        0.1 * t - 0.05,
    ]
}

/// Bound of |f''| over the signal, for the interpolation error `h^2 |f''| / 8`.
const RATE_CURVATURE: f64 =
    0.5 * (2.0 * std::f64::consts::PI * 1.3) * (2.0 * std::f64::consts::PI * 1.3);

fn accel(t: f64) -> [f64; 3] {
    [0.2 * t, -0.1, 9.81 + 0.05 * (3.0 * t).sin()]
}

fn assert_close(got: [f64; 3], want: [f64; 3], tol: f64, what: &str) {
    for a in 0..3 {
        assert!(
            (got[a] - want[a]).abs() <= tol,
            "{what} axis {a}: {} vs {} (tol {tol:e})",
            got[a],
            want[a]
        );
    }
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn write_gz(path: &Path, text: &str) {
    let f = std::fs::File::create(path).unwrap();
    let mut z = flate2::write::GzEncoder::new(f, flate2::Compression::default());
    z.write_all(text.as_bytes()).unwrap();
    z.finish().unwrap();
}

/// One unit at `hz`, rows k in `0..n` minus `drop`, time `t0 + k / hz`.
fn rows(t0: f64, hz: f64, n: usize, drop: &[usize]) -> Vec<(f64, [f64; 3], [f64; 3])> {
    (0..n)
        .filter(|k| !drop.contains(k))
        .map(|k| {
            let t = t0 + k as f64 / hz;
            (t, rate(t), accel(t))
        })
        .collect()
}

fn csv(rows: &[(f64, [f64; 3], [f64; 3])]) -> String {
    let mut s = String::from("t,gx,gy,gz,ax,ay,az\n");
    for (t, g, a) in rows {
        s.push_str(&format!(
            "{t:.9},{:.12},{:.12},{:.12},{:.12},{:.12},{:.12}\n",
            g[0], g[1], g[2], a[0], a[1], a[2]
        ));
    }
    s
}

const STD_ARGS: [&str; 8] = [
    "--time-col",
    "t",
    "--gyro-cols",
    "gx,gy,gz",
    "--gyro-unit",
    "rad/s",
    "--accel-cols",
    "ax,ay,az",
];

#[test]
fn every_csv_dialect_and_unit_reads_the_same_numbers() {
    let d = tmp("dialects");
    let hz = 100.0;
    let data = rows(0.0, hz, 60, &[]);
    // a: comma, names, s, rad/s, m/s2, comments, trailing delimiters, gzip
    let mut a = String::from("# exported by a vendor app\nt,gx,gy,gz,ax,ay,az,\n");
    for (t, g, x) in &data {
        a.push_str(&format!(
            "{t}, {}, {}, {}, {}, {}, {},\n",
            g[0], g[1], g[2], x[0], x[1], x[2]
        ));
        if *t == 0.2 {
            a.push_str("# a comment between rows\n");
        }
    }
    write_gz(&d.join("a.csv.gz"), &a);
    // b: tab, no header, indices, ms, deg/s, g
    let mut b = String::new();
    for (t, g, x) in &data {
        b.push_str(&format!(
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
            t * 1e3,
            g[0] / DEG,
            g[1] / DEG,
            g[2] / DEG,
            x[0] / 9.80665,
            x[1] / 9.80665,
            x[2] / 9.80665
        ));
    }
    write(&d.join("b.tsv"), &b);
    // c: semicolon, header, us, CRLF
    let mut c = String::from("time_us;wx;wy;wz;fx;fy;fz\r\n");
    for (t, g, x) in &data {
        c.push_str(&format!(
            "{};{};{};{};{};{};{}\r\n",
            (t * 1e6).round(),
            g[0],
            g[1],
            g[2],
            x[0],
            x[1],
            x[2]
        ));
    }
    write(&d.join("c.csv"), &c);
    // d: whitespace, ns, blank lines, columns in another order
    let mut w = String::from("  gz   gy gx  t_ns ax ay az\n\n");
    for (t, g, x) in &data {
        w.push_str(&format!(
            "  {}   {} {}  {} {} {} {}  \n\n",
            g[2],
            g[1],
            g[0],
            (t * 1e9).round(),
            x[0],
            x[1],
            x[2]
        ));
    }
    write(&d.join("d.txt"), &w);
    // e: no time column, --rate
    let mut e = String::new();
    for (_, g, x) in &data {
        e.push_str(&format!(
            "{},{},{},{},{},{}\n",
            g[0], g[1], g[2], x[0], x[1], x[2]
        ));
    }
    write(&d.join("e.csv"), &e);

    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("a.csv.gz", STD_ARGS.to_vec()),
        (
            "b.tsv",
            vec![
                "--time-col",
                "1",
                "--time-unit",
                "ms",
                "--gyro-cols",
                "2,3,4",
                "--gyro-unit",
                "deg/s",
                "--accel-cols",
                "5,6,7",
                "--accel-unit",
                "g",
            ],
        ),
        (
            "c.csv",
            vec![
                "--time-col",
                "time_us",
                "--time-unit",
                "us",
                "--gyro-cols",
                "wx,wy,wz",
                "--gyro-unit",
                "rad/s",
                "--accel-cols",
                "fx,fy,fz",
            ],
        ),
        (
            "d.txt",
            vec![
                "--time-col",
                "t_ns",
                "--time-unit",
                "ns",
                "--gyro-cols",
                "gx,gy,gz",
                "--gyro-unit",
                "rad/s",
                "--accel-cols",
                "ax,ay,az",
                "--delimiter",
                "whitespace",
            ],
        ),
        (
            "e.csv",
            vec![
                "--rate",
                "100",
                "--gyro-cols",
                "1,2,3",
                "--gyro-unit",
                "rad/s",
                "--accel-cols",
                "4,5,6",
            ],
        ),
    ];
    for (file, args) in cases {
        let out = format!("{file}.bin");
        let mut a = vec!["--out", out.as_str()];
        a.extend(args);
        a.push(file);
        let (v, _) = import_ok(&d, &a);
        let dump = decode(&d.join(&out));
        assert_eq!(dump.samples.len(), 60, "{file}");
        assert_eq!(v["units"][0]["rows"]["bad"], 0, "{file}");
        assert_eq!(v["grid"]["rate_hz"], 100.0, "{file}");
        let gs = f64::from(dump.desc.gyro_scale[0]);
        let asc = f64::from(dump.desc.accel_scale);
        for k in 0..60 {
            let t = k as f64 / hz;
            assert!((dump.t_s(k) - t).abs() < 1e-6, "{file}: t {k}");
            assert_close(
                dump.gyro(k, 0),
                rate(t),
                0.5 * gs + 1e-9,
                &format!("{file} gyro {k}"),
            );
            assert_close(
                dump.accel(k),
                accel(t),
                0.5 * asc + 1e-9,
                &format!("{file} accel {k}"),
            );
            assert_eq!(dump.samples[k].status.0, 0, "{file}: status {k}");
        }
        // the metadata file beside the dump names the source and its hash
        let meta = std::fs::read_to_string(d.join(format!("{file}.meta.toml"))).unwrap();
        let m: toml::Table = meta.parse().unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(m["sources"][0]["path"].as_str(), Some(file));
        assert_eq!(m["sources"][0]["sha256"].as_str().map(str::len), Some(64));
    }
}

#[test]
fn one_file_with_several_triads_per_row_is_one_unit_per_group() {
    let d = tmp("groups");
    let mut s = String::from("t;g1x;g1y;g1z;g2x;g2y;g2z\n");
    for k in 0..40 {
        let t = k as f64 * 0.005;
        let g = rate(t);
        s.push_str(&format!(
            "{t};{};{};{};{};{};{}\n",
            g[0],
            g[1],
            g[2],
            -g[0],
            -g[1],
            2.0 * g[2]
        ));
    }
    write(&d.join("two.csv"), &s);
    let (v, _) = import_ok(
        &d,
        &[
            "--out",
            "two.bin",
            "--time-col",
            "t",
            "--gyro-cols",
            "g1x,g1y,g1z",
            "--gyro-cols",
            "g2x,g2y,g2z",
            "--gyro-unit",
            "rad/s",
            "two.csv",
        ],
    );
    assert_eq!(v["units"].as_array().unwrap().len(), 2);
    assert_eq!(v["units"][1]["label"], "two.csv group 2");
    let dump = decode(&d.join("two.bin"));
    assert_eq!(dump.desc.n_gyros, 2);
    assert_eq!(dump.desc.accel_scale, 0.0, "no accelerometer: scale 0");
    for k in 0..40 {
        let g = rate(k as f64 * 0.005);
        let tol = 0.5 * f64::from(dump.desc.gyro_scale[1]) + 1e-9;
        assert_close(dump.gyro(k, 1), [-g[0], -g[1], 2.0 * g[2]], tol, "group 2");
    }
}

#[test]
fn clocks_started_apart_with_dropped_samples_are_aligned() {
    let d = tmp("align");
    let hz = 200.0;
    // unit 1 from t = 0; unit 2 from t = 0.1025 s on the same clock (half a period off
    // unit 1's grid), with samples 50, 51 and 120 lost
    write(&d.join("u1.csv"), &csv(&rows(0.0, hz, 400, &[])));
    write(
        &d.join("u2.csv"),
        &csv(&rows(0.1025, hz, 300, &[50, 51, 120])),
    );
    let mut a = vec!["--out", "shared.bin"];
    a.extend(STD_ARGS);
    a.extend(["u1.csv", "u2.csv"]);
    let (v, _) = import_ok(&d, &a);
    let dump = decode(&d.join("shared.bin"));
    // the overlap starts with unit 2 and ends with it (0.1025 + 299 / 200 = 1.5975 s)
    assert!(
        (v["grid"]["t0_s"].as_f64().unwrap() - 0.1025).abs() < 1e-9,
        "{}",
        v["grid"]
    );
    assert_eq!(dump.samples.len(), 300);
    let u = &v["units"];
    assert!((u[0]["alignment"]["first_s"].as_f64().unwrap() + 0.1025).abs() < 1e-9);
    assert!((u[0]["alignment"]["white_variance_factor"].as_f64().unwrap() - 0.5).abs() < 1e-6);
    assert_eq!(
        u[1]["alignment"]["white_variance_factor"].as_f64().unwrap(),
        1.0
    );
    // unit 1's rows 0 .. 19 (before 0.1 s) and 321 .. 399 (after 1.6 s) are outside the
    // overlap; rows 20 .. 320 bracket grid points
    assert_eq!(u[0]["alignment"]["outside_overlap"], 20 + 79);
    assert_eq!(u[0]["alignment"]["samples_used"], 301);
    assert_eq!(u[1]["alignment"]["gaps"], 2);
    assert_eq!(
        dump.flagged(1),
        vec![50, 51, 120],
        "unit 2 flagged where it lost samples"
    );
    assert!(dump.flagged(0).is_empty());
    let h = 1.0 / hz;
    let interp = h * h * RATE_CURVATURE / 8.0;
    for k in 0..300 {
        let t = 0.1025 + k as f64 * h;
        assert!((dump.t_s(k) - k as f64 * h).abs() < 1e-6);
        let tol0 = 0.5 * f64::from(dump.desc.gyro_scale[0]) + interp + 1e-9;
        assert_close(dump.gyro(k, 0), rate(t), tol0, &format!("unit 1 at {k}"));
        if !dump.flagged(1).contains(&k) {
            let tol1 = 0.5 * f64::from(dump.desc.gyro_scale[1]) + 1e-9;
            assert_close(dump.gyro(k, 1), rate(t), tol1, &format!("unit 2 at {k}"));
        } else {
            assert_eq!(dump.samples[k].gyro[1], [0; 3]);
        }
    }
    // a one-sample misalignment would be far outside those tolerances: the check bites
    assert!((rate(0.1025)[0] - rate(0.1075)[0]).abs() > 100.0 * interp);

    // the same unit 2 on a clock of its own (starting at 0), given its offset
    let own: Vec<_> = rows(0.1025, hz, 300, &[50, 51, 120])
        .into_iter()
        .map(|(t, g, a)| (t - 0.1025, g, a))
        .collect();
    write(&d.join("u2own.csv"), &csv(&own));
    let mut a = vec!["--out", "offset.bin", "--offset-s", "0,0.1025"];
    a.extend(STD_ARGS);
    a.extend(["u1.csv", "u2own.csv"]);
    let (v2, _) = import_ok(&d, &a);
    let dump2 = decode(&d.join("offset.bin"));
    assert_eq!(v2["units"][1]["alignment"]["offset_s"], 0.1025);
    assert_eq!(dump2.samples.len(), 300);
    for k in 0..300 {
        assert_eq!(
            dump2.samples[k].gyro[..2],
            dump.samples[k].gyro[..2],
            "sample {k}"
        );
        assert_eq!(dump2.samples[k].status, dump.samples[k].status);
    }
    // without the offset the logs overlap at the wrong place: the values disagree
    let mut a = vec!["--out", "nooffset.bin"];
    a.extend(STD_ARGS);
    a.extend(["u1.csv", "u2own.csv"]);
    import_ok(&d, &a);
    let dump3 = decode(&d.join("nooffset.bin"));
    assert!((0..280).any(|k| (dump3.gyro(k, 0)[0] - dump3.gyro(k, 1)[0]).abs() > 0.01));
}

#[test]
fn a_unit_that_stops_early_ends_the_overlap_or_is_flagged_in_the_union() {
    let d = tmp("early");
    write(&d.join("long.csv"), &csv(&rows(0.0, 200.0, 400, &[])));
    write(&d.join("short.csv"), &csv(&rows(0.0, 200.0, 201, &[])));
    let mut a = vec!["--out", "overlap.bin"];
    a.extend(STD_ARGS);
    a.extend(["long.csv", "short.csv"]);
    let (v, _) = import_ok(&d, &a);
    assert_eq!(v["grid"]["samples"], 201);
    assert_eq!(v["units"][0]["alignment"]["outside_overlap"], 199);
    assert_eq!(v["units"][0]["alignment"]["samples_used"], 201);
    assert_eq!(v["rows"]["outside_overlap"], 199);
    let dump = decode(&d.join("overlap.bin"));
    assert_eq!(dump.samples.len(), 201);
    assert!(dump.flagged(1).is_empty());

    let mut a = vec!["--out", "union.bin", "--span", "union"];
    a.extend(STD_ARGS);
    a.extend(["long.csv", "short.csv"]);
    let (v, _) = import_ok(&d, &a);
    assert_eq!(v["grid"]["samples"], 400);
    assert_eq!(v["units"][1]["alignment"]["grid_outside"], 199);
    assert_eq!(v["units"][1]["flagged_samples"], 199);
    let dump = decode(&d.join("union.bin"));
    assert_eq!(dump.flagged(1), (201..400).collect::<Vec<_>>());
    // the accelerometer average falls back to the unit that still has data
    assert!((201..400).all(|k| !dump.samples[k].status.accel_saturated()));
    assert_eq!(v["accel"]["from"], "average of units 1, 2");
}

#[test]
fn nan_and_text_rows_are_flagged_with_file_and_line_and_strict_refuses_them() {
    let d = tmp("bad");
    let good = csv(&rows(0.0, 200.0, 100, &[]));
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    // file lines are 1-based and line 1 is the header: data row k is line k + 2
    lines[4] = "0.015,NaN,0.1,0.2,0,0,9.8".into(); // line 5
    lines[8] = "0.035,0.1,abc,0.2,0,0,9.8".into(); // line 9
    lines[11] = "0.05,0.1".into(); // line 12: short
    lines[20] = "0.095,0.1,0.2,Infinity,0,0,9.8".into(); // line 21
    write(&d.join("bad.csv"), &(lines.join("\n") + "\n"));
    write(&d.join("ok.csv"), &good);
    let mut a = vec!["--out", "bad.bin"];
    a.extend(STD_ARGS);
    a.extend(["ok.csv", "bad.csv"]);
    let (v, err) = import_ok(&d, &a);
    for line in [5, 9, 12, 21] {
        assert!(
            err.contains(&format!("bad.csv: line {line}: ")),
            "line {line}: {err}"
        );
    }
    assert!(err.contains("gx (column 2) is NaN"), "{err}");
    assert!(
        err.contains("gy (column 3) is \"abc\", not a number"),
        "{err}"
    );
    assert!(err.contains("short row"), "{err}");
    let u = &v["units"][1];
    assert_eq!(u["rows"]["bad"], 4);
    assert_eq!(u["rows"]["rows"], 100);
    assert_eq!(v["rows"]["flagged"], 4);
    let dump = decode(&d.join("bad.bin"));
    // each bad row leaves a two-period interval: that grid point is flagged, no other
    assert_eq!(dump.flagged(1), vec![3, 7, 10, 19]);
    assert!(dump.flagged(0).is_empty());
    assert_eq!(u["flagged_samples"], 4);

    let mut a = vec!["--out", "strict.bin", "--strict"];
    a.extend(STD_ARGS);
    a.extend(["ok.csv", "bad.csv"]);
    let o = run(&d, &a);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("bad.csv: line 5: gx (column 2) is NaN (--strict)"),
        "{err}"
    );
    assert!(
        !d.join("strict.bin").exists(),
        "no dump after a refused import"
    );
}

#[test]
fn usage_errors_exit_2_and_name_the_option_or_column() {
    let d = tmp("usage");
    write(&d.join("u.csv"), &csv(&rows(0.0, 100.0, 10, &[])));
    let o = run(
        &d,
        &[
            "--out",
            "x.bin",
            "--time-col",
            "t",
            "--gyro-cols",
            "gx,gy,nope",
            "--gyro-unit",
            "rad/s",
            "u.csv",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("u.csv: no column \"nope\"; the header has t, gx, gy, gz, ax, ay, az"),
        "{err}"
    );
    let o = run(
        &d,
        &[
            "--out",
            "x.bin",
            "--time-col",
            "t",
            "--gyro-cols",
            "gx,gy,gz",
            "--gyro-unit",
            "rpm",
            "u.csv",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--gyro-unit: rpm"));
    let mut a = vec!["--out", "x.bin"];
    a.extend(STD_ARGS);
    a.push("u.csv");
    import_ok(&d, &a);
    let o = run(&d, &a);
    assert_eq!(
        o.status.code(),
        Some(2),
        "an existing dump is not overwritten without --force"
    );
}

#[test]
fn a_fixed_resolution_flags_and_counts_saturation() {
    let d = tmp("sat");
    let mut s = String::from("t,x,y,z\n");
    for k in 0..100 {
        let v = if (40..45).contains(&k) { 500.0 } else { 10.0 };
        s.push_str(&format!("{},{v},0,0\n", k as f64 * 0.01));
    }
    write(&d.join("s.csv"), &s);
    // 0.01 deg/s per count: full scale 327.67 deg/s
    let (v, _) = import_ok(
        &d,
        &[
            "--out",
            "s.bin",
            "--time-col",
            "t",
            "--gyro-cols",
            "x,y,z",
            "--gyro-unit",
            "deg/s",
            "--gyro-lsb",
            "0.01",
            "s.csv",
        ],
    );
    let dump = decode(&d.join("s.bin"));
    assert_eq!(dump.flagged(0), vec![40, 41, 42, 43, 44]);
    assert_eq!(dump.samples[42].gyro[0], [32767, 0, 0]);
    assert_eq!(dump.samples[10].gyro[0][0], 1000);
    assert_eq!(v["units"][0]["gyro_scale"]["saturated"], 5);
    let q = v["units"][0]["gyro_scale"]["quantisation_std"]
        .as_f64()
        .unwrap();
    assert!((q - 0.01 * DEG / 12f64.sqrt()).abs() < 1e-9, "{q}");
}

fn board_config(dir: &Path, n: usize, rate: f64, attitude: bool) -> Config {
    let text =
        format!(
        "[board]\nn_gyros = {n}\nnominal_rate_hz = {rate}\n\n[fusion]\narw_deg_per_sqrt_h = 0.3\n\
         rrw_deg_per_h_per_sqrt_h = 3.0\nrho_n = 0.0\nrho_b = 0.0\nbandwidth_hz = 10.0\n{}",
        if attitude { "\n[attitude]\ntriad_averaging_s = 0.5\n" } else { "" }
    );
    let p = dir.join("board.toml");
    write(&p, &text);
    Config::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The consumers (process.rs, the estimators, the attitude level) see an absent
/// accelerometer and magnetometer as absent, and a flagged gyro as not valid.
#[test]
fn absent_sensors_and_flagged_gyros_reach_the_consumers_as_such() {
    let d = tmp("consumers");
    write(&d.join("u1.csv"), &csv(&rows(0.0, 200.0, 400, &[])));
    write(&d.join("u2.csv"), &csv(&rows(0.0, 200.0, 400, &[100])));
    let (v, _) = import_ok(
        &d,
        &[
            "--out",
            "g.bin",
            "--time-col",
            "t",
            "--gyro-cols",
            "gx,gy,gz",
            "--gyro-unit",
            "rad/s",
            "u1.csv",
            "u2.csv",
        ],
    );
    assert_eq!(v["accel"]["from"], "absent");
    assert_eq!(v["mag"]["from"], "absent");
    let dump = decode(&d.join("g.bin"));
    assert_eq!((dump.desc.accel_scale, dump.desc.mag_scale), (0.0, 0.0));
    // a descriptor at least once per second of board time
    assert_eq!(dump.descriptors, 2);
    let cfg = board_config(&d, 2, 200.0, true);
    let mut p = Processor::new(&cfg.board).unwrap();
    let mut n = 0;
    let bytes = std::fs::read(d.join("g.bin")).unwrap();
    Decoder::new().feed_all(&bytes, |f| {
        let rx = RxFrame {
            frame: f.unwrap(),
            host_ns: 0,
            offset: 0,
            source: 0,
        };
        if let Some(s) = p.process(&rx).sample {
            assert!(
                s.accel_m_s2.iter().all(|v| v.is_nan()),
                "accel absent, not zero"
            );
            assert!(!s.mag_fresh);
            assert_eq!(s.is_valid(1), n != 100, "sample {n}");
            assert!(s.is_valid(0));
            n += 1;
        }
    });
    assert_eq!(n, 400);
    // and through the whole pipeline: the average at the flagged sample is unit 1's
    // alone, and the attitude level knows the accelerometer is absent: a reading of zero
    // would be rejected on its norm (ACCEL_REJECTED_NORM, bit 0) or by chi^2 (bit 1); an
    // absent one either keeps the filter uninitialised or starts it with the tilt
    // declared unobservable (TILT_UNOBSERVABLE, bit 12)
    let out = d.join("g.csv");
    pipeline::replay(
        &cfg,
        &d.join("g.bin"),
        Pacing::Fast,
        Chunking::Fixed(4096),
        &OutputOptions {
            csv: Some(out.clone()),
            log_seconds: false,
            ..Default::default()
        },
    )
    .unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (nv, qw, fl) = (col("n_valid"), col("qw"), col("att_flags"));
    for (k, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f[nv], if k == 100 { "1" } else { "2" }, "row {k}");
        let flags: u32 = f[fl].parse().unwrap();
        assert_eq!(
            flags & 0b11,
            0,
            "row {k}: an accelerometer reading was judged"
        );
        assert!(
            f[qw] == "NaN" || flags & (1 << 12) != 0,
            "row {k}: attitude {} with flags {flags:#x}: tilt claimed without an accelerometer",
            f[qw]
        );
    }
}

/// Writes an MCAP bag of two `sensor_msgs/msg/Imu` topics with the Python `mcap` +
/// `mcap-ros2-support` packages (an encoder independent of ours), and the values it
/// wrote as CSV (topic, stamp ns, gyro, accel).
const MCAP_WRITER: &str = r#"
import math, sys
from mcap_ros2.writer import Writer
DEF = """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""
bag, truth = sys.argv[1], sys.argv[2]
epoch = 1_734_500_000_123_000_000
rows = []
with open(bag, "wb") as f:
    w = Writer(f)
    s = w.register_msgdef("sensor_msgs/msg/Imu", DEF)
    msgs = []
    for topic, start_ns, n, acc in (("/imu/a", 0, 200, True), ("/imu/b", 50_000_000, 150, False)):
        for k in range(n):
            ns = epoch + start_ns + k * 10_000_000
            t = (start_ns + k * 10_000_000) * 1e-9
            g = (0.4 * math.sin(2 * math.pi * 0.9 * t), -0.25 + 0.1 * t, 0.05 * math.cos(5 * t))
            if topic == "/imu/b":
                g = (g[0] + 0.01, g[1], -g[2])
            a = (0.1, -0.2 * t, 9.81) if acc else (0.0, 0.0, 0.0)
            cov = [0.0] * 9 if acc else [-1.0] + [0.0] * 8
            msgs.append((ns, topic, {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": topic[1:]},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [-1.0] + [0.0] * 8,
                "angular_velocity": {"x": g[0], "y": g[1], "z": g[2]},
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": {"x": a[0], "y": a[1], "z": a[2]},
                "linear_acceleration_covariance": cov,
            }))
            rows.append("%s,%d,%r,%r,%r,%r,%r,%r" % (topic, ns, g[0], g[1], g[2], a[0], a[1], a[2]))
    for ns, topic, m in sorted(msgs, key=lambda x: x[0]):
        w.write_message(topic=topic, schema=s, message=m, log_time=ns, publish_time=ns)
    w.finish()
open(truth, "w").write("\n".join(rows) + "\n")
"#;

#[test]
fn an_mcap_bag_from_an_independent_encoder_reads_back_to_the_same_numbers() {
    let Some(py) = crate::common::mcap_python() else {
        return;
    };
    let d = tmp("mcap");
    let o = Command::new(&py)
        .args(["-c", MCAP_WRITER])
        .arg(d.join("imu.mcap"))
        .arg(d.join("truth.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (v, _) = import_ok(
        &d,
        &[
            "--out", "bag.bin", "--mcap", "imu.mcap", "--topic", "/imu/a", "--topic", "/imu/b",
        ],
    );
    assert_eq!(v["units"][1]["mapping"]["frame_id"], "imu/b");
    // /imu/b says it has no acceleration (covariance[0] = -1): unit 1's is used
    assert_eq!(v["accel"]["from"], "unit 1");
    let dump = decode(&d.join("bag.bin"));
    // the overlap: /imu/b's 150 messages from 50 ms, /imu/a to 1.99 s
    assert_eq!(dump.samples.len(), 150);
    assert_eq!(v["grid"]["rate_hz"], 100.0);
    let truth = std::fs::read_to_string(d.join("truth.csv")).unwrap();
    let mut want: std::collections::HashMap<(String, i64), ([f64; 3], [f64; 3])> =
        Default::default();
    for l in truth.lines() {
        let f: Vec<&str> = l.split(',').collect();
        let n = |i: usize| f[i].parse::<f64>().unwrap();
        want.insert(
            (f[0].to_string(), f[1].parse().unwrap()),
            ([n(2), n(3), n(4)], [n(5), n(6), n(7)]),
        );
    }
    let epoch: i64 = 1_734_500_000_123_000_000;
    for k in 0..150 {
        let ns = epoch + 50_000_000 + k as i64 * 10_000_000;
        for (i, topic) in ["/imu/a", "/imu/b"].iter().enumerate() {
            let (g, a) = want[&(topic.to_string(), ns)];
            let tol = 0.5 * f64::from(dump.desc.gyro_scale[i]) + 1e-9;
            assert_close(dump.gyro(k, i), g, tol, &format!("{topic} message at {ns}"));
            if i == 0 {
                let tol = 0.5 * f64::from(dump.desc.accel_scale) + 1e-9;
                assert_close(dump.accel(k), a, tol, &format!("{topic} accel at {ns}"));
            }
        }
        assert_eq!(dump.samples[k].status.0, 0);
    }
}

// ---- the real golden ------------------------------------------------------------------

const GOLDEN: &str = "quad_h1";

/// The replay CSV as checked in: every column, each number to 7 significant digits
/// (keeps the golden small; the full-precision replays are compared with each other).
fn reduce(csv: &str) -> String {
    let mut out = String::with_capacity(csv.len() / 2);
    for (i, line) in csv.lines().enumerate() {
        if i == 0 {
            out.push_str(line);
        } else {
            let f: Vec<String> = line
                .split(',')
                .map(|x| match x.parse::<f64>() {
                    Ok(v) if v.is_finite() && v.fract() != 0.0 => format!("{v:.6e}"),
                    _ => x.to_string(),
                })
                .collect();
            out.push_str(&f.join(","));
        }
        out.push('\n');
    }
    out
}

#[test]
fn real_golden_replays_the_same_whatever_the_chunking() {
    let d = tmp("golden");
    let cfg = Config::load(&root().join(format!("tests/data/{GOLDEN}.toml"))).unwrap();
    let dump = root().join(format!("tests/data/{GOLDEN}.bin"));
    let whole =
        crate::common::replay_csv(&cfg, &dump, Chunking::Fixed(1 << 20), &d.join("whole.csv"));
    let bytewise = crate::common::replay_csv(&cfg, &dump, Chunking::Fixed(1), &d.join("byte.csv"));
    let random = crate::common::replay_csv(
        &cfg,
        &dump,
        Chunking::Random { seed: 12, max: 300 },
        &d.join("random.csv"),
    );
    assert!(whole == bytewise, "byte-by-byte replay differs");
    assert!(whole == random, "random-chunk replay differs");
    let got = reduce(&whole);
    let golden = root().join(format!("tests/golden/{GOLDEN}.csv"));
    if crate::common::check_golden(&golden, &got, GOLDEN) {
        return;
    }
    // 10 s at 120 Hz
    assert_eq!(got.lines().count(), 1201);
}

#[test]
fn real_golden_metadata_matches_its_dump() {
    let meta: toml::Table =
        std::fs::read_to_string(root().join(format!("tests/data/{GOLDEN}.meta.toml")))
            .unwrap()
            .parse()
            .unwrap();
    let dump = root().join(format!("tests/data/{GOLDEN}.bin"));
    let bytes = std::fs::read(&dump).unwrap();
    assert_eq!(meta["dump"]["bytes"].as_integer(), Some(bytes.len() as i64));
    let d = decode(&dump);
    assert_eq!(
        meta["dump"]["samples"].as_integer(),
        Some(d.samples.len() as i64)
    );
    assert_eq!(d.samples.len(), 1200);
    assert_eq!(d.desc.n_gyros, 4);
    assert_eq!(d.desc.sample_rate_mhz, 120_000);
    let sha = {
        use sha2::Digest as _;
        let h = sha2::Sha256::digest(&bytes);
        h.iter().map(|b| format!("{b:02x}")).collect::<String>()
    };
    assert_eq!(meta["dump"]["sha256"].as_str(), Some(sha.as_str()));
}

/// `VGYRO_GYRO_DATA_DIR`: the `gyro/` folder holding the ANSFL data sets (or one of them).
fn data_dir(set: &str, probe: &str) -> Option<PathBuf> {
    let Some(root) = std::env::var_os("VGYRO_GYRO_DATA_DIR") else {
        assert!(
            std::env::var_os("CI").is_none(),
            "VGYRO_GYRO_DATA_DIR is not set under CI: point it at shared/data/gyro"
        );
        eprintln!("skipping: set VGYRO_GYRO_DATA_DIR to shared/data/gyro to run it");
        return None;
    };
    let root = PathBuf::from(root);
    let nested = root.join(set);
    let dir = if nested.is_dir() { nested } else { root };
    assert!(dir.join(probe).is_file(), "{}: no {probe}", dir.display());
    Some(dir)
}

/// The checked-in golden dump is what `vgyro import` makes of the flight today, byte
/// for byte, with the same metadata (the command in it is the one that made it).
#[test]
fn real_golden_is_reimported_byte_for_byte() {
    let Some(dir) = data_dir("ansfl_quadrotor_mimu", "horizontal_path_1/IMU_1.csv.gz") else {
        return;
    };
    let flight = dir.join("horizontal_path_1");
    let meta =
        std::fs::read_to_string(root().join(format!("tests/data/{GOLDEN}.meta.toml"))).unwrap();
    let m: toml::Table = meta.parse().unwrap();
    let command = m["command"].as_str().unwrap();
    let args: Vec<&str> = command.split(' ').collect();
    assert_eq!(args[..2], ["vgyro", "import"], "{command}");
    let d = tmp("reimport");
    let out = d.join(format!("{GOLDEN}.bin"));
    let mut a: Vec<String> = args[2..].iter().map(|s| s.to_string()).collect();
    let at = a.iter().position(|x| x == "--out").unwrap();
    a[at + 1] = out.display().to_string();
    let o = Command::new(BIN)
        .current_dir(&flight)
        .arg("import")
        .args(&a)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = std::fs::read(root().join(format!("tests/data/{GOLDEN}.bin"))).unwrap();
    assert!(
        std::fs::read(&out).unwrap() == want,
        "the import of the flight changed: re-bless (tests/data/README.md)"
    );
    assert_eq!(
        std::fs::read_to_string(d.join(format!("{GOLDEN}.meta.toml"))).unwrap(),
        meta
    );
}

/// ARW per channel, deg/sqrt(h), from `vgyro allan --json` output.
fn arw(v: &Value) -> Vec<f64> {
    v["channels"]
        .as_array()
        .unwrap_or_else(|| panic!("{v}"))
        .iter()
        .map(|c| {
            c.pointer("/fit/arw/deg_per_sqrt_h/value")
                .and_then(Value::as_f64)
                .unwrap_or_else(|| panic!("no ARW for {}", c["name"]))
        })
        .collect()
}

/// The 10 static Xsens DOT units imported into one dump: `vgyro allan` on the dump gives
/// each unit the ARW that `vgyro allan` finds on its CSV file (as tests/integration/ansfl.rs does).
#[test]
fn xsens_static_array_imported_keeps_each_units_arw() {
    let Some(dir) = data_dir("ansfl_xsens_dot_array", "x_stat_1.csv.gz") else {
        return;
    };
    let d = tmp("xsens");
    let files: Vec<PathBuf> = (1..=10)
        .map(|i| dir.join(format!("x_stat_{i}.csv.gz")))
        .collect();
    let out = d.join("xsens.bin");
    let o = Command::new(BIN)
        .arg("import")
        .args(["--out"])
        .arg(&out)
        .args([
            "--time-col",
            "Time",
            "--skip-rows",
            "1",
            "--gyro-cols",
            "w_x,w_y,w_z",
        ])
        .args([
            "--gyro-unit",
            "deg/s",
            "--accel-cols",
            "f_x,f_y,f_z",
            "--json",
        ])
        .args(&files)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("x_stat_1.csv.gz: line 13003: "),
        "the corrupt row: {err}"
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["units"][0]["rows"]["bad"], 1);
    // the files share one time grid: no interpolation, nothing between grid points
    for u in v["units"].as_array().unwrap() {
        assert_eq!(
            u["alignment"]["white_variance_factor"].as_f64(),
            Some(1.0),
            "{}",
            u["label"]
        );
    }
    let cfg = d.join("xsens.toml");
    write(&cfg, "[board]\nn_gyros = 10\nnominal_rate_hz = 120.0\n");
    let o = Command::new(BIN)
        .arg("allan")
        .arg(&out)
        .arg("--config")
        .arg(&cfg)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let from_dump = arw(&serde_json::from_slice(&o.stdout).unwrap());
    let o = Command::new(BIN)
        .arg("allan")
        .arg("--input")
        .args(&files)
        .args(["--column", "8,9,10", "--rate", "120", "--skip-rows", "2"])
        .args(["--scale", "0.017453292519943295", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let from_csv = arw(&serde_json::from_slice(&o.stdout).unwrap());
    assert_eq!(from_dump.len(), 30);
    assert_eq!(from_csv.len(), 30);
    let mut report = String::new();
    for (c, (a, b)) in from_dump.iter().zip(&from_csv).enumerate() {
        report.push_str(&format!(
            "unit {} {}: dump {a:.4} csv {b:.4}\n",
            c / 3 + 1,
            ["x", "y", "z"][c % 3]
        ));
        // the overlap is the shortest file (a few rows less than some units' own) and
        // the quantisation adds (lsb^2 / 12) / (noise^2) < 2 % of the variance
        assert!(
            (a / b - 1.0).abs() < 0.03,
            "channel {c}: ARW {a} from the dump, {b} from the CSV"
        );
    }
    eprintln!("ARW [deg/sqrt(h)] of the imported Xsens array against the CSV files:\n{report}");
}

#[test]
fn magnetometer_and_accelerometer_from_a_chosen_unit() {
    let d = tmp("mag");
    // two units, 100 Hz; unit 2 carries a magnetometer in milligauss (0.1 uT each) and its
    // own accelerometer; its row 30 is bad
    let mut a = String::from("t,gx,gy,gz,ax,ay,az\n");
    let mut b = String::from("t,gx,gy,gz,ax,ay,az,mx,my,mz\n");
    for k in 0..100 {
        let t = k as f64 * 0.01;
        let g = rate(t);
        a.push_str(&format!("{t},{},{},{},1,2,3\n", g[0], g[1], g[2]));
        if k == 30 {
            b.push_str(&format!(
                "{t},{},{},{},-1,NaN,-3,NaN,0,0\n",
                g[0], g[1], g[2]
            ));
        } else {
            let m = [200.0 + k as f64, -50.0, 400.0 - 2.0 * k as f64];
            b.push_str(&format!(
                "{t},{},{},{},-1,-2,-3,{},{},{}\n",
                g[0], g[1], g[2], m[0], m[1], m[2]
            ));
        }
    }
    write(&d.join("a.csv"), &a);
    write(&d.join("b.csv"), &b);
    // (with one file per unit the column groups hold for every file: the magnetometer,
    // which only unit 2's file has, is checked on an import of that file alone)
    let mut args = vec!["--out", "acc.bin", "--accel-from", "2"];
    args.extend(STD_ARGS);
    args.extend(["a.csv", "b.csv"]);
    let (v, _) = import_ok(&d, &args);
    assert_eq!(v["accel"]["from"], "unit 2");
    let dump = decode(&d.join("acc.bin"));
    let tol = 0.5 * f64::from(dump.desc.accel_scale) + 1e-9;
    assert_close(
        dump.accel(0),
        [-1.0, -2.0, -3.0],
        tol,
        "unit 2's accelerometer",
    );
    // unit 2 has no reading at grid point 30: not usable there, counts 0
    assert!(dump.samples[30].status.accel_saturated());
    assert_eq!(dump.samples[30].accel, [0; 3]);
    assert!(!dump.samples[29].status.accel_saturated());

    let (v, _) = import_ok(
        &d,
        &[
            "--out",
            "mag.bin",
            "--time-col",
            "t",
            "--gyro-cols",
            "gx,gy,gz",
            "--gyro-unit",
            "rad/s",
            "--mag-cols",
            "mx,my,mz",
            "--mag-scale",
            "0.1",
            "b.csv",
        ],
    );
    assert_eq!(v["mag"]["from"], "unit 1");
    assert_eq!(v["mag"]["unusable_samples"], 1);
    let dump = decode(&d.join("mag.bin"));
    assert_eq!(dump.desc.accel_scale, 0.0);
    let ms = f64::from(dump.desc.mag_scale);
    assert!(ms > 0.0);
    for k in 0..100 {
        let s = &dump.samples[k];
        if k == 30 {
            assert!(!s.status.mag_fresh(), "no magnetometer sample at 30");
            assert_eq!(s.mag, dump.samples[29].mag, "the last sample repeats");
            continue;
        }
        assert!(s.status.mag_fresh(), "{k}");
        let m = s.mag.map(|c| f64::from(c) * ms);
        let want = [20.0 + 0.1 * k as f64, -5.0, 40.0 - 0.2 * k as f64];
        assert_close(m, want, 0.5 * ms + 1e-9, &format!("mag at {k}"));
    }
}
