//! The online noise estimate as the viewer shows it: per-gyro series, the markdown
//! table, the Allan deviation curves on a labelled log-log grid, the retune event.

use super::columns::log_err;
use super::entities as ent;
use super::FitTelemetry;
use crate::estimation::units::{DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
use rerun::RecordingStream;

/// Logs one fit at the stream's current time; `noise_named` counts the gyros whose
/// series names are already logged (static).
pub(super) fn log_fit(rec: &RecordingStream, f: &FitTelemetry, noise_named: &mut usize) {
    let p = ent::prefix(f.source);
    if let Some(e) = &f.estimate {
        let n = e.gyros.len();
        if *noise_named < n {
            *noise_named = n;
            let names = |what: &str| {
                rerun::SeriesLines::new().with_names((1..=n).map(|g| format!("g{g} {what}")))
            };
            log_err(rec.log_static(format!("{p}{}", ent::ARW), &names("ARW deg/sqrt(h)")));
            log_err(rec.log_static(format!("{p}{}", ent::BIAS_INSTABILITY), &names("BI deg/h")));
            log_err(rec.log_static(format!("{p}{}", ent::RRW), &names("RRW deg/h/sqrt(h)")));
            for path in [ent::RHO_N, ent::RHO_B] {
                let pn = ent::pairs(n)
                    .into_iter()
                    .map(|(i, j)| format!("g{}-g{}", i + 1, j + 1));
                log_err(rec.log_static(
                    format!("{p}{path}"),
                    &rerun::SeriesLines::new().with_names(pn),
                ));
            }
        }
        // The value, a bound at its bound, an interval from zero at its top (what the data
        // allow; its value 0 would read as a term measured absent).
        let shown = |e: &crate::estimation::allan::Estimate| {
            if e.reaches_zero() {
                e.top()
            } else {
                e.value()
            }
        };
        let per = |unit: f64, pick: &dyn Fn(&crate::estimation::online::GyroNoise) -> f64| {
            rerun::Scalars::new(e.gyros.iter().map(|g| pick(g) / unit))
        };
        log_err(rec.log(
            format!("{p}{}", ent::ARW),
            &per(DEG_PER_SQRT_H, &|g| shown(&g.pooled.arw)),
        ));
        log_err(rec.log(
            format!("{p}{}", ent::BIAS_INSTABILITY),
            &per(DEG_PER_H, &|g| shown(&g.pooled.bias_instability)),
        ));
        log_err(rec.log(
            format!("{p}{}", ent::RRW),
            &per(DEG_PER_H_PER_SQRT_H, &|g| shown(&g.pooled.rrw)),
        ));
        log_err(rec.log(
            format!("{p}{}", ent::NOISE_TABLE),
            &rerun::TextDocument::from_markdown(noise_table(e, f)),
        ));
        for (path, m) in [(ent::RHO_N, &e.rho_n), (ent::RHO_B, &e.rho_b)] {
            if m.len() == n * n && n > 1 {
                let v = ent::pairs(n).into_iter().map(|(i, j)| m[i * n + j]);
                log_err(rec.log(format!("{p}{path}"), &rerun::Scalars::new(v)));
            }
        }
    }
    let mut by_gyro: Vec<Vec<&super::AllanCurve>> = Vec::new();
    for c in &f.curves {
        if by_gyro.len() <= c.gyro {
            by_gyro.resize(c.gyro + 1, Vec::new());
        }
        by_gyro[c.gyro].push(c);
    }
    const AXIS: [[u8; 3]; 3] = [[230, 60, 60], [60, 180, 75], [70, 110, 230]];
    for (g, curves) in by_gyro.iter().enumerate() {
        let mut strips = Vec::new();
        let mut colors = Vec::new();
        let mut labels = Vec::new();
        for c in curves {
            let pts: Vec<[f32; 2]> = c
                .taus_s
                .iter()
                .zip(&c.adev_rad_s)
                .filter(|(t, a)| **t > 0.0 && **a > 0.0 && a.is_finite())
                .map(|(t, a)| [ALLAN_X * t.log10() as f32, -(a / DEG_PER_H).log10() as f32])
                .collect();
            if pts.len() >= 2 {
                strips.push(pts);
                colors.push(AXIS[c.axis.min(2)]);
                labels.push(format!("g{} {}", g + 1, ["x", "y", "z"][c.axis.min(2)]));
            }
        }
        if !strips.is_empty() {
            log_err(
                rec.log(
                    format!("{p}{}", ent::allan(g)),
                    &rerun::LineStrips2D::new(strips)
                        .with_colors(colors)
                        .with_labels(labels)
                        .with_radii([0.01]),
                ),
            );
        }
    }
    if f.retuned {
        log_err(
            rec.log(
                format!("{p}{}", ent::EVENTS),
                &rerun::TextLog::new(format!(
                    "estimators retuned from the online noise estimate: bandwidth {:.3} Hz, \
                     DC gain {:.6}",
                    f.bandwidth_hz, f.dc_gain
                ))
                .with_level(rerun::TextLogLevel::INFO),
            ),
        );
    }
}

/// Horizontal stretch of the Allan view: x = ALLAN_X log10(tau / s), so the four decades
/// of tau fill a wide panel (the grid carries the labels).
const ALLAN_X: f32 = 2.0;

/// The decade grid of the Allan view: tau from 1 s to 1e4 s, ADEV from 0.1 to 1000 deg/h.
/// A 2D view's y axis points down, so y = -log10(ADEV / (deg/h)) puts large deviations at
/// the top, as on paper.
pub(super) fn log_allan_grid(rec: &RecordingStream) {
    let mut strips = Vec::new();
    for d in 0..=4 {
        let x = ALLAN_X * d as f32;
        strips.push(vec![[x, -3.0], [x, 1.0]]);
    }
    for d in -1..=3 {
        let y = -d as f32;
        strips.push(vec![[0.0, y], [4.0 * ALLAN_X, y]]);
    }
    let labels_x = (0..=4).map(|d| ([ALLAN_X * d as f32, 1.3], format!("{} s", pow10(d))));
    let labels_y = (-1..=3).map(|d| ([-0.8, -d as f32], format!("{} deg/h", pow10(d))));
    let (pos, text): (Vec<[f32; 2]>, Vec<String>) = labels_x.chain(labels_y).unzip();
    log_err(
        rec.log_static(
            ent::ALLAN_GRID,
            &rerun::LineStrips2D::new(strips)
                .with_colors([[90, 90, 90]])
                .with_radii([0.005]),
        ),
    );
    log_err(
        rec.log_static(
            format!("{}/labels", ent::ALLAN_GRID),
            &rerun::Points2D::new(pos)
                .with_labels(text)
                .with_radii([0.01]),
        ),
    );
}

/// The current noise model as a markdown table (the "Noise model" panel).
fn noise_table(e: &crate::estimation::online::NoiseEstimate, f: &FitTelemetry) -> String {
    let (t_s, retuned) = (f.t_s, f.retuned);
    use crate::estimation::allan::Estimate;
    let fmt = |v: &Estimate, unit: f64| match *v {
        Estimate::Estimate { value, sigma } => format!("{:.4} ± {:.4}", value / unit, sigma / unit),
        Estimate::UpperBound(b) => format!("< {:.4}", b / unit),
    };
    let mut s = format!(
        "#### Online noise estimate at board time {t_s:.0} s\n\n{} stationary seconds in {} run(s){}.\n\n\
         | gyro | ARW deg/sqrt(h) | bias instability deg/h | RRW deg/h/sqrt(h) |\n|---|---|---|---|\n",
        e.stationary_s,
        e.runs,
        if retuned { "; the estimators were retuned from it" } else { "" }
    );
    s.insert_str(
        s.find("| gyro |").unwrap_or(0),
        &format!(
            "Kalman virtual gyro in force: bandwidth {:.3} Hz, DC gain {:.6}. Values with ± \
             are measured (68 % intervals); `<` marks an upper bound the data allow, never \
             applied upwards.\n\n",
            f.bandwidth_hz, f.dc_gain
        ),
    );
    for (i, g) in e.gyros.iter().enumerate() {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            i + 1,
            fmt(&g.pooled.arw, DEG_PER_SQRT_H),
            fmt(&g.pooled.bias_instability, DEG_PER_H),
            fmt(&g.pooled.rrw, DEG_PER_H_PER_SQRT_H)
        ));
    }
    let n = e.gyros.len();
    if n > 1 && e.rho_n.len() == n * n && e.rho_b.len() == n * n {
        s.push_str("\n| pair | rho_n | rho_b |\n|---|---|---|\n");
        for (i, j) in ent::pairs(n) {
            let k = i * n + j;
            s.push_str(&format!(
                "| {}-{} | {:.3} ± {:.3} | {:.3} ± {:.3} |\n",
                i + 1,
                j + 1,
                e.rho_n[k],
                e.rho_n_sigma.get(k).copied().unwrap_or(f64::NAN),
                e.rho_b[k],
                e.rho_b_sigma.get(k).copied().unwrap_or(f64::NAN)
            ));
        }
    }
    s
}

/// 10^d as a short label: 0.1, 1, 10, 100, 1e3, 1e4.
fn pow10(d: i32) -> String {
    match d {
        -1 => "0.1".into(),
        0..=2 => format!("{}", 10i64.pow(d as u32)),
        _ => format!("1e{d}"),
    }
}
