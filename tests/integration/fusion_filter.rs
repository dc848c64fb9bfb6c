//! Integration tests of the first-level fusion (`src/estimation/fusion/`): model matrices, closed-form
//! steady state, drift floor, OLC weights, stacked vs aligned, masking and gaps, allocation
//! freedom, long-run numerical soundness (release only) and a seeded Monte-Carlo consistency
//! check against P_omega,omega(t).

use std::f64::consts::PI;

use crate::common::alloc;
use vgyro::sim::rng::Stream;

use vgyro::estimation::fusion::matrix::Mat;
use vgyro::estimation::fusion::{
    optimal_weights, AlignedFilter, Analysis, ArrayNoise, AxisFilter, AxisModel, Correlation,
    FilterInit, FixedCombination, RateModel, StackedFilter, VirtualGyro, Weighting,
};

// ---------------------------------------------------------------- seeded noise

/// `L e` with `L` lower-triangular (row-major n x n) and `e` standard normal from `rng`
/// (the project's one seeded generator, `sim::rng`).
fn correlated(rng: &mut Stream, l: &Mat, out: &mut [f64]) {
    let n = out.len();
    let e: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
    for i in 0..n {
        out[i] = (0..=i).map(|j| l[(i, j)] * e[j]).sum();
    }
}

const EYE: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Steady-state gain row of omega computed from a filter's prior covariance:
/// `K_omega = (P H')_omega S^-1`, `S = H P H' + R_d`, H = [I | 1].
fn gain_from_prior(p: &[f64], noise: &ArrayNoise, dt: f64) -> Vec<f64> {
    let n = noise.n();
    let m = n + 1;
    let ph = |i: usize, j: usize| p[i * m + j] + p[i * m + n]; // (P H')[i][j]
    let mut s = Mat::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            // (H P H')[i][j] = (P H')[i][j] + (P H')[n][j]
            s[(i, j)] = ph(i, j) + ph(n, j) + noise.r()[(i, j)] / dt;
        }
    }
    let sinv = s.inverse().unwrap();
    (0..n)
        .map(|j| (0..n).map(|i| ph(n, i) * sinv[(i, j)]).sum())
        .collect()
}

// ---------------------------------------------------------------- model matrices

#[test]
fn model_matrices_match_a_hand_computed_case() {
    // N = 2, N_i = (1e-3, 2e-3), K_i = (1e-4, 3e-4), rho_n = 0.5, rho_b = -0.5,
    // q_omega = 0.2, dt = 0.01.
    let noise = ArrayNoise::new(
        &[1e-3, 2e-3],
        &[1e-4, 3e-4],
        &Correlation::Uniform(0.5),
        &Correlation::Uniform(-0.5),
    )
    .unwrap();
    let m = AxisModel::new(&noise, 0.2, 0.01);
    #[rustfmt::skip]
    let h = [1.0, 0.0, 1.0,
             0.0, 1.0, 1.0];
    assert_eq!(m.h.as_slice(), &h);
    // Q_b = [[1e-8, -0.5*3e-8], [., 9e-8]] -> Q_d = 0.01 * blockdiag(Q_b, 0.2)
    #[rustfmt::skip]
    let q_d = [1e-10,   -1.5e-10, 0.0,
               -1.5e-10, 9e-10,   0.0,
               0.0,      0.0,     2e-3];
    // R = [[1e-6, 0.5*2e-6], [., 4e-6]] -> R_d = R / 0.01
    #[rustfmt::skip]
    let r_d = [1e-4, 1e-4,
               1e-4, 4e-4];
    for (g, w) in m.q_d.as_slice().iter().zip(q_d) {
        assert!((g - w).abs() <= 1e-24 + 1e-12 * w.abs(), "{g} vs {w}");
    }
    for (g, w) in m.r_d.as_slice().iter().zip(r_d) {
        assert!((g - w).abs() <= 1e-12 * w.abs(), "{g} vs {w}");
    }
}

// ---------------------------------------------------------------- closed form

/// Discrete scalar random-walk-plus-noise filter: (gain K, prior P).
fn scalar_kf(q: f64, r: f64) -> (f64, f64) {
    let p = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
    (p / (p + r), p)
}

#[test]
fn steady_state_equals_average_plus_first_order_low_pass() {
    let (n, arw, rrw, rho_n, rho_b, dt) = (3usize, 2e-3, 1e-4, 0.2, -0.3, 0.005);
    let noise = ArrayNoise::identical(n, arw, rrw, rho_n, rho_b).unwrap();
    let nf = n as f64;
    let r_nu = arw * arw * (1.0 + (nf - 1.0) * rho_n) / nf;
    let q_beta = rrw * rrw * (1.0 + (nf - 1.0) * rho_b) / nf;
    // Pick a low corner, ~0.01 Hz, so the continuous formula holds to ~1e-3.
    let w_c = 2.0 * PI * 0.01;
    let q_omega = w_c * w_c * r_nu - q_beta;
    assert!(q_omega > 0.0);
    let q_s = q_omega + q_beta;
    let a = Analysis::compute(&noise, q_omega, dt).unwrap();

    let (k, _) = scalar_kf(q_s * dt, r_nu / dt);
    let g = q_omega / q_s;
    for &kw in &a.gain_rate_row {
        assert!(rel(kw, g * k / nf) < 1e-7, "{kw} vs {}", g * k / nf);
    }
    assert!(rel(a.dc_gain, g) < 1e-8, "{} vs {g}", a.dc_gain);
    // Exact -3 dB of K / (1 - (1-K) z^-1).
    let cos_th = (1.0 + (1.0 - k).powi(2) - 2.0 * k * k) / (2.0 * (1.0 - k));
    let f_disc = cos_th.acos() / (2.0 * PI * dt);
    let bw = a.bandwidth_hz.unwrap();
    assert!(rel(bw, f_disc) < 1e-7, "{bw} vs {f_disc}");
    // Continuous corner sqrt(q_s) / N_eff.
    let f_cont = (q_s / r_nu).sqrt() / (2.0 * PI);
    assert!(rel(bw, f_cont) < 1e-3, "{bw} vs {f_cont}");
    // Drift, output ARW and white error of the low-passed, scaled average.
    // P_omega,omega grows at q_omega q_beta / (q_omega + q_beta) = g q_beta (error of the
    // scaled common mode plus under-tracking of omega); the output drift, referred to the
    // input, is the floor q_beta itself.
    assert!(rel(a.p_omega_growth_rad2_per_s3, g * q_beta) < 1e-6);
    assert!(rel(a.rrw_input_referred_rad_per_s_per_sqrt_s, q_beta.sqrt()) < 1e-6);
    assert!(rel(a.rrw_rad_per_s_per_sqrt_s, g * q_beta.sqrt()) < 1e-6);
    assert!(rel(a.arw_rad_per_sqrt_s, g * r_nu.sqrt()) < 1e-7);
    let white = g * (k * (r_nu / dt) / (2.0 - k)).sqrt();
    assert!(rel(a.rate_error_std_white_rad_per_s, white) < 1e-6);
    // At equal bandwidth the array beats the average by nothing and one gyro by the
    // ARW ratio sqrt(N / (1 + (N-1) rho_n)).
    assert!(rel(a.improvement.white_vs_average, 1.0) < 1e-6);
    let want = (nf / (1.0 + (nf - 1.0) * rho_n)).sqrt();
    assert!(rel(a.improvement.white_vs_single, want) < 1e-6);
    // DC gain ~ 0.97 here: the warning must be raised.
    assert!(a.dc_gain_warning.is_some());
}

#[test]
fn drift_floor_is_the_growth_of_p_omega() {
    let (n, arw, rrw, dt) = (3usize, 1e-3, 1e-3, 0.005);
    for rho_b in [0.5, 0.0, -0.3, -0.45] {
        let noise = ArrayNoise::identical(n, arw, rrw, 0.1, rho_b).unwrap();
        let a = Analysis::compute(&noise, 1e-2, dt).unwrap();
        let floor = rrw * rrw * (1.0 + 2.0 * rho_b) / 3.0;
        let want = 1e-2 * floor / (1e-2 + floor);
        assert!(
            rel(a.p_omega_growth_rad2_per_s3, want) < 1e-6,
            "rho_b {rho_b}"
        );
        assert!(
            rel(a.drift_floor_rad2_per_s3, floor) < 1e-5,
            "rho_b {rho_b}"
        );
        assert!(rel(a.rrw_input_referred_rad_per_s_per_sqrt_s, floor.sqrt()) < 1e-6);
        // The running filter's P_omega,omega grows at the same rate once steady.
        let mut f = AxisFilter::new(&noise, 1e-2, dt, &FilterInit::default()).unwrap();
        let (y, v) = ([0.0; 3], [true; 3]);
        for _ in 0..40_000 {
            f.step(dt, &y, &v).unwrap();
        }
        let p0 = f.rate_std().powi(2);
        for _ in 0..20_000 {
            f.step(dt, &y, &v).unwrap();
        }
        let growth = (f.rate_std().powi(2) - p0) / (20_000.0 * dt);
        assert!(
            rel(growth, want) < 1e-3,
            "rho_b {rho_b}: {growth} vs {want}"
        );
        // And its gain equals the Riccati one.
        f.predict(dt).unwrap();
        let k = gain_from_prior(f.covariance(), &noise, dt);
        for (kf, ka) in k.iter().zip(&a.gain_rate_row) {
            assert!(rel(*kf, *ka) < 1e-6, "rho_b {rho_b}: {kf} vs {ka}");
        }
    }
}

#[test]
fn drift_floor_for_unequal_correlated_gyros() {
    // K = (1, 2, 3) x 1e-3, rho_b = 0.3: q_v = 1 / (1' Q_b^-1 1) by hand-free Cramer-rule-
    // independent route: the inverse of the 3 x 3 matrix computed by cofactors here.
    let k = [1e-3, 2e-3, 3e-3];
    let noise = ArrayNoise::new(
        &[1e-3, 1.5e-3, 2e-3],
        &k,
        &Correlation::Uniform(0.2),
        &Correlation::Uniform(0.3),
    )
    .unwrap();
    let q = |i: usize, j: usize| if i == j { 1.0 } else { 0.3 } * k[i] * k[j];
    let cof = |i: usize, j: usize| {
        let (i1, i2, j1, j2) = ((i + 1) % 3, (i + 2) % 3, (j + 1) % 3, (j + 2) % 3);
        q(i1, j1) * q(i2, j2) - q(i1, j2) * q(i2, j1)
    };
    let det: f64 = (0..3).map(|j| q(0, j) * cof(0, j)).sum();
    let sum_inv: f64 = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| cof(j, i) / det)
        .sum();
    let q_v = 1.0 / sum_inv;
    for q_omega in [1e-5, 1e-3] {
        let a = Analysis::compute(&noise, q_omega, 0.005).unwrap();
        let want = q_omega * q_v / (q_omega + q_v);
        assert!(rel(a.p_omega_growth_rad2_per_s3, want) < 1e-6, "{q_omega}");
        assert!(rel(a.drift_floor_rad2_per_s3, q_v) < 1e-5);
        assert!(rel(a.rrw_input_referred_rad_per_s_per_sqrt_s, q_v.sqrt()) < 1e-5);
        assert!(
            rel(a.dc_gain, q_omega / (q_omega + q_v)) < 1e-6,
            "{}",
            a.dc_gain
        );
        let d = a.improvement.drift_vs_olc.unwrap();
        assert!(rel(d, 1.0) < 1e-5, "{d}");
    }
}

#[test]
fn olc_weights_match_hand_computation() {
    let eq = ArrayNoise::identical(3, 1e-3, 1e-4, 0.0, -0.45).unwrap();
    for c in optimal_weights(&eq, 1e-6).unwrap() {
        assert!((c - 1.0 / 3.0).abs() < 1e-12);
    }
    // rho_b = 0, K = (1, 2, 2): c ~ 1/K^2 = (1, 1/4, 1/4) -> (2/3, 1/6, 1/6).
    let un = ArrayNoise::new(
        &[1e-3; 3],
        &[1e-5, 2e-5, 2e-5],
        &Correlation::Uniform(0.0),
        &Correlation::Uniform(0.0),
    )
    .unwrap();
    let c = optimal_weights(&un, 1e-9).unwrap();
    for (g, w) in c.iter().zip([2.0 / 3.0, 1.0 / 6.0, 1.0 / 6.0]) {
        assert!((g - w).abs() < 1e-8, "{c:?}");
    }
    // rho_b = 0.5, K = (1, 2): Q ~ [[1, 1], [1, 4]], Q^-1 1 ~ (3, 0) -> c = (1, 0).
    let two = ArrayNoise::new(
        &[1e-3; 2],
        &[1e-5, 2e-5],
        &Correlation::Uniform(0.0),
        &Correlation::Uniform(0.5),
    )
    .unwrap();
    let c = optimal_weights(&two, 1e-9).unwrap();
    assert!((c[0] - 1.0).abs() < 1e-8 && c[1].abs() < 1e-8, "{c:?}");
    // The combination object: y = (1, 2, 3) per axis, weights (2/3, 1/6, 1/6) -> 1.5;
    // with gyro 0 excluded the weights re-solve to (1/2, 1/2) -> 2.5; the average -> 2.
    let mut olc =
        FixedCombination::aligned(&un, Weighting::Optimal { tikhonov: 1e-9 }, 0.005).unwrap();
    let y = [[1.0; 3], [2.0; 3], [3.0; 3]];
    let out = olc.step(0.005, &y, &[[true; 3]; 3]).unwrap();
    assert!(out.omega.iter().all(|w| (w - 1.5).abs() < 1e-8), "{out:?}");
    let out = olc
        .step(0.005, &y, &[[false; 3], [true; 3], [true; 3]])
        .unwrap();
    assert!(out.omega.iter().all(|w| (w - 2.5).abs() < 1e-8), "{out:?}");
    let mut avg = FixedCombination::aligned(&un, Weighting::Average, 0.005).unwrap();
    let out = avg.step(0.005, &y, &[[true; 3]; 3]).unwrap();
    assert!(out.omega.iter().all(|w| (w - 2.0).abs() < 1e-12), "{out:?}");
    // White std of the average: sqrt(1'R1)/N / sqrt(dt) = 1e-3 / sqrt(3) / sqrt(dt).
    let want = 1e-3 / 3f64.sqrt() / 0.005f64.sqrt();
    assert!(rel(out.std[0], want) < 1e-12);
}

// ---------------------------------------------------------------- stacked vs aligned

fn random_samples(rng: &mut Stream, n: usize, k: usize) -> Vec<Vec<[f64; 3]>> {
    (0..k)
        .map(|t| {
            (0..n)
                .map(|g| {
                    let w = 0.1 * (t as f64 * 0.01).sin();
                    [0, 1, 2].map(|a| w * (a as f64 + 1.0) + 0.01 * g as f64 + 0.02 * rng.normal())
                })
                .collect()
        })
        .collect()
}

#[test]
fn stacked_equals_aligned_when_mounting_is_identity() {
    let noise = ArrayNoise::identical(4, 2e-3, 1e-4, 0.3, 0.1).unwrap();
    let init = FilterInit::default();
    let mut al = AlignedFilter::new(&noise, 0.05, 0.005, &init).unwrap();
    let mut st = StackedFilter::new(&noise, &[EYE; 4], 0.05, 0.005, &init).unwrap();
    let mut rng = Stream::new(7, 0);
    let ys = random_samples(&mut rng, 4, 600);
    for (t, y) in ys.iter().enumerate() {
        let mut valid = [[true; 3]; 4];
        if t % 7 == 3 {
            valid[t % 4][t % 3] = false;
        }
        let mut y = y.clone();
        if t % 11 == 5 {
            y[(t + 1) % 4][(t + 2) % 3] = f64::NAN;
        }
        let dt = if t == 300 { 0.5 } else { 0.005 };
        let a = al.step(dt, &y, &valid).unwrap();
        let s = st.step(dt, &y, &valid).unwrap();
        for c in 0..3 {
            assert!((a.omega[c] - s.omega[c]).abs() < 1e-12 + 1e-9 * a.omega[c].abs());
            assert!(rel(s.std[c], a.std[c]) < 1e-9, "t {t} axis {c}");
        }
    }
    for g in 0..4 {
        for (x, y) in al.bias(g).iter().zip(st.bias(g)) {
            assert!((x - y).abs() < 1e-12);
        }
    }
}

#[test]
fn inverted_gyro_is_equivalent_to_sign_flipped_aligned_data() {
    // Gyro 1 is mounted upside down about x: M_1 = diag(-1, -1, 1). In its own frame its noise
    // is correlated (rho) with gyro 0's; flipping its x, y outputs gives an aligned array whose
    // x and y correlations with gyro 1 have the opposite sign.
    let (arw, rrw, rho_n, rho_b, q) = ([2e-3, 3e-3, 2e-3], [1e-4; 3], 0.4, 0.3, 0.05);
    let unif = |r: f64| Correlation::Uniform(r);
    let noise = ArrayNoise::new(&arw, &rrw, &unif(rho_n), &unif(rho_b)).unwrap();
    let flip = |r: f64| {
        #[rustfmt::skip]
        let c = vec![1.0, -r,  r,
                     -r, 1.0, -r,
                     r,  -r,  1.0];
        Correlation::Matrix(c)
    };
    let flipped = ArrayNoise::new(&arw, &rrw, &flip(rho_n), &flip(rho_b)).unwrap();
    let inv = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
    let init = FilterInit::default();
    let mut st = StackedFilter::new(&noise, &[EYE, inv, EYE], q, 0.005, &init).unwrap();
    let axis = |nz: &ArrayNoise| AxisFilter::new(nz, q, 0.005, &init).unwrap();
    let mut al = AlignedFilter::from_axes([axis(&flipped), axis(&flipped), axis(&noise)]).unwrap();
    let mut rng = Stream::new(11, 0);
    let truth = [0.3, -0.2, 0.1];
    for _ in 0..2000 {
        let y: Vec<[f64; 3]> = (0..3)
            .map(|g| {
                let s = if g == 1 { [-1.0, -1.0, 1.0] } else { [1.0; 3] };
                [0, 1, 2].map(|a| s[a] * truth[a] + 0.01 * rng.normal())
            })
            .collect();
        let mut yf = y.clone();
        yf[1][0] = -yf[1][0];
        yf[1][1] = -yf[1][1];
        let s = st.step(0.005, &y, &[[true; 3]; 3]).unwrap();
        let a = al.step(0.005, &yf, &[[true; 3]; 3]).unwrap();
        for c in 0..3 {
            assert!((a.omega[c] - s.omega[c]).abs() < 1e-11, "{a:?} {s:?}");
            assert!(rel(s.std[c], a.std[c]) < 1e-9);
        }
    }
    // And it tracks the true rate, not its mirror image.
    let s = st.rate();
    for (w, t) in s.omega.iter().zip(truth) {
        assert!((w - t).abs() < 0.02, "{s:?}");
    }
}

// ---------------------------------------------------------------- masking and gaps

#[test]
fn nan_channel_is_masked_like_a_smaller_array() {
    // Gyro 2 always NaN: marginalising a never-measured bias is exact, so the fused rate and
    // biases 0, 1 equal those of the 2-gyro filter with the sub-model.
    let full = ArrayNoise::identical(3, 2e-3, 1e-4, 0.3, -0.2).unwrap();
    let sub = ArrayNoise::identical(2, 2e-3, 1e-4, 0.3, -0.2).unwrap();
    let init = FilterInit::default();
    let mut f3 = AxisFilter::new(&full, 0.05, 0.005, &init).unwrap();
    let mut f2 = AxisFilter::new(&sub, 0.05, 0.005, &init).unwrap();
    let mut rng = Stream::new(3, 0);
    for _ in 0..1000 {
        let (y0, y1) = (0.2 + 0.01 * rng.normal(), 0.25 + 0.01 * rng.normal());
        let (w3, s3) = f3.step(0.005, &[y0, y1, f64::NAN], &[true; 3]).unwrap();
        let (w2, s2) = f2.step(0.005, &[y0, y1], &[true; 2]).unwrap();
        assert!(w3.is_finite() && (w3 - w2).abs() < 1e-12, "{w3} vs {w2}");
        assert!(rel(s3, s2) < 1e-9);
    }
    assert!((f3.biases()[0] - f2.biases()[0]).abs() < 1e-12);
    // No valid channel: predict only, estimate unchanged, variance grows by q_omega dt.
    let before = (f3.rate(), f3.rate_std().powi(2));
    let (w, s) = f3.step(0.005, &[f64::NAN; 3], &[true; 3]).unwrap();
    assert_eq!(w, before.0);
    assert!(rel(s * s, before.1 + 0.05 * 0.005) < 1e-9);
}

#[test]
fn gap_is_predicted_across() {
    let noise = ArrayNoise::identical(3, 2e-3, 1e-4, 0.3, -0.2).unwrap();
    let init = FilterInit::default();
    let mut a = AlignedFilter::new(&noise, 0.05, 0.005, &init).unwrap();
    let y = [[0.1, 0.2, 0.3]; 3];
    for _ in 0..100 {
        a.step(0.005, &y, &[[true; 3]; 3]).unwrap();
    }
    let mut b = a.clone();
    // Across a 1 s gap P_omega,omega grows by exactly q_omega * 1 s.
    let p0 = a.rate().std[0].powi(2);
    let p1 = a.predict(1.0).unwrap().std[0].powi(2);
    assert!(rel(p1 - p0, 0.05) < 1e-9, "{}", p1 - p0);
    let ra = a.step(0.005, &y, &[[true; 3]; 3]).unwrap();
    let rb = b.step(1.005, &y, &[[true; 3]; 3]).unwrap();
    for c in 0..3 {
        assert!((ra.omega[c] - rb.omega[c]).abs() < 1e-9);
        assert!(rel(ra.std[c], rb.std[c]) < 1e-6);
    }
    assert!(a.step(0.0, &y, &[[true; 3]; 3]).is_err());
    assert!(a.step(f64::NAN, &y, &[[true; 3]; 3]).is_err());
}

// ---------------------------------------------------------------- allocation freedom

#[test]
fn per_sample_path_never_allocates() {
    let noise3 = ArrayNoise::identical(3, 2e-3, 1e-4, 0.3, -0.2).unwrap();
    let noise16 = ArrayNoise::identical(16, 2e-3, 1e-4, 0.3, -0.05).unwrap();
    let init = FilterInit::default();
    let mut al = AlignedFilter::new(&noise3, 0.05, 0.005, &init).unwrap();
    let mut st = StackedFilter::new(&noise16, &[EYE; 16], 0.05, 0.005, &init).unwrap();
    let mut olc =
        FixedCombination::aligned(&noise16, Weighting::Optimal { tikhonov: 1e-6 }, 0.005).unwrap();
    let mut y3 = [[0.1, 0.2, 0.3]; 3];
    let mut y16 = [[0.1, 0.2, 0.3]; 16];
    let v3 = [[true; 3]; 3];
    let mut v16 = [[true; 3]; 16];
    // warm-up
    al.step(0.005, &y3, &v3).unwrap();
    st.step(0.005, &y16, &v16).unwrap();
    olc.step(0.005, &y16, &v16).unwrap();
    let before = alloc::on_this_thread();
    for t in 0..10_000usize {
        // change masks and inject NaN now and then: the re-whitening must not allocate either
        y3[t % 3][t % 2] = if t % 5 == 0 { f64::NAN } else { 0.1 };
        v16[t % 16][t % 3] = t % 4 != 0;
        y16[(t + 3) % 16][0] = if t % 7 == 0 { f64::NAN } else { 0.2 };
        al.step(0.005, &y3, &v3).unwrap();
        if t % 10 == 0 {
            st.step(0.005, &y16, &v16).unwrap();
        }
        olc.step(0.005, &y16, &v16).unwrap();
        if t == 5000 {
            al.predict(2.0).unwrap();
            st.predict(2.0).unwrap();
        }
    }
    assert_eq!(alloc::on_this_thread() - before, 0);
}

// ---------------------------------------------------------------- Riccati and bandwidth

#[test]
fn bandwidth_rate_model_resolves_to_the_requested_corner() {
    let dt = 0.005;
    let noise = ArrayNoise::identical(3, 2e-3, 1e-4, 0.2, -0.3).unwrap();
    for f_c in [0.5, 5.0, 20.0] {
        let q = RateModel::BandwidthHz(f_c).resolve(&noise, dt).unwrap();
        let a = Analysis::compute(&noise, q, dt).unwrap();
        assert!(
            rel(a.bandwidth_hz.unwrap(), f_c) < 1e-6,
            "{f_c}: {:?}",
            a.bandwidth_hz
        );
    }
    // Low corner: the closed form q_omega = (2 pi f_c N_eff)^2 - q_beta holds to ~1e-3.
    let f_c = 0.02;
    let q = RateModel::BandwidthHz(f_c).resolve(&noise, dt).unwrap();
    let n_eff2 = 4e-6 * (1.0 + 2.0 * 0.2) / 3.0;
    let q_beta = 1e-8 * (1.0 + 2.0 * -0.3) / 3.0;
    let want = (2.0 * PI * f_c).powi(2) * n_eff2 - q_beta;
    assert!(rel(q, want) < 2e-3, "{q} vs {want}");
    // Below the drift floor sqrt(q_beta)/N_eff/(2 pi) ~ 0.0012 Hz: a typed error.
    assert!(RateModel::BandwidthHz(1e-4).resolve(&noise, dt).is_err());
    assert_eq!(RateModel::QOmega(0.3).resolve(&noise, dt).unwrap(), 0.3);
    assert!(RateModel::QOmega(-1.0).resolve(&noise, dt).is_err());
}

#[test]
fn dc_gain_warning_only_for_small_q_omega() {
    let noise = ArrayNoise::identical(3, 2e-3, 1e-3, 0.0, 0.0).unwrap();
    let q_beta = 1e-6 / 3.0;
    let small = Analysis::compute(&noise, q_beta, 0.005).unwrap();
    assert!(rel(small.dc_gain, 0.5) < 1e-6);
    assert!(small.dc_gain_warning.unwrap().contains("DC gain"));
    let big = Analysis::compute(&noise, 1e4 * q_beta, 0.005).unwrap();
    assert!(big.dc_gain_warning.is_none(), "{}", big.dc_gain);
}

// ---------------------------------------------------------------- long run

/// 10^8 steps at 200 Hz (5.8 days): P stays exactly symmetric and positive definite, the
/// gain stays at its steady state and P_omega,omega grows at the analytic rate.
/// Release only (`cargo test --release -- --ignored` is not needed: it is ignored in debug).
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn long_run_numerical_soundness() {
    let dt = 0.005;
    let noise = ArrayNoise::from_datasheet(
        &[0.3; 3],
        &[10.0; 3],
        &Correlation::Uniform(0.5),
        &Correlation::Uniform(-0.3),
    )
    .unwrap();
    let q = RateModel::BandwidthHz(5.0).resolve(&noise, dt).unwrap();
    let a = Analysis::compute(&noise, q, dt).unwrap();
    // A calibrated array (0.01 deg/s turn-on bias): the common-mode variance that P carries
    // then does not swamp the 4e-8 (rad/s)^2 of growth being measured.
    let init = FilterInit {
        bias_std: 0.01 * vgyro::estimation::units::DEG,
        rate_std: 0.1 * vgyro::estimation::units::DEG,
    };
    let mut f = AxisFilter::new(&noise, q, dt, &init).unwrap();
    let (y, v) = ([0.0; 3], [true; 3]);
    let warm = 2_000_000u64;
    let total = 100_000_000u64;
    for _ in 0..warm {
        f.step(dt, &y, &v).unwrap();
    }
    let p0 = f.rate_std().powi(2);
    for _ in warm..total {
        f.step(dt, &y, &v).unwrap();
    }
    let p1 = f.rate_std().powi(2);
    let growth = (p1 - p0) / ((total - warm) as f64 * dt);
    let (ga, rg) = (
        a.p_omega_growth_rad2_per_s3,
        rel(growth, a.p_omega_growth_rad2_per_s3),
    );
    assert!(rg < 1e-5, "growth {growth} vs {ga}: rel {rg}");
    let floor = noise.rrw()[0].powi(2) * (1.0 - 0.6) / 3.0;
    let want = q * floor / (q + floor);
    assert!(rel(growth, want) < 1e-5, "{growth} vs {want}");
    let p = f.covariance();
    let m = 4;
    for i in 0..m {
        for j in 0..m {
            assert_eq!(p[i * m + j], p[j * m + i]);
        }
    }
    let pm = Mat::from_rows(m, m, p).unwrap();
    assert!(pm.cholesky().is_some(), "P not positive definite");
    f.predict(dt).unwrap();
    let k = gain_from_prior(f.covariance(), &noise, dt);
    for (kf, ka) in k.iter().zip(&a.gain_rate_row) {
        assert!(rel(*kf, *ka) < 1e-6, "{kf} vs {ka}");
    }
}

// ---------------------------------------------------------------- Monte Carlo consistency

#[test]
fn monte_carlo_error_variance_follows_p_omega() {
    let (n, dt, steps, seeds) = (3usize, 0.005, 2000usize, 200u64);
    let noise = ArrayNoise::identical(n, 1e-2, 1e-1, 0.3, -0.2).unwrap();
    let q_omega = 1.0;
    let init = FilterInit {
        bias_std: 0.05,
        rate_std: 0.2,
    };
    let l_r = noise.r().scaled(1.0 / dt).cholesky().unwrap();
    let l_q = noise.q_b().scaled(dt).cholesky().unwrap();
    let checkpoints = [20usize, 400, 1999];
    let mut nees = [0.0f64; 3];
    let mut pvals = [0.0f64; 3];
    let mut nv = vec![0.0; n];
    let mut wv = vec![0.0; n];
    for seed in 0..seeds {
        let mut rng = Stream::new(1000 + seed, 0);
        let mut b: Vec<f64> = (0..n).map(|_| init.bias_std * rng.normal()).collect();
        let mut w = init.rate_std * rng.normal();
        let mut f = AxisFilter::new(&noise, q_omega, dt, &init).unwrap();
        let mut y = vec![0.0; n];
        for k in 0..steps {
            correlated(&mut rng, &l_q, &mut wv);
            for i in 0..n {
                b[i] += wv[i];
            }
            w += (q_omega * dt).sqrt() * rng.normal();
            correlated(&mut rng, &l_r, &mut nv);
            for i in 0..n {
                y[i] = w + b[i] + nv[i];
            }
            let (est, std) = f.step(dt, &y, &[true; 3]).unwrap();
            if let Some(c) = checkpoints.iter().position(|&c| c == k) {
                nees[c] += (est - w).powi(2) / (std * std);
                pvals[c] = std * std;
            }
        }
    }
    // Mean NEES of 200 one-dof draws: chi2(200)/200, 99.9 % bounds ~ 1 -/+ 3.3 sqrt(2/200).
    for (c, s) in nees.iter().enumerate() {
        let mean = s / seeds as f64;
        assert!(
            (0.67..1.36).contains(&mean),
            "checkpoint {c}: mean NEES {mean}"
        );
    }
    // The bound must be sensitive: P_omega,omega changes substantially over the run.
    assert!(pvals[2] > 1.5 * pvals[0], "{pvals:?}");
}

// ---------------------------------------------------------------- general mounting

/// Rotation `Rz(yaw) Ry(pitch) Rx(roll)` (rows = sensing axes of a skewed triad).
fn rot(roll: f64, pitch: f64, yaw: f64) -> [[f64; 3]; 3] {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// Textbook dense Kalman filter for the stacked model (filters.md): the valid rows of
/// `H = [I_3N | M]` are processed as one block with `R_d = R / T_s` per sensor axis,
/// `K = P H' S^-1`, `P = (I - K H) P`.
struct DenseStacked {
    n: usize,
    x: Vec<f64>,
    p: Mat,
}

impl DenseStacked {
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        noise: &ArrayNoise,
        mounting: &[[[f64; 3]; 3]],
        q_omega: f64,
        dt: f64,
        t_s: f64,
        y: &[[f64; 3]],
        valid: &[[bool; 3]],
    ) {
        let (n, ns) = (self.n, 3 * self.n + 3);
        for i in 0..n {
            for j in 0..n {
                for a in 0..3 {
                    self.p[(3 * i + a, 3 * j + a)] += dt * noise.q_b()[(i, j)];
                }
            }
        }
        for c in 0..3 {
            self.p[(3 * n + c, 3 * n + c)] += dt * q_omega;
        }
        let rows: Vec<(usize, usize)> = (0..n)
            .flat_map(|i| (0..3).map(move |a| (i, a)))
            .filter(|&(i, a)| valid[i][a])
            .collect();
        let m = rows.len();
        let mut h = Mat::zeros(m, ns);
        let mut rd = Mat::zeros(m, m);
        let mut innov = vec![0.0; m];
        for (r, &(i, a)) in rows.iter().enumerate() {
            h[(r, 3 * i + a)] = 1.0;
            for c in 0..3 {
                h[(r, 3 * n + c)] = mounting[i][a][c];
            }
            for (q, &(j, b)) in rows.iter().enumerate() {
                if a == b {
                    rd[(r, q)] = noise.r()[(i, j)] / t_s;
                }
            }
        }
        for (r, v) in innov.iter_mut().enumerate() {
            let (i, a) = rows[r];
            *v = y[i][a] - (0..ns).map(|c| h[(r, c)] * self.x[c]).sum::<f64>();
        }
        let pht = self.p.mul(&h.transpose());
        let s = h.mul(&pht).add_scaled(1.0, &rd);
        let k = pht.mul(&s.inverse().unwrap());
        for (c, xc) in self.x.iter_mut().enumerate() {
            *xc += (0..m).map(|r| k[(c, r)] * innov[r]).sum::<f64>();
        }
        let ikh = Mat::identity(ns).add_scaled(-1.0, &k.mul(&h));
        self.p = ikh.mul(&self.p).symmetrized();
    }
}

#[test]
fn stacked_general_mounting_equals_dense_block_kalman() {
    // N = 6 skewed triads with correlated noise of unequal gyros, occasional invalid
    // channels and a gap: the whitened sequential filter must equal the textbook block
    // update in exact arithmetic, so both agree to round-off.
    let n = 6;
    let arw: Vec<f64> = (0..n).map(|i| 2e-3 * (1.0 + 0.2 * i as f64)).collect();
    let rrw: Vec<f64> = (0..n).map(|i| 1e-4 * (1.0 + 0.1 * i as f64)).collect();
    let noise = ArrayNoise::new(
        &arw,
        &rrw,
        &Correlation::Uniform(0.3),
        &Correlation::Uniform(0.2),
    )
    .unwrap();
    let mounting: Vec<_> = (0..n)
        .map(|i| {
            let d = (i as f64).to_radians();
            rot(10.0 * d, -7.0 * d, 23.0 * d)
        })
        .collect();
    let (q, t_s) = (0.05, 0.005);
    let init = FilterInit::default();
    let mut st = StackedFilter::new(&noise, &mounting, q, t_s, &init).unwrap();
    let ns = 3 * n + 3;
    let mut p0 = Mat::zeros(ns, ns);
    for i in 0..ns {
        let sd = if i >= 3 * n {
            init.rate_std
        } else {
            init.bias_std
        };
        p0[(i, i)] = sd * sd;
    }
    let mut dense = DenseStacked {
        n,
        x: vec![0.0; ns],
        p: p0,
    };
    let mut rng = Stream::new(23, 0);
    let ys = random_samples(&mut rng, n, 400);
    let mut max_rel_p: f64 = 0.0;
    for (t, y) in ys.iter().enumerate() {
        let mut valid = vec![[true; 3]; n];
        if t % 5 == 2 {
            valid[t % n][t % 3] = false;
            valid[(t + 1) % n][(t + 2) % 3] = false;
        }
        let dt = if t == 200 { 0.3 } else { t_s };
        let s = st.step(dt, y, &valid).unwrap();
        dense.step(&noise, &mounting, q, dt, t_s, y, &valid);
        for c in 0..3 {
            let want = dense.x[3 * n + c];
            assert!(
                (s.omega[c] - want).abs() < 1e-12 + 1e-9 * want.abs(),
                "t {t} axis {c}: {} vs {want}",
                s.omega[c]
            );
            assert!(rel(s.std[c], dense.p[(3 * n + c, 3 * n + c)].sqrt()) < 1e-8);
        }
        for (a, b) in st.state().iter().zip(&dense.x) {
            assert!((a - b).abs() < 1e-11, "t {t}: {a} vs {b}");
        }
        let pst = st.covariance();
        for i in 0..ns {
            for j in 0..ns {
                // Exactly symmetric, and equal to the dense P relative to its diagonal scale.
                assert_eq!(pst[i * ns + j], pst[j * ns + i]);
                let scale = (dense.p[(i, i)] * dense.p[(j, j)]).sqrt();
                max_rel_p = max_rel_p.max((pst[i * ns + j] - dense.p[(i, j)]).abs() / scale);
            }
        }
    }
    assert!(max_rel_p < 1e-8, "{max_rel_p}");
    // Sensitivity: the rate is observable and the biases have moved off zero.
    assert!(st.bias(1).iter().any(|b| b.abs() > 1e-3));
}
