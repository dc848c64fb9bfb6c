//! Text outputs of `vgyro allan`: the JSON document (`--json`) and the human-readable
//! table. Deviations are in the input's unit after `--scale` (rad/s for a rate input in
//! rad/s); the noise terms are given in SI and in datasheet units
//! (deg/sqrt(h), deg/h, deg/h/sqrt(h)), each with a 1-sigma error or an upper-bound flag.

use serde_json::{json, Value};

use vgyro::estimation::allan::{Estimate, NoiseParams};
use vgyro::estimation::units;

use super::analysis::ChannelResult;

/// An [`Estimate`] as `{"value", "sigma", "upper_bound"}` (sigma null for a bound).
pub fn estimate_json(e: &Estimate) -> Value {
    match *e {
        Estimate::Estimate { value, sigma } => {
            json!({"value": value, "sigma": sigma, "upper_bound": false})
        }
        Estimate::UpperBound(v) => json!({"value": v, "sigma": null, "upper_bound": true}),
    }
}

fn params_json(p: &NoiseParams) -> Value {
    json!({
        "arw": {
            "rad_per_sqrt_s": estimate_json(&p.n),
            "deg_per_sqrt_h": estimate_json(&p.arw_deg_per_sqrt_h()),
        },
        "bias_instability": {
            "rad_per_s": estimate_json(&p.b),
            "deg_per_h": estimate_json(&p.bias_instability_deg_per_h()),
        },
        "rrw": {
            "rad_per_s_per_sqrt_s": estimate_json(&p.k),
            "deg_per_h_per_sqrt_h": estimate_json(&p.rrw_deg_per_h_per_sqrt_h()),
        },
        "quantization": {
            "rad": estimate_json(&p.q),
            "arcsec": estimate_json(&p.quantization_arcsec()),
        },
        "rate_ramp": {
            "rad_per_s2": estimate_json(&p.r),
            "deg_per_h2": estimate_json(&p.ramp_deg_per_h2()),
        },
    })
}

/// The `fit` object of one channel (`null` when the fit failed).
pub fn fit_json(r: &ChannelResult, tau0: f64) -> Value {
    let (Some(fit), Some(ro)) = (&r.fit, &r.readoff) else {
        return json!({"error": r.fit_error});
    };
    let p = &fit.params;
    let mut v = params_json(p);
    v["ieee952_readoff"] = json!({
        "arw_rad_per_sqrt_s": estimate_json(&ro.n),
        "arw_deg_per_sqrt_h": estimate_json(&ro.n.in_units(units::DEG_PER_SQRT_H)),
        "bias_instability_rad_per_s": estimate_json(&ro.b),
        "bias_instability_deg_per_h": estimate_json(&ro.b.in_units(units::DEG_PER_H)),
        "rrw_rad_per_s_per_sqrt_s": estimate_json(&ro.k),
        "rrw_deg_per_h_per_sqrt_h": estimate_json(&ro.k.in_units(units::DEG_PER_H_PER_SQRT_H)),
    });
    v["kalibr"] = json!({
        "gyroscope_noise_density": p.gyroscope_noise_density(),
        "gyroscope_random_walk": p.gyroscope_random_walk(),
        "update_rate": 1.0 / tau0,
    });
    v["per_sample"] = json!({
        "dt_s": tau0,
        "white_std_rad_s": p.white_std_per_sample(tau0),
        "bias_walk_std_rad_s": p.bias_walk_std_per_sample(tau0),
    });
    v["points"] = json!(fit.points);
    v["chi2"] = json!(fit.chi2);
    v["statistic"] = json!("oadev");
    v
}

fn channel_json(r: &ChannelResult, tau0: f64) -> serde_json::Map<String, Value> {
    let pts = &r.points;
    let mut m = serde_json::Map::new();
    m.insert("name".into(), json!(r.name));
    m.insert("samples".into(), json!(r.samples));
    m.insert(
        "taus_s".into(),
        json!(pts.iter().map(|p| p.tau_s).collect::<Vec<_>>()),
    );
    m.insert(
        "deviation".into(),
        json!(pts.iter().map(|p| p.deviation).collect::<Vec<_>>()),
    );
    m.insert(
        "n_terms".into(),
        json!(pts.iter().map(|p| p.n_terms).collect::<Vec<_>>()),
    );
    m.insert(
        "alpha".into(),
        json!(pts.iter().map(|p| p.alpha).collect::<Vec<_>>()),
    );
    m.insert(
        "ci_low".into(),
        json!(pts.iter().map(|p| p.ci_low).collect::<Vec<_>>()),
    );
    m.insert(
        "ci_high".into(),
        json!(pts.iter().map(|p| p.ci_high).collect::<Vec<_>>()),
    );
    m.insert("fit".into(), fit_json(r, tau0));
    m
}

/// The whole `--json` document. One channel: its keys at top level. Several: a
/// `channels` array, with the first channel's keys also at top level.
pub fn document(results: &[ChannelResult], tau0: f64, statistic: &str) -> Value {
    let mut top = results
        .first()
        .map(|r| channel_json(r, tau0))
        .unwrap_or_default();
    top.insert("statistic".into(), json!(statistic));
    top.insert("tau0_s".into(), json!(tau0));
    if results.len() > 1 {
        top.insert(
            "channels".into(),
            Value::Array(
                results
                    .iter()
                    .map(|r| Value::Object(channel_json(r, tau0)))
                    .collect(),
            ),
        );
    }
    Value::Object(top)
}

/// `12.3 +- 0.4` or `< 12.3`.
pub fn fmt_est(e: &Estimate) -> String {
    match *e {
        Estimate::Estimate { value, sigma } => format!("{} +- {}", sig(value), sig(sigma)),
        Estimate::UpperBound(v) => format!("< {}", sig(v)),
    }
}

/// Four significant digits, scientific outside 1e-3..1e5.
fn sig(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// The human-readable report.
pub fn table(results: &[ChannelResult], tau0: f64, statistic: &str) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    for r in results {
        let _ = writeln!(
            o,
            "== {}: {} samples at {:.6} Hz ({:.1} s), {statistic} in input units (rad/s when the input is rad/s)",
            r.name,
            r.samples,
            1.0 / tau0,
            r.samples as f64 * tau0
        );
        let _ = writeln!(
            o,
            "{:>12} {:>12} {:>10} {:>12} {:>12} {:>6}",
            "tau [s]", "deviation", "terms", "ci_low", "ci_high", "alpha"
        );
        for p in &r.points {
            let _ = writeln!(
                o,
                "{:>12.5e} {:>12.5e} {:>10} {:>12.5e} {:>12.5e} {:>6}",
                p.tau_s, p.deviation, p.n_terms, p.ci_low, p.ci_high, p.alpha
            );
        }
        match (&r.fit, &r.readoff) {
            (Some(f), Some(ro)) => {
                let p = &f.params;
                let _ = writeln!(
                    o,
                    "noise fit (OADEV, {} points; 1 sigma, '<' = upper bound):",
                    f.points
                );
                let _ = writeln!(
                    o,
                    "  ARW               {} deg/sqrt(h)   = {} rad/sqrt(s)",
                    fmt_est(&p.arw_deg_per_sqrt_h()),
                    fmt_est(&p.n)
                );
                let _ = writeln!(
                    o,
                    "  bias instability  {} deg/h         = {} rad/s",
                    fmt_est(&p.bias_instability_deg_per_h()),
                    fmt_est(&p.b)
                );
                let _ = writeln!(
                    o,
                    "  RRW               {} deg/h/sqrt(h) = {} rad/s/sqrt(s)",
                    fmt_est(&p.rrw_deg_per_h_per_sqrt_h()),
                    fmt_est(&p.k)
                );
                let _ = writeln!(
                    o,
                    "  quantization      {} arcsec",
                    fmt_est(&p.quantization_arcsec())
                );
                let _ = writeln!(
                    o,
                    "IEEE 952 read-off: ARW {} deg/sqrt(h), B {} deg/h, RRW {} deg/h/sqrt(h)",
                    fmt_est(&ro.n.in_units(units::DEG_PER_SQRT_H)),
                    fmt_est(&ro.b.in_units(units::DEG_PER_H)),
                    fmt_est(&ro.k.in_units(units::DEG_PER_H_PER_SQRT_H))
                );
                let _ = writeln!(
                    o,
                    "Kalibr: gyroscope_noise_density {} rad/s/sqrt(Hz), gyroscope_random_walk {} rad/s^2/sqrt(Hz)",
                    sig(p.gyroscope_noise_density()),
                    sig(p.gyroscope_random_walk())
                );
                let _ = writeln!(
                    o,
                    "per sample at {:.6} Hz: white std {} rad/s, bias-walk step std {} rad/s",
                    1.0 / tau0,
                    sig(p.white_std_per_sample(tau0)),
                    sig(p.bias_walk_std_per_sample(tau0))
                );
            }
            _ => {
                let _ = writeln!(
                    o,
                    "noise fit failed: {}",
                    r.fit_error.as_deref().unwrap_or("unknown")
                );
            }
        }
        o.push('\n');
    }
    if results.len() > 1 {
        let _ = writeln!(
            o,
            "{:<28} {:>24} {:>24} {:>24}",
            "channel", "ARW [deg/sqrt(h)]", "BI [deg/h]", "RRW [deg/h/sqrt(h)]"
        );
        for r in results {
            if let Some(f) = &r.fit {
                let p = &f.params;
                let _ = writeln!(
                    o,
                    "{:<28} {:>24} {:>24} {:>24}",
                    r.name,
                    fmt_est(&p.arw_deg_per_sqrt_h()),
                    fmt_est(&p.bias_instability_deg_per_h()),
                    fmt_est(&p.rrw_deg_per_h_per_sqrt_h())
                );
            }
        }
    }
    o
}
