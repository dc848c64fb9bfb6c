//! One simulated board and the estimators behind it, stepped in-process: the same
//! front end ([`Processor`]) and estimator bank ([`EstimatorBank`]) the filter thread runs,
//! plus the equal-bandwidth low-passed baselines ([`LowPass`] at the Kalman filter's
//! steady-state -3 dB bandwidth).
//!
//! Optionally ([`Rig::with_rate_walk`]) the true rate is made to follow the filter's own
//! rate model `d omega / dt = w_omega` (intensity `q_omega`): a random walk `delta` is added
//! to the truth and, exactly as the simulator would add a rate, to every gyro's sensor-frame
//! reading (`M_i delta`), body-frame reading and the average, after the front end (so count
//! rounding does not see it; scale-factor and misalignment errors are off in the scenarios).
//! That is the model-matched truth of the consistency check.

use super::{Est, EvalError, LowPass, N_EST};
use crate::daemon::board::BoardConfig;
use crate::daemon::estimators::{EstimatorBank, FusionSettings};
use crate::daemon::frame::RxFrame;
use crate::daemon::front_end::Processor;
use crate::estimation::fusion::Analysis;
use crate::estimation::mounting::{mul_vec, Mat3};
use crate::sim::rng::{stream_id, Stream};
use crate::sim::{SimModel, Simulator};
use vgyro_protocol::Frame;

/// One sample: truth and every estimator's output, body frame, rad/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub t_s: f64,
    pub dt_s: f64,
    pub truth: [f64; 3],
    /// Indexed by [`Est::index`].
    pub est: [[f64; 3]; N_EST],
    /// The Kalman filter's own `sqrt(P_omega,omega)` per axis, rad/s.
    pub kalman_std: [f64; 3],
}

impl Row {
    /// Error of estimator `e`, axis `a`: estimate minus truth, rad/s.
    pub fn err(&self, e: Est, a: usize) -> f64 {
        self.est[e.index()][a] - self.truth[a]
    }
}

/// The board, the front end and the estimators.
pub struct Rig {
    sim: Simulator,
    processor: Processor,
    bank: EstimatorBank,
    lp: [[LowPass; 3]; 3],
    mounting: Vec<Mat3>,
    walk: Option<(f64, Stream, [f64; 3])>,
}

impl Rig {
    /// A board drawn from `model` with `seed`, estimators from `settings`.
    pub fn new(
        scenario: &str,
        model: &SimModel,
        board: &BoardConfig,
        settings: &FusionSettings,
        seed: u64,
    ) -> Result<Rig, EvalError> {
        let run_err = |message: String| EvalError::Run {
            scenario: scenario.to_string(),
            message,
        };
        let sim = Simulator::new(model, seed);
        let mut processor = Processor::new(board).map_err(run_err)?;
        processor.process(&rx(Frame::Descriptor(sim.descriptor())));
        let n = model.n_gyros;
        let mounting: Vec<Mat3> = (0..n).map(|i| board.mounting_of(i)).collect();
        let bank = EstimatorBank::new(settings, &mounting, model.dt_s).map_err(|source| {
            EvalError::Fusion {
                scenario: scenario.to_string(),
                source,
            }
        })?;
        let lp1 = LowPass::new(bank.bandwidth_hz(), model.dt_s);
        Ok(Rig {
            sim,
            processor,
            bank,
            lp: [[lp1; 3]; 3],
            mounting,
            walk: None,
        })
    }

    /// Adds a true-rate random walk of intensity `q_omega` (rad/s)^2/s (module doc).
    pub fn with_rate_walk(mut self, q_omega: f64, seed: u64) -> Rig {
        self.walk = Some((
            q_omega,
            Stream::new(seed, stream_id::MOTION + 100),
            [0.0; 3],
        ));
        self
    }

    /// The steady-state analysis of the configured filter.
    pub fn analysis(&self) -> &Analysis {
        &self.bank.analysis
    }

    /// `true` when the stacked (general-mounting) filter runs.
    pub fn stacked(&self) -> bool {
        self.bank.stacked
    }

    /// The next sample, or `None` when the frame was dropped or skipped by the front end.
    pub fn step(&mut self) -> Option<Row> {
        let st = self.sim.next_sample();
        if st.dropped {
            return None;
        }
        let mut s = self
            .processor
            .process(&rx(Frame::Sample(st.sample)))
            .sample?;
        let mut truth = st.truth.omega_rad_s;
        if let Some((q, rng, delta)) = &mut self.walk {
            let sd = (*q * s.dt_s).sqrt();
            for d in delta.iter_mut() {
                *d += sd * rng.normal();
            }
            for (i, m) in self.mounting.iter().enumerate() {
                let md = mul_vec(m, *delta);
                for a in 0..3 {
                    s.gyro_sensor[i][a] += md[a];
                    s.gyro_body[i][a] += delta[a];
                }
            }
            for a in 0..3 {
                s.average[a] += delta[a];
                truth[a] += delta[a];
            }
        }
        let e = self.bank.step(&s);
        let mut est = [[f64::NAN; 3]; N_EST];
        est[Est::Single.index()] = s.gyro_body[0];
        est[Est::Average.index()] = s.average;
        est[Est::Olc.index()] = e.olc;
        est[Est::Kalman.index()] = e.fused;
        for (k, src) in [Est::Single, Est::Average, Est::Olc].iter().enumerate() {
            let x = est[src.index()];
            let dst = [Est::SingleLp, Est::AverageLp, Est::OlcLp][k];
            est[dst.index()] = std::array::from_fn(|a| self.lp[k][a].step(x[a]));
        }
        Some(Row {
            t_s: s.t_s,
            dt_s: s.dt_s,
            truth,
            est,
            kalman_std: e.fused_std,
        })
    }
}

fn rx(frame: Frame) -> RxFrame {
    RxFrame {
        frame,
        host_ns: 0,
        offset: 0,
        source: 0,
    }
}
