//! Numerical Jacobians (central differences, step 1e-6) of the filter's linear models
//! against the nonlinear functions they linearise.

use super::filter::Mat6x3;
use super::filter::{propagated_covariance, right_jacobian, transition, transition_blocks, Mat6};
use super::update::{heading_h, heading_hc, heading_innovation, joseph, schmidt, vector_h};
use crate::estimation::math::{self, Quat, Vec3};

const EPS: f64 = 1e-6;

fn q_hat() -> Quat {
    math::from_euler_zyx(0.4, -0.7, 2.1)
}

/// The error after one step of the truth started from `q_hat (x) Exp(dtheta)`,
/// `b_hat + db`, both driven by the same `omega_vg`:
/// `Log(q_hat'^-1 (x) q_true')` and `db`.
fn propagated_error(x: &[f64; 6], b_hat: &Vec3, omega: &Vec3, dt: f64) -> [f64; 6] {
    let q = q_hat();
    let (dtheta, db) = ([x[0], x[1], x[2]], [x[3], x[4], x[5]]);
    let q_true = math::qmul(&q, &math::qexp(&dtheta));
    let b_true = math::add(b_hat, &db);
    let u_true = math::sub(omega, &b_true);
    let u_hat = math::sub(omega, b_hat);
    let q_true1 = math::qmul(&q_true, &math::qexp(&math::scale(&u_true, dt)));
    let q_hat1 = math::qmul(&q, &math::qexp(&math::scale(&u_hat, dt)));
    let e = math::qlog(&math::qmul(&math::qconj(&q_hat1), &q_true1));
    [e[0], e[1], e[2], db[0], db[1], db[2]]
}

#[test]
fn transition_matches_the_finite_difference_of_the_propagation() {
    let b_hat = [0.01, -0.02, 0.005];
    // A fast rotation over a long step, so the exact blocks differ from I - [u x] dt.
    for (omega, dt) in [
        ([0.3, -1.2, 2.5], 0.1),
        ([0.01, 0.02, -0.03], 0.005),
        ([0.0, 0.0, 0.0], 0.01),
    ] {
        let u = math::sub(&omega, &b_hat);
        let f = transition(&u, dt);
        for j in 0..6 {
            let (mut xp, mut xm) = ([0.0; 6], [0.0; 6]);
            xp[j] = EPS;
            xm[j] = -EPS;
            let ep = propagated_error(&xp, &b_hat, &omega, dt);
            let em = propagated_error(&xm, &b_hat, &omega, dt);
            for i in 0..6 {
                let num = (ep[i] - em[i]) / (2.0 * EPS);
                assert!(
                    (num - f[(i, j)]).abs() < 1e-8,
                    "Phi[{i}][{j}] = {} vs numerical {num} (omega {omega:?}, dt {dt})",
                    f[(i, j)]
                );
            }
        }
    }
    // The first-order form I - [u x] dt is off by ~|u dt|^2 / 2 here: the test can tell.
    let u = math::sub(&[0.3, -1.2, 2.5], &b_hat);
    let f = transition(&u, 0.1);
    let s = math::skew(&u);
    let worst = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| (f[(i, j)] - (f64::from(u8::from(i == j)) - s[i][j] * 0.1)).abs())
        .fold(0.0, f64::max);
    assert!(worst > 1e-3, "{worst}");
}

#[test]
fn block_propagation_equals_the_dense_product() {
    let b_hat = [0.01, -0.02, 0.005];
    for (omega, dt) in [([0.3, -1.2, 2.5], 0.1), ([0.01, 0.02, -0.03], 0.005)] {
        let u = math::sub(&omega, &b_hat);
        // A dense covariance: L L' + I with L's entries spread over [-1, 1].
        let l = Mat6::from_fn(|i, j| ((i * 7 + j * 3 + 1) as f64 * 0.37).sin());
        let p = l * l.transpose() + Mat6::identity();
        let f = transition(&u, dt);
        let dense = f * p * f.transpose();
        let (a, g) = transition_blocks(&u, dt, &math::qexp(&math::scale(&u, dt)));
        let blocks = propagated_covariance(&p, &a, &g);
        let scale = dense.amax();
        assert!(
            (dense - blocks).amax() <= 1e-14 * scale,
            "{dense} vs {blocks}"
        );
    }
}

#[test]
fn block_joseph_equals_the_dense_form() {
    use nalgebra::SMatrix;
    let l = Mat6::from_fn(|i, j| ((i * 5 + j * 11 + 2) as f64 * 0.29).cos());
    let p = l * l.transpose() + Mat6::identity() * 0.1;
    let dense = |h: &SMatrix<f64, 3, 6>, k: &SMatrix<f64, 6, 3>, r: &SMatrix<f64, 3, 3>| {
        let a = Mat6::identity() - k * h;
        a * p * a.transpose() + k * r * k.transpose()
    };
    // A vector model (M = 3) and, in its first row, a scalar one (M = 1).
    let h = vector_h(&[0.3, -0.2, 9.7]);
    let h_na = SMatrix::<f64, 3, 6>::from_fn(|i, j| h[i][j]);
    let ht = h_na.fixed_view::<3, 3>(0, 0).into_owned();
    let k = SMatrix::<f64, 6, 3>::from_fn(|i, j| 0.01 * ((i + 2 * j) as f64).sin());
    let r = SMatrix::<f64, 3, 3>::identity() * 0.04;
    let want = dense(&h_na, &k, &r);
    let got = joseph(&p, &k, &ht, &r);
    assert!(
        (want - got).amax() <= 1e-13 * want.amax(),
        "{want} vs {got}"
    );
    let k1 = k.fixed_view::<6, 1>(0, 0).into_owned();
    let h1 = h_na.fixed_view::<1, 6>(0, 0).into_owned();
    let a = Mat6::identity() - k1 * h1;
    let want = a * p * a.transpose() + k1 * 0.04 * k1.transpose();
    let got = joseph(
        &p,
        &k1,
        &ht.fixed_view::<1, 3>(0, 0).into_owned(),
        &SMatrix::<f64, 1, 1>::new(0.04),
    );
    assert!(
        (want - got).amax() <= 1e-13 * want.amax(),
        "{want} vs {got}"
    );
}

#[test]
fn vector_h_matches_the_finite_difference_of_the_measurement() {
    let q = q_hat();
    for r in [[0.0, 0.0, 9.81], [3.0, 21.0, -44.0]] {
        let y = |dtheta: &Vec3| {
            let c = math::to_dcm(&math::qmul(&q, &math::qexp(dtheta)));
            math::mat_t_vec(&c, &r)
        };
        let y_hat = y(&[0.0; 3]);
        let h = vector_h(&y_hat);
        for j in 0..3 {
            let mut d = [0.0; 3];
            d[j] = EPS;
            let yp = y(&d);
            d[j] = -EPS;
            let ym = y(&d);
            for i in 0..3 {
                let num = (yp[i] - ym[i]) / (2.0 * EPS);
                assert!(
                    (num - h[i][j]).abs() < 1e-7,
                    "H[{i}][{j}] {} vs {num}",
                    h[i][j]
                );
            }
        }
        for row in &h {
            assert_eq!(&row[3..], &[0.0; 3]);
        }
    }
}

/// The consider update against the dense augmented state `[dtheta, db, c]` (9), whose
/// Joseph form with the gain `[K; 0]` (the residual never corrected) is the definition.
#[test]
fn schmidt_update_equals_the_dense_augmented_joseph_form() {
    use nalgebra::SMatrix;
    // A dense covariance whose residual block is sigma_c^2 I (an algebraic identity: the
    // test does not need it positive definite).
    let c_var = 2.0;
    let l = SMatrix::<f64, 9, 9>::from_fn(|i, j| ((i * 5 + j * 7 + 3) as f64 * 0.31).sin());
    let mut pa = l * l.transpose() * 0.1 + SMatrix::<f64, 9, 9>::identity();
    pa.fixed_view_mut::<3, 3>(6, 6)
        .copy_from(&(nalgebra::Matrix3::identity() * c_var));
    let p: Mat6 = pa.fixed_view::<6, 6>(0, 0).into_owned();
    let p_xc: Mat6x3 = pa.fixed_view::<6, 3>(0, 6).into_owned();
    let h = vector_h(&[20.0, 15.0, -40.0]);
    let ht = SMatrix::<f64, 3, 3>::from_fn(|i, j| h[i][j]);
    let k = SMatrix::<f64, 6, 3>::from_fn(|i, j| 0.003 * ((i + 3 * j) as f64).cos());
    let r = SMatrix::<f64, 3, 3>::identity() * 0.09;
    for hc in [None, Some(SMatrix::<f64, 3, 3>::identity())] {
        let mut ha = SMatrix::<f64, 3, 9>::zeros();
        ha.fixed_view_mut::<3, 3>(0, 0).copy_from(&ht);
        if let Some(hc) = &hc {
            ha.fixed_view_mut::<3, 3>(0, 6).copy_from(hc);
        }
        let mut ka = SMatrix::<f64, 9, 3>::zeros();
        ka.fixed_view_mut::<6, 3>(0, 0).copy_from(&k);
        let a = SMatrix::<f64, 9, 9>::identity() - ka * ha;
        let want = a * pa * a.transpose() + ka * r * ka.transpose();
        let (got_p, got_xc) = schmidt(&p, &p_xc, &k, &ht, hc.as_ref(), &r, c_var);
        let scale = want.amax();
        assert!((want.fixed_view::<6, 6>(0, 0) - got_p).amax() <= 1e-12 * scale);
        assert!((want.fixed_view::<6, 3>(0, 6) - got_xc).amax() <= 1e-12 * scale);
    }
    // The Schmidt gain K = (P H' + P_xc H_c') S^-1 is the 6 x M block of the augmented
    // optimal gain Pa Ha' (Ha Pa Ha' + R)^-1.
    let mut ha = SMatrix::<f64, 3, 9>::zeros();
    ha.fixed_view_mut::<3, 3>(0, 0).copy_from(&ht);
    ha.fixed_view_mut::<3, 3>(0, 6)
        .copy_from(&SMatrix::<f64, 3, 3>::identity());
    let s = ha * pa * ha.transpose() + r;
    let ka = pa * ha.transpose() * s.try_inverse().unwrap();
    let pht = p.fixed_view::<6, 3>(0, 0) * ht.transpose() + p_xc;
    let s2 = ht * pht.fixed_view::<3, 3>(0, 0)
        + (ht * p_xc.fixed_view::<3, 3>(0, 0)).transpose()
        + SMatrix::<f64, 3, 3>::identity() * c_var
        + r;
    let k2 = pht * s2.try_inverse().unwrap();
    assert!((ka.fixed_view::<6, 3>(0, 0) - k2).amax() <= 1e-12 * ka.amax());
}

#[test]
fn heading_hc_matches_the_finite_difference_of_the_heading_innovation() {
    let q = q_hat();
    let c_hat = math::to_dcm(&q);
    let (i, d) = (60f64.to_radians(), 10f64.to_radians());
    let r = [
        50.0 * i.cos() * d.sin(),
        50.0 * i.cos() * d.cos(),
        -50.0 * i.sin(),
    ];
    let y_hat = math::mat_t_vec(&c_hat, &r);
    let hc = heading_hc(&c_hat, &r);
    for j in 0..3 {
        let mut dp = y_hat;
        dp[j] += 1e-4;
        let mut dm = y_hat;
        dm[j] -= 1e-4;
        let num =
            (heading_innovation(&c_hat, &dp, &r) - heading_innovation(&c_hat, &dm, &r)) / 2e-4;
        assert!(
            (num - hc[(0, j)]).abs() < 1e-9,
            "hc[{j}] {} vs {num}",
            hc[(0, j)]
        );
    }
}

#[test]
fn heading_h_matches_the_finite_difference_of_the_heading_innovation() {
    let q = q_hat();
    let c_hat = math::to_dcm(&q);
    // Dip 60 deg and 20 deg, declination 10 deg.
    for dip in [60.0f64, 20.0] {
        let (i, d) = (dip.to_radians(), 10f64.to_radians());
        let r = [
            50.0 * i.cos() * d.sin(),
            50.0 * i.cos() * d.cos(),
            -50.0 * i.sin(),
        ];
        // The measured field when the truth is q_hat (x) Exp(dtheta).
        let z = |dtheta: &Vec3| {
            let c = math::to_dcm(&math::qmul(&q, &math::qexp(dtheta)));
            heading_innovation(&c_hat, &math::mat_t_vec(&c, &r), &r)
        };
        assert!(z(&[0.0; 3]).abs() < 1e-14);
        let h = heading_h(&c_hat, &r);
        for j in 0..3 {
            let mut dp = [0.0; 3];
            dp[j] = EPS;
            let mut dm = [0.0; 3];
            dm[j] = -EPS;
            let num = (z(&dp) - z(&dm)) / (2.0 * EPS);
            assert!((num - h[j]).abs() < 1e-8, "h[{j}] {} vs {num}", h[j]);
        }
        // A rotation about Up by a is seen as z = a exactly.
        let up = c_hat[2];
        assert!((z(&math::scale(&up, 0.3)) - 0.3).abs() < 1e-12);
    }
}

#[test]
fn reset_jacobian_is_the_right_jacobian_to_first_order() {
    // After injecting a, the error e about the old estimate becomes Log(Exp(-a) Exp(a + e)).
    let a = [0.012, -0.008, 0.02];
    let jr = right_jacobian(&a);
    let g = {
        let s = math::skew(&a);
        let mut g = math::I3;
        for i in 0..3 {
            for j in 0..3 {
                g[i][j] -= 0.5 * s[i][j];
            }
        }
        g
    };
    for j in 0..3 {
        let f = |e: f64| {
            let mut v = a;
            v[j] += e;
            math::qlog(&math::qmul(
                &math::qexp(&math::scale(&a, -1.0)),
                &math::qexp(&v),
            ))
        };
        let (p, m) = (f(EPS), f(-EPS));
        for i in 0..3 {
            let num = (p[i] - m[i]) / (2.0 * EPS);
            assert!((num - jr[i][j]).abs() < 1e-9, "J_r[{i}][{j}]");
            // G = I - [a/2 x] drops the |a|^2 / 6 term.
            assert!((num - g[i][j]).abs() < math::dot(&a, &a) / 6.0 + 1e-9);
        }
    }
}

/// The filter's own consider path (gain, gate, restricted heading gain, update, reset,
/// prediction of `P_xc`) against a dense 9-state reference `[dtheta, db, c]` run beside
/// it on the same readings: the reference's gain is the 6 rows of `Pa Ha' S^-1` (the
/// residual never corrected), restricted about Up for the heading, its update the 9-state
/// Joseph form with `[K; 0]`, its reset `diag(I - [dtheta/2 x], I, I)`.
#[test]
fn the_filters_consider_path_equals_a_dense_nine_state_reference() {
    use super::settings::{AttitudeSettings, InitialAttitude};
    use super::AttitudeFilter;
    use nalgebra::{Matrix3, SMatrix};
    type M9 = SMatrix<f64, 9, 9>;
    let c_var: f64 = 0.25;
    let c_true = [0.4, -0.3, 0.2];
    let omega = [0.2, -0.1, 0.3];
    let dt = 0.005;
    for heading_only in [true, false] {
        let mut s = AttitudeSettings::DEFAULT;
        s.mag_residual_std_ut = c_var.sqrt();
        s.mag_heading_only = heading_only;
        s.accel_adaptive = false;
        s.initial_attitude = InitialAttitude::Quaternion { q: q_hat() };
        let mut f = AttitudeFilter::new(s).unwrap();
        let mut pa = M9::zeros();
        pa.fixed_view_mut::<6, 6>(0, 0).copy_from(&f.p);
        pa.fixed_view_mut::<3, 3>(6, 6)
            .copy_from(&(Matrix3::identity() * c_var));
        // The truth: 1 deg off the start, turning with the gyro's rate (no bias).
        let mut q_true = math::qmul(&q_hat(), &math::qexp(&[0.012, -0.008, 0.015]));
        let mut mag_updates = 0;
        for step in 0..400 {
            // Prediction.
            let u = math::sub(&omega, &f.b);
            let mut phi = M9::identity();
            phi.fixed_view_mut::<6, 6>(0, 0)
                .copy_from(&transition(&u, dt));
            let (n2, k2) = (f.d.n2, f.d.k2);
            let mut qd = M9::zeros();
            for i in 0..3 {
                qd[(i, i)] = n2 * dt + k2 * dt * dt * dt / 3.0;
                qd[(i, i + 3)] = -k2 * dt * dt / 2.0;
                qd[(i + 3, i)] = -k2 * dt * dt / 2.0;
                qd[(i + 3, i + 3)] = k2 * dt;
            }
            pa = phi * pa * phi.transpose() + qd;
            f.predict(dt, omega);
            q_true = math::qmul(&q_true, &math::qexp(&math::scale(&omega, dt)));
            let c_t = math::to_dcm(&q_true);
            // One update of the reference with innovation nu, H_t, H_c, R.
            fn reference<const M: usize>(
                pa: &mut M9,
                nu: &[f64; M],
                ht: &SMatrix<f64, M, 3>,
                hc: &SMatrix<f64, M, 3>,
                r: &SMatrix<f64, M, M>,
                up: Option<Vec3>,
            ) {
                let mut ha = SMatrix::<f64, M, 9>::zeros();
                ha.fixed_view_mut::<M, 3>(0, 0).copy_from(ht);
                ha.fixed_view_mut::<M, 3>(0, 6).copy_from(hc);
                let s = ha * *pa * ha.transpose() + r;
                let k9 = *pa * ha.transpose() * s.try_inverse().unwrap();
                let mut ka = SMatrix::<f64, 9, M>::zeros();
                ka.fixed_view_mut::<6, M>(0, 0)
                    .copy_from(&k9.fixed_view::<6, M>(0, 0));
                if let Some(c) = up {
                    let c = math::na_vec(&c);
                    for j in 0..M {
                        let along = c.dot(&ka.fixed_view::<3, 1>(0, j));
                        ka.fixed_view_mut::<3, 1>(0, j).copy_from(&(c * along));
                    }
                }
                let a = M9::identity() - ka * ha;
                *pa = a * *pa * a.transpose() + ka * r * ka.transpose();
                let dx = ka * SMatrix::<f64, M, 1>::from_column_slice(nu);
                let mut g = M9::identity();
                let dtheta = math::na_vec(&[dx[0], dx[1], dx[2]]);
                g.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(Matrix3::identity() - dtheta.cross_matrix() * 0.5));
                *pa = g * *pa * g.transpose();
            }
            let c = math::to_dcm(&f.q);
            // Accelerometer (H_c = 0), every step.
            let g_up = [0.0, 0.0, f.d.gravity];
            let y_a = math::mat_t_vec(&c_t, &g_up);
            let y_hat = math::mat_t_vec(&c, &g_up);
            let h = vector_h(&y_hat);
            let ht = SMatrix::<f64, 3, 3>::from_fn(|i, j| h[i][j]);
            let r = SMatrix::<f64, 3, 3>::identity() * f.d.accel_var;
            let nu = math::sub(&y_a, &y_hat);
            reference(&mut pa, &nu, &ht, &SMatrix::zeros(), &r, None);
            assert!(matches!(
                f.update_accel(y_a),
                super::UpdateOutcome::Accepted { .. }
            ));
            // Magnetometer, every other step.
            if step % 2 == 0 {
                let c = math::to_dcm(&f.q);
                let rm = f.d.r_m;
                let m = math::add(&math::mat_t_vec(&c_t, &rm), &c_true);
                if heading_only {
                    let rh2 = rm[0] * rm[0] + rm[1] * rm[1];
                    let h = heading_h(&c, &rm);
                    let ht = SMatrix::<f64, 1, 3>::new(h[0], h[1], h[2]);
                    let z = heading_innovation(&c, &m, &rm);
                    let r = SMatrix::<f64, 1, 1>::new(f.d.mag_var / rh2);
                    reference(&mut pa, &[z], &ht, &heading_hc(&c, &rm), &r, Some(c[2]));
                } else {
                    let y_hat = math::mat_t_vec(&c, &rm);
                    let h = vector_h(&y_hat);
                    let ht = SMatrix::<f64, 3, 3>::from_fn(|i, j| h[i][j]);
                    let r = SMatrix::<f64, 3, 3>::identity() * f.d.mag_var;
                    let nu = math::sub(&m, &y_hat);
                    reference(&mut pa, &nu, &ht, &SMatrix::identity(), &r, None);
                }
                assert!(matches!(
                    f.update_mag(m),
                    super::UpdateOutcome::Accepted { .. }
                ));
                mag_updates += 1;
            }
            let scale = pa.fixed_view::<6, 6>(0, 0).amax();
            let dp = (pa.fixed_view::<6, 6>(0, 0) - f.p).amax();
            let dxc = (pa.fixed_view::<6, 3>(0, 6) - f.p_xc).amax();
            assert!(
                dp <= 1e-9 * scale && dxc <= 1e-9 * scale,
                "heading_only {heading_only}, step {step}: P off by {dp:e}, P_xc by {dxc:e} \
                 (scale {scale:e})"
            );
        }
        assert_eq!(mag_updates, 200);
        // The residual did correlate with the error (the test exercised P_xc).
        assert!(f.p_xc.amax() > 1e-3 * f.p.fixed_view::<3, 3>(0, 0).amax().sqrt() * c_var.sqrt());
    }
}
