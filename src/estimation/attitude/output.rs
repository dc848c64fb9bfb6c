//! What the attitude filter reports: [`AttitudeFlags`] (why a sensor was distrusted),
//! [`UpdateOutcome`] (one measurement update), [`AttitudeCounters`] (lifetime totals) and
//! [`AttitudeOutput`] (one step). All fixed size, `Copy`, serialisable.

use serde::Serialize;

/// Bit flags. Accelerometer bits describe the most recent `update_accel`, magnetometer
/// bits the most recent `update_mag`, `GYRO_INVALID` the most recent `predict`;
/// [`AttitudeFilter::step`](super::AttitudeFilter::step) clears them all first, so its
/// output describes that step only.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize)]
#[serde(transparent)]
pub struct AttitudeFlags(pub u32);

impl AttitudeFlags {
    pub const NONE: Self = Self(0);
    /// `| |y_a| - g |` above the norm gate (linear acceleration).
    pub const ACCEL_REJECTED_NORM: Self = Self(1 << 0);
    /// Accelerometer innovation failed the chi-square(3) gate.
    pub const ACCEL_REJECTED_CHI2: Self = Self(1 << 1);
    /// Accelerometer reading not finite, or zero.
    pub const ACCEL_INVALID: Self = Self(1 << 2);
    /// Calibrated field norm outside the gate.
    pub const MAG_REJECTED_NORM: Self = Self(1 << 3);
    /// Field dip (against the estimated vertical) outside the gate.
    pub const MAG_REJECTED_DIP: Self = Self(1 << 4);
    /// Magnetometer innovation failed its chi-square gate.
    pub const MAG_REJECTED_CHI2: Self = Self(1 << 5);
    /// Magnetometer reading not finite, zero after calibration, or without a horizontal
    /// component.
    pub const MAG_INVALID: Self = Self(1 << 6);
    /// Tilt realigned to the accelerometer after `recovery_timeout_s` of rejections.
    pub const ACCEL_RECOVERY: Self = Self(1 << 7);
    /// Yaw realigned to the magnetometer after `recovery_timeout_s` of rejections.
    pub const MAG_RECOVERY: Self = Self(1 << 8);
    /// No attitude yet (waiting for TRIAD or `set_attitude`); nothing was propagated.
    pub const NOT_INITIALISED: Self = Self(1 << 9);
    /// `dt` not finite or <= 0, or the rate not finite: the prediction was skipped.
    pub const GYRO_INVALID: Self = Self(1 << 10);
    /// The automatic TRIAD of `step` failed (not at rest, disturbed or degenerate field);
    /// averaging starts again.
    pub const TRIAD_REJECTED: Self = Self(1 << 11);
    /// Roll and pitch are not aided: no accelerometer update accepted since the filter was
    /// initialised or within the last `recovery_timeout_s` (15 s when recovery is off); the
    /// tilt is the gyro's integral, its covariance grows with it. Always set on a board
    /// without an accelerometer.
    pub const TILT_UNOBSERVABLE: Self = Self(1 << 12);
    /// Yaw is not aided, the same rule with the magnetometer: always set on a board without
    /// one (yaw then starts at 0 with a std of 180/sqrt(3) deg, a uniform angle's).
    pub const YAW_UNOBSERVABLE: Self = Self(1 << 13);
    /// Adaptive accelerometer: the transported mean of the specific force is farther from
    /// `g` than the norm gate plus three of its own std (sustained linear acceleration, or
    /// free fall).
    pub const ACCEL_REJECTED_SUSTAINED: Self = Self(1 << 14);

    const NAMES: [(Self, &'static str); 15] = [
        (Self::ACCEL_REJECTED_NORM, "ACCEL_REJECTED_NORM"),
        (Self::ACCEL_REJECTED_CHI2, "ACCEL_REJECTED_CHI2"),
        (Self::ACCEL_INVALID, "ACCEL_INVALID"),
        (Self::MAG_REJECTED_NORM, "MAG_REJECTED_NORM"),
        (Self::MAG_REJECTED_DIP, "MAG_REJECTED_DIP"),
        (Self::MAG_REJECTED_CHI2, "MAG_REJECTED_CHI2"),
        (Self::MAG_INVALID, "MAG_INVALID"),
        (Self::ACCEL_RECOVERY, "ACCEL_RECOVERY"),
        (Self::MAG_RECOVERY, "MAG_RECOVERY"),
        (Self::NOT_INITIALISED, "NOT_INITIALISED"),
        (Self::GYRO_INVALID, "GYRO_INVALID"),
        (Self::TRIAD_REJECTED, "TRIAD_REJECTED"),
        (Self::TILT_UNOBSERVABLE, "TILT_UNOBSERVABLE"),
        (Self::YAW_UNOBSERVABLE, "YAW_UNOBSERVABLE"),
        (Self::ACCEL_REJECTED_SUSTAINED, "ACCEL_REJECTED_SUSTAINED"),
    ];
    /// Every accelerometer bit (of `update_accel`).
    pub const ACCEL_ALL: Self = Self(0b100_0000_1000_0111);
    /// Every magnetometer bit.
    pub const MAG_ALL: Self = Self(0b1_0111_1000);

    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The names of the set bits, in bit order (for logs).
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .into_iter()
            .filter(move |(f, _)| self.contains(*f))
            .map(|(_, n)| n)
    }
}

impl std::ops::BitOr for AttitudeFlags {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for AttitudeFlags {
    fn bitor_assign(&mut self, rhs: Self) {
        self.0 |= rhs.0;
    }
}

/// The result of one measurement update.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum UpdateOutcome {
    /// Used; `nis` is the normalised innovation squared `nu' S^-1 nu` (dimensionless,
    /// chi-square with 3 dof, or 1 for a heading-only update, when the filter is consistent).
    Accepted { nis: f64 },
    /// Rejected by the chi-square gate past the recovery timeout: the attitude was
    /// realigned by `correction_rad` (tilt for the accelerometer, yaw for the magnetometer).
    Recovered { nis: f64, correction_rad: f64 },
    /// Rejected for the reason in `flags`; `nis` when the gate was reached.
    Rejected {
        flags: AttitudeFlags,
        nis: Option<f64>,
    },
    /// The filter has no attitude yet.
    NotInitialised,
}

impl UpdateOutcome {
    pub fn is_accepted(&self) -> bool {
        matches!(self, Self::Accepted { .. })
    }
}

/// Lifetime totals (never reset, not even by `reset`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct AttitudeCounters {
    pub predictions: u64,
    pub gyro_invalid: u64,
    pub accel_accepted: u64,
    pub accel_rejected_norm: u64,
    pub accel_rejected_chi2: u64,
    pub accel_invalid: u64,
    pub accel_recoveries: u64,
    pub mag_accepted: u64,
    pub mag_rejected_norm: u64,
    pub mag_rejected_dip: u64,
    pub mag_rejected_chi2: u64,
    pub mag_invalid: u64,
    pub mag_recoveries: u64,
    pub triad_rejected: u64,
    pub accel_rejected_sustained: u64,
}

/// The filter's state after a step, SI units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AttitudeOutput {
    /// Attitude body -> ENU, Hamilton `[w, x, y, z]`, `w >= 0`.
    pub q: [f64; 4],
    /// ZYX Euler angles, rad (`C = Rz(yaw) Ry(pitch) Rx(roll)`; yaw counter-clockwise
    /// from East).
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    /// Corrected body rate `u = omega_vg - b_hat` of the last prediction, rad/s.
    pub rate_rad_s: [f64; 3],
    /// Estimated residual bias of the virtual gyro `b_hat`, rad/s, body.
    pub bias_rad_s: [f64; 3],
    /// Diagonal of the 6x6 error covariance: `dtheta` (rad^2, body axes) then `db`
    /// ((rad/s)^2).
    pub covariance_diagonal: [f64; 6],
    pub flags: AttitudeFlags,
    pub counters: AttitudeCounters,
    pub initialised: bool,
    /// The accelerometer's per-sample noise std the filter uses now, m/s^2 (adaptive: the
    /// sensor floor and the estimated vibration; the gates' spread, before the
    /// correlation inflation of the update).
    pub accel_noise_std_m_s2: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn group_masks_hold_exactly_their_sensor_bits() {
        let a = AttitudeFlags::ACCEL_REJECTED_NORM
            | AttitudeFlags::ACCEL_REJECTED_CHI2
            | AttitudeFlags::ACCEL_INVALID
            | AttitudeFlags::ACCEL_RECOVERY
            | AttitudeFlags::ACCEL_REJECTED_SUSTAINED;
        assert_eq!(a, AttitudeFlags::ACCEL_ALL);
        let m = AttitudeFlags::MAG_REJECTED_NORM
            | AttitudeFlags::MAG_REJECTED_DIP
            | AttitudeFlags::MAG_REJECTED_CHI2
            | AttitudeFlags::MAG_INVALID
            | AttitudeFlags::MAG_RECOVERY;
        assert_eq!(m, AttitudeFlags::MAG_ALL);
        let names: Vec<_> = (AttitudeFlags::ACCEL_INVALID | AttitudeFlags::TRIAD_REJECTED)
            .names()
            .collect();
        assert_eq!(names, ["ACCEL_INVALID", "TRIAD_REJECTED"]);
    }
}
