"""IMU noise characterization on simulated static records with known parameters: the
Allan-deviation fit recovers the random walks within 10 % and the Gauss-Markov beta and
sigma within 30 %, for a navigation-grade and a MEMS-grade set; fed back into the filter
the fitted parameters give honest sigmas; the command line writes table, plot, snippet."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from gnssins.config import parse_config
from gnssins.sim import SimConfig, filter_config, simulate
from gnssins.tuning.noise import _basis, characterize, config_values, fit_allan, overlapping_allan
from gnssins.units import DEG_PER_H, MICRO_G

HOURS = 12 * 3600.0  # about 140 correlation times: the fit scatters ~25 % per axis at 6 h
# Gauss-Markov processes that a 6 h record can show above the white noise.
SETS = {
    "navigation": {
        "gyro_arw_deg_per_sqrt_h": 0.002,
        "gyro_bias_sd_deg_per_h": 0.003,
        "gyro_gm_beta_per_s": 1 / 300,
        "gyro_gm_sigma2_rad2_per_s2": (0.05 * DEG_PER_H) ** 2,
        "accel_vrw_mps_per_sqrt_h": 0.005,
        "accel_bias_sd_micro_g": 30.0,
        "accel_gm_beta_per_s": 1 / 300,
        "accel_gm_sigma2_m2_per_s4": (10 * MICRO_G) ** 2,
    },
    "mems": {
        "gyro_arw_deg_per_sqrt_h": 0.2,
        "gyro_bias_sd_deg_per_h": 10.0,
        "gyro_gm_beta_per_s": 1 / 300,
        "gyro_gm_sigma2_rad2_per_s2": (5 * DEG_PER_H) ** 2,
        "accel_vrw_mps_per_sqrt_h": 0.1,
        "accel_bias_sd_micro_g": 3000.0,
        "accel_gm_beta_per_s": 1 / 300,
        "accel_gm_sigma2_m2_per_s4": (300 * MICRO_G) ** 2,
    },
}


def static_record(params, seed=3, hours=HOURS):
    c = SimConfig(
        duration_s=2 * hours + 600,
        rest_s=hours,
        window_end_s=hours,
        imu_rate_hz=100,
        seed=seed,
        **params,
    )
    return c, simulate(c)


@pytest.fixture(scope="module", params=sorted(SETS))
def fitted(request):
    params = SETS[request.param]
    c, sim = static_record(params)
    return (
        request.param,
        params,
        config_values(characterize(sim.imu, np.radians(c.lat_deg), c.height_m)),
    )


def test_fit_recovers_an_exact_model_curve():
    taus = np.geomspace(0.01, 2000, 40)
    n, sigma, t = 3e-4, 2e-5, 250.0
    adev = np.sqrt(_basis(taus, t) @ [n**2, sigma**2, 0.0])
    got = fit_allan(taus, adev)
    assert got[0] == pytest.approx(n, rel=1e-3)
    assert got[1] == pytest.approx(sigma, rel=0.02)
    assert got[2] == pytest.approx(t, rel=0.05)


def test_parameters_are_recovered(fitted):
    name, true, got = fitted
    print(name, {k: round(got[k] / true[k], 3) for k in got})
    for k in ("gyro_arw_deg_per_sqrt_h", "accel_vrw_mps_per_sqrt_h"):
        assert got[k] == pytest.approx(true[k], rel=0.10), k
    for sensor in ("gyro", "accel"):
        beta = f"{sensor}_gm_beta_per_s"
        s2 = next(k for k in got if k.startswith(f"{sensor}_gm_sigma2"))
        assert got[beta] == pytest.approx(true[beta], rel=0.30), beta
        assert np.sqrt(got[s2]) == pytest.approx(np.sqrt(true[s2]), rel=0.30), s2


def test_fitted_parameters_give_an_honest_filter(fitted):
    name, true, got = fitted
    from gnssins.run.deviation import state_deviation
    from gnssins.run.process import run

    sim = simulate(SimConfig(duration_s=2400, rest_s=300, imu_rate_hz=100, seed=11, **true))
    cfg = filter_config(sim.config, ["accel_bias", "gyro_drift"], 10, smooth="off")
    cfg = cfg.model_copy(update={"imu": cfg.imu.model_copy(update=got)})
    r = run(cfg, sim.imu, sim.gnss)
    # MEMS gyros cannot gyrocompass: "auto" aligns them in motion.
    assert r.alignment.method == ("static" if name == "navigation" else "in_motion")
    st = r.trajectory.state
    i = np.searchsorted(sim.truth.state[:, 0], st[:, 0] - 1e-9)
    dev = state_deviation(st, sim.truth.state[i])
    after = st[:, 0] > sim.config.start_tow_s + 300.0
    sd = r.state_sd[after]
    ratios = [
        float(np.sqrt(np.mean((dev[after, 0:3] / sd[:, 0:3]) ** 2))),
        float(np.sqrt(np.mean((dev[after, 3:6] * 1.0 / sd[:, 3:6]) ** 2))),
    ]
    print("rms(err/sd) position, velocity", ratios)
    for v in ratios:
        assert 0.6 <= v <= 1.5


def test_command_line(tmp_path):
    d = tmp_path / "st"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "gnssins",
            "simulate",
            "--out",
            str(d),
            "--static",
            "1800",
            "--imu-rate",
            "100",
            "--imu-format",
            "npz",
            "--quiet",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "gnssins",
            "imu-noise",
            str(d / "imu.npz"),
            "--lat",
            "48.2",
            "--plot",
            str(tmp_path / "allan.png"),
            "--toml",
            str(tmp_path / "imu.toml"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "gyro x" in r.stdout and "gyro_arw_deg_per_sqrt_h" in r.stdout
    assert (tmp_path / "allan.png").stat().st_size > 10_000
    cfg = parse_config((tmp_path / "imu.toml").read_text())
    assert cfg.imu.gyro_arw_deg_per_sqrt_h == pytest.approx(0.002, rel=0.1)
    bad = subprocess.run(
        [sys.executable, "-m", "gnssins", "imu-noise", str(d / "imu.npz")],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 1 and "--lat" in bad.stderr
    # The snippet of the API is the file's.
    assert "[imu]" in (tmp_path / "imu.toml").read_text()


def test_axes_that_differ_get_a_value_each():
    """A car rocking about x and y: the gyro white noise goes into the config per axis,
    the accelerometers' (alike) as one value; the snippet parses."""
    from gnssins.config import parse_config
    from gnssins.tuning.noise import AxisNoise, toml_snippet
    from gnssins.units import DEG_PER_SQRT_H, MPS_PER_SQRT_H

    def axis(sensor: str, name: str, white: float) -> AxisNoise:
        return AxisNoise(
            sensor=sensor,
            axis=name,
            taus=np.array([1.0]),
            adev=np.array([white]),
            white=white,
            gm_sigma=0.0,
            gm_tau_s=100.0,
            rate_random_walk=0.0,
            bias_instability=0.0,
            bias_instability_tau_s=1.0,
            bias=0.0,
        )

    gyro = [
        axis("gyro", n, w * DEG_PER_SQRT_H) for n, w in zip("xyz", (6.0, 6.0, 1.0), strict=True)
    ]
    acc = [
        axis("accel", n, w * MPS_PER_SQRT_H) for n, w in zip("xyz", (0.5, 0.55, 0.6), strict=True)
    ]
    v = config_values(gyro + acc)
    assert v["gyro_arw_deg_per_sqrt_h"] == pytest.approx([6.0, 6.0, 1.0])
    assert v["accel_vrw_mps_per_sqrt_h"] == pytest.approx(0.55)
    cfg = parse_config(toml_snippet(gyro + acc))
    assert cfg.imu.gyro_arw_deg_per_sqrt_h == pytest.approx((6.0, 6.0, 1.0))


@pytest.mark.parametrize("taus", ["octave", "all", "log-spaced"])
def test_overlapping_allan_equals_allantools(taus):
    """The core's overlapping Allan deviation against allantools.oadev (a test-only
    dependency now) on white noise plus a random walk plus a large offset: the same
    cluster times and counts, deviations equal to 1e-12 (measured 1.5e-14)."""
    import allantools  # a dev dependency (Makefile DEV_DEPS, pyproject dev)

    rng = np.random.default_rng(4)
    n = 3000 if taus == "all" else 100_000
    y = 0.3 + 0.01 * rng.normal(size=n) + 1e-4 * np.cumsum(rng.normal(size=n))
    arg = np.geomspace(0.01, n / 800.0, 40) if taus == "log-spaced" else taus
    t, adev, count = overlapping_allan(y, 100.0, arg)
    t_ref, adev_ref, _, n_ref = allantools.oadev(y, rate=100.0, data_type="freq", taus=arg)
    assert t.shape == np.asarray(t_ref).shape and t.size > 5
    np.testing.assert_allclose(t, t_ref, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(count, np.asarray(n_ref).astype(np.uint64))
    np.testing.assert_allclose(adev, adev_ref, rtol=1e-12, atol=0)


def test_imu_noise_reads_through_the_input_registry(tmp_path):
    """`imu-noise --format` offers the registry's IMU formats of a file of their own and
    reads through their readers (the record of `read_imu`); another format is refused."""
    from gnssins.commands.cli import IMU_NOISE_FORMATS
    from gnssins.errors import InputError
    from gnssins.io.imu import read_imu, write_npz_imu
    from gnssins.run.inputs import STANDALONE_IMU_FORMATS, read_imu_file

    assert IMU_NOISE_FORMATS == STANDALONE_IMU_FORMATS
    imu = np.column_stack([np.arange(100) * 0.01, np.full((100, 6), 1e-6)])
    imu[:, 6] = -9.81 * 0.01  # at rest: the specific force up, in the down axis
    write_npz_imu(tmp_path / "s.npz", imu)
    for fmt in ("auto", "npz"):
        got = read_imu_file(tmp_path / "s.npz", fmt)
        assert np.array_equal(got, read_imu(tmp_path / "s.npz", "npz", None))
    with pytest.raises(InputError, match="umn_mat"):
        read_imu_file(tmp_path / "s.npz", "umn_mat")
