//! The Rerun recording of a replay of a checked-in dump, read back by the real Rerun SDK
//! (tests/rerun/check_rrd.py): entity paths, row counts, values against the replay CSV of
//! the same run, both timelines, the blueprint; and `rerun rrd verify` on the file.
//! The Python and CLI checks need the tools that `.ci/run` installs (see
//! tests/support/rerun_tools.rs); the replay itself and the file's framing are checked
//! everywhere.

#[path = "support/rerun_tools.rs"]
mod rerun_tools;

use std::path::{Path, PathBuf};
use std::process::Command;
use vgyro::config::Config;
use vgyro::pipeline::{replay, OutputOptions};
use vgyro::source::replay::{Chunking, Pacing};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vgyro-rrd-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Replays `dump` with `cfg`, writing the CSV and the .rrd; returns the run's summary.
fn replay_to_rrd(
    cfg: &Config,
    dump: &Path,
    dir: &Path,
) -> (PathBuf, PathBuf, vgyro::pipeline::RunSummary) {
    let csv = dir.join("replay.csv");
    let rrd = dir.join("replay.rrd");
    let s = replay(
        cfg,
        dump,
        Pacing::Fast,
        Chunking::Fixed(1 << 16),
        &OutputOptions {
            csv: Some(csv.clone()),
            log_seconds: false,
            udp: None,
            rrd: Some(rrd.clone()),
        },
    )
    .unwrap();
    (csv, rrd, s)
}

fn python_check(rrd: &Path, csv: &Path, args: &[&str]) {
    let Some(py) = rerun_tools::python() else {
        eprintln!(
            "VGYRO_RERUN_PYTHON not set: the Rerun SDK checks of {} skipped",
            rrd.display()
        );
        return;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/rerun/check_rrd.py");
    let out = Command::new(py)
        .arg(script)
        .arg(rrd)
        .arg(csv)
        .args(args)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "check_rrd.py failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{}", String::from_utf8_lossy(&out.stdout).trim());
}

#[test]
fn replay_of_the_moving_board_writes_a_complete_recording() {
    let dir = tmpdir("moving");
    let cfg = Config::load(&data("moving_n8.toml")).unwrap();
    let (csv, rrd, s) = replay_to_rrd(&cfg, &data("moving_n8.bin"), &dir);
    let r = s.rerun.expect("a Rerun summary");
    // 10 s at 50 Hz of board time (the dump drops 1 % of its frames: about 500).
    assert!(
        (480..=505).contains(&r.samples),
        "{} visual samples",
        r.samples
    );
    assert_eq!(r.queue_drops, 0, "a replay loses nothing");
    assert!(r.column_sends > 0);
    assert!(rerun_tools::looks_like_rrd(&rrd));
    rerun_tools::verify(&rrd, &dir);
    python_check(&rrd, &csv, &["--gyros", "8", "--attitude"]);
}

#[test]
fn replay_with_online_identification_records_noise_and_allan_curves() {
    let dir = tmpdir("online");
    // Five minutes of the static N = 3 board (made here by the simulator: the checked-in
    // dumps are 10 s, too short for a fit), fits every 30 s from the first minute.
    // Bias instability lowered from the seed's 35 deg/h to 3 deg/h, so that 300 s of
    // 1 Hz means separate the ARW (0.3 deg/sqrt(h)) from it.
    let text = std::fs::read_to_string(data("static_n3.toml"))
        .unwrap()
        .replace(
            "bias_instability_deg_per_h = 35.0",
            "bias_instability_deg_per_h = 3.0",
        )
        + "\n[online]\nmin_stationary_s = 60\nretune_period_s = 30\nmax_tau_s = 30.0\n";
    assert!(text.contains("bias_instability_deg_per_h = 3.0"));
    let f = dir.join("static_n3_online.toml");
    std::fs::write(&f, text).unwrap();
    let dump = dir.join("static_300s.bin");
    let st = Command::new(env!("CARGO_BIN_EXE_vgyro"))
        .args(["simulate", "--config"])
        .arg(&f)
        .args(["--duration-s", "300", "--out"])
        .arg(&dump)
        .status()
        .unwrap();
    assert!(st.success());
    let cfg = Config::load(&f).unwrap();
    let (csv, rrd, s) = replay_to_rrd(&cfg, &dump, &dir);
    let r = s.rerun.expect("a Rerun summary");
    assert!(r.fits >= 5, "fits reaching the recording: {r:?}");
    assert!(
        (14_990..=15_010).contains(&r.samples),
        "{} visual samples",
        r.samples
    );
    rerun_tools::verify(&rrd, &dir);
    python_check(
        &rrd,
        &csv,
        &[
            "--gyros",
            "3",
            "--attitude",
            "--noise",
            "--arw-truth",
            "0.3",
        ],
    );
}

#[test]
fn visual_rate_follows_the_config() {
    let dir = tmpdir("rate");
    let text = std::fs::read_to_string(data("static_n3.toml")).unwrap()
        + "\n[rerun]\nvisual_rate_hz = 10.0\n";
    let f = dir.join("static_n3_10hz.toml");
    std::fs::write(&f, text).unwrap();
    let cfg = Config::load(&f).unwrap();
    let (csv, rrd, s) = replay_to_rrd(&cfg, &data("static_n3.bin"), &dir);
    let r = s.rerun.expect("a Rerun summary");
    assert!(
        (99..=101).contains(&r.samples),
        "{} visual samples at 10 Hz over 10 s",
        r.samples
    );
    // The filter and the CSV stay at the board rate.
    assert!(s.output.rows >= 1990, "{} CSV rows", s.output.rows);
    python_check(
        &rrd,
        &csv,
        &["--gyros", "3", "--attitude", "--visual-rate-hz", "10"],
    );
}

#[test]
fn an_unwritable_rrd_path_is_an_error_naming_it() {
    let cfg = Config::load(&data("static_n3.toml")).unwrap();
    let bad = PathBuf::from("/nonexistent-dir/vgyro/out.rrd");
    let e = replay(
        &cfg,
        &data("static_n3.bin"),
        Pacing::Fast,
        Chunking::Fixed(1 << 16),
        &OutputOptions {
            rrd: Some(bad),
            ..OutputOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("/nonexistent-dir/vgyro/out.rrd"), "{e}");
}
