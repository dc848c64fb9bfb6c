//! Truth trajectory: the body rate `omega(t)` (rad/s, body frame) of the motion profile and
//! the exact propagation of the attitude `q` (body -> ENU) from it,
//! `dq/dt = q (x) [0, omega] / 2`.
//!
//! - static: `omega = 0`;
//! - steps: piecewise-constant `omega`; the interval between samples is split at every
//!   step edge and each piece applies `Exp(omega h)`, which is exact;
//! - sine: fixed axis `u`, `omega = A sin(2 pi f t + phi) u`; rotations about one axis
//!   commute, so `q(t_b) = q(t_a) (x) Exp(u (Theta(t_b) - Theta(t_a)))` with the closed-form
//!   angle `Theta(t) = -A cos(2 pi f t + phi) / (2 pi f)`: exact;
//! - random: on each body axis `omega_a(t) = sum_k c sin(2 pi f_k t + phi_k)` with `f_k`
//!   uniform in (0, bandwidth], `phi_k` uniform, `c = rms sqrt(2 / K)` (time-average rms
//!   = `rms`), drawn from the motion stream. The axis changes, so the attitude uses the
//!   fourth-order commutator-free Magnus integrator (Gauss points `c_{1,2} = 1/2 -+ sqrt(3)/6`,
//!   `q <- q (x) Exp(h (a1 w1 + a2 w2)) (x) Exp(h (a2 w1 + a1 w2))`,
//!   `a_{1,2} = 1/4 +- sqrt(3)/6`) on sub-steps of at most 1/(40 bandwidth) and dt/2;
//!   `random_axes` is the same with its own rms per axis.
//!
//! The angular acceleration `alpha = d omega / dt` (lever-arm terms) is the analytic
//! derivative: 0 for static and steps (the step edges' impulses are left out), `A 2 pi f
//! cos(2 pi f t + phi) u` for the sine, `sum_k c w_k cos(w_k t + phi_k)` per axis for random.

use super::model::{axis, err, finite, non_negative, positive, Motion, SimParamError, Step};
use super::params::MotionParams;
use super::rng::{stream_id, Stream};
use crate::estimation::math::{self, Quat, Vec3};
use crate::estimation::units::DEG;
use std::f64::consts::PI;

/// One sinusoid of the random manoeuvre: amplitude (rad/s), angular frequency (rad/s), phase.
#[derive(Clone, Copy, Debug)]
struct Component {
    amp: f64,
    w: f64,
    phase: f64,
}

/// The motion profile made concrete for one seed.
#[derive(Clone, Debug)]
pub struct Trajectory {
    motion: Motion,
    random: [Vec<Component>; 3],
    h_max: f64,
}

impl Trajectory {
    pub fn new(motion: &Motion, seed: u64, dt: f64) -> Self {
        let mut random: [Vec<Component>; 3] = Default::default();
        let mut h_max = dt;
        if let Motion::Random {
            rms_rad_s,
            low_hz,
            bandwidth_hz,
            components,
        } = motion
        {
            let mut s = Stream::new(seed, stream_id::MOTION);
            for (axis, rms) in random.iter_mut().zip(rms_rad_s) {
                let amp = rms * (2.0 / *components as f64).sqrt();
                for _ in 0..*components {
                    // 1 - uniform is in (0, 1]: no zero frequency.
                    // low_hz = 0 (kind random): exactly bandwidth * (1 - u) as before.
                    let f = low_hz + (bandwidth_hz - low_hz) * (1.0 - s.uniform());
                    let phase = 2.0 * PI * s.uniform();
                    axis.push(Component {
                        amp,
                        w: 2.0 * PI * f,
                        phase,
                    });
                }
            }
            h_max = (dt / 2.0).min(1.0 / (40.0 * bandwidth_hz));
        }
        Self {
            motion: motion.clone(),
            random,
            h_max,
        }
    }

    /// Body rate at time `t`, rad/s.
    pub fn rate(&self, t: f64) -> Vec3 {
        match &self.motion {
            Motion::Static => [0.0; 3],
            Motion::Steps(steps) => steps
                .iter()
                .filter(|s| t >= s.start_s && t < s.end_s)
                .fold([0.0; 3], |acc, s| math::add(&acc, &s.rate_rad_s)),
            Motion::Sine {
                axis,
                amplitude_rad_s,
                frequency_hz,
                phase_rad,
            } => math::scale(
                axis,
                amplitude_rad_s * (2.0 * PI * frequency_hz * t + phase_rad).sin(),
            ),
            Motion::Random { .. } => {
                let mut w = [0.0; 3];
                for (a, comps) in self.random.iter().enumerate() {
                    w[a] = comps
                        .iter()
                        .map(|c| c.amp * (c.w * t + c.phase).sin())
                        .sum();
                }
                w
            }
        }
    }

    /// Angular acceleration at time `t`, rad/s^2 (module doc).
    pub fn rate_dot(&self, t: f64) -> Vec3 {
        match &self.motion {
            Motion::Static | Motion::Steps(_) => [0.0; 3],
            Motion::Sine {
                axis,
                amplitude_rad_s,
                frequency_hz,
                phase_rad,
            } => {
                let w = 2.0 * PI * frequency_hz;
                math::scale(axis, amplitude_rad_s * w * (w * t + phase_rad).cos())
            }
            Motion::Random { .. } => {
                let mut a = [0.0; 3];
                for (v, comps) in a.iter_mut().zip(&self.random) {
                    *v = comps
                        .iter()
                        .map(|c| c.amp * c.w * (c.w * t + c.phase).cos())
                        .sum();
                }
                a
            }
        }
    }

    /// Attitude at `t_b` from the attitude `q` at `t_a` (renormalised).
    pub fn advance(&self, q: &Quat, t_a: f64, t_b: f64) -> Quat {
        let out = match &self.motion {
            Motion::Static => *q,
            Motion::Steps(steps) => {
                let mut edges: Vec<f64> = steps
                    .iter()
                    .flat_map(|s| [s.start_s, s.end_s])
                    .filter(|&e| e > t_a && e < t_b)
                    .collect();
                edges.sort_by(f64::total_cmp);
                let mut q = *q;
                let mut t = t_a;
                for e in edges.into_iter().chain(std::iter::once(t_b)) {
                    if e > t {
                        // The rate is constant on [t, e): read it at the start (steps are
                        // half-open, so the start is inside the piece).
                        let w = self.rate(t);
                        q = math::qmul(&q, &math::qexp(&math::scale(&w, e - t)));
                        t = e;
                    }
                }
                q
            }
            Motion::Sine {
                axis,
                amplitude_rad_s,
                frequency_hz,
                phase_rad,
            } => {
                let w = 2.0 * PI * frequency_hz;
                // Theta(t_b) - Theta(t_a) = A (cos(w t_a + p) - cos(w t_b + p)) / w.
                let d = amplitude_rad_s
                    * ((w * t_a + phase_rad).cos() - (w * t_b + phase_rad).cos())
                    / w;
                math::qmul(q, &math::qexp(&math::scale(axis, d)))
            }
            Motion::Random { .. } => {
                let n = ((t_b - t_a) / self.h_max).ceil().max(1.0) as usize;
                let h = (t_b - t_a) / n as f64;
                let s3 = 3f64.sqrt();
                let (c1, c2) = (0.5 - s3 / 6.0, 0.5 + s3 / 6.0);
                let (a1, a2) = (0.25 + s3 / 6.0, 0.25 - s3 / 6.0);
                let mut q = *q;
                for k in 0..n {
                    let t = t_a + k as f64 * h;
                    let w1 = self.rate(t + c1 * h);
                    let w2 = self.rate(t + c2 * h);
                    let p1 = math::add(&math::scale(&w1, a1 * h), &math::scale(&w2, a2 * h));
                    let p2 = math::add(&math::scale(&w1, a2 * h), &math::scale(&w2, a1 * h));
                    q = math::qmul(&math::qmul(&q, &math::qexp(&p1)), &math::qexp(&p2));
                }
                q
            }
        };
        math::qrenormalize(&out)
    }
}

/// Checks `[simulator.motion]` and converts it to SI.
pub(super) fn validate_motion(m: &MotionParams) -> Result<Motion, SimParamError> {
    Ok(match m {
        MotionParams::Static => Motion::Static,
        MotionParams::Steps { steps } => {
            let mut out = Vec::with_capacity(steps.len());
            for (k, s) in steps.iter().enumerate() {
                let key = |name: &str| format!("simulator.motion.steps[{k}].{name}");
                let start = finite(&key("start_s"), s.start_s)?;
                let dur = non_negative(&key("duration_s"), s.duration_s)?;
                let rate = match (&s.axis, s.rate_deg_s, s.rate_vector_deg_s) {
                    (Some(a), Some(r), None) => math::scale(
                        &axis(&key("axis"), a)?,
                        finite(&key("rate_deg_s"), r)? * DEG,
                    ),
                    (None, None, Some(v)) => {
                        for c in v {
                            finite(&key("rate_vector_deg_s"), c)?;
                        }
                        math::scale(&v, DEG)
                    }
                    _ => {
                        return err(
                            key("rate_deg_s"),
                            "give either `axis` and `rate_deg_s`, or `rate_vector_deg_s`",
                        )
                    }
                };
                out.push(Step {
                    start_s: start,
                    end_s: start + dur,
                    rate_rad_s: rate,
                });
            }
            Motion::Steps(out)
        }
        MotionParams::Sine {
            axis: a,
            amplitude_deg_s,
            frequency_hz,
            phase_deg,
        } => Motion::Sine {
            axis: axis("simulator.motion.axis", a)?,
            amplitude_rad_s: finite("simulator.motion.amplitude_deg_s", *amplitude_deg_s)? * DEG,
            frequency_hz: positive("simulator.motion.frequency_hz", *frequency_hz)?,
            phase_rad: finite("simulator.motion.phase_deg", *phase_deg)? * DEG,
        },
        MotionParams::Random {
            rms_deg_s,
            bandwidth_hz,
            components,
        } => {
            if !(1..=1024).contains(components) {
                return err(
                    "simulator.motion.components",
                    format!("{components} is outside 1..=1024"),
                );
            }
            let rms = non_negative("simulator.motion.rms_deg_s", *rms_deg_s)? * DEG;
            Motion::Random {
                rms_rad_s: [rms; 3],
                low_hz: 0.0,
                bandwidth_hz: positive("simulator.motion.bandwidth_hz", *bandwidth_hz)?,
                components: *components,
            }
        }
        MotionParams::RandomAxes {
            rms_deg_s,
            low_hz,
            bandwidth_hz,
            components,
        } => {
            if !(1..=1024).contains(components) {
                return err(
                    "simulator.motion.components",
                    format!("{components} is outside 1..=1024"),
                );
            }
            let mut rms = [0.0; 3];
            for (r, v) in rms.iter_mut().zip(rms_deg_s) {
                *r = non_negative("simulator.motion.rms_deg_s", *v)? * DEG;
            }
            let bw = positive("simulator.motion.bandwidth_hz", *bandwidth_hz)?;
            let lo = non_negative("simulator.motion.low_hz", *low_hz)?;
            if lo >= bw {
                return err(
                    "simulator.motion.low_hz",
                    format!("{lo} Hz must be below bandwidth_hz = {bw} Hz"),
                );
            }
            Motion::Random {
                rms_rad_s: rms,
                low_hz: lo,
                bandwidth_hz: bw,
                components: *components,
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rotation angle of `r* (x) q`: 2 |vector part| (accurate for small angles).
    fn angle_between(q: &Quat, r: &Quat) -> f64 {
        let e = math::qmul(&[r[0], -r[1], -r[2], -r[3]], q);
        2.0 * math::norm(&[e[1], e[2], e[3]])
    }

    /// Reference: RK4 on dq/dt = q (x) [0, w] / 2 with a very small step.
    fn rk4(traj: &Trajectory, q: Quat, t_a: f64, t_b: f64, n: usize) -> Quat {
        let f = |t: f64, q: &Quat| {
            let w = traj.rate(t);
            let d = math::qmul(q, &[0.0, w[0], w[1], w[2]]);
            [0.5 * d[0], 0.5 * d[1], 0.5 * d[2], 0.5 * d[3]]
        };
        let h = (t_b - t_a) / n as f64;
        let mut q = q;
        for k in 0..n {
            let t = t_a + k as f64 * h;
            let k1 = f(t, &q);
            let y = |k: &Quat, s: f64| {
                [
                    q[0] + s * k[0],
                    q[1] + s * k[1],
                    q[2] + s * k[2],
                    q[3] + s * k[3],
                ]
            };
            let k2 = f(t + h / 2.0, &y(&k1, h / 2.0));
            let k3 = f(t + h / 2.0, &y(&k2, h / 2.0));
            let k4 = f(t + h, &y(&k3, h));
            for i in 0..4 {
                q[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        math::qrenormalize(&q)
    }

    #[test]
    fn random_manoeuvre_attitude_matches_a_fine_rk4_reference() {
        let m = Motion::Random {
            rms_rad_s: [1.0; 3],
            low_hz: 0.0,
            bandwidth_hz: 2.0,
            components: 8,
        };
        let traj = Trajectory::new(&m, 5, 0.005);
        let mut q = math::IDENTITY_Q;
        for k in 0..400 {
            q = traj.advance(&q, k as f64 * 0.005, (k + 1) as f64 * 0.005);
        }
        let r = rk4(&traj, math::IDENTITY_Q, 0.0, 2.0, 40_000);
        assert!(angle_between(&q, &r) < 1e-9, "{}", angle_between(&q, &r));
        // The motion actually moved.
        assert!(q[0] < 0.999);
    }

    #[test]
    fn sine_attitude_matches_a_fine_rk4_reference() {
        let m = Motion::Sine {
            axis: [0.6, 0.0, 0.8],
            amplitude_rad_s: 2.0,
            frequency_hz: 0.7,
            phase_rad: 0.3,
        };
        let traj = Trajectory::new(&m, 5, 0.005);
        let q = traj.advance(&math::IDENTITY_Q, 0.1, 1.3);
        let r = rk4(&traj, math::IDENTITY_Q, 0.1, 1.3, 20_000);
        assert!(angle_between(&q, &r) < 1e-9, "{}", angle_between(&q, &r));
    }
}
