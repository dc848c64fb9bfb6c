//! The `[board]` section: what the daemon expects of the board before (or instead of) its
//! descriptor frame: the number of gyros, each gyro's mounting, fallback scale factors and
//! the nominal rate. Raw serde struct ([`BoardRaw`]), validated type ([`BoardConfig`]) and
//! the validation, owned here beside the front end that uses them; `config/vgyro.toml`
//! documents every key with its unit.

use crate::config::key::KeyError;
use crate::estimation::mounting::Mat3;
use serde::Deserialize;

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct BoardRaw {
    n_gyros: Option<usize>,
    #[serde(default)]
    gyro: Vec<GyroRaw>,
    /// Fallback scale factors for a capture that starts without a descriptor.
    #[serde(default)]
    scale: Option<ScaleRaw>,
    nominal_rate_hz: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct GyroRaw {
    mounting: Option<[[f64; 3]; 3]>,
    rotation_deg: Option<[f64; 3]>,
}

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaleRaw {
    gyro_rad_s_per_count: f64,
    accel_m_s2_per_count: f64,
    mag_ut_per_count: f64,
    sample_rate_hz: f64,
}

/// Scale factors used until (or instead of) a descriptor frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FallbackScale {
    pub gyro_rad_s_per_count: f64,
    pub accel_m_s2_per_count: f64,
    pub mag_ut_per_count: f64,
    pub sample_rate_hz: f64,
}

/// The board as the daemon sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardConfig {
    /// Expected number of gyros; `None` takes it from the descriptor.
    pub n_gyros: Option<usize>,
    /// Mounting matrix of each gyro (rows: its sensing axes in the body frame). Gyros
    /// without an entry are aligned (identity).
    pub mounting: Vec<Mat3>,
    pub fallback_scale: Option<FallbackScale>,
    /// Nominal sample rate used for gap detection before a descriptor arrives, Hz.
    pub nominal_rate_hz: f64,
}

impl BoardConfig {
    /// Mounting of gyro `i` (identity when not configured).
    pub fn mounting_of(&self, i: usize) -> Mat3 {
        self.mounting
            .get(i)
            .copied()
            .unwrap_or(crate::estimation::mounting::IDENTITY)
    }
}

impl BoardRaw {
    /// The validated board; errors name the key under `board.`.
    pub fn validate(&self) -> Result<BoardConfig, KeyError> {
        let b = self;
        if let Some(n) = b.n_gyros {
            if !(1..=vgyro_protocol::MAX_GYROS).contains(&n) {
                return Err(KeyError::new(
                    "board.n_gyros",
                    format!("{n} is outside 1..=16"),
                ));
            }
            if b.gyro.len() > n {
                return Err(KeyError::new(
                    "board.gyro",
                    format!("{} [[board.gyro]] entries for n_gyros = {n}", b.gyro.len()),
                ));
            }
        }
        if b.gyro.len() > vgyro_protocol::MAX_GYROS {
            return Err(KeyError::new("board.gyro", "more than 16 gyros"));
        }
        let mut mounting = Vec::with_capacity(b.gyro.len());
        for (i, g) in b.gyro.iter().enumerate() {
            let key_m = format!("board.gyro[{i}].mounting");
            let m = match (g.mounting, g.rotation_deg) {
                (Some(_), Some(_)) => {
                    return Err(KeyError::new(
                        &key_m,
                        "give either `mounting` or `rotation_deg`, not both",
                    ))
                }
                (Some(m), None) => m,
                (None, Some(rpy)) => crate::estimation::mounting::from_rpy_deg(rpy),
                (None, None) => crate::estimation::mounting::IDENTITY,
            };
            crate::estimation::mounting::check(&m).map_err(|e| KeyError::new(&key_m, e))?;
            mounting.push(m);
        }
        let fallback_scale = match b.scale {
            None => None,
            Some(s) => {
                for (k, v) in [
                    ("gyro_rad_s_per_count", s.gyro_rad_s_per_count),
                    ("accel_m_s2_per_count", s.accel_m_s2_per_count),
                    ("mag_ut_per_count", s.mag_ut_per_count),
                    ("sample_rate_hz", s.sample_rate_hz),
                ] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(KeyError::new(
                            format!("board.scale.{k}"),
                            format!("{v} must be > 0"),
                        ));
                    }
                }
                Some(FallbackScale {
                    gyro_rad_s_per_count: s.gyro_rad_s_per_count,
                    accel_m_s2_per_count: s.accel_m_s2_per_count,
                    mag_ut_per_count: s.mag_ut_per_count,
                    sample_rate_hz: s.sample_rate_hz,
                })
            }
        };
        let nominal_rate_hz = b.nominal_rate_hz.unwrap_or(200.0);
        if !(nominal_rate_hz.is_finite() && nominal_rate_hz > 0.0) {
            return Err(KeyError::new(
                "board.nominal_rate_hz",
                format!("{nominal_rate_hz} must be > 0"),
            ));
        }
        Ok(BoardConfig {
            n_gyros: b.n_gyros,
            mounting,
            fallback_scale,
            nominal_rate_hz,
        })
    }
}
