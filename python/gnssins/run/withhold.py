"""Simulated GNSS outages on real data: epochs in given windows are withheld from the
filter and score the solution afterwards.

A recording with RTK GNSS has no truth, but the fixed positions the filter did not see
are one: within each window the solution's antenna position (the IMU position moved
through the lever arm with the solution's attitude) is interpolated to the withheld
epochs and compared horizontally. Windows are ``[input] withhold_gnss_windows_s``
(seconds from the first GNSS epoch) or repeat every ``withhold_gnss_every_s`` for
``withhold_gnss_duration_s`` (e.g. 15 s every 60 s), starting ``withhold_gnss_offset_s``
after the first epoch. Only epochs with Q = 1 (fixed) score when the solution has Q flags.
The receiver's velocity and heading in the windows are withheld with its positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnssins import _core
from gnssins.errors import InputError
from gnssins.io.gnss import GnssPositions
from gnssins.io.trajectory import Trajectory
from gnssins.products.sensor import at_sensor, in_gap, interpolate


def repeating_windows(
    t_first: float, t_last: float, every_s: float, duration_s: float, offset_s: float
) -> list[tuple[float, float]]:
    """``[a, a + duration)`` for ``a = t_first + offset + k every`` up to ``t_last``."""
    out = []
    a = t_first + offset_s
    while a < t_last:
        out.append((a, min(a + duration_s, t_last)))
        a += every_s
    return out


def inside(times: np.ndarray, windows: list[tuple[float, float]]) -> np.ndarray:
    """Which of ``times`` lie in one of the ``[a, b)`` windows (they may overlap)."""
    if not windows:
        return np.zeros(len(times), bool)
    # +1 at each window's start, -1 at its end: inside where the running count is > 0.
    edges = np.concatenate([[a for a, _ in windows], [b for _, b in windows]])
    steps = np.concatenate([np.ones(len(windows)), -np.ones(len(windows))])
    order = np.argsort(edges, kind="stable")
    depth = np.cumsum(steps[order])
    k = np.searchsorted(edges[order], times, side="right")
    return np.where(k > 0, depth[np.maximum(k - 1, 0)] > 0, False)


def split(
    g: GnssPositions, windows: list[tuple[float, float]]
) -> tuple[GnssPositions, GnssPositions]:
    """The epochs the filter gets, and the withheld ones (inside a window); refuses
    windows that leave the filter fewer than two epochs."""
    out = inside(g.time_s, windows)
    if np.count_nonzero(~out) < 2:
        raise InputError(
            f"[input] withhold_gnss_*: the {len(windows)} windows withhold "
            f"{np.count_nonzero(out)} of the {out.size} GNSS epochs; the filter needs "
            "some left"
        )
    return g.subset(~out), g.subset(out)


def outside(rows: np.ndarray | None, windows: list[tuple[float, float]]) -> np.ndarray | None:
    """The rows (time in the first column: GNSS velocity, heading) outside the windows: the
    receiver that lost its positions there lost them too."""
    if rows is None or not windows:
        return rows
    return rows[~inside(rows[:, 0], windows)]


def antenna_north_east(
    traj: Trajectory, lever_arm_b: tuple[float, float, float], times: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The solution's antenna latitude, longitude (rad) and height at ``times``: the
    solution interpolated as at a sensor's events (:func:`gnssins.products.sensor.
    interpolate`: cubic Hermite position with the velocities, a cubic on the rotation
    group for the attitude) and moved through the lever arm by the core's transform of a
    sensor pose (:func:`gnssins.products.sensor.at_sensor`), the one geometry of the
    sensor products."""
    pose = at_sensor(interpolate(Trajectory(state=traj.state), times), lever_arm_b, (0, 0, 0))
    return pose.position[:, 0], pose.position[:, 1], pose.position[:, 2]


@dataclass(frozen=True)
class WindowScore:
    """Horizontal deviation of a solution from the withheld epochs of one window."""

    start_s: float
    end_s: float
    epochs: int
    rms_m: float
    max_m: float


@dataclass(frozen=True)
class Deviation:
    """The solution's horizontal antenna deviation from the scoring epochs of one window:
    their indices into the withheld epochs, north and east (m)."""

    start_s: float
    end_s: float
    index: np.ndarray
    north_m: np.ndarray
    east_m: np.ndarray


def deviations(
    traj: Trajectory,
    withheld: GnssPositions,
    windows: list[tuple[float, float]],
    lever_arm_b: tuple[float, float, float],
) -> list[Deviation]:
    """Per window with scoring epochs (fixed, inside the solution's span and not in a gap
    of it)."""
    good = np.ones(len(withheld.time_s), bool)
    if withheld.quality is not None:
        good &= withheld.quality == 1
    t = withheld.time_s
    good &= (t >= traj.state[0, 0]) & (t <= traj.state[-1, 0])
    if traj.state.shape[0] >= 2:
        # Not in a gap of the solution (a bridged IMU gap): nothing to interpolate there.
        good &= ~in_gap(traj.state[:, 0], t)
    # Withheld epochs in time order: each window's are a slice.
    lo = np.searchsorted(t, [a for a, _ in windows], side="left")
    hi = np.searchsorted(t, [b for _, b in windows], side="left")
    # The scoring epochs of each window (indices into its slice, not a full mask) ...
    picks = [i + np.flatnonzero(good[i:j]) for i, j in zip(lo, hi, strict=True)]
    every = np.concatenate(picks) if picks else np.zeros(0, int)
    if every.size == 0:
        return []
    # ... and the solution there in one interpolation (one spline through the solution,
    # not one a window).
    lat, lon, h = antenna_north_east(traj, lever_arm_b, t[every])
    mm, nn = _core.radii(lat)
    dn = (lat - withheld.lat_rad[every]) * (mm + h)
    de = (lon - withheld.lon_rad[every]) * (nn + h) * np.cos(lat)
    out = []
    ends = np.cumsum([m.size for m in picks])
    for (a, b), m, end in zip(windows, picks, ends, strict=True):
        if m.size:
            out.append(Deviation(a, b, m, dn[end - m.size : end], de[end - m.size : end]))
    return out


def score(
    traj: Trajectory,
    withheld: GnssPositions,
    windows: list[tuple[float, float]],
    lever_arm_b: tuple[float, float, float],
) -> list[WindowScore]:
    """Per window with scoring epochs (:func:`deviations`): RMS and maximum."""
    out = []
    for w in deviations(traj, withheld, windows, lever_arm_b):
        d = np.hypot(w.north_m, w.east_m)
        out.append(
            WindowScore(
                start_s=w.start_s,
                end_s=w.end_s,
                epochs=int(d.size),
                rms_m=float(np.sqrt(np.mean(d**2))),
                max_m=float(d.max()),
            )
        )
    return out


def summary(scores: dict[str, list[WindowScore]]) -> dict[str, object]:
    """Per solution: the windows, and over all of them the RMS and the largest maximum."""
    out: dict[str, object] = {}
    for name, s in scores.items():
        if not s:
            continue
        n = np.array([w.epochs for w in s])
        rms = np.array([w.rms_m for w in s])
        out[name] = {
            "windows": [w.__dict__ for w in s],
            "rms_m": float(np.sqrt(np.sum(n * rms**2) / n.sum())),
            "max_m": float(max(w.max_m for w in s)),
            "worst_window_rms_m": float(rms.max()),
        }
    return out


__all__ = [
    "Deviation",
    "WindowScore",
    "antenna_north_east",
    "deviations",
    "inside",
    "outside",
    "repeating_windows",
    "score",
    "split",
    "summary",
]
