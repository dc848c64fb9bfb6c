//! The estimation core: pure computation on samples, free of I/O (no files, sockets,
//! clocks, channels or threads of its own, except the Allan engine's scoped worker threads
//! in `allan/parallel.rs`; `tests/integration/layering.rs` checks the imports). The daemon
//! ([`crate::daemon`]), the simulator's evaluation ([`crate::eval`]) and the commands all
//! run the same code from here.
//!
//! - [`fusion`]: the first level, the virtual gyro (Kalman filter with cross-correlated
//!   noise, the optimal fixed combination, the Riccati steady state).
//! - [`attitude`]: the second level, the 6-state attitude error filter with accelerometer
//!   and magnetometer aiding.
//! - [`allan`]: the Allan-variance engine (deviations, confidence, noise fit, streaming).
//! - [`online`]: the online identification (stationarity, segments, estimates, the
//!   guarded retune).
//! - [`math`]: the one math layer on nalgebra's fixed-size types (quaternions, 3-vectors,
//!   3x3 matrices behind the project's arrays), shared with the simulator.
//! - [`mounting`], [`units`]: mounting matrices and unit conversions.

pub mod allan;
pub mod attitude;
pub mod fusion;
pub mod math;
pub mod mounting;
pub mod online;
pub mod units;
