//! The ROS 2 messages of the daemon's estimates, encoded once for both the MCAP recording
//! ([`crate::outputs::mcap`]) and the DDS publisher (`crate::outputs::ros2`, the `ros2`
//! feature): what goes in each field, the stamps, and the CDR bytes.
//!
//! Messages (topic names under a prefix, default `/vgyro`; `<prefix>/board<k>/...` when a
//! run reads several boards):
//!
//! - `imu`, `sensor_msgs/msg/Imu`: `angular_velocity` the Kalman virtual gyro, or (with
//!   `[attitude]` and `corrected` chosen, the default) the rate corrected by the attitude
//!   level's residual bias, the same choice as the replay CSV's `corrected_*`; its
//!   covariance the filter's own variance on the diagonal (`fused_*_std_rad_s` squared);
//!   `orientation` body -> ENU from the attitude level with its error covariance on the
//!   diagonal (rad^2), or `orientation_covariance[0] = -1` when there is none (the
//!   message definition's "not provided", REP 145); `linear_acceleration` the board's
//!   accelerometer, covariance unknown (all zero).
//! - `average`, `geometry_msgs/msg/Vector3Stamped`: the plain average of the valid gyros.
//! - `gyro<i>`, `geometry_msgs/msg/Vector3Stamped`: gyro `i` (0-based) as measured, turned
//!   into the body frame by its mounting, rad/s, for people who fuse downstream. One
//!   standard message per gyro rather than one array: no ROS message holds an array of
//!   stamped vectors, a custom type would need its package built on every subscriber,
//!   and `ros2 topic echo`, PlotJuggler and Foxglove read `Vector3Stamped` as they are. A
//!   sample in which gyro `i` was invalid (saturated, non-finite) publishes nothing on
//!   `gyro<i>`, so a subscriber sees the gap.
//! - `health` (one topic per run, not per board), `diagnostic_msgs/msg/DiagnosticArray`:
//!   three statuses, `vgyro: input` (frames, CRC and decode errors, rejected bytes,
//!   sequence gaps, ring drops, disconnects), `vgyro: outputs` (the drops of every output)
//!   and `vgyro: filter` (board gaps and resets, invalid samples, retunes, the virtual
//!   gyro's bandwidth and DC gain, the step time, whether the attitude level has an
//!   estimate); each counter a `KeyValue`, cumulative over the run.
//!
//! Stamps: the board clock mapped to host time ([`StampClock`]). The first sample of a
//! board takes the host's wall-clock time at which its frame was received; every later one
//! adds the board time elapsed since (the board's own clock, unwrapped, so the spacing of
//! the stamps is the board's and not the host's jitter; over a long run the stamps drift
//! from the host clock by the board oscillator's error, tens of ppm for a crystal). In a
//! replay the first stamp is the replay's start.
//!
//! CDR (OMG DDS-XTypes 1.3, section 7.4.3, plain CDR, little endian, as rmw writes it): a
//! 4-byte encapsulation header `00 01 00 00`, primitives aligned to their size from the
//! byte after it, strings as a u32 length that counts the NUL, sequences as a u32 count.
//! The reader of the same layout is `crate::import::cdr`.

use crate::config::key::KeyError;
use crate::daemon::rows::{EstimateRow, GyroRow};
use crate::outputs::telemetry::HealthSnapshot;

// ------------------------------------------------------------------ CDR encoding

/// A little-endian plain-CDR message under construction, in a buffer the caller reuses
/// for every message (no allocation per row once it has grown).
pub struct Cdr<'a>(&'a mut Vec<u8>);

impl<'a> Cdr<'a> {
    pub fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        Cdr(buf)
    }
    /// Pads to a multiple of `n` counted from the byte after the encapsulation header.
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn u8(&mut self, v: u8) {
        self.0.push(v);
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

// ------------------------------------------------------------------ stamps

/// Maps one board's clock to host wall-clock time (see the module doc).
#[derive(Clone, Copy, Debug, Default)]
pub struct StampClock {
    /// (board time us, host wall-clock ns) of the board's first sample.
    anchor: Option<(u64, u64)>,
}

impl StampClock {
    /// The stamp of a sample, ns since the UNIX epoch.
    pub fn stamp(&mut self, t_board_us: u64, host_ns: u64) -> u64 {
        let (t0_us, wall0_ns) = *self
            .anchor
            .get_or_insert_with(|| (t_board_us, crate::outputs::udp::host_unix_ns(host_ns)));
        wall0_ns + t_board_us.saturating_sub(t0_us) * 1000
    }
}

/// The name of `name` for board `source` under `prefix`.
pub fn topic(prefix: &str, n_sources: usize, source: u8, name: &str) -> String {
    if n_sources > 1 {
        format!("{prefix}/board{source}/{name}")
    } else {
        format!("{prefix}/{name}")
    }
}

/// A topic prefix as `key` holds it (`None`: the default `/vgyro`): a ROS 2 name.
pub fn check_topic_prefix(key: &str, value: Option<&str>) -> Result<String, KeyError> {
    let p = value.unwrap_or("/vgyro");
    let ok = p.starts_with('/')
        && p.len() >= 2
        && !p.ends_with('/')
        && !p.contains("//")
        && p.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
    if !ok {
        return Err(KeyError::new(
            key,
            format!(
                "`{p}`: a ROS 2 name such as /vgyro (starts with /, letters, digits, _ and /, \
                 no trailing /)"
            ),
        ));
    }
    Ok(p.to_string())
}

// ------------------------------------------------------------------ the messages

/// What `angular_velocity` of the Imu carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImuRate {
    /// The attitude level's corrected rate where it has one, else the virtual gyro.
    Corrected,
    /// The Kalman virtual gyro always.
    Fused,
}

/// The `sensor_msgs/msg/Imu` of one row into `buf` (see the module doc for the fields).
pub fn imu_message(
    buf: &mut Vec<u8>,
    r: &EstimateRow,
    stamp_ns: u64,
    frame_id: &str,
    rate: ImuRate,
) {
    let mut c = Cdr::new(buf);
    c.header(stamp_ns, frame_id);
    let a = &r.est.att;
    if a.q.iter().all(|v| v.is_finite()) {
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
    let w = if rate == ImuRate::Corrected && a.corrected.iter().all(|v| v.is_finite()) {
        a.corrected
    } else {
        r.est.fused
    };
    c.f64s(&w);
    let std = r.est.fused_std;
    let mut cov = [0.0; 9];
    for i in 0..3 {
        cov[4 * i] = std[i] * std[i];
    }
    if !w.iter().all(|v| v.is_finite()) {
        cov[0] = -1.0;
    }
    c.f64s(&cov);
    c.f64s(&r.accel);
    c.f64s(&[0.0; 9]);
}

/// A `geometry_msgs/msg/Vector3Stamped` into `buf`.
pub fn vector3_stamped(buf: &mut Vec<u8>, v: &[f64; 3], stamp_ns: u64, frame_id: &str) {
    let mut c = Cdr::new(buf);
    c.header(stamp_ns, frame_id);
    c.f64s(v);
}

/// The gyros of a sample that are valid, with their body-frame rates.
pub fn valid_gyros(g: &GyroRow) -> impl Iterator<Item = (usize, &[f64; 3])> {
    g.gyro_body[..usize::from(g.n_gyros)]
        .iter()
        .enumerate()
        .filter(move |(i, _)| g.valid_mask & (1 << i) != 0)
}

/// `diagnostic_msgs/DiagnosticStatus` levels.
const OK: u8 = 0;
const WARN: u8 = 1;
const STALE: u8 = 3;

/// The keys of [`HealthSnapshot`] in each status (the rest, `period_s` and `host_ns`, are
/// the period itself).
const INPUT_KEYS: &[&str] = &[
    "frames_per_s",
    "frames",
    "crc_errors",
    "decode_errors",
    "resyncs",
    "garbage_bytes",
    "seq_gaps",
    "ring_drops",
    "disconnects",
];
const OUTPUT_KEYS: &[&str] = &["output_drops", "visual_drops", "output_lag_p99_ms"];
const FILTER_KEYS: &[&str] = &[
    "gaps",
    "board_resets",
    "invalid_gyro_samples",
    "retunes",
    "bandwidth_hz",
    "dc_gain",
    "filter_step_p99_us",
];

/// What the health message says beside the snapshot.
pub struct HealthExtra<'a> {
    /// Extra output counters (`("ros2_drops", n)`), in the outputs status.
    pub outputs: &'a [(&'a str, u64)],
    /// The attitude level has an estimate (`None`: it does not run).
    pub attitude: Option<bool>,
    /// Leave `visual_drops` out (the DDS thread does not see the viewer feed).
    pub no_visual: bool,
}

/// The `diagnostic_msgs/msg/DiagnosticArray` of one health snapshot into `buf`.
pub fn diagnostic_array(
    buf: &mut Vec<u8>,
    s: &HealthSnapshot,
    extra: &HealthExtra,
    stamp_ns: u64,
    frame_id: &str,
) {
    let json = serde_json::to_value(s).unwrap_or_default();
    let value = |k: &str| match json.get(k) {
        Some(serde_json::Value::Number(n)) => n.to_string(),
        // NaN serialises as null.
        _ => "nan".to_string(),
    };
    let drops = s.ring_drops + s.output_drops + extra.outputs.iter().map(|(_, n)| n).sum::<u64>();
    let (in_level, in_msg) = if s.frames_per_s > 0.0 {
        (OK, format!("{:.1} frames/s", s.frames_per_s))
    } else {
        (STALE, "no frames in the last period".to_string())
    };
    let (out_level, out_msg) = if drops == 0 && (extra.no_visual || s.visual_drops == 0) {
        (OK, "no drops".to_string())
    } else {
        (WARN, format!("{} dropped", drops + s.visual_drops))
    };
    let running = s.bandwidth_hz.is_finite() && s.bandwidth_hz > 0.0;
    let (f_level, f_msg) = match (running, extra.attitude) {
        (true, Some(true)) | (true, None) => (OK, "running".to_string()),
        (true, Some(false)) => (WARN, "attitude level not initialised".to_string()),
        (false, _) => (
            WARN,
            "virtual gyro not running (identifying, or no [fusion])".to_string(),
        ),
    };
    let mut c = Cdr::new(buf);
    c.header(stamp_ns, frame_id);
    c.u32(3);
    let status =
        |c: &mut Cdr, level: u8, name: &str, msg: &str, keys: &[&str], more: &[(&str, String)]| {
            c.u8(level);
            c.string(name);
            c.string(msg);
            c.string(frame_id);
            let keys: Vec<&str> = keys
                .iter()
                .copied()
                .filter(|k| !(extra.no_visual && *k == "visual_drops"))
                .collect();
            c.u32((keys.len() + more.len()) as u32);
            for k in keys {
                c.string(k);
                c.string(&value(k));
            }
            for (k, v) in more {
                c.string(k);
                c.string(v);
            }
        };
    status(&mut c, in_level, "vgyro: input", &in_msg, INPUT_KEYS, &[]);
    let outs: Vec<(&str, String)> = extra
        .outputs
        .iter()
        .map(|(k, n)| (*k, n.to_string()))
        .collect();
    status(
        &mut c,
        out_level,
        "vgyro: outputs",
        &out_msg,
        OUTPUT_KEYS,
        &outs,
    );
    let att = match extra.attitude {
        None => "off",
        Some(true) => "estimating",
        Some(false) => "initialising",
    };
    status(
        &mut c,
        f_level,
        "vgyro: filter",
        &f_msg,
        FILTER_KEYS,
        &[("attitude", att.to_string())],
    );
}

// ------------------------------------------------------------------ type names and schemas

/// A message type: its ROS 2 name (`ros2msg` schema name in MCAP), its DDS type name
/// (rosidl's `pkg::msg::dds_::Name_`), and its `ros2msg` definition with dependencies.
pub struct MsgType {
    pub ros: &'static str,
    pub dds: &'static str,
    pub schema: fn() -> String,
}

pub const IMU: MsgType = MsgType {
    ros: "sensor_msgs/msg/Imu",
    dds: "sensor_msgs::msg::dds_::Imu_",
    schema: imu_schema,
};
pub const VECTOR3_STAMPED: MsgType = MsgType {
    ros: "geometry_msgs/msg/Vector3Stamped",
    dds: "geometry_msgs::msg::dds_::Vector3Stamped_",
    schema: vector3_stamped_schema,
};
pub const DIAGNOSTIC_ARRAY: MsgType = MsgType {
    ros: "diagnostic_msgs/msg/DiagnosticArray",
    dds: "diagnostic_msgs::msg::dds_::DiagnosticArray_",
    schema: diagnostic_array_schema,
};

const SEP: &str =
    "================================================================================\n";

const HEADER_DEF: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME_DEF: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const VECTOR3_DEF: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";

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

fn vector3_stamped_schema() -> String {
    format!(
        "std_msgs/Header header\ngeometry_msgs/Vector3 vector\n\
         {SEP}{HEADER_DEF}{SEP}{TIME_DEF}{SEP}{VECTOR3_DEF}"
    )
}

fn diagnostic_array_schema() -> String {
    format!(
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n\
         {SEP}{HEADER_DEF}{SEP}{TIME_DEF}{SEP}MSG: diagnostic_msgs/DiagnosticStatus\n\
         byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\n\
         string message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values\n\
         {SEP}MSG: diagnostic_msgs/KeyValue\nstring key\nstring value\n"
    )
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
        imu_message(
            &mut m,
            &r,
            1_700_000_000_123_456_789,
            "vgyro",
            ImuRate::Corrected,
        );
        let back = crate::import::cdr::decode_imu(&m).expect("decodes");
        assert_eq!(back.stamp_sec, 1_700_000_000);
        assert_eq!(back.stamp_nanosec, 123_456_789);
        assert_eq!(back.frame_id, "vgyro");
        // No attitude: the corrected choice falls back to the virtual gyro.
        assert_eq!(back.angular_velocity, r.est.fused);
        assert_eq!(back.linear_acceleration, r.accel);
    }

    #[test]
    fn stamps_follow_the_board_clock_from_the_first_sample() {
        let mut c = StampClock::default();
        let s0 = c.stamp(1_000, 5);
        assert_eq!(c.stamp(6_000, 999_999_999), s0 + 5_000_000);
        // A board time before the anchor does not go back.
        assert_eq!(c.stamp(0, 0), s0);
    }

    #[test]
    fn only_valid_gyros_are_listed() {
        let mut g = GyroRow {
            n_gyros: 3,
            valid_mask: 0b101,
            ..GyroRow::default()
        };
        g.gyro_body[2] = [1.0, 2.0, 3.0];
        let v: Vec<usize> = valid_gyros(&g).map(|(i, _)| i).collect();
        assert_eq!(v, vec![0, 2]);
    }
}
