//! Online noise identification in the filter thread (`docs/MODELS.md`,
//! "Overlapping Allan variance" and "First level"; NIST SP 1065 for the confidence): the
//! measured ARW N_i, bias instability B_i, RRW K_i and cross-gyro correlations that retune
//! the first-level filter's `R` and `Q_b` ([`ArrayNoise`]). Pure: no I/O, no clocks.
//!
//! Data path, once per board second (tau0 = 1 s):
//!
//! ```text
//! SecondInput (1 Hz means, rad/s) -> Stationarity (accel |a|, std, rate, hysteresis)
//!   -> stationary and all gyros valid: push into 3 SegmentedCovariance (one per sensor
//!      axis, channels = gyros: AVAR_ij(tau) for every pair)
//!   -> otherwise: close the open run (a gap is never spliced)
//! estimate(): fit sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2ln2/pi)B^2 + K^2 tau/3 + R^2 tau^2/2
//!   per gyro and axis and pooled over axes; cross curves give rho_n, rho_b
//! retune(current): guard rails (retune.rs) -> new ArrayNoise + RetuneEvent
//! ```
//!
//! Why 1 Hz is enough: the mean of a second of white noise of density N has variance
//! N^2 / 1 s, so the Allan variance of the 1 Hz means at tau = m s is N^2/tau exactly as at
//! the board rate (tau >= 1 s is all the fit uses), and averaging is linear, so the white
//! parts of two gyros' means keep the correlation rho_n. What 1 Hz loses is quantization
//! and anything above 0.5 Hz, which the first-level model does not contain. No 10 Hz path:
//! at N = 3 and 1 h the 1 Hz data already give N within ~1 % and rho_n within ~0.02.
//!
//! A second is used only if the detector accepts it *and* every gyro is valid with finite
//! means on all three axes (the covariance needs every channel); anything else ends the
//! run. A permanently dead gyro therefore stops identification: rebuild `OnlineNoise`
//! without it. Per-second cost: 3 `StreamingCovariance::push` (n(n+1)/2 products per tau),
//! no allocation except one template clone when a run ends.
//!
//! Layout: [`stationarity`] (detector), [`segments`] (runs, pooling), `estimate.rs` (fits,
//! [`NoiseEstimate`]), [`retune`] (guard rails, PSD projection, [`RetuneEvent`]).

mod estimate;
pub mod retune;
pub mod segments;
pub(crate) mod selective;
pub mod stationarity;

pub use estimate::{GyroNoise, NoiseEstimate, TermEstimates};
pub use retune::{nearest_correlation, ParamChange, RetuneEvent, Why};
pub use segments::SegmentedCovariance;
pub use stationarity::{Motion, Stationarity, StationaritySettings, Verdict};

use crate::estimation::allan::{AllanError, TauGrid};
use crate::estimation::fusion::{ArrayNoise, MAX_GYROS};

/// Settings of the online identification (config `[online]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineSettings {
    /// Largest tau accumulated, s (ring memory 2 tau per channel). Default 1000.
    pub max_tau_s: f64,
    /// Log-spaced cluster sizes per decade from 1 s. Default 10.
    pub taus_per_decade: usize,
    /// Stationary seconds before the first retune. Default 600.
    pub min_stationary_s: u32,
    /// Board seconds between retunes. Default 60.
    pub retune_period_s: u32,
    /// Largest factor by which N_i or K_i may change per retune (> 1). Default 1.5.
    pub max_step_ratio: f64,
    /// Largest change of a correlation coefficient per retune (> 0). Default 0.1.
    pub max_rho_step: f64,
    /// Correlations whose fitted sigma exceeds this are not moved. Default 0.15.
    pub max_rho_sigma: f64,
    /// Smallest eigenvalue kept by the correlation projection (0 < eps < 1). Default 1e-3.
    pub min_eigenvalue: f64,
    /// Confidence level of the Allan points' bounds. Default 0.683.
    pub confidence: f64,
    /// The stationarity detector, `[online.stationarity]`.
    pub stationarity: StationaritySettings,
}

impl Default for OnlineSettings {
    fn default() -> Self {
        Self {
            max_tau_s: 1000.0,
            taus_per_decade: 10,
            min_stationary_s: 600,
            retune_period_s: 60,
            max_step_ratio: 1.5,
            max_rho_step: 0.1,
            max_rho_sigma: 0.15,
            min_eigenvalue: 1e-3,
            confidence: 0.683,
            stationarity: StationaritySettings::default(),
        }
    }
}

/// Errors of the online identification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OnlineError {
    #[error("online.{key} = {value} is out of range ({requirement})")]
    Setting {
        key: &'static str,
        value: f64,
        requirement: &'static str,
    },
    #[error("gyro count {n} out of range 1..={max}")]
    GyroCount { n: usize, max: usize },
    #[error("{what}: expected {expected} gyros, got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("Allan accumulator: {0}")]
    Allan(#[from] AllanError),
}

/// One board second as the filter thread sees it.
#[derive(Debug, Clone, Copy)]
pub struct SecondInput<'a> {
    /// Per gyro, its sensor axes, mean rate over the second, rad/s.
    pub gyro_mean: &'a [[f64; 3]],
    /// Per gyro: all its channels were valid (not saturated, present) for the whole second.
    pub valid: &'a [bool],
    /// Accelerometer mean over the second, body frame, m/s^2.
    pub accel_mean: [f64; 3],
    /// Accelerometer standard deviation over the second, per axis, m/s^2.
    pub accel_std: [f64; 3],
    /// Mean body rate over the second (plain average of the gyros or the fused rate), rad/s.
    pub rate_mean: [f64; 3],
}

/// What happened to one second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SecondStatus {
    /// Entered the accumulators.
    Accepted,
    /// Stationary but still inside the hysteresis hold: skipped, run closed.
    Settling,
    /// Moving: skipped, run closed.
    Moving(Motion),
    /// A gyro invalid or a mean not finite: skipped, run closed.
    Invalid,
}

/// Online noise identification of one board (see the module doc).
#[derive(Debug, Clone)]
pub struct OnlineNoise {
    n: usize,
    settings: OnlineSettings,
    detector: Stationarity,
    accs: [SegmentedCovariance; 3],
    buf: Vec<f64>,
    seconds: u64,
    last_retune_at: Option<u64>,
    last_event: Option<RetuneEvent>,
}

fn check_settings(s: &OnlineSettings) -> Result<(), OnlineError> {
    let bad = |key, value: f64, requirement| {
        Err(OnlineError::Setting {
            key,
            value,
            requirement,
        })
    };
    if !(s.max_tau_s.is_finite() && s.max_tau_s >= 4.0) {
        return bad("max_tau_s", s.max_tau_s, ">= 4 s");
    }
    if !(1..=100).contains(&s.taus_per_decade) {
        return bad("taus_per_decade", s.taus_per_decade as f64, "1..=100");
    }
    if !(s.max_step_ratio.is_finite() && s.max_step_ratio > 1.0) {
        return bad("max_step_ratio", s.max_step_ratio, "> 1");
    }
    if !(s.max_rho_step.is_finite() && s.max_rho_step > 0.0) {
        return bad("max_rho_step", s.max_rho_step, "> 0");
    }
    if !(s.max_rho_sigma.is_finite() && s.max_rho_sigma > 0.0) {
        return bad("max_rho_sigma", s.max_rho_sigma, "> 0");
    }
    if !(s.min_eigenvalue > 0.0 && s.min_eigenvalue < 1.0) {
        return bad("min_eigenvalue", s.min_eigenvalue, "in (0, 1)");
    }
    if !(s.confidence > 0.0 && s.confidence < 1.0) {
        return bad("confidence", s.confidence, "in (0, 1)");
    }
    if s.retune_period_s == 0 {
        return bad("retune_period_s", 0.0, ">= 1");
    }
    s.stationarity
        .check()
        .or_else(|(key, value, requirement)| bad(key, value, requirement))
}

impl OnlineNoise {
    /// Accumulators for `n_gyros` gyros (1..=16) with validated `settings`.
    pub fn new(n_gyros: usize, settings: OnlineSettings) -> Result<Self, OnlineError> {
        if !(1..=MAX_GYROS).contains(&n_gyros) {
            return Err(OnlineError::GyroCount {
                n: n_gyros,
                max: MAX_GYROS,
            });
        }
        check_settings(&settings)?;
        let max_m = settings.max_tau_s.floor() as usize;
        let ms = TauGrid::PerDecade(settings.taus_per_decade).cluster_sizes(1.0, max_m)?;
        let acc = SegmentedCovariance::new(n_gyros, 1.0, &ms)?;
        Ok(Self {
            n: n_gyros,
            settings,
            detector: Stationarity::new(settings.stationarity),
            accs: [acc.clone(), acc.clone(), acc],
            buf: vec![0.0; n_gyros],
            seconds: 0,
            last_retune_at: None,
            last_event: None,
        })
    }

    /// Number of gyros.
    pub fn n_gyros(&self) -> usize {
        self.n
    }

    /// The settings in force.
    pub fn settings(&self) -> &OnlineSettings {
        &self.settings
    }

    /// Board seconds pushed.
    pub fn seconds(&self) -> u64 {
        self.seconds
    }

    /// Stationary seconds in the accumulators.
    pub fn stationary_s(&self) -> usize {
        self.accs[0].samples()
    }

    /// Cluster sizes (= tau in s), ascending.
    pub fn cluster_sizes(&self) -> &[usize] {
        self.accs[0].cluster_sizes()
    }

    /// Pooled-over-runs Allan covariance of gyros `i`, `j` on sensor axis `axis` at the
    /// `idx`-th cluster size, (rad/s)^2, with its term count.
    pub fn avar(&self, axis: usize, idx: usize, i: usize, j: usize) -> Option<(f64, usize)> {
        let acc = self.accs.get(axis)?;
        Some((acc.avar(idx, i, j)?, acc.terms(idx)))
    }

    /// One board second: stationarity, then accumulate or close the run. Only a length
    /// mismatch is an error (and changes nothing).
    pub fn push_second(&mut self, s: &SecondInput<'_>) -> Result<SecondStatus, OnlineError> {
        for (what, got) in [("gyro_mean", s.gyro_mean.len()), ("valid", s.valid.len())] {
            if got != self.n {
                return Err(OnlineError::Length {
                    what,
                    expected: self.n,
                    got,
                });
            }
        }
        self.seconds += 1;
        let verdict = self.detector.update(s.accel_mean, s.accel_std, s.rate_mean);
        let all_valid =
            s.valid.iter().all(|&v| v) && s.gyro_mean.iter().flatten().all(|v| v.is_finite());
        let status = match verdict {
            Verdict::Stationary if all_valid => SecondStatus::Accepted,
            Verdict::Stationary => SecondStatus::Invalid,
            Verdict::Settling { .. } => SecondStatus::Settling,
            Verdict::Moving(m) => SecondStatus::Moving(m),
        };
        if status != SecondStatus::Accepted {
            self.accs.iter_mut().for_each(|a| a.close_run());
            return Ok(status);
        }
        for (axis, acc) in self.accs.iter_mut().enumerate() {
            for (b, g) in self.buf.iter_mut().zip(s.gyro_mean) {
                *b = g[axis];
            }
            acc.push(&self.buf)?;
        }
        Ok(status)
    }

    /// The current estimate (fits every gyro and pair; call at the telemetry or retune
    /// period, not per board sample). `None` while fewer than three taus are usable.
    ///
    /// Cost (release, 28 taus): ~0.8 s for 16 gyros, dominated by the 8 `fit_noise` calls
    /// per gyro (3 axes + pooled, two passes each); too slow for the filter thread's
    /// 5 ms sample budget at that size, so run it (and `retune`) on a clone off the thread.
    pub fn estimate(&self) -> Option<NoiseEstimate> {
        estimate::estimate(&self.accs, self.n, self.settings.confidence)
    }

    /// A guarded retune of `current` (see [`retune`]), or `None` when not due: fewer than
    /// `min_stationary_s` stationary seconds, less than `retune_period_s` since the last
    /// retune, no estimate yet, or `current` has a different gyro count.
    pub fn retune(&mut self, current: &ArrayNoise) -> Option<ArrayNoise> {
        if current.n() != self.n || self.stationary_s() < self.settings.min_stationary_s as usize {
            return None;
        }
        if let Some(t) = self.last_retune_at {
            if self.seconds - t < u64::from(self.settings.retune_period_s) {
                return None;
            }
        }
        let est = self.estimate()?;
        let s = &self.settings;
        let rails = retune::Rails {
            max_step_ratio: s.max_step_ratio,
            max_rho_step: s.max_rho_step,
            max_rho_sigma: s.max_rho_sigma,
            min_eigenvalue: s.min_eigenvalue,
        };
        let (noise, event) = retune::apply(current, &est, &rails, self.seconds)?;
        self.last_retune_at = Some(self.seconds);
        self.last_event = Some(event);
        Some(noise)
    }

    /// The log entry of the last retune.
    pub fn last_event(&self) -> Option<&RetuneEvent> {
        self.last_event.as_ref()
    }
}
