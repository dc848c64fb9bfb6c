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
            // rho_b: within three of its own sigmas, and that sigma small enough to mean
            // something. (A fixed 0.1 held while the pair design dropped the flicker
            // column on this flicker-free board; with the column kept whenever the
            // models hold a flicker term, resolved or not, the sigma is 0.07-0.09.)
            let sb = est.rho_b_sigma[i * N + j];
            assert!(sb < 0.15, "rho_b[{i}{j}] sigma {sb}");
            assert!(
                (rb - RHO_B).abs() < 3.0 * sb,
                "rho_b[{i}{j}] = {rb} +- {sb}"
            );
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

// ---------------------------------------------------------------------------------------
// Monte Carlo of the online estimator core on generated 1 Hz means (issue 18 item 3).

/// A gyro family of the Monte Carlo, datasheet units.
#[derive(Clone, Copy, Debug)]
struct McGyro {
    name: &'static str,
    arw: f64,
    bi: f64,
    rrw: f64,
    rho_n: f64,
    rho_b: f64,
}

/// Flicker-dominated (the board: flicker and RRW cross near 5 h).
const FLICKER: McGyro = McGyro {
    name: "flicker-dominated",
    arw: 0.5,
    bi: 8.0,
    rrw: 4.0,
    rho_n: 0.3,
    rho_b: -0.2,
};
/// RRW-dominated (ARW/RRW crossover sqrt(3) N / K = 62 s, flicker below both).
const RRWDOM: McGyro = McGyro {
    name: "RRW-dominated",
    arw: 0.3,
    bi: 2.0,
    rrw: 30.0,
    rho_n: 0.3,
    rho_b: -0.2,
};

/// Gyro i of the Monte Carlo has every noise term of its family times `MC_SCALE[i]`
/// (unequal gyros, so that the noise model decides the weights).
const MC_SCALE: [f64; N] = [1.0, 1.4, 2.0];

/// The family's true noise model (filter terms: N, K, correlations).
fn mc_truth(g: &McGyro) -> ArrayNoise {
    ArrayNoise::from_datasheet(
        &MC_SCALE.map(|f| f * g.arw),
        &MC_SCALE.map(|f| f * g.rrw),
        &Correlation::Uniform(g.rho_n),
        &Correlation::Uniform(g.rho_b),
    )
    .unwrap()
}

fn uniform_chol(rho: f64) -> [[f64; N]; N] {
    let mut c = [[rho; N]; N];
    for i in 0..N {
        c[i][i] = 1.0;
    }
    let mut l = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            l[i][j] = if i == j {
                (c[i][i] - s).sqrt()
            } else {
                (c[i][j] - s) / l[j][j]
            };
        }
    }
    l
}

/// The flicker model of the Monte Carlo: the simulator's sum of Gauss-Markov processes
/// (`vgyro::sim::FlickerBank`, equal variances `B^2 D / pi`), here with four processes per
/// decade of correlation time from 0.01 s to 3e6 s, so that the floor is flat (as that of
/// 1/f noise is) to 1.1 % in AVAR between 1 s and 3e4 s (checked in
/// `mc_flicker_floor_is_flat`). From 0.1 s (until stop 28) the bank's AVAR at 1 s was
/// 0.90 of the floor: 0.3 % less AVAR at the ARW's read-off point than the truth says
/// for the flicker-dominated gyro, a third of a sigma in 2 h.
/// Each 1 Hz value is the exact mean of every process over its second
/// ([`GmMeanStep`]), so a process faster than the mean is averaged as a real 1 s mean
/// averages it. (Until stop 24 the bank started at 3 s and `mc_run` took each process's
/// point value: the floor then fell below `2 ln2 / pi B^2` under 30 s, a flicker the
/// estimator's model, pure 1/f noise, does not describe; the estimator subtracted the
/// full floor at 1-10 s and read the ARW and rho_n of the flicker-dominated gyro 1-3
/// sigma off.)
fn mc_flicker_bank() -> vgyro::sim::FlickerBank {
    let per_decade = 4.0;
    let d = std::f64::consts::LN_10 / per_decade;
    vgyro::sim::FlickerBank {
        tau_min_s: 1.0,
        tau_max_s: 3.0e4,
        corr_times_s: (0..=34)
            .map(|j| 0.01 * 10f64.powf(j as f64 / per_decade))
            .collect(),
        var_per_b2: d / std::f64::consts::PI,
    }
}

/// One second of a Gauss-Markov process `dx = -x / T dt + sqrt(2 s2 / T) dW` with its
/// mean over that second: given `x(k)`, the pair `(x(k + 1), mean)` is Gaussian with mean
/// `(phi x, T (1 - phi) x)`, `phi = exp(-1 / T)`, and the covariance below (the two
/// Ito integrals of `exp(-(1 - u) / T)` and `T (1 - exp(-(1 - u) / T))`), drawn by its
/// Cholesky factor `[[a, 0], [c, e]]` per unit `s`.
#[derive(Clone, Copy)]
struct GmMeanStep {
    phi: f64,
    mean_gain: f64,
    a: f64,
    c: f64,
    e: f64,
}

impl GmMeanStep {
    fn new(t: f64) -> Self {
        let u = 1.0 / t;
        let phi = (-u).exp();
        let q = 2.0 / t;
        let vxx = 1.0 - phi * phi;
        // Series in u where the closed forms cancel (slow processes).
        let (vii, vxi) = if u < 0.05 {
            (
                q * (1.0 / 3.0 - u / 4.0 + 7.0 * u * u / 60.0),
                q * (0.5 - u / 2.0 + 7.0 * u * u / 24.0),
            )
        } else {
            (
                q * t * t * (1.0 - 2.0 * t * (1.0 - phi) + 0.5 * t * vxx),
                q * t * (t * (1.0 - phi) - 0.5 * t * vxx),
            )
        };
        let a = vxx.sqrt();
        let c = vxi / a;
        let e = (vii - c * c).max(0.0).sqrt();
        Self {
            phi,
            mean_gain: t * (1.0 - phi),
            a,
            c,
            e,
        }
    }
}

#[test]
fn gm_mean_step_matches_the_process_allan_variance() {
    // The 1 s means of a simulated bank against the closed-form AVAR of continuous means
    // (`FlickerBank::model_adev`), at tau 1, 4, 16 s; 2e5 s of one process per decade.
    use vgyro::sim::rng::Stream;
    let bank = vgyro::sim::FlickerBank {
        tau_min_s: 1.0,
        tau_max_s: 100.0,
        corr_times_s: vec![0.1, 1.0, 10.0, 100.0],
        var_per_b2: 1.0,
    };
    let steps: Vec<GmMeanStep> = bank
        .corr_times_s
        .iter()
        .map(|&t| GmMeanStep::new(t))
        .collect();
    let mut rng = Stream::new(7, 1);
    let mut x: Vec<f64> = steps.iter().map(|_| rng.normal()).collect();
    let y: Vec<f64> = (0..200_000)
        .map(|_| {
            let mut m = 0.0;
            for (xi, st) in x.iter_mut().zip(&steps) {
                let (z1, z2) = (rng.normal(), rng.normal());
                m += st.mean_gain * *xi + st.c * z1 + st.e * z2;
                *xi = st.phi * *xi + st.a * z1;
            }
            m
        })
        .collect();
    for m in [1usize, 4, 16] {
        let means: Vec<f64> = y
            .chunks_exact(m)
            .map(|c| c.iter().sum::<f64>() / m as f64)
            .collect();
        let avar = means.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>()
            / (2.0 * (means.len() - 1) as f64);
        let model = bank.model_adev(1.0, m as f64).powi(2);
        let r = avar / model;
        assert!(
            (r - 1.0).abs() < 0.05,
            "tau {m}: simulated / model AVAR {r}"
        );
    }
}

#[test]
fn mc_flicker_floor_is_flat() {
    let bank = mc_flicker_bank();
    for tau in [
        1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 1.0e4, 3.0e4,
    ] {
        let r = bank.model_adev(1.0, tau)
            / (2.0 * std::f64::consts::LN_2 / std::f64::consts::PI).sqrt();
        assert!((r - 1.0).abs() < 0.006, "tau {tau}: floor ratio {r}");
    }
}

/// Generates `secs` 1 Hz means of `g` (N gyros, 3 axes, identical gyros) into a fresh
/// `OnlineNoise` with `settings`, calling `each` after every pushed second.
fn mc_run(
    g: &McGyro,
    seed: u64,
    secs: usize,
    settings: OnlineSettings,
    mut each: impl FnMut(&mut OnlineNoise),
) -> OnlineNoise {
    use vgyro::sim::rng::Stream;
    let mut rng = Stream::new(seed, 1000);
    let bank = mc_flicker_bank();
    let b = g.bi * vgyro::estimation::units::DEG_PER_H;
    let gm_std = (b * b * bank.var_per_b2).sqrt();
    let (ln, lb) = (uniform_chol(g.rho_n), uniform_chol(g.rho_b));
    let n_si = MC_SCALE.map(|f| f * g.arw * DEG_PER_SQRT_H);
    let k_si = MC_SCALE.map(|f| f * g.rrw * DEG_PER_H_PER_SQRT_H);
    let nt = bank.corr_times_s.len();
    let steps: Vec<GmMeanStep> = bank
        .corr_times_s
        .iter()
        .map(|&t| GmMeanStep::new(t))
        .collect();
    // State per (process, gyro, axis); started stationary.
    let mut gm = vec![[[0.0; 3]; N]; nt];
    let mut rw = [[0.0; 3]; N];
    let draw = |rng: &mut Stream, l: &[[f64; N]; N]| -> [f64; N] {
        let w: [f64; N] = std::array::from_fn(|_| rng.normal());
        std::array::from_fn(|i| (0..=i).map(|k| l[i][k] * w[k]).sum())
    };
    for p in gm.iter_mut() {
        for a in 0..3 {
            let d = draw(&mut rng, &lb);
            for i in 0..N {
                p[i][a] = gm_std * d[i];
            }
        }
    }
    let mut online = OnlineNoise::new(N, settings).unwrap();
    let g0 = [0.0, 0.0, 9.80665];
    for _ in 0..secs {
        let mut means = [[0.0; 3]; N];
        for a in 0..3 {
            let w = draw(&mut rng, &ln);
            for i in 0..N {
                means[i][a] = n_si[i] * w[i] + rw[i][a];
            }
            for (p, st) in gm.iter_mut().zip(&steps) {
                let (d1, d2) = (draw(&mut rng, &lb), draw(&mut rng, &lb));
                for i in 0..N {
                    let x = p[i][a];
                    let mean = st.mean_gain * x + gm_std * (st.c * d1[i] + st.e * d2[i]);
                    means[i][a] += MC_SCALE[i] * mean;
                    p[i][a] = st.phi * x + gm_std * st.a * d1[i];
                }
            }
            // The random walk's mean over the second: W(k) + K (z1 / 2 + z2 / sqrt(12)),
            // W(k + 1) = W(k) + K z1.
            let (d1, d2) = (draw(&mut rng, &lb), draw(&mut rng, &lb));
            for i in 0..N {
                means[i][a] += k_si[i] * (0.5 * d1[i] + d2[i] / 12f64.sqrt());
                rw[i][a] += k_si[i] * d1[i];
            }
        }
        push(&mut online, &(means, g0, [1e-3; 3]));
        each(&mut online);
    }
    online
}

#[derive(Default, Debug)]
struct Coverage {
    measured: usize,
    covered: usize,
    outside_3sigma: usize,
    bounds: usize,
    bound_below_truth: usize,
    /// Sum and sum of squares of the signed z = (value - truth) / sigma of the measured.
    z_sum: f64,
    z_sq: f64,
}

impl Coverage {
    fn add(&mut self, e: &Estimate, truth: f64) {
        match *e {
            Estimate::Estimate { value, sigma } => {
                self.measured += 1;
                let zs = (value - truth) / sigma;
                self.z_sum += zs;
                self.z_sq += zs * zs;
                let z = zs.abs();
                self.covered += usize::from(z <= 1.0);
                self.outside_3sigma += usize::from(z > 3.0);
            }
            Estimate::UpperBound(u) => {
                self.bounds += 1;
                self.bound_below_truth += usize::from(u < truth);
            }
        }
    }
    fn add_rho(&mut self, value: f64, sigma: f64, truth: f64) {
        if sigma.is_finite() && sigma > 0.0 {
            self.add(&Estimate::Estimate { value, sigma }, truth);
        } else {
            self.bounds += 1;
        }
    }
    fn rate(&self) -> f64 {
        self.covered as f64 / self.measured.max(1) as f64
    }
}

/// Cells (gyro family, run length s, term) where the band of issue 18 item 3 is NOT met
/// (this test, 200 seeds; docs/eval/RESULTS.md has the table). Each must still be within
/// 0.05 of the band or pass a binomial test of its coverage against 68.27 %
/// ([`consistent_with_one_sigma`]), so a known cell that gets worse fails too. The 8 h
/// test treats every cell so.
///
/// None since stop 28. The ARW of the flicker-dominated gyro in 40 min (0.60 until then)
/// came inside when the simulated flicker was made flat down to 1 s (`mc_flicker_bank`)
/// and the read-off's error propagated through the refit
/// (`src/estimation/online/estimate.rs`, step 2). The RRW of the RRW-dominated gyro in
/// 10 min (listed since stop 24; its longest usable tau, 66 s, is near the ARW/RRW
/// crossover at 62 s) is now measured in 1 of 600 gyro-runs, below the 10 at which a
/// cell's coverage is checked (11 of 600, 6 covered, before; before the
/// selection-adjusted intervals of `src/estimation/online/selective.rs` none of the
/// measured runs was covered).
const MC_KNOWN_SHORT: &[(&str, usize, &str)] = &[];

/// Two-sided exact binomial test at 1 %: `covered` of `n` is consistent with a coverage
/// of 68.27 %.
fn consistent_with_one_sigma(covered: usize, n: usize) -> bool {
    let p = vgyro::estimation::allan::ONE_SIGMA;
    let ln_fact = |k: usize| (1..=k).map(|i| (i as f64).ln()).sum::<f64>();
    let pmf = |k: usize| {
        (ln_fact(n) - ln_fact(k) - ln_fact(n - k)
            + k as f64 * p.ln()
            + (n - k) as f64 * (1.0 - p).ln())
        .exp()
    };
    let lower: f64 = (0..=covered).map(pmf).sum();
    let upper: f64 = (covered..=n).map(pmf).sum();
    2.0 * lower.min(upper) >= 0.01
}

/// Coverage of every term over `seeds` runs of `secs` s of family `g`.
fn mc_cell(g: &McGyro, secs: usize, seeds: u64) -> [Coverage; 5] {
    let mut cov: [Coverage; 5] = Default::default();
    for seed in 0..seeds {
        let online = mc_run(g, seed, secs, OnlineSettings::default(), |_| {});
        let est = online.estimate().expect("estimate");
        for (i, gy) in est.gyros.iter().enumerate() {
            let (p, f) = (&gy.pooled, MC_SCALE[i]);
            cov[0].add(&p.arw, f * g.arw * DEG_PER_SQRT_H);
            cov[1].add(
                &p.bias_instability,
                f * g.bi * vgyro::estimation::units::DEG_PER_H,
            );
            cov[2].add(&p.rrw, f * g.rrw * DEG_PER_H_PER_SQRT_H);
        }
        for i in 0..N {
            for j in i + 1..N {
                let k = i * N + j;
                cov[3].add_rho(est.rho_n[k], est.rho_n_sigma[k], g.rho_n);
                cov[4].add_rho(est.rho_b[k], est.rho_b_sigma[k], g.rho_b);
            }
        }
    }
    cov
}

const MC_TERMS: [&str; 5] = ["ARW", "BI", "RRW", "rho_n", "rho_b"];

/// Prints a cell and returns the criteria it fails (`known` cells: the bounds, the false
/// RRW, and a coverage within 0.05 of the band or consistent with 68 % by a binomial test).
fn mc_check(
    g: &McGyro,
    secs: usize,
    cov: &[Coverage; 5],
    known: &[(&str, usize, &str)],
) -> Vec<String> {
    let mut failures = Vec::new();
    for (name, c) in MC_TERMS.iter().zip(cov) {
        let is_known = known.contains(&(g.name, secs, *name));
        println!(
            "{} {secs} s {name}: measured {} covered {:.3} mean z {:+.2} rms z {:.2} \
             beyond 3 sigma {} bounds {} bound below truth {}{}",
            g.name,
            c.measured,
            c.rate(),
            c.z_sum / c.measured.max(1) as f64,
            (c.z_sq / c.measured.max(1) as f64).sqrt(),
            c.outside_3sigma,
            c.bounds,
            c.bound_below_truth,
            if is_known { " (known short)" } else { "" }
        );
        let total = (c.measured + c.bounds) as f64;
        if c.bound_below_truth as f64 > 0.02 * total {
            failures.push(format!("{} {secs} s {name}: bound below truth", g.name));
        }
        if *name == "RRW" && c.outside_3sigma as f64 >= 0.02 * total {
            failures.push(format!("{} {secs} s RRW: false measured", g.name));
        }
        if is_known {
            let near = (0.55..=0.81).contains(&c.rate());
            if c.measured > 0 && !near && !consistent_with_one_sigma(c.covered, c.measured) {
                failures.push(format!(
                    "{} {secs} s {name} (known short): {} of {} covered",
                    g.name, c.covered, c.measured
                ));
            }
            continue;
        }
        if c.measured >= 10 && !(0.60..=0.76).contains(&c.rate()) {
            failures.push(format!(
                "{} {secs} s {name}: coverage {:.2}",
                g.name,
                c.rate()
            ));
        }
    }
    failures
}

/// Issue 18 item 3: 200 seeds x {10 min, 40 min, 2 h} x {flicker-, RRW-dominated}, N = 3
/// unequal gyros (`MC_SCALE`), the estimator core on generated 1 Hz means (about 80 s
/// in release; with 100 seeds a cell's coverage still moved by about 0.04 between seed
/// sets, 0.70 and 0.78 for the 10 min bias instability). Per cell and term reported as measured in at least 10 gyro-runs:
/// the 68 % interval covers the truth in 60-76 % of them; RRW "measured" with the truth
/// outside 3 sigma in under 2 %; and in every cell an upper bound falls below the truth
/// in at most 2 % (a bound may lower a filter parameter, so a bound below the truth
/// would be harmful). Cells in `MC_KNOWN_SHORT` get the weaker coverage check of
/// [`mc_check`].
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn mc_identification_coverage() {
    let mut failures = Vec::new();
    for g in [FLICKER, RRWDOM] {
        for secs in [600usize, 2400, 7200] {
            let cov = mc_cell(&g, secs, 200);
            failures.extend(mc_check(&g, secs, &cov, MC_KNOWN_SHORT));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The 8 h size of the Monte Carlo, run once for docs/eval/RESULTS.md (about a minute):
/// `cargo test --release --test online_retune mc_identification_coverage_8h -- --ignored
/// --nocapture`. Prints the cells; asserts only that no bound falls below the truth.
#[test]
#[ignore = "eval size: 100 runs of 8 h per family"]
fn mc_identification_coverage_8h() {
    let mut failures = Vec::new();
    for g in [FLICKER, RRWDOM] {
        let cov = mc_cell(&g, 8 * 3600, 100);
        let all: Vec<(&str, usize, &str)> =
            MC_TERMS.iter().map(|t| (g.name, 8 * 3600, *t)).collect();
        failures.extend(mc_check(&g, 8 * 3600, &cov, &all));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Issue 18 item 3: the retuned filter is never worse than the start-up one by more than
/// 5 % at the configured bandwidth (10 Hz at 200 Hz), both designs evaluated under the
/// truth (`ErrorUnderTruth`: white-noise variance of the fused rate and drift intensity),
/// both asserted.
/// Start-up model as in the issue: ARW 0.2, RRW 1.0 deg/h/sqrt(h), no correlation; the
/// daemon's retune loop (`OnlineNoise::retune` every 600 s after 300 stationary s).
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn mc_retuned_filter_is_not_worse_at_the_configured_bandwidth() {
    use vgyro::estimation::fusion::{ErrorUnderTruth, RateModel};
    let dt = 1.0 / RATE_HZ as f64;
    let start = ArrayNoise::from_datasheet(
        &[0.2; N],
        &[1.0; N],
        &Correlation::Uniform(0.0),
        &Correlation::Uniform(0.0),
    )
    .unwrap();
    let design = |m: &ArrayNoise, truth: &ArrayNoise| {
        let q = RateModel::BandwidthHz(10.0).resolve(m, dt).unwrap();
        ErrorUnderTruth::compute(m, q, dt, truth).unwrap()
    };
    let settings = OnlineSettings {
        min_stationary_s: 300,
        retune_period_s: 600,
        ..OnlineSettings::default()
    };
    let mut worst = (0.0f64, 0.0f64);
    for g in [FLICKER, RRWDOM] {
        let truth = mc_truth(&g);
        let e0 = design(&start, &truth);
        // The truth's own design: the best this bandwidth allows.
        let et = design(&truth, &truth);
        let q = RateModel::BandwidthHz(10.0).resolve(&truth, dt).unwrap();
        let an = vgyro::estimation::fusion::Analysis::compute(&truth, q, dt).unwrap();
        assert!(
            (et.white_var_rad2_per_s2 / an.rate_error_std_white_rad_per_s.powi(2) - 1.0).abs()
                < 1e-9
        );
        assert!((et.drift_rad2_per_s3 / an.rrw_rad_per_s_per_sqrt_s.powi(2) - 1.0).abs() < 1e-9);
        for secs in [600usize, 2400, 7200] {
            let mut ratios = Vec::new();
            for seed in 0..50u64 {
                let mut current = start.clone();
                mc_run(&g, 500 + seed, secs, settings, |o| {
                    if let Some(n) = o.retune(&current) {
                        current = n;
                    }
                });
                let e = design(&current, &truth);
                assert!((e.bandwidth_hz.unwrap() / 10.0 - 1.0).abs() < 1e-6);
                let w = e.white_var_rad2_per_s2 / e0.white_var_rad2_per_s2;
                let d = e.drift_rad2_per_s3 / e0.drift_rad2_per_s3;
                // The first level's DC weights are the minimum-drift weights of its drift
                // model: the drift check of `retune.rs` relies on it.
                let gls = |m: &ArrayNoise| {
                    truth
                        .q_b()
                        .quad(&vgyro::estimation::fusion::optimal_weights(m, 1e-6).unwrap())
                };
                let d_gls = gls(&current) / gls(&start);
                assert!((d_gls / d - 1.0).abs() < 1e-4, "DC weights: {d_gls} vs {d}");
                ratios.push((w, d));
                worst = (worst.0.max(w), worst.1.max(d));
            }
            let mean = |k: usize| {
                ratios
                    .iter()
                    .map(|r| if k == 0 { r.0 } else { r.1 })
                    .sum::<f64>()
                    / ratios.len() as f64
            };
            println!(
                "{} {secs} s: retuned/start-up white variance mean {:.4} max {:.4}, drift mean {:.4} max {:.4} (truth's design: {:.4}, {:.4})",
                g.name,
                mean(0),
                ratios.iter().map(|r| r.0).fold(0.0, f64::max),
                mean(1),
                ratios.iter().map(|r| r.1).fold(0.0, f64::max),
                et.white_var_rad2_per_s2 / e0.white_var_rad2_per_s2,
                et.drift_rad2_per_s3 / e0.drift_rad2_per_s3,
            );
        }
    }
    // Both parts hold: white worst 1.0000, drift worst 1.018 at stop 28 (1.023 at stop
    // 27, 1.021 on 2026-12-24, before the selection-adjusted intervals). Before the
    // drift check of `retune.rs` the step-bounded retunes, raising the resolved K_i and
    // not the others, took single runs to 3.8x the start-up design's drift (RRW-dominated,
    // 40 min) and 2.0x (flicker-dominated, 2 h).
    assert!(worst.0 <= 1.05, "worst white-variance ratio {}", worst.0);
    assert!(worst.1 <= 1.05, "worst drift-intensity ratio {}", worst.1);
}

/// Issue 18 item 1: a retune keeps the configured bandwidth (q_omega solved again), and
/// with a configured q_omega keeps q_omega and reports the bandwidth it became.
#[test]
fn retune_holds_the_configured_bandwidth() {
    use vgyro::daemon::estimators::{EstimatorBank, FilterKind, FusionSettings};
    use vgyro::estimation::fusion::RateModel;
    let model = |arw: f64, rrw: f64| {
        ArrayNoise::from_datasheet(
            &[arw; N],
            &[rrw; N],
            &Correlation::Uniform(0.0),
            &Correlation::Uniform(0.0),
        )
        .unwrap()
    };
    // The start: ARW 0.2, RRW 1.0; the data say ARW 0.5, RRW 4.
    let (start, truth) = (model(0.2, 1.0), model(0.5, 4.0));
    let dt = 1.0 / RATE_HZ as f64;
    let settings = |rate_model| FusionSettings {
        noise: start.clone(),
        rate_model,
        kind: FilterKind::Auto,
        tikhonov: 1e-6,
        init: FilterInit::default(),
    };
    let mut bank =
        EstimatorBank::new(&settings(RateModel::BandwidthHz(10.0)), &[EYE; N], dt).unwrap();
    let q0 = bank.q_omega;
    bank.retune(&truth).unwrap();
    let bw = bank.analysis.bandwidth_hz.unwrap();
    assert!(
        (bw / 10.0 - 1.0).abs() < 1e-6,
        "bandwidth after retune {bw}"
    );
    assert!(
        bank.q_omega > 5.0 * q0,
        "q_omega {} -> {}",
        q0,
        bank.q_omega
    );
    assert!((bank.analysis.dc_gain - 1.0).abs() < 1e-3);
    // A configured q_omega is kept; the bandwidth falls with the larger ARW (the issue's
    // 10 -> 3.1 Hz) and the analysis says so.
    let mut bank = EstimatorBank::new(&settings(RateModel::QOmega(q0)), &[EYE; N], dt).unwrap();
    bank.retune(&truth).unwrap();
    assert_eq!(bank.q_omega, q0);
    let bw = bank.analysis.bandwidth_hz.unwrap();
    println!("q_omega {q0:e} kept: bandwidth 10 Hz -> {bw:.3} Hz");
    assert!(bw < 5.0, "bandwidth with the kept q_omega {bw}");
}

// ---------------------------------------------------------------------------------------
// Issue 18 item 4: the same estimator on real static data (docs/real/IDENTIFICATION.md).

/// The folder of the gyro data sets from `VGYRO_GYRO_DATA_DIR` (as `tests/integration/ansfl.rs`):
/// `None` (skip, with a message) when unset, a failure when unset under CI.
fn gyro_data_dir() -> Option<std::path::PathBuf> {
    let Some(root) = std::env::var_os("VGYRO_GYRO_DATA_DIR") else {
        assert!(
            std::env::var_os("CI").is_none(),
            "VGYRO_GYRO_DATA_DIR is not set under CI: point it at the folder of the gyro data sets"
        );
        eprintln!("skipping: set VGYRO_GYRO_DATA_DIR to the folder of the gyro data sets");
        return None;
    };
    let root = std::path::PathBuf::from(root);
    for sub in ["ansfl_xsens_dot_array", "imucalibration_mpu6050"] {
        assert!(root.join(sub).is_dir(), "{}: no {sub}/", root.display());
    }
    Some(root)
}

/// Per-second means of one IMU (gyro rad/s, accel mean and std): `samples` of (gyro,
/// accel) at `rate_hz`, a partial last second dropped, rows with a non-finite value
/// skipped (counted).
fn seconds_of(
    samples: &[([f64; 3], [f64; 3])],
    rate_hz: usize,
) -> Vec<([f64; 3], [f64; 3], [f64; 3])> {
    samples
        .chunks_exact(rate_hz)
        .map(|c| {
            let good: Vec<_> = c
                .iter()
                .filter(|(g, a)| g.iter().chain(a).all(|v| v.is_finite()))
                .collect();
            let n = good.len().max(1) as f64;
            let gm = [0, 1, 2].map(|k| good.iter().map(|(g, _)| g[k]).sum::<f64>() / n);
            let am = [0, 1, 2].map(|k| good.iter().map(|(_, a)| a[k]).sum::<f64>() / n);
            let sd = [0, 1, 2].map(|k| {
                (good
                    .iter()
                    .map(|(_, a)| (a[k] - am[k]).powi(2))
                    .sum::<f64>()
                    / n)
                    .sqrt()
            });
            (gm, am, sd)
        })
        .collect()
}

/// One unit through a one-gyro `OnlineNoise`; returns it and the seconds the detector
/// did not accept.
fn identify_real(
    secs: &[([f64; 3], [f64; 3], [f64; 3])],
    settings: OnlineSettings,
) -> (OnlineNoise, usize) {
    let mut online = OnlineNoise::new(1, settings).unwrap();
    let mut rejected = 0;
    for (g, a, s) in secs {
        let st = online
            .push_second(&SecondInput {
                gyro_mean: &[*g],
                valid: &[true],
                accel_mean: *a,
                accel_std: *s,
                rate_mean: *g,
            })
            .unwrap();
        rejected += usize::from(!matches!(
            st,
            SecondStatus::Accepted | SecondStatus::Settling
        ));
    }
    (online, rejected)
}

fn read_xsens(path: &std::path::Path) -> Vec<([f64; 3], [f64; 3])> {
    use std::io::Read as _;
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut text = String::new();
    flate2::read::GzDecoder::new(f)
        .read_to_string(&mut text)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // Header, then an all-zero placeholder row; columns f_x..f_z 4..6 (m/s^2), w_x..w_z
    // 7..9 (deg/s). A row that does not parse becomes NaN and is skipped per second.
    text.lines()
        .skip(2)
        .map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|x| x.trim().parse::<f64>().unwrap_or(f64::NAN))
                .collect();
            let at = |k: usize| v.get(k).copied().unwrap_or(f64::NAN);
            ([7, 8, 9].map(|k| at(k) * DEG), [4, 5, 6].map(at))
        })
        .collect()
}

/// MPU-6050 log: int16 counts at 100 Hz after 5 header lines; gyro calibrated with the
/// authors' scale and bias (`params_gyro.csv`: 6 misalignments, 3 scales rad/s/LSB, 3
/// biases LSB; the sub-percent misalignment does not change a noise figure and is not
/// applied); the accelerometer's counts scaled so that the file's mean norm is g (its
/// full-scale setting is not recorded; the detector needs only the norm's spread).
fn read_mpu(path: &std::path::Path, params: &[f64]) -> Vec<([f64; 3], [f64; 3])> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rows: Vec<[f64; 6]> = text
        .lines()
        .skip(5)
        .enumerate()
        .map(|(i, l)| {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            assert_eq!(v.len(), 6, "{} line {}: {l:?}", path.display(), i + 6);
            [v[0], v[1], v[2], v[3], v[4], v[5]]
        })
        .collect();
    let norm = rows
        .iter()
        .map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt())
        .sum::<f64>()
        / rows.len() as f64;
    let g = 9.80665 / norm;
    rows.iter()
        .map(|r| {
            (
                [0, 1, 2].map(|k| params[6 + k] * (r[3 + k] - params[9 + k])),
                [r[0] * g, r[1] * g, r[2] * g],
            )
        })
        .collect()
}

fn fmt_term(e: &Estimate, unit: f64) -> String {
    match *e {
        Estimate::Estimate { value, sigma } => format!("{:.3} ± {:.3}", value / unit, sigma / unit),
        Estimate::UpperBound(b) => format!("< {:.3}", b / unit),
    }
}

/// What the online estimator resolves on the real static logs, printed as the table of
/// docs/real/IDENTIFICATION.md. Headline asserted: ARW is measured on every log (Xsens DOT
/// 0.5-1.2 x the datasheet 0.42 deg/sqrt(h); MPU-6050 within 25 % of the authors'
/// published R), RRW is only an upper bound on every log (120 s and 100 s, 449 s are far
/// too short for it), and on the MPU-6050 that bound is not below the published q.
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn real_static_logs_resolve_arw_and_only_bound_rrw() {
    use vgyro::estimation::units::DEG_PER_H;
    let Some(root) = gyro_data_dir() else { return };
    // The DOT units' turn-on biases reach about 1 deg/s (x_stat_2 z: 0.96 deg/s), above
    // the detector's default 1 deg/s, which is meant for the bias plus earth rate.
    // Their accelerometers read |a| up to 10.17 m/s^2 at rest (x_stat_2), 0.36 above g,
    // outside the default 0.3 norm tolerance: the logs are static by construction, so the
    // detector gets 1 m/s^2 and 5 deg/s here (it still rejects the corrupt second). The
    // MPU-6050's accelerometer noise alone is 0.03-0.08 m/s^2 per second at 100 Hz, above
    // the default 0.05 m/s^2 limit on the per-second std: 0.2 here.
    let mut settings = OnlineSettings::default();
    settings.stationarity.rate_max_deg_s = 5.0;
    settings.stationarity.accel_norm_tol_m_s2 = 1.0;
    settings.stationarity.accel_std_max_m_s2 = 0.2;
    println!("| log | s | stationary s | ARW deg/sqrt(h) | BI deg/h | RRW deg/h/sqrt(h) |");
    println!("|---|---|---|---|---|---|");
    let row = |name: &str, secs: usize, st: usize, t: &vgyro::estimation::online::TermEstimates| {
        println!(
            "| {name} | {secs} | {st} | {} | {} | {} |",
            fmt_term(&t.arw, DEG_PER_SQRT_H),
            fmt_term(&t.bias_instability, DEG_PER_H),
            fmt_term(&t.rrw, DEG_PER_H_PER_SQRT_H)
        );
    };
    let mut rrw_measured = 0;
    for unit in 1..=10 {
        let path = root.join(format!("ansfl_xsens_dot_array/x_stat_{unit}.csv.gz"));
        let secs = seconds_of(&read_xsens(&path), 120);
        let (online, rejected) = identify_real(&secs, settings);
        let st = online.stationary_s();
        let t = online
            .estimate()
            .map(|e| e.gyros[0].pooled)
            .unwrap_or_else(|| panic!("{}: no estimate ({rejected} s rejected)", path.display()));
        row(&format!("Xsens DOT x_stat_{unit}"), secs.len(), st, &t);
        let arw = match t.arw {
            Estimate::Estimate { value, .. } => value / DEG_PER_SQRT_H,
            Estimate::UpperBound(_) => panic!("unit {unit}: ARW not measured"),
        };
        assert!((0.21..=0.504).contains(&arw), "unit {unit}: ARW {arw}");
        rrw_measured += usize::from(matches!(t.rrw, Estimate::Estimate { .. }));
    }
    // One unit (x_stat_6) shows a +1/2 slope from 10 s on, 367 +- 225 deg/h/sqrt(h): a
    // drift of that unit in that log, which 120 s cannot tell from a ramp; the rest bound.
    assert!(
        rrw_measured <= 1,
        "RRW measured on {rrw_measured} of 10 DOT units"
    );
    let dir = root.join("imucalibration_mpu6050");
    let params: Vec<f64> = std::fs::read_to_string(dir.join("params_gyro.csv"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join("params_gyro.csv").display()))
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect();
    assert_eq!(params.len(), 12, "params_gyro.csv: 12 numbers");
    // Published R per sample (rad^2/s^2 at 100 Hz) and q (rad^2/s^3), x y z (y: no q).
    let published_r = [2.830380e-06, 4.934009e-06, 3.320220e-06];
    let published_q = [1.693279e-11, f64::NAN, 2.275621e-11];
    let arw_pub = published_r.map(|r: f64| (r * 0.01).sqrt());
    let rrw_pub = published_q.map(|q: f64| q.sqrt());
    println!(
        "(MPU-6050 published: ARW {:.3}/{:.3}/{:.3} deg/sqrt(h), RRW {:.1}/-/{:.1} deg/h/sqrt(h) for x/y/z)",
        arw_pub[0] / DEG_PER_SQRT_H,
        arw_pub[1] / DEG_PER_SQRT_H,
        arw_pub[2] / DEG_PER_SQRT_H,
        rrw_pub[0] / DEG_PER_H_PER_SQRT_H,
        rrw_pub[2] / DEG_PER_H_PER_SQRT_H
    );
    for file in ["imu_static_test.csv", "example_data_tinit_calc.csv"] {
        let path = dir.join(file);
        let secs = seconds_of(&read_mpu(&path, &params), 100);
        let (online, _) = identify_real(&secs, settings);
        let est = online
            .estimate()
            .unwrap_or_else(|| panic!("{}: no estimate", path.display()));
        let st = online.stationary_s();
        row(
            &format!("MPU-6050 {file} (pooled)"),
            secs.len(),
            st,
            &est.gyros[0].pooled,
        );
        for (a, t) in est.gyros[0].axes.iter().enumerate() {
            row(
                &format!("MPU-6050 {file} axis {}", ["x", "y", "z"][a]),
                secs.len(),
                st,
                t,
            );
            let arw = match t.arw {
                Estimate::Estimate { value, .. } => value,
                Estimate::UpperBound(_) => panic!("{file} axis {a}: ARW not measured"),
            };
            assert!(
                (arw / arw_pub[a] - 1.0).abs() < 0.25,
                "{file} axis {a}: ARW {arw} vs {}",
                arw_pub[a]
            );
            match t.rrw {
                Estimate::UpperBound(b) => {
                    assert!(
                        rrw_pub[a].is_nan() || b >= rrw_pub[a],
                        "{file} axis {a}: RRW bound {b} below published {}",
                        rrw_pub[a]
                    )
                }
                e => panic!("{file} axis {a}: RRW {e:?} measured from {} s", secs.len()),
            }
        }
    }
}

/// Issue 18 item 1, general mounting: the stacked filter's own bandwidth solve. With
/// every mounting the identity it is the aligned analysis; with rotated triads the bank
/// solves q_omega so that its slowest body axis has the configured 10 Hz (the aligned
/// model's q_omega gives it another bandwidth), and a retune keeps it.
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn stacked_filter_holds_the_configured_bandwidth() {
    use vgyro::daemon::estimators::{EstimatorBank, FilterKind, FusionSettings};
    use vgyro::estimation::fusion::{Analysis, RateModel, StackedResponse};
    let dt = 1.0 / RATE_HZ as f64;
    let truth = true_noise();
    let q = RateModel::BandwidthHz(10.0).resolve(&truth, dt).unwrap();
    let aligned = Analysis::compute(&truth, q, dt).unwrap();
    let st = StackedResponse::compute(&truth, &[EYE; N], q, dt).unwrap();
    for c in 0..3 {
        let (b, a) = (st.bandwidth_hz[c].unwrap(), aligned.bandwidth_hz.unwrap());
        assert!((b / a - 1.0).abs() < 1e-6, "axis {c}: {b} vs aligned {a}");
        assert!((st.dc_gain[c] / aligned.dc_gain - 1.0).abs() < 1e-9);
    }
    // Rotated and inverted triads (unit-norm rows, M' M invertible).
    let (c45, s45) = (
        std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    );
    let mounting = [
        EYE,
        [[c45, s45, 0.0], [-s45, c45, 0.0], [0.0, 0.0, 1.0]],
        [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    ];
    let with_aligned_q = StackedResponse::compute(&truth, &mounting, q, dt).unwrap();
    println!(
        "stacked filter at the aligned model's q_omega: {:?} Hz",
        with_aligned_q.bandwidth_hz
    );
    let settings = FusionSettings {
        noise: truth.clone(),
        rate_model: RateModel::BandwidthHz(10.0),
        kind: FilterKind::Auto,
        tikhonov: 1e-6,
        init: FilterInit::default(),
    };
    let mut bank = EstimatorBank::new(&settings, &mounting, dt).unwrap();
    assert!(bank.stacked);
    let r = bank.stacked_response.clone().unwrap();
    println!(
        "stacked filter solved for 10 Hz: q_omega {:e}, axes {:?} Hz, DC {:?}",
        bank.q_omega, r.bandwidth_hz, r.dc_gain
    );
    assert!((bank.bandwidth_hz().unwrap() / 10.0 - 1.0).abs() < 1e-5);
    let wider = ArrayNoise::new(
        &truth.arw().iter().map(|v| 2.0 * v).collect::<Vec<_>>(),
        truth.rrw(),
        &Correlation::Uniform(RHO_N),
        &Correlation::Uniform(RHO_B),
    )
    .unwrap();
    bank.retune(&wider).unwrap();
    assert!(
        (bank.bandwidth_hz().unwrap() / 10.0 - 1.0).abs() < 1e-5,
        "{:?}",
        bank.stacked_response
    );
}
