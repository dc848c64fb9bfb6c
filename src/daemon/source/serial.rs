//! Serial reader task: one tokio task per configured port.
//!
//! The port is opened with `serialport` (baud, data bits, parity, stop bits and flow
//! control from the config; exclusive: `TIOCEXCL` plus an exclusive `flock`), switched to
//! non-blocking and registered with tokio through [`AsyncFd`], so a read never blocks the
//! runtime. Every chunk read is handed to a [`ByteSink`] with the host receive time.
//!
//! When the device disappears (USB unplugged: `read` returns 0 or fails with `EIO`), the
//! task logs it, counts it, and reopens the same path with bounded exponential backoff
//! (`reconnect_min_ms` doubling up to `reconnect_max_ms`) until it comes back or the
//! daemon shuts down; the rest of the daemon keeps running. Prefer stable
//! `/dev/serial/by-id/...` paths in the config, which survive re-enumeration.
//!
//! **Batching on wake-up** (`min_read_interval_ms`, default 0: read as the bytes come).
//! Every read starts a chain of wake-ups: this task, the filter thread it unparks, the
//! ROS 2 publisher and the DDS thread behind it. At 200 Hz with every output on, that
//! chain per frame, not the filtering, is most of the daemon's CPU (README,
//! "Performance"). With an interval the task sleeps that long after each read, so one
//! read, and one chain, carries every frame of the interval. The price is latency: a
//! frame waits up to the interval in the kernel's buffer before it is read, and it is
//! stamped with the time of the read (so `output_lag_p99_ms`, which starts at the read,
//! does not show the wait). While the interval runs the port is off the reactor: tokio's
//! epoll is edge-triggered, so a registered descriptor wakes the runtime at every chunk
//! the tty layer delivers even when no task waits (measured: 258 wake-ups a second at
//! 200 Hz and 20 ms, against 62 off the reactor); after the sleep one read takes what
//! came, and only a read that finds nothing puts the port back on the reactor to wait. The interval is bounded at 50 ms: the tty layer buffers 4 KiB
//! for a reader (`N_TTY_BUF_SIZE`), and 50 ms at 921,600 bit/s is 4,608 bytes.

use crate::config::key::KeyError;
use crate::daemon::frame::host_now_ns;
use crate::daemon::shutdown::Shutdown;
use serde::Deserialize;
use std::fs::File;
use std::io::Read;
use std::os::fd::{FromRawFd, IntoRawFd};
use std::time::Duration;
use tokio::io::unix::AsyncFd;

/// Receives what a source reads.
pub trait ByteSink {
    /// A chunk of bytes read at host time `host_ns`.
    fn bytes(&mut self, bytes: &[u8], host_ns: u64);
    /// The port was (re)opened.
    fn connected(&mut self) {}
    /// The port was lost.
    fn disconnected(&mut self) {}
}

impl ByteSink for crate::daemon::source::ingest::Ingest {
    fn bytes(&mut self, bytes: &[u8], host_ns: u64) {
        self.push_bytes(bytes, host_ns);
    }
    fn connected(&mut self) {
        self.reconnect();
    }
    fn disconnected(&mut self) {
        self.counters()
            .disconnects
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Why a port could not be opened.
#[derive(Debug, thiserror::Error)]
#[error("serial port {port}: {message}")]
pub struct OpenError {
    pub port: String,
    pub message: String,
}

/// Opens a port as configured, exclusive and non-blocking.
pub fn open_port(cfg: &SerialConfig) -> Result<File, OpenError> {
    let err = |message: String| OpenError {
        port: cfg.port.clone(),
        message,
    };
    let data_bits = match cfg.data_bits {
        5 => serialport::DataBits::Five,
        6 => serialport::DataBits::Six,
        7 => serialport::DataBits::Seven,
        _ => serialport::DataBits::Eight,
    };
    let parity = match cfg.parity {
        Parity::None => serialport::Parity::None,
        Parity::Odd => serialport::Parity::Odd,
        Parity::Even => serialport::Parity::Even,
    };
    let stop_bits = if cfg.stop_bits == 2 {
        serialport::StopBits::Two
    } else {
        serialport::StopBits::One
    };
    let flow = match cfg.flow_control {
        FlowControl::None => serialport::FlowControl::None,
        FlowControl::Software => serialport::FlowControl::Software,
        FlowControl::Hardware => serialport::FlowControl::Hardware,
    };
    let port = serialport::new(&cfg.port, cfg.baud)
        .data_bits(data_bits)
        .parity(parity)
        .stop_bits(stop_bits)
        .flow_control(flow)
        .timeout(Duration::from_millis(100))
        .open_native()
        .map_err(|e| err(e.to_string()))?;
    let fd = port.into_raw_fd();
    // SAFETY: `fd` was just released by `into_raw_fd`, so it is open and owned by nobody
    // else; the `File` takes ownership and closes it on drop. `fcntl` only changes the
    // status flags of that descriptor.
    #[allow(unsafe_code)]
    let file = unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags < 0 || libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) < 0 {
            let e = std::io::Error::last_os_error();
            libc::close(fd);
            return Err(err(format!("cannot make non-blocking: {e}")));
        }
        File::from_raw_fd(fd)
    };
    Ok(file)
}

/// Registers an open port with the tokio reactor.
fn register(f: File, port: &str) -> Result<AsyncFd<File>, OpenError> {
    // SAFETY: the `File` owns its descriptor, which stays open for as long as the
    // `AsyncFd` (which owns the `File`) lives.
    #[allow(unsafe_code)]
    let r = unsafe { AsyncFd::register(f) };
    r.map_err(|e| OpenError {
        port: port.to_string(),
        message: e.to_string(),
    })
}

/// How a connection ended.
enum Ended {
    Shutdown,
    Lost(String),
}

/// Reads `cfg.port` until `shutdown` is requested, reconnecting with bounded backoff.
pub async fn read_port(cfg: SerialConfig, shutdown: Shutdown, sink: &mut (dyn ByteSink + Send)) {
    let mut backoff = Duration::from_millis(cfg.reconnect_min_ms);
    let max = Duration::from_millis(cfg.reconnect_max_ms);
    let mut logged_open_error = false;
    loop {
        if shutdown.is_requested() {
            return;
        }
        match open_port(&cfg).and_then(|f| register(f, &cfg.port)) {
            Ok(afd) => {
                tracing::info!(port = %cfg.port, baud = cfg.baud, "serial port open");
                logged_open_error = false;
                backoff = Duration::from_millis(cfg.reconnect_min_ms);
                sink.connected();
                let interval = Duration::from_millis(cfg.min_read_interval_ms);
                match read_connection(afd, &cfg.port, &shutdown, sink, interval).await {
                    Ended::Shutdown => return,
                    Ended::Lost(why) => {
                        sink.disconnected();
                        tracing::warn!(port = %cfg.port, reason = %why, "serial port lost; will reopen");
                    }
                }
            }
            Err(e) => {
                if !logged_open_error {
                    tracing::warn!(port = %cfg.port, error = %e.message, retry_ms = backoff.as_millis() as u64, "cannot open serial port; retrying with backoff");
                    logged_open_error = true;
                } else {
                    tracing::debug!(port = %cfg.port, error = %e.message, "reopen failed");
                }
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = shutdown.requested() => return,
        }
        backoff = (backoff * 2).min(max);
    }
}

/// Reads one open port until it is lost or shutdown is requested; with a non-zero
/// `interval`, sleeps that long after each read (see the module doc).
async fn read_connection(
    afd: AsyncFd<File>,
    port: &str,
    shutdown: &Shutdown,
    sink: &mut (dyn ByteSink + Send),
    interval: Duration,
) -> Ended {
    let mut buf = vec![0u8; 64 * 1024];
    let mut afd = afd;
    loop {
        // Registered with the reactor: wait for the first bytes (an idle port costs no
        // wake-ups), then read as they come, or, batching, once.
        loop {
            match read_ready(&afd, shutdown, sink, &mut buf).await {
                Some(Ok(())) if !interval.is_zero() => break,
                Some(Ok(())) => {}
                Some(Err(end)) => return end,
                None => {}
            }
        }
        // Batching: off the reactor while the interval runs. A registered descriptor
        // wakes the runtime at every chunk the tty layer delivers (tokio's epoll is
        // edge-triggered: an event per arrival, whether a task waits or not), four
        // wake-ups per 20 ms at 200 Hz, each about as dear as the read it precedes.
        // Deregistered, the timer is the only wake-up; when a read after it finds
        // nothing, the port goes back on the reactor to wait.
        let file = afd.into_inner();
        loop {
            tokio::select! {
                _ = shutdown.requested() => return Ended::Shutdown,
                _ = tokio::time::sleep(interval) => {}
            }
            let mut f: &File = &file;
            match f.read(&mut buf) {
                Ok(0) => return Ended::Lost("end of file (device gone)".into()),
                Ok(n) => sink.bytes(&buf[..n], host_now_ns()),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Ended::Lost(e.to_string()),
            }
        }
        afd = match register(file, port) {
            Ok(a) => a,
            Err(e) => return Ended::Lost(e.message),
        };
    }
}

/// One wait for readability and one read: `Some(Ok(()))` after bytes went to the sink,
/// `None` on a spurious wake-up or an interrupted read, `Some(Err(_))` when it ends.
async fn read_ready(
    afd: &AsyncFd<File>,
    shutdown: &Shutdown,
    sink: &mut (dyn ByteSink + Send),
    buf: &mut [u8],
) -> Option<Result<(), Ended>> {
    tokio::select! {
        _ = shutdown.requested() => Some(Err(Ended::Shutdown)),
        ready = afd.readable() => {
            let mut guard = match ready {
                Ok(g) => g,
                Err(e) => return Some(Err(Ended::Lost(e.to_string()))),
            };
            match guard.try_io(|inner| { let mut f: &File = inner.get_ref(); f.read(buf) }) {
                Ok(Ok(0)) => Some(Err(Ended::Lost("end of file (device gone)".into()))),
                Ok(Ok(n)) => {
                    sink.bytes(&buf[..n], host_now_ns());
                    Some(Ok(()))
                }
                Ok(Err(e)) if e.kind() == std::io::ErrorKind::Interrupted => None,
                Ok(Err(e)) => Some(Err(Ended::Lost(e.to_string()))),
                Err(_would_block) => None,
            }
        }
    }
}

// ------------------------------------------------------------ the `[[serial]]` section

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialRaw {
    port: String,
    #[serde(default = "default_baud")]
    baud: u32,
    #[serde(default = "default_data_bits")]
    data_bits: u8,
    #[serde(default = "default_parity")]
    parity: String,
    #[serde(default = "default_stop_bits")]
    stop_bits: u8,
    #[serde(default = "default_flow")]
    flow_control: String,
    #[serde(default = "default_backoff_min")]
    reconnect_min_ms: u64,
    #[serde(default = "default_backoff_max")]
    reconnect_max_ms: u64,
    #[serde(default)]
    min_read_interval_ms: u64,
}

fn default_baud() -> u32 {
    921_600
}
fn default_data_bits() -> u8 {
    8
}
fn default_parity() -> String {
    "none".into()
}
fn default_stop_bits() -> u8 {
    1
}
fn default_flow() -> String {
    "none".into()
}
fn default_backoff_min() -> u64 {
    100
}
fn default_backoff_max() -> u64 {
    5_000
}

/// Largest `min_read_interval_ms` (see the module doc).
pub const MAX_READ_INTERVAL_MS: u64 = 50;

/// Serial parity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parity {
    None,
    Odd,
    Even,
}

/// Serial flow control.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlowControl {
    None,
    Software,
    Hardware,
}

/// One serial port's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SerialConfig {
    pub port: String,
    pub baud: u32,
    pub data_bits: u8,
    pub parity: Parity,
    pub stop_bits: u8,
    pub flow_control: FlowControl,
    pub reconnect_min_ms: u64,
    pub reconnect_max_ms: u64,
    /// Sleep after each read, ms (0: read as the bytes come; see the module doc).
    pub min_read_interval_ms: u64,
}

impl SerialConfig {
    /// Settings for a port given on the command line, with the documented defaults.
    pub fn with_defaults(port: &str) -> Self {
        SerialConfig {
            port: port.to_string(),
            baud: default_baud(),
            data_bits: default_data_bits(),
            parity: Parity::None,
            stop_bits: default_stop_bits(),
            flow_control: FlowControl::None,
            reconnect_min_ms: default_backoff_min(),
            reconnect_max_ms: default_backoff_max(),
            min_read_interval_ms: 0,
        }
    }
}

impl SerialRaw {
    /// The validated settings of the `i`-th `[[serial]]` entry; errors name the key under
    /// `serial[i].`.
    pub fn validate(&self, i: usize) -> Result<SerialConfig, KeyError> {
        let key = |k: &str| format!("serial[{i}].{k}");
        if self.port.trim().is_empty() {
            return Err(KeyError::new(key("port"), "empty port path"));
        }
        if self.baud == 0 {
            return Err(KeyError::new(key("baud"), "0 must be > 0"));
        }
        if !(5..=8).contains(&self.data_bits) {
            return Err(KeyError::new(
                key("data_bits"),
                format!("{} is not 5..=8", self.data_bits),
            ));
        }
        if !(1..=2).contains(&self.stop_bits) {
            return Err(KeyError::new(
                key("stop_bits"),
                format!("{} is not 1 or 2", self.stop_bits),
            ));
        }
        let parity = match self.parity.as_str() {
            "none" => Parity::None,
            "odd" => Parity::Odd,
            "even" => Parity::Even,
            other => {
                return Err(KeyError::new(
                    key("parity"),
                    format!("`{other}`: expected none, odd or even"),
                ))
            }
        };
        let flow_control = match self.flow_control.as_str() {
            "none" => FlowControl::None,
            "software" => FlowControl::Software,
            "hardware" => FlowControl::Hardware,
            other => {
                return Err(KeyError::new(
                    key("flow_control"),
                    format!("`{other}`: expected none, software or hardware"),
                ))
            }
        };
        if self.reconnect_min_ms == 0 || self.reconnect_max_ms < self.reconnect_min_ms {
            return Err(KeyError::new(
                key("reconnect_max_ms"),
                format!(
                    "{} with reconnect_min_ms = {}: need 0 < reconnect_min_ms <= reconnect_max_ms",
                    self.reconnect_max_ms, self.reconnect_min_ms
                ),
            ));
        }
        if self.min_read_interval_ms > MAX_READ_INTERVAL_MS {
            return Err(KeyError::new(
                key("min_read_interval_ms"),
                format!(
                    "{} ms is more than {MAX_READ_INTERVAL_MS} ms (the tty layer buffers 4 KiB)",
                    self.min_read_interval_ms
                ),
            ));
        }
        Ok(SerialConfig {
            port: self.port.clone(),
            baud: self.baud,
            data_bits: self.data_bits,
            parity,
            stop_bits: self.stop_bits,
            flow_control,
            reconnect_min_ms: self.reconnect_min_ms,
            reconnect_max_ms: self.reconnect_max_ms,
            min_read_interval_ms: self.min_read_interval_ms,
        })
    }
}
