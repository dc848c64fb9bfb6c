//! `vgyro allan --stream` against the in-memory path, end to end through the binary: the
//! same JSON (deviations, bounds and EDF to 1e-12 relative, identical tau, term counts and
//! noise IDs, the fit to 1e-9) on generated files (the project's one generator,
//! `vgyro::sim::rng::Stream`) of rate and angle data as CSV, gzipped CSV and f64le, a
//! simulated board dump with its noise report (correlations included), bad rows skipped
//! or rejected the same way, and the peak memory of a long streamed file.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde_json::Value;
use vgyro::sim::rng::Stream;

use super::allan_cli::{demo_dump, ok_json, run};

fn tmp(name: &str) -> PathBuf {
    super::common::tmpdir("allan-stream", name)
}

/// Three gyro axes at 100 Hz: bias, white noise and a rate random walk, rad/s.
fn gyro_rows(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut s = Stream::new(seed, 0);
    let mut walk = [0.0f64; 3];
    (0..n)
        .map(|_| {
            let mut r = [0.0; 3];
            for a in 0..3 {
                walk[a] += 2e-6 * s.normal();
                r[a] = 0.01 * (a as f64 + 1.0) + 0.02 * s.normal() + walk[a];
            }
            r
        })
        .collect()
}

/// The same rows integrated to angle (rad), with a leading zero row.
fn angle_rows(rate: &[[f64; 3]], dt: f64) -> Vec<[f64; 3]> {
    let mut x = [0.0f64; 3];
    let mut out = vec![x];
    for r in rate {
        for a in 0..3 {
            x[a] += dt * r[a];
        }
        out.push(x);
    }
    out
}

fn csv_text(rows: &[[f64; 3]]) -> String {
    let mut s = String::from("t,x,y,z\n");
    for (k, r) in rows.iter().enumerate() {
        s.push_str(&format!("{k},{:e},{:e},{:e}\n", r[0], r[1], r[2]));
    }
    s
}

fn write_f64le(path: &Path, rows: &[[f64; 3]]) {
    let mut bytes = Vec::with_capacity(24 * rows.len());
    for r in rows {
        for v in r {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn write_gz(path: &Path, text: &str) {
    let f = std::fs::File::create(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut gz = flate2::write::GzEncoder::new(f, flate2::Compression::fast());
    gz.write_all(text.as_bytes())
        .and_then(|_| gz.finish().map(|_| ()))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// Relative tolerance of a JSON number at `path` (a `/`-joined key path).
fn tolerance(path: &str) -> f64 {
    if path.contains("/fit") {
        1e-9
    } else if ["deviation", "ci_low", "ci_high", "edf"]
        .iter()
        .any(|k| path.contains(k))
    {
        1e-12
    } else {
        0.0
    }
}

/// `a` and `b` are the same document: equal structure and strings, numbers within
/// [`tolerance`]; returns the largest relative difference of the deviations seen.
fn same(a: &Value, b: &Value, path: &str, worst: &mut f64) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let (kx, ky): (Vec<_>, Vec<_>) = (x.keys().collect(), y.keys().collect());
            assert_eq!(kx, ky, "keys at {path}");
            for (k, v) in x {
                same(v, &y[k], &format!("{path}/{k}"), worst);
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "length at {path}");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                same(p, q, &format!("{path}/{i}"), worst);
            }
        }
        (Value::Number(p), Value::Number(q)) => {
            let (p, q) = (
                p.as_f64().unwrap_or(f64::NAN),
                q.as_f64().unwrap_or(f64::NAN),
            );
            let rel = if p == q {
                0.0
            } else {
                ((p - q) / q.abs().max(p.abs())).abs()
            };
            if path.contains("deviation") {
                *worst = worst.max(rel);
            }
            assert!(
                rel <= tolerance(path),
                "{path}: streamed {p} vs in memory {q} ({rel:e})"
            );
        }
        _ => assert_eq!(a, b, "at {path}"),
    }
}

/// Runs `args` in memory and streamed and checks they give the same document.
fn streamed_equals_in_memory(args: &[&str]) -> f64 {
    let mem: Vec<&str> = args.iter().copied().chain(["--no-stream"]).collect();
    let st: Vec<&str> = args.iter().copied().chain(["--stream"]).collect();
    let (a, b) = (ok_json(&st), ok_json(&mem));
    let mut worst = 0.0;
    same(&a, &b, "", &mut worst);
    assert!(
        a["deviation"].as_array().is_some_and(|d| d.len() > 5),
        "{a}"
    );
    worst
}

/// 700,000 rows: more than two 2^18-term blocks of the engine and, with --max-tau 40.96
/// (m = 4096), many window compactions; the noise ID at m = 1 and 2 reads its first
/// 2^18 points only.
const ROWS: usize = 700_000;

#[test]
fn streamed_equals_in_memory_for_rate_and_angle_csv_gz_and_f64le() {
    let dir = tmp("formats");
    let rate = gyro_rows(ROWS, 0xA11A);
    let angle = angle_rows(&rate, 0.01);
    let mut worst = 0.0f64;
    for (kind, rows) in [("rate", &rate), ("angle", &angle)] {
        let text = csv_text(rows);
        let csv = dir.join(format!("{kind}.csv"));
        std::fs::write(&csv, &text).unwrap_or_else(|e| panic!("{e}"));
        let gz = dir.join(format!("{kind}.csv.gz"));
        write_gz(&gz, &text);
        let bin = dir.join(format!("{kind}.f64"));
        write_f64le(&bin, rows);
        let common = ["--rate", "100", "--json", "--data-type", kind];
        for (file, extra) in [
            (&csv, &["--column", "2,3,4", "--skip-rows", "1"][..]),
            (&gz, &["--column", "3", "--skip-rows", "1"][..]),
            (
                &bin,
                &[
                    "--input-format",
                    "f64le",
                    "--f64-columns",
                    "3",
                    "--column",
                    "1,3",
                ][..],
            ),
        ] {
            let p = file.to_str().unwrap_or_default();
            for taus in [
                &["--max-tau", "40.96"][..],
                &[
                    "--max-tau",
                    "40.96",
                    "--deviation",
                    "ohdev",
                    "--taus",
                    "decade",
                ][..],
            ] {
                let mut args = vec!["--input", p];
                args.extend(common);
                args.extend(extra);
                args.extend(taus);
                worst = worst.max(streamed_equals_in_memory(&args));
            }
        }
    }
    // Without --max-tau: the default largest tau (2^21 samples) is above what 700,000
    // rows have, so every tau of the in-memory run is there, and so is its fit.
    let bin = dir.join("rate.f64");
    let p = bin.to_str().unwrap_or_default();
    worst = worst.max(streamed_equals_in_memory(&[
        "--input",
        p,
        "--rate",
        "100",
        "--json",
        "--input-format",
        "f64le",
        "--f64-columns",
        "3",
        "--column",
        "2",
    ]));
    eprintln!("largest relative deviation difference, streamed vs in memory: {worst:e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn streamed_dump_and_report_equal_in_memory() {
    let dir = tmp("dump");
    let (dump, demo) = demo_dump(&dir);
    let (d, c) = (
        dump.to_str().unwrap_or_default(),
        demo.to_str().unwrap_or_default(),
    );
    let reports = [dir.join("mem.toml"), dir.join("stream.toml")];
    let mut docs = Vec::new();
    for (report, mode) in reports.iter().zip(["--no-stream", "--stream"]) {
        let r = report.to_str().unwrap_or_default();
        docs.push(ok_json(&[d, "--config", c, "--json", "--report", r, mode]));
    }
    let mut worst = 0.0;
    same(&docs[1], &docs[0], "", &mut worst);
    assert_eq!(docs[0]["channels"].as_array().map(Vec::len), Some(9));
    // The reports: the same keys, the numbers (fit means, correlation matrices) to 1e-9.
    let read = |p: &PathBuf| -> toml::Value {
        let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    };
    let (mem, st) = (read(&reports[0]), read(&reports[1]));
    let (mem, st) = (
        serde_json::to_value(mem).unwrap_or_default(),
        serde_json::to_value(st).unwrap_or_default(),
    );
    same(&st, &mem, "/fit", &mut worst);
    let r_corr = &st["fusion"]["r_corr"];
    assert!(
        r_corr.as_array().is_some_and(|r| r.len() == 3),
        "no 3x3 r_corr in {st}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn streamed_bad_rows_are_skipped_or_rejected_as_in_memory() {
    let dir = tmp("bad");
    let path = dir.join("bad.txt");
    let mut g = Stream::new(7, 0);
    let mut s = String::from("# comment line\n");
    // Bad rows at the start, in the middle (past the first streamed block: 2^17 rows for
    // three columns) and near the end.
    for k in 0..300_000 {
        match k {
            10 => s.push_str("0.1 abc 1 1\n"),
            150_000 => s.push_str("0.2 NaN 1 1\n"),
            299_990 => s.push_str("0.3\n"),
            _ => s.push_str(&format!(
                "{k} {:.6} {:.6} {:.6}\n",
                g.normal(),
                g.normal(),
                g.normal()
            )),
        }
    }
    std::fs::write(&path, s).unwrap_or_else(|e| panic!("{e}"));
    let p = path.to_str().unwrap_or_default();
    let args = ["--input", p, "--column", "2,3,4", "--rate", "10", "--json"];
    for mode in ["--stream", "--no-stream"] {
        let mut a = args.to_vec();
        a.push(mode);
        let out = run(&a);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        for line in [12, 150_002, 299_992] {
            assert!(
                err.contains(&format!("line {line}:")),
                "{mode}: no warning for line {line}: {err}"
            );
        }
        let v: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(v["n_terms"][0], 300_000 - 3 + 1 - 2, "{mode}");
        a.push("--strict");
        let strict = run(&a);
        let err = String::from_utf8_lossy(&strict.stderr);
        assert!(!strict.status.success(), "{mode}");
        assert!(err.contains("bad.txt:12:") && err.contains("abc"), "{err}");
        assert!(strict.stdout.is_empty());
    }
    streamed_equals_in_memory(&args);
    // What cannot be streamed says so.
    let out = run(&[
        "--input",
        p,
        "--column",
        "2",
        "--rate",
        "10",
        "--deviation",
        "mdev",
        "--stream",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not streamed"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Peak resident memory (KiB) of a run, from the `peak RSS` of its `--timing` line
/// (its own `VmHWM`: a child's `ru_maxrss` would start from this test process's size).
fn peak_rss_kib(args: &[&str]) -> f64 {
    let mut a = args.to_vec();
    a.push("--timing");
    let out = run(&a);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "vgyro allan {a:?} failed: {err}");
    assert!(err.contains(", streamed"), "{err}");
    1024.0 * timing_peak_mib(&err)
}

/// The `peak RSS` (MiB) of the `--timing` line in `stderr`.
fn timing_peak_mib(stderr: &str) -> f64 {
    stderr
        .lines()
        .find(|l| l.starts_with("timing:"))
        .and_then(|l| l.split("peak RSS ").nth(1))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no peak RSS in a timing line: {stderr}"))
}

#[test]
fn streamed_memory_does_not_grow_with_the_file() {
    // 3 x 10^7 samples (240 MB of f64le): in memory it would take more than that twice.
    let dir = tmp("rss");
    let path = dir.join("long.f64");
    let n = 30_000_000usize;
    {
        let f = std::fs::File::create(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut w = std::io::BufWriter::new(f);
        let mut s = Stream::new(0xB16, 0);
        for _ in 0..n {
            let v = 0.01 + 0.02 * s.normal();
            w.write_all(&v.to_le_bytes())
                .unwrap_or_else(|e| panic!("{e}"));
        }
        w.flush().unwrap_or_else(|e| panic!("{e}"));
    }
    let p = path.to_str().unwrap_or_default();
    let base = [
        "--input",
        p,
        "--rate",
        "1000",
        "--input-format",
        "f64le",
        "--json",
    ];
    let args: Vec<&str> = base.iter().copied().chain(["--stream"]).collect();
    let kib = peak_rss_kib(&args);
    // Bound: the state (144 MiB at the default largest tau) plus the binary and buffers.
    assert!(kib < 200.0 * 1024.0, "peak {kib} KiB streamed");
    // The same with a short largest tau is far smaller: memory follows the tau.
    let mut short = args.to_vec();
    short.extend(["--max-tau", "1.024"]);
    let small = peak_rss_kib(&short);
    assert!(
        small < 80.0 * 1024.0 && small < kib,
        "peak {small} KiB at max tau 1 s"
    );
    // In memory the same run holds the file (240 MB) and its phase.
    let whole = run(&[&base[..], &["--no-stream", "--timing"]].concat());
    assert!(whole.status.success());
    let mem = timing_peak_mib(&String::from_utf8_lossy(&whole.stderr));
    assert!(
        mem * 1024.0 > 2.0 * kib,
        "in memory {mem} MiB, streamed {kib} KiB"
    );
    eprintln!(
        "peak RSS streamed: {kib} KiB (default max tau), {small} KiB (--max-tau 1.024); \
         in memory {mem} MiB"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
