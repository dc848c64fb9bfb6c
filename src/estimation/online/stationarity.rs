//! [`Stationarity`]: is the board at rest during this second? Decides which 1 Hz seconds may
//! enter the online Allan accumulators (motion would bias every noise term upwards).
//!
//! Inputs per board second (all computed by the filter thread from the board-rate samples of
//! that second): the accelerometer mean `a` and per-axis standard deviation `s_a` (m/s^2,
//! body frame) and the mean body rate `w` (rad/s; the plain average of the gyros or the fused
//! rate). A second is *raw-stationary* when all of
//!
//! ```text
//! | |a| - g |          <= accel_norm_tol_m_s2       (only gravity acts)
//! max_axis s_a         <= accel_std_max_m_s2        (no vibration, no handling)
//! |w|                  <= rate_max_deg_s * DEG      (not turning; includes the gyro biases)
//! |w - w_prev|         <= rate_change_max_deg_s * DEG (no slow rotation onset)
//! ```
//!
//! hold, and every input is finite. Hysteresis: the detector reports
//! [`Verdict::Stationary`] only after `hold_s` raw-stationary seconds in a row, so the first
//! `hold_s - 1` seconds after motion (settling, ringing of the mount) are never used; one
//! non-stationary second resets the count. The rate threshold must exceed the largest
//! turn-on bias plus the Earth rate (15 deg/h), which the default 1 deg/s does for any MEMS
//! gyro. Known limit: the seconds just before a detected motion onset are already accepted
//! (no look-ahead delay line).

use crate::estimation::units;

/// Thresholds of the stationarity detector (config `[online.stationarity]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationaritySettings {
    /// Local gravity, m/s^2. Default 9.80665.
    pub gravity_m_s2: f64,
    /// Largest allowed `| |a_mean| - g |`, m/s^2. Default 0.3.
    pub accel_norm_tol_m_s2: f64,
    /// Largest allowed per-axis accelerometer standard deviation within the second, m/s^2.
    /// Default 0.05 (a 100 ug/sqrt(Hz) sensor at 200 Hz shows ~0.014).
    pub accel_std_max_m_s2: f64,
    /// Largest allowed magnitude of the mean body rate, deg/s. Default 1.
    pub rate_max_deg_s: f64,
    /// Largest allowed change of the mean body rate from the previous second, deg/s.
    /// Default 0.2.
    pub rate_change_max_deg_s: f64,
    /// Raw-stationary seconds in a row before seconds are accepted (>= 1). Default 5.
    pub hold_s: u32,
}

impl Default for StationaritySettings {
    fn default() -> Self {
        Self {
            gravity_m_s2: units::STANDARD_GRAVITY,
            accel_norm_tol_m_s2: 0.3,
            accel_std_max_m_s2: 0.05,
            rate_max_deg_s: 1.0,
            rate_change_max_deg_s: 0.2,
            hold_s: 5,
        }
    }
}

impl StationaritySettings {
    /// `Err((key, value, requirement))` for the first invalid setting (the value as
    /// configured, in the key's unit).
    pub(crate) fn check(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let positive = [
            ("stationarity.gravity_m_s2", self.gravity_m_s2),
            ("stationarity.accel_norm_tol_m_s2", self.accel_norm_tol_m_s2),
            ("stationarity.accel_std_max_m_s2", self.accel_std_max_m_s2),
            ("stationarity.rate_max_deg_s", self.rate_max_deg_s),
            (
                "stationarity.rate_change_max_deg_s",
                self.rate_change_max_deg_s,
            ),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, v, "finite and > 0"));
            }
        }
        if self.hold_s == 0 {
            return Err(("stationarity.hold_s", 0.0, ">= 1 s"));
        }
        Ok(())
    }
}

/// Why a second is not (yet) accepted as stationary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Motion {
    /// An input was NaN or infinite.
    NonFinite,
    /// `| |a| - g |` too large: linear acceleration or a bad accelerometer.
    AccelNorm,
    /// Accelerometer spread within the second too large: vibration or handling.
    AccelStd,
    /// The mean rate is too large: turning.
    Rate,
    /// The mean rate changed too much since the previous second.
    RateChange,
}

/// The detector's decision for one second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Verdict {
    /// Accepted: `hold_s` or more raw-stationary seconds in a row, this one included.
    Stationary,
    /// Raw-stationary, but the run (`run_s` seconds so far) is shorter than `hold_s`.
    Settling { run_s: u32 },
    /// Not stationary, with the first failed test.
    Moving(Motion),
}

impl Verdict {
    /// True only for [`Verdict::Stationary`].
    pub fn is_stationary(&self) -> bool {
        matches!(self, Verdict::Stationary)
    }
}

/// Stationarity detector with hysteresis (see the module doc).
#[derive(Debug, Clone)]
pub struct Stationarity {
    s: StationaritySettings,
    run_s: u32,
    prev_rate: Option<[f64; 3]>,
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl Stationarity {
    /// A detector with `settings` (validated by [`super::OnlineNoise::new`]; invalid
    /// thresholds simply reject every second).
    pub fn new(settings: StationaritySettings) -> Self {
        Self {
            s: settings,
            run_s: 0,
            prev_rate: None,
        }
    }

    /// The raw (single-second) test, without hysteresis.
    pub fn classify(
        &self,
        accel_mean: [f64; 3],
        accel_std: [f64; 3],
        rate_mean: [f64; 3],
    ) -> Result<(), Motion> {
        let all = accel_mean.iter().chain(&accel_std).chain(&rate_mean);
        if all.clone().any(|v| !v.is_finite()) {
            return Err(Motion::NonFinite);
        }
        let s = &self.s;
        if (norm(&accel_mean) - s.gravity_m_s2).abs() > s.accel_norm_tol_m_s2 {
            return Err(Motion::AccelNorm);
        }
        if accel_std.iter().any(|&v| v > s.accel_std_max_m_s2) {
            return Err(Motion::AccelStd);
        }
        if norm(&rate_mean) > s.rate_max_deg_s * units::DEG {
            return Err(Motion::Rate);
        }
        if let Some(p) = self.prev_rate {
            let d = [0, 1, 2].map(|a| rate_mean[a] - p[a]);
            if norm(&d) > s.rate_change_max_deg_s * units::DEG {
                return Err(Motion::RateChange);
            }
        }
        Ok(())
    }

    /// One second: the raw test plus hysteresis. Updates the previous-rate memory (a
    /// non-finite rate clears it, so the next second has no change test).
    pub fn update(
        &mut self,
        accel_mean: [f64; 3],
        accel_std: [f64; 3],
        rate_mean: [f64; 3],
    ) -> Verdict {
        let raw = self.classify(accel_mean, accel_std, rate_mean);
        self.prev_rate = rate_mean.iter().all(|v| v.is_finite()).then_some(rate_mean);
        match raw {
            Err(m) => {
                self.run_s = 0;
                Verdict::Moving(m)
            }
            Ok(()) => {
                self.run_s = self.run_s.saturating_add(1);
                if self.run_s >= self.s.hold_s {
                    Verdict::Stationary
                } else {
                    Verdict::Settling { run_s: self.run_s }
                }
            }
        }
    }

    /// Forget the run and the previous rate (e.g. after a data gap).
    pub fn reset(&mut self) {
        self.run_s = 0;
        self.prev_rate = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = units::STANDARD_GRAVITY;
    const REST: [f64; 3] = [0.0, 0.0, G];
    const QUIET: [f64; 3] = [0.01; 3];
    const ZERO: [f64; 3] = [0.0; 3];

    fn detector(hold_s: u32) -> Stationarity {
        Stationarity::new(StationaritySettings {
            hold_s,
            ..StationaritySettings::default()
        })
    }

    #[test]
    fn each_threshold_rejects_its_own_violation() {
        let d = detector(1);
        assert_eq!(d.classify(REST, QUIET, ZERO), Ok(()));
        // Tilted board, same |a|: still at rest.
        let tilt = [G * 0.6, 0.0, G * 0.8];
        assert_eq!(d.classify(tilt, QUIET, ZERO), Ok(()));
        // 0.31 m/s^2 of linear acceleration along z breaks the 0.3 norm tolerance.
        assert_eq!(
            d.classify([0.0, 0.0, G + 0.31], QUIET, ZERO),
            Err(Motion::AccelNorm)
        );
        assert_eq!(
            d.classify(REST, [0.01, 0.06, 0.01], ZERO),
            Err(Motion::AccelStd)
        );
        // 1.01 deg/s about x > 1 deg/s.
        let w = [1.01 * units::DEG, 0.0, 0.0];
        assert_eq!(d.classify(REST, QUIET, w), Err(Motion::Rate));
        assert_eq!(
            d.classify([f64::NAN, 0.0, G], QUIET, ZERO),
            Err(Motion::NonFinite)
        );
    }

    #[test]
    fn rate_change_uses_the_previous_second() {
        let mut d = detector(1);
        assert_eq!(d.update(REST, QUIET, ZERO), Verdict::Stationary);
        // 0.5 deg/s total is below the 1 deg/s limit but a 0.5 deg/s jump > 0.2.
        let w = [0.3 * units::DEG, 0.4 * units::DEG, 0.0];
        assert_eq!(
            d.update(REST, QUIET, w),
            Verdict::Moving(Motion::RateChange)
        );
        // Holding that rate is fine (e.g. a constant bias).
        assert_eq!(d.update(REST, QUIET, w), Verdict::Stationary);
    }

    #[test]
    fn hysteresis_needs_hold_s_seconds_in_a_row() {
        let mut d = detector(3);
        assert_eq!(d.update(REST, QUIET, ZERO), Verdict::Settling { run_s: 1 });
        assert_eq!(d.update(REST, QUIET, ZERO), Verdict::Settling { run_s: 2 });
        assert_eq!(d.update(REST, QUIET, ZERO), Verdict::Stationary);
        assert_eq!(d.update(REST, QUIET, ZERO), Verdict::Stationary);
        assert_eq!(
            d.update(REST, [0.2; 3], ZERO),
            Verdict::Moving(Motion::AccelStd)
        );
        assert_eq!(d.update(REST, QUIET, ZERO), Verdict::Settling { run_s: 1 });
    }

    #[test]
    fn settings_check_names_the_key() {
        let bad = StationaritySettings {
            accel_std_max_m_s2: -1.0,
            ..StationaritySettings::default()
        };
        assert_eq!(
            bad.check(),
            Err(("stationarity.accel_std_max_m_s2", -1.0, "finite and > 0"))
        );
        let bad = StationaritySettings {
            hold_s: 0,
            ..StationaritySettings::default()
        };
        assert_eq!(bad.check(), Err(("stationarity.hold_s", 0.0, ">= 1 s")));
    }
}
