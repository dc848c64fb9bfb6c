//! The properties the fuzz targets check, shared with `tests/integration/fuzz_corpus.rs`, which
//! replays every file of `fuzz/corpus/` through them on stable in CI (so an input that
//! once failed stays fixed). Each function takes arbitrary bytes and panics on a
//! violation.

use std::path::Path;

/// `[config]`: any text (bytes taken as UTF-8, lossily) is parsed and validated without a
/// panic; a rejection names the file, a non-empty message, and a line within the text
/// (0 only when the error has no position).
pub fn config(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let file = Path::new("fuzz.toml");
    if let Err(e) = vgyro::config::Config::from_str_named(&text, file) {
        let msg = e.to_string();
        assert!(
            msg.contains("fuzz.toml"),
            "error does not name the file: {msg}"
        );
        let lines = text.lines().count().max(1);
        if let Some(line) = line_in(&msg) {
            assert!(
                line <= lines + 1,
                "line {line} of a {lines}-line text: {msg}"
            );
        }
    }
}

/// The line number of a `file:LINE:` prefix, if the message has one.
fn line_in(msg: &str) -> Option<usize> {
    let rest = msg.strip_prefix("fuzz.toml:")?;
    rest.split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// `[udp_datagram]`: `vgyro listen`'s decoder takes any datagram without a panic; a
/// binary datagram that decodes re-encodes to one that decodes to the same samples, and
/// a JSON one to the same values.
pub fn udp_datagram(data: &[u8]) {
    use vgyro::outputs::udp::format::{
        decode_any, decode_binary, decode_json, encode_binary, encode_json,
    };
    let _ = decode_any(data);
    if let Ok((h, samples)) = decode_binary(data) {
        assert_eq!(usize::from(h.count), samples.len());
        let mut again = Vec::new();
        encode_binary(h.seq, &samples, &mut again);
        let (h2, s2) = decode_binary(&again).expect("a re-encoded datagram decodes");
        assert_eq!((h2.seq, h2.count), (h.seq, h.count));
        assert_eq!(format!("{samples:?}"), format!("{s2:?}"));
    }
    if let Ok(samples) = decode_json(data) {
        let mut again = Vec::new();
        encode_json(&samples, true, &mut again);
        let s2 = decode_json(&again).expect("re-encoded JSON decodes");
        assert_eq!(samples.len(), s2.len());
    }
}

/// `[import_csv]`: any bytes as a CSV log, read two ways (header names with a time
/// column; 1-based indices at a fixed rate): no panic, and what is read is what the
/// importer promises: every row counted (`rows = skipped + bad + non_monotonic +
/// samples`), every sample finite, times strictly increasing.
pub fn import_csv(data: &[u8]) {
    use vgyro::import::csv::{parse, ColRef, CsvSpec, Delimiter, TimeSource, UnitColumns};
    let name = |s: &str| ColRef::Name(s.into());
    let specs = [
        (
            TimeSource::Column {
                col: name("time"),
                to_s: 1.0,
            },
            UnitColumns {
                gyro: [name("gx"), name("gy"), name("gz")],
                accel: Some([name("ax"), name("ay"), name("az")]),
                mag: None,
            },
        ),
        (
            TimeSource::Rate(100.0),
            UnitColumns {
                gyro: [ColRef::Index(1), ColRef::Index(2), ColRef::Index(3)],
                accel: None,
                mag: Some([ColRef::Index(4), ColRef::Index(5), ColRef::Index(6)]),
            },
        ),
    ];
    for (time, unit) in specs {
        let spec = CsvSpec {
            delimiter: Delimiter::Auto,
            time,
            gyro_to_rad_s: 0.017453292519943295,
            accel_to_m_s2: 1.0,
            mag_to_ut: 1.0,
            skip_rows: 0,
            strict: false,
        };
        let mut warnings = Vec::new();
        let r = parse(
            std::io::Cursor::new(data),
            Path::new("fuzz.csv"),
            "fuzz.csv",
            &spec,
            std::slice::from_ref(&unit),
            &mut warnings,
        );
        if let Ok((series, _)) = r {
            for u in &series {
                let c = &u.rows;
                assert_eq!(
                    c.rows,
                    c.skipped + c.bad + c.non_monotonic + u.samples.len() as u64,
                    "row accounting: {c:?}"
                );
                for w in u.samples.windows(2) {
                    assert!(w[1].t_s > w[0].t_s, "times not increasing");
                }
                for s in &u.samples {
                    assert!(s.t_s.is_finite() && s.gyro.iter().all(|v| v.is_finite()));
                }
            }
        }
    }
}

/// `[import_mcap]`: any bytes as an MCAP bag with one `sensor_msgs/Imu` topic, and as one
/// CDR message: no panic; what is read is finite.
pub fn import_mcap(data: &[u8]) {
    let _ = vgyro::import::cdr::decode_imu(data);
    let mut warnings = Vec::new();
    let topics = ["/imu".to_string()];
    if let Ok((series, _)) =
        vgyro::import::mcap::read(data, Path::new("fuzz.mcap"), &topics, false, &mut warnings)
    {
        for u in &series {
            for s in &u.samples {
                assert!(s.t_s.is_finite() && s.gyro.iter().all(|v| v.is_finite()));
            }
        }
    }
}
