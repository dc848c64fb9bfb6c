//! With no viewer reachable, the viewer feed's memory stays bounded: a connect sink to a
//! port where nobody listens, fed an hour of 50 Hz samples, holds at most its backlog
//! (oldest dropped and counted), and the process's resident memory grows by far less
//! than the data that went through.

use vgyro::daemon::estimators::Estimates;
use vgyro::daemon::ring::FullPolicy;
use vgyro::daemon::rows::EstimateRow;
use vgyro::outputs::telemetry::{self, visual_queue, RerunSettings, VisualMsg, VisualSample};

fn rss_bytes() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = s.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    let kib: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kib * 1024
}

fn sample(i: usize) -> VisualSample {
    let t = i as f64 / 50.0;
    let v = [1e-3 * (t * 0.1).sin(), 2e-3, -1e-3];
    let mut est = Estimates::NAN;
    est.fused = v;
    est.olc = v;
    est.fused_std = [1e-4; 3];
    VisualSample {
        row: EstimateRow {
            source: 0,
            t_s: t,
            t_board_us: (t * 1e6) as u64,
            host_ns: (t * 1e9) as u64,
            seq: i as u16,
            average: v,
            est,
            accel: [0.0, 0.0, 9.81],
            n_valid: 8,
            gap: false,
            emitted_ns: (t * 1e9) as u64,
        },
        n_gyros: 8,
        valid_mask: 0xff,
        gyro_body: [v; 16],
        mag_ut: [20.0, 0.0, -40.0],
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "an hour of samples: release only")]
fn no_viewer_means_bounded_memory_and_counted_drops() {
    // A port nobody listens on.
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    drop(l);
    let backlog = 2u64 << 20;
    let settings = RerunSettings {
        connect: Some(format!("rerun+http://127.0.0.1:{port}/proxy")),
        backlog_bytes: backlog,
        ..RerunSettings::default()
    };
    let (p, c) = visual_queue(settings.queue_capacity, FullPolicy::Wait);
    let h = telemetry::spawn(&settings, c).unwrap();
    let rss0 = rss_bytes();
    let n = 180_000; // one hour at 50 Hz
    for i in 0..n {
        p.push(VisualMsg::Sample(sample(i)));
    }
    drop(p);
    let s = h.join().unwrap();
    let grown = rss_bytes().saturating_sub(rss0);
    assert_eq!(s.samples, n as u64);
    assert_eq!(s.queue_drops, 0);
    assert!(s.viewer_drops > 100, "{s:?}");
    assert!(s.viewer_backlog_bytes <= backlog, "{s:?}");
    // 180,000 samples x 8 gyros x ~20 series are ~250 MB of values; the bound is the
    // backlog plus Rerun's batcher (8 MiB) plus allocator slack.
    assert!(
        grown < 64 << 20,
        "resident memory grew by {} MiB",
        grown >> 20
    );
    eprintln!(
        "{} samples, {} messages dropped, {} KiB held, RSS +{} MiB",
        s.samples,
        s.viewer_drops,
        s.viewer_backlog_bytes >> 10,
        grown >> 20
    );
}
