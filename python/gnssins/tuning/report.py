"""The report of ``gnssins tune --report DIR``: the changed keys with their evidence, the
innovation statistics before and after, both objectives (the likelihood and the bridging
of withheld GNSS), the forward/reverse check, the evidence for the
mounting and the time offset, and the likelihood profile of every fitted parameter
(same page style as the process report, :mod:`gnssins.run.report`)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from gnssins.run import report
from gnssins.run.deviation import COMPONENTS
from gnssins.tuning.tune import TuneResult, toml_value


def changes_table(r: TuneResult) -> report.Table:
    """Every key the tuner set: old, new, evidence."""
    return report.Table(
        "What the tuner set",
        ("key", "was", "now", "evidence"),
        [
            (f"[{c.section}] {c.key}", toml_value(c.old), toml_value(c.new), c.evidence)
            for c in r.changes
        ],
    )


def innovations_table(r: TuneResult) -> report.Table:
    """Per measurement kind: updates, rejected and rms(normalized innovation per
    component) before and after."""
    rows = []
    for kind in sorted(set(r.before.stats) | set(r.after.stats)):
        b = r.before.stats.get(kind, (0, 0, math.nan))
        a = r.after.stats.get(kind, (0, 0, math.nan))
        rows.append((kind, f"{b[0]} / {b[1]}", f"{b[2]:.2f}", f"{a[0]} / {a[1]}", f"{a[2]:.2f}"))
    rows.append(
        ("objective (log-likelihood)", "", f"{r.before.loglik:.1f}", "", f"{r.after.loglik:.1f}")
    )
    return report.Table(
        "Innovations of the forward pass, before and after (1 is consistent)",
        (
            "measurement",
            "updates / rejected before",
            "rms(normalized) before",
            "updates / rejected after",
            "rms(normalized) after",
        ),
        rows,
    )


def check_table(r: TuneResult) -> report.Table | None:
    """The forward/reverse consistency of the tuned config (the check, not the
    objective)."""
    c = r.consistency
    if not c or "rms_sep_over_sigma" not in c:
        return None
    rows = [(name, f"{x:.2f}") for name, x in zip(COMPONENTS, c["rms_sep_over_sigma"], strict=True)]
    rows.append(("horizontal separation RMS", f"{c['horizontal_separation_rms_m']:.3f} m"))
    rows.append(("GNSS epochs rejected", str(c["gnss_rejected"])))
    return report.Table(
        "Check: forward against reverse with the tuned config, rms(separation / sigma)",
        ("component", "value"),
        rows,
    )


def objectives_table(r: TuneResult) -> report.Table | None:
    """Both objectives of the likelihood's noise and of the tuned (after the bridging
    search), None when the bridging was not cross-validated."""
    b = r.bridging
    if b is None:
        return None
    lik, tuned = b["likelihood"], b["bridging"]
    rows = [
        ("innovation log-likelihood", f"{lik['loglik']:.1f}", f"{r.after.loglik:.1f}"),
        *(
            (what, f"{lik[key]:.3f}", f"{tuned[key]:.3f}")
            for what, key in (
                ("bridging: geometric mean of the windows' RMS (m)", "geometric_mean_rms_m"),
                ("forward horizontal RMS in the windows (m)", "forward_rms_m"),
                ("forward horizontal maximum (m)", "forward_max_m"),
                ("rms(deviation / sigma) per horizontal component", "rms_over_sigma"),
            )
        ),
    ]
    lengths = "/".join(f"{x:g}" for x in b["lengths_s"])
    return report.Table(
        f"Objectives: {tuned['windows']} GNSS windows of {lengths} s withheld in turn "
        "(cross-validation), the forward solution against them",
        ("objective", "the likelihood's noise", "tuned"),
        rows,
    )


def evidence_table(r: TuneResult) -> report.Table:
    """Mounting, vehicle and clock evidence."""
    rows = []
    a = r.axes
    if a is not None:
        rows.append(
            (
                "sensor mean specific force (x, y, z)",
                ", ".join(f"{x:.3f}" for x in a.down_f) + " m/s^2",
            )
        )
        rows.append(("angle of the down axis from gravity", f"{a.down_angle_deg:.1f} deg"))
        rows.append(
            (
                "forward axis: correlation with the along-track acceleration",
                f"{a.forward_correlation:.2f} ({a.samples} epochs)",
            )
        )
        if a.lateral_slope is not None:
            rows.append(
                (
                    "lateral specific force per centripetal acceleration",
                    f"{a.lateral_slope:.2f} (ground vehicle: 1, aircraft: 0)",
                )
            )
    if r.clock is not None:
        rows.append(
            (
                "yaw-rate cross-correlation lag",
                "none told"
                if r.clock["lag_s"] is None
                else f"{r.clock['lag_s']:+.2f} s"
                + f" (correlation {r.clock['lag_correlation']:.2f})",
            )
        )
    if r.rest is not None:
        f = r.rest
        rows.append(
            (
                "rest",
                f"{f.rest_seconds:.0f} s in {f.rest_windows} windows; {f.motion_windows} moving",
            )
        )
    rows.append(("forward passes", f"{r.evaluations} in {r.seconds:.1f} s"))
    rows += [("note", n) for n in r.notes]
    return report.Table("Evidence", ("what", "value"), rows)


def profile_figure(r: TuneResult) -> report.Figure | None:
    """The log-likelihood along every fitted parameter, one line per step (the other
    parameters fixed), relative to that step's maximum."""
    from matplotlib.ticker import NullFormatter

    names = [n for n, steps in r.profiles.items() if any(len(xs) >= 3 for xs, _ in steps)]
    if not names:
        return None
    plt = report.pyplot()
    cols = 3
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.6 * rows), squeeze=False)
    for ax, name in zip(axes.ravel(), names, strict=False):
        steps = r.profiles[name]
        for k, (xs_, ys_) in enumerate(steps):
            xs, ys = np.asarray(xs_, float), np.asarray(ys_, float)
            ok = np.isfinite(ys)
            if ok.sum() < 2:
                continue
            order = np.argsort(xs[ok])
            x, y = xs[ok][order], ys[ok][order]
            ax.plot(x, y - y.max(), "o-", ms=3, label=f"step {k + 1}")
        allx = np.concatenate([np.asarray(xs, float) for xs, _ in steps])
        if name != "time_offset_s" and np.all(allx > 0):
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(name, fontsize=9)
        ax.set_ylim(-30.0, 2.0)
        ax.grid(alpha=0.3)
        if len(steps) > 1:
            ax.legend(fontsize=7)
    for ax in axes.ravel()[len(names) :]:
        ax.set_visible(False)
    fig.supylabel("log-likelihood - max of the step")
    fig.tight_layout()
    return report.Figure(
        "likelihood_profiles",
        "Likelihood profiles",
        "The objective at every evaluation along each parameter, one line per step (a sweep "
        "of the noise search with the other parameters fixed; the scan and the refinement of "
        "the time offset), relative to the step's maximum; the time offset in s, the others "
        "in their config units (per-axis values by axis).",
        report.render(fig),
    )


def write_tune_report(folder: str | os.PathLike[str], r: TuneResult, config_name: str) -> Path:
    """Writes ``report.html`` and its plots into ``folder``."""
    Path(folder).mkdir(parents=True, exist_ok=True)
    tables = [changes_table(r), innovations_table(r)]
    tables += [t for t in (objectives_table(r), check_table(r)) if t is not None]
    tables.append(evidence_table(r))
    fig = profile_figure(r)
    page = report.Report(
        title=f"gnssins tune: {config_name}",
        subtitle=f"{len(r.changes)} keys set in {r.seconds:.0f} s ({r.evaluations} forward passes)",
        tables=tables,
        figures=[fig] if fig is not None else [],
    )
    return report.write_report(folder, page)


__all__ = ["write_tune_report"]
