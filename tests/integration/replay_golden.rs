//! Replay goldens: each checked-in dump in `tests/data/` is fed through the whole pipeline
//! (decoder -> ring -> filter thread -> output thread) whole, one byte at a time and in
//! seeded random chunks; the CSVs must be identical to each other and to the golden file
//! in `tests/golden/`. Beside each full golden, `<name>.summary.txt` holds one line per
//! column (mean, RMS, min, max to 4 significant digits, or the counts of each value of a
//! flag column): when a change moves the output on purpose, the diff of that file says
//! which columns moved and by how much, where the full CSV's diff is unreadable. It is
//! checked first. `VGYRO_BLESS=1` rewrites both (see tests/data/README.md).
//!
//! Corrupted copies of the dumps (bit flips, garbage, truncation) must replay without a
//! panic, count what they rejected, and lose no frame that corruption did not touch.

use std::path::{Path, PathBuf};
use vgyro::config::Config;
use vgyro::daemon::pipeline::{self, OutputOptions};
use vgyro::daemon::source::replay::{Chunking, Pacing};

const DUMPS: [&str; 2] = ["static_n3", "moving_n8"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vgyro-golden-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// One line per column of a replay CSV: `name: mean .. rms .. min .. max` of its numbers
/// (4 significant digits; `n/a` for a column with no finite value) or, for a column of
/// integers or booleans with at most 16 distinct values, each value with its count.
fn summary(csv: &str) -> String {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let mut out = format!("rows: {}\n", rows.len());
    for (j, name) in header.iter().enumerate() {
        let cells: Vec<&str> = rows
            .iter()
            .map(|r| r.get(j).copied().unwrap_or(""))
            .collect();
        let mut distinct: Vec<&str> = cells.clone();
        distinct.sort_unstable();
        distinct.dedup();
        let discrete = cells.iter().all(|c| !c.contains('.') && !c.contains('e'));
        if discrete && distinct.len() <= 16 {
            let counts: Vec<String> = distinct
                .iter()
                .map(|v| format!("{v} x{}", cells.iter().filter(|c| *c == v).count()))
                .collect();
            out += &format!("{name}: {}\n", counts.join(", "));
            continue;
        }
        let x: Vec<f64> = cells
            .iter()
            .filter_map(|c| c.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .collect();
        if x.is_empty() {
            out += &format!("{name}: n/a\n");
            continue;
        }
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let rms = (x.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
        let min = x.iter().copied().fold(f64::INFINITY, f64::min);
        let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let nan = cells.len() - x.len();
        out += &format!(
            "{name}: mean {mean:.3e} rms {rms:.3e} min {min:.3e} max {max:.3e}{}\n",
            if nan > 0 {
                format!(" ({nan} not finite)")
            } else {
                String::new()
            }
        );
    }
    out
}

fn sha256_of(path: &Path) -> String {
    let out = std::process::Command::new("sha256sum")
        .arg(path)
        .output()
        .expect("sha256sum");
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .next()
        .unwrap_or_default()
        .to_string()
}

#[test]
fn dumps_are_the_documented_bytes() {
    for name in DUMPS {
        let meta: toml::Table =
            std::fs::read_to_string(root().join(format!("tests/data/{name}.meta.toml")))
                .unwrap()
                .parse()
                .unwrap();
        let dump = root().join(format!("tests/data/{name}.bin"));
        assert_eq!(
            std::fs::metadata(&dump).unwrap().len() as i64,
            meta["bytes"].as_integer().unwrap(),
            "{name}"
        );
        assert_eq!(sha256_of(&dump), meta["sha256"].as_str().unwrap(), "{name}");
        let cfg: toml::Table =
            std::fs::read_to_string(root().join(format!("tests/data/{name}.toml")))
                .unwrap()
                .parse()
                .unwrap();
        assert_eq!(
            cfg["simulator"]["seed"], meta["seed"],
            "{name}: seed of the config"
        );
    }
}

#[test]
fn replay_matches_golden_whatever_the_chunking() {
    let bless = std::env::var_os("VGYRO_BLESS").is_some();
    for name in DUMPS {
        let cfg = Config::load(&root().join(format!("tests/data/{name}.toml"))).unwrap();
        let dump = root().join(format!("tests/data/{name}.bin"));
        let whole = crate::common::replay_csv(
            &cfg,
            &dump,
            Chunking::Fixed(1 << 20),
            &tmp(&format!("{name}-whole.csv")),
        );
        let bytewise = crate::common::replay_csv(
            &cfg,
            &dump,
            Chunking::Fixed(1),
            &tmp(&format!("{name}-byte.csv")),
        );
        let random = crate::common::replay_csv(
            &cfg,
            &dump,
            Chunking::Random { seed: 7, max: 300 },
            &tmp(&format!("{name}-random.csv")),
        );
        assert!(whole == bytewise, "{name}: byte-by-byte replay differs");
        assert!(whole == random, "{name}: random-chunk replay differs");
        let golden = root().join(format!("tests/golden/{name}.csv"));
        let golden_summary = root().join(format!("tests/golden/{name}.summary.txt"));
        if bless {
            crate::common::check_golden(&golden, &whole, name);
            crate::common::check_golden(&golden_summary, &summary(&whole), name);
            continue;
        }
        let want_summary = std::fs::read_to_string(&golden_summary).unwrap_or_else(|e| {
            panic!(
                "{}: {e} (bless with VGYRO_BLESS=1)",
                golden_summary.display()
            )
        });
        let now_summary = summary(&whole);
        let moved: Vec<String> = want_summary
            .lines()
            .zip(now_summary.lines())
            .filter(|(a, b)| a != b)
            .map(|(a, b)| format!(" golden: {a}\n    now: {b}"))
            .collect();
        assert!(
            moved.is_empty() && want_summary.lines().count() == now_summary.lines().count(),
            "{name}: the replay's columns moved against {}:\n{}",
            golden_summary.display(),
            moved.join("\n")
        );
        crate::common::check_golden(&golden, &whole, name);
    }
}

#[test]
fn golden_rows_cover_every_sample_with_the_expected_columns() {
    for (name, rows) in [("static_n3", 2000), ("moving_n8", 1980)] {
        let text =
            std::fs::read_to_string(root().join(format!("tests/golden/{name}.csv"))).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        assert!(header.starts_with(
            "t_s,average_x_rad_s,average_y_rad_s,average_z_rad_s,fused_x_rad_s,fused_y_rad_s,fused_z_rad_s,olc_x_rad_s"
        ));
        assert!(header.contains("fused_x_std_rad_s"));
        assert_eq!(lines.count(), rows, "{name}");
    }
}

/// Deterministic corruption of a dump: flips, garbage runs, a deleted run, a truncated tail.
fn corrupt(bytes: &[u8], seed: u64) -> (Vec<u8>, usize) {
    let mut rng = vgyro::sim::rng::Stream::new(seed, 0);
    let mut next = || rng.next_u64();
    let mut v = bytes.to_vec();
    let mut touched = 0;
    for _ in 0..20 {
        let i = (next() as usize) % v.len();
        v[i] ^= 1 << (next() % 8);
        touched += 1;
    }
    for _ in 0..5 {
        let i = (next() as usize) % v.len();
        let garbage: Vec<u8> = (0..(next() % 200)).map(|_| next() as u8).collect();
        v.splice(i..i, garbage);
        touched += 1;
    }
    let i = (next() as usize) % (v.len() - 100);
    v.drain(i..i + 37);
    touched += 2;
    let keep = v.len() - 23;
    v.truncate(keep);
    touched += 1;
    (v, touched)
}

#[test]
fn corrupted_dumps_replay_and_lose_only_corrupted_frames() {
    for name in DUMPS {
        let cfg = Config::load(&root().join(format!("tests/data/{name}.toml"))).unwrap();
        let clean = std::fs::read(root().join(format!("tests/data/{name}.bin"))).unwrap();
        let golden =
            std::fs::read_to_string(root().join(format!("tests/golden/{name}.csv"))).unwrap();
        // A sample's plain average depends on that sample alone: it identifies the sample
        // even when corruption shifted the time origin or disturbed the filters' state.
        let key = |l: &str| l.split(',').skip(1).take(3).collect::<Vec<_>>().join(",");
        let golden_t: std::collections::HashSet<String> = golden.lines().skip(1).map(key).collect();
        for seed in 1..=3u64 {
            let (bad, touched) = corrupt(&clean, seed * 977);
            let path = tmp(&format!("{name}-bad{seed}.bin"));
            std::fs::write(&path, &bad).unwrap();
            let out = tmp(&format!("{name}-bad{seed}.csv"));
            let s = pipeline::replay(
                &cfg,
                &path,
                Pacing::Fast,
                Chunking::Random { seed, max: 4096 },
                &OutputOptions {
                    csv: Some(out.clone()),
                    log_seconds: false,
                    udp: None,
                    rrd: None,
                    viewer: None,
                    web_viewer: None,
                    mcap: None,
                },
            )
            .unwrap();
            let src = &s.sources[0];
            assert!(
                src.crc_errors + src.garbage_bytes > 0,
                "{name}/{seed}: nothing rejected"
            );
            let text = std::fs::read_to_string(&out).unwrap();
            let rows: Vec<&str> = text.lines().skip(1).collect();
            let n_golden = golden_t.len();
            // Each corruption destroys at most two frames (the one it hits and, for a
            // false sync, the one after); a lost descriptor costs nothing once one is known.
            assert!(
                rows.len() + 2 * touched >= n_golden,
                "{name}/{seed}: {} rows of {n_golden} with {touched} corruptions",
                rows.len()
            );
            // Every row that came out is a sample the clean replay had too: corruption never
            // makes up a sample.
            for r in &rows {
                assert!(
                    golden_t.contains(&key(r)),
                    "{name}/{seed}: row {r} not in golden"
                );
            }
        }
    }
}
