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
//! **The track's own window.** A track that never has such a window (a walk at 1.4 m/s
//! with tight turns, a slow vehicle, settings made for another vehicle) aligns in its own
//! best one instead: among the windows of `window_s`, its half and its quarter (at least
//! 1 s) whose four chords are all at least 0.5 m/s fast and within 15 deg (or the
//! configured turn, if larger) of the course, the one whose heading is known best — the
//! least `hypot(sd_chord, turn / sqrt 3)`, `sd_chord = sqrt 2 sd_pos / chord` the GNSS
//! noise of the chord's direction and `turn / sqrt 3` the sigma of a heading anywhere
//! within +-turn of it — and of the sigma the gyros add carrying it to the start of the
//! pass (drift times the time, angle random walk), so that of two equal windows the
//! nearer wins. Its heading sigma is `hypot(heading_sd_rad, sd_chord, turn / sqrt 3)`
//! (the carry is added as for any window); the speed it had is reported with the
//! alignment.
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
    /// Speed of its slowest quarter (m/s) and the largest angle of a quarter's chord from
    /// the window's course (rad): what `min_speed_mps` and `max_course_change_rad` were
    /// held against (for the track's own window, the values it had).
    pub slowest_mps: f64,
    /// See `slowest_mps`.
    pub turn_rad: f64,
    /// Whether no window met the settings and this is the track's own best one.
    pub own: bool,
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

/// A candidate window of the in-motion alignment: its start and length (s), the positions
/// at its five quarter marks (NED, m), the slowest of its four chords (m/s) and the
/// largest angle of a chord from the whole chord's course (rad).
struct Window {
    start: f64,
    len: f64,
    p: [Vector3<f64>; 5],
    slowest: f64,
    turn: f64,
}

/// The window of `len` s from `a` within `span`, if GNSS covers its quarter marks.
fn measure_window(gnss: &[GnssPosition], a: f64, len: f64, span: (f64, f64)) -> Option<Window> {
    let (b, quarter) = (a + len, len / 4.0);
    if a < span.0 || b > span.1 {
        return None;
    }
    let mut p = [Vector3::zeros(); 5];
    for (k, pk) in p.iter_mut().enumerate() {
        *pk = position_at(gnss, a + quarter * k as f64, quarter)?;
    }
    let psi = course(&(p[4] - p[0]));
    let (mut slowest, mut turn) = (f64::INFINITY, 0.0f64);
    for k in 0..4 {
        let v = (p[k + 1] - p[k]) / quarter;
        slowest = slowest.min(v.x.hypot(v.y));
        turn = turn.max(angle_diff(course(&v), psi).abs());
    }
    Some(Window {
        start: a,
        len,
        p,
        slowest,
        turn,
    })
}

/// Slowest chord of a window the track's own best window may have (m/s): below it a
/// walker's sway and the GNSS noise, not the course, set the chord's direction.
pub const MIN_TRACK_SPEED_MPS: f64 = 0.5;
/// Largest angle of a chord from the course in the track's own best window (rad, 15 deg).
pub const MAX_TRACK_TURN_RAD: f64 = 0.261_799_387_799_149_4;
/// Shortest window of the track's own best window (s).
pub const MIN_TRACK_WINDOW_S: f64 = 1.0;
/// Largest heading sigma the GNSS noise of a chord may give in the track's own best
/// window (rad, 20 deg): beyond it the chord is the positions' scatter, not a course (a
/// receiver at rest with metre-level single points).
pub const MAX_TRACK_NOISE_RAD: f64 = 0.349_065_850_398_865_9;

/// The track's own best window when none meets the settings: of the windows of
/// `window_s`, its half and its quarter (not below [`MIN_TRACK_WINDOW_S`]) whose chords
/// are all at least [`MIN_TRACK_SPEED_MPS`] fast and within [`MAX_TRACK_TURN_RAD`] (or
/// the configured turn, if larger) of the course, and whose chord's GNSS noise is within
/// [`MAX_TRACK_NOISE_RAD`], the one whose heading is known best:
/// the least `hypot(GNSS noise of the chord, turn / sqrt 3, carry(middle))` — `carry` the
/// heading sigma the gyros add from the window's middle to the start of the pass — the
/// first of equals in the direction of the pass.
fn best_window(
    gnss: &[GnssPosition],
    s: &MotionSettings,
    span: (f64, f64),
    starts: &dyn Fn(f64) -> Vec<f64>,
    carry: &dyn Fn(f64) -> f64,
) -> Option<Window> {
    let max_turn = MAX_TRACK_TURN_RAD.max(s.max_course_change_rad);
    let mut best: Option<(f64, Window)> = None;
    for len in [s.window_s, s.window_s / 2.0, s.window_s / 4.0] {
        if len < MIN_TRACK_WINDOW_S {
            continue;
        }
        for a in starts(len) {
            let Some(w) = measure_window(gnss, a, len, span) else {
                continue;
            };
            if w.slowest < MIN_TRACK_SPEED_MPS || w.turn > max_turn {
                continue;
            }
            // The epochs inside, a slice of the time-ordered solution (not a scan of all).
            let (i, j) = (
                gnss.partition_point(|g| g.time < a),
                gnss.partition_point(|g| g.time <= a + len),
            );
            let sd_pos = gnss[i..j]
                .iter()
                .map(|g| g.sd_neu.x.max(g.sd_neu.y))
                .fold(0.0, f64::max);
            let chord = w.p[4] - w.p[0];
            let chord_sd = sd_pos * std::f64::consts::SQRT_2 / chord.x.hypot(chord.y);
            if !(chord_sd <= MAX_TRACK_NOISE_RAD) {
                continue;
            }
            let score = chord_sd.hypot(w.turn / 3f64.sqrt()).hypot(carry(a + len / 2.0));
            if best.as_ref().is_none_or(|(b, _)| score < *b) {
                best = Some((score, w));
            }
        }
    }
    best.map(|(_, w)| w)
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
             for {:.1} s, nor at {MIN_TRACK_SPEED_MPS} m/s within {:.0} deg for {:.1} s or more{}",
            s.min_speed_mps,
            s.window_s,
            MAX_TRACK_TURN_RAD.max(s.max_course_change_rad).to_degrees(),
            (s.window_s / 4.0).max(MIN_TRACK_WINDOW_S).min(s.window_s),
            if backward { " (reverse pass, from the end)" } else { "" }
        ),
    };
    if gnss.len() < 2 || imu.len() < 3 || !(s.window_s > 0.0) {
        return Err(none());
    }
    let (t0, t1) = (
        gnss[0].time.max(imu[0].time),
        gnss[gnss.len() - 1].time.min(imu[imu.len() - 1].time),
    );
    let starts = |len: f64| -> Vec<f64> {
        // Candidate windows start at the GNSS epochs (end at them, backward), in the
        // direction of the pass.
        if backward {
            gnss.iter().rev().map(|g| g.time - len).collect()
        } else {
            gnss.iter().map(|g| g.time).collect()
        }
    };
    let configured = starts(s.window_s).into_iter().find_map(|a| {
        let w = measure_window(gnss, a, s.window_s, (t0, t1))?;
        (w.slowest >= s.min_speed_mps && w.turn <= s.max_course_change_rad).then_some(w)
    });
    // The track's own best window when none is as fast and straight as configured (a
    // walk, a slow vehicle): module docs.
    let (w, own) = match configured {
        Some(w) => (w, false),
        None => {
            let t_start = if backward { imu[imu.len() - 1].time } else { imu[0].time };
            let carry = |t: f64| {
                let dt = (t - t_start).abs();
                (sensor.gyro_drift_sd * dt).hypot(sensor.angle_random_walk * dt.sqrt())
            };
            let w = best_window(gnss, s, (t0, t1), &starts, &carry).ok_or_else(none)?;
            (w, true)
        }
    };
    let (a, len, p) = (w.start, w.len, w.p);
    let quarter = len / 4.0;
    let b = a + len;
    let chord = p[4] - p[0];
    let psi = wrap_heading(course(&chord));
    let speed = chord.x.hypot(chord.y) / len;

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
    let chord_sd = sd_pos * std::f64::consts::SQRT_2 / (speed * len);
    // In the track's own window, the chords' spread about the course too: the heading
    // within the window is known no better (uniform within +-turn). (Within the
    // configured turn, heading_sd_rad stands for it.)
    let turn_sd = if own { w.turn / 3f64.sqrt() } else { 0.0 };
    let heading_sd = s.heading_sd_rad.hypot(chord_sd).hypot(turn_sd);
    Ok(MotionAlignment {
        window: (a, b),
        speed_mps: speed,
        slowest_mps: w.slowest,
        turn_rad: w.turn,
        own,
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

    /// A walk at `speed` m/s zig-zagging 50 deg every 3 s (courses 20, 70, 20, ...) with
    /// 4 Hz RTK, and a level IMU at 100 Hz: no 4 s straight line anywhere.
    fn zigzag(speed: f64) -> (Vec<ImuSample>, Vec<GnssPosition>) {
        let (lat0, lon0) = (48.2f64.to_radians(), 16.37f64.to_radians());
        let (m, n) = radii(lat0);
        let mut pos = Vector3::zeros();
        let mut gnss = Vec::new();
        for k in 0..=480 {
            let t = k as f64 * 0.25;
            if k > 0 {
                let leg = ((t - 0.125) / 3.0).floor() as i64;
                let c = if leg % 2 == 0 { 20f64 } else { 70f64 }.to_radians();
                pos += Vector3::new(c.cos(), c.sin(), 0.0) * speed * 0.25;
            }
            // Centimetre noise, deterministic.
            let e = Vector3::new((k as f64 * 1.7).sin(), (k as f64 * 2.3).cos(), 0.0) * 0.01;
            let p = pos + e;
            gnss.push(GnssPosition {
                time: t,
                lat: lat0 + p.x / m,
                lon: lon0 + p.y / (n * lat0.cos()),
                height: 200.0,
                sd_neu: Vector3::new(0.012, 0.012, 0.02),
                cov_ne_ed_dn: Vector3::zeros(),
            });
        }
        let imu = (0..=12_000)
            .map(|k| ImuSample {
                time: k as f64 * 0.01,
                dtheta_b: Vector3::zeros(),
                dv_b: Vector3::new(0.0, 0.0, -9.81 * 0.01),
            })
            .collect();
        (imu, gnss)
    }

    #[test]
    fn a_walk_aligns_in_its_own_best_window() {
        let sensor = AlignmentSensor {
            accel_bias_sd: 0.03,
            gyro_drift_sd: 1e-4,
            velocity_random_walk: 1e-3,
            angle_random_walk: 1e-4,
        };
        let (imu, gnss) = zigzag(1.3);
        let s = MotionSettings::default();
        for backward in [false, true] {
            let m = motion_alignment(&imu, &gnss, &sensor, &s, backward).unwrap();
            let len = m.window.1 - m.window.0;
            // A straight leg: the window lies within one 3 s leg, its heading that leg's.
            let leg = (m.time() / 3.0).floor() as i64;
            let truth = if leg % 2 == 0 { 20f64 } else { 70f64 }.to_radians();
            let err = angle_diff(m.euler.z, truth);
            println!(
                "backward {backward}: window {:?} ({len} s), {:.2} m/s, heading error {:.3} deg, sd {:.3} deg",
                m.window,
                m.speed_mps,
                err.to_degrees(),
                m.sd_euler.z.to_degrees()
            );
            assert!((MIN_TRACK_WINDOW_S..=2.0).contains(&len), "{len}");
            assert!((m.speed_mps - 1.3).abs() < 0.05, "{}", m.speed_mps);
            assert!(err.abs() < 3.0 * m.sd_euler.z && m.sd_euler.z < 3f64.to_radians());
        }
        // Configured for it (1 m/s over 2 s): the configured search finds it, as before.
        let slow = MotionSettings {
            min_speed_mps: 1.0,
            window_s: 2.0,
            ..s
        };
        let m = motion_alignment(&imu, &gnss, &sensor, &slow, false).unwrap();
        assert!((m.window.1 - m.window.0 - 2.0).abs() < 1e-9);
        // Slower than a walk's chord can tell the course: refused, saying both searches.
        let (imu, gnss) = zigzag(0.3);
        let e = motion_alignment(&imu, &gnss, &sensor, &s, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nor at 0.5 m/s within 15 deg for 1.0 s or more"), "{e}");
    }

    #[test]
    fn single_points_scattering_at_rest_give_no_course() {
        // A receiver at rest whose 5 Hz single points scatter 0.8 m with a stated sigma of
        // 2 m (the VN-310 of examples/vn310-static): chords of metres in a second, faster
        // than 0.5 m/s, but each within its noise, no course.
        let sensor = AlignmentSensor {
            accel_bias_sd: 0.003,
            gyro_drift_sd: 5e-6,
            velocity_random_walk: 1e-3,
            angle_random_walk: 1e-5,
        };
        let (imu, mut gnss) = zigzag(0.0);
        for (k, g) in gnss.iter_mut().enumerate() {
            let (m, _) = radii(g.lat);
            g.lat += 0.8 * (k as f64 * 0.37).sin() / m;
            g.sd_neu = Vector3::new(2.0, 2.0, 4.0);
        }
        let e = motion_alignment(&imu, &gnss, &sensor, &MotionSettings::default(), false).unwrap_err();
        assert!(e.to_string().contains("never moves faster"), "{e}");
        // The same scatter with RTK's centimetre sigma would be a course: the limit is the
        // noise's, not the speed's.
        for g in gnss.iter_mut() {
            g.sd_neu = Vector3::new(0.012, 0.012, 0.02);
        }
        assert!(motion_alignment(&imu, &gnss, &sensor, &MotionSettings::default(), false).is_ok());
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
