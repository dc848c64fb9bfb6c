//! MCAP recording of the daemon's estimates (`--mcap OUT.mcap` on `run` and `replay`,
//! `[mcap]` in the config), in the ROS 2 profile: `ros2msg` schemas and CDR messages, so
//! the file opens in Foxglove, PlotJuggler and `ros2 bag play` as it is, and `vgyro import
//! --mcap` reads it back.
//!
//! Topics (the prefix is `[mcap] topic_prefix`, default `/vgyro`; one set per board when a
//! run reads several, under `<prefix>/board<k>`): `<prefix>/imu` (`sensor_msgs/msg/Imu`),
//! `<prefix>/average` and, with `raw_gyros` (default on), `<prefix>/gyro<i>`
//! (`geometry_msgs/msg/Vector3Stamped`), and `<prefix>/health`
//! (`diagnostic_msgs/msg/DiagnosticArray`, one per board second of the first board, its
//! stamp that second's last sample's). What each field holds, the stamps and the CDR are
//! [`crate::outputs::ros2_msgs`], shared with the DDS publisher. MCAP `log_time` and
//! `publish_time` are the stamp.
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
use crate::daemon::rows::{EstimateRow, GyroRow};
use crate::outputs::ros2_msgs::{self as msgs, HealthExtra, ImuRate, StampClock};
use crate::outputs::telemetry::HealthTracker;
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
    raw_gyros: Option<bool>,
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
    /// Record `<prefix>/gyro<i>` per gyro.
    pub raw_gyros: bool,
}

impl Default for McapSettings {
    fn default() -> Self {
        McapSettings {
            path: None,
            topic_prefix: "/vgyro".into(),
            frame_id: "vgyro".into(),
            chunk_size: 1 << 20,
            flush_period_s: 1.0,
            raw_gyros: true,
        }
    }
}

impl McapConfigRaw {
    /// The validated settings; errors name the key under `prefix.`.
    pub fn validate(&self, prefix: &str) -> Result<McapSettings, KeyError> {
        let d = McapSettings::default();
        let key = |k: &str| format!("{prefix}.{k}");
        let topic_prefix =
            msgs::check_topic_prefix(&key("topic_prefix"), self.topic_prefix.as_deref())?;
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
            raw_gyros: self.raw_gyros.unwrap_or(d.raw_gyros),
        })
    }
}

// ------------------------------------------------------------------ the writer

/// Per board: its channels and its stamps.
struct Board {
    imu: u16,
    average: u16,
    gyros: BTreeMap<usize, u16>,
    clock: StampClock,
    seq: u32,
    /// Stamp and sequence number of its latest row (its gyros and the health take them).
    last: Option<(u64, u32)>,
}

/// The recording, written on the output thread.
pub struct McapOut {
    path: PathBuf,
    w: mcap::Writer<BufWriter<File>>,
    settings: McapSettings,
    attitude: bool,
    imu_schema: u16,
    vector3_schema: u16,
    health_channel: u16,
    health: Option<HealthTracker>,
    boards: BTreeMap<u8, Board>,
    /// The board of the latest row, and whether it had an attitude.
    last_source: Option<u8>,
    last_attitude: bool,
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
    /// Creates `path` (replacing a file there), ROS 2 profile, zstd chunks. `health` gives
    /// the counters of the `<prefix>/health` messages (none without it).
    pub fn create(
        path: &Path,
        settings: &McapSettings,
        n_sources: usize,
        attitude: bool,
        health: Option<HealthTracker>,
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
        let mut schema = |t: &msgs::MsgType| {
            w.add_schema(t.ros, "ros2msg", (t.schema)().as_bytes())
                .map_err(|e| mcap_err(path, e))
        };
        let imu_schema = schema(&msgs::IMU)?;
        let vector3_schema = schema(&msgs::VECTOR3_STAMPED)?;
        let health_schema = schema(&msgs::DIAGNOSTIC_ARRAY)?;
        let health_channel = w
            .add_channel(
                health_schema,
                &format!("{}/health", settings.topic_prefix),
                "cdr",
                &BTreeMap::new(),
            )
            .map_err(|e| mcap_err(path, e))?;
        Ok(McapOut {
            path: path.to_path_buf(),
            w,
            settings: settings.clone(),
            attitude,
            imu_schema,
            vector3_schema,
            health_channel,
            health,
            boards: BTreeMap::new(),
            last_source: None,
            last_attitude: false,
            n_sources,
            last_flush_us: None,
            messages: 0,
            buf: Vec::with_capacity(512),
        })
    }

    fn channel(&mut self, schema: u16, source: u8, name: &str) -> std::io::Result<u16> {
        let topic = msgs::topic(&self.settings.topic_prefix, self.n_sources, source, name);
        self.w
            .add_channel(schema, &topic, "cdr", &BTreeMap::new())
            .map_err(|e| mcap_err(&self.path, e))
    }

    fn board(&mut self, source: u8) -> std::io::Result<&mut Board> {
        if !self.boards.contains_key(&source) {
            let imu = self.channel(self.imu_schema, source, "imu")?;
            let average = self.channel(self.vector3_schema, source, "average")?;
            self.boards.insert(
                source,
                Board {
                    imu,
                    average,
                    gyros: BTreeMap::new(),
                    clock: StampClock::default(),
                    seq: 0,
                    last: None,
                },
            );
        }
        Ok(self.boards.get_mut(&source).expect("inserted above"))
    }

    /// Writes `self.buf` on `channel_id`.
    fn put(&mut self, channel_id: u16, sequence: u32, stamp: u64) -> std::io::Result<()> {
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
        Ok(())
    }

    /// Writes the messages of one row.
    pub fn write(&mut self, r: &EstimateRow) -> std::io::Result<()> {
        let b = self.board(r.source)?;
        let stamp = b.clock.stamp(r.t_board_us, r.host_ns);
        let (imu, average, sequence) = (b.imu, b.average, b.seq);
        b.seq = b.seq.wrapping_add(1);
        b.last = Some((stamp, sequence));
        self.last_source = Some(r.source);
        self.last_attitude = r.est.att.q.iter().all(|v| v.is_finite());
        let frame_id = &self.settings.frame_id;
        msgs::imu_message(&mut self.buf, r, stamp, frame_id, ImuRate::Corrected);
        self.put(imu, sequence, stamp)?;
        msgs::vector3_stamped(&mut self.buf, &r.average, stamp, &self.settings.frame_id);
        self.put(average, sequence, stamp)?;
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

    /// Writes the gyros of the row written last (`raw_gyros`), with its stamp.
    pub fn write_gyros(&mut self, g: &GyroRow) -> std::io::Result<()> {
        if !self.settings.raw_gyros {
            return Ok(());
        }
        let Some(source) = self.last_source else {
            return Ok(());
        };
        let Some((stamp, sequence)) = self.boards.get(&source).and_then(|b| b.last) else {
            return Ok(());
        };
        for (i, v) in msgs::valid_gyros(g) {
            let known = self
                .boards
                .get(&source)
                .and_then(|b| b.gyros.get(&i).copied());
            let ch = match known {
                Some(c) => c,
                None => {
                    let c = self.channel(self.vector3_schema, source, &format!("gyro{i}"))?;
                    self.board(source)?.gyros.insert(i, c);
                    c
                }
            };
            msgs::vector3_stamped(&mut self.buf, v, stamp, &self.settings.frame_id);
            self.put(ch, sequence, stamp)?;
        }
        Ok(())
    }

    /// A board second of `source` closed: the health message, once per second of the
    /// first board (`visual_drops`: the viewer feed's drops so far).
    pub fn write_second(&mut self, source: u8, visual_drops: u64) -> std::io::Result<()> {
        let first = self.boards.keys().next().copied();
        let Some(tracker) = self.health.as_mut() else {
            return Ok(());
        };
        let Some((stamp, sequence)) = self.boards.get(&source).and_then(|b| b.last) else {
            return Ok(());
        };
        if first != Some(source) {
            return Ok(());
        }
        let snap = tracker.snapshot(crate::daemon::frame::host_now_ns(), visual_drops);
        let extra = HealthExtra {
            outputs: &[],
            attitude: self.attitude.then_some(self.last_attitude),
            no_visual: false,
        };
        msgs::diagnostic_array(&mut self.buf, &snap, &extra, stamp, &self.settings.frame_id);
        self.put(self.health_channel, sequence, stamp)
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
