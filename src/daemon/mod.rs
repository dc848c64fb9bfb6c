//! The live data path: everything between a byte on a port (or in a dump) and a row, a
//! datagram or a viewer message, with the threads that carry it (drawn in the crate doc).
//!
//! - [`source`]: [`source::serial`] (tokio reader tasks), [`source::replay`] (dump files),
//!   [`source::ingest`] (bytes -> frames -> ring, shared by both).
//! - [`frame`]: [`frame::RxFrame`], a frame with its host receive time; [`ring`]: the
//!   lock-free reader -> filter hand-off.
//! - [`front_end`]: the filter thread's pure front end (raw counts -> SI units, the board
//!   timeline, gaps, validity, mounting, plain average, 1 Hz decimation).
//! - [`estimators`]: the bank run per sample (optimal fixed combination, Kalman virtual
//!   gyro, attitude), built on [`crate::estimation`].
//! - [`filter_thread`]: the thread itself; [`identify_thread`]: the online
//!   identification's thread and the filter thread's side of it.
//! - [`histogram`]: the log-bucketed duration histogram of the step times and lags.
//! - [`rows`]: what the filter thread emits (and its CSV form); [`output_thread`]: the
//!   thread that writes rows, per-second log lines and the health line.
//! - [`capture`]: the raw-byte tee; [`pipeline`]: wires the threads for `run` and
//!   `replay`; [`notify`]: systemd's READY / WATCHDOG / STATUS notifications;
//!   [`shutdown`]: the stop request every thread and task shares.
//!
//! Each configuration section is owned by the module that uses it (raw serde struct,
//! validated type, validation): `[board]` [`board`], `[[serial]]` [`source::serial`],
//! `[run]` [`run_config`], `[ring]` [`ring`], `[filter_thread]` [`filter_thread`],
//! `[capture]` [`capture`], `[fusion]` and `[attitude]` [`estimators::config`].

pub mod board;
pub mod capture;
pub mod estimators;
pub mod filter_thread;
pub mod frame;
pub mod front_end;
pub mod histogram;
pub mod identify_thread;
pub mod notify;
pub mod output_thread;
pub mod pipeline;
pub mod ring;
pub mod rows;
pub mod run_config;
pub mod shutdown;
pub mod source;
