//! UDP output: the binary format byte for byte (offsets from `protocol/SPEC.md`, values
//! computed by hand), the JSON form as PlotJuggler and ROS read it, the UDP output on
//! loopback (two destinations, batching, reload, send errors counted and logged once per
//! burst; inside the filter thread: tests/integration/filter_outputs.rs),
//! `vgyro listen` and the Python example decoding real datagrams, and the systemd unit.

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use vgyro::outputs::udp::format::{
    decode_binary, decode_json, encode_binary, encode_json, DecodeError, JsonSample, HEADER_LEN,
    SAMPLE_LEN,
};
use vgyro::outputs::udp::{
    udp_output, Destination, Status, UdpConfig, UdpConfigRaw, UdpFormat, UdpSample,
};

/// A sample with the rate level present and the attitude level absent; `k` varies it.
fn rate_sample(k: u64) -> UdpSample {
    UdpSample {
        source: 1,
        board_seq: 65_530u16.wrapping_add(k as u16),
        n_valid: 3,
        t_board_us: 0x0102_0304_0506_0708 + 5_000 * k,
        host_unix_ns: Some(1_700_000_000_123_456_789 + k),
        status: if k == 0 { Status::GAP } else { Status::NONE },
        attitude_flags: 0,
        fused: [1.5, -0.1 * k as f64, 0.3],
        fused_var: [1e-8, 2e-8, 3e-8],
        average: [0.25, 0.5, -0.75],
        ..UdpSample::EMPTY
    }
}

/// A sample with the attitude level present too.
fn full_sample() -> UdpSample {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    UdpSample {
        corrected: [0.01, 0.02, 0.03],
        quat: [h, 0.0, 0.0, h],
        bias: [1e-5, -2e-5, 3e-5],
        att_cov: [1e-4, 2e-4, 3e-4, 1e-10, 2e-10, 3e-10],
        attitude_flags: 1 << 3,
        status: Status::ATTITUDE_INITIALISED,
        ..rate_sample(2)
    }
}

/// The value as it comes back from an `f32` field.
fn f32r(x: f64) -> f64 {
    f64::from(x as f32)
}

fn le_f32(b: &[u8], off: usize) -> f32 {
    f32::from_le_bytes([b[off], b[off + 1], b[off + 2], b[off + 3]])
}

#[test]
fn binary_layout_matches_the_spec_by_hand() {
    let mut d = Vec::new();
    encode_binary(0xdead_beef, &[rate_sample(0), full_sample()], &mut d);
    assert_eq!(d.len(), 16 + 2 * 140);
    assert_eq!((HEADER_LEN, SAMPLE_LEN), (16, 140));
    #[rustfmt::skip]
    let header = [
        b'V', b'G', b'Y', b'U', 1, 16, 140, 0,   // magic, version, header_len, sample_len
        0xef, 0xbe, 0xad, 0xde, 2, 0, 0, 0,      // seq, count, reserved
    ];
    assert_eq!(d[..16], header);
    let s0 = &d[16..156];
    assert_eq!(s0[0..8], [8, 7, 6, 5, 4, 3, 2, 1], "t_board_us LE");
    assert_eq!(
        u64::from_le_bytes(s0[8..16].try_into().unwrap()),
        1_700_000_000_123_456_789
    );
    assert_eq!(s0[16..18], 65_530u16.to_le_bytes(), "board seq");
    assert_eq!((s0[18], s0[19]), (1, 3), "source, n_valid");
    // present: fused, fused_var, average, host time = bits 0, 1, 2, 8.
    assert_eq!(s0[20..22], [0x07, 0x01]);
    assert_eq!(s0[22..24], [1, 0], "status GAP");
    assert_eq!(s0[28..32], [0x00, 0x00, 0xc0, 0x3f], "fused x = 1.5f32");
    assert_eq!(le_f32(s0, 52), 0.25, "average x");
    assert_eq!(le_f32(s0, 60), -0.75, "average z");
    for off in (64..128).step_by(4) {
        assert!(
            le_f32(s0, off).is_nan(),
            "absent attitude field at {off} is NaN"
        );
    }
    let s1 = &d[156..];
    assert_eq!(s1[20..22], [0x7f, 0x01], "everything but acceleration");
    assert_eq!(s1[24..28], [8, 0, 0, 0], "attitude flags");
    assert_eq!(le_f32(s1, 76), std::f32::consts::FRAC_1_SQRT_2, "q w");
    assert_eq!(le_f32(s1, 88), std::f32::consts::FRAC_1_SQRT_2, "q z");
    assert_eq!(le_f32(s1, 104), 1e-4f32, "dtheta_x variance");
    assert!(le_f32(s1, 128).is_nan(), "acceleration absent");
}

#[test]
fn binary_round_trip_with_batching() {
    let samples: Vec<UdpSample> = (0..5).map(rate_sample).chain([full_sample()]).collect();
    let mut d = Vec::new();
    encode_binary(7, &samples, &mut d);
    let (h, back) = decode_binary(&d).unwrap();
    assert_eq!((h.seq, h.count, back.len()), (7, 6, 6));
    for (a, b) in samples.iter().zip(&back) {
        assert_eq!(
            (a.t_board_us, a.host_unix_ns, a.board_seq, a.status),
            (b.t_board_us, b.host_unix_ns, b.board_seq, b.status)
        );
        let pairs: [(&[f64], &[f64]); 8] = [
            (&a.fused, &b.fused),
            (&a.fused_var, &b.fused_var),
            (&a.average, &b.average),
            (&a.corrected, &b.corrected),
            (&a.quat, &b.quat),
            (&a.bias, &b.bias),
            (&a.att_cov, &b.att_cov),
            (&a.accel, &b.accel),
        ];
        for (x, y) in pairs {
            for (u, v) in x.iter().zip(y) {
                assert!((u.is_nan() && v.is_nan()) || f32r(*u) == *v, "{u} -> {v}");
            }
        }
    }
    // Errors, and a later minor revision's longer samples are skipped over.
    assert_eq!(decode_binary(&d[..10]), Err(DecodeError::Short(10)));
    assert_eq!(
        decode_binary(&d[..d.len() - 1]),
        Err(DecodeError::Length {
            expected: d.len(),
            got: d.len() - 1
        })
    );
    let mut bad = d.clone();
    bad[0] = b'X';
    assert_eq!(decode_binary(&bad), Err(DecodeError::Magic));
    bad = d.clone();
    bad[4] = 2;
    assert_eq!(decode_binary(&bad), Err(DecodeError::Version(2)));
    let mut longer = d[..16].to_vec();
    longer[6] = 144;
    for c in d[16..].chunks(140) {
        longer.extend_from_slice(c);
        longer.extend_from_slice(&[0xaa; 4]);
    }
    let (_, back2) = decode_binary(&longer).unwrap();
    assert_eq!(back2[5].t_board_us, samples[5].t_board_us);
    assert_eq!(back2[5].quat[3], f32r(samples[5].quat[3]));
}

#[test]
fn json_is_what_plotjuggler_and_ros_expect() {
    let mut d = Vec::new();
    encode_json(&[rate_sample(1)], false, &mut d);
    let v: serde_json::Value = serde_json::from_slice(&d).unwrap();
    assert!(v.is_object());
    // Board time in seconds: the PlotJuggler "use field as timestamp" field.
    let t_us = 0x0102_0304_0506_0708u64 + 5_000;
    assert_eq!(v["timestamp"].as_f64().unwrap(), t_us as f64 / 1e6);
    assert_eq!(v["angular_velocity"]["x"], 1.5);
    assert_eq!(v["angular_velocity"]["y"], -0.1);
    assert_eq!(
        v["angular_velocity_covariance"],
        serde_json::json!([1e-8, 0.0, 0.0, 0.0, 2e-8, 0.0, 0.0, 0.0, 3e-8])
    );
    // Absent: left out, covariance element 0 = -1 (sensor_msgs/Imu).
    assert!(v.get("orientation").is_none());
    assert_eq!(v["orientation_covariance"][0], -1.0);
    assert_eq!(v["linear_acceleration_covariance"][0], -1.0);
    assert_eq!(v["gap"], false);

    encode_json(&[rate_sample(0), full_sample()], true, &mut d);
    let v: serde_json::Value = serde_json::from_slice(&d).unwrap();
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), 2);
    assert_eq!(a[0]["gap"], true);
    assert_eq!(a[1]["orientation"]["w"], std::f64::consts::FRAC_1_SQRT_2);
    assert_eq!(a[1]["orientation_covariance"][4], 2e-4);
    assert_eq!(a[1]["bias_variance"]["z"], 3e-10);
    let back = decode_json(&d).unwrap();
    assert_eq!(back[1].quat, full_sample().quat);
    assert_eq!(back[1].att_cov, full_sample().att_cov);
    assert!(back[0].quat[0].is_nan());
}

fn receiver(v6: bool) -> (UdpSocket, SocketAddr) {
    let s = UdpSocket::bind(if v6 { "[::1]:0" } else { "127.0.0.1:0" }).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    let a = s.local_addr().unwrap();
    (s, a)
}

fn recv(s: &UdpSocket) -> Option<Vec<u8>> {
    let mut b = vec![0u8; 65_536];
    s.recv(&mut b).ok().map(|n| b[..n].to_vec())
}

fn quiet(s: &UdpSocket) -> bool {
    s.set_read_timeout(Some(Duration::from_millis(150)))
        .unwrap();
    let r = recv(s).is_none();
    s.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    r
}

#[test]
fn two_destinations_both_receive_in_batches() {
    let (r4, a4) = receiver(false);
    let (r6, a6) = receiver(true);
    let mut cfg = UdpConfig::with_destinations(vec![Destination::new(a4), Destination::new(a6)]);
    cfg.samples_per_datagram = 3;
    cfg.max_delay = Duration::from_millis(30);
    let (mut u, _c) = udp_output(cfg);
    assert_eq!(u.deadline(), None, "nothing waiting");
    let t0 = Instant::now();
    for k in 0..7 {
        u.send(&rate_sample(k));
    }
    // Two full batches left; the seventh sample waits for max_delay.
    let due = u.deadline().expect("a partial batch waits");
    assert!(due > t0 && due <= Instant::now() + Duration::from_millis(30));
    u.poll(due - Duration::from_millis(1));
    for r in [&r4, &r6] {
        for want_seq in 0..2u32 {
            let (hd, _) = decode_binary(&recv(r).expect("datagram")).unwrap();
            assert_eq!(hd.seq, want_seq);
        }
        assert!(quiet(r), "the partial batch waits until its deadline");
    }
    u.poll(due);
    assert_eq!(u.deadline(), None);
    for r in [&r4, &r6] {
        let (hd, s) = decode_binary(&recv(r).expect("datagram")).unwrap();
        assert_eq!(hd.seq, 2);
        assert_eq!(s[0].t_board_us, rate_sample(6).t_board_us);
    }
    let s = u.finish();
    assert_eq!(
        (s.totals.samples, s.totals.datagrams, s.totals.send_errors),
        (7, 6, 0)
    );
}

#[test]
fn reconfigure_adds_and_removes_destinations() {
    let (ra, aa) = receiver(false);
    let (rb, ab) = receiver(false);
    let (mut u, c) = udp_output(UdpConfig::with_destinations(vec![Destination::new(aa)]));
    u.send(&rate_sample(0));
    assert!(recv(&ra).is_some());
    let raw: UdpConfigRaw = toml::from_str(&format!(
        "destinations = [\"{ab}\"]\nformat = \"json\"\njson_batch = true"
    ))
    .unwrap();
    c.reconfigure(raw.validate("udp").unwrap());
    u.apply_pending();
    assert_eq!(c.counters().reconfigures, 1);
    u.send(&rate_sample(1));
    let v: serde_json::Value = serde_json::from_slice(&recv(&rb).unwrap()).unwrap();
    assert_eq!(v[0]["seq"], 65_531, "JSON batch to the added destination");
    assert!(quiet(&ra), "the removed destination gets nothing");
    let mut both = UdpConfig::with_destinations(vec![Destination::new(aa), Destination::new(ab)]);
    both.format = UdpFormat::Binary;
    c.reconfigure(both);
    u.apply_pending();
    assert_eq!(c.counters().reconfigures, 2);
    u.send(&rate_sample(2));
    for r in [&ra, &rb] {
        let (_, s) = decode_binary(&recv(r).unwrap()).unwrap();
        assert_eq!(s[0].t_board_us, rate_sample(2).t_board_us);
    }
    let s = u.finish();
    let per: Vec<(String, u64)> = s
        .destinations
        .iter()
        .map(|d| (d.destination.clone(), d.datagrams))
        .collect();
    // `aa` left and came back as a new destination; `ab` kept its counters.
    assert_eq!(
        per,
        [
            (aa.to_string(), 1),
            (ab.to_string(), 2),
            (aa.to_string(), 1)
        ]
    );
}

#[test]
fn send_errors_are_counted_and_logged_once_per_burst() {
    // A closed port: the ICMP port unreachable comes back as ECONNREFUSED on the connected
    // socket. An interface index that does not exist: the socket cannot even connect.
    let closed = {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap()
    };
    let (good, ag) = receiver(false);
    let bad_if: SocketAddr = "[fe80::1%99999]:9870".parse().unwrap();
    let (mut u, _c) = udp_output(UdpConfig::with_destinations(vec![
        Destination::new(closed),
        Destination::new(bad_if),
        Destination::new(ag),
    ]));
    let n = 50;
    for k in 0..n {
        u.send(&rate_sample(k));
        // Give the ICMP reply time to arrive before the next send.
        std::thread::sleep(Duration::from_millis(2));
    }
    for _ in 0..n {
        assert!(
            recv(&good).is_some(),
            "the healthy destination gets everything"
        );
    }
    let s = u.finish();
    let d = &s.destinations;
    eprintln!("per destination: {d:?}");
    assert!(d[0].errors >= n / 3, "ECONNREFUSED counted: {:?}", d[0]);
    assert_eq!(d[0].errors + d[0].datagrams, n);
    assert_eq!(d[0].bursts, 1, "logged once");
    assert_eq!((d[1].errors, d[1].datagrams, d[1].bursts), (n, 0, 1));
    assert_eq!((d[2].errors, d[2].datagrams), (0, n));
    assert_eq!(s.totals.error_logs, 2);
    assert_eq!(s.totals.send_errors, d[0].errors + n);
}

fn bin_path() -> &'static str {
    env!("CARGO_BIN_EXE_vgyro")
}

/// Reads lines of `r` until one contains `listening on ADDR`; returns ADDR.
fn listening_addr(r: &mut impl BufRead) -> SocketAddr {
    let mut line = String::new();
    loop {
        line.clear();
        assert!(
            r.read_line(&mut line).unwrap() > 0,
            "no `listening on` line"
        );
        if let Some((_, a)) = line.trim().split_once("listening on ") {
            return a.parse().unwrap();
        }
    }
}

fn parse_lines(out: &[u8]) -> Vec<JsonSample> {
    std::str::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

#[test]
fn vgyro_listen_decodes_both_formats() {
    let mut child = Command::new(bin_path())
        .args(["listen", "127.0.0.1:0", "--json", "--count", "4"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let to = listening_addr(&mut err);
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut d = Vec::new();
    encode_binary(0, &[rate_sample(0), full_sample()], &mut d);
    tx.send_to(&d, to).unwrap();
    tx.send_to(b"not a datagram", to).unwrap();
    encode_json(&[rate_sample(3)], false, &mut d);
    tx.send_to(&d, to).unwrap();
    encode_json(&[rate_sample(4)], true, &mut d);
    tx.send_to(&d, to).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let s = parse_lines(&out.stdout);
    assert_eq!(s.len(), 4);
    assert_eq!(s[0].timestamp, rate_sample(0).t_board_us as f64 / 1e6);
    assert!(s[0].gap && s[0].orientation.is_none());
    let q = s[1].orientation.unwrap();
    assert_eq!((q.w, q.z), (f32r(0.5f64.sqrt()), f32r(0.5f64.sqrt())));
    assert_eq!(s[1].orientation_covariance[8], f32r(3e-4));
    // JSON carries f64 exactly.
    assert_eq!(s[2].angular_velocity.unwrap().y, -0.1 * 3.0);
    assert_eq!(s[3].seq, 65_534);
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    assert!(rest.contains("14 bytes"), "bad datagram reported: {rest}");
}

#[test]
fn python_example_decodes_a_binary_datagram() {
    if Command::new("python3").arg("--version").output().is_err() {
        assert!(
            std::env::var_os("CI").is_none(),
            "python3 is required under CI"
        );
        eprintln!("python3 not found: skipping the Python example test");
        return;
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/udp_listen.py");
    let mut child = Command::new("python3")
        .args([script, "--once", "--timeout-s", "5", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let to = listening_addr(&mut err);
    // Through the real UDP output, batched two to a datagram.
    let mut cfg = UdpConfig::with_destinations(vec![Destination::new(to)]);
    cfg.samples_per_datagram = 2;
    let (mut u, _c) = udp_output(cfg);
    u.send(&rate_sample(1));
    u.send(&full_sample());
    let out = child.wait_with_output().unwrap();
    u.finish();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = parse_lines(&out.stdout);
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].t_board_us, rate_sample(1).t_board_us);
    assert_eq!(s[0].host_unix_ns, rate_sample(1).host_unix_ns);
    assert_eq!(s[0].angular_velocity.unwrap().y, f32r(-0.1));
    assert_eq!(s[0].angular_velocity_covariance[4], f32r(2e-8));
    assert_eq!(s[0].orientation_covariance[0], -1.0);
    let b = s[1].bias.unwrap();
    assert_eq!((b.x, b.y, b.z), (f32r(1e-5), f32r(-2e-5), f32r(3e-5)));
    assert_eq!(s[1].attitude_flags, 8);
    assert_eq!(s[1].status, Status::ATTITUDE_INITIALISED.0);
}

#[test]
fn systemd_unit_verifies() {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_err()
    {
        assert!(
            std::env::var_os("CI").is_none(),
            "systemd-analyze is required under CI (Debian package systemd)"
        );
        eprintln!("systemd-analyze not found: skipping the unit check");
        return;
    }
    let unit = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/packaging/vgyro.service"
    ))
    .unwrap();
    assert!(unit.contains("ExecStart=/usr/local/bin/vgyro run --config /etc/vgyro/vgyro.toml"));
    // verify checks that ExecStart exists: point it at the binary under test.
    let dir = std::env::temp_dir().join(format!("vgyro-unit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("vgyro.service");
    std::fs::write(&path, unit.replace("/usr/local/bin/vgyro", bin_path())).unwrap();
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // Unknown keys are only warnings for systemd-analyze: fail on any line about the unit.
    assert!(!stderr.contains("vgyro.service"), "{stderr}");
}

#[test]
fn spec_test_vector_decodes_and_reencodes() {
    let spec =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/SPEC.md")).unwrap();
    let block = spec
        .split("```vgyro-udp-vector\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("the UDP test vector in SPEC.md");
    let bytes: Vec<u8> = block
        .split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).unwrap())
        .collect();
    let (h, s) = decode_binary(&bytes).unwrap();
    assert_eq!((h.seq, h.count), (1, 1));
    let want = UdpSample {
        t_board_us: 1_000_000,
        board_seq: 42,
        n_valid: 3,
        fused: [0.5, -0.25, 0.125],
        fused_var: [1.0 / 1024.0, 1.0 / 2048.0, 1.0 / 4096.0],
        ..UdpSample::EMPTY
    };
    let got = s[0];
    assert_eq!(
        (got.t_board_us, got.board_seq, got.n_valid, got.host_unix_ns),
        (1_000_000, 42, 3, None)
    );
    assert_eq!((got.fused, got.fused_var), (want.fused, want.fused_var));
    assert!(got.quat.iter().chain(&got.average).all(|x| x.is_nan()));
    let mut d = Vec::new();
    encode_binary(1, &[want], &mut d);
    assert_eq!(d, bytes);
}
