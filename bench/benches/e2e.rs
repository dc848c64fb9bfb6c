//! End-to-end latency of the daemon: from the last byte of a frame written into a
//! pseudo-terminal to the UDP datagram with that sample received by a client on
//! loopback, at 200 Hz, with the Rerun feed active (save to an .rrd and serve gRPC, no
//! viewer connected), the first level, the attitude filter and online identification on.
//!
//! `cargo bench -p vgyro-bench --bench e2e [-- SECONDS]` (default 60 s). The daemon is
//! `vgyro::daemon::pipeline::run` in this process, reading the pty through the real serial path;
//! the board is the simulator's byte stream, written one sample period at a time by a
//! paced thread that stamps each frame's sequence number with the time its last byte
//! was written. The client decodes each binary datagram (one sample each) and looks the
//! stamp up by board sequence number. The first 2 s are left out (start-up: TRIAD,
//! descriptor wait).
//!
//! Prints p50, p99, p99.9 and max in microseconds, and how many samples arrived.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use vgyro::config::Config;
use vgyro::daemon::pipeline::{run, OutputOptions, RunOptions};
use vgyro::sim::board::{BoardStream, PtyBoard};
use vgyro_protocol::{Decoder, Frame};

const RATE_HZ: f64 = 200.0;
const WARMUP_S: f64 = 2.0;

fn main() {
    let seconds: f64 = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .find_map(|a| a.parse().ok())
        .unwrap_or(60.0);
    let dir = std::env::temp_dir().join(format!("vgyro-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut pty = PtyBoard::open(None).expect("pty");
    let client = UdpSocket::bind("127.0.0.1:0").expect("udp");
    let client_port = client.local_addr().expect("addr").port();
    let serve_port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("port")
        .port();
    let demo = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/demo.toml"))
        .expect("config/demo.toml");
    let text = demo.replace("source = \"simulator\"", "source = \"serial\"").replace(
        "[run]",
        &format!("[[serial]]\nport = \"{}\"\n\n[run]", pty.path()),
    ) + &format!(
        "\n[online]\nmin_stationary_s = 10\nretune_period_s = 10\n\
         \n[udp]\ndestinations = [\"127.0.0.1:{client_port}\"]\nformat = \"binary\"\nsamples_per_datagram = 1\n\
         \n[rerun]\nsave = \"{}\"\nserve_port = {serve_port}\n",
        dir.join("e2e.rrd").display()
    );
    let cfg_path = dir.join("e2e.toml");
    std::fs::write(&cfg_path, text).expect("write config");
    let cfg = Config::load(&cfg_path).unwrap_or_else(|e| panic!("{e}"));
    let model = cfg.simulator.clone().expect("[simulator]");

    // Write time of each board sequence number, ns since t0 (0: not written).
    let stamps: Arc<Vec<AtomicU64>> = Arc::new((0..65536).map(|_| AtomicU64::new(0)).collect());
    let t0 = Instant::now();
    let done = Arc::new(AtomicBool::new(false));
    let daemon = {
        let cfg = cfg.clone();
        std::thread::spawn(move || {
            run(
                &cfg,
                &RunOptions {
                    duration: Some(Duration::from_secs_f64(seconds + 1.5)),
                    outputs: OutputOptions::default(),
                    ..RunOptions::default()
                },
            )
        })
    };
    let receiver = {
        let stamps = stamps.clone();
        let done = done.clone();
        std::thread::spawn(move || {
            client
                .set_read_timeout(Some(Duration::from_millis(200)))
                .expect("timeout");
            let mut buf = [0u8; 2048];
            let mut lat_us = Vec::new();
            while !done.load(Ordering::Relaxed) {
                let Ok(n) = client.recv(&mut buf) else {
                    continue;
                };
                let now = t0.elapsed().as_nanos() as u64;
                let Ok((_, samples)) = vgyro::outputs::udp::format::decode_binary(&buf[..n]) else {
                    continue;
                };
                for s in samples {
                    let w = stamps[usize::from(s.board_seq)].load(Ordering::Acquire);
                    if w > (WARMUP_S * 1e9) as u64 && now >= w {
                        lat_us.push((now - w) as f64 / 1e3);
                    }
                }
            }
            lat_us
        })
    };
    // Give the reader a moment to open the port.
    std::thread::sleep(Duration::from_millis(300));
    let mut stream = BoardStream::new(&model, model.seed);
    let mut dec = Decoder::new();
    let mut out = Vec::new();
    let n = (seconds * RATE_HZ) as u64;
    let period = Duration::from_secs_f64(1.0 / RATE_HZ);
    let start = Instant::now();
    let mut written = 0u64;
    for k in 0..n {
        out.clear();
        stream.next_bytes(&mut out);
        let mut seqs = Vec::new();
        let mut rest = &out[..];
        loop {
            let (f, r) = dec.feed(rest);
            rest = r;
            match f {
                Some(Ok(Frame::Sample(s))) => seqs.push(s.seq),
                Some(_) => {}
                None => break,
            }
        }
        pty.write(&out, true);
        let now = t0.elapsed().as_nanos() as u64;
        for s in seqs {
            stamps[usize::from(s)].store(now, Ordering::Release);
            written += 1;
        }
        let next = start + period * (k as u32 + 1);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    let summary = daemon.join().expect("daemon thread").expect("daemon run");
    done.store(true, Ordering::Relaxed);
    let mut lat = receiver.join().expect("receiver");
    lat.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| lat[((lat.len() as f64 * p).ceil() as usize).clamp(1, lat.len()) - 1];
    println!(
        "# end-to-end latency, pty last byte -> UDP datagram received, {seconds:.0} s at {RATE_HZ} Hz \
         (Rerun save + serve active, first level + attitude + online on)"
    );
    if lat.is_empty() {
        println!("no samples received");
        std::process::exit(1);
    }
    println!(
        "e2e latency: p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us ({} samples measured of {} written; \
         rerun samples {}, filter step p99 {:.1} us)",
        q(0.5),
        q(0.99),
        q(0.999),
        lat[lat.len() - 1],
        lat.len(),
        written,
        summary.rerun.as_ref().map_or(0, |r| r.samples),
        summary.filter.step_ns_p99 as f64 / 1e3,
    );
    let _ = std::fs::remove_dir_all(&dir);
}
