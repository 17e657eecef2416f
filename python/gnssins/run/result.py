"""What a run produces: the result of the passes (:class:`ProcessResult`), its alignment,
and the one-line texts of its summary that the console and the report both show."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gnssins.io.trajectory import Trajectory
from gnssins.run.deviation import state_deviation
from gnssins.run.quality import Verdict
from gnssins.units import MGON


@dataclass(frozen=True)
class Alignment:
    """Initial alignment: the coarse (static) result and the filter's refined attitude at
    the end of the first rest, with standard deviations (rad)."""

    coarse_euler: np.ndarray | None
    coarse_sd: np.ndarray | None
    interval: tuple[float, float] | None
    aligned_time: float | None
    aligned_euler: np.ndarray | None
    aligned_sd: np.ndarray | None
    #: "static", "in_motion", "dual_antenna" or "given".
    method: str = "static"
    #: In motion: the GNSS window used, the speed there, and the attitude with its sigma
    #: at the window's middle (before the filter).
    motion_window: tuple[float, float] | None = None
    motion_speed_mps: float | None = None
    motion_euler: np.ndarray | None = None
    motion_sd: np.ndarray | None = None
    #: The window's slowest quarter (m/s) and its quarters' largest angle from its
    #: course (rad), and whether it was the track's own best window (none met the
    #: ``[alignment]`` settings).
    motion_slowest_mps: float | None = None
    motion_turn_rad: float | None = None
    motion_own: bool = False


@dataclass(frozen=True)
class ProcessResult:
    """Everything a run produces (SI units)."""

    #: The final solution with standard deviations: the smoothed one when smoothing ran,
    #: else the forward one.
    trajectory: Trajectory
    #: The forward and (when run) the reverse pass.
    forward: Trajectory
    reverse: Trajectory | None
    #: Whether ``trajectory`` is smoothed; if not although asked for, why.
    smoothed: bool
    smoothing_note: str | None
    #: (m, n_states) standard deviations of the error states of ``trajectory``; names in
    #: ``state_names``.
    state_sd: np.ndarray
    state_names: list[str]
    #: (m, 15) error estimates of ``trajectory``: accel bias (m/s^2), gyro drift
    #: (rad/s), accel and gyro scale factors, the correction to ``lever_arm_b`` (m).
    imu_errors: np.ndarray
    #: (k, 15) of the forward pass: time, kind, innovation (3), innovation sd (3),
    #: normalized, accepted, forced, ln det S (the innovation covariance), label (a
    #: satellite's: its system letter's code times 256 plus its number; 0 for none), and
    #: the record's exact log-likelihood terms: a normalized innovation and a log
    #: variance (for a satellite those given the epoch's satellites before it; they sum
    #: to the epoch's ``nu^T S^-1 nu`` and ``ln det S``, the marginal ones do not).
    innovations: np.ndarray
    #: The same of the reverse pass, when it ran ((0, 15) otherwise).
    reverse_innovations: np.ndarray
    static_intervals: np.ndarray
    alignment: Alignment
    #: Alignment of the reverse pass (in the final rest), when run.
    reverse_alignment: Alignment | None
    gnss_outside: int
    seconds: float
    #: IMU epochs per output epoch of the arrays.
    decimation: int
    #: What the readers repaired (bridged IMU gaps, ...), one line each.
    input_notes: tuple[str, ...] = ()
    #: Scores against withheld GNSS epochs (:func:`gnssins.run.withhold.summary`), when any.
    withheld: dict[str, Any] | None = None
    #: The verdict on the run (:mod:`gnssins.run.quality`), set by :func:`process_file`.
    verdict: Verdict | None = None
    #: The configured antenna lever arm, body frame (m).
    lever_arm_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: Most bytes of stored pass states the smoother kept in its temporary file.
    spilled_bytes: int = 0
    #: GPS week of the times (when the GNSS file tells it) and the folder of the config
    #: (for the relative paths of config.resolved.toml), set by :func:`process_file`.
    gps_week: int | None = None
    config_dir: str | None = None
    #: The SBET and smrmsg records the ``events`` of :func:`run` need (the solution
    #: around each event, from the passes: :func:`gnssins.products.export.EventSolution`).
    event_records: tuple[np.ndarray, np.ndarray] | None = None
    #: Sensor products written (one line each), set by :func:`process_file`.
    sensor_products: tuple[str, ...] = ()
    #: The RTKLIB summary of a ``[gnss_raw]`` run (:class:`gnssins.gnss.raw.GnssSummary`).
    gnss_raw: dict[str, Any] | None = None
    #: Tight coupling: the satellites' directions from the first GNSS position, (k, 4):
    #: GPS s, label (system letter's code times 256 plus the number), azimuth and
    #: elevation (rad); None otherwise.
    sky: np.ndarray | None = None

    def lever_arm_estimate(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The antenna lever arm estimated by the lever-arm block (m, body frame) and
        its sigma, at the last epoch (for a smoothed solution every epoch carries the
        estimate from all the data); None without the block."""
        if "lever_arm_x" not in self.state_names:
            return None
        j = self.state_names.index("lever_arm_x")
        value = np.asarray(self.lever_arm_b, dtype=float) + self.imu_errors[-1, 12:15]
        return value, self.state_sd[-1, j : j + 3]

    def rejections(self) -> np.ndarray:
        """Rows of ``innovations`` that the gate rejected."""
        return self.innovations[self.innovations[:, 9] < 0.5]

    def separation(self) -> np.ndarray | None:
        """Forward minus reverse at the output epochs, (m, 9) as
        :func:`gnssins.run.deviation.state_deviation`; None without a reverse pass."""
        if self.reverse is None:
            return None
        return state_deviation(self.forward.state, self.reverse.state)

    def separation_ratio(self) -> np.ndarray | None:
        """rms(separation / sigma) per component (9), the sigma that of the difference of
        two independent passes; about 1 when both passes' sigmas are honest. None without
        a reverse pass."""
        sep = self.separation()
        if sep is None or self.reverse is None or self.reverse.sd is None:
            return None
        assert self.forward.sd is not None
        sep = sep.copy()
        sep[:, 6:9] *= MGON
        sd = np.hypot(self.forward.sd, self.reverse.sd)
        return np.sqrt(np.mean((sep / np.maximum(sd, 1e-15)) ** 2, axis=0))


#: How the summary lines call the measurement kinds (others by their own name).
KIND_TEXT = {
    "gnss_velocity": "velocities",
    "zupt": "zero-velocity updates",
    "heading": "headings",
    "nhc": "constraints",
    "baro": "barometric heights",
    "gnss_pseudorange": "pseudoranges",
    "gnss_range_rate": "range rates",
    "gnss_carrier_delta": "carrier phase differences",
}


def measurements_text(m: dict[str, dict[str, int]]) -> str:
    """One line of a pass's measurement counts (:func:`measurement_counts`): GNSS
    positions, and the other kinds (but the zero angular rate updates, which come with the
    zero-velocity ones) that were used or rejected, in the core's order."""
    g = m["gnss_position"]
    parts = [f"GNSS {g['used']} used, {g['rejected']} rejected"]
    for key, k in m.items():
        if key in ("gnss_position", "zaru"):
            continue
        name = KIND_TEXT.get(key, key.replace("_", " "))
        if k["used"] or k["rejected"]:
            parts.append(
                f"{k['used']} {name}" + (f" ({k['rejected']} rejected)" if k["rejected"] else "")
            )
    return "; ".join(parts)


def lever_arm_text(la: dict[str, Any]) -> str:
    """One line for the summary tables: the estimated antenna lever arm with its sigma
    and the configured one (summary.json's "lever_arm")."""
    pairs = zip(la["estimated_m"], la["sd_m"], strict=True)
    est = ", ".join(f"{v:.3f} +- {e:.3f}" for v, e in pairs)
    given = ", ".join(f"{v:.3f}" for v in la["configured_m"])
    return f"x, y, z {est} m (configured {given} m)"


def alignment_text(al: dict[str, Any]) -> str:
    """One line for the summary tables: the method, the attitude at the end of the first
    rest (when there was one) and, in motion, the window and the convergence."""
    parts = []
    if "aligned_deg" in al:
        r, p, h = al["aligned_deg"]
        sr, sp, sh = al["aligned_sd_mgon"]
        parts.append(
            f"roll {r:.4f}, pitch {p:.4f}, heading {h:.4f} deg at {al['aligned_time_s']:.1f} s "
            f"(sd {sr:.1f} / {sp:.1f} / {sh:.1f} mgon)"
        )
    if "motion_window_s" in al:
        a, _ = al["motion_window_s"]
        text = (
            f"course {al['motion_deg'][2]:.2f} deg at {a:.1f} s, {al['motion_speed_mps']:.1f} m/s"
        )
        if "converged_after_s" in al:
            text += (
                f"; heading converged {al['converged_after_s']:.0f} s after the motion began "
                f"(sd {al['converged_heading_sd_deg']:.3f} deg; "
                f"{al['heading_sd_60s_deg']:.3f} deg after 60 s)"
            )
        parts.append(text)
    return f"{al['method']}: " + "; ".join(parts)
