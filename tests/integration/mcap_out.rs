//! The MCAP recording (`--mcap`, `src/outputs/mcap.rs`), read by readers nobody here wrote
//! (PyPI `mcap` + `mcap-ros2-support`, `tests/mcap/read_mcap.py`) and by `vgyro import`:
//!
//! - a replay of the moving N = 8 dump (dropped frames, both levels) records one
//!   `sensor_msgs/msg/Imu` and one `Vector3Stamped` per CSV row, with the CSV's numbers
//!   bit for bit (corrected rate, filter variance, quaternion in x y z w order, attitude
//!   variance, plain average) and stamps spaced exactly by the board clock; per row one
//!   `Vector3Stamped` per valid gyro (none for an invalid one) whose mean is the plain
//!   average, and a `diagnostic_msgs/msg/DiagnosticArray` per board second;
//! - `vgyro import --mcap` of the recording, replayed, gives back the recorded rate to
//!   within one count of the import's quantisation;
//! - a daemon killed with SIGKILL mid-run leaves a file whose chunks up to the last one it
//!   closed decode, at least one flush period's worth per second of running.

use crate::common;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_vgyro");

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn vgyro(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().expect("runs vgyro");
    assert!(
        out.status.success(),
        "vgyro {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn read(py: &str, mode: &str, file: &Path) -> Value {
    let out = Command::new(py)
        .arg(root().join("tests/mcap/read_mcap.py"))
        .arg(mode)
        .arg(file)
        .output()
        .expect("runs python");
    assert!(
        out.status.success(),
        "read_mcap.py {mode}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn stamp_ns(m: &Value) -> i128 {
    let s = m["stamp"].as_array().expect("stamp");
    let part = |i: usize| i128::from(s[i].as_i64().expect("integer"));
    part(0) * 1_000_000_000 + part(1)
}

#[test]
fn a_replay_s_recording_holds_the_csv_s_numbers() {
    let Some(py) = common::mcap_python() else {
        return;
    };
    let dir = common::tmpdir("mcap", "replay");
    let (out_csv, out_mcap) = (dir.join("rows.csv"), dir.join("rec.mcap"));
    vgyro(&[
        "replay",
        root()
            .join("tests/data/moving_n8.bin")
            .to_str()
            .unwrap_or_default(),
        "--config",
        root()
            .join("tests/data/moving_n8.toml")
            .to_str()
            .unwrap_or_default(),
        "--output-csv",
        out_csv.to_str().unwrap_or_default(),
        "--mcap",
        out_mcap.to_str().unwrap_or_default(),
    ]);
    let (h, rows) = common::csv_numbers(&out_csv);
    let v = read(&py, "full", &out_mcap);
    let msgs = v["messages"].as_array().expect("messages");
    let imu: Vec<&Value> = msgs.iter().filter(|m| m["topic"] == "/vgyro/imu").collect();
    let avg: Vec<&Value> = msgs
        .iter()
        .filter(|m| m["topic"] == "/vgyro/average")
        .collect();
    assert_eq!(imu.len(), rows.len(), "one Imu per CSV row");
    assert_eq!(avg.len(), rows.len(), "one average per CSV row");
    assert_eq!(imu[0]["schema"], "sensor_msgs/msg/Imu");
    assert_eq!(avg[0]["schema"], "geometry_msgs/msg/Vector3Stamped");
    let col = |r: &Vec<f64>, name: &str| r[h[name]];
    let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
    let t0 = stamp_ns(imu[0]);
    let mut with_attitude = 0;
    for (k, r) in rows.iter().enumerate() {
        let (m, a) = (imu[k], avg[k]);
        assert_eq!(m["frame_id"], "vgyro");
        // Stamps: the board clock's spacing, exactly (t_s is whole microseconds).
        let dt_ns = (col(r, "t_s") * 1e6).round() as i128 * 1000;
        assert_eq!(stamp_ns(m) - t0, dt_ns, "row {k}: stamp");
        assert_eq!(m["log_time"].as_i64().unwrap_or(-1) as i128, stamp_ns(m));
        assert_eq!(stamp_ns(a), stamp_ns(m));
        let corrected = ["x", "y", "z"].map(|ax| col(r, &format!("corrected_{ax}_rad_s")));
        let fused = ["x", "y", "z"].map(|ax| col(r, &format!("fused_{ax}_rad_s")));
        let want_w = if corrected.iter().all(|c| c.is_finite()) {
            corrected
        } else {
            fused
        };
        let w = common::float_bits(&m["w"]);
        let w_cov = common::float_bits(&m["w_cov"]);
        for i in 0..3 {
            let ax = ["x", "y", "z"][i];
            assert!(
                same(w[i], want_w[i]),
                "row {k}: rate {ax} {} vs {}",
                w[i],
                want_w[i]
            );
            let sd = col(r, &format!("fused_{ax}_std_rad_s"));
            assert!(same(w_cov[4 * i], sd * sd), "row {k}: rate variance {ax}");
            let av = col(r, &format!("average_{ax}_rad_s"));
            assert!(
                same(common::float_bits(&a["v"])[i], av),
                "row {k}: average {ax}"
            );
        }
        let q = common::float_bits(&m["q"]);
        let q_cov = common::float_bits(&m["q_cov"]);
        let qw = col(r, "qw");
        if qw.is_finite() {
            with_attitude += 1;
            let want = [col(r, "qx"), col(r, "qy"), col(r, "qz"), qw];
            assert_eq!(q, want, "row {k}: quaternion (x, y, z, w)");
            for (i, ax) in ["x", "y", "z"].iter().enumerate() {
                assert!(same(q_cov[4 * i], col(r, &format!("att_var_{ax}_rad2"))));
            }
        } else {
            assert_eq!(q_cov[0], -1.0, "row {k}: no attitude is marked (REP 145)");
        }
    }
    assert!(
        with_attitude > rows.len() / 2,
        "{with_attitude} rows with an attitude"
    );

    // The raw gyros: per row, one per valid gyro, their mean the plain average.
    let mut per_stamp: HashMap<i128, Vec<Vec<f64>>> = HashMap::new();
    for m in msgs.iter().filter(|m| {
        m["topic"]
            .as_str()
            .is_some_and(|t| t.starts_with("/vgyro/gyro"))
    }) {
        assert_eq!(m["schema"], "geometry_msgs/msg/Vector3Stamped");
        per_stamp
            .entry(stamp_ns(m))
            .or_default()
            .push(common::float_bits(&m["v"]));
    }
    let mut partial = 0;
    for (k, r) in rows.iter().enumerate() {
        let g = per_stamp
            .get(&stamp_ns(imu[k]))
            .cloned()
            .unwrap_or_default();
        let n_valid = col(r, "n_valid") as usize;
        assert_eq!(g.len(), n_valid, "row {k}: one message per valid gyro");
        if n_valid < 8 {
            partial += 1;
        }
        if n_valid == 0 {
            continue;
        }
        for (i, ax) in ["x", "y", "z"].iter().enumerate() {
            let mean = g.iter().map(|v| v[i]).sum::<f64>() / g.len() as f64;
            let av = col(r, &format!("average_{ax}_rad_s"));
            assert!(
                (mean - av).abs() <= 1e-12 * av.abs().max(1e-3),
                "row {k}: gyro mean {mean} vs average {av} ({ax})"
            );
        }
    }
    assert!(
        partial > 0,
        "no row with a gyro left out (the dump saturates one)"
    );

    // Health: one per board second, with the counters.
    let health: Vec<&Value> = msgs
        .iter()
        .filter(|m| m["topic"] == "/vgyro/health")
        .collect();
    assert!(
        (9..=11).contains(&health.len()),
        "{} health messages",
        health.len()
    );
    assert_eq!(health[0]["schema"], "diagnostic_msgs/msg/DiagnosticArray");
    let last = &health[health.len() - 1]["status"];
    assert_eq!(last[0]["name"], "vgyro: input");
    assert_eq!(last[2]["values"]["attitude"], "estimating");
    assert!(last[0]["values"].get("garbage_bytes").is_some());
}

#[test]
fn vgyro_import_reads_the_recording_back() {
    let Some(_py) = common::mcap_python() else {
        return;
    };
    let dir = common::tmpdir("mcap", "import");
    let (rows_csv, rec) = (dir.join("rows.csv"), dir.join("rec.mcap"));
    vgyro(&[
        "replay",
        root()
            .join("tests/data/static_n3.bin")
            .to_str()
            .unwrap_or_default(),
        "--config",
        root()
            .join("tests/data/static_n3.toml")
            .to_str()
            .unwrap_or_default(),
        "--output-csv",
        rows_csv.to_str().unwrap_or_default(),
        "--mcap",
        rec.to_str().unwrap_or_default(),
    ]);
    let dump = dir.join("back.bin");
    vgyro(&[
        "import",
        "--out",
        dump.to_str().unwrap_or_default(),
        "--mcap",
        rec.to_str().unwrap_or_default(),
        "--topic",
        "/vgyro/imu",
    ]);
    let cfg = dir.join("back.toml");
    std::fs::write(&cfg, "[board]\nn_gyros = 1\nnominal_rate_hz = 200.0\n").expect("config");
    let back_csv = dir.join("back.csv");
    vgyro(&[
        "replay",
        dump.to_str().unwrap_or_default(),
        "--config",
        cfg.to_str().unwrap_or_default(),
        "--output-csv",
        back_csv.to_str().unwrap_or_default(),
    ]);
    let (h, rows) = common::csv_numbers(&rows_csv);
    let (hb, back) = common::csv_numbers(&back_csv);
    // The import's grid starts at the first stamp and keeps the 5 ms spacing.
    assert!(
        back.len() + 1 >= rows.len() && back.len() <= rows.len(),
        "{} rows back of {}",
        back.len(),
        rows.len()
    );
    let recorded = |r: &Vec<f64>, ax: &str| {
        let c = r[h[&format!("corrected_{ax}_rad_s")]];
        if c.is_finite() {
            c
        } else {
            r[h[&format!("fused_{ax}_rad_s")]]
        }
    };
    // One count of the import's scale (one per gyro: 32767 counts hold its largest |value|
    // on any axis); rounding is off by at most half of one.
    let peak = ["x", "y", "z"]
        .iter()
        .flat_map(|ax| rows.iter().map(|r| recorded(r, ax).abs()))
        .fold(0.0, f64::max);
    let count = peak / 32_767.0 * (1.0 + 1e-6);
    assert!(peak > 0.0);
    for ax in ["x", "y", "z"] {
        let mut worst: f64 = 0.0;
        for (r, b) in rows.iter().zip(&back) {
            let got = b[hb[&format!("average_{ax}_rad_s")]];
            worst = worst.max((got - recorded(r, ax)).abs());
        }
        assert!(
            worst <= 0.5 * count,
            "{ax}: imported back within {worst:e} rad/s, one count is {count:e}"
        );
    }
}

#[test]
fn a_killed_daemon_leaves_a_readable_recording() {
    let Some(py) = common::mcap_python() else {
        return;
    };
    let dir = common::tmpdir("mcap", "kill");
    let rec = dir.join("live.mcap");
    let mut child = Command::new(BIN)
        .args(["run", "--config"])
        .arg(root().join("config/demo.toml"))
        .arg("--mcap")
        .arg(&rec)
        .args(["--duration-s", "60"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starts the daemon");
    std::thread::sleep(std::time::Duration::from_secs_f64(4.5));
    // SIGKILL: no destructor, no summary section, no footer.
    let _ = child.kill();
    let _ = child.wait();
    let v = read(&py, "stream", &rec);
    let n = v["messages"].as_u64().unwrap_or(0);
    let imu = v["topics"]["/vgyro/imu"].as_u64().unwrap_or(0);
    // 200 Hz with chunks closed every board second: at least two whole seconds are in
    // after 4.5 s (the daemon starts its board and opens the port within 1.5 s).
    assert!(
        imu >= 400,
        "{imu} Imu messages decoded ({n} in all; {})",
        v["ended"]
    );
    let topic = |t: &str| v["topics"][t].as_u64().unwrap_or(0);
    assert_eq!(topic("/vgyro/average"), imu, "every Imu has its average");
    // N = 3, all valid: every Imu has its gyros (the last row's may be cut off).
    for i in 0..3 {
        let g = topic(&format!("/vgyro/gyro{i}"));
        assert!(g + 1 >= imu && g <= imu, "gyro{i}: {g} of {imu}");
    }
    assert!(topic("/vgyro/health") >= 2, "{}", v["topics"]);
    assert!(n >= 5 * imu, "{n} messages");
}
