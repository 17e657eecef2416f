//! The solution carried from the IMU centre to a sensor (camera, laser scanner) on the
//! same platform: the per-record hot loop of a scanner's full-rate SBET.
//!
//! A sensor frame `s` sits at `lever_arm_b` (IMU centre to the sensor's origin, body
//! axes) with `x_b = c_bs x_s` (the boresight). At the sensor, by the lever-arm geometry
//! of [`crate::geometry`]: position `r + C_en c_nb l` (exact, in ECEF), attitude
//! `c_ns = c_en(sensor)^T c_en(imu) c_nb c_bs` (the local-level frame at the sensor, which
//! differs from the IMU's by the lever arm over the Earth radius), velocity
//! `v_n + c_nb (omega_ib_b x l) - omega_in_n x (c_nb l)`, specific force and angular rate
//! turned into `s` (the lever arm's centripetal and tangential accelerations are not
//! added). docs/algorithms.md, "Products at a sensor".

use crate::attitude::{dcm_from_euler, euler_from_dcm};
use crate::geometry::{attitude_sd, point_frame, point_position, point_position_sd, point_velocity, Angles};
use crate::sbet::{ARCMIN_PER_RAD, SBET_FIELDS, SMRMSG_FIELDS};
use nalgebra::{Matrix3, Vector3};

/// Where a sensor sits on the platform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// IMU centre to the sensor's origin, body frame FRD (m).
    pub lever_arm_b: Vector3<f64>,
    /// Sensor axes to body axes (`x_b = c_bs x_s`).
    pub c_bs: Matrix3<f64>,
}

impl Mount {
    /// A mount from the lever arm (m) and the boresight's roll, pitch, yaw (ZYX, rad).
    pub fn new(lever_arm_b: Vector3<f64>, boresight_rpy: Vector3<f64>) -> Self {
        Self {
            lever_arm_b,
            c_bs: dcm_from_euler(&boresight_rpy),
        }
    }
}

/// One SBET record (wander angle 0: velocity north, east, down) at the sensor.
pub fn sbet_record_at_sensor(rec: &[f64; SBET_FIELDS], m: &Mount) -> [f64; SBET_FIELDS] {
    let (lat, lon, h) = (rec[1], rec[2], rec[3]);
    let c_nb = dcm_from_euler(&Vector3::new(rec[7], rec[8], rec[9]));
    let (lat_s, lon_s, h_s) = point_position(lat, lon, h, &c_nb, &m.lever_arm_b);
    let c_ns = point_frame(lat, lon, lat_s, lon_s) * c_nb * m.c_bs;
    let e = euler_from_dcm(&c_ns);
    let w_b = Vector3::new(rec[14], rec[15], rec[16]);
    let v_n = Vector3::new(rec[4], rec[5], rec[6]);
    let v = point_velocity(lat, h, &v_n, &c_nb, &w_b, &m.lever_arm_b).v_n;
    let c_sb = m.c_bs.transpose();
    let f_s = c_sb * Vector3::new(rec[11], rec[12], rec[13]);
    let w_s = c_sb * w_b;
    [
        rec[0], lat_s, lon_s, h_s, v.x, v.y, v.z, e.x, e.y, e.z, 0.0, f_s.x, f_s.y, f_s.z, w_s.x, w_s.y, w_s.z,
    ]
}

/// The smrmsg record `msg` (of the SBET record `rec` at its time) at the sensor: the
/// position's sigmas with the lever arm turned by the attitude's, the attitude's sigmas
/// those of the sensor frame's roll, pitch, heading ([`crate::geometry`]); the velocity's
/// sigmas as they are.
pub fn smrmsg_record_at_sensor(
    rec: &[f64; SBET_FIELDS],
    msg: &[f64; SMRMSG_FIELDS],
    m: &Mount,
) -> [f64; SMRMSG_FIELDS] {
    let euler = Vector3::new(rec[7], rec[8], rec[9]);
    let sd_euler = Vector3::new(msg[7], msg[8], msg[9]) / ARCMIN_PER_RAD;
    let sd_pos = point_position_sd(&euler, &Vector3::new(msg[1], msg[2], msg[3]), &sd_euler, &m.lever_arm_b);
    let c_nb = dcm_from_euler(&euler);
    let (lat_s, lon_s, _) = point_position(rec[1], rec[2], rec[3], &c_nb, &m.lever_arm_b);
    let turn = point_frame(rec[1], rec[2], lat_s, lon_s);
    let sd_att = attitude_sd(&turn, &euler, &sd_euler, &m.c_bs, Angles::RollPitchHeading) * ARCMIN_PER_RAD;
    let mut out = *msg;
    out[1..4].copy_from_slice(sd_pos.as_slice());
    out[7..10].copy_from_slice(sd_att.as_slice());
    out
}

/// Every record of an SBET (a flat slice of 17-field records) at the sensor, into `out`
/// (the same length).
///
/// # Panics
/// If the lengths differ or are not whole records.
pub fn sbet_at_sensor(records: &[f64], m: &Mount, out: &mut [f64]) {
    assert_eq!(records.len(), out.len(), "input and output lengths differ");
    assert_eq!(records.len() % SBET_FIELDS, 0, "not whole SBET records");
    for (r, o) in records.chunks_exact(SBET_FIELDS).zip(out.chunks_exact_mut(SBET_FIELDS)) {
        let rec: &[f64; SBET_FIELDS] = r.try_into().expect("a whole record");
        o.copy_from_slice(&sbet_record_at_sensor(rec, m));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::{c_en, ecef_to_geodetic, geodetic_to_ecef, omega_ie_n, radii};

    fn record() -> [f64; SBET_FIELDS] {
        let mut r = [0.0; SBET_FIELDS];
        r[0] = 345_600.0;
        (r[1], r[2], r[3]) = (48.2f64.to_radians(), 16.37f64.to_radians(), 480.0);
        (r[4], r[5], r[6]) = (30.0, 40.0, -1.0);
        (r[7], r[8], r[9]) = (0.3, -0.05, 2.0);
        (r[11], r[12], r[13]) = (0.5, 4.0, -9.0);
        (r[14], r[15], r[16]) = (0.01, -0.02, 0.09);
        r
    }

    #[test]
    fn zero_mount_is_the_identity() {
        let r = record();
        let out = sbet_record_at_sensor(&r, &Mount::new(Vector3::zeros(), Vector3::zeros()));
        for (a, b) in r.iter().zip(out.iter()) {
            assert!((a - b).abs() < 1e-12, "{a} {b}");
        }
    }

    #[test]
    fn position_equals_the_ecef_lever_arm() {
        // The sensor in ECEF: r_e + c_en c_nb l, against the record's geodetic position.
        let r = record();
        let l = Vector3::new(0.8, -0.3, 0.5);
        let m = Mount::new(l, Vector3::new(0.01, -0.02, 1.5));
        let out = sbet_record_at_sensor(&r, &m);
        let c_nb = dcm_from_euler(&Vector3::new(r[7], r[8], r[9]));
        let x = geodetic_to_ecef(r[1], r[2], r[3]) + c_en(r[1], r[2]) * c_nb * l;
        let (lat, lon, h) = ecef_to_geodetic(&x);
        assert!((lat - out[1]).abs() * 6.4e6 < 1e-6 && (lon - out[2]).abs() * 4.3e6 < 1e-6);
        assert!((h - out[3]).abs() < 1e-6);
        // Attitude: the sensor axes in ECEF are c_en(imu) c_nb c_bs wherever it sits.
        let c_es = c_en(r[1], r[2]) * c_nb * m.c_bs;
        let c_ns = dcm_from_euler(&Vector3::new(out[7], out[8], out[9]));
        assert!((c_en(out[1], out[2]) * c_ns - c_es).abs().max() < 1e-12);
    }

    #[test]
    fn velocity_adds_the_rotation_of_the_lever_arm() {
        // The body's rotation relative to the local-level frame: its rate in inertial
        // space minus the frame's (earth and transport rate), Groves 2013 eq. 14.112.
        let r = record();
        let l = Vector3::new(0.0, 0.0, 2.0);
        let out = sbet_record_at_sensor(&r, &Mount::new(l, Vector3::zeros()));
        let c_nb = dcm_from_euler(&Vector3::new(r[7], r[8], r[9]));
        let w = Vector3::new(r[14], r[15], r[16]);
        let (m, n) = radii(r[1]);
        let w_en = Vector3::new(r[5] / (n + r[3]), -r[4] / (m + r[3]), -r[5] * r[1].tan() / (n + r[3]));
        let w_in = omega_ie_n(r[1]) + w_en;
        let dv = c_nb * w.cross(&l) - w_in.cross(&(c_nb * l));
        for k in 0..3 {
            assert!((out[4 + k] - r[4 + k] - dv[k]).abs() < 1e-12);
        }
    }
}
