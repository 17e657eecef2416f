"""``report.html``: one self-contained page per run, and the same plots as PNG files.

The page needs nothing but a browser: the plots are PNG images embedded as data URIs,
the style sheet is inline, there is no script and no external resource, so it opens
offline and can be mailed. The plots (matplotlib, Agg backend) are also written to
``plots/*.png`` next to it for papers and e-mail.

What a run's report shows (:func:`process_figures`): the plan view of the track coloured
by the horizontal sigma, the height profile, the position/velocity/attitude sigma over
time, the estimated IMU errors against their sigma, the GNSS innovations with the
rejected epochs marked, the forward-minus-reverse separation against its expected
spread, the comparison with a reference when one is given; zero-velocity-update and
GNSS-outage intervals are shaded in the time plots. Then the summary, the resolved
configuration and the run's timings.
"""

from __future__ import annotations

import base64
import html
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gnssins import _core
from gnssins.io._util import atomic_file
from gnssins.io.gnss import gnss_outages, satellite_name
from gnssins.run.measurements import kind_code
from gnssins.run.result import KIND_TEXT
from gnssins.units import DEG_PER_H, MGON, MICRO_G, PPM

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure as MplFigure

    from gnssins.gnss.raw import GnssSummary
    from gnssins.products.export import SensorTable
    from gnssins.run.compare import Comparison
    from gnssins.run.result import ProcessResult

#: Most points drawn per series (longer series are thinned to their envelope, see
#: :func:`envelope`; the statistics in the tables use every epoch). A plot is 1100 pixels
#: wide: a few points per pixel column draw what every epoch would.
MAX_POINTS = 6_000
#: Most points of the plan view's scatter (thinned evenly).
MAX_TRACK_POINTS = 8_000
#: Image resolution of the PNGs (dots per inch; the figures are 11 inch wide).
DPI = 100

#: Columns of ``ProcessResult.imu_errors`` per error block, with the unit of the plots.
_BLOCKS = {
    "accel_bias": (0, MICRO_G, "micro-g", "accelerometer bias"),
    "gyro_drift": (3, DEG_PER_H, "deg/h", "gyro drift"),
    "accel_scale": (6, PPM, "ppm", "accelerometer scale factor"),
    "gyro_scale": (9, PPM, "ppm", "gyro scale factor"),
    "lever_arm": (12, 1.0, "m", "antenna lever-arm correction"),
}


@dataclass(frozen=True)
class Figure:
    """One plot of the report: ``plots/<name>.png`` and a section of the page."""

    name: str
    title: str
    caption: str
    png: bytes


@dataclass(frozen=True)
class Table:
    """A table of the page: a heading, column titles and rows of text."""

    title: str
    columns: Sequence[str]
    rows: Sequence[Sequence[str]]


@dataclass
class Report:
    """Everything on one page, in order: tables first, then figures, then the texts."""

    title: str
    subtitle: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    #: Preformatted texts (the resolved configuration, ...): heading -> text.
    texts: dict[str, str] = field(default_factory=dict)


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def render(fig: MplFigure) -> bytes:
    """The figure as PNG bytes; closes it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    pyplot().close(fig)
    return buf.getvalue()


def thin(n: int, most: int = MAX_POINTS) -> slice:
    """A stride that keeps at most ``most`` of ``n`` points."""
    return slice(None, None, max(1, -(-n // most)))


def envelope(y: np.ndarray, most: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``most`` points of ``y`` that draw as all of them do: of each of
    ``most // 3`` equal runs its first, its lowest and its highest point, in time order,
    so that a line keeps its spikes and the band of a sawtooth (a stride would alias
    them). NaNs are left out of the extremes."""
    n = y.size
    if n <= most:
        return np.arange(n)
    step = -(-n // max(1, most // 3))
    runs = -(-n // step)
    b = np.full(runs * step, np.nan)
    b[:n] = y
    b = b.reshape(runs, step)
    finite = np.isfinite(b)
    start = np.arange(runs) * step
    lo = start + np.where(finite, b, np.inf).argmin(axis=1)
    hi = start + np.where(finite, b, -np.inf).argmax(axis=1)
    k = np.unique(np.concatenate([start, lo, hi]))
    return k[k < n]


def _margins(fig: MplFigure, wspace: float = 0.2) -> None:
    """Fixed margins in inches around the axes, room for the tick labels and the axis
    labels of these plots: ``tight_layout`` measures them by drawing the figure once more,
    which took a third of the report's time."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(
        left=1.0 / w,
        right=1.0 - 0.2 / w,
        bottom=0.55 / h,
        top=1.0 - 0.2 / h,
        hspace=0.12,
        wspace=wspace,
    )


def plot_envelope(ax: Axes, x: np.ndarray, y: np.ndarray, **kw: Any) -> Any:
    """``ax.plot`` of the envelope of ``y`` over ``x`` (the same length)."""
    k = envelope(y)
    (line,) = ax.plot(x[k], y[k], **kw)
    return line


def local_north_east(lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """North and east (m) from the first point, with the WGS84 radii of curvature there
    (a plan view, not a map projection)."""
    m, n = _core.radii(np.ascontiguousarray(lat[:1], dtype=float))
    r_m, r_n = float(m[0]), float(n[0])
    return (lat - lat[0]) * r_m, np.unwrap(lon - lon[0]) * r_n * np.cos(lat[0])


@dataclass(frozen=True)
class _Timeline:
    """Time axis and the shaded intervals shared by the time plots."""

    t0: float
    static: list[tuple[float, float]]
    outages: list[tuple[float, float]]

    def x(self, t: np.ndarray) -> np.ndarray:
        return t - self.t0

    def label(self) -> str:
        return f"time since {self.t0:.1f} s GPS (s)"

    def shade(self, ax: Axes, legend: bool = False) -> None:
        for i, (a, b) in enumerate(self.static):
            ax.axvspan(
                a - self.t0,
                b - self.t0,
                color="tab:green",
                alpha=0.12,
                lw=0,
                label="zero-velocity updates" if legend and i == 0 else None,
            )
        for i, (a, b) in enumerate(self.outages):
            ax.axvspan(
                a - self.t0,
                b - self.t0,
                color="0.5",
                alpha=0.25,
                lw=0,
                label="GNSS outage" if legend and i == 0 else None,
            )


def _timeline(result: ProcessResult) -> _Timeline:
    inn = result.innovations
    gnss_t = inn[inn[:, 1] == kind_code("gnss_position"), 0] if len(inn) else np.empty(0)
    return _Timeline(
        t0=float(result.trajectory.time[0]),
        static=[(float(a), float(b)) for a, b in result.static_intervals],
        outages=gnss_outages(gnss_t),
    )


def _finish(axes: Sequence[Axes], tl: _Timeline) -> None:
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel(tl.label())


def track_figure(result: ProcessResult) -> Figure:
    """Plan view of the final solution coloured by its horizontal sigma."""
    plt = pyplot()
    st, sd = result.trajectory.state, result.trajectory.sd
    k = thin(len(st), MAX_TRACK_POINTS)
    north, east = local_north_east(st[k, 1], st[k, 2])
    fig, ax = plt.subplots(figsize=(11, 7))
    if sd is not None:
        sig = np.hypot(sd[k, 0], sd[k, 1]) * 100.0
        pts = ax.scatter(east, north, c=sig, s=2, cmap="viridis", lw=0)
        fig.colorbar(pts, ax=ax, label="horizontal sigma (cm)")
    else:
        ax.plot(east, north, lw=0.8)
    ax.plot(east[0], north[0], "k^", ms=8, label="start")
    ax.plot(east[-1], north[-1], "ks", ms=7, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    _margins(fig)
    return Figure(
        "track",
        "Track",
        "Plan view of the final solution from the first epoch (local north/east), coloured by "
        "the filter's horizontal standard deviation.",
        render(fig),
    )


def height_figure(result: ProcessResult, tl: _Timeline) -> Figure:
    """Ellipsoidal height over time."""
    plt = pyplot()
    st = result.trajectory.state
    fig, ax = plt.subplots(figsize=(11, 4))
    tl.shade(ax, legend=True)
    plot_envelope(ax, tl.x(st[:, 0]), st[:, 3], lw=0.9, color="tab:blue", label="height")
    ax.set_ylabel("ellipsoidal height (m)")
    ax.legend(loc="best")
    _finish([ax], tl)
    _margins(fig)
    return Figure(
        "height",
        "Height profile",
        "Ellipsoidal height of the final solution; shaded: zero-velocity updates (green) and "
        "GNSS outages (grey).",
        render(fig),
    )


def sigma_figure(result: ProcessResult, tl: _Timeline) -> Figure:
    """Position, velocity and attitude standard deviations over time."""
    plt = pyplot()
    traj = result.trajectory
    assert traj.sd is not None
    x = tl.x(traj.time)
    sd = traj.sd
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    groups = (
        (0, 100.0, "position sigma (cm)", ("north", "east", "down")),
        (3, 1000.0, "velocity sigma (mm/s)", ("north", "east", "down")),
        (6, 1.0 / MGON, "attitude sigma (mgon)", ("roll", "pitch", "heading")),
    )
    for ax, (j, scale, label, names) in zip(axes, groups, strict=True):
        tl.shade(ax, legend=ax is axes[0])
        for i, name in enumerate(names):
            plot_envelope(ax, x, sd[:, j + i] * scale, lw=0.9, label=name)
        # Log scale only for sigmas there are (a failed run may have none finite).
        if np.any(np.isfinite(sd[:, j : j + 3]) & (sd[:, j : j + 3] > 0)):
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.legend(loc="upper right", ncol=5, fontsize="small")
    _finish(axes, tl)
    _margins(fig)
    return Figure(
        "sigma",
        "Standard deviations",
        "The filter's standard deviations of the final solution (log scale).",
        render(fig),
    )


def imu_error_figure(result: ProcessResult, tl: _Timeline) -> Figure | None:
    """Estimated IMU error states with their +-1 sigma band; None without such states."""
    blocks = []
    for j, name in enumerate(result.state_names):
        block = name.rsplit("_", 1)[0]
        if name.endswith("_x") and block in _BLOCKS:
            blocks.append((block, j))
    if not blocks:
        return None
    plt = pyplot()
    x = tl.x(result.trajectory.time)
    fig, axes = plt.subplots(len(blocks), 1, figsize=(11, 3.2 * len(blocks)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (block, j) in zip(axes, blocks, strict=True):
        col, scale, unit, title = _BLOCKS[block]
        tl.shade(ax)
        for i, axis in enumerate("xyz"):
            est = result.imu_errors[:, col + i] / scale
            sig = result.state_sd[:, j + i] / scale
            k = envelope(est)
            (line,) = ax.plot(x[k], est[k], lw=0.9, label=axis)
            ax.fill_between(
                x[k], est[k] - sig[k], est[k] + sig[k], color=line.get_color(), alpha=0.15, lw=0
            )
        ax.set_ylabel(f"{title} ({unit})")
        ax.legend(loc="upper right", ncol=3, fontsize="small")
    _finish(list(axes), tl)
    _margins(fig)
    return Figure(
        "imu_errors",
        "IMU errors",
        "Estimated accelerometer biases, gyro drifts (and scale factors and the correction "
        "to the antenna lever arm when estimated) in the body axes, with their +-1 sigma "
        "band.",
        render(fig),
    )


def innovation_figure(result: ProcessResult, gate: float, tl: _Timeline) -> Figure | None:
    """GNSS position innovations and their normalized size, rejected epochs marked."""
    inn = result.innovations
    g = inn[inn[:, 1] == kind_code("gnss_position")] if len(inn) else inn
    if len(g) == 0:
        return None
    plt = pyplot()
    ok = g[:, 9] > 0.5
    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for ax in axes:
        tl.shade(ax, legend=ax is axes[0])
    for i, name in enumerate(("north", "east", "down")):
        axes[0].plot(tl.x(g[ok, 0]), g[ok, 2 + i] * 100.0, ".", ms=2, label=name)
    axes[1].plot(tl.x(g[ok, 0]), g[ok, 8], ".", ms=2, color="tab:blue", label="accepted")
    if np.any(~ok):
        bad = g[~ok]
        for i in range(3):
            axes[0].plot(
                tl.x(bad[:, 0]),
                bad[:, 2 + i] * 100.0,
                "x",
                color="tab:red",
                ms=6,
                label="rejected" if i == 0 else None,
            )
        axes[1].plot(tl.x(bad[:, 0]), bad[:, 8], "x", color="tab:red", ms=6, label="rejected")
    axes[1].axhline(gate, color="k", lw=0.8, ls="--", label=f"gate {gate:g}")
    axes[0].set_ylabel("innovation (cm)")
    axes[1].set_ylabel("normalized innovation")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.legend(loc="upper right", ncol=5, fontsize="small")
    _finish(list(axes), tl)
    _margins(fig)
    n_bad = int(np.sum(~ok))
    return Figure(
        "innovations",
        "GNSS innovations",
        f"GNSS position minus the prediction of the forward pass, and its size normalized by "
        f"the innovation covariance; {len(g)} epochs, {n_bad} rejected (red crosses).",
        render(fig),
    )


def separation_figure(result: ProcessResult, tl: _Timeline) -> Figure | None:
    """Forward minus reverse with the +-2 sigma band of the difference."""
    sep = result.separation()
    if sep is None or result.reverse is None:
        return None
    fwd_sd, rev_sd = result.forward.sd, result.reverse.sd
    assert fwd_sd is not None and rev_sd is not None
    plt = pyplot()
    x = tl.x(result.forward.time)
    band = 2.0 * np.sqrt(fwd_sd**2 + rev_sd**2)
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    names = (("north", "east", "down"), ("roll", "pitch", "heading"))
    # separation(): metres and mgon; the sigmas: metres and radians.
    groups = ((0, 100.0, 100.0, "cm"), (6, 1.0, 1.0 / MGON, "mgon"))
    for c, (j0, sep_scale, sd_scale, unit) in enumerate(groups):
        for i in range(3):
            ax = axes[i, c]
            tl.shade(ax)
            b = band[:, j0 + i] * sd_scale
            kb = envelope(b)
            ax.fill_between(x[kb], -b[kb], b[kb], color="0.8", lw=0)
            plot_envelope(ax, x, sep[:, j0 + i] * sep_scale, lw=0.8, color="tab:blue")
            ax.set_ylabel(f"{names[c][i]} ({unit})")
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel(tl.label())
    _margins(fig, wspace=0.3)
    return Figure(
        "separation",
        "Forward minus reverse",
        "Separation of the two independent passes (blue) within +-2 sigma of their difference "
        "(grey), the quality check without a reference.",
        render(fig),
    )


def comparison_figure(c: Comparison, reference_name: str) -> Figure:
    """Deviations from a reference over time (the paper's Figs. 2-3)."""
    from gnssins.run.compare import figure

    return Figure(
        "comparison",
        "Comparison with the reference",
        f"Final solution minus {reference_name}, interpolated to the solution's epochs.",
        render(figure(c)),
    )


def process_figures(
    result: ProcessResult,
    gate: float,
    comparison: Comparison | None = None,
    reference_name: str = "the reference",
) -> list[Figure]:
    """The plots of a run's report, in page order."""
    tl = _timeline(result)
    figs: list[Figure | None] = [track_figure(result), height_figure(result, tl)]
    if result.trajectory.sd is not None:
        figs.append(sigma_figure(result, tl))
    figs += [
        imu_error_figure(result, tl),
        innovation_figure(result, gate, tl),
        separation_figure(result, tl),
    ]
    if comparison is not None:
        figs.append(comparison_figure(comparison, reference_name))
    return [f for f in figs if f is not None]


def summary_table(s: dict[str, Any]) -> Table:
    """The run's summary (from :func:`gnssins.run.process.summary`) as a table."""
    m = s["measurements"]
    q = s.get("quality")
    rows = [["verdict", q["verdict"] + "".join(f"; {r}" for r in q["reasons"])]] if q else []
    rows += [
        ["solution", s["solution"] + (f" ({s['smoothing_note']})" if s["smoothing_note"] else "")],
        ["output epochs", f"{s['epochs']} (every {s['output_decimation']}. IMU epoch)"],
        ["error states", f"{len(s['states'])}: {', '.join(s['states'])}"],
        [
            "GNSS positions",
            f"{m['gnss_position']['used']} used, {m['gnss_position']['rejected']} rejected",
        ],
        ["GNSS velocities", f"{m['gnss_velocity']['used']} used"],
        ["zero-velocity updates", f"{m['zupt']['used']} (zero angular rate {m['zaru']['used']})"],
        *(
            [KIND_TEXT.get(k, k), f"{c['used']} used, {c['rejected']} rejected"]
            for k, c in m.items()
            if k in ("heading", "nhc", "baro") and c["used"] + c["rejected"]
        ),
        ["rest intervals (s)", ", ".join(f"{a:.1f}-{b:.1f}" for a, b in s["static_intervals_s"])],
    ]
    from gnssins.run.result import alignment_text, lever_arm_text, measurements_text

    if "lever_arm" in s:
        rows.append(["antenna lever arm", lever_arm_text(s["lever_arm"])])
    if "reverse_measurements" in s:
        rows.append(["reverse pass", measurements_text(s["reverse_measurements"])])

    for key, name in (("alignment", "alignment"), ("reverse_alignment", "reverse alignment")):
        if key in s:
            rows.append([name, alignment_text(s[key])])
    if "separation" in s:
        sep = s["separation"]
        rows.append(
            [
                "forward - reverse RMS",
                f"horizontal {sep['horizontal_m']['rms'] * 100:.2f} cm, down "
                f"{sep['down_m']['rms'] * 100:.2f} cm, roll {sep['roll_mgon']['rms']:.2f}, pitch "
                f"{sep['pitch_mgon']['rms']:.2f}, heading {sep['heading_mgon']['rms']:.2f} mgon",
            ]
        )
    rows += [["note", n] for n in s["input_notes"]]
    return Table("Summary", ("", ""), rows)


def comparison_table(stats: dict[str, dict[str, dict[str, float]]], reference_name: str) -> Table:
    """RMS / max of the deviations from a reference per segment."""
    rows = []
    for seg, comp in stats.items():
        rows.append(
            [
                seg,
                *(
                    f"{comp[k]['rms'] * 100:.2f} / {comp[k]['max'] * 100:.2f}"
                    for k in ("north_m", "east_m", "up_m")
                ),
                *(
                    f"{comp[k]['rms']:.2f} / {comp[k]['max']:.2f}"
                    for k in ("roll_mgon", "pitch_mgon", "heading_mgon")
                ),
            ]
        )
    cols = (
        "segment",
        "north cm",
        "east cm",
        "up cm",
        "roll mgon",
        "pitch mgon",
        "heading mgon",
    )
    return Table(f"Deviation from {reference_name} (RMS / max)", cols, rows)


def withheld_table(w: dict[str, Any]) -> Table:
    """Deviation from the withheld GNSS epochs per window: forward and final solution."""
    fwd = {x["start_s"]: x for x in w.get("forward", {}).get("windows", [])}
    fin = {x["start_s"]: x for x in w.get("final", {}).get("windows", [])}
    rows = []
    for a in sorted(set(fwd) | set(fin)):
        f, s = fwd.get(a), fin.get(a)
        any_ = f or s
        assert any_ is not None
        rows.append(
            [
                f"{any_['start_s']:.1f}-{any_['end_s']:.1f}",
                str(any_["epochs"]),
                f"{f['rms_m']:.3f} / {f['max_m']:.3f}" if f else "-",
                f"{s['rms_m']:.3f} / {s['max_m']:.3f}" if s else "-",
            ]
        )
    for name in ("forward", "final"):
        if name in w:
            rows.append(
                [f"all ({name})", "", f"RMS {w[name]['rms_m']:.3f}", f"max {w[name]['max_m']:.3f}"]
            )
    cols = ("window (GPS s)", "epochs", "forward RMS / max (m)", "final RMS / max (m)")
    return Table("Withheld GNSS epochs (simulated outages), horizontal", cols, rows)


def sensor_summary_table(tables: Sequence[SensorTable]) -> Table:
    """Per sensor: events, those in GNSS outages, and the largest sigmas at the events."""
    rows = []
    for t in tables:
        worst = ["-", "-", "-"]
        if t.sd_enh is not None and t.sd_opk is not None:
            h = np.hypot(t.sd_enh[:, 0], t.sd_enh[:, 1])
            worst = [
                f"{100 * np.median(h):.1f} / {100 * h.max():.1f}",
                f"{100 * np.median(t.sd_enh[:, 2]):.1f} / {100 * t.sd_enh[:, 2].max():.1f}",
                f"{np.median(t.sd_opk.max(axis=1)) / MGON:.1f} / {t.sd_opk.max() / MGON:.1f}",
            ]
        rows.append(
            [
                f"{t.sensor.name} ({t.sensor.kind})",
                str(t.time.size),
                str(int(t.in_outage.sum())),
                *worst,
            ]
        )
    cols = (
        "sensor",
        "events",
        "in GNSS outages",
        "sd horizontal median / max (cm)",
        "sd height median / max (cm)",
        "sd angles median / max (mgon)",
    )
    title = f"Sensor products ({tables[0].frame})" if tables else "Sensor products"
    return Table(title, cols, rows)


def sensor_figure(result: ProcessResult, t: SensorTable) -> Figure:
    """The events of one sensor on the track (those in GNSS outages marked) and their
    sigmas over time."""
    plt = pyplot()
    st = result.trajectory.state
    k = thin(len(st), MAX_TRACK_POINTS)
    north, east = local_north_east(st[k, 1], st[k, 2])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.5))
    ax.plot(east, north, color="0.75", lw=0.8, label="track")
    # Events on the same local plan (first epoch of the track as origin).
    lat = np.interp(t.time, st[:, 0], st[:, 1])
    lon = np.interp(t.time, st[:, 0], np.unwrap(st[:, 2]))
    en, ee = local_north_east(np.concatenate([st[:1, 1], lat]), np.concatenate([st[:1, 2], lon]))
    ok = ~t.in_outage
    ax.plot(ee[1:][ok], en[1:][ok], ".", ms=3, color="tab:blue", label="events")
    if t.in_outage.any():
        ax.plot(ee[1:][~ok], en[1:][~ok], "x", ms=5, color="tab:red", label="in a GNSS outage")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    if t.sd_enh is not None and t.sd_opk is not None:
        x = t.time - st[0, 0]
        bx.plot(
            x, 100 * np.hypot(t.sd_enh[:, 0], t.sd_enh[:, 1]), ".", ms=2, label="horizontal (cm)"
        )
        bx.plot(x, 100 * t.sd_enh[:, 2], ".", ms=2, label="height (cm)")
        cx = bx.twinx()
        cx.plot(x, t.sd_opk[:, 2] / MGON, ".", ms=2, color="tab:green", label="kappa (mgon)")
        cx.set_ylabel("kappa sd (mgon)")
        bx.set_xlabel(f"time from {st[0, 0]:.0f} s (GPS s)")
        bx.set_ylabel("position sd (cm)")
        bx.legend(loc="upper left")
        cx.legend(loc="upper right")
        bx.grid(True, alpha=0.3)
    fig.tight_layout()
    return Figure(
        f"sensor_{t.sensor.name}",
        f"Sensor {t.sensor.name}",
        f"Events of {t.sensor.name} on the track (crosses: in a GNSS outage, where the "
        "solution is inertial only) and the sigmas of the exported positions and kappa.",
        render(fig),
    )


def gnss_raw_table(g: GnssSummary) -> Table:
    """What RTKLIB made of the raw GNSS: epochs, fix shares, ratio, gaps, base."""
    rows = [[line] for line in g.lines()]
    opts = ", ".join(f"{k}={v}" for k, v in g.options.items())
    rows.append([f"options: {opts}"])
    return Table("GNSS from raw observations (RTKLIB)", ("",), rows)


def gnss_raw_figure(pos: Path) -> Figure:
    """Fix state, satellites and ratio of an RTKLIB solution over time."""
    from gnssins.io.gnss import Q_NAMES, gps_to_datetime, read_rtklib_pos

    g = read_rtklib_pos(pos)
    q = g.quality if g.quality is not None else np.zeros(len(g), dtype=int)
    plt = pyplot()
    t = g.time_s - g.time_s[0]
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    for k, name in Q_NAMES.items():
        on = q == k
        if on.any():
            axes[0].plot(t[on], q[on], ".", ms=3, label=name)
    axes[0].set_ylabel("Q (1 fix ... 5 single)")
    axes[0].invert_yaxis()
    axes[0].legend(loc="best", fontsize="small")
    if g.satellites is not None:
        axes[1].plot(t, g.satellites, lw=0.8)
    axes[1].set_ylabel("satellites")
    if g.ratio is not None:
        axes[2].semilogy(t, np.clip(g.ratio, 0.1, None), ".", ms=2)
    axes[2].set_ylabel("ratio")
    start = gps_to_datetime(g.week or 0, float(g.time_s[0]))
    axes[2].set_xlabel(f"time since {start:%Y-%m-%d %H:%M:%S} GPST (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return Figure(
        "gnss_raw",
        "GNSS from RTKLIB",
        "The RTKLIB solution the filter used: fix state per epoch, satellites, and the "
        "ambiguity ratio test (fixed at 3 and above by default).",
        render(fig),
    )


def _satellite_rows(inn: np.ndarray) -> dict[str, np.ndarray]:
    """The tightly coupled rows of a pass's innovation table by kind."""
    from gnssins.run.measurements import MEASUREMENT_KINDS, RANGE_KINDS

    out = {}
    for kind in RANGE_KINDS:
        if kind in MEASUREMENT_KINDS:
            out[kind] = inn[inn[:, 1] == MEASUREMENT_KINDS.index(kind)]
    return out


#: The columns of the satellite table per kind: its name there, unit, RMS digits.
_SATELLITE_COLUMNS = {
    "gnss_pseudorange": ("pseudoranges", "m", 3),
    "gnss_range_rate": ("range rates", "m/s", 3),
    "gnss_carrier_delta": ("carrier differences", "m", 4),
}


def satellite_table(inn: np.ndarray) -> Table | None:
    """Per satellite of tight coupling: each kind's measurements used and rejected (for
    the carrier phase differences, also those refused across a cycle slip), and the RMS
    of the used ones' innovations; the carrier's columns only where it was used; None
    without any."""
    rows_by = _satellite_rows(inn)
    pr = rows_by.get("gnss_pseudorange")
    if pr is None or not len(pr):
        return None
    kinds = [k for k in _SATELLITE_COLUMNS if len(rows_by.get(k, ()))]
    rows = []
    for label in np.unique(pr[:, 12]):
        cells = [satellite_name(label)]
        for k in kinds:
            r, (_, unit, digits) = rows_by[k], _SATELLITE_COLUMNS[k]
            mine = r[r[:, 12] == label]
            used = mine[mine[:, 9] > 0.5]
            rms = float(np.sqrt(np.mean(used[:, 2] ** 2))) if len(used) else float("nan")
            cells += [str(len(used)), str(len(mine) - len(used)), f"{rms:.{digits}f} {unit}"]
        rows.append(cells)
    columns = ["satellite"]
    for k in kinds:
        columns += [f"{_SATELLITE_COLUMNS[k][0]} used", "rejected", "innovation RMS"]
    return Table("Satellites (tight coupling, forward pass)", tuple(columns), rows)


def satellite_figure(inn: np.ndarray) -> Figure | None:
    """Satellites used per epoch and the pseudorange innovations per satellite over
    time (forward pass); None without tight coupling."""
    pr = _satellite_rows(inn).get("gnss_pseudorange")
    if pr is None or not len(pr):
        return None
    plt = pyplot()
    t0 = float(pr[0, 0])
    used = pr[pr[:, 9] > 0.5]
    times, counts = np.unique(used[:, 0], return_counts=True)
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    axes[0].plot(times - t0, counts, lw=0.8)
    axes[0].set_ylabel("satellites used")
    for label in np.unique(pr[:, 12]):
        mine = used[used[:, 12] == label]
        axes[1].plot(mine[:, 0] - t0, mine[:, 2], ".", ms=1, label=satellite_name(label))
    axes[1].set_ylabel("pseudorange innovation (m)")
    axes[1].set_xlabel("time since the first epoch (s)")
    axes[1].legend(loc="upper right", fontsize="x-small", ncol=6, markerscale=6)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return Figure(
        "satellites",
        "Satellites of tight coupling",
        "The satellites whose pseudoranges the forward pass used at each epoch, and each "
        "satellite's innovation (predicted minus measured, m) where used.",
        render(fig),
    )


def sky_figure(sky: np.ndarray, inn: np.ndarray) -> Figure:
    """The satellites' tracks over the sky (azimuth clockwise from north, elevation
    from the rim at 0 to the centre at 90 deg), each named at its end; the epochs at which
    the forward pass refused or rejected one of its measurements marked in red."""
    plt = pyplot()
    rows = _satellite_rows(inn)
    bad = np.concatenate(
        [r[r[:, 9] < 0.5][:, [0, 12]] for r in rows.values()] or [np.zeros((0, 2))]
    )
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(90, 0)
    ax.set_rticks([0, 15, 30, 45, 60, 75])
    for label in np.unique(sky[:, 1]):
        mine = sky[sky[:, 1] == label]
        el = np.degrees(mine[:, 3])
        (line,) = ax.plot(mine[:, 2], el, ".", ms=1.5)
        ax.annotate(
            satellite_name(label),
            (mine[-1, 2], el[-1]),
            fontsize="x-small",
            color=line.get_color(),
        )
        flagged = np.isin(mine[:, 0], bad[bad[:, 1] == label][:, 0])
        if flagged.any():
            ax.plot(mine[flagged, 2], el[flagged], "x", color="red", ms=4)
    fig.tight_layout()
    return Figure(
        "sky",
        "Sky plot",
        "The tracked satellites' directions over the run, seen from the first GNSS position "
        "(elevation 90 deg at the centre); red crosses where the forward pass rejected one "
        "of the satellite's measurements (or refused its carrier phase difference across "
        "a cycle slip).",
        render(fig),
    )


def timing_table(timings: dict[str, float]) -> Table:
    """Wall-clock seconds per stage."""
    rows = [[k, f"{v:.2f}"] for k, v in timings.items()]
    rows.append(["total", f"{sum(timings.values()):.2f}"])
    return Table("Timings (s)", ("stage", "seconds"), rows)


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:2em auto;max-width:1150px;
color:#222;padding:0 1em}
h1{margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ccc}
.sub{color:#666}
table{border-collapse:collapse;margin:.5em 0}td,th{padding:.25em .8em;border-bottom:1px solid #eee;
text-align:left;vertical-align:top}th{background:#f4f4f4}
td.num{text-align:right;font-variant-numeric:tabular-nums}
figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{color:#555;font-size:.92em}
pre{background:#f7f7f7;padding:1em;overflow-x:auto;font-size:.85em}
nav a{margin-right:1em}
"""


def _table_html(t: Table) -> str:
    esc = html.escape
    head = ""
    headed = any(t.columns)
    if headed:
        head = "<tr>" + "".join(f"<th>{esc(c)}</th>" for c in t.columns) + "</tr>"
    body = []
    for row in t.rows:
        cells = []
        for i, cell in enumerate(row):
            numeric = i > 0 and headed and (cell[:1].isdigit() or cell[:1] == "-")
            cls = ' class="num"' if numeric else ""
            tag = "th" if i == 0 and not headed else "td"
            cells.append(f"<{tag}{cls}>{esc(cell)}</{tag}>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<h2>{esc(t.title)}</h2>\n<table>{head}{''.join(body)}</table>"


def to_html(r: Report) -> str:
    """The page as one string."""
    esc = html.escape
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(r.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{esc(r.title)}</h1>",
    ]
    if r.subtitle:
        parts.append(f'<p class="sub">{esc(r.subtitle)}</p>')
    links = [f'<a href="#{f.name}">{esc(f.title)}</a>' for f in r.figures]
    if links:
        parts.append("<nav>" + "".join(links) + "</nav>")
    parts += [_table_html(t) for t in r.tables]
    for f in r.figures:
        data = base64.b64encode(f.png).decode("ascii")
        parts.append(
            f'<h2 id="{f.name}">{esc(f.title)}</h2><figure>'
            f'<img src="data:image/png;base64,{data}" alt="{esc(f.title)}">'
            f"<figcaption>{esc(f.caption)}</figcaption></figure>"
        )
    for head, text in r.texts.items():
        parts.append(f"<h2>{esc(head)}</h2><pre>{esc(text)}</pre>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(folder: str | os.PathLike[str], r: Report) -> Path:
    """Writes ``report.html`` and ``plots/<name>.png`` into ``folder``; returns the page."""
    folder = Path(folder)
    plots = folder / "plots"
    plots.mkdir(exist_ok=True)
    for f in r.figures:
        with atomic_file(plots / f"{f.name}.png") as t:
            t.write_bytes(f.png)
    page = folder / "report.html"
    with atomic_file(page) as t:
        t.write_text(to_html(r), encoding="utf-8")
    return page


__all__ = [
    "Figure",
    "Report",
    "Table",
    "comparison_table",
    "local_north_east",
    "plot_envelope",
    "process_figures",
    "render",
    "summary_table",
    "thin",
    "timing_table",
    "to_html",
    "write_report",
]
