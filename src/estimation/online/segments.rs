//! [`SegmentedCovariance`]: Allan covariance of K channels over *contiguous runs* of 1 Hz
//! samples, so that a gap (motion, an invalid gyro) never splices two runs as if they
//! were adjacent.
//!
//! The open run feeds a [`StreamingCovariance`]. At a gap the run is closed: for every
//! cluster size m its raw sums `S_ij(m) = sum_k D^i_k D^j_k` and term count
//! `T(m) = M_run + 1 - 2m` (zero when the run is shorter than 2m) are added to the totals
//! of completed runs, and the accumulator restarts empty. The combined estimate is the
//! pooled one, every term of every run weighted equally:
//!
//! ```text
//! AVAR_ij(tau) = (sum_runs S_ij(m)) / (2 tau^2 sum_runs T(m)),   tau = m tau0
//! ```
//!
//! Equivalent degrees of freedom add over runs (runs are disjoint in time; for white and
//! random-walk noise their second differences are independent). They are kept per run from
//! the NIST SP 1065 simple formulas ([`edf_simple`]) for alpha = 0, -1, -2.
//!
//! Cost: one `StreamingCovariance::push` per sample (K second differences and K(K+1)/2
//! products per tau); closing a run costs O(taus K^2) and one clone of the empty template
//! (the only allocation, once per run, not per sample).

use crate::estimation::allan::{edf_simple, AllanError, StreamingCovariance};

/// The edf alphas kept: white FM (ARW), flicker FM (BI), random-walk FM (RRW).
pub(crate) const ALPHAS: [i32; 3] = [0, -1, -2];

/// Allan covariance accumulated over contiguous runs (see the module doc).
#[derive(Debug, Clone)]
pub struct SegmentedCovariance {
    channels: usize,
    tau0: f64,
    template: StreamingCovariance,
    current: StreamingCovariance,
    /// Per tau: packed upper triangle of completed-run sums.
    done_sums: Vec<Vec<f64>>,
    done_terms: Vec<usize>,
    done_edf: Vec<[f64; 3]>,
    /// Sample count of each completed run (the covariance of the estimates across tau,
    /// [`crate::estimation::allan::EstimatorCovariance`], needs the runs, not their sum).
    done_lengths: Vec<usize>,
    runs: usize,
    samples: usize,
}

#[inline]
fn packed(i: usize, j: usize, k: usize) -> usize {
    i * k - i * (i + 1) / 2 + j
}

fn run_edf(samples: usize, m: usize) -> [f64; 3] {
    let n_angle = samples + 1;
    if n_angle <= 2 * m + 1 {
        // One term or none: a single chi-square(1) at best.
        return if n_angle > 2 * m { [1.0; 3] } else { [0.0; 3] };
    }
    ALPHAS.map(|a| {
        edf_simple(n_angle, m, a)
            .ok()
            .filter(|v| v.is_finite())
            .map_or(0.0, |v| v.max(1.0))
    })
}

impl SegmentedCovariance {
    /// `channels` rate channels at period `tau0` s, cluster sizes `ms`.
    pub fn new(channels: usize, tau0: f64, ms: &[usize]) -> Result<Self, AllanError> {
        let template = StreamingCovariance::new(channels, tau0, ms)?;
        let n_tau = template.cluster_sizes().len();
        let tri = channels * (channels + 1) / 2;
        Ok(Self {
            channels,
            tau0,
            current: template.clone(),
            template,
            done_sums: vec![vec![0.0; tri]; n_tau],
            done_terms: vec![0; n_tau],
            done_edf: vec![[0.0; 3]; n_tau],
            done_lengths: Vec::new(),
            runs: 0,
            samples: 0,
        })
    }

    /// Cluster sizes, ascending.
    pub fn cluster_sizes(&self) -> &[usize] {
        self.template.cluster_sizes()
    }

    /// Samples accepted over all runs.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Runs so far (the open one counted once it holds a sample).
    pub fn runs(&self) -> usize {
        self.runs + usize::from(self.current.samples() > 0)
    }

    /// Sample count of every run, the open one last (when it holds a sample).
    pub fn run_lengths(&self) -> Vec<usize> {
        let open = self.current.samples();
        let mut v = self.done_lengths.clone();
        if open > 0 {
            v.push(open);
        }
        v
    }

    /// Append one sample per channel to the open run (rejected input changes nothing).
    pub fn push(&mut self, y: &[f64]) -> Result<(), AllanError> {
        self.current.push(y)?;
        self.samples += 1;
        Ok(())
    }

    /// Close the open run (a gap follows). A no-op when the run is empty.
    pub fn close_run(&mut self) {
        let n = self.current.samples();
        if n == 0 {
            return;
        }
        let k = self.channels;
        for (idx, &m) in self.template.cluster_sizes().iter().enumerate() {
            let Some(terms) = (n + 1).checked_sub(2 * m).filter(|&t| t > 0) else {
                continue;
            };
            let tau = m as f64 * self.tau0;
            let scale = 2.0 * tau * tau * terms as f64;
            for i in 0..k {
                for j in i..k {
                    if let Ok(Some(v)) = self.current.avar(idx, i, j) {
                        self.done_sums[idx][packed(i, j, k)] += v * scale;
                    }
                }
            }
            self.done_terms[idx] += terms;
            let e = run_edf(n, m);
            for (d, v) in self.done_edf[idx].iter_mut().zip(e) {
                *d += v;
            }
        }
        self.runs += 1;
        self.done_lengths.push(n);
        self.current.clone_from(&self.template);
    }

    fn current_terms(&self, m: usize) -> usize {
        (self.current.samples() + 1).saturating_sub(2 * m)
    }

    /// Total term count at the `idx`-th cluster size.
    pub fn terms(&self, idx: usize) -> usize {
        match self.template.cluster_sizes().get(idx) {
            Some(&m) => self.done_terms[idx] + self.current_terms(m),
            None => 0,
        }
    }

    /// Summed edf at the `idx`-th cluster size for noise exponent `alpha` (0, -1 or -2;
    /// anything else is treated as 0).
    pub fn edf(&self, idx: usize, alpha: i32) -> f64 {
        let Some(&m) = self.template.cluster_sizes().get(idx) else {
            return 0.0;
        };
        let a = ALPHAS.iter().position(|&x| x == alpha).unwrap_or(0);
        self.done_edf[idx][a] + run_edf(self.current.samples(), m)[a]
    }

    /// Pooled Allan covariance `AVAR_ij` at the `idx`-th cluster size (`None` before any
    /// term or for an index out of range).
    pub fn avar(&self, idx: usize, i: usize, j: usize) -> Option<f64> {
        let k = self.channels;
        let &m = self.template.cluster_sizes().get(idx)?;
        if i >= k || j >= k {
            return None;
        }
        let (a, b) = (i.min(j), i.max(j));
        let cur_terms = self.current_terms(m);
        let total = self.done_terms[idx] + cur_terms;
        if total == 0 {
            return None;
        }
        let tau = m as f64 * self.tau0;
        let mut sum = self.done_sums[idx][packed(a, b, k)];
        if cur_terms > 0 {
            let v = self.current.avar(idx, a, b).ok()??;
            sum += v * 2.0 * tau * tau * cur_terms as f64;
        }
        Some(sum / (2.0 * tau * tau * total as f64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// OAVAR by the definition, on one contiguous run: the independent reference.
    fn oavar_sum(y: &[f64], m: usize) -> (f64, usize) {
        let mut x = vec![0.0];
        for v in y {
            x.push(x.last().copied().unwrap_or(0.0) + v);
        }
        let mut s = 0.0;
        let mut t = 0;
        for k in 0..x.len().saturating_sub(2 * m) {
            let d = x[k + 2 * m] - 2.0 * x[k + m] + x[k];
            s += d * d;
            t += 1;
        }
        (s, t)
    }

    #[test]
    fn a_gap_pools_runs_instead_of_splicing_them() {
        // Run A: a ramp-free alternating pattern around 0; run B the same around 100.
        let a: Vec<f64> = (0..40)
            .map(|k| if k % 3 == 0 { 1.0 } else { -0.5 })
            .collect();
        let b: Vec<f64> = (0..30).map(|k| 100.0 + (k % 5) as f64 * 0.25).collect();
        let mut s = SegmentedCovariance::new(1, 1.0, &[1, 2, 4, 8]).unwrap();
        for v in &a {
            s.push(&[*v]).unwrap();
        }
        s.close_run();
        s.close_run(); // a second close is a no-op
        for v in &b {
            s.push(&[*v]).unwrap();
        }
        assert_eq!(s.runs(), 2);
        assert_eq!(s.samples(), 70);
        assert_eq!(s.run_lengths(), [40, 30]);
        for (idx, &m) in [1usize, 2, 4, 8].iter().enumerate() {
            let (sa, ta) = oavar_sum(&a, m);
            let (sb, tb) = oavar_sum(&b, m);
            let tau = m as f64;
            let pooled = (sa + sb) / (2.0 * tau * tau * (ta + tb) as f64);
            let got = s.avar(idx, 0, 0).unwrap();
            assert!((got - pooled).abs() <= 1e-12 * pooled.max(1e-300), "m={m}");
            assert_eq!(s.terms(idx), ta + tb);
            let spliced: Vec<f64> = a.iter().chain(&b).copied().collect();
            let (ss, ts) = oavar_sum(&spliced, m);
            let splice = ss / (2.0 * tau * tau * ts as f64);
            // The 100 rad/s step would dominate a spliced estimate.
            assert!(splice > 10.0 * pooled, "m={m}: {splice} vs {pooled}");
        }
    }
}
