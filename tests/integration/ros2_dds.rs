//! ROS 2 publishing over DDS (`[ros2]`, `src/outputs/ros2/`), received by a DDS
//! implementation nobody here wrote: Eclipse Cyclone DDS (PyPI `cyclonedds`, its C library
//! bundled) in `tests/integration/ros2_dds/subscribe.py`, with the ROS 2 types declared
//! there as IDL under their DDS names, over loopback only (discovery by unicast to
//! 127.0.0.1, no multicast: `ros2_dds/cyclonedds.xml`; vgyro with `interfaces =
//! ["127.0.0.1"]`).
//!
//! A `--realtime` replay of the moving N = 8 dump (dropped frames, a saturating gyro, both
//! levels) publishes, and what arrives is compared with the replay CSV of the same run:
//!
//! - every `sensor_msgs/msg/Imu` received is a CSV row, bit for bit (corrected rate,
//!   filter variance, quaternion in x y z w order, attitude variance or `-1`), its stamp
//!   the board clock's spacing exactly (one offset for all), and most rows arrive
//!   (samples sent before discovery ends are lost: best effort, volatile);
//! - the `gyro<i>` of a sample average to the CSV's plain average, and a gyro invalid in a
//!   sample (`n_valid` < 8) publishes nothing then;
//! - `health` arrives about once a second with its three statuses and counters.

use crate::common;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_vgyro");

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Python with `cyclonedds` ([`common::python_with`]).
pub fn cyclone_python() -> Option<String> {
    common::python_with("cyclonedds.domain cyclonedds.idl", "cyclonedds==11.0.1")
}

/// A started Cyclone DDS subscriber; [`Subscriber::finish`] waits for its JSON.
pub struct Subscriber {
    child: std::process::Child,
}

impl Subscriber {
    /// Starts `subscribe.py` on `domain` and returns once its readers exist.
    pub fn start(py: &str, domain: u16, gyros: usize, idle_s: f64, timeout_s: f64) -> Subscriber {
        let dir = root().join("tests/integration/ros2_dds");
        let mut child = Command::new(py)
            .arg(dir.join("subscribe.py"))
            .args(["--domain", &domain.to_string()])
            .args(["--gyros", &gyros.to_string()])
            .args(["--idle-s", &idle_s.to_string()])
            .args(["--timeout-s", &timeout_s.to_string()])
            .env(
                "CYCLONEDDS_URI",
                format!("file://{}", dir.join("cyclonedds.xml").display()),
            )
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starts the Cyclone DDS subscriber");
        let stderr = child.stderr.take().expect("piped");
        let mut lines = BufReader::new(stderr).lines();
        let mut said = Vec::new();
        loop {
            match lines.next() {
                Some(Ok(l)) if l.trim() == "ready" => break,
                Some(Ok(l)) => said.push(l),
                _ => panic!(
                    "the subscriber ended before it was ready: {}",
                    said.join("\n")
                ),
            }
        }
        // Keep draining its stderr so that it never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        Subscriber { child }
    }

    pub fn finish(self) -> Value {
        let out = self.child.wait_with_output().expect("subscriber output");
        assert!(out.status.success(), "subscriber failed: {:?}", out.status);
        serde_json::from_slice(&out.stdout).expect("subscriber JSON")
    }
}

/// A DDS domain of this process's own, so that parallel runs on one host do not meet.
pub fn domain(offset: u32) -> u16 {
    (100 + (std::process::id() + offset) % 120) as u16
}

fn int(v: &Value) -> i128 {
    i128::from(v.as_i64().expect("integer"))
}

#[test]
fn a_cyclone_dds_subscriber_receives_the_replay_s_numbers() {
    let Some(py) = cyclone_python() else {
        return;
    };
    let dir = common::tmpdir("ros2_dds", "replay");
    let d = domain(0);
    let cfg = dir.join("cfg.toml");
    let base = std::fs::read_to_string(root().join("tests/data/moving_n8.toml")).expect("config");
    std::fs::write(
        &cfg,
        format!("{base}\n[ros2]\ndomain_id = {d}\ninterfaces = [\"127.0.0.1\"]\n"),
    )
    .expect("config");
    let rows_csv = dir.join("rows.csv");
    let sub = Subscriber::start(&py, d, 8, 3.0, 60.0);
    let out = Command::new(BIN)
        .arg("replay")
        .arg(root().join("tests/data/moving_n8.bin"))
        .arg("--config")
        .arg(&cfg)
        .arg("--realtime")
        .arg("--output-csv")
        .arg(&rows_csv)
        .arg("--json")
        .output()
        .expect("runs vgyro");
    assert!(
        out.status.success(),
        "vgyro replay: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_slice(&out.stdout).expect("summary JSON");
    let got = sub.finish();
    let (h, rows) = common::csv_numbers(&rows_csv);
    let col = |r: &Vec<f64>, name: &str| r[h[name]];
    let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
    let ros2 = &summary["ros2"];
    assert_eq!(
        ros2["queue_drops"], 0,
        "a replay waits for the queue: {ros2}"
    );
    assert_eq!(ros2["write_errors"], 0, "{ros2}");

    // Rows by their rate's bits (each row's rate is its own: a moving board, 8 gyros).
    let rate = |r: &Vec<f64>| {
        let c = ["x", "y", "z"].map(|ax| col(r, &format!("corrected_{ax}_rad_s")));
        if c.iter().all(|v| v.is_finite()) {
            c
        } else {
            ["x", "y", "z"].map(|ax| col(r, &format!("fused_{ax}_rad_s")))
        }
    };
    let mut by_rate = std::collections::HashMap::new();
    for (k, r) in rows.iter().enumerate() {
        by_rate.insert(rate(r).map(f64::to_bits), k);
    }
    let imu = got["imu"].as_array().expect("imu");
    assert!(
        imu.len() * 10 >= rows.len() * 7,
        "{} Imu samples received of {} rows",
        imu.len(),
        rows.len()
    );
    let mut offset: Option<i128> = None;
    let mut row_of_stamp = std::collections::HashMap::new();
    let mut with_attitude = 0;
    for m in imu {
        let w = common::float_bits(&m["w"]);
        let key = [w[0], w[1], w[2]].map(f64::to_bits);
        let Some(&k) = by_rate.get(&key) else {
            panic!("an Imu whose rate is no CSV row's: {w:?}");
        };
        let r = &rows[k];
        assert_eq!(m["frame_id"], "vgyro");
        // Stamps: the board clock's spacing, exactly (t_s is whole microseconds).
        let stamp = int(&m["stamp"]);
        let t_ns = (col(r, "t_s") * 1e6).round() as i128 * 1000;
        let o = *offset.get_or_insert(stamp - t_ns);
        assert_eq!(stamp - t_ns, o, "row {k}: stamp off the board clock");
        row_of_stamp.insert(stamp, k);
        let w_cov = common::float_bits(&m["w_cov"]);
        for (i, ax) in ["x", "y", "z"].iter().enumerate() {
            let sd = col(r, &format!("fused_{ax}_std_rad_s"));
            assert!(same(w_cov[4 * i], sd * sd), "row {k}: rate variance {ax}");
        }
        let (q, q_cov) = (common::float_bits(&m["q"]), common::float_bits(&m["q_cov"]));
        let qw = col(r, "qw");
        if qw.is_finite() {
            with_attitude += 1;
            assert_eq!(q, [col(r, "qx"), col(r, "qy"), col(r, "qz"), qw], "row {k}");
            for (i, ax) in ["x", "y", "z"].iter().enumerate() {
                assert!(same(q_cov[4 * i], col(r, &format!("att_var_{ax}_rad2"))));
            }
        } else {
            assert_eq!(q_cov[0], -1.0, "row {k}: no attitude is marked (REP 145)");
        }
        assert!(common::float_bits(&m["a"]).iter().all(|v| v.is_finite()));
    }
    assert!(
        with_attitude > imu.len() / 2,
        "{with_attitude} with an attitude"
    );

    // The raw gyros: per stamp, their mean is the plain average; an invalid one is absent.
    let mut per_stamp: std::collections::HashMap<i128, Vec<[f64; 3]>> = Default::default();
    for i in 0..8 {
        let g = got[format!("gyro{i}")].as_array().expect("gyro topic");
        assert!(!g.is_empty(), "nothing on gyro{i}");
        for m in g {
            let v = common::float_bits(&m["v"]);
            per_stamp
                .entry(int(&m["stamp"]))
                .or_default()
                .push([v[0], v[1], v[2]]);
        }
    }
    let (mut checked, mut partial) = (0, 0);
    for (stamp, k) in &row_of_stamp {
        let r = &rows[*k];
        let Some(g) = per_stamp.get(stamp) else {
            continue;
        };
        let n_valid = col(r, "n_valid") as usize;
        assert!(
            g.len() <= n_valid,
            "row {k}: {} gyros, {n_valid} valid",
            g.len()
        );
        if g.len() < n_valid {
            continue; // one lost on the way (best effort)
        }
        if n_valid < 8 {
            partial += 1;
        }
        for (i, ax) in ["x", "y", "z"].iter().enumerate() {
            let mean = g.iter().map(|v| v[i]).sum::<f64>() / g.len() as f64;
            let avg = col(r, &format!("average_{ax}_rad_s"));
            assert!(
                (mean - avg).abs() <= 1e-12 * avg.abs().max(1e-3),
                "row {k}: gyro mean {mean} vs average {avg} ({ax})"
            );
        }
        checked += 1;
    }
    assert!(
        checked * 10 >= row_of_stamp.len() * 9,
        "{checked} samples' gyros checked"
    );
    assert!(
        partial > 0,
        "no sample with a gyro left out (the dump saturates one)"
    );

    // Health: about 1 Hz over a 10 s replay, with the counters.
    let health = got["health"].as_array().expect("health");
    assert!(
        (7..=13).contains(&health.len()),
        "{} health messages",
        health.len()
    );
    let last = &health[health.len() - 1]["status"];
    let names: Vec<&str> = last
        .as_array()
        .expect("statuses")
        .iter()
        .map(|s| s["name"].as_str().unwrap_or_default())
        .collect();
    assert_eq!(names, ["vgyro: input", "vgyro: outputs", "vgyro: filter"]);
    let frames: u64 = last[0]["values"]["frames"]
        .as_str()
        .and_then(|v| v.parse().ok())
        .expect("frames");
    assert!(frames as usize >= rows.len(), "{frames} frames");
    assert_eq!(last[1]["values"]["ros2_queue_drops"], "0");
    assert!(last[0]["values"].get("garbage_bytes").is_some());
    assert_eq!(last[2]["values"]["attitude"], "estimating");

    // What it took (board frame received -> sample received here), for the log.
    let mut lat: Vec<i128> = imu
        .iter()
        .map(|m| int(&m["recv"]) - int(&m["stamp"]))
        .collect();
    lat.sort_unstable();
    eprintln!(
        "ros2_dds: {} of {} Imu received, latency p50 {:.2} ms, p99 {:.2} ms",
        imu.len(),
        rows.len(),
        lat[lat.len() / 2] as f64 / 1e6,
        lat[lat.len() * 99 / 100] as f64 / 1e6
    );
}
