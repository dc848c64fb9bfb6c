//! Acceptance of the virtual gyro on the simulator (the "The accuracy benchmark"),
//! with model-matched scenarios from `config/eval/`. Heavy tests run in release only.
//!
//! Independent truths: the drift floor `1 / (1' Q_b^-1 1)` and the Riccati quantities come
//! from the noise model (closed forms, `vgyro::estimation::fusion::Analysis`), the theory's 5.5x for
//! rho_b = -0.45, N = 3 is `1 / sqrt((1 + 2 rho_b) / 3)`, the DC gain truth is the simulated
//! rate table (10 deg/s), the NEES bounds are chi-square quantiles, the angle error model's
//! terms are the scenario file's densities scaled by the weights by hand.

use std::path::PathBuf;

use vgyro::estimation::allan::chi2_quantile;
use vgyro::eval::angle::AngleModel;
use vgyro::eval::scenario::{consistency, static_runs, step_run};
use vgyro::eval::stats::fit_white_rrw;
use vgyro::eval::{Est, EvalOptions, Rig, Scenario};

fn scenario(name: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("config/eval")
        .join(format!("{name}.toml"));
    Scenario::load(&p).unwrap()
}

fn analysis(sc: &Scenario) -> vgyro::estimation::fusion::Analysis {
    Rig::new(&sc.name, &sc.model, &sc.board, &sc.settings, 1)
        .unwrap()
        .analysis()
        .clone()
}

fn opts(static_s: f64, runs: usize) -> EvalOptions {
    EvalOptions {
        static_s,
        static_runs: runs,
        mc_runs: 200,
        mc_s: 30.0,
        ..EvalOptions::full()
    }
}

/// Over 200 seeds the measured error variance follows the filter's own P_omega,omega(t) and
/// the closed-form Riccati prediction within 10 %, and the average NEES is inside its 95 %
/// chi-square bounds (true rate a random walk of the filter's q_omega: model-matched).
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn monte_carlo_error_variance_follows_p() {
    let sc = scenario("matched_rho05");
    let a = analysis(&sc);
    let c = consistency(&sc, &sc.settings, &a, &opts(0.0, 0), true).unwrap();
    for b in &c.bins {
        // The filter's P and the closed form are computed independently: they must agree.
        assert!((b.filter_p / b.riccati_p - 1.0).abs() < 0.01, "{b:?}");
    }
    assert!(c.worst_vs_filter < 0.10, "{c:?}");
    assert!(c.worst_vs_riccati < 0.10, "{c:?}");
    assert!(
        c.anees > c.anees_bounds.0 && c.anees < c.anees_bounds.1,
        "{c:?}"
    );
    // The unobservable common mode makes P grow while the gain has converged.
    assert!(c.p_growth_pct > 0.0, "{c:?}");
    assert!(a.p_omega_growth_rad2_per_s3 > 0.0);
}

/// Angle error growth, model-matched `matched_rho05` (N = 3, rho = 0.5, 100 deg/h turn-on,
/// 100 deg/h/sqrt(h) RRW, 0.3 deg/sqrt(h) ARW): the model's terms are the hand-scaled
/// densities (single: 1 x; average: sqrt((1 + 2 rho) / 3) for the drift and white noise,
/// 1/sqrt(3) for the turn-on), and over 24 seeds x 100 s the measured RMS of the integrated
/// error at t = 100 s lies in the two-sided chi-square band of the prediction: the 3 x 24
/// (axis, seed) angles are independent zero-mean Gaussians of the predicted variance, so
/// `sum theta^2 / sigma^2 ~ chi2(72)`; 99.9 % per estimator.
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn angle_error_growth_follows_the_model() {
    let sc = scenario("matched_rho05");
    let a = analysis(&sc);
    let runs = 24;
    let o = opts(100.0, runs);
    let (_, angle) = static_runs(&sc, &sc.settings, &o).unwrap();
    let t0 = angle.t0_s;
    assert!((t0 - o.warmup_s).abs() < 0.01, "t0 {t0}");
    let (dph, rrw, arw) = (
        vgyro::estimation::units::DEG_PER_H,
        vgyro::estimation::units::DEG_PER_H_PER_SQRT_H,
        vgyro::estimation::units::DEG_PER_SQRT_H,
    );
    let f = (2.0f64 / 3.0).sqrt();
    let close = |x: f64, y: f64, tol: f64| (x / y - 1.0).abs() < tol;
    for (e, k_scale, b_scale) in [
        (Est::Single, 1.0, 1.0),
        (Est::Average, f, 1.0 / 3.0f64.sqrt()),
        (Est::Kalman, f, 1.0 / 3.0f64.sqrt()),
    ] {
        let m = AngleModel::of(e, &a, &sc.settings, t0).unwrap();
        let k = 100.0 * k_scale * rrw;
        let b = ((100.0 * b_scale * dph).powi(2) + k * k * t0).sqrt();
        assert!(close(m.rrw_rad_per_s_per_sqrt_s, k, 0.01), "{e:?} {m:?}");
        assert!(
            close(m.arw_rad_per_sqrt_s, 0.3 * k_scale * arw, 0.01),
            "{e:?} {m:?}"
        );
        assert!(close(m.bias_rad_s, b, 0.01), "{e:?} {m:?}");
        let j = angle.checkpoints_s.len() - 1;
        let t = angle.checkpoints_s[j];
        assert_eq!(t, 100.0);
        let dof = (3 * runs) as f64;
        let ratio = (angle.rms_rad(e, j) / m.rms_rad(t)).powi(2);
        let (lo, hi) = (
            chi2_quantile(0.0005, dof) / dof,
            chi2_quantile(0.9995, dof) / dof,
        );
        assert!(
            ratio > lo && ratio < hi,
            "{e:?}: var ratio {ratio} not in {lo}..{hi}"
        );
    }
}

fn kalman_and_single_drift(name: &str) -> (f64, f64, f64) {
    let sc = scenario(name);
    let a = analysis(&sc);
    let (adev, _) = static_runs(&sc, &sc.settings, &opts(1200.0, 4)).unwrap();
    let fit = |e: Est| fit_white_rrw(&adev[e.index()], 1.0).unwrap().k;
    (
        fit(Est::Kalman) / a.dc_gain,
        fit(Est::Single),
        a.drift_floor_rad2_per_s3.sqrt(),
    )
}

/// The Kalman virtual gyro's measured drift (input-referred RRW of its error) is within
/// 10 % of the floor sqrt(1 / (1' Q_b^-1 1)).
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn measured_drift_is_the_floor() {
    let (k, _, floor) = kalman_and_single_drift("matched_rho05");
    assert!(
        (k / floor - 1.0).abs() < 0.10,
        "K = {k:e}, floor = {floor:e}"
    );
}

/// rho_b = -0.45, N = 3: drift improvement over a single gyro >= 4.5x (theory 5.5x), and
/// the drift is the floor within 10 %.
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn inverted_pairs_cut_the_drift_at_least_4_5_times() {
    let theory = 1.0 / ((1.0 + 2.0 * -0.45) / 3.0f64).sqrt();
    assert!((theory - 5.477).abs() < 1e-3);
    let (k, single, floor) = kalman_and_single_drift("matched_rhom045");
    assert!(
        (k / floor - 1.0).abs() < 0.10,
        "K = {k:e}, floor = {floor:e}"
    );
    let improvement = single / k;
    assert!(improvement >= 4.5, "improvement {improvement}");
}

/// At equal bandwidth: Kalman <= optimal fixed combination <= plain average, on the error
/// Allan deviation at every tau from 0.1 s (3 % statistical allowance; the same data).
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn equal_bandwidth_ordering() {
    let sc = scenario("n8_general");
    let (adev, _) = static_runs(&sc, &sc.settings, &opts(300.0, 1)).unwrap();
    let at = |e: Est| adev[e.index()].clone();
    let (k, o, avg) = (at(Est::Kalman), at(Est::OlcLp), at(Est::AverageLp));
    let mut strict = 0;
    for ((pk, po), pa) in k.iter().zip(&o).zip(&avg) {
        if pk.tau_s < 0.1 || pk.edf < 30.0 {
            continue;
        }
        assert!(
            pk.deviation <= 1.03 * po.deviation,
            "tau {}: {pk:?} vs {po:?}",
            pk.tau_s
        );
        assert!(
            po.deviation <= 1.03 * pa.deviation,
            "tau {}: {po:?} vs {pa:?}",
            po.tau_s
        );
        if po.deviation < 0.95 * pa.deviation {
            strict += 1;
        }
    }
    // Two grades of gyro: the OLC must actually beat the average somewhere.
    assert!(strict > 0);
}

/// Default configuration: a constant 10 deg/s reads 10 deg/s within 0.1 % (DC gain of the
/// filter, its step over the array's; against the truth within the sensors' own noise).
#[test]
fn default_dc_gain_on_a_10_deg_s_rate_table_step() {
    let sc = scenario("seed_rho05");
    let s = step_run(&sc, &sc.settings, 7).unwrap();
    let g = s.dc_gain_own[Est::Kalman.index()];
    assert!((g - 1.0).abs() < 1e-3, "DC gain {g}");
    // Against the truth: the 35 deg/h bias instability moves the bias by ~1e-4 rad/s
    // between the windows, ~0.1 % of 10 deg/s, so allow 0.3 %.
    let g_truth = s.dc_gain[Est::Kalman.index()];
    assert!((g_truth - 1.0).abs() < 3e-3, "DC gain vs truth {g_truth}");
    assert!((analysis(&sc).dc_gain - 1.0).abs() < 1e-3);
}

/// A tiny q_omega: `vgyro analyze` says the DC gain is off.
#[test]
fn analyze_warns_about_the_dc_gain_of_a_tiny_q_omega() {
    let base = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config/eval/seed_rho05.toml"),
    )
    .unwrap();
    let text = base.replace("bandwidth_hz = 10.0", "q_omega_rad2_per_s3 = 1e-16");
    assert_ne!(text, base);
    let dir = std::env::temp_dir().join(format!("vgyro-eval-accept-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("tiny_q.toml");
    std::fs::write(&cfg, &text).unwrap();
    let run = |extra: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_vgyro"))
            .arg("analyze")
            .arg("--config")
            .arg(&cfg)
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let txt = run(&[]);
    assert!(txt.contains("WARNING") && txt.contains("DC gain"), "{txt}");
    let json: serde_json::Value = serde_json::from_str(&run(&["--json"])).unwrap();
    let g = json["dc_gain"].as_f64().unwrap();
    assert!(g < 0.999, "{json}");
    assert!(json["dc_gain_warning"].is_string());
    // q_v / (q_v + q_omega) check: DC gain = q_omega / (q_omega + q_v) (filters.md).
    let q_v = json["drift_floor_rad2_per_s3"].as_f64().unwrap();
    assert!((g - 1e-16 / (1e-16 + q_v)).abs() < 0.02, "g {g}, q_v {q_v}");
    // The default configuration has no warning.
    let cfg2 = dir.join("default.toml");
    std::fs::write(&cfg2, &base).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_vgyro"))
        .args(["analyze", "--config"])
        .arg(&cfg2)
        .output()
        .unwrap();
    assert!(!String::from_utf8_lossy(&out.stdout).contains("WARNING"));
    let _ = std::fs::remove_dir_all(&dir);
}
