//! IEEE Std 952 graphical read-offs from an Allan-deviation curve, SI units:
//! - ARW `N`: the slope -1/2 line through the segment whose log-log slope is nearest -1/2,
//!   read at tau = 1 s: `N = sigma(tau) sqrt(tau)`.
//! - Bias instability `B = sigma_min / sqrt(2 ln2 / pi)` ([`units::BIAS_INSTABILITY_FLOOR`]).
//! - RRW `K`: the slope +1/2 line read at tau = 3 s: `K = sigma(tau) sqrt(3 / tau)`.
//!
//! A segment "shows" a slope when its local slope is within 0.15 of it. Where no segment
//! does, the term is an upper bound: every noise term adds to AVAR, so
//! `N <= min sigma_i sqrt(tau_i)`, `K <= min sigma_i sqrt(3 / tau_i)`, and a minimum at
//! either end of the curve only bounds B. Never NaN.

use super::deviation::DevPoint;
use super::fit::Estimate;
use super::AllanError;
use crate::estimation::units;

/// The three read-offs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Readoff {
    /// ARW, rad/sqrt(s).
    pub n: Estimate,
    /// Bias instability, rad/s.
    pub b: Estimate,
    /// RRW, rad/s/sqrt(s).
    pub k: Estimate,
}

const SLOPE_TOL: f64 = 0.15;

fn rel_halfwidth(p: &DevPoint) -> f64 {
    if p.deviation > 0.0 && p.ci_high >= p.ci_low {
        0.5 * (p.ci_high - p.ci_low) / p.deviation
    } else {
        0.0
    }
}

/// Line of slope `target` through segment (a, b), evaluated at `tau_read`.
fn line_at(a: &DevPoint, b: &DevPoint, target: f64, tau_read: f64) -> f64 {
    let tau_mid = (a.tau_s * b.tau_s).sqrt();
    let sig_mid = (a.deviation * b.deviation).sqrt();
    sig_mid * (tau_read / tau_mid).powf(target)
}

fn slope_term(pts: &[&DevPoint], target: f64, tau_read: f64) -> Estimate {
    let best = pts
        .windows(2)
        .map(|w| {
            let s = (w[1].deviation / w[0].deviation).ln() / (w[1].tau_s / w[0].tau_s).ln();
            ((s - target).abs(), w[0], w[1])
        })
        .min_by(|x, y| x.0.total_cmp(&y.0));
    match best {
        Some((err, a, b)) if err <= SLOPE_TOL => {
            let value = line_at(a, b, target, tau_read);
            let rel = 0.5 * (rel_halfwidth(a) + rel_halfwidth(b));
            Estimate::Estimate {
                value,
                sigma: value * rel,
            }
        }
        _ => {
            let bound = pts
                .iter()
                .map(|p| p.deviation * (tau_read / p.tau_s).powf(target))
                .fold(f64::INFINITY, f64::min);
            Estimate::UpperBound(bound)
        }
    }
}

/// IEEE 952 read-offs from an (overlapping) Allan-deviation curve sorted by tau.
pub fn ieee952_readoff(points: &[DevPoint]) -> Result<Readoff, AllanError> {
    let pts: Vec<&DevPoint> = points
        .iter()
        .filter(|p| p.deviation > 0.0 && p.deviation.is_finite() && p.tau_s > 0.0)
        .collect();
    if pts.len() < 2 {
        return Err(AllanError::FitPoints {
            got: pts.len(),
            need: 2,
        });
    }
    let n = slope_term(&pts, -0.5, 1.0);
    let k = slope_term(&pts, 0.5, 3.0);
    let (imin, pmin) = pts
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.deviation.total_cmp(&y.1.deviation))
        .map(|(i, p)| (i, *p))
        .ok_or(AllanError::FitPoints { got: 0, need: 2 })?;
    let bval = pmin.deviation / units::BIAS_INSTABILITY_FLOOR;
    let b = if imin == 0 || imin + 1 == pts.len() {
        Estimate::UpperBound(bval)
    } else {
        Estimate::Estimate {
            value: bval,
            sigma: bval * rel_halfwidth(pmin),
        }
    };
    Ok(Readoff { n, b, k })
}
