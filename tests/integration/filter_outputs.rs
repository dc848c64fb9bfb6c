//! The filter thread's own outputs, live: the UDP datagrams leave from it, so a stalled
//! output thread (logs, CSV) costs no datagram and never makes the filter wait (the
//! channel to it drops and counts); a partial UDP batch leaves after `max_delay` and a
//! reload (SIGHUP) takes effect while no frame comes.

use std::net::UdpSocket;
use std::path::Path;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use vgyro::config::Config;
use vgyro::daemon::filter_thread::{self, FilterSettings, FilterSummary};
use vgyro::daemon::ring::{ring, FullPolicy};
use vgyro::daemon::rows::{EstimateRow, Output};
use vgyro::daemon::source::ingest::{Ingest, SourceCounters};
use vgyro::outputs::telemetry::FilterHealth;
use vgyro::outputs::udp::format::decode_binary;
use vgyro::outputs::udp::{udp_output, Destination, UdpConfig};
use vgyro::sim::board::BoardStream;

const CONFIG: &str = r#"
[board]
n_gyros = 3

[simulator]
seed = 5

[fusion]
arw_deg_per_sqrt_h = 0.3
rrw_deg_per_h_per_sqrt_h = 10.0
bandwidth_hz = 10.0
"#;

struct Rig {
    ingest: Ingest,
    board: BoardStream,
    filter: JoinHandle<FilterSummary>,
    health: Arc<FilterHealth>,
}

impl Rig {
    /// A filter thread (live policy) with `udp`, its outputs into `tx`.
    fn new(
        udp: UdpConfig,
        tx: crossbeam_channel::Sender<Output>,
    ) -> (Rig, vgyro::outputs::udp::UdpControl) {
        let cfg = Config::from_str_named(CONFIG, Path::new("filter_outputs.toml")).unwrap();
        let (mut producer, consumer) = ring(8192, FullPolicy::Drop);
        let health = Arc::new(FilterHealth::default());
        let (u, control) = udp_output(udp);
        let filter = filter_thread::spawn(
            vec![consumer],
            FilterSettings {
                board: cfg.board.clone(),
                output_policy: FullPolicy::Drop,
                cpu: None,
                rt_priority: None,
                fusion: cfg.fusion.clone(),
                online: None,
                retune_from_online: false,
                attitude: None,
                busy_poll: false,
                reset_attitude: None,
                visual: None,
                visual_period_s: 1.0,
                health: Some(health.clone()),
                udp: Some(u),
                raw_gyros: false,
                ros2: None,
                output_thread: None,
            },
            tx,
        )
        .unwrap();
        producer.set_consumer_thread(filter.thread().clone());
        let ingest = Ingest::new("test", 0, producer, Arc::new(SourceCounters::default()));
        let board = BoardStream::new(cfg.simulator.as_ref().unwrap(), 5);
        (
            Rig {
                ingest,
                board,
                filter,
                health,
            },
            control,
        )
    }

    fn push(&mut self, n: usize) {
        for _ in 0..n {
            let mut bytes = Vec::new();
            self.board.next_bytes(&mut bytes);
            self.ingest
                .push_bytes(&bytes, vgyro::daemon::frame::host_now_ns());
        }
    }

    fn finish(self) -> FilterSummary {
        drop(self.ingest);
        self.filter.join().unwrap()
    }
}

fn receiver() -> (UdpSocket, std::net::SocketAddr) {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let a = s.local_addr().unwrap();
    (s, a)
}

/// Board sequence numbers of the samples in one datagram.
fn recv_seqs(s: &UdpSocket) -> Option<Vec<u16>> {
    let mut buf = [0u8; 65536];
    let n = s.recv(&mut buf).ok()?;
    let (_, samples) = decode_binary(&buf[..n]).unwrap();
    Some(samples.iter().map(|x| x.board_seq).collect())
}

fn rows(rx: &crossbeam_channel::Receiver<Output>) -> Vec<EstimateRow> {
    rx.try_iter()
        .filter_map(|m| match m {
            Output::Sample(r) => Some(r),
            Output::Second { .. } | Output::Gyros(_) => None,
        })
        .collect()
}

#[test]
fn a_stalled_output_thread_costs_no_datagram() {
    let (sock, addr) = receiver();
    // Room for 8 messages and nobody reads them: a stalled output thread.
    let (tx, rx) = crossbeam_channel::bounded(8);
    let (mut rig, _c) = Rig::new(
        UdpConfig::with_destinations(vec![Destination::new(addr)]),
        tx,
    );
    // Every sample's datagram arrives, in order, while the channel is full. Twenty frames
    // at a time: a burst of 300 datagrams could overflow the receiving socket's buffer
    // (a loss at the receiver, which no sender sees) on a busy machine.
    let mut seqs = Vec::new();
    for k in 1..=15 {
        rig.push(20);
        while seqs.len() < 20 * k {
            seqs.extend(recv_seqs(&sock).expect("a datagram per sample"));
        }
    }
    for w in seqs.windows(2) {
        assert_eq!(w[1], w[0].wrapping_add(1), "datagrams in board order");
    }
    // The output channel kept its first messages and dropped the rest (counted, published
    // at the board second), without holding up the filter.
    let t = Instant::now();
    while rig.health.output_drops.load(Ordering::Relaxed) == 0 {
        assert!(t.elapsed() < Duration::from_secs(5), "no drops published");
        std::thread::sleep(Duration::from_millis(5));
    }
    let first = rows(&rx);
    assert!(!first.is_empty() && first.len() <= 8, "{}", first.len());
    assert_eq!(first[0].seq, seqs[0]);
    // The output thread catches up: the rows after are the newest ones, and the lag they
    // carry (receive -> datagram sent) is real.
    rig.push(5);
    let mut after = Vec::new();
    let summary = {
        let h = std::thread::spawn(move || rig.finish());
        while let Ok(m) = rx.recv_timeout(Duration::from_secs(10)) {
            if let Output::Sample(r) = m {
                after.push(r);
            }
        }
        h.join().unwrap()
    };
    assert_eq!(after.len(), 5);
    assert_eq!(after[4].seq, seqs[0].wrapping_add(304));
    assert!(after.iter().all(|r| r.emitted_ns >= r.host_ns));
    assert!(summary.output_drops > 250, "{}", summary.output_drops);
    let udp = summary
        .udp
        .expect("the UDP totals come back with the filter's");
    assert_eq!((udp.totals.samples, udp.totals.datagrams), (305, 305));
    assert_eq!(
        recv_seqs(&sock).map(|s| s.len()),
        Some(1),
        "the last five too"
    );
}

#[test]
fn partial_batches_and_reloads_do_not_wait_for_data() {
    let (sa, aa) = receiver();
    let (sb, ab) = receiver();
    let mut cfg = UdpConfig::with_destinations(vec![Destination::new(aa)]);
    cfg.samples_per_datagram = 4;
    cfg.max_delay = Duration::from_millis(60);
    let (tx, rx) = crossbeam_channel::bounded(1024);
    let (mut rig, control) = Rig::new(cfg, tx);
    // Five samples, then nothing: four leave at once, the fifth after max_delay.
    let t = Instant::now();
    rig.push(5);
    assert_eq!(recv_seqs(&sa).map(|s| s.len()), Some(4));
    assert_eq!(recv_seqs(&sa).map(|s| s.len()), Some(1));
    assert!(
        t.elapsed() >= Duration::from_millis(60),
        "{:?}",
        t.elapsed()
    );
    // A reload with no frame coming is applied by the idle filter thread.
    let mut to_b = UdpConfig::with_destinations(vec![Destination::new(ab)]);
    to_b.samples_per_datagram = 1;
    control.reconfigure(to_b);
    let t = Instant::now();
    while control.counters().reconfigures == 0 {
        assert!(t.elapsed() < Duration::from_secs(5), "reload not applied");
        std::thread::sleep(Duration::from_millis(5));
    }
    rig.push(1);
    assert_eq!(recv_seqs(&sb).map(|s| s.len()), Some(1));
    sa.set_read_timeout(Some(Duration::from_millis(150)))
        .unwrap();
    assert!(recv_seqs(&sa).is_none(), "the old destination gets nothing");
    let summary = rig.finish();
    assert_eq!(rows(&rx).len(), 6);
    let udp = summary.udp.unwrap();
    assert_eq!((udp.totals.samples, udp.totals.datagrams), (6, 3));
}
