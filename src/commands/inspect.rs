//! `vgyro inspect`: decode a dump and summarise it (counters, the board, the time span,
//! the first rejected byte runs with their offsets), for people and (`--json`) machines.

use std::io::Read;
use std::path::Path;
use vgyro_protocol::{
    is_board_reset, DecodeError, Decoder, ErrorKind, Frame, Stats, TimestampUnwrapper,
};

/// A rejected run of bytes.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Rejection {
    pub kind: String,
    pub byte_offset: u64,
}

/// Summary of a dump.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct InspectReport {
    pub file: String,
    pub bytes: u64,
    pub frames: u64,
    pub samples: u64,
    pub descriptors: u64,
    pub crc_errors: u64,
    pub length_errors: u64,
    pub version_errors: u64,
    pub type_errors: u64,
    pub field_errors: u64,
    /// 1 when the dump ends inside a frame (protocol/SPEC.md section 8.2).
    pub truncated: u64,
    pub resyncs: u64,
    pub garbage_bytes: u64,
    pub seq_gaps: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    pub n_gyros: Option<u8>,
    pub sample_rate_hz: Option<f64>,
    pub board_id: Option<u32>,
    pub firmware: Option<String>,
    /// Board time covered by the samples, s (wraps of the 32-bit clock unwrapped; the
    /// segments between board resets added up).
    pub duration_s: f64,
    /// Board resets (protocol/SPEC.md section 7.1): the clock and sequence started over.
    pub board_resets: u64,
    /// Samples per second of board time.
    pub measured_rate_hz: Option<f64>,
    pub clock_wraps: u64,
    pub saturated_gyro_samples: u64,
    /// The first rejections (at most 20).
    pub rejections: Vec<Rejection>,
}

fn kind_name(k: ErrorKind) -> &'static str {
    match k {
        ErrorKind::Crc => "crc",
        ErrorKind::BadLength => "bad-length",
        ErrorKind::UnknownVersion => "unknown-version",
        ErrorKind::UnknownType => "unknown-type",
        ErrorKind::BadField => "bad-field",
        ErrorKind::Truncated => "truncated",
        _ => "other",
    }
}

/// Board time of the samples so far, by the rules of the daemon's front end.
#[derive(Default)]
struct Timeline {
    /// The board clock, unwrapped by the protocol's rule; a reset restarts it in place.
    clock: TimestampUnwrapper,
    /// The last sample's sequence counter.
    last_seq: u16,
    /// The rate of the last descriptor, mHz (0 before one).
    rate_mhz: u32,
    span_us: u64,
}

impl Timeline {
    fn take(&mut self, r: &mut InspectReport, out: Result<Frame, DecodeError>) {
        match out {
            Ok(Frame::Sample(s)) => {
                match (self.clock.last(), self.clock.step_to(s.t_us)) {
                    (Some((_, at)), Some(d))
                        if is_board_reset(d, s.seq.wrapping_sub(self.last_seq), self.rate_mhz) =>
                    {
                        r.board_resets += 1;
                        // The new clock continues the span where the old one stopped.
                        self.clock.restart_at(s.t_us, at);
                    }
                    (Some((t, at)), Some(_)) => {
                        self.span_us += self.clock.unwrap(s.t_us) - at;
                        if s.t_us < t {
                            r.clock_wraps += 1;
                        }
                    }
                    _ => {
                        self.clock.unwrap(s.t_us);
                    }
                }
                self.last_seq = s.seq;
                let n = usize::from(s.n_gyros);
                r.saturated_gyro_samples +=
                    u64::from((s.status.0 & ((1u32 << n) - 1)).count_ones());
            }
            Ok(Frame::Descriptor(d)) => {
                self.rate_mhz = d.sample_rate_mhz;
                r.n_gyros = Some(d.n_gyros);
                r.sample_rate_hz = Some(f64::from(d.sample_rate_mhz) / 1000.0);
                r.board_id = Some(d.board_id);
                r.firmware = Some(format!(
                    "{}.{}.{}",
                    d.fw_version.0, d.fw_version.1, d.fw_version.2
                ));
            }
            Err(e) if r.rejections.len() < 20 => {
                r.rejections.push(Rejection {
                    kind: kind_name(e.kind).into(),
                    byte_offset: e.offset,
                });
            }
            Err(_) => {}
        }
    }
}

/// Decodes the dump at `path`.
pub fn inspect(path: &Path) -> std::io::Result<InspectReport> {
    let ctx = |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    let mut f = std::fs::File::open(path).map_err(ctx)?;
    let mut r = InspectReport {
        file: path.display().to_string(),
        ..Default::default()
    };
    let mut dec = Decoder::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut acc = Timeline::default();
    loop {
        let n = f.read(&mut buf).map_err(ctx)?;
        if n == 0 {
            break;
        }
        let mut rest = &buf[..n];
        loop {
            let (out, rr) = dec.feed(rest);
            rest = rr;
            let done = rest.is_empty() && out.is_none();
            if let Some(out) = out {
                acc.take(&mut r, out);
            }
            if done {
                break;
            }
        }
    }
    // The end of the dump: what a false candidate near the end held back (SPEC.md 8.2).
    while let Some(out) = dec.finish() {
        acc.take(&mut r, out);
    }
    let span_us = acc.span_us;
    let s: Stats = *dec.stats();
    r.bytes = s.bytes;
    r.frames = s.frames;
    r.samples = s.samples;
    r.descriptors = s.descriptors;
    r.crc_errors = s.crc_errors;
    r.length_errors = s.length_errors;
    r.version_errors = s.version_errors;
    r.type_errors = s.type_errors;
    r.field_errors = s.field_errors;
    r.truncated = s.truncated;
    r.resyncs = s.resyncs;
    r.garbage_bytes = s.garbage_bytes;
    r.seq_gaps = s.seq_gaps;
    r.duplicates = s.duplicates;
    r.out_of_order = s.out_of_order;
    r.duration_s = span_us as f64 * 1e-6;
    if r.samples > 1 && span_us > 0 {
        r.measured_rate_hz = Some((r.samples - 1) as f64 / r.duration_s);
    }
    Ok(r)
}

impl std::fmt::Display for InspectReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "file            {}", self.file)?;
        writeln!(f, "bytes           {}", self.bytes)?;
        match (
            self.n_gyros,
            self.sample_rate_hz,
            self.board_id,
            &self.firmware,
        ) {
            (Some(n), Some(rate), Some(id), Some(fw)) => writeln!(
                f,
                "board           id {id:#010x}, firmware {fw}, {n} gyros, {rate} Hz"
            )?,
            _ => writeln!(f, "board           no descriptor frame in the dump")?,
        }
        writeln!(
            f,
            "frames          {} ({} samples, {} descriptors)",
            self.frames, self.samples, self.descriptors
        )?;
        writeln!(
            f,
            "board time      {:.3} s{}{}",
            self.duration_s,
            self.measured_rate_hz
                .map(|r| format!(", {r:.3} samples/s"))
                .unwrap_or_default(),
            if self.clock_wraps > 0 {
                format!(", {} clock wraps", self.clock_wraps)
            } else {
                String::new()
            }
        )?;
        if self.board_resets > 0 {
            writeln!(
                f,
                "board resets    {} (clock and sequence started over)",
                self.board_resets
            )?;
        }
        writeln!(
            f,
            "sequence        {} missing, {} duplicates, {} out of order",
            self.seq_gaps, self.duplicates, self.out_of_order
        )?;
        writeln!(
            f,
            "rejected        {} crc, {} length, {} version, {} type, {} field, {} truncated; {} resyncs, {} garbage bytes",
            self.crc_errors,
            self.length_errors,
            self.version_errors,
            self.type_errors,
            self.field_errors,
            self.truncated,
            self.resyncs,
            self.garbage_bytes
        )?;
        writeln!(
            f,
            "saturated       {} gyro samples",
            self.saturated_gyro_samples
        )?;
        for r in &self.rejections {
            writeln!(f, "  {} at byte offset {}", r.kind, r.byte_offset)?;
        }
        Ok(())
    }
}

/// `vgyro inspect`'s flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    pub dump: std::path::PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// `vgyro inspect`: a dump's counters and summary, as text or JSON.
pub fn run(a: Args) -> anyhow::Result<()> {
    let r = inspect(&a.dump)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print!("{r}");
    }
    Ok(())
}
