//! Allan engine against independent truth: closed forms, hand-computed sums, batch vs
//! streaming, covariance identities, synthesized correlations and a noise-fit recovery.

use vgyro::estimation::allan::deviation::deviation_at;
use vgyro::estimation::allan::{
    compute, fit_noise, ieee952_readoff, AllanConfig, Data, Estimate, NoiseChoice, Statistic,
    StreamingAllan, StreamingCovariance, TauGrid,
};
use vgyro::estimation::units;
use vgyro::sim::rng::Stream;

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

fn cfg(stat: Statistic, noise: NoiseChoice, level: f64) -> AllanConfig {
    AllanConfig {
        statistic: stat,
        grid: TauGrid::Octave,
        max_m: None,
        min_terms: 1,
        noise,
        confidence: level,
    }
}

#[test]
fn hand_computed_eight_samples() {
    // y = 1 3 2 5 4 4 6 1, tau0 = 1: x = 0 1 4 6 11 15 19 25 26.
    let y = [1.0, 3.0, 2.0, 5.0, 4.0, 4.0, 6.0, 1.0];
    let d = |s, m| deviation_at(s, Data::Rate(&y), 1.0, m).unwrap().unwrap();
    // OADEV m=1: second differences 2 -1 3 -1 0 2 -5, sum sq 44 over 7 terms.
    assert_eq!(d(Statistic::Oadev, 1).1, 7);
    assert!(rel(d(Statistic::Oadev, 1).0.powi(2), 44.0 / 14.0) < 1e-14);
    // OADEV m=2: 3 4 1 1 -1 -> 28 / (2*4*5).
    assert_eq!(d(Statistic::Oadev, 2).1, 5); // M + 1 - 2m
    assert!(rel(d(Statistic::Oadev, 2).0.powi(2), 0.7) < 1e-14);
    // ADEV m=2: k = 0, 2, 4 -> 3 1 -1 -> 11 / (2*4*3).
    assert_eq!(d(Statistic::Adev, 2).1, 3);
    assert!(rel(d(Statistic::Adev, 2).0.powi(2), 11.0 / 24.0) < 1e-14);
    // MDEV m=2: window sums 7 5 2 0 -> 78 / (2 * 4 * 4 * 4).
    assert_eq!(d(Statistic::Mdev, 2).1, 4);
    assert!(rel(d(Statistic::Mdev, 2).0.powi(2), 78.0 / 128.0) < 1e-14);
    // TDEV = tau MDEV / sqrt 3.
    assert!(rel(d(Statistic::Tdev, 2).0.powi(2), 4.0 * 78.0 / 128.0 / 3.0) < 1e-14);
    // OHDEV m=1: third differences -3 4 -4 1 2 -7 -> 95 / (6 * 6).
    assert_eq!(d(Statistic::Ohdev, 1).1, 6);
    assert!(rel(d(Statistic::Ohdev, 1).0.powi(2), 95.0 / 36.0) < 1e-14);
    assert!(rel(d(Statistic::Hdev, 1).0.powi(2), 95.0 / 36.0) < 1e-14);
    // HDEV m=2: k = 0, 2 -> -2 -2 -> 8 / (6 * 4 * 2).
    assert_eq!(d(Statistic::Hdev, 2).1, 2);
    assert!(rel(d(Statistic::Hdev, 2).0.powi(2), 1.0 / 6.0) < 1e-14);
    // No term at m = 4 for OADEV (9 - 8 = 1 term exists), none at m = 5.
    assert_eq!(d(Statistic::Oadev, 4).1, 1);
    assert!(deviation_at(Statistic::Oadev, Data::Rate(&y), 1.0, 5)
        .unwrap()
        .is_none());
    // Angle input gives the same as the rate it integrates from.
    let x = [0.0, 1.0, 4.0, 6.0, 11.0, 15.0, 19.0, 25.0, 26.0];
    let a = deviation_at(Statistic::Oadev, Data::Angle(&x), 1.0, 2)
        .unwrap()
        .unwrap();
    assert!(rel(a.0.powi(2), 0.7) < 1e-14);
}

#[test]
fn term_count_rule() {
    let y = vec![0.5; 1000];
    for m in [1, 7, 100, 499] {
        let (_, n) = deviation_at(Statistic::Oadev, Data::Rate(&y), 0.01, m)
            .unwrap()
            .unwrap();
        assert_eq!(n, 1000 + 1 - 2 * m);
    }
}

#[test]
fn constant_gives_zero_and_ramp_gives_r_tau_over_sqrt2() {
    let c = vec![3.0e-2; 4096];
    for stat in [
        Statistic::Adev,
        Statistic::Oadev,
        Statistic::Mdev,
        Statistic::Hdev,
        Statistic::Ohdev,
    ] {
        for m in [1, 16, 256] {
            let (dev, _) = deviation_at(stat, Data::Rate(&c), 0.005, m)
                .unwrap()
                .unwrap();
            assert!(dev < 1e-15, "{stat:?} m={m}: {dev}");
        }
    }
    // Rate ramp y_k = R k tau0: AVAR = R^2 tau^2 / 2 exactly; Hadamard removes it.
    let r = 2.0e-4;
    let tau0 = 0.01;
    let ramp: Vec<f64> = (1..=5000).map(|k| 1.0 + r * k as f64 * tau0).collect();
    for m in [1, 10, 300] {
        let tau = m as f64 * tau0;
        let (dev, _) = deviation_at(Statistic::Oadev, Data::Rate(&ramp), tau0, m)
            .unwrap()
            .unwrap();
        assert!(rel(dev, r * tau / 2f64.sqrt()) < 1e-7, "m={m}: {dev}");
        let (h, _) = deviation_at(Statistic::Ohdev, Data::Rate(&ramp), tau0, m)
            .unwrap()
            .unwrap();
        assert!(h < 1e-9 * dev, "m={m}: {h}");
    }
}

#[test]
fn white_rate_noise_follows_n_over_sqrt_tau() {
    let (n_arw, dt): (f64, f64) = (2.0e-3, 0.005);
    let mut rng = Stream::new(7, 0);
    let y: Vec<f64> = (0..200_000)
        .map(|_| n_arw / dt.sqrt() * rng.normal())
        .collect();
    // 99.99 % per point (~3.9 sigma) keeps the family-wise false-alarm rate over the
    // ~17 correlated points below 0.2 %.
    let pts = compute(
        Data::Rate(&y),
        dt,
        &cfg(Statistic::Oadev, NoiseChoice::Auto, 0.9999),
    )
    .unwrap();
    assert!(pts.len() >= 14);
    for p in &pts {
        let truth = n_arw / p.tau_s.sqrt();
        assert!(
            p.ci_low <= truth && truth <= p.ci_high,
            "tau {}: {} not in {}..{}",
            p.tau_s,
            truth,
            p.ci_low,
            p.ci_high
        );
        assert_eq!(p.alpha, 0, "tau {}: noise id", p.tau_s);
    }
}

#[test]
fn random_walk_rate_follows_k_sqrt_tau_over_3() {
    let (k_rrw, dt): (f64, f64) = (1.0e-4, 0.01);
    let mut rng = Stream::new(11, 0);
    let mut b = 0.0;
    let y: Vec<f64> = (0..200_000)
        .map(|_| {
            b += k_rrw * dt.sqrt() * rng.normal();
            b
        })
        .collect();
    let mut c = cfg(Statistic::Oadev, NoiseChoice::Fixed(-2), 0.9999);
    c.max_m = Some(20_000);
    let pts = compute(Data::Rate(&y), dt, &c).unwrap();
    for p in pts.iter().filter(|p| p.m >= 8) {
        let truth = k_rrw * (p.tau_s / 3.0).sqrt();
        assert!(
            p.ci_low <= truth && truth <= p.ci_high,
            "tau {}: {} not in {}..{}",
            p.tau_s,
            truth,
            p.ci_low,
            p.ci_high
        );
    }
}

fn gyro_series(n: usize, seed: u64, dt: f64, n_arw: f64, k_rrw: f64, bias: f64) -> Vec<f64> {
    let mut rng = Stream::new(seed, 0);
    let mut b = bias;
    (0..n)
        .map(|_| {
            b += k_rrw * dt.sqrt() * rng.normal();
            b + n_arw / dt.sqrt() * rng.normal()
        })
        .collect()
}

fn streaming_matches_batch(n: usize) {
    let dt = 0.005;
    let y = gyro_series(n, 3, dt, 3e-3, 1e-4, 0.7);
    let ms = TauGrid::Octave.cluster_sizes(dt, n / 4).unwrap();
    let mut s = StreamingAllan::new(dt, &ms, true).unwrap();
    s.push_slice(&y).unwrap();
    for (idx, &m) in ms.iter().enumerate() {
        for (stat, got) in [
            (Statistic::Oadev, s.avar(idx)),
            (Statistic::Ohdev, s.hvar(idx)),
        ] {
            let (var, terms) = got.unwrap();
            let (dev, n_b) = deviation_at(stat, Data::Rate(&y), dt, m).unwrap().unwrap();
            assert_eq!(terms, n_b);
            assert!(
                rel(var.sqrt(), dev) < 1e-9,
                "{stat:?} m={m}: {} vs {dev}",
                var.sqrt()
            );
        }
    }
}

#[test]
fn streaming_equals_batch() {
    streaming_matches_batch(100_000);
}

/// 10^7 samples: `cargo test --release --test integration allan_engine::long_run -- --ignored`.
#[test]
#[cfg_attr(debug_assertions, ignore = "10^7 samples: release only")]
fn long_run_streaming_equals_batch_and_truth() {
    let n = 10_000_000;
    let (dt, n_arw) = (0.005, 3e-3);
    // Large bias (5 rad/s) so the angle reaches 2.5e5 rad: tests the compensated angle.
    let y = gyro_series(n, 5, dt, n_arw, 0.0, 5.0);
    let t0 = std::time::Instant::now();
    let pts = compute(
        Data::Rate(&y),
        dt,
        &cfg(Statistic::Oadev, NoiseChoice::Fixed(0), 0.9999),
    )
    .unwrap();
    let batch_s = t0.elapsed().as_secs_f64();
    let ms: Vec<usize> = pts.iter().map(|p| p.m).collect();
    let t1 = std::time::Instant::now();
    let mut s = StreamingAllan::new(dt, &ms, false).unwrap();
    s.push_slice(&y).unwrap();
    let stream_s = t1.elapsed().as_secs_f64();
    for (idx, p) in pts.iter().enumerate() {
        let (var, _) = s.avar(idx).unwrap();
        assert!(rel(var.sqrt(), p.deviation) < 1e-9, "m={}", p.m);
        let truth = n_arw / p.tau_s.sqrt();
        assert!(p.ci_low <= truth && truth <= p.ci_high, "tau {}", p.tau_s);
    }
    println!(
        "10^7 samples, {} octave taus: batch OADEV {batch_s:.3} s, streaming {stream_s:.3} s",
        pts.len()
    );
}

#[test]
fn covariance_identities() {
    let dt = 0.01;
    let a = gyro_series(20_000, 21, dt, 1e-3, 1e-4, 0.1);
    let b = gyro_series(20_000, 22, dt, 2e-3, 0.0, -0.3);
    let ms = [1, 4, 16, 64, 256];
    let mut cov = StreamingCovariance::new(4, dt, &ms).unwrap();
    let mut single = StreamingAllan::new(dt, &ms, false).unwrap();
    for k in 0..a.len() {
        cov.push(&[a[k], a[k], -a[k], b[k]]).unwrap();
        single.push(a[k]).unwrap();
    }
    for idx in 0..ms.len() {
        let v = single.avar(idx).unwrap().0;
        let c = |i, j| cov.avar(idx, i, j).unwrap().unwrap();
        assert!(rel(c(0, 0), v) < 1e-12);
        assert!(rel(c(0, 1), v) < 1e-12);
        assert!(rel(c(0, 2), -v) < 1e-12);
        assert!(rel(c(2, 0), -v) < 1e-12);
        assert!(rel(cov.correlation(idx, 0, 2).unwrap().unwrap(), -1.0) < 1e-12);
        // Independent channels: small correlation.
        assert!(cov.correlation(idx, 0, 3).unwrap().unwrap().abs() < 0.35);
        let mat = cov.matrix(idx).unwrap();
        assert_eq!(mat[4 + 1], mat[4]);
    }
    assert!(cov.push(&[1.0, 2.0]).is_err());
    assert!(cov.push(&[1.0, f64::NAN, 0.0, 0.0]).is_err());
    assert!(cov.avar(0, 0, 9).is_err());
}

#[test]
fn correlation_recovers_rho_n_and_rho_b() {
    let (rho_n, rho_b): (f64, f64) = (0.3, 0.8);
    let (dt, n_arw, k_rrw): (f64, f64, f64) = (0.01, 1e-3, 1e-3 * 3f64.sqrt() / 0.5); // crossover tau 0.5 s
    let n = 400_000;
    let mut rng = Stream::new(99, 0);
    let (mut b1, mut b2) = (0.0, 0.0);
    let ms = [1, 4000];
    let mut cov = StreamingCovariance::new(2, dt, &ms).unwrap();
    let sw = n_arw / dt.sqrt();
    let sb = k_rrw * dt.sqrt();
    for _ in 0..n {
        let (e0, e1, e2) = (rng.normal(), rng.normal(), rng.normal());
        let (f0, f1, f2) = (rng.normal(), rng.normal(), rng.normal());
        b1 += sb * (rho_b.sqrt() * f0 + (1.0 - rho_b).sqrt() * f1);
        b2 += sb * (rho_b.sqrt() * f0 + (1.0 - rho_b).sqrt() * f2);
        let w1 = sw * (rho_n.sqrt() * e0 + (1.0 - rho_n).sqrt() * e1);
        let w2 = sw * (rho_n.sqrt() * e0 + (1.0 - rho_n).sqrt() * e2);
        cov.push(&[b1 + w1, b2 + w2]).unwrap();
    }
    let short = cov.correlation(0, 0, 1).unwrap().unwrap();
    let long = cov.correlation(1, 0, 1).unwrap().unwrap();
    assert!((short - rho_n).abs() < 0.02, "rho at tau0: {short}");
    assert!((long - rho_b).abs() < 0.15, "rho at 40 s: {long}");
}

#[test]
fn fit_recovers_n_and_k_from_one_hour_at_200_hz() {
    let dt = 0.005;
    let n_arw = 0.3 * units::DEG_PER_SQRT_H;
    let k_rrw = 30.0 * units::DEG_PER_H_PER_SQRT_H;
    let y = gyro_series(720_000, 2024, dt, n_arw, k_rrw, 0.01);
    let mut c = cfg(Statistic::Oadev, NoiseChoice::Auto, 0.683);
    c.grid = TauGrid::PerDecade(5);
    c.max_m = Some(720_000 / 4);
    let pts = compute(Data::Rate(&y), dt, &c).unwrap();
    let fit = fit_noise(&pts).unwrap();
    let p = fit.params;
    match p.n {
        Estimate::Estimate { value, .. } => {
            assert!(rel(value, n_arw) < 0.05, "N {value} vs {n_arw}")
        }
        other => panic!("N not estimated: {other:?}"),
    }
    match p.k {
        Estimate::Estimate { value, .. } => {
            assert!(rel(value, k_rrw) < 0.25, "K {value} vs {k_rrw}")
        }
        other => panic!("K not estimated: {other:?}"),
    }
    assert!(rel(p.arw_deg_per_sqrt_h().value(), 0.3) < 0.05);
    assert!(rel(p.rrw_deg_per_h_per_sqrt_h().value(), 30.0) < 0.25);
    assert_eq!(p.gyroscope_noise_density(), p.n.value());
    assert!(rel(p.white_std_per_sample(dt), p.n.value() / dt.sqrt()) < 1e-15);
    assert!(rel(p.bias_walk_std_per_sample(dt), p.k.value() * dt.sqrt()) < 1e-15);
    // IEEE 952 read-off of ARW agrees with the truth too.
    let ro = ieee952_readoff(&pts).unwrap();
    assert!(rel(ro.n.value(), n_arw) < 0.1, "readoff N {:?}", ro.n);
}

#[test]
fn readoff_without_rrw_region_is_an_upper_bound() {
    let (dt, n_arw) = (0.01, 1e-3);
    let y = gyro_series(100_000, 5, dt, n_arw, 0.0, 0.0);
    let pts = compute(
        Data::Rate(&y),
        dt,
        &cfg(Statistic::Oadev, NoiseChoice::Auto, 0.683),
    )
    .unwrap();
    let ro = ieee952_readoff(&pts).unwrap();
    assert!(
        matches!(ro.k, Estimate::UpperBound(v) if v.is_finite() && v > 0.0),
        "{:?}",
        ro.k
    );
    assert!(matches!(ro.b, Estimate::UpperBound(_)), "{:?}", ro.b);
    assert!(rel(ro.n.value(), n_arw) < 0.05, "{:?}", ro.n);
    let fit = fit_noise(&pts).unwrap();
    assert!(matches!(fit.params.k, Estimate::UpperBound(v) if v.is_finite()));
    assert!(matches!(fit.params.r, Estimate::UpperBound(v) if v.is_finite()));
}

/// `cargo test --release --test integration allan_engine::timing -- --ignored --nocapture`
#[test]
#[ignore = "a timing, not a check: run with --ignored --nocapture (numbers in the README)"]
fn timing_covariance_48_channels_10_taus() {
    let ms: Vec<usize> = (0..10).map(|k| 1usize << k).collect();
    let mut axes: Vec<StreamingCovariance> = (0..3)
        .map(|_| StreamingCovariance::new(16, 1.0, &ms).unwrap())
        .collect();
    let mut rng = Stream::new(1, 0);
    let samples: Vec<Vec<f64>> = (0..4096)
        .map(|_| (0..16).map(|_| rng.normal()).collect())
        .collect();
    let updates = 20_000;
    let t = std::time::Instant::now();
    for u in 0..updates {
        for ax in axes.iter_mut() {
            ax.push(&samples[u % samples.len()]).unwrap();
        }
    }
    let per = t.elapsed().as_secs_f64() / updates as f64 * 1e6;
    println!("48 channels (3 x 16, 136 pairs per axis), 10 taus: {per:.2} us per update");
    assert!(per < 100.0);
}

#[test]
fn threads_give_identical_curves_and_noise_id_matches_block_means() {
    let dt = 0.01;
    let y = gyro_series(300_000, 31, dt, 1e-3, 1e-4, 0.2);
    for stat in [Statistic::Oadev, Statistic::Ohdev, Statistic::Mdev] {
        let c = cfg(stat, NoiseChoice::Auto, 0.683);
        let one = compute(Data::Rate(&y), dt, &c).unwrap();
        for threads in [2, 3] {
            let par =
                vgyro::estimation::allan::compute_threads(Data::Rate(&y), dt, &c, threads).unwrap();
            assert_eq!(one, par, "{stat:?} threads {threads}");
        }
        // The batch noise ID reads block differences of the phase; the public function
        // averages the rate in blocks. Both must pick the same alpha at every tau.
        let dmax = if stat == Statistic::Ohdev { 3 } else { 2 };
        for p in &one {
            if let Some(id) =
                vgyro::estimation::allan::autocorr_noise_id(&y, p.m, false, dmax).unwrap()
            {
                assert_eq!(p.alpha, id.alpha.clamp(-4, 2), "{stat:?} m = {}", p.m);
            }
        }
    }
}

#[test]
fn ill_conditioned_rate_falls_back_to_the_compensated_angle() {
    // A steep rate ramp (0.5 rad/s^2) over 2000 s with 1e-6 rad/s white noise: the
    // mean-removed angle is a parabola of ~2.5e5 rad against second differences of
    // ~5e-5 rad (kappa ~ 1e-6 > KAPPA_MAX), so one f64 rounding per point could cost
    // ~1e-6 relative per term. The batch result
    // must still match the (independently compensated) streaming engine to 1e-9 and the
    // closed form AVAR = R^2 tau^2 / 2 + sigma^2 tau0 / tau at long tau.
    let (dt, r, sigma) = (0.01, 0.5, 1e-6);
    let n = 200_000;
    let mut rng = Stream::new(41, 0);
    let y: Vec<f64> = (0..n)
        .map(|k| r * k as f64 * dt + sigma * rng.normal())
        .collect();
    let pts = compute(
        Data::Rate(&y),
        dt,
        &cfg(Statistic::Oadev, NoiseChoice::Fixed(0), 0.683),
    )
    .unwrap();
    let ms: Vec<usize> = pts.iter().map(|p| p.m).collect();
    let mut s = StreamingAllan::new(dt, &ms, false).unwrap();
    s.push_slice(&y).unwrap();
    for (idx, p) in pts.iter().enumerate() {
        let (var, _) = s.avar(idx).unwrap();
        assert!(rel(var.sqrt(), p.deviation) < 1e-9, "m = {}", p.m);
    }
    let last = pts.last().unwrap();
    let tau = last.tau_s;
    let truth = (r * r * tau * tau / 2.0 + sigma * sigma * dt / tau).sqrt();
    assert!(
        rel(last.deviation, truth) < 1e-6,
        "{} vs {truth}",
        last.deviation
    );
}
