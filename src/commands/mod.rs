//! Subcommands that live in the binary: each module has an `Args` (clap) and a `run`.

pub mod allan;
pub mod analyze;
pub mod cli;
pub mod eval;
pub mod import;
pub mod inspect;
pub mod listen;
pub mod record;
pub mod replay;
pub mod run;
pub mod simulate;
