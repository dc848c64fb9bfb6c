//! [`StreamingDeviation`]: the OADEV and OHDEV curves of one channel of any length, fed in
//! blocks of any size, in memory bounded by the largest cluster size instead of the
//! length, with the numbers of the batch engine ([`super::compute_threads`]).
//!
//! How it stays the batch engine:
//! - The same terms in the same order. The batch engine sums the overlapping terms in
//!   tasks of `CHUNK` (2^18) consecutive term indices `k` from `k = 0`, adding the task
//!   sums in task order. Here the term block `[a, a + CHUNK)` is summed, by the same
//!   kernel, as soon as the points up to `a + CHUNK + span m_max` have arrived (all its
//!   terms at every cluster size are then there), and the block sums are added in the same
//!   order; the blocks left at the end are summed with the natural cut-off. So the result
//!   does not depend on how the input was split into blocks, nor on the thread count, and
//!   for angle input (used as it is, as in the batch engine) it is bit-identical to batch.
//! - Rate input cannot have its mean removed first (the batch phase is
//!   `sum (tau0 y - c)` with `c = tau0 mean(y)` over the whole run). Here `c` is the mean of
//!   the first [`MEAN_PREFIX`] samples and the phase is kept compensated, as two arrays
//!   `hi + lo` (TwoDiff of each increment, TwoSum into `hi`, the errors summed in `lo`),
//!   and every difference is `(hi_b - hi_a) + (lo_b - lo_a)`: the precision of a term
//!   does not degrade with the length or the residual drift of the run (the batch engine
//!   instead checks the condition of its rounded phase and falls back to a compensated one).
//!   Both are accurate far below 1e-12 relative, so they agree to that.
//! - The noise identification reads, at cluster size m, the first [`MAX_POINTS`] + 1
//!   points `x_0, x_m, x_2m, ...` of the phase (`noise_id`); they are kept here as they
//!   pass, so the identification, its alpha, the Greenhall EDF and the bounds are the batch
//!   engine's (one shared function, `deviation::assemble`). For angle input the points
//!   are the data, so the alphas are identical; for rate input they are the compensated
//!   phase rounded to `f64`, which differs from the batch phase by a straight line (the
//!   identification removes a line from block means) plus rounding.
//!
//! What it costs:
//! - Memory, per channel, [`StreamingDeviation::memory_bound`]: a window of
//!   `cap = s m_max + 1 + CHUNK + max(s m_max / 2, CHUNK)` phase points (`s` = 2 for
//!   OADEV, 3 with OHDEV; 16 bytes a point for rate input, 8 for angle) plus
//!   `8 (MAX_POINTS + 1)` bytes (2 MiB) per identified cluster size. For rate input, OADEV
//!   and `m_max = 2^21` on an octave grid: 100 MiB + 44 MiB. The buffers are reserved at
//!   the start but written as the run arrives, so what is resident after `n` points is
//!   [`StreamingDeviation::projected_bytes`]: the window up to `min(n, cap)` points and
//!   `min(n / m + 1, MAX_POINTS + 1)` ID points per m; a log shorter than the window
//!   costs its own length, a longer one the bound, never more.
//! - A budget instead of a fixed largest tau ([`StreamingDeviation::with_budget`]): after
//!   every piece of input, while the projection of the run so far is above the budget the
//!   largest cluster size is dropped (its sums, its ID points; the window shrinks at its
//!   next compaction). The projection only grows with `n`, so the cluster sizes that
//!   remain are those whose state fits the whole run, whatever the blocks were, and their
//!   curves are those of a fixed largest tau there (the sums of each m are independent).
//!   The resident size can exceed the budget by one piece of input (at most one block of
//!   the reader, 2^20 rows) until the cut.
//! - Time: the batch engine's kernels over the window, plus one copy of the window's
//!   history every `max(s m_max / 2, CHUNK)` points (the window is a flat array the
//!   kernels read); for rate input the double-double kernel reads two arrays, about
//!   twice the memory traffic of the batch kernel over the rounded phase.
//!
//! Statistics: OADEV and OHDEV (the overlapping ones, whose cost is the whole run at every
//! tau); non-overlapping and modified deviations are not streamed.

use super::deviation::{
    assemble, given_alphas, id_dmax, run_cluster_sizes, AllanConfig, DevPoint, Statistic, CHUNK,
};
use super::kernels::{overlapping_sums, overlapping_sums_dd};
use super::noise_id::{noise_id_from_phase, NoiseId, MAX_POINTS};
use super::parallel::run_tasks;
use super::AllanError;

/// Rate samples whose mean is removed from every increment of the phase.
pub const MEAN_PREFIX: usize = 1 << 16;

/// The sums of one span (2: Allan, 3: Hadamard) at its cluster sizes.
#[derive(Debug, Clone)]
struct SpanSums {
    span: usize,
    ms: Vec<usize>,
    sums: Vec<f64>,
}

/// Streaming OADEV/OHDEV curves of one channel (see the module doc).
#[derive(Debug, Clone)]
pub struct StreamingDeviation {
    tau0: f64,
    is_angle: bool,
    /// The requested curves, each with `max_m` set (at most the engine's).
    cfgs: Vec<AllanConfig>,
    /// `span m` of the largest cluster size over all curves.
    hist: usize,
    /// Capacity of the window, points.
    cap: usize,
    threads: usize,
    spans: Vec<SpanSums>,
    /// Cluster sizes that are identified, ascending, and their points `x_{jm}`.
    id_ms: Vec<usize>,
    id_pts: Vec<Vec<f64>>,
    /// The window of phase points `base..n_points` (`lo` is empty for angle input).
    hi: Vec<f64>,
    lo: Vec<f64>,
    base: usize,
    n_points: usize,
    /// First term index not summed yet (a multiple of `CHUNK`).
    next_k: usize,
    /// Mean increment removed from the rate (known after `MEAN_PREFIX` samples).
    c: Option<f64>,
    pending: Vec<f64>,
    acc: (f64, f64),
    /// Input values accepted.
    values: usize,
    /// Bytes the state may take ([`StreamingDeviation::with_budget`]), and the cluster size
    /// the budget may not cut below.
    budget: Option<(usize, usize)>,
    /// Largest cluster size still summed (the budget removes the ones above it).
    limit: usize,
}

/// `span m` of the largest cluster size of `spans`: the points a term reaches back.
fn history(spans: &[SpanSums]) -> usize {
    spans
        .iter()
        .map(|s| s.span * s.ms.last().copied().unwrap_or(1))
        .max()
        .unwrap_or(2)
}

/// Window capacity for a history of `hist` points (see the module doc).
fn capacity(hist: usize) -> usize {
    hist + 1 + CHUNK + (hist / 2).max(CHUNK)
}

impl StreamingDeviation {
    /// New engine for the curves `cfgs` (each OADEV or OHDEV; their tau grids cut at
    /// `max_m`, and at their own `max_m` if smaller) over rate (`is_angle` false) or angle
    /// data at period `tau0`; the sums of each block run on up to `threads` threads
    /// (identical results for any count).
    pub fn new(
        tau0: f64,
        is_angle: bool,
        cfgs: &[AllanConfig],
        max_m: usize,
        threads: usize,
    ) -> Result<StreamingDeviation, AllanError> {
        if !(tau0.is_finite() && tau0 > 0.0) {
            return Err(AllanError::BadTau0(tau0));
        }
        if max_m == 0 || cfgs.is_empty() {
            return Err(AllanError::BadGrid(
                "streaming needs a largest cluster size >= 1 and a curve".into(),
            ));
        }
        let mut spans: Vec<SpanSums> = Vec::new();
        let mut id_ms: Vec<usize> = Vec::new();
        let mut capped = Vec::with_capacity(cfgs.len());
        for cfg in cfgs {
            let stat = cfg.statistic;
            if !matches!(stat, Statistic::Oadev | Statistic::Ohdev) {
                return Err(AllanError::BadGrid(format!(
                    "{stat:?} is not streamed (OADEV and OHDEV are)"
                )));
            }
            let m_cap = cfg.max_m.map_or(max_m, |m| m.min(max_m));
            let ms = cfg.grid.cluster_sizes(tau0, m_cap)?;
            let span = stat.span();
            match spans.iter_mut().find(|s| s.span == span) {
                Some(s) => s.ms.extend(&ms),
                None => spans.push(SpanSums {
                    span,
                    ms: ms.clone(),
                    sums: Vec::new(),
                }),
            }
            let given = given_alphas(cfg, &ms);
            id_ms.extend(
                ms.iter()
                    .zip(&given)
                    .filter(|(_, g)| g.is_none())
                    .map(|(m, _)| m),
            );
            capped.push(AllanConfig {
                max_m: Some(m_cap),
                ..cfg.clone()
            });
        }
        for s in &mut spans {
            s.ms.sort_unstable();
            s.ms.dedup();
            s.sums = vec![0.0; s.ms.len()];
        }
        id_ms.sort_unstable();
        id_ms.dedup();
        let hist = history(&spans);
        let limit = spans
            .iter()
            .filter_map(|s| s.ms.last().copied())
            .max()
            .unwrap_or(1);
        let cap = capacity(hist);
        let mut hi = Vec::with_capacity(cap);
        let mut lo = Vec::new();
        let mut n_points = 0;
        let mut id_pts: Vec<Vec<f64>> = vec![Vec::new(); id_ms.len()];
        if !is_angle {
            // The leading x_0 = 0 of integrated rate.
            lo.reserve_exact(cap);
            hi.push(0.0);
            lo.push(0.0);
            n_points = 1;
            id_pts.iter_mut().for_each(|p| p.push(0.0));
        }
        Ok(StreamingDeviation {
            tau0,
            is_angle,
            cfgs: capped,
            hist,
            cap,
            threads: threads.max(1),
            spans,
            id_ms,
            id_pts,
            hi,
            lo,
            base: 0,
            n_points,
            next_k: 0,
            c: None,
            pending: Vec::new(),
            acc: (0.0, 0.0),
            values: 0,
            budget: None,
            limit,
        })
    }

    /// The engine holds at most about `bytes` of state (window and noise-ID points,
    /// [`StreamingDeviation::projected_bytes`]): when the run grows past what the largest
    /// cluster sizes fit in, they are dropped (largest first, never below `floor_m`), so
    /// the curves end at the largest tau the budget allows for the whole run, whatever
    /// the blocks were (the projection grows with the run length only). A run short
    /// enough keeps every cluster size asked for.
    pub fn with_budget(mut self, bytes: usize, floor_m: usize) -> StreamingDeviation {
        self.budget = Some((bytes, floor_m));
        self.fit_budget();
        self
    }

    /// The largest cluster size still summed: the one given to
    /// [`StreamingDeviation::new`] (or the grid's largest below it) unless a budget cut it.
    pub fn max_m(&self) -> usize {
        self.limit
    }

    /// Bytes of state after `n` phase points at the current cluster sizes: the window
    /// (filled up to `n`, at most its capacity) and the noise-ID points `x_{jm}`, `jm < n`
    /// (at most `MAX_POINTS + 1` per m). The buffers are reserved but written as the run
    /// arrives, so this is what is resident.
    pub fn projected_bytes(&self, n: usize) -> usize {
        let per_point = if self.is_angle { 8 } else { 16 };
        let ids: usize = self
            .id_ms
            .iter()
            .map(|&m| (n.saturating_sub(1) / m + 1).min(MAX_POINTS + 1))
            .sum();
        per_point * self.cap.min(n) + 8 * ids
    }

    /// Drops the largest cluster sizes while the state of the run so far is over budget.
    fn fit_budget(&mut self) {
        let Some((bytes, floor_m)) = self.budget else {
            return;
        };
        while self.projected_bytes(self.n_points) > bytes && self.limit > floor_m {
            let top = self.limit;
            for s in &mut self.spans {
                if s.ms.last() == Some(&top) {
                    s.ms.pop();
                    s.sums.pop();
                }
            }
            if self.id_ms.last() == Some(&top) {
                self.id_ms.pop();
                self.id_pts.pop();
            }
            self.limit = self
                .spans
                .iter()
                .filter_map(|s| s.ms.last().copied())
                .max()
                .unwrap_or(1);
            self.hist = history(&self.spans);
            self.cap = capacity(self.hist);
        }
    }

    /// Bytes the engine holds at most for a largest cluster size `max_m`, `span` 2
    /// (OADEV) or 3 (with OHDEV), `identified` cluster sizes with automatic noise ID.
    pub fn memory_bound(max_m: usize, span: usize, identified: usize, is_angle: bool) -> usize {
        let per_point = if is_angle { 8 } else { 16 };
        per_point * capacity(span * max_m) + 8 * (MAX_POINTS + 1) * identified
    }

    /// Bytes this engine holds at most (see [`StreamingDeviation::memory_bound`]).
    pub fn state_bytes(&self) -> usize {
        let per_point = if self.is_angle { 8 } else { 16 };
        per_point * self.cap + 8 * (MAX_POINTS + 1) * self.id_ms.len()
    }

    /// Input values (rate samples or angle points) accepted so far.
    pub fn values(&self) -> usize {
        self.values
    }

    /// Feed the next values (rate samples or angle points, as constructed). A non-finite
    /// value is rejected (with its index in the whole input) and nothing of the block is
    /// taken.
    pub fn push(&mut self, values: &[f64]) -> Result<(), AllanError> {
        if let Some((i, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(AllanError::NonFinite {
                index: self.values + i,
                value,
            });
        }
        self.values += values.len();
        if self.is_angle || self.c.is_some() {
            self.feed(values);
            return Ok(());
        }
        self.pending.extend_from_slice(values);
        if self.pending.len() >= MEAN_PREFIX {
            self.start_rate(MEAN_PREFIX);
        }
        Ok(())
    }

    /// Fixes the removed mean from the first `prefix` pending samples and integrates them all.
    fn start_rate(&mut self, prefix: usize) {
        let pending = std::mem::take(&mut self.pending);
        let head = &pending[..prefix.min(pending.len())];
        let mean = if head.is_empty() {
            0.0
        } else {
            head.iter().sum::<f64>() / head.len() as f64
        };
        self.c = Some(self.tau0 * mean);
        self.feed(&pending);
    }

    /// Appends values to the window piece by piece, summing every block that is complete.
    fn feed(&mut self, values: &[f64]) {
        let mut rest = values;
        while !rest.is_empty() {
            if self.hi.len() >= self.cap {
                self.compact();
            }
            let room = self.cap - self.hi.len();
            let (now, later) = rest.split_at(room.min(rest.len()));
            if self.is_angle {
                self.hi.extend_from_slice(now);
            } else {
                self.integrate(now);
            }
            self.n_points += now.len();
            self.capture_ids();
            self.fit_budget();
            self.run_ready();
            rest = later;
        }
    }

    /// Integrates rate samples into the compensated phase `hi + lo`.
    fn integrate(&mut self, ys: &[f64]) {
        let (tau0, c) = (self.tau0, self.c.unwrap_or(0.0));
        let start = self.hi.len();
        self.hi.resize(start + ys.len(), 0.0);
        self.lo.resize(start + ys.len(), 0.0);
        let (mut hi, mut lo) = self.acc;
        for ((h, l), &y) in self.hi[start..]
            .iter_mut()
            .zip(&mut self.lo[start..])
            .zip(ys)
        {
            let inc = tau0 * y;
            // TwoDiff: inc - c = s + e exactly.
            let s = inc - c;
            let bb = s - inc;
            let e = (inc - (s - bb)) + (-c - bb);
            // TwoSum: hi + s = t + err exactly.
            let t = hi + s;
            let bp = t - hi;
            let err = (hi - (t - bp)) + (s - bp);
            hi = t;
            lo += err + e;
            *h = hi;
            *l = lo;
        }
        self.acc = (hi, lo);
    }

    /// Keeps the points `x_{jm}`, `j <= MAX_POINTS`, of every identified m as they arrive.
    fn capture_ids(&mut self) {
        for (&m, pts) in self.id_ms.iter().zip(&mut self.id_pts) {
            while pts.len() <= MAX_POINTS {
                let p = pts.len() * m;
                if p >= self.n_points {
                    break;
                }
                let i = p - self.base;
                let v = if self.is_angle {
                    self.hi[i]
                } else {
                    self.hi[i] + self.lo[i]
                };
                pts.push(v);
            }
        }
    }

    /// Drops the points before the first unsummed term.
    fn compact(&mut self) {
        let drop = self.next_k - self.base;
        self.hi.drain(..drop);
        if !self.is_angle {
            self.lo.drain(..drop);
        }
        self.base = self.next_k;
        // A budget cut the window: give the rest back.
        if self.hi.capacity() > self.cap {
            self.hi.shrink_to(self.cap);
            self.lo.shrink_to(self.cap);
        }
    }

    /// Sums every block whose terms have all arrived.
    fn run_ready(&mut self) {
        let mut starts = Vec::new();
        let mut a = self.next_k;
        while a + CHUNK + self.hist <= self.n_points {
            starts.push(a);
            a += CHUNK;
        }
        self.run_blocks(&starts);
    }

    /// Sums the blocks starting at `starts` (ascending, from `next_k`) over the window as
    /// it is (the last ones are cut at its end) and adds them in order.
    fn run_blocks(&mut self, starts: &[usize]) {
        let Some(&last) = starts.last() else {
            return;
        };
        let (hi, lo, base, is_angle) = (&self.hi, &self.lo, self.base, self.is_angle);
        let spans = &self.spans;
        let parts = run_tasks(starts, self.threads, |&a| {
            let h = &hi[a - base..];
            spans
                .iter()
                .map(|s| {
                    if is_angle {
                        overlapping_sums(h, &s.ms, s.span, 0..CHUNK)
                    } else {
                        overlapping_sums_dd(h, &lo[a - base..], &s.ms, s.span, 0..CHUNK)
                    }
                })
                .collect::<Vec<_>>()
        });
        for part in parts {
            for (s, p) in self.spans.iter_mut().zip(part) {
                for (sum, v) in s.sums.iter_mut().zip(p) {
                    *sum += v;
                }
            }
        }
        self.next_k = last + CHUNK;
    }

    /// The curves, in the order of the configurations given to [`StreamingDeviation::new`]:
    /// each the batch engine's curve of the same data with that configuration.
    pub fn finish(mut self) -> Result<Vec<Vec<DevPoint>>, AllanError> {
        if !self.is_angle && self.c.is_none() {
            let n = self.pending.len();
            self.start_rate(n);
        }
        let starts: Vec<usize> = (self.next_k..self.n_points).step_by(CHUNK).collect();
        self.run_blocks(&starts);
        let n = self.n_points;
        let mut out = Vec::with_capacity(self.cfgs.len());
        for cfg in &self.cfgs {
            let cfg = &AllanConfig {
                max_m: cfg.max_m.map(|m| m.min(self.limit)),
                ..cfg.clone()
            };
            let stat = cfg.statistic;
            let span = stat.span();
            if n < span + 1 {
                return Err(AllanError::TooFewSamples {
                    got: self.values,
                    need: span + 1,
                });
            }
            let ms = run_cluster_sizes(cfg, self.tau0, n)?;
            let missing = |m: usize| AllanError::BadGrid(format!("cluster size {m} not summed"));
            let s = self
                .spans
                .iter()
                .find(|s| s.span == span)
                .ok_or_else(|| missing(0))?;
            let sums = ms
                .iter()
                .map(|&m| {
                    s.ms.binary_search(&m)
                        .map(|i| s.sums[i])
                        .map_err(|_| missing(m))
                })
                .collect::<Result<Vec<f64>, AllanError>>()?;
            let given = given_alphas(cfg, &ms);
            let todo: Vec<(usize, usize)> = ms
                .iter()
                .zip(&given)
                .enumerate()
                .filter(|(_, (_, g))| g.is_none())
                .filter_map(|(i, (m, _))| self.id_ms.binary_search(m).ok().map(|j| (i, j)))
                .collect();
            let dmax = id_dmax(stat);
            let found = run_tasks(&todo, self.threads, |&(i, j)| {
                noise_id_from_phase(n, &self.id_pts[j], 1, ms[i], self.is_angle, dmax)
            });
            let mut ids: Vec<Option<NoiseId>> = vec![None; ms.len()];
            for (&(i, _), id) in todo.iter().zip(found) {
                ids[i] = id;
            }
            out.push(assemble(
                stat,
                &ms,
                &sums,
                &ids,
                &given,
                n,
                self.tau0,
                cfg.confidence,
                self.threads,
            )?);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::allan::{compute_threads, Data, TauGrid};
    use crate::sim::rng::Stream;

    /// White rate noise plus a bias and a rate random walk (a gyro), reproducible.
    fn gyro(n: usize, seed: u64) -> Vec<f64> {
        let mut s = Stream::new(seed, 0);
        let mut walk = 0.0;
        (0..n)
            .map(|_| {
                walk += 1e-3 * s.normal();
                0.3 + s.normal() + walk
            })
            .collect()
    }

    fn cfg(stat: Statistic, grid: TauGrid) -> AllanConfig {
        AllanConfig {
            statistic: stat,
            grid,
            ..AllanConfig::oadev_octave()
        }
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    /// Streams `data` in blocks of `block` and checks every curve against the batch one.
    fn check(data: &[f64], is_angle: bool, cfgs: &[AllanConfig], max_m: usize, block: usize) {
        let tau0 = 0.01;
        let mut e = StreamingDeviation::new(tau0, is_angle, cfgs, max_m, 2).unwrap();
        for b in data.chunks(block) {
            e.push(b).unwrap();
        }
        assert_eq!(e.values(), data.len());
        let got = e.finish().unwrap();
        let d = if is_angle {
            Data::Angle(data)
        } else {
            Data::Rate(data)
        };
        for (c, g) in cfgs.iter().zip(&got) {
            let want = compute_threads(
                d,
                tau0,
                &AllanConfig {
                    max_m: Some(max_m),
                    ..c.clone()
                },
                1,
            )
            .unwrap();
            assert_eq!(g.len(), want.len(), "{:?} block {block}", c.statistic);
            for (p, q) in g.iter().zip(&want) {
                assert_eq!((p.m, p.n_terms, p.alpha), (q.m, q.n_terms, q.alpha));
                assert!(
                    rel(p.deviation, q.deviation) < 1e-12,
                    "{:?} m {}: {} vs {}",
                    c.statistic,
                    p.m,
                    p.deviation,
                    q.deviation
                );
                assert_eq!(p.edf, q.edf);
                assert!(rel(p.ci_low, q.ci_low) < 1e-12 && rel(p.ci_high, q.ci_high) < 1e-12);
            }
        }
    }

    #[test]
    fn matches_the_batch_engine_for_any_blocks() {
        // Long enough for several CHUNK blocks, the window compaction and the capped
        // noise-ID prefixes (m = 1 reads the first MAX_POINTS points only).
        let y = gyro(3 * CHUNK + 12_345, 0x5EED);
        let cfgs = [
            cfg(Statistic::Oadev, TauGrid::Octave),
            cfg(Statistic::Ohdev, TauGrid::Decade),
        ];
        for block in [1_000_003, 4096, 77] {
            check(&y, false, &cfgs, 1 << 12, block);
        }
        // The whole run: largest m above the data's natural limit.
        check(&y, false, &cfgs[..1], 1 << 22, 65_536);
        // Angle input: the points as given.
        let x: Vec<f64> = y
            .iter()
            .scan(0.0, |a, v| {
                *a += 0.01 * v;
                Some(*a)
            })
            .collect();
        check(&x, true, &cfgs, 1 << 12, 100_000);
    }

    #[test]
    fn angle_input_is_bit_identical_and_blocks_do_not_matter() {
        let x = gyro(2 * CHUNK + 999, 7);
        let c = [cfg(Statistic::Oadev, TauGrid::Octave)];
        let run = |block: usize| {
            let mut e = StreamingDeviation::new(1.0, true, &c, 1 << 10, 2).unwrap();
            x.chunks(block).try_for_each(|b| e.push(b)).unwrap();
            e.finish().unwrap().remove(0)
        };
        let want = compute_threads(
            Data::Angle(&x),
            1.0,
            &AllanConfig {
                max_m: Some(1 << 10),
                ..c[0].clone()
            },
            2,
        )
        .unwrap();
        assert_eq!(run(3), want);
        assert_eq!(run(1 << 20), want);
    }

    #[test]
    fn memory_is_bounded_by_the_largest_tau() {
        let c = [cfg(Statistic::Oadev, TauGrid::Octave)];
        let e = StreamingDeviation::new(1.0, false, &c, 1 << 21, 1).unwrap();
        // 22 octave taus identified: 16 (3 2^21 + 1 + CHUNK) + 22 (MAX_POINTS + 1) 8.
        let want = 16 * (3 * (1 << 21) + 1 + CHUNK) + 22 * 8 * (MAX_POINTS + 1);
        assert_eq!(e.state_bytes(), want);
        assert_eq!(
            StreamingDeviation::memory_bound(1 << 21, 2, 22, false),
            want
        );
        assert!(want < 150 << 20);
    }

    #[test]
    fn a_budget_drops_the_largest_taus_only_when_the_run_needs_it() {
        let y = gyro(3 * CHUNK + 4321, 11);
        let n = y.len() + 1;
        let c = [cfg(Statistic::Oadev, TauGrid::Octave)];
        let (big, want) = (1 << 21, 1 << 12);
        // The budget of the whole run at m = 2^12, far below the worst case at 2^21.
        let at = |m: usize| StreamingDeviation::new(0.01, false, &c, m, 1).unwrap();
        let budget = at(want).projected_bytes(n);
        assert!(at(2 * want).projected_bytes(n) > budget);
        assert!(budget < at(big).state_bytes() / 4);
        let run = |data: &[f64], block: usize| {
            let mut e = at(big).with_budget(budget, 16);
            data.chunks(block).try_for_each(|b| e.push(b)).unwrap();
            (e.max_m(), e.finish().unwrap().remove(0))
        };
        // A short run keeps every tau it has.
        assert_eq!(run(&y[..100_000], 4096).0, big);
        // The whole run ends at the largest m whose state fits, for any blocks, with the
        // curve of a fixed largest tau there (and so of the batch engine: `check`).
        let (limit, got) = run(&y, 1 << 20);
        assert_eq!(limit, want);
        for block in [4096, 777_777] {
            assert_eq!(run(&y, block), (limit, got.clone()), "block {block}");
        }
        let mut fixed = at(want);
        fixed.push(&y).unwrap();
        assert_eq!(fixed.finish().unwrap().remove(0), got);
        check(&y, false, &c, want, 1 << 20);
        // The floor holds whatever the budget.
        let mut e = at(big).with_budget(1, 64);
        e.push(&y).unwrap();
        assert_eq!(e.max_m(), 64);
    }

    #[test]
    fn rejects_what_it_cannot_stream() {
        let bad = [cfg(Statistic::Mdev, TauGrid::Octave)];
        assert!(StreamingDeviation::new(1.0, false, &bad, 8, 1).is_err());
        let c = [cfg(Statistic::Oadev, TauGrid::Octave)];
        let mut e = StreamingDeviation::new(1.0, false, &c, 8, 1).unwrap();
        e.push(&[1.0, 2.0]).unwrap();
        assert!(matches!(
            e.push(&[3.0, f64::NAN]),
            Err(AllanError::NonFinite { index: 3, .. })
        ));
        assert_eq!(e.values(), 2);
        let mut one = StreamingDeviation::new(1.0, false, &c, 8, 1).unwrap();
        one.push(&[1.0]).unwrap();
        assert_eq!(
            one.finish(),
            Err(AllanError::TooFewSamples { got: 1, need: 3 })
        );
    }
}
