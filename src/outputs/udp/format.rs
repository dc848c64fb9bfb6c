//! The two UDP payloads (`protocol/SPEC.md`, "UDP output format"): the compact, versioned
//! binary datagram and the JSON object (or array batch) that PlotJuggler's UDP server reads
//! as it is. Pure: bytes in, bytes out; no sockets, no clocks.
//!
//! Binary, little endian: a 16-byte header (`"VGYU"`, version 1, header length, sample
//! length, datagram sequence, sample count) then `count` samples of [`SAMPLE_LEN`] bytes.
//! Rates are rad/s, variances (rad/s)^2, attitude error variances rad^2, acceleration
//! m/s^2, all `f32`; an absent field is NaN and its bit in `present` is clear.
//!
//! JSON: ROS `sensor_msgs/Imu` names and units (`angular_velocity` rad/s,
//! `linear_acceleration` m/s^2, row-major 3x3 covariances); an absent field is left out and
//! its covariance is `[-1, 0, ..., 0]` (Imu.msg: "element 0 = -1: not provided").
//! `timestamp` is the board time in seconds, the field to name in PlotJuggler's "use field
//! as timestamp".

use super::{Present, Status, UdpSample};
use serde::{Deserialize, Serialize};

/// First four bytes of every binary datagram.
pub const MAGIC: [u8; 4] = *b"VGYU";
/// Binary format version.
pub const VERSION: u8 = 1;
/// Header length, bytes (version 1).
pub const HEADER_LEN: usize = 16;
/// Sample length, bytes (version 1).
pub const SAMPLE_LEN: usize = 140;
/// Largest UDP payload over IPv4.
pub const MAX_DATAGRAM: usize = 65_507;

/// The header of a binary datagram.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    pub version: u8,
    /// Datagram sequence number, +1 per datagram sent (wraps).
    pub seq: u32,
    pub count: u16,
}

/// Why a datagram could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    #[error("datagram of {0} bytes is shorter than the header")]
    Short(usize),
    #[error("bad magic (not a vgyro binary datagram)")]
    Magic,
    #[error("unsupported version {0}")]
    Version(u8),
    #[error("header length {0} < 16")]
    HeaderLen(u8),
    #[error("sample length {0} < 140")]
    SampleLen(u16),
    #[error("length {got} bytes, header says {expected}")]
    Length { expected: usize, got: usize },
}

/// Why a JSON payload could not be decoded.
#[derive(Debug, thiserror::Error)]
#[error("JSON payload: {0}")]
pub struct JsonError(#[from] serde_json::Error);

/// Samples that fit in one binary datagram of at most `max_bytes`.
pub fn max_samples(max_bytes: usize) -> usize {
    max_bytes.saturating_sub(HEADER_LEN) / SAMPLE_LEN
}

/// The NaN sent for an absent field (quiet NaN `0x7fc0_0000`, so the bytes are exact).
pub const ABSENT_BITS: u32 = 0x7fc0_0000;

fn put_f32s(out: &mut Vec<u8>, v: &[f64]) {
    for x in v {
        let f = if x.is_nan() {
            f32::from_bits(ABSENT_BITS)
        } else {
            *x as f32
        };
        out.extend_from_slice(&f.to_le_bytes());
    }
}

/// The presence mask of `s`: a field is present when every component is finite as an
/// `f32` (so that the binary form carries no infinity either).
pub fn presence(s: &UdpSample) -> Present {
    let fin = |v: &[f64]| v.iter().all(|x| (*x as f32).is_finite());
    let mut p = Present::NONE;
    let fields: [(&[f64], Present); 8] = [
        (&s.fused, Present::FUSED_RATE),
        (&s.fused_var, Present::FUSED_VAR),
        (&s.average, Present::AVERAGE_RATE),
        (&s.corrected, Present::CORRECTED_RATE),
        (&s.quat, Present::QUATERNION),
        (&s.bias, Present::BIAS),
        (&s.att_cov, Present::ATTITUDE_COVARIANCE),
        (&s.accel, Present::LINEAR_ACCELERATION),
    ];
    for (v, bit) in fields {
        if fin(v) {
            p = p | bit;
        }
    }
    if s.host_unix_ns.is_some() {
        p = p | Present::HOST_TIME;
    }
    p
}

/// Appends one sample's 140 bytes (layout in `SPEC.md`).
pub fn encode_sample(out: &mut Vec<u8>, s: &UdpSample) {
    let p = presence(s);
    out.extend_from_slice(&s.t_board_us.to_le_bytes());
    out.extend_from_slice(&s.host_unix_ns.unwrap_or(0).to_le_bytes());
    out.extend_from_slice(&s.board_seq.to_le_bytes());
    out.push(s.source);
    out.push(s.n_valid);
    out.extend_from_slice(&p.0.to_le_bytes());
    out.extend_from_slice(&s.status.0.to_le_bytes());
    out.extend_from_slice(&s.attitude_flags.to_le_bytes());
    // Absent fields go out as NaN whatever the caller left in them.
    let nan_unless = |v: &[f64], bit: Present| -> Vec<f64> {
        if p.contains(bit) {
            v.to_vec()
        } else {
            vec![f64::NAN; v.len()]
        }
    };
    put_f32s(out, &nan_unless(&s.fused, Present::FUSED_RATE));
    put_f32s(out, &nan_unless(&s.fused_var, Present::FUSED_VAR));
    put_f32s(out, &nan_unless(&s.average, Present::AVERAGE_RATE));
    put_f32s(out, &nan_unless(&s.corrected, Present::CORRECTED_RATE));
    put_f32s(out, &nan_unless(&s.quat, Present::QUATERNION));
    put_f32s(out, &nan_unless(&s.bias, Present::BIAS));
    put_f32s(out, &nan_unless(&s.att_cov, Present::ATTITUDE_COVARIANCE));
    put_f32s(out, &nan_unless(&s.accel, Present::LINEAR_ACCELERATION));
}

/// Encodes one binary datagram: header then `samples` (the caller keeps the count within
/// [`max_samples`]`(MAX_DATAGRAM)` and `u16`).
pub fn encode_binary(seq: u32, samples: &[UdpSample], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.push(VERSION);
    out.push(HEADER_LEN as u8);
    out.extend_from_slice(&(SAMPLE_LEN as u16).to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&(samples.len().min(u16::MAX as usize) as u16).to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    for s in samples.iter().take(u16::MAX as usize) {
        encode_sample(out, s);
    }
}

/// A little-endian cursor over one sample's bytes (length checked by the caller).
struct Rd<'a>(&'a [u8], usize);

impl Rd<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&self.0[self.1..self.1 + N]);
        self.1 += N;
        a
    }
    /// A field of `N` f32s; absent (all NaN) unless its `present` bit is set and every
    /// component is finite (SPEC.md 12.2: a set bit over a non-finite value is a faulty
    /// sender's, and the field is taken as absent, the form the encoder would send).
    fn f32s<const N: usize>(&mut self, present: bool) -> [f64; N] {
        let mut v = [f64::NAN; N];
        for x in v.iter_mut() {
            *x = f64::from(f32::from_le_bytes(self.take()));
        }
        if present && v.iter().all(|x| x.is_finite()) {
            v
        } else {
            [f64::NAN; N]
        }
    }
}

fn decode_sample(b: &[u8]) -> UdpSample {
    let mut r = Rd(b, 0);
    let t_board_us = u64::from_le_bytes(r.take());
    let host = u64::from_le_bytes(r.take());
    let board_seq = u16::from_le_bytes(r.take());
    let [source] = r.take();
    let [n_valid] = r.take();
    let p = Present(u16::from_le_bytes(r.take()));
    let status = Status(u16::from_le_bytes(r.take()));
    let attitude_flags = u32::from_le_bytes(r.take());
    UdpSample {
        source,
        board_seq,
        n_valid,
        t_board_us,
        host_unix_ns: p.contains(Present::HOST_TIME).then_some(host),
        status,
        attitude_flags,
        fused: r.f32s(p.contains(Present::FUSED_RATE)),
        fused_var: r.f32s(p.contains(Present::FUSED_VAR)),
        average: r.f32s(p.contains(Present::AVERAGE_RATE)),
        corrected: r.f32s(p.contains(Present::CORRECTED_RATE)),
        quat: r.f32s(p.contains(Present::QUATERNION)),
        bias: r.f32s(p.contains(Present::BIAS)),
        att_cov: r.f32s(p.contains(Present::ATTITUDE_COVARIANCE)),
        accel: r.f32s(p.contains(Present::LINEAR_ACCELERATION)),
    }
}

/// Decodes one binary datagram. Longer header or sample lengths than version 1's (fields
/// appended by a later minor revision) are skipped, as `SPEC.md` requires.
pub fn decode_binary(d: &[u8]) -> Result<(Header, Vec<UdpSample>), DecodeError> {
    if d.len() < HEADER_LEN {
        return Err(DecodeError::Short(d.len()));
    }
    if d[0..4] != MAGIC {
        return Err(DecodeError::Magic);
    }
    if d[4] != VERSION {
        return Err(DecodeError::Version(d[4]));
    }
    let header_len = d[5];
    if usize::from(header_len) < HEADER_LEN {
        return Err(DecodeError::HeaderLen(header_len));
    }
    let sample_len = u16::from_le_bytes([d[6], d[7]]);
    if usize::from(sample_len) < SAMPLE_LEN {
        return Err(DecodeError::SampleLen(sample_len));
    }
    let seq = u32::from_le_bytes([d[8], d[9], d[10], d[11]]);
    let count = u16::from_le_bytes([d[12], d[13]]);
    let expected = usize::from(header_len) + usize::from(count) * usize::from(sample_len);
    if d.len() != expected {
        return Err(DecodeError::Length {
            expected,
            got: d.len(),
        });
    }
    let samples = d[usize::from(header_len)..]
        .chunks_exact(usize::from(sample_len))
        .map(decode_sample)
        .collect();
    Ok((
        Header {
            version: VERSION,
            seq,
            count,
        },
        samples,
    ))
}

/// `{x, y, z}` as ROS `geometry_msgs/Vector3`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `{w, x, y, z}` as ROS `geometry_msgs/Quaternion` (Hamilton, body -> ENU).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// One sample as a JSON object. Field names follow `sensor_msgs/Imu` where it has one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonSample {
    /// Board time, s: the PlotJuggler timestamp field.
    pub timestamp: f64,
    pub t_board_us: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host_unix_ns: Option<u64>,
    pub source: u8,
    pub seq: u16,
    pub n_valid: u8,
    pub gap: bool,
    pub status: u16,
    pub attitude_flags: u32,
    /// Virtual gyro rate, rad/s, body.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_velocity: Option<Vec3>,
    /// Row-major 3x3, (rad/s)^2; `[-1, 0, ...]` when absent.
    pub angular_velocity_covariance: [f64; 9],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<Quat>,
    /// Row-major 3x3 of the attitude error angle, rad^2, body axes; `[-1, 0, ...]` when absent.
    pub orientation_covariance: [f64; 9],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear_acceleration: Option<Vec3>,
    /// Row-major 3x3, (m/s^2)^2: never estimated, so `-1` in element 0 always, or `0`s
    /// ("unknown") when an acceleration is given.
    pub linear_acceleration_covariance: [f64; 9],
    /// Fused rate minus the attitude filter's bias estimate, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corrected_rate: Option<Vec3>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias: Option<Vec3>,
    /// Diagonal of the bias error covariance, (rad/s)^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias_variance: Option<Vec3>,
    /// Plain average of the valid gyros, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average_rate: Option<Vec3>,
}

const ABSENT_COV: [f64; 9] = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

fn diag(d: [f64; 3]) -> [f64; 9] {
    [d[0], 0.0, 0.0, 0.0, d[1], 0.0, 0.0, 0.0, d[2]]
}

fn v3(p: bool, v: &[f64]) -> Option<Vec3> {
    p.then(|| Vec3 {
        x: v[0],
        y: v[1],
        z: v[2],
    })
}

impl JsonSample {
    pub fn from_sample(s: &UdpSample) -> Self {
        let p = presence(s);
        let c = &s.att_cov;
        JsonSample {
            timestamp: s.t_board_us as f64 / 1e6,
            t_board_us: s.t_board_us,
            host_unix_ns: s.host_unix_ns,
            source: s.source,
            seq: s.board_seq,
            n_valid: s.n_valid,
            gap: s.status.contains(Status::GAP),
            status: s.status.0,
            attitude_flags: s.attitude_flags,
            angular_velocity: v3(p.contains(Present::FUSED_RATE), &s.fused),
            angular_velocity_covariance: if p.contains(Present::FUSED_VAR) {
                diag(s.fused_var)
            } else {
                ABSENT_COV
            },
            orientation: p.contains(Present::QUATERNION).then(|| Quat {
                w: s.quat[0],
                x: s.quat[1],
                y: s.quat[2],
                z: s.quat[3],
            }),
            orientation_covariance: if p.contains(Present::ATTITUDE_COVARIANCE) {
                diag([c[0], c[1], c[2]])
            } else {
                ABSENT_COV
            },
            linear_acceleration: v3(p.contains(Present::LINEAR_ACCELERATION), &s.accel),
            linear_acceleration_covariance: if p.contains(Present::LINEAR_ACCELERATION) {
                [0.0; 9]
            } else {
                ABSENT_COV
            },
            corrected_rate: v3(p.contains(Present::CORRECTED_RATE), &s.corrected),
            bias: v3(p.contains(Present::BIAS), &s.bias),
            bias_variance: v3(p.contains(Present::ATTITUDE_COVARIANCE), &c[3..6]),
            average_rate: v3(p.contains(Present::AVERAGE_RATE), &s.average),
        }
    }

    /// Back to the wire content (absent: NaN). The inverse of [`Self::from_sample`].
    pub fn to_sample(&self) -> UdpSample {
        let arr = |v: Option<Vec3>| v.map_or([f64::NAN; 3], |v| [v.x, v.y, v.z]);
        let cov_diag = |c: &[f64; 9]| {
            if c[0] == -1.0 {
                [f64::NAN; 3]
            } else {
                [c[0], c[4], c[8]]
            }
        };
        let o = cov_diag(&self.orientation_covariance);
        let b = arr(self.bias_variance);
        UdpSample {
            source: self.source,
            board_seq: self.seq,
            n_valid: self.n_valid,
            t_board_us: self.t_board_us,
            host_unix_ns: self.host_unix_ns,
            status: Status(self.status),
            attitude_flags: self.attitude_flags,
            fused: arr(self.angular_velocity),
            fused_var: cov_diag(&self.angular_velocity_covariance),
            average: arr(self.average_rate),
            corrected: arr(self.corrected_rate),
            quat: self
                .orientation
                .map_or([f64::NAN; 4], |q| [q.w, q.x, q.y, q.z]),
            bias: arr(self.bias),
            att_cov: [o[0], o[1], o[2], b[0], b[1], b[2]],
            accel: arr(self.linear_acceleration),
        }
    }
}

/// Encodes samples as JSON: one object when `batch` is false (exactly one sample
/// expected), a top-level array otherwise (PlotJuggler's batch form).
pub fn encode_json(samples: &[UdpSample], batch: bool, out: &mut Vec<u8>) {
    out.clear();
    let objs: Vec<JsonSample> = samples.iter().map(JsonSample::from_sample).collect();
    // Serialising plain structs of numbers into a Vec cannot fail (no maps with non-string
    // keys, no I/O); NaN never reaches here because absent fields are omitted.
    let r = match (batch, objs.as_slice()) {
        (false, [one]) => serde_json::to_writer(&mut *out, one),
        _ => serde_json::to_writer(&mut *out, &objs),
    };
    if r.is_err() {
        out.clear();
    }
}

/// Decodes a JSON payload: one object or an array of them.
pub fn decode_json(d: &[u8]) -> Result<Vec<UdpSample>, JsonError> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(Box<JsonSample>),
        Many(Vec<JsonSample>),
    }
    Ok(match serde_json::from_slice::<OneOrMany>(d)? {
        OneOrMany::One(s) => vec![s.to_sample()],
        OneOrMany::Many(v) => v.iter().map(JsonSample::to_sample).collect(),
    })
}

/// A decoded datagram of either format.
#[derive(Clone, Debug, PartialEq)]
pub enum Decoded {
    Binary(Header, Vec<UdpSample>),
    Json(Vec<UdpSample>),
}

/// Why a datagram of either format could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum AnyDecodeError {
    #[error(transparent)]
    Binary(#[from] DecodeError),
    #[error(transparent)]
    Json(#[from] JsonError),
}

/// Decodes either format: binary when it starts with [`MAGIC`], JSON otherwise.
pub fn decode_any(d: &[u8]) -> Result<Decoded, AnyDecodeError> {
    if d.starts_with(&MAGIC) {
        let (h, s) = decode_binary(d)?;
        Ok(Decoded::Binary(h, s))
    } else {
        Ok(Decoded::Json(decode_json(d)?))
    }
}
