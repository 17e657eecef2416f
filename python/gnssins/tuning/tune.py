"""``gnssins tune``: fit the configuration to the recording it names.

In order (docs/algorithms.md, "Tuning"): the mounting's axis permutation from the
specific force at rest and the along-track acceleration (:mod:`gnssins.run.kinematics`); the
IMU time offset by the innovation log-likelihood of the forward filter over +-0.5 s,
refined to a few ms; the rest detector, turn-on biases and white noise per axis from the
rests; the small misalignment of a ground vehicle from its body-frame velocity; then the
process and measurement noise by maximising the (robust) innovation log-likelihood, one
parameter at a time on log scales within physical bounds, many forward passes in
parallel; then (``objective = "bridging"``, the default) that noise once more for the
prediction of GNSS withheld in windows (:mod:`gnssins.tuning.bridging`); the antenna
lever arm; the in-motion alignment's window and heading sigma from the tuned solution's
track. The result is a complete config whose every changed key carries its old value and
its evidence.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gnssins import _core, engine
from gnssins.config import (
    ESTIMATE,
    IMU_PROFILES,
    ImuSection,
    ProcessConfig,
    load_config,
    per_axis,
)
from gnssins.errors import InputError
from gnssins.io._util import atomic_file
from gnssins.io.gnss import GnssPositions
from gnssins.run import kinematics
from gnssins.run.inputs import Recording, read_recording, vehicle_imu
from gnssins.run.measurements import MEASUREMENT_KINDS, RANGE_KINDS, kind_code
from gnssins.run.process import ProcessResult, run, within_gnss
from gnssins.run.quality import clock_diagnosis
from gnssins.tuning import bridging
from gnssins.units import DEG

#: What a candidate run may end with and still be only a refused candidate: bad input
#: for that configuration. gnssins' own faults (``InternalError``) are raised as they are.
CANDIDATE_REFUSED = (InputError, ValueError)

#: Normalized innovations above this count linearly in the objective (Huber), so a few
#: outliers do not decide the noise (sigma units).
HUBER_C = 3.0
#: The time-offset scan: +-this (s) around the start, in steps of ...
OFFSET_SCAN_S = 0.5
OFFSET_STEP_S = 0.05
#: ... then refined to this (s); after the noise, again within +-REFINE_S.
OFFSET_TOLERANCE_S = 0.0005
REFINE_S = 0.06
#: Factors of the first and the later sweeps of the noise search (log-spaced).
FIRST_FACTORS = (1.0 / 16.0, 0.25, 4.0, 16.0)
LATER_FACTORS = (0.5, 2.0**-0.5, 2.0**0.5, 2.0)
SWEEPS = 2
#: The covariance of a tuning pass is propagated at least this far apart (s; besides at
#: every measurement): the propagation is most of a pass's time, and the likelihood
#: hardly depends on it (docs/algorithms.md, "Tuning"). The tuned configuration keeps its
#: own ``covariance_interval_s``.
TUNING_COVARIANCE_INTERVAL_S = 0.1
#: A mounting candidate within this of the best log-likelihood is as good: the 99 % point
#: of the likelihood-ratio test with one degree of freedom (chi-square 6.63 / 2).
MIN_GAIN = 3.32
#: Family-wise level of the noise search: a parameter moves only for a gain of the
#: log-likelihood above the (1 - level / tests) point of the likelihood-ratio test with one
#: degree of freedom, the tests being every parameter of every sweep (Bonferroni; about 6
#: for 15 parameters in 2 sweeps). A flat profile (a weakly observable parameter) keeps
#: its value: at 99 % per test a MEMS gyro's Gauss-Markov variance moved 14x down on a
#: gain of 5.7 and left the attitude sigmas 1.46x too small (the true model's 1.15).
FAMILY_LEVEL = 0.01


def family_gain(tests: int) -> float:
    """The log-likelihood gain one of ``tests`` noise-search steps must exceed."""
    # The chi-square quantile through scipy.special (scipy.stats takes a second to import).
    from scipy.special import chdtri

    return 0.5 * float(chdtri(1, FAMILY_LEVEL / max(tests, 1)))


#: White noise never goes below this share of what the rests measured (the Allan
#: deviation's own scatter over a few minutes of rest) ...
REST_NOISE_FLOOR = 0.7
#: ... and has a log-normal prior around it with this factor as one sigma: motion adds
#: vibration (the car: 3x), but a flat likelihood (a navigation-grade z gyro against 2 cm
#: GNSS: +4 to +6 for 8x on one seed of three, -3 on another) must not move it far.
PRIOR_FACTOR = 2.0
#: The prior of the Gauss-Markov parameters around the grade's values: one sigma a factor
#: 2 (of the standard deviation; of 1/tau). Their profiles are flat where the process
#: lies below the white noise (a navigation IMU against 2 cm GNSS: a 290x variance move
#: by chance; a MEMS gyro 55x at a factor 4), and a grade's datasheet values are a fair
#: guess.
MODEL_PRIOR_FACTOR = 2.0
#: A record without turns at speed is airborne when it rises this far above its start (m).
AIRBORNE_RISE_M = 10.0
#: After an in-motion alignment the objective starts this long after its window (s).
ALIGNMENT_SETTLE_S = 60.0
#: Lower bounds of [input] gnss_sd_scale (see _parameters): for the solution's own
#: per-epoch sigmas, and for one configured sigma (the file having none).
MIN_GNSS_SD_SCALE = 1.0
MIN_GNSS_SD_SCALE_CONFIGURED = 0.5
#: ... and for the solution's own sigmas when they are those of a code solution
#: (single point, DGPS: median horizontal sigma above CODE_SOLUTION_SD_M), which RTKLIB
#: states several times too large (4-12 m against errors of about 1 m): the likelihood
#: may then bring them down by a factor 10.
MIN_GNSS_SD_SCALE_CODE = 0.1
CODE_SOLUTION_SD_M = 1.0


def gnss_sd_scale_low(gnss: GnssPositions) -> float:
    """The lower bound of ``[input] gnss_sd_scale`` for this solution (see the bounds)."""
    if not gnss.sd_from_file:
        return MIN_GNSS_SD_SCALE_CONFIGURED
    if float(np.median(gnss.sd_neu_m[:, :2])) > CODE_SOLUTION_SD_M:
        return MIN_GNSS_SD_SCALE_CODE
    return MIN_GNSS_SD_SCALE


#: Speeds (m/s) above which the body-frame velocity tells a ground vehicle's
#: misalignment.
MISALIGNMENT_SPEED_MPS = 3.0
#: Prior sigma per axis (m) of an antenna lever arm to estimate, from zero: antennas sit
#: within a few metres of the IMU.
LEVER_ARM_PRIOR_SD_M = 2.0
#: The lever arm is estimated only from GNSS positions whose median horizontal sigma is
#: this or better (m): RTK / PPK class.
LEVER_ARM_MAX_GNSS_SD_M = 0.1
#: A lever-arm axis whose estimate keeps a larger sigma (m) is named as not observable.
LEVER_ARM_OBSERVABLE_SD_M = 0.05
#: Re-estimated until the velocity is this close to x (rad), at most this often.
MISALIGNMENT_TOLERANCE_RAD = 0.05 * math.pi / 180.0
MISALIGNMENT_ITERATIONS = 3
#: Output rate of the solution the vehicle-dynamics regression reads (Hz): its
#: accelerations are velocity differences over this interval.
DYNAMICS_RATE_HZ = 10.0
#: Bounds of a slip or suspension-pitch coefficient the tuner adopts (deg per m/s^2):
#: beyond them the regression has fitted something else (config bounds are wider).
DYNAMICS_MAX_DEG_PER_MPS2 = 2.0
#: Smallest |t| of a slip or suspension-pitch coefficient the tuner adopts (about the
#: two-sided 99.7 % point).
DYNAMICS_MIN_T = 3.0

#: Output rate (Hz) of the solution whose heading minus course sets the in-motion
#: alignment's heading sigma (a walker's hand swings at about 1 Hz).
HEADING_COURSE_RATE_HZ = 10.0
#: At least this much motion (s) must qualify for that statistic.
HEADING_COURSE_MIN_S = 30.0


# --------------------------------------------------------------------------------------
# One evaluation: a forward pass and its innovation log-likelihood.


@dataclass(frozen=True)
class Evaluation:
    """The forward pass of one candidate configuration."""

    #: The objective: the robust innovation log-likelihood (:func:`loglik`).
    loglik: float
    #: Per measurement kind: updates, rejected, rms(normalized / sqrt(dim)).
    stats: dict[str, tuple[int, int, float]]
    error: str | None = None
    #: Share of the epochs above MISALIGNMENT_SPEED_MPS whose body-frame velocity points
    #: within 45 deg of +x (NaN without such epochs): the vehicle moves forward.
    forward_share: float = math.nan
    #: GPS time (s) from which the innovations counted (-inf: all).
    t_cut: float = -math.inf


#: The measurement kinds that are data (their likelihood is the objective); zero-velocity,
#: zero-rate and non-holonomic updates are part of the model: their sigmas count by how
#: well the model then predicts the data.
DATA_KINDS = tuple(
    MEASUREMENT_KINDS.index(k)
    for k in ("gnss_position", "gnss_velocity", "heading", "baro", *RANGE_KINDS)
)


def loglik(innovations: np.ndarray) -> float:
    """The robust innovation log-likelihood of a pass (prediction-error decomposition):
    ``-1/2 sum (ln det S + rho(nu^T S^-1 nu))``, ``rho`` quadratic up to
    :data:`HUBER_C` and linear beyond (in the normalized innovation), over every update of
    the :data:`DATA_KINDS` the filter made or rejected. An epoch of satellites (one row
    each) counts by its rows' sequential terms (each satellite given the ones before
    it): their sum is the epoch's likelihood, the marginal rows' is not (the satellites
    share the clock and the position's uncertainty)."""
    d = innovations[:, 13]
    logdet = innovations[:, 14]
    ok = np.isfinite(d) & np.isfinite(logdet) & np.isin(innovations[:, 1], DATA_KINDS)
    return float(-0.5 * np.sum(logdet[ok] + _huber(d[ok])))


def _huber(d: np.ndarray) -> np.ndarray:
    return np.where(d <= HUBER_C, d**2, 2.0 * HUBER_C * d - HUBER_C**2)


def innovation_stats(innovations: np.ndarray) -> dict[str, tuple[int, int, float]]:
    """Per kind: updates, rejected, rms(normalized innovation / sqrt(components)) (1 for
    a consistent filter)."""
    out = {}
    for i, kind in enumerate(MEASUREMENT_KINDS):
        rows = innovations[innovations[:, 1] == i]
        if rows.shape[0] == 0:
            continue
        ok = np.isfinite(rows[:, 8])
        d = rows[ok, 8]
        # The components of each row: those with a sigma (the table pads with zeros).
        dims = np.count_nonzero(rows[ok, 5:8] > 0, axis=1)
        rms = float(np.sqrt(np.sum(d**2) / max(int(np.sum(dims)), 1))) if d.size else math.nan
        out[kind] = (int(rows.shape[0]), int(np.sum(rows[:, 9] < 0.5)), rms)
    return out


#: The recording of this worker process (set by :func:`_init_worker`).
_RECORDING: dict[str, Any] = {}


def _init_worker(
    imu: np.ndarray,
    gnss: GnssPositions,
    vel: np.ndarray | None,
    heading: np.ndarray | None,
    baro: np.ndarray | None = None,
    ranges_files: tuple[Path, list[Path]] | None = None,
) -> None:
    _RECORDING.update(
        imu=imu, gnss=gnss, vel=vel, heading=heading, baro=baro, ranges_files=ranges_files
    )


def _arrays(rec: Recording) -> dict[str, Any]:
    """A recording's arrays as :func:`_pass` and the workers take them (with tight
    coupling the paths of its observation files: the workers read them)."""
    return {
        "imu": rec.imu,
        "gnss": rec.gnss,
        "vel": rec.gnss_velocity,
        "heading": rec.heading,
        "baro": rec.baro,
        "ranges_files": rec.ranges_files,
    }


def _pass(cfg: ProcessConfig, rec: dict[str, Any] | None = None) -> ProcessResult:
    """The filter on a recording (default this worker's; sensor axes and clock) with the
    configuration's mounting and time offset, as ``process`` runs it: with tight
    coupling on the recording's observations with the candidate's ``[gnss_raw]``
    sigmas."""
    r = _RECORDING if rec is None else rec
    m = cfg.imu_mounting
    imu = vehicle_imu(r["imu"], m.rpy(), m.misalignment_deg, m.offset())
    imu = within_gnss(imu, r["gnss"], [])
    files = r.get("ranges_files")
    ranges = None
    if files is not None and cfg.gnss_raw is not None and cfg.gnss_raw.coupling == "tight":
        from gnssins.gnss import raw as gnss_raw

        ranges = gnss_raw.tight_settings(cfg.gnss_raw, *files)
    return run(
        cfg, imu, r["gnss"], r["vel"], heading=r["heading"], baro=r.get("baro"), ranges=ranges
    )


def evaluate(
    cfg_data: dict[str, Any], rec: dict[str, Any] | None = None, t_cut: float | None = None
) -> Evaluation:
    """The forward pass of a configuration (a validated config's data, mounting and
    time offset resolved) on ``rec`` (default: this process's recording), its
    likelihood over the innovations from ``t_cut`` (default: its own alignment's)."""
    try:
        res = _pass(ProcessConfig.model_validate(cfg_data), rec)
    except CANDIDATE_REFUSED as e:
        return Evaluation(-math.inf, {}, str(e))
    # The transient of an in-motion alignment is no evidence about the noise (its start
    # is a heuristic: the course for the heading): larger noise would win by converging
    # faster, and leave the heading noisier ever after.
    if t_cut is None:
        a = res.alignment
        t_cut = -math.inf
        if a.method == "in_motion" and a.motion_window is not None:
            t_cut = a.motion_window[1] + ALIGNMENT_SETTLE_S
    inn = res.innovations[res.innovations[:, 0] >= t_cut]
    return Evaluation(loglik(inn), innovation_stats(inn), None, _forward_share(res), t_cut)


def _forward_share(res: ProcessResult) -> float:
    st = res.forward.state
    fast = np.hypot(st[:, 4], st[:, 5]) > MISALIGNMENT_SPEED_MPS
    if not np.any(fast):
        return math.nan
    v = kinematics.body_velocity(st[fast])
    return float(np.mean(np.abs(np.arctan2(v[:, 1], v[:, 0])) < math.pi / 4))


def evaluate_bridge(
    cfg_data: dict[str, Any], windows: list[tuple[float, float]], rec: dict[str, Any] | None = None
) -> bridging.Bridge:
    """One pass of the bridging cross-validation (:mod:`gnssins.tuning.bridging`) of a
    configuration's data, GNSS withheld in ``windows``, on ``rec`` (default: this
    process's recording)."""
    cfg = ProcessConfig.model_validate(cfg_data)
    try:
        kept, withheld = bridging.withheld_recording(_RECORDING if rec is None else rec, windows)
        return bridging.score(cfg, _pass(cfg, kept), withheld, windows)
    except CANDIDATE_REFUSED as e:
        return bridging.refused(len(windows), str(e))


def without_products(cfg: ProcessConfig, rate_hz: float = 1.0) -> ProcessConfig:
    """The configuration with arrays at ``rate_hz`` at most and no products: no SBET, no
    report, so no sensors either (their products need the SBET)."""
    out = cfg.output.model_copy(update={"rate_hz": rate_hz, "sbet": False, "report": False})
    return cfg.model_copy(update={"output": out, "sensor": []})


def forward_only(cfg: ProcessConfig) -> ProcessConfig:
    """The configuration for a tuning pass: forward only, arrays at 1 Hz at most, no
    products, the covariance propagated at least :data:`TUNING_COVARIANCE_INTERVAL_S`
    apart."""
    c = without_products(cfg)
    dt = max(c.filter.covariance_interval_s, TUNING_COVARIANCE_INTERVAL_S)
    f = {"smooth": "off", "covariance_interval_s": dt}
    return c.model_copy(update={"filter": c.filter.model_copy(update=f)})


class Evaluator:
    """Runs candidate configurations: in this process, or in parallel as tasks on the
    distributed engine (:mod:`gnssins.engine`: a local cluster of ``workers`` processes,
    or the cluster at ``scheduler``), to which the recording goes once."""

    def __init__(self, rec: dict[str, Any], workers: int, scheduler: str | None = None) -> None:
        self.count = 0
        self.seconds = 0.0
        #: Where every evaluation's likelihood starts (GPS s; None: each its own
        #: alignment's), so that candidates are weighed on the same innovations.
        self.t_cut: float | None = None
        _init_worker(**rec)
        self._stack = contextlib.ExitStack()
        self._client: Any = None
        self._rec: Any = None
        if workers > 1 or scheduler is not None:
            self._client = self._stack.enter_context(engine.client(workers, scheduler))
            (self._rec,) = self._client.scatter([rec], broadcast=True)

    def map(self, cfgs: list[ProcessConfig]) -> list[Evaluation]:
        """The evaluations of these configurations, in order."""
        t0 = time.perf_counter()
        data = [forward_only(c).model_dump() for c in cfgs]
        if self._client is None or len(data) == 1:
            out = [evaluate(d, t_cut=self.t_cut) for d in data]
        else:
            futures = self._client.map(evaluate, data, rec=self._rec, t_cut=self.t_cut, pure=False)
            out = self._client.gather(futures)
        self.count += len(data)
        self.seconds += time.perf_counter() - t0
        return out

    def bridge(
        self, cfgs: list[ProcessConfig], folds: list[list[tuple[float, float]]]
    ) -> list[bridging.Bridge]:
        """The bridging scores of these configurations (a pass per fold each), in order."""
        t0 = time.perf_counter()
        out_cfg = [forward_only(c) for c in cfgs]
        data = [
            c.model_copy(
                update={"output": c.output.model_copy(update={"rate_hz": bridging.RATE_HZ})}
            ).model_dump()
            for c in out_cfg
        ]
        tasks = [(d, w) for d in data for w in folds]
        if self._client is None:
            parts = [evaluate_bridge(d, w) for d, w in tasks]
        else:
            futures = self._client.map(
                evaluate_bridge,
                [d for d, _ in tasks],
                [w for _, w in tasks],
                rec=self._rec,
                pure=False,
            )
            parts = self._client.gather(futures)
        self.count += len(tasks)
        self.seconds += time.perf_counter() - t0
        n = len(folds)
        return [bridging.combine(parts[k * n : (k + 1) * n]) for k in range(len(cfgs))]

    def close(self) -> None:
        """Lets the engine go (a local cluster stops)."""
        self._stack.close()


# --------------------------------------------------------------------------------------
# Changes and their evidence.


@dataclass
class Change:
    """One key the tuner set: section, key, old and new value, and why."""

    section: str
    key: str
    old: Any
    new: Any
    evidence: str


def _set(cfg: ProcessConfig, section: str, key: str, value: Any) -> ProcessConfig:
    sec = getattr(cfg, section)
    return cfg.model_copy(update={section: sec.model_copy(update={key: value})})


#: The evaluations of one profile step: values and log-likelihoods.
Profile = tuple[list[float], list[float]]


@dataclass
class Tuning:
    """The state of a tuning run: the current config, what changed, the evidence."""

    cfg: ProcessConfig
    changes: dict[tuple[str, str], Change] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: Parameter name -> its steps, each the (values, log-likelihoods) of the evaluations
    #: along it with the other parameters fixed (a sweep of the noise search; the scan
    #: and the refinement of the time offset).
    profiles: dict[str, list[Profile]] = field(default_factory=dict)

    def step(self, name: str) -> Profile:
        """A new step of ``name``'s profile."""
        s: Profile = ([], [])
        self.profiles.setdefault(name, []).append(s)
        return s

    #: What the rests measured, when there were rests.
    rest: kinematics.RestFit | None = None
    #: The error model the noise search starts from (the grade's), its priors' centre.
    start_imu: ImuSection | None = None
    #: The lower bound of the GNSS sigma scale (:func:`gnss_sd_scale_low`).
    gnss_sd_low: float = MIN_GNSS_SD_SCALE
    #: The estimated time offset's sigma (s), from the likelihood's curvature.
    time_offset_sd_s: float | None = None

    def set(self, section: str, key: str, value: Any, evidence: str) -> None:
        """Sets a key, remembering the first old value."""
        old = getattr(getattr(self.cfg, section), key)
        if isinstance(value, float):
            value = float(f"{value:.4g}")
        elif isinstance(value, tuple) and value and isinstance(value[0], float):
            value = tuple(float(f"{x:.4g}") for x in value)
        prev = self.changes.get((section, key))
        first_old = prev.old if prev is not None else old
        self.cfg = _set(self.cfg, section, key, value)
        if value == first_old:
            self.changes.pop((section, key), None)
            return
        self.changes[(section, key)] = Change(section, key, first_old, value, evidence)


# --------------------------------------------------------------------------------------
# The steps.


def _mounting(
    t: Tuning, ev: Evaluator, rec: Recording, kin: kinematics.Kinematics
) -> kinematics.AxisFit:
    """The axis permutation (when ``rpy_deg = "estimate"``): down from the specific force
    at rest; forward among the four axes left by a forward pass each, the one whose
    body-frame velocity points forward with the highest log-likelihood (the specific
    force's along-track correlation breaks a tie: a gyrocompassing IMU navigates equally
    well turned by 90 deg, and a helicopter's specific force stays along its rotor axis).
    A given mounting is checked the same way. Returns the evidence for the report."""
    cfg = t.cfg
    win = kinematics.windows(rec.imu, cfg.static_detection.window_s)
    cls = kinematics.classify(win, kin)
    rest_f = None
    if cls is not None and cls[0].sum() >= 3:
        rest_f = np.mean(win.mean_f[cls[0]], axis=0)
    fit = kinematics.fit_axes(rec.imu, kin, rest_f)
    if cfg.imu_mounting.rpy_deg != ESTIMATE:
        (e,) = ev.map([_probe(cfg)])
        if e.forward_share < 0.5:
            t.notes.append(
                f"with the given mounting the vehicle moves forward in {e.forward_share:.0%} of "
                'the epochs: is the forward axis right? (rpy_deg = "estimate" finds it)'
            )
        return fit
    cands = [c for c in kinematics.AXIS_PERMUTATIONS if np.allclose(c[2], fit.c_bs[2])]
    rpys = [_rpy_of(c) for c in cands]
    # Each candidate with each error model it could have (the config's, the grades'
    # with the rests' noise and biases): one that diverges tells nothing.
    models = _probe_models(cfg, rec.imu, win, cls)
    probes = [
        _probe(_set(cfg, "imu_mounting", "rpy_deg", r).model_copy(update={"imu": m}))
        for r in rpys
        for m in models
    ]
    flat = ev.map(probes)
    evs = [
        max(flat[i * len(models) : (i + 1) * len(models)], key=lambda e: e.loglik)
        for i in range(len(rpys))
    ]
    corr = [kinematics.forward_correlation(rec.imu, kin, c) for c in cands]
    # A solution that never goes faster than MISALIGNMENT_SPEED_MPS (a walk) cannot tell
    # forward from sideways (a nan share): it is kept, the likelihood decides.
    forward = [i for i, e in enumerate(evs) if not e.forward_share < 0.5] or list(range(len(evs)))
    best = max(forward, key=lambda i: evs[i].loglik)
    close = [i for i in forward if evs[i].loglik >= evs[best].loglik - MIN_GAIN]
    k = max(close, key=lambda i: corr[i])
    scores = "; ".join(
        f"{list(r)}: log-likelihood {e.loglik:.1f}, forward "
        + (
            f"{e.forward_share:.0%}"
            if not math.isnan(e.forward_share)
            else f"untold (never above {MISALIGNMENT_SPEED_MPS:g} m/s)"
        )
        + ", "
        f"along-track correlation {c:+.2f}"
        for r, e, c in zip(rpys, evs, corr, strict=True)
    )
    where = "at rest" if rest_f is not None else "over the record (no rest found)"
    t.set(
        "imu_mounting",
        "rpy_deg",
        rpys[k],
        f"down from the specific force {where} ({fit.down_angle_deg:.1f} deg off the axis); "
        f"forward by a forward pass each ({scores})",
    )
    fit = dataclasses.replace(
        fit,
        c_bs=cands[k],
        forward_correlation=corr[k],
        lateral_slope=kinematics.lateral_slope(rec.imu, kin, cands[k]),
    )
    return fit


def _probe_models(
    cfg: ProcessConfig,
    imu: np.ndarray,
    win: kinematics.Windows,
    cls: tuple[np.ndarray, np.ndarray] | None,
) -> list[ImuSection]:
    """The error models a mounting candidate is tried with: the configuration's, and each
    grade of ``gnssins init`` with the rests' white noise (the largest axis: the axes are
    not known yet) and bias sigmas on top."""

    fit = None if cls is None else kinematics.fit_rest(imu, win, *cls, cfg.filter.zupt_interval_s)
    out = [cfg.imu]
    for profile in IMU_PROFILES.values():
        upd = {k: v for k, (v, _) in _rest_imu(profile, fit).items()}
        for key in ("gyro_arw_deg_per_sqrt_h", "accel_vrw_mps_per_sqrt_h"):
            if key in upd:
                upd[key] = float(max(upd[key]))
        out.append(profile.model_copy(update=upd))
    return out


def _rpy_of(c_bs: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (deg, whole) of an axis permutation."""
    r, p, y = (float(round(x)) + 0.0 for x in np.degrees(kinematics.euler_from_dcm(c_bs)))
    return (r, p, y)


def _probe(cfg: ProcessConfig) -> ProcessConfig:
    """A configuration a pass can run: a time offset still to estimate taken as 0."""
    if cfg.imu_mounting.time_offset_s == ESTIMATE:
        return _set(cfg, "imu_mounting", "time_offset_s", 0.0)
    return cfg


def _vehicle(t: Tuning, rec: Recording) -> np.ndarray:
    m = t.cfg.imu_mounting
    offset = 0.0 if m.time_offset_s == ESTIMATE else m.offset()
    return vehicle_imu(rec.imu, m.rpy(), m.misalignment_deg, offset)


def _time_offset(
    t: Tuning, ev: Evaluator, rec: Recording, kin: kinematics.Kinematics
) -> dict[str, Any] | None:
    """The IMU time offset by the likelihood (when ``time_offset_s = "estimate"``)."""
    if t.cfg.imu_mounting.time_offset_s != ESTIMATE:
        return None
    imu = _vehicle(t, rec)
    lag, corr = kinematics.yaw_rate_lag(imu, kin)
    # Centred on the yaw-rate lag only where the correlation tells one.
    centre = round(lag) if lag is not None and abs(lag) > OFFSET_SCAN_S else 0.0
    if lag is not None and centre:
        t.notes.append(
            f"the IMU and GNSS clocks differ by about {lag:.1f} s (yaw rate against GNSS "
            f"course rate, correlation {corr:.2f}): {clock_diagnosis(lag)}"
        )
    grid = centre + np.arange(-OFFSET_SCAN_S, OFFSET_SCAN_S + 1e-9, OFFSET_STEP_S)
    step = t.step("time_offset_s")
    ll = _offset_logliks(t, ev, grid, step)
    k = int(np.argmax(ll))
    if not math.isfinite(ll[k]):
        raise InputError(
            f"tune: no time offset within {centre - OFFSET_SCAN_S:+g}..{centre + OFFSET_SCAN_S:+g}"
            " s lets the filter run"
        )
    best = _golden(t, ev, grid[max(0, k - 1)], grid[min(len(grid) - 1, k + 1)], step)
    t.set(
        "imu_mounting",
        "time_offset_s",
        round(float(best), 4),
        f"innovation log-likelihood over {centre - OFFSET_SCAN_S:+.2f}.."
        f"{centre + OFFSET_SCAN_S:+.2f} s, refined to {OFFSET_TOLERANCE_S * 1000:g} ms "
        + (
            f"(yaw-rate cross-correlation: {lag:+.1f} s)"
            if lag is not None
            else f"(the yaw-rate cross-correlation tells no lag: {corr:.2f})"
        ),
    )
    return {"lag_s": lag, "lag_correlation": corr}


def _offset_logliks(t: Tuning, ev: Evaluator, xs: Iterable[float], step: Profile) -> list[float]:
    """The log-likelihood at these time offsets (recorded in ``step``)."""
    xs = [float(x) for x in xs]
    cands = [_set(t.cfg, "imu_mounting", "time_offset_s", x) for x in xs]
    ys = [e.loglik for e in ev.map(cands)]
    step[0].extend(xs)
    step[1].extend(ys)
    return ys


def _golden(t: Tuning, ev: Evaluator, a: float, b: float, step: Profile) -> float:
    """The time offset of the highest log-likelihood in [a, b] by golden-section search
    to :data:`OFFSET_TOLERANCE_S` (the likelihood is smooth near its peak)."""
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, fd = _offset_logliks(t, ev, [c, d], step)
    while b - a > OFFSET_TOLERANCE_S:
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - phi * (b - a)
            (fc,) = _offset_logliks(t, ev, [c], step)
        else:
            a, c, fc = c, d, fd
            d = a + phi * (b - a)
            (fd,) = _offset_logliks(t, ev, [d], step)
    return c if fc > fd else d


def _rest_parts(t: Tuning, rec: Recording, kin: kinematics.Kinematics) -> kinematics.RestFit | None:
    """Detector thresholds, turn-on bias sigmas, white noise per axis, ZUPT/ZARU sigmas
    from the rests (the IMU in vehicle axes)."""
    imu = _vehicle(t, rec)
    cfg = t.cfg
    win = kinematics.windows(imu, cfg.static_detection.window_s)
    cls = kinematics.classify(win, kin)
    fit = None if cls is None else kinematics.fit_rest(imu, win, *cls, cfg.filter.zupt_interval_s)
    if fit is None:
        why = (
            "the GNSS speed is too noisy to tell rest"
            if cls is None
            else f"no rest of 5 s found ({0 if cls is None else int(cls[0].sum())} rest windows)"
        )
        t.notes.append(f"rest-based parts not tuned: {why}")
        return None
    ev = f"{fit.rest_windows} rest / {fit.motion_windows} moving windows of {win.window_s:g} s"
    t.set(
        "static_detection",
        "accel_sd_mps2",
        fit.accel_sd_mps2,
        f"rest p95 {fit.accel_p[0]:.3g}, motion p5 {fit.accel_p[1]:.3g} m/s^2 ({ev})",
    )
    t.set(
        "static_detection",
        "gyro_sd_deg_per_s",
        fit.gyro_sd_deg_per_s,
        f"rest p95 {fit.gyro_p[0]:.3g}, motion p5 {fit.gyro_p[1]:.3g} deg/s",
    )
    t.set(
        "static_detection",
        "gravity_tolerance_mps2",
        fit.gravity_tolerance_mps2,
        "1.5 x the 99th percentile of |mean f| - g at rest",
    )
    if t.cfg.filter.nhc:  # a ground vehicle
        t.set(
            "static_detection",
            "imu_alone_in_gnss_gaps",
            fit.imu_alone,
            "ground vehicle; the accelerometer spread "
            + ("tells" if fit.imu_alone else "does not tell")
            + " rest from motion (motion p5 over rest p95 "
            f"{fit.accel_p[1] / max(fit.accel_p[0], 1e-12):.1f}, needs "
            f"{kinematics.SEPARABLE_RATIO:g})",
        )
    for key, (value, why) in _rest_imu(cfg.imu, fit).items():
        t.set("imu", key, value, why)
    zupt = max(fit.zupt_sd_mps, 1e-4)
    t.set(
        "filter",
        "zupt_sd_mps",
        zupt,
        f"velocity change over {cfg.filter.zupt_interval_s:g} s at rest (RMS, largest axis)",
    )
    if cfg.filter.zaru:
        t.set(
            "filter",
            "zaru_sd_deg_per_s",
            max(fit.zaru_sd_deg_per_s, 1e-5),
            f"mean rate over {cfg.filter.zupt_interval_s:g} s at rest about its run mean (RMS "
            "over the axes) beyond the angle random walk's share, which the filter adds",
        )
    return fit


def _rest_imu(i: ImuSection, fit: kinematics.RestFit | None) -> dict[str, tuple[Any, str]]:
    """The [imu] keys the rests set on top of ``i``: white noise per axis, and turn-on
    bias sigmas where a sensor reads more at rest than ``i`` allows."""
    if fit is None:
        return {}
    allan = (
        "white noise per axis in the rests (the samples' sd where it agrees with the Allan "
        "deviation at 1 s, else the median periodogram in 0.5-5 Hz, which a narrow-band "
        "tremor or vibration does not raise; then scaled by the likelihood)"
    )
    out: dict[str, tuple[Any, str]] = {
        "gyro_arw_deg_per_sqrt_h": (fit.gyro_arw_deg_per_sqrt_h, allan),
        "accel_vrw_mps_per_sqrt_h": (fit.accel_vrw_mps_per_sqrt_h, allan),
    }
    if fit.gyro_bias_deg_per_h > i.gyro_bias_sd_deg_per_h:
        out["gyro_bias_sd_deg_per_h"] = (
            1.5 * fit.gyro_bias_deg_per_h,
            f"a gyro reads {fit.gyro_bias_deg_per_h:.4g} deg/h beyond the earth rate at rest",
        )
    if fit.accel_bias_micro_g > i.accel_bias_sd_micro_g:
        out["accel_bias_sd_micro_g"] = (
            1.5 * fit.accel_bias_micro_g,
            f"|f| at rest is {fit.accel_bias_micro_g:.4g} micro-g off normal gravity",
        )
    return out


def _grade(t: Tuning, ev: Evaluator, fit: kinematics.RestFit | None) -> None:
    """The error model to start the noise search from: the configuration's, or that of
    an IMU grade of ``gnssins init`` (with what the rests measured on top), whichever
    gives the highest log-likelihood: the search's factors cover a grade's neighbours,
    not a navigation-grade model on a MEMS sensor."""

    names = ["as given", *IMU_PROFILES]
    sections = [t.cfg.imu]
    for profile in IMU_PROFILES.values():
        upd = {k: v for k, (v, _) in _rest_imu(profile, fit).items()}
        sections.append(profile.model_copy(update=upd))
    evs = ev.map([t.cfg.model_copy(update={"imu": sec}) for sec in sections])
    lls = [e.loglik for e in evs]
    k = int(np.argmax(lls))
    if k == 0:
        return
    scores = ", ".join(f"{n} {ll:.1f}" for n, ll in zip(names, lls, strict=True))
    rest = _rest_imu(IMU_PROFILES[names[k]], fit)
    for key in ImuSection.model_fields:
        value = getattr(sections[k], key)
        why = f"the {names[k]} grade of gnssins init by the log-likelihood ({scores})"
        if key in rest:
            why = f"{rest[key][1]} (on the {names[k]} grade: {scores})"
        t.set("imu", key, value, why)


def _ground(
    t: Tuning, axes: kinematics.AxisFit, rec: Recording, kin: kinematics.Kinematics
) -> None:
    """The motion class with its evidence: on foot (steps in the specific force), wheeled
    (a ground vehicle that does not walk) or airborne; the non-holonomic constraints for
    wheeled vehicles only (a walker's hand swings and sways across the path)."""
    steps = kinematics.cadence(rec.imu, kin)
    if steps is not None and steps.on_foot:
        t.notes.append(f"motion class: on foot ({steps.evidence()})")
        if t.cfg.filter.nhc:
            t.set("filter", "nhc", False, f"on foot, not on wheels: {steps.evidence()}")
        return
    if axes.lateral_slope is None:
        # No turns at speed (a multicopter yaws on the spot): its height may tell.
        rise = float(np.max(rec.gnss.height_m) - rec.gnss.height_m[0])
        if rise > AIRBORNE_RISE_M:
            t.notes.append(
                f"motion class: airborne (rose {rise:.0f} m above its start; no turns at "
                "speed to weigh the lateral specific force)"
            )
        else:
            t.notes.append("motion class: not told (no steps, no turns at speed, no climb)")
        return
    cls = "wheeled" if axes.ground_vehicle else "airborne"
    t.notes.append(
        f"motion class: {cls} (lateral specific force {axes.lateral_slope:.2f} x the "
        "centripetal acceleration in turns"
        + ("" if steps is None else f"; no steps: {steps.evidence()}")
        + ")"
    )
    if axes.ground_vehicle and not t.cfg.filter.nhc:
        t.set(
            "filter",
            "nhc",
            True,
            f"a ground vehicle: lateral specific force {axes.lateral_slope:.2f} x the "
            "centripetal acceleration in turns (a banking aircraft: near 0)",
        )


def _body_velocity_angles(cfg: ProcessConfig) -> tuple[float, float, int] | None:
    """Median yaw and pitch (rad) of the body-frame velocity of the smoothed solution
    without NHC above :data:`MISALIGNMENT_SPEED_MPS`, and the epochs used."""

    c = _set(cfg, "filter", "nhc", False)
    if c.imu_mounting.time_offset_s == ESTIMATE:
        c = _set(c, "imu_mounting", "time_offset_s", 0.0)
    c = without_products(c)
    try:
        res = _pass(c)
    except CANDIDATE_REFUSED:
        return None
    s = res.trajectory.state
    fast = np.hypot(s[:, 4], s[:, 5]) > MISALIGNMENT_SPEED_MPS
    if fast.sum() < 20:
        return None
    v = kinematics.body_velocity(s[fast])
    yaw = np.arctan2(v[:, 1], v[:, 0])
    pitch = np.arctan2(-v[:, 2], np.hypot(v[:, 0], v[:, 1]))
    return float(np.median(yaw)), float(np.median(pitch)), int(fast.sum())


def _misalignment(t: Tuning) -> bool:
    """A ground vehicle's small misalignment (when the mounting is estimated): the
    rotation that turns its body-frame velocity onto the x axis (roll is not observable so
    and stays). Returns whether it changed."""
    if not (t.cfg.filter.nhc and t.changes.get(("imu_mounting", "rpy_deg"))):
        return False

    for _ in range(MISALIGNMENT_ITERATIONS):
        ang = _body_velocity_angles(t.cfg)
        if ang is None:
            t.notes.append("misalignment not tuned: too little motion above 3 m/s")
            return False
        yaw, pitch, n = ang
        m = t.cfg.imu_mounting
        roll = m.misalignment_deg[0] * DEG
        # The body-frame velocity direction u is R(mis) R(true)^T x: in the frame before
        # the misalignment w = R(mis)^T u = R(true)^T x. With R(true) = Rz(y) Ry(p) Rx(roll)
        # and q = Rx(roll) w = (cos y cos p, -sin y, cos y sin p) for any roll.
        u = np.array(
            [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)]
        )
        w = _core.dcm_from_euler(*np.radians(m.misalignment_deg)).T @ u
        q = _core.dcm_from_euler(roll, 0.0, 0.0) @ w
        mis = (roll, math.atan2(q[2], q[0]), math.atan2(-q[1], math.hypot(q[0], q[2])))
        t.set(
            "imu_mounting",
            "misalignment_deg",
            tuple(float(x) for x in np.degrees(mis)),
            f"the smoothed body-frame velocity without NHC (median over {n} epochs above "
            f"{MISALIGNMENT_SPEED_MPS:g} m/s) is along x; last correction "
            f"{np.degrees(yaw):+.2f} deg yaw, {np.degrees(pitch):+.2f} deg pitch; roll not "
            "observable so, kept",
        )
        if max(abs(yaw), abs(pitch)) < MISALIGNMENT_TOLERANCE_RAD:
            break
    return True


@dataclass(frozen=True)
class Coefficient:
    """A slip or suspension-pitch coefficient fitted by :func:`_dynamics_regression`."""

    #: deg per m/s^2.
    value: float
    #: Its t value: the estimate over its standard error, serial correlation counted
    #: (:func:`_regress`).
    t: float
    evidence: str


def _lag1(x: np.ndarray) -> float:
    """Lag-one autocorrelation of a series (0 for a constant one)."""
    x = x - x.mean()
    den = float(np.dot(x, x))
    return float(np.dot(x[:-1], x[1:]) / den) if den > 0 else 0.0


def _regress(y: np.ndarray, x: np.ndarray) -> tuple[float, float, float, float]:
    """Least squares ``y = x b``: the last coefficient, its t value, and the residual sd
    without and with the last regressor. The t value counts serial correlation: with
    lag-one autocorrelations ``r_e`` of the residuals and ``r_x`` of the last regressor
    (its part the others do not explain), the variance of an AR(1)-like series' estimate
    grows by ``(1 + r_x r_e) / (1 - r_x r_e)`` (Bartlett 1935): the sample counts as
    ``n (1 - r_x r_e) / (1 + r_x r_e)`` independent ones."""
    b, *_ = np.linalg.lstsq(x, y, rcond=None)
    r = y - x @ b
    without, *_ = np.linalg.lstsq(x[:, :-1], y, rcond=None)
    part, *_ = np.linalg.lstsq(x[:, :-1], x[:, -1], rcond=None)
    xr = x[:, -1] - x[:, :-1] @ part
    rho = min(max(_lag1(r) * _lag1(xr), 0.0), 0.999)
    n_eff = len(y) * (1.0 - rho) / (1.0 + rho)
    sxx = float(np.dot(xr, xr))
    sigma2 = float(np.dot(r, r)) / max(len(y) - x.shape[1], 1)
    se = math.sqrt(sigma2 / sxx * len(y) / n_eff) if sxx > 0 else math.inf
    t = float(b[-1] / se) if se > 0 else math.inf
    return float(b[-1]), t, float(np.std(y - x[:, :-1] @ without)), float(np.std(r))


def _dynamics_regression(cfg: ProcessConfig) -> tuple[Coefficient, Coefficient] | None:
    """Tyre slip and suspension pitch (deg per m/s^2) by least squares on the smoothed
    body-frame velocity without NHC above :data:`MISALIGNMENT_SPEED_MPS`, carried to the
    constrained point: sideways ``v_y + w_z x_p = m v_x + k_slip v_x a_y``, vertically
    ``v_z = m' v_x + k_pitch v_x a_x`` (``m``, ``m'`` what is left of the misalignment,
    ``x_p`` the point's distance ahead, ``w_z`` the yaw rate, ``a_b = C_bn dv_n/dt`` as
    the filter forms it). (A lever term beside the slip would be the same regressor in
    turns at one speed.)"""
    c = _set(cfg, "filter", "nhc", False)
    try:
        res = _pass(without_products(c, DYNAMICS_RATE_HZ))
    except CANDIDATE_REFUSED:
        return None
    s = res.trajectory.state
    t = s[:, 0]
    if len(t) < 3:
        return None
    v = kinematics.body_velocity(s)
    acc = np.gradient(s[:, 4:7], t, axis=0)
    a = kinematics.body_velocity(np.column_stack([s[:, :4], acc, s[:, 7:]]))
    yaw_rate = np.gradient(np.unwrap(s[:, 9]), t)
    fast = np.hypot(s[:, 4], s[:, 5]) > MISALIGNMENT_SPEED_MPS
    if fast.sum() < 50:
        return None
    vx, ay, ax = v[fast, 0], a[fast, 1], a[fast, 0]
    side = v[fast, 1] + yaw_rate[fast] * cfg.filter.nhc_point_m[0]
    head = (
        f"the smoothed body-frame velocity without NHC ({int(fast.sum())} epochs above "
        f"{MISALIGNMENT_SPEED_MPS:g} m/s) on forward speed x "
    )
    got = []
    for y, x, what, axis in (
        (side, np.column_stack([vx, vx * ay]), "lateral", "sideways"),
        (v[fast, 2], np.column_stack([vx, vx * ax]), "along-track", "vertical"),
    ):
        k, tv, before, after = _regress(y, x)
        value = math.degrees(k)
        got.append(
            Coefficient(
                value,
                tv,
                f"{head}{what} acceleration: {value:+.3f} deg per m/s^2, t {tv:.1f}; {axis} "
                f"sd {before:.3f} -> {after:.3f} m/s",
            )
        )
    return got[0], got[1]


def _vehicle_dynamics(t: Tuning, ev: Evaluator) -> None:
    """A ground vehicle's tyre slip and suspension pitch per acceleration (the NHC's
    expected values, :mod:`gnssins` core ``measurements::nhc``), fitted by regression
    (:func:`_dynamics_regression`). A coefficient is taken where the regression shows it
    (|t| of at least :data:`DYNAMICS_MIN_T`, within :data:`DYNAMICS_MAX_DEG_PER_MPS2`) and
    the forward log-likelihood does not fall by more than :data:`MIN_GAIN` with it (the
    GNSS data one second ahead say little about it, but must not speak against it)."""
    f = t.cfg.filter
    if not f.nhc:
        return
    fit = _dynamics_regression(t.cfg)
    if fit is None:
        t.notes.append("slip and suspension pitch not tuned: too little motion above 3 m/s")
        return
    keys = ("nhc_slip_deg_per_mps2", "nhc_pitch_deg_per_mps2")
    now = tuple(getattr(f, k) for k in keys)
    shown = [abs(c.t) >= DYNAMICS_MIN_T and abs(c.value) <= DYNAMICS_MAX_DEG_PER_MPS2 for c in fit]
    for name, c, ok in zip(("tyre slip", "suspension pitch"), fit, shown, strict=True):
        if not ok:
            t.notes.append(f"{name} not adopted: {c.evidence}")
    fitted = tuple(
        float(f"{c.value:.4g}") if ok else n for c, ok, n in zip(fit, shown, now, strict=True)
    )
    options = sorted({(a, b) for a in (now[0], fitted[0]) for b in (now[1], fitted[1])})
    if options == [now]:
        return
    evs = ev.map(
        [
            t.cfg.model_copy(
                update={"filter": f.model_copy(update=dict(zip(keys, o, strict=True)))}
            )
            for o in options
        ]
    )
    base = evs[options.index(now)].loglik

    def changed(o: tuple[float, float]) -> int:
        return sum(x != y for x, y in zip(o, now, strict=True))

    # The likelihood vetoes, it does not choose: the most coefficients changed, then the
    # higher likelihood.
    kept = [(changed(o), e.loglik, o) for o, e in zip(options, evs, strict=True)]
    _, ll, best = max(k for k in kept if k[1] >= base - MIN_GAIN)
    for key, value, old, c in zip(keys, best, now, fit, strict=True):
        if value != old:
            t.set(
                "filter",
                key,
                value,
                f"{c.evidence}; innovation log-likelihood {base:.1f} -> {ll:.1f}",
            )


@dataclass(frozen=True)
class Parameter:
    """A noise parameter searched on a log scale: where it lives, its bounds (in its
    config unit) and how a factor applies."""

    name: str
    section: str
    key: str
    low: float
    high: float
    #: The factor applies squared (a variance).
    squared: bool = False
    #: Of a per-axis value, the one axis the factor applies to (None: all).
    axis: int | None = None
    #: A measured value (the rests' white noise): a log-normal prior around it, sd
    #: ln(PRIOR_FACTOR), is added to the log-likelihood (None: no prior).
    prior: float | None = None
    #: One sigma of the prior, as a factor (of the standard deviation for a variance).
    prior_factor: float = 2.0

    def log_prior(self, x: float) -> float:
        """The prior's log density at ``x`` (up to a constant)."""
        if self.prior is None or self.prior <= 0 or x <= 0:
            return 0.0
        r = math.log(x / self.prior) / (2.0 if self.squared else 1.0)
        return -0.5 * (r / math.log(self.prior_factor)) ** 2


def _parameters(
    cfg: ProcessConfig,
    has_rest: bool,
    rest: kinematics.RestFit | None = None,
    start: ImuSection | None = None,
    gnss_sd_low: float = MIN_GNSS_SD_SCALE,
) -> list[Parameter]:
    """The noise parameters this configuration has. White noise measured in the rests is
    a floor (within :data:`REST_NOISE_FLOOR`) and a prior (:data:`PRIOR_FACTOR`): motion
    adds vibration, it removes none. The Gauss-Markov parameters have a wider prior
    (:data:`MODEL_PRIOR_FACTOR`) around the ``start`` model (the grade's)."""
    i, f = cfg.imu, cfg.filter
    out = []
    for name, key, high, measured in (
        (
            "gyro white noise",
            "gyro_arw_deg_per_sqrt_h",
            100.0,
            rest and rest.gyro_arw_deg_per_sqrt_h,
        ),
        (
            "accel white noise",
            "accel_vrw_mps_per_sqrt_h",
            30.0,
            rest and rest.accel_vrw_mps_per_sqrt_h,
        ),
    ):
        floor = [REST_NOISE_FLOOR * x for x in measured] if measured else [1e-4] * 3
        # Per axis where the rests found the axes different (vibration), else one value.
        if isinstance(getattr(i, key), tuple):
            out += [
                Parameter(
                    f"{name} {a}",
                    "imu",
                    key,
                    max(1e-4, floor[k]),
                    high,
                    axis=k,
                    prior=float(measured[k]) if measured else None,
                    prior_factor=PRIOR_FACTOR,
                )
                for k, a in enumerate("xyz")
            ]
        else:
            out.append(Parameter(name, "imu", key, max(1e-4, min(floor)), high))

    def gm(key: str) -> dict[str, Any]:
        if start is None:
            return {}
        return {"prior": float(getattr(start, key)), "prior_factor": MODEL_PRIOR_FACTOR}

    if "gyro_drift" in f.states and i.gyro_gm_sigma2_rad2_per_s2 > 0:
        out.append(
            Parameter(
                "gyro GM sigma",
                "imu",
                "gyro_gm_sigma2_rad2_per_s2",
                1e-24,
                1e-4,
                True,
                **gm("gyro_gm_sigma2_rad2_per_s2"),
            )
        )
    if "gyro_drift" in f.states and i.gyro_gm_beta_per_s > 0:
        out.append(
            Parameter(
                "gyro GM 1/tau", "imu", "gyro_gm_beta_per_s", 1e-5, 1.0, **gm("gyro_gm_beta_per_s")
            )
        )
    if "accel_bias" in f.states and i.accel_gm_sigma2_m2_per_s4 > 0:
        out.append(
            Parameter(
                "accel GM sigma",
                "imu",
                "accel_gm_sigma2_m2_per_s4",
                1e-16,
                1.0,
                True,
                **gm("accel_gm_sigma2_m2_per_s4"),
            )
        )
    if "accel_bias" in f.states and i.accel_gm_beta_per_s > 0:
        out.append(
            Parameter(
                "accel GM 1/tau",
                "imu",
                "accel_gm_beta_per_s",
                1e-5,
                1.0,
                **gm("accel_gm_beta_per_s"),
            )
        )
    # A carrier-phase solution's own sigma is never scaled down, a configured one at most
    # by 2: below that the one-epoch-ahead likelihood reads the time-correlated errors of
    # the solution (which the filter follows epoch by epoch) as precision. The car's RTK
    # at 4 Hz went to the old bound 0.5: 29 instead of 3 GNSS epochs rejected, forward
    # max in 15 s outages 3.39 m instead of 2.38 m. A code solution's sigmas are too
    # large several times over: down to a tenth (gnss_sd_scale_low).
    raw = cfg.gnss_raw
    if raw is not None and raw.coupling == "tight":
        # Tight: the positions only align and start the passes; the ranges' sigmas are
        # the measurement noise.
        out.append(Parameter("pseudorange sigma", "gnss_raw", "pseudorange_sd_m", 0.02, 20.0))
        if "doppler" in raw.observables:
            out.append(Parameter("range-rate sigma", "gnss_raw", "range_rate_sd_mps", 1e-3, 5.0))
        if "carrier_tdcp" in raw.observables:
            out.append(Parameter("carrier sigma", "gnss_raw", "carrier_sd_m", 1e-4, 0.1))
        if any(per_axis(raw.range_error_sd_m)):
            # The codes' correlated error, where modelled (0 stays the user's choice):
            # its sigma (every axis by one factor) and correlation time.
            out.append(Parameter("range error sigma", "gnss_raw", "range_error_sd_m", 0.01, 100.0))
            out.append(Parameter("range error time", "gnss_raw", "range_error_time_s", 5.0, 3600.0))
    elif cfg.input is not None:
        out.append(Parameter("GNSS sigma scale", "input", "gnss_sd_scale", gnss_sd_low, 20.0))
        out.append(Parameter("GNSS sigma floor", "input", "gnss_sd_floor_m", 1e-4, 10.0))
    if f.nhc:
        out.append(Parameter("NHC lateral", "filter", "nhc_lateral_sd_mps", 1e-3, 3.0))
        out.append(Parameter("NHC vertical", "filter", "nhc_vertical_sd_mps", 1e-3, 3.0))
    if has_rest and f.detect_static:
        out.append(Parameter("ZUPT sigma", "filter", "zupt_sd_mps", 1e-5, 1.0))
        if f.zaru:
            out.append(Parameter("ZARU sigma", "filter", "zaru_sd_deg_per_s", 1e-6, 10.0))
    return out


def _scaled(value: Any, factor: float, p: Parameter) -> Any:
    k = factor**2 if p.squared else factor

    def one(x: float) -> float:
        return float(min(max(x * k, p.low), p.high))

    if p.axis is not None:
        return tuple(one(x) if i == p.axis else float(x) for i, x in enumerate(per_axis(value)))
    if isinstance(value, tuple):
        return tuple(one(x) for x in value)
    return one(float(value))


def _norm(value: Any, p: Parameter) -> float:
    """The number a parameter's profile is drawn over."""
    if p.axis is not None:
        return float(per_axis(value)[p.axis])
    return float(np.mean(value)) if isinstance(value, tuple) else float(value)


def _vertex(u: np.ndarray, y: np.ndarray) -> float:
    """The abscissa of the maximum of the parabola through three points (NaN when it
    opens upwards or the points are degenerate)."""
    d1 = (y[1] - y[0]) / (u[1] - u[0]) if u[1] != u[0] else math.nan
    d2 = (y[2] - y[1]) / (u[2] - u[1]) if u[2] != u[1] else math.nan
    a = (d2 - d1) / (u[2] - u[0]) if u[2] != u[0] else math.nan
    if not (a < 0):
        return math.nan
    # y = a (u - u0)(u - u1) + d1 (u - u0) + y0: its derivative vanishes at the vertex.
    return float(0.5 * (u[0] + u[1]) - d1 / (2.0 * a))


def _noise_sweep(
    t: Tuning, ev: Evaluator, current: Evaluation, factors: tuple[float, ...], median_sd: float
) -> Evaluation:
    """One sweep of the noise search: each parameter in turn at log-spaced trial factors
    (evaluated in parallel), then at the vertex of a parabola through the best and its
    neighbours in log value; the best is kept when it raises the innovation
    log-likelihood. Returns the evaluation of the configuration it leaves."""
    params = _parameters(t.cfg, t.cfg.filter.zupt_sd_mps > 0, t.rest, t.start_imu, t.gnss_sd_low)
    gain = family_gain(SWEEPS * len(params))
    for p in params:
        base = getattr(getattr(t.cfg, p.section), p.key)
        if p.key == "gnss_sd_floor_m" and base == 0.0:
            # A floor from nothing: trial values around the file's median sigma.
            values: list[Any] = [0.0] + [median_sd * x for x in (0.25, 0.5, 1.0, 2.0)]
        else:
            values = [base] + [_scaled(base, x, p) for x in factors]
        evs = [current, *ev.map([_set(t.cfg, p.section, p.key, v) for v in values[1:]])]
        xs = [_norm(v, p) for v in values]
        # The objective of this step: the log-likelihood plus the parameter's prior.
        lls = [e.loglik + p.log_prior(x) for e, x in zip(evs, xs, strict=True)]
        prof = t.step(p.name)
        prof[0].extend(xs)
        prof[1].extend(lls)
        k = int(np.argmax(lls))
        best_v, best_e, best_ll = values[k], evs[k], lls[k]
        order = np.argsort(xs)
        pos = int(np.flatnonzero(order == k)[0])
        if 0 < pos < len(order) - 1 and xs[int(order[pos - 1])] > 0:
            i0, i2 = int(order[pos - 1]), int(order[pos + 1])
            u = np.log([xs[i0], xs[k], xs[i2]])
            vertex = _vertex(u, np.array([lls[i0], lls[k], lls[i2]]))
            if u[0] < vertex < u[2]:
                v = _scaled(values[k], math.exp(vertex - u[1]) ** (0.5 if p.squared else 1.0), p)
                (e,) = ev.map([_set(t.cfg, p.section, p.key, v)])
                ll = e.loglik + p.log_prior(_norm(v, p))
                prof[0].append(_norm(v, p))
                prof[1].append(ll)
                if ll > best_ll:
                    best_v, best_e, best_ll = v, e, ll
        if best_ll > lls[0] + gain:
            prev = t.changes.get((p.section, p.key))
            step = f"innovation log-likelihood {current.loglik:.1f} -> {best_e.loglik:.1f}"
            if prev is not None and "log-likelihood" not in prev.evidence:
                step = f"{prev.evidence}, then {step}"
            elif prev is not None:
                step = f"{prev.evidence.rsplit(' -> ', 1)[0]} -> {best_e.loglik:.1f}"
            current = best_e
            t.set(p.section, p.key, best_v, step)
    return current


#: Trial factors of the bridging search, and how many steps a parameter may take in the
#: direction of its first (each adopted only when significant).
BRIDGE_FACTORS = (0.5, 2.0)
BRIDGE_STEPS = 2
#: Not searched for bridging: the rest's sigmas (a rest bridges itself) and the GNSS
#: sigma floor (zero in most configurations: no factor moves it).
BRIDGE_SKIP = ("zupt_sd_mps", "zaru_sd_deg_per_s", "gnss_sd_floor_m")
#: The objectives of ``tune``: the likelihood alone, or the likelihood then bridging.
OBJECTIVES = ("likelihood", "bridging")


def _bridging(t: Tuning, ev: Evaluator, rec: Recording, loglik: float) -> dict[str, Any] | None:
    """The bridging search (:mod:`gnssins.tuning.bridging`) from the likelihood's
    configuration: each noise parameter (a white noise's axes together) at
    :data:`BRIDGE_FACTORS`, the better adopted
    when its per-window gains are significant, then once more in its direction. Returns
    both objectives of the likelihood's configuration and of the one it leaves."""
    g = rec.gnss.time_s
    folds = bridging.folds(float(g[0]), float(g[-1]))
    n = sum(len(f) for f in folds)
    lengths = "/".join(f"{x:g}" for x in bridging.LENGTHS_S)
    if n < bridging.MIN_WINDOWS:
        t.notes.append(
            f"bridging not cross-validated: {g[-1] - g[0]:.0f} s of GNSS hold {n} windows of "
            f"{lengths} s (at least {bridging.MIN_WINDOWS})"
        )
        return None
    (cur,) = ev.bridge([t.cfg], folds)
    if cur.error is not None or cur.windows < bridging.MIN_WINDOWS:
        why = cur.error or f"{cur.windows} windows with fixed GNSS epochs to score"
        t.notes.append(f"bridging not cross-validated: {why}")
        return None
    start = cur
    # A per-axis white noise as one parameter, its axes scaled together: the likelihood
    # has set their ratios, the bridging asks for the level (and a search per axis costs
    # three times the passes).
    params: dict[tuple[str, str], Parameter] = {}
    for p in _parameters(t.cfg, t.cfg.filter.zupt_sd_mps > 0, t.rest, t.start_imu, t.gnss_sd_low):
        if p.key not in BRIDGE_SKIP:
            params.setdefault((p.section, p.key), dataclasses.replace(p, axis=None))
    for p in params.values():
        factors: tuple[float, ...] = BRIDGE_FACTORS
        for _ in range(BRIDGE_STEPS):
            base = getattr(getattr(t.cfg, p.section), p.key)
            # (factor, value) pairs that move it (a bound stops a factor).
            trials = [(x, v) for x in factors if (v := _scaled(base, x, p)) != base]
            if not trials:
                break
            cands = ev.bridge([_set(t.cfg, p.section, p.key, v) for _, v in trials], folds)
            k = int(np.argmax([c.total for c in cands]))
            gain_t = bridging.paired_t(cands[k], cur)
            if not gain_t > bridging.MIN_T:
                break
            step = (
                f"bridging across {cur.windows} withheld windows: geometric mean RMS "
                f"{cur.geometric_mean_m:.3f} -> {cands[k].geometric_mean_m:.3f} m "
                f"(t = {gain_t:.1f}), RMS {cur.rms_m:.2f} -> {cands[k].rms_m:.2f} m"
            )
            prev = t.changes.get((p.section, p.key))
            if prev is not None:
                step = f"{prev.evidence}; {step}"
            t.set(p.section, p.key, trials[k][1], step)
            cur = cands[k]
            # On in the direction taken.
            factors = (trials[k][0],)
    return {
        "lengths_s": list(bridging.LENGTHS_S),
        "likelihood": {"loglik": loglik, **start.summary()},
        "bridging": cur.summary(),
    }


@dataclass
class TuneResult:
    """What ``tune`` found and how."""

    config: ProcessConfig
    changes: list[Change]
    notes: list[str]
    before: Evaluation
    after: Evaluation
    profiles: dict[str, list[Profile]]
    axes: kinematics.AxisFit | None
    rest: kinematics.RestFit | None
    clock: dict[str, Any] | None
    evaluations: int
    seconds: float
    consistency: dict[str, Any] | None = None
    #: Both objectives of the likelihood's configuration and of the bridging search's
    #: (:func:`_bridging`), None when not cross-validated.
    bridging: dict[str, Any] | None = None


def tune_noise(
    cfg: ProcessConfig,
    imu: np.ndarray,
    gnss: GnssPositions,
    workers: int = 1,
    sweeps: int = SWEEPS,
) -> tuple[ProcessConfig, list[Change]]:
    """The noise search alone (process and measurement noise by the likelihood) on
    arrays: the IMU record in the vehicle frame and GPS time, mounting and time offset
    already applied (``cfg``'s are not used). For the Python API and the demo."""
    t = Tuning(
        cfg.model_copy(update={"imu_mounting": type(cfg.imu_mounting)()}),
        gnss_sd_low=gnss_sd_scale_low(gnss),
    )
    t.start_imu = cfg.imu
    ev = Evaluator({"imu": imu, "gnss": gnss, "vel": None, "heading": None}, workers)
    try:
        (current,) = ev.map([t.cfg])
        if not math.isfinite(current.loglik):
            raise InputError(
                f"tune: the filter does not run with the values given ({current.error})"
            )
        ev.t_cut = current.t_cut
        median_sd = float(np.median(gnss.sd_neu_m[:, :2]))
        for k in range(sweeps):
            factors = FIRST_FACTORS if k == 0 else LATER_FACTORS
            current = _noise_sweep(t, ev, current, factors, median_sd)
    finally:
        ev.close()
    out = t.cfg.model_copy(update={"imu_mounting": cfg.imu_mounting})
    return out, list(t.changes.values())


def _read(cfg: ProcessConfig, path: Path, work: Path | None = None) -> Recording:
    """The recording of a config; with ``[gnss_raw]`` its GNSS solution made by RTKLIB
    first (in a temporary folder: the tuned config keeps the table); with tight coupling
    also its observations as RINEX 3 in ``work``, which must outlive the tuning."""
    from gnssins.gnss import raw as gnss_raw

    if cfg.input is not None and not cfg.input.gnss and cfg.gnss_raw is None:
        raise InputError(
            f"{path}: [input] gnss: tune fits the model to the GNSS positions, and this run "
            "has none (a known start point instead)"
        )
    if cfg.gnss_raw is None or cfg.input is None:
        return read_recording(cfg, path)
    base = path.resolve().parent
    files = None
    if cfg.gnss_raw.coupling == "tight":
        if work is None:
            raise InputError(f'{path}: [gnss_raw] coupling = "tight": tune reads it itself')
        files = gnss_raw.tight_files(cfg.gnss_raw, base, work)
    with tempfile.TemporaryDirectory(prefix="gnssins-gnss-") as tmp:
        pos = Path(tmp) / gnss_raw.CACHE_POS
        gnss_raw.run_rtklib(gnss_raw.from_section(cfg.gnss_raw, base), pos)
        rec = read_recording(gnss_raw.reading(cfg, pos), path)
    rec.ranges_files = files
    return rec


def tune(
    config_path: str | Path,
    workers: int = 1,
    progress: Callable[[str], object] | None = None,
    scheduler: str | None = None,
    objective: str = "bridging",
) -> TuneResult:
    """Fits the configuration at ``config_path`` to its recording (module doc); the
    evaluations run on ``workers`` local processes or on the Dask cluster at
    ``scheduler`` (:class:`Evaluator`). With ``objective = "bridging"`` the noise found by
    the likelihood is then searched for bridging (:func:`_bridging`)."""
    if objective not in OBJECTIVES:
        raise InputError(f"tune: objective {objective!r}: one of {', '.join(OBJECTIVES)}")
    tell = progress or (lambda stage: None)
    t_start = time.perf_counter()
    path = Path(config_path)
    cfg = load_config(path)
    tell("reading")
    with tempfile.TemporaryDirectory(prefix="gnssins-tune-") as work:
        return _tune(cfg, path, Path(work), workers, tell, scheduler, objective, t_start)


def _tune(
    cfg: ProcessConfig,
    path: Path,
    work: Path,
    workers: int,
    tell: Callable[[str], object],
    scheduler: str | None,
    objective: str,
    t_start: float,
) -> TuneResult:
    """:func:`tune` with ``work``, a folder that lives as long as the tuning (a tight
    config's observations as RINEX 3)."""
    rec = _read(cfg, path, work)
    kin = kinematics.kinematics(rec.gnss, rec.gnss_velocity)
    t = Tuning(cfg, gnss_sd_low=gnss_sd_scale_low(rec.gnss))
    t.notes.extend(rec.notes)
    median_sd = float(np.median(rec.gnss.sd_neu_m[:, :2]))
    lever = _lever_arm_start(t, median_sd)
    ev = Evaluator(
        _arrays(rec),
        workers,
        scheduler,
    )
    try:
        tell("mounting")
        axes = _mounting(t, ev, rec, kin)
        _ground(t, axes, rec, kin)
        tell("rests")
        rest = t.rest = _rest_parts(t, rec, kin)
        tell("misalignment")
        _misalignment(t)
        tell("grade")
        _grade(t, ev, rest)
        t.start_imu = t.cfg.imu
        tell("time offset")
        clock = _time_offset(t, ev, rec, kin)
        (before,) = ev.map([t.cfg])
        if not math.isfinite(before.loglik):
            raise InputError(
                f"tune: the filter does not run with the values found ({before.error})"
            )
        # From here every candidate counts the same innovations: where the alignment's
        # window depends on the candidate (the track's own best window weighs the
        # gyros' drift), its own cut would move with it, and a likelihood over fewer
        # epochs is not a worse model (a walk's grade gyro model lost 190 by 16 epochs).
        ev.t_cut = before.t_cut
        tell("noise")
        current = _noise_sweep(t, ev, before, FIRST_FACTORS, median_sd)
        if _misalignment(t):
            (current,) = ev.map([t.cfg])
        for _ in range(SWEEPS - 1):
            tell("noise")
            current = _noise_sweep(t, ev, current, LATER_FACTORS, median_sd)
        if clock is not None:
            tell("time offset")
            _time_offset_refine(t, ev)
        tell("misalignment")
        _misalignment(t)
        tell("vehicle dynamics")
        _vehicle_dynamics(t, ev)
        bridge = None
        if objective == "bridging" and rec.ranges_files is not None:
            t.notes.append(
                "bridging: not with tight coupling (its passes take each satellite's ranges, "
                "which GNSS withheld in windows would not take away): the likelihood alone"
            )
        elif objective == "bridging":
            tell("bridging")
            (current,) = ev.map([t.cfg])
            bridge = _bridging(t, ev, rec, current.loglik)
        if lever:
            tell("lever arm")
            _lever_arm_fix(t, rec, cfg)
        tell("alignment")
        _alignment_settings(t, rec)
        (after,) = ev.map([t.cfg])
        tell("consistency")
        consistency = _consistency(t.cfg, rec)
    finally:
        ev.close()
    return TuneResult(
        config=t.cfg,
        changes=list(t.changes.values()),
        notes=t.notes,
        before=before,
        after=after,
        profiles=t.profiles,
        axes=axes,
        rest=rest,
        clock=clock,
        evaluations=ev.count,
        seconds=time.perf_counter() - t_start,
        consistency=consistency,
        bridging=bridge,
    )


def _alignment_settings(t: Tuning, rec: Recording) -> None:
    """The in-motion alignment's settings from the recording (docs/algorithms.md,
    "Tuning"), where a pass of the tuned config aligns in motion: when a pass had to
    take the track's own best window (none as fast, long and straight as configured),
    the slowest quarter's speed, the shortest window and the largest turn of the
    windows the passes took, so that the tuned config asks for what the track has; and
    the heading's sigma: the RMS of the tuned solution's heading minus its course over
    ground where it moves as the alignment asks (side-slip, crab, the hand's swing, what
    is left of the mounting), at least the solution's own heading sigma there, and with
    the spread of a heading within the allowed turn, `turn / sqrt 3`."""
    a = t.cfg.alignment
    if a.mode not in ("auto", "in_motion"):
        return
    try:
        res = _pass(without_products(t.cfg, HEADING_COURSE_RATE_HZ), _arrays(rec))
    except CANDIDATE_REFUSED:
        return
    moved = [
        (name, al)
        for name, al in (("forward", res.alignment), ("reverse", res.reverse_alignment))
        if al is not None and al.method == "in_motion" and al.motion_window is not None
    ]
    if not moved:
        return
    own = [(n, al) for n, al in moved if al.motion_own]
    min_speed, window, turn = (
        a.motion_min_speed_mps,
        a.motion_window_s,
        a.motion_max_course_change_deg,
    )
    if own:
        spans = [al.motion_window[1] - al.motion_window[0] for _, al in own]
        slowest = [al.motion_slowest_mps or 0.0 for _, al in own]
        turns = [math.degrees(al.motion_turn_rad or 0.0) for _, al in own]
        windows = "; ".join(
            f"{n} {span:.2f} s from {al.motion_window[0]:.2f} s, slowest quarter "
            f"{v:.2f} m/s, within {x:.1f} deg"
            for (n, al), span, v, x in zip(own, spans, slowest, turns, strict=True)
        )
        why = (
            f"the track's own best window ({windows}): none is {min_speed:g} m/s fast for "
            f"{window:g} s within {turn:g} deg"
        )
        # Rounded so that the windows taken meet them (down, down, up).
        min_speed = max(math.floor(100.0 * min(slowest)) / 100.0, 0.01)
        window = max(math.floor(100.0 * min(spans)) / 100.0, 0.1)
        turn = max(turn, math.ceil(10.0 * max(turns)) / 10.0)
        t.set("alignment", "motion_min_speed_mps", min_speed, why)
        t.set("alignment", "motion_window_s", window, why)
        t.set("alignment", "motion_max_course_change_deg", turn, why)
    # Heading minus the course of the chord over a window centred on it, where the
    # solution moves as the alignment asks: each quarter of the window at least the
    # minimum speed and within the allowed turn of the chord's course (the core's motion
    # window, held against the solution's antenna-free track).
    traj = res.trajectory
    st, sd = traj.state, traj.sd
    dt = float(np.median(np.diff(st[:, 0]))) if st.shape[0] > 1 else math.inf
    q = round(0.25 * window / dt) if math.isfinite(dt) else 0
    if sd is None or q < 1 or st.shape[0] <= 4 * q:
        return
    m, n = _core.radii(np.ascontiguousarray(st[:, 1]))
    north = (st[:, 1] - st[0, 1]) * (m + st[:, 3])
    east = (st[:, 2] - st[0, 2]) * (n + st[:, 3]) * np.cos(st[:, 1])
    marks = [np.arange(j * q, st.shape[0] - (4 - j) * q) for j in range(5)]
    dn, de = north[marks[4]] - north[marks[0]], east[marks[4]] - east[marks[0]]
    course = np.arctan2(de, dn)
    ok = np.ones(course.size, dtype=bool)
    for i, j in itertools.pairwise(marks):
        qn, qe = north[j] - north[i], east[j] - east[i]
        ok &= np.hypot(qn, qe) >= min_speed * q * dt
        ok &= np.abs(np.angle(np.exp(1j * (np.arctan2(qe, qn) - course)))) <= math.radians(turn)
    if ok.sum() * dt < HEADING_COURSE_MIN_S:
        return
    mid = marks[2][ok]
    diff = np.angle(np.exp(1j * (st[mid, 9] - course[ok])))
    rms = float(np.sqrt(np.mean(diff**2)))
    own_sd = float(np.median(sd[mid, 8]))
    sigma = math.degrees(math.hypot(max(rms, own_sd), math.radians(turn) / math.sqrt(3.0)))
    t.set(
        "alignment",
        "motion_heading_sd_deg",
        sigma,
        f"heading minus course over ground (of {window:g} s chords) of the tuned solution "
        f"over {ok.sum() * dt:.0f} s at {min_speed:g} m/s or more within {turn:g} deg: mean "
        f"{math.degrees(float(np.mean(diff))):.2f}, RMS {math.degrees(rms):.2f} deg (its own "
        f"heading sd {math.degrees(own_sd):.2f} deg), with a heading anywhere within the "
        f"turn ({turn:g} deg / sqrt 3)",
    )


def _lever_arm_start(t: Tuning, median_sd: float) -> bool:
    """With ``antenna_m = "estimate"``: every evaluation carries the lever-arm state
    block, from zero with the prior sigma :data:`LEVER_ARM_PRIOR_SD_M`, so each
    likelihood is the marginal one over the lever arm. Only with GNSS positions of
    :data:`LEVER_ARM_MAX_GNSS_SD_M` or better: coarser ones have errors correlated over
    minutes, which a lever arm (and along the track the time offset) would absorb with a
    sigma far too small (a UAV's single-point GPS: 1.2 m forward, sd 5 cm, the time
    offset 0.18 s away, and roll 6 deg off the onboard EKF). Returns whether the block
    runs."""
    if t.cfg.lever_arm.antenna_m != ESTIMATE:
        return False
    if median_sd > LEVER_ARM_MAX_GNSS_SD_M:
        t.notes.append(
            f"lever arm not estimated: the GNSS positions' median sigma {median_sd:.2f} m is "
            f"above {LEVER_ARM_MAX_GNSS_SD_M:g} m (left at 0: measure it)"
        )
        t.set("lever_arm", "antenna_m", (0.0, 0.0, 0.0), "not estimated: GNSS too coarse")
        return False
    t.set("lever_arm", "antenna_m", (0.0, 0.0, 0.0), "the start of the lever-arm block")
    t.cfg = _set(t.cfg, "lever_arm", "antenna_sd_m", LEVER_ARM_PRIOR_SD_M)
    states = t.cfg.filter.states
    if "lever_arm" not in states:
        t.cfg = _set(t.cfg, "filter", "states", [*states, "lever_arm"])
    return True


def _lever_arm_fix(t: Tuning, rec: Recording, given: ProcessConfig) -> None:
    """The lever arm from the forward pass with the tuned model (its last estimate uses
    all the data), written into ``antenna_m``; the block and its prior go back to what
    the config had. An axis whose sigma stays above :data:`LEVER_ARM_OBSERVABLE_SD_M` is
    named in the notes (not observable in this motion: measure it)."""
    r = _arrays(rec)
    try:
        res = _pass(forward_only(t.cfg), r)
    except CANDIDATE_REFUSED as e:
        raise InputError(f"tune: the lever-arm estimate failed ({e})") from None
    est = res.lever_arm_estimate()
    assert est is not None
    value, sd_filter = est
    # With the time offset estimated too, an offset error dt moves the antenna by the
    # body-frame velocity times dt, as a lever arm does: its share of the lever arm's
    # covariance is sd_t^2 E[v_b v_b^T] (the filter's sigma holds the offset fixed).
    sd = np.asarray(sd_filter, float)
    why = ""
    if t.time_offset_sd_s is not None:
        v = kinematics.body_velocity(res.forward.state)
        second = np.einsum("ki,kj->ij", v, v) / max(v.shape[0], 1)
        sd = np.sqrt(sd**2 + t.time_offset_sd_s**2 * np.diag(second))
        why = (
            " (the filter's "
            + "/".join(f"{x:.3f}" for x in sd_filter)
            + f" m and the time offset's {t.time_offset_sd_s * 1000:.2f} ms times the "
            "body-frame velocity)"
        )
    t.cfg = _set(t.cfg, "filter", "states", given.filter.states)
    t.cfg = _set(t.cfg, "lever_arm", "antenna_sd_m", given.lever_arm.antenna_sd_m)
    t.set(
        "lever_arm",
        "antenna_m",
        tuple(round(float(x), 3) for x in value),
        f"the lever-arm state block from 0 (prior sd {LEVER_ARM_PRIOR_SD_M:g} m) in every "
        "evaluation; forward pass with the tuned model, sd x/y/z "
        + "/".join(f"{x:.3f}" for x in sd)
        + f" m{why}",
    )
    weak = [a for a, x in zip("xyz", sd, strict=True) if x > LEVER_ARM_OBSERVABLE_SD_M]
    if weak:
        t.notes.append(
            f"lever arm {', '.join(weak)}: sd "
            + ", ".join(f"{x:.2f}" for a, x in zip("xyz", sd, strict=True) if a in weak)
            + " m, not observable in this motion: measure it"
        )


def _time_offset_refine(t: Tuning, ev: Evaluator) -> None:
    """The time offset again with the tuned noise, within +-:data:`REFINE_S` of the
    first result."""
    x0 = float(t.cfg.imu_mounting.offset())
    best = _golden(t, ev, x0 - REFINE_S, x0 + REFINE_S, t.step("time_offset_s"))
    ch = t.changes.get(("imu_mounting", "time_offset_s"))
    evidence = ch.evidence if ch else "innovation log-likelihood"
    if "tuned noise" not in evidence:
        evidence += f"; again with the tuned noise within +-{REFINE_S * 1000:.0f} ms"
    t.time_offset_sd_s = _offset_sd(t, ev, round(best, 4))
    if t.time_offset_sd_s is not None:
        evidence += f"; sd {t.time_offset_sd_s * 1000:.2f} ms (the likelihood's curvature)"
    t.set("imu_mounting", "time_offset_s", round(best, 4), evidence)


#: Step (s) of the second difference that gives the time offset's sigma.
OFFSET_SD_STEP_S = 0.002


def _offset_sd(t: Tuning, ev: Evaluator, x0: float) -> float | None:
    """The time offset's sigma from the log-likelihood's curvature at ``x0`` (a central
    second difference over :data:`OFFSET_SD_STEP_S`): ``ln L = -1/2 ((x - x0) / sd)^2``
    near its maximum. None where the likelihood is not curved down there."""
    h = OFFSET_SD_STEP_S
    lo, mid, hi = _offset_logliks(t, ev, (x0 - h, x0, x0 + h), t.step("time_offset_s"))
    curvature = (lo + hi - 2.0 * mid) / h**2
    if not (math.isfinite(curvature) and curvature < 0):
        return None
    return 1.0 / math.sqrt(-curvature)


def _consistency(cfg: ProcessConfig, rec: Recording) -> dict[str, Any] | None:
    """The check, not the objective: forward and reverse with the tuned config, the
    rms(separation / sigma) per component and the GNSS epochs used."""
    c = without_products(cfg)
    r = _arrays(rec)
    try:
        res = _pass(c, r)
    except CANDIDATE_REFUSED:
        return None
    # The GNSS the filter takes: the positions, or with tight coupling the ranges.
    kinds = [kind_code(k) for k in ("gnss_position", *RANGE_KINDS)]
    out: dict[str, Any] = {
        "gnss_rejected": int(
            np.sum(np.isin(res.innovations[:, 1], kinds) & (res.innovations[:, 9] < 0.5))
        )
    }
    ratio = res.separation_ratio()
    sep = res.separation()
    if ratio is not None and sep is not None:
        out["rms_sep_over_sigma"] = [float(x) for x in ratio]
        out["horizontal_separation_rms_m"] = float(
            np.sqrt(np.mean(sep[:, 0] ** 2 + sep[:, 1] ** 2))
        )
    return out


# --------------------------------------------------------------------------------------
# The tuned config, as TOML with the evidence.


def toml_value(v: Any) -> str:
    """A config value as one line of TOML."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def _rebase(cfg: ProcessConfig, src: Path, dst: Path) -> ProcessConfig:
    """Input paths (``[input]``'s and ``[gnss_raw]``'s) and the output folder relative to
    ``dst``'s folder instead of ``src``'s."""
    if cfg.input is None:
        return cfg
    a, b = src.resolve().parent, dst.resolve().parent

    def move(p: str | None) -> str | None:
        # An empty path ([input] gnss of a [gnss_raw] config) stays empty.
        if not p:
            return p
        return os.path.relpath(a / p, b)

    keys = ("imu", "gnss", "imu_timetag", "gnss_velocity", "heading", "baro", "reference")
    upd = {k: move(getattr(cfg.input, k)) for k in (*keys, "events")}
    out = cfg.output.model_copy(update={"dir": move(cfg.output.dir)})
    update: dict[str, Any] = {"input": cfg.input.model_copy(update=upd), "output": out}
    raw = cfg.gnss_raw
    if raw is not None:
        update["gnss_raw"] = raw.model_copy(
            update={
                "rover": move(raw.rover),
                "base": move(raw.base),
                "nav": [move(p) for p in raw.nav],
            }
        )
    return cfg.model_copy(update=update)


def objectives_line(result: TuneResult) -> str | None:
    """Both objectives, of the likelihood's noise and of the bridging search's (None when
    the bridging was not cross-validated)."""
    b = result.bridging
    if b is None:
        return None

    def one(x: dict[str, Any], loglik: float) -> str:
        return (
            f"log-likelihood {loglik:.1f}, bridging {x['geometric_mean_rms_m']:.3f} m "
            f"(RMS {x['forward_rms_m']:.2f} m, max {x['forward_max_m']:.2f} m, "
            f"rms(deviation/sigma) {x['rms_over_sigma']:.2f})"
        )

    lengths = "/".join(f"{x:g}" for x in b["lengths_s"])
    return (
        f"objectives over {b['bridging']['windows']} withheld windows of {lengths} s "
        f"(bridging: the windows' geometric mean RMS of the forward solution): the "
        f"likelihood's noise {one(b['likelihood'], b['likelihood']['loglik'])}; tuned "
        f"{one(b['bridging'], result.after.loglik)}"
    )


def tuned_toml(result: TuneResult, src: Path, dst: Path) -> str:
    """The complete tuned config, each changed key commented with its old value and the
    evidence."""
    cfg = _rebase(result.config, src, dst)
    changed = {(c.section, c.key): c for c in result.changes}
    lines = [
        f"# gnssins tune {src.name}: fitted to its recording in {result.seconds:.0f} s "
        f"({result.evaluations} forward passes).",
        "# Keys the tuner set carry the old value and the evidence.",
    ]
    lines += [f"# note: {n}" for n in result.notes]
    both = objectives_line(result)
    if both is not None:
        lines.append(f"# {both}")
    data = cfg.model_dump(exclude_none=True)
    if not cfg.sensor:
        del data["sensor"], data["export"]
    for section, values in data.items():
        if not isinstance(values, dict):
            continue
        lines += ["", f"[{section}]"]
        for key, value in values.items():
            ch = changed.get((section, key))
            if ch is not None:
                lines.append(f"# was {toml_value(ch.old)}: {ch.evidence}")
            lines.append(f"{key} = {toml_value(value)}")
    # Arrays of tables ([[sensor]]) after the tables: kept as they were.
    for section, values in data.items():
        if isinstance(values, list):
            for table in values:
                lines += ["", f"[[{section}]]"]
                lines += [f"{key} = {toml_value(value)}" for key, value in table.items()]
    return "\n".join(lines) + "\n"


def write_tuned(result: TuneResult, src: Path, dst: Path) -> None:
    """Writes the tuned config (all or nothing)."""
    text = tuned_toml(result, src, dst)
    from gnssins.config import parse_config

    parse_config(text, str(dst))  # what we write must load
    with atomic_file(dst) as tmp:
        tmp.write_text(text, encoding="utf-8")


__all__ = [
    "Change",
    "Evaluation",
    "TuneResult",
    "evaluate",
    "loglik",
    "tune",
    "tuned_toml",
    "write_tuned",
]
