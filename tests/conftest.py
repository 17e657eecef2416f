"""Shared fixtures: short simulated flights (fixed seeds) reused across tests."""

from __future__ import annotations

import pytest

from gnssins.sim import SimConfig, SimResult, simulate

#: A short flight that still has rest, take-off, two survey lines and a turn.
SHORT = dict(duration_s=900.0, rest_s=60.0)


@pytest.fixture(scope="session")
def short_sim() -> SimResult:
    """900 s flight at 200 Hz with default sensor errors, lever arm and GNSS noise."""
    return simulate(SimConfig(**SHORT, imu_rate_hz=200.0, seed=5))


@pytest.fixture(scope="session")
def gnss_sim() -> SimResult:
    """Long enough a GNSS record for noise statistics: 2400 s, 12000 epochs."""
    return simulate(SimConfig(duration_s=2400.0, rest_s=60.0, imu_rate_hz=100.0, seed=9))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests marked ``long(seconds)`` first, the longest first (their files so too:
    ``make test`` hands pytest-xdist's workers whole files, in this order), so that the
    parallel run does not end on one of them alone."""

    def seconds(item: pytest.Item) -> float:
        m = item.get_closest_marker("long")
        return -float(m.args[0]) if m is not None else 0.0

    items.sort(key=seconds)
