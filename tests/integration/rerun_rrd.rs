//! The Rerun recording of a replay of a checked-in dump, read back by the real Rerun SDK
//! (tests/rerun/check_rrd.py): entity paths, row counts, values against the replay CSV of
//! the same run, both timelines, the blueprint; and `rerun rrd verify` on the file.
//! The Python and CLI checks need the tools that `.ci/run` installs (see
//! tests/integration/common/rerun_tools.rs); the replay itself and the file's framing are checked
//! everywhere.

use crate::common;
use crate::common::rerun_tools;

use std::path::{Path, PathBuf};
use std::process::Command;
use vgyro::config::Config;
use vgyro::daemon::pipeline::{replay, OutputOptions};
use vgyro::daemon::source::replay::{Chunking, Pacing};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Replays `dump` with `cfg`, writing the CSV and the .rrd; returns the run's summary.
fn replay_to_rrd(
    cfg: &Config,
    dump: &Path,
    dir: &Path,
) -> (PathBuf, PathBuf, vgyro::daemon::pipeline::RunSummary) {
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
            viewer: None,
            web_viewer: None,
            mcap: None,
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
    let dir = common::tmpdir("rrd", "moving");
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
    let dir = common::tmpdir("rrd", "online");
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
    let dir = common::tmpdir("rrd", "rate");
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
            viewer: None,
            mcap: None,
            ..OutputOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("/nonexistent-dir/vgyro/out.rrd"), "{e}");
}

#[test]
fn a_busy_serve_port_is_an_error_naming_it() {
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let dir = common::tmpdir("rrd", "busy");
    let text = std::fs::read_to_string(data("static_n3.toml")).unwrap()
        + &format!("\n[rerun]\nserve_port = {port}\n");
    let f = dir.join("busy.toml");
    std::fs::write(&f, text).unwrap();
    let cfg = Config::load(&f).unwrap();
    let e = replay(
        &cfg,
        &data("static_n3.bin"),
        Pacing::Fast,
        Chunking::Fixed(1 << 16),
        &OutputOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("rerun.serve_port") && e.contains(&port.to_string()),
        "{e}"
    );
}

/// A TCP port that was free a moment ago.
/// The static N = 3 dump's config plus a `[rerun]` table with `rerun` (keys), in `dir`.
fn static_config_with(dir: &Path, rerun: &str) -> PathBuf {
    let text =
        std::fs::read_to_string(data("static_n3.toml")).unwrap() + &format!("\n[rerun]\n{rerun}");
    let f = dir.join("config.toml");
    std::fs::write(&f, text).unwrap();
    f
}

/// Replays the 10 s static dump at 2x to a connect sink; a real viewer process (`rerun
/// --save`, which stores what it receives) starts `late_ms` later. Returns the daemon's
/// JSON summary and the viewer's file (`None` without the Rerun tools).
fn replay_to_late_viewer(
    name: &str,
    late_ms: u64,
    extra: &str,
) -> Option<(serde_json::Value, PathBuf)> {
    let Some(bin) = rerun_tools::rerun_bin() else {
        eprintln!("VGYRO_RERUN_BIN not set: the late-viewer check skipped");
        return None;
    };
    let dir = common::tmpdir("rrd", name);
    let port = common::free_port();
    let f = static_config_with(
        &dir,
        &format!("connect = \"rerun+http://127.0.0.1:{port}/proxy\"\n{extra}"),
    );
    let received = dir.join("received.rrd");
    let vg = Command::new(env!("CARGO_BIN_EXE_vgyro"))
        .args(["replay"])
        .arg(data("static_n3.bin"))
        .arg("--config")
        .arg(&f)
        .args(["--speed", "2", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(late_ms));
    let mut viewer = rerun_tools::rerun_command(&bin, &dir)
        .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
        .arg(&received)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let out = vg.wait_with_output().unwrap();
    assert!(out.status.success());
    // Let the last chunks arrive, then stop the viewer (SIGINT flushes its file).
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let _ = Command::new("kill")
        .args(["-INT", &viewer.id().to_string()])
        .status();
    let _ = viewer.wait();
    assert!(received.exists(), "the viewer stored nothing");
    Some((serde_json::from_slice(&out.stdout).unwrap(), received))
}

/// What the viewer received: rows of /rates/average, its first board time, the
/// application ids of the recordings and blueprints, whether the static body model came,
/// whether the blueprint has its views (not just its store info).
fn viewer_view(received: &Path) -> Option<String> {
    let py = rerun_tools::python()?;
    let script = "import sys\nfrom rerun.experimental import RrdReader\n\
        r = RrdReader(sys.argv[1])\n\
        s = r.stream().collect()\n\
        n = sum(c.num_rows for c in s.stream() if c.entity_path == '/rates/average' and not c.is_static)\n\
        df = s.reader(index='board_time', contents='/rates/average').to_pandas()\n\
        t0 = min(t.total_seconds() for t in df['board_time'])\n\
        app = [x.application_id for x in r.recordings()]\n\
        bp = [x.application_id for x in r.blueprints()]\n\
        box = '/world/body/box' in s.schema().entity_paths()\n\
        bpe = len(list(r.stream(store=r.blueprints()[0]).collect().schema().entity_paths())) if bp else 0\n\
        print(n, round(t0, 3), app, bp, box, bpe > 10)\n";
    let out = Command::new(py)
        .args(["-c", script])
        .arg(received)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The connect sink against a viewer that starts after the data: the link holds the
/// first second in its backlog, delivers it once the viewer is up, and goes on streaming.
#[test]
fn connect_sink_delivers_to_a_viewer_that_starts_late() {
    let Some((summary, received)) = replay_to_late_viewer("late", 1000, "") else {
        return;
    };
    assert_eq!(summary["rerun"]["samples"], 500);
    assert_eq!(summary["rerun"]["viewer_drops"], 0, "{}", summary["rerun"]);
    if let Some(v) = viewer_view(&received) {
        // Every decimated sample, the first second too; vgyro's recording and blueprint.
        assert_eq!(
            v, "500 0.0 ['vgyro'] ['vgyro'] True True",
            "what the viewer got"
        );
    }
}

/// `spawn = true`: the daemon starts the viewer itself and streams to it. The viewer here
/// is the real binary behind a wrapper (`spawn_executable`) that adds `--save`, so it runs
/// without a window and stores what it receives (and has its own log: a spawned viewer
/// inherits the daemon's stdout and stderr).
#[test]
fn spawn_sink_starts_a_viewer_and_streams_to_it() {
    let Some(bin) = rerun_tools::rerun_bin() else {
        eprintln!("VGYRO_RERUN_BIN not set: the spawn check skipped");
        return;
    };
    let dir = common::tmpdir("rrd", "spawn");
    let received = dir.join("received.rrd");
    let pidfile = dir.join("viewer.pid");
    let wrapper = dir.join("rerun-wrapper");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\nexport XDG_CONFIG_HOME={d}/config XDG_DATA_HOME={d}/data \
             XDG_CACHE_HOME={d}/cache RERUN_ANALYTICS=0\n\
             if [ \"$1\" = --version ]; then exec {b} --version; fi\n\
             echo $$ > {p}\nexec {b} --bind 127.0.0.1 \"$@\" --save {r} >{d}/viewer.log 2>&1\n",
            d = dir.display(),
            b = bin.display(),
            p = pidfile.display(),
            r = received.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(
        &wrapper,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    let port = common::free_port();
    let f = static_config_with(
        &dir,
        &format!(
            "spawn = true\nspawn_port = {port}\nspawn_executable = \"{}\"\n",
            wrapper.display()
        ),
    );
    let out = Command::new(env!("CARGO_BIN_EXE_vgyro"))
        .args(["replay"])
        .arg(data("static_n3.bin"))
        .arg("--config")
        .arg(&f)
        .args(["--speed", "2", "--json"])
        .output()
        .unwrap();
    let pid = std::fs::read_to_string(&pidfile).unwrap_or_default();
    // Let the last chunks arrive, then stop the viewer (SIGINT flushes its file).
    std::thread::sleep(std::time::Duration::from_millis(1500));
    if !pid.trim().is_empty() {
        let _ = Command::new("kill").args(["-INT", pid.trim()]).status();
        let t = std::time::Instant::now();
        while Command::new("kill")
            .args(["-0", pid.trim()])
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
            && t.elapsed() < std::time::Duration::from_secs(10)
        {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        // A viewer that ignored SIGINT for 10 s is not left running after the test.
        let _ = Command::new("kill")
            .args(["-KILL", pid.trim()])
            .stderr(std::process::Stdio::null())
            .status();
    }
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!pid.trim().is_empty(), "the viewer was not spawned");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["rerun"]["samples"], 500);
    assert_eq!(summary["rerun"]["viewer_drops"], 0, "{}", summary["rerun"]);
    assert!(received.exists(), "the spawned viewer stored nothing");
    if let Some(v) = viewer_view(&received) {
        assert_eq!(
            v, "500 0.0 ['vgyro'] ['vgyro'] True True",
            "what the spawned viewer got"
        );
    }
}

/// A backlog too small for the wait: the oldest data is dropped and counted, and the
/// viewer still gets a recording it can open as vgyro's: the store info, the blueprint
/// and the static body model are never among what is dropped.
#[test]
fn a_full_backlog_drops_old_data_but_not_the_recording_identity() {
    let Some((summary, received)) =
        replay_to_late_viewer("late-small", 2500, "backlog_mib = 0.02\n")
    else {
        return;
    };
    let drops = summary["rerun"]["viewer_drops"].as_u64().unwrap();
    assert!(drops > 0, "{}", summary["rerun"]);
    if let Some(v) = viewer_view(&received) {
        let parts: Vec<&str> = v.splitn(3, ' ').collect();
        let rows: u64 = parts[0].parse().unwrap();
        let t0: f64 = parts[1].parse().unwrap();
        // Some rows dropped, and more than a second of data reached it (how much depends
        // on when the viewer is up and the link's next probe, at most 1 s later).
        assert!(rows < 500 && rows > 50, "{v}");
        assert!(t0 > 1.0, "the oldest data should be gone: {v}");
        assert_eq!(parts[2], "['vgyro'] ['vgyro'] True True", "{v}");
    }
}

/// `--viewer URL` streams to a running viewer without a `[rerun]` table in the config (the
/// README's one-flag live view); a value that is not a URL is a usage error naming the
/// flag.
#[test]
fn viewer_flag_streams_to_a_running_viewer() {
    let (code, err) = {
        let o = Command::new(env!("CARGO_BIN_EXE_vgyro"))
            .arg("replay")
            .arg(data("static_n3.bin"))
            .arg("--config")
            .arg(data("static_n3.toml"))
            .args(["--viewer", "localhost:9876"])
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--viewer localhost:9876"), "{err}");
    let Some(bin) = rerun_tools::rerun_bin() else {
        return;
    };
    let dir = common::tmpdir("rrd", "viewer-flag");
    let port = common::free_port();
    let received = dir.join("received.rrd");
    let mut viewer = rerun_tools::rerun_command(&bin, &dir)
        .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
        .arg(&received)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let out = Command::new(env!("CARGO_BIN_EXE_vgyro"))
        .arg("replay")
        .arg(data("static_n3.bin"))
        .arg("--config")
        .arg(data("static_n3.toml"))
        .args(["--speed", "4", "--json", "--viewer"])
        .arg(format!("rerun+http://127.0.0.1:{port}/proxy"))
        .output()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let _ = Command::new("kill")
        .args(["-INT", &viewer.id().to_string()])
        .status();
    let _ = viewer.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["rerun"]["viewer_drops"], 0, "{}", s["rerun"]);
    assert!(
        rerun_tools::looks_like_rrd(&received),
        "the viewer got nothing: {err}"
    );
    if let Some(v) = viewer_view(&received) {
        assert!(v.starts_with("500 "), "what the viewer got: {v}");
    }
}
