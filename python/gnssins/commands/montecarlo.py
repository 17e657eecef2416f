"""``gnssins montecarlo``: N seeds of ``simulate`` + ``process`` (with the simulation's
true error model) on the distributed engine, and whether the filter's sigmas are honest.

Per run and state group (position, velocity, attitude) the error of the final solution
against the exact truth gives rms(error / sigma) and, at every output epoch, the
normalized estimation error squared (NEES) ``eps_k = sum_i (e_ki / sigma_ki)^2`` over the
group's three components, with the diagonal of the covariance (the files carry sigmas,
not covariances). With N runs the average ``mean_k = (1/N) sum_runs eps_k`` is, for an
honest filter, ``chi^2(3 N) / N`` distributed at every epoch (Bar-Shalom, Li &
Kirubarajan 2001, Sec. 5.4): its two-sided 95 % band is
``[chi2.ppf(0.025, 3N), chi2.ppf(0.975, 3N)] / N``. Reported per group: the time average
of ``mean_k`` (the figure to hold against the band), the share of epochs whose ``mean_k``
lies in the band, and the distribution of the runs' rms(error / sigma).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gnssins import engine
from gnssins.errors import GnssinsError, InputError
from gnssins.io._util import atomic_dir
from gnssins.sim import SimConfig

#: The state groups, their columns in :attr:`Comparison.deviations` (the attitude in
#: mgon) and in the trajectory's sigmas.
GROUPS = {"position": (slice(0, 3), slice(0, 3)), "velocity": (slice(4, 7), slice(3, 6))}
GROUPS["attitude"] = (slice(7, 10), slice(6, 9))
#: Dimension of each group (its NEES has this many degrees of freedom per run).
DOF = 3
#: Output rate of each run's solution for the statistics (Hz).
RATE_HZ = 1.0


def run_seed(
    sim_fields: dict[str, Any], seed: int, states: list[str], coupling: str = "loose"
) -> dict[str, Any]:
    """One run on a worker: simulate with ``seed``, process with the true model (loosely
    coupled on the simulated positions, or tightly on the simulated raw observations),
    score against the truth. Returns the epochs, the NEES per group and rms(error /
    sigma)."""
    import tempfile

    from gnssins.run.compare import compare
    from gnssins.run.process import run
    from gnssins.sim import filter_config, simulate
    from gnssins.units import MGON

    t0 = time.perf_counter()
    cfg = SimConfig.from_dict({**sim_fields, "seed": seed})
    decimation = max(1, round(cfg.imu_rate_hz / RATE_HZ))
    try:
        sim = simulate(cfg)
        config = filter_config(cfg, states, decimation)
        if coupling == "tight":
            assert sim.raw_rinex is not None
            with tempfile.TemporaryDirectory(prefix="gnssins-mc-") as tmp:
                obs = Path(tmp) / "rover.obs"
                obs.write_text(sim.raw_rinex, encoding="ascii")
                result = run(config, sim.imu, sim.gnss, ranges=cfg.true_ranges(obs))
        else:
            result = run(config, sim.imu, sim.gnss)
    except GnssinsError as e:  # the same for every seed: the client says it once
        return {"seed": seed, "error": str(e)}
    traj = result.trajectory
    c = compare(traj, sim.truth, exact=True)
    assert traj.sd is not None
    keep = np.isin(traj.time, c.time)
    sd = traj.sd[keep]
    out: dict[str, Any] = {"seed": seed, "time": c.time - c.time[0], "wall_s": 0.0}
    for name, (dev_cols, sd_cols) in GROUPS.items():
        e = c.deviations[:, dev_cols]
        if name == "attitude":
            e = e * MGON
        z = e / sd[:, sd_cols]
        out[f"nees_{name}"] = np.sum(z**2, axis=1)
        out[f"ratio_{name}"] = float(np.sqrt(np.mean(z**2)))
    out["wall_s"] = round(time.perf_counter() - t0, 2)
    return out


@dataclasses.dataclass
class MonteCarlo:
    """The runs' figures and their summary."""

    runs: list[dict[str, Any]]
    #: Per group: band, time-averaged mean NEES, share of epochs in the band, the runs'
    #: rms(error / sigma) (mean, 5th and 95th percentile).
    summary: dict[str, dict[str, Any]]
    time: np.ndarray
    #: Per group: the mean NEES over the runs at every epoch.
    mean_nees: dict[str, np.ndarray]
    seconds: float


def nees_band(runs: int, dof: int = DOF) -> tuple[float, float]:
    """The two-sided 95 % band of the mean of ``runs`` NEES values of ``dof`` degrees of
    freedom each."""
    # The chi-square quantiles through scipy.special (scipy.stats takes a second to
    # import): chdtri(n, p) is the point above which the probability is p.
    from scipy.special import chdtri

    n = runs * dof
    return float(chdtri(n, 0.975) / runs), float(chdtri(n, 0.025) / runs)


def summarize(runs: list[dict[str, Any]], seconds: float) -> MonteCarlo:
    """The Monte Carlo figures of ``runs`` (all on the same epochs)."""
    n = min(len(r["time"]) for r in runs)
    t = runs[0]["time"][:n]
    lo, hi = nees_band(len(runs))
    summary: dict[str, dict[str, Any]] = {}
    means: dict[str, np.ndarray] = {}
    for name in GROUPS:
        m = np.mean([r[f"nees_{name}"][:n] for r in runs], axis=0)
        ratios = np.array([r[f"ratio_{name}"] for r in runs])
        means[name] = m
        summary[name] = {
            "band": [lo, hi],
            "mean_nees": float(np.mean(m)),
            "inside_band": bool(lo <= np.mean(m) <= hi),
            "epochs_in_band": float(np.mean((m >= lo) & (m <= hi))),
            "rms_err_over_sigma": {
                "mean": float(np.mean(ratios)),
                "p5": float(np.percentile(ratios, 5)),
                "p95": float(np.percentile(ratios, 95)),
            },
        }
    return MonteCarlo(runs, summary, t, means, seconds)


def run_montecarlo(
    sim: SimConfig,
    runs: int,
    first_seed: int = 1,
    workers: int | None = None,
    scheduler: str | None = None,
    states: list[str] | None = None,
    progress: Callable[[int, int], object] | None = None,
    coupling: str = "loose",
) -> MonteCarlo:
    """``runs`` seeds from ``first_seed`` of ``sim`` on the engine (a local cluster of
    ``workers`` processes or the cluster at ``scheduler``), ``coupling`` "loose" or
    "tight" (on the simulated raw observations: ``sim.raw_nav`` set, its files readable
    by the workers)."""
    from distributed import as_completed

    if coupling not in ("loose", "tight"):
        raise InputError(f"coupling: loose or tight, got {coupling!r}")
    if coupling == "tight" and not sim.raw_nav:
        raise InputError(
            "montecarlo --coupling tight: the simulation needs raw observations "
            "(raw_nav in --config)"
        )
    t0 = time.perf_counter()
    fields = sim.to_dict()
    blocks = ["accel_bias", "gyro_drift"] if states is None else states
    done: list[dict[str, Any]] = []
    with engine.client(workers, scheduler) as c:
        futures = [
            c.submit(run_seed, fields, first_seed + k, blocks, coupling, pure=False)
            for k in range(runs)
        ]
        for fut in as_completed(futures):
            r = fut.result()
            if "error" in r:
                c.cancel(futures)
                raise InputError(f"montecarlo, seed {r['seed']}: {r['error']}")
            done.append(r)
            if progress:
                progress(len(done), runs)
    done.sort(key=lambda r: r["seed"])
    return summarize(done, time.perf_counter() - t0)


def write_montecarlo(mc: MonteCarlo, sim: SimConfig, out_dir: str | Path) -> list[Path]:
    """montecarlo.json (summary, per-run figures, the simulation), runs.csv and
    report.html into ``out_dir``, all or nothing."""
    from gnssins.run import report

    out = Path(out_dir)
    with atomic_dir(out) as tmp:
        per_run = [
            {"seed": r["seed"], "wall_s": r["wall_s"]}
            | {f"rms_err_over_sigma_{g}": r[f"ratio_{g}"] for g in GROUPS}
            | {f"mean_nees_{g}": float(np.mean(r[f"nees_{g}"])) for g in GROUPS}
            for r in mc.runs
        ]
        doc = {
            "runs": len(mc.runs),
            "seconds": mc.seconds,
            "summary": mc.summary,
            "simulation": sim.to_dict(),
            "per_run": per_run,
        }
        (tmp / "montecarlo.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        cols = list(per_run[0])
        lines = [",".join(cols)] + [",".join(f"{r[c]}" for c in cols) for r in per_run]
        (tmp / "runs.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
        page = report.Report(
            title=f"gnssins montecarlo: {len(mc.runs)} runs",
            subtitle=f"{sim.duration_s:.0f} s flights at {sim.imu_rate_hz:g} Hz, the true "
            "error model; NEES with the diagonal of the covariance",
            tables=[summary_table(mc)],
            figures=figures(mc),
        )
        report.write_report(tmp, page)
        names = sorted(p.name for p in tmp.iterdir())
    return [out / n for n in names]


def summary_table(mc: MonteCarlo) -> Any:
    """The per-group figures as a report table."""
    from gnssins.run.report import Table

    rows = []
    for g, s in mc.summary.items():
        r = s["rms_err_over_sigma"]
        lo, hi = s["band"]
        rows.append(
            [
                g,
                f"{s['mean_nees']:.2f}",
                f"{lo:.2f}-{hi:.2f}",
                "yes" if s["inside_band"] else "no",
                f"{100 * s['epochs_in_band']:.0f} %",
                f"{r['mean']:.2f} ({r['p5']:.2f}-{r['p95']:.2f})",
            ]
        )
    return Table(
        "Consistency of the sigmas",
        [
            "group",
            "mean NEES (time average)",
            "95 % band",
            "inside",
            "epochs in band",
            "rms(error/sigma): mean (5-95 %)",
        ],
        rows,
    )


def figures(mc: MonteCarlo) -> list[Any]:
    """The mean NEES over time with its band, and the runs' rms(error / sigma)."""
    from gnssins.run.report import Figure, pyplot, render

    plt = pyplot()
    fig, axes = plt.subplots(len(GROUPS), 1, figsize=(11, 8), sharex=True)
    for ax, (g, m) in zip(axes, mc.mean_nees.items(), strict=True):
        lo, hi = mc.summary[g]["band"]
        ax.plot(mc.time / 60.0, m, lw=0.8, label=f"mean NEES over {len(mc.runs)} runs")
        ax.axhspan(lo, hi, color="tab:green", alpha=0.15, lw=0, label="95 % band")
        ax.axhline(DOF, color="k", lw=0.6, ls=":")
        ax.set_ylabel(f"{g} NEES")
        ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time since the start (min)")
    fig.tight_layout()
    nees = Figure(
        "nees",
        "Mean NEES over time",
        f"The mean over the runs of the NEES of each state group (3 degrees of freedom; "
        f"dotted: its expectation 3) against the 95 % band of that mean for {len(mc.runs)} "
        "runs.",
        render(fig),
    )
    fig, axes = plt.subplots(1, len(GROUPS), figsize=(11, 3.5))
    for ax, g in zip(axes, GROUPS, strict=True):
        ax.hist([r[f"ratio_{g}"] for r in mc.runs], bins=15, color="tab:blue", alpha=0.8)
        ax.axvline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xlabel(f"{g}: rms(error / sigma)")
    axes[0].set_ylabel("runs")
    fig.tight_layout()
    hist = Figure(
        "ratios",
        "rms(error / sigma) per run",
        "Distribution over the runs of each run's rms(error / sigma) per state group "
        "(honest sigmas: near 1).",
        render(fig),
    )
    return [nees, hist]
