//! The allocation-free Kalman core shared by the aligned (`kalman.rs`) and stacked
//! (`stacked.rs`) virtual-gyro filters.
//!
//! Model (F = I, so `x_{k+1} = x_k + w_k`): states are gyro biases and the body rate.
//! Measurements come in *groups*: the channels of one group (one sensor axis across all
//! gyros) have cross-correlated white noise with intensity `R` (n_g x n_g, rad^2/s), so
//! `R_d = R / dt`; different groups are independent.
//!
//! Update by whitening (exact): with the Cholesky factor `R_v = L L'` of the valid channels'
//! sub-matrix, `z' = L^-1 z`, `H' = L^-1 H` has noise covariance `I / dt`, so the rows of `z'`
//! are independent and processed as sequential scalar updates, which are then exact. `L^-1`
//! is computed at construction for the all-valid mask and recomputed (in preallocated
//! buffers) only when a group's validity mask changes; the `1/T_s` factor is applied as the
//! scalar measurement variance.
//!
//! Two periods: `dt` (from the board's timestamps, per step) drives the time update
//! `Q_d = dt * Q`; the measurement noise uses the fixed sample period `T_s` of the sensors,
//! `R_d = R / T_s`, because one sample's white noise is set by the sensor's output rate and
//! does not shrink when packets are lost. With no loss `dt = T_s` and this is the notes'
//! model; across a gap, `step(gap + T_s)` equals `predict(gap)` then `step(T_s)`. Whitened row r of a group
//! touches the biases of the first r+1 valid gyros and the omega states, so `a = P h` costs
//! `n * nnz(h)`.
//!
//! Scalar update with `a = P h`, `s = h'a + r`, `k = a / s`, `x += k (z - h'x)`:
//! - `UpdateForm::Joseph`: `P = (I - k h') P (I - k h')' + r k k'` (first-order insensitive to
//!   gain round-off; as `B - c k' + r k k'`, `B = P - k a'`, `c = B h`, with B's entries
//!   formed where they are used and never stored: ~n^2 per scalar; used by the small
//!   aligned filter);
//! - `UpdateForm::Symmetric`: `P -= a k'`, used by the 51-state stacked filter for speed.
//!   The m scalar updates of one group are *deferred*: `P_0` (the covariance before the
//!   group) stays fixed while the group runs, and with `P_r = P_0 - sum_{q<=r} a_q k_q'`,
//!   `a_r = P_{r-1} h_r = P_0 h_r - sum_{q<r} a_q (k_q' h_r)` (exact, `m (n + nnz)` per row
//!   instead of n^2). After the group, `P_ij -= sum_q a_q[i] k_q[j]` (q in the same order
//!   as the sequential updates) is applied to the upper triangle only, in register blocks
//!   of 16, 4 and 1 columns, and mirrored, so P is exactly symmetric after every group. The
//!   whitened noise variance is `1/T_s`, so `s >= 1/T_s` never approaches zero.
//!   On x86-64 CPUs with AVX the two deferred kernels run an AVX-compiled copy of the same
//!   code (detected once at construction): AVX without FMA rounds each product and
//!   difference exactly as SSE2 does, so the results are bit-identical, only wider.
//!
//! Nothing here allocates after construction.
//!
//! Why hand-written and not nalgebra: the state count (N + 1 or 3N + 3) and the valid
//! channels are known only at run time, and the sequential whitened updates touch only the
//! `nnz` non-zero entries of each row. Beside a dense Kalman filter on nalgebra's
//! fixed-size types with the same model (`P += Q_d`, `S = H P H' + R_d`, `Cholesky`,
//! Joseph form; `bench/benches/pipeline.rs`, `DenseKf`, one const-generic filter per size;
//! an invalid channel is masked there by zeroing its row of H, its innovation and its
//! cross-covariances in R, so the dense filter does the full-size work), `cargo bench -p
//! vgyro-bench --bench pipeline -- nalgebra`, release build of 4c083c0 plus this change,
//! 2026-12-24, 2-core AMD EPYC VM under load ~4.5 from another build, median of 5 runs per
//! figure, the range over three runs, ns per step:
//!
//! | step | this core | nalgebra dense, fixed size |
//! | --- | --- | --- |
//! | one aligned axis, N = 3 (4 states, 3 channels) | 149-157 | 155-173 |
//! | ... channel 0 invalid | 101-103 | 156-164 |
//! | one aligned axis, N = 8 (9 states, 8 channels) | 881-942 | 1071-1106 |
//! | ... channel 0 invalid | 782-917 | 1097-1110 |
//! | one aligned axis, N = 16 (17 states, 16 channels) | 4658-4817 | 7886-8280 |
//! | ... channel 0 invalid | 4369-4428 | 8199-8618 |
//! | stacked, N = 16 (51 states, 48 channels, symmetric) | 12.4-13.3 us | 158-175 us |
//!
//! This core is as fast as nalgebra's or faster at every size, 1.5x with a channel masked
//! at N = 3, 1.7-1.9x at N = 16 and 12x stacked, and it is one kernel for every N and
//! every mask where nalgebra's would be one compiled filter per N: it stays.

use super::error::{FusionError, StepError};
use super::matrix::{cholesky_in_place, lower_inverse_in_place};

/// Covariance-update form of the scalar measurement update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateForm {
    Joseph,
    Symmetric,
}

/// Initial state uncertainty of a filter (state starts at zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterInit {
    /// Standard deviation of each gyro's turn-on bias, rad/s.
    pub bias_std: f64,
    /// Standard deviation of the initial body rate, rad/s.
    pub rate_std: f64,
}

impl Default for FilterInit {
    /// 1 deg/s turn-on bias, 10 deg/s initial rate.
    fn default() -> Self {
        Self {
            bias_std: crate::estimation::units::DEG,
            rate_std: 10.0 * crate::estimation::units::DEG,
        }
    }
}

impl FilterInit {
    pub(crate) fn validate(&self) -> Result<(), FusionError> {
        for (param, value) in [
            ("init.bias_std", self.bias_std),
            ("init.rate_std", self.rate_std),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FusionError::NotPositive { param, value });
            }
        }
        Ok(())
    }
}

/// One group of cross-correlated channels (one per gyro), with its whitening cache.
#[derive(Debug, Clone)]
pub(crate) struct Group {
    ng: usize,
    /// State index of gyro g's bias in this group.
    bias_idx: Vec<usize>,
    /// Coefficients of the omega states in gyro g's channel (first `n_om` used).
    omega_coef: Vec<[f64; 3]>,
    /// Continuous white-noise intensity R (ng x ng, row-major).
    r: Vec<f64>,
    cached_mask: u32,
    m: usize,
    valid_idx: Vec<usize>,
    /// L^-1 of the valid sub-matrix, m x m (stride m).
    linv: Vec<f64>,
    /// Whitened omega coefficients per whitened row.
    w_om: Vec<[f64; 3]>,
    /// Raw valid measurements of the current sample.
    zraw: Vec<f64>,
}

impl Group {
    pub(crate) fn new(bias_idx: Vec<usize>, omega_coef: Vec<[f64; 3]>, r: &[f64]) -> Self {
        let ng = bias_idx.len();
        let mut g = Self {
            ng,
            bias_idx,
            omega_coef,
            r: r.to_vec(),
            cached_mask: 0,
            m: 0,
            valid_idx: vec![0; ng],
            linv: vec![0.0; ng * ng],
            w_om: vec![[0.0; 3]; ng],
            zraw: vec![0.0; ng],
        };
        g.whiten((1u32 << ng) - 1);
        g
    }

    /// Recomputes the whitening for `mask` (bit g = channel g valid). Allocation-free.
    fn whiten(&mut self, mask: u32) {
        let mut m = 0;
        for g in 0..self.ng {
            if mask & (1 << g) != 0 {
                self.valid_idx[m] = g;
                m += 1;
            }
        }
        for i in 0..m {
            for j in 0..m {
                self.linv[i * m + j] = self.r[self.valid_idx[i] * self.ng + self.valid_idx[j]];
            }
        }
        // Principal sub-matrices of a positive-definite R are positive definite, which
        // `ArrayNoise` guarantees; a failure would leave the group unusable, so fall back
        // to "no valid channel" rather than feed garbage.
        if !cholesky_in_place(&mut self.linv[..m * m], m) {
            m = 0;
        }
        lower_inverse_in_place(&mut self.linv[..m * m], m);
        for r in 0..m {
            let mut w = [0.0; 3];
            for j in 0..=r {
                let l = self.linv[r * m + j];
                let c = self.omega_coef[self.valid_idx[j]];
                for (wc, cc) in w.iter_mut().zip(c) {
                    *wc += l * cc;
                }
            }
            self.w_om[r] = w;
        }
        self.m = m;
        self.cached_mask = mask;
    }
}

/// State, covariance and scratch of one filter.
#[derive(Debug, Clone)]
pub(crate) struct Core {
    pub(crate) n: usize,
    pub(crate) n_om: usize,
    pub(crate) om0: usize,
    pub(crate) x: Vec<f64>,
    pub(crate) p: Vec<f64>,
    a: Vec<f64>,
    k: Vec<f64>,
    c: Vec<f64>,
    hidx: Vec<usize>,
    hval: Vec<f64>,
    /// Deferred form: `a_q` of the group's rows, row q at `q * n` (ng_max x n).
    ab: Vec<f64>,
    /// Deferred form: `k_q = a_q / s_q`, same layout as `ab`.
    kb: Vec<f64>,
    /// Deferred form: `k_q' h` of the current row for each earlier row q (ng_max).
    cq: Vec<f64>,
    pub(crate) groups: Vec<Group>,
    /// dt * q_b is added to each group's bias block per predict.
    q_b: Vec<f64>,
    q_omega: f64,
    /// 1 / T_s: whitened measurement variance.
    r_var: f64,
    form: UpdateForm,
    /// The CPU has AVX: the deferred kernels run their AVX copies.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    avx: bool,
}

/// Checks the sample period `T_s` (s).
pub(crate) fn check_sample_period(t_s: f64) -> Result<(), FusionError> {
    if t_s.is_finite() && t_s > 0.0 {
        Ok(())
    } else {
        Err(FusionError::NotPositive {
            param: "sample_period",
            value: t_s,
        })
    }
}

impl Core {
    /// Copies `x` and `P` from a filter of the same dimension.
    pub(crate) fn take_state_of(&mut self, other: &Core) -> Result<(), super::FusionError> {
        if other.x.len() != self.x.len() || other.p.len() != self.p.len() {
            return Err(super::FusionError::Length {
                param: "state",
                expected: self.x.len(),
                got: other.x.len(),
            });
        }
        self.x.copy_from_slice(&other.x);
        self.p.copy_from_slice(&other.p);
        Ok(())
    }

    /// `n` states of which the last `n_om` are the body rate; `q_b` is ng x ng;
    /// `sample_period` = T_s (validated by the caller).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        n: usize,
        n_om: usize,
        groups: Vec<Group>,
        q_b: &[f64],
        q_omega: f64,
        sample_period: f64,
        init: &FilterInit,
        form: UpdateForm,
    ) -> Self {
        let ng_max = groups.iter().map(|g| g.ng).max().unwrap_or(0);
        let mut p = vec![0.0; n * n];
        for i in 0..n {
            let std = if i >= n - n_om {
                init.rate_std
            } else {
                init.bias_std
            };
            p[i * n + i] = std * std;
        }
        Self {
            n,
            n_om,
            om0: n - n_om,
            x: vec![0.0; n],
            p,
            a: vec![0.0; n],
            k: vec![0.0; n],
            c: vec![0.0; n],
            hidx: vec![0; ng_max + 3],
            hval: vec![0.0; ng_max + 3],
            ab: if form == UpdateForm::Symmetric {
                vec![0.0; ng_max * n]
            } else {
                Vec::new()
            },
            kb: if form == UpdateForm::Symmetric {
                vec![0.0; ng_max * n]
            } else {
                Vec::new()
            },
            cq: vec![0.0; ng_max],
            groups,
            q_b: q_b.to_vec(),
            q_omega,
            r_var: 1.0 / sample_period,
            form,
            avx: avx_available(),
        }
    }

    /// `P += dt * blockdiag(Q_b per group, q_omega I)`; x unchanged (F = I).
    pub(crate) fn predict(&mut self, dt: f64) -> Result<(), StepError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::Dt { dt });
        }
        let n = self.n;
        for g in &self.groups {
            let ng = g.ng;
            for i in 0..ng {
                let bi = g.bias_idx[i];
                for j in 0..ng {
                    self.p[bi * n + g.bias_idx[j]] += dt * self.q_b[i * ng + j];
                }
            }
        }
        for c in 0..self.n_om {
            let o = self.om0 + c;
            self.p[o * n + o] += dt * self.q_omega;
        }
        Ok(())
    }

    /// Measurement update of group `gi` with channel values `z(g)`; channel g is used only
    /// when bit g of `mask` is set and `z(g)` is finite. Returns the number of channels used.
    pub(crate) fn update_group<F: Fn(usize) -> f64>(
        &mut self,
        gi: usize,
        mask: u32,
        z: F,
    ) -> usize {
        let ng = self.groups[gi].ng;
        let mut eff = 0u32;
        for g in 0..ng {
            let v = z(g);
            if mask & (1 << g) != 0 && v.is_finite() {
                eff |= 1 << g;
            }
            self.groups[gi].zraw[g] = v;
        }
        if eff != self.groups[gi].cached_mask {
            self.groups[gi].whiten(eff);
        }
        let m = self.groups[gi].m;
        let r_var = self.r_var;
        for r in 0..m {
            let (nnz, zr) = self.whitened_row(gi, r);
            match self.form {
                UpdateForm::Joseph => self.scalar_update(nnz, zr, r_var),
                UpdateForm::Symmetric => self.deferred_scalar(r, nnz, zr, r_var),
            }
        }
        if self.form == UpdateForm::Symmetric {
            self.apply_deferred(m);
        }
        m
    }

    /// Builds the whitened row r of group `gi` (sparse, into `hidx`/`hval`); returns its
    /// number of entries and the whitened measurement `z'_r`.
    fn whitened_row(&mut self, gi: usize, r: usize) -> (usize, f64) {
        let grp = &self.groups[gi];
        let m = grp.m;
        let mut zr = 0.0;
        let mut nnz = 0;
        let lrow = &grp.linv[r * m..r * m + r + 1];
        for ((l, &g), (hi, hv)) in lrow
            .iter()
            .zip(&grp.valid_idx[..=r])
            .zip(self.hidx.iter_mut().zip(self.hval.iter_mut()))
        {
            zr += l * grp.zraw[g];
            *hi = grp.bias_idx[g];
            *hv = *l;
            nnz += 1;
        }
        for c in 0..self.n_om {
            self.hidx[nnz] = self.om0 + c;
            self.hval[nnz] = grp.w_om[r][c];
            nnz += 1;
        }
        (nnz, zr)
    }

    /// Row r of a deferred group (`deferred_row`); `P` itself is not touched.
    fn deferred_scalar(&mut self, row: usize, nnz: usize, z: f64, r: f64) {
        let (hidx, hval) = (&self.hidx[..nnz], &self.hval[..nnz]);
        let (p, x, ab, kb, c) = (
            &self.p,
            &mut self.x,
            &mut self.ab,
            &mut self.kb,
            &mut self.cq,
        );
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            #[allow(unsafe_code)]
            // SAFETY: `self.avx` is set only when the CPU reports AVX (`Core::new`).
            unsafe {
                deferred_row_avx(p, x, ab, kb, c, row, hidx, hval, z, r)
            };
            return;
        }
        deferred_row(p, x, ab, kb, c, row, hidx, hval, z, r);
    }

    /// Applies the group's deferred rank-m update (`rank_update_upper`).
    fn apply_deferred(&mut self, m: usize) {
        let n = self.n;
        let (ab, kb) = (&self.ab[..m * n], &self.kb[..m * n]);
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            #[allow(unsafe_code)]
            // SAFETY: `self.avx` is set only when the CPU reports AVX (`Core::new`).
            unsafe {
                rank_update_upper_avx(&mut self.p, n, ab, kb)
            };
            return;
        }
        rank_update_upper(&mut self.p, n, ab, kb);
    }

    /// Joseph-form scalar update with the sparse row `(hidx, hval)[..nnz]`, measurement `z`,
    /// variance `r`.
    fn scalar_update(&mut self, nnz: usize, z: f64, r: f64) {
        let n = self.n;
        self.a.iter_mut().for_each(|v| *v = 0.0);
        let mut hx = 0.0;
        for t in 0..nnz {
            let (j, hj) = (self.hidx[t], self.hval[t]);
            hx += hj * self.x[j];
            let row = &self.p[j * n..(j + 1) * n];
            for (ai, pji) in self.a.iter_mut().zip(row) {
                *ai += hj * pji;
            }
        }
        let mut s = r;
        for t in 0..nnz {
            s += self.hval[t] * self.a[self.hidx[t]];
        }
        let innov = z - hx;
        for i in 0..n {
            self.k[i] = self.a[i] / s;
            self.x[i] += self.k[i] * innov;
        }
        // Joseph form P = B - c k' + r k k' with B = (I - k h') P = P - k a' and c = B h,
        // B never stored: c from the row's nnz columns of B first (every row of the old P is
        // still intact), then the upper triangle from the old P's upper triangle (a row's
        // upper part is not touched by the mirrored writes of the rows above it). The same
        // operations in the same order as a stored B, so the same bits; a third of the work.
        for i in 0..n {
            let ki = self.k[i];
            let row = &self.p[i * n..(i + 1) * n];
            let mut ci = 0.0;
            for t in 0..nnz {
                let j = self.hidx[t];
                ci += (row[j] - ki * self.a[j]) * self.hval[t];
            }
            self.c[i] = ci;
        }
        for i in 0..n {
            let (ki, ci, rki) = (self.k[i], self.c[i], r * self.k[i]);
            for j in i..n {
                let bij = self.p[i * n + j] - ki * self.a[j];
                let v = bij - ci * self.k[j] + rki * self.k[j];
                self.p[i * n + j] = v;
                self.p[j * n + i] = v;
            }
        }
    }
}

/// Whether the AVX copies of the kernels may run (same arithmetic, four lanes: AVX without
/// FMA rounds every product and difference exactly as the SSE2 code does).
fn avx_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Row `row` of a deferred group, n = `x.len()`: `a = P_0 h - sum_{q<row} a_q (k_q' h)`
/// into `ab[row]` (accumulated eight entries at a time in registers, terms in the order
/// written), `s = h'a + r`, `k = a / s` into `kb[row]`, `x += k (z - h'x)`. `c` holds at
/// least `row` scratch values.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn deferred_row(
    p: &[f64],
    x: &mut [f64],
    ab: &mut [f64],
    kb: &mut [f64],
    c: &mut [f64],
    row: usize,
    hidx: &[usize],
    hval: &[f64],
    z: f64,
    r: f64,
) {
    const W: usize = 8;
    let n = x.len();
    let mut hx = 0.0;
    for (&j, &hj) in hidx.iter().zip(hval) {
        hx += hj * x[j];
    }
    let c = &mut c[..row];
    for (cq, kq) in c.iter_mut().zip(kb.chunks_exact(n)) {
        *cq = hidx.iter().zip(hval).map(|(&j, &hj)| hj * kq[j]).sum();
    }
    let (done, rest) = ab.split_at_mut(row * n);
    let a = &mut rest[..n];
    let mut chunks = a.chunks_exact_mut(W);
    let mut off = 0;
    for ch in &mut chunks {
        let mut acc = [0.0; W];
        for (&j, &hj) in hidx.iter().zip(hval) {
            let pj = &p[j * n + off..j * n + off + W];
            for (v, pv) in acc.iter_mut().zip(pj) {
                *v += hj * pv;
            }
        }
        for (&cq, aq) in c.iter().zip(done.chunks_exact(n)) {
            for (v, av) in acc.iter_mut().zip(&aq[off..off + W]) {
                *v -= cq * av;
            }
        }
        ch.copy_from_slice(&acc);
        off += W;
    }
    for (ii, v) in chunks.into_remainder().iter_mut().enumerate() {
        let i = off + ii;
        let mut acc = 0.0;
        for (&j, &hj) in hidx.iter().zip(hval) {
            acc += hj * p[j * n + i];
        }
        for (&cq, aq) in c.iter().zip(done.chunks_exact(n)) {
            acc -= cq * aq[i];
        }
        *v = acc;
    }
    let mut s = r;
    for (&j, &hj) in hidx.iter().zip(hval) {
        s += hj * a[j];
    }
    let innov = z - hx;
    let k = &mut kb[row * n..(row + 1) * n];
    for ((ki, xi), ai) in k.iter_mut().zip(x.iter_mut()).zip(a.iter()) {
        *ki = ai / s;
        *xi += *ki * innov;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[allow(clippy::too_many_arguments)]
fn deferred_row_avx(
    p: &[f64],
    x: &mut [f64],
    ab: &mut [f64],
    kb: &mut [f64],
    c: &mut [f64],
    row: usize,
    hidx: &[usize],
    hval: &[f64],
    z: f64,
    r: f64,
) {
    deferred_row(p, x, ab, kb, c, row, hidx, hval, z, r);
}

/// `P_ij -= sum_q a_q[i] k_q[j]` (rows q of `ab`, `kb`, in update order) on the upper
/// triangle of the n x n `p`, in register blocks of 16, 4 and 1 columns, then mirrored.
#[inline(always)]
fn rank_update_upper(p: &mut [f64], n: usize, ab: &[f64], kb: &[f64]) {
    for i in 0..n {
        let mut rest = &mut p[i * n + i..(i + 1) * n];
        let mut off = i;
        while rest.len() >= 16 {
            let (ch, t) = std::mem::take(&mut rest).split_at_mut(16);
            rank_block::<16>(ch, i, off, n, ab, kb);
            (rest, off) = (t, off + 16);
        }
        while rest.len() >= 4 {
            let (ch, t) = std::mem::take(&mut rest).split_at_mut(4);
            rank_block::<4>(ch, i, off, n, ab, kb);
            (rest, off) = (t, off + 4);
        }
        let len = rest.len();
        for (v, j) in rest.iter_mut().zip(off..off + len) {
            for (aq, kq) in ab.chunks_exact(n).zip(kb.chunks_exact(n)) {
                *v -= aq[i] * kq[j];
            }
        }
    }
    for i in 0..n {
        for j in i + 1..n {
            p[j * n + i] = p[i * n + j];
        }
    }
}

/// `ch[c] -= sum_q a_q[i] k_q[off + c]` for the `L` columns of `ch`, accumulated in registers.
#[inline(always)]
fn rank_block<const L: usize>(
    ch: &mut [f64],
    i: usize,
    off: usize,
    n: usize,
    ab: &[f64],
    kb: &[f64],
) {
    let mut acc = [0.0; L];
    acc.copy_from_slice(ch);
    for (aq, kq) in ab.chunks_exact(n).zip(kb.chunks_exact(n)) {
        let aqi = aq[i];
        for (v, kv) in acc.iter_mut().zip(&kq[off..off + L]) {
            *v -= aqi * kv;
        }
    }
    ch.copy_from_slice(&acc);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn rank_update_upper_avx(p: &mut [f64], n: usize, ab: &[f64], kb: &[f64]) {
    rank_update_upper(p, n, ab, kb);
}
