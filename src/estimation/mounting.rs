//! Mounting of each gyro on the board: a 3x3 matrix `M_i` whose rows are the gyro's
//! sensing axes expressed in the body frame, so that a gyro reads `y_i = M_i omega` for a
//! body rate `omega` (`docs/MODELS.md`, "First level"). The identity is an
//! aligned gyro; `diag(-1, -1, 1)` is one turned over about z (an inverted pair).
//!
//! A mounting may be any well-conditioned matrix (skewed triads are allowed); the body
//! rate seen by one gyro is `M_i^-1 y_i`.

pub use super::math::{det, inverse, Mat3, I3 as IDENTITY};

/// `m v`.
pub fn mul_vec(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    super::math::mat_vec(m, &v)
}

/// Mounting from roll, pitch, yaw in degrees: the gyro frame is the body frame rotated by
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`, so its sensing axes in body coordinates are the
/// columns of `R` and `M = R'`.
pub fn from_rpy_deg(rpy: [f64; 3]) -> Mat3 {
    let [r, p, y] = rpy.map(f64::to_radians);
    super::math::from_na_mat(
        &nalgebra::Rotation3::from_euler_angles(r, p, y)
            .matrix()
            .transpose(),
    )
}

/// Checks that a mounting is finite and well conditioned (each row a unit-length sensing
/// axis within 1e-3, |det| > 1e-3).
pub fn check(m: &Mat3) -> Result<(), String> {
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err("mounting has a non-finite entry".into());
    }
    for (i, row) in m.iter().enumerate() {
        let n = super::math::norm(row);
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
