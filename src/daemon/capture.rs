//! Raw capture writer: the bytes exactly as they came off the wire, written by a thread of
//! its own behind a bounded channel so a slow disk never stalls a reader. The file is
//! flushed every second and on shutdown; a capture is a dump that `vgyro replay` takes.
//!
//! A write that fails (a full disk, a removed USB stick) stops the capture: logged once
//! at ERROR with the path and the error, what was written stays on disk, later bytes are
//! counted as dropped, and the daemon goes on (the summary's `capture` says so).

use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Handle used by readers to tee bytes into the capture.
#[derive(Clone)]
pub struct CaptureTx {
    tx: Sender<Vec<u8>>,
    dropped_bytes: Arc<AtomicU64>,
}

impl CaptureTx {
    /// Queues a copy of `bytes`; when the writer is behind by more than the channel
    /// holds, the chunk is dropped and counted (the live pipeline goes on).
    pub fn write(&self, bytes: &[u8]) {
        if let Err(TrySendError::Full(v)) = self.tx.try_send(bytes.to_vec()) {
            let n = self
                .dropped_bytes
                .fetch_add(v.len() as u64, Ordering::Relaxed);
            if n == 0 {
                tracing::warn!("capture writer behind: bytes dropped from the capture");
            }
        }
    }
}

/// What the capture thread wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CaptureSummary {
    pub bytes: u64,
    /// Bytes not in the capture: the writer was behind, or stopped by an error.
    pub dropped_bytes: u64,
    /// Why the capture stopped early (e.g. `No space left on device`), with its path.
    pub error: Option<String>,
}

/// Opens `path` and starts the writer. Refuses to overwrite an existing file unless
/// `overwrite` (nothing already recorded is lost).
pub fn start(
    path: &Path,
    overwrite: bool,
) -> std::io::Result<(CaptureTx, JoinHandle<CaptureSummary>)> {
    let mut opts = std::fs::OpenOptions::new();
    opts.write(true);
    if overwrite {
        opts.create(true).truncate(true);
    } else {
        opts.create_new(true);
    }
    let file = opts
        .open(path)
        .map_err(|e| std::io::Error::new(e.kind(), format!("capture {}: {e}", path.display())))?;
    let (tx, rx) = bounded::<Vec<u8>>(4096);
    let p: PathBuf = path.to_path_buf();
    let dropped = Arc::new(AtomicU64::new(0));
    let d = dropped.clone();
    let h = std::thread::Builder::new()
        .name("vgyro-capture".into())
        .spawn(move || write_loop(rx, file, &p, &d))?;
    Ok((
        CaptureTx {
            tx,
            dropped_bytes: dropped,
        },
        h,
    ))
}

fn write_loop(
    rx: Receiver<Vec<u8>>,
    file: std::fs::File,
    path: &Path,
    dropped: &AtomicU64,
) -> CaptureSummary {
    let mut w = Some(BufWriter::with_capacity(1 << 16, file));
    let mut s = CaptureSummary::default();
    // Bytes handed to the BufWriter and not yet known to be on disk.
    let mut pending = 0u64;
    let mut last_flush = Instant::now();
    let fail = |w: &mut Option<BufWriter<std::fs::File>>,
                s: &mut CaptureSummary,
                e: std::io::Error,
                lost: u64| {
        tracing::error!(
            path = %path.display(),
            error = %e,
            bytes_written = s.bytes,
            "capture stopped (what was written stays); the daemon goes on without it"
        );
        s.error = Some(format!("capture {}: {e}", path.display()));
        dropped.fetch_add(lost, Ordering::Relaxed);
        // Without flushing: the BufWriter's rest cannot be written either.
        if let Some(b) = w.take() {
            let _ = b.into_parts();
        }
    };
    loop {
        match rx.recv_timeout(Duration::from_millis(500)) {
            Ok(chunk) => match w.as_mut() {
                Some(b) => match b.write_all(&chunk) {
                    Ok(()) => pending += chunk.len() as u64,
                    Err(e) => {
                        let lost = pending + chunk.len() as u64;
                        pending = 0;
                        fail(&mut w, &mut s, e, lost);
                    }
                },
                None => {
                    dropped.fetch_add(chunk.len() as u64, Ordering::Relaxed);
                }
            },
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= Duration::from_secs(1) {
            if let Some(b) = w.as_mut() {
                match b.flush() {
                    Ok(()) => s.bytes += std::mem::take(&mut pending),
                    Err(e) => {
                        let lost = std::mem::take(&mut pending);
                        fail(&mut w, &mut s, e, lost);
                    }
                }
            }
            last_flush = Instant::now();
        }
    }
    if let Some(mut b) = w.take() {
        match b.flush().and_then(|()| b.get_ref().sync_data()) {
            Ok(()) => s.bytes += pending,
            Err(e) => fail(&mut None, &mut s, e, pending),
        }
    }
    s.dropped_bytes = dropped.load(Ordering::Relaxed);
    s
}

/// The `[capture]` table as written (`config/vgyro.toml` documents it).
#[derive(Debug, serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CaptureRaw {
    path: Option<PathBuf>,
}

/// Validated `[capture]` settings.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CaptureConfig {
    /// Tee the raw bytes into this dump file (`vgyro run --capture` overrides it).
    pub path: Option<PathBuf>,
}

impl CaptureRaw {
    /// The validated table; errors name the key under `capture.`.
    pub fn validate(&self) -> Result<CaptureConfig, crate::config::key::KeyError> {
        if self.path.as_ref().is_some_and(|p| p.as_os_str().is_empty()) {
            return Err(crate::config::key::KeyError::new(
                "capture.path",
                "`\"\"`: an empty path (leave the key out for no capture)",
            ));
        }
        Ok(CaptureConfig {
            path: self.path.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_path_is_an_error_naming_the_full_key() {
        let raw: CaptureRaw = toml::from_str("path = \"\"").unwrap();
        let e = raw.validate().unwrap_err();
        assert_eq!(e.key, "capture.path");
        assert!(e.message.starts_with("`\"\"`"), "{e}");
        let raw: CaptureRaw = toml::from_str("path = \"c.bin\"").unwrap();
        assert_eq!(raw.validate().unwrap().path, Some(PathBuf::from("c.bin")));
    }
}
