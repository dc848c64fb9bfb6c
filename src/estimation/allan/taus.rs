//! Tau grids: which cluster sizes `m` (tau = m tau0, s) a run evaluates.
//!
//! - `Octave`: m = 1, 2, 4, ... (Stable32 "octave").
//! - `Decade`: m = 1, 2, 4, 10, 20, 40, 100, ... (AllanTools "decade").
//! - `PerDecade(n)`: n log-spaced points per decade, rounded to unique integers.
//! - `All`: every m.
//! - `Explicit(taus)`: tau values in seconds, rounded to m = round(tau / tau0), sorted and
//!   deduplicated; a value outside 1..=max_m is an error naming it.
//!
//! Every grid is cut at `max_m`. Stable32's octave runs stop at m <= N/4 with N the number
//! of rate samples ([`stable32_max_m`]); statistics then drop points with too few terms
//! (see `AllanConfig::min_terms`).

use super::AllanError;

/// A tau grid (see the module doc).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TauGrid {
    /// m = 2^k.
    Octave,
    /// m = {1, 2, 4} x 10^k.
    Decade,
    /// `n` log-spaced unique integers per decade.
    PerDecade(usize),
    /// Every m from 1.
    All,
    /// Explicit tau values in seconds.
    Explicit(Vec<f64>),
}

/// Stable32's largest octave cluster size: `n_rate / 4`, with `n_rate` the number of rate
/// samples (angle points minus one). Checked against the reference tables.
pub fn stable32_max_m(n_rate: usize) -> usize {
    n_rate / 4
}

impl TauGrid {
    /// Cluster sizes of this grid, ascending and unique, each in `1..=max_m`.
    pub fn cluster_sizes(&self, tau0: f64, max_m: usize) -> Result<Vec<usize>, AllanError> {
        if !(tau0.is_finite() && tau0 > 0.0) {
            return Err(AllanError::BadTau0(tau0));
        }
        let mut ms: Vec<usize> = match self {
            TauGrid::Octave => {
                let mut v = Vec::new();
                let mut m = 1usize;
                while m <= max_m {
                    v.push(m);
                    m = match m.checked_mul(2) {
                        Some(next) => next,
                        None => break,
                    };
                }
                v
            }
            TauGrid::Decade => {
                let mut v = Vec::new();
                let mut dec = 1usize;
                'outer: loop {
                    for f in [1usize, 2, 4] {
                        match dec.checked_mul(f) {
                            Some(m) if m <= max_m => v.push(m),
                            _ => break 'outer,
                        }
                    }
                    dec = match dec.checked_mul(10) {
                        Some(d) => d,
                        None => break,
                    };
                }
                v
            }
            TauGrid::PerDecade(n) => {
                if *n == 0 {
                    return Err(AllanError::BadGrid("zero points per decade".into()));
                }
                let mut v = Vec::new();
                let mut k = 0usize;
                loop {
                    let m = 10f64.powf(k as f64 / *n as f64).round();
                    if m > max_m as f64 {
                        break;
                    }
                    v.push(m as usize);
                    k += 1;
                }
                v
            }
            TauGrid::All => (1..=max_m).collect(),
            TauGrid::Explicit(taus) => {
                let mut v = Vec::with_capacity(taus.len());
                for &tau in taus {
                    if !(tau.is_finite() && tau > 0.0) {
                        return Err(AllanError::BadTau(tau));
                    }
                    let m = (tau / tau0).round();
                    if m < 1.0 || m > max_m as f64 {
                        return Err(AllanError::TauOutOfRange {
                            tau_s: tau,
                            m: m as i64,
                            max_m,
                        });
                    }
                    v.push(m as usize);
                }
                v
            }
        };
        ms.sort_unstable();
        ms.dedup();
        Ok(ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn octave_and_decade_grids() {
        let g = TauGrid::Octave.cluster_sizes(1.0, 100).unwrap();
        assert_eq!(g, vec![1, 2, 4, 8, 16, 32, 64]);
        let d = TauGrid::Decade.cluster_sizes(1.0, 1000).unwrap();
        assert_eq!(d, vec![1, 2, 4, 10, 20, 40, 100, 200, 400, 1000]);
    }

    #[test]
    fn per_decade_is_unique_and_log_spaced() {
        let g = TauGrid::PerDecade(5).cluster_sizes(1.0, 100).unwrap();
        // 10^(k/5): 1, 1.58, 2.51, 3.98, 6.31, 10, 15.8, 25.1, 39.8, 63.1, 100
        assert_eq!(g, vec![1, 2, 3, 4, 6, 10, 16, 25, 40, 63, 100]);
        assert!(TauGrid::PerDecade(0).cluster_sizes(1.0, 10).is_err());
    }

    #[test]
    fn explicit_rounds_dedups_and_rejects() {
        let g = TauGrid::Explicit(vec![0.5, 0.26, 0.01, 0.011])
            .cluster_sizes(0.01, 100)
            .unwrap();
        assert_eq!(g, vec![1, 26, 50]);
        let err = TauGrid::Explicit(vec![5.0])
            .cluster_sizes(0.01, 100)
            .unwrap_err();
        assert_eq!(
            err,
            AllanError::TauOutOfRange {
                tau_s: 5.0,
                m: 500,
                max_m: 100
            }
        );
        assert!(err.to_string().contains("tau = 5 s"));
        assert!(TauGrid::Explicit(vec![0.001])
            .cluster_sizes(0.01, 100)
            .is_err());
    }

    #[test]
    fn stable32_octave_limit_matches_the_tables() {
        // PHASE.DAT: 1000 rate-equivalent points, octave tables stop at m = 128.
        assert_eq!(
            *TauGrid::Octave
                .cluster_sizes(1.0, stable32_max_m(1000))
                .unwrap()
                .last()
                .unwrap(),
            128
        );
        // OCXO: 19982 rate samples, OADEV octave stops at 4096.
        assert_eq!(
            *TauGrid::Octave
                .cluster_sizes(1.0, stable32_max_m(19982))
                .unwrap()
                .last()
                .unwrap(),
            4096
        );
    }
}
