//! Bytes to frames to ring: the part every source shares. A source (serial port, replay
//! file) hands each chunk it read to [`Ingest::push_bytes`]; the streaming decoder pulls
//! out frames, which are stamped with the host receive time and pushed into the ring.
//! Decode errors are counted (in the decoder's [`Stats`], mirrored into
//! [`SourceCounters`] for telemetry) and logged with their byte offset, rate-limited so a
//! stream of garbage cannot flood the log.

use crate::daemon::frame::RxFrame;
use crate::daemon::ring::RingProducer;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use vgyro_protocol::{Decoder, Stats};

/// Decoder counters of a finished source, for summaries.
pub type DecoderStats = Stats;

/// Counters of one source, readable from any thread.
#[derive(Debug, Default)]
pub struct SourceCounters {
    pub bytes: AtomicU64,
    /// Chunks handed to the decoder (reads of the port or of the file): frames per read
    /// shows the batching on wake-up (`[[serial]] min_read_interval_ms`).
    pub reads: AtomicU64,
    pub frames: AtomicU64,
    pub decode_errors: AtomicU64,
    pub crc_errors: AtomicU64,
    pub resyncs: AtomicU64,
    pub garbage_bytes: AtomicU64,
    pub seq_gaps: AtomicU64,
    pub duplicates: AtomicU64,
    pub out_of_order: AtomicU64,
    pub ring_drops: AtomicU64,
    /// Times the port was lost (read error or end of file on a live port).
    pub disconnects: AtomicU64,
    /// Times the port was (re)opened.
    pub connects: AtomicU64,
}

/// A plain copy of [`SourceCounters`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CountersSnapshot {
    pub bytes: u64,
    pub reads: u64,
    pub frames: u64,
    pub decode_errors: u64,
    pub crc_errors: u64,
    pub resyncs: u64,
    pub garbage_bytes: u64,
    pub seq_gaps: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    pub ring_drops: u64,
    pub disconnects: u64,
    pub connects: u64,
}

impl SourceCounters {
    pub fn snapshot(&self) -> CountersSnapshot {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        CountersSnapshot {
            bytes: l(&self.bytes),
            reads: l(&self.reads),
            frames: l(&self.frames),
            decode_errors: l(&self.decode_errors),
            crc_errors: l(&self.crc_errors),
            resyncs: l(&self.resyncs),
            garbage_bytes: l(&self.garbage_bytes),
            seq_gaps: l(&self.seq_gaps),
            duplicates: l(&self.duplicates),
            out_of_order: l(&self.out_of_order),
            ring_drops: l(&self.ring_drops),
            disconnects: l(&self.disconnects),
            connects: l(&self.connects),
        }
    }
}

/// Error-log rate limit: the first few errors of a source are logged, then one in
/// `LOG_EVERY`.
const LOG_FIRST: u64 = 10;
const LOG_EVERY: u64 = 1000;

/// Decoder plus ring producer of one source.
pub struct Ingest {
    decoder: Decoder,
    ring: RingProducer,
    counters: Arc<SourceCounters>,
    source: u8,
    name: String,
}

impl Ingest {
    pub fn new(name: &str, source: u8, ring: RingProducer, counters: Arc<SourceCounters>) -> Self {
        Ingest {
            decoder: Decoder::new(),
            ring,
            counters,
            source,
            name: name.to_string(),
        }
    }

    pub fn counters(&self) -> &Arc<SourceCounters> {
        &self.counters
    }

    /// Decodes `bytes` and pushes every frame; `host_ns` is the receive time of this read.
    /// Returns the board timestamp of the last sample frame decoded, if any (replay paces
    /// itself by it).
    pub fn push_bytes(&mut self, bytes: &[u8], host_ns: u64) -> Option<u32> {
        let mut last_t_us = None;
        let mut rest = bytes;
        self.counters.reads.fetch_add(1, Ordering::Relaxed);
        loop {
            let (out, r) = self.decoder.feed(rest);
            rest = r;
            let done = rest.is_empty() && out.is_none();
            if let Some(out) = out {
                if let Some(t) = self.handle(out, host_ns) {
                    last_t_us = Some(t);
                }
            }
            if done {
                break;
            }
        }
        self.publish();
        last_t_us
    }

    /// The end of the input (a dump's end of file; not a pause of a live port): flushes
    /// the decoder (protocol/SPEC.md section 8.2), so the frames a false candidate near
    /// the end was holding back are pushed and a cut-off last frame is counted.
    pub fn finish(&mut self, host_ns: u64) {
        while let Some(out) = self.decoder.finish() {
            self.handle(out, host_ns);
        }
        self.publish();
    }

    /// Pushes one decoded frame (or counts one error); returns a sample's board time.
    fn handle(
        &mut self,
        out: Result<vgyro_protocol::Frame, vgyro_protocol::DecodeError>,
        host_ns: u64,
    ) -> Option<u32> {
        match out {
            Ok(frame) => {
                let t = match &frame {
                    vgyro_protocol::Frame::Sample(s) => Some(s.t_us),
                    vgyro_protocol::Frame::Descriptor(_) => None,
                };
                let rx = RxFrame {
                    frame,
                    host_ns,
                    offset: self.decoder.last_frame_offset(),
                    source: self.source,
                };
                if !self.ring.push(rx) {
                    let n = self.counters.ring_drops.fetch_add(1, Ordering::Relaxed) + 1;
                    if n <= LOG_FIRST || n.is_multiple_of(LOG_EVERY) {
                        tracing::warn!(source = %self.name, dropped_total = n, "ring full: frame dropped");
                    }
                }
                t
            }
            Err(e) => {
                let n = self.counters.decode_errors.fetch_add(1, Ordering::Relaxed) + 1;
                if n <= LOG_FIRST || n.is_multiple_of(LOG_EVERY) {
                    tracing::warn!(
                        source = %self.name,
                        kind = ?e.kind,
                        byte_offset = e.offset,
                        errors_total = n,
                        "rejected bytes"
                    );
                }
                None
            }
        }
    }

    /// The decoder's own counters.
    pub fn decoder_stats(&self) -> Stats {
        *self.decoder.stats()
    }

    /// Marks a new connection. The decoder is kept, so the sequence counter spans the
    /// outage and the frames lost while the port was away are counted as a gap; a half
    /// frame left from the old connection fails its CRC and is counted once.
    pub fn reconnect(&mut self) {
        self.counters.connects.fetch_add(1, Ordering::Relaxed);
    }

    fn publish(&self) {
        let s = self.decoder.stats();
        let k = &self.counters;
        k.bytes.store(s.bytes, Ordering::Relaxed);
        k.frames.store(s.frames, Ordering::Relaxed);
        k.crc_errors.store(s.crc_errors, Ordering::Relaxed);
        k.resyncs.store(s.resyncs, Ordering::Relaxed);
        k.garbage_bytes.store(s.garbage_bytes, Ordering::Relaxed);
        k.seq_gaps.store(s.seq_gaps, Ordering::Relaxed);
        k.duplicates.store(s.duplicates, Ordering::Relaxed);
        k.out_of_order.store(s.out_of_order, Ordering::Relaxed);
    }
}
