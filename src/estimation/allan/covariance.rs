//! [`StreamingCovariance`]: overlapping Allan covariance of every pair of K rate channels
//! (Vaccaro & Zaki 2017, "Allan covariance"; `docs/MODELS.md`), streamed.
//!
//! With per-channel angle `x^i` (compensated integration, leading zero) and
//! `D^i_k(m) = x^i_{k+2m} - 2x^i_{k+m} + x^i_k`:
//!
//! `AVAR_ij(tau) = sum_k D^i_k D^j_k / (2 tau^2 (N - 2m))`, `rho_ij(tau) = AVAR_ij / (sigma_i sigma_j)`.
//!
//! At short tau (ARW region) `rho_ij` estimates the white-noise correlation rho_n, at long
//! tau (RRW region) the bias-drift correlation rho_b. The diagonal equals the
//! single-channel OADEV squared.
//!
//! Cost per update: K second differences and K(K+1)/2 compensated products per tau; memory
//! `K (2 m_max + 1)` angles plus `K(K+1)/2` sums per tau. For 16 gyros per axis, make one
//! instance per axis (136 pairs each).

use super::integrate::{diff2, Angle, KahanSum};
use super::AllanError;

/// Streaming Allan covariance matrix of K channels (see the module doc).
#[derive(Debug, Clone)]
pub struct StreamingCovariance {
    channels: usize,
    tau0: f64,
    ms: Vec<usize>,
    /// Ring of angle vectors, `ring_len` rows of `channels`.
    ring: Vec<Angle>,
    ring_len: usize,
    count: usize,
    x: Vec<Angle>,
    /// Per tau, the packed upper triangle (i <= j) of the cross sums.
    sums: Vec<Vec<KahanSum>>,
    d: Vec<f64>,
}

/// Index of (i, j), i <= j, in a packed upper triangle of order k.
#[inline]
fn packed(i: usize, j: usize, k: usize) -> usize {
    i * k - i * (i + 1) / 2 + j
}

impl StreamingCovariance {
    /// New engine for `channels` rate channels at period `tau0` s, cluster sizes `ms`.
    pub fn new(
        channels: usize,
        tau0: f64,
        ms: &[usize],
    ) -> Result<StreamingCovariance, AllanError> {
        if !(tau0.is_finite() && tau0 > 0.0) {
            return Err(AllanError::BadTau0(tau0));
        }
        if channels == 0 {
            return Err(AllanError::ChannelCount {
                expected: 1,
                got: 0,
            });
        }
        let mut ms = ms.to_vec();
        ms.sort_unstable();
        ms.dedup();
        if ms.first() == Some(&0) || ms.is_empty() {
            return Err(AllanError::BadGrid(
                "cluster sizes must be >= 1 and non-empty".into(),
            ));
        }
        let ring_len = 2 * ms.last().copied().unwrap_or(1) + 1;
        let tri = channels * (channels + 1) / 2;
        Ok(StreamingCovariance {
            channels,
            tau0,
            sums: vec![vec![KahanSum::default(); tri]; ms.len()],
            ms,
            ring: vec![Angle::default(); ring_len * channels],
            ring_len,
            count: 1,
            x: vec![Angle::default(); channels],
            d: vec![0.0; channels],
        })
    }

    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Cluster sizes, ascending.
    pub fn cluster_sizes(&self) -> &[usize] {
        &self.ms
    }

    /// Number of samples consumed per channel.
    pub fn samples(&self) -> usize {
        self.count - 1
    }

    /// Feed one rate sample per channel. A wrong length or a non-finite value is rejected
    /// and leaves the state untouched.
    pub fn push(&mut self, y: &[f64]) -> Result<(), AllanError> {
        let k = self.channels;
        if y.len() != k {
            return Err(AllanError::ChannelCount {
                expected: k,
                got: y.len(),
            });
        }
        if let Some((index, &value)) = y.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(AllanError::NonFinite { index, value });
        }
        let i = self.count;
        let row = (i % self.ring_len) * k;
        for (c, (x, &yc)) in self.x.iter_mut().zip(y).enumerate() {
            *x = x.add(self.tau0 * yc);
            self.ring[row + c] = *x;
        }
        self.count += 1;
        for (idx, &m) in self.ms.iter().enumerate() {
            if i < 2 * m {
                continue;
            }
            let r0 = ((i - 2 * m) % self.ring_len) * k;
            let r1 = ((i - m) % self.ring_len) * k;
            for c in 0..k {
                self.d[c] = diff2(self.ring[r0 + c], self.ring[r1 + c], self.x[c]);
            }
            let sums = &mut self.sums[idx];
            let mut p = 0;
            for a in 0..k {
                let da = self.d[a];
                for b in a..k {
                    sums[p].add(da * self.d[b]);
                    p += 1;
                }
            }
        }
        Ok(())
    }

    fn check(&self, i: usize, j: usize) -> Result<(usize, usize), AllanError> {
        for index in [i, j] {
            if index >= self.channels {
                return Err(AllanError::ChannelIndex {
                    index,
                    channels: self.channels,
                });
            }
        }
        Ok((i.min(j), i.max(j)))
    }

    /// Allan covariance `AVAR_ij` at the `idx`-th cluster size, `None` before any term.
    pub fn avar(&self, idx: usize, i: usize, j: usize) -> Result<Option<f64>, AllanError> {
        let (a, b) = self.check(i, j)?;
        let Some(&m) = self.ms.get(idx) else {
            return Ok(None);
        };
        let Some(terms) = self.count.checked_sub(2 * m).filter(|&t| t > 0) else {
            return Ok(None);
        };
        let tau = m as f64 * self.tau0;
        let s = self.sums[idx][packed(a, b, self.channels)].value();
        Ok(Some(s / (2.0 * tau * tau * terms as f64)))
    }

    /// Allan correlation `rho_ij = AVAR_ij / (sigma_i sigma_j)`; `None` before any term or
    /// when a channel has zero variance.
    pub fn correlation(&self, idx: usize, i: usize, j: usize) -> Result<Option<f64>, AllanError> {
        let (Some(cij), Some(cii), Some(cjj)) = (
            self.avar(idx, i, j)?,
            self.avar(idx, i, i)?,
            self.avar(idx, j, j)?,
        ) else {
            return Ok(None);
        };
        let den = (cii * cjj).sqrt();
        Ok((den > 0.0).then(|| cij / den))
    }

    /// Full K x K Allan covariance matrix (row-major) at the `idx`-th cluster size.
    pub fn matrix(&self, idx: usize) -> Option<Vec<f64>> {
        let k = self.channels;
        let mut out = vec![0.0; k * k];
        for i in 0..k {
            for j in i..k {
                let v = self.avar(idx, i, j).ok()??;
                out[i * k + j] = v;
                out[j * k + i] = v;
            }
        }
        Some(out)
    }
}
