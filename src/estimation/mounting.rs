//! Mounting of each gyro on the board: a 3x3 matrix `M_i` whose rows are the gyro's
//! sensing axes expressed in the body frame, so that a gyro reads `y_i = M_i omega` for a
//! body rate `omega` (`docs/MODELS.md`, "First level"). The identity is an
//! aligned gyro; `diag(-1, -1, 1)` is one turned over about z (an inverted pair).
//!
//! A mounting may be any well-conditioned matrix (skewed triads are allowed); the body
//! rate seen by one gyro is `M_i^-1 y_i`.

/// Row-major 3x3 matrix.
pub type Mat3 = [[f64; 3]; 3];

/// The aligned mounting.
pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `m v`.
pub fn mul_vec(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// Determinant.
pub fn det(m: &Mat3) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// Inverse by the adjugate; `None` when singular.
pub fn inverse(m: &Mat3) -> Option<Mat3> {
    let d = det(m);
    if !d.is_finite() || d.abs() < 1e-12 {
        return None;
    }
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    #[rustfmt::skip]
    let adj = [
        [ c(1, 1, 2, 2), -c(0, 1, 2, 2),  c(0, 1, 1, 2)],
        [-c(1, 0, 2, 2),  c(0, 0, 2, 2), -c(0, 0, 1, 2)],
        [ c(1, 0, 2, 1), -c(0, 0, 2, 1),  c(0, 0, 1, 1)],
    ];
    let mut out = [[0.0; 3]; 3];
    for r in 0..3 {
        for k in 0..3 {
            out[r][k] = adj[r][k] / d;
        }
    }
    Some(out)
}

/// Mounting from roll, pitch, yaw in degrees: the gyro frame is the body frame rotated by
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`, so its sensing axes in body coordinates are the
/// columns of `R` and `M = R'`.
pub fn from_rpy_deg(rpy: [f64; 3]) -> Mat3 {
    let [r, p, y] = rpy.map(f64::to_radians);
    let (sr, cr) = r.sin_cos();
    let (sp, cp) = p.sin_cos();
    let (sy, cy) = y.sin_cos();
    #[rustfmt::skip]
    let rot = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp,     cp * sr,                cp * cr],
    ];
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = rot[j][i];
        }
    }
    m
}

/// Checks that a mounting is finite and well conditioned (each row a unit-length sensing
/// axis within 1e-3, |det| > 1e-3).
pub fn check(m: &Mat3) -> Result<(), String> {
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err("mounting has a non-finite entry".into());
    }
    for (i, row) in m.iter().enumerate() {
        let n = (row[0] * row[0] + row[1] * row[1] + row[2] * row[2]).sqrt();
        if (n - 1.0).abs() > 1e-3 {
            return Err(format!(
                "row {i} (a sensing axis) has length {n}, expected 1"
            ));
        }
    }
    let d = det(m);
    if d.abs() < 1e-3 {
        return Err(format!("mounting is singular (det = {d})"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_of_inverted_pair_is_itself() {
        let m = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(inverse(&m), Some(m));
        assert!(check(&m).is_ok());
    }

    #[test]
    fn rpy_yaw_90_maps_body_y_onto_gyro_x() {
        let m = from_rpy_deg([0.0, 0.0, 90.0]);
        let y = mul_vec(&m, [0.0, 1.0, 0.0]);
        assert!((y[0] - 1.0).abs() < 1e-12 && y[1].abs() < 1e-12 && y[2].abs() < 1e-12);
        let inv = inverse(&m).unwrap();
        let back = mul_vec(&inv, y);
        assert!((back[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn singular_and_unnormalised_rejected() {
        assert!(check(&[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_err());
        assert!(check(&[[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).is_err());
        assert!(check(&[[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).is_err());
    }
}
