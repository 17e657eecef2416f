"""IMU noise from a static record: overlapping Allan deviation per axis and the error-model
parameters the processing configuration asks for (IEEE Std 952-1997, Annex C; El-Sheimy,
Hou & Niu 2008).

Method, per axis of the rates (gyro ``dtheta / dt``, accelerometer ``dv / dt``):

1. The static signal is removed: the attitude is levelled from the mean specific force
   and gyrocompassed from the mean rate, and the earth rate and normal gravity at the
   site latitude, rotated into the body, are subtracted (what is left is bias and noise).
2. Overlapping Allan deviation (:func:`overlapping_allan`, in the core) at 40
   log-spaced cluster times.
3. A fit of the Allan variance model of the filter's error model — white noise (angle /
   velocity random walk ``N``), a first-order Gauss-Markov process (variance ``sigma^2``,
   correlation time ``T``) and, optionally, rate random walk ``K``, on relative residuals
   weighted by ``1 / sqrt(tau)`` (the square root of the number of independent clusters)::

       AVAR(tau) = N^2 / tau
                   + (2 sigma^2 T / tau^2) [tau - T (3 - 4 e^(-tau/T) + e^(-2 tau/T)) / 2]
                   + K^2 tau / 3

   (the Gauss-Markov term behaves as a rate random walk ``2 sigma^2 tau / (3 T)`` for
   ``tau << T`` and as white noise ``2 sigma^2 T / tau`` for ``tau >> T``). For each ``T``
   of a logarithmic grid the coefficients follow from non-negative least squares on the
   relative residuals; the ``T`` with the smallest residual wins.
4. The Gauss-Markov part is then refined by the Whittle likelihood of the spectrum of
   1 s means (:func:`fit_gauss_markov_psd`), started from the Allan fit: on simulated
   records it is less biased in the correlation time than the Allan fit alone, whose
   estimate of ``T`` runs ~15 % short when the process is not far above the white noise.
5. Reported alongside: the bias instability of IEEE 952 (minimum of the Allan deviation /
   0.664) and the cluster time of that minimum.

The parameters of the three axes of a sensor are combined for the configuration, which
models every axis alike: mean ``N``, mean ``sigma^2``, geometric mean ``T``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import minimize, nnls

from gnssins import _core
from gnssins.io.imu import sample_intervals
from gnssins.units import DEG_PER_H, DEG_PER_SQRT_H, MPS_PER_SQRT_H

#: Bias instability = minimum Allan deviation / this (flicker floor, IEEE 952).
FLICKER_FACTOR = 0.664
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class AxisNoise:
    """The Allan deviation of one axis and the fitted parameters (SI: rad/s or m/s^2)."""

    sensor: str
    axis: str
    taus: np.ndarray
    adev: np.ndarray
    #: White noise density N (rad/sqrt(s) or m/s/sqrt(s)).
    white: float
    gm_sigma: float
    gm_tau_s: float
    rate_random_walk: float
    bias_instability: float
    bias_instability_tau_s: float
    #: Mean of the residual signal (bias) over the record.
    bias: float

    @property
    def gm_beta(self) -> float:
        """1 / correlation time (1/s)."""
        return 1.0 / self.gm_tau_s

    def model(self, taus: np.ndarray) -> np.ndarray:
        """The fitted Allan deviation at ``taus``."""
        return np.sqrt(
            _basis(taus, self.gm_tau_s)
            @ [self.white**2, self.gm_sigma**2, self.rate_random_walk**2]
        )


def _basis(taus: np.ndarray, t: float) -> np.ndarray:
    tau = np.asarray(taus, dtype=float)
    x = tau / t
    gm = 2.0 * t / tau**2 * (tau - t * (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x)) / 2.0)
    return np.column_stack([1.0 / tau, gm, tau / 3.0])


def fit_allan(
    taus: np.ndarray, adev: np.ndarray, rate_random_walk: bool = False
) -> tuple[float, float, float, float]:
    """``(N, sigma, T, K)`` of the model above fitted to an Allan deviation curve."""
    avar = np.asarray(adev, dtype=float) ** 2
    # Relative residuals weighted by the square root of the number of independent
    # clusters (proportional to 1 / sqrt(tau)): long cluster times are uncertain.
    weight = np.ones_like(avar)
    best: tuple[float, np.ndarray, float] | None = None
    span = (taus[0] / 3.0, taus[-1] * 3.0)
    for t in np.geomspace(*span, 160):
        a = _basis(taus, t)
        if not rate_random_walk:
            a = a[:, :2]
        coef, _ = nnls(a * (weight / avar)[:, None], weight)
        resid = float(np.sum(((a @ coef / avar - 1.0) * weight) ** 2))
        if best is None or resid < best[0]:
            best = (resid, coef, float(t))
    assert best is not None
    _, coef, t = best
    k = float(np.sqrt(coef[2])) if rate_random_walk else 0.0
    return float(np.sqrt(coef[0])), float(np.sqrt(coef[1])), t, k


def fit_gauss_markov_psd(
    y: np.ndarray, rate_hz: float, start: tuple[float, float, float], block_s: float = 1.0
) -> tuple[float, float, float]:
    """``(N, sigma, T)`` of white noise plus a first-order Gauss-Markov process by the
    Whittle likelihood of the periodogram of ``block_s`` means (Whittle 1953; Percival &
    Walden 1993, Ch. 10): minimizes ``sum(log S(f) + I(f) / S(f))`` with the model
    spectrum ``S = N^2 + sigma^2 (1 - a^2) L / |1 - a exp(-2 pi i f L)|^2``,
    ``a = exp(-L / T)``, starting from ``start`` (the Allan fit)."""
    n_per = max(1, round(block_s * rate_hz))
    length = n_per / rate_hz
    m = y.size // n_per
    b = y[: m * n_per].reshape(m, n_per).mean(axis=1)
    b = b - b.mean()
    per = (length / m) * np.abs(np.fft.rfft(b)[1:]) ** 2
    z = np.exp(-2j * np.pi * np.fft.rfftfreq(m, d=length)[1:] * length)

    def nll(theta: np.ndarray) -> float:
        n2, s2, t = np.exp(theta)
        a = np.exp(-length / t)
        spec = n2 + s2 * (1.0 - a * a) * length / np.abs(1.0 - a * z) ** 2
        return float(np.sum(np.log(spec) + per / spec))

    n0, s0, t0 = start
    x0 = np.log([max(n0, 1e-30) ** 2, max(s0, n0 / np.sqrt(t0), 1e-30) ** 2, t0])
    r = minimize(
        nll, x0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 4000}
    )
    n2, s2, t = np.exp(r.x)
    return float(np.sqrt(n2)), float(np.sqrt(s2)), float(t)


def static_residuals(imu: np.ndarray, lat_rad: float, height_m: float = 0.0) -> np.ndarray:
    """(n, 6) gyro rates (rad/s) and specific forces (m/s^2) of a static record with the
    earth rate and gravity removed (attitude levelled and gyrocompassed from the means)."""
    dt = sample_intervals(imu[:, 0])
    w = imu[:, 1:4] / dt[:, None]
    f = imu[:, 4:7] / dt[:, None]
    fm, wm = f.mean(axis=0), w.mean(axis=0)
    # Levelling: the body's down axis from the mean specific force (f = -g along down).
    down = -fm / np.linalg.norm(fm)
    # Gyrocompassing: north is the horizontal part of the mean earth rate.
    north = wm - down * (wm @ down)
    north /= np.linalg.norm(north)
    east = np.cross(down, north)
    c_nb = np.vstack([north, east, down])  # rows: n-frame axes in body coordinates
    g = _core.normal_gravity(lat_rad, height_m)
    w_ie_n = _core.OMEGA_IE * np.array([np.cos(lat_rad), 0.0, -np.sin(lat_rad)])
    f_n = np.array([0.0, 0.0, -g])
    return np.column_stack([w - c_nb.T @ w_ie_n, f - c_nb.T @ f_n])


def overlapping_allan(
    y: np.ndarray, rate_hz: float, taus: np.ndarray | Literal["octave", "all"] = "octave"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of the rates ``y`` sampled at ``rate_hz`` (the core's
    ``gnssins_core::allan``; IEEE Std 952-1997, NIST SP 1065 eq. 11): cluster times (s),
    deviations and numbers of second differences. ``taus`` are wanted cluster times
    (rounded to whole samples, duplicates dropped), "octave" (1, 2, 4, ... samples) or
    "all" (every whole number of samples: the work grows with the square of the record).
    Cluster times that leave fewer than two second differences are left out."""
    y = np.ascontiguousarray(y, dtype=float)
    n = y.shape[0]
    if isinstance(taus, str):
        if taus == "octave":
            m = 2 ** np.arange(int(np.floor(np.log2(n + 1))) + 1)
        elif taus == "all":
            m = np.arange(1, n + 1)
        else:
            raise ValueError(f"taus: 'octave', 'all' or cluster times, got {taus!r}")
    else:
        m = np.unique(np.round(np.asarray(taus, dtype=float) * rate_hz))
        m = m[(m > 0) & (m < n + 1)]
    t, adev, count = _core.allan_deviation(y, float(rate_hz), [int(x) for x in m])
    return t, adev, count


def characterize(
    imu: np.ndarray, lat_rad: float, height_m: float = 0.0, rate_random_walk: bool = False
) -> list[AxisNoise]:
    """The six axes' Allan deviations and fitted parameters of a static (n, 7) record."""
    if imu.shape[0] < 1000:
        raise ValueError(f"a static record of {imu.shape[0]} samples is too short (>= 1000)")
    rate = 1.0 / float(np.median(np.diff(imu[:, 0])))
    res = static_residuals(imu, lat_rad, height_m)
    duration = imu.shape[0] / rate
    taus = np.geomspace(1.0 / rate, duration / 8.0, 40)
    out = []
    for j in range(6):
        sensor = "gyro" if j < 3 else "accel"
        t, ad, _ = overlapping_allan(res[:, j], rate, taus)
        n, sig, tau_gm, k = fit_allan(t, ad, rate_random_walk)
        if sig > 0:
            # The Allan fit locates the process; the likelihood of the spectrum fixes it.
            _, sig, tau_gm = fit_gauss_markov_psd(res[:, j], rate, (n, sig, tau_gm))
        i = int(np.argmin(ad))
        out.append(
            AxisNoise(
                sensor=sensor,
                axis=AXES[j % 3],
                taus=t,
                adev=ad,
                white=n,
                gm_sigma=sig,
                gm_tau_s=tau_gm,
                rate_random_walk=k,
                bias_instability=float(ad[i] / FLICKER_FACTOR),
                bias_instability_tau_s=float(t[i]),
                bias=float(res[:, j].mean()),
            )
        )
    return out


#: Axes whose white noise differs by more than this factor get a value each.
PER_AXIS_RATIO = 1.25


def config_values(axes: list[AxisNoise]) -> dict[str, float | list[float]]:
    """The ``[imu]`` keys of the processing configuration (user units) from the axes: the
    white noise as one value (the mean), or per axis ``[x, y, z]`` when the axes differ
    by more than :data:`PER_AXIS_RATIO`; the Gauss-Markov process shared."""
    out: dict[str, float | list[float]] = {}
    for sensor, key_n, unit_n in (
        ("gyro", "gyro_arw_deg_per_sqrt_h", DEG_PER_SQRT_H),
        ("accel", "accel_vrw_mps_per_sqrt_h", MPS_PER_SQRT_H),
    ):
        a = [x for x in axes if x.sensor == sensor]
        white = [x.white / unit_n for x in a]
        if len(white) == 3 and max(white) > PER_AXIS_RATIO * min(white):
            out[key_n] = [float(w) for w in white]
        else:
            out[key_n] = float(np.mean(white))
        seen = [x for x in a if x.gm_sigma > 0]
        if not seen:
            continue  # no Gauss-Markov process above the white noise of this record
        w = np.array([x.gm_sigma**2 for x in seen])
        beta = 1.0 / float(np.exp(np.average(np.log([x.gm_tau_s for x in seen]), weights=w)))
        sigma2 = float(np.mean([x.gm_sigma**2 for x in a]))
        if sensor == "gyro":
            out["gyro_gm_beta_per_s"] = beta
            out["gyro_gm_sigma2_rad2_per_s2"] = sigma2
        else:
            out["accel_gm_beta_per_s"] = beta
            out["accel_gm_sigma2_m2_per_s4"] = sigma2
    return out


def toml_snippet(axes: list[AxisNoise]) -> str:
    """The ``[imu]`` section to paste into a processing configuration."""
    v = config_values(axes)
    lines = ["[imu]  # from gnssins imu-noise (Allan deviation fit)"]

    def value(x: float | list[float]) -> str:
        return f"[{', '.join(f'{w:.6g}' for w in x)}]" if isinstance(x, list) else f"{x:.6g}"

    lines += [f"{k} = {value(x)}" for k, x in v.items()]
    for sensor in ("gyro", "accel"):
        if f"{sensor}_gm_beta_per_s" not in v:
            lines.append(
                f"# {sensor}: no Gauss-Markov process above the white noise of this record"
            )
    return "\n".join(lines) + "\n"


def table_rows(axes: list[AxisNoise]) -> list[list[str]]:
    """Per axis, in user units: ARW/VRW, bias instability, GM sigma and correlation time."""
    rows = []
    for x in axes:
        gyro = x.sensor == "gyro"
        n = x.white / (DEG_PER_SQRT_H if gyro else MPS_PER_SQRT_H)
        b = x.bias_instability / (DEG_PER_H if gyro else 1e-6 * 9.80665)
        s = x.gm_sigma / (DEG_PER_H if gyro else 1e-6 * 9.80665)
        rows.append(
            [
                f"{x.sensor} {x.axis}",
                f"{n:.4g} {'deg/sqrt(h)' if gyro else 'm/s/sqrt(h)'}",
                f"{b:.4g} {'deg/h' if gyro else 'micro-g'} @ {x.bias_instability_tau_s:.0f} s",
                f"{s:.4g} {'deg/h' if gyro else 'micro-g'}" if x.gm_sigma > 0 else "not seen",
                f"{x.gm_tau_s:.0f} s" if x.gm_sigma > 0 else "-",
            ]
        )
    return rows


def plot(axes: list[AxisNoise], path: str) -> None:
    """The Allan curves with the fitted model, one panel per sensor, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, panels = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, sensor, unit, scale in (
        (panels[0], "gyro", "deg/h", DEG_PER_H),
        (panels[1], "accel", "micro-g", 1e-6 * 9.80665),
    ):
        for x in (a for a in axes if a.sensor == sensor):
            (line,) = ax.loglog(x.taus, x.adev / scale, label=f"{sensor} {x.axis}")
            ax.loglog(x.taus, x.model(x.taus) / scale, "--", color=line.get_color(), lw=1)
        ax.set_xlabel("cluster time tau (s)")
        ax.set_ylabel(f"Allan deviation ({unit})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="solid: data, dashed: fit")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


__all__ = ["AxisNoise", "characterize", "config_values", "fit_allan", "plot", "toml_snippet"]
