//! In-motion alignment, for gyros that cannot sense the earth rate (tactical, MEMS).
//!
//! **Heading from the course over ground.** The GNSS track is searched, in the direction of
//! the pass, for the first window of `window_s` in which the antenna moves faster than
//! `min_speed_mps` along a straight line: the positions interpolated at five equally
//! spaced times of the window give four chords, each of which must be at least that fast
//! and within `max_course_change_rad` of the course of the whole chord. That course is the
//! heading of a vehicle that moves forward without side-slip (a car, a helicopter or a
//! fixed-wing aircraft in still air); `heading_sd_rad` stands for the side-slip, crab and
//! mounting the user allows, and the GNSS noise of the chord is added.
//!
//! **Roll and pitch from the specific force minus the GNSS acceleration.** Over the same
//! window the mean specific force is `f_b = C_bn (a_n - g_n)`, with `a_n` from the
//! velocities of the first and the last chord. With the heading known,
//! `R_y(pitch) R_x(roll) f_b = R_z(heading)^T (a_n - g_n) = u`: the first row gives
//! `f_x = u_x cos(pitch) - u_z sin(pitch)`, solved for the pitch near the levelling
//! value, then the roll rotates `(f_y, f_z)` onto `(u_y, u_x sin(pitch) + u_z cos(pitch))`
//! (Groves 2013, Sec. 14.2.3). Its sigma is the accelerometer bias and the GNSS
//! acceleration noise over gravity, with a floor for the attitude changing within the
//! window.
//!
//! **Carried to the start of the pass.** The attitude at the middle of the window is
//! carried to the first epoch of the pass by the gyros (with the earth rate; the transport
//! rate, below 2e-6 rad/s at 10 m/s, is left out): `q_nb(k-1) = q(w_ie dt) q_nb(k)
//! q(-dtheta_k)` backwards, and the opposite forwards. The sigma grows by the drift and the
//! angle random walk over that time. So the pass still starts at the first epoch of the
//! record, with the heading sigma of the motion alignment instead of an unknown heading;
//! the filter converges from there once the vehicle moves.
//!
//! **Gyro drift from the starting rest.** A MEMS gyro's drift (hundreds of deg/h) carried
//! over minutes turns the heading by tens of degrees, and in a rest nothing observes it
//! unless zero-rate updates run (not with a vibrating engine). Where the pass starts in a
//! rest, the drift is measured there as the mean rate minus the earth rate seen with the
//! carried attitude, `d = w_mean - C_bn w_ie`; the carry is repeated with the increments
//! less `d dt`, and the filter starts with `d` as its gyro-drift estimate, of sigma
//! `sqrt(N^2 / T + (w_ie sd_heading)^2)` (angle random walk over the rest; the earth rate's
//! horizontal part, unknown with the heading), instead of the turn-on sigma.

use crate::alignment::{level, mean_rates, AlignmentSensor};
use crate::attitude::{dcm_from_euler, euler_from_quat, quat_from_euler, quat_from_rotation_vector, wrap_heading};
use crate::earth::{normal_gravity, omega_ie_n, radii, OMEGA_IE};
use crate::imu::ImuSample;
use crate::measurements::GnssPosition;
use crate::CoreError;
use nalgebra::{UnitQuaternion, Vector3};

/// Smallest sigma (rad, 0.3 deg) of roll and pitch from a motion window: the attitude
/// changes within the window, the levelling gives its mean.
pub const MOTION_TILT_SD_FLOOR_RAD: f64 = 0.005_2;

/// Settings of the in-motion alignment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSettings {
    /// Slowest horizontal speed of every chord of the window (m/s).
    pub min_speed_mps: f64,
    /// Length of the window (s).
    pub window_s: f64,
    /// Largest difference of a chord's course from the window's course (rad).
    pub max_course_change_rad: f64,
    /// Standard deviation of heading minus course: side-slip, crab, mounting (rad).
    pub heading_sd_rad: f64,
}

impl Default for MotionSettings {
    fn default() -> Self {
        Self {
            min_speed_mps: 5.0,
            window_s: 4.0,
            max_course_change_rad: 3f64.to_radians(),
            heading_sd_rad: 2f64.to_radians(),
        }
    }
}

/// Result of an in-motion alignment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionAlignment {
    /// The window used (GPS s).
    pub window: (f64, f64),
    /// Horizontal speed over the window (m/s).
    pub speed_mps: f64,
    /// `[roll, pitch, heading]` (rad) at the middle of the window.
    pub euler: Vector3<f64>,
    /// Their standard deviations (rad).
    pub sd_euler: Vector3<f64>,
}

impl MotionAlignment {
    /// Middle of the window (GPS s).
    pub fn time(&self) -> f64 {
        0.5 * (self.window.0 + self.window.1)
    }
}

/// Local north, east, down (m) of a GNSS position relative to `o`.
fn ned(g: &GnssPosition, o: &GnssPosition) -> Vector3<f64> {
    let (m, n) = radii(o.lat);
    Vector3::new(
        (g.lat - o.lat) * (m + o.height),
        (g.lon - o.lon) * (n + o.height) * o.lat.cos(),
        -(g.height - o.height),
    )
}

/// Position at `t` interpolated between the neighbouring GNSS epochs; None outside the
/// track or across a gap longer than `max_gap`.
fn position_at(gnss: &[GnssPosition], t: f64, max_gap: f64) -> Option<Vector3<f64>> {
    let i = gnss.partition_point(|g| g.time < t);
    if i == gnss.len() {
        return None;
    }
    if gnss[i].time == t {
        return Some(ned(&gnss[i], &gnss[0]));
    }
    if i == 0 || gnss[i].time - gnss[i - 1].time > max_gap {
        return None;
    }
    let (a, b) = (&gnss[i - 1], &gnss[i]);
    let w = (t - a.time) / (b.time - a.time);
    Some(ned(a, &gnss[0]) * (1.0 - w) + ned(b, &gnss[0]) * w)
}

fn course(v: &Vector3<f64>) -> f64 {
    v.y.atan2(v.x)
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}

/// Roll and pitch from the mean specific force `f` (body) and `u = R_z(heading)^T (a_n -
/// g_n)` (module docs); the pitch solution nearest to the levelling value.
fn tilt_from(f: &Vector3<f64>, u: &Vector3<f64>) -> (f64, f64) {
    let r = u.x.hypot(u.z);
    let alpha = u.z.atan2(u.x);
    // u_x cos p - u_z sin p = r cos(p + alpha) = f_x.
    let c = (f.x / r).clamp(-1.0, 1.0).acos();
    let (_, p_level) = level(f);
    let pitch = [c - alpha, -c - alpha]
        .into_iter()
        .map(|p| p + std::f64::consts::TAU * ((p_level - p) / std::f64::consts::TAU).round())
        .min_by(|a, b| (a - p_level).abs().total_cmp(&(b - p_level).abs()))
        .unwrap_or(p_level);
    let (sp, cp) = pitch.sin_cos();
    let target = (u.y, u.x * sp + u.z * cp);
    // R_x(roll) (f_y, f_z) = (cos r f_y - sin r f_z, sin r f_y + cos r f_z) = target.
    let roll = (f.y * target.1 - f.z * target.0).atan2(f.y * target.0 + f.z * target.1);
    (roll, pitch)
}

/// Finds the motion window nearest to the start of the pass (the end of the record when
/// `backward`) and aligns there (module docs).
///
/// # Errors
/// [`CoreError::InvalidParameter`] when the track has no such window.
pub fn motion_alignment(
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    sensor: &AlignmentSensor,
    s: &MotionSettings,
    backward: bool,
) -> Result<MotionAlignment, CoreError> {
    let none = || CoreError::InvalidParameter {
        name: "alignment",
        reason: format!(
            "in motion: the GNSS track never moves faster than {:.1} m/s along a straight line \
             for {:.1} s{}",
            s.min_speed_mps,
            s.window_s,
            if backward { " (reverse pass, from the end)" } else { "" }
        ),
    };
    if gnss.len() < 2 || imu.len() < 3 || !(s.window_s > 0.0) {
        return Err(none());
    }
    let quarter = s.window_s / 4.0;
    let (t0, t1) = (
        gnss[0].time.max(imu[0].time),
        gnss[gnss.len() - 1].time.min(imu[imu.len() - 1].time),
    );
    // Candidate windows start at the GNSS epochs (end at them, backward).
    let try_window = |a: f64| -> Option<(f64, [Vector3<f64>; 5])> {
        let b = a + s.window_s;
        if a < t0 || b > t1 {
            return None;
        }
        let mut p = [Vector3::zeros(); 5];
        for (k, pk) in p.iter_mut().enumerate() {
            *pk = position_at(gnss, a + quarter * k as f64, quarter)?;
        }
        let chord = p[4] - p[0];
        let psi = course(&chord);
        for k in 0..4 {
            let v = (p[k + 1] - p[k]) / quarter;
            if v.x.hypot(v.y) < s.min_speed_mps || angle_diff(course(&v), psi).abs() > s.max_course_change_rad {
                return None;
            }
        }
        Some((a, p))
    };
    let found = if backward {
        gnss.iter().rev().find_map(|g| try_window(g.time - s.window_s))
    } else {
        gnss.iter().find_map(|g| try_window(g.time))
    };
    let (a, p) = found.ok_or_else(none)?;
    let b = a + s.window_s;
    let chord = p[4] - p[0];
    let psi = wrap_heading(course(&chord));
    let speed = chord.x.hypot(chord.y) / s.window_s;

    // GNSS noise of the window: the sigma of the epochs inside.
    let inside: Vec<&GnssPosition> = gnss.iter().filter(|g| g.time >= a && g.time <= b).collect();
    let sd_pos = inside
        .iter()
        .map(|g| g.sd_neu.x.max(g.sd_neu.y).max(g.sd_neu.z))
        .fold(0.0, f64::max);
    let lat = inside.first().map(|g| g.lat).unwrap_or(gnss[0].lat);
    let height = inside.first().map(|g| g.height).unwrap_or(gnss[0].height);

    // Acceleration from the first and the last chord (their middles are 3 quarters apart).
    let v_first = (p[1] - p[0]) / quarter;
    let v_last = (p[4] - p[3]) / quarter;
    let a_n = (v_last - v_first) / (3.0 * quarter);
    let g = normal_gravity(lat, height);
    let g_n = Vector3::new(0.0, 0.0, g);
    let (sh, ch) = psi.sin_cos();
    let d = a_n - g_n;
    let u = Vector3::new(ch * d.x + sh * d.y, -sh * d.x + ch * d.y, d.z);
    let (f_b, _, _) = mean_rates(imu, (a, b), "motion alignment window (IMU samples)")?;
    let (roll, pitch) = tilt_from(&f_b, &u);

    let sd_v = sd_pos * std::f64::consts::SQRT_2 / quarter;
    let sd_acc = sd_v * std::f64::consts::SQRT_2 / (3.0 * quarter);
    let tilt_sd = ((sensor.accel_bias_sd.powi(2) + sd_acc.powi(2)).sqrt() / g).max(MOTION_TILT_SD_FLOOR_RAD);
    let chord_sd = sd_pos * std::f64::consts::SQRT_2 / (speed * s.window_s);
    let heading_sd = s.heading_sd_rad.hypot(chord_sd);
    Ok(MotionAlignment {
        window: (a, b),
        speed_mps: speed,
        euler: Vector3::new(roll, pitch, psi),
        sd_euler: Vector3::new(tilt_sd, tilt_sd, heading_sd),
    })
}

/// A gyro drift measured in a rest (rad/s) and its sigma per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredDrift {
    /// The drift (rad/s).
    pub drift: Vector3<f64>,
    /// Its standard deviation (rad/s).
    pub sd: Vector3<f64>,
}

impl MeasuredDrift {
    /// No drift measured: zero, with the sensor's turn-on sigma.
    pub fn unmeasured(sensor: &AlignmentSensor) -> Self {
        Self {
            drift: Vector3::zeros(),
            sd: Vector3::repeat(sensor.gyro_drift_sd),
        }
    }
}

/// The gyro drift over the rest `interval` of a body with attitude `euler` (heading sigma
/// `sd_heading`): module docs.
pub fn rest_drift(
    imu: &[ImuSample],
    interval: (f64, f64),
    euler: &Vector3<f64>,
    sd_heading: f64,
    lat: f64,
    sensor: &AlignmentSensor,
) -> Result<MeasuredDrift, CoreError> {
    let (_, w, t) = mean_rates(imu, interval, "rest for the gyro drift")?;
    let c_bn = dcm_from_euler(euler).transpose();
    let drift = w - c_bn * omega_ie_n(lat);
    let horizontal = OMEGA_IE * sd_heading.min(1.0);
    let sd = (sensor.angle_random_walk.powi(2) / t + horizontal.powi(2)).sqrt();
    Ok(MeasuredDrift {
        drift,
        sd: Vector3::repeat(sd),
    })
}

/// Carries the attitude `euler` at `time` to the epoch `imu[target].time` with the gyro
/// increments less `drift.drift` (rad/s) and the earth rate at `lat` (module docs); the
/// sigma `sd_euler` grows by `drift.sd` (rad/s) and the angle random walk over the span.
/// Returns the attitude and sigma there.
#[allow(clippy::too_many_arguments)]
pub fn carry_attitude(
    imu: &[ImuSample],
    euler: &Vector3<f64>,
    sd_euler: &Vector3<f64>,
    time: f64,
    target: usize,
    lat: f64,
    sensor: &AlignmentSensor,
    drift: &MeasuredDrift,
) -> (Vector3<f64>, Vector3<f64>) {
    let w_ie = omega_ie_n(lat);
    let mut q: UnitQuaternion<f64> = quat_from_euler(euler);
    // The sample whose interval contains `time` is cut at `time`.
    let k = imu.partition_point(|x| x.time < time).clamp(1, imu.len() - 1);
    let mut t = time;
    if target < k {
        // Backwards: undo the increments from `time` down to imu[target].time.
        for j in (target + 1..=k).rev() {
            let (lo, hi) = (imu[j - 1].time, imu[j].time);
            let part = ((t.min(hi) - lo) / (hi - lo)).clamp(0.0, 1.0);
            let dt = t.min(hi) - lo;
            let dtheta = imu[j].dtheta_b * part - drift.drift * dt;
            q = quat_from_rotation_vector(&(w_ie * dt)) * q * quat_from_rotation_vector(&(-dtheta));
            t = lo;
        }
    } else {
        for j in k..=target {
            let (lo, hi) = (imu[j - 1].time, imu[j].time);
            if hi <= t {
                continue;
            }
            let part = ((hi - t.max(lo)) / (hi - lo)).clamp(0.0, 1.0);
            let dt = hi - t.max(lo);
            let dtheta = imu[j].dtheta_b * part - drift.drift * dt;
            q = quat_from_rotation_vector(&(-w_ie * dt)) * q * quat_from_rotation_vector(&dtheta);
            t = hi;
        }
    }
    let span = (imu[target].time - time).abs();
    let sd = Vector3::from_fn(|k, _| {
        let grow = (drift.sd[k] * span).hypot(sensor.angle_random_walk * span.sqrt());
        sd_euler[k].hypot(grow)
    });
    (euler_from_quat(&q), sd)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::dcm_from_euler;
    use crate::earth::omega_ie_n;

    #[test]
    fn carrying_a_parked_attitude_keeps_it() {
        // At rest the gyros measure the earth rate only: carried either way, the attitude
        // stays (the sign conventions of the body and the n-frame rotation agree).
        let lat = 48.2f64.to_radians();
        let e = Vector3::new(0.02, -0.01, 2.0);
        let q = quat_from_euler(&e);
        let w_b = q.inverse() * omega_ie_n(lat);
        let imu: Vec<ImuSample> = (0..=10_000)
            .map(|k| ImuSample {
                time: k as f64 * 0.01,
                dtheta_b: w_b * 0.01,
                dv_b: Vector3::zeros(),
            })
            .collect();
        let sensor = AlignmentSensor {
            accel_bias_sd: 0.0,
            gyro_drift_sd: 1e-6,
            velocity_random_walk: 0.0,
            angle_random_walk: 0.0,
        };
        let sd = Vector3::repeat(0.01);
        for target in [0, imu.len() - 1] {
            let (back, sd_back) = carry_attitude(
                &imu,
                &e,
                &sd,
                50.005,
                target,
                lat,
                &sensor,
                &MeasuredDrift::unmeasured(&sensor),
            );
            assert!((back - e).norm() < 1e-9, "{target}: {back} vs {e}");
            assert!((sd_back.z - 0.01f64.hypot(1e-6 * 50.005)).abs() < 1e-6);
        }
        // A real rotation is undone: turning at 0.01 rad/s about down for 100 s.
        let turning: Vec<ImuSample> = imu
            .iter()
            .map(|s| ImuSample {
                dtheta_b: s.dtheta_b + Vector3::new(0.0, 0.0, 1e-4),
                ..*s
            })
            .collect();
        let (start, _) = carry_attitude(
            &turning,
            &e,
            &sd,
            100.0,
            0,
            lat,
            &sensor,
            &MeasuredDrift::unmeasured(&sensor),
        );
        assert!(
            (crate::attitude::wrap_heading(start.z - (e.z - 1.0))).abs() < 1e-3,
            "{}",
            start.z
        );
    }

    #[test]
    fn tilt_from_recovers_roll_and_pitch_under_acceleration() {
        let g = 9.8;
        for &(roll, pitch, heading) in &[(0.1, -0.05, 0.3), (-0.3, 0.2, 2.5), (0.0, 0.0, -1.0)] {
            let e = Vector3::new(roll, pitch, heading);
            let a_n = Vector3::new(1.5, -0.7, 0.3);
            let f_b = dcm_from_euler(&e).transpose() * (a_n - Vector3::new(0.0, 0.0, g));
            let (sh, ch) = f64::sin_cos(heading);
            let d = a_n - Vector3::new(0.0, 0.0, g);
            let u = Vector3::new(ch * d.x + sh * d.y, -sh * d.x + ch * d.y, d.z);
            let (r, p) = tilt_from(&f_b, &u);
            assert!(
                (r - roll).abs() < 1e-12 && (p - pitch).abs() < 1e-12,
                "{r} {p} vs {roll} {pitch}"
            );
        }
    }
}
