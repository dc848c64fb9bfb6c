//! The documented configuration is the real one: `config/vgyro.toml` and every example
//! config load, and every key documented in a commented-out example line of
//! `config/vgyro.toml` is accepted by the parser when uncommented.

use std::path::{Path, PathBuf};
use vgyro::config::Config;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn shipped_configs_load() {
    let mut files = vec![
        root().join("config/vgyro.toml"),
        root().join("config/demo.toml"),
    ];
    for dir in ["config/eval", "config/attitude", "tests/data"] {
        if let Ok(rd) = std::fs::read_dir(root().join(dir)) {
            for e in rd.flatten() {
                let p = e.path();
                if p.extension().is_some_and(|x| x == "toml")
                    && !p.to_string_lossy().ends_with(".meta.toml")
                {
                    files.push(p);
                }
            }
        }
    }
    for f in &files {
        Config::load(f).unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(files.len() >= 4);
}

/// `# key = value` lines inside a commented table `# [table]` of config/vgyro.toml.
fn documented_examples(text: &str) -> Vec<(String, String)> {
    let mut table = String::new();
    let mut out = Vec::new();
    for line in text.lines() {
        let t = line.trim_start_matches('#').trim();
        if line.starts_with('[') || line.starts_with("# [") {
            table = t.trim_matches(|c| c == '[' || c == ']').to_string();
            continue;
        }
        if !line.starts_with("# ") {
            continue;
        }
        let Some((k, v)) = t.split_once('=') else {
            continue;
        };
        let k = k.trim();
        if k.is_empty()
            || !k
                .chars()
                .all(|c| c.is_ascii_lowercase() || c == '_' || c.is_ascii_digit())
        {
            continue;
        }
        let v = v.split(" #").next().unwrap_or("").trim();
        if v.is_empty() || v.contains("...") || v.starts_with("[ {") {
            continue;
        }
        out.push((table.clone(), format!("{k} = {v}")));
    }
    out
}

#[test]
fn every_documented_example_key_is_accepted() {
    let text = std::fs::read_to_string(root().join("config/vgyro.toml")).unwrap();
    let examples = documented_examples(&text);
    assert!(
        examples.len() >= 40,
        "found only {} examples",
        examples.len()
    );
    for (table, kv) in &examples {
        // Each example alone in its table, with what the table needs to be complete.
        let body = match table.as_str() {
            "fusion" => format!("[board]\nn_gyros = 3\n[fusion]\narw_deg_per_sqrt_h = 0.3\nrrw_deg_per_h_per_sqrt_h = 3.0\n{kv}\n"),
            "board.scale" => format!(
                "[board.scale]\ngyro_rad_s_per_count = 1e-4\naccel_m_s2_per_count = 1e-3\nmag_ut_per_count = 0.03\nsample_rate_hz = 200.0\n{kv}\n"
            ),
            "board.gyro" => format!("[board]\nn_gyros = 3\n[[board.gyro]]\n{kv}\n"),
            "simulator.gyro" => format!("[simulator]\n[[simulator.gyro]]\nindex = 0\n{kv}\n"),
            "simulator.motion" => continue,
            "simulator.accel_burst" => format!("[simulator]\n[[simulator.accel_burst]]\nstart_s = 1.0\nduration_s = 1.0\nmagnitude_m_s2 = 1.0\n{kv}\n"),
            "simulator.mag_anomaly" => format!("[simulator]\n[[simulator.mag_anomaly]]\nstart_s = 1.0\nduration_s = 1.0\nfield_ut = [1.0, 0.0, 0.0]\n{kv}\n"),
            "udp" => format!("[udp]\ndestinations = [\"127.0.0.1:9870\"]\n{kv}\n"),
            "online" | "online.stationarity" => format!("[board]\nn_gyros = 3\n[{table}]\n{kv}\n"),
            "attitude" => format!("[board]\nn_gyros = 3\n[fusion]\narw_deg_per_sqrt_h = 0.3\nrrw_deg_per_h_per_sqrt_h = 3.0\n[attitude]\n{kv}\n"),
            t => format!("[{t}]\n{kv}\n"),
        };
        // Duplicate keys (the example repeated what the table already had) are fine.
        let body = dedup_keys(&body);
        if let Err(e) = Config::from_str_named(&body, Path::new("example.toml")) {
            let msg = e.to_string();
            assert!(
                !msg.contains("unknown field"),
                "documented key rejected: [{table}] {kv}: {msg}"
            );
        }
    }
}

fn dedup_keys(body: &str) -> String {
    let mut seen = std::collections::HashSet::new();
    let mut table = String::new();
    let mut out = String::new();
    for line in body.lines() {
        if line.starts_with('[') {
            table = line.to_string();
        } else if let Some((k, _)) = line.split_once('=') {
            if !seen.insert(format!("{table}.{}", k.trim())) {
                // Keep the later line (the example) and drop the earlier one.
                let key = format!("{} =", k.trim());
                out = out
                    .lines()
                    .filter(|l| !l.starts_with(&key))
                    .map(|l| format!("{l}\n"))
                    .collect();
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}
