//! The attitude evaluation's pipeline and error measures, shared by
//! `tests/integration/attitude_eval.rs` and `examples/attitude_eval.rs` (included with `#[path]`).
//!
//! Per sample, in-process, no bytes: [`Simulator`] -> its raw-count sample wrapped as an
//! [`RxFrame`] -> [`Processor`] (the descriptor frame first) -> [`EstimatorBank`] (the first
//! level's Kalman virtual gyro, `[fusion]` of the scenario file) -> a [`Rec`]: the fused rate
//! (rad/s, body), the accelerometer (m/s^2), the magnetometer (uT; `mag` only when fresh,
//! `mag_last` always, the last reading held) and the truth. Every attitude filter under test
//! is fed the same `Rec`s.
//!
//! Error measures (`q` body -> ENU, Hamilton, `[w, x, y, z]`):
//! - total error: the rotation angle of `q_true^-1 (x) q_est`, `|Log(q_true* (x) q_est)|`;
//! - per axis: the error rotation about the navigation axes `phi_n = Log(q_est (x)
//!   q_true*)` (so `q_est = Exp(phi_n) (x) q_true`), turned into the true heading frame
//!   `phi_h = Rz(-yaw_true) phi_n`: `phi_h.x` is the roll error (about the horizontal
//!   forward axis), `phi_h.y` the pitch error, `phi_h.z` the yaw error (about Up). Near
//!   level these are the ZYX Euler-angle errors to first order; unlike Euler differences
//!   they stay defined through the gimbal lock a tumbling manoeuvre passes;
//! - attitude NEES (3 dof): `e' P_tt^-1 e` with the body-frame error `e = Log(q_hat* (x)
//!   q_true)` (the filter's own `q = q_hat (x) Exp(dtheta)`); 6-dof NEES adds the residual
//!   bias error `b_true - b_hat`, where `b_true = g_dc mean_i(b_i)` (identical gyros with
//!   identity mounting weigh each bias `1/N`; `g_dc` is the first level's DC gain).
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use vgyro::config::Config;
use vgyro::daemon::board::BoardConfig;
use vgyro::daemon::estimators::{EstimatorBank, FusionSettings};
use vgyro::daemon::frame::RxFrame;
use vgyro::daemon::front_end::Processor;
use vgyro::estimation::attitude::Mat6;
use vgyro::estimation::attitude::{AttitudeFilter, AttitudeOutput, AttitudeSettings};
use vgyro::estimation::fusion::Analysis;
use vgyro::estimation::math as quat;
use vgyro::sim::{SimModel, Simulator};
use vgyro_protocol::Frame;

pub type Vec3 = [f64; 3];
pub type Quat = [f64; 4];

/// One scenario file of `config/attitude/`.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub name: String,
    pub model: SimModel,
    pub board: BoardConfig,
    pub fusion: FusionSettings,
    pub attitude: AttitudeSettings,
}

impl Scenario {
    /// Loads `config/attitude/<name>.toml` (needs `[simulator]` and `[fusion]`).
    pub fn load(name: &str) -> Result<Scenario, String> {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("config/attitude")
            .join(format!("{name}.toml"));
        let cfg = Config::load(&path).map_err(|e| e.to_string())?;
        Ok(Scenario {
            name: name.to_string(),
            model: cfg
                .simulator
                .ok_or_else(|| format!("{}: no [simulator]", path.display()))?,
            board: cfg.board,
            fusion: cfg
                .fusion
                .ok_or_else(|| format!("{}: no [fusion]", path.display()))?,
            attitude: cfg.attitude.unwrap_or(AttitudeSettings::DEFAULT),
        })
    }
}

/// One sample as every filter sees it, with its truth.
#[derive(Clone, Copy, Debug)]
pub struct Rec {
    pub t_s: f64,
    pub dt_s: f64,
    /// First-level fused rate, rad/s, body.
    pub fused: Vec3,
    pub accel: Vec3,
    /// Fresh magnetometer reading, uT.
    pub mag: Option<Vec3>,
    /// The last magnetometer reading (held between fresh ones), uT.
    pub mag_last: Vec3,
    pub q_true: Quat,
    pub omega_true: Vec3,
    /// The virtual gyro's true residual bias `g_dc mean_i(b_i)`, rad/s, body.
    pub bias_true: Vec3,
}

/// The simulated board behind the first level.
pub struct Source {
    sim: Simulator,
    processor: Processor,
    bank: EstimatorBank,
    dc_gain: f64,
    n: usize,
    mag_last: Vec3,
}

fn rx(frame: Frame) -> RxFrame {
    RxFrame {
        frame,
        host_ns: 0,
        offset: 0,
        source: 0,
    }
}

impl Source {
    pub fn new(sc: &Scenario, seed: u64) -> Result<Source, String> {
        let sim = Simulator::new(&sc.model, seed);
        let mut processor = Processor::new(&sc.board)?;
        processor.process(&rx(Frame::Descriptor(sim.descriptor())));
        let n = sc.model.n_gyros;
        let mounting: Vec<_> = (0..n).map(|i| sc.board.mounting_of(i)).collect();
        let bank = EstimatorBank::new(&sc.fusion, &mounting, sc.model.dt_s)
            .map_err(|e| format!("{}: {e}", sc.name))?;
        let dc_gain = bank.analysis.dc_gain;
        Ok(Source {
            sim,
            processor,
            bank,
            dc_gain,
            n,
            mag_last: [0.0; 3],
        })
    }

    pub fn analysis(&self) -> &Analysis {
        &self.bank.analysis
    }

    /// The next sample the front end passes (dropped or skipped frames are stepped over).
    pub fn next_rec(&mut self) -> Rec {
        loop {
            let st = self.sim.next_sample();
            if st.dropped {
                continue;
            }
            let Some(s) = self.processor.process(&rx(Frame::Sample(st.sample))).sample else {
                continue;
            };
            let e = self.bank.step(&s);
            let mut b = [0.0; 3];
            for bi in st.truth.bias_rad_s.iter().take(self.n) {
                for a in 0..3 {
                    b[a] += bi[a] * self.dc_gain / self.n as f64;
                }
            }
            let mag = s.mag_fresh.then_some(s.mag_ut);
            if let Some(m) = mag {
                self.mag_last = m;
            }
            return Rec {
                t_s: s.t_s,
                dt_s: s.dt_s,
                fused: e.fused,
                accel: s.accel_m_s2,
                mag,
                mag_last: self.mag_last,
                q_true: st.truth.q,
                omega_true: st.truth.omega_rad_s,
                bias_true: b,
            };
        }
    }

    /// `duration_s` of samples.
    pub fn record(&mut self, duration_s: f64) -> Vec<Rec> {
        let n = (duration_s / self.sim.model().dt_s).round() as usize;
        (0..n).map(|_| self.next_rec()).collect()
    }
}

/// Samples of a scenario with `seed`.
pub fn record(sc: &Scenario, seed: u64, duration_s: f64) -> Result<Vec<Rec>, String> {
    Ok(Source::new(sc, seed)?.record(duration_s))
}

/// `|Log(q_true* (x) q_est)|`, rad.
pub fn angle_error(q_true: &Quat, q_est: &Quat) -> f64 {
    quat::norm(&quat::qlog(&quat::qmul(&quat::qconj(q_true), q_est)))
}

/// Roll, pitch, yaw errors in the true heading frame (module doc), rad.
pub fn axis_errors(q_true: &Quat, q_est: &Quat) -> Vec3 {
    let phi_n = quat::qlog(&quat::qmul(q_est, &quat::qconj(q_true)));
    let (_, _, yaw) = quat::to_euler_zyx(q_true);
    let (s, c) = yaw.sin_cos();
    [
        c * phi_n[0] + s * phi_n[1],
        -s * phi_n[0] + c * phi_n[1],
        phi_n[2],
    ]
}

/// Running RMS and maximum of the per-axis and total errors.
#[derive(Clone, Copy, Debug, Default)]
pub struct ErrStats {
    pub n: u64,
    sum_sq: [f64; 4],
    pub max: [f64; 4],
}

impl ErrStats {
    pub fn add(&mut self, q_true: &Quat, q_est: &Quat) {
        let e = axis_errors(q_true, q_est);
        let v = [e[0], e[1], e[2], angle_error(q_true, q_est)];
        self.n += 1;
        for (i, x) in v.iter().enumerate() {
            self.sum_sq[i] += x * x;
            self.max[i] = self.max[i].max(x.abs());
        }
    }

    /// Adds the samples of `other` (RMS over both, maxima over both).
    pub fn merge(&mut self, other: &ErrStats) {
        self.n += other.n;
        for i in 0..4 {
            self.sum_sq[i] += other.sum_sq[i];
            self.max[i] = self.max[i].max(other.max[i]);
        }
    }

    /// RMS roll, pitch, yaw, total, rad.
    pub fn rms(&self) -> [f64; 4] {
        self.sum_sq.map(|s| (s / (self.n.max(1)) as f64).sqrt())
    }
}

/// `x' A^-1 x` for a symmetric positive definite 3x3 (Cholesky), or NaN.
pub fn quad3(a: &[[f64; 3]; 3], x: &Vec3) -> f64 {
    quad(DMatrix::from_fn(3, 3, |i, j| a[i][j]), x)
}

/// `x' A^-1 x` over the leading `n x n` block (Cholesky), or NaN if not positive definite.
pub fn quad_n(a: &Mat6, x: &[f64; 6], n: usize) -> f64 {
    quad(a.view((0, 0), (n, n)).into_owned(), &x[..n])
}

fn quad(a: DMatrix<f64>, x: &[f64]) -> f64 {
    let x = DVector::from_column_slice(x);
    a.cholesky().map_or(f64::NAN, |c| x.dot(&c.solve(&x)))
}

/// The second level under test, with what the evaluation reads from it.
pub struct Mekf {
    pub f: AttitudeFilter,
    pub last: Option<AttitudeOutput>,
}

impl Mekf {
    /// A filter from `settings`; `q0 = Some(q)` starts it there (else TRIAD per settings).
    pub fn new(settings: AttitudeSettings, q0: Option<Quat>) -> Result<Mekf, String> {
        let mut f = AttitudeFilter::new(settings).map_err(|e| e.to_string())?;
        if let Some(q) = q0 {
            f.set_attitude(q).map_err(|e| e.to_string())?;
        }
        Ok(Mekf { f, last: None })
    }

    pub fn step(&mut self, r: &Rec) -> Quat {
        let out = self.f.step(r.dt_s, r.fused, r.accel, r.mag);
        self.last = Some(out);
        out.q
    }

    /// Attitude NEES (3 dof) and full NEES (6 dof) against the truth of `r`.
    pub fn nees(&self, r: &Rec) -> (f64, f64) {
        let q = self.f.quaternion();
        let e = quat::qlog(&quat::qmul(&quat::qconj(&q), &r.q_true));
        let b = self.f.bias();
        let x = [
            e[0],
            e[1],
            e[2],
            r.bias_true[0] - b[0],
            r.bias_true[1] - b[1],
            r.bias_true[2] - b[2],
        ];
        let p = self.f.covariance();
        (quad_n(p, &x, 3), quad_n(p, &x, 6))
    }
}

/// The average attitude NEES (3 dof) of the MEKF with `settings` over `runs` seeds (1000,
/// 1001, ...) of `len_s` seconds of scenario `sc`, each started at the truth, at every
/// whole second (index: the second).
pub fn attitude_anees(
    sc: &Scenario,
    settings: AttitudeSettings,
    runs: usize,
    len_s: usize,
) -> Result<Vec<f64>, String> {
    let mut s3 = vec![0.0; len_s];
    let per_s = (1.0 / sc.model.dt_s).round() as usize;
    for run in 0..runs {
        let mut src = Source::new(sc, 1000 + run as u64)?;
        let first = src.next_rec();
        let mut m = Mekf::new(settings, Some(first.q_true))?;
        m.step(&first);
        for k in 1..len_s * per_s {
            let r = src.next_rec();
            m.step(&r);
            if k % per_s == 0 {
                s3[k / per_s] += m.nees(&r).0 / runs as f64;
            }
        }
    }
    Ok(s3)
}

/// Mean of `anees[a..b]` and the share of it inside `[lo, hi]`.
pub fn anees_window(anees: &[f64], a: usize, b: usize, lo: f64, hi: f64) -> (f64, f64) {
    let w = &anees[a..b];
    let inside = w.iter().filter(|v| **v >= lo && **v <= hi).count() as f64;
    let n = w.len() as f64;
    (w.iter().sum::<f64>() / n, inside / n)
}

/// Two-sided bounds of the average of `m` independent chi-square(`dof`) variables at
/// `confidence` (e.g. 0.95): `chi2_{(1 -+ c)/2}(m dof) / m`.
pub fn anees_bounds(m: usize, dof: usize, confidence: f64) -> (f64, f64) {
    let k = (m * dof) as f64;
    let lo = vgyro::estimation::allan::chi2_quantile(0.5 * (1.0 - confidence), k) / m as f64;
    let hi = vgyro::estimation::allan::chi2_quantile(0.5 * (1.0 + confidence), k) / m as f64;
    (lo, hi)
}

/// Bias convergence from a cold start: the last time any axis of `b_hat` was farther than
/// `tol` (rad/s) from the 30 s causal mean of the true bias (or the filter was not
/// initialised), s. The mean, because the flicker part of the true bias wanders faster
/// than any filter can follow.
pub fn convergence_time(settings: AttitudeSettings, recs: &[Rec], tol: f64) -> Result<f64, String> {
    let mut mekf = Mekf::new(settings, None)?;
    let dt = recs.first().map(|r| r.dt_s).unwrap_or(0.005);
    let w = (30.0 / dt).round() as usize;
    let mut sum = [0.0; 3];
    let mut last_bad = 0.0;
    for (k, r) in recs.iter().enumerate() {
        mekf.step(r);
        for a in 0..3 {
            sum[a] += r.bias_true[a];
            if k >= w {
                sum[a] -= recs[k - w].bias_true[a];
            }
        }
        let n = (k + 1).min(w) as f64;
        let b = mekf.f.bias();
        if !mekf.f.is_initialised() || (0..3).any(|a| (b[a] - sum[a] / n).abs() > tol) {
            last_bad = r.t_s;
        }
    }
    Ok(last_bad)
}
