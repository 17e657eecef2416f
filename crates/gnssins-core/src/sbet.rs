//! Record layouts of the Applanix SBET trajectory file and its smrmsg error file
//! (DESIGN.md, "Files"); the writing itself is the caller's (this crate does no I/O).
//!
//! * SBET: 17 little-endian float64 per IMU epoch — time (GPS s), latitude, longitude
//!   (rad), ellipsoidal height (m), velocity x y z (m/s) in the wander-azimuth frame,
//!   roll, pitch, platform heading, wander angle (rad), body specific force x y z (m/s^2),
//!   body angular rate x y z (rad/s). gnssins navigates in the north-pointing NED frame,
//!   so the wander angle is 0 and x y z are north, east, down; heading is the true
//!   heading; body axes are forward, right, down. The specific force and rate are the IMU's
//!   own, compensated with the estimated errors.
//! * smrmsg: 10 little-endian float64 per record — time (GPS s), standard deviation of
//!   the position north, east, down (m), of the velocity north, east, down (m/s), of
//!   roll, pitch, heading (arc minutes, the unit POSPac uses).

use crate::attitude::euler_from_quat;
use crate::error_model::{POS, VEL};
use crate::filter::SolutionSample;

/// Values per SBET record.
pub const SBET_FIELDS: usize = 17;
/// Values per smrmsg record.
pub const SMRMSG_FIELDS: usize = 10;
/// Arc minutes per radian.
pub const ARCMIN_PER_RAD: f64 = 60.0 * 180.0 / std::f64::consts::PI;

/// The SBET record of one epoch.
pub fn sbet_record(s: &SolutionSample<'_>) -> [f64; SBET_FIELDS] {
    let st = s.state;
    let e = euler_from_quat(&st.q_nb);
    let (f, w) = (s.specific_force_b, s.angular_rate_b);
    [
        st.time, st.lat, st.lon, st.height, st.v_n.x, st.v_n.y, st.v_n.z, e.x, e.y, e.z, 0.0, f.x, f.y, f.z, w.x, w.y,
        w.z,
    ]
}

/// The smrmsg record of one epoch.
pub fn smrmsg_record(s: &SolutionSample<'_>) -> [f64; SMRMSG_FIELDS] {
    let sd = s.sd;
    let a = s.sd_euler * ARCMIN_PER_RAD;
    [
        s.state.time,
        sd[POS],
        sd[POS + 1],
        sd[POS + 2],
        sd[VEL],
        sd[VEL + 1],
        sd[VEL + 2],
        a.x,
        a.y,
        a.z,
    ]
}

/// Indices of the IMU epochs that get an smrmsg record: the first, and then the first
/// epoch of every later `interval_s` slot counted from the first epoch's time (every
/// epoch when `interval_s <= 0`).
pub fn smrmsg_epochs(times: impl Iterator<Item = f64>, interval_s: f64) -> Vec<usize> {
    let mut out = Vec::new();
    let mut t0 = None;
    let mut last_slot = -1.0;
    for (k, t) in times.enumerate() {
        let start = *t0.get_or_insert(t);
        if !(interval_s > 0.0) {
            out.push(k);
            continue;
        }
        let slot = ((t - start) / interval_s + 1e-9).floor();
        if slot > last_slot {
            out.push(k);
            last_slot = slot;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::quat_from_euler;
    use crate::filter::MAX_STATES;
    use crate::mechanization::NavState;
    use nalgebra::Vector3;

    #[test]
    fn records_hold_the_documented_fields() {
        let state = NavState {
            time: 1.5,
            lat: 0.8,
            lon: 0.2,
            height: 300.0,
            v_n: Vector3::new(1.0, 2.0, 3.0),
            q_nb: quat_from_euler(&Vector3::new(0.01, -0.02, 2.0)),
        };
        let mut sd = [0.0; MAX_STATES];
        for (i, v) in sd.iter_mut().enumerate() {
            *v = i as f64 + 1.0;
        }
        let sd_euler = Vector3::new(1.0, 2.0, 3.0) / ARCMIN_PER_RAD;
        let s = SolutionSample {
            index: 0,
            state: &state,
            specific_force_b: Vector3::new(0.1, 0.2, -9.8),
            angular_rate_b: Vector3::new(1e-3, 2e-3, 3e-3),
            sd: &sd,
            sd_euler: &sd_euler,
        };
        let r = sbet_record(&s);
        assert_eq!(&r[0..7], &[1.5, 0.8, 0.2, 300.0, 1.0, 2.0, 3.0]);
        for (a, b) in r[7..10].iter().zip([0.01, -0.02, 2.0]) {
            assert!((a - b).abs() < 1e-12);
        }
        assert_eq!(&r[10..], &[0.0, 0.1, 0.2, -9.8, 1e-3, 2e-3, 3e-3]);
        let m = smrmsg_record(&s);
        assert_eq!(&m[0..7], &[1.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        for (a, b) in m[7..].iter().zip([1.0, 2.0, 3.0]) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn smrmsg_epochs_take_the_first_of_every_slot() {
        let t = (0..=2500).map(|k| 100.0 + k as f64 * 0.001);
        let e = smrmsg_epochs(t, 1.0);
        assert_eq!(e, vec![0, 1000, 2000]);
        assert_eq!(smrmsg_epochs([0.0, 0.5, 1.0].into_iter(), 0.0), vec![0, 1, 2]);
    }
}
