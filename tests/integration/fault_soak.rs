//! The fault soak: `vgyro run` at 200 Hz with every output on (CSV, capture, UDP, Rerun
//! `.rrd` and a viewer link) while everything that happens in the field happens at once,
//! on a schedule:
//!
//! | fault | how | schedule (hour / CI run) |
//! | --- | --- | --- |
//! | serial link pulled | the pty closed, reopened 2 s later behind the same symlink | every 30 s |
//! | board restarted | 1 s of silence, then a new board whose clock and sequence start over | every 5 min / every third of the run |
//! | viewer comes and goes | the real `rerun` viewer started and stopped on the `connect` port | every 15 s |
//! | SIGHUP | the outputs reloaded | every 10 s |
//! | disk full | the capture and the `.rrd` on a small tmpfs (root) that fills up | once |
//! | line noise | 64 random bytes between two frames | every 60 s / every quarter of the run |
//!
//! Checked end to end by sequence numbers, board -> UDP: every sample written to the pty
//! arrives over UDP, except those written while the cable was out and within a guard of
//! 0.2 s before a pull (frames still in the pty buffer when it is destroyed; the daemon
//! reads them within milliseconds, the guard is generous) and 0.5 s after a re-plug (the
//! daemon's reconnect backoff). Every fault is counted (disconnects, board resets, decode
//! errors), a full disk is logged once per output, and RSS stays bounded.
//!
//! Duration: `VGYRO_FAULT_SOAK_S` (default 150 s, what CI runs; 3600 for the hour). With
//! `VGYRO_FAULT_SOAK_OUT=FILE` the RSS curve and the counters are written there as CSV.

use crate::common;
use std::collections::VecDeque;
use std::io::Read as _;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use vgyro::sim::board::{BoardStream, PtyBoard};
use vgyro_protocol::{Decoder, Frame};

fn kill(pid: u32, sig: &str) {
    let _ = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status();
}

/// A small tmpfs for the capture and the `.rrd` (root only); `None` without root, which
/// CI always has.
fn small_tmpfs(dir: &Path) -> Option<PathBuf> {
    let mnt = dir.join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let ok = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=3m", "vgyro-soak"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "the fault soak mounts a tmpfs under CI (needs root)"
        );
        eprintln!("not root: the full-disk part of the soak is skipped");
        return None;
    }
    Some(mnt)
}

/// Stops a child: `sig`, then SIGKILL if it has not exited within `grace` (a viewer busy
/// writing its file has been seen to sit on SIGINT for minutes).
fn stop(child: &mut Child, sig: &str, grace: Duration) -> bool {
    kill(child.id(), sig);
    let t0 = Instant::now();
    while t0.elapsed() < grace {
        if let Ok(Some(_)) = child.try_wait() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    false
}

fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Board seq of every sample the UDP receiver got, in order.
fn receive(sock: UdpSocket, stop: Arc<AtomicBool>, got: Arc<Mutex<Vec<u16>>>) {
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut buf = vec![0u8; 65536];
    while !stop.load(Ordering::Relaxed) {
        if let Ok(n) = sock.recv(&mut buf) {
            if let Ok((_, samples)) = vgyro::outputs::udp::format::decode_binary(&buf[..n]) {
                got.lock()
                    .unwrap()
                    .extend(samples.iter().map(|s| s.board_seq));
            }
        }
    }
}

/// One sample written to the pty: its seq and whether it must arrive.
#[derive(Clone, Copy)]
struct Sent {
    seq: u16,
    must: bool,
    at: Instant,
}

#[test]
fn fault_soak_loses_nothing_outside_the_pulled_seconds() {
    let total_s: f64 = std::env::var("VGYRO_FAULT_SOAK_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(150.0);
    let pull_every = 30.0;
    let pull_for = 2.0;
    let restart_every = if total_s >= 900.0 {
        300.0
    } else {
        total_s / 3.0
    };
    let noise_every = if total_s >= 240.0 {
        60.0
    } else {
        total_s / 4.0
    };
    let hup_every = 10.0;
    let viewer_every = 15.0;

    let dir = common::tmpdir("soak", "run");
    let small = small_tmpfs(&dir);
    let link = dir.join("board");
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    let udp_port = udp.local_addr().unwrap().port();
    let viewer_port = common::free_port();
    let out_dir = small.clone().unwrap_or_else(|| dir.clone());
    let cfg_text = format!(
        r#"
[board]
n_gyros = 3

[[serial]]
port = "{link}"
reconnect_min_ms = 50
reconnect_max_ms = 200

[run]
source = "serial"
health_period_s = 5

[simulator]
seed = 9
arw_deg_per_sqrt_h = 0.3

[fusion]
arw_deg_per_sqrt_h = 0.3
rrw_deg_per_h_per_sqrt_h = 3.0

[attitude]

[online]

[udp]
destinations = ["127.0.0.1:{udp_port}"]
format = "binary"

[rerun]
connect = "rerun+http://127.0.0.1:{viewer_port}/proxy"
save = "{rrd}"
"#,
        link = link.display(),
        rrd = out_dir.join("soak.rrd").display(),
    );
    let cfg = dir.join("soak.toml");
    std::fs::write(&cfg, &cfg_text).unwrap();
    let model = vgyro::config::Config::from_str_named(&cfg_text, &cfg)
        .unwrap()
        .simulator
        .unwrap();

    // The board comes first: the daemon opens the port when it appears.
    let mut pty = PtyBoard::open(Some(&link)).unwrap();
    let mut daemon: Child = Command::new(env!("CARGO_BIN_EXE_vgyro"))
        .args(["run", "--config"])
        .arg(&cfg)
        .arg("--json")
        .arg("--capture")
        .arg(out_dir.join("capture.bin"))
        .arg("--output-csv")
        .arg(dir.join("soak.csv"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = daemon.id();
    let mut stderr_pipe = daemon.stderr.take().unwrap();
    let stderr_text = Arc::new(Mutex::new(String::new()));
    let st = stderr_text.clone();
    let stderr_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr_pipe.read_to_string(&mut s);
        *st.lock().unwrap() = s;
    });
    let stop_rx = Arc::new(AtomicBool::new(false));
    let got = Arc::new(Mutex::new(Vec::new()));
    let rx_thread = {
        let (s, g) = (stop_rx.clone(), got.clone());
        std::thread::spawn(move || receive(udp, s, g))
    };

    let viewer_bin = std::env::var_os("VGYRO_RERUN_BIN").map(PathBuf::from);
    if viewer_bin.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "VGYRO_RERUN_BIN is required under CI"
        );
        eprintln!("VGYRO_RERUN_BIN not set: the viewer part of the soak is skipped");
    }
    let mut viewer: Option<Child> = None;

    let mut board = BoardStream::new(&model, 1);
    let period = Duration::from_secs_f64(1.0 / board.rate_hz());
    let mut sent: Vec<Sent> = Vec::new();
    let mut recent: VecDeque<usize> = VecDeque::new();
    let mut dec = Decoder::new();
    let t0 = Instant::now();
    let mut next = t0;
    let (mut pulls, mut restarts, mut bursts, mut hups, mut viewer_starts) = (0, 0, 0, 0, 0);
    let mut unplugged_until: Option<Instant> = None;
    let mut silent_until: Option<Instant> = None;
    let mut guard_after: Option<Instant> = None;
    let mut rss: Vec<(f64, u64)> = Vec::new();
    let mut rng = vgyro::sim::rng::Stream::new(0x9E37_79B9_7F4A_7C15, 0);
    let mut bytes = Vec::new();
    let at = |k: u32, every: f64| Duration::from_secs_f64(every * f64::from(k));
    while t0.elapsed().as_secs_f64() < total_s {
        let now = Instant::now();
        let el = now - t0;
        // The schedule.
        if el >= at(pulls + 1, pull_every) && unplugged_until.is_none() {
            // Frames still in the pty buffer die with it: the last 0.2 s need not arrive.
            while let Some(&i) = recent.back() {
                if now - sent[i].at > Duration::from_millis(200) {
                    break;
                }
                sent[i].must = false;
                recent.pop_back();
            }
            pty.unplug();
            pulls += 1;
            unplugged_until = Some(now + Duration::from_secs_f64(pull_for));
        }
        if let Some(u) = unplugged_until {
            if now >= u {
                pty.replug().unwrap();
                unplugged_until = None;
                guard_after = Some(now + Duration::from_millis(500));
            }
        }
        if el >= at(restarts + 1, restart_every) && silent_until.is_none() {
            restarts += 1;
            board = BoardStream::new(&model, 1 + u64::from(restarts));
            silent_until = Some(now + Duration::from_secs(1));
        }
        if el >= at(hups + 1, hup_every) {
            kill(pid, "HUP");
            hups += 1;
        }
        if let Some(bin) = &viewer_bin {
            if el >= at(viewer_starts + 1, viewer_every) {
                viewer_starts += 1;
                match viewer.take() {
                    Some(mut v) => {
                        stop(&mut v, "INT", Duration::from_secs(2));
                    }
                    None => {
                        viewer = Some(
                            Command::new(bin)
                                .args(["--bind", "127.0.0.1", "--port"])
                                .arg(viewer_port.to_string())
                                .arg("--save")
                                .arg(dir.join(format!("viewer{viewer_starts}.rrd")))
                                .env("RERUN_ANALYTICS", "0")
                                .env("XDG_CONFIG_HOME", dir.join("xdg"))
                                .stdout(Stdio::null())
                                .stderr(Stdio::null())
                                .spawn()
                                .unwrap(),
                        );
                    }
                }
            }
        }
        if el.as_secs().is_multiple_of(5)
            && rss.last().is_none_or(|(t, _)| el.as_secs_f64() - t >= 4.5)
        {
            if let Some(r) = rss_kib(pid) {
                rss.push((el.as_secs_f64(), r));
            }
        }
        // One sample period of the board.
        if silent_until.is_some_and(|s| now < s) {
            // restarting: nothing on the wire
        } else {
            silent_until = None;
            bytes.clear();
            board.next_bytes(&mut bytes);
            let plugged = unplugged_until.is_none();
            // Offset by 7 s so that no burst falls on a pull (the hour's 60 s bursts all
            // did, at multiples of the 30 s pulls, and none reached the daemon); a burst
            // counts only when it went out.
            if plugged && el >= at(bursts + 1, noise_every) + Duration::from_secs(7) {
                let mut noise = [0u8; 64];
                for b in noise.iter_mut() {
                    *b = rng.next_u64() as u8;
                }
                if pty.write(&noise, false) {
                    bursts += 1;
                }
            }
            let wrote = plugged && pty.write(&bytes, false);
            let guard = guard_after.is_some_and(|g| now < g);
            dec.feed_all(&bytes, |r| {
                if let Ok(Frame::Sample(s)) = r {
                    sent.push(Sent {
                        seq: s.seq,
                        must: wrote && !guard,
                        at: now,
                    });
                    if wrote {
                        recent.push_back(sent.len() - 1);
                        if recent.len() > 200 {
                            recent.pop_front();
                        }
                    }
                }
            });
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
    }
    // Let the last samples through, then stop the daemon.
    std::thread::sleep(Duration::from_millis(500));
    kill(pid, "TERM");
    // A daemon that does not stop within 15 s is killed (and the test fails on its status).
    let stopped = Arc::new(AtomicBool::new(false));
    let guard = {
        let stopped = stopped.clone();
        std::thread::spawn(move || {
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(15) {
                if stopped.load(Ordering::Relaxed) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            kill(pid, "KILL");
        })
    };
    let mut stdout = String::new();
    daemon
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    let status = daemon.wait().unwrap();
    stopped.store(true, Ordering::Relaxed);
    let _ = guard.join();
    stderr_thread.join().unwrap();
    let stderr = stderr_text.lock().unwrap().clone();
    let _ = std::fs::write(dir.join("daemon.log"), &stderr);
    if let Some(mut v) = viewer.take() {
        stop(&mut v, "INT", Duration::from_secs(2));
    }
    stop_rx.store(true, Ordering::Relaxed);
    rx_thread.join().unwrap();
    drop(pty);
    if let Some(m) = &small {
        let _ = Command::new("umount").arg(m).status();
    }
    let tail: String = stderr.lines().rev().take(40).collect::<Vec<_>>().join("\n");
    assert!(status.success(), "daemon exit {status}: {tail}");
    let s: serde_json::Value =
        serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("summary JSON: {e}\n{tail}"));

    // Every sample that had to arrive did, in order (a subsequence of what arrived).
    let got = got.lock().unwrap().clone();
    let must: Vec<u16> = sent.iter().filter(|x| x.must).map(|x| x.seq).collect();
    let mut j = 0;
    let mut missing = 0usize;
    for &q in &must {
        match got[j..].iter().position(|&g| g == q) {
            // A match far ahead would hide losses: allow only the samples in between
            // that were not required (written in a guard window or around a pull).
            Some(k) if k <= 1200 => j += k + 1,
            _ => missing += 1,
        }
    }
    let written = sent.iter().filter(|x| x.must).count();
    let f = &s["filter"]["per_source"][0];
    let src = &s["sources"][0];
    let report = format!(
        "soak {total_s} s: {} samples generated, {written} required, {} received over UDP, \
         {missing} missing; pulls {pulls}, restarts {restarts}, bursts {bursts}, SIGHUPs \
         {hups}, viewer starts/stops {viewer_starts}; daemon: disconnects {}, board resets \
         {}, resyncs {}, garbage bytes {}, ring drops {}, output drops {}; capture \
         {}; rss KiB {:?}",
        sent.len(),
        got.len(),
        src["disconnects"],
        f["board_resets"],
        src["resyncs"],
        src["garbage_bytes"],
        s["filter"]["ring_drops"],
        s["filter"]["output_drops"],
        s["capture"],
        rss.iter().map(|(_, r)| r).collect::<Vec<_>>(),
    );
    eprintln!("{report}\ndaemon log: {}", dir.join("daemon.log").display());
    if let Some(p) = std::env::var_os("VGYRO_FAULT_SOAK_OUT") {
        let mut csv = String::from("t_s,rss_kib\n");
        for (t, r) in &rss {
            csv.push_str(&format!("{t:.1},{r}\n"));
        }
        csv.push_str(&format!("# {report}\n"));
        std::fs::write(p, csv).unwrap();
    }
    assert_eq!(missing, 0, "{report}");
    assert!(written as f64 >= 0.75 * total_s * 200.0, "{report}");
    // Every fault counted.
    assert!(
        src["disconnects"].as_u64().unwrap() >= pulls as u64,
        "{report}"
    );
    assert_eq!(
        f["board_resets"].as_u64().unwrap(),
        restarts as u64,
        "{report}"
    );
    assert!(
        src["resyncs"].as_u64().unwrap() >= bursts as u64,
        "{report}"
    );
    assert!(
        src["garbage_bytes"].as_u64().unwrap() >= 64 * bursts as u64 / 2,
        "{report}"
    );
    assert_eq!(
        stderr.matches("board reset").count(),
        restarts as usize,
        "{tail}"
    );
    if small.is_some() {
        // The capture filled the 3 MiB tmpfs (11 kB/s): logged once, the daemon went on.
        assert!(
            s["capture"]["error"]
                .as_str()
                .is_some_and(|e| e.contains("No space left")),
            "{report}"
        );
        assert_eq!(stderr.matches("capture stopped").count(), 1, "{tail}");
        // Rerun's file sink logs its own write error once and stops.
        assert_eq!(stderr.matches("No space left").count(), 2, "{tail}");
    }
    // Bounded memory: the last third's peak within 20 % (+ 8 MiB) of the middle third's.
    let n = rss.len();
    if n >= 6 {
        let peak = |a: &[(f64, u64)]| a.iter().map(|(_, r)| *r).max().unwrap_or(0);
        let mid = peak(&rss[n / 3..2 * n / 3]);
        let last = peak(&rss[2 * n / 3..]);
        assert!(
            last as f64 <= mid as f64 * 1.2 + 8192.0,
            "RSS grows: {rss:?}"
        );
    }
}
