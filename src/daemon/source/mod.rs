//! Where bytes come from: serial ports ([`serial`], tokio tasks) and dump files
//! ([`replay`], a plain thread), both feeding the same decoder path ([`ingest`]).

pub mod ingest;
pub mod replay;
pub mod serial;
