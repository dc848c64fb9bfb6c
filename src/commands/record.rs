//! `vgyro record`: the raw bytes of a port, exactly as they came off the wire, into a dump
//! file (through the capture writer), with the same reconnecting reader as `vgyro run`.
//! The bytes are also decoded on the side so the user sees at the end what was captured.

use std::path::{Path, PathBuf};
use std::time::Duration;
use vgyro::config::Config;
use vgyro::daemon::capture::{self, CaptureTx};
use vgyro::daemon::shutdown::Shutdown;
use vgyro::daemon::source::serial::SerialConfig;
use vgyro::daemon::source::serial::{read_port, ByteSink};
use vgyro_protocol::{Decoder, Stats};

struct RecordSink {
    capture: CaptureTx,
    decoder: Decoder,
    disconnects: u64,
}

impl ByteSink for RecordSink {
    fn bytes(&mut self, bytes: &[u8], _host_ns: u64) {
        self.capture.write(bytes);
        let mut rest = bytes;
        loop {
            let (out, r) = self.decoder.feed(rest);
            rest = r;
            if rest.is_empty() && out.is_none() {
                break;
            }
        }
    }
    fn disconnected(&mut self) {
        self.disconnects += 1;
    }
}

/// What a recording holds.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct RecordSummary {
    pub bytes_written: u64,
    pub decoder: DecoderCounts,
    pub disconnects: u64,
}

/// The decoder's counts of the recorded bytes.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct DecoderCounts {
    pub frames: u64,
    pub samples: u64,
    pub crc_errors: u64,
    pub garbage_bytes: u64,
    pub seq_gaps: u64,
}

impl From<Stats> for DecoderCounts {
    fn from(s: Stats) -> Self {
        DecoderCounts {
            frames: s.frames,
            samples: s.samples,
            crc_errors: s.crc_errors,
            garbage_bytes: s.garbage_bytes,
            seq_gaps: s.seq_gaps,
        }
    }
}

/// Records `port` into `out` until SIGINT/SIGTERM or `duration`.
pub fn record(
    port: &SerialConfig,
    out: &Path,
    duration: Option<Duration>,
    overwrite: bool,
) -> Result<RecordSummary, vgyro::daemon::pipeline::PipelineError> {
    let (tx, writer) = capture::start(out, overwrite)?;
    let mut sink = RecordSink {
        capture: tx,
        decoder: Decoder::new(),
        disconnects: 0,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let stop = Shutdown::new();
    let port = port.clone();
    rt.block_on(async {
        let reader = read_port(port, stop.clone(), &mut sink);
        tokio::pin!(reader);
        tokio::select! {
            _ = &mut reader => {}
            _ = vgyro::daemon::pipeline::wait_for_stop(duration) => {
                stop.request();
                reader.await;
            }
        }
    });
    let stats = *sink.decoder.stats();
    let disconnects = sink.disconnects;
    drop(sink);
    let c = writer.join().map_err(|_| {
        vgyro::daemon::pipeline::PipelineError::Setup("capture thread panicked".into())
    })?;
    // A recording is the whole point of `vgyro record`: a write that failed fails it
    // (what was written before stays in the file).
    if let Some(e) = c.error {
        return Err(std::io::Error::other(format!(
            "{e} ({} bytes written, {} not)",
            c.bytes, c.dropped_bytes
        ))
        .into());
    }
    let bytes_written = c.bytes;
    Ok(RecordSummary {
        bytes_written,
        decoder: stats.into(),
        disconnects,
    })
}

/// `vgyro record`'s flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long)]
    pub port: String,
    #[arg(long)]
    pub out: PathBuf,
    /// Take the port's settings from the `[[serial]]` entry with this port in a config.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub baud: Option<u32>,
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
}

/// `vgyro record`: the raw bytes of a port into a dump.
pub fn run(a: Args) -> anyhow::Result<()> {
    let Args {
        port,
        out,
        config,
        baud,
        duration_s,
        force,
    } = a;
    let mut pc = match &config {
        Some(c) => {
            let cfg = Config::load(c)?;
            cfg.serial
                .iter()
                .find(|s| s.port == port)
                .cloned()
                .unwrap_or_else(|| SerialConfig::with_defaults(&port))
        }
        None => SerialConfig::with_defaults(&port),
    };
    if let Some(b) = baud {
        pc.baud = b;
    }
    let s = record(&pc, &out, super::cli::duration(duration_s)?, force)?;
    eprintln!(
        "recorded {} bytes to {}: {} frames ({} samples), {} CRC errors, {} garbage bytes, {} missing, {} disconnects",
        s.bytes_written,
        out.display(),
        s.decoder.frames,
        s.decoder.samples,
        s.decoder.crc_errors,
        s.decoder.garbage_bytes,
        s.decoder.seq_gaps,
        s.disconnects
    );
    Ok(())
}
