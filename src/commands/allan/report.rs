//! File outputs of `vgyro allan`: the noise report (`--report FILE.toml`, a `[fusion]`
//! table the config accepts as `noise_report`); the plot (`--plot`) is in `plot.rs`.
//!
//! Report values per gyro are the means over its axes of the OADEV fit, in datasheet
//! units (deg/sqrt(h), deg/h, deg/h/sqrt(h)); a mean that includes an upper bound is an
//! upper bound and is still written (as the bound), with a comment. The config takes the
//! white/drift correlation either as a scalar (`rho_n`/`rho_b`) or as a matrix
//! (`r_corr`/`q_corr`), not both, so `[fusion]` carries the full matrices and the mean
//! pairwise values go to a `[report]` table (ignored by the config) and a comment.

use std::fmt::Write as _;
use vgyro::estimation::allan::{Estimate, NoiseFit};

use super::analysis::{ChannelResult, Correlations};
use super::input::Channels;

/// Mean over the axes of one gyro: (value, any upper bound).
fn mean_of(items: &[Estimate]) -> (f64, bool) {
    let n = items.len().max(1) as f64;
    let v = items.iter().map(Estimate::value).sum::<f64>() / n;
    let bound = items.iter().any(|e| matches!(e, Estimate::UpperBound(_)));
    (v, bound)
}

fn toml_f64(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        "0.0".into()
    }
}

fn toml_array(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| toml_f64(*x)).collect();
    format!("[{}]", items.join(", "))
}

fn toml_matrix(m: &[f64], n: usize) -> String {
    let rows: Vec<String> = (0..n).map(|i| toml_array(&m[i * n..(i + 1) * n])).collect();
    format!("[\n  {},\n]", rows.join(",\n  "))
}

/// The report text. `sources` names the input files.
pub fn report_toml(
    sources: &str,
    ch: &Channels,
    results: &[ChannelResult],
    corr: Option<&Correlations>,
) -> Result<String, String> {
    let mut gyros: Vec<usize> = ch.gyro.clone();
    gyros.sort_unstable();
    gyros.dedup();
    let n = gyros.len();
    let mut arw = Vec::new();
    let mut bi = Vec::new();
    let mut rrw = Vec::new();
    let mut o = String::new();
    let rows = results.iter().map(|r| r.samples).min().unwrap_or(0);
    let _ = writeln!(
        o,
        "# vgyro noise report, written by `vgyro allan --report`."
    );
    let _ = writeln!(o, "# source: {sources}");
    let _ = writeln!(
        o,
        "# data: {rows} samples per channel at {:.6} Hz ({:.1} s), {n} gyro(s), {} channel(s)",
        1.0 / ch.tau0,
        rows as f64 * ch.tau0,
        results.len()
    );
    let _ = writeln!(
        o,
        "# values: OADEV noise-model fit, per gyro the mean over its axes; 'upper bound' means"
    );
    let _ = writeln!(
        o,
        "# the data cannot show the term and the value written is the bound."
    );
    for g in &gyros {
        let fits: Vec<(&str, &NoiseFit)> = results
            .iter()
            .zip(&ch.gyro)
            .filter(|(_, cg)| *cg == g)
            .filter_map(|(r, _)| r.fit.as_ref().map(|f| (r.name.as_str(), f)))
            .collect();
        if fits.is_empty() {
            return Err(format!("gyro {g}: no channel has a noise fit"));
        }
        let terms = |f: &dyn Fn(&NoiseFit) -> Estimate| -> Vec<Estimate> {
            fits.iter().map(|(_, fit)| f(fit)).collect()
        };
        let a = mean_of(&terms(&|f| f.params.arw_deg_per_sqrt_h()));
        let b = mean_of(&terms(&|f| f.params.bias_instability_deg_per_h()));
        let k = mean_of(&terms(&|f| f.params.rrw_deg_per_h_per_sqrt_h()));
        let flag = |(v, bound): (f64, bool)| {
            format!("{:.5}{}", v, if bound { " (upper bound)" } else { "" })
        };
        let names: Vec<&str> = fits.iter().map(|(n, _)| *n).collect();
        let _ = writeln!(
            o,
            "# gyro {g} ({}): ARW {} deg/sqrt(h), bias instability {} deg/h, RRW {} deg/h/sqrt(h)",
            names.join(", "),
            flag(a),
            flag(b),
            flag(k)
        );
        arw.push(a);
        bi.push(b);
        rrw.push(k);
    }
    let ident: Vec<f64> = (0..n * n)
        .map(|i| if i / n == i % n { 1.0 } else { 0.0 })
        .collect();
    let (r_corr, q_corr, rho_n, rho_b) = match corr {
        Some(c) => {
            let _ = writeln!(
                o,
                "# correlations: Allan correlation between gyros at tau = {} s (r_corr, white) and \
                 tau = {} s (q_corr, drift), averaged over axes, {} common samples",
                c.tau_white_s, c.tau_drift_s, c.rows
            );
            (
                c.r_corr.clone(),
                c.q_corr.clone(),
                Correlations::mean_off_diagonal(&c.r_corr, n),
                Correlations::mean_off_diagonal(&c.q_corr, n),
            )
        }
        None => (ident.clone(), ident, 0.0, 0.0),
    };
    let _ = writeln!(
        o,
        "# mean pairwise correlations: rho_n = {rho_n:.4}, rho_b = {rho_b:.4} (also in [report];"
    );
    let _ = writeln!(
        o,
        "# [fusion] takes either rho_n/rho_b or the r_corr/q_corr matrices, so only the matrices)"
    );
    o.push_str("\n[fusion]\n");
    let vals = |v: &[(f64, bool)]| toml_array(&v.iter().map(|x| x.0).collect::<Vec<_>>());
    let _ = writeln!(o, "arw_deg_per_sqrt_h = {}", vals(&arw));
    let _ = writeln!(o, "bias_instability_deg_per_h = {}", vals(&bi));
    if rrw.iter().any(|x| x.1) {
        let _ = writeln!(
            o,
            "# RRW of gyro(s) {:?} is only an upper bound (record longer to measure it)",
            gyros
                .iter()
                .zip(&rrw)
                .filter(|(_, x)| x.1)
                .map(|(g, _)| *g)
                .collect::<Vec<_>>()
        );
    }
    let _ = writeln!(o, "rrw_deg_per_h_per_sqrt_h = {}", vals(&rrw));
    let _ = writeln!(o, "r_corr = {}", toml_matrix(&r_corr, n));
    let _ = writeln!(o, "q_corr = {}", toml_matrix(&q_corr, n));
    o.push_str("\n[report]\n");
    let _ = writeln!(o, "rho_n = {}", toml_f64(rho_n));
    let _ = writeln!(o, "rho_b = {}", toml_f64(rho_b));
    let _ = writeln!(o, "samples = {rows}");
    let _ = writeln!(o, "sample_rate_hz = {}", toml_f64(1.0 / ch.tau0));
    let _ = writeln!(o, "duration_s = {}", toml_f64(rows as f64 * ch.tau0));
    let bools = |v: &[(f64, bool)]| {
        let s: Vec<&str> = v
            .iter()
            .map(|x| if x.1 { "true" } else { "false" })
            .collect();
        format!("[{}]", s.join(", "))
    };
    let _ = writeln!(o, "arw_upper_bound = {}", bools(&arw));
    let _ = writeln!(o, "bias_instability_upper_bound = {}", bools(&bi));
    let _ = writeln!(o, "rrw_upper_bound = {}", bools(&rrw));
    Ok(o)
}
