//! The second level (the attitude filter) on the simulated consumer-grade board (N = 4,
//! ARW 0.3 deg/sqrt(h), bias instability 10 deg/h; `config/attitude/*.toml`) through the
//! whole in-process pipeline (simulator -> front end -> first-level Kalman virtual gyro ->
//! attitude filter), against the truth and against Madgwick and Mahony (`ahrs` 0.7) tuned
//! on a separate seed. Error measures: `attitude_eval/harness.rs`; baselines and their frame
//! conversion: `attitude_eval/baselines.rs`. The heavy tests run in release only
//! (`cargo test --release --test integration attitude_eval::`).
//!
//! Targets (the issue's): roll and pitch RMS < 0.2 deg and yaw RMS < 0.5 deg in the
//! manoeuvre; a lower RMS than tuned Madgwick and Mahony on the same data; bounded error
//! through linear-acceleration bursts and a magnetic anomaly and recovery after them; the
//! 6-state covariance consistent (average NEES inside its two-sided 95 % chi-square
//! bounds); the residual bias converged from a cold start within a stated time.

mod baselines;
mod harness;

use baselines::{enu_to_nwu, nwu_to_enu, Baseline, Gains};
use harness::{angle_error, record, ErrStats, Mekf, Scenario};
use vgyro::estimation::math as quat;
use vgyro::estimation::units::{DEG, DEG_PER_H};

/// Seconds of the manoeuvre left out of the statistics (the bias settles).
const SETTLE_S: f64 = 10.0;

#[test]
fn frame_conversions_map_north_and_round_trip() {
    // Body x pointing North: yaw +90 deg in ENU (counter-clockwise from East) is the NWU
    // identity (x North).
    let north = quat::from_euler_zyx(0.0, 0.0, 90.0 * DEG);
    let nwu = enu_to_nwu(&north);
    assert!(nwu.angle() < 1e-12, "{}", nwu.angle());
    let q = quat::from_euler_zyx(0.3, -0.2, 1.1);
    assert!(angle_error(&q, &nwu_to_enu(&enu_to_nwu(&q))) < 1e-12);
}

#[test]
fn every_baseline_reads_zero_error_at_rest_from_its_own_identity() {
    // Started at their own identity (not at the truth), all three converge on static data
    // to the true attitude once their output is converted: a wrong frame mapping would
    // leave an error of 90 deg or more.
    let sc = Scenario::load("static").unwrap();
    let recs = record(&sc, 7, 30.0).unwrap();
    let ahrs_identity = nwu_to_enu(&nalgebra::UnitQuaternion::identity());
    for (g, q0) in [
        (Gains::Madgwick { beta: 0.1 }, ahrs_identity),
        (Gains::Mahony { kp: 2.0, ki: 0.0 }, ahrs_identity),
        (Gains::Fusion { gain: 0.5 }, quat::IDENTITY_Q),
    ] {
        let mut b = Baseline::new(g, recs[0].dt_s, &q0);
        let mut worst: f64 = 0.0;
        for r in &recs {
            let q = b.step(r);
            if r.t_s > 25.0 {
                worst = worst.max(angle_error(&r.q_true, &q));
            }
        }
        assert!(worst < 1.0 * DEG, "{}: {} deg", g.name(), worst / DEG);
    }
}

/// MEKF (started at the truth) and the given baselines over `recs`, statistics from
/// `SETTLE_S`.
fn run_all(
    sc: &Scenario,
    recs: &[harness::Rec],
    gains: &[Gains],
) -> (ErrStats, Vec<ErrStats>, Mekf) {
    let mut mekf = Mekf::new(sc.attitude, Some(recs[0].q_true)).unwrap();
    let mut bl: Vec<Baseline> = gains
        .iter()
        .map(|g| Baseline::new(*g, recs[0].dt_s, &recs[0].q_true))
        .collect();
    let mut s = ErrStats::default();
    let mut sb = vec![ErrStats::default(); gains.len()];
    for r in recs {
        let q = mekf.step(r);
        let qb: Vec<_> = bl.iter_mut().map(|b| b.step(r)).collect();
        if r.t_s >= SETTLE_S {
            s.add(&r.q_true, &q);
            for (st, q) in sb.iter_mut().zip(&qb) {
                st.add(&r.q_true, q);
            }
        }
    }
    (s, sb, mekf)
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn manoeuvre_meets_the_targets_and_beats_tuned_madgwick_and_mahony() {
    let sc = Scenario::load("manoeuvre").unwrap();
    // Gains tuned on seed 101, evaluated on seeds 1 and 2.
    let tuning = record(&sc, 101, 60.0).unwrap();
    let (madg, _) = baselines::tune("madgwick", &tuning, SETTLE_S);
    let (mah, _) = baselines::tune("mahony", &tuning, SETTLE_S);
    for seed in [1, 2] {
        let recs = record(&sc, seed, 120.0).unwrap();
        let (s, sb, _) = run_all(&sc, &recs, &[madg, mah]);
        let rms = s.rms().map(|v| v / DEG);
        println!(
            "seed {seed}: mekf rms roll {:.3} pitch {:.3} yaw {:.3} total {:.3} deg; \
             {} {:.3}, {} {:.3}",
            rms[0],
            rms[1],
            rms[2],
            rms[3],
            madg.describe(),
            sb[0].rms()[3] / DEG,
            mah.describe(),
            sb[1].rms()[3] / DEG
        );
        assert!(rms[0] < 0.2 && rms[1] < 0.2, "seed {seed}: {rms:?}");
        assert!(rms[2] < 0.5, "seed {seed}: {rms:?}");
        for (g, b) in [madg, mah].iter().zip(&sb) {
            assert!(
                s.rms()[3] < b.rms()[3],
                "seed {seed}: {} {} RMS {} deg <= ours {} deg",
                g.name(),
                g.describe(),
                b.rms()[3] / DEG,
                rms[3]
            );
        }
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn disturbances_are_rejected_and_the_filter_recovers_after_them() {
    let sc = Scenario::load("disturbances").unwrap();
    let windows: Vec<(f64, f64)> = sc
        .model
        .accel_bursts
        .iter()
        .chain(&sc.model.mag_anomalies)
        .map(|d| (d.start_s, d.end_s))
        .collect();
    assert_eq!(windows.len(), 3);
    for seed in [1, 2] {
        let recs = record(&sc, seed, 120.0).unwrap();
        let mut mekf = Mekf::new(sc.attitude, Some(recs[0].q_true)).unwrap();
        let mut worst: f64 = 0.0;
        let mut after = vec![ErrStats::default(); windows.len()];
        for r in &recs {
            let q = mekf.step(r);
            assert!(q.iter().all(|v| v.is_finite()));
            let e = angle_error(&r.q_true, &q);
            if r.t_s >= SETTLE_S {
                worst = worst.max(e);
            }
            // Recovered: from 5 s after each disturbance ends, for 10 s.
            for (w, st) in windows.iter().zip(after.iter_mut()) {
                if r.t_s >= w.1 + 5.0 && r.t_s < w.1 + 15.0 {
                    st.add(&r.q_true, &q);
                }
            }
        }
        let c = mekf.f.counters();
        println!(
            "seed {seed}: worst {:.3} deg; after: {:?}; {c:?}",
            worst / DEG,
            after.iter().map(|s| s.rms()[3] / DEG).collect::<Vec<_>>()
        );
        // No divergence: finite everywhere (checked above) and under 90 deg at worst.
        assert!(worst < 90.0 * DEG, "seed {seed}: worst {} deg", worst / DEG);
        // Recovered: back under the clean targets (0.2 deg tilt, 0.5 deg yaw).
        for (w, st) in windows.iter().zip(&after) {
            let rms = st.rms();
            assert!(
                rms[0] < 0.2 * DEG && rms[1] < 0.2 * DEG && rms[2] < 0.5 * DEG,
                "seed {seed}, after {w:?}: {:?} deg",
                rms.map(|v| v / DEG)
            );
        }
        // The gates saw the disturbances.
        assert!(c.accel_rejected_norm + c.accel_rejected_chi2 > 100, "{c:?}");
        assert!(
            c.mag_rejected_norm + c.mag_rejected_dip + c.mag_rejected_chi2 > 100,
            "{c:?}"
        );
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn the_error_stays_within_one_degree_through_the_disturbances() {
    // The "no divergence through the disturbances", read strictly: the worst total
    // error during the bursts and the anomaly stays under 1 deg (twice the yaw target).
    let sc = Scenario::load("disturbances").unwrap();
    for seed in [1, 2] {
        let recs = record(&sc, seed, 120.0).unwrap();
        let (s, _, m) = run_all(&sc, &recs, &[]);
        assert!(
            s.max[3] < 1.0 * DEG,
            "seed {seed}: worst {} deg, {:?}",
            s.max[3] / DEG,
            m.f.counters()
        );
    }
}

/// Model-matched second level: the simulator's accelerometer and magnetometer noise and the
/// first level's output white-noise density and drift.
fn matched(sc: &Scenario, arw: f64, rrw: f64) -> vgyro::estimation::attitude::AttitudeSettings {
    let mut s = sc.attitude;
    s.gyro_bias_random_walk_rad_s_per_sqrt_s = rrw;
    s.accel_noise_std_m_s2 = sc.model.accel_noise_std_m_s2;
    s.mag_noise_std_ut = sc.model.mag_noise_std_ut;
    s.mag_residual_std_ut = sc.model.mag_residual_std_ut;
    s.gyro_noise_density_rad_per_sqrt_s = arw;
    s
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn nees_is_inside_its_chi_square_bounds_over_a_monte_carlo() {
    const RUNS: usize = 24;
    const LEN_S: f64 = 30.0;
    // The model-matched scenarios: no flicker, which neither level models.
    for name in ["matched_static", "matched_manoeuvre"] {
        let sc = Scenario::load(name).unwrap();
        let mut sum3 = vec![0.0; LEN_S as usize];
        let mut sum6 = vec![0.0; LEN_S as usize];
        for run in 0..RUNS {
            let mut src = harness::Source::new(&sc, 1000 + run as u64).unwrap();
            let a = src.analysis();
            let settings = matched(&sc, a.arw_rad_per_sqrt_s, a.rrw_rad_per_s_per_sqrt_s);
            let first = src.next_rec();
            let mut mekf = Mekf::new(settings, Some(first.q_true)).unwrap();
            mekf.step(&first);
            let n = (LEN_S / sc.model.dt_s).round() as usize;
            let per_s = (1.0 / sc.model.dt_s).round() as usize;
            for k in 1..n {
                let r = src.next_rec();
                mekf.step(&r);
                if k % per_s == 0 {
                    let (n3, n6) = mekf.nees(&r);
                    sum3[k / per_s] += n3;
                    sum6[k / per_s] += n6;
                }
            }
        }
        let (lo3, hi3) = harness::anees_bounds(RUNS, 3, 0.95);
        let (lo6, hi6) = harness::anees_bounds(RUNS, 6, 0.95);
        // Checkpoints every second from 5 s on.
        let a3: Vec<f64> = sum3[5..].iter().map(|s| s / RUNS as f64).collect();
        let a6: Vec<f64> = sum6[5..].iter().map(|s| s / RUNS as f64).collect();
        let inside = |a: &[f64], lo: f64, hi: f64| {
            a.iter().filter(|v| **v >= lo && **v <= hi).count() as f64 / a.len() as f64
        };
        let (f3, f6) = (inside(&a3, lo3, hi3), inside(&a6, lo6, hi6));
        println!(
            "{name}: ANEES3 {a3:.2?} in [{lo3:.2}, {hi3:.2}] {f3:.2}; \
             ANEES6 {a6:.2?} in [{lo6:.2}, {hi6:.2}] {f6:.2}"
        );
        // 95 % bounds per checkpoint; the checkpoints are correlated in time, so ask that
        // at least 80 % of them fall inside.
        assert!(f3 >= 0.8, "{name}: attitude NEES inside on {f3}");
        assert!(f6 >= 0.8, "{name}: 6-state NEES inside on {f6}");
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn the_reported_attitude_covariance_is_consistent_on_the_quadrotor_and_hand_held() {
    // Issue 14: on the vibrating platforms the covariance the filter reports (its
    // accelerometer noise measured at the filter's own time scale, update.rs "The reported
    // covariance") must describe the error. Before this, the quadrotor's average attitude
    // NEES was 16 and the hand-held's 1.5 (docs/attitude/RESULTS.md). Checkpoints every
    // second from 60 s to 120 s: after one learning minute (about half the long window).
    // The vehicle is not asserted: its turns last longer than the scales see (RESULTS.md).
    const RUNS: usize = 24;
    for name in ["quadrotor", "handheld"] {
        let sc = Scenario::load(name).unwrap();
        let a3 = harness::attitude_anees(&sc, sc.attitude, RUNS, 120).unwrap();
        let (lo, hi) = harness::anees_bounds(RUNS, 3, 0.95);
        let (mean, inside) = harness::anees_window(&a3, 60, 120, lo, hi);
        println!("{name}: ANEES3 60-120 s mean {mean:.2}, inside [{lo:.2}, {hi:.2}] {inside:.2}");
        assert!(mean >= lo && mean <= hi, "{name}: mean ANEES {mean}");
        assert!(inside >= 0.6, "{name}: inside on {inside}");
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn a_considered_magnetometer_residual_keeps_the_attitude_covariance_honest() {
    // A calibration leaves a constant field error in the sensor axes (0.5 uT per axis
    // here, drawn per seed). Taken for white noise it averages out and the heading is
    // reported far surer than it is; considered (`mag_residual_std_ut`, update.rs "The
    // magnetometer's residual") the reported covariance covers it. The mean NEES over the
    // second minute: inside the 95 % bounds when told, above them when not.
    const RUNS: usize = 24;
    let (lo, hi) = harness::anees_bounds(RUNS, 3, 0.95);
    for name in ["vehicle", "handheld"] {
        let mut sc = Scenario::load(name).unwrap();
        sc.model.mag_residual_std_ut = 0.5;
        let mean = |st| {
            let a = harness::attitude_anees(&sc, st, RUNS, 120).unwrap();
            harness::anees_window(&a, 60, 120, lo, hi).0
        };
        let untold = mean(sc.attitude);
        let mut told = sc.attitude;
        told.mag_residual_std_ut = 0.5;
        let told = mean(told);
        println!("{name}: ANEES3 60-120 s, residual untold {untold:.2}, told {told:.2}");
        assert!(untold > hi, "{name}: untold {untold}");
        assert!(told >= lo && told <= hi, "{name}: told {told}");
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn the_residual_bias_converges_from_a_cold_start() {
    // TRIAD after 1 s at rest, initial bias std 720 deg/h; the true residual bias is the
    // array's common-mode turn-on bias (100 deg/h per gyro / sqrt(4) = 50 deg/h typical)
    // plus its flicker (bias instability 10 deg/h / sqrt(4)), whose sample-to-sample wander
    // no filter can follow: the reference is the true bias averaged over the last 30 s.
    // Converged: every axis within 10 deg/h of it (a fifth of the typical bias) for good,
    // within 60 s.
    let sc = Scenario::load("static").unwrap();
    for seed in [1, 2, 3] {
        let recs = record(&sc, seed, 300.0).unwrap();
        let t = harness::convergence_time(sc.attitude, &recs, 10.0 * DEG_PER_H).unwrap();
        println!("seed {seed}: converged at {t:.1} s");
        assert!(t < 60.0, "seed {seed}: {t} s");
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn the_quadrotor_scenario_shakes_like_the_shared_flights() {
    // Fitted in docs/attitude/PLATFORMS.md: on the ANSFL flights the accelerometer norm has
    // a std of 2.9-5.9 m/s^2 over the 28 unit recordings (mean 4.1) and the first level's
    // inputs carry vibration aliases of several deg/s. Through the whole front end (counts,
    // Processor, first level) the scenario must land in the same range on every seed.
    let sc = Scenario::load("quadrotor").unwrap();
    assert!(!sc.model.effects.magnetometer);
    for seed in [1, 2, 3] {
        let recs = record(&sc, seed, 60.0).unwrap();
        assert!(recs.iter().all(|r| r.mag.is_none()));
        let n = recs.len() as f64;
        let norms: Vec<f64> = recs
            .iter()
            .map(|r| (r.accel[0].powi(2) + r.accel[1].powi(2) + r.accel[2].powi(2)).sqrt())
            .collect();
        let mean = norms.iter().sum::<f64>() / n;
        let sd = (norms.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        let gyro_err = (recs
            .iter()
            .map(|r| {
                (0..3)
                    .map(|a| (r.fused[a] - r.omega_true[a]).powi(2))
                    .sum::<f64>()
            })
            .sum::<f64>()
            / (3.0 * n))
            .sqrt()
            / DEG;
        println!(
            "seed {seed}: |f| mean {mean:.2} std {sd:.2} m/s^2, fused error {gyro_err:.2} deg/s"
        );
        assert!((10.0..11.9).contains(&mean), "seed {seed}: |f| mean {mean}");
        assert!((3.5..5.0).contains(&sd), "seed {seed}: |f| std {sd}");
        assert!(
            gyro_err > 0.5 && gyro_err < 10.0,
            "seed {seed}: {gyro_err} deg/s"
        );
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn every_filter_stays_finite_on_the_platform_scenarios() {
    // Vibration, outliers, thrust coupling and the absent magnetometer reach every filter;
    // none of them may produce a non-finite or non-unit quaternion.
    for name in ["quadrotor", "vehicle", "handheld"] {
        let sc = Scenario::load(name).unwrap();
        let recs = record(&sc, 7, 30.0).unwrap();
        let gains = [
            Gains::Madgwick { beta: 0.01 },
            Gains::Mahony { kp: 0.1, ki: 0.0 },
            Gains::Fusion { gain: 0.5 },
        ];
        let mut mekf = Mekf::new(sc.attitude, Some(recs[0].q_true)).unwrap();
        let mut bl: Vec<Baseline> = gains
            .iter()
            .map(|g| Baseline::new(*g, recs[0].dt_s, &recs[0].q_true))
            .collect();
        for r in &recs {
            let mut qs = vec![mekf.step(r)];
            qs.extend(bl.iter_mut().map(|b| b.step(r)));
            for q in qs {
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!(
                    q.iter().all(|v| v.is_finite()) && (n - 1.0).abs() < 1e-6,
                    "{name}: {q:?}"
                );
            }
        }
    }
}

/// RMS roll and pitch, rad.
type Tilt = [f64; 2];

/// RMS roll and pitch (rad) over seeds 1..=3 (120 s, from `SETTLE_S`) of the MEKF with
/// `settings` and of Madgwick, Mahony and Fusion tuned on seed 101 for `metric`, as in the
/// evaluation (docs/attitude/RESULTS.md, "Platforms"): ours, then theirs with their gains.
fn tilt_against_tuned_baselines(
    sc: &Scenario,
    metric: baselines::Metric,
    settings: &[vgyro::estimation::attitude::AttitudeSettings],
) -> (Vec<Tilt>, Vec<(Gains, Tilt)>) {
    let tuning = record(sc, 101, 60.0).unwrap();
    let gains: Vec<Gains> = ["madgwick", "mahony", "fusion"]
        .iter()
        .map(|k| baselines::tune_by(&baselines::grid_wide(k), &tuning, SETTLE_S, metric).0)
        .collect();
    let mut ours = vec![ErrStats::default(); settings.len()];
    let mut theirs = vec![ErrStats::default(); gains.len()];
    for seed in [1, 2, 3] {
        let recs = record(sc, seed, 120.0).unwrap();
        let (_, sb, _) = run_all(sc, &recs, &gains);
        for (t, b) in theirs.iter_mut().zip(&sb) {
            t.merge(b);
        }
        for (o, st) in ours.iter_mut().zip(settings) {
            let mut v = sc.clone();
            v.attitude = *st;
            o.merge(&run_all(&v, &recs, &[]).0);
        }
    }
    let tilt = |e: &ErrStats| {
        let r = e.rms();
        [r[0], r[1]]
    };
    for (o, st) in ours.iter().zip(settings) {
        let r = tilt(o);
        println!(
            "MEKF (turn fit window {} s): roll / pitch {:.3} / {:.3} deg",
            st.accel_turn_time_constant_s,
            r[0] / DEG,
            r[1] / DEG
        );
    }
    let theirs: Vec<(Gains, Tilt)> = gains
        .iter()
        .zip(&theirs)
        .map(|(g, t)| (*g, tilt(t)))
        .collect();
    for (g, r) in &theirs {
        println!(
            "{} ({}): roll / pitch {:.3} / {:.3} deg",
            g.name(),
            g.describe(),
            r[0] / DEG,
            r[1] / DEG
        );
    }
    (ours.iter().map(tilt).collect(), theirs)
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn the_quadrotor_tilt_beats_the_tuned_baselines() {
    // Issue 14: on the simulated quadrotor (vibration, thrust coupling with rotor drag and
    // the absent magnetometer fitted to the ANSFL flights; docs/attitude/PLATFORMS.md) the
    // MEKF at its defaults must have a lower RMS roll and a lower RMS pitch than Madgwick,
    // Mahony and Fusion, each tuned on its own seed for the tilt error as in the evaluation
    // (docs/attitude/RESULTS.md, "Platforms": seeds 1..=3, 120 s, from 10 s).
    let sc = Scenario::load("quadrotor").unwrap();
    let (ours, theirs) = tilt_against_tuned_baselines(&sc, baselines::Metric::Tilt, &[sc.attitude]);
    let o = ours[0];
    for (g, b) in &theirs {
        for (a, axis) in ["roll", "pitch"].iter().enumerate() {
            assert!(
                o[a] < b[a],
                "{}: {axis} {} <= MEKF {}",
                g.name(),
                b[a] / DEG,
                o[a] / DEG
            );
        }
    }
    assert!(
        o[0] < 2.0 * DEG && o[1] < 2.0 * DEG,
        "MEKF roll / pitch {} / {} deg",
        o[0] / DEG,
        o[1] / DEG
    );
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn the_turn_fit_resolves_the_speed_the_platform_has() {
    // turns.rs on the three platforms (seeds 1..=3, 120 s, as the evaluation): the
    // vehicle's 12 m/s in most of its samples; the hand, which turns without moving on,
    // in next to none; the simulated rotor, whose thrust with rotor drag makes it fly at
    // about a metre a second, a velocity of that size, not more.
    for (name, lo, hi, speed_max) in [
        ("quadrotor", 0.0, 1.0, 2.0),
        ("handheld", 0.0, 0.01, 2.0),
        ("vehicle", 0.8, 1.0, 16.0),
    ] {
        let sc = Scenario::load(name).unwrap();
        let (mut some, mut all, mut speed_sum) = (0usize, 0usize, 0.0_f64);
        for seed in [1, 2, 3] {
            let recs = record(&sc, seed, 120.0).unwrap();
            let mut m = Mekf::new(sc.attitude, Some(recs[0].q_true)).unwrap();
            for r in &recs {
                m.step(r);
                if let Some(v) = m.f.turn_velocity() {
                    let speed = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                    assert!(speed < speed_max, "{name}: {v:?} m/s");
                    some += 1;
                    speed_sum += speed;
                }
                all += 1;
            }
        }
        let f = some as f64 / all as f64;
        let mean = speed_sum / some.max(1) as f64;
        println!("{name}: a velocity resolved in {f:.4} of the samples, mean speed {mean:.2} m/s");
        assert!(
            (lo..=hi).contains(&f),
            "{name}: resolved in {f} of the samples"
        );
        if name == "vehicle" {
            assert!((mean - 12.0).abs() < 1.5, "vehicle: mean speed {mean} m/s");
        }
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn the_turn_fit_halves_the_vehicle_roll_error() {
    // Issue 14: on the simulated ground vehicle every turn's centripetal acceleration
    // (omega x v, 2 m/s^2 at 10 deg/s and 12 m/s, with the speed changing by the
    // longitudinal acceleration) tilts an accelerometer-aided estimate sideways. With the
    // body velocity fitted from the turns (turns.rs; the default) the MEKF's RMS roll must
    // be under half of what it is without the fit, and below Fusion's (tuned on the total
    // error, as in the evaluation). It is level with Madgwick's and Mahony's, not below
    // (docs/attitude/RESULTS.md: the fit waits until its 99.9 % test holds, and on one seed
    // the first 18 s pass uncorrected). Pitch is not asserted: the longitudinal acceleration
    // is not a turn, and Madgwick and Mahony take pitch from the magnetometer's full
    // vector, which the default heading-only update does not.
    let sc = Scenario::load("vehicle").unwrap();
    let mut off = sc.attitude;
    off.accel_turn_time_constant_s = 0.0;
    let (ours, theirs) =
        tilt_against_tuned_baselines(&sc, baselines::Metric::Total, &[sc.attitude, off]);
    assert!(
        ours[0][0] < 0.5 * ours[1][0],
        "roll {} deg with the fit, {} deg without",
        ours[0][0] / DEG,
        ours[1][0] / DEG
    );
    let fusion = theirs
        .iter()
        .find(|(g, _)| matches!(g, Gains::Fusion { .. }))
        .map(|(_, r)| r[0])
        .unwrap();
    assert!(
        ours[0][0] < fusion,
        "roll {} deg against Fusion's {} deg",
        ours[0][0] / DEG,
        fusion / DEG
    );
}
