//! The simulator against independent truth: closed forms, hand computations and
//! statistics whose tolerances follow from the sample size (5 standard errors).
// Channels are indexed [gyro][axis] as in the notes.

use vgyro::estimation::units::{
    BIAS_INSTABILITY_FLOOR, DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H,
};
use vgyro::sim::{
    AccelBurst, AntiAliasParam, AxisParam, GyroOverride, HarmonicParams, LinearAccelParams,
    MotionParams, OutlierParams, RateStep, SimParams, SimStep, Simulator, VibrationParams,
};

type Mat3 = [[f64; 3]; 3];
const I3: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn sim_with(p: &SimParams, mounting: &[Mat3]) -> Simulator {
    let m = p.validate(mounting.len(), mounting).unwrap();
    Simulator::new(&m, p.seed)
}

fn sim(p: &SimParams, n: usize) -> Simulator {
    sim_with(p, &vec![I3; n])
}

fn run(s: &mut Simulator, n: usize) -> Vec<SimStep> {
    (0..n).map(|_| s.next_sample()).collect()
}

fn steps(list: Vec<RateStep>) -> MotionParams {
    MotionParams::Steps { steps: list }
}

fn step(start_s: f64, duration_s: f64, axis: &str, rate_deg_s: f64) -> RateStep {
    RateStep {
        start_s,
        duration_s,
        axis: Some(AxisParam::Name(axis.into())),
        rate_deg_s: Some(rate_deg_s),
        rate_vector_deg_s: None,
    }
}

fn corr(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

fn rms(a: &[f64]) -> f64 {
    let n = a.len() as f64;
    let m = a.iter().sum::<f64>() / n;
    (a.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// Gyro `i` axis `a` in rad/s from the counts and the descriptor's scale.
fn gyro_si(s: &Simulator, steps: &[SimStep], i: usize, a: usize) -> Vec<f64> {
    let scale = f64::from(s.descriptor().gyro_scale[i]);
    steps
        .iter()
        .map(|st| f64::from(st.sample.gyro[i][a]) * scale)
        .collect()
}

#[test]
fn same_seed_same_frames_other_seed_other_frames() {
    let p = SimParams {
        motion: MotionParams::Random {
            rms_deg_s: 30.0,
            bandwidth_hz: 2.0,
            components: 16,
        },
        drop_probability: 0.1,
        ..SimParams::default()
    };
    let a = run(&mut sim(&p, 3), 300);
    let b = run(&mut sim(&p, 3), 300);
    assert_eq!(a, b);
    let c = run(
        &mut sim(
            &SimParams {
                seed: 2,
                ..p.clone()
            },
            3,
        ),
        300,
    );
    assert_ne!(a[10].sample.gyro, c[10].sample.gyro);
    assert_ne!(a[10].truth.q, c[10].truth.q);
}

#[test]
fn changing_the_motion_does_not_change_the_noise_draws() {
    // Noise streams are independent of the motion stream: with only white noise and the
    // same seed, the pre-quantization readings minus the ideal rate agree to rounding.
    let base = SimParams {
        arw_deg_per_sqrt_h: 1.0,
        ..SimParams::ideal()
    };
    let moving = SimParams {
        motion: MotionParams::Random {
            rms_deg_s: 10.0,
            bandwidth_hz: 1.0,
            components: 4,
        },
        ..base.clone()
    };
    let a = run(&mut sim(&base, 2), 100);
    let b = run(&mut sim(&moving, 2), 100);
    for (x, y) in a.iter().zip(&b) {
        for i in 0..2 {
            for k in 0..3 {
                let n_b = y.gyro_rad_s[i][k] - y.truth.omega_rad_s[k];
                assert!((x.gyro_rad_s[i][k] - n_b).abs() < 1e-15);
            }
        }
    }
}

#[test]
fn white_noise_std_and_cross_correlation_match_arw_and_rho_n() {
    let m = 20_000;
    let arw = 2.0;
    let sigma = arw * DEG_PER_SQRT_H / (1.0f64 / 200.0).sqrt();
    for rho in [0.5, -0.4] {
        let p = SimParams {
            arw_deg_per_sqrt_h: arw,
            // LSB 5.3e-6 rad/s against sigma 8.2e-3 rad/s: rounding adds 3e-7 relative.
            gyro_full_scale_deg_s: 10.0,
            rho_n: rho,
            ..SimParams::ideal()
        };
        let mut s = sim(&p, 3);
        let st = run(&mut s, m);
        let y: Vec<Vec<Vec<f64>>> = (0..3)
            .map(|i| (0..3).map(|a| gyro_si(&s, &st, i, a)).collect())
            .collect();
        let mut pooled = 0.0;
        for yi in &y {
            for ya in yi {
                pooled += rms(ya).powi(2);
            }
        }
        let pooled = (pooled / 9.0).sqrt();
        eprintln!(
            "rho_n {rho}: white std / (N / sqrt(dt)) = {:.5}",
            pooled / sigma
        );
        // Standard error of a std over 9 * m values: 1 / sqrt(2 * 9 m) = 0.17 %.
        assert!(
            (pooled / sigma - 1.0).abs() < 5.0 / (18.0 * m as f64).sqrt(),
            "{pooled} vs {sigma}"
        );
        let se = (1.0 - rho * rho) / (m as f64).sqrt();
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            for a in 0..3 {
                let r = corr(&y[i][a], &y[j][a]);
                eprintln!("rho_n {rho}: gyros {i},{j} axis {a}: {r:.4}");
                assert!(
                    (r - rho).abs() < 5.0 * se,
                    "rho {rho}: gyros {i},{j} axis {a}: {r}"
                );
            }
            // Different axes are independent.
            let r = corr(&y[i][0], &y[j][1]);
            assert!(r.abs() < 5.0 / (m as f64).sqrt(), "cross-axis {r}");
        }
    }
}

/// Per-sample increments of the true bias of gyro `i`, axis `a`.
fn bias_increments(st: &[SimStep], i: usize, a: usize) -> Vec<f64> {
    st.windows(2)
        .map(|w| w[1].truth.bias_rad_s[i][a] - w[0].truth.bias_rad_s[i][a])
        .collect()
}

#[test]
fn rrw_increments_have_std_k_sqrt_dt_and_correlation_rho_b() {
    let m = 20_000;
    let k = 50.0;
    let expect = k * DEG_PER_H_PER_SQRT_H * (1.0f64 / 200.0).sqrt();
    for (n, rho) in [(3, 0.6), (4, -0.3)] {
        let p = SimParams {
            rrw_deg_per_h_per_sqrt_h: k,
            rho_b: rho,
            ..SimParams::ideal()
        };
        let st = run(&mut sim(&p, n), m + 1);
        // RRW starts at zero; with no turn-on bias the first bias is exactly 0.
        assert_eq!(st[0].truth.bias_rad_s[0], [0.0; 3]);
        let d: Vec<Vec<Vec<f64>>> = (0..n)
            .map(|i| (0..3).map(|a| bias_increments(&st, i, a)).collect())
            .collect();
        for di in &d {
            for da in di {
                let s = rms(da);
                assert!(
                    (s / expect - 1.0).abs() < 5.0 / (2.0 * m as f64).sqrt(),
                    "{s} vs {expect}"
                );
            }
        }
        let se = (1.0 - rho * rho) / (m as f64).sqrt();
        for a in 0..3 {
            let r = corr(&d[0][a], &d[n - 1][a]);
            eprintln!("rho_b {rho}: axis {a} increment correlation {r:.4}");
            assert!((r - rho).abs() < 5.0 * se, "rho_b {rho}: {r}");
        }
    }
}

#[test]
fn flicker_drivers_share_rho_b() {
    // Every Gauss-Markov process of both gyros has the same phi, so increments of the
    // total flicker bias correlate exactly like the drivers: rho_b.
    let m = 20_000;
    let rho = -0.7;
    let p = SimParams {
        bias_instability_deg_per_h: 100.0,
        bias_instability_tau_min_s: 0.1,
        bias_instability_tau_max_s: 10.0,
        rho_b: rho,
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 2), m + 1);
    let se = (1.0 - rho * rho) / (m as f64).sqrt();
    for a in 0..3 {
        let r = corr(&bias_increments(&st, 0, a), &bias_increments(&st, 1, a));
        assert!((r - rho).abs() < 5.0 * se, "{r}");
    }
}

/// Overlapping Allan variance of rate samples `y` at period `tau0`, cluster size `m`
/// (the formula of `filters.md`).
fn avar(y: &[f64], tau0: f64, m: usize) -> f64 {
    let mut theta = vec![0.0; y.len() + 1];
    for (k, v) in y.iter().enumerate() {
        theta[k + 1] = theta[k] + tau0 * v;
    }
    let big_m = y.len();
    let tau = m as f64 * tau0;
    let mut s = 0.0;
    for k in 0..=big_m - 2 * m {
        let d = theta[k + 2 * m] - 2.0 * theta[k + m] + theta[k];
        s += d * d;
    }
    s / (2.0 * tau * tau * (big_m - 2 * m + 1) as f64)
}

#[test]
fn flicker_only_gyro_has_a_flat_allan_deviation_at_0_664_b() {
    // 8 independent gyros x 3 axes = 24 realizations, 4000 s at 10 Hz, flat range
    // 1..100 s. At tau = 100 s each realization has M/m = 40 (about 11 % error); the
    // average of 24 is near 3 %, inside the 15 % bound.
    let b = 100.0;
    let fs = 10.0;
    let p = SimParams {
        sample_rate_hz: fs,
        bias_instability_deg_per_h: b,
        bias_instability_tau_min_s: 1.0,
        bias_instability_tau_max_s: 100.0,
        gyro_full_scale_deg_s: 5.0,
        ..SimParams::ideal()
    };
    let n = 8;
    let mut s = sim(&p, n);
    let st = run(&mut s, 40_000);
    let floor = BIAS_INSTABILITY_FLOOR * b * DEG_PER_H;
    for m in [10, 100, 1000] {
        let mut sum = 0.0;
        for i in 0..n {
            for a in 0..3 {
                sum += avar(&gyro_si(&s, &st, i, a), 1.0 / fs, m);
            }
        }
        let adev = (sum / (3 * n) as f64).sqrt();
        let ratio = adev / floor;
        eprintln!("tau {} s: ADEV / 0.664 B = {ratio:.4}", m as f64 / fs);
        assert!(
            (ratio - 1.0).abs() < 0.15,
            "tau {} s: ADEV / 0.664 B = {ratio}",
            m as f64 / fs
        );
    }
}

fn yaw_of_z_rotation(q: &[f64; 4]) -> f64 {
    2.0 * q[3].atan2(q[0])
}

#[test]
fn constant_yaw_rate_for_10_s_gives_yaw_rate_times_10_s() {
    let p = SimParams {
        motion: steps(vec![step(0.0, 100.0, "z", 10.0)]),
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), 2001);
    let t = &st[2000].truth;
    assert_eq!(t.t_s, 10.0);
    assert!((yaw_of_z_rotation(&t.q) - 100.0 * DEG).abs() < 1e-9);
    assert!(t.q[1].abs() < 1e-15 && t.q[2].abs() < 1e-15);
    assert_eq!(t.omega_rad_s, [0.0, 0.0, 10.0 * DEG]);
}

#[test]
fn a_step_starting_between_samples_is_integrated_exactly() {
    // 45 deg/s about x from t = 1.0025 s for 2 s: 90 deg of roll, q = [cos 45, sin 45, 0, 0].
    let p = SimParams {
        motion: steps(vec![step(1.0025, 2.0, "x", 45.0)]),
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), 801);
    let q = st[800].truth.q;
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!(
        (q[0] - h).abs() < 1e-12 && (q[1] - h).abs() < 1e-12,
        "{q:?}"
    );
    // At t = 1.0 s nothing had moved; at 1.005 s, 0.0025 s of rotation.
    assert_eq!(st[200].truth.q, [1.0, 0.0, 0.0, 0.0]);
    let roll = 2.0 * st[201].truth.q[1].atan2(st[201].truth.q[0]);
    assert!((roll - 45.0 * DEG * 0.0025).abs() < 1e-13);
}

#[test]
fn sine_returns_to_the_start_after_whole_periods() {
    let p = SimParams {
        motion: MotionParams::Sine {
            axis: AxisParam::Vector([0.0, 3.0, 4.0]),
            amplitude_deg_s: 90.0,
            frequency_hz: 0.5,
            phase_deg: 0.0,
        },
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), 801);
    // Quarter period (t = 0.5 s): rate = amplitude along (0, 0.6, 0.8).
    let w = st[100].truth.omega_rad_s;
    assert!((w[1] - 0.6 * 90.0 * DEG).abs() < 1e-12 && (w[2] - 0.8 * 90.0 * DEG).abs() < 1e-12);
    // Half period: angle = 2 A / (2 pi f) = 2 * 90 deg / pi about the axis.
    let ang = 2.0 * 90.0 / std::f64::consts::PI * DEG;
    let q = st[200].truth.q;
    assert!((q[0] - (ang / 2.0).cos()).abs() < 1e-12);
    assert!((q[2] - 0.6 * (ang / 2.0).sin()).abs() < 1e-12);
    // Two whole periods: back to the identity.
    let q = st[800].truth.q;
    assert!((q[0] - 1.0).abs() < 1e-12 && q[1].abs() < 1e-12 && q[2].abs() < 1e-12);
}

fn accel_si(s: &Simulator, st: &SimStep) -> [f64; 3] {
    let k = f64::from(s.descriptor().accel_scale);
    st.sample.accel.map(|c| f64::from(c) * k)
}

#[test]
fn accelerometer_reads_plus_g_up_and_rotates_with_roll() {
    let g = 9.80665;
    let mut s = sim(&SimParams::ideal(), 1);
    let half_lsb = f64::from(s.descriptor().accel_scale) / 2.0 + 1e-12;
    let a = accel_si(&s, &s.clone().next_sample());
    assert!(a[0].abs() <= half_lsb && a[1].abs() <= half_lsb && (a[2] - g).abs() <= half_lsb);
    // Roll 30 deg (about body x): C' [0, 0, g] = [0, g sin 30, g cos 30].
    let p = SimParams {
        initial_roll_deg: 30.0,
        ..SimParams::ideal()
    };
    s = sim(&p, 1);
    let st = s.next_sample();
    let a = accel_si(&s, &st);
    assert!(a[0].abs() <= half_lsb);
    assert!((a[1] - g * 0.5).abs() <= half_lsb, "{a:?}");
    assert!((a[2] - g * 3f64.sqrt() / 2.0).abs() <= half_lsb);
    assert!(!st.sample.status.accel_saturated());
}

#[test]
fn magnetometer_reproduces_intensity_dip_and_declination() {
    let p = SimParams {
        mag_intensity_ut: 50.0,
        mag_dip_deg: 60.0,
        mag_declination_deg: 10.0,
        ..SimParams::ideal()
    };
    let mut s = sim(&p, 1);
    let st = s.next_sample();
    let k = f64::from(s.descriptor().mag_scale);
    let m = st.sample.mag.map(|c| f64::from(c) * k);
    let h = m[0].hypot(m[1]);
    let dip = (-m[2]).atan2(h) / DEG;
    let decl = m[0].atan2(m[1]) / DEG;
    let f = (h * h + m[2] * m[2]).sqrt();
    // One count is 0.03 uT: 0.035 deg at 50 uT.
    assert!((dip - 60.0).abs() < 0.1, "dip {dip}");
    assert!((decl - 10.0).abs() < 0.1, "declination {decl}");
    assert!((f - 50.0).abs() < 0.05);
    // Hand check: the vertical component is -50 sin 60 = -43.30 uT (down).
    assert!((m[2] + 43.301_270).abs() < 0.03);
    assert!(st.sample.status.mag_fresh() && st.sample.status.temp_valid());
}

#[test]
fn the_magnetometer_residual_is_constant_per_seed_and_moves_no_other_draw() {
    // Turning, no noise: the reading minus the ideal field is the residual, the same in
    // the sensor axes in every sample of a seed (added in any other frame it would turn
    // with the board: 18 deg here), different between seeds, of the given size; every
    // other channel is what it is without it (its own substream).
    let clean = SimParams {
        mag_noise_ut: 0.0,
        motion: steps(vec![step(0.0, 1.0, "z", 90.0)]),
        ..SimParams::default()
    };
    let with = SimParams {
        mag_residual_ut: 0.5,
        ..clean.clone()
    };
    let mut residuals = Vec::new();
    for seed in 0..200u64 {
        let run_of = |p: &SimParams| {
            let p = SimParams { seed, ..p.clone() };
            run(&mut sim(&p, 1), 40)
        };
        let (a, b) = (run_of(&clean), run_of(&with));
        let d0: Vec<f64> = (0..3).map(|i| b[0].mag_ut[i] - a[0].mag_ut[i]).collect();
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.gyro_rad_s, y.gyro_rad_s);
            assert_eq!(x.accel_m_s2, y.accel_m_s2);
            for i in 0..3 {
                assert!((y.mag_ut[i] - x.mag_ut[i] - d0[i]).abs() < 1e-12);
            }
        }
        residuals.extend(d0);
    }
    let n = residuals.len() as f64;
    let std = (residuals.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    // 600 draws: the std's standard error is 0.5 / sqrt(1200) = 0.014 uT.
    assert!(
        (std - 0.5).abs() < 5.0 * 0.5 / (2.0 * n).sqrt(),
        "std {std}"
    );
    assert!(residuals[0] != residuals[3]);
}

#[test]
fn saturation_clips_and_sets_the_bit_of_that_gyro_only() {
    let p = SimParams {
        motion: steps(vec![step(0.0, 1.0, "z", 300.0)]),
        gyro: vec![GyroOverride {
            index: 1,
            gyro_full_scale_deg_s: Some(500.0),
            ..GyroOverride::default()
        }],
        accel_full_scale_g: 2.0,
        accel_burst: vec![AccelBurst {
            start_s: 0.5,
            duration_s: 0.1,
            magnitude_m_s2: 30.0,
            direction: [1.0, 0.0, 0.0],
        }],
        ..SimParams::ideal()
    };
    let mut s = sim(&p, 2);
    let st = run(&mut s, 101);
    let x = &st[0].sample;
    assert_eq!(x.gyro[0][2], 32767);
    assert!(x.status.gyro_saturated(0) && !x.status.gyro_saturated(1));
    // 300 / 500 of full scale: 19660.2 counts.
    assert_eq!(x.gyro[1][2], 19660);
    assert!(!x.status.accel_saturated());
    assert!(st[100].sample.status.accel_saturated());
    assert_eq!(st[100].sample.accel[0], 32767);
}

#[test]
fn board_time_rounds_each_sample_and_wraps() {
    let p = SimParams {
        t0_us: u32::MAX - 7000,
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), 3);
    assert_eq!(st[0].sample.t_us, u32::MAX - 7000);
    assert_eq!(st[1].sample.t_us, u32::MAX - 2000);
    // 2^32 - 1 - 7000 + 10000 - 2^32 = 2999.
    assert_eq!(st[2].sample.t_us, 2999);
    let p = SimParams {
        sample_rate_hz: 300.0,
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), 4);
    let t: Vec<u32> = st.iter().map(|s| s.sample.t_us).collect();
    assert_eq!(t, [0, 3333, 6667, 10000]);
}

#[test]
fn seq_wraps_at_2_pow_16() {
    let mut s = sim(&SimParams::ideal(), 1);
    let st = run(&mut s, 65_537);
    assert_eq!(st[65_535].sample.seq, 65_535);
    assert_eq!(st[65_536].sample.seq, 0);
}

#[test]
fn drop_probability_produces_gaps_at_the_right_rate() {
    let n = 10_000;
    let p = SimParams {
        drop_probability: 0.2,
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), n);
    let dropped = st.iter().filter(|s| s.dropped).count() as f64 / n as f64;
    // sd of the fraction: sqrt(0.2 * 0.8 / n) = 0.004.
    assert!((dropped - 0.2).abs() < 5.0 * 0.004, "{dropped}");
    // seq and time advance through drops: the frames sent have gaps.
    let sent: Vec<u16> = st
        .iter()
        .filter(|s| !s.dropped)
        .map(|s| s.sample.seq)
        .collect();
    assert!(sent.windows(2).any(|w| w[1] - w[0] > 1));
    assert!(st
        .iter()
        .enumerate()
        .all(|(k, s)| usize::from(s.sample.seq) == k));
    let none = run(&mut sim(&SimParams::ideal(), 1), 1000);
    assert!(none.iter().all(|s| !s.dropped));
}

#[test]
fn gyro_mounted_upside_down_about_z_reads_minus_x_and_y() {
    let inverted = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
    let p = SimParams {
        gyro_full_scale_deg_s: 100.0,
        motion: steps(vec![RateStep {
            start_s: 0.0,
            duration_s: 1.0,
            axis: None,
            rate_deg_s: None,
            rate_vector_deg_s: Some([20.0, -7.0, 5.0]),
        }]),
        ..SimParams::ideal()
    };
    let mut s = sim_with(&p, &[I3, inverted]);
    let st = run(&mut s, 1);
    let lsb = 100.0 / 32767.0;
    let deg = |i: usize, a: usize| gyro_si(&s, &st, i, a)[0] / DEG;
    for (a, w) in [20.0, -7.0, 5.0].into_iter().enumerate() {
        assert!((deg(0, a) - w).abs() <= lsb);
    }
    assert!((deg(1, 0) + 20.0).abs() <= lsb);
    assert!((deg(1, 1) - 7.0).abs() <= lsb);
    assert!((deg(1, 2) - 5.0).abs() <= lsb);
}

#[test]
fn magnetometer_is_fresh_every_mag_divider_frames_and_held_between() {
    let p = SimParams {
        mag_divider: 2,
        mag_noise_ut: 1.0,
        ..SimParams::ideal()
    };
    let mut s = sim(&p, 1);
    assert_eq!(s.descriptor().mag_divider, 2);
    let st = run(&mut s, 10);
    for (k, x) in st.iter().enumerate() {
        assert_eq!(x.sample.status.mag_fresh(), k % 2 == 0);
        if k % 2 == 1 {
            assert_eq!(x.sample.mag, st[k - 1].sample.mag);
        }
    }
    assert_ne!(st[0].sample.mag, st[2].sample.mag);
}

#[test]
fn scale_misalignment_and_turn_on_bias_have_the_configured_spread() {
    // 16 gyros: 48 diagonal and 96 off-diagonal entries; the std of a std over 48 values
    // is about 10 %, so a 40 % bound still tells ppm from mrad from deg/h.
    let p = SimParams {
        scale_factor_ppm: 2000.0,
        misalignment_mrad: 5.0,
        turn_on_bias_deg_per_h: 200.0,
        ..SimParams::ideal()
    };
    let mut s = sim(&p, 16);
    let (mut diag, mut off) = (Vec::new(), Vec::new());
    for i in 0..16 {
        let m = s.true_gyro_matrix(i);
        for r in 0..3 {
            for c in 0..3 {
                if r == c {
                    diag.push(m[r][c] - 1.0);
                } else {
                    off.push(m[r][c]);
                }
            }
        }
    }
    let sd = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    assert!((sd(&diag) / 2000e-6 - 1.0).abs() < 0.4, "{}", sd(&diag));
    assert!((sd(&off) / 5e-3 - 1.0).abs() < 0.4, "{}", sd(&off));
    let st = s.next_sample();
    let b: Vec<f64> = (0..16).flat_map(|i| st.truth.bias_rad_s[i]).collect();
    assert!(
        (sd(&b) / (200.0 * DEG_PER_H) - 1.0).abs() < 0.4,
        "{}",
        sd(&b)
    );
    // The ideal board has exactly the nominal mounting.
    let ideal = sim(&SimParams::ideal(), 2);
    assert_eq!(ideal.true_gyro_matrix(1), I3);
}

#[test]
fn bias_offset_override_appears_in_truth_and_output() {
    let p = SimParams {
        gyro_full_scale_deg_s: 1.0,
        gyro: vec![GyroOverride {
            index: 0,
            bias_offset_deg_per_h: Some([360.0, 0.0, -720.0]),
            ..GyroOverride::default()
        }],
        ..SimParams::ideal()
    };
    let mut s = sim(&p, 1);
    let st = run(&mut s, 1);
    assert_eq!(st[0].truth.bias_rad_s[0], [0.1 * DEG, 0.0, -0.2 * DEG]);
    let z = gyro_si(&s, &st, 0, 2)[0];
    assert!((z + 0.2 * DEG).abs() <= DEG / 32767.0);
}

#[test]
fn validation_names_the_key_and_the_problem() {
    let key = |p: SimParams, n: usize| p.validate(n, &vec![I3; n]).unwrap_err().key;
    let ideal = SimParams::ideal;
    assert_eq!(
        key(
            SimParams {
                arw_deg_per_sqrt_h: -1.0,
                ..ideal()
            },
            2
        ),
        "simulator.arw_deg_per_sqrt_h"
    );
    assert_eq!(
        key(
            SimParams {
                rho_b: -0.6,
                ..ideal()
            },
            3
        ),
        "simulator.rho_b"
    );
    assert_eq!(
        key(
            SimParams {
                rho_n: 1.01,
                ..ideal()
            },
            3
        ),
        "simulator.rho_n"
    );
    // The PSD limit itself is accepted (semi-definite).
    assert!(SimParams {
        rho_b: -0.5,
        ..ideal()
    }
    .validate(3, &[I3; 3])
    .is_ok());
    let not_psd = vec![
        vec![1.0, 0.9, -0.9],
        vec![0.9, 1.0, 0.9],
        vec![-0.9, 0.9, 1.0],
    ];
    let e = SimParams {
        r_corr: Some(not_psd),
        ..ideal()
    }
    .validate(3, &[I3; 3])
    .unwrap_err();
    assert_eq!(e.key, "simulator.r_corr");
    assert!(e.reason.contains("positive semi-definite"), "{e}");
    assert_eq!(
        key(
            SimParams {
                q_corr: Some(vec![vec![1.0]]),
                ..ideal()
            },
            2
        ),
        "simulator.q_corr"
    );
    let bad_axis = SimParams {
        motion: steps(vec![step(0.0, 1.0, "w", 1.0)]),
        ..ideal()
    };
    assert_eq!(key(bad_axis, 1), "simulator.motion.steps[0].axis");
    assert_eq!(
        key(
            SimParams {
                gyro_full_scale_deg_s: 0.0,
                ..ideal()
            },
            1
        ),
        "simulator.gyro_full_scale_deg_s"
    );
    assert_eq!(key(ideal(), 0), "n_gyros");
    assert_eq!(ideal().validate(17, &[I3; 17]).unwrap_err().key, "n_gyros");
    assert_eq!(
        key(
            SimParams {
                mag_divider: 0,
                ..ideal()
            },
            1
        ),
        "simulator.mag_divider"
    );
    assert_eq!(
        key(
            SimParams {
                drop_probability: 1.0,
                ..ideal()
            },
            1
        ),
        "simulator.drop_probability"
    );
    let bad_override = SimParams {
        gyro: vec![GyroOverride {
            index: 2,
            ..GyroOverride::default()
        }],
        ..ideal()
    };
    assert_eq!(key(bad_override, 2), "simulator.gyro[0].index");
    let e = ideal().validate(2, &[I3]).unwrap_err();
    assert_eq!(e.key, "mounting");
    assert!(e.to_string().contains("mounting"));
}

#[test]
fn descriptor_carries_the_scales() {
    let s = sim(&SimParams::default(), 4);
    let d = s.descriptor();
    assert_eq!(d.n_gyros, 4);
    assert_eq!(d.sample_rate_mhz, 200_000);
    let gyro = f64::from(d.gyro_scale[3]);
    assert!((gyro - 250.0 * DEG / 32767.0).abs() < 1e-10);
    assert_eq!(d.gyro_scale[4], 0.0);
    assert!((f64::from(d.accel_scale) - 8.0 * 9.80665 / 32767.0).abs() < 1e-8);
    assert!((f64::from(d.mag_scale) - 1000.0 / 32767.0).abs() < 1e-7);
}

// ---------------------------------------------------------------------------------------
// Platform effects (issue 14). Each test switches on one effect on an otherwise ideal board
// and checks it against a closed form or a statistic, with tolerances of 5 standard errors.

const G0: f64 = 9.80665;

/// Least-squares amplitude of a sinusoid of frequency `f` (Hz) in `y` sampled at `dt`
/// (with a constant term).
fn sine_amplitude(y: &[f64], dt: f64, f: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * f;
    // Normal equations for [c, s, 1].
    let mut m = [[0.0; 3]; 3];
    let mut r = [0.0; 3];
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 * dt;
        let b = [(w * t).cos(), (w * t).sin(), 1.0];
        for i in 0..3 {
            r[i] += b[i] * v;
            for j in 0..3 {
                m[i][j] += b[i] * b[j];
            }
        }
    }
    // Gaussian elimination (3x3, well conditioned for whole periods).
    for i in 0..3 {
        for j in i + 1..3 {
            let q = m[j][i] / m[i][i];
            for k in i..3 {
                m[j][k] -= q * m[i][k];
            }
            r[j] -= q * r[i];
        }
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        x[i] = (r[i] - (i + 1..3).map(|k| m[i][k] * x[k]).sum::<f64>()) / m[i][i];
    }
    x[0].hypot(x[1])
}

/// Frequency (Hz) of the largest periodogram bin of `y` (mean removed), bins of 1 / (n dt).
fn peak_hz(y: &[f64], dt: f64) -> f64 {
    let n = y.len();
    let m = y.iter().sum::<f64>() / n as f64;
    let mut best = (0.0, 0usize);
    for b in 1..n / 2 {
        let w = 2.0 * std::f64::consts::PI * b as f64 / n as f64;
        let (mut c, mut s) = (0.0, 0.0);
        for (k, v) in y.iter().enumerate() {
            c += (v - m) * (w * k as f64).cos();
            s += (v - m) * (w * k as f64).sin();
        }
        let p = c * c + s * s;
        if p > best.0 {
            best = (p, b);
        }
    }
    best.1 as f64 / (n as f64 * dt)
}

fn vibrating(v: VibrationParams) -> SimParams {
    SimParams {
        gravity_m_s2: 0.0,
        vibration: Some(v),
        ..SimParams::ideal()
    }
}

fn harmonic(f: f64, accel_z: f64) -> VibrationParams {
    VibrationParams {
        internal_rate_hz: 20_000.0,
        filter: AntiAliasParam::None,
        cutoff_hz: None,
        accel_density_m_s2_per_sqrt_hz: [0.0; 3],
        gyro_density_deg_s_per_sqrt_hz: [0.0; 3],
        speed_wander: 0.0,
        speed_wander_time_s: 1.0,
        harmonic: vec![HarmonicParams {
            frequency_hz: f,
            accel_amplitude_m_s2: [0.0, 0.0, accel_z],
            gyro_amplitude_deg_s: [0.0, 0.0, 10.0],
        }],
    }
}

#[test]
fn a_rotor_harmonic_peaks_at_its_frequency_or_at_its_alias_with_the_front_end_gain() {
    // 200 Hz output, 2 s = 400 samples: bins of 0.5 Hz. The harmonic is point sampled
    // (no anti-alias filter): 40 Hz stays at 40 Hz, 170 Hz folds to |170 - 200| = 30 Hz,
    // 330 Hz to |330 - 400| = 70 Hz, each with its full amplitude. The averaging front end
    // (mean over the 5 ms output period, M = 100 internal samples) passes
    // |sin(pi f M h) / (M sin(pi f h))| of it, the first-order one (corner 50 Hz) its
    // discrete-time gain |a / (1 - (1 - a) e^{-i 2 pi f h})|, a = 1 - exp(-2 pi 50 h).
    let dt = 0.005;
    let h = 1.0 / 20_000.0;
    let pi = std::f64::consts::PI;
    for (f, alias) in [(40.0, 40.0), (170.0, 30.0), (330.0, 70.0)] {
        for filter in [
            AntiAliasParam::None,
            AntiAliasParam::Average,
            AntiAliasParam::FirstOrder,
        ] {
            let mut v = harmonic(f, 2.0);
            v.filter = filter;
            if filter == AntiAliasParam::FirstOrder {
                v.cutoff_hz = Some(50.0);
            }
            let mut s = sim(&vibrating(v), 1);
            let st = run(&mut s, 800);
            // Skip the first 400 samples (the filters start at rest).
            let az: Vec<f64> = st[400..].iter().map(|x| x.accel_m_s2[2]).collect();
            let gz: Vec<f64> = st[400..].iter().map(|x| x.gyro_rad_s[0][2] / DEG).collect();
            let gain = match filter {
                AntiAliasParam::None => 1.0,
                AntiAliasParam::Average => {
                    let m = 100.0;
                    ((pi * f * m * h).sin() / (m * (pi * f * h).sin())).abs()
                }
                AntiAliasParam::FirstOrder => {
                    let a = 1.0 - (-2.0 * pi * 50.0 * h).exp();
                    let w = 2.0 * pi * f * h;
                    a / ((1.0 - (1.0 - a) * w.cos()).powi(2) + ((1.0 - a) * w.sin()).powi(2)).sqrt()
                }
            };
            assert_eq!(peak_hz(&az, dt), alias, "{f} Hz {filter:?}");
            assert_eq!(peak_hz(&gz, dt), alias, "{f} Hz {filter:?}");
            let amp = sine_amplitude(&az, dt, alias);
            let gyro = sine_amplitude(&gz, dt, alias);
            // Linear interpolation between internal samples: sinc^2(f h) >= 0.9996 here.
            assert!(
                (amp / (2.0 * gain) - 1.0).abs() < 2e-3,
                "{f} Hz {filter:?}: {amp} vs {}",
                2.0 * gain
            );
            assert!(
                (gyro / (10.0 * gain) - 1.0).abs() < 2e-3,
                "{f} Hz {filter:?}: {gyro}"
            );
        }
    }
}

#[test]
fn broadband_vibration_folds_its_whole_variance_without_a_filter() {
    // White vibration of one-sided density D over [0, f_i / 2] has variance D^2 f_i / 2;
    // point sampling keeps all of it (folded into the 100 Hz band: the density there is
    // D^2 f_i / f_s, 20x the true one); a first-order low-pass at the internal rate keeps
    // the fraction a / (2 - a) (white through y <- y + a (x - y)).
    let d = 0.1;
    let fi = 4000.0;
    let n = 40_000;
    for (filter, cutoff) in [
        (AntiAliasParam::None, None),
        (AntiAliasParam::FirstOrder, Some(20.0)),
    ] {
        let v = VibrationParams {
            internal_rate_hz: fi,
            filter,
            cutoff_hz: cutoff,
            accel_density_m_s2_per_sqrt_hz: [d, 0.0, 2.0 * d],
            gyro_density_deg_s_per_sqrt_hz: [0.0; 3],
            speed_wander: 0.0,
            speed_wander_time_s: 1.0,
            harmonic: Vec::new(),
        };
        let mut s = sim(&vibrating(v), 3);
        let st = run(&mut s, n);
        let ratio = match cutoff {
            None => 1.0,
            Some(fc) => {
                let a = 1.0 - (-2.0 * std::f64::consts::PI * fc / fi).exp();
                a / (2.0 - a)
            }
        };
        for (axis, dens) in [(0, d), (2, 2.0 * d)] {
            let x: Vec<f64> = st.iter().map(|x| x.accel_m_s2[axis]).collect();
            let var = rms(&x).powi(2);
            let expect = dens * dens * fi / 2.0 * ratio;
            // Point samples 50 us x 20 apart are independent without a filter; with the
            // 20 Hz filter neighbours correlate (time constant 8 ms ~ 1.6 samples): allow
            // 5 standard errors of sqrt(2 / n) times a factor 2 for that.
            let tol = 5.0 * (2.0 / n as f64).sqrt() * if cutoff.is_some() { 2.0 } else { 1.0 };
            assert!(
                (var / expect - 1.0).abs() < tol,
                "{filter:?} axis {axis}: {var} vs {expect}"
            );
        }
        // The y axis has no vibration.
        assert!(st.iter().all(|x| x.accel_m_s2[1] == 0.0));
    }
}

#[test]
fn rotor_speed_wander_spreads_the_line() {
    // Without wander all the power of a 40 Hz line sits in its bin; a 5 % wander with a
    // 0.2 s correlation time moves the instantaneous frequency by ~2 Hz and spreads it.
    let frac_in_peak = |wander: f64| {
        let mut v = harmonic(40.0, 1.0);
        v.speed_wander = wander;
        v.speed_wander_time_s = 0.2;
        let mut s = sim(&vibrating(v), 5);
        let st = run(&mut s, 4000);
        let y: Vec<f64> = st.iter().map(|x| x.accel_m_s2[2]).collect();
        let a = sine_amplitude(&y, 0.005, 40.0);
        // Power of the fitted 40 Hz sinusoid over the total power.
        (a * a / 2.0) / rms(&y).powi(2)
    };
    let clean = frac_in_peak(0.0);
    let spread = frac_in_peak(0.05);
    assert!(clean > 0.999, "{clean}");
    assert!(spread < 0.5, "{spread}");
}

/// Fourth-order central difference of the truth rate: an independent angular
/// acceleration (error ~ h^4 omega^(5) / 30).
fn alpha_fd(st: &[SimStep], k: usize, dt: f64) -> [f64; 3] {
    let w = |j: usize, a: usize| st[j].truth.omega_rad_s[a];
    std::array::from_fn(|a| {
        (-w(k + 2, a) + 8.0 * w(k + 1, a) - 8.0 * w(k - 1, a) + w(k - 2, a)) / (12.0 * dt)
    })
}

fn cross3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[test]
fn lever_arm_acceleration_is_omega_x_omega_x_r_plus_alpha_x_r() {
    // No gravity, a random tumble: the accelerometer at r reads only the rigid-body terms.
    // alpha from a central difference of the truth rate (error < 1e-6 here).
    let r = [0.2, -0.1, 0.3];
    let p = SimParams {
        gravity_m_s2: 0.0,
        accel_lever_arm_m: r,
        motion: MotionParams::Random {
            rms_deg_s: 100.0,
            bandwidth_hz: 1.0,
            components: 8,
        },
        ..SimParams::ideal()
    };
    let dt = 0.005;
    let mut s = sim(&p, 2);
    let st = run(&mut s, 2000);
    let mut worst: f64 = 0.0;
    let mut size: f64 = 0.0;
    for k in 2..st.len() - 2 {
        let w = st[k].truth.omega_rad_s;
        let al = alpha_fd(&st, k, dt);
        let c = cross3(w, cross3(w, r));
        let t = cross3(al, r);
        for a in 0..3 {
            let e = c[a] + t[a];
            worst = worst.max((st[k].accel_m_s2[a] - e).abs());
            size = size.max(e.abs());
        }
    }
    assert!(size > 0.5, "the test moved: {size} m/s^2");
    assert!(worst < 1e-5, "{worst} m/s^2");
    // With the lever arm at the centre the same motion reads exactly zero.
    let p0 = SimParams {
        accel_lever_arm_m: [0.0; 3],
        ..p
    };
    let st0 = run(&mut sim(&p0, 2), 200);
    assert!(st0
        .iter()
        .all(|x| x.accel_m_s2.iter().all(|v| v.abs() < 1e-15)));
}

#[test]
fn transport_and_thrust_terms_follow_their_formulas() {
    // Body velocity v = 10 m/s forward and a constant yaw rate 0.2 rad/s: omega x v =
    // [0, 2, 0] m/s^2 (the centripetal acceleration of the turn) on top of +g up.
    let p = SimParams {
        motion: steps(vec![step(0.0, 10.0, "z", 0.2 / DEG)]),
        linear_accel: Some(LinearAccelParams {
            body_velocity_m_s: [10.0, 0.0, 0.0],
            random_rms_m_s2: [0.0; 3],
            random_bandwidth_hz: 1.0,
            random_low_hz: 0.0,
            speed_from_accel: false,
            components: 16,
            thrust_fraction: 0.0,
            drag_per_s: 0.0,
        }),
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), 10);
    for x in &st {
        let f = x.accel_m_s2;
        assert!(
            f[0].abs() < 1e-12 && (f[1] - 2.0).abs() < 1e-12 && (f[2] - G0).abs() < 1e-12,
            "{f:?}"
        );
    }
    // Thrust coupling c at a 30 deg roll: (1 - c) [0, g sin 30, g cos 30] + c [0, 0, g / cos 30].
    for c in [0.0, 0.5, 1.0] {
        let p = held_roll_with_thrust(c, 0.0);
        let f = run(&mut sim(&p, 1), 1)[0].accel_m_s2;
        let (s30, c30) = (0.5, 3f64.sqrt() / 2.0);
        let e = [
            0.0,
            (1.0 - c) * G0 * s30,
            (1.0 - c) * G0 * c30 + c * G0 / c30,
        ];
        for a in 0..3 {
            assert!((f[a] - e[a]).abs() < 1e-12, "c {c}: {f:?} vs {e:?}");
        }
    }
}

#[test]
fn a_speed_from_the_acceleration_is_its_integral_in_every_turn() {
    // speed_from_accel: the longitudinal random acceleration changes the forward speed, so
    // in a constant turn (yaw 0.2 rad/s) f_y = 0.2 (10 + int_0^t f_x dt), checked against
    // the trapezoid integral of the simulated f_x; without it f_y stays 2 m/s^2.
    let lin = |from_accel: bool| LinearAccelParams {
        body_velocity_m_s: [10.0, 0.0, 0.0],
        random_rms_m_s2: [1.0, 0.0, 0.0],
        random_bandwidth_hz: 0.5,
        random_low_hz: 0.05,
        speed_from_accel: from_accel,
        components: 16,
        thrust_fraction: 0.0,
        drag_per_s: 0.0,
    };
    let p = |from_accel| SimParams {
        motion: steps(vec![step(0.0, 100.0, "z", 0.2 / DEG)]),
        linear_accel: Some(lin(from_accel)),
        ..SimParams::ideal()
    };
    let n = 20_000;
    let st = run(&mut sim(&p(true), 3), n);
    let dt = 1.0 / p(true).sample_rate_hz;
    let (mut integral, mut worst, mut moved) = (0.0_f64, 0.0_f64, 0.0_f64);
    for k in 1..n {
        integral += 0.5 * dt * (st[k - 1].accel_m_s2[0] + st[k].accel_m_s2[0]);
        let speed = st[k].accel_m_s2[1] / 0.2;
        worst = worst.max((speed - 10.0 - integral).abs());
        moved = moved.max(integral.abs());
    }
    assert!(moved > 0.5, "the speed moved by {moved} m/s only");
    assert!(worst < 1e-3, "speed off its integral by {worst} m/s");
    let held = run(&mut sim(&p(false), 3), 2000);
    assert!(held.iter().all(|x| (x.accel_m_s2[1] - 2.0).abs() < 1e-12));
    // A speed from an acceleration with power down to 0 Hz is unbounded: refused, named.
    let mut bad = p(true);
    bad.linear_accel = Some(LinearAccelParams {
        random_low_hz: 0.0,
        ..lin(true)
    });
    let e = bad.validate(1, &[I3]).unwrap_err().to_string();
    assert!(e.contains("simulator.linear_accel.speed_from_accel"), "{e}");
}

/// An ideal board held at a 30 deg roll with thrust coupling `c` and drag `k` (1/s).
fn held_roll_with_thrust(c: f64, k: f64) -> SimParams {
    SimParams {
        initial_roll_deg: 30.0,
        linear_accel: Some(LinearAccelParams {
            body_velocity_m_s: [0.0; 3],
            random_rms_m_s2: [0.0; 3],
            random_bandwidth_hz: 1.0,
            random_low_hz: 0.0,
            speed_from_accel: false,
            components: 16,
            thrust_fraction: c,
            drag_per_s: k,
        }),
        ..SimParams::ideal()
    }
}

#[test]
fn thrust_with_drag_settles_back_to_gravity() {
    // A held 30 deg roll, thrust coupling c, drag k: v_d(t) = c a_T (1 - e^(-k t)) / k, so
    // f(t) = C' (g_up + c a_T e^(-k t)) with a_T = g [0, -tan 30, 0] (ENU, body y left
    // tilted down): the thrust reading at t = 0, gravity alone once the velocity settles.
    let (c, k) = (0.8, 0.5);
    let p = held_roll_with_thrust(c, k);
    let dt = 1.0 / p.sample_rate_hz;
    let st = run(&mut sim(&p, 1), 6000);
    let (s30, c30) = (0.5, 3f64.sqrt() / 2.0);
    for (i, x) in st.iter().enumerate().step_by(500) {
        let decay = c * (-k * i as f64 * dt).exp();
        // C' [0, -a, g] for a roll of 30 deg: [0, g s30 - a c30, g c30 + a s30].
        let a = G0 * s30 / c30 * decay;
        let e = [0.0, G0 * s30 - a * c30, G0 * c30 + a * s30];
        let f = x.accel_m_s2;
        for ax in 0..3 {
            assert!((f[ax] - e[ax]).abs() < 1e-9, "frame {i}: {f:?} vs {e:?}");
        }
    }
}

#[test]
fn random_linear_acceleration_has_the_configured_rms_per_axis() {
    // Sum of K sinusoids of amplitude rms sqrt(2 / K): time-average rms = rms. With random
    // frequencies the 600 s average is within a few % (cross terms ~ 1 / (2 pi f T)).
    let p = SimParams {
        gravity_m_s2: 0.0,
        linear_accel: Some(LinearAccelParams {
            body_velocity_m_s: [0.0; 3],
            random_rms_m_s2: [1.0, 0.0, 3.0],
            random_bandwidth_hz: 2.0,
            random_low_hz: 0.0,
            speed_from_accel: false,
            components: 64,
            thrust_fraction: 0.0,
            drag_per_s: 0.0,
        }),
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 4), 120_000);
    for (a, want) in [(0, 1.0), (1, 0.0), (2, 3.0)] {
        let x: Vec<f64> = st.iter().map(|x| x.accel_m_s2[a]).collect();
        let r = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        assert!((r - want).abs() <= 0.05 * want + 1e-15, "axis {a}: {r}");
    }
}

#[test]
fn sampling_offsets_and_jitter_have_the_configured_mean_and_std() {
    // A slow, large sine about z, omega = A sin(2 pi f t): gyro i sampled at t + o_i + e
    // reads omega(t + o_i + e), so (y - omega(t)) / omega'(t) recovers o_i + e (the
    // linearisation error (2 pi f delta) tan / 2 is below 1e-3 of delta where |cos| > 0.5).
    let (amp, f) = (10.0, 0.1);
    let jitter_us = 50.0;
    let p = SimParams {
        gyro_full_scale_deg_s: 2000.0,
        sample_jitter_us: jitter_us,
        gyro_sample_offset_us: 500.0,
        gyro: vec![GyroOverride {
            index: 1,
            sample_offset_us: Some(-2000.0),
            ..GyroOverride::default()
        }],
        motion: MotionParams::Sine {
            axis: AxisParam::Name("z".into()),
            amplitude_deg_s: amp / DEG,
            frequency_hz: f,
            phase_deg: 0.0,
        },
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 9), 40_000);
    let w = 2.0 * std::f64::consts::PI * f;
    for (i, off_us) in [(0, 500.0), (1, -2000.0)] {
        let mut d = Vec::new();
        for x in &st {
            let t = x.truth.t_s;
            if (w * t).cos().abs() > 0.5 {
                let slope = amp * w * (w * t).cos();
                d.push((x.gyro_rad_s[i][2] - x.truth.omega_rad_s[2]) / slope * 1e6);
            }
        }
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let sd = rms(&d);
        assert!(
            (mean - off_us).abs() < 5.0 * jitter_us / n.sqrt() + 1e-3 * off_us.abs(),
            "gyro {i}: mean {mean} us"
        );
        assert!(
            (sd / jitter_us - 1.0).abs() < 5.0 / (2.0 * n).sqrt(),
            "gyro {i}: std {sd} us"
        );
    }
    // The board still stamps each frame at k dt.
    assert_eq!(st[1234].sample.t_us, 1234 * 5000);
}

#[test]
fn g_sensitivity_adds_g_times_the_specific_force_with_the_configured_spread() {
    // A fixed G on gyro 0: at rest at several attitudes, the (otherwise ideal) gyro reads
    // G f / g0 with f = C' [0, 0, g]; the slope of the reading against f is G.
    let gm = [[0.1, -0.05, 0.2], [0.0, 0.3, 0.0], [-0.1, 0.0, 0.05]];
    let mut pts = Vec::new();
    for (roll, pitch) in [
        (0.0, 0.0),
        (90.0, 0.0),
        (0.0, 90.0),
        (45.0, -30.0),
        (180.0, 0.0),
    ] {
        let p = SimParams {
            initial_roll_deg: roll,
            initial_pitch_deg: pitch,
            gyro: vec![GyroOverride {
                index: 0,
                g_sensitivity_deg_s_per_g: Some(gm),
                ..GyroOverride::default()
            }],
            ..SimParams::ideal()
        };
        let x = run(&mut sim(&p, 1), 1)[0];
        pts.push((x.accel_m_s2, x.gyro_rad_s[0], x.truth.bias_rad_s[0]));
    }
    for (f, y, b) in &pts {
        for r in 0..3 {
            let e: f64 = (0..3).map(|c| gm[r][c] * DEG * f[c] / G0).sum();
            assert!((y[r] - e).abs() < 1e-15, "{y:?} vs G f");
            // The slow (non-vibration) part belongs to the true bias.
            assert!((b[r] - e).abs() < 1e-15);
        }
    }
    // Slope between upright and rolled 90 deg: f goes from [0, 0, g] to [0, g, 0], so the
    // reading changes by (G column y - G column z) deg/s.
    let (_, y0, _) = pts[0];
    let (_, y1, _) = pts[1];
    for r in 0..3 {
        assert!(((y1[r] - y0[r]) / DEG - (gm[r][1] - gm[r][2])).abs() < 1e-12);
    }
    // Random G: entries N(0, s^2); 40 seeds x 4 gyros x 9 entries, std within 5 SE.
    let s_cfg = 0.1;
    let p = SimParams {
        g_sensitivity_deg_s_per_g: s_cfg,
        ..SimParams::ideal()
    };
    let mut v = Vec::new();
    for seed in 0..40 {
        let s = sim(&SimParams { seed, ..p.clone() }, 4);
        for i in 0..4 {
            for row in s.g_sensitivity(i) {
                v.extend(row.iter().map(|x| x * G0 / DEG));
            }
        }
    }
    let n = v.len() as f64;
    let sd = (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    assert!((sd / s_cfg - 1.0).abs() < 5.0 / (2.0 * n).sqrt(), "{sd}");
}

#[test]
fn temperature_bias_follows_its_coefficient_and_the_warm_up() {
    // T = 25 + 8 (1 - exp(-t / 20)) + 5 sin(2 pi t / 30); gyro 0 with a fixed coefficient
    // k reads k (T - 25): the regression slope of the reading on T is k.
    let k = [0.01, -0.02, 0.005];
    let p = SimParams {
        temperature_amplitude_c: 5.0,
        temperature_period_s: 30.0,
        temperature_warmup_c: 8.0,
        temperature_warmup_time_s: 20.0,
        gyro: vec![GyroOverride {
            index: 0,
            bias_temp_coeff_deg_s_per_c: Some(k),
            ..GyroOverride::default()
        }],
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 1), 12_000);
    let temps: Vec<f64> = st.iter().map(|x| x.temp_c).collect();
    let t_end = st[11_999].truth.t_s;
    let expect_end = 25.0
        + 8.0 * (1.0 - (-t_end / 20.0).exp())
        + 5.0 * (2.0 * std::f64::consts::PI * t_end / 30.0).sin();
    assert!((temps[11_999] - expect_end).abs() < 1e-12);
    for a in 0..3 {
        let y: Vec<f64> = st.iter().map(|x| x.gyro_rad_s[0][a] / DEG).collect();
        let (mt, my) = (
            temps.iter().sum::<f64>() / temps.len() as f64,
            y.iter().sum::<f64>() / y.len() as f64,
        );
        let sxy: f64 = temps.iter().zip(&y).map(|(t, v)| (t - mt) * (v - my)).sum();
        let sxx: f64 = temps.iter().map(|t| (t - mt) * (t - mt)).sum();
        assert!((sxy / sxx - k[a]).abs() < 1e-12, "axis {a}: {}", sxy / sxx);
        // Intercept: 0 at T0 = 25 degC.
        assert!((my - k[a] * (mt - 25.0)).abs() < 1e-12);
    }
    // A second gyro without a fixed coefficient (random std 0) reads nothing.
    let s2 = run(&mut sim(&p, 2), 100);
    assert!(s2.iter().all(|x| x.gyro_rad_s[1] == [0.0; 3]));
    assert!(s2[99].gyro_rad_s[0][0] != 0.0);
}

#[test]
fn outlier_bursts_start_at_the_configured_rate_and_last_the_mean_length() {
    // Starts: probability p = 1 - exp(-rate dt) in every frame outside a burst; lengths
    // geometric with mean m. Over n_free free frames the start count is binomial.
    let (rate, mean_len, mag) = (2.0, 3.0, 30.0);
    let p = SimParams {
        gravity_m_s2: 0.0,
        outliers: Some(OutlierParams {
            rate_per_s: rate,
            mean_burst_frames: mean_len,
            accel_magnitude_m_s2: mag,
            gyro_magnitude_deg_s: 50.0,
        }),
        ..SimParams::ideal()
    };
    let n = 400_000;
    let st = run(&mut sim(&SimParams { seed: 11, ..p }, 3), n);
    let dt = 0.005;
    let pstart = 1.0 - (-rate * dt).exp();
    let on: Vec<bool> = st.iter().map(|x| x.accel_outlier).collect();
    let mut starts = 0usize;
    let mut free = 0usize;
    let mut lengths = Vec::new();
    let mut run_len = 0usize;
    for k in 0..n {
        let prev = k > 0 && on[k - 1];
        if !prev {
            free += 1;
        }
        if on[k] && !prev {
            starts += 1;
        }
        if on[k] {
            run_len += 1;
        } else if run_len > 0 {
            lengths.push(run_len as f64);
            run_len = 0;
        }
        // In a burst the accelerometer reads exactly the outlier's size.
        if on[k] {
            let f = st[k].accel_m_s2;
            assert!(((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() - mag).abs() < 1e-9);
        } else {
            assert!(st[k].accel_m_s2 == [0.0; 3]);
        }
    }
    // A burst that starts right after one ends looks like one longer burst: the free frames
    // that follow a burst are not free to the detector; count starts per free frame.
    let expect = pstart * free as f64;
    assert!(
        (starts as f64 - expect).abs() < 5.0 * expect.sqrt(),
        "{starts} starts, expected {expect}"
    );
    let ml = lengths.iter().sum::<f64>() / lengths.len() as f64;
    // Back-to-back bursts merge with probability p per burst: mean length m (1 + p ...).
    let sd = (mean_len * (mean_len - 1.0)).sqrt();
    assert!(
        (ml - mean_len).abs() < 5.0 * sd / (lengths.len() as f64).sqrt() + mean_len * pstart * 2.0,
        "mean length {ml}"
    );
    // The gyro process hits the three gyros alike, one at a time, 50 deg/s; the others
    // read 0.
    let mut per = [0usize; 3];
    for x in &st {
        for i in 0..3 {
            let v = x.gyro_rad_s[i];
            let m = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() / DEG;
            if x.gyro_outlier == Some(i) {
                assert!((m - 50.0).abs() < 1e-9, "{m}");
                per[i] += 1;
            } else {
                assert_eq!(m, 0.0);
            }
        }
    }
    let total = per.iter().sum::<usize>() as f64;
    for c in per {
        // Frames, not bursts, so correlated in runs of ~3: a loose 0.2..0.47 band.
        let f = c as f64 / total;
        assert!(f > 0.2 && f < 0.47, "{per:?}");
    }
}

#[test]
fn without_a_magnetometer_the_channel_is_zero_and_never_fresh() {
    let p = SimParams {
        magnetometer: false,
        ..SimParams::default()
    };
    let st = run(&mut sim(&p, 2), 50);
    assert!(st
        .iter()
        .all(|x| x.sample.mag == [0; 3] && !x.sample.status.mag_fresh()));
}

#[test]
fn switching_effects_on_leaves_the_other_draws_alone() {
    // The effects draw from their own streams: jitter on a static board changes nothing,
    // and vibration on the accelerometer leaves the gyro white noise bit for bit.
    let base = SimParams {
        arw_deg_per_sqrt_h: 1.0,
        accel_noise_ug_per_sqrt_hz: 100.0,
        ..SimParams::ideal()
    };
    let a = run(&mut sim(&base, 3), 300);
    let jit = SimParams {
        sample_jitter_us: 100.0,
        ..base.clone()
    };
    assert_eq!(a, run(&mut sim(&jit, 3), 300));
    let vib = SimParams {
        vibration: Some(VibrationParams {
            accel_density_m_s2_per_sqrt_hz: [0.1; 3],
            ..harmonic(50.0, 1.0)
        }),
        ..base
    };
    let mut v = harmonic(50.0, 1.0);
    v.harmonic[0].gyro_amplitude_deg_s = [0.0; 3];
    let vib = SimParams {
        vibration: Some(VibrationParams {
            accel_density_m_s2_per_sqrt_hz: [0.1; 3],
            ..v
        }),
        ..vib
    };
    let b = run(&mut sim(&vib, 3), 300);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.gyro_rad_s, y.gyro_rad_s);
        assert_ne!(x.accel_m_s2, y.accel_m_s2);
    }
}

#[test]
fn effect_keys_are_validated_with_their_full_names() {
    let check = |p: SimParams, key: &str| {
        let e = p.validate(2, &[I3; 2]).unwrap_err();
        assert_eq!(e.key, key, "{e}");
    };
    check(
        SimParams {
            gyro_sample_offset_us: 6000.0,
            ..SimParams::default()
        },
        "simulator.gyro_sample_offset_us",
    );
    check(
        SimParams {
            sample_jitter_us: 600.0,
            ..SimParams::default()
        },
        "simulator.sample_jitter_us",
    );
    let mut v = harmonic(6000.0, 1.0);
    check(
        SimParams {
            vibration: Some(v.clone()),
            ..SimParams::default()
        },
        "simulator.vibration.harmonic[0].frequency_hz",
    );
    v = harmonic(50.0, 1.0);
    v.filter = AntiAliasParam::FirstOrder;
    check(
        SimParams {
            vibration: Some(v.clone()),
            ..SimParams::default()
        },
        "simulator.vibration.cutoff_hz",
    );
    v.internal_rate_hz = 300.0;
    v.filter = AntiAliasParam::None;
    check(
        SimParams {
            vibration: Some(v),
            ..SimParams::default()
        },
        "simulator.vibration.internal_rate_hz",
    );
    check(
        SimParams {
            linear_accel: Some(LinearAccelParams {
                body_velocity_m_s: [0.0; 3],
                random_rms_m_s2: [0.0; 3],
                random_bandwidth_hz: 1.0,
                random_low_hz: 0.0,
                speed_from_accel: false,
                components: 16,
                thrust_fraction: 1.5,
                drag_per_s: 0.0,
            }),
            ..SimParams::default()
        },
        "simulator.linear_accel.thrust_fraction",
    );
    check(
        SimParams {
            linear_accel: held_roll_with_thrust(0.5, -0.1).linear_accel,
            ..SimParams::default()
        },
        "simulator.linear_accel.drag_per_s",
    );
    check(
        SimParams {
            outliers: Some(OutlierParams {
                rate_per_s: 1.0,
                mean_burst_frames: 0.5,
                accel_magnitude_m_s2: 1.0,
                gyro_magnitude_deg_s: 1.0,
            }),
            ..SimParams::default()
        },
        "simulator.outliers.mean_burst_frames",
    );
    check(
        SimParams {
            gyro: vec![GyroOverride {
                index: 1,
                lever_arm_m: Some([f64::NAN, 0.0, 0.0]),
                ..GyroOverride::default()
            }],
            ..SimParams::default()
        },
        "simulator.gyro[0].lever_arm_m",
    );
    check(
        SimParams {
            motion: MotionParams::RandomAxes {
                rms_deg_s: [1.0; 3],
                low_hz: 2.0,
                bandwidth_hz: 1.0,
                components: 4,
            },
            ..SimParams::default()
        },
        "simulator.motion.low_hz",
    );
}

#[test]
fn random_axes_motion_has_its_rms_per_axis_and_no_component_below_low_hz() {
    let p = SimParams {
        motion: MotionParams::RandomAxes {
            rms_deg_s: [5.0, 0.0, 20.0],
            low_hz: 0.5,
            bandwidth_hz: 1.0,
            components: 64,
        },
        ..SimParams::ideal()
    };
    let st = run(&mut sim(&p, 6), 120_000);
    for (a, want) in [(0, 5.0), (1, 0.0), (2, 20.0)] {
        let x: Vec<f64> = st.iter().map(|x| x.truth.omega_rad_s[a] / DEG).collect();
        let r = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        assert!((r - want).abs() <= 0.05 * want + 1e-12, "axis {a}: {r}");
    }
    // Frequencies >= 0.5 Hz: the yaw angle excursion is bounded by sum |c| / (2 pi 0.5).
    let bound = 64.0 * 20.0 * (2.0f64 / 64.0).sqrt() / (2.0 * std::f64::consts::PI * 0.5);
    let (_, _, yaw) = {
        let q = st.last().map(|x| x.truth.q).unwrap_or([1.0, 0.0, 0.0, 0.0]);
        (0, 0, 2.0 * q[3].atan2(q[0]) / DEG)
    };
    assert!(yaw.abs() < bound, "{yaw} deg");
}

#[test]
fn board_timestamps_carry_the_clock_drift_and_the_stamp_jitter() {
    // Frame k is stamped round(k dt (1 + d 1e-6) + e) us while the sensors sample at k dt:
    // the stamp residual against the drifting clock has std sigma (plus rounding, 1/12 us^2)
    // and the slope of the stamps is 1 + d 1e-6.
    let (ppm, sigma_us) = (50.0, 40.0);
    let p = SimParams {
        clock_drift_ppm: ppm,
        timestamp_jitter_us: sigma_us,
        ..SimParams::ideal()
    };
    let n = 100_000;
    let st = run(&mut sim(&p, 5), n);
    let dev: Vec<f64> = st
        .iter()
        .enumerate()
        .map(|(k, x)| f64::from(x.sample.t_us) - k as f64 * 5000.0 * (1.0 + ppm * 1e-6))
        .collect();
    let mean = dev.iter().sum::<f64>() / n as f64;
    let var = dev.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n as f64;
    let expect = sigma_us * sigma_us + 1.0 / 12.0;
    assert!(
        mean.abs() < 5.0 * sigma_us / (n as f64).sqrt(),
        "mean {mean} us"
    );
    assert!(
        (var / expect - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(),
        "var {var}"
    );
    // The drift: over 500 s the stamps run 25 ms ahead of k dt.
    let last = f64::from(st[n - 1].sample.t_us) - (n - 1) as f64 * 5000.0;
    assert!(
        (last - 5000.0 * (n - 1) as f64 * ppm * 1e-6).abs() < 5.0 * sigma_us,
        "{last}"
    );
    // The sensors still sample at k dt: a static board reads the same as without.
    let plain = run(&mut sim(&SimParams::ideal(), 5), 100);
    for (a, b) in plain.iter().zip(&st) {
        assert_eq!(a.sample.gyro, b.sample.gyro);
        assert_eq!(a.sample.accel, b.sample.accel);
    }
}

#[test]
fn the_simulator_still_writes_the_checked_in_dumps_byte_for_byte() {
    // The golden files replay tests/data/*.bin, which `vgyro simulate` wrote before the
    // platform effects existed; with the effects off (these configs set none) the same
    // config and seed must give the same bytes, so the effects cannot have moved a draw.
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut checked = 0;
    for name in ["static_n3", "moving_n8"] {
        let meta: toml::Table = std::fs::read_to_string(root.join(format!("{name}.meta.toml")))
            .unwrap()
            .parse()
            .unwrap();
        assert!(meta["command"].as_str().unwrap().contains("simulate"));
        let cfg = vgyro::config::Config::load(&root.join(format!("{name}.toml"))).unwrap();
        let model = cfg.simulator.unwrap();
        let seed = meta["seed"].as_integer().unwrap() as u64;
        let n = (meta["duration_s"].as_float().unwrap() * model.sample_rate_hz).round() as usize;
        let mut board = vgyro::sim::board::BoardStream::new(&model, seed);
        let mut bytes = Vec::new();
        for _ in 0..n {
            board.next_bytes(&mut bytes);
        }
        let want = std::fs::read(root.join(format!("{name}.bin"))).unwrap();
        assert_eq!(bytes.len(), want.len(), "{name}");
        assert!(bytes == want, "{name}: bytes differ");
        checked += 1;
    }
    assert_eq!(checked, 2);
}
