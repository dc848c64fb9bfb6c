//! No allocation in the per-sample path: a counting global allocator around a whole
//! estimator step (OLC + Kalman virtual gyro + attitude filter, aligned N = 3 and stacked
//! N = 8) after warm-up, with gyros dropping out, a gap, and fresh and held magnetometer
//! samples.

use crate::common::alloc;

fn sample(n: usize) -> vgyro::daemon::front_end::SiSample {
    vgyro::daemon::front_end::SiSample {
        t_s: 0.0,
        t_board_us: 0,
        host_ns: 0,
        seq: 0,
        dt_s: 0.005,
        gap: false,
        reset: false,
        n_gyros: n,
        valid_mask: ((1u32 << n) - 1) as u16,
        gyro_sensor: [[0.0; 3]; 16],
        gyro_body: [[0.0; 3]; 16],
        accel_m_s2: [0.0, 0.0, 9.80665],
        accel_saturated: false,
        mag_ut: [25.0, 0.0, -43.3],
        mag_fresh: false,
        mag_saturated: false,
        temp_c: None,
        average: [0.0; 3],
    }
}

#[test]
fn estimator_steps_do_not_allocate() {
    use vgyro::daemon::estimators::{EstimatorBank, FilterKind, FusionSettings};
    for (n, skew) in [(3usize, false), (8, true)] {
        let settings = FusionSettings {
            noise: vgyro::estimation::fusion::ArrayNoise::from_datasheet(
                &vec![0.3; n],
                &vec![3.0; n],
                &vgyro::estimation::fusion::Correlation::Uniform(0.2),
                &vgyro::estimation::fusion::Correlation::Uniform(0.2),
            )
            .unwrap(),
            rate_model: vgyro::estimation::fusion::RateModel::BandwidthHz(10.0),
            kind: FilterKind::Auto,
            tikhonov: vgyro::estimation::fusion::DEFAULT_TIKHONOV,
            init: Default::default(),
        };
        let mounting: Vec<_> = (0..n)
            .map(|i| {
                if skew {
                    vgyro::estimation::mounting::from_rpy_deg([
                        20.0 * i as f64,
                        10.0 * i as f64,
                        5.0,
                    ])
                } else {
                    vgyro::estimation::mounting::IDENTITY
                }
            })
            .collect();
        let mut bank = EstimatorBank::new(&settings, &mounting, 0.005).unwrap();
        bank.with_attitude(&vgyro::estimation::attitude::AttitudeSettings {
            initial_attitude: vgyro::estimation::attitude::InitialAttitude::Triad {
                averaging_s: 0.5,
            },
            ..vgyro::estimation::attitude::AttitudeSettings::DEFAULT
        })
        .unwrap();
        assert_eq!(bank.stacked, skew);
        let mut s = sample(n);
        let mut step = |k: u32, s: &mut vgyro::daemon::front_end::SiSample| {
            s.mag_fresh = k.is_multiple_of(2);
            s.valid_mask = if k.is_multiple_of(97) {
                0b110
            } else {
                ((1u32 << n) - 1) as u16
            };
            s.dt_s = if k.is_multiple_of(501) { 0.02 } else { 0.005 };
            s.gap = k.is_multiple_of(501);
            for (g, y) in s.gyro_sensor.iter_mut().take(n).enumerate() {
                *y = [1e-4 * g as f64, -2e-4, 3e-4 * (k % 7) as f64];
            }
            bank.step(s)
        };
        for k in 0..1000 {
            step(k, &mut s);
        }
        let before = alloc::on_this_thread();
        let mut last = None;
        for k in 1000..11_000 {
            last = Some(step(k, &mut s));
        }
        let after = alloc::on_this_thread();
        let e = last.unwrap();
        assert!(e.fused.iter().all(|v| v.is_finite()), "{e:?}");
        assert!(
            e.att.q.iter().all(|v| v.is_finite()),
            "attitude initialised: {e:?}"
        );
        assert_eq!(after - before, 0, "N = {n}: allocations in 10,000 steps");
    }
    // The counter sees allocations on this thread (so a zero above means something).
    let before = alloc::on_this_thread();
    let v = std::hint::black_box(vec![0u8; 64]);
    assert!(alloc::on_this_thread() > before && v.len() == 64);
}
