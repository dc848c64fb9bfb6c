//! The seed paper's first-level claim, reproduced: 3 gyros with 35 deg/h bias drift fused
//! into a virtual gyro of 1.07 deg/h (Chang et al. 2008, `docs/MODELS.md`, References).
//!
//! The rate process noise `q_omega` is searched (bisection in `log q_omega`, the bias
//! instability read-off rising with `q_omega`) until the Kalman output's IEEE 952 bias
//! instability on *static* data (its Allan minimum / 0.664) equals the target. The same
//! setting is then put on the rate table: its steady-state bandwidth and DC gain
//! (`Analysis`), the DC gain measured on a 10 deg/s step and the tracking error show what
//! the "improvement" costs. The honest figure is the bias instability at the sensors' own
//! bandwidth (the plain average and the default-bandwidth filter, in the scenario table).

use serde::Serialize;

use super::scenario::{static_runs, step_run, EvalOptions, Scenario};
use super::{Est, EvalError};
use crate::daemon::estimators::FusionSettings;
use crate::estimation::allan::{self, Estimate};
use crate::estimation::fusion::{Analysis, RateModel};
use crate::estimation::units::DEG_PER_H;

/// The seed's reported first-level figure, deg/h.
pub const SEED_TARGET_DEG_H: f64 = 1.07;

/// The setting that makes the claim appear, and what it does to a manoeuvre.
#[derive(Clone, Debug, Serialize)]
pub struct SeedClaim {
    pub target_deg_h: f64,
    pub q_omega_rad2_per_s3: f64,
    /// q_omega over the drift floor q_v.
    pub q_omega_over_q_v: f64,
    pub analysis: Analysis,
    /// Bias-instability read-off of the Kalman output on static data at that setting, deg/h.
    pub static_bi_deg_h: Estimate,
    /// The same single gyro through the same low-pass (no array), deg/h.
    pub single_lp_bi_deg_h: Estimate,
    /// Single gyro and plain average at the sensors' own bandwidth, deg/h.
    pub single_bi_deg_h: Estimate,
    pub average_bi_deg_h: Estimate,
    /// DC gain measured on the 10 deg/s step (a constant 10 deg/s reads `10 x` this).
    pub dc_gain_measured: f64,
    /// The same relative to the array average's step (the filter's own response).
    pub dc_gain_own_measured: f64,
    /// Bias-removed RMS tracking error on the rate-table steps, Kalman and average, deg/s.
    pub step_rms_kalman_deg_s: f64,
    pub step_rms_average_deg_s: f64,
}

fn bi_of(
    sc: &Scenario,
    settings: &FusionSettings,
    opts: &EvalOptions,
) -> Result<[Estimate; 4], EvalError> {
    let (adev, _) = static_runs(sc, settings, opts)?;
    let mut out = [Estimate::UpperBound(f64::NAN); 4];
    for (o, e) in out
        .iter_mut()
        .zip([Est::Kalman, Est::SingleLp, Est::Single, Est::Average])
    {
        let ro = allan::ieee952_readoff(&adev[e.index()]).map_err(|source| EvalError::Allan {
            scenario: sc.name.clone(),
            what: e.name().to_string(),
            source,
        })?;
        *o = ro.b.in_units(DEG_PER_H);
    }
    Ok(out)
}

/// Searches `q_omega` for the target static bias instability and tests that setting.
pub fn reproduce(
    sc: &Scenario,
    opts: &EvalOptions,
    target_deg_h: f64,
) -> Result<SeedClaim, EvalError> {
    let fusion_err = |source| EvalError::Fusion {
        scenario: sc.name.clone(),
        source,
    };
    let q_v = Analysis::compute(&sc.settings.noise, 1.0, sc.model.dt_s)
        .map_err(fusion_err)?
        .drift_floor_rad2_per_s3;
    let with_q = |q: f64| FusionSettings {
        rate_model: RateModel::QOmega(q),
        ..sc.settings.clone()
    };
    // One record of the full length, the same in the search and in the final read-off
    // (the read-off of a heavily low-passed output depends on the record length).
    let search = EvalOptions {
        static_runs: 1,
        ..opts.clone()
    };
    // From far below the drift floor up to the configured (honest) setting.
    let q_cfg = sc
        .settings
        .rate_model
        .resolve(&sc.settings.noise, sc.model.dt_s)
        .map_err(fusion_err)?;
    let (mut lo, mut hi) = ((q_v * 1e-6).ln(), q_cfg.max(q_v).ln());
    for _ in 0..10 {
        let mid = 0.5 * (lo + hi);
        let bi = bi_of(sc, &with_q(mid.exp()), &search)?[0].value();
        if bi > target_deg_h {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let q = (0.5 * (lo + hi)).exp();
    let settings = with_q(q);
    let analysis = Analysis::compute(&settings.noise, q, sc.model.dt_s).map_err(fusion_err)?;
    let [k, s_lp, s, a] = bi_of(sc, &settings, &search)?;
    let steps = step_run(sc, &settings, opts.seed + 500)?;
    Ok(SeedClaim {
        target_deg_h,
        q_omega_rad2_per_s3: q,
        q_omega_over_q_v: q / q_v,
        analysis,
        static_bi_deg_h: k,
        single_lp_bi_deg_h: s_lp,
        single_bi_deg_h: s,
        average_bi_deg_h: a,
        dc_gain_measured: steps.dc_gain[Est::Kalman.index()],
        dc_gain_own_measured: steps.dc_gain_own[Est::Kalman.index()],
        step_rms_kalman_deg_s: steps.rms_deg_s[Est::Kalman.index()],
        step_rms_average_deg_s: steps.rms_deg_s[Est::Average.index()],
    })
}
