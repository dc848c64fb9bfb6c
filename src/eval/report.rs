//! Reports of the benchmark: markdown tables per scenario (read-offs, angle error growth,
//! consistency); the charts are in `plots` (feature `plots`).
//! Units: deg/sqrt(h), deg/h, deg/h/sqrt(h), deg/s, Hz, as named in each header.

use std::fmt::Write as _;

use super::angle::AnglePoint;
use super::claim::SeedClaim;
use super::scenario::ScenarioResult;
use crate::estimation::allan::{chi2_quantile, Estimate};
use crate::estimation::units::{DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};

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

/// Degrees per second of a rate in rad/s (for callers printing traces).
pub fn deg_s(v: f64) -> f64 {
    v / DEG
}
