//! Online noise identification and retune against the simulator's known truth
//! (`src/estimation/online/`, issue "Online identification").
//!
//! Simulator configuration of the accuracy tests (N = 3, aligned, 200 Hz, `SimParams::ideal()`
//! plus): ARW 0.3 / 0.45 / 0.6 deg/sqrt(h), RRW 100 / 150 / 200 deg/h/sqrt(h), bias instability
//! 0, rho_n = 0.4, rho_b = -0.3, turn-on bias 50 deg/h, accelerometer noise 100 ug/sqrt(Hz).
//! The ARW/RRW crossover `sqrt(3) N / K` is 19 s for every gyro, so the +1/2 region is
//! well inside one hour. The tests decimate to 1 Hz themselves (mean of the 200 samples of
//! each second, from `SimStep::gyro_rad_s`, before quantization) and compute the per-second
//! accelerometer mean and standard deviation, as the filter thread does.
//!
//! The long tests run in release only (`cargo test --release --test integration online_retune::`).

// Index loops over gyros and axes read like the equations.

use vgyro::estimation::allan::Estimate;
use vgyro::estimation::fusion::{AlignedFilter, ArrayNoise, Correlation, FilterInit, VirtualGyro};
use vgyro::estimation::online::{OnlineNoise, OnlineSettings, SecondInput, SecondStatus};
use vgyro::estimation::units::{DEG, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
use vgyro::sim::{GyroOverride, SimParams, Simulator};

const N: usize = 3;
const RATE_HZ: usize = 200;
const ARW: [f64; N] = [0.3, 0.45, 0.6];
const RRW: [f64; N] = [100.0, 150.0, 200.0];
const RHO_N: f64 = 0.4;
const RHO_B: f64 = -0.3;
const EYE: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn params() -> SimParams {
    let mut p = SimParams::ideal();
    p.arw_deg_per_sqrt_h = ARW[0];
    p.rrw_deg_per_h_per_sqrt_h = RRW[0];
    p.rho_n = RHO_N;
    p.rho_b = RHO_B;
    p.turn_on_bias_deg_per_h = 50.0;
    p.accel_noise_ug_per_sqrt_hz = 100.0;
    p.gyro = (1..N)
        .map(|i| GyroOverride {
            index: i,
            arw_deg_per_sqrt_h: Some(ARW[i]),
            rrw_deg_per_h_per_sqrt_h: Some(RRW[i]),
            ..GyroOverride::default()
        })
        .collect();
    p
}

fn simulator(seed: u64) -> Simulator {
    let model = params().validate(N, &[EYE; N]).expect("valid sim params");
    Simulator::new(&model, seed)
}

fn true_noise() -> ArrayNoise {
    ArrayNoise::from_datasheet(
        &ARW,
        &RRW,
        &Correlation::Uniform(RHO_N),
        &Correlation::Uniform(RHO_B),
    )
    .unwrap()
}

/// One board second: per-gyro means, accelerometer mean and std.
type Second = ([[f64; 3]; N], [f64; 3], [f64; 3]);

/// Accumulates one board second of 200 Hz samples into the filter thread's 1 Hz input.
#[derive(Default)]
struct Decimator {
    k: usize,
    gyro: [[f64; 3]; N],
    acc: [f64; 3],
    acc2: [f64; 3],
}

impl Decimator {
    /// Adds a sample; returns (gyro means, accel mean, accel std) at the end of a second.
    fn add(&mut self, gyro: &[[f64; 3]], accel: &[f64; 3]) -> Option<Second> {
        for g in 0..N {
            for a in 0..3 {
                self.gyro[g][a] += gyro[g][a];
            }
        }
        for a in 0..3 {
            self.acc[a] += accel[a];
            self.acc2[a] += accel[a] * accel[a];
        }
        self.k += 1;
        if self.k < RATE_HZ {
            return None;
        }
        let n = self.k as f64;
        let means = self.gyro.map(|g| g.map(|v| v / n));
        let am = self.acc.map(|v| v / n);
        let sd = [0, 1, 2].map(|a| (self.acc2[a] / n - am[a] * am[a]).max(0.0).sqrt());
        *self = Decimator::default();
        Some((means, am, sd))
    }
}

fn push(online: &mut OnlineNoise, sec: &Second) -> SecondStatus {
    let (means, am, sd) = sec;
    let rate = [0, 1, 2].map(|a| means.iter().map(|g| g[a]).sum::<f64>() / N as f64);
    online
        .push_second(&SecondInput {
            gyro_mean: means,
            valid: &[true; N],
            accel_mean: *am,
            accel_std: *sd,
            rate_mean: rate,
        })
        .unwrap()
}

/// One hour static: every second into `OnlineNoise`; retunes `start` every period.
/// Returns the final estimate holder and the retuned noise with the number of retunes.
fn identify(seed: u64, start: &ArrayNoise) -> (OnlineNoise, ArrayNoise, usize) {
    let mut sim = simulator(seed);
    let mut online = OnlineNoise::new(N, OnlineSettings::default()).unwrap();
    let mut dec = Decimator::default();
    let mut noise = start.clone();
    let mut retunes = 0;
    for _ in 0..3600 * RATE_HZ {
        let s = sim.next_sample();
        if let Some(sec) = dec.add(&s.gyro_rad_s[..N], &s.accel_m_s2) {
            let st = push(&mut online, &sec);
            assert!(
                matches!(st, SecondStatus::Accepted | SecondStatus::Settling),
                "static board rejected: {st:?}"
            );
            if let Some(new) = online.retune(&noise) {
                noise = new;
                retunes += 1;
            }
        }
    }
    (online, noise, retunes)
}

fn value(e: &Estimate) -> f64 {
    match e {
        Estimate::Estimate { value, .. } => *value,
        Estimate::UpperBound(b) => panic!("only an upper bound {b}"),
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn one_hour_static_identifies_arw_rrw_and_correlations() {
    let (online, _, _) = identify(11, &true_noise());
    let est = online.estimate().expect("an estimate after 1 h");
    assert_eq!(est.stationary_s, 3600 - 4, "hold_s = 5 drops the first 4 s");
    assert_eq!(est.runs, 1);
    for g in 0..N {
        let p = &est.gyros[g].pooled;
        let n = value(&p.arw) / DEG_PER_SQRT_H;
        let k = value(&p.rrw) / DEG_PER_H_PER_SQRT_H;
        println!(
            "gyro {g}: ARW {n:.4} (true {}) RRW {k:.2} (true {})",
            ARW[g], RRW[g]
        );
        assert!((n / ARW[g] - 1.0).abs() < 0.05, "gyro {g} ARW {n}");
        assert!((k / RRW[g] - 1.0).abs() < 0.25, "gyro {g} RRW {k}");
        assert!(matches!(p.bias_instability, Estimate::UpperBound(_)));
        for (a, ax) in est.gyros[g].axes.iter().enumerate() {
            let n = value(&ax.arw) / DEG_PER_SQRT_H;
            assert!((n / ARW[g] - 1.0).abs() < 0.05, "gyro {g} axis {a} ARW {n}");
        }
    }
    for i in 0..N {
        for j in i + 1..N {
            let (rn, rb) = (est.rho_n[i * N + j], est.rho_b[i * N + j]);
            println!(
                "pair {i}{j}: rho_n {rn:.3} +- {:.3}, rho_b {rb:.3} +- {:.3}, raw short {:.3} long {:.3} (tau {} s)",
                est.rho_n_sigma[i * N + j],
                est.rho_b_sigma[i * N + j],
                est.corr_short[0][i * N + j],
                est.corr_long[0][i * N + j],
                est.tau_long_s
            );
            assert!((rn - RHO_N).abs() < 0.1, "rho_n[{i}{j}] = {rn}");
            assert!((rb - RHO_B).abs() < 0.1, "rho_b[{i}{j}] = {rb}");
            // The raw Allan correlation at tau = 1 s sees the white noise only.
            for a in 0..3 {
                assert!((est.corr_short[a][i * N + j] - RHO_N).abs() < 0.1);
            }
        }
    }
}

/// Mean squared fused-rate error (fused minus truth, all axes) after `skip_s`, per filter.
fn fused_mse(
    seed: u64,
    secs: usize,
    skip_s: usize,
    q_omega: f64,
    models: &[&ArrayNoise],
) -> Vec<f64> {
    let dt = 1.0 / RATE_HZ as f64;
    let mut sim = simulator(seed);
    let mut filters: Vec<AlignedFilter> = models
        .iter()
        .map(|m| AlignedFilter::new(m, q_omega, dt, &FilterInit::default()).unwrap())
        .collect();
    // The truth rate: a random walk of intensity q_omega per axis, the process the filters'
    // rate model assumes (so the filter given the true parameters is the MMSE estimator).
    // Added to every gyro: with ideal scale and mounting this is what the board would read.
    let mut rng = vgyro::sim::rng::Stream::new(seed, 0xA11A);
    let mut omega = [0.0; 3];
    let mut sums = vec![0.0; models.len()];
    let mut count = 0usize;
    let valid = [[true; 3]; N];
    for k in 0..secs * RATE_HZ {
        let s = sim.next_sample();
        let mut y = [[0.0; 3]; N];
        for g in 0..N {
            for a in 0..3 {
                y[g][a] = s.gyro_rad_s[g][a] + omega[a];
            }
        }
        let use_it = k >= skip_s * RATE_HZ;
        for (f, sum) in filters.iter_mut().zip(sums.iter_mut()) {
            let out = f.step(dt, &y, &valid).unwrap();
            if use_it {
                *sum += (0..3)
                    .map(|a| (out.omega[a] - omega[a]).powi(2))
                    .sum::<f64>();
            }
        }
        count += usize::from(use_it);
        for w in omega.iter_mut() {
            *w += (q_omega * dt).sqrt() * rng.normal();
        }
    }
    sums.iter().map(|s| s / (3 * count) as f64).collect()
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn online_retune_reaches_the_error_of_the_true_filter() {
    let truth = true_noise();
    // Deliberately wrong start: ARW x3, RRW / 5, no correlation.
    let wrong = ArrayNoise::new(
        &truth.arw().iter().map(|v| 3.0 * v).collect::<Vec<_>>(),
        &truth.rrw().iter().map(|v| v / 5.0).collect::<Vec<_>>(),
        &Correlation::Uniform(0.0),
        &Correlation::Uniform(0.0),
    )
    .unwrap();
    let (online, tuned, retunes) = identify(12, &wrong);
    let ev = online.last_event().expect("a retune happened");
    println!("{retunes} retunes; last: {ev:?}");
    // 600 s minimum, then every 60 s: retunes at 600 (the first stationary-count crossing
    // is at 604 board seconds) .. 3544: 50 retunes.
    assert_eq!(retunes, 50);
    for g in 0..N {
        let (n, k) = (tuned.arw()[g], tuned.rrw()[g]);
        println!(
            "tuned gyro {g}: ARW {:.4} deg/sqrt(h), RRW {:.2} deg/h/sqrt(h)",
            n / DEG_PER_SQRT_H,
            k / DEG_PER_H_PER_SQRT_H
        );
    }
    // Fresh seeds: the filter with the retuned model against the one with the truth.
    let q_omega = 1e-6;
    let mut mse = [0.0; 3];
    for seed in [101, 102, 103] {
        let m = fused_mse(seed, 900, 120, q_omega, &[&truth, &tuned, &wrong]);
        println!(
            "seed {seed}: MSE true {:.4e} tuned {:.4e} wrong {:.4e}",
            m[0], m[1], m[2]
        );
        for (a, b) in mse.iter_mut().zip(&m) {
            *a += b;
        }
    }
    let ratio = mse[1] / mse[0];
    let wrong_ratio = mse[2] / mse[0];
    println!("MSE ratio tuned/true {ratio:.4}, wrong/true {wrong_ratio:.4}");
    assert!((ratio - 1.0).abs() < 0.10, "tuned/true = {ratio}");
    // The metric can tell: the starting model is far outside the 10 % band.
    assert!(wrong_ratio > 1.10, "wrong/true = {wrong_ratio}");
}

/// A crafted stationary / moving / stationary sequence through the public API: the
/// pooled OADEV equals the two runs' sums combined, not the spliced series' value.
#[test]
fn a_motion_gap_is_not_spliced() {
    let settings = OnlineSettings {
        stationarity: vgyro::estimation::online::StationaritySettings {
            hold_s: 2,
            ..Default::default()
        },
        ..OnlineSettings::default()
    };
    let mut online = OnlineNoise::new(1, settings).unwrap();
    let g = vgyro::estimation::units::STANDARD_GRAVITY;
    let mut rng = vgyro::sim::rng::Stream::new(5, 1);
    let mut accepted: Vec<Vec<f64>> = vec![Vec::new()];
    for k in 0..400 {
        // Seconds 150..160 turn at 10 deg/s; after the gap the bias is 0.01 rad/s higher.
        let moving = (150..160).contains(&k);
        let offset = if k >= 160 { 0.01 } else { 0.0 };
        let y = 1e-4 * rng.normal() + offset;
        let rate = if moving { 10.0 * DEG } else { y };
        let st = online
            .push_second(&SecondInput {
                gyro_mean: &[[y, 0.0, 0.0]],
                valid: &[true],
                accel_mean: [0.0, 0.0, g],
                accel_std: [0.01; 3],
                rate_mean: [rate, 0.0, 0.0],
            })
            .unwrap();
        match st {
            SecondStatus::Accepted => accepted.last_mut().unwrap().push(y),
            _ if !accepted.last().unwrap().is_empty() => accepted.push(Vec::new()),
            _ => {}
        }
        // Hysteresis: 0 (settling), the gap, 160 (rate change from the turn), 161 (settling).
        let expect_accepted = !(k == 0 || (150..=161).contains(&k));
        assert_eq!(
            st == SecondStatus::Accepted,
            expect_accepted,
            "second {k}: {st:?}"
        );
    }
    accepted.retain(|r| !r.is_empty());
    assert_eq!(accepted.len(), 2);
    assert_eq!(online.stationary_s(), 399 - 12);
    // Independent reference: OAVAR sums by the definition on each run.
    let sums = |y: &[f64], m: usize| {
        let mut x = vec![0.0];
        for v in y {
            x.push(x.last().unwrap() + v);
        }
        let t = x.len().saturating_sub(2 * m);
        let s: f64 = (0..t)
            .map(|k| (x[k + 2 * m] - 2.0 * x[k + m] + x[k]).powi(2))
            .sum();
        (s, t)
    };
    for (idx, &m) in online.cluster_sizes().iter().enumerate().take(12) {
        let (sa, ta) = sums(&accepted[0], m);
        let (sb, tb) = sums(&accepted[1], m);
        let tau2 = (m * m) as f64;
        let pooled = (sa + sb) / (2.0 * tau2 * (ta + tb) as f64);
        let (got, terms) = online.avar(0, idx, 0, 0).unwrap();
        assert_eq!(terms, ta + tb);
        assert!(
            (got / pooled - 1.0).abs() < 1e-9,
            "m = {m}: {got} vs {pooled}"
        );
        let spliced: Vec<f64> = accepted.concat();
        let (ss, ts) = sums(&spliced, m);
        let splice = ss / (2.0 * tau2 * ts as f64);
        assert!(
            splice > 2.0 * pooled,
            "m = {m}: the step must show when spliced"
        );
    }
}

#[test]
fn retune_waits_for_data_and_period() {
    let mut online = OnlineNoise::new(
        2,
        OnlineSettings {
            min_stationary_s: 100,
            retune_period_s: 30,
            ..OnlineSettings::default()
        },
    )
    .unwrap();
    let start = ArrayNoise::identical(2, 1e-4, 1e-6, 0.0, 0.0).unwrap();
    let mut rng = vgyro::sim::rng::Stream::new(9, 2);
    let g = vgyro::estimation::units::STANDARD_GRAVITY;
    let mut at = Vec::new();
    for k in 0..200u64 {
        let y = [0, 1].map(|_| [0, 1, 2].map(|_| 1e-4 * rng.normal()));
        online
            .push_second(&SecondInput {
                gyro_mean: &y,
                valid: &[true, true],
                accel_mean: [0.0, 0.0, g],
                accel_std: [0.01; 3],
                rate_mean: [0.0; 3],
            })
            .unwrap();
        if let Some(new) = online.retune(&start) {
            at.push(k + 1);
            // White noise of 1e-4 rad/s per 1 s mean: N = 1e-4 rad/sqrt(s), so ARW stays
            // within the step ratio of 1e-4, and K (upper bound only) is never raised.
            for i in 0..2 {
                assert!((new.arw()[i] / 1e-4 - 1.0).abs() < 0.2);
                assert!(new.rrw()[i] <= 1e-6);
            }
        }
    }
    // 100 stationary seconds after the 4-second hold: board second 104, then every 30 s.
    assert_eq!(at, vec![104, 134, 164, 194]);
    // A wrong-sized model is refused; a wrong-sized second is an error.
    assert!(online
        .retune(&ArrayNoise::identical(3, 1e-4, 1e-6, 0.0, 0.0).unwrap())
        .is_none());
    assert!(online
        .push_second(&SecondInput {
            gyro_mean: &[[0.0; 3]],
            valid: &[true],
            accel_mean: [0.0, 0.0, g],
            accel_std: [0.0; 3],
            rate_mean: [0.0; 3],
        })
        .is_err());
}

/// Per-second cost for 16 gyros x 3 axes with every pair's covariance (budget 100 us).
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn per_second_cost_for_16_gyros() {
    let n = 16;
    let mut online = OnlineNoise::new(n, OnlineSettings::default()).unwrap();
    let mut rng = vgyro::sim::rng::Stream::new(3, 3);
    let g = vgyro::estimation::units::STANDARD_GRAVITY;
    let secs = 3000;
    let data: Vec<Vec<[f64; 3]>> = (0..secs)
        .map(|_| {
            (0..n)
                .map(|_| [0, 1, 2].map(|_| 1e-4 * rng.normal()))
                .collect()
        })
        .collect();
    let valid = vec![true; n];
    let t0 = std::time::Instant::now();
    for y in &data {
        online
            .push_second(&SecondInput {
                gyro_mean: y,
                valid: &valid,
                accel_mean: [0.0, 0.0, g],
                accel_std: [0.01; 3],
                rate_mean: [0.0; 3],
            })
            .unwrap();
    }
    let per_s = t0.elapsed().as_secs_f64() / secs as f64 * 1e6;
    let t1 = std::time::Instant::now();
    let est = online.estimate();
    let est_ms = t1.elapsed().as_secs_f64() * 1e3;
    println!(
        "n = 16, {} taus: push_second {per_s:.1} us, estimate {est_ms:.1} ms",
        online.cluster_sizes().len()
    );
    assert!(est.is_some());
    assert!(per_s < 100.0, "{per_s} us per second");
}
