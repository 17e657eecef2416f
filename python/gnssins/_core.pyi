"""Type stubs of the compiled core ``gnssins._core`` (checked by tests/test_stub.py)."""

import os
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

WGS84_A: float
WGS84_F: float
OMEGA_IE: float

class GnssinsError(Exception): ...
class InputError(GnssinsError): ...
class TableError(InputError): ...
class InternalError(GnssinsError): ...

def mechanize(
    imu: npt.NDArray[np.float64], initial: npt.NDArray[np.float64], backward: bool = False
) -> npt.NDArray[np.float64]: ...
def simulate(config: dict[str, Any]) -> dict[str, npt.NDArray[np.float64]]: ...
def run_filter(
    imu: npt.NDArray[np.float64],
    gnss: npt.NDArray[np.float64],
    gnss_velocity: npt.NDArray[np.float64] | None,
    config: dict[str, Any],
    sbet: str | os.PathLike[str] | None = None,
    smrmsg: str | os.PathLike[str] | None = None,
    smrmsg_interval_s: float = 1.0,
    progress: Callable[[str, int, int], object] | None = None,
    heading: npt.NDArray[np.float64] | None = None,
    baro: npt.NDArray[np.float64] | None = None,
    scanners: list[
        tuple[str | os.PathLike[str], str | os.PathLike[str], list[float], list[float]]
    ] = ...,
    events: list[float] = ...,
    ranges: dict[str, Any] | None = None,
) -> dict[str, Any]: ...
def filter_defaults() -> dict[str, Any]: ...
def measurement_names() -> list[str]: ...
def point_position_sd(
    euler: npt.NDArray[np.float64],
    sd_ned: npt.NDArray[np.float64],
    sd_euler: npt.NDArray[np.float64],
    lever_arm_m: list[float],
) -> npt.NDArray[np.float64]: ...
def attitude_sd(
    left: npt.NDArray[np.float64],
    euler: npt.NDArray[np.float64],
    sd_euler: npt.NDArray[np.float64],
    right: list[list[float]],
    angles: str,
) -> npt.NDArray[np.float64]: ...
def radii(
    lat: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def normal_gravity(lat: float, height: float) -> float: ...
def geodetic_to_ecef(lat: float, lon: float, height: float) -> tuple[float, float, float]: ...
def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]: ...
def read_table(
    path: str | os.PathLike[str],
    delimiter: str | None = None,
    skip_lines: int = 0,
    comments: str = "#%",
    columns: int | None = None,
    calendar: bool = False,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint32], list[tuple[int, str]]]: ...
def fill_npz_columns(
    path: str | os.PathLike[str],
    out: npt.NDArray[np.float64],
    members: list[tuple[int, int, int, int, int, int, bool]],
) -> tuple[int, int, int]: ...
def write_table(
    path: str | os.PathLike[str],
    array: npt.NDArray[np.float64],
    formats: list[str],
    delimiter: str = " ",
    header: str | None = None,
    labels: list[str] = ...,
) -> None: ...
def dcm_from_euler(roll: float, pitch: float, heading: float) -> npt.NDArray[np.float64]: ...
def sbet_at_sensor(
    records: npt.NDArray[np.float64], lever_arm_m: list[float], boresight_rad: list[float]
) -> npt.NDArray[np.float64]: ...
def allan_deviation(
    y: npt.NDArray[np.float64], rate_hz: float, factors: list[int]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.uint64]]: ...
def write_rinex_obs(
    types: list[tuple[str, list[str]]],
    epochs: list[tuple[int, float, list[tuple[str, int, list[tuple[float, int, int] | None]]]]],
    approx_position: tuple[float, float, float] | None,
    program: str,
    marker: str,
    comments: list[str],
) -> str: ...
