//! Deterministic random numbers for the simulator, owned here so that goldens never change
//! with a dependency bump.
//!
//! - [`SplitMix64`]: Vigna's SplitMix64, used only to expand a 64-bit seed into state.
//! - [`Xoshiro256StarStar`]: Blackman and Vigna's xoshiro256** 1.0 (period 2^256 - 1),
//!   seeded from four SplitMix64 outputs as its authors recommend.
//! - [`Stream`]: one xoshiro256** substream plus a standard-normal generator (Marsaglia
//!   polar method, the second value of each pair cached).
//!
//! Substreams: stream `s` of seed `seed` is the seeded generator advanced by `s` calls of
//! the xoshiro256** `jump` (2^128 steps each), so streams never overlap and each purpose
//! (white noise, drift, accelerometer, motion, ...) draws from its own stream: adding a
//! motion profile or switching a noise term off does not change the other draws.

/// SplitMix64 (Steele, Lea, Flood 2014; Vigna's public-domain C version).
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// xoshiro256** 1.0.
#[derive(Clone, Debug)]
pub struct Xoshiro256StarStar {
    s: [u64; 4],
}

impl Xoshiro256StarStar {
    /// Seeds the state with four SplitMix64 outputs (never all zero).
    pub fn seed_from_u64(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        let s = [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()];
        Self::from_state(s)
    }

    /// Uses `s` as the raw state; an all-zero state (the one fixed point) is replaced by
    /// the SplitMix64 expansion of 0.
    pub fn from_state(s: [u64; 4]) -> Self {
        if s == [0; 4] {
            return Self::seed_from_u64(0);
        }
        Self { s }
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Advances the state by 2^128 steps (the reference `jump`).
    pub fn jump(&mut self) {
        const JUMP: [u64; 4] = [
            0x180e_c6d3_3cfd_0aba,
            0xd5a6_1266_f0c9_392c,
            0xa958_2618_e03f_c9aa,
            0x39ab_dc45_29b1_661c,
        ];
        let mut acc = [0u64; 4];
        for word in JUMP {
            for b in 0..64 {
                if word & (1u64 << b) != 0 {
                    for (a, s) in acc.iter_mut().zip(self.s.iter()) {
                        *a ^= *s;
                    }
                }
                self.next_u64();
            }
        }
        self.s = acc;
    }
}

/// Substream ids: one per purpose (see the module doc).
pub mod stream_id {
    /// Per-gyro constants drawn at start: misalignment, scale factor, turn-on bias.
    pub const CONSTRUCTION: u64 = 0;
    /// Gyro white rate noise (ARW).
    pub const WHITE: u64 = 1;
    /// Gauss-Markov drivers of the bias-instability model.
    pub const FLICKER: u64 = 2;
    /// Rate random walk increments.
    pub const RRW: u64 = 3;
    /// Accelerometer noise.
    pub const ACCEL: u64 = 4;
    /// Magnetometer noise.
    pub const MAG: u64 = 5;
    /// Frame drops.
    pub const DROP: u64 = 6;
    /// Random manoeuvre.
    pub const MOTION: u64 = 7;
    /// Per-gyro constants of the platform effects: bias temperature coefficients (3) and
    /// g-sensitivity matrices (9), drawn at start whether used or not.
    pub const EFFECTS: u64 = 8;
    /// Sampling-instant jitter.
    pub const TIMING: u64 = 9;
    /// Frame vibration (broadband, phases, rotor-speed wander).
    pub const VIBRATION: u64 = 10;
    /// Random linear acceleration.
    pub const LINEAR: u64 = 11;
    /// Outlier bursts.
    pub const OUTLIERS: u64 = 12;
    /// The magnetometer's constant calibration residual.
    pub const MAG_RESIDUAL: u64 = 13;
}

/// One substream: uniform and standard normal draws.
#[derive(Clone, Debug)]
pub struct Stream {
    rng: Xoshiro256StarStar,
    cached_normal: Option<f64>,
}

impl Stream {
    /// Substream `stream` of `seed`: the seeded xoshiro256** jumped `stream` times.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = Xoshiro256StarStar::seed_from_u64(seed);
        for _ in 0..stream {
            rng.jump();
        }
        Self {
            rng,
            cached_normal: None,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.rng.next_u64()
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal N(0, 1), Marsaglia polar method; the second value of each pair is
    /// cached and returned by the next call.
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.cached_normal.take() {
            return z;
        }
        loop {
            let u = 2.0 * self.uniform() - 1.0;
            let v = 2.0 * self.uniform() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let f = (-2.0 * s.ln() / s).sqrt();
                self.cached_normal = Some(v * f);
                return u * f;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_published_reference() {
        // Reference values of Vigna's splitmix64.c for seed 1234567.
        let mut sm = SplitMix64::new(1_234_567);
        assert_eq!(sm.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(sm.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(sm.next_u64(), 9_817_491_932_198_370_423);
        assert_eq!(sm.next_u64(), 4_593_380_528_125_082_431);
        assert_eq!(sm.next_u64(), 16_408_922_859_458_223_821);
    }

    #[test]
    fn xoshiro256starstar_matches_the_reference_for_state_1_2_3_4() {
        // First output by hand: rotl(2 * 5, 7) * 9 = 1280 * 9 = 11520; the second uses
        // s[1] = 2 ^ (3 ^ 1) = 0, so it is 0. The rest are the published test vector of
        // the reference C code for state [1, 2, 3, 4].
        let mut x = Xoshiro256StarStar::from_state([1, 2, 3, 4]);
        let expected: [u64; 6] = [
            11520,
            0,
            1_509_978_240,
            1_215_971_899_390_074_240,
            1_216_172_134_540_287_360,
            607_988_272_756_665_600,
        ];
        for e in expected {
            assert_eq!(x.next_u64(), e);
        }
    }

    #[test]
    fn substreams_differ_and_are_reproducible() {
        let a: Vec<u64> = (0..4).map(|_| Stream::new(7, 0).next_u64()).collect();
        let mut s0 = Stream::new(7, 0);
        let mut s1 = Stream::new(7, 1);
        let mut s0b = Stream::new(7, 0);
        let x0: Vec<u64> = (0..8).map(|_| s0.next_u64()).collect();
        let x1: Vec<u64> = (0..8).map(|_| s1.next_u64()).collect();
        let x0b: Vec<u64> = (0..8).map(|_| s0b.next_u64()).collect();
        assert_eq!(x0, x0b);
        assert_ne!(x0, x1);
        assert!(a.iter().all(|&v| v == a[0]));
    }

    #[test]
    fn normal_mean_and_variance_of_a_million_draws() {
        let n = 1_000_000;
        let mut s = Stream::new(42, 3);
        let (mut sum, mut sum2, mut sum4) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let z = s.normal();
            sum += z;
            sum2 += z * z;
            sum4 += z * z * z * z;
        }
        let nf = n as f64;
        let mean = sum / nf;
        let var = sum2 / nf - mean * mean;
        // Standard errors: mean 1/sqrt(n) = 1e-3, variance sqrt(2/n) = 1.41e-3; 5 sigma.
        assert!(mean.abs() < 5e-3, "mean {mean}");
        assert!((var - 1.0).abs() < 5.0 * (2.0 / nf).sqrt(), "var {var}");
        // Fourth moment 3 (standard error sqrt(96/n) ~ 0.01).
        assert!((sum4 / nf - 3.0).abs() < 0.05, "kurtosis {}", sum4 / nf);
    }

    #[test]
    fn uniform_is_in_unit_interval_with_mean_one_half() {
        let mut s = Stream::new(1, 0);
        let n = 100_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let u = s.uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
        }
        // sd of the mean: sqrt(1/12 / n) = 9.1e-4.
        assert!((sum / n as f64 - 0.5).abs() < 5e-3);
    }
}
