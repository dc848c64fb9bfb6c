//! [`StreamingAllan`]: overlapping Allan (and optionally overlapping Hadamard) variance of
//! one rate channel, fed one sample at a time, for runs far too long to hold (10^8 samples).
//!
//! State: the compensated integrated angle (`x_0 = 0`, `x_k = x_{k-1} + tau0 y_k`), a ring
//! of the last `span * m_max + 1` angle points (span 2 for OADEV, 3 with OHDEV), and one
//! compensated sum of squared differences per tau. Each sample costs O(number of taus);
//! memory is O(m_max). The terms and their summation order equal the batch
//! [`compute`](super::compute) path, so the results agree to rounding (~1e-15 relative).
//!
//! `OAVAR(m) = sum_k (x_{k+2m} - 2x_{k+m} + x_k)^2 / (2 tau^2 (N - 2m))`, N angle points.

use super::confidence::confidence_bounds;
use super::deviation::{edf_for, DevPoint, Statistic};
use super::integrate::{diff2, diff3, Angle, KahanSum};
use super::AllanError;

/// Streaming OADEV/OHDEV of one channel (see the module doc).
#[derive(Debug, Clone)]
pub struct StreamingAllan {
    tau0: f64,
    ms: Vec<usize>,
    ring: Vec<Angle>,
    /// Number of angle points so far (including x_0).
    count: usize,
    x: Angle,
    avar: Vec<KahanSum>,
    hvar: Option<Vec<KahanSum>>,
}

impl StreamingAllan {
    /// New engine for cluster sizes `ms` (sorted and deduplicated here) at period `tau0` s.
    /// `hadamard` also accumulates OHDEV (ring grows from 2 m_max + 1 to 3 m_max + 1).
    pub fn new(tau0: f64, ms: &[usize], hadamard: bool) -> Result<StreamingAllan, AllanError> {
        if !(tau0.is_finite() && tau0 > 0.0) {
            return Err(AllanError::BadTau0(tau0));
        }
        let mut ms = ms.to_vec();
        ms.sort_unstable();
        ms.dedup();
        if ms.first() == Some(&0) || ms.is_empty() {
            return Err(AllanError::BadGrid(
                "cluster sizes must be >= 1 and non-empty".into(),
            ));
        }
        let m_max = *ms.last().unwrap_or(&1);
        let span = if hadamard { 3 } else { 2 };
        let len = span * m_max + 1;
        let mut ring = vec![Angle::default(); len];
        ring[0] = Angle::default();
        Ok(StreamingAllan {
            tau0,
            avar: vec![KahanSum::default(); ms.len()],
            hvar: hadamard.then(|| vec![KahanSum::default(); ms.len()]),
            ms,
            ring,
            count: 1,
            x: Angle::default(),
        })
    }

    /// Cluster sizes, ascending.
    pub fn cluster_sizes(&self) -> &[usize] {
        &self.ms
    }

    /// Number of rate samples consumed.
    pub fn samples(&self) -> usize {
        self.count - 1
    }

    /// Feed one rate sample. Non-finite samples are rejected and leave the state untouched.
    pub fn push(&mut self, y: f64) -> Result<(), AllanError> {
        if !y.is_finite() {
            return Err(AllanError::NonFinite {
                index: self.count - 1,
                value: y,
            });
        }
        self.x = self.x.add(self.tau0 * y);
        let len = self.ring.len();
        let i = self.count;
        self.ring[i % len] = self.x;
        self.count += 1;
        let at = |k: usize| self.ring[k % len];
        for (idx, &m) in self.ms.iter().enumerate() {
            if i >= 2 * m {
                let d = diff2(at(i - 2 * m), at(i - m), self.x);
                self.avar[idx].add(d * d);
            }
            if let Some(h) = self.hvar.as_mut() {
                if i >= 3 * m {
                    let d = diff3(at(i - 3 * m), at(i - 2 * m), at(i - m), self.x);
                    h[idx].add(d * d);
                }
            }
        }
        Ok(())
    }

    /// Feed a slice of rate samples (stops at the first non-finite one, with its error).
    pub fn push_slice(&mut self, ys: &[f64]) -> Result<(), AllanError> {
        ys.iter().try_for_each(|&y| self.push(y))
    }

    /// Overlapping Allan variance at the `idx`-th cluster size, with its term count.
    pub fn avar(&self, idx: usize) -> Option<(f64, usize)> {
        let m = *self.ms.get(idx)?;
        let terms = self.count.checked_sub(2 * m).filter(|&t| t > 0)?;
        let tau = m as f64 * self.tau0;
        Some((
            self.avar[idx].value() / (2.0 * tau * tau * terms as f64),
            terms,
        ))
    }

    /// Overlapping Hadamard variance at the `idx`-th cluster size (if enabled).
    pub fn hvar(&self, idx: usize) -> Option<(f64, usize)> {
        let m = *self.ms.get(idx)?;
        let h = self.hvar.as_ref()?;
        let terms = self.count.checked_sub(3 * m).filter(|&t| t > 0)?;
        let tau = m as f64 * self.tau0;
        Some((h[idx].value() / (6.0 * tau * tau * terms as f64), terms))
    }

    /// The OADEV (or OHDEV) curve so far, bounds from the Greenhall EDF for noise exponent
    /// `alpha` (streaming keeps no data for noise ID) at confidence `level`.
    pub fn curve(
        &self,
        stat: Statistic,
        alpha: i32,
        level: f64,
    ) -> Result<Vec<DevPoint>, AllanError> {
        let mut out = Vec::new();
        for (idx, &m) in self.ms.iter().enumerate() {
            let v = match stat {
                Statistic::Oadev => self.avar(idx),
                Statistic::Ohdev => self.hvar(idx),
                _ => return Err(AllanError::BadGrid(format!("{stat:?} is not streamed"))),
            };
            let Some((var, terms)) = v else { continue };
            let dev = var.sqrt();
            let edf = edf_for(stat, alpha, m, self.count)?;
            let (ci_low, ci_high) = confidence_bounds(dev, edf, level)?;
            out.push(DevPoint {
                tau_s: m as f64 * self.tau0,
                m,
                deviation: dev,
                n_terms: terms,
                alpha,
                edf,
                ci_low,
                ci_high,
            });
        }
        Ok(out)
    }
}
