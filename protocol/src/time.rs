//! Unwrapping of the board's 32-bit microsecond timestamp into a 64-bit one.
//!
//! `t_us` wraps at 2^32 us (4294.967296 s, about 71.58 min). With consecutive timestamps
//! `t[k-1]`, `t[k]` the elapsed time is the difference modulo 2^32:
//! `dt[k] = (t[k] - t[k-1]) mod 2^32` us, and the unwrapped time is
//! `T[k] = T[k-1] + dt[k]`, `T[0] = t[0]`. This is exact while consecutive frames are less
//! than 2^32 us apart; a board reset (time going backwards) shows up as a jump of almost
//! 2^32 us, which the caller catches with [`is_board_reset`] (SPEC.md section 7.1) before
//! unwrapping.

/// `(next - prev) mod 2^32`: microseconds from `prev` to `next` across at most one wrap.
pub const fn t_us_delta(prev: u32, next: u32) -> u32 {
    next.wrapping_sub(prev)
}

/// Turns successive wrapping `t_us` values into a monotonic 64-bit microsecond count.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TimestampUnwrapper {
    last: Option<(u32, u64)>,
}

impl TimestampUnwrapper {
    /// An unwrapper with no previous timestamp.
    pub const fn new() -> Self {
        TimestampUnwrapper { last: None }
    }

    /// Unwrapped time of `t_us`: `t_us` itself for the first call, else the previous result
    /// plus [`t_us_delta`].
    pub fn unwrap(&mut self, t_us: u32) -> u64 {
        let ext = match self.last {
            None => t_us as u64,
            Some((prev, prev_ext)) => prev_ext + t_us_delta(prev, t_us) as u64,
        };
        self.last = Some((t_us, ext));
        ext
    }

    /// Forgets the previous timestamp (next call starts again from its own `t_us`).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// The step [`unwrap`](Self::unwrap) would take to `t_us` (`(t_us - last) mod 2^32`),
    /// without taking it; `None` before the first timestamp. This is what the board-reset
    /// rule ([`is_board_reset`]) looks at before the step is accepted.
    pub fn step_to(&self, t_us: u32) -> Option<u32> {
        self.last.map(|(prev, _)| t_us_delta(prev, t_us))
    }

    /// The last timestamp and its unwrapped value.
    pub fn last(&self) -> Option<(u32, u64)> {
        self.last
    }

    /// Continues the timeline from `t_us` at the unwrapped time `at` instead of stepping to
    /// it: after a board reset the new clock opens a segment at a time the caller chooses
    /// (SPEC.md section 7.1).
    pub fn restart_at(&mut self, t_us: u32, at: u64) {
        self.last = Some((t_us, at));
    }
}

/// Shortest forward step of board time that is checked against the sequence counter, us.
pub const RESET_CHECK_MIN_US: u32 = 1_000_000;

/// The board-reset rule of SPEC.md section 7.1. `dt_us` is `(t_us - last_t_us) mod 2^32`
/// and `dseq` is `(seq - last_seq) mod 2^16` between a sample frame and the last accepted
/// one of the same board; `rate_mhz` the descriptor's sample rate. A reset when
///
/// - board time went back: `dt_us >= 2^31` (a forward step that long, 35.8 minutes, is
///   indistinguishable from one backwards);
/// - or it jumped forward by at least 1 s and 8 periods while the counter disagrees:
///   with `k = dt_us * rate / 10^6` periods elapsed, no `dseq + 65536 j` lies within
///   `2 + k / 1000` periods of `k` (two periods of jitter, 1000 ppm of clock-rate error).
///
/// So a board that kept running through a pulled cable (its counter ran on with its
/// clock) is a gap, not a reset, however long the outage; a board that restarted after
/// more than 2^31 us of uptime, whose new clock happens to lie ahead of the old one, is a
/// reset unless its counter agrees by coincidence (probability `2 (2 + k/1000) / 65536`:
/// 0.02 % after a 10 s outage, 1.3 % at the longest, 2^31 us at 200 Hz). A repeated
/// timestamp (`dt_us == 0`) is neither: it is the caller's duplicate. With `rate_mhz == 0`
/// only the first rule applies. Integer arithmetic only (no_std, no rounding modes).
pub const fn is_board_reset(dt_us: u32, dseq: u16, rate_mhz: u32) -> bool {
    if dt_us >= 1 << 31 {
        return true;
    }
    if rate_mhz == 0 || dt_us < RESET_CHECK_MIN_US {
        return false;
    }
    // Periods elapsed, in thousandths: dt[us] * rate[mHz] / 10^6.
    let k_milli = (dt_us as u128 * rate_mhz as u128 / 1_000_000) as i128;
    if k_milli < 8_000 {
        return false;
    }
    const CYCLE: i128 = 65_536_000;
    let mut e = (k_milli - dseq as i128 * 1000) % CYCLE;
    if e < 0 {
        e += CYCLE;
    }
    if e >= CYCLE / 2 {
        e -= CYCLE;
    }
    let tolerance = 2_000 + k_milli / 1000;
    e.abs() > tolerance
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_reset_rule() {
        let r = 200_000; // 200 Hz
                         // ordinary steps and short gaps are never resets, whatever the counter says
        assert!(!is_board_reset(5_000, 1, r));
        assert!(!is_board_reset(50_000, 3, r));
        assert!(!is_board_reset(999_999, 0, r));
        // time going back
        assert!(is_board_reset(u32::MAX - 4_999, 1, r));
        assert!(is_board_reset(1 << 31, 0, r));
        assert!(!is_board_reset(
            (1 << 31) - 1,
            ((((1u64 << 31) - 1) / 5000) % 65536) as u16,
            r
        ));
        // a 1 s jump: 200 periods, +- 2.2
        assert!(!is_board_reset(1_000_000, 200, r));
        assert!(!is_board_reset(1_000_000, 202, r));
        assert!(!is_board_reset(1_000_000, 198, r));
        assert!(is_board_reset(1_000_000, 203, r));
        assert!(is_board_reset(1_000_000, 1, r));
        // 60 s = 12,000 periods, +- 14; and a 10-minute outage, counter wrapped once
        assert!(!is_board_reset(60_000_000, 12_014, r));
        assert!(is_board_reset(60_000_000, 12_020, r));
        assert!(!is_board_reset(600_000_000, (120_000 - 65_536) as u16, r));
        assert!(is_board_reset(600_000_000, 0, r));
        // no rate: only time going back
        assert!(!is_board_reset(60_000_000, 1, 0));
        // 8 periods at least: a 1 Hz board's 1 s step is an ordinary one
        assert!(!is_board_reset(1_000_000, 40, 1_000));
    }

    /// The table of SPEC.md section 7.1, row by row.
    #[test]
    fn spec_reset_table() {
        let r = 200_000;
        let case = |t0: u32, s0: u16, t1: u32, s1: u16| {
            is_board_reset(t1.wrapping_sub(t0), s1.wrapping_sub(s0), r)
        };
        assert!(!case(1_000_000, 10, 1_005_000, 11));
        assert!(case(11_000_000, 2016, 40, 0));
        assert!(case(2_500_045_000, 41257, 0, 0));
        assert!(!case(4_000_495_000, 65099, 4_005_500_000, 564));
        assert!(!case(4_294_964_296, 7, 2_000, 8));
    }

    #[test]
    fn unwraps_across_the_2_pow_32_boundary() {
        let mut u = TimestampUnwrapper::new();
        assert_eq!(u.unwrap(u32::MAX - 4_999), 4_294_962_296);
        // 5000 us later the counter has wrapped to 0: 2^32 - 5000 + 5000 = 2^32.
        assert_eq!(u.unwrap(0), 4_294_967_296);
        assert_eq!(u.unwrap(5_000), 4_294_972_296);
        assert_eq!(t_us_delta(u32::MAX, 0), 1);
        assert_eq!(t_us_delta(4_294_962_296, 3_704), 8_704);
    }

    #[test]
    fn a_restart_continues_from_the_chosen_time() {
        let mut u = TimestampUnwrapper::new();
        assert_eq!(u.step_to(7), None);
        u.unwrap(4_000_000_000);
        // The board restarted: its clock is back near 0.
        assert_eq!(u.step_to(40), Some(294_967_336));
        u.restart_at(40, 5_000_000_000);
        assert_eq!(u.last(), Some((40, 5_000_000_000)));
        assert_eq!(u.unwrap(5_040), 5_000_005_000);
    }
}
