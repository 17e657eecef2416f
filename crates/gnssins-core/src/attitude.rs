//! Attitude parameterisations: quaternion, direction cosine matrix (DCM), ZYX Euler
//! angles (roll, pitch, heading) and rotation vector.
//!
//! `c_nb` maps body-frame vectors into NED: `x_n = c_nb * x_b`. The Euler angles follow
//! the aerospace ZYX sequence, `c_nb = R_z(heading) * R_y(pitch) * R_x(roll)`
//! (Groves Ch. 2).
//!
//! # References
//! * Groves (2013), Ch. 2 (attitude representations).
//! * Savage, *Strapdown Analytics*, 2nd ed. (2007), Vol. 1 (rotation vector).

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// Below this cosine of pitch (about 1e-4 urad from +-90 deg) roll and heading are not
/// separable; [`euler_from_dcm`] then puts the whole rotation about the vertical into
/// heading and returns zero roll.
pub const GIMBAL_LOCK_COS_PITCH: f64 = 1e-12;

/// Below this rotation angle (rad) [`quat_from_rotation_vector`] and
/// [`rotation_vector_from_quat`] use their Taylor series; the first neglected terms are
/// of order `angle^6 / 46080`, < 1e-17 at this angle.
pub const SMALL_ANGLE_RAD: f64 = 1e-2;

/// Skew-symmetric (cross-product) matrix: `skew(a) * b == a.cross(&b)`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// DCM `c_nb` from ZYX Euler angles `euler = [roll, pitch, heading]` (rad).
pub fn dcm_from_euler(euler: &Vector3<f64>) -> Matrix3<f64> {
    let (sr, cr) = euler.x.sin_cos();
    let (sp, cp) = euler.y.sin_cos();
    let (sh, ch) = euler.z.sin_cos();
    Matrix3::new(
        cp * ch,
        -cr * sh + sr * sp * ch,
        sr * sh + cr * sp * ch,
        cp * sh,
        cr * ch + sr * sp * sh,
        -sr * ch + cr * sp * sh,
        -sp,
        sr * cp,
        cr * cp,
    )
}

/// Wraps a heading (rad) into `[0, 2 pi)`.
#[inline]
pub fn wrap_heading(heading: f64) -> f64 {
    use std::f64::consts::TAU;
    // Within one turn either side (every atan2 result) rem_euclid is this, without fmod.
    let h = if (0.0..TAU).contains(&heading) {
        heading
    } else if (-TAU..0.0).contains(&heading) {
        heading + TAU
    } else {
        heading.rem_euclid(TAU)
    };
    // Both may return exactly TAU for tiny negative inputs.
    if h >= TAU {
        0.0
    } else {
        h
    }
}

/// ZYX Euler angles `[roll, pitch, heading]` (rad) of `c_nb`; roll in `(-pi, pi]`, pitch
/// in `[-pi/2, pi/2]`, heading in `[0, 2 pi)`.
///
/// Pitch is taken from `atan2` of the third row, which stays accurate near +-90 deg where
/// `asin` loses half the digits. At gimbal lock (`cos(pitch) < GIMBAL_LOCK_COS_PITCH`)
/// roll is set to zero and the rotation about the vertical goes into heading, so that
/// `dcm_from_euler(euler_from_dcm(c))` still reproduces `c`.
pub fn euler_from_dcm(c_nb: &Matrix3<f64>) -> Vector3<f64> {
    // The elements are at most 1 in size: no overflow for hypot to guard against.
    let cos_pitch = (c_nb[(2, 1)] * c_nb[(2, 1)] + c_nb[(2, 2)] * c_nb[(2, 2)]).sqrt();
    let pitch = (-c_nb[(2, 0)]).atan2(cos_pitch);
    if cos_pitch < GIMBAL_LOCK_COS_PITCH {
        // c_nb = R_z(h) R_y(+-pi/2) R_x(r) depends on h -+ r only; with r = 0 the
        // elements (0,1) = -sin(h) and (1,1) = cos(h).
        let heading = (-c_nb[(0, 1)]).atan2(c_nb[(1, 1)]);
        return Vector3::new(0.0, pitch, wrap_heading(heading));
    }
    let roll = c_nb[(2, 1)].atan2(c_nb[(2, 2)]);
    let heading = c_nb[(1, 0)].atan2(c_nb[(0, 0)]);
    Vector3::new(roll, pitch, wrap_heading(heading))
}

/// Quaternion `q_nb` from ZYX Euler angles `[roll, pitch, heading]` (rad).
pub fn quat_from_euler(euler: &Vector3<f64>) -> UnitQuaternion<f64> {
    let (sr, cr) = (0.5 * euler.x).sin_cos();
    let (sp, cp) = (0.5 * euler.y).sin_cos();
    let (sh, ch) = (0.5 * euler.z).sin_cos();
    let q = Quaternion::new(
        cr * cp * ch + sr * sp * sh,
        sr * cp * ch - cr * sp * sh,
        cr * sp * ch + sr * cp * sh,
        cr * cp * sh - sr * sp * ch,
    );
    UnitQuaternion::new_normalize(q)
}

/// ZYX Euler angles `[roll, pitch, heading]` (rad) of the quaternion `q_nb`.
pub fn euler_from_quat(q_nb: &UnitQuaternion<f64>) -> Vector3<f64> {
    euler_from_dcm(&dcm_from_quat(q_nb))
}

/// DCM `c_nb` of the quaternion `q_nb`.
#[inline]
pub fn dcm_from_quat(q_nb: &UnitQuaternion<f64>) -> Matrix3<f64> {
    q_nb.to_rotation_matrix().into_inner()
}

/// Quaternion of an orthonormal DCM.
pub fn quat_from_dcm(c_nb: &Matrix3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_matrix(c_nb)
}

/// Quaternion of the rotation vector `phi` (rad): rotation by `|phi|` about `phi / |phi|`
/// (Savage 2007). Series below [`SMALL_ANGLE_RAD`], so that the hot
/// mechanization loop calls no trigonometry for the per-sample rotations.
#[inline]
pub fn quat_from_rotation_vector(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let a2 = phi.norm_squared();
    let (w, s) = if a2 < SMALL_ANGLE_RAD * SMALL_ANGLE_RAD {
        // cos(a/2) and sin(a/2)/a to fourth order in a.
        (1.0 - a2 / 8.0 + a2 * a2 / 384.0, 0.5 - a2 / 48.0 + a2 * a2 / 3840.0)
    } else {
        let a = a2.sqrt();
        let (sh, ch) = (0.5 * a).sin_cos();
        (ch, sh / a)
    };
    UnitQuaternion::new_unchecked(Quaternion::new(w, s * phi.x, s * phi.y, s * phi.z))
}

/// Rotation vector (rad) of a unit quaternion, angle in `[0, pi]`.
pub fn rotation_vector_from_quat(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    // Use the representative with a non-negative scalar part: angle <= pi.
    let (w, v) = if q.w < 0.0 { (-q.w, -q.imag()) } else { (q.w, q.imag()) };
    let s2 = v.norm_squared();
    if s2 < 0.25 * SMALL_ANGLE_RAD * SMALL_ANGLE_RAD {
        // Small angle without trigonometry: with s = sin(angle/2) = |v|,
        // angle / s = 2 asin(s) / s = 2 + s^2/3 + 3 s^4/20 + O(s^6).
        return v * (2.0 + s2 / 3.0 + 0.15 * s2 * s2);
    }
    let s = s2.sqrt();
    let angle = 2.0 * s.atan2(w);
    if angle < SMALL_ANGLE_RAD {
        // angle / sin(angle/2) to fourth order, with sin(angle/2) = s:
        // x / sin(x) = 1 + x^2/6 + 7 x^4/360 + O(x^6), x = angle / 2.
        let a2 = angle * angle;
        v * (2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0)
    } else {
        v * (angle / s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn euler_strategy() -> impl Strategy<Value = Vector3<f64>> {
        (-PI..PI, -FRAC_PI_2 + 1e-3..FRAC_PI_2 - 1e-3, 0.0..std::f64::consts::TAU)
            .prop_map(|(r, p, h)| Vector3::new(r, p, h))
    }

    /// Rotation vectors with angles from 1e-12 rad to just below pi.
    fn rotation_vector_strategy() -> impl Strategy<Value = Vector3<f64>> {
        (-1.8..1.8f64, -1.8..1.8f64, -1.8..1.8f64, -12.0..0.0f64)
            .prop_map(|(x, y, z, e)| Vector3::new(x, y, z) * 10f64.powf(e))
    }

    #[test]
    fn heading_rotation_points_nose_east() {
        let c = dcm_from_euler(&Vector3::new(0.0, 0.0, FRAC_PI_2));
        let nose_n = c * Vector3::x();
        assert!((nose_n - Vector3::y()).norm() < 1e-15);
    }

    #[test]
    fn positive_pitch_raises_the_nose() {
        let c = dcm_from_euler(&Vector3::new(0.0, 0.3, 0.0));
        let nose_n = c * Vector3::x();
        assert!(nose_n.z < 0.0, "nose must point up (negative down)");
    }

    #[test]
    fn positive_roll_lowers_the_right_wing() {
        let c = dcm_from_euler(&Vector3::new(0.3, 0.0, 0.0));
        let right_n = c * Vector3::y();
        assert!(right_n.z > 0.0);
    }

    #[test]
    fn gimbal_lock_round_trips_the_dcm() {
        for &p in &[FRAC_PI_2, -FRAC_PI_2] {
            for &(r, h) in &[(0.4, 1.0), (-2.0, 5.0), (0.0, 0.0)] {
                let c = dcm_from_euler(&Vector3::new(r, p, h));
                let e = euler_from_dcm(&c);
                assert_eq!(e.x, 0.0);
                assert!((e.y - p).abs() < 1e-7);
                let c2 = dcm_from_euler(&e);
                assert!((c2 - c).norm() < 1e-12, "{c} vs {c2}");
            }
        }
    }

    #[test]
    fn wrap_heading_range() {
        assert_eq!(wrap_heading(-1e-300), 0.0);
        assert!((wrap_heading(-0.5) - (std::f64::consts::TAU - 0.5)).abs() < 1e-15);
        assert!((wrap_heading(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn euler_dcm_round_trip(e in euler_strategy()) {
            let c = dcm_from_euler(&e);
            let e2 = euler_from_dcm(&c);
            let mut dh = (e2.z - e.z).abs();
            dh = dh.min(std::f64::consts::TAU - dh);
            prop_assert!((e2.x - e.x).abs() < 1e-9 && (e2.y - e.y).abs() < 1e-12 && dh < 1e-9);
        }

        #[test]
        fn dcm_is_orthonormal(e in euler_strategy()) {
            let c = dcm_from_euler(&e);
            prop_assert!((c * c.transpose() - Matrix3::identity()).norm() < 1e-14);
            prop_assert!((c.determinant() - 1.0).abs() < 1e-14);
        }

        #[test]
        fn quaternion_matches_dcm(e in euler_strategy()) {
            let q = quat_from_euler(&e);
            prop_assert!((dcm_from_quat(&q) - dcm_from_euler(&e)).norm() < 1e-14);
            let q2 = quat_from_dcm(&dcm_from_euler(&e));
            prop_assert!(q.angle_to(&q2) < 1e-12);
            prop_assert!((euler_from_quat(&q) - euler_from_dcm(&dcm_from_euler(&e))).norm() < 1e-9);
        }

        #[test]
        fn near_vertical_pitch_round_trips_the_dcm(
            r in -PI..PI, h in 0.0..std::f64::consts::TAU, d in -14.0..-2.0f64, up in any::<bool>()
        ) {
            let p = if up { FRAC_PI_2 - 10f64.powf(d) } else { -FRAC_PI_2 + 10f64.powf(d) };
            let c = dcm_from_euler(&Vector3::new(r, p, h));
            let c2 = dcm_from_euler(&euler_from_dcm(&c));
            prop_assert!((c2 - c).norm() < 1e-9);
        }

        #[test]
        fn rotation_vector_round_trip(v in rotation_vector_strategy()) {
            let q = quat_from_rotation_vector(&v);
            prop_assert!((q.norm() - 1.0).abs() < 1e-15);
            let v2 = rotation_vector_from_quat(&q);
            prop_assert!((v2 - v).norm() <= 1e-14 * (1.0 + v.norm()));
            let reference = UnitQuaternion::from_scaled_axis(v);
            prop_assert!(q.angle_to(&reference) < 1e-14);
        }

        #[test]
        fn dcm_composition_rule(a in euler_strategy(), b in euler_strategy()) {
            // c_ab * c_bc = c_ac, checked through quaternions and DCMs.
            let (qa, qb) = (quat_from_euler(&a), quat_from_euler(&b));
            let c = dcm_from_quat(&(qa * qb));
            prop_assert!((c - dcm_from_euler(&a) * dcm_from_euler(&b)).norm() < 1e-14);
        }
    }
}
