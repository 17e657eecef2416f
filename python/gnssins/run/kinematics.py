"""What the data tell before any filter runs: GNSS kinematics (velocity, along- and
cross-track acceleration), the IMU's window statistics in rest and in motion, and from
them the mounting's axis permutation, whether the vehicle is a ground vehicle, the rest
detector's thresholds, the turn-on biases and the white noise per axis
(docs/algorithms.md, "Tuning").
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from gnssins import _core
from gnssins.io.gnss import GnssPositions
from gnssins.io.imu import sample_intervals
from gnssins.units import DEG, DEG_PER_H, DEG_PER_SQRT_H, MICRO_G, MPS_PER_SQRT_H

#: Normal gravity at 45 deg latitude (m/s^2), the core's static-detector reference.
GRAVITY_45 = _core.normal_gravity(45.0 * DEG, 0.0)
#: A GNSS window is at rest where every velocity component of every GNSS epoch within a
#: window of its middle is within this speed (m/s) plus three of the component's sigmas
#: of zero (the core's static detector's test) ...
REST_SPEED_MPS = 0.05
#: ... and in motion above this speed (m/s).
MOTION_SPEED_MPS = 1.0
#: The GNSS speed cannot tell rest from motion when its sigma is above this (m/s).
MAX_SPEED_SD_MPS = 0.5
#: The GNSS course rate is used above this speed (and ten times the speed's sigma), m/s.
COURSE_MIN_SPEED_MPS = 2.0
#: A window at GNSS rest whose IMU spread or mean rate is this many times the median of
#: such windows is moving on the spot.
REST_OUTLIER_FACTOR = 3.0
#: Turns and accelerations used for the axis fits: at least this strong (m/s^2).
MIN_HORIZONTAL_ACCEL_MPS2 = 0.5
#: A ground vehicle's lateral specific force follows its centripetal acceleration
#: (slope 1); a banking aircraft's does not (slope near 0). Split at this slope.
GROUND_SLOPE = 0.5
#: Walking: the specific force's magnitude while moving (GNSS speed above WALK_MIN_SPEED_MPS)
#: carries the steps, a cadence in WALK_BAND_HZ holding at least WALK_BAND_SHARE of its
#: variance between 0.5 Hz and WALK_TOP_HZ, and its peak (+-WALK_PEAK_HALF_WIDTH_HZ) as
#: much again, at a median speed below WALK_MAX_SPEED_MPS; spectra of WALK_WINDOW_S
#: windows (Hann) averaged. Measured (2026-12-21): the simulated walk 1.00 / 1.00; the
#: real car of shared/data (its body bouncing on the springs) 0.57 / 0.26 at 9.1 m/s, the
#: real UAV 0.34 / 0.15, simulated MEMS cars, multicopters and a MEMS drone at 50 m/s
#: 0.14-0.17 / 0.06-0.07 (the white noise spread over the band), the navigation-grade
#: helicopter 0.01 / 0.02.
WALK_MIN_SPEED_MPS = 0.5
WALK_MAX_SPEED_MPS = 3.0
WALK_BAND_HZ = (1.2, 2.8)
WALK_TOP_HZ = 10.0
WALK_BAND_SHARE = 0.5
WALK_WINDOW_S = 8.0
WALK_PEAK_HALF_WIDTH_HZ = 0.3
#: Window statistics at rest and in motion are separable when the motion's 5th percentile
#: is this many times the rest's 95th.
SEPARABLE_RATIO = 1.5


def euler_from_dcm(c: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad, ZYX) of a rotation matrix (inverse of ``dcm_from_euler``)."""
    return np.array(
        [
            np.arctan2(c[2, 1], c[2, 2]),
            -np.arcsin(np.clip(c[2, 0], -1.0, 1.0)),
            np.arctan2(c[1, 0], c[0, 0]),
        ]
    )


def body_velocity(state: np.ndarray) -> np.ndarray:
    """The velocity in the body frame, (n, 3), of (n, 10) core states: ``C_bn v_n`` with
    ``C_nb = Rz(heading) Ry(pitch) Rx(roll)``."""
    vn, ve, vd = state[:, 4], state[:, 5], state[:, 6]
    r, p, y = state[:, 7], state[:, 8], state[:, 9]
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    u1, u2 = cy * vn + sy * ve, -sy * vn + cy * ve
    w1, w3 = cp * u1 - sp * vd, sp * u1 + cp * vd
    return np.column_stack([w1, cr * u2 + sr * w3, -sr * u2 + cr * w3])


def _signed_axes() -> list[np.ndarray]:
    """The 24 right-handed axis permutations with signs, as ``c_bs`` matrices."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            c = np.zeros((3, 3))
            for row, (col, sg) in enumerate(zip(perm, signs, strict=True)):
                c[row, col] = sg
            if np.linalg.det(c) > 0:
                out.append(c)
    return out


#: Every way a sensor can sit with its axes along the vehicle's.
AXIS_PERMUTATIONS = _signed_axes()


@dataclass(frozen=True)
class Kinematics:
    """GNSS kinematics at the GNSS epochs: NED velocity (m/s), the horizontal speed's
    1-sigma (m/s), horizontal speed, along- and cross-track acceleration (m/s^2, cross
    positive to the right), the course rate (rad/s), and the velocity's 1-sigma per
    component north, east, down (m/s; medians over the record)."""

    time: np.ndarray
    vel_ned: np.ndarray
    speed_sd: float
    speed: np.ndarray
    along: np.ndarray
    cross: np.ndarray
    course_rate: np.ndarray
    vel_sd_ned: np.ndarray


def _ned_positions(g: GnssPositions) -> np.ndarray:
    lat0 = float(g.lat_rad[0])
    rm, rn = (float(np.ravel(x)[0]) for x in _core.radii(np.array([lat0])))
    return np.column_stack(
        [
            (g.lat_rad - lat0) * (rm + g.height_m),
            (g.lon_rad - float(g.lon_rad[0])) * (rn + g.height_m) * np.cos(lat0),
            -(g.height_m - float(g.height_m[0])),
        ]
    )


def _difference_span(t: np.ndarray, span_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The epochs each epoch's derivative over about ``span_s`` differences, and the
    time between them (inf where there is none)."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    k = max(1, round(0.5 * span_s / dt))
    i0 = np.clip(np.arange(t.size) - k, 0, t.size - 1)
    i1 = np.clip(np.arange(t.size) + k, 0, t.size - 1)
    return i0, i1, np.where(t[i1] > t[i0], t[i1] - t[i0], np.inf)


def _smooth_derivative(t: np.ndarray, x: np.ndarray, span_s: float) -> np.ndarray:
    """d x / d t by differences over about ``span_s`` (x: (n,) or (n, k))."""
    i0, i1, span = _difference_span(t, span_s)
    d = x[i1] - x[i0]
    return d / (span[:, None] if d.ndim == 2 else span)


def kinematics(g: GnssPositions, vel: np.ndarray | None) -> Kinematics:
    """GNSS kinematics from the velocities (k, 7; time, vn, ve, vd, sd) when given and at
    the position epochs, else from the positions differenced over 1 s."""
    t = g.time_s
    if vel is None and g.vel_neu_mps is not None and g.vel_sd_neu_mps is not None:
        v_neu, v_sd = g.vel_neu_mps, g.vel_sd_neu_mps
        vel = np.column_stack([t, v_neu[:, 0], v_neu[:, 1], -v_neu[:, 2], v_sd])
    if vel is not None and vel.shape[0] == t.size and np.allclose(vel[:, 0], t):
        v = vel[:, 1:4]
        sd = float(np.median(np.hypot(vel[:, 4], vel[:, 5])))
        sd_ned = np.median(vel[:, 4:7], axis=0)
    else:
        v = _smooth_derivative(t, _ned_positions(g), 1.0)
        dt = min(1.0, float(np.median(np.diff(t)))) if t.size > 1 else 1.0
        sd = float(np.median(np.hypot(g.sd_neu_m[:, 0], g.sd_neu_m[:, 1]))) * np.sqrt(2.0)
        sd /= max(dt, 1.0)
        # A difference of two positions over the span: sqrt 2 sigma / span per component.
        _, _, span = _difference_span(t, 1.0)
        finite = span[np.isfinite(span)]
        typical = float(np.median(finite)) if finite.size else 1.0
        sd_ned = np.sqrt(2.0) * np.median(g.sd_neu_m[:, :3], axis=0) / typical
    a = _smooth_derivative(t, v, 1.0)
    speed = np.hypot(v[:, 0], v[:, 1])
    u = v[:, :2] / np.maximum(speed, 1e-9)[:, None]
    along = np.sum(a[:, :2] * u, axis=1)
    cross = u[:, 0] * a[:, 1] - u[:, 1] * a[:, 0]
    # The course is noise at low speed: its rate counts where the speed is well known.
    steady = speed > max(COURSE_MIN_SPEED_MPS, 10.0 * sd)
    course_rate = np.where(steady, cross / np.maximum(speed, 1e-9), 0.0)
    return Kinematics(t, v, sd, speed, along, cross, course_rate, np.asarray(sd_ned, dtype=float))


@dataclass(frozen=True)
class Windows:
    """The IMU record in windows of ``window_s``: start and end time, RMS spread of the
    specific force and of the rate about their means, the mean specific force (n, 3)
    and mean rate (n, 3), in the record's axes."""

    window_s: float
    start: np.ndarray
    end: np.ndarray
    accel_sd: np.ndarray
    gyro_sd: np.ndarray
    mean_f: np.ndarray
    mean_w: np.ndarray


def windows(imu: np.ndarray, window_s: float) -> Windows:
    """The static detector's window statistics (alignment.rs), for the whole record."""
    dt = sample_intervals(imu[:, 0])
    n = max(2, round(window_s / float(np.median(dt))))
    m = imu.shape[0] // n
    f = (imu[: m * n, 4:7] / dt[: m * n, None]).reshape(m, n, 3)
    w = (imu[: m * n, 1:4] / dt[: m * n, None]).reshape(m, n, 3)
    mf, mw = f.mean(axis=1), w.mean(axis=1)
    t = imu[: m * n, 0].reshape(m, n)
    return Windows(
        window_s,
        t[:, 0],
        t[:, -1],
        np.sqrt(np.mean(np.sum((f - mf[:, None]) ** 2, axis=2), axis=1)),
        np.sqrt(np.mean(np.sum((w - mw[:, None]) ** 2, axis=2), axis=1)),
        mf,
        mw,
    )


def classify(win: Windows, kin: Kinematics) -> tuple[np.ndarray, np.ndarray] | None:
    """Boolean masks of the windows at rest and in motion by the GNSS speed (None when the
    GNSS speed is too noisy to tell). A window needs GNSS epochs around it."""
    if kin.speed_sd > MAX_SPEED_SD_MPS or kin.time.size < 4:
        return None
    mid = 0.5 * (win.start + win.end)
    k = np.clip(np.searchsorted(kin.time, mid), 1, kin.time.size - 1)
    gap = np.minimum(np.abs(kin.time[k] - mid), np.abs(kin.time[k - 1] - mid))
    covered = gap < max(1.0, win.window_s)
    # Every GNSS epoch within a window of the window's middle still (each component
    # within REST_SPEED_MPS and three sigma of zero): a window between a stop and a start
    # is not at rest. The test is the core static detector's; the largest of the three
    # components over the epochs, rather than the 3-D speed against the horizontal
    # speed's sigma, which a multicopter's rests at 5 Hz failed 98 % of the time (the
    # vertical twice as noisy, the largest of 11 magnitudes).
    limit = REST_SPEED_MPS + 3.0 * kin.vel_sd_ned
    excess = np.max(np.abs(kin.vel_ned) / limit, axis=1)
    lo = np.searchsorted(kin.time, mid - win.window_s)
    hi = np.searchsorted(kin.time, mid + win.window_s, side="right")
    peak = np.maximum.reduceat(np.append(excess, 0.0), np.minimum(lo, excess.size))
    peak = np.where(hi > lo, peak, np.interp(mid, kin.time, excess))
    rest = covered & (peak <= 1.0)
    # Still by the IMU too: not turned on the spot (by hand, a turntable): a window whose
    # spread or mean rate is far above the typical window at rest is not a rest.
    if rest.sum() >= 3:
        wn = np.linalg.norm(win.mean_w, axis=1)
        for x in (win.accel_sd, win.gyro_sd, wn):
            rest &= x <= REST_OUTLIER_FACTOR * float(np.median(x[rest])) + 1e-12
    # Settled: the windows either side at rest too.
    rest[1:-1] &= rest[:-2] & rest[2:]
    rest[[0, -1]] = False
    moving = covered & (speed_at(mid, kin) > max(MOTION_SPEED_MPS, 5.0 * kin.speed_sd))
    return rest, moving


@dataclass(frozen=True)
class Cadence:
    """The step cadence of a record: the spectral peak of the specific force's magnitude
    while moving (Hz), the shares of its variance in :data:`WALK_BAND_HZ` and at the
    peak, the median speed while moving (m/s) and the seconds of motion it was found in."""

    step_hz: float
    band_share: float
    peak_share: float
    median_speed_mps: float
    seconds: float

    @property
    def on_foot(self) -> bool:
        """Steps: the band holds the variance, at a walker's speed."""
        return (
            self.band_share >= WALK_BAND_SHARE
            and self.peak_share >= WALK_BAND_SHARE
            and self.median_speed_mps < WALK_MAX_SPEED_MPS
        )

    def evidence(self) -> str:
        """The figures, for a note."""
        lo, hi = WALK_BAND_HZ
        return (
            f"{100 * self.band_share:.0f} % of the specific force's variance while moving in "
            f"{lo:g}-{hi:g} Hz, {100 * self.peak_share:.0f} % at its peak {self.step_hz:.2f} "
            "Hz, median speed "
            f"{self.median_speed_mps:.2f} m/s over {self.seconds:.0f} s"
        )


def cadence(imu: np.ndarray, kin: Kinematics) -> Cadence | None:
    """The step cadence of ``imu`` (increments; any axes: the magnitude is used) while
    the GNSS kinematics ``kin`` say it moves; None without a window of motion or below
    a 2 * WALK_TOP_HZ sample rate."""
    if imu.shape[0] < 2:
        return None
    dt = float(np.median(np.diff(imu[:, 0])))
    if not dt > 0 or 1.0 / dt < 2.0 * WALK_TOP_HZ:
        return None
    n = round(WALK_WINDOW_S / dt)
    if imu.shape[0] < n:
        return None
    speed = speed_at(imu[:, 0], kin)
    moving = speed > WALK_MIN_SPEED_MPS
    f = np.linalg.norm(imu[:, 4:7], axis=1) / dt
    freq = np.fft.rfftfreq(n, dt)
    hann = np.hanning(n)
    power = np.zeros(freq.size)
    used = []
    for a in range(0, imu.shape[0] - n + 1, n):
        if not moving[a : a + n].all():
            continue
        x = f[a : a + n]
        power += np.abs(np.fft.rfft((x - x.mean()) * hann)) ** 2
        used.append(a)
    if not used:
        return None
    lo, hi = WALK_BAND_HZ
    band = (freq >= lo) & (freq <= hi)
    total = float(power[(freq >= 0.5) & (freq <= WALK_TOP_HZ)].sum())
    if not total > 0:
        return None
    peak = float(freq[band][np.argmax(power[band])])
    near = np.abs(freq - peak) <= WALK_PEAK_HALF_WIDTH_HZ
    idx = np.concatenate([np.arange(a, a + n) for a in used])
    return Cadence(
        step_hz=peak,
        band_share=float(power[band].sum()) / total,
        peak_share=float(power[near].sum()) / total,
        median_speed_mps=float(np.median(speed[idx])),
        seconds=len(used) * WALK_WINDOW_S,
    )


def speed_at(t: np.ndarray, kin: Kinematics) -> np.ndarray:
    """The GNSS speed (3-D, m/s) interpolated to times ``t``."""
    return np.interp(t, kin.time, np.linalg.norm(kin.vel_ned, axis=1))


@dataclass(frozen=True)
class AxisFit:
    """The mounting's axis permutation found from the data."""

    #: ``c_bs`` (3, 3): vehicle body from sensor axes.
    c_bs: np.ndarray
    #: Evidence: the sensor's mean specific force at rest (or over the record) and its
    #: angle from the chosen down axis; correlation of the chosen forward axis with the
    #: along-track acceleration; lateral specific force per centripetal acceleration.
    down_f: np.ndarray
    down_angle_deg: float
    forward_correlation: float
    lateral_slope: float | None
    samples: int

    @property
    def ground_vehicle(self) -> bool:
        """A ground vehicle: its lateral specific force is the centripetal acceleration."""
        return self.lateral_slope is not None and self.lateral_slope > GROUND_SLOPE


def _mean_f_at(imu: np.ndarray, times: np.ndarray, half_s: float) -> np.ndarray:
    """The mean specific force (m/s^2, record axes) over +-half_s about each time."""
    dv = np.cumsum(imu[:, 4:7], axis=0)
    t = imu[:, 0]
    a = np.clip(np.searchsorted(t, times - half_s), 0, t.size - 1)
    b = np.clip(np.searchsorted(t, times + half_s), 0, t.size - 1)
    span = np.maximum(t[b] - t[a], 1e-9)[:, None]
    return (dv[b] - dv[a]) / span


def _inside(imu: np.ndarray, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """The GNSS epochs well inside the IMU record and the mean specific force there."""
    inside = (kin.time > imu[0, 0] + 1.0) & (kin.time < imu[-1, 0] - 1.0)
    return inside, _mean_f_at(imu, kin.time[inside], 0.5)


def forward_correlation(imu: np.ndarray, kin: Kinematics, c_bs: np.ndarray) -> float:
    """Correlation of the specific force along the body x axis of ``c_bs`` with the
    along-track acceleration, over the epochs of strong acceleration (0 without)."""
    inside, f = _inside(imu, kin)
    along = kin.along[inside]
    strong = (np.abs(along) > MIN_HORIZONTAL_ACCEL_MPS2) & (kin.speed[inside] > MOTION_SPEED_MPS)
    if strong.sum() < 3:
        return 0.0
    x, y = f[strong] @ c_bs[0], along[strong]
    return float(np.sum((x - x.mean()) * (y - y.mean())) / (len(x) * x.std() * y.std() + 1e-12))


def lateral_slope(imu: np.ndarray, kin: Kinematics, c_bs: np.ndarray) -> float | None:
    """Lateral specific force (body y of ``c_bs``) per centripetal acceleration in turns:
    1 for a ground vehicle, near 0 for a banking aircraft (None without turns)."""
    inside, f = _inside(imu, kin)
    cross = kin.cross[inside]
    turning = (np.abs(cross) > MIN_HORIZONTAL_ACCEL_MPS2) & (kin.speed[inside] > MOTION_SPEED_MPS)
    if turning.sum() < 5:
        return None
    fy, ac = f[turning] @ c_bs[1], cross[turning]
    return float(np.sum(fy * ac) / np.sum(ac * ac))


def fit_axes(imu: np.ndarray, kin: Kinematics, rest_f: np.ndarray | None) -> AxisFit:
    """A first guess of the 24 axis permutations: down from the specific force at rest
    (it points up, -g along down), forward the remaining axis whose specific force
    follows the along-track acceleration best; the lateral slope of that guess."""
    down_f = (
        rest_f
        if rest_f is not None
        else np.mean(imu[:, 4:7], axis=0) / float(np.median(sample_intervals(imu[:, 0])))
    )
    u = -down_f / np.linalg.norm(down_f)
    k = int(np.argmax(np.abs(u)))
    down = np.zeros(3)
    down[k] = np.sign(u[k])
    angle = float(np.degrees(np.arccos(np.clip(abs(u[k]), -1.0, 1.0))))
    cands = [c for c in AXIS_PERMUTATIONS if np.allclose(c[2], down)]
    corr = [forward_correlation(imu, kin, c) for c in cands]
    i = int(np.argmax(corr))
    inside, _ = _inside(imu, kin)
    strong = (np.abs(kin.along[inside]) > MIN_HORIZONTAL_ACCEL_MPS2) & (
        kin.speed[inside] > MOTION_SPEED_MPS
    )
    slope = lateral_slope(imu, kin, cands[i])
    return AxisFit(cands[i], down_f, angle, corr[i], slope, int(strong.sum()))


@dataclass(frozen=True)
class RestFit:
    """What the rests and the motion tell about the sensor, in config units."""

    rest_seconds: float
    rest_windows: int
    motion_windows: int
    #: Detector thresholds (config units) and whether the IMU alone tells rest.
    accel_sd_mps2: float
    gyro_sd_deg_per_s: float
    gravity_tolerance_mps2: float
    imu_alone: bool
    #: Percentiles (rest p95, motion p5) of the window statistics, for the evidence.
    accel_p: tuple[float, float]
    gyro_p: tuple[float, float]
    #: Turn-on biases seen at rest: gyro rate beyond the earth rate (deg/h, largest axis)
    #: and |f| minus normal gravity (micro-g).
    gyro_bias_deg_per_h: float
    accel_bias_micro_g: float
    #: White noise per body axis from the Allan deviation at 1 s in the rests.
    gyro_arw_deg_per_sqrt_h: tuple[float, float, float]
    accel_vrw_mps_per_sqrt_h: tuple[float, float, float]
    #: Velocity and rate scatter over a zero-update interval at rest.
    zupt_sd_mps: float
    zaru_sd_deg_per_s: float
    #: The mean specific force at rest (record axes).
    mean_f: np.ndarray


def _allan_1s(x: np.ndarray, n: int) -> np.ndarray:
    """Non-overlapping Allan deviation per column of rates ``x`` (m, 3) at ``n`` samples."""
    m = x.shape[0] // n
    if m < 3:
        return np.full(x.shape[1], np.nan)
    means = x[: m * n].reshape(m, n, -1).mean(axis=1)
    return np.sqrt(0.5 * np.mean(np.diff(means, axis=0) ** 2, axis=0))


#: Where the samples are not white, the white noise is the median periodogram of the rests
#: in this band (Hz), over Hann segments of the first of these lengths (s), half
#: overlapping, that gives at least WHITE_MIN_VALUES values (short rests: shorter
#: segments, coarser bins).
WHITE_BAND_HZ = (0.5, 5.0)
WHITE_SEGMENTS_S = (4.0, 2.0, 1.0)
WHITE_MIN_VALUES = 32


def _periodograms(x: np.ndarray, dt: float, segment_s: float = WHITE_SEGMENTS_S[0]) -> np.ndarray:
    """The one-sided periodogram values (unit^2 / Hz) of the columns of ``x`` in
    :data:`WHITE_BAND_HZ` (below 0.4 of the sample rate) over Hann segments of
    ``segment_s``: (values, columns); none when ``x`` is shorter than one."""
    n = round(segment_s / dt)
    if n < 8 or x.shape[0] < n:
        return np.zeros((0, x.shape[1]))
    segs = np.stack([x[k : k + n] for k in range(0, x.shape[0] - n + 1, n // 2)])
    segs = segs - segs.mean(axis=1, keepdims=True)
    hann = np.hanning(n)
    spec = np.abs(np.fft.rfft(segs * hann[None, :, None], axis=1)) ** 2
    spec *= 2.0 * dt / float(np.sum(hann**2))
    fr = np.fft.rfftfreq(n, dt)
    band = (fr >= WHITE_BAND_HZ[0]) & (fr <= min(WHITE_BAND_HZ[1], 0.4 / dt))
    return spec[:, band, :].reshape(-1, x.shape[1])


def _band_white(values: np.ndarray) -> np.ndarray:
    """The white noise (per sqrt(s)) per column from periodogram values: a white PSD is
    ``2 N^2`` one-sided and each value of it exponentially distributed, so the median is
    ``ln 2`` of it; the median, unlike the mean, the Allan deviation or the samples' sd,
    does not see a narrow-band signal (a hand's tremor, an engine's harmonics) in the
    band."""
    if values.shape[0] < WHITE_MIN_VALUES:
        return np.full(values.shape[1], np.nan)
    return np.sqrt(np.median(values, axis=0) / math.log(2.0) / 2.0)


def _rests_white(runs: list[np.ndarray], dt: float) -> np.ndarray:
    """:func:`_band_white` over the runs of rest, with the longest segments of
    :data:`WHITE_SEGMENTS_S` that give enough values (NaN where none do)."""
    out = np.full(runs[0].shape[1] if runs else 3, np.nan)
    for seg in WHITE_SEGMENTS_S:
        out = _band_white(np.concatenate([_periodograms(r, dt, seg) for r in runs]))
        if np.all(np.isfinite(out)):
            break
    return out


def _white_or_band(
    white: np.ndarray, allan: np.ndarray, band: np.ndarray, clusters: int
) -> np.ndarray:
    """The random walk per axis (per sqrt(s)): from the samples' standard deviation
    (``white``: sd x sqrt(dt), exact for white noise and far more precise) where it agrees
    with the Allan deviation at 1 s (``allan``) within twice the latter's relative
    standard error ``1 / sqrt(2 (K - 1))`` over its K clusters (IEEE Std 952-1997, Annex
    C); else the band's median periodogram (:func:`_band_white`; the Allan deviation where
    the rests are too short for it), which vibration above the band, a sensor's internal
    filter or a tremor do not bias (the car's engine: samples 3-10x the Allan value; a
    hand's tremor at 7.3 Hz, 0.46 deg/s: the Allan deviation at 1 s 3-5x the gyro's white
    noise). On a simulated tactical IMU's 67 s of rest the Allan deviation alone was 13 %
    low and 23 % high on two axes."""
    tol = 2.0 / math.sqrt(2.0 * max(clusters - 1, 1))
    other = np.where(np.isfinite(band), band, allan)
    return np.where(np.abs(white / allan - 1.0) < tol, white, other)


def fit_rest(
    imu: np.ndarray, win: Windows, rest: np.ndarray, moving: np.ndarray, zupt_interval_s: float
) -> RestFit | None:
    """The rest-based parts (module doc); None without at least 5 s of rest."""
    if rest.sum() * win.window_s < 5.0:
        return None
    dt = float(np.median(sample_intervals(imu[:, 0])))

    def pcts(x: np.ndarray) -> tuple[float, float]:
        r = float(np.percentile(x[rest], 95))
        m = float(np.percentile(x[moving], 5)) if moving.sum() >= 5 else np.inf
        return r, m

    def threshold(x: np.ndarray) -> tuple[float, bool]:
        r95, m5 = pcts(x)
        r99 = float(np.percentile(x[rest], 99))
        if m5 > SEPARABLE_RATIO * r95:
            return max(np.sqrt(r95 * m5), 1.2 * r99) if 1.2 * r99 < m5 else np.sqrt(r95 * m5), True
        return 1.3 * r99, False

    acc_thr, acc_sep = threshold(win.accel_sd)
    gyr_thr, _ = threshold(win.gyro_sd)
    g_dev = np.abs(np.linalg.norm(win.mean_f[rest], axis=1) - GRAVITY_45)
    # Every sample of the rest windows, for noise and biases.
    idx = np.flatnonzero(rest)
    n = max(2, round(win.window_s / dt))
    samples = (idx[:, None] * n + np.arange(n)).ravel()
    samples = samples[samples < imu.shape[0]]
    w = imu[samples, 1:4] / dt
    f = imu[samples, 4:7] / dt
    mean_w, mean_f = w.mean(axis=0), f.mean(axis=0)
    # Allan deviation at 1 s inside each run of consecutive rest windows.
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    n1 = max(2, round(1.0 / dt))
    adev_w, adev_f, weight = np.zeros(3), np.zeros(3), 0.0
    var_w, var_f, clusters = np.zeros(3), np.zeros(3), 0
    pw, pf = [], []
    nz = max(1, round(zupt_interval_s / dt))
    zv, zw = [], []
    for r in runs:
        s = slice(int(r[0]) * n, min(imu.shape[0], (int(r[-1]) + 1) * n))
        rw, rf = imu[s, 1:4] / dt, imu[s, 4:7] / dt
        aw, af = _allan_1s(rw, n1), _allan_1s(rf, n1)
        if np.all(np.isfinite(aw)):
            k = rw.shape[0]
            adev_w, adev_f, weight = adev_w + k * aw**2, adev_f + k * af**2, weight + k
            var_w, var_f = var_w + k * rw.var(axis=0), var_f + k * rf.var(axis=0)
            clusters += k // n1
        pw.append(rw)
        pf.append(rf)
        m = rw.shape[0] // nz
        if m >= 2:
            # The velocity change and the mean rate over a zero-update interval, about
            # their run means: what a zero-velocity / zero-rate update sees at rest.
            dvz = imu[s, 4:7][: m * nz].reshape(m, nz, 3).sum(axis=1)
            zv.append(dvz - dvz.mean(axis=0))
            wz = rw[: m * nz].reshape(m, nz, 3).mean(axis=1)
            zw.append(wz - wz.mean(axis=0))
    if weight == 0:
        return None
    arw = _white_or_band(
        np.sqrt(var_w / weight * dt), np.sqrt(adev_w / weight), _rests_white(pw, dt), clusters
    )
    vrw = _white_or_band(
        np.sqrt(var_f / weight * dt), np.sqrt(adev_f / weight), _rests_white(pf, dt), clusters
    )
    zupt = float(np.sqrt(np.mean(np.concatenate(zv) ** 2))) if zv else 0.0
    # The filter's ZARU sigma is hypot(zaru_sd, N / sqrt(T)) per axis (zaru.rs): it adds
    # the angle random walk's share of the mean rate over T itself, so the key is what
    # the rests show beyond it (RMS over the axes). Counted twice, a tactical IMU's
    # heading came out 10 % noisier.
    t_zero = nz * dt
    zaru_sq = np.mean(np.concatenate(zw) ** 2) - np.mean(arw**2) / t_zero if zw else 0.0
    zaru = float(np.sqrt(max(0.0, float(zaru_sq))))
    gyro_bias = max(0.0, float(np.max(np.abs(mean_w))) - _core.OMEGA_IE)
    accel_bias = abs(float(np.linalg.norm(mean_f)) - GRAVITY_45)
    return RestFit(
        rest_seconds=float(rest.sum() * win.window_s),
        rest_windows=int(rest.sum()),
        motion_windows=int(moving.sum()),
        accel_sd_mps2=float(acc_thr),
        gyro_sd_deg_per_s=float(gyr_thr / DEG),
        gravity_tolerance_mps2=float(max(0.05, 1.5 * np.percentile(g_dev, 99))),
        imu_alone=bool(acc_sep),
        accel_p=pcts(win.accel_sd),
        gyro_p=tuple(x / DEG for x in pcts(win.gyro_sd)),  # type: ignore[arg-type]
        gyro_bias_deg_per_h=gyro_bias / DEG_PER_H,
        accel_bias_micro_g=accel_bias / MICRO_G,
        gyro_arw_deg_per_sqrt_h=tuple(float(x) for x in arw / DEG_PER_SQRT_H),  # type: ignore[arg-type]
        accel_vrw_mps_per_sqrt_h=tuple(float(x) for x in vrw / MPS_PER_SQRT_H),  # type: ignore[arg-type]
        zupt_sd_mps=zupt,
        zaru_sd_deg_per_s=zaru / DEG,
        mean_f=mean_f,
    )


#: A yaw-rate / course-rate cross-correlation below this tells no lag: the best lag of a
#: track without clear turns (a walk whose course the sway sets) is noise.
LAG_CORRELATION = 0.5


def yaw_rate_lag(
    imu: np.ndarray, kin: Kinematics, max_lag_s: float = 30.0
) -> tuple[float | None, float]:
    """The IMU time offset (s, added to the IMU time) at which the vertical-axis rate
    (body axes, down: the record's z) best matches the GNSS course rate, by
    cross-correlation at 0.1 s over +-``max_lag_s``, and the correlation there; the lag
    is None when that correlation is below :data:`LAG_CORRELATION` (no lag is told)."""
    step = 0.1
    t0, t1 = kin.time[0], kin.time[-1]
    grid = np.arange(t0, t1, step)
    if grid.size < 50:
        return None, 0.0
    g = np.interp(grid, kin.time, kin.course_rate)
    rate_z = imu[:, 3] / sample_intervals(imu[:, 0])
    # The IMU's rate smoothed to the GNSS derivative's 1 s span.
    cs = np.cumsum(rate_z) * float(np.median(sample_intervals(imu[:, 0])))
    tt = imu[:, 0]
    best, best_r = 0.0, -np.inf
    for lag in np.arange(-max_lag_s, max_lag_s + step / 2, step):
        a = np.interp(grid - lag - 0.5, tt, cs)
        b = np.interp(grid - lag + 0.5, tt, cs)
        w = b - a
        ok = (grid - lag > tt[0] + 0.5) & (grid - lag < tt[-1] - 0.5)
        if ok.sum() < 50:
            continue
        x, y = w[ok], g[ok]
        r = float(np.corrcoef(x, y)[0, 1]) if x.std() > 0 and y.std() > 0 else 0.0
        if r > best_r:
            best, best_r = float(lag), r
    return (best if best_r >= LAG_CORRELATION else None), max(best_r, 0.0)
