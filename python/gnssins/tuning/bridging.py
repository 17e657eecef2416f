"""The bridging objective of ``gnssins tune``: cross-validation of the GNSS prediction
across withheld windows (docs/algorithms.md, "Tuning for bridging").

The one-epoch-ahead likelihood judges a configuration by how well it predicts the next
GNSS epoch from all before it; errors correlated over seconds (a mis-estimated bias, a
heading error, a vehicle model off by a little) cost it little, and they are what
bridging an outage depends on. Here GNSS (positions, and the receiver's velocity and
heading with them) is withheld in windows of several lengths at many offsets, in
:data:`FOLDS` forward passes whose windows interleave, and the forward solution's antenna
position is scored at the withheld fixed epochs: per window, the horizontal RMS deviation.
The objective is the mean over the windows of minus its logarithm (the geometric mean of
the windows' RMS): each window counts once, whatever its epochs (which are correlated),
and a tenth better counts alike in a short window and a long one. A step of the search is
adopted only when its per-window gains are significant (a paired t over the windows,
:data:`MIN_T`). Beside it rms(deviation / sigma) tells whether the sigmas of the solution
in the outages stay honest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gnssins.config import ProcessConfig
from gnssins.io.gnss import GnssPositions
from gnssins.run import withhold
from gnssins.run.process import gnss_array
from gnssins.run.result import ProcessResult

#: Lengths of the withheld windows (s), taken in turn, one window per period (s) ...
LENGTHS_S = (10.0, 20.0, 30.0)
PERIOD_S = 60.0
#: ... in this many forward passes, each shifted by a period / FOLDS (the windows of the
#: passes interleave: every part of the record is withheld in some pass).
FOLDS = 4
#: No window begins before this (s after the first GNSS epoch): the alignment and the
#: first convergence are no bridging.
START_S = 60.0
#: Fewer scored windows than this: the record is too short to cross-validate.
MIN_WINDOWS = 6
#: A step is adopted when the mean of its per-window gains is this many standard errors
#: above zero (one-sided, about 99 %).
MIN_T = 2.33
#: Output rate (Hz) of the scored solution: the withheld epochs are interpolated in it.
RATE_HZ = 5.0
#: A window's mean squared deviation is taken as at least this (m^2): a window the solution
#: meets to the millimetre is no better than one met to a tenth of it.
TINY_M2 = 1e-6


def folds(t_first: float, t_last: float) -> list[list[tuple[float, float]]]:
    """The windows (GPS s) of each pass: pass ``k`` withholds from ``t_first + START_S +
    k PERIOD_S / FOLDS`` on, one window per period, of the :data:`LENGTHS_S` in turn
    (starting with the ``k``-th), each ending before the last epoch."""
    out = []
    for k in range(FOLDS):
        windows = []
        a = t_first + START_S + k * PERIOD_S / FOLDS
        j = k
        while True:
            b = a + LENGTHS_S[j % len(LENGTHS_S)]
            if b >= t_last:
                break
            windows.append((a, b))
            a += PERIOD_S
            j += 1
        out.append(windows)
    return out


@dataclass(frozen=True)
class Bridge:
    """The forward solution across the withheld windows of one or more passes."""

    #: Per window (in pass order), minus the log of the horizontal RMS deviation of its
    #: scored epochs (NaN: no scored epoch).
    window_score: np.ndarray
    #: Over every scored epoch: horizontal RMS and maximum (m), and rms(deviation /
    #: predicted sigma) per horizontal component.
    rms_m: float
    max_m: float
    rms_over_sigma: float
    epochs: int
    error: str | None = None

    @property
    def total(self) -> float:
        """The objective: the sum of the window scores (-inf for a refused run)."""
        if self.error is not None:
            return -math.inf
        return float(np.nansum(self.window_score))

    @property
    def windows(self) -> int:
        """Windows with a scored epoch."""
        return int(np.count_nonzero(np.isfinite(self.window_score)))

    @property
    def geometric_mean_m(self) -> float:
        """The windows' geometric mean RMS (m): the objective in metres."""
        return math.exp(-self.total / max(self.windows, 1))

    def summary(self) -> dict[str, Any]:
        """In user units, for the tuned config's notes and the report."""
        return {
            "windows": self.windows,
            "epochs": self.epochs,
            "geometric_mean_rms_m": self.geometric_mean_m,
            "forward_rms_m": self.rms_m,
            "forward_max_m": self.max_m,
            "rms_over_sigma": self.rms_over_sigma,
        }


def withheld_recording(
    rec: dict[str, Any], windows: list[tuple[float, float]]
) -> tuple[dict[str, Any], GnssPositions]:
    """The recording the filter gets (its GNSS positions, velocities and headings outside
    ``windows``) and the withheld positions."""
    kept, withheld = withhold.split(rec["gnss"], windows)
    out = {
        **rec,
        "gnss": kept,
        "vel": withhold.outside(rec["vel"], windows),
        "heading": withhold.outside(rec["heading"], windows),
    }
    return out, withheld


def refused(n_windows: int, error: str) -> Bridge:
    """The score of a candidate that did not run."""
    return Bridge(np.full(n_windows, np.nan), math.nan, math.nan, math.nan, 0, error)


def combine(parts: list[Bridge]) -> Bridge:
    """The passes of one configuration as one score (their windows in order)."""
    scores = np.concatenate([p.window_score for p in parts]) if parts else np.zeros(0)
    bad = [p.error for p in parts if p.error is not None]
    if bad:
        return refused(scores.size, bad[0])
    n = sum(p.epochs for p in parts)
    if n == 0:
        return Bridge(scores, math.nan, math.nan, math.nan, 0)

    def pooled(x: str) -> float:
        return math.sqrt(sum(p.epochs * getattr(p, x) ** 2 for p in parts if p.epochs) / n)

    return Bridge(
        scores,
        pooled("rms_m"),
        max(p.max_m for p in parts if p.epochs),
        pooled("rms_over_sigma"),
        n,
    )


def score(
    cfg: ProcessConfig,
    res: ProcessResult,
    withheld: GnssPositions,
    windows: list[tuple[float, float]],
) -> Bridge:
    """The forward solution of ``res`` (a pass of ``cfg`` with the GNSS in ``windows``
    withheld, :func:`withheld_recording`) scored at the withheld epochs."""
    traj = res.forward
    assert traj.sd is not None
    i = cfg.input
    r = gnss_array(withheld, *((1.0, 0.0) if i is None else (i.gnss_sd_scale, i.gnss_sd_floor_m)))
    devs = withhold.deviations(traj, withheld, windows, cfg.lever_arm.antenna())
    by_start = {w.start_s: w for w in devs}
    score = np.full(len(windows), np.nan)
    d2, z2 = [], []
    for k, (a, _) in enumerate(windows):
        w = by_start.get(a)
        if w is None:
            continue
        t = withheld.time_s[w.index]
        dd = w.north_m**2 + w.east_m**2
        score[k] = -0.5 * math.log(max(float(np.mean(dd)), TINY_M2))
        # rms(deviation / sigma): the solution's sigma (the IMU's: the lever arm's share is
        # the attitude's, small) and the epoch's, independent.
        s_n = np.interp(t, traj.state[:, 0], traj.sd[:, 0]) ** 2 + r[w.index, 4] ** 2
        s_e = np.interp(t, traj.state[:, 0], traj.sd[:, 1]) ** 2 + r[w.index, 5] ** 2
        d2.append(dd)
        z2.append(0.5 * (w.north_m**2 / s_n + w.east_m**2 / s_e))
    if not d2:
        return Bridge(score, math.nan, math.nan, math.nan, 0)
    d = np.concatenate(d2)
    return Bridge(
        score,
        float(np.sqrt(np.mean(d))),
        float(np.sqrt(d.max())),
        float(np.sqrt(np.mean(np.concatenate(z2)))),
        int(d.size),
    )


def paired_t(candidate: Bridge, current: Bridge) -> float:
    """The mean per-window gain of ``candidate`` over ``current`` in standard errors (over
    the windows both scored; -inf when the candidate did not run)."""
    if candidate.error is not None:
        return -math.inf
    g = candidate.window_score - current.window_score
    g = g[np.isfinite(g)]
    if g.size < 2:
        return math.nan
    sd = float(np.std(g, ddof=1))
    if sd == 0.0:
        return math.inf if g.mean() > 0 else 0.0
    return float(g.mean() / (sd / math.sqrt(g.size)))


__all__ = [
    "FOLDS",
    "LENGTHS_S",
    "MIN_T",
    "MIN_WINDOWS",
    "PERIOD_S",
    "Bridge",
    "combine",
    "folds",
    "paired_t",
    "refused",
    "score",
    "withheld_recording",
]
