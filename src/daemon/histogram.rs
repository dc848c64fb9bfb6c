//! [`LogHistogram`]: log-bucketed counts of durations in nanoseconds, eight buckets per
//! octave (each bucket's width is 1/8 of its lower edge: a quantile read off it is at
//! most 12.5 % above the sample), 4 KiB, no allocation per sample. The filter thread keeps
//! its step times in two (the run and the health period), the output thread every row's
//! read -> outputs lag in one (the run summary's quantiles).

/// Buckets per octave, as a power of two.
const SUB_BITS: u32 = 3;
const SUB: u64 = 1 << SUB_BITS;
const BUCKETS: usize = 64 * SUB as usize;

/// Log-bucketed histogram of durations, ns (see the module doc).
#[derive(Clone, Debug)]
pub struct LogHistogram {
    buckets: [u64; BUCKETS],
    /// Samples recorded.
    pub n: u64,
    /// The largest sample, ns (exact).
    pub max: u64,
}

impl Default for LogHistogram {
    fn default() -> Self {
        LogHistogram {
            buckets: [0; BUCKETS],
            n: 0,
            max: 0,
        }
    }
}

impl LogHistogram {
    /// Counts one sample of `ns` nanoseconds.
    pub fn record(&mut self, ns: u64) {
        let b = if ns < SUB {
            ns as usize
        } else {
            let lz = 63 - ns.leading_zeros();
            let frac = (ns >> (lz - SUB_BITS)) & (SUB - 1);
            (lz as u64 * SUB + frac) as usize
        };
        self.buckets[b] += 1;
        self.n += 1;
        self.max = self.max.max(ns);
    }

    /// Upper edge of the bucket holding quantile `q` (0..=1), ns, capped at the largest
    /// sample; 0 when empty.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let target = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0;
        for (b, c) in self.buckets.iter().enumerate() {
            seen += c;
            if seen >= target {
                let b = b as u64;
                if b < SUB {
                    return b.min(self.max);
                }
                let lz = b / SUB;
                let frac = b % SUB;
                let width = (frac + 1) << (lz - u64::from(SUB_BITS));
                return (1u64 << lz).saturating_add(width).min(self.max);
            }
        }
        self.max
    }
}

#[cfg(test)]
mod tests {
    use super::LogHistogram;

    #[test]
    fn quantiles_bound_the_samples_within_an_eighth() {
        let mut h = LogHistogram::default();
        for ns in 1..=1000u64 {
            h.record(ns * 100);
        }
        for (q, truth) in [(0.5, 50_000u64), (0.99, 99_000), (0.999, 99_900)] {
            let v = h.quantile(q);
            assert!(
                v >= truth && v as f64 <= truth as f64 * 1.125,
                "q {q}: {v} for {truth}"
            );
        }
        assert_eq!(h.quantile(1.0), 100_000);
        assert_eq!(h.max, 100_000);
        assert_eq!(LogHistogram::default().quantile(0.99), 0);
        let mut small = LogHistogram::default();
        for ns in [0u64, 1, 2, 7, 8, 9, u64::MAX] {
            small.record(ns);
        }
        assert_eq!(small.quantile(0.0), 0);
        assert_eq!(small.quantile(1.0), u64::MAX);
        assert_eq!(small.n, 7);
    }
}
