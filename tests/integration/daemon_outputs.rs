//! The daemon's faces to other programs, end to end: `vgyro run` on the built-in simulated
//! board forwards its outputs over UDP to `vgyro listen` and to the Python example client;
//! SIGHUP moves the UDP output to a new destination without restarting the filter;
//! SIGTERM stops it within a second with the capture and the `.rrd` flushed and readable.

use crate::common;
use crate::common::rerun_tools;

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_vgyro")
}

fn demo_config(dir: &Path, udp: Option<u16>) -> PathBuf {
    let mut text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/demo.toml"))
            .unwrap();
    if let Some(p) = udp {
        text.push_str(&format!("\n[udp]\ndestinations = [\"127.0.0.1:{p}\"]\nformat = \"binary\"\nsamples_per_datagram = 4\n"));
    }
    let f = dir.join("demo.toml");
    std::fs::write(&f, text).unwrap();
    f
}

fn start_daemon(cfg: &Path, extra: &[&str]) -> Child {
    Command::new(bin())
        .args(["run", "--config"])
        .arg(cfg)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig}");
}

#[test]
fn udp_output_reaches_vgyro_listen_and_the_python_client() {
    let port = common::free_port();
    let py_port = common::free_port();
    let listen = Command::new(bin())
        .args([
            "listen",
            &format!("127.0.0.1:{port}"),
            "--json",
            "--count",
            "8",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let py = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/udp_listen.py"))
        .args([
            "--once",
            "--timeout-s",
            "20",
            &format!("127.0.0.1:{py_port}"),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let dir = common::tmpdir("out", "udp");
    let cfg = demo_config(&dir, None);
    let out = Command::new(bin())
        .args(["run", "--config"])
        .arg(&cfg)
        .args([
            "--duration-s",
            "2.5",
            "--json",
            "--udp",
            &format!("127.0.0.1:{port}"),
            "--udp",
            &format!("127.0.0.1:{py_port}"),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["udp"]["totals"].is_object(), "{summary}");
    let l = listen.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&l.stdout);
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with('{') || l.starts_with('['))
        .collect();
    assert!(
        lines.len() >= 8,
        "listen printed: {text}\n{}",
        String::from_utf8_lossy(&l.stderr)
    );
    let first: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    let v = if first.is_array() {
        first[0].clone()
    } else {
        first
    };
    assert!(v["timestamp"].as_f64().is_some(), "{v}");
    let w = v["angular_velocity"]["x"].as_f64().unwrap();
    assert!(w.abs() < 0.05, "static board: {v}");
    let p = py.wait_with_output().unwrap();
    assert!(
        p.status.success(),
        "python client: {}",
        String::from_utf8_lossy(&p.stderr)
    );
    let ptext = String::from_utf8_lossy(&p.stdout);
    let pj: serde_json::Value = serde_json::from_str(ptext.lines().next().unwrap()).unwrap();
    assert!(
        pj.to_string().contains("timestamp") || pj.to_string().contains("t_board"),
        "{pj}"
    );
}

fn recv_one(sock: &UdpSocket, within: Duration) -> bool {
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let t0 = Instant::now();
    let mut buf = [0u8; 2048];
    while t0.elapsed() < within {
        if sock.recv(&mut buf).is_ok() {
            return true;
        }
    }
    false
}

#[test]
fn sighup_moves_the_udp_output_and_sigterm_stops_cleanly() {
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (pa, pb) = (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    );
    let dir = common::tmpdir("out", "hup");
    let cfg = demo_config(&dir, Some(pa));
    // A viewer link to nobody as well: closing it must not delay the stop.
    let nobody = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text.push_str(&format!(
        "\n[rerun]\nconnect = \"rerun+http://127.0.0.1:{nobody}/proxy\"\n"
    ));
    std::fs::write(&cfg, text).unwrap();
    let cap = dir.join("capture.bin");
    let rrd = dir.join("run.rrd");
    let mut d = start_daemon(
        &cfg,
        &[
            "--json",
            "--capture",
            cap.to_str().unwrap(),
            "--rrd",
            rrd.to_str().unwrap(),
        ],
    );
    assert!(
        recv_one(&a, Duration::from_secs(10)),
        "no datagram at the first destination"
    );
    // Point the config at b and reload.
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(&format!("127.0.0.1:{pa}"), &format!("127.0.0.1:{pb}"));
    std::fs::write(&cfg, text).unwrap();
    signal(&d, "HUP");
    assert!(
        recv_one(&b, Duration::from_secs(5)),
        "no datagram at the new destination after SIGHUP"
    );
    // Drain what was in flight to a, then a must stay quiet.
    std::thread::sleep(Duration::from_millis(300));
    let mut buf = [0u8; 2048];
    a.set_nonblocking(true).unwrap();
    while a.recv(&mut buf).is_ok() {}
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        a.recv(&mut buf).is_err(),
        "the old destination still receives"
    );
    // SIGTERM: exit 0 within a second, capture flushed.
    let t0 = Instant::now();
    signal(&d, "TERM");
    let status = loop {
        if let Some(s) = d.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(3), "daemon did not stop");
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = t0.elapsed();
    let out = d.wait_with_output().unwrap();
    assert!(status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(took < Duration::from_secs(1), "stopped in {took:?}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let insp = Command::new(bin())
        .arg("inspect")
        .arg(&cap)
        .arg("--json")
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&insp.stdout).unwrap();
    assert_eq!(
        v["bytes"], summary["sources"][0]["bytes"],
        "capture holds every byte read"
    );
    assert_eq!(v["crc_errors"], 0);
    assert!(v["samples"].as_u64().unwrap() > 100);
    // The recording is closed too: every decimated sample is in a readable file (the
    // daemon writes no footer, see [rerun] save in config/vgyro.toml).
    assert!(summary["rerun"]["samples"].as_u64().unwrap() > 20);
    assert!(rerun_tools::looks_like_rrd(&rrd), "{}", rrd.display());
    rerun_tools::verify_with(&rrd, &dir, &["--check-footers=false"]);
}

/// systemd's notification protocol against a socket of the test's own (what systemd
/// does for a `Type=notify` unit with `WatchdogSec=`): `READY=1` once the port is open,
/// `STATUS=` with the health line, `WATCHDOG=1` about every half watchdog period while
/// the filter runs, `STOPPING=1` on SIGTERM. `WATCHDOG_PID` must be the daemon's own
/// pid, so the daemon is started through `sh -c 'WATCHDOG_PID=$$ exec ...'`.
#[test]
fn systemd_notify_ready_status_watchdog_and_stopping() {
    use std::os::unix::net::UnixDatagram;
    let dir = common::tmpdir("out", "notify");
    let cfg = demo_config(&dir, None);
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replace("[run]\n", "[run]\nhealth_period_s = 0.5\n"),
    )
    .unwrap();
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let t0 = Instant::now();
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "WATCHDOG_PID=$$ exec '{}' run --config '{}'",
            bin(),
            cfg.display()
        ))
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "400000")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut msgs: Vec<(f64, String)> = Vec::new();
    let mut buf = [0u8; 4096];
    let mut stopped = false;
    while t0.elapsed() < Duration::from_secs(15) {
        if let Ok(n) = sock.recv(&mut buf) {
            msgs.push((
                t0.elapsed().as_secs_f64(),
                String::from_utf8_lossy(&buf[..n]).to_string(),
            ));
        }
        let pings = msgs
            .iter()
            .filter(|(_, m)| m.contains("WATCHDOG=1"))
            .count();
        let status = msgs.iter().any(|(_, m)| m.contains("frames/s"));
        if !stopped && pings >= 6 && status {
            signal(&child, "TERM");
            stopped = true;
        }
        if stopped && msgs.iter().any(|(_, m)| m.contains("STOPPING=1")) {
            break;
        }
    }
    if !stopped {
        let _ = child.kill();
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let all: Vec<&str> = msgs.iter().map(|(_, m)| m.as_str()).collect();
    assert!(
        stopped,
        "no 6 pings and a health STATUS within 15 s: {all:?}\n{stderr}"
    );
    assert!(out.status.success(), "{stderr}");
    let ready = msgs
        .iter()
        .position(|(_, m)| m.contains("READY=1"))
        .unwrap_or_else(|| panic!("no READY=1: {all:?}"));
    assert!(
        msgs[ready].1.contains("STATUS=reading 1 port(s)"),
        "the built-in board's pty is open at READY: {all:?}"
    );
    let first_ping = msgs
        .iter()
        .position(|(_, m)| m.contains("WATCHDOG=1"))
        .unwrap();
    assert!(ready < first_ping, "READY before the first ping: {all:?}");
    // Pings every 200 ms (half of WATCHDOG_USEC): no gap near the 400 ms timeout.
    let ping_t: Vec<f64> = msgs
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    for w in ping_t.windows(2) {
        assert!(w[1] - w[0] < 0.35, "pings {ping_t:?}");
    }
    assert!(
        all.iter()
            .any(|m| m.contains("STATUS=") && m.contains("frames/s")),
        "{all:?}"
    );
    assert!(all.last().unwrap().contains("STOPPING=1"), "{all:?}");
    assert!(stderr.contains("systemd watchdog"), "{stderr}");
}

/// A full disk under the capture and the CSV (`/dev/full`: every write fails with
/// ENOSPC): each is logged once and stops, the daemon goes on (the filter keeps producing
/// rows, UDP and health carry on), exits 0, and the summary says what stopped and why. A
/// replay, a batch job, fails after its summary when its CSV is cut short.
#[test]
fn a_full_disk_stops_the_capture_and_the_csv_not_the_daemon() {
    let dir = common::tmpdir("out", "full");
    let cfg = demo_config(&dir, None);
    let out = Command::new(bin())
        .args(["run", "--config"])
        .arg(&cfg)
        .args([
            "--duration-s",
            "2.5",
            "--json",
            "--force",
            "--capture",
            "/dev/full",
            "--output-csv",
            "/dev/full",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cap = &s["capture"];
    assert!(
        cap["error"]
            .as_str()
            .unwrap()
            .contains("No space left on device"),
        "{cap}"
    );
    assert!(cap["dropped_bytes"].as_u64().unwrap() > 0, "{cap}");
    let o = &s["output"];
    assert!(
        o["csv_error"].as_str().unwrap().contains("/dev/full"),
        "{o}"
    );
    // The filter went on: rows for the whole run, most of them not in the CSV.
    let rows = o["rows"].as_u64().unwrap();
    assert!(rows >= 300, "{o}");
    assert!(o["csv_rows_lost"].as_u64().unwrap() >= rows - 400, "{o}");
    assert_eq!(stderr.matches("capture stopped").count(), 1, "{stderr}");
    assert_eq!(stderr.matches("CSV output stopped").count(), 1, "{stderr}");

    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let r = Command::new(bin())
        .arg("replay")
        .arg(data.join("static_n3.bin"))
        .arg("--config")
        .arg(data.join("static_n3.toml"))
        .args(["--json", "--output-csv", "/dev/full"])
        .output()
        .unwrap();
    let rerr = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "a replay with a lost CSV must fail");
    assert!(
        rerr.contains("/dev/full") && rerr.contains("rows lost"),
        "{rerr}"
    );
    let rs: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert!(rs["output"]["rows"].as_u64().unwrap() > 0);
}
