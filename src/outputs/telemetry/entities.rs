//! The entity paths of a vgyro recording, their units and what they hold. Source 0 has
//! no prefix; another source `k` is under `/source{k}/` (several ports).
//!
//! | path | archetype | values |
//! |---|---|---|
//! | `/rates/gyro/g{i}` | Scalars x3 | gyro i's raw rate, body frame, deg/s (i from 1) |
//! | `/rates/average` | Scalars x3 | plain average of the valid gyros, deg/s |
//! | `/rates/olc` | Scalars x3 | optimal fixed combination, deg/s |
//! | `/rates/kalman` | Scalars x3 | Kalman virtual gyro, deg/s |
//! | `/rates/kalman_std` | Scalars x3 | its 1-sigma, deg/s |
//! | `/rates/corrected` | Scalars x3 | virtual gyro minus the attitude filter's bias, deg/s |
//! | `/attitude/rpy` | Scalars x3 | roll, pitch, yaw (ZYX, body -> ENU), deg |
//! | `/attitude/rpy_std` | Scalars x3 | attitude error 1-sigma, body axes, deg |
//! | `/attitude/bias` | Scalars x3 | residual bias estimate, deg/h |
//! | `/attitude/bias_std` | Scalars x3 | its 1-sigma, deg/h |
//! | `/attitude/rejected` | Scalars x2 | 1 when the accelerometer / magnetometer was distrusted |
//! | `/world/body` | Transform3D | attitude quaternion, body -> ENU |
//! | `/world/body/box`, `/world/body/axes` | Boxes3D, Arrows3D (static) | the body model |
//! | `/world/body/accel`, `/world/body/mag` | Arrows3D | measured vectors, body frame, m/s^2 / 10 and uT / 50 |
//! | `/sensors/accel` | Scalars x3 | accelerometer, m/s^2 |
//! | `/sensors/mag` | Scalars x3 | magnetometer, uT |
//! | `/noise/arw`, `/noise/bias_instability`, `/noise/rrw` | Scalars x N | online estimates per gyro: deg/sqrt(h), deg/h, deg/h/sqrt(h) |
//! | `/noise/rho_n`, `/noise/rho_b` | Scalars x N(N-1)/2 | measured correlations, pairs (1,2), (1,3), ... |
//! | `/noise/table` | TextDocument | the same as a markdown table, with sigmas and bounds |
//! | `/allan/g{i}` | LineStrips2D | online Allan deviation per axis: x = 2 log10(tau / s), y = -log10(ADEV / (deg/h)) (a 2D view's y points down) |
//! | `/allan/grid` | LineStrips2D + Points2D (static) | decade grid with labels |
//! | `/health/frames_per_s` | Scalars | frames decoded per second |
//! | `/health/counters` | Scalars x9 | CRC errors, resyncs, gaps, ring drops, output drops, viewer-queue drops (messages), viewer-link drops (Rerun messages), disconnects, board resets (cumulative) |
//! | `/health/step_p99_us` | Scalars | filter step time p99 over the last board second, us |
//! | `/health/output_lag_ms` | Scalars | host receive -> the sample's outputs sent (UDP datagram out of the filter thread), p99 over the health period, ms (no row without samples) |
//! | `/events` | TextLog | retunes of the estimators |
//!
//! Rates are in deg/s here (a person reads the viewer); the CSV and UDP outputs stay in SI.

/// The prefix of source `k`'s entities.
pub fn prefix(source: u8) -> String {
    if source == 0 {
        String::new()
    } else {
        format!("/source{source}")
    }
}

pub const AVERAGE: &str = "/rates/average";
pub const OLC: &str = "/rates/olc";
pub const KALMAN: &str = "/rates/kalman";
pub const KALMAN_STD: &str = "/rates/kalman_std";
pub const CORRECTED: &str = "/rates/corrected";
pub const RPY: &str = "/attitude/rpy";
pub const RPY_STD: &str = "/attitude/rpy_std";
pub const BIAS: &str = "/attitude/bias";
pub const BIAS_STD: &str = "/attitude/bias_std";
pub const REJECTED: &str = "/attitude/rejected";
pub const BODY: &str = "/world/body";
pub const BODY_BOX: &str = "/world/body/box";
pub const BODY_AXES: &str = "/world/body/axes";
pub const BODY_ACCEL: &str = "/world/body/accel";
pub const BODY_MAG: &str = "/world/body/mag";
pub const ACCEL: &str = "/sensors/accel";
pub const MAG: &str = "/sensors/mag";
pub const ARW: &str = "/noise/arw";
pub const BIAS_INSTABILITY: &str = "/noise/bias_instability";
pub const RRW: &str = "/noise/rrw";
pub const RHO_N: &str = "/noise/rho_n";
pub const RHO_B: &str = "/noise/rho_b";
pub const NOISE_TABLE: &str = "/noise/table";
pub const ALLAN_GRID: &str = "/allan/grid";
pub const FRAMES_PER_S: &str = "/health/frames_per_s";
pub const COUNTERS: &str = "/health/counters";
pub const STEP_P99: &str = "/health/step_p99_us";
pub const OUTPUT_LAG: &str = "/health/output_lag_ms";
pub const EVENTS: &str = "/events";

/// Series names of `/health/counters`, in order.
pub const COUNTER_NAMES: [&str; 9] = [
    "crc_errors",
    "resyncs",
    "gaps",
    "ring_drops",
    "output_drops",
    "viewer_queue_drops",
    "viewer_link_drops",
    "disconnects",
    "board_resets",
];

/// `/rates/gyro/g{i}` for gyro index `i` (from 0; the path counts from 1).
pub fn gyro(i: usize) -> String {
    format!("/rates/gyro/g{}", i + 1)
}

/// `/allan/g{i}` for gyro index `i` (from 0).
pub fn allan(i: usize) -> String {
    format!("/allan/g{}", i + 1)
}

/// Pairs (i, j), i < j, in the order of `/noise/rho_*`.
pub fn pairs(n: usize) -> Vec<(usize, usize)> {
    (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .collect()
}
