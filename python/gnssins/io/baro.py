"""Barometer files: a time, a pressure or a height, and a sigma per line, in any column
layout; pressures become heights by the standard atmosphere.

The standard atmosphere's troposphere (ICAO 1993; ISO 2533): temperature falling by
``L = 0.0065 K/m`` from ``T0 = 288.15 K`` at ``p0 = 101325 Pa``, so
``h = T0 / L (1 - (p / p0)^(R L / (g M)))`` with ``R L / (g M) = 0.190263``. The height is
the standard atmosphere's, not the ellipsoidal one: their difference (the weather, the
temperature, the geoid) is the filter's barometer bias state."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io._util import read_laid_out_table

#: Standard atmosphere at sea level: pressure (Pa), temperature (K), lapse rate (K/m).
P0_PA = 101325.0
T0_K = 288.15
LAPSE_K_PER_M = 0.0065
#: The exponent R L / (g M) of the troposphere's pressure law.
EXPONENT = 0.190263
#: Pressures of the standard atmosphere's troposphere and a margin (Pa): 11 km and below
#: the Dead Sea.
PRESSURE_RANGE_PA = (20_000.0, 110_000.0)
#: Pascal per unit of pressure.
PRESSURE_UNITS = {"Pa": 1.0, "hPa": 100.0, "kPa": 1000.0}


def pressure_height(p_pa: np.ndarray) -> np.ndarray:
    """Height of the standard atmosphere (m) at pressures ``p_pa`` (Pa)."""
    return T0_K / LAPSE_K_PER_M * (1.0 - (np.asarray(p_pa) / P0_PA) ** EXPONENT)


def height_pressure(h_m: np.ndarray) -> np.ndarray:
    """The pressure (Pa) of the standard atmosphere at heights ``h_m`` (m): the inverse of
    :func:`pressure_height`."""
    return P0_PA * (1.0 - np.asarray(h_m) * LAPSE_K_PER_M / T0_K) ** (1.0 / EXPONENT)


def read_baro(
    path: str | Path,
    *,
    delimiter: str | None = None,
    skip_lines: int = 0,
    time_column: int = 1,
    time_scale_s: float = 1.0,
    value_column: int = 2,
    sd_column: int = 3,
    sd: float = 0.5,
    quantity: str = "auto",
    pressure_unit: str = "Pa",
) -> tuple[np.ndarray, str]:
    """Reads barometric heights: ``(k, 3)`` time (s), height (m), sd (m), and what the
    values were (``"pressure"`` or ``"height"``). Columns count from 1; ``sd_column = 0``
    takes ``sd`` (in the value's unit) for every epoch. A pressure's sigma becomes a
    height's by the slope of the standard atmosphere there. Refuses non-increasing time,
    a non-positive sigma, and pressures outside the troposphere, naming the line."""
    p = Path(path)
    cols = [time_column, value_column] + ([sd_column] if sd_column else [])
    a, lines = read_laid_out_table(p, cols, delimiter, skip_lines)
    t = a[:, time_column - 1] * time_scale_s
    v = a[:, value_column - 1]
    s = a[:, sd_column - 1] if sd_column else np.full(len(v), sd)
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        raise FileFormatError(p, "time does not increase", int(lines[back[0] + 1]))
    bad = np.flatnonzero(~(s > 0))
    if bad.size:
        raise FileFormatError(p, "standard deviation must be positive", int(lines[bad[0]]))
    scale = PRESSURE_UNITS[pressure_unit]
    if quantity == "auto":
        quantity = "pressure" if np.median(v) * scale > PRESSURE_RANGE_PA[0] else "height"
    if quantity == "height":
        return np.column_stack([t, v, s]), quantity
    p_pa = v * scale
    lo, hi = PRESSURE_RANGE_PA
    out = np.flatnonzero((p_pa < lo) | (p_pa > hi))
    if out.size:
        raise FileFormatError(
            p,
            f"pressure {v[out[0]]:g} {pressure_unit} is outside {lo / scale:g} .. "
            f"{hi / scale:g} {pressure_unit} (pressure_unit?)",
            int(lines[out[0]]),
        )
    h = pressure_height(p_pa)
    # dh/dp of the standard atmosphere at p (negative): the sigma in metres.
    slope = T0_K / LAPSE_K_PER_M * EXPONENT * (p_pa / P0_PA) ** (EXPONENT - 1.0) / P0_PA
    return np.column_stack([t, h, s * scale * slope]), quantity
