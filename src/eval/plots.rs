//! The evaluation's charts (feature `plots`): error Allan deviations with the Riccati
//! prediction, angle error growth against its model, and tracking (sine gain, rate-table
//! steps), written by [`write_plots`] as PNG and SVG through [`crate::plot`].

use std::path::Path;

use super::scenario::ScenarioResult;
use super::{Est, EvalError};
use crate::estimation::units::DEG_PER_H;
use crate::plot::{self, Chart, Series, Style};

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
