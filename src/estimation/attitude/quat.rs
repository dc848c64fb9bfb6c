//! Quaternion, rotation and small-vector helpers of the attitude filter (its own: the
//! estimator shares no code with the simulator that generates its truth).
//!
//! Convention (the project's): Hamilton product, scalar first `[w, x, y, z]`; a unit
//! quaternion `q` rotates body vectors into the navigation frame (ENU):
//! `v_n = C(q) v_b = q (x) [0, v_b] (x) q*`. Composition: `C(a (x) b) = C(a) C(b)`.
//!
//! - `Exp(phi) = [cos(|phi|/2), sin(|phi|/2) phi/|phi|]` (rotation vector `phi`, rad);
//!   `Log` is its inverse with the angle in `[0, pi]` (`q` and `-q` give the same vector).
//! - Euler angles ZYX: `C = Rz(yaw) Ry(pitch) Rx(roll)`, so `roll = atan2(C21, C22)`,
//!   `pitch = asin(-C20)`, `yaw = atan2(C10, C00)` (rad). With x forward, y left, z up
//!   and all angles zero, body x points East; yaw is counter-clockwise from East (the
//!   compass heading clockwise from North is `pi/2 - yaw`).
//! - `skew(v) = [v x]`, so `skew(a) b = a x b`.

/// 3-vector.
pub type Vec3 = [f64; 3];
/// 3x3 matrix, row major.
pub type Mat3 = [[f64; 3]; 3];
/// Quaternion `[w, x, y, z]`.
pub type Quat = [f64; 4];

pub const IDENTITY_Q: Quat = [1.0, 0.0, 0.0, 0.0];
pub const I3: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Hamilton product `a (x) b`.
pub fn qmul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Conjugate `q*` (the inverse of a unit quaternion).
pub fn qconj(q: &Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// `q / |q|` with a non-negative scalar part (the sign is a free choice; fixing it keeps
/// outputs continuous for consumers that difference them). `None` if `|q|` is 0 or not
/// finite.
pub fn qnormalize(q: &Quat) -> Option<Quat> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let s = if q[0] < 0.0 { -1.0 / n } else { 1.0 / n };
    Some([q[0] * s, q[1] * s, q[2] * s, q[3] * s])
}

/// `Exp(phi)`: the unit quaternion of the rotation vector `phi` (rad).
pub fn qexp(phi: &Vec3) -> Quat {
    let a2 = dot(phi, phi);
    let a = a2.sqrt();
    // sin(a/2)/a with its Taylor series near 0 (next term a^4/3840: < 1e-19 for a < 1e-4).
    let k = if a < 1e-4 {
        0.5 - a2 / 48.0
    } else {
        (0.5 * a).sin() / a
    };
    [(0.5 * a).cos(), k * phi[0], k * phi[1], k * phi[2]]
}

/// `Log(q)`: the rotation vector (rad, angle in `[0, pi]`) of the unit quaternion `q`.
pub fn qlog(q: &Quat) -> Vec3 {
    let (w, v) = if q[0] < 0.0 {
        (-q[0], [-q[1], -q[2], -q[3]])
    } else {
        (q[0], [q[1], q[2], q[3]])
    };
    let n = norm(&v);
    // angle / n = 2 atan2(n, w) / n; near n = 0: 2/w (1 - n^2 / (3 w^2)).
    let k = if n < 1e-8 {
        2.0 / w * (1.0 - n * n / (3.0 * w * w))
    } else {
        2.0 * n.atan2(w) / n
    };
    scale(&v, k)
}

/// `C(q)`, the rotation matrix body -> navigation, of a unit quaternion.
pub fn to_dcm(q: &Quat) -> Mat3 {
    let [w, x, y, z] = *q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The unit quaternion of a rotation matrix (Shepperd's method: divide by the largest of
/// `4 w^2, 4 x^2, 4 y^2, 4 z^2`, so no cancellation near any angle). Scalar part >= 0.
pub fn from_dcm(c: &Mat3) -> Quat {
    let tr = c[0][0] + c[1][1] + c[2][2];
    let q = if tr >= c[0][0].max(c[1][1]).max(c[2][2]) {
        let s = 2.0 * (1.0 + tr).sqrt(); // 4 w
        [
            0.25 * s,
            (c[2][1] - c[1][2]) / s,
            (c[0][2] - c[2][0]) / s,
            (c[1][0] - c[0][1]) / s,
        ]
    } else if c[0][0] >= c[1][1] && c[0][0] >= c[2][2] {
        let s = 2.0 * (1.0 + c[0][0] - c[1][1] - c[2][2]).sqrt(); // 4 x
        [
            (c[2][1] - c[1][2]) / s,
            0.25 * s,
            (c[0][1] + c[1][0]) / s,
            (c[0][2] + c[2][0]) / s,
        ]
    } else if c[1][1] >= c[2][2] {
        let s = 2.0 * (1.0 + c[1][1] - c[0][0] - c[2][2]).sqrt(); // 4 y
        [
            (c[0][2] - c[2][0]) / s,
            (c[0][1] + c[1][0]) / s,
            0.25 * s,
            (c[1][2] + c[2][1]) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + c[2][2] - c[0][0] - c[1][1]).sqrt(); // 4 z
        [
            (c[1][0] - c[0][1]) / s,
            (c[0][2] + c[2][0]) / s,
            (c[1][2] + c[2][1]) / s,
            0.25 * s,
        ]
    };
    qnormalize(&q).unwrap_or(IDENTITY_Q)
}

/// `(roll, pitch, yaw)` in rad, ZYX (`C = Rz(yaw) Ry(pitch) Rx(roll)`); pitch in
/// `[-pi/2, pi/2]`, roll and yaw in `(-pi, pi]`. At pitch = +-pi/2 only roll -+ yaw is
/// defined (gimbal lock); the split is then arbitrary but finite.
pub fn to_euler_zyx(q: &Quat) -> (f64, f64, f64) {
    let c = to_dcm(q);
    let roll = c[2][1].atan2(c[2][2]);
    let pitch = (-c[2][0]).clamp(-1.0, 1.0).asin();
    let yaw = c[1][0].atan2(c[0][0]);
    (roll, pitch, yaw)
}

/// `q = Rz(yaw) Ry(pitch) Rx(roll)` (rad), the inverse of [`to_euler_zyx`].
pub fn from_euler_zyx(roll: f64, pitch: f64, yaw: f64) -> Quat {
    let qz = qexp(&[0.0, 0.0, yaw]);
    let qy = qexp(&[0.0, pitch, 0.0]);
    let qx = qexp(&[roll, 0.0, 0.0]);
    qmul(&qmul(&qz, &qy), &qx)
}

/// `[v x]`.
#[rustfmt::skip]
pub fn skew(v: &Vec3) -> Mat3 {
    [
        [ 0.0,  -v[2],  v[1]],
        [ v[2],  0.0,  -v[0]],
        [-v[1],  v[0],  0.0 ],
    ]
}

pub fn mat_vec(m: &Mat3, v: &Vec3) -> Vec3 {
    [dot(&m[0], v), dot(&m[1], v), dot(&m[2], v)]
}

/// `m' v`.
pub fn mat_t_vec(m: &Mat3, v: &Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, cij) in row.iter_mut().enumerate() {
            *cij = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

pub fn transpose(a: &Mat3) -> Mat3 {
    let mut t = [[0.0; 3]; 3];
    for (i, row) in a.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            t[j][i] = *v;
        }
    }
    t
}

pub fn dot(a: &Vec3, b: &Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: &Vec3, b: &Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn norm(v: &Vec3) -> f64 {
    dot(v, v).sqrt()
}

pub fn add(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: &Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Every component finite.
pub fn is_finite(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    //! Checked against nalgebra's `UnitQuaternion` (an independent implementation, same
    //! Hamilton convention and `[w, i, j, k]` meaning) on seeded random quaternions.
    use super::*;
    use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};

    /// Deterministic uniform numbers in [-1, 1) (a plain LCG: only spread matters here).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
        fn quat(&mut self) -> Quat {
            qnormalize(&[self.next(), self.next(), self.next(), self.next()]).unwrap()
        }
        fn vec(&mut self, k: f64) -> Vec3 {
            [k * self.next(), k * self.next(), k * self.next()]
        }
    }

    fn na(q: &Quat) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
    }

    fn same_rotation(a: &Quat, b: &Quat, tol: f64) {
        let d = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]).abs();
        assert!(1.0 - d < tol, "{a:?} vs {b:?}");
    }

    #[test]
    fn product_and_rotation_match_nalgebra() {
        let mut r = Lcg(7);
        for _ in 0..200 {
            let (a, b) = (r.quat(), r.quat());
            let ab = qmul(&a, &b);
            let nab = na(&a) * na(&b);
            same_rotation(&ab, &[nab.w, nab.i, nab.j, nab.k], 1e-14);
            let v = r.vec(3.0);
            let mine = mat_vec(&to_dcm(&a), &v);
            let theirs = na(&a) * Vector3::new(v[0], v[1], v[2]);
            for k in 0..3 {
                assert!((mine[k] - theirs[k]).abs() < 1e-13);
            }
            let back = mat_t_vec(&to_dcm(&a), &mine);
            for k in 0..3 {
                assert!((back[k] - v[k]).abs() < 1e-13);
            }
        }
    }

    #[test]
    fn exp_and_log_match_nalgebra() {
        let mut r = Lcg(11);
        for i in 0..200 {
            // Angles up to ~3 rad, and tiny ones on every tenth draw.
            let phi = r.vec(if i % 10 == 0 { 1e-7 } else { 1.7 });
            let mine = qexp(&phi);
            let theirs = UnitQuaternion::from_scaled_axis(Vector3::new(phi[0], phi[1], phi[2]));
            same_rotation(&mine, &[theirs.w, theirs.i, theirs.j, theirs.k], 1e-15);
            let back = qlog(&mine);
            let nl = theirs.scaled_axis();
            for k in 0..3 {
                assert!((back[k] - phi[k]).abs() < 1e-12);
                assert!((back[k] - nl[k]).abs() < 1e-12);
            }
        }
        // Log picks the short way: -q is the same rotation.
        let q = qexp(&[0.3, -0.2, 0.1]);
        let l = qlog(&[-q[0], -q[1], -q[2], -q[3]]);
        assert!((l[0] - 0.3).abs() < 1e-15 && (l[1] + 0.2).abs() < 1e-15);
    }

    #[test]
    fn dcm_round_trips_and_matches_nalgebra() {
        let mut r = Lcg(13);
        let mut qs: Vec<Quat> = (0..200).map(|_| r.quat()).collect();
        // Each branch of Shepperd's method: rotations by pi about x, y, z, and identity.
        qs.extend([
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]);
        qs.push(IDENTITY_Q);
        for q in qs {
            let c = to_dcm(&q);
            let m = na(&q).to_rotation_matrix();
            for i in 0..3 {
                for j in 0..3 {
                    assert!((c[i][j] - m[(i, j)]).abs() < 1e-14);
                }
            }
            same_rotation(&from_dcm(&c), &q, 1e-14);
            let nm = Rotation3::from_matrix_unchecked(*m.matrix());
            let nq = UnitQuaternion::from_rotation_matrix(&nm);
            same_rotation(&from_dcm(&c), &[nq.w, nq.i, nq.j, nq.k], 1e-14);
        }
    }

    #[test]
    fn euler_matches_nalgebra_and_round_trips() {
        let mut r = Lcg(17);
        for _ in 0..200 {
            let q = r.quat();
            let (roll, pitch, yaw) = to_euler_zyx(&q);
            // nalgebra's euler_angles are (roll, pitch, yaw) of R = Rz(yaw) Ry(pitch) Rx(roll).
            let (nr, np, ny) = na(&q).euler_angles();
            assert!((roll - nr).abs() < 1e-12 && (pitch - np).abs() < 1e-12);
            assert!((yaw - ny).abs() < 1e-12);
            same_rotation(&from_euler_zyx(roll, pitch, yaw), &q, 1e-14);
            let nq = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            same_rotation(
                &from_euler_zyx(roll, pitch, yaw),
                &[nq.w, nq.i, nq.j, nq.k],
                1e-14,
            );
        }
        // Hand case: yaw 90 deg maps body x to North.
        let v = mat_vec(
            &to_dcm(&from_euler_zyx(0.0, 0.0, std::f64::consts::FRAC_PI_2)),
            &[1.0, 0.0, 0.0],
        );
        assert!(v[0].abs() < 1e-15 && (v[1] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn skew_is_the_cross_product() {
        let (a, b) = ([0.3, -1.1, 2.0], [-0.7, 0.4, 1.5]);
        let s = mat_vec(&skew(&a), &b);
        let c = Vector3::new(a[0], a[1], a[2]).cross(&Vector3::new(b[0], b[1], b[2]));
        for k in 0..3 {
            assert!((s[k] - c[k]).abs() < 1e-15);
            assert!((cross(&a, &b)[k] - c[k]).abs() < 1e-15);
        }
        assert!(qnormalize(&[0.0; 4]).is_none());
        assert!(qnormalize(&[f64::NAN, 0.0, 0.0, 1.0]).is_none());
    }
}
