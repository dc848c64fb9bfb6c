//! The simulated board's byte stream: the pure [`crate::sim`] model encoded with the
//! firmware's own encoder (`vgyro-protocol`), as a real board would send it, plus the I/O
//! that `vgyro simulate` and the built-in demo need (a file, stdout, or a pseudo-terminal
//! whose slave path the daemon opens like any serial port).
//!
//! The stream starts with a descriptor frame and repeats it once per second of board time.
//! Pacing is real time (an absolute schedule, so it does not drift), a speed factor, or as
//! fast as possible. On a pseudo-terminal in real time, a full buffer (nobody reading)
//! drops the frame, as a UART with nobody listening does; as fast as possible, it waits.

use crate::sim::{SimModel, Simulator, Truth};
use serialport::SerialPort;
use std::fs::File;
use std::io::Write;
use std::os::fd::{FromRawFd, IntoRawFd};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use vgyro_protocol::{encode_descriptor, encode_sample, MAX_FRAME_LEN};

/// The simulated board as a byte source.
pub struct BoardStream {
    sim: Simulator,
    descriptor_every: u64,
    k: u64,
    rate_hz: f64,
    /// Samples generated but dropped by the model (`drop_probability`).
    pub dropped: u64,
}

impl BoardStream {
    pub fn new(model: &SimModel, seed: u64) -> BoardStream {
        let sim = Simulator::new(model, seed);
        let rate_hz = f64::from(sim.descriptor().sample_rate_mhz) / 1000.0;
        BoardStream {
            sim,
            descriptor_every: rate_hz.round().max(1.0) as u64,
            k: 0,
            rate_hz,
            dropped: 0,
        }
    }

    /// Board sample rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Appends the next sample period's bytes (a descriptor when one is due, then the
    /// sample unless the model dropped it) and returns the truth at that sample.
    pub fn next_bytes(&mut self, out: &mut Vec<u8>) -> Truth {
        let mut buf = [0u8; MAX_FRAME_LEN];
        if self.k.is_multiple_of(self.descriptor_every) {
            let d = self.sim.descriptor();
            // The model's descriptor is valid by construction (1..=16 gyros).
            if let Ok(n) = encode_descriptor(&d, &mut buf) {
                out.extend_from_slice(&buf[..n]);
            }
        }
        self.k += 1;
        let step = self.sim.next_sample();
        if step.dropped {
            self.dropped += 1;
        } else if let Ok(n) = encode_sample(&step.sample, &mut buf) {
            out.extend_from_slice(&buf[..n]);
        }
        step.truth
    }
}

/// Counts of a simulation run.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct SimSummary {
    pub samples: u64,
    pub dropped_by_model: u64,
    /// Frames lost because the pseudo-terminal's buffer was full or it was unplugged.
    pub dropped_on_wire: u64,
    pub bytes: u64,
}

/// Writes `duration_s` of board output to `w`, the truth to `truth` (CSV).
pub fn write_stream(
    model: &SimModel,
    seed: u64,
    duration_s: f64,
    speed: Option<f64>,
    w: &mut dyn Write,
    mut truth: Option<&mut dyn Write>,
) -> std::io::Result<SimSummary> {
    let mut board = BoardStream::new(model, seed);
    let n = (duration_s * board.rate_hz()).round() as u64;
    if let Some(t) = truth.as_mut() {
        writeln!(t, "{}", crate::sim::truth_csv_header(model.n_gyros))?;
    }
    let mut out = Vec::with_capacity(4096);
    let mut s = SimSummary::default();
    let start = Instant::now();
    for k in 0..n {
        let tr = board.next_bytes(&mut out);
        if let Some(t) = truth.as_mut() {
            crate::sim::write_truth_row(t, &tr)?;
        }
        if speed.is_some() || out.len() >= 4000 {
            w.write_all(&out)?;
            s.bytes += out.len() as u64;
            out.clear();
        }
        if let Some(sp) = speed {
            w.flush()?;
            sleep_until(start, (k + 1) as f64 / board.rate_hz() / sp);
        }
    }
    w.write_all(&out)?;
    s.bytes += out.len() as u64;
    w.flush()?;
    s.samples = n;
    s.dropped_by_model = board.dropped;
    Ok(s)
}

fn sleep_until(start: Instant, t_s: f64) {
    let due = Duration::from_secs_f64(t_s);
    let now = start.elapsed();
    if due > now {
        std::thread::sleep(due - now);
    }
}

/// A pseudo-terminal standing in for the board's UART. The daemon opens
/// [`PtyBoard::path`] (or the stable symlink, when one was asked for) as a serial port.
pub struct PtyBoard {
    master: Option<File>,
    slave: Option<serialport::TTYPort>,
    slave_path: String,
    link: Option<PathBuf>,
}

impl PtyBoard {
    /// Opens a pty pair; with `link`, points a symlink there at the slave (like
    /// `/dev/serial/by-id/...`), re-pointed on every [`PtyBoard::replug`].
    pub fn open(link: Option<&Path>) -> std::io::Result<PtyBoard> {
        let mut b = PtyBoard {
            master: None,
            slave: None,
            slave_path: String::new(),
            link: link.map(Path::to_path_buf),
        };
        b.plug()?;
        Ok(b)
    }

    /// The path the daemon should open.
    pub fn path(&self) -> String {
        match &self.link {
            Some(l) => l.display().to_string(),
            None => self.slave_path.clone(),
        }
    }

    fn plug(&mut self) -> std::io::Result<()> {
        // Our own slave handle keeps the pty's raw settings alive while the daemon is
        // away. `pair()` takes neither TIOCEXCL nor a flock on it, so the daemon can
        // still open the slave exclusively (do not call `set_exclusive` on it: even
        // `false` takes a shared flock that locks the daemon out).
        let (master, slave) =
            serialport::TTYPort::pair().map_err(|e| std::io::Error::other(e.to_string()))?;
        let name = slave.name().unwrap_or_default();
        let fd = master.into_raw_fd();
        let slave_fd = std::os::fd::AsRawFd::as_raw_fd(&slave);
        // SAFETY: `fd` was just released by `into_raw_fd`: open and owned by nobody else;
        // `slave_fd` stays owned by `slave`, only its descriptor flags change.
        // Close-on-exec on both ends: a child process (a spawned viewer, a test's daemon)
        // that inherited them would keep the pty alive after an unplug, so the reader on
        // the other side would never see the cable go.
        #[allow(unsafe_code)]
        let master = unsafe {
            let flags = libc::fcntl(fd, libc::F_GETFL);
            libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK);
            libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC);
            libc::fcntl(slave_fd, libc::F_SETFD, libc::FD_CLOEXEC);
            File::from_raw_fd(fd)
        };
        if let Some(l) = &self.link {
            let tmp = l.with_extension("tmp-link");
            let _ = std::fs::remove_file(&tmp);
            std::os::unix::fs::symlink(&name, &tmp)?;
            std::fs::rename(&tmp, l)?;
        }
        self.master = Some(master);
        self.slave = Some(slave);
        self.slave_path = name;
        Ok(())
    }

    /// Pulls the cable: both ends are closed, so the daemon's reads fail.
    pub fn unplug(&mut self) {
        self.master = None;
        self.slave = None;
        if let Some(l) = &self.link {
            let _ = std::fs::remove_file(l);
        }
    }

    /// Plugs a new cable in (a new pty; the symlink follows it).
    pub fn replug(&mut self) -> std::io::Result<()> {
        self.unplug();
        self.plug()
    }

    /// Writes one frame's bytes. Returns false when they were dropped (unplugged, or the
    /// buffer is full and `wait` is false).
    pub fn write(&mut self, bytes: &[u8], wait: bool) -> bool {
        let Some(m) = self.master.as_mut() else {
            return false;
        };
        let mut rest = bytes;
        let mut waited = 0u32;
        while !rest.is_empty() {
            match m.write(rest) {
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if !wait && rest.len() == bytes.len() {
                        return false;
                    }
                    // Part of a frame is out: try to finish it, or the daemon sees a
                    // broken frame; give up after 100 ms when nobody reads (real time).
                    waited += 1;
                    if !wait && waited > 100 {
                        return false;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => return false,
            }
        }
        true
    }
}

impl Drop for PtyBoard {
    fn drop(&mut self) {
        self.unplug();
    }
}

/// Unplug schedule for tests and demos: at board time `at_s`, pull the cable for `for_s`
/// seconds of wall time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unplug {
    pub at_s: f64,
    pub for_s: f64,
}

/// Streams the simulated board into `pty` until `duration_s` (None: forever) or `stop`.
pub fn run_pty(
    model: &SimModel,
    seed: u64,
    duration_s: Option<f64>,
    speed: Option<f64>,
    pty: &mut PtyBoard,
    unplug: Option<Unplug>,
    stop: &AtomicBool,
) -> std::io::Result<SimSummary> {
    let mut board = BoardStream::new(model, seed);
    let rate = board.rate_hz();
    let n_max = duration_s.map(|d| (d * rate).round() as u64);
    let mut s = SimSummary::default();
    let mut out = Vec::with_capacity(512);
    let mut unplugged_until: Option<Instant> = None;
    let mut unplug_done = false;
    let start = Instant::now();
    let mut k = 0u64;
    while n_max.is_none_or(|n| k < n) && !stop.load(Ordering::Relaxed) {
        out.clear();
        board.next_bytes(&mut out);
        let t_board = k as f64 / rate;
        if let (Some(u), false) = (unplug, unplug_done) {
            if t_board >= u.at_s && unplugged_until.is_none() {
                tracing::info!(at_s = t_board, "simulated board: cable unplugged");
                pty.unplug();
                unplugged_until = Some(Instant::now() + Duration::from_secs_f64(u.for_s));
            }
        }
        if let Some(until) = unplugged_until {
            if Instant::now() >= until {
                pty.replug()?;
                tracing::info!(path = %pty.path(), "simulated board: cable plugged back in");
                unplugged_until = None;
                unplug_done = true;
            }
        }
        if pty.write(&out, speed.is_none()) {
            s.bytes += out.len() as u64;
        } else {
            s.dropped_on_wire += 1;
        }
        k += 1;
        if let Some(sp) = speed {
            sleep_until(start, k as f64 / rate / sp);
        }
    }
    s.samples = k;
    s.dropped_by_model = board.dropped;
    Ok(s)
}
