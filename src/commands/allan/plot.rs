//! The Allan plot of `vgyro allan --plot` (feature `plots`): each channel's deviation
//! with its confidence interval as error bars, and with `--deviation oadev|adev` the
//! fitted noise model (its terms dashed, the sum solid) and the IEEE 952 read-offs.

use std::path::Path;

use vgyro::estimation::allan::{Estimate, NoiseFit};
use vgyro::estimation::units;
use vgyro::plot::{Chart, Series, Style};

use super::analysis::ChannelResult;
use super::input::Channels;

/// tau values for model curves: 40 per decade across the data.
fn model_taus(r: &ChannelResult) -> Vec<f64> {
    let (Some(a), Some(b)) = (r.points.first(), r.points.last()) else {
        return Vec::new();
    };
    let (l0, l1) = (a.tau_s.log10(), b.tau_s.log10());
    let n = ((l1 - l0) * 40.0).ceil().max(1.0) as usize;
    (0..=n)
        .map(|i| 10f64.powf(l0 + (l1 - l0) * i as f64 / n as f64))
        .collect()
}

/// The OADEV model `sigma(tau)` of a fit: terms selected by `mask` over (Q, N, B, K, R).
fn model(fit: &NoiseFit, taus: &[f64], mask: [bool; 5]) -> Vec<f64> {
    let c = fit.coeffs;
    let k2 = 2.0 * std::f64::consts::LN_2 / std::f64::consts::PI;
    taus.iter()
        .map(|&t| {
            let terms = [
                3.0 * c[0] / (t * t),
                c[1] / t,
                k2 * c[2],
                c[3] * t / 3.0,
                c[4] * t * t / 2.0,
            ];
            terms
                .iter()
                .zip(mask)
                .filter(|(_, m)| *m)
                .map(|(v, _)| v)
                .sum::<f64>()
                .sqrt()
        })
        .collect()
}

fn series(label: &str, x: Vec<f64>, y: Vec<f64>, style: Style) -> Series {
    Series {
        label: label.into(),
        x,
        y,
        y_low: None,
        y_high: None,
        style,
    }
}

/// IEEE 952 read-off points that were measured (not bounds): (tau, sigma).
fn readoff_points(r: &ChannelResult) -> (Vec<f64>, Vec<f64>) {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let Some(ro) = &r.readoff else {
        return (x, y);
    };
    if let Estimate::Estimate { value, .. } = ro.n {
        x.push(1.0);
        y.push(value);
    }
    if let Estimate::Estimate { value, .. } = ro.b {
        if let Some(p) = r
            .fit_points
            .iter()
            .min_by(|a, b| a.deviation.total_cmp(&b.deviation))
        {
            x.push(p.tau_s);
            y.push(value * units::BIAS_INSTABILITY_FLOOR);
        }
    }
    if let Estimate::Estimate { value, .. } = ro.k {
        x.push(3.0);
        y.push(value);
    }
    (x, y)
}

/// One chart of the given channels. `with_fit`: draw fitted model curves (OADEV only).
pub fn chart(
    title: &str,
    statistic: &str,
    unit: &str,
    results: &[&ChannelResult],
    with_fit: bool,
) -> Chart {
    let mut s = Vec::new();
    let single = results.len() == 1;
    for r in results {
        s.push(Series {
            label: r.name.clone(),
            x: r.points.iter().map(|p| p.tau_s).collect(),
            y: r.points.iter().map(|p| p.deviation).collect(),
            y_low: Some(r.points.iter().map(|p| p.ci_low).collect()),
            y_high: Some(r.points.iter().map(|p| p.ci_high).collect()),
            style: Style::LineMarkers,
        });
        let Some(fit) = r.fit.as_ref().filter(|_| with_fit) else {
            continue;
        };
        let taus = model_taus(r);
        if single {
            let terms = [
                (
                    "quantization  sqrt(3) Q/tau",
                    [true, false, false, false, false],
                ),
                ("ARW  N/sqrt(tau)", [false, true, false, false, false]),
                ("bias instability", [false, false, true, false, false]),
                ("RRW  K sqrt(tau/3)", [false, false, false, true, false]),
            ];
            for (label, mask) in terms {
                if fit.coeffs.iter().zip(mask).any(|(c, m)| m && *c > 0.0) {
                    s.push(series(
                        label,
                        taus.clone(),
                        model(fit, &taus, mask),
                        Style::Dashed,
                    ));
                }
            }
            s.push(series(
                "fitted model",
                taus.clone(),
                model(fit, &taus, [true; 5]),
                Style::Dashed,
            ));
            let (x, y) = readoff_points(r);
            s.push(series("IEEE 952 read-offs", x, y, Style::Markers));
        } else {
            s.push(series(
                "",
                taus.clone(),
                model(fit, &taus, [true; 5]),
                Style::Dashed,
            ));
            let (x, y) = readoff_points(r);
            s.push(series("", x, y, Style::Markers));
        }
    }
    let note = if with_fit && !single {
        " (dashed: fit, dots: IEEE 952 read-offs)"
    } else {
        ""
    };
    Chart {
        title: format!("{title}{note}"),
        x_label: "tau [s]".into(),
        y_label: format!("{} [{unit}]", statistic.to_uppercase()),
        log_x: true,
        log_y: true,
        series: s,
    }
}

/// Writes the plot: one chart, or one panel per axis.
pub fn write_plot(
    path: &Path,
    ch: &Channels,
    results: &[ChannelResult],
    statistic: &str,
    with_fit: bool,
    per_axis: bool,
) -> Result<(), vgyro::plot::PlotError> {
    let unit = "rad/s";
    if per_axis {
        let mut axes: Vec<&String> = Vec::new();
        for a in &ch.axis {
            if !axes.contains(&a) {
                axes.push(a);
            }
        }
        let charts: Vec<Chart> = axes
            .iter()
            .map(|a| {
                let rs: Vec<&ChannelResult> = results
                    .iter()
                    .zip(&ch.axis)
                    .filter(|(_, ax)| ax == a)
                    .map(|(r, _)| r)
                    .collect();
                chart(&format!("axis {a}"), statistic, unit, &rs, with_fit)
            })
            .collect();
        vgyro::plot::write_grid(&charts, charts.len().min(3), path)
    } else {
        let rs: Vec<&ChannelResult> = results.iter().collect();
        vgyro::plot::write(
            &chart("Allan deviation", statistic, unit, &rs, with_fit),
            path,
        )
    }
}
