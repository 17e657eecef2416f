//! Each measurement's `H` against a numerical derivative: perturb the true state by a
//! small error `dx`, and `z(perturbed) - z(true)` must equal `H dx`.

use super::*;
use crate::attitude::quat_from_euler;
use crate::earth::radii;
use crate::mechanization::NavState;
use nalgebra::{SVector, UnitQuaternion, Vector3};

const N: usize = 15;
const DRIFT: usize = 12;

fn truth() -> NavState {
    NavState {
        time: 10.0,
        lat: 0.84,
        lon: 0.28,
        height: 480.0,
        v_n: Vector3::new(35.0, -30.0, 1.5),
        q_nb: quat_from_euler(&Vector3::new(0.35, -0.08, 2.4)),
    }
}

fn perturb(s: &NavState, dx: &SVector<f64, N>) -> NavState {
    let (m, n) = radii(s.lat);
    NavState {
        lat: s.lat + dx[0] / (m + s.height),
        lon: s.lon + dx[1] / ((n + s.height) * s.lat.cos()),
        height: s.height - dx[2],
        v_n: s.v_n + Vector3::new(dx[3], dx[4], dx[5]),
        q_nb: UnitQuaternion::from_scaled_axis(-Vector3::new(dx[6], dx[7], dx[8])) * s.q_nb,
        ..*s
    }
}

fn dx() -> SVector<f64, N> {
    let mut d = SVector::<f64, N>::zeros();
    d.fixed_rows_mut::<9>(0)
        .copy_from_slice(&[0.03, -0.02, 0.05, 0.01, -0.004, 0.002, 2e-5, -1e-5, 3e-5]);
    d.fixed_rows_mut::<3>(DRIFT).copy_from_slice(&[1e-7, -2e-7, 3e-7]);
    d
}

fn check<const M: usize>(z0: SVector<f64, M>, z1: SVector<f64, M>, h: nalgebra::SMatrix<f64, M, N>, tol: f64) {
    let predicted = h * dx();
    let actual = z1 - z0;
    assert!((predicted - actual).norm() < tol, "H dx = {predicted}, actual {actual}");
}

#[test]
fn gnss_position_h_matches_numerical_derivative() {
    let s = truth();
    let lever = Vector3::new(0.8, -0.3, -1.7);
    let e = GnssPosition {
        time: s.time,
        lat: s.lat + 1e-7,
        lon: s.lon - 2e-7,
        height: s.height + 1.0,
        sd_neu: Vector3::new(0.02, 0.02, 0.04),
        cov_ne_ed_dn: Vector3::zeros(),
    };
    let m0 = gnss_position::linearize::<N>(&s, &lever, &e, None);
    let m1 = gnss_position::linearize::<N>(&perturb(&s, &dx()), &lever, &e, None);
    check(m0.z, m1.z, m0.h, 1e-6);
    assert_eq!(m0.r[(2, 2)], 0.04 * 0.04);
}

#[test]
fn gnss_position_of_the_truth_is_the_lever_arm_away() {
    // A measurement taken at the true antenna gives z = 0.
    let s = truth();
    let lever = Vector3::new(0.8, -0.3, -1.7);
    let r_e = crate::earth::geodetic_to_ecef(s.lat, s.lon, s.height)
        + crate::earth::c_en(s.lat, s.lon) * (crate::attitude::dcm_from_quat(&s.q_nb) * lever);
    let (lat, lon, height) = crate::earth::ecef_to_geodetic(&r_e);
    let e = GnssPosition {
        time: s.time,
        lat,
        lon,
        height,
        sd_neu: Vector3::repeat(0.01),
        cov_ne_ed_dn: Vector3::zeros(),
    };
    let m = gnss_position::linearize::<N>(&s, &lever, &e, None);
    assert!(m.z.norm() < 1e-6, "{}", m.z);
}

#[test]
fn gnss_velocity_h_matches_numerical_derivative() {
    let s = truth();
    let lever = Vector3::new(0.8, -0.3, -1.7);
    let w = Vector3::new(0.1, -0.2, 0.3);
    let e = GnssVelocity {
        time: s.time,
        v_n: Vector3::new(35.0, -30.0, 1.0),
        sd_ned: Vector3::repeat(0.05),
    };
    let m0 = gnss_velocity::linearize::<N>(&s, &lever, &w, &e, None);
    let mut d = dx();
    // Velocity's position sensitivity is neglected by design: perturb the rest only.
    d.fixed_rows_mut::<3>(0).fill(0.0);
    let m1 = gnss_velocity::linearize::<N>(&perturb(&s, &d), &lever, &w, &e, None);
    let predicted = m0.h * d;
    assert!((predicted - (m1.z - m0.z)).norm() < 1e-7);
}

#[test]
fn lever_arm_columns_match_a_changed_lever_arm() {
    // The lever-arm state is what the estimate misses, dl = l_true - l_est: the model at
    // l_est minus the model at l_true must be H_l dl, for position and velocity.
    const L: usize = 9;
    let s = truth();
    let l_est = Vector3::new(0.8, -0.3, -1.7);
    let dl = Vector3::new(0.04, -0.03, 0.05);
    let l_true = l_est + dl;
    let w = Vector3::new(0.1, -0.2, 0.3);
    let p = GnssPosition {
        time: s.time,
        lat: s.lat,
        lon: s.lon,
        height: s.height,
        sd_neu: Vector3::repeat(0.01),
        cov_ne_ed_dn: Vector3::zeros(),
    };
    let v = GnssVelocity {
        time: s.time,
        v_n: s.v_n,
        sd_ned: Vector3::repeat(0.05),
    };
    let p_est = gnss_position::linearize::<12>(&s, &l_est, &p, Some(L));
    let p_true = gnss_position::linearize::<12>(&s, &l_true, &p, Some(L));
    let h = p_est.h.fixed_columns::<3>(L) * dl;
    assert!(
        (h - (p_est.z - p_true.z)).norm() < 1e-9,
        "{h} vs {}",
        p_est.z - p_true.z
    );
    let v_est = gnss_velocity::linearize::<12>(&s, &l_est, &w, &v, Some(L));
    let v_true = gnss_velocity::linearize::<12>(&s, &l_true, &w, &v, Some(L));
    let h = v_est.h.fixed_columns::<3>(L) * dl;
    assert!(
        (h - (v_est.z - v_true.z)).norm() < 1e-12,
        "{h} vs {}",
        v_est.z - v_true.z
    );
    // Without the block the columns stay zero.
    let none = gnss_position::linearize::<12>(&s, &l_est, &p, None);
    assert_eq!(none.h.fixed_columns::<3>(L).norm(), 0.0);
}

#[test]
fn zupt_and_zaru_h_match_numerical_derivative() {
    let mut s = truth();
    s.v_n = Vector3::new(1e-3, -2e-3, 5e-4);
    let m0 = zupt::linearize::<N>(&s, 0.001);
    let m1 = zupt::linearize::<N>(&perturb(&s, &dx()), 0.001);
    check(m0.z, m1.z, m0.h, 1e-12);
    // ZARU: the measured rate contains the remaining drift, the attitude error changes
    // the predicted earth rate.
    let w_true = crate::attitude::dcm_from_quat(&s.q_nb).transpose() * crate::earth::omega_ie_n(s.lat);
    let d = dx();
    let drift = Vector3::new(d[DRIFT], d[DRIFT + 1], d[DRIFT + 2]);
    let m0 = zaru::linearize::<N>(&s, &w_true, Vector3::repeat(1e-6), Some(DRIFT));
    assert!(m0.z.norm() < 1e-18);
    let mut d_pos = d;
    d_pos.fixed_rows_mut::<3>(0).fill(0.0); // latitude enters only through omega_ie
    let m1 = zaru::linearize::<N>(
        &perturb(&s, &d_pos),
        &(w_true + drift),
        Vector3::repeat(1e-6),
        Some(DRIFT),
    );
    let predicted = m0.h * d_pos;
    assert!(
        (predicted - (m1.z - m0.z)).norm() < 1e-12,
        "{predicted} vs {}",
        m1.z - m0.z
    );
}

#[test]
fn gnss_position_covariance_carries_the_correlations() {
    let s = truth();
    let mut e = GnssPosition {
        time: s.time,
        lat: s.lat,
        lon: s.lon,
        height: s.height,
        sd_neu: Vector3::new(0.02, 0.03, 0.04),
        cov_ne_ed_dn: Vector3::new(1e-4, -2e-4, 3e-4),
    };
    let r = gnss_position::linearize::<N>(&s, &Vector3::zeros(), &e, None).r;
    let expected = nalgebra::Matrix3::new(4e-4, 1e-4, 3e-4, 1e-4, 9e-4, -2e-4, 3e-4, -2e-4, 16e-4);
    assert!((r - expected).abs().max() < 1e-18, "{r}");
    assert!(crate::filter::validate_gnss(&[e]).is_ok());
    // Correlation above 1 between north and east: refused.
    e.cov_ne_ed_dn.x = 7e-4;
    let err = crate::filter::validate_gnss(&[e]).unwrap_err().to_string();
    assert!(err.contains("not positive definite"), "{err}");
}

#[test]
fn heading_h_matches_numerical_derivative() {
    let s = truth();
    let e = heading::Heading {
        time: s.time,
        heading: 2.4 - std::f64::consts::TAU + 1e-3,
        sd: 0.002,
    };
    let m0 = heading::linearize::<N>(&s, &e);
    // Wrapped: the measurement one turn away is 1 mrad off, not 2 pi.
    assert!((m0.z[0] + 1e-3).abs() < 1e-9, "{}", m0.z[0]);
    let m1 = heading::linearize::<N>(&perturb(&s, &dx()), &e);
    check(m0.z, m1.z, m0.h, 1e-9);
}

#[test]
fn nhc_h_matches_numerical_derivative() {
    let s = truth();
    let cfg = nhc::NhcConfig {
        sd_mps: nalgebra::Vector2::new(0.1, 0.1),
        angle_sd_rad: nalgebra::Vector2::new(0.01, 0.02),
        interval_s: 0.2,
        min_speed_mps: 1.0,
        point_b: Vector3::new(-1.2, 0.1, 0.4),
        dynamics_rad_per_mps2: nalgebra::Vector2::zeros(),
    };
    let w = Vector3::new(0.02, -0.01, 0.3);
    let a = Vector3::new(0.8, -1.5, 0.1);
    let m0 = nhc::linearize::<N>(&s, &w, &a, &cfg);
    let m1 = nhc::linearize::<N>(&perturb(&s, &dx()), &w, &a, &cfg);
    check(m0.z, m1.z, m0.h, 1e-6);
    // In a turn the constrained point's sideways velocity is the IMU's plus omega x l.
    let at_imu = nhc::linearize::<N>(
        &s,
        &w,
        &a,
        &nhc::NhcConfig {
            point_b: Vector3::zeros(),
            ..cfg
        },
    );
    let rot = w.cross(&cfg.point_b);
    assert!((m0.z - at_imu.z - nalgebra::Vector2::new(rot.y, rot.z)).norm() < 1e-12);
    // Slip and suspension pitch: the expected sideways and vertical velocities are the
    // forward velocity times the coefficient times the lateral and along-track
    // acceleration, all in the body frame; the Jacobian stays that of the plain constraint.
    let k = nalgebra::Vector2::new(-0.004, 0.006);
    let dynamic = nhc::linearize::<N>(
        &s,
        &w,
        &a,
        &nhc::NhcConfig {
            dynamics_rad_per_mps2: k,
            ..cfg
        },
    );
    let c_bn = crate::attitude::dcm_from_quat(&s.q_nb).transpose();
    let (v_b, a_b) = (c_bn * s.v_n + rot, c_bn * a);
    let want = nalgebra::Vector2::new(k.x * v_b.x * a_b.y, k.y * v_b.x * a_b.x);
    assert!(want.norm() > 1e-3, "the case must exercise the terms: {want}");
    assert!((m0.z - dynamic.z - want).norm() < 1e-12);
    assert_eq!(m0.h, dynamic.h);
    // The noise grows with the speed: sd^2 + (|v| angle)^2 per axis.
    let v = s.v_n.norm();
    for (k, a) in [0.01, 0.02].into_iter().enumerate() {
        let want = 0.1f64.powi(2) + (v * a).powi(2);
        assert!((m0.r[(k, k)] - want).abs() < 1e-15, "axis {k}");
    }
}

#[test]
fn baro_h_matches_numerical_derivative_and_its_bias() {
    let s = truth();
    let e = baro::BaroHeight {
        time: s.time,
        height: s.height + 30.0,
        sd: 0.5,
    };
    // The bias state at index 12 (the drift's place in this N): z moves by -x_b.
    let m0 = baro::linearize::<N>(&s, 29.0, &e, Some(DRIFT));
    let m1 = baro::linearize::<N>(&perturb(&s, &dx()), 29.0, &e, Some(DRIFT));
    let mut d_no_bias = dx();
    d_no_bias.fixed_rows_mut::<3>(DRIFT).fill(0.0);
    let predicted = (m0.h * d_no_bias)[0];
    assert!((m1.z[0] - m0.z[0] - predicted).abs() < 1e-9);
    assert_eq!(m0.z[0], -1.0);
    // The bias estimate raised by x_b (the state's truth minus estimate) moves z by -x_b.
    let m2 = baro::linearize::<N>(&s, 29.0 - 0.7, &e, Some(DRIFT));
    assert!((m2.z[0] - m0.z[0] - m0.h[(0, DRIFT)] * 0.7).abs() < 1e-12);
    assert_eq!(m0.r[(0, 0)], 0.25);
}
