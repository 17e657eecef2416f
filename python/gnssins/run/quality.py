"""The verdict on every ``process`` run: pass, doubtful or failed, with the reasons.

A run can finish and write a trajectory that nobody should use: GNSS in UTC against an
IMU in GPS time (18 s apart) leaves most epochs rejected, an IMU mounted upside down
aligns to a roll of 180 deg. The verdict reads four signs (thresholds below,
docs/algorithms.md "Verdict"): the share of GNSS positions the gate rejected, the
normalized innovations of the accepted GNSS positions (rms per component, 1 for a
consistent filter), the forward-minus-reverse separation against its sigma (every
component), and the plausibility of the alignment; when the GNSS fits badly it also
looks for a gross clock offset between IMU and GNSS by cross-correlating the yaw rate
with the GNSS course rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gnssins.io.gnss import GnssPositions
from gnssins.run.measurements import kind_code
from gnssins.units import DEG

#: Share of rejected GNSS positions above which a run is doubtful / failed.
REJECTED_DOUBTFUL = 0.05
REJECTED_FAILED = 0.25
#: rms(normalized GNSS position innovation per component) outside [low, high] is
#: doubtful, above FAILED failed.
NIS_LOW = 0.3
NIS_HIGH = 2.0
NIS_FAILED = 4.0
#: Largest rms(separation / sigma) of the nine components (position, velocity,
#: attitude): doubtful / failed above.
SEPARATION_DOUBTFUL = 2.5
SEPARATION_FAILED = 5.0
#: A rest attitude with |roll| or |pitch| above this (deg) is an axes or mounting mistake.
UPSIDE_DOWN_DEG = 90.0
#: A yaw-rate / course-rate lag beyond this (s) is a clock offset (when the correlation
#: tells a lag at all: kinematics.LAG_CORRELATION).
CLOCK_LAG_S = 0.5
#: Process exit status of a failed verdict (after the products are written).

LEVELS = ("pass", "doubtful", "failed")


@dataclass
class Verdict:
    """The verdict and why."""

    level: str = "pass"
    reasons: list[str] = field(default_factory=list)
    figures: dict[str, float] = field(default_factory=dict)

    def worse(self, level: str, reason: str) -> None:
        """Records a reason; the verdict is the worst level seen."""
        self.reasons.append(f"{level}: {reason}")
        if LEVELS.index(level) > LEVELS.index(self.level):
            self.level = level

    def line(self) -> str:
        """One line for the console."""
        if not self.reasons:
            return "pass"
        return f"{self.level}: {'; '.join(r.split(': ', 1)[1] for r in self.reasons)}"

    def to_json(self) -> dict[str, Any]:
        """For summary.json."""
        return {"verdict": self.level, "reasons": self.reasons, "figures": self.figures}


def judge(result: Any) -> Verdict:
    """The verdict on a :class:`gnssins.run.process.ProcessResult` (without the clock check,
    which needs the inputs: :func:`clock_check`)."""
    v = Verdict()
    inn = result.innovations
    g = inn[inn[:, 1] == kind_code("gnss_position")]
    if g.shape[0]:
        rejected = float(np.mean(g[:, 9] < 0.5))
        # Of the accepted updates: the rejected outliers are counted above.
        d = g[:, 8][np.isfinite(g[:, 8]) & (g[:, 9] > 0.5)]
        nis = float(np.sqrt(np.mean(d**2) / 3.0)) if d.size else float("nan")
        v.figures |= {"gnss_rejected_share": rejected, "gnss_rms_normalized": nis}
        if rejected > REJECTED_FAILED:
            v.worse("failed", f"{rejected:.0%} of the GNSS positions rejected")
        elif rejected > REJECTED_DOUBTFUL:
            v.worse("doubtful", f"{rejected:.1%} of the GNSS positions rejected")
        if nis > NIS_FAILED:
            v.worse("failed", f"GNSS innovations {nis:.1f} x their sigma (rms)")
        elif not NIS_LOW <= nis <= NIS_HIGH:
            v.worse("doubtful", f"GNSS innovations {nis:.2f} x their sigma (rms)")
    ratio = result.separation_ratio()
    if ratio is not None:
        worst = float(np.max(ratio))
        v.figures["separation_over_sigma_max"] = worst
        if worst > SEPARATION_FAILED:
            v.worse("failed", f"forward and reverse {worst:.1f} x their sigma apart")
        elif worst > SEPARATION_DOUBTFUL:
            v.worse("doubtful", f"forward and reverse {worst:.1f} x their sigma apart")
    a = result.alignment
    euler = a.coarse_euler if a.coarse_euler is not None else result.forward.state[0, 7:10]
    roll, pitch = (float(x) / DEG for x in euler[:2])
    if max(abs(roll), abs(pitch)) > UPSIDE_DOWN_DEG:
        v.worse(
            "failed",
            f"the vehicle aligns to roll {roll:.1f}, pitch {pitch:.1f} deg: the IMU axes or "
            "the mounting are wrong (upside down? check [imu_text] axes and [imu_mounting] "
            'rpy_deg, or set rpy_deg = "estimate" and run gnssins tune)',
        )
    return v


def clock_check(v: Verdict, imu: np.ndarray, gnss: GnssPositions, vel: np.ndarray | None) -> None:
    """When the GNSS fits badly: a gross IMU/GNSS clock offset, named."""
    if v.level == "pass" or len(gnss.time_s) < 3:
        return
    from gnssins.run import kinematics

    kin = kinematics.kinematics(gnss, vel)
    lag, corr = kinematics.yaw_rate_lag(imu, kin)
    v.figures |= {"yaw_rate_lag_s": lag, "yaw_rate_lag_correlation": corr}
    if lag is not None and abs(lag) > CLOCK_LAG_S:
        v.worse(
            "failed",
            f"the IMU clock is {lag:+.1f} s off the GNSS clock (yaw rate against GNSS course "
            f"rate, correlation {corr:.2f}): {clock_diagnosis(lag)}",
        )


def span_diagnosis(imu_t: tuple[float, float], gnss_t: tuple[float, float]) -> str:
    """Why the GNSS epochs may lie outside the IMU record: a week off, ms read as s."""
    from gnssins.units import WEEK_S

    d = 0.5 * (gnss_t[0] + gnss_t[1]) - 0.5 * (imu_t[0] + imu_t[1])
    if abs(abs(d) - WEEK_S) < 0.5 * WEEK_S and abs(d) > 0.5 * WEEK_S:
        return "; a GPS week off? (seconds of week against continuous time)"
    imu_span, gnss_span = imu_t[1] - imu_t[0], gnss_t[1] - gnss_t[0]
    if gnss_span > 0 and imu_span > 0 and not 0.01 < imu_span / gnss_span < 100:
        return f"; the IMU spans {imu_span:.4g} s, the GNSS {gnss_span:.4g} s: ms read as s?"
    return f"; {clock_diagnosis(d)}" if abs(d) > 1.0 else ""


def clock_diagnosis(offset_s: float) -> str:
    """What a gross clock difference most likely is."""
    if abs(abs(offset_s) - 18.0) < 1.5:
        return "UTC against GPS time (18 leap seconds since 2017)?"
    if abs(abs(offset_s) - 604800.0) < 100.0:
        return "a GPS week off?"
    return "a different time base (local time, ms read as s, a logger delay)?"


__all__ = ["Verdict", "clock_check", "clock_diagnosis", "judge", "span_diagnosis"]
