//! The live view in a browser (`[rerun] web_viewer_port`, `--web-viewer`): the daemon on
//! the simulated board serves Rerun's web viewer at the URL it prints, a real headless
//! Chromium (`web_viewer/browser.py`, the DevTools protocol on a pipe) opens it and the
//! screenshots show the viewer rendered and moving with the live data; without the key
//! the daemon opens no listening socket.
//!
//! Chromium is `VGYRO_CHROMIUM` or `chromium` on PATH (Debian's package; `.ci/run`
//! installs it); missing, the browser test fails under CI and is skipped otherwise.

use crate::common;
use crate::common::rerun_tools;

use std::io::{BufRead as _, BufReader, Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_vgyro")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The demo config (simulated board, 200 Hz) plus `extra` appended.
fn demo_config(dir: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/demo.toml")).unwrap();
    // A health line every second (the default 10 s would make the tests wait).
    let mut text = text.replacen("[run]\n", "[run]\nhealth_period_s = 1.0\n", 1);
    assert!(
        text.contains("health_period_s = 1.0"),
        "config/demo.toml has no [run]"
    );
    text.push('\n');
    text.push_str(extra);
    let f = dir.join("demo.toml");
    std::fs::write(&f, text).unwrap();
    f
}

/// A running daemon whose stderr lines arrive on a channel; killed when dropped.
struct Daemon {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Daemon {
    fn start(cfg: &Path, extra: &[&str]) -> Daemon {
        let mut child = Command::new(bin())
            .args(["run", "--config"])
            .arg(cfg)
            .args(extra)
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let err = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Daemon {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// The first stderr line containing `pat`, within `limit`.
    fn wait_line(&mut self, pat: &str, limit: Duration) -> String {
        let t = Instant::now();
        while t.elapsed() < limit {
            match self.lines.recv_timeout(Duration::from_millis(200)) {
                Ok(l) => {
                    self.seen.push(l.clone());
                    if l.contains(pat) {
                        return l;
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
        panic!(
            "no line with `{pat}` from the daemon in {limit:?}; it wrote:\n{}",
            self.seen.join("\n")
        );
    }

    /// SIGTERM, then the exit status within 10 s.
    fn stop(mut self) -> std::process::ExitStatus {
        let ok = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "kill -TERM");
        let t = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(t.elapsed() < Duration::from_secs(10), "daemon did not stop");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The URL the daemon printed: `http://...` up to the next space.
fn printed_url(line: &str) -> String {
    let start = line
        .find("http://")
        .unwrap_or_else(|| panic!("no URL in `{line}`"));
    line[start..]
        .split_whitespace()
        .next()
        .unwrap()
        .trim_end_matches(['"', ','])
        .to_string()
}

/// `GET path` on 127.0.0.1:port (HTTP/1.0, read to the end): (status line, headers, body).
fn http_get(port: u16, path: &str) -> (String, String, Vec<u8>) {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    write!(s, "GET {path} HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n").unwrap();
    let mut all = Vec::new();
    s.read_to_end(&mut all).unwrap();
    let split = all
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("an HTTP header");
    let head = String::from_utf8_lossy(&all[..split]).to_string();
    let body = all[split + 4..].to_vec();
    let (status, headers) = head.split_once("\r\n").unwrap_or((&head, ""));
    (status.to_string(), headers.to_lowercase(), body)
}

/// A browser's CORS preflight from `origin` to the gRPC server on `port`: the
/// `access-control-allow-origin` it answers, if any.
fn preflight(port: u16, origin: &str) -> Option<String> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "OPTIONS /rerun.sdk_comms.v1alpha1.MessageProxyService/ReadMessages HTTP/1.1\r\n\
         Host: 127.0.0.1:{port}\r\nOrigin: {origin}\r\n\
         Access-Control-Request-Method: POST\r\n\
         Access-Control-Request-Headers: content-type,x-grpc-web\r\n\
         Connection: close\r\n\r\n"
    )
    .unwrap();
    let mut all = Vec::new();
    let _ = s.read_to_end(&mut all);
    let text = String::from_utf8_lossy(&all).to_lowercase();
    text.lines()
        .find_map(|l| l.strip_prefix("access-control-allow-origin:"))
        .map(|v| v.trim().to_string())
}

/// Ports the process listens on (TCP, IPv4 and IPv6): its socket inodes matched against
/// `/proc/net/tcp{,6}` rows in state LISTEN (0A).
fn listening_ports(pid: u32) -> Vec<u16> {
    let mut inodes = std::collections::HashSet::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/fd"))
        .unwrap()
        .flatten()
    {
        if let Ok(t) = std::fs::read_link(e.path()) {
            let t = t.to_string_lossy().to_string();
            if let Some(i) = t.strip_prefix("socket:[").and_then(|r| r.strip_suffix(']')) {
                inodes.insert(i.to_string());
            }
        }
    }
    let mut ports = Vec::new();
    for f in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let Ok(text) = std::fs::read_to_string(f) else {
            continue;
        };
        for row in text.lines().skip(1) {
            let c: Vec<&str> = row.split_whitespace().collect();
            if c.len() > 9 && c[3] == "0A" && inodes.contains(c[9]) {
                let port = c[1].rsplit(':').next().unwrap();
                ports.push(u16::from_str_radix(port, 16).unwrap());
            }
        }
    }
    ports.sort_unstable();
    ports
}

#[test]
fn without_the_key_no_socket_listens_and_with_it_the_page_is_served() {
    let dir = common::tmpdir("web", "sockets");
    // No [rerun]: the daemon listens on nothing.
    let cfg = demo_config(&dir, "");
    let mut d = Daemon::start(&cfg, &[]);
    d.wait_line("second=1 ", Duration::from_secs(20));
    assert_eq!(listening_ports(d.child.id()), Vec::<u16>::new());
    let health = d.wait_line(" health ", Duration::from_secs(20));
    assert!(!health.contains("http://"), "{health}");
    assert!(d.stop().success());

    // `--web-viewer PORT` alone: the page on PORT and the gRPC server it shows (the
    // implied 9877 would collide between test runs: the config names a free one).
    let (web, grpc) = (common::free_port(), common::free_port());
    let cfg = demo_config(&dir, &format!("[rerun]\nserve_port = {grpc}\n"));
    let mut d = Daemon::start(&cfg, &["--web-viewer", &web.to_string()]);
    let line = d.wait_line("web viewer", Duration::from_secs(20));
    let url = printed_url(&line);
    assert_eq!(
        url,
        format!("http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy")
    );
    // Every health line names it too (`[run] health_period_s`, 1 s here),
    // and the STATUS= text systemd shows has the same URL.
    let health = d.wait_line(" health ", Duration::from_secs(20));
    assert_eq!(printed_url(&health), url, "{health}");
    let mut want = vec![web, grpc];
    want.sort_unstable();
    assert_eq!(listening_ports(d.child.id()), want);
    let (status, _, body) = http_get(web, "/?url=x");
    assert!(status.contains(" 200"), "{status}");
    let html = String::from_utf8_lossy(&body);
    assert!(html.contains("<title>Rerun Viewer</title>"), "{html:.300}");
    let (status, headers, body) = http_get(web, "/re_viewer_bg.wasm");
    assert!(status.contains(" 200"), "{status}");
    assert!(
        headers.contains("content-type: application/wasm"),
        "{headers}"
    );
    assert!(body.starts_with(b"\0asm"), "not a Wasm module");
    assert!(body.len() > 10 << 20, "{} bytes", body.len());
    // The gRPC server answers the page under any name of this machine (a person types
    // the robot's name or address), and no other page.
    let page = format!("http://robot.example:{web}");
    assert_eq!(preflight(grpc, &page).as_deref(), Some(page.as_str()));
    assert_eq!(preflight(grpc, "http://robot.example:1"), None);
    assert!(d.stop().success());
}

#[test]
fn a_busy_web_viewer_port_is_an_error_naming_the_key() {
    let dir = common::tmpdir("web", "busy");
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let cfg = demo_config(
        &dir,
        &format!(
            "[rerun]\nserve_port = {}\nweb_viewer_port = {port}\n",
            common::free_port()
        ),
    );
    let out = Command::new(bin())
        .args(["run", "--duration-s", "2", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("rerun.web_viewer_port") && err.contains(&port.to_string()),
        "{err}"
    );
}

fn chromium() -> Option<String> {
    let c = std::env::var("VGYRO_CHROMIUM").unwrap_or_else(|_| "chromium".into());
    let ok = Command::new(&c)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(c)
    } else {
        rerun_tools::missing(&format!(
            "{c} (headless Chromium, apt-get install chromium)"
        ))
    }
}

/// Hosts outside the machine that Rerun's page asks for (browser.py resolves none of
/// them, like an offline test bench): the Inter font from Google Fonts, the viewer's
/// telemetry (tel.rerun.io) and its examples manifest (app.rerun.io).
const OUTSIDE_HOSTS: [&str; 4] = [
    "https://fonts.googleapis.com/",
    "https://fonts.gstatic.com/",
    "https://tel.rerun.io/",
    "https://app.rerun.io/",
];

/// The console errors that are not those failed requests: every network failure to an
/// [`OUTSIDE_HOSTS`] host, and as many `TypeError: Failed to fetch` (the viewer's side of
/// its own failed requests) as it made to the two rerun.io hosts.
fn unexpected_errors(console: &[serde_json::Value]) -> Vec<&serde_json::Value> {
    let outside = |e: &serde_json::Value| {
        e["kind"] == "log.network"
            && OUTSIDE_HOSTS
                .iter()
                .any(|h| e["url"].as_str().unwrap_or("").starts_with(h))
    };
    let mut viewer_fetches = console
        .iter()
        .filter(|e| outside(e) && e["url"].as_str().is_some_and(|u| u.contains(".rerun.io/")))
        .count();
    console
        .iter()
        .filter(|e| {
            if outside(e) {
                return false;
            }
            let failed_fetch = e["kind"] == "console.error"
                && e["text"]
                    .as_str()
                    .is_some_and(|t| t.starts_with("TypeError: Failed to fetch"));
            if failed_fetch && viewer_fetches > 0 {
                viewer_fetches -= 1;
                return false;
            }
            true
        })
        .collect()
}

#[test]
fn a_headless_browser_shows_the_live_view() {
    let Some(chromium) = chromium() else {
        return;
    };
    let dir = common::tmpdir("web", "browser");
    let (web, grpc) = (common::free_port(), common::free_port());
    let cfg = demo_config(
        &dir,
        &format!("[rerun]\nserve_port = {grpc}\nweb_viewer_port = {web}\n"),
    );
    let mut d = Daemon::start(&cfg, &[]);
    let url = printed_url(&d.wait_line("web viewer", Duration::from_secs(20)));
    let shot = dir.join("web_viewer.png");
    let (w, h) = (1280, 800);
    let out = Command::new("python3")
        .arg(root().join("tests/integration/web_viewer/browser.py"))
        .args(["--url", &url, "--out"])
        .arg(&shot)
        .args(["--width", &w.to_string(), "--height", &h.to_string()])
        .args(["--chromium", &chromium, "--timeout-s", "180"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "browser.py: {stdout}\n{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let ctx = format!("{r:#}");
    // The daemon still streams while the page shows it.
    assert!(d.child.try_wait().unwrap().is_none(), "the daemon exited");
    // The viewer's page, its canvas filling the window, no loading or crash text.
    assert_eq!(r["title"], "Rerun Viewer", "{ctx}");
    assert_eq!(r["canvas"]["visible"], true, "{ctx}");
    assert_eq!(r["canvas"]["css_width"], w, "{ctx}");
    assert_eq!(r["canvas"]["css_height"], h, "{ctx}");
    assert!(r["canvas"]["width"].as_u64() >= Some(w), "{ctx}");
    assert_ne!(r["center_text"]["visible"], true, "{ctx}");
    // Rendered through WebGL2 (SwiftShader here: no GPU).
    assert!(r["webgl"].as_str().is_some_and(|s| !s.is_empty()), "{ctx}");
    // A viewer's worth of pixels: panels, text, plot lines; not a blank or one colour.
    for s in r["screenshots"].as_array().unwrap() {
        assert_eq!(
            (s["width"].as_u64(), s["height"].as_u64()),
            (Some(w), Some(h))
        );
        assert!(s["distinct_colours"].as_u64() > Some(100), "{ctx}");
        assert!(s["non_background_fraction"].as_f64() > Some(0.05), "{ctx}");
    }
    // Live: the plots moved between the two screenshots (3 s apart).
    assert!(r["changed_fraction"].as_f64() > Some(0.002), "{ctx}");
    let errors = unexpected_errors(r["console"].as_array().unwrap());
    assert!(errors.is_empty(), "console errors: {errors:#?}");
    assert!(d.stop().success());
    if let Ok(keep) = std::env::var("VGYRO_WEB_SCREENSHOT") {
        std::fs::copy(&shot, &keep).unwrap_or_else(|e| panic!("{keep}: {e}"));
    }
}
