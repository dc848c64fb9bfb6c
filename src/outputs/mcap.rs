//! MCAP recording of the daemon's estimates (`--mcap OUT.mcap` on `run` and `replay`,
//! `[mcap]` in the config), in the ROS 2 profile: `ros2msg` schemas and CDR messages, so
//! the file opens in Foxglove, PlotJuggler and `ros2 bag play` as it is, and `vgyro import
//! --mcap` reads it back.
//!
//! Topics (the prefix is `[mcap] topic_prefix`, default `/vgyro`; one set per board when a
//! run reads several, under `<prefix>/board<k>`):
//!
//! - `<prefix>/imu`, `sensor_msgs/msg/Imu`: `angular_velocity` the Kalman virtual gyro
//!   (or, with `[attitude]`, the rate corrected by the attitude level's residual bias: the
//!   same choice as the replay CSV's `corrected_*`), its covariance the filter's own
//!   variance on the diagonal; `orientation` body -> ENU from the attitude level with its
//!   error covariance on the diagonal (rad^2), or `orientation_covariance[0] = -1` when
//!   there is none (REP 145: not provided); `linear_acceleration` the board's
//!   accelerometer, covariance unknown (all zero).
//! - `<prefix>/average`, `geometry_msgs/msg/Vector3Stamped`: the plain average of the
//!   valid gyros, rad/s, for comparison.
//!
//! Stamps: the board clock mapped to host time. The first sample of a board takes the
//! host's wall-clock time at which its frame was received; every later one adds the board
//! time elapsed since (the board's own clock, unwrapped, so the spacing of the stamps is
//! the board's and not the host's jitter). MCAP `log_time` and `publish_time` are the same
//! value. In a replay the first stamp is the replay's start.
//!
//! Memory stays bounded in a long run, and a crash loses little: messages go into chunks
//! (zstd) of at most `chunk_size_kib`, and a chunk is also closed and written out every
//! `flush_period_s` of board time, so what a killed process leaves is readable up to its
//! last closed chunk (the file then has no summary section; readers that stream the
//! records, such as the Python `mcap` package's `StreamReader`, read it). A write error (a
//! full disk) stops this output only, logged once, like the CSV.
//!
//! CDR (OMG DDS-XTypes plain CDR, little endian, as rmw writes it): a 4-byte encapsulation
//! header `00 01 00 00`, primitives aligned to their size from the byte after it, strings
//! as a u32 length that counts the NUL. The reader of the same layout is
//! `crate::import::cdr`.

use crate::config::key::KeyError;
use crate::daemon::rows::EstimateRow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// `[mcap]` as written in the file.
#[derive(Clone, Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct McapConfigRaw {
    path: Option<PathBuf>,
    topic_prefix: Option<String>,
    frame_id: Option<String>,
    chunk_size_kib: Option<u64>,
    flush_period_s: Option<f64>,
}

/// Validated `[mcap]` settings (and those of `--mcap`).
#[derive(Clone, Debug, PartialEq)]
pub struct McapSettings {
    /// The recording; `None` when only the command line names it.
    pub path: Option<PathBuf>,
    pub topic_prefix: String,
    pub frame_id: String,
    /// Largest chunk before it is compressed and written, bytes.
    pub chunk_size: u64,
    /// Board time between forced chunk ends, s.
    pub flush_period_s: f64,
}

impl Default for McapSettings {
    fn default() -> Self {
        McapSettings {
            path: None,
            topic_prefix: "/vgyro".into(),
            frame_id: "vgyro".into(),
            chunk_size: 1 << 20,
            flush_period_s: 1.0,
        }
    }
}

impl McapConfigRaw {
    /// The validated settings; errors name the key under `prefix.`.
    pub fn validate(&self, prefix: &str) -> Result<McapSettings, KeyError> {
        let d = McapSettings::default();
        let key = |k: &str| format!("{prefix}.{k}");
        let topic_prefix = self.topic_prefix.clone().unwrap_or(d.topic_prefix);
        if !topic_prefix.starts_with('/')
            || topic_prefix.len() < 2
            || topic_prefix.ends_with('/')
            || !topic_prefix
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
        {
            return Err(KeyError::new(
                key("topic_prefix"),
                format!(
                    "`{topic_prefix}`: a ROS 2 name such as /vgyro (starts with /, letters, \
                     digits, _ and /, no trailing /)"
                ),
            ));
        }
        let frame_id = self.frame_id.clone().unwrap_or(d.frame_id);
        if frame_id.is_empty() || frame_id.contains('\0') {
            return Err(KeyError::new(key("frame_id"), "must be a non-empty name"));
        }
        let kib = self.chunk_size_kib.unwrap_or(d.chunk_size / 1024);
        if !(4..=65_536).contains(&kib) {
            return Err(KeyError::new(
                key("chunk_size_kib"),
                format!("{kib} KiB is outside 4..=65536"),
            ));
        }
        let flush_period_s = self.flush_period_s.unwrap_or(d.flush_period_s);
        if !(flush_period_s.is_finite() && (0.01..=3600.0).contains(&flush_period_s)) {
            return Err(KeyError::new(
                key("flush_period_s"),
                format!("{flush_period_s} s is outside [0.01, 3600]"),
            ));
        }
        Ok(McapSettings {
            path: self.path.clone(),
            topic_prefix,
            frame_id,
            chunk_size: kib * 1024,
            flush_period_s,
        })
    }
}

// ------------------------------------------------------------------ CDR encoding

/// A little-endian plain-CDR message under construction, in a buffer the writer reuses
/// for every message (no allocation per row once it has grown).
struct Cdr<'a>(&'a mut Vec<u8>);

impl<'a> Cdr<'a> {
    fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        Cdr(buf)
    }
    /// Pads to a multiple of `n` counted from the byte after the encapsulation header.
    fn align(&mut self, n: usize) {
        while (self.0.len() - 4) % n != 0 {
            self.0.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
    /// `std_msgs/Header` with a stamp in ns since the UNIX epoch.
    fn header(&mut self, stamp_ns: u64, frame_id: &str) {
        self.i32((stamp_ns / 1_000_000_000).min(i32::MAX as u64) as i32);
        self.u32((stamp_ns % 1_000_000_000) as u32);
        self.string(frame_id);
    }
}

/// The `sensor_msgs/msg/Imu` of one row into `buf` (see the module doc for the fields).
fn imu_message(buf: &mut Vec<u8>, r: &EstimateRow, stamp_ns: u64, frame_id: &str, attitude: bool) {
    let mut c = Cdr::new(buf);
    c.header(stamp_ns, frame_id);
    let a = &r.est.att;
    let have_q = attitude && a.q.iter().all(|v| v.is_finite());
    if have_q {
        // geometry_msgs/Quaternion is x, y, z, w.
        c.f64s(&[a.q[1], a.q[2], a.q[3], a.q[0]]);
        let mut cov = [0.0; 9];
        for i in 0..3 {
            cov[4 * i] = a.cov_diag[i];
        }
        c.f64s(&cov);
    } else {
        c.f64s(&[0.0, 0.0, 0.0, 1.0]);
        let mut cov = [0.0; 9];
        cov[0] = -1.0;
        c.f64s(&cov);
    }
    let (rate, std) = if attitude && a.corrected.iter().all(|v| v.is_finite()) {
        (a.corrected, r.est.fused_std)
    } else {
        (r.est.fused, r.est.fused_std)
    };
    c.f64s(&rate);
    let mut cov = [0.0; 9];
    for i in 0..3 {
        cov[4 * i] = std[i] * std[i];
    }
    if !rate.iter().all(|v| v.is_finite()) {
        cov[0] = -1.0;
    }
    c.f64s(&cov);
    c.f64s(&r.accel);
    c.f64s(&[0.0; 9]);
}

/// The `geometry_msgs/msg/Vector3Stamped` of the plain average into `buf`.
fn average_message(buf: &mut Vec<u8>, r: &EstimateRow, stamp_ns: u64, frame_id: &str) {
    let mut c = Cdr::new(buf);
    c.header(stamp_ns, frame_id);
    c.f64s(&r.average);
}

const SEP: &str =
    "================================================================================\n";

const HEADER_DEF: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME_DEF: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const VECTOR3_DEF: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";

/// `ros2msg` schema text of `sensor_msgs/msg/Imu` with its dependencies.
fn imu_schema() -> String {
    format!(
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n\
         float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n\
         float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n\
         float64[9] linear_acceleration_covariance\n\
         {SEP}{HEADER_DEF}{SEP}{TIME_DEF}{SEP}MSG: geometry_msgs/Quaternion\n\
         float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n{SEP}{VECTOR3_DEF}"
    )
}

/// `ros2msg` schema text of `geometry_msgs/msg/Vector3Stamped`.
fn vector3_stamped_schema() -> String {
    format!(
        "std_msgs/Header header\ngeometry_msgs/Vector3 vector\n\
         {SEP}{HEADER_DEF}{SEP}{TIME_DEF}{SEP}{VECTOR3_DEF}"
    )
}

// ------------------------------------------------------------------ the writer

/// Per board: its channels and the anchor of its stamps.
struct Board {
    imu: u16,
    average: u16,
    /// (board time us, host wall-clock ns) of its first sample.
    anchor: Option<(u64, u64)>,
    seq: u32,
}

/// The recording, written on the output thread.
pub struct McapOut {
    path: PathBuf,
    w: mcap::Writer<BufWriter<File>>,
    settings: McapSettings,
    attitude: bool,
    imu_schema: u16,
    average_schema: u16,
    boards: BTreeMap<u8, Board>,
    n_sources: usize,
    /// Board time (us) of the last forced chunk end.
    last_flush_us: Option<u64>,
    /// Messages written.
    pub messages: u64,
    /// The message being encoded (reused).
    buf: Vec<u8>,
}

fn mcap_err(path: &Path, e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(format!("{}: MCAP: {e}", path.display()))
}

impl McapOut {
    /// Creates `path` (replacing a file there), ROS 2 profile, zstd chunks.
    pub fn create(
        path: &Path,
        settings: &McapSettings,
        n_sources: usize,
        attitude: bool,
    ) -> std::io::Result<McapOut> {
        let file = File::create(path)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("vgyro ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(settings.chunk_size))
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(path, e))?;
        let imu_schema = w
            .add_schema("sensor_msgs/msg/Imu", "ros2msg", imu_schema().as_bytes())
            .map_err(|e| mcap_err(path, e))?;
        let average_schema = w
            .add_schema(
                "geometry_msgs/msg/Vector3Stamped",
                "ros2msg",
                vector3_stamped_schema().as_bytes(),
            )
            .map_err(|e| mcap_err(path, e))?;
        Ok(McapOut {
            path: path.to_path_buf(),
            w,
            settings: settings.clone(),
            attitude,
            imu_schema,
            average_schema,
            boards: BTreeMap::new(),
            n_sources,
            last_flush_us: None,
            messages: 0,
            buf: Vec::with_capacity(512),
        })
    }

    /// The topic of `name` for board `source`.
    pub fn topic(prefix: &str, n_sources: usize, source: u8, name: &str) -> String {
        if n_sources > 1 {
            format!("{prefix}/board{source}/{name}")
        } else {
            format!("{prefix}/{name}")
        }
    }

    fn board(&mut self, source: u8) -> std::io::Result<&mut Board> {
        if !self.boards.contains_key(&source) {
            let none = BTreeMap::new();
            let p = &self.settings.topic_prefix;
            let imu_topic = Self::topic(p, self.n_sources, source, "imu");
            let avg_topic = Self::topic(p, self.n_sources, source, "average");
            let imu = self
                .w
                .add_channel(self.imu_schema, &imu_topic, "cdr", &none)
                .map_err(|e| mcap_err(&self.path, e))?;
            let average = self
                .w
                .add_channel(self.average_schema, &avg_topic, "cdr", &none)
                .map_err(|e| mcap_err(&self.path, e))?;
            self.boards.insert(
                source,
                Board {
                    imu,
                    average,
                    anchor: None,
                    seq: 0,
                },
            );
        }
        Ok(self.boards.get_mut(&source).expect("inserted above"))
    }

    /// Writes the messages of one row.
    pub fn write(&mut self, r: &EstimateRow) -> std::io::Result<()> {
        let b = self.board(r.source)?;
        let (t0_us, wall0_ns) = *b
            .anchor
            .get_or_insert_with(|| (r.t_board_us, crate::outputs::udp::host_unix_ns(r.host_ns)));
        let stamp = wall0_ns + r.t_board_us.saturating_sub(t0_us) * 1000;
        let (imu, average, sequence) = (b.imu, b.average, b.seq);
        b.seq = b.seq.wrapping_add(1);
        for channel_id in [imu, average] {
            if channel_id == imu {
                imu_message(
                    &mut self.buf,
                    r,
                    stamp,
                    &self.settings.frame_id,
                    self.attitude,
                );
            } else {
                average_message(&mut self.buf, r, stamp, &self.settings.frame_id);
            }
            let header = ::mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time: stamp,
                publish_time: stamp,
            };
            self.w
                .write_to_known_channel(&header, &self.buf)
                .map_err(|e| mcap_err(&self.path, e))?;
            self.messages += 1;
        }
        let period_us = (self.settings.flush_period_s * 1e6) as u64;
        match self.last_flush_us {
            None => self.last_flush_us = Some(r.t_board_us),
            Some(t) if r.t_board_us.saturating_sub(t) >= period_us => {
                self.w.flush().map_err(|e| mcap_err(&self.path, e))?;
                self.last_flush_us = Some(r.t_board_us);
            }
            Some(_) => {}
        }
        Ok(())
    }

    /// Writes the last chunk, the summary and the footer.
    pub fn finish(mut self) -> std::io::Result<u64> {
        self.w.finish().map_err(|e| mcap_err(&self.path, e))?;
        let mut inner = self.w.into_inner();
        std::io::Write::flush(&mut inner).map_err(|e| mcap_err(&self.path, e))?;
        Ok(self.messages)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::estimators::Estimates;

    fn row() -> EstimateRow {
        let mut est = Estimates::NAN;
        est.fused = [0.1, -0.2, 0.3];
        est.fused_std = [0.01, 0.02, 0.03];
        EstimateRow {
            source: 0,
            t_s: 0.0,
            t_board_us: 5_000,
            host_ns: 1,
            seq: 0,
            average: [0.11, -0.21, 0.31],
            est,
            accel: [0.0, 0.0, 9.81],
            n_valid: 3,
            gap: false,
            emitted_ns: 2,
        }
    }

    #[test]
    fn the_imu_message_reads_back_with_the_import_s_cdr_reader() {
        let r = row();
        let mut m = Vec::new();
        imu_message(&mut m, &r, 1_700_000_000_123_456_789, "vgyro", false);
        let back = crate::import::cdr::decode_imu(&m).expect("decodes");
        assert_eq!(back.stamp_sec, 1_700_000_000);
        assert_eq!(back.stamp_nanosec, 123_456_789);
        assert_eq!(back.frame_id, "vgyro");
        assert_eq!(back.angular_velocity, r.est.fused);
        assert_eq!(back.linear_acceleration, r.accel);
    }

    #[test]
    fn bad_keys_name_themselves() {
        let raw: McapConfigRaw = toml::from_str("topic_prefix = \"vgyro/\"").expect("toml");
        let e = raw.validate("mcap").expect_err("no leading /");
        assert_eq!(e.key, "mcap.topic_prefix");
        let raw: McapConfigRaw = toml::from_str("chunk_size_kib = 1").expect("toml");
        assert_eq!(
            raw.validate("mcap").expect_err("tiny").key,
            "mcap.chunk_size_kib"
        );
        let raw: McapConfigRaw = toml::from_str("flush_period_s = 0.0").expect("toml");
        assert_eq!(
            raw.validate("mcap").expect_err("zero").key,
            "mcap.flush_period_s"
        );
        let ok: McapConfigRaw = toml::from_str("").expect("toml");
        assert_eq!(
            ok.validate("mcap").expect("defaults"),
            McapSettings::default()
        );
    }
}
