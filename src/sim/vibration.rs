//! Vibration of the frame, generated at a high internal rate and turned into what each
//! sensor samples.
//!
//! Six channels (linear acceleration x, y, z in m/s^2, then angular rate x, y, z in rad/s,
//! body frame), on the internal grid `t_j = t_origin + j h`, `h = 1 / internal_rate_hz`:
//!
//! ```text
//! v_c(t_j) = sigma_c w_cj + sum_h A_hc sin(theta_h(t_j) + psi_hc)
//! sigma_c  = D_c sqrt(f_i / 2)                 (one-sided density D_c over [0, f_i / 2])
//! theta_h(t_j) = theta_h(t_{j-1}) + 2 pi f_h (1 + x_j) h
//! x_j = phi x_{j-1} + sqrt(1 - phi^2) s w_j,   phi = exp(-h / T)   (rotor-speed wander)
//! ```
//!
//! `w` standard normal; `theta_h(t_0)` and `psi_hc` uniform in [0, 2 pi), `x_0` from its
//! stationary law, all from the vibration stream. Every harmonic shares the wander, since
//! they are multiples of one rotor speed.
//!
//! The sensor's front end, applied on the internal grid (`filter`):
//! - `none`: `y_j = v_j`, point sampled at the sampling instant. A component at frequency
//!   f appears at its alias `|f - k f_s|` (k the nearest whole number of output rates f_s)
//!   with its full amplitude, and broadband vibration folds its whole variance
//!   `D^2 f_i / 2` into the output band: an ADC without an anti-alias filter.
//! - `first_order`: `y_j = y_{j-1} + a (v_j - y_{j-1})`, `a = 1 - exp(-2 pi f_c h)`, then
//!   point sampled: gain `|a / (1 - (1 - a) e^{-i 2 pi f h})|` at f before folding.
//! - `average`: `y_j = mean(v_{j-M+1..j})`, `M = round(f_i / f_s)`: the mean over the
//!   output period ending at the sampling instant, gain `|sin(pi f M h) / (M sin(pi f h))|`
//!   (about `|sinc(f / f_s)|`), zeros at multiples of the output rate. This is what an
//!   integrating output (delta angle / delta velocity, strapdown integration) does.
//!
//! Sampling between grid points interpolates linearly (`f_i` is at least 4x the highest
//! harmonic, so the interpolation's own low-pass costs at most 1 - sinc^2(1/4) = 19 % of
//! amplitude at that harmonic and far less below; the tests use 20x and more).

use std::collections::VecDeque;
use std::f64::consts::PI;

use super::rng::{stream_id, Stream};
use crate::estimation::math::Vec3;

/// The front end that turns the internal-rate vibration into samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AntiAlias {
    None,
    FirstOrder {
        cutoff_hz: f64,
    },
    /// Mean over `window` internal samples (one output period).
    Average {
        window: usize,
    },
}

/// One harmonic, SI: peak amplitudes per body axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Harmonic {
    pub frequency_hz: f64,
    pub accel_amplitude_m_s2: Vec3,
    pub gyro_amplitude_rad_s: Vec3,
}

/// The validated vibration model, SI.
#[derive(Clone, Debug, PartialEq)]
pub struct VibrationModel {
    pub internal_rate_hz: f64,
    pub filter: AntiAlias,
    /// One-sided densities, m/s^2/sqrt(Hz) (accelerometer) and rad/s/sqrt(Hz) (gyro).
    pub accel_density: Vec3,
    pub gyro_density: Vec3,
    pub speed_wander: f64,
    pub speed_wander_time_s: f64,
    pub harmonics: Vec<Harmonic>,
}

/// What a sensor sampled of the vibration: linear (m/s^2) and angular (rad/s), body frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VibrationSample {
    pub accel_m_s2: Vec3,
    pub gyro_rad_s: Vec3,
}

/// The running generator of one simulated board.
#[derive(Clone, Debug)]
pub struct VibrationGen {
    h: f64,
    t_origin: f64,
    sigma: [f64; 6],
    amp: Vec<[f64; 6]>,
    psi: Vec<[f64; 6]>,
    theta: Vec<f64>,
    omega_h: Vec<f64>,
    x: f64,
    phi: f64,
    drive: f64,
    filter: AntiAlias,
    lp_a: f64,
    lp: [f64; 6],
    boxcar: VecDeque<[f64; 6]>,
    box_sum: [f64; 6],
    /// Filtered samples `y_j` for `j = first .. first + buf.len()`.
    buf: VecDeque<[f64; 6]>,
    first: u64,
    stream: Stream,
}

impl VibrationGen {
    /// A generator whose grid starts at `t_origin` (s, before the first sampling instant).
    pub fn new(m: &VibrationModel, seed: u64, t_origin: f64) -> VibrationGen {
        let mut stream = Stream::new(seed, stream_id::VIBRATION);
        let h = 1.0 / m.internal_rate_hz;
        let rt = (m.internal_rate_hz / 2.0).sqrt();
        let mut sigma = [0.0; 6];
        for a in 0..3 {
            sigma[a] = m.accel_density[a] * rt;
            sigma[3 + a] = m.gyro_density[a] * rt;
        }
        let mut amp = Vec::with_capacity(m.harmonics.len());
        let mut psi = Vec::with_capacity(m.harmonics.len());
        let mut theta = Vec::with_capacity(m.harmonics.len());
        let mut omega_h = Vec::with_capacity(m.harmonics.len());
        for hm in &m.harmonics {
            let mut a6 = [0.0; 6];
            a6[..3].copy_from_slice(&hm.accel_amplitude_m_s2);
            a6[3..].copy_from_slice(&hm.gyro_amplitude_rad_s);
            amp.push(a6);
            theta.push(2.0 * PI * stream.uniform());
            psi.push(std::array::from_fn(|_| 2.0 * PI * stream.uniform()));
            omega_h.push(2.0 * PI * hm.frequency_hz);
        }
        let phi = (-h / m.speed_wander_time_s).exp();
        let x = m.speed_wander * stream.normal();
        let (filter, lp_a) = match m.filter {
            AntiAlias::FirstOrder { cutoff_hz } => {
                (m.filter, 1.0 - (-2.0 * PI * cutoff_hz * h).exp())
            }
            f => (f, 1.0),
        };
        VibrationGen {
            h,
            t_origin,
            sigma,
            amp,
            psi,
            theta,
            omega_h,
            x,
            phi,
            drive: (1.0 - phi * phi).sqrt() * m.speed_wander,
            filter,
            lp_a,
            lp: [0.0; 6],
            boxcar: VecDeque::new(),
            box_sum: [0.0; 6],
            buf: VecDeque::new(),
            first: 0,
            stream,
        }
    }

    /// The raw vibration at the next internal grid point (draws: wander, then six normals).
    fn raw_next(&mut self) -> [f64; 6] {
        let w = self.stream.normal();
        self.x = self.phi * self.x + self.drive * w;
        let mut v = [0.0; 6];
        for (c, vc) in v.iter_mut().enumerate() {
            *vc = self.sigma[c] * self.stream.normal();
        }
        for k in 0..self.theta.len() {
            self.theta[k] =
                (self.theta[k] + self.omega_h[k] * (1.0 + self.x) * self.h).rem_euclid(2.0 * PI);
            for (c, vc) in v.iter_mut().enumerate() {
                *vc += self.amp[k][c] * (self.theta[k] + self.psi[k][c]).sin();
            }
        }
        v
    }

    /// Generates and filters the next grid point into the buffer.
    #[allow(clippy::needless_range_loop)] // six channels side by side read best indexed
    fn push_next(&mut self) {
        let v = self.raw_next();
        let y = match self.filter {
            AntiAlias::None => v,
            AntiAlias::FirstOrder { .. } => {
                for c in 0..6 {
                    self.lp[c] += self.lp_a * (v[c] - self.lp[c]);
                }
                self.lp
            }
            AntiAlias::Average { window } => {
                for c in 0..6 {
                    self.box_sum[c] += v[c];
                }
                self.boxcar.push_back(v);
                if self.boxcar.len() > window {
                    if let Some(old) = self.boxcar.pop_front() {
                        for c in 0..6 {
                            self.box_sum[c] -= old[c];
                        }
                    }
                }
                let n = self.boxcar.len() as f64;
                std::array::from_fn(|c| self.box_sum[c] / n)
            }
        };
        self.buf.push_back(y);
    }

    /// The filtered vibration at time `s` (s >= the oldest time still kept; earlier times
    /// read the oldest sample).
    pub fn at(&mut self, s: f64) -> VibrationSample {
        let u = ((s - self.t_origin) / self.h).max(self.first as f64);
        let j0 = u.floor() as u64;
        let frac = u - j0 as f64;
        while self.first + (self.buf.len() as u64) < j0 + 2 {
            self.push_next();
        }
        let i0 = (j0 - self.first) as usize;
        let (a, b) = (self.buf[i0], self.buf[i0 + 1]);
        let y: [f64; 6] = std::array::from_fn(|c| a[c] + frac * (b[c] - a[c]));
        VibrationSample {
            accel_m_s2: [y[0], y[1], y[2]],
            gyro_rad_s: [y[3], y[4], y[5]],
        }
    }

    /// Forgets the grid points before time `s` (the caller never samples before it again).
    pub fn discard_before(&mut self, s: f64) {
        let keep_from = ((s - self.t_origin) / self.h).floor().max(0.0) as u64;
        while self.first < keep_from && self.buf.len() > 2 {
            self.buf.pop_front();
            self.first += 1;
        }
    }
}

/// Gain of the front end at frequency `f` before folding (module doc), for the tests and
/// the docs.
pub fn front_end_gain(filter: AntiAlias, internal_rate_hz: f64, f: f64) -> f64 {
    let h = 1.0 / internal_rate_hz;
    match filter {
        AntiAlias::None => 1.0,
        AntiAlias::FirstOrder { cutoff_hz } => {
            let a = 1.0 - (-2.0 * PI * cutoff_hz * h).exp();
            let w = 2.0 * PI * f * h;
            // |a / (1 - (1 - a) e^{-i w})|
            let (re, im) = (1.0 - (1.0 - a) * w.cos(), (1.0 - a) * w.sin());
            a / (re * re + im * im).sqrt()
        }
        AntiAlias::Average { window } => {
            let m = window as f64;
            let x = PI * f * h;
            if x.sin().abs() < 1e-15 {
                1.0
            } else {
                ((m * x).sin() / (m * x.sin())).abs()
            }
        }
    }
}

/// The frequency at which a component at `f` appears after sampling at `fs`: `|f - k fs|`
/// with `k = round(f / fs)`, in [0, fs / 2].
pub fn alias_hz(f: f64, fs: f64) -> f64 {
    (f - (f / fs).round() * fs).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aliases_fold_into_the_first_nyquist_band() {
        assert_eq!(alias_hz(40.0, 200.0), 40.0);
        assert_eq!(alias_hz(170.0, 200.0), 30.0);
        assert_eq!(alias_hz(330.0, 200.0), 70.0);
        assert_eq!(alias_hz(175.0, 120.0), 55.0);
        assert_eq!(alias_hz(400.0, 200.0), 0.0);
    }

    #[test]
    fn front_end_gains_have_their_zeros_and_corners() {
        // The output-period mean cancels whole multiples of the output rate and passes DC.
        let avg = AntiAlias::Average { window: 8 };
        assert!(front_end_gain(avg, 960.0, 120.0) < 1e-12);
        assert!(front_end_gain(avg, 960.0, 240.0) < 1e-12);
        assert!((front_end_gain(avg, 960.0, 1e-6) - 1.0).abs() < 1e-9);
        // 175 Hz through 8 samples at 960 Hz: |sin(pi 175 8 / 960) / (8 sin(pi 175 / 960))|.
        // = 0.99143 / (8 x 0.54185) = 0.2287.
        let g = front_end_gain(avg, 960.0, 175.0);
        assert!((g - 0.2287).abs() < 1e-4, "{g}");
        // A first-order corner far below the internal rate: 1 / sqrt(2) at the corner.
        let lp = AntiAlias::FirstOrder { cutoff_hz: 10.0 };
        assert!((front_end_gain(lp, 1e5, 10.0) - 0.5f64.sqrt()).abs() < 1e-3);
        assert!((front_end_gain(lp, 1e5, 0.0) - 1.0).abs() < 1e-12);
        assert_eq!(front_end_gain(AntiAlias::None, 1e3, 300.0), 1.0);
    }
}
