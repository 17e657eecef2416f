"""The hand-written stub ``gnssins/_core.pyi`` matches the compiled module."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import gnssins
from gnssins import _core

STUB = Path(gnssins.__file__).with_name("_core.pyi")


def stub_names():
    tree = ast.parse(STUB.read_text())
    funcs, others = {}, set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            funcs[node.name] = [a.arg for a in node.args.args]
        elif isinstance(node, ast.ClassDef):
            others.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            others.add(node.target.id)
    return funcs, others


def test_stub_lists_exactly_the_public_names():
    funcs, others = stub_names()
    public = {n for n in dir(_core) if not n.startswith("_")}
    assert public == set(funcs) | others


def test_stub_signatures_match():
    funcs, _ = stub_names()
    for name, params in funcs.items():
        sig = inspect.signature(getattr(_core, name))
        assert list(sig.parameters) == params, name


def test_python_config_defaults_are_the_cores():
    """The configuration's defaults (user units) equal the core's (SI)."""
    import pytest

    from gnssins.config import ProcessConfig

    core = _core.filter_defaults()
    ours = ProcessConfig().to_core()
    for key in (
        "covariance_interval_s",
        "innovation_gate",
        "max_rejected_run",
        "zupt_sd_mps",
        "zupt_interval_s",
        "zaru",
        "decimation",
        "concurrent",
    ):
        assert ours[key] == core[key], key
    assert ours["store_memory_bytes"] == core["store_memory_bytes"]
    assert ours["zaru_sd_radps"] == pytest.approx(core["zaru_sd_radps"], rel=1e-4)
    assert ours["detector"] == pytest.approx(core["detector"], rel=1e-3)
    assert ours["detector_imu_alone_in_gnss_gaps"] == core["detector_imu_alone_in_gnss_gaps"]


def test_random_walks_per_axis_or_one_for_all():
    """``[imu]`` white noise: one number for every axis, or ``[x, y, z]``; the core gets
    three values (SI) either way."""
    import pytest

    from gnssins.config import ImuSection, ProcessConfig
    from gnssins.units import DEG_PER_SQRT_H, MPS_PER_SQRT_H

    one = ProcessConfig(imu=ImuSection(gyro_arw_deg_per_sqrt_h=0.2)).to_core()
    assert one["angle_random_walk"] == pytest.approx([0.2 * DEG_PER_SQRT_H] * 3)
    each = ProcessConfig(
        imu=ImuSection(gyro_arw_deg_per_sqrt_h=(6.0, 6.0, 1.0), accel_vrw_mps_per_sqrt_h=(1, 2, 3))
    ).to_core()
    assert each["angle_random_walk"] == pytest.approx([x * DEG_PER_SQRT_H for x in (6, 6, 1)])
    assert each["velocity_random_walk"] == pytest.approx([x * MPS_PER_SQRT_H for x in (1, 2, 3)])
