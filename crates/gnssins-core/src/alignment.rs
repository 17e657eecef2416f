//! Static-period detection and static coarse alignment.
//!
//! **Detection.** The record is cut into windows of `window_s`. A window is static when
//! the standard deviation of the specific force (`|f - mean f|`, RMS) is below
//! `accel_sd_mps2`, that of the angular rate below `gyro_sd_radps`, the mean rate is within
//! `gyro_sd_radps` of the earth rate (a steady rotation has little spread about its mean),
//! and the mean specific force is within `gravity_tolerance_mps2` of normal gravity at
//! 45 deg. When GNSS is
//! given, a window is static only if the GNSS antenna did not move faster than
//! `gnss_speed_mps`: the median positions of the earlier and later GNSS epochs within
//! 2 s (three GNSS intervals for solutions slower than 1 Hz) of the window agree to within that speed and three sigma (medians: robust to
//! outliers). GNSS velocities, when given, must agree too: every one within half a window
//! of the window is within `gnss_speed_mps` plus three sigma of zero per component (a
//! standalone receiver's positions scatter by metres, its Doppler velocities by
//! decimetres per second: an aircraft pushed along the ground at 2 m/s passes the
//! position test but not this one). Where a record with GNSS has none around a window
//! (an outage), the window is not static: steady straight flight looks static to an IMU;
//! unless `imu_alone_in_gnss_gaps` is set, for vehicles whose IMU tells a stop from a
//! steady drive (a car: the road's vibration stops with the wheels). Runs of static
//! windows at least `min_duration_s` long, shrunk by `margin_s` at both ends, are the
//! static intervals.
//!
//! **Settling.** A vehicle that has stopped may still be rotating slowly into its rest
//! attitude (a helicopter settling on its skids, a car on its springs): rates far below
//! `gyro_sd_radps`, yet a rotation of 1e-5 rad within a 100 s rest turns the gyrocompassed
//! heading by 0.2 rad / 100 s / (omega_ie cos lat), about 0.1 deg at 48 deg latitude. So
//! the windows at either end of a run whose mean rate differs from the run's median
//! window rate by more than [`SETTLE_FACTOR`] times the median such difference (at least
//! [`SETTLE_MIN_RADPS`]) are cut off, with one more window as a margin; the median
//! difference is the scatter of the window means from sensor noise and vibration.
//!
//! **Coarse alignment** (Groves 2013, Ch. 5 / 14; Titterton & Weston 2004, Ch. 10): with
//! the mean specific force `f` and angular rate `w` over a static interval,
//! levelling `roll = atan2(-f_y, -f_z)`, `pitch = atan2(f_x, hypot(f_y, f_z))`;
//! gyrocompassing from the levelled rate `w_h = R_y(pitch) R_x(roll) w`:
//! `heading = atan2(-w_h,y, w_h,x)`. Accuracy: the levelling error is the horizontal
//! accelerometer bias over gravity, `b_a / g`; the heading error the east gyro drift over
//! the horizontal earth rate, `b_g / (omega_ie cos(lat))`, plus the tilt coupling
//! `tan(lat) b_a / g`; white noise adds `N / sqrt(T)` to both biases.

use crate::earth::{normal_gravity, OMEGA_IE};
use crate::imu::ImuSample;
use crate::measurements::{GnssPosition, GnssVelocity};
use crate::CoreError;
use nalgebra::{Matrix3, Vector3};

/// Normal gravity used as the reference of the static test (45 deg, h = 0); the
/// tolerance covers every latitude and flying heights.
const GRAVITY_45_DEG_LAT: f64 = 9.806_2;
/// Largest heading standard deviation (rad, 10 deg) for which gyrocompassing is accepted:
/// beyond it the gyros cannot see the earth rate (MEMS) and the heading must be given.
pub const MAX_GYROCOMPASS_SD_RAD: f64 = 0.174_5;

/// A window at the end of a rest is still settling when its mean rate is further than
/// this many median differences from the rest's median window rate.
pub const SETTLE_FACTOR: f64 = 6.0;
/// Smallest settling threshold (rad/s): below it the window means of a navigation-grade
/// gyro differ by noise alone.
pub const SETTLE_MIN_RADPS: f64 = 2e-6;

/// Thresholds of the static detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticDetector {
    /// Window length (s).
    pub window_s: f64,
    /// Threshold on the RMS deviation of the specific force in a window (m/s^2).
    pub accel_sd_mps2: f64,
    /// Threshold on the RMS deviation of the angular rate in a window (rad/s).
    pub gyro_sd_radps: f64,
    /// Largest difference of the mean specific force from gravity (m/s^2).
    pub gravity_tolerance_mps2: f64,
    /// Largest GNSS antenna speed (m/s) of a static window.
    pub gnss_speed_mps: f64,
    /// Shortest static interval kept (s).
    pub min_duration_s: f64,
    /// Margin removed at both ends of an interval (s).
    pub margin_s: f64,
    /// Where GNSS has no epochs around a window (an outage), decide by the IMU tests
    /// alone instead of calling the window moving.
    pub imu_alone_in_gnss_gaps: bool,
}

impl Default for StaticDetector {
    fn default() -> Self {
        Self {
            window_s: 1.0,
            accel_sd_mps2: 0.05,
            gyro_sd_radps: 0.002,
            gravity_tolerance_mps2: 0.1,
            gnss_speed_mps: 0.05,
            min_duration_s: 5.0,
            margin_s: 0.5,
            imu_alone_in_gnss_gaps: false,
        }
    }
}

/// Static intervals `(start, end)` (GPS s) of an IMU record, optionally checked by GNSS
/// positions and velocities (module docs).
pub fn detect_static(
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    gnss_vel: &[GnssVelocity],
    det: &StaticDetector,
) -> Vec<(f64, f64)> {
    let bounds = window_bounds(imu, det.window_s);
    let half_span = gnss_half_span(gnss);
    let judge = |b: &[(usize, usize)]| -> Vec<Window> {
        let mut rates = Vec::new();
        b.iter()
            .map(|&(i, j)| window_stats(imu, i, j, &mut rates, gnss, gnss_vel, half_span, det))
            .collect()
    };
    // The windows are independent: a long record's in two halves side by side.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let windows: Vec<Window> = if threads > 1 && imu.len() >= PARALLEL_MIN_SAMPLES {
        let (lower, upper) = bounds.split_at(bounds.len() / 2);
        std::thread::scope(|scope| {
            let other = scope.spawn(|| judge(upper));
            let mut w = judge(lower);
            w.extend(other.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
            w
        })
    } else {
        judge(&bounds)
    };
    let mut out = Vec::new();
    let mut k = 0;
    while k < windows.len() {
        if !windows[k].still {
            k += 1;
            continue;
        }
        let first = k;
        while k < windows.len() && windows[k].still {
            k += 1;
        }
        if let Some(run) = settled(&windows[first..k]) {
            let (a, b) = (run[0].start, run[run.len() - 1].end);
            if b - a >= det.min_duration_s {
                out.push((a + det.margin_s, b - det.margin_s));
            }
        }
    }
    out
}

/// Records of at least this many samples are judged on two threads.
const PARALLEL_MIN_SAMPLES: usize = 1 << 16;

/// The detector windows `imu[i..j]` as index pairs: each starts at the sample after the
/// previous one's last and spans less than `window_s` from the epoch before its first
/// sample; the record's rest shorter than two samples is left out.
fn window_bounds(imu: &[ImuSample], window_s: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 1;
    while i < imu.len() {
        let t_start = imu[i - 1].time;
        let mut j = i;
        while j < imu.len() && imu[j].time - t_start < window_s {
            j += 1;
        }
        if j - i < 2 {
            break;
        }
        out.push((i, j));
        i = j;
    }
    out
}

/// The window `imu[i..j]` judged (module docs): the mean rates and their spread, checked
/// by GNSS. `rates` is scratch for the sample rates, each computed once.
#[allow(clippy::too_many_arguments)]
fn window_stats(
    imu: &[ImuSample],
    i: usize,
    j: usize,
    rates: &mut Vec<(Vector3<f64>, Vector3<f64>)>,
    gnss: &[GnssPosition],
    gnss_vel: &[GnssVelocity],
    half_span: f64,
    det: &StaticDetector,
) -> Window {
    let t_start = imu[i - 1].time;
    let s = &imu[i..j];
    let t_end = s[s.len() - 1].time;
    let span = t_end - t_start;
    rates.clear();
    let mut before = t_start;
    for x in s {
        let dt = x.time - before;
        rates.push((x.dv_b / dt, x.dtheta_b / dt));
        before = x.time;
    }
    let (mut sum_f, mut sum_w) = (Vector3::zeros(), Vector3::zeros());
    for (f, w) in rates.iter() {
        sum_f += f;
        sum_w += w;
    }
    let nf = s.len() as f64;
    let (mean_f, mean_w) = (sum_f / nf, sum_w / nf);
    let (mut var_f, mut var_w) = (0.0, 0.0);
    for (f, w) in rates.iter() {
        var_f += (f - mean_f).norm_squared();
        var_w += (w - mean_w).norm_squared();
    }
    // A steady rotation has little spread about its mean: the mean rate itself must be
    // the earth rate (within the same threshold).
    let still = (var_f / nf).sqrt() < det.accel_sd_mps2
        && (var_w / nf).sqrt() < det.gyro_sd_radps
        && mean_w.norm() < OMEGA_IE + det.gyro_sd_radps
        && (mean_f.norm() - GRAVITY_45_DEG_LAT).abs() < det.gravity_tolerance_mps2
        && span > 0.0;
    Window {
        start: t_start,
        end: t_end,
        still: still
            && gnss_still(gnss, t_start, t_end, half_span, det)
            && velocity_still(gnss_vel, t_start, t_end, det),
        mean_rate: mean_w,
    }
}

/// One detector window.
#[derive(Debug, Clone, Copy)]
struct Window {
    start: f64,
    end: f64,
    still: bool,
    mean_rate: Vector3<f64>,
}

/// The run of static windows without the settling windows at its ends (module docs);
/// None when nothing is left.
fn settled(run: &[Window]) -> Option<&[Window]> {
    let mut m = Vector3::zeros();
    let mut scratch: Vec<f64> = Vec::with_capacity(run.len());
    for axis in 0..3 {
        scratch.clear();
        scratch.extend(run.iter().map(|w| w.mean_rate[axis]));
        m[axis] = median(&mut scratch);
    }
    let dev: Vec<f64> = run.iter().map(|w| (w.mean_rate - m).norm()).collect();
    scratch.clear();
    scratch.extend_from_slice(&dev);
    let threshold = (SETTLE_FACTOR * median(&mut scratch)).max(SETTLE_MIN_RADPS);
    let calm = |d: &f64| *d <= threshold;
    let lead = dev.iter().position(calm)?;
    let trail = dev.iter().rev().position(calm)?;
    // One window of margin beyond the last settling one.
    let a = if lead > 0 { lead + 1 } else { 0 };
    let b = if trail > 0 { run.len() - trail - 1 } else { run.len() };
    (a < b).then(|| &run[a..b])
}

/// Half-length (s) of the GNSS span around a window used by the static test.
const GNSS_STILL_HALF_SPAN_S: f64 = 2.0;
/// Inflation of the standard deviation of a median over that of a mean (pi / 2)^(1/2).
const MEDIAN_SD_FACTOR: f64 = 1.253;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Half the span of GNSS epochs the rest test looks at around a window:
/// [`GNSS_STILL_HALF_SPAN_S`], or three GNSS intervals (median) for solutions slower than
/// 1 Hz (a
/// geodetic receiver logging every 30 s), so that the span holds four epochs even at the
/// first or last epoch.
fn gnss_half_span(gnss: &[GnssPosition]) -> f64 {
    if gnss.len() < 3 {
        return GNSS_STILL_HALF_SPAN_S;
    }
    let mut dt: Vec<f64> = gnss.windows(2).map(|w| w[1].time - w[0].time).collect();
    let interval = median(&mut dt);
    if interval > 1.0 {
        GNSS_STILL_HALF_SPAN_S.max(3.0 * interval)
    } else {
        GNSS_STILL_HALF_SPAN_S
    }
}

/// Whether GNSS, if present around `[a, b]`, shows the antenna at rest: the median
/// positions of the earlier and the later half of the epochs within `half_span` of the window
/// differ by less than the speed threshold allows plus three sigma of the medians. Medians
/// make the test robust to GNSS outliers.
fn gnss_still(gnss: &[GnssPosition], a: f64, b: f64, half_span: f64, det: &StaticDetector) -> bool {
    let mid = 0.5 * (a + b);
    let i0 = gnss.partition_point(|g| g.time < mid - half_span);
    let i1 = gnss.partition_point(|g| g.time <= mid + half_span);
    let n = i1.saturating_sub(i0);
    if n < 4 {
        // No GNSS here, but elsewhere in the record: a GNSS outage. Steady straight flight
        // looks static to an IMU, so without GNSS confirmation nothing is static, unless
        // the vehicle's IMU is trusted to tell (module docs).
        return gnss.is_empty() || det.imu_alone_in_gnss_gaps;
    }
    let g = &gnss[i0..i1];
    let (m, r_n) = crate::earth::radii(g[0].lat);
    let coords = |h: &[GnssPosition]| -> ([f64; 3], f64) {
        let mut cols = [Vec::new(), Vec::new(), Vec::new()];
        let mut t = Vec::new();
        for x in h {
            cols[0].push((x.lat - g[0].lat) * (m + g[0].height));
            cols[1].push((x.lon - g[0].lon) * (r_n + g[0].height) * g[0].lat.cos());
            cols[2].push(x.height - g[0].height);
            t.push(x.time);
        }
        (
            [median(&mut cols[0]), median(&mut cols[1]), median(&mut cols[2])],
            median(&mut t),
        )
    };
    let (p1, t1) = coords(&g[..n / 2]);
    let (p2, t2) = coords(&g[n / 2..]);
    let moved = ((p2[0] - p1[0]).powi(2) + (p2[1] - p1[1]).powi(2) + (p2[2] - p1[2]).powi(2)).sqrt();
    let sd = g[0].sd_neu.norm() * MEDIAN_SD_FACTOR * (2.0 / (n as f64 / 2.0)).sqrt();
    moved < det.gnss_speed_mps * (t2 - t1) + 3.0 * sd
}

/// Whether the GNSS velocities within half a window of `[a, b]` (if any) are zero within
/// `gnss_speed_mps` plus three sigma per component.
fn velocity_still(vel: &[GnssVelocity], a: f64, b: f64, det: &StaticDetector) -> bool {
    let half = 0.5 * det.window_s;
    let i0 = vel.partition_point(|v| v.time < a - half);
    let i1 = vel.partition_point(|v| v.time <= b + half);
    vel[i0..i1]
        .iter()
        .all(|v| (0..3).all(|k| v.v_n[k].abs() <= det.gnss_speed_mps + 3.0 * v.sd_ned[k]))
}

/// Result of a static coarse alignment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoarseAlignment {
    /// `[roll, pitch, heading]` (rad).
    pub euler: Vector3<f64>,
    /// Standard deviations of roll, pitch and heading (rad) from the sensor model.
    pub sd_euler: Vector3<f64>,
    /// Interval used (GPS s).
    pub interval: (f64, f64),
}

/// IMU error magnitudes that limit the alignment (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignmentSensor {
    /// Accelerometer bias standard deviation (m/s^2).
    pub accel_bias_sd: f64,
    /// Gyro drift standard deviation (rad/s).
    pub gyro_drift_sd: f64,
    /// Velocity random walk (m/s/sqrt(s)).
    pub velocity_random_walk: f64,
    /// Angle random walk (rad/sqrt(s)).
    pub angle_random_walk: f64,
}

/// Static coarse alignment over `interval` at latitude `lat` (see the module docs).
///
/// # Errors
/// [`CoreError::TooShort`] without samples in the interval; [`CoreError::InvalidParameter`]
/// when the gyros are too poor for gyrocompassing (heading sd above 10 deg).
pub fn coarse_align(
    imu: &[ImuSample],
    interval: (f64, f64),
    lat: f64,
    sensor: &AlignmentSensor,
) -> Result<CoarseAlignment, CoreError> {
    let (f, w, t) = mean_rates(imu, interval, "alignment interval")?;
    let (roll, pitch) = level(&f);
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let r_x = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let r_y = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let w_h = r_y * r_x * w;
    let heading = crate::attitude::wrap_heading((-w_h.y).atan2(w_h.x));

    let tilt_sd = levelling_sd(sensor, t, lat);
    let horizontal_rate = OMEGA_IE * lat.cos();
    let drift_sd = (sensor.gyro_drift_sd.powi(2) + sensor.angle_random_walk.powi(2) / t).sqrt();
    let heading_sd = ((drift_sd / horizontal_rate).powi(2) + (lat.tan() * tilt_sd).powi(2)).sqrt();
    if !(heading_sd < MAX_GYROCOMPASS_SD_RAD) {
        return Err(CoreError::InvalidParameter {
            name: "alignment",
            reason: format!(
                "gyrocompassing would give a heading sd of {:.1} deg: these gyros cannot sense the \
                 earth rate; give the initial heading",
                heading_sd.to_degrees()
            ),
        });
    }
    Ok(CoarseAlignment {
        euler: Vector3::new(roll, pitch, heading),
        sd_euler: Vector3::new(tilt_sd, tilt_sd, heading_sd),
        interval,
    })
}

/// Mean specific force and angular rate over the samples whose intervals lie inside
/// `interval` (the first sample's interval starts before the record, so it is never used),
/// and the time they span.
///
/// # Errors
/// [`CoreError::TooShort`], naming the interval `name`, with fewer than two such samples.
pub fn mean_rates(
    imu: &[ImuSample],
    interval: (f64, f64),
    name: &'static str,
) -> Result<(Vector3<f64>, Vector3<f64>, f64), CoreError> {
    let i0 = imu.partition_point(|s| s.time <= interval.0).max(1);
    let i1 = imu.partition_point(|s| s.time <= interval.1);
    if i1 < i0 + 2 {
        return Err(CoreError::TooShort {
            name,
            min: 2,
            found: i1.saturating_sub(i0),
        });
    }
    let (mut dv, mut dth) = (Vector3::zeros(), Vector3::zeros());
    for s in &imu[i0..i1] {
        dv += s.dv_b;
        dth += s.dtheta_b;
    }
    let t = imu[i1 - 1].time - imu[i0 - 1].time;
    Ok((dv / t, dth / t, t))
}

/// Standard deviation (rad) of roll and pitch levelled over `t` seconds at rest: the
/// accelerometer bias and the velocity random walk over gravity.
fn levelling_sd(sensor: &AlignmentSensor, t: f64, lat: f64) -> f64 {
    (sensor.accel_bias_sd.powi(2) + sensor.velocity_random_walk.powi(2) / t).sqrt() / normal_gravity(lat, 0.0)
}

/// Roll and pitch (rad) of a body at rest whose mean specific force is `f` (levelling).
pub fn level(f: &Vector3<f64>) -> (f64, f64) {
    ((-f.y).atan2(-f.z), f.x.atan2(f.y.hypot(f.z)))
}

/// Levelling alone over a static interval, for gyros that cannot gyrocompass: roll and
/// pitch with their standard deviation (rad), the heading left undetermined (0).
///
/// # Errors
/// [`CoreError::TooShort`] without samples in the interval.
pub fn level_static(
    imu: &[ImuSample],
    interval: (f64, f64),
    lat: f64,
    sensor: &AlignmentSensor,
) -> Result<CoarseAlignment, CoreError> {
    let (f, _, t) = mean_rates(imu, interval, "levelling interval")?;
    let (roll, pitch) = level(&f);
    let tilt_sd = levelling_sd(sensor, t, lat);
    Ok(CoarseAlignment {
        euler: Vector3::new(roll, pitch, 0.0),
        sd_euler: Vector3::new(tilt_sd, tilt_sd, f64::INFINITY),
        interval,
    })
}

/// Sensitivities of a static alignment's attitude error `eps` (n frame) to the
/// accelerometer bias `b_a` and the gyro drift `d_g` (body frame): `eps = A_a b_a + A_g d_g`.
///
/// Levelling makes `g_n x eps = c_nb b_a`, so `eps_N = (c_nb b_a)_E / g`,
/// `eps_E = -(c_nb b_a)_N / g`; gyrocompassing makes the east component of
/// `eps x omega_ie_n` equal `(c_nb d_g)_E`, so
/// `eps_D = (c_nb d_g)_E / (omega_ie cos lat) - tan(lat) eps_N`.
pub fn alignment_coupling(c_nb: &Matrix3<f64>, lat: f64, gravity: f64) -> (Matrix3<f64>, Matrix3<f64>) {
    let north = c_nb.row(0).into_owned();
    let east = c_nb.row(1).into_owned();
    let mut a_acc = Matrix3::zeros();
    a_acc.set_row(0, &(east / gravity));
    a_acc.set_row(1, &(-north / gravity));
    a_acc.set_row(2, &(-lat.tan() * east / gravity));
    let mut a_gyr = Matrix3::zeros();
    a_gyr.set_row(2, &(east / (OMEGA_IE * lat.cos())));
    (a_acc, a_gyr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::quat_from_euler;
    use crate::earth::{gravity_n, omega_ie_n};

    fn static_imu(euler: Vector3<f64>, lat: f64, seconds: f64, rate: f64, move_after: Option<f64>) -> Vec<ImuSample> {
        let q = quat_from_euler(&euler);
        let w_b = q.inverse() * omega_ie_n(lat);
        let f_b = q.inverse() * (-gravity_n(lat, 0.0));
        let dt = 1.0 / rate;
        (0..(seconds * rate) as usize)
            .map(|k| {
                let t = k as f64 * dt;
                let shake = match move_after {
                    Some(t0) if t > t0 => Vector3::new((40.0 * t).sin(), 0.0, 0.0),
                    _ => Vector3::zeros(),
                };
                ImuSample {
                    time: t,
                    dtheta_b: w_b * dt,
                    dv_b: (f_b + shake) * dt,
                }
            })
            .collect()
    }

    #[test]
    fn exact_static_data_align_exactly() {
        let lat = 48.2f64.to_radians();
        let e = Vector3::new(0.01, -0.02, 1.2);
        let imu = static_imu(e, lat, 60.0, 100.0, None);
        let sensor = AlignmentSensor {
            accel_bias_sd: 2.5e-4,
            gyro_drift_sd: 1.5e-8,
            velocity_random_walk: 8e-5,
            angle_random_walk: 6e-7,
        };
        let a = coarse_align(&imu, (0.5, 59.0), lat, &sensor).unwrap();
        assert!((a.euler - e).norm() < 1e-9, "{} vs {e}", a.euler);
        // Heading sd: drift and angle random walk over the horizontal earth rate, and the
        // tilt coupling.
        let t = imu[imu.partition_point(|s| s.time <= 59.0) - 1].time - 0.5;
        let drift = (1.5e-8f64.powi(2) + 6e-7f64.powi(2) / t).sqrt();
        let tilt = (2.5e-4f64.powi(2) + 8e-5f64.powi(2) / t).sqrt() / normal_gravity(lat, 0.0);
        let expected = ((drift / (OMEGA_IE * lat.cos())).powi(2) + (lat.tan() * tilt).powi(2)).sqrt();
        assert!(
            (a.sd_euler.z / expected - 1.0).abs() < 0.01,
            "{} vs {expected}",
            a.sd_euler.z
        );
        assert!((a.sd_euler.x - tilt).abs() < 0.01 * tilt);
    }

    #[test]
    fn a_tilted_accelerometer_bias_levels_wrong_by_b_over_g() {
        let lat = 0.7;
        let imu: Vec<ImuSample> = static_imu(Vector3::zeros(), lat, 30.0, 100.0, None)
            .into_iter()
            .map(|mut s| {
                s.dv_b.x += 1e-4 * 0.01;
                s
            })
            .collect();
        let sensor = AlignmentSensor {
            accel_bias_sd: 1e-4,
            gyro_drift_sd: 1e-8,
            velocity_random_walk: 0.0,
            angle_random_walk: 0.0,
        };
        let a = coarse_align(&imu, (0.1, 29.9), lat, &sensor).unwrap();
        let g = normal_gravity(lat, 0.0);
        assert!((a.euler.y - 1e-4 / g).abs() < 1e-9);
        // The coupling predicts this error: pitch up by b/g is eps_E = -b/g at heading 0.
        let (a_acc, _) = alignment_coupling(&Matrix3::identity(), lat, g);
        let eps = a_acc * Vector3::new(1e-4, 0.0, 0.0);
        assert!((eps.y + 1e-4 / g).abs() < 1e-12 && eps.x == 0.0);
    }

    #[test]
    fn mems_gyros_cannot_gyrocompass() {
        let imu = static_imu(Vector3::zeros(), 0.7, 30.0, 100.0, None);
        let sensor = AlignmentSensor {
            accel_bias_sd: 1e-2,
            gyro_drift_sd: 10f64.to_radians() / 3600.0 * 100.0,
            velocity_random_walk: 0.0,
            angle_random_walk: 0.0,
        };
        let e = coarse_align(&imu, (0.1, 29.9), 0.7, &sensor).unwrap_err();
        assert!(e.to_string().contains("give the initial heading"));
    }

    #[test]
    fn a_settling_rotation_is_cut_from_the_rest() {
        // Rotating about x at 3e-4 rad/s falling to 0 over the first 3 s (4.5e-4 rad): far
        // below the detector's rate threshold, but it would turn the gyrocompass heading.
        let lat = 48.2f64.to_radians();
        let e = Vector3::new(0.01, -0.02, 1.2);
        let mut imu = static_imu(e, lat, 120.0, 100.0, None);
        for s in imu.iter_mut().filter(|s| s.time < 3.0) {
            s.dtheta_b.x += 3e-4 * (1.0 - s.time / 3.0) * 0.01;
        }
        let found = detect_static(&imu, &[], &[], &StaticDetector::default());
        assert_eq!(found.len(), 1);
        let (a, b) = found[0];
        assert!(a > 3.0 && a < 6.0 && b > 118.0, "{a} {b}");
        let sensor = AlignmentSensor {
            accel_bias_sd: 2.5e-4,
            gyro_drift_sd: 1.5e-8,
            velocity_random_walk: 8e-5,
            angle_random_walk: 6e-7,
        };
        let trimmed = coarse_align(&imu, (a, b), lat, &sensor).unwrap();
        assert!((trimmed.euler.z - e.z).abs() < 1e-9, "{}", trimmed.euler.z - e.z);
        let whole = coarse_align(&imu, (0.5, b), lat, &sensor).unwrap();
        assert!((whole.euler.z - e.z).abs() > 0.02, "{}", whole.euler.z - e.z);
    }

    #[test]
    fn in_a_gnss_gap_only_the_imu_alone_option_finds_a_rest() {
        // 120 s at rest; GNSS (still, 1 Hz) only in the first 40 s: the rest after that is
        // in an outage.
        let imu = static_imu(Vector3::new(0.0, 0.0, 0.5), 0.8, 120.0, 100.0, None);
        let gnss: Vec<GnssPosition> = (0..40)
            .map(|k| GnssPosition {
                time: k as f64,
                lat: 0.8,
                lon: 0.2,
                height: 300.0,
                sd_neu: Vector3::repeat(0.02),
                cov_ne_ed_dn: Vector3::zeros(),
            })
            .collect();
        let ends = |det: &StaticDetector| detect_static(&imu, &gnss, &[], det).last().map(|r| r.1);
        let strict = ends(&StaticDetector::default()).unwrap();
        assert!(strict > 35.0 && strict < 42.0, "{strict}");
        let alone = ends(&StaticDetector {
            imu_alone_in_gnss_gaps: true,
            ..StaticDetector::default()
        })
        .unwrap();
        assert!(alone > 118.0, "{alone}");
    }

    #[test]
    fn gnss_velocity_splits_a_rest_the_imu_cannot_see() {
        // A still IMU record, but the GNSS Doppler says 2 m/s east from 50 to 60 s (the
        // vehicle pushed along smoothly): two rests, neither touching 50..60 s.
        let imu = static_imu(Vector3::new(0.0, 0.0, 0.5), 0.8, 120.0, 100.0, None);
        let vel: Vec<GnssVelocity> = (0..120)
            .map(|k| GnssVelocity {
                time: k as f64,
                v_n: Vector3::new(0.0, if (50..=60).contains(&k) { 2.0 } else { 0.03 }, 0.0),
                sd_ned: Vector3::repeat(0.2),
            })
            .collect();
        let found = detect_static(&imu, &[], &vel, &StaticDetector::default());
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(found[0].1 < 50.0 && found[1].0 > 60.0, "{found:?}");
        assert!(found[0].0 < 2.0 && found[1].1 > 118.0, "{found:?}");
    }

    #[test]
    fn detector_finds_the_rest_and_stops_at_motion() {
        let imu = static_imu(Vector3::new(0.0, 0.0, 0.5), 0.8, 120.0, 200.0, Some(80.0));
        let found = detect_static(&imu, &[], &[], &StaticDetector::default());
        assert_eq!(found.len(), 1);
        let (a, b) = found[0];
        assert!(a < 1.0 && b > 78.0 && b < 80.0, "{a} {b}");
    }
}
