//! Replay source: a dump file (the raw bytes exactly as they came off the wire, from
//! `vgyro record`, `cat`, `socat` or a logic-analyser export) fed through the same
//! decoder path as a live port.
//!
//! Pacing follows the board timestamps of the decoded samples: as fast as possible, or in
//! real time scaled by a speed factor. The ring's [`crate::daemon::ring::FullPolicy::Wait`] makes
//! a replay lose nothing, so its output is reproducible whatever the chunking.

use crate::daemon::frame::host_now_ns;
use crate::daemon::shutdown::Shutdown;
use crate::daemon::source::ingest::Ingest;
use crate::sim::rng::SplitMix64;
use std::io::Read;
use std::path::Path;
use std::time::{Duration, Instant};
use vgyro_protocol::TimestampUnwrapper;

/// How fast to replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pacing {
    /// As fast as the pipeline goes.
    Fast,
    /// Board time scaled by this factor (1.0 = real time).
    Speed(f64),
}

/// How the file is cut into reads (tests use all three; the CLI uses `Fixed`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chunking {
    /// Reads of at most this many bytes.
    Fixed(usize),
    /// Reads of 1..=max bytes, sizes drawn from a seeded generator.
    Random { seed: u64, max: usize },
}

/// Replays `path` into `ingest` until the end of the file or until `stop` is requested.
/// Errors name the file.
pub fn replay_file(
    path: &Path,
    ingest: &mut Ingest,
    pacing: Pacing,
    chunking: Chunking,
    stop: &Shutdown,
) -> Result<u64, std::io::Error> {
    let with_path =
        |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    let mut file = std::fs::File::open(path).map_err(with_path)?;
    let max_chunk = match (pacing, chunking) {
        // Small reads keep real-time pacing smooth.
        (Pacing::Speed(_), Chunking::Fixed(n)) => n.min(256),
        (_, Chunking::Fixed(n)) => n.max(1),
        (_, Chunking::Random { max, .. }) => max.max(1),
    };
    // Reproducible chunk sizes from the project's one seeded generator.
    let mut rng = SplitMix64::new(match chunking {
        Chunking::Random { seed, .. } => seed,
        Chunking::Fixed(_) => 0,
    });
    let mut buf = vec![0u8; max_chunk];
    let mut total = 0u64;
    let start = Instant::now();
    let mut clock = TimestampUnwrapper::new();
    let mut board_elapsed_us: u64 = 0;
    loop {
        if stop.is_requested() {
            break;
        }
        let want = match chunking {
            Chunking::Fixed(_) => max_chunk,
            Chunking::Random { max, .. } => 1 + (rng.next_u64() % max.max(1) as u64) as usize,
        };
        let n = file.read(&mut buf[..want]).map_err(with_path)?;
        if n == 0 {
            break;
        }
        total += n as u64;
        let t = ingest.push_bytes(&buf[..n], host_now_ns());
        if let (Pacing::Speed(speed), Some(t_us)) = (pacing, t) {
            match (clock.last(), clock.step_to(t_us)) {
                // Time going back is a board reset (SPEC.md 7.1): pace on from the new
                // clock instead of waiting for it to pass the old one.
                (Some((_, at)), Some(d)) if d >= 1 << 31 => clock.restart_at(t_us, at),
                (Some((_, at)), Some(_)) => board_elapsed_us += clock.unwrap(t_us) - at,
                _ => {
                    clock.unwrap(t_us);
                }
            }
            let due = Duration::from_secs_f64(board_elapsed_us as f64 * 1e-6 / speed);
            let now = start.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
    }
    if !stop.is_requested() {
        ingest.finish(host_now_ns());
    }
    Ok(total)
}
