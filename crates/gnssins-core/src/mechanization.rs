//! Strapdown navigation equations in the local-level NED frame with geodetic position
//! (the reference paper's eq. 1a-1c), from IMU increments, forward and backward in time.
//!
//! One step from epoch `k-1` to `k` (Groves 2013, Ch. 5, with the increment
//! formulation of Savage 2007 and Shin 2001, Ch. 2):
//!
//! 1. **Increments.** Two-sample coning and sculling corrections and the velocity
//!    rotation compensation, from the current and the preceding sample:
//!    `phi = dtheta_k + 1/12 dtheta_{k-1} x dtheta_k` and
//!    `dv = dv_k + 1/2 dtheta_k x dv_k + 1/12 (dtheta_{k-1} x dv_k + dv_{k-1} x dtheta_k)`.
//! 2. **Velocity** (paper eq. 1b):
//!    `v_k = v_{k-1} + (I - 1/2 [zeta x]) c_nb(k-1) dv + (g_n - (2 omega_ie_n + omega_en_n) x v_n) dt`,
//!    where `zeta = (omega_ie_n + omega_en_n) dt` is the rotation of the n frame over the
//!    interval; gravity, Coriolis and `zeta` are taken at the interval's midpoint,
//!    extrapolated from the two preceding epochs.
//! 3. **Position** (paper eq. 1c): trapezoidal integration of `lat' = v_N / (M + h)`,
//!    `lon' = v_E / ((N + h) cos lat)`, `h' = -v_D` with the mean of the old and the new
//!    velocity.
//! 4. **Attitude** (paper eq. 1a): `q_nb(k) = q(-zeta) * q_nb(k-1) * q(phi)`.
//!
//! The order matters: the velocity update needs the attitude at the start of the
//! interval, the position update the new velocity. The **backward** step (epoch `k` to
//! `k-1`) inverts the same equations in the reverse order — attitude first, then
//! velocity, then position — with the same compensated increments, so that a record run
//! backward from the true final state returns to the true initial state.

use crate::attitude::quat_from_rotation_vector;
use crate::earth::{normal_gravity_from_sin, omega_en_n_from, omega_ie_n_from, radii_from_sin};
use crate::imu::ImuSample;
use crate::CoreError;
use nalgebra::{UnitQuaternion, Vector3};

/// Largest allowed difference between the initial state's time and the IMU epoch it
/// starts from (s).
pub const INITIAL_TIME_TOLERANCE_S: f64 = 1e-6;

/// Navigation state: geodetic position, NED velocity, attitude.
/// The default is all zeros with the identity attitude.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavState {
    /// GPS time (s).
    pub time: f64,
    /// Geodetic latitude (rad).
    pub lat: f64,
    /// Longitude (rad).
    pub lon: f64,
    /// Ellipsoidal height (m).
    pub height: f64,
    /// Velocity relative to the earth, resolved in NED (m/s).
    pub v_n: Vector3<f64>,
    /// Attitude: rotation from body (FRD) to NED.
    pub q_nb: UnitQuaternion<f64>,
}

/// Direction of time in which a record is processed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the first epoch to the last.
    Forward,
    /// From the last epoch to the first (reverse processing).
    Backward,
}

/// Coning- and sculling-compensated increments of one sample interval, in the body
/// frame at the start of the interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompensatedIncrement {
    /// Rotation vector of the body frame over the interval (rad).
    pub phi_b: Vector3<f64>,
    /// Specific-force velocity increment with rotation and sculling compensation (m/s).
    pub dv_b: Vector3<f64>,
    /// Interval length (s).
    pub dt: f64,
}

/// Two-sample coning and sculling compensation of `cur`, with `prev` the sample before
/// it (Shin 2001, Ch. 2; Savage 2007, attitude and velocity algorithms).
#[inline]
pub fn compensate(prev: &ImuSample, cur: &ImuSample) -> CompensatedIncrement {
    let (dth, dv) = (&cur.dtheta_b, &cur.dv_b);
    let coning = prev.dtheta_b.cross(dth) / 12.0;
    let rotation = 0.5 * dth.cross(dv);
    let sculling = (prev.dtheta_b.cross(dv) + prev.dv_b.cross(dth)) / 12.0;
    CompensatedIncrement {
        phi_b: dth + coning,
        dv_b: dv + rotation + sculling,
        dt: cur.time - prev.time,
    }
}

/// Earth-model quantities at one point: everything the velocity and position updates use.
struct LocalFrame {
    omega_ie_n: Vector3<f64>,
    omega_en_n: Vector3<f64>,
    gravity_n: Vector3<f64>,
    m_h: f64,
    n_h_cos_lat: f64,
}

#[inline]
fn local_frame(lat: f64, height: f64, v_n: &Vector3<f64>) -> LocalFrame {
    let (sin_lat, cos_lat) = lat.sin_cos();
    let (m, n) = radii_from_sin(sin_lat);
    let (m_h, n_h) = (m + height, n + height);
    LocalFrame {
        omega_ie_n: omega_ie_n_from(sin_lat, cos_lat),
        omega_en_n: omega_en_n_from(v_n, m_h, n_h, sin_lat / cos_lat),
        gravity_n: Vector3::new(0.0, 0.0, normal_gravity_from_sin(sin_lat, height)),
        m_h,
        n_h_cos_lat: n_h * cos_lat,
    }
}

/// Latitude, height and velocity half an interval of length `dt` beyond `state` in the
/// direction of processing, extrapolated linearly from `state` and the epoch processed
/// before it (`older`); without `older`, `state` itself.
#[inline]
fn midpoint(state: &NavState, older: Option<&NavState>, dt: f64) -> (f64, f64, Vector3<f64>) {
    match older {
        Some(o) if state.time != o.time => {
            let span = (state.time - o.time).abs();
            let a = 0.5 * dt / span;
            (
                state.lat + a * (state.lat - o.lat),
                state.height + a * (state.height - o.height),
                state.v_n + a * (state.v_n - o.v_n),
            )
        }
        _ => (state.lat, state.height, state.v_n),
    }
}

/// Advances `state` (at the start of the interval of `inc`) to the end of that interval.
/// `older` is the state one epoch before `state`, for the midpoint extrapolation.
#[inline]
pub fn step_forward(state: &NavState, older: Option<&NavState>, inc: &CompensatedIncrement) -> NavState {
    let dt = inc.dt;
    let (lat_m, h_m, v_m) = midpoint(state, older, dt);
    let f = local_frame(lat_m, h_m, &v_m);
    let zeta = (f.omega_ie_n + f.omega_en_n) * dt;

    let dv_sf = state.q_nb * inc.dv_b;
    let dv_sf_n = dv_sf - 0.5 * zeta.cross(&dv_sf);
    let coriolis = (2.0 * f.omega_ie_n + f.omega_en_n).cross(&v_m);
    let v_n = state.v_n + dv_sf_n + (f.gravity_n - coriolis) * dt;

    let v_avg = 0.5 * (state.v_n + v_n);
    let q = quat_from_rotation_vector(&-zeta) * state.q_nb * quat_from_rotation_vector(&inc.phi_b);
    NavState {
        time: state.time + dt,
        lat: state.lat + v_avg.x / f.m_h * dt,
        lon: state.lon + v_avg.y / f.n_h_cos_lat * dt,
        height: state.height - v_avg.z * dt,
        v_n,
        q_nb: UnitQuaternion::new_normalize(q.into_inner()),
    }
}

/// Takes `state` (at the end of the interval of `inc`) back to the start of that
/// interval: the exact inverse of [`step_forward`] up to the midpoint extrapolation.
/// `older` is the state one epoch after `state` (processed before it).
#[inline]
pub fn step_backward(state: &NavState, older: Option<&NavState>, inc: &CompensatedIncrement) -> NavState {
    let dt = inc.dt;
    let (lat_m, h_m, v_m) = midpoint(state, older, dt);
    let f = local_frame(lat_m, h_m, &v_m);
    let zeta = (f.omega_ie_n + f.omega_en_n) * dt;

    let q = quat_from_rotation_vector(&zeta) * state.q_nb * quat_from_rotation_vector(&-inc.phi_b);
    let q_nb = UnitQuaternion::new_normalize(q.into_inner());

    let dv_sf = q_nb * inc.dv_b;
    let dv_sf_n = dv_sf - 0.5 * zeta.cross(&dv_sf);
    let coriolis = (2.0 * f.omega_ie_n + f.omega_en_n).cross(&v_m);
    let v_n = state.v_n - dv_sf_n - (f.gravity_n - coriolis) * dt;

    let v_avg = 0.5 * (state.v_n + v_n);
    NavState {
        time: state.time - dt,
        lat: state.lat - v_avg.x / f.m_h * dt,
        lon: state.lon - v_avg.y / f.n_h_cos_lat * dt,
        height: state.height + v_avg.z * dt,
        v_n,
        q_nb,
    }
}

/// Runs the strapdown navigation equations over a whole record.
///
/// `initial` must sit on the first epoch (forward) or on the last (backward). `out` is
/// cleared and receives one state per IMU epoch, in time order for both directions. The
/// increments of the first sample only serve the coning and sculling correction of the
/// second: they cover the interval before the first epoch.
///
/// # Errors
/// [`CoreError::TooShort`] for fewer than two samples, [`CoreError::InitialTimeMismatch`],
/// [`CoreError::NonIncreasingTime`].
///
/// # Examples
/// ```
/// use gnssins_core::imu::ImuSample;
/// use gnssins_core::mechanization::{mechanize, Direction, NavState};
/// use nalgebra::{UnitQuaternion, Vector3};
/// let g = gnssins_core::earth::normal_gravity(0.0, 0.0);
/// let imu: Vec<ImuSample> = (0..3)
///     .map(|k| ImuSample {
///         time: k as f64 * 0.01,
///         dtheta_b: Vector3::zeros(),
///         dv_b: Vector3::new(0.0, 0.0, -g * 0.01),
///     })
///     .collect();
/// let start = NavState { time: 0.0, lat: 0.0, lon: 0.0, height: 0.0,
///     v_n: Vector3::zeros(), q_nb: UnitQuaternion::identity() };
/// let mut out = Vec::new();
/// mechanize(&imu, &start, Direction::Forward, &mut out).unwrap();
/// assert_eq!(out.len(), 3);
/// ```
pub fn mechanize(
    imu: &[ImuSample],
    initial: &NavState,
    direction: Direction,
    out: &mut Vec<NavState>,
) -> Result<(), CoreError> {
    crate::imu::check_record(imu)?;
    let n = imu.len();
    let start_epoch = match direction {
        Direction::Forward => imu[0].time,
        Direction::Backward => imu[n - 1].time,
    };
    if (initial.time - start_epoch).abs() > INITIAL_TIME_TOLERANCE_S {
        return Err(CoreError::InitialTimeMismatch {
            state_time: initial.time,
            imu_time: start_epoch,
        });
    }
    let mut state = *initial;
    state.time = start_epoch;
    let mut older: Option<NavState> = None;
    out.clear();
    match direction {
        Direction::Forward => {
            out.reserve(n);
            out.push(state);
            for k in 1..n {
                let inc = compensate(&imu[k - 1], &imu[k]);
                let mut next = step_forward(&state, older.as_ref(), &inc);
                next.time = imu[k].time;
                older = Some(state);
                state = next;
                out.push(state);
            }
        }
        Direction::Backward => {
            // Filled from the end, so that the output is in time order without a reversal.
            out.resize(n, state);
            for k in (1..n).rev() {
                let inc = compensate(&imu[k - 1], &imu[k]);
                let mut next = step_backward(&state, older.as_ref(), &inc);
                next.time = imu[k - 1].time;
                older = Some(state);
                state = next;
                out[k - 1] = state;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::{euler_from_quat, quat_from_euler};
    use crate::earth::{gravity_n, omega_ie_n, radii, WGS84_A};

    const MGON_PER_RAD: f64 = 200_000.0 / std::f64::consts::PI;

    fn static_record(
        lat: f64,
        euler: Vector3<f64>,
        rate: f64,
        seconds: f64,
        accel_bias_b: Vector3<f64>,
    ) -> (Vec<ImuSample>, NavState) {
        let q_nb = quat_from_euler(&euler);
        let dt = 1.0 / rate;
        let w_b = q_nb.inverse() * omega_ie_n(lat);
        let f_b = q_nb.inverse() * (-gravity_n(lat, 0.0)) + accel_bias_b;
        let n = (seconds * rate).round() as usize + 1;
        let imu = (0..n)
            .map(|k| ImuSample {
                time: k as f64 * dt,
                dtheta_b: w_b * dt,
                dv_b: f_b * dt,
            })
            .collect();
        let start = NavState {
            time: 0.0,
            lat,
            lon: 0.2,
            height: 0.0,
            v_n: Vector3::zeros(),
            q_nb,
        };
        (imu, start)
    }

    fn position_error_m(a: &NavState, b: &NavState) -> Vector3<f64> {
        let (m, n) = radii(b.lat);
        Vector3::new(
            (a.lat - b.lat) * (m + b.height),
            (a.lon - b.lon) * (n + b.height) * b.lat.cos(),
            b.height - a.height,
        )
    }

    #[test]
    fn static_imu_at_48_deg_stays_put_for_600_s() {
        let lat = 48f64.to_radians();
        let (imu, start) = static_record(lat, Vector3::new(0.01, -0.02, 1.0), 1000.0, 600.0, Vector3::zeros());
        let mut out = Vec::new();
        mechanize(&imu, &start, Direction::Forward, &mut out).unwrap();
        let end = out.last().unwrap();
        let dp = position_error_m(end, &start).norm();
        let datt = end.q_nb.angle_to(&start.q_nb) * MGON_PER_RAD;
        assert!(dp < 1e-3, "position drift {dp} m");
        assert!(datt < 0.01, "attitude drift {datt} mgon");
        assert!(end.v_n.norm() < 1e-5);
    }

    #[test]
    fn accelerometer_bias_gives_schuler_oscillation() {
        // A static IMU, level, heading north, with a north accelerometer bias b: the north
        // position error follows b / g * R * (1 - cos(w_s t)), w_s = sqrt(g / R)
        // (Titterton & Weston 2004, Ch. 12, Schuler oscillation).
        let lat = 48f64.to_radians();
        let b = 1e-4;
        let seconds = 1200.0;
        let (imu, start) = static_record(lat, Vector3::zeros(), 100.0, seconds, Vector3::new(b, 0.0, 0.0));
        let mut out = Vec::new();
        mechanize(&imu, &start, Direction::Forward, &mut out).unwrap();
        let g = gravity_n(lat, 0.0).z;
        let (m, n) = radii(lat);
        let r = (m * n).sqrt();
        let w_s = (g / r).sqrt();
        for s in out.iter().step_by(10_000).skip(1) {
            let t = s.time;
            let expected = b / g * r * (1.0 - (w_s * t).cos());
            let err = position_error_m(s, &start);
            assert!(
                (err.x - expected).abs() < 0.01 * expected + 1e-5,
                "t {t}: north {} vs {expected}",
                err.x
            );
            assert!(err.y.abs() < 0.1 * expected, "t {t}: east {}", err.y);
            let v_expected = b / w_s * (w_s * t).sin();
            assert!((s.v_n.x - v_expected).abs() < 0.01 * v_expected.abs() + 1e-6);
        }
    }

    #[test]
    fn backward_inverts_forward() {
        // A tumbling, accelerating body: forward then backward returns to the start.
        let rate = 500.0;
        let dt = 1.0 / rate;
        let g = gravity_n(0.5, 100.0).z;
        let imu: Vec<ImuSample> = (0..5001)
            .map(|k| {
                let t = k as f64 * dt;
                ImuSample {
                    time: t,
                    dtheta_b: Vector3::new(0.3 * (0.7 * t).sin(), 0.2 * (1.3 * t).cos(), 0.1) * dt,
                    dv_b: Vector3::new(1.0 + (0.5 * t).sin(), 0.5 * (0.9 * t).cos(), -g) * dt,
                }
            })
            .collect();
        let start = NavState {
            time: 0.0,
            lat: 0.5,
            lon: 0.3,
            height: 100.0,
            v_n: Vector3::new(30.0, -5.0, 0.5),
            q_nb: quat_from_euler(&Vector3::new(0.1, 0.05, 2.0)),
        };
        let mut fwd = Vec::new();
        mechanize(&imu, &start, Direction::Forward, &mut fwd).unwrap();
        let mut bwd = Vec::new();
        mechanize(&imu, fwd.last().unwrap(), Direction::Backward, &mut bwd).unwrap();
        let back = &bwd[0];
        assert_eq!(back.time, 0.0);
        assert!(position_error_m(back, &start).norm() < 1e-4);
        assert!((back.v_n - start.v_n).norm() < 1e-6);
        assert!(back.q_nb.angle_to(&start.q_nb) * MGON_PER_RAD < 1e-3);
        let e = euler_from_quat(&back.q_nb);
        assert!((e.z - 2.0).abs() < 1e-6);
    }

    #[test]
    fn eastward_motion_on_the_equator_gains_longitude() {
        // Level flight east at 100 m/s on the equator: specific force must carry the
        // centripetal term v^2 / R; with it the body keeps height and gains longitude.
        let v = 100.0;
        let rate = 100.0;
        let dt = 1.0 / rate;
        let r = WGS84_A;
        let g = gravity_n(0.0, 0.0).z;
        let w = omega_ie_n(0.0).x;
        // f_n = a_n - g_n + (2 w_ie + w_en) x v_n with w_en = (v / R, 0, 0) and v_n = (0, v, 0):
        // down component = -g + (2 w + v / R) v: moving east lightens the load.
        let f_d = -g + (2.0 * w + v / r) * v;
        // Heading east: body x = east, y = south, z = down.
        let q_nb = quat_from_euler(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        let w_b = q_nb.inverse() * Vector3::new(w + v / r, 0.0, 0.0);
        let imu: Vec<ImuSample> = (0..6001)
            .map(|k| ImuSample {
                time: k as f64 * dt,
                dtheta_b: w_b * dt,
                dv_b: Vector3::new(0.0, 0.0, f_d) * dt,
            })
            .collect();
        let start = NavState {
            time: 0.0,
            lat: 0.0,
            lon: 0.0,
            height: 0.0,
            v_n: Vector3::new(0.0, v, 0.0),
            q_nb,
        };
        let mut out = Vec::new();
        mechanize(&imu, &start, Direction::Forward, &mut out).unwrap();
        let end = out.last().unwrap();
        assert!(end.height.abs() < 1e-3, "height {}", end.height);
        assert!((end.lon * r - v * 60.0).abs() < 1e-3);
        assert!((end.v_n - start.v_n).norm() < 1e-5);
    }

    #[test]
    fn bad_records_are_refused() {
        let start = NavState::default();
        let s = |t: f64| ImuSample {
            time: t,
            dtheta_b: Vector3::zeros(),
            dv_b: Vector3::zeros(),
        };
        let mut out = Vec::new();
        assert!(matches!(
            mechanize(&[s(0.0)], &start, Direction::Forward, &mut out),
            Err(CoreError::TooShort { .. })
        ));
        assert!(matches!(
            mechanize(&[s(0.0), s(0.0)], &start, Direction::Forward, &mut out),
            Err(CoreError::NonIncreasingTime { index: 1, .. })
        ));
        assert!(matches!(
            mechanize(&[s(0.0), s(0.1)], &start, Direction::Backward, &mut out),
            Err(CoreError::InitialTimeMismatch { .. })
        ));
    }
}
