//! The attitude filter (second level) against independent truth: hand-built disturbances
//! for the gates, and the simulator (`vgyro::sim`) for accuracy and consistency. The
//! virtual gyro fed to the filter is built here: the exact mean rate of each sample
//! interval from the simulator's truth attitudes, `Log(q_{k-1}* q_k) / dt`, plus white
//! noise and a random-walk bias drawn from a test-only stream (so the filter's model holds
//! exactly and NEES has a chi-square law), or plus the simulator's own gyro error.

use vgyro::estimation::attitude::{
    AttitudeError, AttitudeFilter, AttitudeFlags, AttitudeSettings, InitialAttitude, UpdateOutcome,
};
use vgyro::estimation::math as quat;
use vgyro::estimation::units::{DEG, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H};
use vgyro::sim::rng::Stream;
use vgyro::sim::{MotionParams, SimParams, Simulator};

type Vec3 = [f64; 3];
const I3: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
const G: f64 = 9.806_65;
const DT: f64 = 0.005;

/// The default reference field: 50 uT, dip 60 deg, declination 0 (ENU).
fn field() -> Vec3 {
    let i = 60.0 * DEG;
    [0.0, 50.0 * i.cos(), -50.0 * i.sin()]
}

fn body(q: &[f64; 4], v: &Vec3) -> Vec3 {
    quat::mat_t_vec(&quat::to_dcm(q), v)
}

/// Angle between two attitudes, rad.
fn angle(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    quat::norm(&quat::qlog(&quat::qmul(&quat::qconj(a), b)))
}

/// A filter at `q` that has seen `seconds` of exact, noise-free readings at rest.
fn settled(settings: AttitudeSettings, q: [f64; 4], seconds: f64) -> AttitudeFilter {
    let mut f = AttitudeFilter::new(settings).unwrap();
    f.set_attitude(q).unwrap();
    let (a, m) = (body(&q, &[0.0, 0.0, G]), body(&q, &field()));
    for _ in 0..(seconds / DT) as usize {
        f.predict(DT, [0.0; 3]);
        assert!(f.update_accel(a).is_accepted());
        assert!(f.update_mag(m).is_accepted());
    }
    f
}

fn q0() -> [f64; 4] {
    quat::from_euler_zyx(10.0 * DEG, -5.0 * DEG, 40.0 * DEG)
}

#[test]
fn accel_gates_reject_a_burst_by_norm_and_a_subtle_push_by_chi2() {
    let q = q0();
    let mut f = settled(AttitudeSettings::DEFAULT, q, 5.0);
    let a = body(&q, &[0.0, 0.0, G]);
    // +3 m/s^2 along body x: the norm moves by far more than the 0.5 m/s^2 gate.
    let burst = quat::add(&a, &[3.0, 0.0, 0.0]);
    assert!((quat::norm(&burst) - G).abs() > 0.5);
    let before = f.quaternion();
    let out = f.update_accel(burst);
    assert_eq!(
        out,
        UpdateOutcome::Rejected {
            flags: AttitudeFlags::ACCEL_REJECTED_NORM,
            nis: None
        }
    );
    assert!(f.flags().contains(AttitudeFlags::ACCEL_REJECTED_NORM));
    // 0.3 m/s^2 orthogonal to gravity: the norm changes by 0.3^2 / (2 g) = 4.6 mm/s^2,
    // inside the gate, but the innovation is 15 sigma of the 0.02 m/s^2 noise.
    let side = quat::scale(&quat::cross(&a, &[0.0, 0.0, 1.0]), 1.0);
    let side = quat::scale(&side, 0.3 / quat::norm(&side));
    let push = quat::add(&a, &side);
    assert!((quat::norm(&push) - G).abs() < 0.01);
    match f.update_accel(push) {
        UpdateOutcome::Rejected {
            flags,
            nis: Some(nis),
        } => {
            assert_eq!(flags, AttitudeFlags::ACCEL_REJECTED_CHI2);
            assert!(nis > 16.27, "{nis}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(f.quaternion(), before);
    let c = f.counters();
    assert_eq!((c.accel_rejected_norm, c.accel_rejected_chi2), (1, 1));
    // The true reading is still accepted afterwards.
    assert!(f.update_accel(a).is_accepted());
}

#[test]
fn mag_gates_reject_anomalies_by_norm_and_by_dip() {
    let q = q0();
    let mut f = settled(AttitudeSettings::DEFAULT, q, 5.0);
    let m = body(&q, &field());
    // +15 uT along the field: norm 65 uT against 50 +- 10.
    let stronger = quat::scale(&m, 65.0 / 50.0);
    let out = f.update_mag(stronger);
    assert!(
        matches!(out, UpdateOutcome::Rejected { flags, .. } if flags == AttitudeFlags::MAG_REJECTED_NORM)
    );
    // Same norm, dip 75 deg instead of 60 (the field turned 15 deg towards the vertical).
    let i = 75.0 * DEG;
    let steep = body(&q, &[0.0, 50.0 * i.cos(), -50.0 * i.sin()]);
    let out = f.update_mag(steep);
    assert!(
        matches!(out, UpdateOutcome::Rejected { flags, .. } if flags == AttitudeFlags::MAG_REJECTED_DIP)
    );
    // Same dip, heading off by 20 deg: passes norm and dip, fails the 1-dof chi-square.
    let turned = body(
        &quat::qmul(&quat::qexp(&[0.0, 0.0, 20.0 * DEG]), &q),
        &field(),
    );
    match f.update_mag(turned) {
        UpdateOutcome::Rejected {
            flags,
            nis: Some(nis),
        } => {
            assert_eq!(flags, AttitudeFlags::MAG_REJECTED_CHI2);
            assert!(nis > 10.83, "{nis}");
        }
        other => panic!("{other:?}"),
    }
    let c = f.counters();
    assert_eq!(
        (c.mag_rejected_norm, c.mag_rejected_dip, c.mag_rejected_chi2),
        (1, 1, 1)
    );
    assert!(angle(&f.quaternion(), &q) < 1e-9);
}

/// A field tilted 2 deg about the horizontal axis at 45 deg between East and North: it
/// changes the dip and the heading a little (inside every gate).
fn tilted_field(q: &[f64; 4]) -> Vec3 {
    let s = 2.0 * DEG / 2f64.sqrt();
    body(
        q,
        &quat::mat_vec(&quat::to_dcm(&quat::qexp(&[s, s, 0.0])), &field()),
    )
}

#[test]
fn heading_only_update_leaves_roll_and_pitch_unchanged() {
    let q = q0();
    // Fresh (tilt std 2 deg, no correlations) and settled (correlated P) filters.
    for seconds in [0.0, 2.0] {
        let mut f = settled(AttitudeSettings::DEFAULT, q, seconds);
        let (r0, p0, y0) = quat::to_euler_zyx(&f.quaternion());
        assert!(f.update_mag(tilted_field(&q)).is_accepted());
        let (r1, p1, y1) = quat::to_euler_zyx(&f.quaternion());
        assert!(
            (r1 - r0).abs() < 1e-13 && (p1 - p0).abs() < 1e-13,
            "{seconds}: {r0} {r1} {p0} {p1}"
        );
        assert!((y1 - y0).abs() > 1e-4, "yaw moved {}", y1 - y0);
    }
    // The full 3D update does tilt under the same reading: the test can tell them apart.
    let mut s = AttitudeSettings::DEFAULT;
    s.mag_heading_only = false;
    let mut f = settled(s, q, 0.0);
    let (r0, p0, _) = quat::to_euler_zyx(&f.quaternion());
    assert!(f.update_mag(tilted_field(&q)).is_accepted());
    let (r1, p1, _) = quat::to_euler_zyx(&f.quaternion());
    assert!(
        (r1 - r0).abs().max((p1 - p0).abs()) > 0.5 * DEG,
        "{} {}",
        r1 - r0,
        p1 - p0
    );
}

#[test]
fn nan_and_zero_vectors_are_rejected_with_a_flag_and_never_propagated() {
    let mut s = AttitudeSettings::DEFAULT;
    s.mag_hard_iron_ut = [1.0, 2.0, 3.0];
    let q = q0();
    let mut f = AttitudeFilter::new(s).unwrap();
    f.set_attitude(q).unwrap();
    let p = *f.covariance();
    for bad in [[f64::NAN, 0.0, 9.8], [0.0; 3], [f64::INFINITY, 0.0, 0.0]] {
        let out = f.update_accel(bad);
        assert!(
            matches!(out, UpdateOutcome::Rejected { flags, .. } if flags == AttitudeFlags::ACCEL_INVALID)
        );
    }
    // NaN, and a raw reading equal to the hard iron (zero after calibration).
    for bad in [[0.0, f64::NAN, 1.0], [1.0, 2.0, 3.0]] {
        let out = f.update_mag(bad);
        assert!(
            matches!(out, UpdateOutcome::Rejected { flags, .. } if flags == AttitudeFlags::MAG_INVALID)
        );
    }
    assert_eq!(f.predict(f64::NAN, [0.0; 3]), AttitudeFlags::GYRO_INVALID);
    assert_eq!(f.predict(0.0, [0.0; 3]), AttitudeFlags::GYRO_INVALID);
    assert_eq!(
        f.predict(DT, [0.0, f64::NAN, 0.0]),
        AttitudeFlags::GYRO_INVALID
    );
    assert_eq!(f.quaternion(), q);
    assert_eq!(*f.covariance(), p);
    let out = f.step(DT, [f64::NAN; 3], [f64::NAN; 3], Some([f64::NAN; 3]));
    assert!(out.flags.contains(
        AttitudeFlags::GYRO_INVALID | AttitudeFlags::ACCEL_INVALID | AttitudeFlags::MAG_INVALID
    ));
    assert!(out
        .q
        .iter()
        .chain(&out.covariance_diagonal)
        .all(|v| v.is_finite()));
    let c = f.counters();
    assert_eq!((c.accel_invalid, c.mag_invalid, c.gyro_invalid), (4, 3, 4));
    assert!(matches!(
        f.init_triad([f64::NAN, 0.0, G], field()),
        Err(AttitudeError::InvalidVector { what: "accel", .. })
    ));
    assert!(matches!(
        f.set_attitude([0.0; 4]),
        Err(AttitudeError::InvalidQuaternion { .. })
    ));
}

#[test]
fn init_triad_recovers_attitudes_and_rejects_bad_fields_cleanly() {
    let mut s = AttitudeSettings::DEFAULT;
    s.mag_declination_deg = -12.0;
    s.mag_hard_iron_ut = [5.0, -3.0, 2.0];
    s.mag_soft_iron = [[1.1, 0.02, 0.0], [0.02, 0.95, 0.01], [0.0, 0.01, 1.02]];
    let d = s.mag_declination_deg * DEG;
    let i = 60.0 * DEG;
    let r_m = [
        50.0 * i.cos() * d.sin(),
        50.0 * i.cos() * d.cos(),
        -50.0 * i.sin(),
    ];
    // raw = S^-1 m_cal + h: invert the calibration with nalgebra.
    let s_inv = nalgebra::Matrix3::from_row_slice(&s.mag_soft_iron.concat())
        .try_inverse()
        .unwrap();
    let raw = |m: &Vec3| {
        let v = s_inv * nalgebra::Vector3::new(m[0], m[1], m[2]);
        [v[0] + 5.0, v[1] - 3.0, v[2] + 2.0]
    };
    let mut f = AttitudeFilter::new(s).unwrap();
    assert!(!f.is_initialised());
    for (r, p, y) in [(0.0, 0.0, 0.0), (30.0, -60.0, 170.0), (-120.0, 85.0, -45.0)] {
        let q = quat::from_euler_zyx(r * DEG, p * DEG, y * DEG);
        f.reset();
        f.init_triad(body(&q, &[0.0, 0.0, G]), raw(&body(&q, &r_m)))
            .unwrap();
        assert!(f.is_initialised());
        assert!(angle(&f.quaternion(), &q) < 1e-9, "{r} {p} {y}");
    }
    let q = q0();
    let a = body(&q, &[0.0, 0.0, G]);
    assert!(matches!(
        f.init_triad(quat::scale(&a, 1.1), raw(&body(&q, &r_m))),
        Err(AttitudeError::AccelNotAtRest { .. })
    ));
    assert!(matches!(
        f.init_triad(a, raw(&quat::scale(&body(&q, &r_m), 1.5))),
        Err(AttitudeError::MagDisturbed { .. })
    ));
    // Near the magnetic pole: reference dip 89 deg, field 1 deg from the vertical.
    let mut s = AttitudeSettings::DEFAULT;
    s.mag_dip_deg = 89.0;
    let mut f = AttitudeFilter::new(s).unwrap();
    let i = 89.0 * DEG;
    let m = body(&q, &[0.0, 50.0 * i.cos(), -50.0 * i.sin()]);
    match f.init_triad(a, m) {
        Err(AttitudeError::DegenerateTriad { angle_deg, .. }) => {
            assert!((angle_deg - 179.0).abs() < 1e-6, "{angle_deg}")
        }
        other => panic!("{other:?}"),
    }
    assert!(!f.is_initialised());
}

#[test]
fn recovery_realigns_tilt_and_yaw_after_the_timeout() {
    let truth = q0();
    let (a, m) = (body(&truth, &[0.0, 0.0, G]), body(&truth, &field()));
    // Start 30 deg off in roll and 60 deg off in yaw: both gates reject the truth.
    let mut f = AttitudeFilter::new(AttitudeSettings {
        recovery_timeout_s: 5.0,
        ..AttitudeSettings::DEFAULT
    })
    .unwrap();
    let wrong = quat::qmul(
        &quat::qexp(&[0.0, 0.0, 60.0 * DEG]),
        &quat::qmul(&truth, &quat::qexp(&[30.0 * DEG, 0.0, 0.0])),
    );
    f.set_attitude(wrong).unwrap();
    let steps = (5.0 / DT) as usize;
    let mut recovered_at = (None, None);
    for k in 0..steps + 10 {
        f.predict(DT, [0.0; 3]);
        match f.update_accel(a) {
            UpdateOutcome::Recovered { correction_rad, .. } => {
                recovered_at.0.get_or_insert((k, correction_rad));
            }
            UpdateOutcome::Rejected { flags, .. } => {
                assert_eq!(flags, AttitudeFlags::ACCEL_REJECTED_CHI2)
            }
            UpdateOutcome::Accepted { .. } => assert!(recovered_at.0.is_some()),
            UpdateOutcome::NotInitialised => unreachable!(),
        }
        if let UpdateOutcome::Recovered { .. } = f.update_mag(m) {
            recovered_at.1.get_or_insert(k);
        }
    }
    let (k_a, corr) = recovered_at.0.expect("no accel recovery");
    // 5 s of board time = 1000 predictions; the accumulated dt may round to 999.
    assert!((998..=1000).contains(&k_a), "{k_a}");
    assert!(corr > 25.0 * DEG, "{corr}");
    let k_m = recovered_at.1.expect("no mag recovery");
    assert!((998..=1001).contains(&k_m), "{k_m}");
    assert!(
        angle(&f.quaternion(), &truth) < 0.2 * DEG,
        "{}",
        angle(&f.quaternion(), &truth) / DEG
    );
    let c = f.counters();
    assert_eq!((c.accel_recoveries, c.mag_recoveries), (1, 1));
    assert!(c.accel_rejected_chi2 >= 998);
}

#[test]
fn output_serialises_with_flags_as_a_number() {
    let f = AttitudeFilter::new(AttitudeSettings::DEFAULT).unwrap();
    let v = serde_json::to_value(f.output()).unwrap();
    assert_eq!(v["flags"], AttitudeFlags::NOT_INITIALISED.0);
    assert_eq!(v["q"][0], 1.0);
    assert_eq!(v["covariance_diagonal"].as_array().unwrap().len(), 6);
    assert_eq!(v["counters"]["accel_accepted"], 0);
}

// ---------------------------------------------------------------- simulator cases

/// One simulated run.
struct Case {
    seed: u64,
    motion: MotionParams,
    seconds: f64,
    /// Virtual-gyro noise, rad/sqrt(s) and rad/s/sqrt(s), and the std of its initial bias.
    arw: f64,
    rrw: f64,
    bias0: f64,
    /// `Some(params)`: take the gyro error from the simulator's gyro 0 built with these
    /// noise parameters (flicker, RRW, turn-on bias) instead of the white + random walk.
    sim_gyro: Option<SimParams>,
    accel_ug_per_sqrt_hz: f64,
    mag_ut: f64,
    mag_divider: u32,
    /// Probability that a frame is lost: the filter then predicts over the whole gap
    /// (per-sample dt from board time).
    drop_probability: f64,
    settings: AttitudeSettings,
}

/// Errors at each step: `[dtheta (body), db]` and the filter's covariance, plus the
/// navigation-frame attitude error (E, N, U) of each step.
struct Run {
    nees: Vec<f64>,
    nav_err: Vec<Vec3>,
    bias_err: Vec3,
    bias_std: Vec3,
}

fn run(c: &Case) -> Run {
    let mut p = c.sim_gyro.clone().unwrap_or_else(SimParams::ideal);
    p.accel_noise_ug_per_sqrt_hz = c.accel_ug_per_sqrt_hz;
    p.mag_noise_ut = c.mag_ut;
    p.mag_divider = c.mag_divider;
    p.drop_probability = c.drop_probability;
    p.motion = c.motion.clone();
    let mut u = Stream::new(c.seed, 20);
    p.initial_roll_deg = 30.0 * u.normal();
    p.initial_pitch_deg = 30.0 * u.normal();
    p.initial_yaw_deg = 180.0 * u.uniform();
    let model = p.validate(1, &[I3]).unwrap();
    let mut sim = Simulator::new(&model, c.seed);
    let dt = model.dt_s;
    let mut s0 = sim.next_sample();
    // Start the filter from the truth perturbed by a draw of its own P0 (about the
    // navigation axes: tilt, tilt, yaw), the bias from N(0, bias0^2).
    let set = &c.settings;
    let e_n = [
        set.initial_tilt_std_deg * DEG * u.normal(),
        set.initial_tilt_std_deg * DEG * u.normal(),
        set.initial_yaw_std_deg * DEG * u.normal(),
    ];
    let dtheta = quat::mat_t_vec(&quat::to_dcm(&s0.truth.q), &e_n);
    let mut f = AttitudeFilter::new(*set).unwrap();
    f.set_attitude(quat::qmul(
        &s0.truth.q,
        &quat::qexp(&quat::scale(&dtheta, -1.0)),
    ))
    .unwrap();
    let mut b: Vec3 = std::array::from_fn(|_| c.bias0 * u.normal());
    let n = (c.seconds / dt).round() as usize;
    let mut out = Run {
        nees: Vec::with_capacity(n),
        nav_err: Vec::with_capacity(n),
        bias_err: [0.0; 3],
        bias_std: [0.0; 3],
    };
    let mut h = 0.0;
    for _ in 0..n {
        let s1 = sim.next_sample();
        h += dt;
        if s1.dropped {
            continue;
        }
        let mean_rate = quat::scale(
            &quat::qlog(&quat::qmul(&quat::qconj(&s0.truth.q), &s1.truth.q)),
            1.0 / h,
        );
        let (omega, b_true) = if c.sim_gyro.is_some() {
            // The simulator's gyro error at the start of the interval (aligned, no scale
            // error): reading minus its instantaneous true rate.
            let e = quat::sub(&s0.gyro_rad_s[0], &s0.truth.omega_rad_s);
            (quat::add(&mean_rate, &e), s0.truth.bias_rad_s[0])
        } else {
            let w: Vec3 = std::array::from_fn(|_| c.arw / h.sqrt() * u.normal());
            let om = quat::add(&quat::add(&mean_rate, &b), &w);
            let bt = b;
            for v in b.iter_mut() {
                *v += c.rrw * h.sqrt() * u.normal();
            }
            (om, bt)
        };
        f.predict(h, omega);
        h = 0.0;
        f.update_accel(s1.accel_m_s2);
        if s1.sample.status.0 & vgyro_protocol::Status::MAG_FRESH != 0 {
            f.update_mag(s1.mag_ut);
        }
        let q_hat = f.quaternion();
        let e_t = quat::qlog(&quat::qmul(&quat::qconj(&q_hat), &s1.truth.q));
        let e_b = quat::sub(&b_true, &f.bias());
        let e = nalgebra::Vector6::new(e_t[0], e_t[1], e_t[2], e_b[0], e_b[1], e_b[2]);
        let pm = *f.covariance();
        let nees = pm
            .cholesky()
            .map(|ch| e.dot(&ch.solve(&e)))
            .unwrap_or(f64::INFINITY);
        out.nees.push(nees);
        out.nav_err.push(quat::mat_vec(&quat::to_dcm(&q_hat), &e_t));
        out.bias_err = e_b;
        out.bias_std = std::array::from_fn(|a| f.covariance()[(a + 3, a + 3)].sqrt());
        s0 = s1;
    }
    out
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    (s / n as f64).sqrt()
}

fn base_case(seed: u64, motion: MotionParams, seconds: f64) -> Case {
    let arw = 0.15 * DEG_PER_SQRT_H;
    let rrw = 10.0 * DEG_PER_H_PER_SQRT_H;
    let bias0 = 360.0 * DEG_PER_H;
    let mut settings = AttitudeSettings::DEFAULT;
    settings.gyro_noise_density_rad_per_sqrt_s = arw;
    settings.gyro_bias_random_walk_rad_s_per_sqrt_s = rrw;
    settings.initial_bias_std_rad_s = bias0;
    settings.accel_noise_std_m_s2 = 100e-6 * G * 200f64.sqrt();
    settings.mag_noise_std_ut = 0.3;
    // The simulated field has no calibration residual.
    settings.mag_residual_std_ut = 0.0;
    settings.initial_tilt_std_deg = 1.0;
    settings.initial_yaw_std_deg = 3.0;
    settings.initial_attitude = InitialAttitude::Triad { averaging_s: 1.0 };
    Case {
        seed,
        motion,
        seconds,
        arw,
        rrw,
        bias0,
        sim_gyro: None,
        accel_ug_per_sqrt_hz: 100.0,
        mag_ut: 0.3,
        mag_divider: 2,
        drop_probability: 0.0,
        settings,
    }
}

fn random_motion() -> MotionParams {
    MotionParams::Random {
        rms_deg_s: 20.0,
        bandwidth_hz: 1.0,
        components: 8,
    }
}

#[test]
fn static_and_random_runs_converge_the_bias_within_three_sigma() {
    for (name, motion) in [
        ("static", MotionParams::Static),
        ("random", random_motion()),
    ] {
        // 10% of the frames lost: gaps of several samples, each predicted in one go.
        let mut c = base_case(3, motion, 60.0);
        c.drop_probability = 0.1;
        let r = run(&c);
        let tail = &r.nav_err[r.nav_err.len() / 2..];
        let att = rms(tail.iter().flat_map(|e| e.iter().copied())) / DEG;
        println!(
            "{name}: bias error {:?} deg/h, 1-sigma {:?} deg/h, attitude rms (2nd half) {att:.4} deg",
            r.bias_err.map(|v| v / DEG_PER_H),
            r.bias_std.map(|v| v / DEG_PER_H)
        );
        for a in 0..3 {
            assert!(r.bias_err[a].abs() < 3.0 * r.bias_std[a], "{name} axis {a}");
            // Converged: well below the 360 deg/h prior.
            assert!(r.bias_std[a] < 40.0 * DEG_PER_H, "{name} axis {a}");
        }
        assert!(att < 0.1, "{name}: {att} deg");
    }
}

/// `chi2` quantile by Wilson-Hilferty (accurate to < 0.1% at hundreds of dof).
fn chi2_wh(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

#[test]
fn nees_over_fifty_seeds_is_inside_the_chi_square_bounds() {
    let seeds = 50;
    let seconds = 20.0;
    let checkpoints = [1.0, 5.0, 10.0, 20.0];
    let mut sums = [0.0; 4];
    for seed in 0..seeds {
        let r = run(&base_case(100 + seed, random_motion(), seconds));
        for (s, t) in sums.iter_mut().zip(checkpoints) {
            *s += r.nees[(t / DT) as usize - 1];
        }
    }
    // Average NEES ~ chi2(6 M) / M; two-sided 99% bounds (z = 2.576).
    let k = 6.0 * seeds as f64;
    let (lo, hi) = (
        chi2_wh(k, -2.576) / seeds as f64,
        chi2_wh(k, 2.576) / seeds as f64,
    );
    for (s, t) in sums.iter().zip(checkpoints) {
        let mean = s / seeds as f64;
        println!("t = {t} s: mean NEES {mean:.3} (99% bounds {lo:.3} .. {hi:.3})");
        assert!(mean > lo && mean < hi, "t = {t}: {mean}");
    }
}

#[test]
fn consumer_grade_array_meets_the_accuracy_targets() {
    // ARW 0.3 deg/sqrt(h) / sqrt(4), bias instability 10 deg/h (flicker, from the
    // simulator), RRW 3 deg/h/sqrt(h), turn-on bias 100 deg/h; 100 ug/sqrt(Hz) at 200 Hz,
    // 0.3 uT magnetometer at 100 Hz; random manoeuvre, 20 deg/s rms, 1 Hz.
    let mut gyro = SimParams::ideal();
    gyro.arw_deg_per_sqrt_h = 0.3 / 2.0;
    gyro.bias_instability_deg_per_h = 10.0;
    gyro.rrw_deg_per_h_per_sqrt_h = 3.0;
    gyro.turn_on_bias_deg_per_h = 100.0;
    let mut c = base_case(7, random_motion(), 90.0);
    c.sim_gyro = Some(gyro);
    // The filter's random walk stands in for the flicker floor: K^2 tau ~ B^2 at tau ~ 100 s.
    c.settings.gyro_bias_random_walk_rad_s_per_sqrt_s = 30.0 * DEG_PER_H_PER_SQRT_H;
    c.settings.initial_bias_std_rad_s = 200.0 * DEG_PER_H;
    let r = run(&c);
    let tail = &r.nav_err[(10.0 / DT) as usize..];
    let (e, n, u) = (
        rms(tail.iter().map(|v| v[0])) / DEG,
        rms(tail.iter().map(|v| v[1])) / DEG,
        rms(tail.iter().map(|v| v[2])) / DEG,
    );
    println!(
        "consumer: tilt error rms about East {e:.4} deg, North {n:.4} deg; yaw (Up) {u:.4} deg; \
         final bias error {:?} deg/h",
        r.bias_err.map(|v| v / DEG_PER_H)
    );
    assert!(e < 0.2 && n < 0.2, "{e} {n}");
    assert!(u < 0.5, "{u}");
}

#[test]
fn step_averages_one_second_at_rest_then_initialises_by_triad() {
    let p = SimParams {
        initial_roll_deg: 12.0,
        initial_pitch_deg: -7.0,
        initial_yaw_deg: 75.0,
        ..SimParams::default()
    };
    let model = p.validate(1, &[I3]).unwrap();
    let mut sim = Simulator::new(&model, 5);
    let mut f = AttitudeFilter::new(AttitudeSettings::DEFAULT).unwrap();
    let mut k_init = None;
    for k in 0..400 {
        let s = sim.next_sample();
        let mag = s.sample.status.mag_fresh().then_some(s.mag_ut);
        let out = f.step(DT, [0.0; 3], s.accel_m_s2, mag);
        if out.initialised && k_init.is_none() {
            k_init = Some(k);
            // One second of averaging: 0.3 uT / sqrt(200) on a 25 uT horizontal field.
            assert!(
                angle(&out.q, &s.truth.q) < 0.1 * DEG,
                "{}",
                angle(&out.q, &s.truth.q) / DEG
            );
        }
        if k_init.is_none() {
            assert!(out.flags.contains(AttitudeFlags::NOT_INITIALISED));
        }
    }
    // Initialised on the 200th sample (1 s of dt = 5 ms).
    assert_eq!(k_init, Some(199));
    // A start that is not at rest (the mean's norm 1 m/s^2 above g: a linear acceleration
    // of at least 1 m/s^2) is not refused: it initialises, with a tilt variance that holds
    // the mismatch less its noise, ((|a| - g)^2 - var(noise)) / g^2: a std of 5.8 deg.
    let mut f = AttitudeFilter::new(AttitudeSettings::DEFAULT).unwrap();
    for _ in 0..200 {
        f.step(DT, [0.0; 3], [0.0, 0.0, G + 1.0], Some(field()));
    }
    assert!(f.is_initialised());
    let tilt_std = f.attitude_covariance_nav()[0][0].sqrt() / DEG;
    assert!(
        (tilt_std - (1.0 / G).to_degrees()).abs() < 0.1,
        "{tilt_std}"
    );
    // A mean far from g (free fall: 0.3 g) is refused and the average restarts.
    let mut f = AttitudeFilter::new(AttitudeSettings::DEFAULT).unwrap();
    let mut rejected = 0;
    for _ in 0..200 {
        let out = f.step(DT, [0.0; 3], [0.0, 0.0, 0.3 * G], Some(field()));
        rejected += usize::from(out.flags.contains(AttitudeFlags::TRIAD_REJECTED));
    }
    assert_eq!((rejected, f.counters().triad_rejected), (1, 1));
    assert!(!f.is_initialised());
}

// ------------------------------------------------ absent sensors, vibration, moving start

#[test]
fn gyro_only_and_accel_only_boards_say_what_they_cannot_observe() {
    // Gyro only: after the averaging time the filter starts at the identity with the
    // variance of an unknown angle on every axis, flags tilt and yaw unobservable, and
    // counts no rejection: the sensors are absent, not rejected.
    let mut f = AttitudeFilter::new(AttitudeSettings::DEFAULT).unwrap();
    let mut out = f.step_sensors(DT, [0.0; 3], None, None);
    for _ in 0..400 {
        out = f.step_sensors(DT, [0.01, 0.0, 0.0], None, None);
    }
    assert!(out.initialised);
    let both = AttitudeFlags::TILT_UNOBSERVABLE | AttitudeFlags::YAW_UNOBSERVABLE;
    assert!(out.flags.contains(both), "{:?}", out.flags);
    for i in 0..3 {
        assert!(out.covariance_diagonal[i] >= vgyro::estimation::attitude::UNKNOWN_ANGLE_VAR);
    }
    let c = f.counters();
    assert_eq!(
        (c.accel_invalid, c.accel_rejected_norm, c.mag_invalid),
        (0, 0, 0)
    );
    // Accelerometer, no magnetometer: tilt from it, yaw 0 with an unknown-angle variance,
    // only yaw flagged; no magnetometer bit ever.
    let q = quat::from_euler_zyx(15.0 * DEG, -10.0 * DEG, 70.0 * DEG);
    let a = body(&q, &[0.0, 0.0, G]);
    let mut f = AttitudeFilter::new(AttitudeSettings::DEFAULT).unwrap();
    let mut seen = 0;
    for _ in 0..600 {
        out = f.step_sensors(DT, [0.0; 3], Some(a), None);
        seen |= out.flags.0;
    }
    assert!(out.initialised);
    assert_eq!(seen & AttitudeFlags::MAG_ALL.0, 0);
    assert!(out.flags.contains(AttitudeFlags::YAW_UNOBSERVABLE));
    assert!(!out.flags.contains(AttitudeFlags::TILT_UNOBSERVABLE));
    assert!((out.roll_rad - 15.0 * DEG).abs() < 1e-6 && (out.pitch_rad + 10.0 * DEG).abs() < 1e-6);
    let p_nav = f.attitude_covariance_nav();
    assert!(p_nav[2][2] > 0.99 * vgyro::estimation::attitude::UNKNOWN_ANGLE_VAR);
    assert!(
        p_nav[0][0] < (0.1 * DEG).powi(2),
        "{}",
        p_nav[0][0].sqrt() / DEG
    );
}

/// A static board at `q` under white vibration of `sigma` m/s^2 per axis.
fn vibrating(q: &[f64; 4], sigma: f64, rng: &mut Stream) -> Vec3 {
    let a = body(q, &[0.0, 0.0, G]);
    std::array::from_fn(|i| a[i] + sigma * rng.normal())
}

#[test]
fn vibration_is_measured_and_weighted_not_gated_away() {
    // 3 m/s^2 of white vibration per axis (a quadrotor's level): the adaptive filter
    // estimates it, keeps using the accelerometer and holds the tilt; with the fixed
    // 0.5 m/s^2 norm gate nearly every reading is refused.
    let q = q0();
    let sigma = 3.0;
    for adaptive in [true, false] {
        let mut s = AttitudeSettings::DEFAULT;
        s.accel_adaptive = adaptive;
        let mut f = AttitudeFilter::new(s).unwrap();
        f.set_attitude(quat::qmul(&q, &quat::qexp(&[0.03, -0.02, 0.0])))
            .unwrap();
        let mut rng = Stream::new(11, 3);
        let (mut accepted, n) = (0, 8000);
        let mut out = f.output();
        for _ in 0..n {
            out = f.step_sensors(DT, [0.0; 3], Some(vibrating(&q, sigma, &mut rng)), None);
            accepted += usize::from(out.flags.0 & AttitudeFlags::ACCEL_ALL.0 == 0);
        }
        // Tilt error: the angle between the true and the estimated vertical.
        let (up, up_hat) = (body(&q, &[0.0, 0.0, 1.0]), body(&out.q, &[0.0, 0.0, 1.0]));
        let tilt = quat::norm(&quat::cross(&up, &up_hat)).asin() / DEG;
        println!(
            "adaptive {adaptive}: sigma {:.2} m/s^2, accepted {accepted} of {n}, tilt error {tilt:.3} deg, std {:.3} deg, bias {:?} deg/h",
            out.accel_noise_std_m_s2,
            f.attitude_covariance_nav()[0][0].sqrt() / DEG,
            f.bias().map(|b| b / DEG_PER_H)
        );
        if adaptive {
            assert!((out.accel_noise_std_m_s2 / sigma - 1.0).abs() < 0.15);
            assert!(accepted > 95 * n / 100, "{accepted}");
            // 40 s of readings with 3 m/s^2 each, 0.31 rad of tilt noise per reading, and
            // the bias estimated from the same readings (an offset and a slope fitted
            // together: the end point is twice as uncertain as the mean): a few tenths of
            // a degree, and the error inside three of the filter's own std.
            let std_tilt = f.attitude_covariance_nav()[0][0].sqrt() / DEG;
            assert!(std_tilt < 0.6, "{std_tilt}");
            assert!(tilt < 3.0 * std_tilt, "{tilt} vs {std_tilt}");
        } else {
            assert!(accepted < n / 10, "{accepted}");
        }
    }
}

#[test]
fn a_start_during_rotation_and_vibration_is_as_good_as_its_covariance_says() {
    // Rolling at 60 deg/s with 3 m/s^2 of vibration from the first sample: the transported
    // average gives the tilt at the end of the averaging time, not a smear of the second's
    // attitudes (a plain average would be ~30 deg off), and the error lies within 3 sigma
    // of the reported tilt covariance.
    let w = [60.0 * DEG, 0.0, 0.0];
    for seed in 0..5 {
        let mut rng = Stream::new(40 + seed, 5);
        let mut q = quat::from_euler_zyx(-20.0 * DEG, 8.0 * DEG, 0.0);
        let mut f = AttitudeFilter::new(AttitudeSettings::DEFAULT).unwrap();
        let mut out = f.output();
        while !out.initialised {
            q = quat::qmul(&q, &quat::qexp(&quat::scale(&w, DT)));
            out = f.step_sensors(DT, w, Some(vibrating(&q, 3.0, &mut rng)), None);
        }
        let (r, p, _) = quat::to_euler_zyx(&q);
        let (er, ep) = ((out.roll_rad - r) / DEG, (out.pitch_rad - p) / DEG);
        let p_nav = f.attitude_covariance_nav();
        let std = p_nav[0][0].max(p_nav[1][1]).sqrt() / DEG;
        println!("seed {seed}: roll error {er:.3} pitch error {ep:.3} deg, std {std:.3} deg");
        assert!(
            er.abs() < 3.0 * std && ep.abs() < 3.0 * std,
            "{er} {ep} vs {std}"
        );
        // Noise of the mean alone: 3 / sqrt(200) / 9.8 rad = 0.7 deg; the rest is the mean
        // acceleration the norm's mismatch allows for, estimated from one draw of the norm.
        assert!(std < 3.0, "{std}");
    }
}
