//! The real Rerun tools, for the tests that check vgyro's recordings with them.
//!
//! `.ci/run` installs `rerun-sdk` (the pinned version) and sets `VGYRO_RERUN_PYTHON` (a
//! Python with `rerun` importable) and `VGYRO_RERUN_BIN` (the viewer/CLI binary). Without
//! them a plain local `cargo test` stays self-contained: the checks that need the tools
//! say so on stderr and the rest of each test still runs. Under CI (`CI` set) a missing
//! tool is a failure, never a skip.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// A tool a check needs is not there: a failure under CI (`CI` set), else `None` with a
/// note on stderr.
pub fn missing<T>(what: &str) -> Option<T> {
    assert!(
        std::env::var_os("CI").is_none(),
        "{what} is required under CI (.ci/run provides it)"
    );
    eprintln!("{what} not available: that check is skipped (under CI it would fail)");
    None
}

/// Python with the Rerun SDK, when configured.
pub fn python() -> Option<String> {
    match std::env::var("VGYRO_RERUN_PYTHON")
        .ok()
        .filter(|s| !s.is_empty())
    {
        Some(p) => Some(p),
        None => missing("VGYRO_RERUN_PYTHON (a Python with rerun-sdk)"),
    }
}

/// The `rerun` binary, when configured.
pub fn rerun_bin() -> Option<PathBuf> {
    match std::env::var_os("VGYRO_RERUN_BIN").filter(|s| !s.is_empty()) {
        Some(p) => Some(PathBuf::from(p)),
        None => missing("VGYRO_RERUN_BIN (the rerun binary)"),
    }
}

/// A private config/data home for the viewer binary (no analytics, no writes to $HOME).
pub fn rerun_command(bin: &Path, home: &Path) -> Command {
    let mut c = Command::new(bin);
    c.env("XDG_CONFIG_HOME", home.join("config"))
        .env("XDG_DATA_HOME", home.join("data"))
        .env("XDG_CACHE_HOME", home.join("cache"))
        .env("RERUN_ANALYTICS", "0");
    // The tests stop the viewer with SIGINT (it then flushes its --save file). A shell
    // that starts the tests in the background without job control (`cargo test &` in a
    // script) hands them SIGINT ignored, which exec keeps: reset it for the viewer.
    // SAFETY: between fork and exec the closure only calls signal(2), which is
    // async-signal-safe, and allocates nothing.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut c, || {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            Ok(())
        });
    }
    c
}

/// The file starts like an RRD stream (magic `RRF2`) and is not just a header.
pub fn looks_like_rrd(p: &Path) -> bool {
    std::fs::read(p)
        .map(|b| b.len() > 1024 && b.starts_with(b"RRF2"))
        .unwrap_or(false)
}

/// `rerun rrd verify FILE` passes (when the binary is configured); returns whether it ran.
pub fn verify(p: &Path, home: &Path) -> bool {
    verify_with(p, home, &[])
}

/// `rerun rrd verify ARGS FILE` (e.g. `--check-footers=false` for a daemon's file, which
/// has no footer by design).
pub fn verify_with(p: &Path, home: &Path, args: &[&str]) -> bool {
    let Some(bin) = rerun_bin() else {
        eprintln!("VGYRO_RERUN_BIN not set: `rerun rrd verify` skipped");
        return false;
    };
    let out = rerun_command(&bin, home)
        .args(["rrd", "verify"])
        .args(args)
        .arg(p)
        .output()
        .expect("run rerun");
    assert!(
        out.status.success(),
        "rerun rrd verify {}: {}\n{}",
        p.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    true
}
