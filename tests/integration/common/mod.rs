//! What several test modules need: scratch directories, free ports, the thread-counted
//! allocator, a Python with the packages a test needs, the CSV and float readers, and the Rerun tools ([`rerun_tools`]).

pub mod alloc;
pub mod rerun_tools;

use std::path::{Path, PathBuf};

/// A fresh, empty scratch directory `vgyro-<area>-<name>-<pid>` under the system's temp
/// dir (removed first if an earlier run left it). `area` keeps the modules apart: all
/// tests share one process.
pub fn tmpdir(area: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vgyro-{area}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

/// `dump` replayed as fast as possible with `chunking`, its CSV written to `out` and
/// returned; no row may be dropped on the way (ring or output).
pub fn replay_csv(
    cfg: &vgyro::config::Config,
    dump: &Path,
    chunking: vgyro::daemon::source::replay::Chunking,
    out: &Path,
) -> String {
    let s = vgyro::daemon::pipeline::replay(
        cfg,
        dump,
        vgyro::daemon::source::replay::Pacing::Fast,
        chunking,
        &vgyro::daemon::pipeline::OutputOptions {
            csv: Some(out.to_path_buf()),
            log_seconds: false,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{}: {e}", dump.display()));
    assert_eq!(s.filter.output_drops, 0);
    assert!(
        s.filter.ring_drops.iter().all(|&d| d == 0),
        "{:?}",
        s.filter.ring_drops
    );
    std::fs::read_to_string(out).unwrap_or_else(|e| panic!("{}: {e}", out.display()))
}

/// A port on loopback that nobody was bound to a moment ago (TCP and UDP share the
/// ephemeral range; the listener is dropped before the port is handed out).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or_else(|e| panic!("no free port on 127.0.0.1: {e}"))
}

/// A Python that can `import` every module of `modules` (space-separated):
/// `VGYRO_PYTHON`, default `python3`. Missing, it fails under CI (saying `pip install
/// {pip}`) and says what it skips otherwise.
pub fn python_with(modules: &str, pip: &str) -> Option<String> {
    let py = std::env::var("VGYRO_PYTHON").unwrap_or_else(|_| "python3".into());
    let imports = modules.split_whitespace().collect::<Vec<_>>().join(", ");
    let ok = std::process::Command::new(&py)
        .args(["-c", &format!("import {imports}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{py} that imports {imports} is required under CI (pip install {pip})"
    );
    eprintln!("skipping a test: {py} cannot import {imports} (pip install {pip})");
    None
}

/// A Python with the independent MCAP readers and writers (PyPI `mcap`,
/// `mcap-ros2-support`), see [`python_with`].
pub fn mcap_python() -> Option<String> {
    python_with(
        "mcap mcap_ros2.writer mcap_ros2.reader",
        "mcap mcap-ros2-support",
    )
}

/// A CSV of numbers as a header index and rows (`NaN`, and anything else that is not a
/// number, as NaN).
pub fn csv_numbers(path: &Path) -> (std::collections::HashMap<String, usize>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .enumerate()
        .map(|(i, h)| (h.to_string(), i))
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|c| c.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (header, rows)
}

/// Floats a Python reader sent as their IEEE 754 bits (exact through JSON).
pub fn float_bits(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| f64::from_bits(x.as_i64().expect("bits") as u64))
        .collect()
}

/// `got` against the golden file `golden` (`label` names the case in the message): equal,
/// or a panic at the first line that differs with both line counts. With `VGYRO_BLESS`
/// set the golden is rewritten instead, and `true` is returned (the caller may bless
/// files of its own beside it).
pub fn check_golden(golden: &Path, got: &str, label: &str) -> bool {
    if std::env::var_os("VGYRO_BLESS").is_some() {
        std::fs::write(golden, got).unwrap_or_else(|e| panic!("{}: {e}", golden.display()));
        eprintln!("blessed {}", golden.display());
        return true;
    }
    let want = std::fs::read_to_string(golden)
        .unwrap_or_else(|e| panic!("{}: {e} (bless with VGYRO_BLESS=1)", golden.display()));
    if want != got {
        let (i, (a, b)) = want
            .lines()
            .zip(got.lines())
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .unwrap_or((0, ("", "")));
        panic!(
            "{label}: replay differs from {} at line {}:\n golden: {a}\n    now: {b}\n(lines: golden {}, now {})",
            golden.display(),
            i + 1,
            want.lines().count(),
            got.lines().count()
        );
    }
    false
}

/// `vgyro import` of one ANSFL quadrotor flight (Hurwitz & Klein, arXiv:2310.13452) as
/// the real-data tests and `bench/real_attitude.py` do it: the four `IMU_k.csv.gz` files
/// (given after these arguments) as one N = 4 board on their shared clock, unit 1's
/// accelerometer.
pub const FLIGHT_IMPORT_ARGS: [&str; 15] = [
    "--force",
    "--time-col",
    "time",
    "--time-unit",
    "s",
    "--gyro-cols",
    "Gyr_X,Gyr_Y,Gyr_Z",
    "--gyro-unit",
    "deg/s",
    "--accel-cols",
    "Acc_X,Acc_Y,Acc_Z",
    "--accel-unit",
    "m/s2",
    "--accel-from",
    "1",
];
