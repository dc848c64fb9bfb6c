//! One benchmark scenario (a full vgyro config with `[board]`, `[simulator]`, `[fusion]`)
//! and its experiments: static runs (Allan deviation of the error, read-offs, drift fit,
//! angle error), rate-table steps, a sine sweep, and the Monte Carlo consistency check.
//! Equations and conventions: the module doc of [`crate::eval`].

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::angle::{AngleGrowth, AngleModel, AngleStats};
use super::rig::{Rig, Row};
use super::stats::{self, DriftFit};
use super::{Est, EvalError, N_EST};
use crate::config::Config;
use crate::daemon::board::BoardConfig;
use crate::daemon::estimators::FusionSettings;
use crate::estimation::allan::{self, chi2_quantile, DevPoint, Estimate};
use crate::estimation::fusion::Analysis;
use crate::estimation::units::{DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
use crate::sim::{Motion, SimModel, Step};

/// A loaded scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// File stem, e.g. `seed_rho05`.
    pub name: String,
    pub file: PathBuf,
    pub model: SimModel,
    pub board: BoardConfig,
    pub settings: FusionSettings,
}

impl Scenario {
    /// Loads a scenario file (it must have `[simulator]` and `[fusion]`).
    pub fn load(path: &Path) -> Result<Scenario, EvalError> {
        let cfg = Config::load(path)?;
        let missing = |section| EvalError::MissingSection {
            file: path.to_path_buf(),
            section,
        };
        Ok(Scenario {
            name: path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("scenario")
                .to_string(),
            file: path.to_path_buf(),
            model: cfg.simulator.ok_or_else(|| missing("simulator"))?,
            board: cfg.board,
            settings: cfg.fusion.ok_or_else(|| missing("fusion"))?,
        })
    }

    /// The same scenario with another motion profile.
    pub fn with_motion(&self, motion: Motion) -> SimModel {
        SimModel {
            motion,
            ..self.model.clone()
        }
    }
}

/// Lengths and counts of the experiments.
#[derive(Clone, Debug, Serialize)]
pub struct EvalOptions {
    /// Length of each static run, s (after `warmup_s`).
    pub static_s: f64,
    /// Static runs (seeds) pooled into the Allan curves.
    pub static_runs: usize,
    /// Samples before this time are not analysed, s.
    pub warmup_s: f64,
    /// Monte Carlo runs of the consistency check (0: skip) and their length, s.
    pub mc_runs: usize,
    pub mc_s: f64,
    /// Sine sweep frequencies, Hz (sorted), amplitude 10 deg/s about body z.
    pub sine_freqs_hz: Vec<f64>,
    /// Base seed; run r of an experiment uses `seed + offset + r`.
    pub seed: u64,
}

impl EvalOptions {
    /// The default set (a few minutes in release).
    pub fn full() -> EvalOptions {
        EvalOptions {
            static_s: 1200.0,
            static_runs: 4,
            warmup_s: 10.0,
            mc_runs: 100,
            mc_s: 30.0,
            sine_freqs_hz: vec![0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 50.0],
            seed: 1,
        }
    }

    /// A short set for smoke tests.
    pub fn quick() -> EvalOptions {
        EvalOptions {
            static_s: 200.0,
            static_runs: 1,
            warmup_s: 5.0,
            mc_runs: 10,
            mc_s: 10.0,
            sine_freqs_hz: vec![0.1, 1.0, 10.0, 30.0],
            seed: 1,
        }
    }
}

/// Amplitude of the sines and size of the first rate-table step, deg/s.
pub const TRACK_RATE_DEG_S: f64 = 10.0;

/// Everything measured for one estimator (datasheet units; `None`: not measured).
#[derive(Clone, Debug, Serialize)]
pub struct EstimatorResult {
    pub estimator: Est,
    pub name: &'static str,
    /// Nominal -3 dB bandwidth, Hz (`None`: the sensors' own, Nyquist).
    pub bandwidth_hz: Option<f64>,
    /// Measured on the sine sweep (`None`: above the sweep).
    pub bandwidth_measured_hz: Option<f64>,
    /// Measured on the 10 deg/s step.
    pub dc_gain: f64,
    /// The estimator's own DC gain: its step relative to the step of its input (the single
    /// gyro, average or OLC, whose gain is 1 with scale errors off), which cancels the
    /// sensors' noise and bias instability common to both.
    pub dc_gain_own: f64,
    /// IEEE 952 read-offs of the pooled error ADEV (deg/sqrt(h), deg/h, deg/h/sqrt(h)).
    pub arw: Estimate,
    pub bias_instability: Estimate,
    pub rrw: Estimate,
    /// White + random-walk fit over tau >= `fit_tau_min_s` (SI, rad/sqrt(s), rad/s/sqrt(s));
    /// `None` when the simulator has a bias-instability (flicker) floor.
    pub fit: Option<DriftFit>,
    /// The fitted drift divided by the DC gain, deg/h/sqrt(h).
    pub rrw_input_referred: Option<f64>,
    /// RMS over runs and axes of the integrated angle error at the end of the static runs, deg.
    pub angle_error_end_deg: f64,
    /// The same at the checkpoints, beside the noise model's prediction ([`super::angle`]).
    pub angle_growth: AngleGrowth,
    /// Bias-removed RMS error during the rate-table steps (body z), deg/s.
    pub step_rms_deg_s: f64,
    /// Per sweep frequency: (Hz, gain, bias-removed RMS error deg/s).
    pub sine: Vec<(f64, f64, f64)>,
    /// The pooled error ADEV (SI), for plots.
    pub adev: Vec<DevPoint>,
}

/// One time bin of the consistency check.
#[derive(Clone, Debug, Serialize)]
pub struct ConsistencyBin {
    pub t_from_s: f64,
    pub t_to_s: f64,
    /// Mean squared error over runs, axes and checkpoints, (rad/s)^2.
    pub measured_var: f64,
    /// Mean of the filter's P_omega,omega over the same, (rad/s)^2.
    pub filter_p: f64,
    /// Riccati prediction at the bin centre, (rad/s)^2.
    pub riccati_p: f64,
    /// Average NEES e^2 / P.
    pub anees: f64,
}

/// Monte Carlo consistency of the Kalman virtual gyro.
#[derive(Clone, Debug, Serialize)]
pub struct Consistency {
    /// The true rate follows the filter's random-walk model (else it is static).
    pub rate_walk: bool,
    pub runs: usize,
    pub duration_s: f64,
    pub bins: Vec<ConsistencyBin>,
    /// Average NEES over everything, and its two-sided 95 % bounds for 3 x runs dof.
    pub anees: f64,
    pub anees_bounds: (f64, f64),
    /// Worst |measured / filter - 1| and |measured / Riccati - 1| over the bins.
    pub worst_vs_filter: f64,
    pub worst_vs_riccati: f64,
    /// Growth of the filter's P over the run relative to its start, %.
    pub p_growth_pct: f64,
}

/// The result of one scenario.
#[derive(Clone, Debug, Serialize)]
pub struct ScenarioResult {
    pub name: String,
    pub file: PathBuf,
    pub n_gyros: usize,
    pub filter: &'static str,
    pub sample_rate_hz: f64,
    pub bias_instability_sim_deg_h: f64,
    pub analysis: Analysis,
    /// `sqrt(1 / (1' Q_b^-1 1))`, deg/h/sqrt(h).
    pub drift_floor_deg_h_sqrt_h: f64,
    pub fit_tau_min_s: f64,
    pub estimators: Vec<EstimatorResult>,
    /// With the true rate a random walk of the filter's q_omega (model-matched truth).
    pub consistency: Option<Consistency>,
    /// With a static true rate (the filter's P expects motion that is not there).
    pub consistency_static: Option<Consistency>,
    /// Bias-removed z error of the step run, every 10th sample: (t, truth, kalman, average) deg/s.
    pub step_trace: Vec<(f64, f64, f64, f64)>,
}

impl ScenarioResult {
    pub fn est(&self, e: Est) -> &EstimatorResult {
        &self.estimators[e.index()]
    }
}

fn allan_err(sc: &Scenario, what: Est, source: allan::AllanError) -> EvalError {
    EvalError::Allan {
        scenario: sc.name.clone(),
        what: what.name().to_string(),
        source,
    }
}

/// Pooled error ADEV of every estimator over the static runs, and the integrated angle
/// error at the checkpoints and at the end ([`AngleStats`]).
pub fn static_runs(
    sc: &Scenario,
    settings: &FusionSettings,
    opts: &EvalOptions,
) -> Result<(Vec<Vec<DevPoint>>, AngleStats), EvalError> {
    let model = sc.with_motion(Motion::Static);
    let dt = model.dt_s;
    let mut curves: Vec<Vec<Vec<DevPoint>>> = vec![Vec::new(); N_EST];
    let n = (opts.static_s / dt).round() as usize;
    let mut stats_out: Option<AngleStats> = None;
    for r in 0..opts.static_runs {
        let mut rig = Rig::new(&sc.name, &model, &sc.board, settings, opts.seed + r as u64)?;
        let mut rec: Vec<[Vec<f64>; 3]> = (0..N_EST)
            .map(|_| std::array::from_fn(|_| Vec::with_capacity(n)))
            .collect();
        let mut angle = [[0.0; 3]; N_EST];
        let mut traj: Vec<Vec<[f64; 3]>> = vec![Vec::new(); N_EST];
        let mut elapsed = 0.0;
        while rec[0][0].len() < n {
            let Some(row) = rig.step() else { continue };
            if row.t_s < opts.warmup_s {
                continue;
            }
            let acc = stats_out.get_or_insert_with(|| AngleStats::new(row.t_s, opts.static_s));
            elapsed += row.dt_s;
            for e in Est::ALL {
                for a in 0..3 {
                    let err = row.err(e, a);
                    rec[e.index()][a].push(err);
                    angle[e.index()][a] += err * row.dt_s;
                }
            }
            let j = traj[0].len();
            if acc
                .checkpoints_s
                .get(j)
                .is_some_and(|&t| elapsed >= t - 0.5 * dt)
            {
                for e in Est::ALL {
                    traj[e.index()].push(angle[e.index()]);
                }
            }
        }
        for e in Est::ALL {
            for axis in &rec[e.index()] {
                let c = stats::oadev(axis, dt).map_err(|s| allan_err(sc, e, s))?;
                curves[e.index()].push(c);
            }
        }
        if let Some(acc) = stats_out.as_mut() {
            acc.add_run(&traj, &angle);
        }
    }
    let pooled = Est::ALL
        .iter()
        .map(|&e| stats::pool(&curves[e.index()]).map_err(|s| allan_err(sc, e, s)))
        .collect::<Result<Vec<_>, _>>()?;
    let angle = stats_out.unwrap_or_else(|| AngleStats::new(opts.warmup_s, opts.static_s));
    Ok((pooled, angle))
}

/// The rate-table profile on body z: (start, end, rate deg/s).
pub const STEPS: [(f64, f64, f64); 3] = [
    (5.0, 15.0, TRACK_RATE_DEG_S),
    (20.0, 30.0, -30.0),
    (35.0, 45.0, 100.0),
];

/// Result of the step run: DC gain per estimator (from the 10 deg/s step), bias-removed
/// RMS error per estimator, and a decimated trace.
pub struct StepOut {
    pub dc_gain: [f64; N_EST],
    /// Relative to the estimator's input (see `EstimatorResult::dc_gain_own`).
    pub dc_gain_own: [f64; N_EST],
    pub rms_deg_s: [f64; N_EST],
    pub trace: Vec<(f64, f64, f64, f64)>,
}

/// Runs the rate-table steps (50 s).
pub fn step_run(sc: &Scenario, settings: &FusionSettings, seed: u64) -> Result<StepOut, EvalError> {
    let steps = STEPS
        .iter()
        .map(|&(s, e, r)| Step {
            start_s: s,
            end_s: e,
            rate_rad_s: [0.0, 0.0, r * DEG],
        })
        .collect();
    let model = sc.with_motion(Motion::Steps(steps));
    let mut rig = Rig::new(&sc.name, &model, &sc.board, settings, seed)?;
    let mut rows: Vec<Row> = Vec::with_capacity((50.0 / model.dt_s) as usize);
    while rows.last().is_none_or(|r| r.t_s < 50.0) {
        if let Some(r) = rig.step() {
            rows.push(r);
        }
    }
    let window = |e: Est, t0: f64, t1: f64| -> f64 {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r.t_s >= t0 && r.t_s < t1)
            .map(|r| r.est[e.index()][2])
            .collect();
        stats::mean(&v)
    };
    let mut dc_gain = [f64::NAN; N_EST];
    let mut dc_gain_own = [f64::NAN; N_EST];
    let delta = |e: Est| window(e, 8.0, 15.0) - window(e, 1.0, 5.0);
    let mut rms = [f64::NAN; N_EST];
    for e in Est::ALL {
        let before = window(e, 1.0, 5.0);
        dc_gain[e.index()] = (window(e, 8.0, 15.0) - before) / (TRACK_RATE_DEG_S * DEG);
        let input = match e {
            Est::Single | Est::SingleLp => Est::Single,
            Est::Olc | Est::OlcLp => Est::Olc,
            _ => Est::Average,
        };
        dc_gain_own[e.index()] = delta(e) / delta(input);
        let err: Vec<f64> = rows
            .iter()
            .filter(|r| r.t_s >= 1.0)
            .map(|r| r.err(e, 2) - before)
            .collect();
        rms[e.index()] = stats::rms(&err) / DEG;
    }
    let b_k = window(Est::Kalman, 1.0, 5.0);
    let b_a = window(Est::Average, 1.0, 5.0);
    let trace = rows
        .iter()
        .step_by(10)
        .map(|r| {
            (
                r.t_s,
                r.truth[2] / DEG,
                (r.est[Est::Kalman.index()][2] - b_k) / DEG,
                (r.est[Est::Average.index()][2] - b_a) / DEG,
            )
        })
        .collect();
    Ok(StepOut {
        dc_gain,
        dc_gain_own,
        rms_deg_s: rms,
        trace,
    })
}

/// One sine about body z at `f` Hz: per estimator (gain, bias-removed RMS error deg/s).
pub fn sine_run(
    sc: &Scenario,
    settings: &FusionSettings,
    f: f64,
    seed: u64,
) -> Result<[(f64, f64); N_EST], EvalError> {
    let amp = TRACK_RATE_DEG_S * DEG;
    let model = sc.with_motion(Motion::Sine {
        axis: [0.0, 0.0, 1.0],
        amplitude_rad_s: amp,
        frequency_hz: f,
        phase_rad: 0.0,
    });
    let t_end = 2.0 + (5.0 / f).max(10.0);
    let mut rig = Rig::new(&sc.name, &model, &sc.board, settings, seed)?;
    let mut t = Vec::new();
    let mut y: Vec<Vec<f64>> = vec![Vec::new(); N_EST];
    let mut e: Vec<Vec<f64>> = vec![Vec::new(); N_EST];
    loop {
        let Some(r) = rig.step() else { continue };
        if r.t_s >= t_end {
            break;
        }
        if r.t_s < 2.0 {
            continue;
        }
        t.push(r.t_s);
        for k in Est::ALL {
            y[k.index()].push(r.est[k.index()][2]);
            e[k.index()].push(r.err(k, 2));
        }
    }
    let mut out = [(f64::NAN, f64::NAN); N_EST];
    for k in Est::ALL {
        let i = k.index();
        let gain = stats::sine_fit(&t, &y[i], f)
            .map(|(a, b, _)| a.hypot(b) / amp)
            .unwrap_or(f64::NAN);
        let m = stats::mean(&e[i]);
        let centred: Vec<f64> = e[i].iter().map(|v| v - m).collect();
        out[i] = (gain, stats::rms(&centred) / DEG);
    }
    Ok(out)
}

/// The Riccati prediction of the error variance at time `t` (the filter started at 0):
/// the unobservable turn-on common mode `1 / (1' P_b0^-1 1) = bias_std^2 / N`, the drift
/// growth, and the steady error of the common-mode channel:
/// - `walk` (true rate a random walk of intensity q_omega, the filter's model): the
///   closed-form posterior of the scalar filter (Bayard and Ploen; `docs/MODELS.md`), `q = (q_omega + q_v) dt`,
///   `r = N_eff^2 / dt`, `N_eff^2 = 1 / (1' R^-1 1)`, `P- = (q + sqrt(q^2 + 4 q r)) / 2`,
///   `P+ = P- r / (P- + r)` (exact for identical equicorrelated gyros);
/// - static truth: the response to the white noise alone, `Analysis` `rate_error_std_white^2`
///   (the filter's own P then over-reads: it expects the rate to move).
pub fn riccati_p(a: &Analysis, settings: &FusionSettings, t: f64, walk: bool) -> f64 {
    let common =
        settings.init.bias_std.powi(2) / a.n_gyros as f64 + a.p_omega_growth_rad2_per_s3 * t;
    if !walk {
        return a.rate_error_std_white_rad_per_s.powi(2) + common;
    }
    let n_eff2 = settings
        .noise
        .r()
        .inverse()
        .map_or(f64::NAN, |ri| 1.0 / ri.as_slice().iter().sum::<f64>());
    let q = (a.q_omega_rad2_per_s3 + a.drift_floor_rad2_per_s3) * a.dt_s;
    let r = n_eff2 / a.dt_s;
    let p_minus = 0.5 * (q + (q * q + 4.0 * q * r).sqrt());
    p_minus * r / (p_minus + r) + common
}

/// Monte Carlo consistency of the Kalman filter on static data (checkpoints every 0.25 s
/// from 1 s, four time bins).
pub fn consistency(
    sc: &Scenario,
    settings: &FusionSettings,
    analysis: &Analysis,
    opts: &EvalOptions,
    walk: bool,
) -> Result<Consistency, EvalError> {
    let model = sc.with_motion(Motion::Static);
    let nbins = 4;
    let t0 = 1.0;
    let width = (opts.mc_s - t0) / nbins as f64;
    let mut acc = vec![(0.0, 0.0, 0.0, 0usize); nbins];
    let every = (0.25 / model.dt_s).round().max(1.0) as u64;
    let (mut p_first, mut p_last) = (f64::NAN, f64::NAN);
    for r in 0..opts.mc_runs {
        let seed = opts.seed + 10_000 + r as u64;
        let mut rig = Rig::new(&sc.name, &model, &sc.board, settings, seed)?;
        if walk {
            rig = rig.with_rate_walk(analysis.q_omega_rad2_per_s3, seed);
        }
        let mut k = 0u64;
        loop {
            let Some(row) = rig.step() else { continue };
            k += 1;
            if row.t_s >= opts.mc_s {
                break;
            }
            if row.t_s < t0 || !k.is_multiple_of(every) {
                continue;
            }
            let b = (((row.t_s - t0) / width) as usize).min(nbins - 1);
            for a in 0..3 {
                let e = row.err(Est::Kalman, a);
                let p = row.kalman_std[a].powi(2);
                acc[b].0 += e * e;
                acc[b].1 += p;
                acc[b].2 += e * e / p;
                acc[b].3 += 1;
                if p_first.is_nan() {
                    p_first = p;
                }
                p_last = p;
            }
        }
    }
    let mut bins = Vec::with_capacity(nbins);
    let (mut sum_nees, mut count) = (0.0, 0usize);
    let (mut worst_f, mut worst_r) = (0.0f64, 0.0f64);
    for (b, &(se, sp, sn, c)) in acc.iter().enumerate() {
        let cf = c.max(1) as f64;
        let (from, to) = (t0 + b as f64 * width, t0 + (b + 1) as f64 * width);
        let bin = ConsistencyBin {
            t_from_s: from,
            t_to_s: to,
            measured_var: se / cf,
            filter_p: sp / cf,
            riccati_p: riccati_p(analysis, settings, 0.5 * (from + to), walk),
            anees: sn / cf,
        };
        worst_f = worst_f.max((bin.measured_var / bin.filter_p - 1.0).abs());
        worst_r = worst_r.max((bin.measured_var / bin.riccati_p - 1.0).abs());
        sum_nees += sn;
        count += c;
        bins.push(bin);
    }
    let dof = 3.0 * opts.mc_runs as f64;
    Ok(Consistency {
        rate_walk: walk,
        runs: opts.mc_runs,
        duration_s: opts.mc_s,
        bins,
        anees: sum_nees / count.max(1) as f64,
        anees_bounds: (
            chi2_quantile(0.025, dof) / dof,
            chi2_quantile(0.975, dof) / dof,
        ),
        worst_vs_filter: worst_f,
        worst_vs_riccati: worst_r,
        p_growth_pct: 100.0 * (p_last / p_first - 1.0),
    })
}

/// Runs every experiment of one scenario.
pub fn run_scenario(sc: &Scenario, opts: &EvalOptions) -> Result<ScenarioResult, EvalError> {
    let settings = &sc.settings;
    let probe = Rig::new(&sc.name, &sc.model, &sc.board, settings, opts.seed)?;
    let analysis = probe.analysis().clone();
    let stacked = probe.stacked();
    drop(probe);
    let (adev, angle) = static_runs(sc, settings, opts)?;
    let angle_end = angle.end_rms_deg();
    let steps = step_run(sc, settings, opts.seed + 500)?;
    let mut sweep: Vec<[(f64, f64); N_EST]> = Vec::new();
    for (i, &f) in opts.sine_freqs_hz.iter().enumerate() {
        sweep.push(sine_run(sc, settings, f, opts.seed + 600 + i as u64)?);
    }
    let (consistency_walk, consistency_static) = if opts.mc_runs > 0 {
        (
            Some(consistency(sc, settings, &analysis, opts, true)?),
            Some(consistency(sc, settings, &analysis, opts, false)?),
        )
    } else {
        (None, None)
    };
    let f_c = analysis.bandwidth_hz;
    let fit_tau_min_s = f_c.map_or(1.0, |f| (10.0 / (2.0 * std::f64::consts::PI * f)).max(1.0));
    let flicker = sc
        .model
        .gyros
        .iter()
        .any(|g| g.bias_instability_rad_s > 0.0);
    let mut estimators = Vec::with_capacity(N_EST);
    for e in Est::ALL {
        let i = e.index();
        let curve = &adev[i];
        let ro = allan::ieee952_readoff(curve).map_err(|s| allan_err(sc, e, s))?;
        // The white + RRW fit is only meaningful without a flicker floor in the simulator.
        let fit = if flicker {
            None
        } else {
            stats::fit_white_rrw(curve, fit_tau_min_s)
        };
        let dc = steps.dc_gain[i];
        let sine: Vec<(f64, f64, f64)> = opts
            .sine_freqs_hz
            .iter()
            .zip(&sweep)
            .map(|(&f, s)| (f, s[i].0, s[i].1))
            .collect();
        let gains: Vec<(f64, f64)> = sine.iter().map(|&(f, g, _)| (f, g)).collect();
        let own = matches!(e, Est::Single | Est::Average | Est::Olc);
        estimators.push(EstimatorResult {
            estimator: e,
            name: e.name(),
            bandwidth_hz: if own { None } else { f_c },
            bandwidth_measured_hz: stats::crossing_3db(&gains, dc),
            dc_gain: dc,
            dc_gain_own: steps.dc_gain_own[i],
            arw: ro.n.in_units(DEG_PER_SQRT_H),
            bias_instability: ro.b.in_units(DEG_PER_H),
            rrw: ro.k.in_units(DEG_PER_H_PER_SQRT_H),
            fit,
            rrw_input_referred: fit.map(|f| f.k / dc / DEG_PER_H_PER_SQRT_H),
            angle_error_end_deg: angle_end[i],
            angle_growth: angle.growth(e, AngleModel::of(e, &analysis, settings, angle.t0_s)),
            step_rms_deg_s: steps.rms_deg_s[i],
            sine,
            adev: curve.clone(),
        });
    }
    Ok(ScenarioResult {
        name: sc.name.clone(),
        file: sc.file.clone(),
        n_gyros: sc.model.n_gyros,
        filter: if stacked { "stacked" } else { "aligned" },
        sample_rate_hz: sc.model.sample_rate_hz,
        bias_instability_sim_deg_h: sc.model.gyros[0].bias_instability_rad_s / DEG_PER_H,
        drift_floor_deg_h_sqrt_h: analysis.drift_floor_rad2_per_s3.sqrt() / DEG_PER_H_PER_SQRT_H,
        analysis,
        fit_tau_min_s,
        estimators,
        consistency: consistency_walk,
        consistency_static,
        step_trace: steps.trace,
    })
}
