//! Unit conversions between datasheet units and SI, one definition for the whole crate
//! (`docs/MODELS.md`, "Units and noise terms").
//!
//! | term | SI | datasheet |
//! | --- | --- | --- |
//! | ARW, white rate noise `N` | rad/sqrt(s) | deg/sqrt(h) |
//! | bias instability `B` | rad/s | deg/h |
//! | RRW `K` | rad/s/sqrt(s) | deg/h/sqrt(h) |
//! | quantization `Q` | rad | arcsec |
//! | rate ramp `R` | rad/s^2 | deg/h^2 |

use std::f64::consts::PI;

/// One degree in radians.
pub const DEG: f64 = PI / 180.0;
/// 1 deg/sqrt(h) in rad/sqrt(s).
pub const DEG_PER_SQRT_H: f64 = DEG / 60.0;
/// 1 deg/h in rad/s.
pub const DEG_PER_H: f64 = DEG / 3600.0;
/// 1 deg/h/sqrt(h) in rad/s/sqrt(s).
pub const DEG_PER_H_PER_SQRT_H: f64 = DEG / 3600.0 / 60.0;
/// 1 arcsec in rad.
pub const ARCSEC: f64 = DEG / 3600.0;
/// 1 deg/h^2 in rad/s^2.
pub const DEG_PER_H2: f64 = DEG / 3600.0 / 3600.0;
/// sqrt(2 ln 2 / pi): the Allan-deviation floor of flicker rate noise per unit of B.
pub const BIAS_INSTABILITY_FLOOR: f64 = 0.664_282_470_267_960_1;
/// Standard gravity, m/s^2.
pub const STANDARD_GRAVITY: f64 = 9.806_65;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_match_the_filters_note() {
        assert!((DEG_PER_SQRT_H - 2.908_882_086_657_216e-4).abs() < 1e-18);
        assert!((DEG_PER_H - 4.848_136_811_095_36e-6).abs() < 1e-19);
        assert!((DEG_PER_H_PER_SQRT_H - 8.080_228_018_492_267e-8).abs() < 1e-21);
        let floor = (2.0 * std::f64::consts::LN_2 / PI).sqrt();
        assert!((BIAS_INSTABILITY_FLOOR - floor).abs() < 1e-15);
    }
}
