//! `vgyro allan` end to end: the binary on generated column files of known white noise
//! (truth: a rate std `s` per sample at period `dt` is ARW `N = s sqrt(dt)` and OADEV
//! `sigma(tau) = N / sqrt(tau)`), bad rows, `--strict`, explicit taus, plots, and a
//! simulated-board dump whose model ARW (config/demo.toml: 0.3 deg/sqrt(h), rho_n 0.5) the
//! fit must recover; the noise report must load through the real config reader.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use vgyro::sim::rng::Stream;

const BIN: &str = env!("CARGO_BIN_EXE_vgyro");
const DEG_PER_SQRT_H: f64 = std::f64::consts::PI / 180.0 / 60.0;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vgyro-allan-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

pub(super) fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("allan")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"))
}

pub(super) fn ok_json(args: &[&str]) -> Value {
    let out = run(args);
    assert!(
        out.status.success(),
        "vgyro allan {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

const RATE: f64 = 100.0;
const ROWS: usize = 50_000;
/// Per-sample stds of the three generated columns, rad/s.
const SIGMAS: [f64; 3] = [0.01, 0.02, 0.005];

/// CSV: `t, w1, w2, w3` with a header line; returns the path.
fn white_csv(dir: &Path) -> PathBuf {
    let path = dir.join("white.csv");
    let mut g = Stream::new(0x9e37_79b9_7f4a_7c15, 0);
    let mut s = String::from("t,w1,w2,w3\n");
    for k in 0..ROWS {
        let w: Vec<String> = SIGMAS
            .iter()
            .map(|sd| format!("{:.9}", sd * g.normal()))
            .collect();
        s.push_str(&format!("{:.3},{}\n", k as f64 / RATE, w.join(",")));
    }
    std::fs::write(&path, s).unwrap_or_else(|e| panic!("{e}"));
    path
}

fn num(v: &Value, ptr: &str) -> f64 {
    v.pointer(ptr)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("no number at {ptr} in {v}"))
}

#[test]
fn white_noise_columns_give_known_arw() {
    let dir = tmp("white");
    let csv = white_csv(&dir);
    let p = csv.to_str().unwrap_or_default();
    let v = ok_json(&[
        "--input",
        p,
        "--column",
        "2,3,4",
        "--rate",
        "100",
        "--skip-rows",
        "1",
        "--json",
    ]);
    let chans = v["channels"]
        .as_array()
        .unwrap_or_else(|| panic!("no channels: {v}"));
    assert_eq!(chans.len(), 3);
    for (c, sd) in chans.iter().zip(SIGMAS) {
        let n_true = sd * (1.0 / RATE).sqrt();
        // ARW from the fit, SI and datasheet units; 50k samples: a 3% band is > 5 sigma.
        let n = num(c, "/fit/arw/rad_per_sqrt_s/value");
        assert!(
            (n / n_true - 1.0).abs() < 0.03,
            "{}: N {n} vs {n_true}",
            c["name"]
        );
        let n_dph = num(c, "/fit/arw/deg_per_sqrt_h/value");
        assert!((n_dph * DEG_PER_SQRT_H / n - 1.0).abs() < 1e-9);
        assert_eq!(c["fit"]["arw"]["rad_per_sqrt_s"]["upper_bound"], false);
        // Kalibr density is N; per-sample std is N / sqrt(dt) = sd.
        assert!((num(c, "/fit/kalibr/gyroscope_noise_density") / n - 1.0).abs() < 1e-12);
        assert!((num(c, "/fit/per_sample/white_std_rad_s") / sd - 1.0).abs() < 0.03);
        // OADEV at tau0 is the sample std (to sampling error ~0.5%).
        let d0 = num(c, "/deviation/0");
        assert!((d0 / sd - 1.0).abs() < 0.02, "sigma(tau0) {d0} vs {sd}");
        assert_eq!(num(c, "/taus_s/0"), 0.01);
        // IEEE 952 read-off agrees.
        let ro = num(c, "/fit/ieee952_readoff/arw_rad_per_sqrt_s/value");
        assert!(
            (ro / n_true - 1.0).abs() < 0.05,
            "read-off {ro} vs {n_true}"
        );
    }
    // The first channel's keys are also at top level.
    assert_eq!(v["taus_s"], chans[0]["taus_s"]);
    assert_eq!(v["deviation"], chans[0]["deviation"]);
    assert!(v["ci_low"].is_array() && v["ci_high"].is_array() && v["n_terms"].is_array());

    // --scale multiplies the data; explicit taus come back exactly.
    let s = ok_json(&[
        "--input",
        p,
        "--column",
        "2",
        "--rate",
        "100",
        "--skip-rows",
        "1",
        "--json",
        "--scale",
        "2",
        "--taus",
        "1,10,100",
    ]);
    assert!(s.get("channels").is_none());
    let taus: Vec<f64> = s["taus_s"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default();
    assert_eq!(taus, vec![1.0, 10.0, 100.0]);
    let want = 2.0 * SIGMAS[0] * (1.0 / RATE).sqrt();
    let d1 = num(&s, "/deviation/0");
    assert!((d1 / want - 1.0).abs() < 0.1, "sigma(1 s) {d1} vs {want}");
    let terms: Vec<u64> = s["n_terms"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_u64).collect())
        .unwrap_or_default();
    // OADEV terms: M + 1 - 2m with M = 50_000 rate samples.
    assert_eq!(terms, vec![50_001 - 200, 50_001 - 2_000, 50_001 - 20_000]);

    // The same file gzipped (by extension) gives the same numbers.
    let gz = dir.join("white.csv.gz");
    let raw = std::fs::read(&csv).unwrap_or_else(|e| panic!("{e}"));
    let f = std::fs::File::create(&gz).unwrap_or_else(|e| panic!("{e}"));
    let mut enc = flate2::write::GzEncoder::new(f, flate2::Compression::fast());
    enc.write_all(&raw).unwrap_or_else(|e| panic!("{e}"));
    enc.finish().unwrap_or_else(|e| panic!("{e}"));
    let z = ok_json(&[
        "--input",
        gz.to_str().unwrap_or_default(),
        "--column",
        "2",
        "--rate",
        "100",
        "--skip-rows",
        "1",
        "--json",
        "--scale",
        "2",
        "--taus",
        "1,10,100",
    ]);
    assert_eq!(z["deviation"], s["deviation"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_values_are_reported_by_line_or_rejected_with_strict() {
    let dir = tmp("bad");
    let path = dir.join("bad.txt");
    let mut g = Stream::new(7, 0);
    let mut s = String::from("# comment line\n");
    for k in 0..2_000 {
        // Line numbers are 1-based; line 1 is the comment, so sample k is on line k + 2.
        match k {
            10 => s.push_str("0.1 abc\n"),
            20 => s.push_str("0.2 NaN\n"),
            30 => s.push_str("0.3\n"),
            _ => s.push_str(&format!("{k} {:.6}\n", g.normal())),
        }
    }
    std::fs::write(&path, s).unwrap_or_else(|e| panic!("{e}"));
    let p = path.to_str().unwrap_or_default();
    let out = run(&["--input", p, "--column", "2", "--rate", "10", "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    for line in [12, 22, 32] {
        assert!(
            err.contains(&format!("line {line}:")),
            "no warning for line {line}: {err}"
        );
    }
    let v: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
    // 2000 rows minus 3 bad ones: m = 1 has M + 1 - 2 = 1996 terms.
    assert_eq!(v["n_terms"][0], 1996);

    let strict = run(&[
        "--input", p, "--column", "2", "--rate", "10", "--json", "--strict",
    ]);
    let err = String::from_utf8_lossy(&strict.stderr);
    assert!(!strict.status.success());
    assert!(err.contains("bad.txt:12:") && err.contains("abc"), "{err}");
    assert!(strict.stdout.is_empty());

    // Column 0 is a usage error, a missing file names the file.
    assert!(!run(&["--input", p, "--column", "0", "--rate", "10"])
        .status
        .success());
    let missing = run(&["--input", "/nonexistent/x.csv", "--rate", "10"]);
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/x.csv"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plots_are_written_as_png_and_svg() {
    let dir = tmp("plot");
    let csv = white_csv(&dir);
    let p = csv.to_str().unwrap_or_default();
    for name in ["a.png", "a.svg", "axes.png"] {
        let out_path = dir.join(name);
        let o = out_path.to_str().unwrap_or_default();
        let mut args = vec![
            "--input",
            p,
            "--column",
            "2,3,4",
            "--rate",
            "100",
            "--skip-rows",
            "1",
            "--plot",
            o,
        ];
        if name == "axes.png" {
            args.push("--plot-per-axis");
        }
        let out = run(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let bytes =
            std::fs::read(&out_path).unwrap_or_else(|e| panic!("{}: {e}", out_path.display()));
        assert!(bytes.len() > 10_000, "{name}: {} bytes", bytes.len());
        // One 960 x 600 panel; per axis, one panel for each of the three columns' axes.
        let width = if name == "axes.png" { 3 * 960 } else { 960 };
        if name.ends_with(".png") {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
            // IHDR: width and height, big-endian, at bytes 16..24.
            let be =
                |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
            assert_eq!((be(16), be(20)), (width, 600), "{name}");
        } else {
            let text = String::from_utf8_lossy(&bytes);
            assert!(
                text.contains(&format!("<svg width=\"{width}\" height=\"600\"")),
                "{name}"
            );
            assert!(text.contains("white.csv:c2"), "{name}: no series label");
            // The log axes are labelled at their decades.
            assert!(text.contains("10⁻"), "{name}: no decade label");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A 200 s dump of the simulated demo board (config/demo.toml) in `dir`: its path and
/// the config's.
pub(super) fn demo_dump(dir: &Path) -> (PathBuf, PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let demo = root.join("config/demo.toml");
    let dump = dir.join("sim.bin");
    let sim = Command::new(BIN)
        .args(["simulate", "--config"])
        .arg(&demo)
        .args(["--duration-s", "200", "--out"])
        .arg(&dump)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    (dump, demo)
}

#[test]
fn simulated_dump_recovers_demo_model_and_report_loads() {
    let dir = tmp("dump");
    let (dump, demo) = demo_dump(&dir);
    let report = dir.join("noise.toml");
    let v = ok_json(&[
        dump.to_str().unwrap_or_default(),
        "--config",
        demo.to_str().unwrap_or_default(),
        "--json",
        "--report",
        report.to_str().unwrap_or_default(),
    ]);
    let chans = v["channels"].as_array().unwrap_or_else(|| panic!("{v}"));
    // demo.toml: 3 gyros x 3 axes.
    assert_eq!(chans.len(), 9);
    for c in chans {
        // 40 000 samples: the fit's sigma is ~0.5%; 5% is a physically loose band.
        let arw = num(c, "/fit/arw/deg_per_sqrt_h/value");
        assert!(
            (arw / 0.3 - 1.0).abs() < 0.05,
            "{}: ARW {arw} deg/sqrt(h)",
            c["name"]
        );
    }
    let text = std::fs::read_to_string(&report).unwrap_or_else(|e| panic!("{e}"));
    let t: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    let f = t["fusion"].as_table().unwrap_or_else(|| panic!("{text}"));
    for key in [
        "arw_deg_per_sqrt_h",
        "bias_instability_deg_per_h",
        "rrw_deg_per_h_per_sqrt_h",
        "r_corr",
        "q_corr",
    ] {
        let a = f[key]
            .as_array()
            .unwrap_or_else(|| panic!("{key} in {text}"));
        assert_eq!(a.len(), 3, "{key}");
    }
    // The simulator's white correlation is 0.5 between every pair.
    let rho_n = t["report"]["rho_n"].as_float().unwrap_or(f64::NAN);
    assert!((rho_n - 0.5).abs() < 0.05, "rho_n {rho_n}");
    assert!(text.starts_with("# vgyro noise report"));
    // The real config reader accepts it as a noise report.
    let cfg_path = dir.join("use.toml");
    std::fs::write(
        &cfg_path,
        "[board]\nn_gyros = 3\n\n[fusion]\nnoise_report = \"noise.toml\"\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let cfg = vgyro::config::Config::load(&cfg_path).unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert!(cfg.fusion.is_some());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn f64le_reads_the_same_numbers_as_text_and_skips_non_finite_rows() {
    let dir = tmp("f64le");
    let mut g = Stream::new(11, 0);
    let y: Vec<f64> = (0..3_000).map(|_| 0.01 * g.normal()).collect();
    let write = |name: &str, bytes: Vec<u8>| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{e}"));
        p.to_str().unwrap_or_default().to_string()
    };
    // `{:?}` prints the shortest text that reads back as the same f64.
    let text: String = y.iter().map(|v| format!("{v:?}\n")).collect();
    let txt = write("y.txt", text.into_bytes());
    let one = write("y.f64", y.iter().flat_map(|v| v.to_le_bytes()).collect());
    // Two values per row, the samples in column 2 (the general row decoder).
    let two = write(
        "y2.f64",
        y.iter()
            .flat_map(|v| [(-v).to_le_bytes(), v.to_le_bytes()])
            .flatten()
            .collect(),
    );
    let args = ["--rate", "100", "--json", "--input-format"];
    let a = ok_json(&["--input", &txt, "--rate", "100", "--json"]);
    let b = ok_json(&[&["--input", &one][..], &args, &["f64le"]].concat());
    let c = ok_json(
        &[
            &["--input", &two][..],
            &args,
            &["f64le", "--f64-columns", "2", "--column", "2"],
        ]
        .concat(),
    );
    assert_eq!(a["deviation"], b["deviation"]);
    assert_eq!(a["deviation"], c["deviation"]);
    assert_eq!(b["n_terms"][0], 2_999);

    // A NaN at sample 100 and an infinity at sample 2000: skipped with their byte offsets,
    // or rejected with --strict.
    let mut bad = y.clone();
    bad[100] = f64::NAN;
    bad[2000] = f64::INFINITY;
    let badp = write(
        "bad.f64",
        bad.iter().flat_map(|v| v.to_le_bytes()).collect(),
    );
    let out = run(&[&["--input", &badp][..], &args, &["f64le"]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("byte offset 800:"), "{err}");
    assert!(err.contains("byte offset 16000:"), "{err}");
    let v: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v["n_terms"][0], 2_997);
    let strict = run(&[&["--input", &badp][..], &args, &["f64le", "--strict"]].concat());
    assert!(!strict.status.success());
    assert!(String::from_utf8_lossy(&strict.stderr).contains("byte offset 800:"));
}

#[test]
fn large_f64le_files_read_in_parallel_give_the_sequential_numbers() {
    // Above 8 MiB a one-column f64le file is read by several threads (--threads 2); the
    // sequential reader (--threads 1) is the one checked against text above. Same samples,
    // so the same JSON (the engine's numbers do not depend on the thread count).
    let dir = tmp("f64le-parallel");
    let mut g = Stream::new(29, 0);
    let rows = 1_200_001; // odd: the two threads' parts differ in length
    let mut y: Vec<f64> = (0..rows).map(|_| 0.01 * g.normal()).collect();
    let write = |name: &str, v: &[f64]| {
        let p = dir.join(name);
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{e}"));
        p.to_str().unwrap_or_default().to_string()
    };
    let good = write("big.f64", &y);
    let args = |file: &str, threads: &str| {
        run(&[
            "--input",
            file,
            "--input-format",
            "f64le",
            "--rate",
            "100",
            "--scale",
            "0.5",
            "--json",
            "--threads",
            threads,
        ])
    };
    let (seq, par) = (args(&good, "1"), args(&good, "2"));
    assert!(
        par.status.success(),
        "{}",
        String::from_utf8_lossy(&par.stderr)
    );
    assert_eq!(seq.stdout, par.stdout);
    let v: Value = serde_json::from_slice(&par.stdout).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v["n_terms"][0], rows - 1);
    // White noise of std 0.005 rad/s per sample after --scale: OADEV at m = 1 is the std.
    let d0 = num(&v, "/deviation/0");
    assert!((d0 / 0.005 - 1.0).abs() < 0.01, "{d0}");

    // A NaN in the second thread's part: the parallel reader hands over to the sequential
    // one, which skips the row with its byte offset.
    y[900_000] = f64::NAN;
    let bad = write("bad.f64", &y);
    let (seq, par) = (args(&bad, "1"), args(&bad, "2"));
    let err = String::from_utf8_lossy(&par.stderr);
    assert!(par.status.success(), "{err}");
    assert!(err.contains("byte offset 7200000:"), "{err}");
    assert_eq!(seq.stdout, par.stdout);
    let v: Value = serde_json::from_slice(&par.stdout).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v["n_terms"][0], rows - 2);
}
