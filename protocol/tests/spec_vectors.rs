//! Checks the byte-exact test vectors printed in `SPEC.md` (fenced blocks tagged
//! `vgyro-vector`, produced by the independent Python encoder `tools/spec_vectors.py`):
//! encoding the listed field values gives exactly the listed bytes, and decoding the bytes
//! gives exactly the listed fields (or the listed error).

mod common;

use common::{run_whole, Event};
use vgyro_protocol::{
    encode_descriptor, encode_sample, DecodeError, Descriptor, ErrorKind, Frame, Sample, Status,
    MAX_FRAME_LEN, MAX_GYROS,
};

struct Vector {
    fields: Vec<(String, String)>,
    frame: Vec<u8>,
}

impl Vector {
    fn get(&self, k: &str) -> &str {
        match self.fields.iter().find(|(key, _)| key == k) {
            Some((_, v)) => v,
            None => panic!("vector {:?} lacks field {k}", self.fields.first()),
        }
    }
    fn num(&self, k: &str) -> i64 {
        parse_num(self.get(k))
    }
    fn list(&self, k: &str) -> Vec<Vec<i64>> {
        self.get(k)
            .split(';')
            .map(|t| t.split(',').map(parse_num).collect())
            .collect()
    }
}

fn parse_num(s: &str) -> i64 {
    let s = s.trim();
    match s.strip_prefix("0x") {
        Some(h) => i64::from_str_radix(h, 16).expect("hex number"),
        None => s.parse().expect("decimal number"),
    }
}

fn vectors() -> Vec<Vector> {
    // The crate's directory at run time (see tests/fuzz_corpus.rs), else at compile time.
    let root = std::env::var("CARGO_MANIFEST_DIR")
        .unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").to_string());
    let spec = std::fs::read_to_string(format!("{root}/SPEC.md")).expect("read SPEC.md");
    let mut out = Vec::new();
    let mut lines = spec.lines();
    while let Some(l) = lines.next() {
        if l.trim() != "```vgyro-vector" {
            continue;
        }
        let mut v = Vector {
            fields: Vec::new(),
            frame: Vec::new(),
        };
        let mut in_hex = false;
        for l in lines.by_ref() {
            if l.trim() == "```" {
                break;
            }
            if in_hex {
                for h in l.split_whitespace() {
                    v.frame.push(u8::from_str_radix(h, 16).expect("hex byte"));
                }
            } else if let Some((k, val)) = l.split_once('=') {
                let k = k.trim();
                if k == "frame" {
                    in_hex = true;
                } else {
                    let val = val.split('#').next().unwrap_or("").trim();
                    v.fields.push((k.to_string(), val.to_string()));
                }
            }
        }
        out.push(v);
    }
    out
}

fn sample_of(v: &Vector) -> Sample {
    let n = v.num("n_gyros") as usize;
    let g = v.list("gyro");
    assert_eq!(g.len(), n);
    let mut gyro = [[0i16; 3]; MAX_GYROS];
    for (dst, src) in gyro.iter_mut().zip(&g) {
        *dst = [src[0] as i16, src[1] as i16, src[2] as i16];
    }
    let t = |k: &str| {
        let l = &v.list(k)[0];
        [l[0] as i16, l[1] as i16, l[2] as i16]
    };
    Sample {
        seq: v.num("seq") as u16,
        t_us: v.num("t_us") as u32,
        n_gyros: n as u8,
        status: Status(v.num("status") as u32),
        temp: v.num("temp") as i16,
        accel: t("accel"),
        mag: t("mag"),
        gyro,
    }
}

fn descriptor_of(v: &Vector) -> Descriptor {
    let n = v.num("n_gyros") as usize;
    let g = v.list("gyro_scale");
    assert_eq!(g.len(), n);
    let mut gyro_scale = [0f32; MAX_GYROS];
    for (dst, src) in gyro_scale.iter_mut().zip(&g) {
        *dst = f32::from_bits(src[0] as u32);
    }
    let fw = &v.list("fw_version")[0];
    let f = |k: &str| f32::from_bits(v.num(k) as u32);
    Descriptor {
        n_gyros: n as u8,
        mag_divider: v.num("mag_divider") as u8,
        sample_rate_mhz: v.num("sample_rate_mhz") as u32,
        board_id: v.num("board_id") as u32,
        fw_version: (fw[0] as u8, fw[1] as u8, fw[2] as u16),
        accel_scale: f("accel_scale"),
        mag_scale: f("mag_scale"),
        temp_scale: f("temp_scale"),
        temp_offset: f("temp_offset"),
        gyro_scale,
    }
}

#[test]
fn spec_vectors_encode_and_decode_exactly() {
    let vs = vectors();
    let names: Vec<&str> = vs.iter().map(|v| v.get("name")).collect();
    for want in [
        "sample_n3",
        "sample_n1",
        "sample_n16",
        "descriptor_n3",
        "sample_n3_bad_crc",
    ] {
        assert!(
            names.contains(&want),
            "SPEC.md lacks vector {want}; has {names:?}"
        );
    }
    let mut buf = [0u8; MAX_FRAME_LEN];
    for v in &vs {
        let name = v.get("name");
        let (events, dec) = run_whole(&v.frame);
        match v.get("kind") {
            "sample" => {
                let s = sample_of(v);
                let n = encode_sample(&s, &mut buf).expect("encode");
                assert_eq!(
                    &buf[..n],
                    v.frame.as_slice(),
                    "{name}: encode != SPEC bytes"
                );
                assert_eq!(n as i64, v.num("length"), "{name}");
                assert_eq!(events, vec![Event::Frame(Frame::Sample(s), 0)], "{name}");
            }
            "descriptor" => {
                let d = descriptor_of(v);
                let n = encode_descriptor(&d, &mut buf).expect("encode");
                assert_eq!(
                    &buf[..n],
                    v.frame.as_slice(),
                    "{name}: encode != SPEC bytes"
                );
                assert_eq!(n as i64, v.num("length"), "{name}");
                assert_eq!(
                    events,
                    vec![Event::Frame(Frame::Descriptor(d), 0)],
                    "{name}"
                );
            }
            "error" => {
                assert_eq!(v.get("error"), "Crc", "{name}: only CRC vectors are listed");
                let want = DecodeError {
                    kind: ErrorKind::Crc,
                    offset: v.num("offset") as u64,
                };
                assert_eq!(events, vec![Event::Error(want)], "{name}");
                assert_eq!(dec.stats().crc_errors, 1);
                assert_eq!(dec.stats().frames, 0);
            }
            k => panic!("{name}: unknown kind {k}"),
        }
    }
    // The bad-CRC vector is the n = 3 sample with exactly one bit flipped.
    let a = &vs[names.iter().position(|n| *n == "sample_n3").unwrap_or(0)].frame;
    let b = &vs[names
        .iter()
        .position(|n| *n == "sample_n3_bad_crc")
        .unwrap_or(0)]
    .frame;
    let flipped: u32 = a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum();
    assert_eq!((a.len(), flipped), (b.len(), 1));
}
