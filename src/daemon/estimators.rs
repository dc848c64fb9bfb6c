//! The estimators the filter thread runs on every sample, side by side on one timeline:
//! the plain average (from [`crate::daemon::front_end`]), the optimal fixed combination and the
//! Kalman virtual gyro ([`crate::estimation::fusion`]).
//!
//! The bank is built when the first sample arrives, because the sample period comes from
//! the board's descriptor. The Kalman filter is the aligned one (three per-axis filters
//! of N + 1 states) when every gyro is mounted with the identity, the stacked one
//! (3N + 3 states) otherwise, unless `[fusion] filter` says which. Each sample's dt comes
//! from the board timestamps, so a gap is predicted across; a gyro that is saturated or
//! not finite is excluded for that sample.

pub mod config;

use crate::daemon::front_end::SiSample;
use crate::estimation::fusion::{
    Analysis, ArrayNoise, FilterInit, FixedCombination, FusedRate, FusionError, RateModel,
    StackedFilter, StackedResponse, VirtualGyro, Weighting,
};
use crate::estimation::mounting::{Mat3, IDENTITY};
use vgyro_protocol::MAX_GYROS;

/// Which Kalman filter to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterKind {
    /// Aligned when every mounting is the identity, stacked otherwise.
    Auto,
    Aligned,
    Stacked,
}

/// Validated `[fusion]` settings ([`config::FusionRaw::validate`]).
#[derive(Clone, Debug)]
pub struct FusionSettings {
    pub noise: ArrayNoise,
    pub rate_model: RateModel,
    pub kind: FilterKind,
    pub tikhonov: f64,
    pub init: FilterInit,
}

/// One sample's estimates, rad/s, body frame (NaN where an estimator has no output).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimates {
    pub fused: [f64; 3],
    pub fused_std: [f64; 3],
    pub olc: [f64; 3],
    pub att: AttitudeEstimate,
}

impl Estimates {
    pub const NAN: Estimates = Estimates {
        fused: [f64::NAN; 3],
        fused_std: [f64::NAN; 3],
        olc: [f64::NAN; 3],
        att: AttitudeEstimate::NAN,
    };
}

/// The second level's outputs for one sample (NaN until it is initialised, and without
/// `[attitude]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeEstimate {
    /// Corrected rate `omega_vg - b_hat`, body, rad/s.
    pub corrected: [f64; 3],
    /// Attitude body -> ENU, `[w, x, y, z]`.
    pub q: [f64; 4],
    /// Roll, pitch, yaw (ZYX), rad.
    pub rpy: [f64; 3],
    /// Residual bias of the virtual gyro, rad/s.
    pub bias: [f64; 3],
    /// Diagonal of the 6x6 error covariance: attitude (rad^2), bias ((rad/s)^2).
    pub cov_diag: [f64; 6],
    /// `AttitudeFlags` bits of this sample (why a sensor was distrusted).
    pub flags: u32,
}

impl AttitudeEstimate {
    pub const NAN: AttitudeEstimate = AttitudeEstimate {
        corrected: [f64::NAN; 3],
        q: [f64::NAN; 4],
        rpy: [f64::NAN; 3],
        bias: [f64::NAN; 3],
        cov_diag: [f64::NAN; 6],
        flags: 0,
    };
}

enum Kalman {
    Aligned(Box<crate::estimation::fusion::AlignedFilter>),
    Stacked(Box<StackedFilter>),
}

impl Kalman {
    fn as_gyro(&mut self) -> &mut dyn VirtualGyro {
        match self {
            Kalman::Aligned(f) => f.as_mut(),
            Kalman::Stacked(f) => f.as_mut(),
        }
    }
}

/// The running estimators of one board.
pub struct EstimatorBank {
    kalman: Kalman,
    olc: FixedCombination,
    n: usize,
    settings: FusionSettings,
    mounting: Vec<Mat3>,
    sample_period: f64,
    valid: [[bool; 3]; MAX_GYROS],
    /// q_omega in force, (rad/s)^2/s.
    pub q_omega: f64,
    /// The steady-state analysis of the configured model (bandwidth, DC gain, drift) for
    /// the aligned filter; for the stacked one its noise figures (the attitude filter's
    /// input), while bandwidth and DC gain are in `stacked_response`.
    pub analysis: Analysis,
    /// The stacked filter's own per-axis bandwidth and DC gain (`None` when aligned).
    pub stacked_response: Option<StackedResponse>,
    pub stacked: bool,
    /// Steps whose update failed (counted, the sample's estimate is NaN).
    pub step_errors: u64,
    /// Sum and count of the fused rate over the current board second (stationarity).
    second_sum: [f64; 3],
    second_n: u32,
    last_second: [f64; 3],
    attitude: Option<Box<crate::estimation::attitude::AttitudeFilter>>,
}

/// A bank's settings, mountings and sample period: enough to build its retuned
/// successor on another thread ([`EstimatorBank::retune_plan`]).
#[derive(Clone, Debug)]
pub struct RetunePlan {
    settings: FusionSettings,
    mounting: Vec<Mat3>,
    sample_period: f64,
}

impl RetunePlan {
    /// The noise model of the bank this plan came from (the one in force).
    pub fn noise(&self) -> &ArrayNoise {
        &self.settings.noise
    }

    /// The successor bank under `noise`, keeping the configured rate model: with
    /// `[fusion] bandwidth_hz` q_omega is solved again for that bandwidth under the new
    /// noise, so the tracking bandwidth holds; with `q_omega_rad2_per_s3` q_omega is kept
    /// and the bandwidth moves with the noise (`analysis.bandwidth_hz` says where to).
    /// Starts from scratch: [`EstimatorBank::adopt`] gives it the running state.
    pub fn build(&self, noise: &ArrayNoise) -> Result<EstimatorBank, FusionError> {
        let mut settings = self.settings.clone();
        settings.noise = noise.clone();
        EstimatorBank::new(&settings, &self.mounting, self.sample_period)
    }
}

impl EstimatorBank {
    /// Builds the estimators for `n` gyros with the given mountings at `sample_period` s.
    pub fn new(
        settings: &FusionSettings,
        mounting: &[Mat3],
        sample_period: f64,
    ) -> Result<EstimatorBank, FusionError> {
        let n = settings.noise.n();
        let all_identity = mounting.iter().all(|m| *m == IDENTITY);
        let stacked = match settings.kind {
            FilterKind::Auto => !all_identity,
            FilterKind::Aligned => false,
            FilterKind::Stacked => true,
        };
        // The stacked filter's bandwidth is its own (general mounting changes how the
        // gyros' noise reaches each body axis): q_omega is solved for it, not for the
        // aligned model.
        let (q_omega, stacked_response) = if stacked {
            let q = match settings.rate_model {
                RateModel::BandwidthHz(f) => {
                    StackedResponse::solve(&settings.noise, mounting, f, sample_period)?
                }
                RateModel::QOmega(q) => q,
            };
            let r = StackedResponse::compute(&settings.noise, mounting, q, sample_period)?;
            (q, Some(r))
        } else {
            let q = settings
                .rate_model
                .resolve(&settings.noise, sample_period)?;
            (q, None)
        };
        let analysis = Analysis::compute(&settings.noise, q_omega, sample_period)?;
        let kalman = if stacked {
            Kalman::Stacked(Box::new(StackedFilter::new(
                &settings.noise,
                mounting,
                q_omega,
                sample_period,
                &settings.init,
            )?))
        } else {
            Kalman::Aligned(Box::new(crate::estimation::fusion::AlignedFilter::new(
                &settings.noise,
                q_omega,
                sample_period,
                &settings.init,
            )?))
        };
        let olc = FixedCombination::new(
            &settings.noise,
            mounting,
            Weighting::Optimal {
                tikhonov: settings.tikhonov,
            },
            sample_period,
        )?;
        Ok(EstimatorBank {
            kalman,
            olc,
            n,
            settings: settings.clone(),
            mounting: mounting.to_vec(),
            sample_period,
            valid: [[false; 3]; MAX_GYROS],
            q_omega,
            analysis,
            stacked_response,
            stacked,
            step_errors: 0,
            second_sum: [0.0; 3],
            second_n: 0,
            last_second: [f64::NAN; 3],
            attitude: None,
        })
    }

    pub fn n_gyros(&self) -> usize {
        self.n
    }

    /// What the rate model holds fixed over retunes, for the logs: the configured
    /// bandwidth (q_omega re-solved) or the configured q_omega (bandwidth moves).
    pub fn rate_model_label(&self) -> String {
        match self.settings.rate_model {
            RateModel::BandwidthHz(f) => format!("bandwidth_hz = {f} (q_omega solved for it)"),
            RateModel::QOmega(q) => format!("q_omega_rad2_per_s3 = {q:e} (bandwidth follows)"),
        }
    }

    /// -3 dB bandwidth of the Kalman filter in force, Hz (stacked: its slowest body
    /// axis); `None` above Nyquist.
    pub fn bandwidth_hz(&self) -> Option<f64> {
        match &self.stacked_response {
            Some(r) => r.min_bandwidth_hz(),
            None => self.analysis.bandwidth_hz,
        }
    }

    /// DC gain of the Kalman filter in force (stacked: the axis farthest from 1).
    pub fn dc_gain(&self) -> f64 {
        match &self.stacked_response {
            Some(r) => r.worst_dc_gain(),
            None => self.analysis.dc_gain,
        }
    }

    /// The noise model in force.
    pub fn noise(&self) -> &ArrayNoise {
        &self.settings.noise
    }

    /// What a retune needs to build the next bank away from this one (on the
    /// identification thread: the bandwidth solve of the stacked filter takes ~0.15 s at
    /// N = 8, far too long for the filter thread). Allocates: call it at retune time.
    pub fn retune_plan(&self) -> RetunePlan {
        RetunePlan {
            settings: self.settings.clone(),
            mounting: self.mounting.clone(),
            sample_period: self.sample_period,
        }
    }

    /// Retunes the Kalman filter and the optimal combination to a new noise model (same
    /// gyros): [`RetunePlan::build`] then [`EstimatorBank::adopt`] on one thread.
    pub fn retune(&mut self, noise: &ArrayNoise) -> Result<(), FusionError> {
        let next = self.retune_plan().build(noise)?;
        self.adopt(next)
    }

    /// Puts `next` (built by [`RetunePlan::build`] from this bank's plan) in force,
    /// handing it this bank's filter state and covariance, its attitude filter (whose
    /// virtual gyro noise figures follow the new analysis) and its error count. No
    /// solve runs here: a handful of moves and copies.
    pub fn adopt(&mut self, mut next: EstimatorBank) -> Result<(), FusionError> {
        match (&mut next.kalman, &self.kalman) {
            (Kalman::Aligned(new), Kalman::Aligned(old)) => new.take_state_of(old)?,
            (Kalman::Stacked(new), Kalman::Stacked(old)) => new.take_state_of(old)?,
            _ => {
                return Err(FusionError::Length {
                    param: "filter kind",
                    expected: 0,
                    got: 1,
                })
            }
        }
        next.step_errors = self.step_errors;
        next.attitude = self.attitude.take();
        *self = next;
        if let Some(a) = self.attitude.as_mut() {
            let an = &self.analysis;
            // Keeps the attitude state; only the virtual gyro's noise figures change.
            let _ = a.set_gyro_noise(an.arw_rad_per_sqrt_s, an.rrw_rad_per_s_per_sqrt_s);
        }
        Ok(())
    }

    /// Adds the second level: an attitude filter on the fused rate, with the virtual
    /// gyro's own noise figures (equivalent ARW and RRW from the steady-state analysis)
    /// in place of the settings' gyro noise.
    pub fn with_attitude(
        &mut self,
        settings: &crate::estimation::attitude::AttitudeSettings,
    ) -> Result<(), crate::estimation::attitude::AttitudeError> {
        let mut s = *settings;
        s.gyro_noise_density_rad_per_sqrt_s = self.analysis.arw_rad_per_sqrt_s;
        s.gyro_bias_random_walk_rad_s_per_sqrt_s = self.analysis.rrw_rad_per_s_per_sqrt_s;
        self.attitude = Some(Box::new(crate::estimation::attitude::AttitudeFilter::new(
            s,
        )?));
        Ok(())
    }

    /// Restarts every estimator from its initial state after a board reset, keeping the
    /// noise model and q_omega in force: a power cycle changes each gyro's turn-on bias
    /// (bias repeatability), and the board may have moved while it was off, so neither
    /// the bias estimates nor the attitude carry over. The attitude filter re-initialises
    /// as at start-up. Allocates (a reset is rare).
    pub fn restart(&mut self) -> Result<(), FusionError> {
        let mut next = EstimatorBank::new(&self.settings, &self.mounting, self.sample_period)?;
        next.step_errors = self.step_errors;
        next.attitude = self.attitude.take();
        if let Some(a) = next.attitude.as_mut() {
            a.reset();
        }
        *self = next;
        Ok(())
    }

    /// Restarts the attitude filter (it re-initialises from the sensors at rest, or from
    /// the configured attitude).
    pub fn reset_attitude(&mut self) {
        if let Some(a) = self.attitude.as_mut() {
            a.reset();
        }
    }

    /// Runs every estimator on one sample (no allocation).
    pub fn step(&mut self, s: &SiSample) -> Estimates {
        if s.n_gyros != self.n {
            self.step_errors += 1;
            return Estimates::NAN;
        }
        for i in 0..self.n {
            self.valid[i] = [s.is_valid(i); 3];
        }
        let y = &s.gyro_sensor[..self.n];
        let valid = &self.valid[..self.n];
        let fused = match self.kalman.as_gyro().step(s.dt_s, y, valid) {
            Ok(r) => r,
            Err(_) => {
                self.step_errors += 1;
                nan_rate()
            }
        };
        let olc = self
            .olc
            .step(s.dt_s, y, valid)
            .map(|r| r.omega)
            .unwrap_or([f64::NAN; 3]);
        if fused.omega.iter().all(|v| v.is_finite()) {
            for (acc, v) in self.second_sum.iter_mut().zip(fused.omega) {
                *acc += v;
            }
            self.second_n += 1;
        }
        let att = match self.attitude.as_mut() {
            None => AttitudeEstimate::NAN,
            Some(a) => {
                // No accelerometer on the board (descriptor `accel_scale = 0`: the front end
                // gives NaN) is absent, not a rejected reading; a saturated one is a reading
                // the filter flags as invalid.
                let accel = if s.accel_saturated {
                    Some([f64::NAN; 3])
                } else {
                    s.accel_m_s2
                        .iter()
                        .all(|v| v.is_finite())
                        .then_some(s.accel_m_s2)
                };
                let mag = (s.mag_fresh && !s.mag_saturated).then_some(s.mag_ut);
                let o = a.step_sensors(s.dt_s, fused.omega, accel, mag);
                if o.initialised {
                    AttitudeEstimate {
                        corrected: o.rate_rad_s,
                        q: o.q,
                        rpy: [o.roll_rad, o.pitch_rad, o.yaw_rad],
                        bias: o.bias_rad_s,
                        cov_diag: o.covariance_diagonal,
                        flags: o.flags.0,
                    }
                } else {
                    AttitudeEstimate {
                        flags: o.flags.0,
                        ..AttitudeEstimate::NAN
                    }
                }
            }
        };
        Estimates {
            fused: fused.omega,
            fused_std: fused.std,
            olc,
            att,
        }
    }

    /// Mean fused rate over the last closed board second, rad/s (NaN when none).
    pub fn last_second_rate(&self) -> [f64; 3] {
        self.last_second
    }

    /// Closes the current second of the fused-rate mean (the filter thread calls it when
    /// the front end closes a board second).
    pub fn close_second(&mut self) {
        self.last_second = if self.second_n == 0 {
            [f64::NAN; 3]
        } else {
            self.second_sum.map(|v| v / f64::from(self.second_n))
        };
        self.second_sum = [0.0; 3];
        self.second_n = 0;
    }
}

fn nan_rate() -> FusedRate {
    FusedRate {
        omega: [f64::NAN; 3],
        std: [f64::NAN; 3],
    }
}
