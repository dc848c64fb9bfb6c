//! Initial attitude from two vector observations (TRIAD, Black 1964), gravity first.
//!
//! Body triad from the accelerometer `a` (reads +g up) and the calibrated field `m`, the
//! navigation triad from their references `r_a = [0, 0, g]`, `r_m` (ENU):
//!
//! ```text
//! t1 = a/|a|,  t2 = (a x m)/|a x m|,  t3 = t1 x t2      (body: t_b; nav: same with r_a, r_m)
//! C(q) = [t1_n t2_n t3_n] [t1_b t2_b t3_b]'
//! ```
//!
//! Gravity is matched exactly (roll and pitch come from the accelerometer alone); the field
//! only fixes the rotation about the vertical, i.e. yaw, with declination through `r_m`.
//! Rejected when the measured field is within [`TRIAD_MIN_ANGLE_DEG`] of the vertical
//! (no horizontal component: yaw unobservable). Tilt only, from gravity (yaw = 0):
//! `roll = atan2(a_y, a_z)`, `pitch = atan2(-a_x, sqrt(a_y^2 + a_z^2))`, since
//! `a = C' [0, 0, g] = g [-sin(pitch), cos(pitch) sin(roll), cos(pitch) cos(roll)]`.

use super::settings::{AttitudeError, TRIAD_MIN_ANGLE_DEG};
use crate::estimation::math::{self, Mat3, Quat, Vec3};
use crate::estimation::units::DEG;

fn unit(v: &Vec3, what: &'static str) -> Result<Vec3, AttitudeError> {
    let n = math::norm(v);
    if math::is_finite(v) && n > 0.0 && n.is_finite() {
        Ok(math::scale(v, 1.0 / n))
    } else {
        Err(AttitudeError::InvalidVector { what, value: *v })
    }
}

/// Columns `t1, t2, t3` of the triad of `(a, m)` (both unit), as a matrix.
fn frame(a: &Vec3, m: &Vec3) -> Result<Mat3, AttitudeError> {
    let c = math::cross(a, m);
    let s = math::norm(&c);
    let angle_deg = s.atan2(math::dot(a, m)) / DEG;
    if s < (TRIAD_MIN_ANGLE_DEG * DEG).sin() {
        return Err(AttitudeError::DegenerateTriad {
            angle_deg,
            min_deg: TRIAD_MIN_ANGLE_DEG,
        });
    }
    let t2 = math::scale(&c, 1.0 / s);
    let t3 = math::cross(a, &t2);
    Ok([
        [a[0], t2[0], t3[0]],
        [a[1], t2[1], t3[1]],
        [a[2], t2[2], t3[2]],
    ])
}

/// TRIAD attitude (body -> ENU) from body readings `accel` (m/s^2) and `mag` (calibrated,
/// uT) and their navigation-frame references.
pub fn triad(accel: &Vec3, mag: &Vec3, r_a: &Vec3, r_m: &Vec3) -> Result<Quat, AttitudeError> {
    let tb = frame(&unit(accel, "accel")?, &unit(mag, "mag")?)?;
    let tn = frame(
        &unit(r_a, "reference gravity")?,
        &unit(r_m, "reference field")?,
    )?;
    Ok(math::from_dcm(&math::mat_mul(&tn, &math::transpose(&tb))))
}

/// Roll and pitch from gravity alone, yaw 0.
pub fn tilt_only(accel: &Vec3) -> Result<Quat, AttitudeError> {
    let a = unit(accel, "accel")?;
    let roll = a[1].atan2(a[2]);
    let pitch = (-a[0]).atan2((a[1] * a[1] + a[2] * a[2]).sqrt());
    Ok(math::from_euler_zyx(roll, pitch, 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(f: f64, dip_deg: f64, decl_deg: f64) -> Vec3 {
        let (i, d) = (dip_deg * DEG, decl_deg * DEG);
        [f * i.cos() * d.sin(), f * i.cos() * d.cos(), -f * i.sin()]
    }

    #[test]
    fn recovers_known_attitudes_including_pitch_near_vertical() {
        let r_a = [0.0, 0.0, 9.81];
        for (decl, dip) in [(0.0, 60.0), (12.5, -35.0), (-40.0, 80.0)] {
            let r_m = field(48.0, dip, decl);
            for &(r, p, y) in &[
                (0.0, 0.0, 0.0),
                (10.0, -20.0, 135.0),
                (-170.0, 45.0, -60.0),
                (30.0, 89.9, 10.0),
                (5.0, -89.99, -179.0),
            ] {
                let q = math::from_euler_zyx(r * DEG, p * DEG, y * DEG);
                let c = math::to_dcm(&q);
                let a = math::mat_t_vec(&c, &r_a);
                let m = math::mat_t_vec(&c, &r_m);
                let est = triad(&a, &m, &r_a, &r_m).unwrap();
                let dot: f64 = (0..4).map(|k| est[k] * q[k]).sum();
                // Angle between the two attitudes, 2 acos(|q_1 . q_2|), below 1e-6 rad.
                assert!(
                    2.0 * dot.abs().min(1.0).acos() < 1e-6,
                    "{r} {p} {y}: {est:?} vs {q:?}"
                );
            }
        }
    }

    #[test]
    fn a_field_along_gravity_is_rejected_cleanly() {
        let r_a = [0.0, 0.0, 9.81];
        let r_m = field(50.0, 60.0, 0.0);
        // Measured field 2 deg from the vertical.
        let m = field(50.0, -88.0, 0.0);
        let e = triad(&r_a, &m, &r_a, &r_m).unwrap_err();
        match e {
            AttitudeError::DegenerateTriad { angle_deg, .. } => {
                assert!((angle_deg - 2.0).abs() < 1e-9, "{angle_deg}")
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            triad(&[0.0; 3], &m, &r_a, &r_m),
            Err(AttitudeError::InvalidVector { what: "accel", .. })
        ));
        assert!(matches!(
            triad(&r_a, &[f64::NAN, 0.0, 1.0], &r_a, &r_m),
            Err(AttitudeError::InvalidVector { what: "mag", .. })
        ));
    }

    #[test]
    fn tilt_only_matches_hand_angles() {
        let q = math::from_euler_zyx(20.0 * DEG, -35.0 * DEG, 70.0 * DEG);
        let a = math::mat_t_vec(&math::to_dcm(&q), &[0.0, 0.0, 9.81]);
        let (r, p, y) = math::to_euler_zyx(&tilt_only(&a).unwrap());
        assert!((r - 20.0 * DEG).abs() < 1e-12 && (p + 35.0 * DEG).abs() < 1e-12);
        assert!(y.abs() < 1e-12);
    }
}
