//! The one math layer of the estimator and the simulator: rotations, 3-vectors and 3x3
//! matrices on nalgebra's fixed-size, stack-only types (`UnitQuaternion<f64>`,
//! `Vector3<f64>`, `Matrix3<f64>`), behind the project's plain arrays.
//!
//! The arrays (`Vec3 = [f64; 3]`, row-major `Mat3 = [[f64; 3]; 3]`, scalar-first
//! `Quat = [f64; 4]`) are what the CSV, the wire, the configuration and the filters' public
//! APIs carry; every function here converts to nalgebra, computes there and converts back
//! (the conversions are copies of 3, 4 or 9 numbers that the optimiser folds away). The
//! attitude filter (`estimation/attitude/`) and the simulator (`sim/`) both use this
//! module, so there is one definition of each convention.
//!
//! Convention (the project's): Hamilton product, scalar first `[w, x, y, z]` (nalgebra's
//! `Quaternion::new(w, i, j, k)`, the same product); a unit quaternion `q` rotates body
//! vectors into the navigation frame (ENU): `v_n = C(q) v_b = q (x) [0, v_b] (x) q*`.
//! Composition: `C(a (x) b) = C(a) C(b)`. Body-rate kinematics: `dq/dt = q (x) [0, omega_b] / 2`,
//! so over a step with constant body rate `q(t + h) = q(t) (x) Exp(omega_b h)`.
//!
//! - `Exp(phi) = [cos(|phi|/2), sin(|phi|/2) phi/|phi|]` (rotation vector `phi`, rad;
//!   nalgebra's `UnitQuaternion::from_scaled_axis`); `Log` is its inverse with the angle in
//!   `[0, pi]` (`q` and `-q` give the same vector; `scaled_axis`, an `atan2` of the vector
//!   and scalar parts, accurate at small angles).
//! - Euler angles ZYX: `C = Rz(yaw) Ry(pitch) Rx(roll)` (nalgebra's `from_euler_angles` and
//!   `euler_angles`), so `roll = atan2(C21, C22)`, `pitch = asin(-C20)`,
//!   `yaw = atan2(C10, C00)` (rad). With x forward, y left, z up and all angles zero, body x
//!   points East; yaw is counter-clockwise from East (the compass heading clockwise from
//!   North is `pi/2 - yaw`).
//! - `skew(v) = [v x]` (nalgebra's `cross_matrix`), so `skew(a) b = a x b`.
//!
//! What nalgebra does not fix and this module does: the sign of a normalised quaternion
//! (scalar part >= 0, so outputs stay continuous for consumers that difference them) and
//! the treatment of a zero or non-finite norm (`None`).

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// 3-vector.
pub type Vec3 = [f64; 3];
/// 3x3 matrix, row major.
pub type Mat3 = [[f64; 3]; 3];
/// Quaternion `[w, x, y, z]`.
pub type Quat = [f64; 4];

pub const IDENTITY_Q: Quat = [1.0, 0.0, 0.0, 0.0];
pub const I3: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `v` as nalgebra's vector.
pub fn na_vec(v: &Vec3) -> Vector3<f64> {
    Vector3::from(*v)
}

/// `m` (row major) as nalgebra's matrix.
pub fn na_mat(m: &Mat3) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

/// nalgebra's matrix as a row-major array.
pub fn from_na_mat(m: &Matrix3<f64>) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// `q` (taken as unit, not renormalised) as nalgebra's unit quaternion.
pub fn na_quat(q: &Quat) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// nalgebra's unit quaternion as `[w, x, y, z]`.
pub fn from_na_quat(q: &UnitQuaternion<f64>) -> Quat {
    [q.w, q.i, q.j, q.k]
}

/// Hamilton product `a (x) b`.
pub fn qmul(a: &Quat, b: &Quat) -> Quat {
    from_na_quat(&(na_quat(a) * na_quat(b)))
}

/// Conjugate `q*` (the inverse of a unit quaternion).
pub fn qconj(q: &Quat) -> Quat {
    from_na_quat(&na_quat(q).conjugate())
}

/// `q / |q|` with a non-negative scalar part (module doc). `None` if `|q|` is 0 or not
/// finite.
pub fn qnormalize(q: &Quat) -> Option<Quat> {
    let q = Quaternion::new(q[0], q[1], q[2], q[3]);
    let n = q.norm();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let q = q * if q.w < 0.0 { -1.0 / n } else { 1.0 / n };
    Some([q.w, q.i, q.j, q.k])
}

/// `q / |q|` with its sign kept (nalgebra's `UnitQuaternion::from_quaternion`): the
/// renormalisation of a trajectory integrated step by step, which stays on one hemisphere
/// and so continuous. `q` must be non-zero and finite.
pub fn qrenormalize(q: &Quat) -> Quat {
    from_na_quat(&UnitQuaternion::from_quaternion(Quaternion::new(
        q[0], q[1], q[2], q[3],
    )))
}

/// `Exp(phi)`: the unit quaternion of the rotation vector `phi` (rad).
pub fn qexp(phi: &Vec3) -> Quat {
    from_na_quat(&UnitQuaternion::from_scaled_axis(na_vec(phi)))
}

/// `Log(q)`: the rotation vector (rad, angle in `[0, pi]`) of the unit quaternion `q`.
pub fn qlog(q: &Quat) -> Vec3 {
    na_quat(q).scaled_axis().into()
}

/// `C(q)`, the rotation matrix body -> navigation, of a unit quaternion.
pub fn to_dcm(q: &Quat) -> Mat3 {
    from_na_mat(na_quat(q).to_rotation_matrix().matrix())
}

/// The unit quaternion of a rotation matrix (nalgebra's `from_rotation_matrix`, which
/// divides by the largest of `4 w^2, 4 x^2, 4 y^2, 4 z^2`: Shepperd's method, no
/// cancellation near any angle). Scalar part >= 0.
pub fn from_dcm(c: &Mat3) -> Quat {
    let r = Rotation3::from_matrix_unchecked(na_mat(c));
    qnormalize(&from_na_quat(&UnitQuaternion::from_rotation_matrix(&r))).unwrap_or(IDENTITY_Q)
}

/// `(roll, pitch, yaw)` in rad, ZYX (`C = Rz(yaw) Ry(pitch) Rx(roll)`); pitch in
/// `[-pi/2, pi/2]`, roll and yaw in `(-pi, pi]`. At pitch = +-pi/2 only roll -+ yaw is
/// defined (gimbal lock); the split is then arbitrary but finite.
pub fn to_euler_zyx(q: &Quat) -> (f64, f64, f64) {
    na_quat(q).euler_angles()
}

/// `q = Rz(yaw) Ry(pitch) Rx(roll)` (rad), the inverse of [`to_euler_zyx`].
pub fn from_euler_zyx(roll: f64, pitch: f64, yaw: f64) -> Quat {
    from_na_quat(&UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

/// `C(q)' v`: a navigation-frame vector expressed in the body frame.
pub fn rotate_nav_to_body(q: &Quat, v: &Vec3) -> Vec3 {
    na_quat(q).inverse_transform_vector(&na_vec(v)).into()
}

/// `[v x]`.
pub fn skew(v: &Vec3) -> Mat3 {
    from_na_mat(&na_vec(v).cross_matrix())
}

/// `m v`.
pub fn mat_vec(m: &Mat3, v: &Vec3) -> Vec3 {
    (na_mat(m) * na_vec(v)).into()
}

/// `m' v`.
pub fn mat_t_vec(m: &Mat3, v: &Vec3) -> Vec3 {
    na_mat(m).tr_mul(&na_vec(v)).into()
}

/// `a b`.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    from_na_mat(&(na_mat(a) * na_mat(b)))
}

/// `a'`.
pub fn transpose(a: &Mat3) -> Mat3 {
    from_na_mat(&na_mat(a).transpose())
}

/// Determinant.
pub fn det(m: &Mat3) -> f64 {
    na_mat(m).determinant()
}

/// Inverse (nalgebra's `try_inverse`, the adjugate over the determinant at 3 x 3); `None`
/// when (relatively) singular, `|det| <= 1e-12 max|m_ij|^3`, or not finite.
pub fn inverse(m: &Mat3) -> Option<Mat3> {
    let a = na_mat(m);
    let d = a.determinant();
    if !d.is_finite() || d.abs() <= 1e-12 * a.amax().powi(3) {
        return None;
    }
    a.try_inverse().map(|i| from_na_mat(&i))
}

pub fn dot(a: &Vec3, b: &Vec3) -> f64 {
    na_vec(a).dot(&na_vec(b))
}

pub fn cross(a: &Vec3, b: &Vec3) -> Vec3 {
    na_vec(a).cross(&na_vec(b)).into()
}

pub fn norm(v: &Vec3) -> f64 {
    na_vec(v).norm()
}

pub fn add(a: &Vec3, b: &Vec3) -> Vec3 {
    (na_vec(a) + na_vec(b)).into()
}

pub fn sub(a: &Vec3, b: &Vec3) -> Vec3 {
    (na_vec(a) - na_vec(b)).into()
}

pub fn scale(a: &Vec3, k: f64) -> Vec3 {
    (na_vec(a) * k).into()
}

/// Every component finite.
pub fn is_finite(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    //! Against hand-written formulas (the Hamilton product, the sandwich `q v q*`, the
    //! closed-form DCM) and hand cases, on random quaternions from `sim::rng`.
    use super::*;
    use crate::sim::rng::Stream as Rng;

    /// Hamilton product written out (the reference of the convention).
    fn hamilton(a: &Quat, b: &Quat) -> Quat {
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    }

    fn uniform(r: &mut Rng, k: f64) -> f64 {
        k * (2.0 * r.uniform() - 1.0)
    }

    fn rand_quat(r: &mut Rng) -> Quat {
        let q = [0; 4].map(|_| uniform(r, 1.0));
        qnormalize(&q).unwrap()
    }

    fn rand_vec(r: &mut Rng, k: f64) -> Vec3 {
        [0; 3].map(|_| uniform(r, k))
    }

    fn same_rotation(a: &Quat, b: &Quat, tol: f64) {
        let d = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]).abs();
        assert!(1.0 - d < tol, "{a:?} vs {b:?}");
    }

    #[test]
    fn product_dcm_and_rotation_follow_the_convention() {
        let mut r = Rng::new(7, 0);
        for _ in 0..200 {
            let (a, b) = (rand_quat(&mut r), rand_quat(&mut r));
            let ab = qmul(&a, &b);
            let want = hamilton(&a, &b);
            for k in 0..4 {
                assert!((ab[k] - want[k]).abs() < 1e-15);
            }
            // C(q) v = q (x) [0, v] (x) q*, and C(a (x) b) = C(a) C(b).
            let v = rand_vec(&mut r, 3.0);
            let p = hamilton(&hamilton(&a, &[0.0, v[0], v[1], v[2]]), &qconj(&a));
            let mine = mat_vec(&to_dcm(&a), &v);
            let back = rotate_nav_to_body(&a, &mine);
            for k in 0..3 {
                assert!((p[k + 1] - mine[k]).abs() < 1e-13);
                assert!((back[k] - v[k]).abs() < 1e-13);
                assert!((mat_t_vec(&to_dcm(&a), &mine)[k] - v[k]).abs() < 1e-13);
            }
            let (cab, cacb) = (to_dcm(&ab), mat_mul(&to_dcm(&a), &to_dcm(&b)));
            for i in 0..3 {
                for j in 0..3 {
                    assert!((cab[i][j] - cacb[i][j]).abs() < 1e-14);
                    assert!((transpose(&cab)[j][i] - cab[i][j]).abs() == 0.0);
                }
            }
        }
    }

    #[test]
    fn exp_and_log_are_inverse_and_exact_at_small_angles() {
        let mut r = Rng::new(11, 0);
        for i in 0..200 {
            // Angles up to ~3 rad, and tiny ones on every tenth draw.
            let phi = rand_vec(&mut r, if i % 10 == 0 { 1e-7 } else { 1.7 });
            let q = qexp(&phi);
            let a = norm(&phi);
            let k = (0.5 * a).sin() / a;
            let want = [(0.5 * a).cos(), k * phi[0], k * phi[1], k * phi[2]];
            for c in 0..4 {
                assert!((q[c] - want[c]).abs() < 1e-15, "{q:?} vs {want:?}");
            }
            let back = qlog(&q);
            for c in 0..3 {
                assert!((back[c] - phi[c]).abs() < 1e-12 * a.max(1e-3));
            }
        }
        // Exp is a homomorphism along one axis; Log picks the short way (-q is the same
        // rotation).
        let (a, b) = (qexp(&[0.1, 0.2, -0.3]), qexp(&[0.2, 0.4, -0.6]));
        let aa = qmul(&a, &a);
        for k in 0..4 {
            assert!((aa[k] - b[k]).abs() < 1e-15);
        }
        let tiny = qexp(&[1e-6, 0.0, 0.0]);
        assert!((tiny[1] - 5e-7f64.sin()).abs() < 1e-22);
        let q = qexp(&[0.3, -0.2, 0.1]);
        let l = qlog(&[-q[0], -q[1], -q[2], -q[3]]);
        assert!((l[0] - 0.3).abs() < 1e-15 && (l[1] + 0.2).abs() < 1e-15);
    }

    #[test]
    fn dcm_round_trips_through_every_branch() {
        let mut r = Rng::new(13, 0);
        let mut qs: Vec<Quat> = (0..200).map(|_| rand_quat(&mut r)).collect();
        // Each branch of Shepperd's method: rotations by pi about x, y, z, and identity.
        qs.extend([
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]);
        qs.push(IDENTITY_Q);
        for q in qs {
            let [w, x, y, z] = q;
            // The closed form of C(q).
            #[rustfmt::skip]
            let want = [
                [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
                [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
                [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
            ];
            let c = to_dcm(&q);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((c[i][j] - want[i][j]).abs() < 1e-14);
                }
            }
            let back = from_dcm(&c);
            assert!(back[0] >= 0.0);
            same_rotation(&back, &q, 1e-14);
        }
    }

    #[test]
    fn euler_angles_round_trip_and_hand_cases() {
        let mut r = Rng::new(17, 0);
        for _ in 0..200 {
            let q = rand_quat(&mut r);
            let (roll, pitch, yaw) = to_euler_zyx(&q);
            let c = to_dcm(&q);
            assert!((roll - c[2][1].atan2(c[2][2])).abs() < 1e-12);
            assert!((pitch - (-c[2][0]).asin()).abs() < 1e-12);
            assert!((yaw - c[1][0].atan2(c[0][0])).abs() < 1e-12);
            let zyx = qmul(
                &qmul(&qexp(&[0.0, 0.0, yaw]), &qexp(&[0.0, pitch, 0.0])),
                &qexp(&[roll, 0.0, 0.0]),
            );
            same_rotation(&from_euler_zyx(roll, pitch, yaw), &q, 1e-14);
            same_rotation(&zyx, &q, 1e-14);
        }
        // Yaw 90 deg maps body x to North.
        let v = mat_vec(
            &to_dcm(&from_euler_zyx(0.0, 0.0, std::f64::consts::FRAC_PI_2)),
            &[1.0, 0.0, 0.0],
        );
        assert!(v[0].abs() < 1e-15 && (v[1] - 1.0).abs() < 1e-15 && v[2].abs() < 1e-15);
    }

    #[test]
    fn vectors_skew_normalise_and_inverse_hand_cases() {
        let (a, b) = ([0.3, -1.1, 2.0], [-0.7, 0.4, 1.5]);
        let want = [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ];
        let s = mat_vec(&skew(&a), &b);
        for k in 0..3 {
            assert!((s[k] - want[k]).abs() < 1e-15);
            assert!((cross(&a, &b)[k] - want[k]).abs() < 1e-15);
        }
        assert_eq!(dot(&a, &b), 0.3 * -0.7 + -1.1 * 0.4 + 2.0 * 1.5);
        assert_eq!(add(&a, &b), [0.3 - 0.7, -1.1 + 0.4, 3.5]);
        assert_eq!(sub(&a, &b), [0.3 + 0.7, -1.1 - 0.4, 0.5]);
        assert_eq!(scale(&a, 2.0), [0.6, -2.2, 4.0]);
        assert_eq!(norm(&[3.0, 4.0, 12.0]), 13.0);
        assert!(!is_finite(&[0.0, f64::INFINITY, 0.0]));
        assert!(qnormalize(&[0.0; 4]).is_none());
        assert!(qnormalize(&[f64::NAN, 0.0, 0.0, 1.0]).is_none());
        assert_eq!(qnormalize(&[-2.0, 0.0, 0.0, 0.0]), Some(IDENTITY_Q));
        assert_eq!(qrenormalize(&[-2.0, 0.0, 0.0, 0.0]), [-1.0, 0.0, 0.0, 0.0]);
        // An inverted pair is its own inverse; det 1; a singular matrix has none.
        let m = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(inverse(&m), Some(m));
        assert_eq!(det(&m), 1.0);
        assert!(inverse(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
        let g = [[2.0, 1.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 4.0]];
        let p = mat_mul(&g, &inverse(&g).unwrap());
        for i in 0..3 {
            for j in 0..3 {
                assert!((p[i][j] - I3[i][j]).abs() < 1e-15);
            }
        }
        assert!((det(&g) - 8.0).abs() < 1e-15);
    }
}
