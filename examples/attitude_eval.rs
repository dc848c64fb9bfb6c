//! The attitude evaluation: `cargo run --release --example attitude_eval` writes
//! `docs/attitude/RESULTS.md` and its plots (`docs/attitude/*.png`).
//!
//! Scenarios (`config/attitude/`): the consumer-grade array (N = 4, ARW 0.3 deg/sqrt(h),
//! bias instability 10 deg/h) static, under a random manoeuvre, and with disturbances
//! (accelerometer bursts, a magnetic anomaly); the seed paper's array (N = 3, 35 deg/h)
//! static. Pipeline and error measures: `tests/integration/attitude_eval/harness.rs`; Madgwick,
//! Mahony (`ahrs` 0.7) and Fusion (`imu-fusion` 0.2.6), their frame conversion and gain
//! search: `tests/integration/attitude_eval/baselines.rs`. Baseline gains are tuned on seed 101 and
//! evaluated on seeds 1..=3. The corrected rate's drift: the overlapping Allan deviation of
//! `(u - omega_true)` with `u = omega_vg - b_hat` against `(omega_vg - omega_true)`, pooled
//! over the three axes (AVAR averaged), on a one-hour static run.
#![allow(clippy::needless_range_loop)]

#[path = "../tests/integration/attitude_eval/baselines.rs"]
mod baselines;
#[path = "../tests/integration/attitude_eval/harness.rs"]
mod harness;
#[path = "../tests/integration/attitude_eval/long_runs.rs"]
mod long_runs;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use baselines::{Baseline, Gains};
use harness::{angle_error, record, ErrStats, Mekf, Rec, Scenario};
use vgyro::estimation::units::{DEG, DEG_PER_H};
use vgyro::plot::{self, Chart, Series, Style};

pub(crate) type Res<T> = Result<T, String>;
/// Per-window statistics, the total error every 10th sample (s, deg), and our filter.
type RunOut = (Vec<ErrStats>, Vec<(f64, f64)>, Option<Mekf>);

const SETTLE_S: f64 = 10.0;
const EVAL_SEEDS: [u64; 3] = [1, 2, 3];
const TUNE_SEED: u64 = 101;

pub(crate) fn series(label: &str, x: Vec<f64>, y: Vec<f64>, style: Style) -> Series {
    Series {
        label: label.into(),
        x,
        y,
        y_low: None,
        y_high: None,
        style,
    }
}

fn write_chart(dir: &Path, name: &str, chart: &Chart) -> Res<()> {
    plot::write(chart, &dir.join(name)).map_err(|e| e.to_string())
}

/// A filter under test: ours or a baseline.
enum Any {
    Ours(Box<Mekf>),
    Base(Baseline),
}

impl Any {
    fn step(&mut self, r: &Rec) -> harness::Quat {
        match self {
            Any::Ours(m) => m.step(r),
            Any::Base(b) => b.step(r),
        }
    }
}

fn make(sc: &Scenario, g: Option<Gains>, r0: &Rec) -> Res<Any> {
    Ok(match g {
        None => Any::Ours(Box::new(Mekf::new(sc.attitude, Some(r0.q_true))?)),
        Some(g) => Any::Base(Baseline::new(g, r0.dt_s, &r0.q_true)),
    })
}

fn short_of(g: Option<Gains>) -> String {
    match g {
        None => "vgyro MEKF".into(),
        Some(g) => g.name().split(' ').next().unwrap_or("?").into(),
    }
}

fn name_of(g: Option<Gains>) -> String {
    match g {
        None => "vgyro MEKF (AttitudeSettings::DEFAULT)".into(),
        Some(g) => format!("{} ({})", g.name(), g.describe()),
    }
}

/// Statistics over `[from, to)` of one run; also the total error every 10th sample.
fn run(sc: &Scenario, g: Option<Gains>, recs: &[Rec], windows: &[(f64, f64)]) -> Res<RunOut> {
    let mut f = make(sc, g, &recs[0])?;
    let mut st = vec![ErrStats::default(); windows.len()];
    let mut trace = Vec::new();
    for (k, r) in recs.iter().enumerate() {
        let q = f.step(r);
        for (w, s) in windows.iter().zip(st.iter_mut()) {
            if r.t_s >= w.0 && r.t_s < w.1 {
                s.add(&r.q_true, &q);
            }
        }
        if k % 10 == 0 {
            trace.push((r.t_s, angle_error(&r.q_true, &q) / DEG));
        }
    }
    let m = match f {
        Any::Ours(m) => Some(*m),
        Any::Base(_) => None,
    };
    Ok((st, trace, m))
}

/// `| rms roll | pitch | yaw | total | max roll | pitch | yaw | total |` in deg, RMS averaged
/// over seeds (in quadrature), maxima over seeds.
fn row(name: &str, stats: &[ErrStats]) -> String {
    let n = stats.len() as f64;
    let mut rms = [0.0; 4];
    let mut max = [0.0f64; 4];
    for s in stats {
        let r = s.rms();
        for i in 0..4 {
            rms[i] += r[i] * r[i] / n;
            max[i] = max[i].max(s.max[i]);
        }
    }
    let f = |v: f64| format!("{:.3}", v / DEG);
    format!(
        "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
        f(rms[0].sqrt()),
        f(rms[1].sqrt()),
        f(rms[2].sqrt()),
        f(rms[3].sqrt()),
        f(max[0]),
        f(max[1]),
        f(max[2]),
        f(max[3])
    )
}

const TABLE_HEAD: &str = "| filter | RMS roll | RMS pitch | RMS yaw | RMS total | max roll | max pitch | max yaw | max total |\n|---|---|---|---|---|---|---|---|---|\n";

/// Tunes the three baselines on the tuning seed; returns the gains and a markdown note.
fn tune(sc: &Scenario, md: &mut String) -> Res<Vec<Gains>> {
    let recs = record(sc, TUNE_SEED, 60.0)?;
    let mut out = Vec::new();
    let _ = writeln!(
        md,
        "Gains tuned on seed {TUNE_SEED} (60 s of the manoeuvre, lowest RMS total error from \
         {SETTLE_S} s), log-spaced grids: Madgwick beta 1e-3..1 (11), Mahony kp 1e-2..10 (11) \
         x ki {{0, 1e-4, 1e-3, 1e-2, 0.1}}, Fusion gain 1e-3..1 (11).\n"
    );
    for kind in ["madgwick", "mahony", "fusion"] {
        let (g, e) = baselines::tune(kind, &recs, SETTLE_S);
        let _ = writeln!(
            md,
            "- {}: {} (tuning-seed RMS {:.3} deg)",
            g.name(),
            g.describe(),
            e / DEG
        );
        out.push(g);
    }
    md.push('\n');
    Ok(out)
}

fn manoeuvre(dir: &Path, gains: &[Gains], md: &mut String) -> Res<()> {
    let mut filters: Vec<Option<Gains>> = vec![None];
    filters.extend(gains.iter().map(|g| Some(*g)));
    for (title, name, len) in [
        ("Static (seeds 1..=3, 120 s, from 10 s)", "static", 120.0),
        (
            "Random manoeuvre, 30 deg/s rms per axis, 1 Hz (seeds 1..=3, 120 s, from 10 s)",
            "manoeuvre",
            120.0,
        ),
    ] {
        let sc = Scenario::load(name)?;
        let _ = write!(md, "### {title}\n\n{TABLE_HEAD}");
        let mut traces = Vec::new();
        let recs: Vec<Vec<Rec>> = EVAL_SEEDS
            .iter()
            .map(|s| record(&sc, *s, len))
            .collect::<Res<_>>()?;
        for g in &filters {
            let mut st = Vec::new();
            for (i, r) in recs.iter().enumerate() {
                let (s, tr, _) = run(&sc, *g, r, &[(SETTLE_S, f64::INFINITY)])?;
                st.push(s[0]);
                if i == 0 {
                    traces.push((short_of(*g), tr));
                }
            }
            md.push_str(&row(&name_of(*g), &st));
        }
        md.push('\n');
        let chart = Chart {
            title: format!("{name}: total attitude error, seed 1"),
            x_label: "time (s)".into(),
            y_label: "error (deg)".into(),
            log_x: false,
            log_y: true,
            series: traces
                .into_iter()
                .map(|(n, t)| {
                    series(
                        &n,
                        t.iter().map(|p| p.0).collect(),
                        t.iter().map(|p| p.1).collect(),
                        Style::Line,
                    )
                })
                .collect(),
        };
        write_chart(dir, &format!("{name}_error.png"), &chart)?;
    }
    Ok(())
}

fn disturbances(dir: &Path, gains: &[Gains], md: &mut String) -> Res<()> {
    let sc = Scenario::load("disturbances")?;
    let dist: Vec<(String, f64, f64)> = sc
        .model
        .accel_bursts
        .iter()
        .map(|d| {
            (
                format!("accel burst {:.1} m/s^2", harness_norm(&d.value)),
                d.start_s,
                d.end_s,
            )
        })
        .chain(sc.model.mag_anomalies.iter().map(|d| {
            (
                format!("mag anomaly {:.0} uT", harness_norm(&d.value)),
                d.start_s,
                d.end_s,
            )
        }))
        .collect();
    let mut windows = vec![(SETTLE_S, f64::INFINITY)];
    for d in &dist {
        windows.push((d.1, d.2 + 5.0));
        windows.push((d.2 + 5.0, d.2 + 15.0));
    }
    let mut filters: Vec<Option<Gains>> = vec![None];
    filters.extend(gains.iter().map(|g| Some(*g)));
    let _ = writeln!(
        md,
        "### Disturbances (seeds 1..=3, 120 s)\n\nMaximum total error (deg) during each \
         disturbance and the 5 s after it, then RMS total error (deg) over the next 10 s \
         (recovered?); `whole` is the RMS / max over the run from {SETTLE_S} s.\n"
    );
    let mut head = String::from("| filter | whole RMS | whole max |");
    let mut rule = String::from("|---|---|---|");
    for d in &dist {
        let _ = write!(head, " {} [{}, {}) s max | after RMS |", d.0, d.1, d.2);
        rule.push_str("---|---|");
    }
    let _ = write!(md, "{head}\n{rule}\n");
    let recs: Vec<Vec<Rec>> = EVAL_SEEDS
        .iter()
        .map(|s| record(&sc, *s, 120.0))
        .collect::<Res<_>>()?;
    let mut traces = Vec::new();
    let mut counters = Vec::new();
    for g in &filters {
        let mut acc = vec![Vec::new(); windows.len()];
        for (i, r) in recs.iter().enumerate() {
            let (st, tr, m) = run(&sc, *g, r, &windows)?;
            for (a, s) in acc.iter_mut().zip(st) {
                a.push(s);
            }
            if i == 0 {
                traces.push((short_of(*g), tr));
            }
            if let Some(m) = m {
                counters.push(m.f.counters());
            }
        }
        let rms = |v: &[ErrStats]| {
            (v.iter().map(|s| s.rms()[3].powi(2)).sum::<f64>() / v.len() as f64).sqrt() / DEG
        };
        let max = |v: &[ErrStats]| v.iter().map(|s| s.max[3]).fold(0.0, f64::max) / DEG;
        let _ = write!(
            md,
            "| {} | {:.3} | {:.3} |",
            name_of(*g),
            rms(&acc[0]),
            max(&acc[0])
        );
        for k in 0..dist.len() {
            let _ = write!(
                md,
                " {:.3} | {:.3} |",
                max(&acc[1 + 2 * k]),
                rms(&acc[2 + 2 * k])
            );
        }
        md.push('\n');
    }
    // The same MEKF with the earlier default, a recovery sooner than the anomaly is long.
    let mut sc15 = sc.clone();
    sc15.attitude.recovery_timeout_s = 5.0;
    let mut acc = vec![Vec::new(); windows.len()];
    for r in &recs {
        let (st, _, _) = run(&sc15, None, r, &windows)?;
        for (a, s) in acc.iter_mut().zip(st) {
            a.push(s);
        }
    }
    let max15 = acc
        .iter()
        .map(|v| v.iter().map(|s| s.max[3]).fold(0.0, f64::max) / DEG)
        .collect::<Vec<_>>();
    let _ = writeln!(
        md,
        "\nThe same MEKF with the earlier default `recovery_timeout_s = 5` (shorter than the \
         8 s anomaly): worst total error over the run {:.3} deg; during the disturbances \
         {:.3?} deg.",
        max15[0],
        (0..dist.len())
            .map(|k| max15[1 + 2 * k])
            .collect::<Vec<_>>()
    );
    let _ = writeln!(
        md,
        "\nThe MEKF's rejection counters (per seed, whole run):\n"
    );
    for (s, c) in EVAL_SEEDS.iter().zip(&counters) {
        let _ = writeln!(
            md,
            "- seed {s}: accel accepted {}, rejected norm {}, chi2 {}, recoveries {}; mag \
             accepted {}, rejected norm {}, dip {}, chi2 {}, recoveries {}",
            c.accel_accepted,
            c.accel_rejected_norm,
            c.accel_rejected_chi2,
            c.accel_recoveries,
            c.mag_accepted,
            c.mag_rejected_norm,
            c.mag_rejected_dip,
            c.mag_rejected_chi2,
            c.mag_recoveries
        );
    }
    md.push('\n');
    let chart = Chart {
        title: "disturbances: total attitude error, seed 1 (bursts 40 s, 60 s; anomaly 80-88 s)"
            .into(),
        x_label: "time (s)".into(),
        y_label: "error (deg)".into(),
        log_x: false,
        log_y: true,
        series: traces
            .into_iter()
            .map(|(n, t)| {
                series(
                    &n,
                    t.iter().map(|p| p.0).collect(),
                    t.iter().map(|p| p.1).collect(),
                    Style::Line,
                )
            })
            .collect(),
    };
    write_chart(dir, "disturbances_error.png", &chart)
}

fn harness_norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn cold_start(dir: &Path, md: &mut String) -> Res<()> {
    let sc = Scenario::load("static")?;
    let _ = writeln!(
        md,
        "### Bias convergence from a cold start (static, TRIAD after 1 s, initial bias std \
         720 deg/h)\n\nConverged: every axis of `b_hat` within 10 deg/h of the true residual \
         bias averaged over the last 30 s, from then on (the true residual bias: the array's \
         common-mode turn-on bias, 100 deg/h per gyro / sqrt(4), plus its flicker, which \
         wanders by several deg/h within seconds). Final error: against the instantaneous \
         true bias.\n\n\
         | seed | true residual bias (deg/h) | converged at (s) | final error (deg/h) |\n|---|---|---|---|"
    );
    let mut plot_series = Vec::new();
    for seed in EVAL_SEEDS {
        let recs = record(&sc, seed, 300.0)?;
        let t_conv = harness::convergence_time(sc.attitude, &recs, 10.0 * DEG_PER_H)?;
        let mut m = Mekf::new(sc.attitude, None)?;
        let (mut tx, mut ty) = (Vec::new(), Vec::new());
        let mut fin = [0.0; 3];
        for (k, r) in recs.iter().enumerate() {
            m.step(r);
            let b = m.f.bias();
            fin = std::array::from_fn(|a| (b[a] - r.bias_true[a]) / DEG_PER_H);
            if k % 20 == 0 && m.f.is_initialised() {
                tx.push(r.t_s);
                ty.push(fin.iter().map(|e| e * e).sum::<f64>().sqrt());
            }
        }
        let b0 = recs[0].bias_true.map(|v| v / DEG_PER_H);
        let _ = writeln!(
            md,
            "| {seed} | [{:.1}, {:.1}, {:.1}] | {t_conv:.1} | [{:.2}, {:.2}, {:.2}] |",
            b0[0], b0[1], b0[2], fin[0], fin[1], fin[2]
        );
        plot_series.push(series(&format!("seed {seed}"), tx, ty, Style::Line));
    }
    md.push('\n');
    let chart = Chart {
        title: "cold start: |b_hat - b_true| (static)".into(),
        x_label: "time (s)".into(),
        y_label: "bias error (deg/h)".into(),
        log_x: false,
        log_y: true,
        series: plot_series,
    };
    write_chart(dir, "bias_convergence.png", &chart)
}

/// The platform scenarios (issue 14): name, title, whether the board has a magnetometer.
const PLATFORMS: [(&str, &str); 3] = [
    (
        "quadrotor",
        "Quadrotor-like (N = 4, 120 Hz, no magnetometer; vibration fitted to the ANSFL flights)",
    ),
    (
        "vehicle",
        "Ground vehicle (12 m/s, turns, engine line, potholes; magnetometer)",
    ),
    (
        "handheld",
        "Hand-held, walking (gait and tremor lines, no anti-alias filter; magnetometer)",
    ),
];

/// Mean and std of the accelerometer norm, m/s^2, and the rms of the fused rate's error
/// (what vibration, g-sensitivity, timing and noise leave in the first level's output), deg/s.
fn platform_stats(recs: &[Rec]) -> (f64, f64, f64) {
    let n = recs.len().max(1) as f64;
    let norms: Vec<f64> = recs.iter().map(|r| harness_norm(&r.accel)).collect();
    let mean = norms.iter().sum::<f64>() / n;
    let sd = (norms.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let e2 = recs
        .iter()
        .map(|r| {
            (0..3)
                .map(|a| (r.fused[a] - r.omega_true[a]).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / (3.0 * n);
    (mean, sd, e2.sqrt() / DEG)
}

/// The platform scenarios: the MEKF with its defaults and the three baselines tuned on
/// each scenario's tuning seed; the attitude NEES of the MEKF over a Monte Carlo.
fn platforms(dir: &Path, md: &mut String) -> Res<()> {
    const NEES_RUNS: usize = 24;
    const MAG_RESIDUAL_UT: f64 = 0.5;
    const NEES_S: usize = 120;
    let _ = writeln!(
        md,
        "### Platforms (issue 14): quadrotor, ground vehicle, hand-held\n\n\
         Scenario files `config/attitude/{{quadrotor,vehicle,handheld}}.toml`, their \
         parameters and sources in [`PLATFORMS.md`](PLATFORMS.md). Per scenario the \
         baselines are tuned on seed {TUNE_SEED} (60 s, from {SETTLE_S} s, grids a decade \
         wider at the low end than above: Madgwick beta and Fusion gain 1e-4..1, Mahony kp \
         1e-3..10, 13 points each; on the tilt \
         error where the board has no magnetometer, whose yaw nobody observes, else on the \
         total error), then every filter runs seeds 1..=3 for 120 s, statistics from \
         {SETTLE_S} s. Every filter starts at the true attitude. `|f|`: the accelerometer \
         norm (what a norm gate sees); `fused error`: rms of the first level's rate error \
         per axis (vibration, its aliases, g-sensitivity, timing, noise).\n"
    );
    let mut charts = Vec::new();
    for (name, title) in PLATFORMS {
        let sc = Scenario::load(name)?;
        let tilt_only = !sc.model.effects.magnetometer;
        let metric = if tilt_only {
            baselines::Metric::Tilt
        } else {
            baselines::Metric::Total
        };
        let tuning = record(&sc, TUNE_SEED, 60.0)?;
        let mut gains = Vec::new();
        for kind in ["madgwick", "mahony", "fusion"] {
            let grid = baselines::grid_wide(kind);
            gains.push(baselines::tune_by(&grid, &tuning, SETTLE_S, metric).0);
        }
        let recs: Vec<Vec<Rec>> = EVAL_SEEDS
            .iter()
            .map(|s| record(&sc, *s, 120.0))
            .collect::<Res<_>>()?;
        let (fm, fs, fe) = platform_stats(&recs[0]);
        let _ = write!(
            md,
            "#### {title}\n\n\
             `|f|` mean {fm:.2} m/s^2, std {fs:.2} m/s^2; fused error {fe:.3} \
             deg/s (seed 1). Tuned: {}.\n\n{TABLE_HEAD}",
            gains
                .iter()
                .map(|g| format!("{} {}", short_of(Some(*g)), g.describe()))
                .collect::<Vec<_>>()
                .join("; ")
        );
        let mut filters: Vec<Option<Gains>> = vec![None];
        filters.extend(gains.iter().map(|g| Some(*g)));
        let mut traces = Vec::new();
        let mut counters = None;
        for g in &filters {
            let mut st = Vec::new();
            for (i, r) in recs.iter().enumerate() {
                let (s, tr, m) = run(&sc, *g, r, &[(SETTLE_S, f64::INFINITY)])?;
                st.push(s[0]);
                if i == 0 {
                    traces.push((short_of(*g), tr));
                    if let Some(m) = m {
                        counters = Some(m.f.counters());
                    }
                }
            }
            md.push_str(&row(&name_of(*g), &st));
        }
        // Diagnostics, not defaults: the same MEKF with the accelerometer ignored (fixed
        // noise 1e6 m/s^2, no norm gate: what the gyro and magnetometer alone give), and,
        // with a magnetometer, with its full 3D update (it then corrects tilt too, as
        // Madgwick's and Mahony's do).
        let mut variants = Vec::new();
        let mut no_acc = sc.clone();
        no_acc.attitude.accel_adaptive = false;
        no_acc.attitude.accel_noise_std_m_s2 = 1e6;
        no_acc.attitude.accel_norm_gate_m_s2 = 1e9;
        variants.push(("vgyro MEKF, accelerometer ignored (diagnostic)", no_acc));
        if !tilt_only {
            let mut mag3 = sc.clone();
            mag3.attitude.mag_heading_only = false;
            variants.push(("vgyro MEKF, `mag_heading_only = false` (diagnostic)", mag3));
        }
        for (label, v) in &variants {
            let mut st = Vec::new();
            for r in &recs {
                st.push(run(v, None, r, &[(SETTLE_S, f64::INFINITY)])?.0[0]);
            }
            md.push_str(&row(label, &st));
        }
        if let Some(c) = counters {
            let _ = writeln!(
                md,
                "\nMEKF counters, seed 1: accel accepted {}, rejected norm {}, chi2 {}, \
                 recoveries {}; mag accepted {}, rejected norm {}, dip {}, chi2 {}.",
                c.accel_accepted,
                c.accel_rejected_norm,
                c.accel_rejected_chi2,
                c.accel_recoveries,
                c.mag_accepted,
                c.mag_rejected_norm,
                c.mag_rejected_dip,
                c.mag_rejected_chi2
            );
        }
        // Attitude NEES of the MEKF with its defaults, started at the truth: the first
        // minute (the reported covariance learns the platform's accelerometer error over
        // its 128 s window) and the second.
        let s3 = harness::attitude_anees(&sc, sc.attitude, NEES_RUNS, NEES_S)?;
        let (lo3, hi3) = harness::anees_bounds(NEES_RUNS, 3, 0.95);
        let window = |a, b| {
            let (m, inside) = harness::anees_window(&s3, a, b, lo3, hi3);
            (m, 100.0 * inside)
        };
        let ((m1, i1), (m2, i2)) = (window(5, 60), window(60, NEES_S));
        let _ = writeln!(
            md,
            "\nAttitude NEES of the MEKF (defaults, reported covariance; {NEES_RUNS} seeds x \
             {NEES_S} s, checkpoints every 1 s), against [{lo3:.2}, {hi3:.2}]: 5-60 s mean \
             {m1:.2}, inside at {i1:.0} % of the checkpoints; 60-{NEES_S} s mean {m2:.2}, \
             inside at {i2:.0} %.\n"
        );
        if sc.model.effects.magnetometer {
            // The same platform with a calibration residual in its magnetometer (0.5 uT
            // per sensor axis, drawn per seed): the MEKF told nothing of it, told it
            // (`mag_residual_std_ut`, update.rs "The magnetometer's residual"), and told
            // it with the full-vector update; the baselines with the gains tuned above.
            let mut untold = sc.clone();
            untold.model.mag_residual_std_ut = MAG_RESIDUAL_UT;
            let mut told = untold.clone();
            told.attitude.mag_residual_std_ut = MAG_RESIDUAL_UT;
            let mut told_vector = told.clone();
            told_vector.attitude.mag_heading_only = false;
            let recs: Vec<Vec<Rec>> = EVAL_SEEDS
                .iter()
                .map(|s| record(&untold, *s, 120.0))
                .collect::<Res<_>>()?;
            let _ = write!(
                md,
                "\nThe same platform with a calibration residual of {MAG_RESIDUAL_UT} uT per \
                 sensor axis in the magnetometer (drawn per seed; same seeds; the baselines \
                 with the gains above):\n\n{TABLE_HEAD}"
            );
            let mekfs = [
                ("vgyro MEKF, `mag_residual_std_ut = 0` (default)", &untold),
                ("vgyro MEKF, `mag_residual_std_ut = 0.5`", &told),
                (
                    "vgyro MEKF, `mag_residual_std_ut = 0.5`, `mag_heading_only = false`",
                    &told_vector,
                ),
            ];
            for (label, v) in &mekfs {
                let mut st = Vec::new();
                for r in &recs {
                    st.push(run(v, None, r, &[(SETTLE_S, f64::INFINITY)])?.0[0]);
                }
                md.push_str(&row(label, &st));
            }
            for g in &gains {
                let mut st = Vec::new();
                for r in &recs {
                    st.push(run(&untold, Some(*g), r, &[(SETTLE_S, f64::INFINITY)])?.0[0]);
                }
                md.push_str(&row(&name_of(Some(*g)), &st));
            }
            let mut parts = Vec::new();
            for (label, v) in &mekfs {
                let a = harness::attitude_anees(v, v.attitude, NEES_RUNS, NEES_S)?;
                let (m, inside) = harness::anees_window(&a, 60, NEES_S, lo3, hi3);
                parts.push(format!(
                    "{label}: mean {m:.2}, inside at {:.0} %",
                    100.0 * inside
                ));
            }
            let _ = writeln!(
                md,
                "\nAttitude NEES 60-{NEES_S} s ({NEES_RUNS} seeds), against [{lo3:.2}, \
                 {hi3:.2}]: {}.\n",
                parts.join("; ")
            );
        }
        charts.push(Chart {
            title: format!("{name}: total attitude error, seed 1"),
            x_label: "time (s)".into(),
            y_label: "error (deg)".into(),
            log_x: false,
            log_y: true,
            series: traces
                .into_iter()
                .map(|(n, t)| {
                    series(
                        &n,
                        t.iter().map(|p| p.0).collect(),
                        t.iter().map(|p| p.1.max(1e-4)).collect(),
                        Style::Line,
                    )
                })
                .collect(),
        });
        eprintln!("platform {name} done");
    }
    plot::write_grid(&charts, 3, &dir.join("platforms_error.png")).map_err(|e| e.to_string())
}

fn main() -> Res<()> {
    let t0 = std::time::Instant::now();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/attitude");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let long_s: f64 = std::env::var("ATT_EVAL_STATIC_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3600.0);
    if std::env::var("ATT_EVAL_ONLY").is_ok_and(|v| v == "platforms") {
        // Quick look while tuning: the platform section on stdout, RESULTS.md untouched.
        let mut body = String::new();
        platforms(&std::env::temp_dir(), &mut body)?;
        print!("{body}");
        return Ok(());
    }
    let mut md = String::new();
    let sc = Scenario::load("manoeuvre")?;
    let gains = tune(&sc, &mut md)?;
    eprintln!("tuned {:?} ({:.0?})", gains, t0.elapsed());
    let mut body = String::new();
    manoeuvre(&dir, &gains, &mut body)?;
    eprintln!("manoeuvre done ({:.0?})", t0.elapsed());
    disturbances(&dir, &gains, &mut body)?;
    eprintln!("disturbances done ({:.0?})", t0.elapsed());
    platforms(&dir, &mut body)?;
    eprintln!("platforms done ({:.0?})", t0.elapsed());
    cold_start(&dir, &mut body)?;
    long_runs::nees(&dir, &mut body)?;
    eprintln!("nees done ({:.0?})", t0.elapsed());
    long_runs::drift(&dir, &mut body, long_s)?;
    eprintln!("drift done ({:.0?})", t0.elapsed());
    let text = format!(
        "{}\n## Tuning of the baselines\n\n{md}## Results\n\n{body}{}",
        include_str!("../docs/attitude/HEADER.md"),
        include_str!("../docs/attitude/DISCUSSION.md")
    );
    let path = dir.join("RESULTS.md");
    std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    eprintln!("wrote {} ({:.0?})", path.display(), t0.elapsed());
    Ok(())
}
