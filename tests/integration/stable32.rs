//! Stable32 reference tables (AllanTools test suite, github.com/aewallin/allantools `tests/`, read in place from `VGYRO_STABLE32_DIR`) against the
//! batch engine: deviation, term count, and the 68.3 % bounds where Stable32 printed them.
//!
//! The tables live outside the repository: set `VGYRO_STABLE32_DIR` to the
//! `allantools-stable32` folder. Unset, the tests print that they were skipped, unless `CI`
//! is set, in which case a missing directory is a failure.

use std::path::{Path, PathBuf};

use vgyro::estimation::allan::deviation::{deviation_at, edf_for};
use vgyro::estimation::allan::{
    autocorr_noise_id, confidence_bounds, stable32_max_m, Data, Statistic, TauGrid,
};

fn data_dir() -> Option<PathBuf> {
    match std::env::var_os("VGYRO_STABLE32_DIR") {
        Some(d) => Some(PathBuf::from(d)),
        None => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI is set but VGYRO_STABLE32_DIR is not: the Stable32 checks cannot run"
            );
            eprintln!("skipped: VGYRO_STABLE32_DIR is not set");
            None
        }
    }
}

fn read_series(path: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            l.parse::<f64>()
                .unwrap_or_else(|e| panic!("{}: {l:?}: {e}", path.display()))
        })
        .collect()
}

struct Row {
    m: usize,
    tau: f64,
    n: usize,
    alpha: i32,
    min: f64,
    dev: f64,
    max: f64,
}

fn read_table(path: &Path) -> (Statistic, Vec<Row>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut stat = None;
    let mut rows = Vec::new();
    for line in text.lines() {
        if let Some(t) = line.strip_prefix("# Sigma Type:") {
            stat = Some(match t.trim() {
                "Allan" => Statistic::Adev,
                "Overlapping Allan" => Statistic::Oadev,
                "Modified Allan" => Statistic::Mdev,
                "Time" => Statistic::Tdev,
                "Hadamard" => Statistic::Hdev,
                "Overlapping Hadamard" => Statistic::Ohdev,
                other => panic!("{}: unknown sigma type {other}", path.display()),
            });
            continue;
        }
        if line.trim_start().starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let c: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(c.len(), 7, "{}: {line}", path.display());
        let f = |i: usize| {
            c[i].parse::<f64>()
                .unwrap_or_else(|e| panic!("{line}: {e}"))
        };
        rows.push(Row {
            m: f(0) as usize,
            tau: f(1),
            n: f(2) as usize,
            alpha: f(3) as i32,
            min: f(4),
            dev: f(5),
            max: f(6),
        });
    }
    (
        stat.unwrap_or_else(|| panic!("{}: no Sigma Type", path.display())),
        rows,
    )
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

/// Check one table; returns (max dev error, max bound error, noise-ID agreement).
fn check_table(dir: &Path, table: &str, data: Data<'_>, tau0: f64, dev_tol: f64) {
    let (stat, rows) = read_table(&dir.join(table));
    assert!(!rows.is_empty(), "{table}: no rows");
    let (raw, is_angle) = match data {
        Data::Rate(r) => (r, false),
        Data::Angle(a) => (a, true),
    };
    let n_angle = if is_angle { raw.len() } else { raw.len() + 1 };
    let mut worst_dev: f64 = 0.0;
    let mut worst_ci: f64 = 0.0;
    let (mut id_ok, mut id_total) = (0, 0);
    for r in &rows {
        assert!(
            rel(r.m as f64 * tau0, r.tau) < 1e-4,
            "{table}: m {} tau {}",
            r.m,
            r.tau
        );
        let (dev, n) = deviation_at(stat, data, tau0, r.m)
            .expect("valid input")
            .unwrap_or_else(|| panic!("{table}: no terms at m = {}", r.m));
        assert_eq!(n, r.n, "{table}: term count at m = {}", r.m);
        let e = rel(dev, r.dev);
        worst_dev = worst_dev.max(e);
        assert!(
            e < dev_tol,
            "{table}: m = {}: {dev:e} vs {:e} (rel {e:.2e})",
            r.m,
            r.dev
        );
        if r.min > 0.0 && r.max > 0.0 {
            let edf = edf_for(stat, r.alpha, r.m, n_angle).expect("edf");
            let (lo, hi) = confidence_bounds(dev, edf, 0.683).expect("bounds");
            let e = rel(lo, r.min).max(rel(hi, r.max));
            worst_ci = worst_ci.max(e);
            assert!(
                e < 0.02,
                "{table}: m = {} alpha {}: bounds {lo:e}..{hi:e} vs {:e}..{:e}",
                r.m,
                r.alpha,
                r.min,
                r.max
            );
        }
        let dmax = if matches!(stat, Statistic::Hdev | Statistic::Ohdev) {
            3
        } else {
            2
        };
        if let Some(id) = autocorr_noise_id(raw, r.m, is_angle, dmax).expect("id") {
            id_total += 1;
            id_ok += usize::from(id.alpha == r.alpha);
        }
    }
    if table.contains("octave") {
        let n_rate = n_angle - 1;
        let ms = TauGrid::Octave
            .cluster_sizes(tau0, stable32_max_m(n_rate))
            .expect("grid");
        let ms: Vec<usize> = ms
            .into_iter()
            .filter(|&m| stat.n_terms(n_angle, m) >= 4)
            .collect();
        let want: Vec<usize> = rows.iter().map(|r| r.m).collect();
        assert_eq!(ms, want, "{table}: octave grid");
    }
    println!(
        "{table:<32} {stat:?}: {} rows, max dev rel err {worst_dev:.2e}, max bound rel err {worst_ci:.2e}, noise ID agrees {id_ok}/{id_total}",
        rows.len()
    );
}

#[test]
fn phasedat() {
    let Some(dir) = data_dir() else { return };
    let dir = dir.join("phasedat");
    let x = read_series(&dir.join("PHASE.DAT"));
    assert_eq!(x.len(), 1001);
    for stat in ["adev", "oadev", "mdev", "tdev", "hdev", "ohdev"] {
        check_table(
            &dir,
            &format!("phase_dat_{stat}.txt"),
            Data::Angle(&x),
            1.0,
            1e-4,
        );
        check_table(
            &dir,
            &format!("phase_dat_{stat}_octave.txt"),
            Data::Angle(&x),
            1.0,
            1e-4,
        );
    }
}

#[test]
fn pink_frequency() {
    let Some(dir) = data_dir() else { return };
    let dir = dir.join("pink_frequency");
    let y = read_series(&dir.join("pink_frequency.txt"));
    assert_eq!(y.len(), 10_000);
    for stat in ["adev", "oadev", "mdev", "tdev", "hdev", "ohdev"] {
        check_table(&dir, &format!("{stat}.txt"), Data::Rate(&y), 42.0, 1e-4);
    }
    check_table(&dir, "s32_oadev_octave.txt", Data::Rate(&y), 1.0, 1e-4);
}

#[test]
fn ocxo() {
    let Some(dir) = data_dir() else { return };
    let dir = dir.join("ocxo");
    let f = read_series(&dir.join("ocxo_frequency.txt"));
    assert_eq!(f.len(), 19_982);
    let y: Vec<f64> = f.iter().map(|v| (v - 1e7) / 1e7).collect();
    for table in ["stable32_adev_alltau.txt", "stable32_oadev_alltau.txt"] {
        check_table(&dir, table, Data::Rate(&y), 1.0, 1e-4);
    }
    for stat in ["adev", "oadev", "mdev", "tdev", "hdev", "ohdev"] {
        check_table(
            &dir,
            &format!("{stat}_octave.txt"),
            Data::Rate(&y),
            1.0,
            2e-3,
        );
    }
}

#[test]
fn keysight_tic() {
    let Some(dir) = data_dir() else { return };
    let dir = dir.join("Keysight53230A_ti_noise_floor");
    let x = read_series(&dir.join("tic_phase.txt"));
    assert_eq!(x.len(), 55_688);
    for stat in ["adev", "oadev", "mdev", "hdev"] {
        check_table(&dir, &format!("tic_{stat}.txt"), Data::Angle(&x), 1.0, 1e-4);
    }
}
