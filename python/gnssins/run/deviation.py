"""Deviations of one trajectory from another at the same epochs, in local units."""

from __future__ import annotations

import numpy as np

from gnssins import _core
from gnssins.units import MGON

#: Names of the deviation components, in the order of :func:`state_deviation`'s columns.
COMPONENTS = (
    "north_m",
    "east_m",
    "down_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "roll_mgon",
    "pitch_mgon",
    "heading_mgon",
)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wraps angles (rad) into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def state_deviation(state: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``state - reference`` for two (n, 10) core state arrays at the same epochs.

    Returns an (n, 9) array: north, east, down (m) on the reference's ellipsoidal radii;
    velocity differences (m/s); roll, pitch, heading differences (mgon), wrapped.
    """
    state = np.asarray(state, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if state.shape != reference.shape or state.ndim != 2 or state.shape[1] != 10:
        raise ValueError(f"need two (n, 10) arrays, got {state.shape} and {reference.shape}")
    lat, h = reference[:, 1], reference[:, 3]
    m, n = _core.radii(np.ascontiguousarray(lat))
    out = np.empty((state.shape[0], 9))
    out[:, 0] = (state[:, 1] - lat) * (m + h)
    out[:, 1] = wrap_angle(state[:, 2] - reference[:, 2]) * (n + h) * np.cos(lat)
    out[:, 2] = h - state[:, 3]
    out[:, 3:6] = state[:, 4:7] - reference[:, 4:7]
    out[:, 6:9] = wrap_angle(state[:, 7:10] - reference[:, 7:10]) / MGON
    return out
