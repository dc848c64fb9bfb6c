//! Bad input gets a clear error that names the file, key, line, byte offset or port, and
//! never a panic: wrong config keys and values, missing files, corrupted and truncated
//! dumps, an existing capture file.

use crate::common;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_vgyro")
}

fn vgyro(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(bin()).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn config_with_a_wrong_key_names_file_line_and_key() {
    let d = common::tmpdir("bad", "key");
    let cfg = d.join("bad.toml");
    std::fs::write(
        &cfg,
        "[board]\nn_gyros = 3\n\n[simulator]\nseed = 1\narw_deg_per_sqrt_hr = 0.3\n",
    )
    .unwrap();
    let dump = root().join("tests/data/static_n3.bin");
    let (code, _, err) = vgyro(&["replay", p(&dump), "--config", p(&cfg)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&format!("{}:6", cfg.display())), "{err}");
    assert!(err.contains("arw_deg_per_sqrt_hr"), "{err}");
}

#[test]
fn config_with_a_bad_value_names_the_key() {
    let d = common::tmpdir("bad", "value");
    let cfg = d.join("bad.toml");
    std::fs::write(&cfg, "[board]\nn_gyros = 3\n\n[fusion]\narw_deg_per_sqrt_h = [0.3, 0.3]\nrrw_deg_per_h_per_sqrt_h = 1.0\n").unwrap();
    let dump = root().join("tests/data/static_n3.bin");
    let (code, _, err) = vgyro(&["replay", p(&dump), "--config", p(&cfg)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.toml:5"), "{err}");
    assert!(err.contains("fusion.arw_deg_per_sqrt_h"), "{err}");
    assert!(err.contains("2 values for 3 gyros"), "{err}");
}

/// One bad value per section moved out of the assembler (`[run]`, `[ring]`,
/// `[filter_thread]`, `[capture]`, `[fusion]`, `[attitude]`): the binary's message names
/// the file and the line, the full key, and the value as written with its unit.
#[test]
fn moved_sections_name_file_line_full_key_and_value() {
    let d = common::tmpdir("bad", "sections");
    let dump = root().join("tests/data/static_n3.bin");
    let fusion = "[fusion]\narw_deg_per_sqrt_h = 0.3\nrrw_deg_per_h_per_sqrt_h = 3.0\n";
    let cases = [
        (
            "[run]\nreport_period_s = -2.5\n".to_string(),
            2,
            "key `run.report_period_s`: -2.5 s must be finite and > 0",
        ),
        (
            "[run]\nsource = \"tcp\"\n".to_string(),
            2,
            "key `run.source`: `tcp`: expected serial or simulator",
        ),
        (
            "[ring]\ncapacity_frames = 1\n".to_string(),
            2,
            "key `ring.capacity_frames`: 1 frames is outside 2..=16777216",
        ),
        (
            "[filter_thread]\nbusy_poll = true\nrealtime_priority = 120\n".to_string(),
            3,
            "key `filter_thread.realtime_priority`: 120 is outside the SCHED_FIFO priorities 1..=99",
        ),
        (
            "[capture]\npath = \"\"\n".to_string(),
            2,
            "key `capture.path`: `\"\"`: an empty path",
        ),
        (
            "[fusion]\narw_deg_per_sqrt_h = -0.5\nrrw_deg_per_h_per_sqrt_h = 3.0\n".to_string(),
            2,
            "key `fusion.arw_deg_per_sqrt_h`: -0.5 deg/sqrt(h) must be finite and > 0",
        ),
        (
            format!("{fusion}bandwidth_hz = 0.0\n"),
            4,
            "key `fusion.bandwidth_hz`: 0 Hz must be finite and > 0",
        ),
        (
            format!("{fusion}\n[attitude]\ninitial_bias_std_deg_per_h = -20.0\n"),
            6,
            "key `attitude.initial_bias_std_deg_per_h`: -20 deg/h must be finite and >= 0",
        ),
        (
            format!("{fusion}\n[attitude]\naccel_noise_time_constant_s = 0.0\n"),
            6,
            "key `attitude.accel_noise_time_constant_s`: 0 must be finite and > 0",
        ),
    ];
    for (i, (section, line, message)) in cases.iter().enumerate() {
        let cfg = d.join(format!("bad{i}.toml"));
        let header = "[board]\nn_gyros = 3\n\n";
        std::fs::write(&cfg, format!("{header}{section}")).unwrap();
        let (code, _, err) = vgyro(&["replay", p(&dump), "--config", p(&cfg)]);
        assert_eq!(code, 2, "{section}: {err}");
        // The header takes three lines.
        let want = format!("{}:{}: {message}", cfg.display(), line + 3);
        assert!(err.contains(&want), "{section}:\nwant {want}\ngot {err}");
    }
}

#[test]
fn missing_config_and_missing_dump_are_named() {
    let d = common::tmpdir("bad", "missing");
    let (code, _, err) = vgyro(&["replay", "x.bin", "--config", p(&d.join("nope.toml"))]);
    assert_eq!(code, 2);
    assert!(err.contains("nope.toml"), "{err}");
    let cfg = root().join("tests/data/static_n3.toml");
    let (code, _, err) = vgyro(&["replay", p(&d.join("nope.bin")), "--config", p(&cfg)]);
    assert_eq!(code, 1);
    assert!(err.contains("nope.bin"), "{err}");
    // Each cause once (it used to print "x: No such file ...: x: No such file ...").
    for args in [
        vec!["replay", p(&d.join("nope.bin")), "--config", p(&cfg)],
        vec!["run", "--config", p(&d.join("nope.toml"))],
        vec!["allan", p(&d.join("nope.bin")), "--config", p(&cfg)],
        vec!["inspect", p(&d.join("nope.bin"))],
    ] {
        let (_, _, err) = vgyro(&args);
        assert_eq!(err.matches("No such file").count(), 1, "{args:?}: {err}");
    }
}

/// Log lines to a file or the journal carry no ANSI colour codes; NO_COLOR is honoured
/// (colour only on a terminal, where a test cannot look).
#[test]
fn logs_off_a_terminal_have_no_colour_codes() {
    let demo = root().join("config/demo.toml");
    let (code, _, err) = vgyro(&["run", "--config", p(&demo), "--duration-s", "0.5"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("INFO"), "{err}");
    assert!(
        !err.contains('\x1b'),
        "escape codes in a piped log: {err:?}"
    );
    // On a terminal (util-linux `script` gives the daemon one): colour, unless NO_COLOR.
    let cmd = format!("'{}' run --config '{}' --duration-s 0.3", bin(), p(&demo));
    let on_tty = |no_color: bool| {
        let mut c = Command::new("script");
        c.args(["-qec", &cmd, "/dev/null"]);
        if no_color {
            c.env("NO_COLOR", "1");
        } else {
            c.env_remove("NO_COLOR");
        }
        match c.output() {
            Ok(o) => Some(String::from_utf8_lossy(&o.stdout).to_string()),
            Err(_) => {
                assert!(
                    std::env::var_os("CI").is_none(),
                    "`script` (util-linux) is required under CI"
                );
                None
            }
        }
    };
    if let (Some(tty), Some(plain)) = (on_tty(false), on_tty(true)) {
        assert!(tty.contains("\x1b["), "no colour on a terminal: {tty:?}");
        assert!(tty.contains("INFO") && plain.contains("INFO"), "{plain:?}");
        assert!(!plain.contains("\x1b["), "NO_COLOR ignored: {plain:?}");
    }
}

#[test]
fn corrupted_dump_is_inspected_with_byte_offsets() {
    let d = common::tmpdir("bad", "inspect");
    let mut bytes = std::fs::read(root().join("tests/data/static_n3.bin")).unwrap();
    // Flip a bit inside the 11th frame (descriptor is 54 bytes, samples 54 bytes).
    let frame_len = 54;
    let off = 10 * frame_len + 20;
    bytes[off] ^= 0x10;
    // Garbage before the first frame.
    let mut with_garbage = vec![0x00, 0xA5, 0x13, 0x37];
    with_garbage.extend_from_slice(&bytes);
    // Cut the last frame in half.
    with_garbage.truncate(with_garbage.len() - 20);
    let f = d.join("bad.bin");
    std::fs::write(&f, &with_garbage).unwrap();
    let (code, out, err) = vgyro(&["inspect", p(&f), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["crc_errors"], 1, "{out}");
    assert!(v["garbage_bytes"].as_u64().unwrap() >= 4, "{out}");
    assert_eq!(v["samples"], 2000 - 2, "{out}");
    let rej = v["rejections"].as_array().unwrap();
    assert!(
        rej.iter()
            .any(|r| r["kind"] == "crc" && r["byte_offset"] == (4 + 10 * frame_len) as u64),
        "{out}"
    );
    // And the replay of it goes through, with the same count of samples.
    let cfg = root().join("tests/data/static_n3.toml");
    let csv = d.join("out.csv");
    let (code, _, err) = vgyro(&[
        "replay",
        p(&f),
        "--config",
        p(&cfg),
        "--output-csv",
        p(&csv),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap().lines().count(),
        1 + 1998
    );
}

#[test]
fn empty_and_random_dumps_do_not_panic() {
    let d = common::tmpdir("bad", "junk");
    let cfg = root().join("tests/data/static_n3.toml");
    let empty = d.join("empty.bin");
    std::fs::write(&empty, b"").unwrap();
    let mut x = vgyro::sim::rng::Stream::new(12345, 0);
    let junk: Vec<u8> = (0..200_000).map(|_| (x.next_u64() >> 56) as u8).collect();
    let junkf = d.join("junk.bin");
    std::fs::write(&junkf, &junk).unwrap();
    for f in [&empty, &junkf] {
        let (code, _, err) = vgyro(&["replay", p(f), "--config", p(&cfg), "--json"]);
        assert_eq!(code, 0, "{err}");
        let (code, out, err) = vgyro(&["inspect", p(f), "--json"]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["samples"], 0, "{out}");
    }
}

#[test]
fn capture_refuses_to_overwrite_a_recording() {
    let d = common::tmpdir("bad", "capture");
    let existing = d.join("old.bin");
    std::fs::write(&existing, b"precious").unwrap();
    let (code, _, err) = vgyro(&[
        "record",
        "--port",
        p(&d.join("nothing")),
        "--out",
        p(&existing),
        "--duration-s",
        "0.2",
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("old.bin"), "{err}");
    assert_eq!(std::fs::read(&existing).unwrap(), b"precious");
}

#[test]
fn record_on_a_missing_port_retries_and_names_it() {
    let d = common::tmpdir("bad", "record");
    let out = d.join("rec.bin");
    let port = d.join("ttyUSB-gone");
    let (code, _, err) = vgyro(&[
        "record",
        "--port",
        p(&port),
        "--out",
        p(&out),
        "--duration-s",
        "0.5",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains(&port.display().to_string()), "{err}");
    assert!(err.contains("recorded 0 bytes"), "{err}");
}

/// A false header near the end of a capture, whose length claims bytes past the end, used
/// to hide the last good frame inside its span forever (`vgyro inspect` and `replay`
/// reported it missing): the end-of-stream flush (protocol/SPEC.md 8.2) releases it.
#[test]
fn last_frame_behind_a_false_header_at_the_end_is_not_lost() {
    let d = common::tmpdir("bad", "tail");
    let bytes = std::fs::read(root().join("tests/data/static_n3.bin")).unwrap();
    let last = bytes.len() - 54;
    let mut cut = bytes[..last].to_vec();
    cut.extend_from_slice(&[0xA5, 0x5A, 0x01, 0x01, 0x7A, 0x00]);
    cut.extend_from_slice(&bytes[last..]);
    let f = d.join("tail.bin");
    std::fs::write(&f, &cut).unwrap();
    let (code, out, err) = vgyro(&["inspect", p(&f), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (code, whole, _) = vgyro(&[
        "inspect",
        p(&root().join("tests/data/static_n3.bin")),
        "--json",
    ]);
    assert_eq!(code, 0);
    let w: serde_json::Value = serde_json::from_str(&whole).unwrap();
    assert_eq!(v["frames"], w["frames"], "{out}");
    assert_eq!(v["truncated"], 1, "{out}");
    let cfg = root().join("tests/data/static_n3.toml");
    let (code, out, err) = vgyro(&["replay", p(&f), "--config", p(&cfg), "--json"]);
    assert_eq!(code, 0, "{err}");
    let s: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(s["output"]["rows"], 2000, "{out}");
}
