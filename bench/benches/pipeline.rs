//! vgyro benchmarks (`cargo bench -p vgyro-bench`, or one group:
//! `cargo bench -p vgyro-bench -- decoder|ring|replay|filter|nalgebra`).
//!
//! - decoder: vgyro-protocol on N = 3 and N = 16 streams beside the `mavlink` crate parsing
//!   MAVLink v2 HIGHRES_IMU messages from a byte buffer, in the same run;
//! - ring: reader thread -> filter thread hand-off, rtrb (what the daemon uses) against
//!   crossbeam's ArrayQueue and crossbeam-channel: saturated throughput, and the hand-off
//!   latency at a paced rate with the daemon's park/unpark wake-up;
//! - replay: a one-hour N = 3 dump through the whole pipeline, as `vgyro replay` runs it;
//! - filter: one 200 Hz step of the estimators (N = 3 aligned, N = 16 general mounting);
//! - nalgebra: the hand-written per-sample kernels beside the same computation on
//!   nalgebra's fixed-size types (the whitening factor of `seqkf.rs` and `olc.rs`, one
//!   aligned-axis and one stacked filter step against a dense fixed-size Kalman filter).
//!
//! Timings are medians of repeated runs after a warm-up; percentiles come from every
//! individual measurement.

use std::hint::black_box;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use vgyro::daemon::frame::RxFrame;
use vgyro::sim::rng::Stream;
use vgyro_protocol::{encode_sample, Decoder, Frame, Sample, Status, MAX_GYROS};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn percentile(sorted: &[u64], q: f64) -> u64 {
    let i = ((sorted.len() as f64 * q).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

/// A pseudo-random stream of `frames` sample frames with `n` gyros.
fn vgyro_stream(n: usize, frames: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(frames * (36 + 6 * n));
    let mut rng = Stream::new(0x9E37_79B9_7F4A_7C15, 0);
    let mut buf = [0u8; vgyro_protocol::MAX_FRAME_LEN];
    for k in 0..frames {
        let mut gyro = [[0i16; 3]; MAX_GYROS];
        for g in gyro.iter_mut().take(n) {
            for c in g.iter_mut() {
                *c = (rng.next_u64() >> 48) as i16;
            }
        }
        let s = Sample {
            seq: k as u16,
            t_us: (k as u32).wrapping_mul(5000),
            n_gyros: n as u8,
            status: Status(Status::TEMP_VALID),
            temp: 2500,
            accel: [1, 2, 4096],
            mag: [100, 200, -300],
            gyro,
        };
        let len = encode_sample(&s, &mut buf).expect("valid sample");
        out.extend_from_slice(&buf[..len]);
    }
    out
}

fn decode_vgyro(bytes: &[u8], chunk: usize) -> u64 {
    let mut d = Decoder::new();
    let mut frames = 0u64;
    for c in bytes.chunks(chunk) {
        let mut rest = c;
        loop {
            let (out, r) = d.feed(rest);
            rest = r;
            match out {
                Some(Ok(f)) => {
                    black_box(&f);
                    frames += 1;
                }
                Some(Err(_)) => {}
                None => break,
            }
        }
    }
    assert_eq!(d.stats().crc_errors, 0);
    frames
}

fn mavlink_stream(frames: usize) -> Vec<u8> {
    use mavlink::dialects::common::{MavMessage, HIGHRES_IMU_DATA};
    let header = mavlink::MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut out = Vec::with_capacity(frames * 80);
    for k in 0..frames {
        let msg = MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
            time_usec: k as u64 * 5000,
            xacc: 0.1,
            yacc: 0.2,
            zacc: 9.8,
            xgyro: 0.001 * (k % 100) as f32,
            ygyro: -0.002,
            zgyro: 0.003,
            xmag: 0.2,
            ymag: 0.0,
            zmag: 0.4,
            abs_pressure: 1013.0,
            diff_pressure: 0.0,
            pressure_alt: 10.0,
            temperature: 25.0,
            ..Default::default()
        });
        let h = mavlink::MavHeader {
            sequence: k as u8,
            ..header
        };
        mavlink::write_v2_msg(&mut out, h, &msg).expect("write to a Vec");
    }
    out
}

fn decode_mavlink(bytes: &[u8]) -> u64 {
    let mut r = mavlink::MavlinkReader::with_capacity(1 << 16, bytes);
    let mut n = 0u64;
    while let Ok((_h, m)) =
        r.read_message::<mavlink::dialects::common::MavMessage>(mavlink::MavlinkVersion::V2)
    {
        black_box(&m);
        n += 1;
    }
    n
}

fn time_it(reps: usize, mut f: impl FnMut() -> u64) -> (f64, u64) {
    f(); // warm-up
    let mut t = Vec::new();
    let mut n = 0;
    for _ in 0..reps {
        let t0 = Instant::now();
        n = f();
        t.push(t0.elapsed().as_secs_f64());
    }
    (median(t), n)
}

fn bench_decoder() {
    println!("## decoder (median of 5, whole buffer unless noted)");
    println!("| stream | frame bytes | MB/s | M frames/s |");
    println!("| --- | --- | --- | --- |");
    for n in [3usize, 16] {
        let frames = 1_000_000;
        let buf = vgyro_stream(n, frames);
        for (label, chunk) in [
            ("whole", buf.len()),
            ("4 KiB reads", 4096),
            ("64 B reads", 64),
        ] {
            let (t, got) = time_it(5, || decode_vgyro(&buf, chunk));
            assert_eq!(got, frames as u64);
            println!(
                "| vgyro N = {n}, {label} | {} | {:.0} | {:.2} |",
                36 + 6 * n,
                buf.len() as f64 / t / 1e6,
                got as f64 / t / 1e6
            );
        }
    }
    let frames = 1_000_000;
    let buf = mavlink_stream(frames);
    let (t, got) = time_it(5, || decode_mavlink(&buf));
    assert_eq!(got, frames as u64);
    println!(
        "| MAVLink v2 HIGHRES_IMU (mavlink 0.21) | {} | {:.0} | {:.2} |",
        buf.len() / frames,
        buf.len() as f64 / t / 1e6,
        got as f64 / t / 1e6
    );
    println!(
        "CRC-32C hardware path: {}",
        vgyro_protocol::crc::hardware_accelerated()
    );
}

fn rx(k: u64) -> RxFrame {
    RxFrame {
        frame: Frame::Sample(Sample {
            seq: k as u16,
            t_us: k as u32,
            n_gyros: 3,
            status: Status(0),
            temp: 0,
            accel: [0; 3],
            mag: [0; 3],
            gyro: [[0; 3]; MAX_GYROS],
        }),
        host_ns: 0,
        offset: k,
        source: 0,
    }
}

type Producer = Box<dyn FnMut(RxFrame) + Send>;
type Consumer = Box<dyn FnMut() -> Option<RxFrame> + Send>;

/// The three queues behind one interface, each with the daemon's wake-up scheme (the
/// producer unparks the consumer after a push; the consumer parks when empty).
enum Q {
    Rtrb(
        vgyro::daemon::ring::RingProducer,
        vgyro::daemon::ring::RingConsumer,
    ),
    ArrayQueue(Arc<crossbeam_queue::ArrayQueue<RxFrame>>),
    Channel(
        crossbeam_channel::Sender<RxFrame>,
        crossbeam_channel::Receiver<RxFrame>,
    ),
}

fn ring_run(kind: &str, frames: u64, pace: Option<Duration>, busy: bool) -> (f64, Vec<u64>) {
    let q = match kind {
        "rtrb" => {
            let (p, c) = vgyro::daemon::ring::ring(4096, vgyro::daemon::ring::FullPolicy::Wait);
            Q::Rtrb(p, c)
        }
        "ArrayQueue" => Q::ArrayQueue(Arc::new(crossbeam_queue::ArrayQueue::new(4096))),
        _ => {
            let (s, r) = crossbeam_channel::bounded(4096);
            Q::Channel(s, r)
        }
    };
    let epoch = Instant::now();
    let done = Arc::new(AtomicBool::new(false));
    // Split into producer and consumer halves.
    let (mut prod, mut cons): (Producer, Consumer);
    let consumer_ready = Arc::new(std::sync::Mutex::new(None::<std::thread::Thread>));
    match q {
        Q::Rtrb(mut p, mut c) => {
            let slot = consumer_ready.clone();
            let mut set = false;
            prod = Box::new(move |f| {
                if !set {
                    if let Some(t) = slot.lock().unwrap().clone() {
                        p.set_consumer_thread(t);
                        set = true;
                    }
                }
                p.push(f);
            });
            cons = Box::new(move || c.pop());
        }
        Q::ArrayQueue(a) => {
            let a2 = a.clone();
            let slot = consumer_ready.clone();
            prod = Box::new(move |mut f| {
                while let Err(back) = a.push(f) {
                    f = back;
                    std::thread::yield_now();
                }
                if let Some(t) = slot.lock().unwrap().as_ref() {
                    t.unpark();
                }
            });
            cons = Box::new(move || a2.pop());
        }
        Q::Channel(s, r) => {
            prod = Box::new(move |f| {
                let _ = s.send(f);
            });
            cons = Box::new(move || r.recv_timeout(Duration::from_millis(20)).ok());
        }
    }
    let blocking_channel = kind == "channel";
    let d2 = done.clone();
    let slot = consumer_ready.clone();
    let consumer = std::thread::spawn(move || {
        *slot.lock().unwrap() = Some(std::thread::current());
        let mut lat = Vec::with_capacity(frames as usize);
        let mut got = 0u64;
        while got < frames {
            match cons() {
                Some(f) => {
                    let now = epoch.elapsed().as_nanos() as u64;
                    lat.push(now.saturating_sub(f.host_ns));
                    got += 1;
                }
                None if blocking_channel => {}
                None if busy => std::hint::spin_loop(),
                None => std::thread::park_timeout(Duration::from_millis(20)),
            }
        }
        d2.store(true, Ordering::Relaxed);
        lat
    });
    while consumer_ready.lock().unwrap().is_none() {
        std::thread::yield_now();
    }
    let t0 = Instant::now();
    for k in 0..frames {
        if let Some(p) = pace {
            // The producer sleeps between frames, as a reader task waits in epoll; the
            // frame is stamped after it wakes, so its own wake-up jitter is not counted.
            let due = p * k as u32;
            let now = t0.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        let mut f = rx(k);
        f.host_ns = epoch.elapsed().as_nanos() as u64;
        prod(f);
    }
    let lat = consumer.join().expect("consumer");
    let t = t0.elapsed().as_secs_f64();
    (frames as f64 / t, lat)
}

fn bench_ring() {
    println!(
        "## ring hand-off, reader thread -> filter thread (capacity 4096 frames of {} bytes)",
        std::mem::size_of::<RxFrame>()
    );
    println!("| queue | saturated M frames/s | paced 2 kHz: p50 latency us | p99 us | max us |");
    println!("| --- | --- | --- | --- | --- |");
    for (kind, busy) in [
        ("rtrb", false),
        ("ArrayQueue", false),
        ("channel", false),
        ("rtrb", true),
    ] {
        let (rate, _) = ring_run(kind, 5_000_000, None, busy);
        let (_, mut lat) = ring_run(kind, 4000, Some(Duration::from_micros(500)), busy);
        lat.sort_unstable();
        println!(
            "| {kind}{} | {:.1} | {:.1} | {:.1} | {:.1} |",
            if busy {
                ", busy-poll consumer"
            } else {
                ", parking consumer"
            },
            rate / 1e6,
            percentile(&lat, 0.5) as f64 / 1e3,
            percentile(&lat, 0.99) as f64 / 1e3,
            *lat.last().unwrap_or(&0) as f64 / 1e3
        );
    }
}

fn bench_replay() {
    let dir = std::env::temp_dir().join("vgyro-bench");
    std::fs::create_dir_all(&dir).expect("temp dir");
    let cfg_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/demo.toml");
    let cfg = vgyro::config::Config::load(&cfg_path).expect("config/demo.toml");
    let dump = dir.join("hour_n3.bin");
    let model = cfg.simulator.clone().expect("demo has [simulator]");
    if std::fs::metadata(&dump).map(|m| m.len()).unwrap_or(0) < 38_000_000 {
        let t0 = Instant::now();
        let mut f = std::io::BufWriter::new(std::fs::File::create(&dump).expect("dump"));
        vgyro::sim::board::write_stream(&model, 1, 3600.0, None, &mut f, None).expect("simulate");
        println!(
            "(simulated the one-hour dump in {:.1} s)",
            t0.elapsed().as_secs_f64()
        );
    }
    println!("## replay of a one-hour N = 3 dump (720,000 frames) through the pipeline");
    println!("| estimators | output | wall s | x real time |");
    println!("| --- | --- | --- | --- |");
    let mut no_fusion = cfg.clone();
    no_fusion.fusion = None;
    no_fusion.attitude = None;
    let mut first_level = cfg.clone();
    first_level.attitude = None;
    for (label, c) in [
        ("average only (backbone)", &no_fusion),
        ("average + OLC + Kalman", &first_level),
        ("both levels (+ attitude)", &cfg),
    ] {
        for csv in [false, true] {
            let out = vgyro::daemon::pipeline::OutputOptions {
                csv: csv.then(|| dir.join("hour.csv")),
                log_seconds: false,
                udp: None,
                rrd: None,
                viewer: None,
                web_viewer: None,
                mcap: None,
            };
            let mut t = Vec::new();
            for _ in 0..3 {
                let t0 = Instant::now();
                let s = vgyro::daemon::pipeline::replay(
                    c,
                    &dump,
                    vgyro::daemon::source::replay::Pacing::Fast,
                    vgyro::daemon::source::replay::Chunking::Fixed(1 << 16),
                    &out,
                )
                .expect("replay");
                assert_eq!(s.output.rows, 720_000);
                t.push(t0.elapsed().as_secs_f64());
            }
            let m = median(t);
            println!(
                "| {label} | {} | {m:.3} | {:.0} |",
                if csv { "CSV" } else { "none" },
                3600.0 / m
            );
        }
    }
}

fn bench_filter() {
    use vgyro::daemon::estimators::EstimatorBank;
    println!("## one 200 Hz estimator step (OLC + Kalman [+ attitude]), all three axes");
    println!("| array | filter | p50 us | p99 us |");
    println!("| --- | --- | --- | --- |");
    for (n, skew, with_attitude) in [(3usize, false, false), (3, false, true), (16, true, false)] {
        let noise = vgyro::estimation::fusion::ArrayNoise::from_datasheet(
            &vec![0.3; n],
            &vec![3.0; n],
            &vgyro::estimation::fusion::Correlation::Uniform(0.3),
            &vgyro::estimation::fusion::Correlation::Uniform(0.3),
        )
        .expect("noise");
        let settings = vgyro::daemon::estimators::FusionSettings {
            noise,
            rate_model: vgyro::estimation::fusion::RateModel::BandwidthHz(10.0),
            kind: vgyro::daemon::estimators::FilterKind::Auto,
            tikhonov: vgyro::estimation::fusion::DEFAULT_TIKHONOV,
            init: Default::default(),
        };
        let mounting: Vec<_> = (0..n)
            .map(|i| {
                if skew {
                    vgyro::estimation::mounting::from_rpy_deg([
                        10.0 * i as f64,
                        7.0 * i as f64,
                        13.0 * i as f64,
                    ])
                } else {
                    vgyro::estimation::mounting::IDENTITY
                }
            })
            .collect();
        let mut bank = EstimatorBank::new(&settings, &mounting, 0.005).expect("bank");
        if with_attitude {
            bank.with_attitude(&vgyro::estimation::attitude::AttitudeSettings {
                initial_attitude: vgyro::estimation::attitude::InitialAttitude::Quaternion {
                    q: [1.0, 0.0, 0.0, 0.0],
                },
                ..vgyro::estimation::attitude::AttitudeSettings::DEFAULT
            })
            .expect("attitude");
        }
        let mut s = vgyro::daemon::front_end::SiSample {
            t_s: 0.0,
            t_board_us: 0,
            host_ns: 0,
            seq: 0,
            dt_s: 0.005,
            gap: false,
            reset: false,
            n_gyros: n,
            valid_mask: ((1u32 << n) - 1) as u16,
            gyro_sensor: [[0.0; 3]; MAX_GYROS],
            gyro_body: [[0.0; 3]; MAX_GYROS],
            accel_m_s2: [0.0, 0.0, 9.80665],
            accel_saturated: false,
            mag_ut: [25.0, 0.0, -43.3],
            mag_fresh: false,
            mag_saturated: false,
            temp_c: None,
            average: [0.0; 3],
        };
        let mut rng = Stream::new(1, 0);
        let mut times = Vec::with_capacity(100_000);
        for k in 0..120_000 {
            for g in s.gyro_sensor.iter_mut().take(n) {
                for c in g.iter_mut() {
                    *c = (rng.next_u64() >> 40) as f64 * 1e-9;
                }
            }
            s.mag_fresh = k % 2 == 0;
            let t0 = Instant::now();
            black_box(bank.step(black_box(&s)));
            let dt = t0.elapsed().as_nanos() as u64;
            if k >= 20_000 {
                times.push(dt);
            }
        }
        times.sort_unstable();
        println!(
            "| N = {n} | {}{} | {:.2} | {:.2} |",
            if bank.stacked {
                "stacked, general mounting"
            } else {
                "aligned"
            },
            if with_attitude {
                " + attitude (mag every 2nd sample)"
            } else {
                ""
            },
            percentile(&times, 0.5) as f64 / 1e3,
            percentile(&times, 0.99) as f64 / 1e3
        );
    }
}

/// A dense Kalman filter on nalgebra's fixed-size types: the same model as the crate's
/// virtual gyros (F = I, `P += Q_d`, `z = H x + v`, `R_d`), updated in one block with a
/// Cholesky solve of `S = H P H' + R_d` and the Joseph form. The side-by-side reference of
/// the hand-written sequential kernels (`estimation/fusion/seqkf.rs`).
struct DenseKf<const NS: usize, const NM: usize> {
    x: nalgebra::SVector<f64, NS>,
    p: nalgebra::SMatrix<f64, NS, NS>,
    h: nalgebra::SMatrix<f64, NM, NS>,
    q_d: nalgebra::SMatrix<f64, NS, NS>,
    r_d: nalgebra::SMatrix<f64, NM, NM>,
}

impl<const NS: usize, const NM: usize> DenseKf<NS, NM> {
    fn step(&mut self, z: &nalgebra::SVector<f64, NM>) {
        self.p += self.q_d;
        let pht = self.p * self.h.transpose();
        let s = self.h * pht + self.r_d;
        let Some(chol) = nalgebra::Cholesky::new(s) else {
            return;
        };
        let k = chol.solve(&pht.transpose()).transpose();
        self.x += k * (z - self.h * self.x);
        let a = nalgebra::SMatrix::<f64, NS, NS>::identity() - k * self.h;
        self.p = a * self.p * a.transpose() + k * self.r_d * k.transpose();
    }
}

/// One aligned-axis step, the hand core (`AxisFilter`) against [`DenseKf`] with the same
/// model and data, `NM` gyros (`NS = NM + 1` states): every channel valid, then channel 0
/// invalid throughout. The dense filter skips an invalid channel exactly by zeroing its
/// row of `H`, its innovation and its noise cross-covariances (its row then carries no
/// information and gets no gain), at full size.
fn aligned_axis_vs_dense<const NS: usize, const NM: usize>(
    draw: &mut impl FnMut() -> f64,
    dt: f64,
    q_omega: f64,
    init: &vgyro::estimation::fusion::FilterInit,
) {
    use vgyro::estimation::fusion::{ArrayNoise, AxisFilter, AxisModel, Correlation};
    const REPS: usize = 200_000;
    let noise = ArrayNoise::from_datasheet(
        &[0.3; NM],
        &[3.0; NM],
        &Correlation::Uniform(0.3),
        &Correlation::Uniform(0.3),
    )
    .expect("noise");
    let model = AxisModel::new(&noise, q_omega, dt);
    let ys: Vec<[f64; NM]> = (0..REPS).map(|_| std::array::from_fn(|_| draw())).collect();
    for masked in [false, true] {
        let mut hand = AxisFilter::new(&noise, q_omega, dt, init).expect("axis");
        let mut h =
            nalgebra::SMatrix::<f64, NM, NS>::from_iterator(model.h.to_na().iter().copied());
        let mut r_d =
            nalgebra::SMatrix::<f64, NM, NM>::from_iterator(model.r_d.to_na().iter().copied());
        let mut valid = [true; NM];
        if masked {
            valid[0] = false;
            h.row_mut(0).fill(0.0);
            let keep = r_d[(0, 0)];
            r_d.row_mut(0).fill(0.0);
            r_d.column_mut(0).fill(0.0);
            r_d[(0, 0)] = keep;
        }
        let mut dense = DenseKf::<NS, NM> {
            x: nalgebra::SVector::zeros(),
            p: nalgebra::SMatrix::from_diagonal(&nalgebra::SVector::<f64, NS>::from_fn(|i, _| {
                if i < NM {
                    init.bias_std.powi(2)
                } else {
                    init.rate_std.powi(2)
                }
            })),
            h,
            q_d: nalgebra::SMatrix::from_iterator(model.q_d.to_na().iter().copied()),
            r_d,
        };
        let (t_hand, _) = time_it(5, || {
            for y in &ys {
                black_box(hand.step(dt, black_box(y), &valid).expect("step"));
            }
            0
        });
        let (t_dense, _) = time_it(5, || {
            for y in &ys {
                let mut z = nalgebra::SVector::<f64, NM>::from(*black_box(y));
                if masked {
                    z[0] = 0.0;
                }
                dense.step(&z);
            }
            black_box(dense.x[NM]).to_bits()
        });
        // Same model, same data: the same estimate (to rounding).
        assert!(
            (hand.rate() - dense.x[NM]).abs() < 1e-9,
            "N = {NM}, masked {masked}: {} vs {}",
            hand.rate(),
            dense.x[NM]
        );
        println!(
            "| one aligned-axis step ({NS} states, {NM} channels{}) | N = {NM} | {:.0} | {:.0} | |",
            if masked { ", channel 0 invalid" } else { "" },
            t_hand / REPS as f64 * 1e9,
            t_dense / REPS as f64 * 1e9
        );
    }
}

/// The whitening of one group (`seqkf.rs`): `L^-1` of the `m x m` valid block of `R`.
fn whiten_hand(r: &[f64], m: usize, buf: &mut [f64]) -> f64 {
    use vgyro::estimation::fusion::matrix::{cholesky_in_place, lower_inverse_in_place};
    buf[..m * m].copy_from_slice(&r[..m * m]);
    if !cholesky_in_place(&mut buf[..m * m], m) {
        return f64::NAN;
    }
    lower_inverse_in_place(&mut buf[..m * m], m);
    buf[m * m - 1]
}

/// The same with nalgebra on the stack: the block padded with the identity to 16 x 16.
fn whiten_na_padded(r: &[f64], m: usize) -> f64 {
    let mut s = nalgebra::SMatrix::<f64, 16, 16>::identity();
    for i in 0..m {
        for j in 0..m {
            s[(i, j)] = r[i * m + j];
        }
    }
    let Some(c) = nalgebra::Cholesky::new(s) else {
        return f64::NAN;
    };
    let mut x = nalgebra::SMatrix::<f64, 16, 16>::identity();
    c.l_dirty().solve_lower_triangular_mut(&mut x);
    x[(m - 1, m - 1)]
}

/// The same at the exact size `M` (a filter would dispatch on `m` at run time).
fn whiten_na_fixed<const M: usize>(r: &[f64]) -> f64 {
    let s = nalgebra::SMatrix::<f64, M, M>::from_fn(|i, j| r[i * M + j]);
    let Some(c) = nalgebra::Cholesky::new(s) else {
        return f64::NAN;
    };
    let mut x = nalgebra::SMatrix::<f64, M, M>::identity();
    c.l_dirty().solve_lower_triangular_mut(&mut x);
    x[(M - 1, M - 1)]
}

/// Hand-written kernels against nalgebra, same inputs, same run: the whitening factor of
/// `seqkf.rs` / `olc.rs`, and one filter step (N = 3 aligned axis, N = 16 stacked).
// The dense model is filled indexed as its equations are written (H[3g + a][3N + c]).
#[allow(clippy::needless_range_loop)]
fn bench_nalgebra() {
    use vgyro::estimation::fusion::{
        ArrayNoise, Correlation, FilterInit, StackedFilter, VirtualGyro,
    };
    println!("## hand-written kernels against nalgebra (median of 5 runs, ns per call)");
    println!("| kernel | size | hand | nalgebra padded 16x16 | nalgebra exact size |");
    println!("| --- | --- | --- | --- | --- |");
    const REPS: usize = 200_000;
    for m in [3usize, 8, 16] {
        let noise = ArrayNoise::from_datasheet(
            &vec![0.3; m],
            &vec![3.0; m],
            &Correlation::Uniform(0.3),
            &Correlation::Uniform(0.3),
        )
        .expect("noise");
        let r = noise.r().as_slice().to_vec();
        let mut buf = vec![0.0; m * m];
        let (hand, a) = time_it(5, || {
            let mut acc = 0.0;
            for _ in 0..REPS {
                acc += whiten_hand(black_box(&r), m, &mut buf);
            }
            acc.to_bits()
        });
        let (padded, b) = time_it(5, || {
            let mut acc = 0.0;
            for _ in 0..REPS {
                acc += whiten_na_padded(black_box(&r), m);
            }
            acc.to_bits()
        });
        let fixed_one = |r: &[f64]| match m {
            3 => whiten_na_fixed::<3>(r),
            8 => whiten_na_fixed::<8>(r),
            _ => whiten_na_fixed::<16>(r),
        };
        let (fixed, c) = time_it(5, || {
            let mut acc = 0.0;
            for _ in 0..REPS {
                acc += fixed_one(black_box(&r));
            }
            acc.to_bits()
        });
        // The three compute the same factor (last diagonal entry of L^-1).
        let (a, b, c) = (f64::from_bits(a), f64::from_bits(b), f64::from_bits(c));
        assert!((a - b).abs() <= 1e-9 * a.abs() && (a - c).abs() <= 1e-9 * a.abs());
        let ns = |t: f64| t / REPS as f64 * 1e9;
        println!(
            "| whitening L^-1 (Cholesky + triangular inverse) | m = {m} | {:.0} | {:.0} | {:.0} |",
            ns(hand),
            ns(padded),
            ns(fixed)
        );
    }

    println!("| kernel | size | hand (seqkf.rs) | nalgebra dense fixed-size | |");
    let dt = 0.005;
    let init = FilterInit::default();
    let q_omega = 1.0;
    let mut rng = Stream::new(7, 0);
    let mut draw = move || (rng.next_u64() >> 40) as f64 * 1e-9;
    // One aligned axis (N + 1 states, N channels), every channel valid and with channel 0
    // invalid throughout.
    aligned_axis_vs_dense::<4, 3>(&mut draw, dt, q_omega, &init);
    aligned_axis_vs_dense::<9, 8>(&mut draw, dt, q_omega, &init);
    aligned_axis_vs_dense::<17, 16>(&mut draw, dt, q_omega, &init);
    // N = 16 stacked, general mounting: 51 states, 48 channels.
    {
        const N: usize = 16;
        let noise = ArrayNoise::from_datasheet(
            &[0.3; N],
            &[3.0; N],
            &Correlation::Uniform(0.3),
            &Correlation::Uniform(0.3),
        )
        .expect("noise");
        let mounting: Vec<_> = (0..N)
            .map(|i| {
                vgyro::estimation::mounting::from_rpy_deg([
                    10.0 * i as f64,
                    7.0 * i as f64,
                    13.0 * i as f64,
                ])
            })
            .collect();
        let mut hand = StackedFilter::new(&noise, &mounting, q_omega, dt, &init).expect("stacked");
        let mut dense = Box::new(DenseKf::<51, 48> {
            x: nalgebra::SVector::zeros(),
            p: nalgebra::SMatrix::zeros(),
            h: nalgebra::SMatrix::zeros(),
            q_d: nalgebra::SMatrix::zeros(),
            r_d: nalgebra::SMatrix::zeros(),
        });
        for i in 0..3 * N + 3 {
            dense.p[(i, i)] = if i < 3 * N {
                init.bias_std.powi(2)
            } else {
                init.rate_std.powi(2)
            };
        }
        for c in 0..3 {
            dense.q_d[(3 * N + c, 3 * N + c)] = dt * q_omega;
        }
        for g in 0..N {
            for a in 0..3 {
                let row = 3 * g + a;
                dense.h[(row, row)] = 1.0;
                for c in 0..3 {
                    dense.h[(row, 3 * N + c)] = mounting[g][a][c];
                }
                for j in 0..N {
                    dense.q_d[(row, 3 * j + a)] = dt * noise.q_b()[(g, j)];
                    dense.r_d[(row, 3 * j + a)] = noise.r()[(g, j)] / dt;
                }
            }
        }
        let reps = REPS / 50;
        let ys: Vec<[[f64; 3]; N]> = (0..reps)
            .map(|_| std::array::from_fn(|_| [draw(), draw(), draw()]))
            .collect();
        let valid = [[true; 3]; N];
        let (t_hand, _) = time_it(5, || {
            for y in &ys {
                black_box(hand.step(dt, black_box(y), &valid).expect("step"));
            }
            0
        });
        let (t_dense, _) = time_it(5, || {
            for y in &ys {
                let z = nalgebra::SVector::<f64, 48>::from_fn(|k, _| y[k / 3][k % 3]);
                dense.step(black_box(&z));
            }
            black_box(dense.x[3 * N]).to_bits()
        });
        let (h, d) = (hand.rate().omega[0], dense.x[3 * N]);
        assert!((h - d).abs() < 1e-9, "{h} vs {d}");
        println!(
            "| one stacked step (51 states, 48 channels) | N = 16 | {:.0} | {:.0} | |",
            t_hand / reps as f64 * 1e9,
            t_dense / reps as f64 * 1e9
        );
    }
}

fn main() {
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |name: &str| filter.is_empty() || filter.iter().any(|f| name.contains(f.as_str()));
    println!(
        "# vgyro benchmarks ({} cores)",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    );
    if want("decoder") {
        bench_decoder();
    }
    if want("ring") {
        bench_ring();
    }
    if want("filter") {
        bench_filter();
    }
    if want("nalgebra") || want("whitening") {
        bench_nalgebra();
    }
    if want("replay") {
        bench_replay();
    }
}
