//! Pure frame classification: what the bytes at a candidate sync position are.
//!
//! [`classify`] looks at a byte slice that starts at a `0xA5` and decides, from as few bytes
//! as possible, one of: need more bytes (and how many in total), not a sync word, a rejected
//! frame (and why), or a good frame (and its length). The checks run in the order SPEC.md
//! fixes, each as soon as its bytes are there: sync byte 2, version (byte 2), type (byte 3),
//! length against the set allowed for the type (before any payload byte is waited for),
//! CRC-32C, then the fields that only the payload tells (`n_gyros` must match the length). The streaming state machine lives in `decode.rs`.

use crate::crc::crc32c;
use crate::{
    Descriptor, ErrorKind, Frame, Sample, Status, CRC_LEN, DESCRIPTOR_FIXED_LEN, HEADER_LEN,
    MAX_GYROS, SAMPLE_FIXED_LEN, SYNC, TYPE_DESCRIPTOR, TYPE_SAMPLE, VERSION,
};

/// Outcome of looking at the bytes of one candidate frame.
#[derive(Debug)]
pub(crate) enum Step {
    /// Undecidable yet: the candidate needs this many bytes in total (from its sync byte).
    NeedMore(usize),
    /// The second byte is not `0x5A`: the `0xA5` is plain garbage (no error reported).
    NotSync,
    /// The candidate is rejected; resume the sync search at its second byte.
    Reject(ErrorKind),
    /// A good frame occupying the first `len` bytes.
    Frame(Frame, usize),
}

/// Payload length of a sample frame with `n` gyros: 26 + 6 n.
const fn sample_payload_len(n: usize) -> usize {
    SAMPLE_FIXED_LEN + 6 * n
}

/// Payload length of a descriptor frame with `n` gyros: 32 + 4 n.
const fn descriptor_payload_len(n: usize) -> usize {
    DESCRIPTOR_FIXED_LEN + 4 * n
}

/// Number of gyros a payload length implies for a frame type, or `None` if the length is
/// impossible for that type.
pub(crate) fn gyros_for_len(ty: u8, len: usize) -> Option<usize> {
    let (fixed, per) = match ty {
        TYPE_SAMPLE => (SAMPLE_FIXED_LEN, 6),
        TYPE_DESCRIPTOR => (DESCRIPTOR_FIXED_LEN, 4),
        _ => return None,
    };
    if len < fixed + per || len > fixed + per * MAX_GYROS || !(len - fixed).is_multiple_of(per) {
        return None;
    }
    Some((len - fixed) / per)
}

#[inline]
fn u16_at(p: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([p[i], p[i + 1]])
}

#[inline]
fn i16_at(p: &[u8], i: usize) -> i16 {
    i16::from_le_bytes([p[i], p[i + 1]])
}

#[inline]
fn u32_at(p: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]])
}

#[inline]
fn f32_at(p: &[u8], i: usize) -> f32 {
    f32::from_bits(u32_at(p, i))
}

/// Classifies the candidate frame at the start of `b`; the caller guarantees `b[0] == 0xA5`.
#[inline]
pub(crate) fn classify(b: &[u8]) -> Step {
    if b.len() < 2 {
        return Step::NeedMore(2);
    }
    if b[1] != SYNC[1] {
        return Step::NotSync;
    }
    // Version and type are judged as soon as their byte is there (SPEC.md section 8,
    // step 2: each step uses only the bytes it needs).
    if b.len() < 3 {
        return Step::NeedMore(3);
    }
    if b[2] != VERSION {
        return Step::Reject(ErrorKind::UnknownVersion);
    }
    if b.len() < 4 {
        return Step::NeedMore(4);
    }
    let ty = b[3];
    if ty != TYPE_SAMPLE && ty != TYPE_DESCRIPTOR {
        return Step::Reject(ErrorKind::UnknownType);
    }
    if b.len() < HEADER_LEN {
        return Step::NeedMore(HEADER_LEN);
    }
    let len = u16_at(b, 4) as usize;
    let Some(n) = gyros_for_len(ty, len) else {
        return Step::Reject(ErrorKind::BadLength);
    };
    let total = HEADER_LEN + len + CRC_LEN;
    if b.len() < total {
        return Step::NeedMore(total);
    }
    let body = &b[..HEADER_LEN + len];
    if crc32c(body) != u32_at(b, HEADER_LEN + len) {
        return Step::Reject(ErrorKind::Crc);
    }
    let p = &body[HEADER_LEN..];
    let frame = if ty == TYPE_SAMPLE {
        parse_sample(p, n).map(Frame::Sample)
    } else {
        parse_descriptor(p, n).map(Frame::Descriptor)
    };
    match frame {
        Some(f) => Step::Frame(f, total),
        None => Step::Reject(ErrorKind::BadField),
    }
}

/// Parses a sample payload of length 26 + 6 n; `None` if its `n_gyros` byte is not `n`.
fn parse_sample(p: &[u8], n: usize) -> Option<Sample> {
    debug_assert_eq!(p.len(), sample_payload_len(n));
    let n_gyros = p[6];
    if n_gyros as usize != n {
        return None;
    }
    let mut gyro = [[0i16; 3]; MAX_GYROS];
    for (i, g) in gyro.iter_mut().take(n).enumerate() {
        let o = SAMPLE_FIXED_LEN + 6 * i;
        *g = [i16_at(p, o), i16_at(p, o + 2), i16_at(p, o + 4)];
    }
    Some(Sample {
        seq: u16_at(p, 0),
        t_us: u32_at(p, 2),
        n_gyros,
        // p[7] is reserved and ignored.
        status: Status(u32_at(p, 8) & !Status::RESERVED_MASK),
        temp: i16_at(p, 12),
        accel: [i16_at(p, 14), i16_at(p, 16), i16_at(p, 18)],
        mag: [i16_at(p, 20), i16_at(p, 22), i16_at(p, 24)],
        gyro,
    })
}

/// Parses a descriptor payload of length 32 + 4 n; `None` if its `n_gyros` byte is not `n`.
fn parse_descriptor(p: &[u8], n: usize) -> Option<Descriptor> {
    debug_assert_eq!(p.len(), descriptor_payload_len(n));
    let n_gyros = p[0];
    if n_gyros as usize != n {
        return None;
    }
    let mut gyro_scale = [0f32; MAX_GYROS];
    for (i, g) in gyro_scale.iter_mut().take(n).enumerate() {
        *g = f32_at(p, DESCRIPTOR_FIXED_LEN + 4 * i);
    }
    Some(Descriptor {
        n_gyros,
        mag_divider: p[1],
        // p[2..4] is reserved and ignored.
        sample_rate_mhz: u32_at(p, 4),
        board_id: u32_at(p, 8),
        fw_version: (p[12], p[13], u16_at(p, 14)),
        accel_scale: f32_at(p, 16),
        mag_scale: f32_at(p, 20),
        temp_scale: f32_at(p, 24),
        temp_offset: f32_at(p, 28),
        gyro_scale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allowed_lengths_are_exactly_the_formula() {
        for len in 0..=u16::MAX as usize {
            let s = (1..=MAX_GYROS).find(|&n| sample_payload_len(n) == len);
            assert_eq!(gyros_for_len(TYPE_SAMPLE, len), s, "sample len {len}");
            let d = (1..=MAX_GYROS).find(|&n| descriptor_payload_len(n) == len);
            assert_eq!(
                gyros_for_len(TYPE_DESCRIPTOR, len),
                d,
                "descriptor len {len}"
            );
            assert_eq!(gyros_for_len(0x03, len), None);
        }
    }
}
