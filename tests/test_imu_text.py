"""Generic IMU text files: columns, units (rates or increments), time scale and sensor
axes turned into FRD increments; a sensor mounted RFU gives the same trajectory as FRD."""

from __future__ import annotations

import numpy as np
import pytest

from gnssins.errors import FileFormatError
from gnssins.io.imu import ImuTextLayout, axes_matrix, read_imu, read_text_imu
from gnssins.run.process import run
from gnssins.sim import SimConfig, filter_config, simulate
from gnssins.units import DEG, STANDARD_GRAVITY

# The rtklibexplorer car's layout: accel x y z (g), gyro x y z (deg/s), time (ms).
CAR_LIKE = ImuTextLayout(
    time_column=7,
    gyro_columns=(4, 5, 6),
    accel_columns=(1, 2, 3),
    gyro_unit="deg_per_s",
    accel_unit="g",
    time_scale=1e-3,
    axes="RFU",
)


@pytest.fixture(scope="module")
def flight():
    return simulate(SimConfig(duration_s=600.0, rest_s=60.0, imu_rate_hz=100.0, seed=2))


def write_sensor_file(path, imu, layout):
    """The FRD increments as the sensor of ``layout`` would log them (rates, its units,
    its axes, its column order)."""
    t = imu[:, 0]
    dt = np.diff(t, prepend=2 * t[0] - t[1])
    c_sb = axes_matrix(layout.axes).T
    gyro = imu[:, 1:4] @ c_sb.T / dt[:, None] / DEG
    accel = imu[:, 4:7] @ c_sb.T / dt[:, None] / STANDARD_GRAVITY
    cols = np.empty((t.size, 7))
    cols[:, [c - 1 for c in layout.gyro_columns]] = gyro
    cols[:, [c - 1 for c in layout.accel_columns]] = accel
    cols[:, layout.time_column - 1] = t / layout.time_scale
    np.savetxt(path, cols, delimiter=",", fmt="%.17g")


def test_axes_letters_give_rotations():
    np.testing.assert_array_equal(axes_matrix("FRD"), np.eye(3))
    c = axes_matrix("RFU")  # sensor x = right, y = forward, z = up
    np.testing.assert_array_equal(c @ [1, 0, 0], [0, 1, 0])
    np.testing.assert_array_equal(c @ [0, 1, 0], [1, 0, 0])
    np.testing.assert_array_equal(c @ [0, 0, 1], [0, 0, -1])
    np.testing.assert_array_equal(axes_matrix("flu") @ [0, 1, 0], [0, -1, 0])
    for bad in ("FRU", "FFD", "XYZ", "FR"):
        with pytest.raises(ValueError):
            axes_matrix(bad)


def test_sensor_file_reads_back_as_the_frd_increments(flight, tmp_path):
    write_sensor_file(tmp_path / "imu.csv", flight.imu, CAR_LIKE)
    back = read_text_imu(tmp_path / "imu.csv", CAR_LIKE)
    np.testing.assert_allclose(back[:, 0], flight.imu[:, 0], rtol=0, atol=1e-9)
    # Times through milliseconds carry ~3e-11 s of rounding at 3.5e5 s: 4e-9 of a 10 ms dt.
    np.testing.assert_allclose(back[:, 1:], flight.imu[:, 1:], rtol=1e-8, atol=1e-18)
    # Increments in rad and m/s, whitespace-separated, with a header line.
    inc = ImuTextLayout(delimiter=None, skip_lines=1, gyro_unit="rad", accel_unit="mps")
    (tmp_path / "inc.txt").write_text(
        "t gx gy gz ax ay az\n" + "\n".join(" ".join(f"{v:.17g}" for v in r) for r in flight.imu)
    )
    np.testing.assert_array_equal(read_text_imu(tmp_path / "inc.txt", inc), flight.imu)


def test_rfu_mounted_imu_gives_the_frd_trajectory(flight, tmp_path):
    write_sensor_file(tmp_path / "imu.csv", flight.imu, CAR_LIKE)
    imu = read_imu(tmp_path / "imu.csv", "text", CAR_LIKE)
    cfg = filter_config(flight.config, ["accel_bias", "gyro_drift"], 10, smooth="off")
    a = run(cfg, flight.imu, flight.gnss).trajectory.state
    b = run(cfg, imu, flight.gnss).trajectory.state
    # Equal up to the millisecond time stamps' rounding (4e-9 of each increment).
    assert np.max(np.abs(a[:, 1:3] - b[:, 1:3])) * 6.4e6 < 1e-4  # m
    # Attitude: 2.6e-7 rad at most (0.02 mgon, where the heading is still gyrocompassing).
    d = np.angle(np.exp(1j * (a[:, 7:10] - b[:, 7:10])))
    assert np.max(np.abs(d)) < 1e-6


def test_wrong_units_are_caught_by_their_magnitude(flight, tmp_path):
    write_sensor_file(tmp_path / "imu.csv", flight.imu, CAR_LIKE)
    as_mps2 = ImuTextLayout(**{**CAR_LIKE.__dict__, "accel_unit": "mps2"})
    with pytest.raises(FileFormatError, match="not near gravity"):
        read_imu(tmp_path / "imu.csv", "text", as_mps2)
    # Degrees where radians are expected: the simulated flight turns at up to 0.1 rad/s,
    # its median rate is far below 1 rad/s, in degrees above.
    degrees = ImuTextLayout(**{**CAR_LIKE.__dict__, "gyro_unit": "rad_per_s"})
    write_sensor_file(tmp_path / "fast.csv", flight.imu * [1, 500, 500, 500, 1, 1, 1], CAR_LIKE)
    with pytest.raises(FileFormatError, match="degrees given where radians"):
        read_imu(tmp_path / "fast.csv", "text", degrees)


def test_layout_errors_name_the_file(tmp_path):
    p = tmp_path / "short.csv"
    p.write_text("1,2,3\n2,2,3\n")
    with pytest.raises(FileFormatError, match=r"uses columns .* but the file has 3") as e:
        read_text_imu(p, ImuTextLayout())
    assert str(p) in str(e.value)
    p.write_text("1,2,3,4,5,6,7\n1,2,3,4,5,6,7\n")
    with pytest.raises(FileFormatError, match="time does not increase"):
        read_text_imu(p, ImuTextLayout())


def test_mounting_rotation_gives_the_vehicle_trajectory(flight, tmp_path):
    """A sensor mounted 180/0/180 deg with a measured misalignment (the car's) gives the
    vehicle's trajectory once [imu_mounting] names that mounting."""
    from gnssins import _core
    from gnssins.config import ImuMountingSection
    from gnssins.io.imu import apply_mounting, mounting_matrix, write_npz_imu
    from gnssins.run.process import process_file
    from gnssins.sim import write_simulation

    c_bs = mounting_matrix((180.0, 0.0, 180.0), (0.0, -6.79, 5.35))
    np.testing.assert_allclose(c_bs @ c_bs.T, np.eye(3), atol=1e-15)
    # ZYX: yaw 180 then roll 180 turns the sensor's x, y, z into the body's -x, y, -z.
    np.testing.assert_allclose(
        mounting_matrix((180, 0, 180)), np.diag([-1.0, 1.0, -1.0]), atol=1e-15
    )
    np.testing.assert_allclose(
        _core.dcm_from_euler(0.0, 0.0, np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15
    )
    sensor = apply_mounting(flight.imu, c_bs.T)  # what the mounted sensor measures
    np.testing.assert_allclose(apply_mounting(sensor, c_bs), flight.imu, rtol=0, atol=1e-15)
    d = tmp_path / "data"
    write_simulation(flight, d, imu_format="npz", truth_rate_hz=1.0)
    write_npz_imu(d / "sensor.npz", sensor)
    base = (d / "process.toml").read_text()
    mount = ImuMountingSection(rpy_deg=(180.0, 0.0, 180.0), misalignment_deg=(0.0, -6.79, 5.35))
    assert not mount.is_identity()
    (d / "mounted.toml").write_text(
        base.replace('imu = "imu.npz"', 'imu = "sensor.npz"')
        .replace(
            "[imu_mounting]\nrpy_deg = [\n    0.0,\n    0.0,\n    0.0,\n]",
            "[imu_mounting]\nrpy_deg = [180.0, 0.0, 180.0]",
        )
        .replace(
            "misalignment_deg = [\n    0.0,\n    0.0,\n    0.0,\n]",
            "misalignment_deg = [0.0, -6.79, 5.35]",
        )
    )
    assert "sensor.npz" in (d / "mounted.toml").read_text()
    assert "[180.0, 0.0, 180.0]" in (d / "mounted.toml").read_text()
    a, _ = process_file(d / "process.toml", tmp_path / "a")
    b, _ = process_file(d / "mounted.toml", tmp_path / "b")
    da = a.trajectory.state - b.trajectory.state
    assert np.max(np.abs(da[:, 1:3])) * 6.4e6 < 1e-6
    assert np.max(np.abs(np.angle(np.exp(1j * da[:, 7:10])))) < 1e-9


def test_a_steady_sampler_stamped_in_whole_ms_is_regularized(tmp_path):
    """A 166 Hz sampler stamped by a ms tick (intervals of 6 and 7 ms, the simulated
    logger's and the hand-held walk's) swinging at 18 deg/s, 1.9 Hz: the stamps are put
    back on the sampler's clock and the increments are the rate over its true interval;
    read as stamped, each increment was off by up to 16 %."""
    rate_hz, amp, f = 166.0, np.radians(18.0), 1.9
    k = np.arange(round(30.0 * rate_hz))
    t = 1000.0 + k / rate_hz + 0.0003
    w = amp * np.sin(2 * np.pi * f * t)
    stamps = np.floor(t * 1000.0)
    cols = np.column_stack(
        [
            stamps,
            np.zeros_like(t),
            w / DEG,
            np.zeros_like(t),
            np.zeros((t.size, 2)),
            -np.ones_like(t),
        ]
    )
    np.savetxt(tmp_path / "imu.csv", cols, delimiter=",", fmt="%.10g")
    layout = ImuTextLayout(
        time_column=1,
        gyro_columns=(2, 3, 4),
        accel_columns=(5, 6, 7),
        gyro_unit="deg_per_s",
        accel_unit="g",
        time_scale=1e-3,
    )
    notes: list[str] = []
    back = read_text_imu(tmp_path / "imu.csv", layout, notes)
    assert any("coarser than a steady 166.00 Hz sampler" in n for n in notes), notes
    # Whole-ms stamps (floored) read 0.5 ms early on average: a constant the time offset
    # takes; what is left about it is the scatter.
    err = back[:, 0] - t
    err -= np.mean(err)
    print(f"times {np.sqrt(np.mean(err**2)) * 1e3:.3f} ms RMS, {np.abs(err).max() * 1e3:.3f} max")
    # Measured 0.014 ms RMS (0.35 ms at the first and last samples) against 0.29 ms.
    assert np.sqrt(np.mean(err**2)) < 0.06e-3 and np.abs(err).max() < 1.0e-3
    # The increment of each sample is the rate over its interval (mean rate ~ the rate at
    # the stamp: the file's convention), against the exact rate x interval.
    dt = np.diff(t, prepend=t[0] - 1 / rate_hz)
    exact = w * dt
    stamped = w * np.diff(stamps / 1000.0, prepend=stamps[0] / 1000.0 - 1 / rate_hz)
    inner = np.arange(1, t.size)
    e_new = np.sqrt(np.mean((back[inner, 2] - exact[inner]) ** 2))
    e_old = np.sqrt(np.mean((stamped[inner] - exact[inner]) ** 2))
    print(f"increments {e_new:.3g} rad RMS against {e_old:.3g} as stamped")
    # Measured 5.8e-7 against 3.4e-5 rad.
    assert e_new < 0.1 * e_old


def test_stamps_that_wander_or_are_exact_are_kept():
    from gnssins.io.imu import steady_times

    rng = np.random.default_rng(1)
    exact = 100.0 + np.arange(3000) * 0.01
    assert steady_times(exact) is None
    # A sampler whose intervals scatter by 10 %, independently: its times wander (a random
    # walk) away from any steady clock.
    wander = 100.0 + np.cumsum(0.01 * (1.0 + 0.1 * rng.standard_normal(3000)))
    assert steady_times(wander) is None
    # Jittered stamps (exact floats): more scatter than their resolution explains; kept.
    assert steady_times(exact + rng.uniform(-0.0015, 0.0015, exact.size)) is None
    # (So are the car's: 8-11 ms at 100 Hz, 1.47 ms from a steady clock at a 1 ms step, a
    # logger's jitter or a polled sensor's sampling, which the stamps cannot tell.)
    # A steady sampler at 6.024 ms in whole ms with a gap of 2 s: each run regularized on
    # its own, the gap kept.
    true = 100.0 + np.arange(3000) / 166.0
    true = np.concatenate([true[:1500], true[1500:] + 2.0])
    stamped = np.floor(true * 1000.0) / 1000.0
    steady = steady_times(stamped)
    assert steady is not None
    times, rms, worst = steady
    left = times - true - np.mean(times - true)
    print(f"{rms * 1e3:.2f} ms RMS, {worst * 1e3:.2f} max; left {np.std(left) * 1e3:.3f}")
    assert rms == pytest.approx(0.001 / np.sqrt(12), rel=0.1) and worst <= 0.001
    # (The runs' last and first samples keep their stamps: the window shrinks to them.)
    assert times[1500] - times[1499] == pytest.approx(2.0 + 1 / 166.0, abs=0.002)
    assert np.sqrt(np.mean(left[10:-10] ** 2)) < 0.05e-3
