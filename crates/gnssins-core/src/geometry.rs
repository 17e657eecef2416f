//! The lever-arm geometry, in one place: a point fixed on the body at `l_b` from the IMU
//! centre (body axes FRD) — a GNSS antenna, a camera, a laser scanner — and its position,
//! velocity, attitude and their sigmas from the IMU's. Used by the GNSS measurements, the
//! initial position from an antenna, the simulator's antenna, and the products at a
//! sensor (docs/algorithms.md, "Products at a sensor").
//!
//! * Position: `r_p = r + C_en c_nb l_b`, exactly in ECEF (Groves 2013, eq. 2.158 and
//!   Sec. 14.2.1 for the antenna).
//! * Velocity: `v_p = v_n + c_nb (omega_ib_b x l_b) - omega_in_n x (c_nb l_b)` (Groves 2013,
//!   eq. 14.112), with `omega_in_n` the earth rate and the transport rate at the IMU.
//! * Attitude: the local-level frame at the point differs from the IMU's by the lever arm
//!   over the earth radius: `c_n'b = c_en(p)^T c_en(imu) c_nb`.
//! * Sigmas: the position's from the IMU's and the lever arm turned by the attitude's
//!   sigma; an attitude `L c_nb(e) R`'s Euler or omega-phi-kappa angles' from the body's
//!   roll, pitch and heading sigmas, through their analytic derivatives (the diagonal: the
//!   solution files carry no correlations).

use crate::attitude::{dcm_from_euler, skew};
use crate::earth::{c_en, ecef_to_geodetic, geodetic_to_ecef, omega_en_n_from, omega_ie_n_from, radii_from_sin};
use nalgebra::{Matrix3, Vector3};

/// Latitude, longitude (rad) and ellipsoidal height (m) of the point at `l_b` on a body at
/// `(lat, lon, height)` with attitude `c_nb`.
pub fn point_position(lat: f64, lon: f64, height: f64, c_nb: &Matrix3<f64>, l_b: &Vector3<f64>) -> (f64, f64, f64) {
    let r_e = geodetic_to_ecef(lat, lon, height) + c_en(lat, lon) * (c_nb * l_b);
    ecef_to_geodetic(&r_e)
}

/// The point's velocity and the terms its linearization needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointVelocity {
    /// The point's velocity, NED at the IMU (m/s).
    pub v_n: Vector3<f64>,
    /// `omega_in_n` at the IMU (rad/s).
    pub omega_in_n: Vector3<f64>,
    /// The lever arm in NED, `c_nb l_b` (m).
    pub l_n: Vector3<f64>,
    /// The body rotation's part, `c_nb (omega_ib_b x l_b)` (m/s).
    pub rotation_n: Vector3<f64>,
}

/// The velocity of the point at `l_b` on a body at latitude `lat`, height `height`, with
/// velocity `v_n`, attitude `c_nb` and angular rate `omega_ib_b`.
pub fn point_velocity(
    lat: f64,
    height: f64,
    v_n: &Vector3<f64>,
    c_nb: &Matrix3<f64>,
    omega_ib_b: &Vector3<f64>,
    l_b: &Vector3<f64>,
) -> PointVelocity {
    let (sl, cl) = lat.sin_cos();
    let (m, n) = radii_from_sin(sl);
    let w_in = omega_ie_n_from(sl, cl) + omega_en_n_from(v_n, m + height, n + height, sl / cl);
    let l_n = c_nb * l_b;
    let rot_n = c_nb * omega_ib_b.cross(l_b);
    PointVelocity {
        v_n: v_n + rot_n - w_in.cross(&l_n),
        omega_in_n: w_in,
        l_n,
        rotation_n: rot_n,
    }
}

/// The turn from the local-level frame at `(lat, lon)` to the one at the point
/// `(lat_p, lon_p)`: `c_en(p)^T c_en`.
pub fn point_frame(lat: f64, lon: f64, lat_p: f64, lon_p: f64) -> Matrix3<f64> {
    c_en(lat_p, lon_p).transpose() * c_en(lat, lon)
}

/// Derivatives of `c_nb` with respect to roll, pitch and heading (ZYX):
/// `c = Rz(h) Ry(p) Rx(r)`, `dc/dr = c [x]`, `dc/dp = Rz(h) [y] Ry(p) Rx(r)`,
/// `dc/dh = [z] c` (`[a]` the cross-product matrix of the unit axis `a`).
pub fn dcm_euler_derivatives(euler: &Vector3<f64>) -> [Matrix3<f64>; 3] {
    let c = dcm_from_euler(euler);
    let rz = dcm_from_euler(&Vector3::new(0.0, 0.0, euler.z));
    let ryx = dcm_from_euler(&Vector3::new(euler.x, euler.y, 0.0));
    [
        c * skew(&Vector3::x()),
        rz * skew(&Vector3::y()) * ryx,
        skew(&Vector3::z()) * c,
    ]
}

/// Sigma north, east, down (m) of the point at `l_b`: the IMU's `sd_ned` and the lever arm
/// turned by the roll, pitch, heading sigmas `sd_euler` at `euler` (rad).
pub fn point_position_sd(
    euler: &Vector3<f64>,
    sd_ned: &Vector3<f64>,
    sd_euler: &Vector3<f64>,
    l_b: &Vector3<f64>,
) -> Vector3<f64> {
    let d = dcm_euler_derivatives(euler);
    let mut var = sd_ned.component_mul(sd_ned);
    for (dj, s) in d.iter().zip(sd_euler.iter()) {
        let col = dj * l_b * *s;
        var += col.component_mul(&col);
    }
    var.map(f64::sqrt)
}

/// The angles an attitude is given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Angles {
    /// Roll, pitch, heading of `C = Rz(h) Ry(p) Rx(r)`.
    RollPitchHeading,
    /// Omega, phi, kappa of `C = Rx(omega) Ry(phi) Rz(kappa)` (photogrammetry).
    OmegaPhiKappa,
}

/// The derivatives of the angles of `c` (as [`Angles`]) with respect to its elements, as
/// the linear map `dC -> d(angles)`.
fn angle_differential(c: &Matrix3<f64>, angles: Angles, dc: &Matrix3<f64>) -> Vector3<f64> {
    match angles {
        Angles::RollPitchHeading => {
            let (c21, c22, c20, c00, c10) = (c[(2, 1)], c[(2, 2)], c[(2, 0)], c[(0, 0)], c[(1, 0)]);
            Vector3::new(
                (c22 * dc[(2, 1)] - c21 * dc[(2, 2)]) / (c21 * c21 + c22 * c22),
                -dc[(2, 0)] / (1.0 - c20 * c20).sqrt(),
                (c00 * dc[(1, 0)] - c10 * dc[(0, 0)]) / (c00 * c00 + c10 * c10),
            )
        }
        Angles::OmegaPhiKappa => {
            let (r12, r22, r02, r01, r00) = (c[(1, 2)], c[(2, 2)], c[(0, 2)], c[(0, 1)], c[(0, 0)]);
            Vector3::new(
                (r12 * dc[(2, 2)] - r22 * dc[(1, 2)]) / (r12 * r12 + r22 * r22),
                dc[(0, 2)] / (1.0 - r02 * r02).sqrt(),
                (r01 * dc[(0, 0)] - r00 * dc[(0, 1)]) / (r01 * r01 + r00 * r00),
            )
        }
    }
}

/// Sigmas (rad) of the angles of `C = left c_nb(euler) right` from the body's roll, pitch,
/// heading sigmas `sd_euler` (independent): `sd_k^2 = sum_j (d angle_k / d e_j)^2 sd_j^2`.
/// NaN where the angles are singular (pitch or phi at +-90 deg).
pub fn attitude_sd(
    left: &Matrix3<f64>,
    euler: &Vector3<f64>,
    sd_euler: &Vector3<f64>,
    right: &Matrix3<f64>,
    angles: Angles,
) -> Vector3<f64> {
    let c = left * dcm_from_euler(euler) * right;
    let d = dcm_euler_derivatives(euler);
    let mut var = Vector3::zeros();
    for (dj, s) in d.iter().zip(sd_euler.iter()) {
        let da = angle_differential(&c, angles, &(left * dj * right)) * *s;
        var += da.component_mul(&da);
    }
    var.map(f64::sqrt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::euler_from_dcm;

    fn opk(c: &Matrix3<f64>) -> Vector3<f64> {
        Vector3::new(
            (-c[(1, 2)]).atan2(c[(2, 2)]),
            c[(0, 2)].asin(),
            (-c[(0, 1)]).atan2(c[(0, 0)]),
        )
    }

    fn wrap(d: f64) -> f64 {
        (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    }

    #[test]
    fn the_derivatives_of_c_nb_are_its_numerical_ones() {
        let e = Vector3::new(0.3, -0.2, 2.5);
        let d = dcm_euler_derivatives(&e);
        for j in 0..3 {
            let mut ep = e;
            ep[j] += 1e-7;
            let num = (dcm_from_euler(&ep) - dcm_from_euler(&e)) / 1e-7;
            assert!((num - d[j]).norm() < 1e-6, "{j}: {num} {}", d[j]);
        }
    }

    #[test]
    fn sigmas_of_both_angle_kinds_match_central_differences() {
        let left = dcm_from_euler(&Vector3::new(0.01, -0.4, 1.2));
        let right = dcm_from_euler(&Vector3::new(1.5, 0.2, -0.7));
        let e = Vector3::new(0.05, -0.03, 4.0);
        let sd = Vector3::new(2e-5, 3e-5, 8e-5);
        for (angles, f) in [
            (
                Angles::RollPitchHeading,
                euler_from_dcm as fn(&Matrix3<f64>) -> Vector3<f64>,
            ),
            (Angles::OmegaPhiKappa, opk),
        ] {
            let a = attitude_sd(&left, &e, &sd, &right, angles);
            let mut var = Vector3::<f64>::zeros();
            for j in 0..3 {
                let h = 1e-6;
                let (mut ep, mut em) = (e, e);
                ep[j] += h;
                em[j] -= h;
                let fp = f(&(left * dcm_from_euler(&ep) * right));
                let fm = f(&(left * dcm_from_euler(&em) * right));
                let der = Vector3::from_fn(|k, _| wrap(fp[k] - fm[k]) / (2.0 * h));
                var += (der * sd[j]).component_mul(&(der * sd[j]));
            }
            let num = var.map(f64::sqrt);
            assert!((a - num).norm() < 1e-9 * sd.norm().max(1.0), "{angles:?}: {a} {num}");
        }
    }

    #[test]
    fn the_position_sigma_adds_the_turned_lever_arm() {
        // Level, heading north: a heading sigma moves a lever arm 2 m forward sideways
        // (east) by 2 m x sd; a roll sigma moves a lever arm 1 m down sideways too.
        let sd = point_position_sd(
            &Vector3::zeros(),
            &Vector3::new(0.01, 0.01, 0.02),
            &Vector3::new(0.0, 0.0, 1e-3),
            &Vector3::new(2.0, 0.0, 0.0),
        );
        assert!(
            (sd - Vector3::new(0.01, 0.01f64.hypot(2e-3), 0.02)).norm() < 1e-15,
            "{sd}"
        );
        let sd = point_position_sd(
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Vector3::new(1e-3, 0.0, 0.0),
            &Vector3::new(0.0, 0.0, 1.0),
        );
        assert!((sd - Vector3::new(0.0, 1e-3, 0.0)).norm() < 1e-15, "{sd}");
    }

    #[test]
    fn a_point_above_the_imu_is_higher_by_its_lever_arm_exactly() {
        let (lat, lon, h) = point_position(0.84, 0.28, 480.0, &Matrix3::identity(), &Vector3::new(0.0, 0.0, -1.5));
        assert!((lat - 0.84).abs() < 1e-15 && (lon - 0.28).abs() < 1e-15 && (h - 481.5).abs() < 1e-9);
        // A body that does not turn in inertial space turns against the earth: the point
        // then moves by the earth rate's term alone.
        let v = point_velocity(
            0.84,
            480.0,
            &Vector3::zeros(),
            &Matrix3::identity(),
            &Vector3::zeros(),
            &Vector3::x(),
        );
        assert!((v.v_n - (-v.omega_in_n.cross(&Vector3::x()))).norm() < 1e-18);
    }
}
