//! Online identification inside the running pipeline: a static simulated board replayed
//! with a deliberately wrong `[fusion]` noise model and an `[online]` table. The filter
//! thread must hand fits to the identification thread, retune the estimators, and end
//! with a noise model near the simulator's truth.

use std::path::PathBuf;
use vgyro::config::Config;
use vgyro::daemon::pipeline::{self, OutputOptions};
use vgyro::daemon::source::replay::{Chunking, Pacing};

const CONFIG: &str = r#"
[board]
n_gyros = 3

[simulator]
seed = 3
arw_deg_per_sqrt_h = 0.3
bias_instability_deg_per_h = 0.0
rrw_deg_per_h_per_sqrt_h = 100.0
turn_on_bias_deg_per_h = 50.0
scale_factor_ppm = 0.0
misalignment_mrad = 0.0
rho_n = 0.4
rho_b = -0.3
gyro_full_scale_deg_s = 125.0

[fusion]
arw_deg_per_sqrt_h = 0.9
rrw_deg_per_h_per_sqrt_h = 20.0
bandwidth_hz = 10.0

[online]
min_stationary_s = 300
retune_period_s = 60
"#;

#[test]
#[cfg_attr(debug_assertions, ignore = "a 25-minute simulated run: release only")]
fn online_fits_retune_the_running_filter_towards_the_truth() {
    let dir = std::env::temp_dir().join(format!("vgyro-online-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg_path = dir.join("board.toml");
    std::fs::write(&cfg_path, CONFIG).unwrap();
    let cfg = Config::load(&cfg_path).unwrap();
    assert!(cfg.retune_from_online);
    let dump: PathBuf = dir.join("static.bin");
    let model = cfg.simulator.clone().unwrap();
    let mut f = std::io::BufWriter::new(std::fs::File::create(&dump).unwrap());
    vgyro::sim::board::write_stream(&model, 3, 1500.0, None, &mut f, None).unwrap();
    drop(f);
    let s = pipeline::replay(
        &cfg,
        &dump,
        Pacing::Fast,
        Chunking::Fixed(1 << 16),
        &OutputOptions::default(),
    )
    .unwrap();
    // 1500 s, the first fit at >= 300 stationary s, then one per 60 s.
    assert!(s.filter.online_fits >= 15, "fits {}", s.filter.online_fits);
    assert!(s.filter.retunes >= 10, "retunes {}", s.filter.retunes);
    let arw = &s.filter.final_arw_deg_per_sqrt_h[0];
    let rrw = &s.filter.final_rrw_deg_per_h_per_sqrt_h[0];
    for (i, (a, k)) in arw.iter().zip(rrw).enumerate() {
        // Started at 3x the ARW and 1/5 of the RRW; the guard rails bound each step to
        // 1.5x, so this also checks that many retunes happened in sequence.
        assert!(
            (a / 0.3 - 1.0).abs() < 0.08,
            "gyro {i}: ARW {a} (truth 0.3)"
        );
        assert!(
            (k / 100.0 - 1.0).abs() < 0.35,
            "gyro {i}: RRW {k} (truth 100)"
        );
    }
}
