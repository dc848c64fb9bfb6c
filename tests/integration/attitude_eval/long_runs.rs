//! The example's long runs (included by `examples/attitude_eval.rs` with `#[path]`): the
//! NEES Monte Carlo and the corrected rate's Allan deviation against the first level's.
//!
//! NEES: the average over `RUNS` seeds, at checkpoints every second, of the attitude (3 dof)
//! and 6-state NEES (`harness::Mekf::nees`), against the two-sided 95 % chi-square bounds
//! of the average of `RUNS` variables. Drift: the overlapping Allan deviation (octave grid)
//! of `(u - omega_true)`, `u = omega_vg - b_hat` the corrected rate, and of
//! `(omega_vg - omega_true)`, pooled over the axes (AVAR averaged, bounds the same way),
//! with the IEEE 952 read-offs; SI inside, deg/h in the table.

use std::fmt::Write as _;
use std::path::Path;

use super::harness::{self, Mekf, Scenario, Source};
use super::{series, Res};
use vgyro::estimation::allan::{self, AllanConfig, Data, DevPoint};
use vgyro::estimation::units::{DEG_PER_H, DEG_PER_SQRT_H};
use vgyro::plot::{self, Chart, Series, Style};

pub fn nees(dir: &Path, md: &mut String) -> Res<()> {
    const RUNS: usize = 24;
    const LEN_S: usize = 30;
    let (lo3, hi3) = harness::anees_bounds(RUNS, 3, 0.95);
    let (lo6, hi6) = harness::anees_bounds(RUNS, 6, 0.95);
    let _ = writeln!(
        md,
        "### NEES consistency ({RUNS} seeds x {LEN_S} s, checkpoints every 1 s from 5 s)\n\n\
         Average NEES over the runs at each checkpoint against the two-sided 95 % bounds: \
         attitude (3 dof) [{lo3:.2}, {hi3:.2}], attitude + bias (6 dof) [{lo6:.2}, {hi6:.2}]. \
         `matched`: the model-matched scenarios (`matched_*.toml`: no flicker, \
         which neither level models), accelerometer and magnetometer noise set to the \
         simulator's, gyro density and drift to the first level's output ARW and RRW; \
         `DEFAULT`: the consumer array as it is (bias instability 10 deg/h) with the shipped \
         settings (inflated noise, K_vg = 10 deg/h/sqrt(h)).\n\n| scenario | settings | mean ANEES 3 | inside | mean ANEES 6 | inside |\n|---|---|---|---|---|---|"
    );
    let mut charts = Vec::new();
    for (name, flicker) in [("static", "static"), ("manoeuvre", "manoeuvre")] {
        let mut chart_series = Vec::new();
        for matched in [true, false] {
            let sc = if matched {
                Scenario::load(&format!("matched_{name}"))?
            } else {
                Scenario::load(flicker)?
            };
            let mut s3 = vec![0.0; LEN_S];
            let mut s6 = vec![0.0; LEN_S];
            for run in 0..RUNS {
                let mut src = Source::new(&sc, 1000 + run as u64)?;
                let mut st = sc.attitude;
                if matched {
                    st.accel_noise_std_m_s2 = sc.model.accel_noise_std_m_s2;
                    st.mag_noise_std_ut = sc.model.mag_noise_std_ut;
                    st.mag_residual_std_ut = sc.model.mag_residual_std_ut;
                    st.gyro_noise_density_rad_per_sqrt_s = src.analysis().arw_rad_per_sqrt_s;
                    st.gyro_bias_random_walk_rad_s_per_sqrt_s =
                        src.analysis().rrw_rad_per_s_per_sqrt_s;
                }
                let first = src.next_rec();
                let mut m = Mekf::new(st, Some(first.q_true))?;
                m.step(&first);
                let per_s = (1.0 / sc.model.dt_s).round() as usize;
                for k in 1..LEN_S * per_s {
                    let r = src.next_rec();
                    m.step(&r);
                    if k % per_s == 0 {
                        let (a, b) = m.nees(&r);
                        s3[k / per_s] += a / RUNS as f64;
                        s6[k / per_s] += b / RUNS as f64;
                    }
                }
            }
            let inside = |a: &[f64], lo: f64, hi: f64| {
                a.iter().filter(|v| **v >= lo && **v <= hi).count() as f64 / a.len() as f64
            };
            let mean = |a: &[f64]| a.iter().sum::<f64>() / a.len() as f64;
            let label = if matched {
                "matched"
            } else {
                "DEFAULT, flicker"
            };
            let _ = writeln!(
                md,
                "| {name} | {label} | {:.2} | {:.0} % | {:.2} | {:.0} % |",
                mean(&s3[5..]),
                100.0 * inside(&s3[5..], lo3, hi3),
                mean(&s6[5..]),
                100.0 * inside(&s6[5..], lo6, hi6)
            );
            let t: Vec<f64> = (5..LEN_S).map(|k| k as f64).collect();
            chart_series.push(series(
                &format!("ANEES 3, {label}"),
                t.clone(),
                s3[5..].to_vec(),
                Style::LineMarkers,
            ));
            chart_series.push(series(
                &format!("ANEES 6, {label}"),
                t,
                s6[5..].to_vec(),
                Style::LineMarkers,
            ));
        }
        for (v, l) in [
            (lo3, "3 dof bounds"),
            (hi3, ""),
            (lo6, "6 dof bounds"),
            (hi6, ""),
        ] {
            chart_series.push(series(
                l,
                vec![5.0, LEN_S as f64 - 1.0],
                vec![v, v],
                Style::Dashed,
            ));
        }
        charts.push(Chart {
            title: format!("{name}: average NEES over {RUNS} runs"),
            x_label: "time (s)".into(),
            y_label: "ANEES".into(),
            log_x: false,
            log_y: true,
            series: chart_series,
        });
    }
    md.push('\n');
    plot::write_grid(&charts, 2, &dir.join("nees.png")).map_err(|e| e.to_string())
}

/// OADEV pooled over three axes (AVAR averaged; bounds averaged the same way).
fn pooled_adev(axes: &[Vec<f64>; 3], dt: f64) -> Res<Vec<DevPoint>> {
    let cfg = AllanConfig::oadev_octave();
    let mut out: Option<Vec<DevPoint>> = None;
    for a in axes {
        let d = allan::compute(Data::Rate(a), dt, &cfg).map_err(|e| e.to_string())?;
        match &mut out {
            None => {
                out = Some(
                    d.into_iter()
                        .map(|mut p| {
                            p.deviation = p.deviation.powi(2) / 3.0;
                            p.ci_low = p.ci_low.powi(2) / 3.0;
                            p.ci_high = p.ci_high.powi(2) / 3.0;
                            p
                        })
                        .collect(),
                )
            }
            Some(o) => {
                for (p, q) in o.iter_mut().zip(d) {
                    p.deviation += q.deviation.powi(2) / 3.0;
                    p.ci_low += q.ci_low.powi(2) / 3.0;
                    p.ci_high += q.ci_high.powi(2) / 3.0;
                    p.edf += q.edf;
                }
            }
        }
    }
    let mut o = out.unwrap_or_default();
    for p in o.iter_mut() {
        p.deviation = p.deviation.sqrt();
        p.ci_low = p.ci_low.sqrt();
        p.ci_high = p.ci_high.sqrt();
    }
    Ok(o)
}

fn fmt_est(e: &allan::Estimate, unit: f64) -> String {
    match e.in_units(unit) {
        allan::Estimate::Estimate { value, sigma } => format!("{value:.3} +- {sigma:.3}"),
        allan::Estimate::UpperBound(v) => format!("< {v:.3}"),
    }
}

pub fn drift(dir: &Path, md: &mut String, len_s: f64) -> Res<()> {
    let _ = writeln!(
        md,
        "### Corrected rate against the first level ({:.0} s static, seed 1, after 60 s)\n\n\
         OADEV of the rate error, pooled over the axes; IEEE 952 read-offs (`<`: the curve \
         shows no such segment or minimum, an upper bound).\n\n| array | rate | ARW (deg/sqrt(h)) | bias instability (deg/h) | ADEV at 100 s (deg/h) | ADEV at 1000 s (deg/h) |\n|---|---|---|---|---|---|",
        len_s
    );
    let mut charts = Vec::new();
    for name in ["static", "seed_static"] {
        let sc = Scenario::load(name)?;
        let mut src = Source::new(&sc, 1)?;
        let mut st = sc.attitude;
        st.gyro_noise_density_rad_per_sqrt_s = src.analysis().arw_rad_per_sqrt_s;
        let mut m = Mekf::new(st, None)?;
        let n = (len_s / sc.model.dt_s).round() as usize;
        let skip = (60.0 / sc.model.dt_s).round() as usize;
        let mut fused: [Vec<f64>; 3] = Default::default();
        let mut corr: [Vec<f64>; 3] = Default::default();
        for k in 0..n {
            let r = src.next_rec();
            m.step(&r);
            if k >= skip {
                let u = m.last.map(|o| o.rate_rad_s).unwrap_or([f64::NAN; 3]);
                for a in 0..3 {
                    fused[a].push(r.fused[a] - r.omega_true[a]);
                    corr[a].push(u[a] - r.omega_true[a]);
                }
            }
        }
        let mut chart_series = Vec::new();
        for (label, data) in [
            ("first level (fused)", &fused),
            ("second level (corrected)", &corr),
        ] {
            let adev = pooled_adev(data, sc.model.dt_s)?;
            let ro = allan::ieee952_readoff(&adev).map_err(|e| e.to_string())?;
            let at = |tau: f64| {
                adev.iter()
                    .min_by(|a, b| {
                        (a.tau_s.ln() - tau.ln())
                            .abs()
                            .total_cmp(&(b.tau_s.ln() - tau.ln()).abs())
                    })
                    .map(|p| format!("{:.3} (tau {:.0} s)", p.deviation / DEG_PER_H, p.tau_s))
                    .unwrap_or_default()
            };
            let _ = writeln!(
                md,
                "| {name} | {label} | {} | {} | {} | {} |",
                fmt_est(&ro.n, DEG_PER_SQRT_H),
                fmt_est(&ro.b, DEG_PER_H),
                at(100.0),
                at(1000.0)
            );
            chart_series.push(Series {
                label: label.into(),
                x: adev.iter().map(|p| p.tau_s).collect(),
                y: adev.iter().map(|p| p.deviation / DEG_PER_H).collect(),
                y_low: Some(adev.iter().map(|p| p.ci_low / DEG_PER_H).collect()),
                y_high: Some(adev.iter().map(|p| p.ci_high / DEG_PER_H).collect()),
                style: Style::LineMarkers,
            });
        }
        charts.push(Chart {
            title: format!("{name}: rate error OADEV"),
            x_label: "tau (s)".into(),
            y_label: "OADEV (deg/h)".into(),
            log_x: true,
            log_y: true,
            series: chart_series,
        });
    }
    md.push('\n');
    plot::write_grid(&charts, 2, &dir.join("corrected_rate_adev.png")).map_err(|e| e.to_string())
}
