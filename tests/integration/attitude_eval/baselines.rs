//! What users run today, fed the same samples as the attitude filter: Madgwick and Mahony
//! from the `ahrs` crate (0.7, nalgebra 0.33, `f64`) and the revised Madgwick of
//! xioTechnologies' Fusion through `imu-fusion` (0.2.6, a pure-Rust port, `f32`), and a
//! small grid search of their gains.
//!
//! Frame conventions, and the conversion to the project's (body -> ENU, `[w, x, y, z]`):
//! - `ahrs`: `UnitQuaternion` (nalgebra: `Quaternion::new(w, i, j, k)`, indexed `[i, j, k,
//!   w]`) rotates body vectors into an earth frame whose z is Up (the accelerometer model is
//!   `C' [0, 0, 1]`) and whose x is the horizontal magnetic field (the reference
//!   `b = [|h_xy|, 0, h_z]`): North-West-Up. ENU from NWU is `Rz(+90 deg)`:
//!   `v_enu = [-v_y, v_x, v_z]`, so `q_enu = Exp(pi/2 e_z) (x) q_nwu`, and the initial
//!   `q_nwu = Exp(-pi/2 e_z) (x) q_enu`. (Declination is 0 in every scenario, so magnetic
//!   and true North agree.) Both use the full 3D magnetometer every sample (the held
//!   reading between fresh ones) and a fixed sample period (the board's `dt`); a board
//!   without a magnetometer (the held reading stays zero) gets `update_imu` (gyro and
//!   accelerometer).
//! - `imu-fusion` with `FusionConvention::ENU`: its quaternion rotates body into ENU (the
//!   gravity model `C' e_z`, the magnetic model `-C' e_x`, West), the project's convention
//!   as is. Units: gyro deg/s, accelerometer in g (9.80665 m/s^2), magnetometer any.
//!   Settings as Fusion's README recommends: gain tuned, gyro range 250 deg/s (the
//!   simulator's full scale), acceleration and magnetic rejection 10 deg, recovery trigger
//!   period 5 s; its gyro offset algorithm (`FusionOffset`) runs too.
//!
//! All three start at the true initial attitude (as the project's filter does in the
//! manoeuvre), Fusion with its start-up gain ramp skipped.
#![allow(dead_code)]

use super::harness::{Quat, Rec};
use ahrs::Ahrs;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use vgyro::estimation::math as quat;

/// `Exp(pi/2 e_z)`.
fn q_z90() -> Quat {
    quat::qexp(&[0.0, 0.0, std::f64::consts::FRAC_PI_2])
}

/// NWU quaternion (nalgebra) to the project's ENU `[w, x, y, z]`.
pub fn nwu_to_enu(q: &UnitQuaternion<f64>) -> Quat {
    let q = q.quaternion();
    quat::qmul(&q_z90(), &[q.w, q.i, q.j, q.k])
}

/// The project's ENU quaternion to an `ahrs` NWU one.
pub fn enu_to_nwu(q: &Quat) -> UnitQuaternion<f64> {
    let p = quat::qmul(&quat::qconj(&q_z90()), q);
    UnitQuaternion::from_quaternion(Quaternion::new(p[0], p[1], p[2], p[3]))
}

fn v(x: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(x[0], x[1], x[2])
}

/// A baseline filter and its gains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Gains {
    Madgwick { beta: f64 },
    Mahony { kp: f64, ki: f64 },
    Fusion { gain: f64 },
}

impl Gains {
    pub fn name(&self) -> &'static str {
        match self {
            Gains::Madgwick { .. } => "Madgwick (ahrs 0.7)",
            Gains::Mahony { .. } => "Mahony (ahrs 0.7)",
            Gains::Fusion { .. } => "Fusion (imu-fusion 0.2.6)",
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Gains::Madgwick { beta } => format!("beta = {beta:.4}"),
            Gains::Mahony { kp, ki } => format!("kp = {kp:.4}, ki = {ki}"),
            Gains::Fusion { gain } => format!("gain = {gain:.4}"),
        }
    }
}

/// One running baseline.
pub enum Baseline {
    Madgwick(ahrs::Madgwick<f64>),
    Mahony(ahrs::Mahony<f64>),
    Fusion(Box<imu_fusion::Fusion>),
}

const G: f64 = 9.806_65;

impl Baseline {
    /// Starts at `q0` (body -> ENU) with sample period `dt` (s).
    pub fn new(g: Gains, dt: f64, q0: &Quat) -> Baseline {
        match g {
            Gains::Madgwick { beta } => {
                Baseline::Madgwick(ahrs::Madgwick::new_with_quat(dt, beta, enu_to_nwu(q0)))
            }
            Gains::Mahony { kp, ki } => {
                Baseline::Mahony(ahrs::Mahony::new_with_quat(dt, kp, ki, enu_to_nwu(q0)))
            }
            Gains::Fusion { gain } => {
                let settings = imu_fusion::FusionAhrsSettings {
                    convention: imu_fusion::FusionConvention::ENU,
                    gain: gain as f32,
                    gyr_range: 250.0,
                    acc_rejection: 10.0,
                    mag_rejection: 10.0,
                    recovery_trigger_period: (5.0 / dt).round() as i32,
                };
                let rate = (1.0 / dt).round() as u32;
                let mut f = imu_fusion::Fusion::new(rate, settings);
                f.ahrs.quaternion = imu_fusion::FusionQuaternion {
                    w: q0[0] as f32,
                    x: q0[1] as f32,
                    y: q0[2] as f32,
                    z: q0[3] as f32,
                };
                f.ahrs.initialising = false;
                f.ahrs.ramped_gain = gain as f32;
                Baseline::Fusion(Box::new(f))
            }
        }
    }

    /// One sample; the attitude body -> ENU.
    pub fn step(&mut self, r: &Rec) -> Quat {
        match self {
            Baseline::Madgwick(f) => {
                let ok = if r.mag_last == [0.0; 3] {
                    f.update_imu(&v(&r.fused), &v(&r.accel)).is_ok()
                } else {
                    f.update(&v(&r.fused), &v(&r.accel), &v(&r.mag_last))
                        .is_ok()
                };
                if !ok {
                    f.update_gyro(&v(&r.fused));
                }
                nwu_to_enu(&f.quat)
            }
            Baseline::Mahony(f) => {
                let ok = if r.mag_last == [0.0; 3] {
                    f.update_imu(&v(&r.fused), &v(&r.accel)).is_ok()
                } else {
                    f.update(&v(&r.fused), &v(&r.accel), &v(&r.mag_last))
                        .is_ok()
                };
                if !ok {
                    f.update_gyro(&v(&r.fused));
                }
                nwu_to_enu(&f.quat)
            }
            Baseline::Fusion(f) => {
                let fv = |x: [f64; 3], k: f64| imu_fusion::FusionVector {
                    x: (x[0] * k) as f32,
                    y: (x[1] * k) as f32,
                    z: (x[2] * k) as f32,
                };
                let gyr = fv(r.fused, 180.0 / std::f64::consts::PI);
                f.update_by_duration_seconds(
                    gyr,
                    fv(r.accel, 1.0 / G),
                    fv(r.mag_last, 1.0),
                    r.dt_s as f32,
                );
                let q = f.quaternion();
                let q = [
                    f64::from(q.w),
                    f64::from(q.x),
                    f64::from(q.y),
                    f64::from(q.z),
                ];
                quat::qnormalize(&q).unwrap_or(quat::IDENTITY_Q)
            }
        }
    }
}

/// The gain grids searched (log-spaced, a factor of about 2 apart).
pub fn grid(kind: &str) -> Vec<Gains> {
    log_grid(kind, 11, 1e-3, 1e-2)
}

/// `kind`'s grid of `n` log-spaced gains: Madgwick's beta and Fusion's gain from `lo` to 1,
/// Mahony's kp from `kp_lo` to 10 (each with five ki).
fn log_grid(kind: &str, n: usize, lo: f64, kp_lo: f64) -> Vec<Gains> {
    let logs = |lo: f64, hi: f64| -> Vec<f64> {
        (0..n)
            .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
            .collect()
    };
    match kind {
        "madgwick" => logs(lo, 1.0)
            .into_iter()
            .map(|beta| Gains::Madgwick { beta })
            .collect(),
        "mahony" => {
            let mut g = Vec::new();
            for kp in logs(kp_lo, 10.0) {
                for ki in [0.0, 1e-4, 1e-3, 1e-2, 1e-1] {
                    g.push(Gains::Mahony { kp, ki });
                }
            }
            g
        }
        _ => logs(lo, 1.0)
            .into_iter()
            .map(|gain| Gains::Fusion { gain })
            .collect(),
    }
}

/// What a tuning minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// The total attitude error (rotation angle).
    Total,
    /// The tilt error `sqrt(roll^2 + pitch^2)` (heading-frame axes): for boards without a
    /// magnetometer, whose yaw no filter can observe.
    Tilt,
}

/// The grids of [`grid`] extended a decade down (13 points each, same spacing in log): on
/// the platform scenarios the best gains sit at the lower end of the narrow grid.
pub fn grid_wide(kind: &str) -> Vec<Gains> {
    log_grid(kind, 13, 1e-4, 1e-3)
}

/// RMS total attitude error (rad) of `g` on `recs`, over samples with `t >= from_s`.
pub fn rms_of(g: Gains, recs: &[Rec], from_s: f64) -> f64 {
    rms_by(g, recs, from_s, Metric::Total)
}

/// RMS of `metric` (rad) of `g` on `recs`, over samples with `t >= from_s`.
pub fn rms_by(g: Gains, recs: &[Rec], from_s: f64, metric: Metric) -> f64 {
    let Some(first) = recs.first() else {
        return f64::NAN;
    };
    let mut b = Baseline::new(g, first.dt_s, &first.q_true);
    let (mut s, mut n) = (0.0, 0usize);
    for r in recs {
        let q = b.step(r);
        if r.t_s >= from_s {
            let e2 = match metric {
                Metric::Total => super::harness::angle_error(&r.q_true, &q).powi(2),
                Metric::Tilt => {
                    let e = super::harness::axis_errors(&r.q_true, &q);
                    e[0] * e[0] + e[1] * e[1]
                }
            };
            s += e2;
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

/// The grid point of `kind` with the lowest RMS total error on `recs` (a diverged run, NaN,
/// never wins), and that RMS (rad).
pub fn tune(kind: &str, recs: &[Rec], from_s: f64) -> (Gains, f64) {
    tune_by(&grid(kind), recs, from_s, Metric::Total)
}

/// As [`tune`], minimising `metric` over `grid`.
pub fn tune_by(grid: &[Gains], recs: &[Rec], from_s: f64, metric: Metric) -> (Gains, f64) {
    let mut best = (grid[0], f64::INFINITY);
    for &g in grid {
        let e = rms_by(g, recs, from_s, metric);
        if e < best.1 {
            best = (g, e);
        }
    }
    best
}
