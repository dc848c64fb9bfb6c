//! `vgyro analyze --config FILE [--json]`: the steady-state (Riccati) analysis of the
//! configured virtual gyro: gain, fused-rate error std, equivalent ARW and RRW (drift), the
//! -3 dB bandwidth and DC gain, and the improvement factors against the best single gyro,
//! the plain average and the optimal fixed combination (`vgyro::estimation::fusion::Analysis`).
//! A DC gain off 1 by more than 0.1 % is printed as a warning (and logged).

use std::path::PathBuf;

use anyhow::Context;
use vgyro::config::Config;
use vgyro::estimation::fusion::Analysis;
use vgyro::estimation::units::{DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
use vgyro::eval::report::g3;

/// Arguments of `vgyro analyze`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Config file with a [fusion] table.
    #[arg(long)]
    pub config: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn opt(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |x| format!("{}x", g3(x)))
}

/// The text report.
pub fn text(a: &Analysis) -> String {
    let gains: Vec<String> = a.gain_rate_row.iter().map(|g| format!("{g:.4e}")).collect();
    let i = &a.improvement;
    let mut s = format!(
        "virtual gyro, N = {n}, dt = {dt} s, q_omega = {q:.4e} (rad/s)^2/s\n\
         steady-state gain, rate row:  [{gains}]\n\
         fused-rate error std (white): {sw} deg/h ({swr:.3e} rad/s)\n\
         equivalent ARW:               {arw} deg/sqrt(h) output, {arwi} input-referred\n\
         equivalent RRW (drift):       {rrw} deg/h/sqrt(h) output, {rrwi} input-referred \
         (floor sqrt(1/(1' Q_b^-1 1)) = {fl})\n\
         P_omega,omega growth:         {gr:.4e} (rad/s)^2/s\n\
         -3 dB bandwidth:              {bw}\n\
         DC gain:                      {dc:.6}\n\
         improvement (drift, RRW):     {ds} vs best single gyro, {da} vs plain average, {dol} vs OLC\n\
         improvement (white, equal bandwidth): {ws}x vs best single gyro, {wa}x vs plain average, {wo}x vs OLC\n",
        n = a.n_gyros,
        dt = g3(a.dt_s),
        q = a.q_omega_rad2_per_s3,
        gains = gains.join(", "),
        sw = g3(a.rate_error_std_white_rad_per_s / DEG_PER_H),
        swr = a.rate_error_std_white_rad_per_s,
        arw = g3(a.arw_rad_per_sqrt_s / DEG_PER_SQRT_H),
        arwi = g3(a.arw_input_referred_rad_per_sqrt_s / DEG_PER_SQRT_H),
        rrw = g3(a.rrw_rad_per_s_per_sqrt_s / DEG_PER_H_PER_SQRT_H),
        rrwi = g3(a.rrw_input_referred_rad_per_s_per_sqrt_s / DEG_PER_H_PER_SQRT_H),
        fl = g3(a.drift_floor_rad2_per_s3.sqrt() / DEG_PER_H_PER_SQRT_H),
        gr = a.p_omega_growth_rad2_per_s3,
        bw = a
            .bandwidth_hz
            .map_or("above Nyquist".into(), |b| format!("{} Hz", g3(b))),
        dc = a.dc_gain,
        ds = opt(i.drift_vs_single),
        da = opt(i.drift_vs_average),
        dol = opt(i.drift_vs_olc),
        ws = g3(i.white_vs_single),
        wa = g3(i.white_vs_average),
        wo = g3(i.white_vs_olc),
    );
    if let Some(w) = &a.dc_gain_warning {
        s.push_str(&format!("WARNING: {w}\n"));
    }
    s
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(&args.config)?;
    let settings = cfg
        .fusion
        .as_ref()
        .with_context(|| format!("{}: needs a [fusion] table", args.config.display()))?;
    let rate_hz = cfg
        .simulator
        .as_ref()
        .map(|s| s.sample_rate_hz)
        .or(cfg.board.fallback_scale.map(|f| f.sample_rate_hz))
        .unwrap_or(cfg.board.nominal_rate_hz);
    let dt = 1.0 / rate_hz;
    // General mounting: the stacked filter, with its own bandwidth solve (as the daemon).
    let n = settings.noise.n();
    let mounting: Vec<_> = (0..n).map(|i| cfg.board.mounting_of(i)).collect();
    let stacked = match settings.kind {
        vgyro::daemon::estimators::FilterKind::Auto => mounting
            .iter()
            .any(|m| *m != vgyro::estimation::mounting::IDENTITY),
        vgyro::daemon::estimators::FilterKind::Aligned => false,
        vgyro::daemon::estimators::FilterKind::Stacked => true,
    };
    let q = match (stacked, settings.rate_model) {
        (true, vgyro::estimation::fusion::RateModel::BandwidthHz(f)) => {
            vgyro::estimation::fusion::StackedResponse::solve(&settings.noise, &mounting, f, dt)
        }
        _ => settings.rate_model.resolve(&settings.noise, dt),
    }
    .with_context(|| format!("{}: [fusion] rate model", args.config.display()))?;
    let stacked_response = stacked
        .then(|| {
            vgyro::estimation::fusion::StackedResponse::compute(&settings.noise, &mounting, q, dt)
        })
        .transpose()
        .with_context(|| format!("{}: stacked-filter analysis", args.config.display()))?;
    let a = Analysis::compute(&settings.noise, q, dt)
        .with_context(|| format!("{}: Riccati analysis", args.config.display()))?;
    if let Some(w) = &a.dc_gain_warning {
        tracing::warn!("{w}");
    }
    match (&stacked_response, args.json) {
        (None, true) => println!("{}", serde_json::to_string_pretty(&a)?),
        (None, false) => print!("{}", text(&a)),
        (Some(r), true) => println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "stacked": r, "aligned_model": a }))?
        ),
        (Some(r), false) => {
            let bw =
                |b: &Option<f64>| b.map_or("above Nyquist".into(), |b| format!("{} Hz", g3(b)));
            println!(
                "Stacked filter (general mounting), the one that runs: q_omega = {:.4e} \
                 (rad/s)^2/s, -3 dB bandwidth x {} / y {} / z {}, DC gain {:.6} / {:.6} / {:.6} \
                 (the bandwidth solve holds the slowest axis).\n\
                 The aligned model at that q_omega (noise figures; its bandwidth is not the \
                 stacked filter's):",
                r.q_omega_rad2_per_s3,
                bw(&r.bandwidth_hz[0]),
                bw(&r.bandwidth_hz[1]),
                bw(&r.bandwidth_hz[2]),
                r.dc_gain[0],
                r.dc_gain[1],
                r.dc_gain[2]
            );
            print!("{}", text(&a));
        }
    }
    Ok(())
}
