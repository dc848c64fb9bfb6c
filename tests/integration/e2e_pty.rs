//! End to end through a pseudo-terminal, with two processes as in the field: `vgyro
//! simulate --pty` plays the board on one side, `vgyro run` reads the other side through
//! the real serial code path (serialport open, exclusive lock, AsyncFd reads).
//! The unplug test closes the pty mid-stream and plugs a new one in behind the same
//! stable symlink; the daemon must reconnect, go on, and count the gap.

use crate::common;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_vgyro")
}

fn write_config(dir: &Path, link: &Path) -> PathBuf {
    let cfg = dir.join("board.toml");
    std::fs::write(
        &cfg,
        format!(
            r#"
[board]
n_gyros = 3

[[serial]]
port = "{}"
baud = 921600
reconnect_min_ms = 50
reconnect_max_ms = 200

[run]
source = "serial"

[simulator]
seed = 5
arw_deg_per_sqrt_h = 0.3

[fusion]
arw_deg_per_sqrt_h = 0.3
rrw_deg_per_h_per_sqrt_h = 3.0
"#,
            link.display()
        ),
    )
    .unwrap();
    cfg
}

/// Starts the simulated board on a pty behind `link`; returns once the link exists.
fn start_board(cfg: &Path, link: &Path, duration_s: f64, extra: &[&str]) -> std::process::Child {
    let mut child = Command::new(bin())
        .args(["simulate", "--config"])
        .arg(cfg)
        .args([
            "--duration-s",
            &duration_s.to_string(),
            "--pty",
            "--pty-link",
        ])
        .arg(link)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(
        line.trim(),
        link.display().to_string(),
        "simulate prints the path to open"
    );
    let t0 = Instant::now();
    while !link.exists() && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    child
}

fn run_daemon(cfg: &Path, duration_s: f64, csv: &Path) -> (serde_json::Value, String) {
    let out = Command::new(bin())
        .args(["run", "--config"])
        .arg(cfg)
        .args([
            "--duration-s",
            &duration_s.to_string(),
            "--json",
            "--output-csv",
        ])
        .arg(csv)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "vgyro run failed: {stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("summary JSON: {e}\n{stderr}"));
    (v, stderr)
}

fn u(v: &serde_json::Value, path: &[&str]) -> u64 {
    let mut x = v;
    for p in path {
        x = match p.parse::<usize>() {
            Ok(i) => &x[i],
            Err(_) => &x[*p],
        };
    }
    x.as_u64().unwrap_or_else(|| panic!("{path:?} in {v}"))
}

/// `write_config` with `serial_extra` added to its `[[serial]]` table.
fn config_with(dir: &Path, link: &Path, serial_extra: &str) -> PathBuf {
    let cfg = write_config(dir, link);
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "reconnect_max_ms = 200\n",
        &format!("reconnect_max_ms = 200\n{serial_extra}"),
    );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

/// The simulated board for 4 s on a pty, the daemon reading it for 2.5 s with
/// `serial_extra` added to its `[[serial]]` table: the run summary, the log, the CSV.
fn board_and_daemon(tag: &str, serial_extra: &str) -> (serde_json::Value, String, PathBuf) {
    let dir = common::tmpdir("e2e", tag);
    let link = dir.join("board");
    let cfg = config_with(&dir, &link, serial_extra);
    let mut board = start_board(&cfg, &link, 4.0, &[]);
    let csv = dir.join("out.csv");
    let (s, stderr) = run_daemon(&cfg, 2.5, &csv);
    let _ = board.kill();
    let _ = board.wait();
    (s, stderr, csv)
}

#[test]
fn simulator_to_daemon_through_a_pty() {
    let (s, stderr, csv) = board_and_daemon("plain", "");
    let frames = u(&s, &["sources", "0", "frames"]);
    let rows = u(&s, &["output", "rows"]);
    // 2.5 s at 200 Hz, plus the samples buffered in the pty before the daemon opened it.
    assert!((400..=700).contains(&rows), "rows {rows}\n{stderr}");
    assert!(frames >= rows, "frames {frames} rows {rows}");
    assert_eq!(u(&s, &["sources", "0", "crc_errors"]), 0, "{stderr}");
    assert_eq!(u(&s, &["sources", "0", "seq_gaps"]), 0, "{stderr}");
    assert_eq!(u(&s, &["filter", "ring_drops", "0"]), 0);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count() as u64, rows + 1);
    assert!(text.lines().next().unwrap().contains("fused_x_rad_s"));
    // The board is static: every estimate is a small rate (turn-on biases are ~100 deg/h).
    for line in text.lines().skip(1) {
        for v in line.split(',').skip(1).take(9) {
            let x: f64 = v.parse().unwrap();
            assert!(x.abs() < 0.05, "{line}");
        }
    }
}

#[test]
fn batched_reads_carry_several_frames_and_lose_none() {
    let (s, stderr, _) = board_and_daemon("batched", "min_read_interval_ms = 20\n");
    let frames = u(&s, &["sources", "0", "frames"]);
    let reads = u(&s, &["sources", "0", "reads"]);
    let rows = u(&s, &["output", "rows"]);
    assert!((400..=700).contains(&rows), "rows {rows}\n{stderr}");
    assert_eq!(u(&s, &["sources", "0", "seq_gaps"]), 0, "{stderr}");
    assert_eq!(u(&s, &["sources", "0", "crc_errors"]), 0, "{stderr}");
    assert_eq!(u(&s, &["filter", "ring_drops", "0"]), 0);
    // 20 ms between reads of a 200 Hz board: about four frames a read (at most 1 + 2.5 s
    // / 20 ms = 126 reads; a loaded machine only batches more).
    assert!(
        reads > 0 && reads <= 1 + 2500 / 20 && frames >= 3 * reads,
        "frames {frames} in {reads} reads\n{stderr}"
    );
}

#[test]
fn unplugged_pty_is_reopened_and_the_gap_counted() {
    unplug_and_reopen("unplug", "");
}

/// Batching reads the port off the reactor between reads (`serial.rs`): the cable pulled
/// then is seen by that read (EIO), and the port reopened and put back on the reactor.
#[test]
fn unplugged_pty_is_reopened_while_batching() {
    unplug_and_reopen("unplug-batched", "min_read_interval_ms = 20\n");
}

/// The board on a pty for 6 s with the cable out at board time 1 s for 1 s, the daemon
/// reading it for 4 s with `serial_extra` in its `[[serial]]` table.
fn unplug_and_reopen(tag: &str, serial_extra: &str) {
    let dir = common::tmpdir("e2e", tag);
    let link = dir.join("board");
    let cfg = config_with(&dir, &link, serial_extra);
    // Cable out at board time 1.0 s for 1.0 s of wall time.
    let mut board = start_board(
        &cfg,
        &link,
        6.0,
        &["--unplug-at-s", "1.0", "--unplug-for-s", "1.0"],
    );
    let csv = dir.join("out.csv");
    let (s, stderr) = run_daemon(&cfg, 4.0, &csv);
    let _ = board.kill();
    let _ = board.wait();
    assert!(u(&s, &["sources", "0", "disconnects"]) >= 1, "{stderr}");
    assert!(u(&s, &["sources", "0", "connects"]) >= 2, "{stderr}");
    assert!(stderr.contains("serial port lost"), "{stderr}");
    // About 200 samples were sent while unplugged: the sequence counter shows the gap,
    // and so does the board timeline.
    let gaps = u(&s, &["sources", "0", "seq_gaps"]);
    assert!((100..=400).contains(&gaps), "seq_gaps {gaps}\n{stderr}");
    assert!(u(&s, &["filter", "per_source", "0", "gaps"]) >= 1);
    let text = std::fs::read_to_string(&csv).unwrap();
    let last_t: f64 = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        last_t > 2.5,
        "the daemon went on after the reconnect: last t_s {last_t}"
    );
}

#[test]
fn missing_port_keeps_the_daemon_up_and_names_the_port() {
    let dir = common::tmpdir("e2e", "missing");
    let link = dir.join("no-such-board");
    let cfg = write_config(&dir, &link);
    let csv = dir.join("out.csv");
    let (s, stderr) = run_daemon(&cfg, 0.6, &csv);
    assert_eq!(u(&s, &["sources", "0", "frames"]), 0);
    assert!(stderr.contains("cannot open serial port"), "{stderr}");
    assert!(stderr.contains(&link.display().to_string()), "{stderr}");
}

#[test]
fn built_in_simulator_demo_runs() {
    let out = Command::new(bin())
        .args(["run", "--config"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/demo.toml"))
        .args(["--duration-s", "1.5", "--json"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(u(&s, &["output", "rows"]) >= 200, "{stderr}");
    assert!(stderr.contains("Kalman virtual gyro"), "{stderr}");
}

#[test]
fn record_and_tee_capture_replay_to_the_same_frames() {
    let dir = common::tmpdir("e2e", "record");
    let link = dir.join("board");
    let cfg = write_config(&dir, &link);
    let mut board = start_board(&cfg, &link, 6.0, &[]);
    // `vgyro record` on the live port.
    let rec = dir.join("rec.bin");
    let out = Command::new(bin())
        .args(["record", "--port"])
        .arg(&link)
        .arg("--out")
        .arg(&rec)
        .args(["--duration-s", "1.0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("recorded"), "{err}");
    // `vgyro run --capture` tees what it reads.
    let cap = dir.join("cap.bin");
    let csv = dir.join("out.csv");
    let outr = Command::new(bin())
        .args(["run", "--config"])
        .arg(&cfg)
        .args(["--duration-s", "1.0", "--json", "--capture"])
        .arg(&cap)
        .arg("--output-csv")
        .arg(&csv)
        .output()
        .unwrap();
    let _ = board.kill();
    let _ = board.wait();
    assert!(
        outr.status.success(),
        "{}",
        String::from_utf8_lossy(&outr.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&outr.stdout).unwrap();
    for dump in [&rec, &cap] {
        let o = Command::new(bin())
            .arg("inspect")
            .arg(dump)
            .arg("--json")
            .output()
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(v["samples"].as_u64().unwrap() >= 150, "{v}");
        assert_eq!(v["crc_errors"], 0, "{v}");
        if dump == &cap {
            // The capture holds exactly the bytes the daemon decoded.
            assert_eq!(v["bytes"], s["sources"][0]["bytes"], "{v} vs {s}");
            assert_eq!(v["frames"], s["sources"][0]["frames"], "{v} vs {s}");
            // Samples before the first descriptor (the capture starts mid-stream) wait
            // for it and are counted; every other sample became a row.
            let waited = s["filter"]["per_source"][0]["no_descriptor"]
                .as_u64()
                .unwrap();
            assert_eq!(
                v["samples"].as_u64().unwrap(),
                s["output"]["rows"].as_u64().unwrap() + waited
            );
        }
    }
}

/// A board config like [`write_config`]'s with the board clock starting at `t0_us`.
fn board_config(dir: &Path, link: &Path, name: &str, t0_us: u32) -> PathBuf {
    let base = std::fs::read_to_string(write_config(dir, link)).unwrap();
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(
        &cfg,
        base.replace("[simulator]\n", &format!("[simulator]\nt0_us = {t0_us}\n")),
    )
    .unwrap();
    cfg
}

/// The regression of issue "a board that resets loses its data": the board process is
/// stopped and a new one, whose clock and sequence start over, takes the same link.
/// Three resets on one daemon run: after 41.7 minutes of uptime (the new clock lies
/// *ahead* of the old one modulo 2^32, so only the sequence counter tells), after a short
/// uptime (time goes back), and after the 2^32 us clock wrap. Nothing may be skipped:
/// every decoded sample is a row, the timeline never goes back, each reset is counted,
/// logged and marked as a gap; the tee'd capture replays to the same rows.
#[test]
fn board_resets_on_the_same_link_lose_no_sample() {
    let dir = common::tmpdir("e2e", "reset");
    let link = dir.join("board");
    let cfg = write_config(&dir, &link);
    let boards = [
        board_config(&dir, &link, "long_uptime", 2_500_000_000),
        board_config(&dir, &link, "fresh", 0),
        board_config(&dir, &link, "near_wrap", u32::MAX - 1_000_000),
        board_config(&dir, &link, "fresh_again", 0),
    ];
    let csv = dir.join("out.csv");
    let cap = dir.join("cap.bin");
    let daemon = Command::new(bin())
        .args(["run", "--config"])
        .arg(&cfg)
        .args(["--duration-s", "10.5", "--json", "--capture"])
        .arg(&cap)
        .arg("--output-csv")
        .arg(&csv)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    for b in &boards {
        let mut child = start_board(b, &link, 2.0, &[]);
        let _ = child.wait();
        let _ = std::fs::remove_file(&link);
        std::thread::sleep(Duration::from_millis(300));
    }
    let out = daemon.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{stderr}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = &s["filter"]["per_source"][0];
    assert_eq!(f["board_resets"], 3, "{f}\n{stderr}");
    assert_eq!(f["clock_anomalies"], 0, "{f}");
    let rows = u(&s, &["output", "rows"]);
    let samples = f["samples"].as_u64().unwrap();
    assert_eq!(rows, samples, "every accepted sample is a row");
    let decoded = u(&s, &["sources", "0", "frames"]);
    let waited = f["no_descriptor"].as_u64().unwrap();
    let descriptors = f["descriptors"].as_u64().unwrap();
    assert_eq!(
        decoded,
        samples + waited + descriptors,
        "no decoded sample skipped: {f}"
    );
    // 4 boards x 2 s at 200 Hz; the first fraction of a second of each may be sent before
    // the daemon reopens the port.
    assert!(rows >= 1200, "rows {rows}\n{stderr}");
    assert_eq!(stderr.matches("board reset").count(), 3, "{stderr}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let gap_col = head.iter().position(|c| *c == "gap").unwrap();
    let mut last_t = f64::NEG_INFINITY;
    let mut gaps = 0;
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        let t: f64 = cols[0].parse().unwrap();
        assert!(t > last_t, "timeline went back: {last_t} -> {t}");
        last_t = t;
        gaps += usize::from(cols[gap_col] == "1");
    }
    assert!(gaps >= 3, "each reset is marked as a gap: {gaps}");
    // 8 s of board time in four segments, each appended at the next whole second: not
    // minutes (a long-uptime reset used to be a forward jump of 29.9 minutes).
    assert!(last_t < 14.0, "last t_s {last_t}");

    // The capture holds the same resets and replays to the same rows.
    let r = Command::new(bin())
        .arg("replay")
        .arg(&cap)
        .arg("--config")
        .arg(&cfg)
        .arg("--json")
        .output()
        .unwrap();
    let rerr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{rerr}");
    let rs: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(rs["filter"]["per_source"][0]["board_resets"], 3, "{rs}");
    assert_eq!(u(&rs, &["output", "rows"]), rows, "{rs}");
    let o = Command::new(bin())
        .arg("inspect")
        .arg(&cap)
        .arg("--json")
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["board_resets"], 3, "{v}");
}

/// Two dumps of two power-ups of the same board, end to end in one file, replay to every
/// sample of both (the second used to be dropped until its clock passed the first's).
#[test]
fn replayed_capture_with_a_reset_keeps_both_segments() {
    let dir = common::tmpdir("e2e", "reset-replay");
    let link = dir.join("unused");
    let cfg = write_config(&dir, &link);
    let sim = |name: &str, secs: &str, seed: &str| {
        let p = dir.join(name);
        let o = Command::new(bin())
            .args(["simulate", "--config"])
            .arg(&cfg)
            .args(["--duration-s", secs, "--seed", seed, "--out"])
            .arg(&p)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(p).unwrap()
    };
    let dump = dir.join("both.bin");
    std::fs::write(
        &dump,
        [sim("a.bin", "12", "1"), sim("b.bin", "3", "2")].concat(),
    )
    .unwrap();
    let csv = dir.join("both.csv");
    let r = Command::new(bin())
        .arg("replay")
        .arg(&dump)
        .arg("--config")
        .arg(&cfg)
        .arg("--json")
        .arg("--output-csv")
        .arg(&csv)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    let s: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(u(&s, &["output", "rows"]), 3000, "{s}");
    assert_eq!(s["filter"]["per_source"][0]["board_resets"], 1, "{s}");
    assert_eq!(s["filter"]["per_source"][0]["clock_anomalies"], 0, "{s}");
    assert!(err.contains("board reset"), "{err}");
    // the second segment starts at the next whole second after the first's last sample
    let text = std::fs::read_to_string(&csv).unwrap();
    let t: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(
        (t[2399] - 11.995).abs() < 1e-6 && (t[2400] - 12.0).abs() < 1e-6,
        "{} {}",
        t[2399],
        t[2400]
    );
    // and the estimators restarted: the fused rate of the new segment is finite at once
    let fused = text
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "fused_x_rad_s")
        .unwrap();
    let row = text.lines().nth(2401).unwrap();
    let v: f64 = row.split(',').nth(fused).unwrap().parse().unwrap();
    assert!(v.is_finite() && v.abs() < 0.05, "{row}");
}

/// Two boards on two ports: the CSV says which board each row came from (a `source`
/// column), and a path with `{source}` gives one CSV per board.
#[test]
fn two_boards_are_told_apart_in_the_csv() {
    let dir = common::tmpdir("e2e", "two");
    let (la, lb) = (dir.join("board-a"), dir.join("board-b"));
    let cfg_a = write_config(&dir, &la);
    let a_text = std::fs::read_to_string(&cfg_a).unwrap();
    let cfg = dir.join("two.toml");
    std::fs::write(
        &cfg,
        a_text.replace(
            "[run]",
            &format!(
                "[[serial]]\nport = \"{}\"\nreconnect_min_ms = 50\nreconnect_max_ms = 200\n\n[run]",
                lb.display()
            ),
        ),
    )
    .unwrap();
    let cfg_b = board_config(&dir, &lb, "b", 7_000_000);
    let mut ba = start_board(&cfg_a, &la, 8.0, &[]);
    let mut bb = start_board(&cfg_b, &lb, 8.0, &[]);
    let shared = dir.join("both.csv");
    let (s, stderr) = run_daemon(&cfg, 1.5, &shared);
    let per = dir.join("board-{source}.csv");
    let (s2, stderr2) = run_daemon(&cfg, 1.5, &per);
    for b in [&mut ba, &mut bb] {
        let _ = b.kill();
        let _ = b.wait();
    }
    assert!(u(&s, &["sources", "1", "frames"]) > 100, "{stderr}");
    let text = std::fs::read_to_string(&shared).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert_eq!(&head[..2], &["t_s", "source"]);
    let mut last = [f64::NEG_INFINITY; 2];
    let mut n = [0u64; 2];
    for line in text.lines().skip(1) {
        let mut c = line.split(',');
        let t: f64 = c.next().unwrap().parse().unwrap();
        let src: usize = c.next().unwrap().parse().unwrap();
        assert!(t > last[src], "board {src}'s timeline went back: {line}");
        last[src] = t;
        n[src] += 1;
    }
    assert!(n[0] > 100 && n[1] > 100, "rows per board {n:?}");
    assert_eq!(n[0] + n[1], u(&s, &["output", "rows"]));
    // One file per board, without the column.
    let mut rows = 0;
    for k in 0..2 {
        let f = dir.join(format!("board-{k}.csv"));
        let t = std::fs::read_to_string(&f)
            .unwrap_or_else(|e| panic!("{}: {e}\n{stderr2}", f.display()));
        assert!(t.starts_with("t_s,average_x_rad_s"), "{}", f.display());
        rows += t.lines().count() as u64 - 1;
    }
    assert_eq!(rows, u(&s2, &["output", "rows"]));
}
