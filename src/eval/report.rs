//! Reports of the benchmark: markdown tables per scenario (read-offs, angle error growth,
//! consistency), and the plots (error Allan deviations and angle error growth of every
//! estimator on log-log charts per scenario, tracking charts).
//! Units: deg/sqrt(h), deg/h, deg/h/sqrt(h), deg/s, Hz, as named in each header.

use std::fmt::Write as _;
use std::path::Path;

use super::angle::AnglePoint;
use super::claim::SeedClaim;
use super::scenario::ScenarioResult;
use super::{Est, EvalError};
use crate::estimation::allan::{chi2_quantile, Estimate};
use crate::estimation::units::{DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
use crate::plot::{self, Chart, Series, Style};

fn est(e: &Estimate) -> String {
    match *e {
        Estimate::Estimate { value, sigma } => format!("{} ± {}", g3(value), g3(sigma)),
        Estimate::UpperBound(v) => format!("< {}", g3(v)),
    }
}

/// Three significant digits.
pub fn g3(v: f64) -> String {
    if !v.is_finite() {
        return "n/a".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if (-3..5).contains(&mag) {
        let dec = (2 - mag).max(0) as usize;
        format!("{v:.dec$}")
    } else {
        format!("{v:.2e}")
    }
}

fn bw(b: Option<f64>) -> String {
    b.map_or("Nyquist".into(), |f| format!("{} Hz", g3(f)))
}

/// The markdown section of one scenario.
pub fn markdown(r: &ScenarioResult) -> String {
    let a = &r.analysis;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### `{}`: N = {}, {} filter, {} Hz, simulated bias instability {} deg/h\n",
        r.name,
        r.n_gyros,
        r.filter,
        g3(r.sample_rate_hz),
        g3(r.bias_instability_sim_deg_h)
    );
    let _ = writeln!(
        s,
        "Kalman setting: q_omega = {:.3e} (rad/s)^2/s, -3 dB bandwidth {}, DC gain {:.6}. \
         Drift floor sqrt(1/(1' Q_b^-1 1)) = {} deg/h/sqrt(h). Equal-bandwidth rows (LP) \
         pass the estimator through a first-order low-pass at the Kalman bandwidth, DC gain 1. \
         Allan read-offs from the error ADEV pooled over 3 axes x runs; fit over tau >= {} s.\n",
        a.q_omega_rad2_per_s3,
        bw(a.bandwidth_hz),
        a.dc_gain,
        g3(r.drift_floor_deg_h_sqrt_h),
        g3(r.fit_tau_min_s)
    );
    s.push_str(
        "| estimator | bandwidth (nominal / measured) | DC gain (vs truth / own) | ARW deg/√h | BI deg/h | RRW deg/h/√h (read-off) | RRW fit, input-referred | angle error at end, deg | step RMS deg/s | sine RMS deg/s (f: err) |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for e in &r.estimators {
        let fit = match (e.fit, e.rrw_input_referred) {
            (Some(f), Some(k)) => format!(
                "{} ± {}",
                g3(k),
                g3(f.k_sigma / e.dc_gain / DEG_PER_H_PER_SQRT_H)
            ),
            _ => "n/a".into(),
        };
        let sine: Vec<String> = e
            .sine
            .iter()
            .filter(|(f, ..)| *f <= 10.0)
            .map(|(f, _, rms)| format!("{}: {}", g3(*f), g3(*rms)))
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} / {} | {:.5} / {:.5} | {} | {} | {} | {} | {} | {} | {} |",
            e.name,
            bw(e.bandwidth_hz),
            e.bandwidth_measured_hz
                .map_or("> sweep".into(), |f| format!("{} Hz", g3(f))),
            e.dc_gain,
            e.dc_gain_own,
            est(&e.arw),
            est(&e.bias_instability),
            est(&e.rrw),
            fit,
            g3(e.angle_error_end_deg),
            g3(e.step_rms_deg_s),
            sine.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "| Riccati prediction | {} | {:.5} / | {} (input-ref. {}) | (not in model) | {} | {} | | | |\n",
        bw(a.bandwidth_hz),
        a.dc_gain,
        g3(a.arw_rad_per_sqrt_s / DEG_PER_SQRT_H),
        g3(a.arw_input_referred_rad_per_sqrt_s / DEG_PER_SQRT_H),
        g3(a.rrw_rad_per_s_per_sqrt_s / DEG_PER_H_PER_SQRT_H),
        g3(a.rrw_input_referred_rad_per_s_per_sqrt_s / DEG_PER_H_PER_SQRT_H),
    );
    s.push_str(&angle_markdown(r));
    for c in r.consistency.iter().chain(&r.consistency_static) {
        let _ = writeln!(
            s,
            "Consistency ({} runs x {} s, true rate {}): ANEES {:.3} (95 % bounds {:.3} .. {:.3}); \
             worst |measured/P_filter - 1| = {:.1} %, |measured/P_Riccati - 1| = {:.1} %; \
             P_omega,omega grew {:.2} % over the run.\n",
            c.runs,
            g3(c.duration_s),
            if c.rate_walk {
                "a random walk of the filter's q_omega (model-matched)"
            } else {
                "static (Riccati: white response only)"
            },
            c.anees,
            c.anees_bounds.0,
            c.anees_bounds.1,
            100.0 * c.worst_vs_filter,
            100.0 * c.worst_vs_riccati,
            c.p_growth_pct
        );
        s.push_str("| t, s | measured var (deg/h)^2 | filter P | Riccati P | ANEES |\n|---|---|---|---|---|\n");
        for b in &c.bins {
            let u = DEG_PER_H * DEG_PER_H;
            let _ = writeln!(
                s,
                "| {}..{} | {} | {} | {} | {:.3} |",
                g3(b.t_from_s),
                g3(b.t_to_s),
                g3(b.measured_var / u),
                g3(b.filter_p / u),
                g3(b.riccati_p / u),
                b.anees
            );
        }
        s.push('\n');
    }
    s
}

/// `true` for the decade checkpoints shown in the tables (1, 10, 100, ... s).
fn decade(t: f64) -> bool {
    let l = t.log10();
    (l - l.round()).abs() < 1e-9
}

fn measured_vs_model(p: &AnglePoint) -> String {
    match p.predicted_deg {
        Some(q) => format!("{} ({})", g3(p.measured_deg), g3(q)),
        None => g3(p.measured_deg),
    }
}

/// The angle-growth table of one scenario (measured RMS, prediction in parentheses).
pub fn angle_markdown(r: &ScenarioResult) -> String {
    let mut s = String::new();
    let Some(first) = r.estimators.first() else {
        return s;
    };
    let ts: Vec<f64> = first
        .angle_growth
        .points
        .iter()
        .map(|p| p.t_s)
        .filter(|&t| decade(t))
        .collect();
    let k = first.angle_growth.samples;
    let dof = k.max(1) as f64;
    let band = (
        (chi2_quantile(0.025, dof) / dof).sqrt(),
        (chi2_quantile(0.975, dof) / dof).sqrt(),
    );
    let _ = writeln!(
        s,
        "Angle error growth on the static runs: RMS over 3 axes x runs of the integrated \
         error `integral(e dt)` from the end of the warm-up, deg; in parentheses the noise \
         model `sqrt(B^2 t^2 + K^2 t^3/3 + N^2 t)` (`eval::angle`: fixed combinations from \
         their weights, Kalman from its `Analysis` output ARW/RRW and common mode \
         g^2 bias_std^2/N); under the model measured/model lies in {:.2} .. {:.2} \
         (95 %, chi-square on {} (run, axis) angles; one draw of turn-on biases per run \
         dominates, shared by all estimators and scenarios){}.\n",
        band.0,
        band.1,
        k,
        if r.bias_instability_sim_deg_h > 0.0 {
            "; the simulator's flicker floor is not in the model"
        } else {
            ""
        }
    );
    s.push_str("| estimator |");
    for t in &ts {
        let _ = write!(s, " t = {} s |", g3(*t));
    }
    s.push_str(" model B deg/h, K deg/h/√h, N deg/√h |\n|---|");
    for _ in &ts {
        s.push_str("---|");
    }
    s.push_str("---|\n");
    for e in &r.estimators {
        let _ = write!(s, "| {} |", e.name);
        for p in e.angle_growth.points.iter().filter(|p| decade(p.t_s)) {
            let _ = write!(s, " {} |", measured_vs_model(p));
        }
        let m = e.angle_growth.model.map_or("n/a".into(), |m| {
            format!(
                "{}, {}, {}",
                g3(m.bias_rad_s / DEG_PER_H),
                g3(m.rrw_rad_per_s_per_sqrt_s / DEG_PER_H_PER_SQRT_H),
                g3(m.arw_rad_per_sqrt_s / DEG_PER_SQRT_H)
            )
        });
        let _ = writeln!(s, " {m} |");
    }
    s.push('\n');
    s
}

/// Angle error growth of every estimator (solid) and its prediction (dashed, same colour),
/// deg, log-log.
pub fn angle_chart(r: &ScenarioResult) -> Chart {
    let mut out = Vec::new();
    for e in &r.estimators {
        let g = &e.angle_growth;
        let x: Vec<f64> = g.points.iter().map(|p| p.t_s).collect();
        out.push(series(
            e.name.to_string(),
            x.clone(),
            g.points.iter().map(|p| p.measured_deg).collect(),
            Style::LineMarkers,
        ));
        // The LP rows share their input's prediction; draw it once.
        let own = matches!(
            e.estimator,
            Est::Single | Est::Average | Est::Olc | Est::Kalman
        );
        if own && g.model.is_some() {
            out.push(series(
                String::new(),
                x,
                g.points
                    .iter()
                    .map(|p| p.predicted_deg.unwrap_or(f64::NAN))
                    .collect(),
                Style::Dashed,
            ));
        }
    }
    Chart {
        title: format!(
            "{}: angle error RMS vs t (dashed: model B t, K t^1.5, N t^0.5)",
            r.name
        ),
        x_label: "t after warm-up, s".into(),
        y_label: "RMS angle error, deg".into(),
        log_x: true,
        log_y: true,
        series: out,
    }
}

/// The markdown paragraph of the seed-claim reproduction.
pub fn claim_markdown(c: &SeedClaim) -> String {
    let a = &c.analysis;
    format!(
        "| quantity | value |\n|---|---|\n\
         | q_omega making the static BI read {t} deg/h | {q:.3e} (rad/s)^2/s = {r} x q_v |\n\
         | Kalman static bias instability (read-off) | {k} deg/h |\n\
         | single gyro through the same low-pass | {slp} deg/h |\n\
         | single gyro / plain average, own bandwidth | {s} / {avg} deg/h |\n\
         | -3 dB bandwidth (Riccati) | {b} |\n\
         | DC gain (Riccati) / gain at the end of a 10 s, 10 deg/s step | {g:.4} / {gm:.4} (10 deg/s reads {rd} deg/s) |\n\
         | step RMS error, Kalman / plain average | {sk} / {sa} deg/s |\n",
        t = g3(c.target_deg_h),
        q = c.q_omega_rad2_per_s3,
        r = g3(c.q_omega_over_q_v),
        k = est(&c.static_bi_deg_h),
        slp = est(&c.single_lp_bi_deg_h),
        s = est(&c.single_bi_deg_h),
        avg = est(&c.average_bi_deg_h),
        b = bw(a.bandwidth_hz),
        g = a.dc_gain,
        gm = c.dc_gain_measured,
        rd = g3(10.0 * c.dc_gain_measured),
        sk = g3(c.step_rms_kalman_deg_s),
        sa = g3(c.step_rms_average_deg_s),
    )
}

fn series(label: String, x: Vec<f64>, y: Vec<f64>, style: Style) -> Series {
    Series {
        label,
        x,
        y,
        y_low: None,
        y_high: None,
        style,
    }
}

/// Error Allan deviations of every estimator, plus the Riccati prediction, deg/h.
pub fn allan_chart(r: &ScenarioResult) -> Chart {
    let mut out = Vec::new();
    for e in &r.estimators {
        let u = DEG_PER_H;
        let x: Vec<f64> = e.adev.iter().map(|p| p.tau_s).collect();
        let mut s = series(
            e.name.to_string(),
            x,
            e.adev.iter().map(|p| p.deviation / u).collect(),
            if e.estimator == Est::Kalman {
                Style::LineMarkers
            } else {
                Style::Line
            },
        );
        if e.estimator == Est::Kalman {
            s.y_low = Some(e.adev.iter().map(|p| p.ci_low / u).collect());
            s.y_high = Some(e.adev.iter().map(|p| p.ci_high / u).collect());
        }
        out.push(s);
    }
    if let Some(k) = r.estimators.last() {
        let a = &r.analysis;
        let (n, kk) = (a.arw_rad_per_sqrt_s, a.rrw_rad_per_s_per_sqrt_s);
        let taus: Vec<f64> = k
            .adev
            .iter()
            .map(|p| p.tau_s)
            .filter(|&t| t >= r.fit_tau_min_s)
            .collect();
        let y = taus
            .iter()
            .map(|t| (n * n / t + kk * kk * t / 3.0).sqrt() / DEG_PER_H)
            .collect();
        out.push(series(
            "Riccati prediction (white + RRW; no flicker in the model)".into(),
            taus,
            y,
            Style::Dashed,
        ));
    }
    Chart {
        title: format!(
            "{}: Allan deviation of the error (estimate - truth)",
            r.name
        ),
        x_label: "tau, s".into(),
        y_label: "ADEV of error, deg/h".into(),
        log_x: true,
        log_y: true,
        series: out,
    }
}

/// Tracking: gain vs frequency of every estimator, and the step trace.
pub fn tracking_charts(r: &ScenarioResult) -> [Chart; 2] {
    let mut gain = Vec::new();
    for e in &r.estimators {
        gain.push(series(
            e.name.to_string(),
            e.sine.iter().map(|s| s.0).collect(),
            e.sine.iter().map(|s| s.1).collect(),
            Style::LineMarkers,
        ));
    }
    let t: Vec<f64> = r.step_trace.iter().map(|s| s.0).collect();
    let step = vec![
        series(
            "truth".into(),
            t.clone(),
            r.step_trace.iter().map(|s| s.1).collect(),
            Style::Dashed,
        ),
        series(
            "Kalman".into(),
            t.clone(),
            r.step_trace.iter().map(|s| s.2).collect(),
            Style::Line,
        ),
        series(
            "plain average".into(),
            t,
            r.step_trace.iter().map(|s| s.3).collect(),
            Style::Line,
        ),
    ];
    [
        Chart {
            title: format!("{}: sine gain (10 deg/s)", r.name),
            x_label: "frequency, Hz".into(),
            y_label: "gain".into(),
            log_x: true,
            log_y: false,
            series: gain,
        },
        Chart {
            title: format!("{}: rate-table steps, bias removed", r.name),
            x_label: "t, s".into(),
            y_label: "rate z, deg/s".into(),
            log_x: false,
            log_y: false,
            series: step,
        },
    ]
}

/// Writes `allan_<name>.{png,svg}`, `angle_<name>.{png,svg}` and `tracking_<name>.{png,svg}`
/// under `dir`, and the overviews `allan_all.{png,svg}` and `angle_all.{png,svg}`.
pub fn write_plots(results: &[ScenarioResult], dir: &Path) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut all = Vec::new();
    let mut angles = Vec::new();
    for r in results {
        let c = allan_chart(r);
        let t = tracking_charts(r);
        let g = angle_chart(r);
        for ext in ["png", "svg"] {
            plot::write(&c, &dir.join(format!("allan_{}.{ext}", r.name)))?;
            plot::write(&g, &dir.join(format!("angle_{}.{ext}", r.name)))?;
            plot::write_grid(&t, 2, &dir.join(format!("tracking_{}.{ext}", r.name)))?;
        }
        all.push(c);
        angles.push(g);
    }
    if !all.is_empty() {
        for ext in ["png", "svg"] {
            plot::write_grid(&all, 2, &dir.join(format!("allan_all.{ext}")))?;
            plot::write_grid(&angles, 2, &dir.join(format!("angle_all.{ext}")))?;
        }
    }
    Ok(())
}

/// Degrees per second of a rate in rad/s (for callers printing traces).
pub fn deg_s(v: f64) -> f64 {
    v / DEG
}
