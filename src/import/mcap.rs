//! ROS 2 bags in MCAP storage: the messages of the chosen `sensor_msgs/msg/Imu` topics
//! (one unit per topic, in the order given) into [`UnitSeries`], read with the `mcap`
//! crate and decoded by [`super::cdr`]. Time is the message's `header.stamp`; all topics
//! share the bag's clock, counted from the first stamp of the first topic (kept as
//! integer nanoseconds, so epoch stamps lose no precision). The magnetometer is a
//! separate ROS message (`sensor_msgs/msg/MagneticField`) and is not read.
//!
//! A message that does not decode is an error (it names the topic and the message's
//! index on it); a message with a non-finite value, or a stamp not after the previous
//! one, is a bad row like a CSV's (warned, or an error under `--strict`).

use std::path::Path;

use super::cdr;
use super::error::ImportError;
use super::series::{RowWarning, Sample, UnitSeries};

/// The schema the import reads.
pub const IMU_SCHEMA: &str = "sensor_msgs/msg/Imu";

/// What the reader learnt about the bag, for the metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BagInfo {
    /// Stamp of the first message of the first topic, ns since the epoch: time 0.
    pub epoch_ns: i128,
    /// Per topic: the frame_id of its first message.
    pub frame_ids: Vec<String>,
}

/// Reads `topics` from the MCAP bytes `buf`.
pub fn read(
    buf: &[u8],
    path: &Path,
    topics: &[String],
    strict: bool,
    warnings: &mut Vec<RowWarning>,
) -> Result<(Vec<UnitSeries>, BagInfo), ImportError> {
    let bag = path.display().to_string();
    let mut units: Vec<UnitSeries> = topics
        .iter()
        .map(|t| UnitSeries {
            label: format!("{bag} {t}"),
            has_accel: true,
            ..Default::default()
        })
        .collect();
    let mut stamps: Vec<Vec<i128>> = vec![Vec::new(); topics.len()];
    let mut accel_absent = vec![true; topics.len()];
    let mut info = BagInfo {
        epoch_ns: 0,
        frame_ids: vec![String::new(); topics.len()],
    };
    check_chunks(buf).map_err(|what| ImportError::Mcap {
        path: path.to_path_buf(),
        what,
    })?;
    let stream = mcap::MessageStream::new(buf).map_err(|e| ImportError::Mcap {
        path: path.to_path_buf(),
        what: e.to_string(),
    })?;
    let mut pending: Vec<Vec<(u64, cdr::Imu)>> = vec![Vec::new(); topics.len()];
    for m in stream {
        let m = m.map_err(|e| ImportError::Mcap {
            path: path.to_path_buf(),
            what: e.to_string(),
        })?;
        let Some(u) = topics.iter().position(|t| *t == m.channel.topic) else {
            continue;
        };
        let index = pending[u].len() as u64 + 1;
        let err = |what: String| ImportError::Message {
            path: path.to_path_buf(),
            topic: topics[u].clone(),
            index,
            what,
        };
        let schema = m.channel.schema.as_ref().map(|s| s.name.as_str());
        if schema != Some(IMU_SCHEMA) || m.channel.message_encoding != "cdr" {
            return Err(err(format!(
                "schema {schema:?}, encoding {:?}: expected {IMU_SCHEMA} in cdr",
                m.channel.message_encoding
            )));
        }
        let imu = cdr::decode_imu(&m.data).map_err(err)?;
        pending[u].push((index, imu));
    }
    for (u, t) in topics.iter().enumerate() {
        if pending[u].is_empty() {
            return Err(ImportError::Mcap {
                path: path.to_path_buf(),
                what: format!("no message on topic {t}"),
            });
        }
    }
    let ns = |m: &cdr::Imu| i128::from(m.stamp_sec) * 1_000_000_000 + i128::from(m.stamp_nanosec);
    info.epoch_ns = ns(&pending[0][0].1);
    for (u, msgs) in pending.into_iter().enumerate() {
        info.frame_ids[u] = msgs[0].1.frame_id.clone();
        let unit = &mut units[u];
        for (index, m) in msgs {
            unit.rows.lines += 1;
            unit.rows.rows += 1;
            let t = ns(&m);
            let finite = m
                .angular_velocity
                .iter()
                .chain(&m.linear_acceleration)
                .all(|v| v.is_finite());
            let problem = if !finite {
                Some(("bad", "a value is not finite".to_string()))
            } else if m.angular_velocity_absent {
                Some((
                    "bad",
                    "angular_velocity_covariance[0] = -1: no rate".to_string(),
                ))
            } else if stamps[u].last().is_some_and(|&p| t <= p) {
                Some((
                    "order",
                    "stamp does not come after the previous one".to_string(),
                ))
            } else {
                None
            };
            if let Some((kind, reason)) = problem {
                if strict {
                    return Err(ImportError::Message {
                        path: path.to_path_buf(),
                        topic: topics[u].clone(),
                        index,
                        what: format!("{reason} (--strict)"),
                    });
                }
                if kind == "bad" {
                    unit.rows.bad += 1;
                } else {
                    unit.rows.non_monotonic += 1;
                }
                warnings.push(RowWarning {
                    source: unit.label.clone(),
                    line: index,
                    reason,
                });
                continue;
            }
            accel_absent[u] &= m.linear_acceleration_absent;
            stamps[u].push(t);
            unit.samples.push(Sample {
                t_s: (t - info.epoch_ns) as f64 * 1e-9,
                gyro: m.angular_velocity,
                accel: Some(m.linear_acceleration),
                mag: None,
            });
        }
    }
    for (u, absent) in units.iter_mut().zip(accel_absent) {
        if absent {
            u.has_accel = false;
            u.samples.iter_mut().for_each(|s| s.accel = None);
        }
    }
    Ok((units, info))
}

/// The records of a chunk, inflated (at most `size` bytes; more, or fewer, is an error).
fn inflate(compression: &[u8], stored: &[u8], size: u64) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let size = usize::try_from(size).map_err(|_| "size beyond memory".to_string())?;
    let out = match compression {
        b"" => stored.to_vec(),
        b"zstd" => zstd::bulk::decompress(stored, size).map_err(|e| format!("zstd: {e}"))?,
        b"lz4" => {
            let mut out = Vec::with_capacity(size);
            lz4::Decoder::new(stored)
                .and_then(|d| d.take(size as u64 + 1).read_to_end(&mut out))
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => {
            return Err(format!(
                "compression {:?} is not read",
                String::from_utf8_lossy(other)
            ))
        }
    };
    if out.len() != size {
        return Err(format!(
            "{} bytes inflated where the chunk says {size}",
            out.len()
        ));
    }
    Ok(out)
}

/// Every record inside an inflated chunk fits in it (the reader reserves a record's
/// claimed length before it checks it against the chunk), and so do its fields
/// ([`check_fields`]).
fn check_inner_records(b: &[u8]) -> Result<(), String> {
    let mut at = 0usize;
    while at < b.len() {
        let len = b
            .get(at + 1..at + 9)
            .and_then(|x| x.try_into().ok())
            .map(u64::from_le_bytes)
            .ok_or_else(|| format!("inner record at {at}: header cut off"))?;
        let room = (b.len() - at - 9) as u64;
        if len > room {
            return Err(format!(
                "inner record at {at} claims {len} bytes, {room} are left in the chunk"
            ));
        }
        let content = &b[at + 9..at + 9 + len as usize];
        check_fields(b[at], content).map_err(|e| format!("inner record at {at}: {e}"))?;
        at += 9 + len as usize;
    }
    Ok(())
}

/// A field of an MCAP record, as the specification lays them out.
#[derive(Clone, Copy)]
enum Field {
    U8,
    U16,
    U32,
    U64,
    /// u32 length, then that many bytes (UTF-8).
    Str,
    /// u32 length, then that many bytes.
    Bytes32,
    /// u64 length, then that many bytes.
    Bytes64,
    /// u32 length in bytes, then (string, string) pairs.
    StrMap,
    /// u32 length in bytes, then fixed-size entries (an array or an integer map).
    Sized32,
}

/// The name and the fields of each record the reader parses (MCAP specification,
/// "Records"), up to the last one with a length; a Message's data and a Chunk's are not
/// here (the Chunk has its own check in [`check_chunks`], a Message's data is the rest of
/// the record).
fn layout(op: u8) -> (&'static str, &'static [Field]) {
    use Field::*;
    match op {
        0x01 => ("header", &[Str, Str]),
        0x02 => ("footer", &[U64, U64, U32]),
        0x03 => ("schema", &[U16, Str, Str, Bytes32]),
        0x04 => ("channel", &[U16, U16, Str, Str, StrMap]),
        0x05 => ("message", &[U16, U32, U64, U64]),
        0x07 => ("message index", &[U16, Sized32]),
        0x08 => (
            "chunk index",
            &[U64, U64, U64, U64, Sized32, U64, Str, U64, U64],
        ),
        0x09 => ("attachment", &[U64, U64, Str, Str, Bytes64, U32]),
        0x0A => ("attachment index", &[U64, U64, U64, U64, U64, Str, Str]),
        0x0B => (
            "statistics",
            &[U64, U16, U32, U32, U32, U32, U64, U64, Sized32],
        ),
        0x0C => ("metadata", &[Str, StrMap]),
        0x0D => ("metadata index", &[U64, U64, Str]),
        0x0E => ("summary offset", &[U8, U64, U64]),
        0x0F => ("data end", &[U32]),
        _ => ("unknown", &[]),
    }
}

/// Every field of a record fits in the record's own length: every string's, byte
/// array's and map's declared length, and every key and value inside a map within the
/// map's.
/// The reader (0.26) reserves a string's u32 length before it reads it, so a 50-byte
/// Header claiming a 3.1 GB profile string made it reserve 3.1 GB (fuzz target
/// `import_mcap`, `fuzz/corpus/import_mcap/regression-oversized-string`); and it slices
/// an Attachment's CRC from the record's end, so one without room for it would panic.
/// Trailing bytes after the last field are allowed (the specification lets records grow).
/// Returns what is wrong, with the field's offset in the record.
fn check_fields(op: u8, c: &[u8]) -> Result<(), String> {
    let (name, fields) = layout(op);
    let bad = |at: usize, what: String| format!("{name} record, byte {at}: {what}");
    // A length-prefixed run at `at` (prefix of `w` bytes) inside `c[..end]`: its end.
    let run = |at: usize, w: usize, end: usize, what: &str| -> Result<usize, String> {
        let len = match c[..end].get(at..at + w) {
            Some(b) if w == 4 => u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Some(b) => u64::from_le_bytes(b.try_into().map_err(|_| bad(at, "cut".into()))?),
            None => return Err(bad(at, format!("{what} length cut off"))),
        };
        let room = (end - at - w) as u64;
        if len > room {
            return Err(bad(
                at,
                format!("{what} of {len} bytes, {room} are left in the record"),
            ));
        }
        Ok(at + w + len as usize)
    };
    let mut at = 0usize;
    for f in fields {
        let fixed = match f {
            Field::U8 => Some(1),
            Field::U16 => Some(2),
            Field::U32 => Some(4),
            Field::U64 => Some(8),
            _ => None,
        };
        at = match (fixed, f) {
            (Some(w), _) if at + w <= c.len() => at + w,
            (Some(_), _) => return Err(bad(at, "record too short for its fields".into())),
            (None, Field::Str) => run(at, 4, c.len(), "string")?,
            (None, Field::Bytes32) | (None, Field::Sized32) => run(at, 4, c.len(), "array")?,
            (None, Field::Bytes64) => run(at, 8, c.len(), "byte array")?,
            (None, _) => {
                let end = run(at, 4, c.len(), "map")?;
                // The reader takes a key and then its value while the map has bytes left,
                // so a value past the map's end is read too: both must be inside.
                let mut k = at + 4;
                while k < end {
                    k = run(k, 4, end, "key in a map")?;
                    k = run(k, 4, end, "value in a map")?;
                }
                end
            }
        };
    }
    Ok(())
}

/// Largest chunk the reader may be asked to inflate, bytes.
const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// Largest compression ratio believed (zstd on IMU messages gives 3-10).
const MAX_CHUNK_RATIO: u64 = 2000;

/// Checks every top-level record before the `mcap` reader sees it: a Chunk's claimed
/// `uncompressed_size` and, inflated here once, the length and fields of every record
/// inside it; every other record's fields ([`check_fields`]).
/// The reader (0.26, and 0.25 before it) reserves a record's claimed length before it
/// checks it against the chunk, so a malformed bag claiming exabytes aborted the process
/// with "memory allocation failed" instead of failing (found by the `import_mcap` fuzz
/// target, `fuzz/corpus/import_mcap/regression-huge-chunk`). Each chunk is inflated
/// twice (here and in the reader): a batch import can afford it. Record framing from the
/// MCAP specification: magic, then `opcode u8, length u64 LE, content`; a Chunk (0x06)
/// holds start and end times (u64, u64), `uncompressed_size` u64, a CRC u32, the
/// compression (u32-prefixed string) and the records (u64-prefixed bytes). Anything else
/// is left to the reader. Returns what is wrong, with the byte offset.
fn check_chunks(buf: &[u8]) -> Result<(), String> {
    const MAGIC_LEN: usize = 8;
    const CHUNK: u8 = 0x06;
    let u64_at = |b: &[u8], i: usize| -> Option<u64> {
        Some(u64::from_le_bytes(b.get(i..i + 8)?.try_into().ok()?))
    };
    let u32_at = |b: &[u8], i: usize| -> Option<u32> {
        Some(u32::from_le_bytes(b.get(i..i + 4)?.try_into().ok()?))
    };
    let mut at = MAGIC_LEN;
    while at + 9 <= buf.len() {
        let op = buf[at];
        let Some(len) = u64_at(buf, at + 1) else {
            break;
        };
        let start = at + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| start.checked_add(l)) else {
            return Err(format!(
                "byte offset {at}: record length {len} past the end"
            ));
        };
        let cut = end > buf.len();
        if cut && op != CHUNK {
            // A cut-off last record: the reader reports it.
            break;
        }
        if op != CHUNK {
            check_fields(op, &buf[start..end]).map_err(|e| format!("byte offset {at}: {e}"))?;
        } else {
            // A chunk cut off by the end of the file is checked on what is there (the
            // reader would trust its claimed sizes all the same).
            let c = &buf[start..end.min(buf.len())];
            let bad = |what: &str| format!("byte offset {at}: chunk record: {what}");
            let size = u64_at(c, 16).ok_or_else(|| bad("too short"))?;
            let clen = u32_at(c, 28).ok_or_else(|| bad("too short"))? as usize;
            let rec_at = 32usize
                .checked_add(clen)
                .ok_or_else(|| bad("bad compression"))?;
            let compression = c
                .get(32..rec_at)
                .ok_or_else(|| bad("compression past the end"))?;
            let rlen = u64_at(c, rec_at).ok_or_else(|| bad("records length missing"))?;
            if rlen > (c.len() - rec_at - 8) as u64 {
                return Err(bad("records past the end"));
            }
            let plausible = if compression.is_empty() {
                size == rlen
            } else {
                size <= MAX_CHUNK_BYTES && size <= rlen.saturating_mul(MAX_CHUNK_RATIO) + (16 << 20)
            };
            if !plausible {
                return Err(bad(&format!(
                    "uncompressed size {size} bytes for {rlen} stored bytes is not plausible"
                )));
            }
            // (`rlen` fits in what is there: checked above, cut record or not.)
            let stored = &c[rec_at + 8..rec_at + 8 + rlen as usize];
            let inner = inflate(compression, stored, size).map_err(|e| bad(&e))?;
            check_inner_records(&inner).map_err(|e| bad(&e))?;
        }
        if cut {
            break;
        }
        at = end;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAGIC: &[u8] = b"\x89MCAP0\r\n";

    fn record(op: u8, content: &[u8]) -> Vec<u8> {
        let mut r = vec![op];
        r.extend_from_slice(&(content.len() as u64).to_le_bytes());
        r.extend_from_slice(content);
        r
    }

    fn string(s: &[u8]) -> Vec<u8> {
        let mut r = (s.len() as u32).to_le_bytes().to_vec();
        r.extend_from_slice(s);
        r
    }

    fn bag(records: &[Vec<u8>]) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        for r in records {
            b.extend_from_slice(r);
        }
        b
    }

    fn header() -> Vec<u8> {
        record(0x01, &[string(b"ros2"), string(b"test")].concat())
    }

    #[test]
    fn the_fuzz_input_with_a_3_gb_string_is_refused_before_the_reader() {
        let buf = include_bytes!("../../fuzz/corpus/import_mcap/regression-oversized-string");
        let e = check_chunks(buf).expect_err("oversized string accepted");
        assert!(
            e.contains("byte offset 8: header record, byte 0: string of 3120249860 bytes"),
            "{e}"
        );
        let mut w = Vec::new();
        let e = read(buf, Path::new("x.mcap"), &["/imu".into()], false, &mut w)
            .expect_err("read accepted it");
        assert!(e.to_string().contains("x.mcap") && e.to_string().contains("3120249860"));
    }

    #[test]
    fn well_formed_records_pass_and_trailing_bytes_are_allowed() {
        let mut channel = 1u16.to_le_bytes().to_vec();
        channel.extend_from_slice(&1u16.to_le_bytes());
        channel.extend(string(b"/imu"));
        channel.extend(string(b"cdr"));
        let map = [string(b"k"), string(b"v")].concat();
        channel.extend(string(&map));
        channel.extend_from_slice(b"future");
        assert_eq!(
            check_chunks(&bag(&[header(), record(0x04, &channel)])),
            Ok(())
        );
    }

    #[test]
    fn a_string_in_a_map_longer_than_the_map_is_refused() {
        let mut channel = vec![0u8; 4];
        channel.extend(string(b"/imu"));
        channel.extend(string(b"cdr"));
        // The map says 9 bytes, its key says 6 (the record has room, the map not).
        let mut map = 9u32.to_le_bytes().to_vec();
        map.extend(string(b"k"));
        map.extend_from_slice(&6u32.to_le_bytes());
        map.extend_from_slice(b"v12345");
        channel.extend(map);
        let e = check_chunks(&bag(&[header(), record(0x04, &channel)])).unwrap_err();
        assert!(
            e.contains("channel record") && e.contains("value in a map of 6 bytes, 0"),
            "{e}"
        );
    }

    #[test]
    fn a_map_whose_last_key_has_no_value_inside_it_is_refused() {
        // The second fuzz finding on this check: a Channel whose 4-byte metadata map holds
        // one empty key; the reader then takes the value's length from the bytes after the
        // map (2.4 GB) and reserved it.
        let buf = include_bytes!("../../fuzz/corpus/import_mcap/regression-map-value-past-map");
        let e = check_chunks(buf).expect_err("map accepted");
        assert!(
            e.contains("byte offset 70: channel record, byte 52: value in a map length cut off"),
            "{e}"
        );
    }

    #[test]
    fn an_attachment_without_room_for_its_crc_is_refused() {
        let mut a = vec![0u8; 16];
        a.extend(string(b"n"));
        a.extend(string(b"m"));
        a.extend_from_slice(&2u64.to_le_bytes());
        a.extend_from_slice(b"ab\0");
        let e = check_chunks(&bag(&[header(), record(0x09, &a)])).unwrap_err();
        assert!(
            e.contains("attachment record") && e.contains("too short"),
            "{e}"
        );
    }

    #[test]
    fn a_string_inside_a_chunk_is_checked_too() {
        let mut bad = vec![0u8; 2];
        bad.extend_from_slice(&u32::MAX.to_le_bytes());
        let inner = record(0x03, &bad);
        let mut chunk = vec![0u8; 16];
        chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        chunk.extend_from_slice(&0u32.to_le_bytes());
        chunk.extend(string(b""));
        chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        chunk.extend(&inner);
        let e = check_chunks(&bag(&[header(), record(0x06, &chunk)])).unwrap_err();
        assert!(
            e.contains(
                "chunk record: inner record at 0: schema record, byte 2: string of 4294967295"
            ),
            "{e}"
        );
    }
}
