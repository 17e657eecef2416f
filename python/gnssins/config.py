"""The processing configuration (``gnssins process CONFIG.toml``): a TOML file validated
into typed sections, user units converted to SI for the core in one place (``to_core``).

Unknown keys are refused; every error names the file, the section and the key.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from gnssins.errors import FileFormatError
from gnssins.io._util import read_text
from gnssins.io.gnss import GnssTextLayout
from gnssins.io.imu import ImuTextLayout, nominal_interval
from gnssins.units import DEG, DEG_PER_H, DEG_PER_SQRT_H, MICRO_G, MPS_PER_SQRT_H, PPM

#: Highest rate of the CSV products with ``[output] decimation = "auto"`` (Hz).
AUTO_OUTPUT_RATE_HZ = 10.0
#: Largest plausible lever arm component (m): beyond it the value is a unit mistake.
MAX_LEVER_ARM_M = 50.0
#: The error blocks the filter knows (``[filter] states``): the IMU errors and the
#: antenna lever arm.
Block = Literal["accel_bias", "gyro_drift", "accel_scale", "gyro_scale", "lever_arm"]
BLOCKS: tuple[str, ...] = get_args(Block)
#: The value that asks ``gnssins tune`` to find a key (``process`` refuses it).
ESTIMATE = "estimate"
Estimate = Literal["estimate"]


#: Bounds of values whose every setting beyond them is a mistake (a unit, a typo), so
#: that no value reaches a later step it cannot work with.
MAX_SD_M = 1000.0
MAX_SD_SCALE = 1000.0
MAX_TIME_OFFSET_S = 3600.0
#: Shortest update interval of the zero-velocity and non-holonomic updates (s): 1 kHz.
MIN_UPDATE_INTERVAL_S = 1e-3
#: Shortest withheld-GNSS window (s), and the most windows a run may withhold.
MIN_WITHHOLD_S = 0.1
MAX_WITHHOLD_WINDOWS = 100_000
#: The largest pass-store budget (MB) and rejection run the core is handed.
MAX_STORE_MEMORY_MB = 1e7
MAX_REJECTED_RUN = 1_000_000_000
#: The largest white noise (deg/sqrt(h), m/s/sqrt(h)) an IMU may be given.
MAX_RANDOM_WALK = 1000.0
#: A span of record time longer than any recording (s): 30 days.
MAX_SPAN_S = 30 * 86400.0


def _has_bool(v: object) -> bool:
    """Whether ``v`` is, or holds in a list, a boolean."""
    if isinstance(v, bool):
        return True
    return isinstance(v, (list, tuple)) and any(_has_bool(x) for x in v)


class _Section(BaseModel):
    # No NaN or infinity anywhere: every number of a config is finite.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _booleans_only_for_switches(cls, v: object, info: ValidationInfo) -> object:
        # TOML's true/false would otherwise pass as 1 and 0 for a number.
        field = cls.model_fields.get(info.field_name or "")
        if field is None:
            return v
        if field.annotation is bool and not isinstance(v, bool):
            raise ValueError(f"{v!r}: true or false")
        if field.annotation is not bool and _has_bool(v):
            raise ValueError("true/false is not a value of this key")
        return v


def _positive_sigmas(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Three sigmas (m or m/s), each positive and at most :data:`MAX_SD_M`."""
    if not all(0 < x <= MAX_SD_M for x in v):
        raise ValueError(f"sigmas must be positive and at most {MAX_SD_M:g}")
    return v


class InputSection(_Section):
    """Input files, relative to the config file."""

    imu: str
    #: The GNSS solution; may be left out when a [gnss_raw] table makes it with RTKLIB.
    gnss: str = ""
    #: auto: binary by content, else KF-GINS text; text: generic, laid out as [imu_text].
    #: umn_mat: a UMN UAV flight-data MATLAB file (gnssins.io.umn).
    imu_format: Literal["auto", "npz", "kfgins", "text", "umn_mat"] = "auto"
    #: text: generic, laid out as [gnss_text].
    gnss_format: Literal["auto", "rtklib", "kfgins", "text", "umn_mat"] = "auto"
    #: Sigma north, east, up (m) of GNSS fixes from a format without sigmas (umn_mat).
    gnss_sd_neu_m: tuple[float, float, float] = (2.5, 2.5, 5.0)
    #: ... and of their velocities (m/s), used with use_gnss_velocity.
    gnss_vel_sd_neu_mps: tuple[float, float, float] = (0.2, 0.2, 0.4)
    #: The GNSS sigma used is sqrt((gnss_sd_scale * sd)^2 + gnss_sd_floor_m^2) of the
    #: file's (or gnss_sd_neu_m's) sd, per component; gnssins tune fits both.
    gnss_sd_scale: float = Field(1.0, gt=0, le=MAX_SD_SCALE)
    gnss_sd_floor_m: float = Field(0.0, ge=0, le=MAX_SD_M)
    #: Worst RTKLIB quality flag used: 1 fix, 2 float, 3 sbas, 4 dgps, 5 single, 6 ppp.
    gnss_max_q: int = Field(6, ge=1, le=6)
    #: Longest IMU gap bridged (s) with the neighbours' mean rate; 0: at most
    #: MAX_BRIDGED_SAMPLES samples (gnssins.io.imu.bridge_gaps). For a record known to be
    #: quiet in its gaps (a logger that drops a burst at rest); longer gaps are refused.
    imu_bridge_max_s: float = Field(0.0, ge=0, le=10.0)
    #: Optional RTKLIB time-tag file of a text IMU whose time column is a tick counter:
    #: the ticks are mapped to GPS time through it (gnssins.io.timetag).
    imu_timetag: str | None = None
    #: Optional GNSS velocity file: whitespace-separated t, vn, ve, vd, sd_n, sd_e, sd_d.
    gnss_velocity: str | None = None
    #: Use the velocity columns of the GNSS solution (RTKLIB vn, ve, vu with sigmas).
    use_gnss_velocity: bool = False
    #: Optional dual-antenna heading file: whitespace-separated t (GPS s), heading (deg),
    #: sd (deg) per line; aligns the heading in the first rest and updates it throughout.
    heading: str | None = None
    #: Azimuth of the antenna baseline minus the body heading (deg).
    heading_offset_deg: float = Field(0.0, ge=-360.0, le=360.0)
    #: Optional barometer file: t (GPS s), pressure (Pa) or height (m), sd per line, or
    #: laid out as [baro]; its heights update the vertical with a bias state of their own.
    baro: str | None = None
    #: Simulated GNSS outages: epochs in these windows (s from the first GNSS epoch) are
    #: withheld from the filter and score the solution (gnssins.run.withhold) ...
    withhold_gnss_windows_s: list[tuple[float, float]] = Field(
        default_factory=list, max_length=MAX_WITHHOLD_WINDOWS
    )
    #: ... or windows of withhold_gnss_duration_s every withhold_gnss_every_s (0: off;
    #: else longer than the windows), the first withhold_gnss_offset_s after the first
    #: epoch.
    withhold_gnss_every_s: float = Field(0.0, ge=0, le=MAX_SPAN_S)
    withhold_gnss_duration_s: float = Field(15.0, ge=MIN_WITHHOLD_S, le=MAX_SPAN_S)
    withhold_gnss_offset_s: float = Field(45.0, ge=0, le=MAX_SPAN_S)
    #: Optional reference trajectory (CSV, SBET or KF-GINS .nav) compared with the final
    #: solution in comparison.json and the report.
    reference: str | None = None
    #: Optional event file (camera exposures: generic text, RTKLIB events .pos, or a
    #: u-blox .ubx log with TIM-TM2 marks): ``process`` exports every [[sensor]] at them.
    events: str | None = None

    _sigmas = field_validator("gnss_sd_neu_m", "gnss_vel_sd_neu_mps")(_positive_sigmas)

    @field_validator("withhold_gnss_windows_s")
    @classmethod
    def _windows(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for a, b in v:
            if not (0 <= a and b - a >= MIN_WITHHOLD_S and b <= MAX_SPAN_S):
                raise ValueError(
                    f"window [{a:g}, {b:g}]: start >= 0 and end at least {MIN_WITHHOLD_S:g} s "
                    "after it (s from the first GNSS epoch)"
                )
        return v

    @model_validator(mode="after")
    def _repeating_windows(self) -> InputSection:
        every, duration = self.withhold_gnss_every_s, self.withhold_gnss_duration_s
        if every > 0 and every <= duration:
            raise ValueError(
                f"withhold_gnss_every_s = {every:g} must exceed withhold_gnss_duration_s = "
                f"{duration:g} (else every GNSS epoch is withheld)"
            )
        return self


class _TextTableSection(_Section):
    """What every generic text file has: field separator, header lines, time column."""

    delimiter: str = ","
    skip_lines: int = Field(0, ge=0)
    time_column: int = Field(1, ge=1)
    time_scale_s: float = Field(1.0, gt=0)

    @field_validator("delimiter")
    @classmethod
    def _one_char(cls, v: str) -> str:
        if v != "whitespace" and len(v) != 1:
            raise ValueError('one character, or "whitespace"')
        return v

    def reader_delimiter(self) -> str | None:
        """The reader's delimiter: None for runs of whitespace."""
        return None if self.delimiter == "whitespace" else self.delimiter


class BaroSection(_TextTableSection):
    """The barometer (``[input] baro``): the file's layout (columns count from 1; ``sd_column
    = 0`` for ``sd`` on every epoch) and what its values are (``quantity = "auto"``:
    pressure when they exceed 20 000, i.e. Pa; else heights in m), and its error model: a
    white noise per epoch and a bias (the weather, the temperature, the geoid) with a
    turn-on sigma and a Gauss-Markov drift."""

    delimiter: str = "whitespace"
    value_column: int = Field(2, ge=1)
    sd_column: int = Field(3, ge=0)
    #: Noise of every epoch where there is no sd column, in the value's unit.
    sd: float = Field(0.5, gt=0)
    quantity: Literal["auto", "pressure", "height"] = "auto"
    pressure_unit: Literal["Pa", "hPa", "kPa"] = "Pa"
    #: Least time between two updates (s): the pressure noise is correlated over a
    #: fraction of a second.
    interval_s: float = Field(0.5, ge=0, le=3600.0)
    #: Sigma of the bias at the start (m): barometric minus ellipsoidal height.
    bias_sd_m: float = Field(100.0, gt=0, le=1e4)
    #: Sigma and correlation time of the bias's drift (m, s).
    bias_drift_sd_m: float = Field(1.0, gt=0, le=1e3)
    bias_drift_time_s: float = Field(3600.0, gt=0, le=1e7)

    def to_core(self) -> dict[str, Any]:
        """The core's barometer settings."""
        return {
            "interval_s": self.interval_s,
            "bias": [1.0 / self.bias_drift_time_s, self.bias_drift_sd_m**2, self.bias_sd_m],
        }


class ImuTextSection(_TextTableSection):
    """Layout of a generic IMU text file (``[input] imu_format = "text"``); columns count
    from 1. Units of rates (``deg_per_s``, ``rad_per_s``; ``g``, ``mps2``) or increments
    (``deg``, ``rad``; ``mps``); ``axes``: where the sensor's x, y, z point in the body
    frame (forward-right-down), e.g. ``"RFU"``."""

    gyro_columns: tuple[int, int, int] = (2, 3, 4)
    accel_columns: tuple[int, int, int] = (5, 6, 7)
    gyro_unit: Literal["rad_per_s", "deg_per_s", "rad", "deg"] = "rad_per_s"
    accel_unit: Literal["mps2", "g", "mps"] = "mps2"
    axes: str = "FRD"

    @field_validator("axes")
    @classmethod
    def _axes(cls, v: str) -> str:
        from gnssins.io.imu import axes_matrix

        axes_matrix(v)
        return v.upper()

    @field_validator("gyro_columns", "accel_columns")
    @classmethod
    def _columns(cls, v: tuple[int, int, int]) -> tuple[int, int, int]:
        if min(v) < 1:
            raise ValueError("columns count from 1")
        return v

    def layout(self) -> ImuTextLayout:
        """The reader's layout."""
        return ImuTextLayout(
            time_column=self.time_column,
            gyro_columns=self.gyro_columns,
            accel_columns=self.accel_columns,
            gyro_unit=self.gyro_unit,
            accel_unit=self.accel_unit,
            delimiter=self.reader_delimiter(),
            skip_lines=self.skip_lines,
            time_scale=self.time_scale_s,
            axes=self.axes,
        )


class GnssTextSection(_TextTableSection):
    """Layout of a generic GNSS text file (``[input] gnss_format = "text"``); columns
    count from 1; sigmas north, east, up (m) from ``sd_columns``, or ``sd_neu_m`` for all
    epochs when ``sd_columns = []``."""

    lat_column: int = Field(2, ge=1)
    lon_column: int = Field(3, ge=1)
    height_column: int = Field(4, ge=1)
    sd_columns: list[int] = Field(default_factory=lambda: [5, 6, 7])
    sd_neu_m: tuple[float, float, float] = (0.02, 0.02, 0.05)
    angle_unit: Literal["deg", "rad"] = "deg"

    @field_validator("sd_columns")
    @classmethod
    def _three_or_none(cls, v: list[int]) -> list[int]:
        if v and (len(v) != 3 or min(v) < 1):
            raise ValueError("three columns counted from 1, or [] for sd_neu_m")
        return v

    @field_validator("sd_neu_m")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(v) <= 0:
            raise ValueError("sigmas must be positive")
        return v

    def layout(self) -> GnssTextLayout:
        """The reader's layout."""
        sd = self.sd_columns
        return GnssTextLayout(
            time_column=self.time_column,
            lat_column=self.lat_column,
            lon_column=self.lon_column,
            height_column=self.height_column,
            sd_columns=(sd[0], sd[1], sd[2]) if sd else None,
            sd_neu_m=self.sd_neu_m,
            angle_unit=self.angle_unit,
            delimiter=self.reader_delimiter(),
            skip_lines=self.skip_lines,
            time_scale=self.time_scale_s,
        )


class ImuMountingSection(_Section):
    """How the IMU sits in the vehicle: roll, pitch, yaw of the sensor axes in the vehicle
    body frame (ZYX, deg) and a measured misalignment on top of that; navigation and the
    output attitude are the vehicle body's. ``time_offset_s`` is added to the IMU time
    stamps (a logging delay)."""

    rpy_deg: tuple[float, float, float] | Estimate = (0.0, 0.0, 0.0)
    misalignment_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_offset_s: float | Estimate = 0.0

    @field_validator("rpy_deg", "misalignment_deg")
    @classmethod
    def _angles(cls, v: tuple[float, float, float] | str) -> tuple[float, float, float] | str:
        if v != ESTIMATE and any(abs(x) > 360.0 for x in v):
            raise ValueError(f"angles must be degrees within +-360, got {list(v)}")
        return v

    @field_validator("time_offset_s")
    @classmethod
    def _offset(cls, v: float | str) -> float | str:
        if v != ESTIMATE and not abs(float(v)) <= MAX_TIME_OFFSET_S:
            raise ValueError(f"{v} s: a time offset within +-{MAX_TIME_OFFSET_S:g} s")
        return v

    def is_identity(self) -> bool:
        """No rotation."""
        return not any(self.rpy()) and not any(self.misalignment_deg)

    def rpy(self) -> tuple[float, float, float]:
        """``rpy_deg``; refuses "estimate" (only ``gnssins tune`` resolves it)."""
        if self.rpy_deg == ESTIMATE:
            raise ValueError(ESTIMATE_LEFT.format("[imu_mounting] rpy_deg"))
        return self.rpy_deg

    def offset(self) -> float:
        """``time_offset_s``; refuses "estimate"."""
        if self.time_offset_s == ESTIMATE:
            raise ValueError(ESTIMATE_LEFT.format("[imu_mounting] time_offset_s"))
        return self.time_offset_s


#: The refusal of a key left at "estimate" (formatted with the key).
ESTIMATE_LEFT = '{} = "estimate": run gnssins tune on this config first'


def per_axis(v: float | tuple[float, float, float]) -> tuple[float, float, float]:
    """A per-axis value given as one number for all axes or as ``[x, y, z]``."""
    if isinstance(v, (int, float)):
        return (float(v),) * 3
    return (float(v[0]), float(v[1]), float(v[2]))


class ImuSection(_Section):
    """IMU error model (defaults: navigation grade, Gauss-Markov from the paper)."""

    #: White noise: one value for all axes, or [x, y, z] per IMU axis (after mounting:
    #: vehicle body axes), e.g. a car whose vibration rocks it about x and y.
    gyro_arw_deg_per_sqrt_h: float | tuple[float, float, float] = 0.002
    accel_vrw_mps_per_sqrt_h: float | tuple[float, float, float] = 0.005
    gyro_bias_sd_deg_per_h: float = Field(0.003, gt=0, le=1e6)
    accel_bias_sd_micro_g: float = Field(30.0, gt=0, le=1e7)
    gyro_gm_beta_per_s: float = Field(3.494e-4, ge=0, le=10.0)
    gyro_gm_sigma2_rad2_per_s2: float = Field(8.56e-18, ge=0, le=1e-2)
    accel_gm_beta_per_s: float = Field(5.3986e-4, ge=0, le=10.0)
    accel_gm_sigma2_m2_per_s4: float = Field(3.82e-10, ge=0, le=1e2)
    gyro_scale_sd_ppm: float = Field(10.0, gt=0, le=1e6)
    accel_scale_sd_ppm: float = Field(100.0, gt=0, le=1e6)

    @field_validator("gyro_arw_deg_per_sqrt_h", "accel_vrw_mps_per_sqrt_h")
    @classmethod
    def _not_negative(
        cls, v: float | tuple[float, float, float]
    ) -> float | tuple[float, float, float]:
        if any(not math.isfinite(x) or not 0 <= x <= MAX_RANDOM_WALK for x in per_axis(v)):
            raise ValueError(f"must be within 0 .. {MAX_RANDOM_WALK:g} (a number or [x, y, z])")
        return v


class LeverArmSection(_Section):
    """IMU centre to antenna phase centre in the body frame (x forward, y right, z down)."""

    antenna_m: tuple[float, float, float] | Estimate = (0.0, 0.0, 0.0)
    #: Prior sigma per axis of ``antenna_m`` for the lever-arm state block
    #: (``[filter] states`` += "lever_arm"), and the start of tune's estimate.
    antenna_sd_m: float = Field(0.5, gt=0, le=MAX_LEVER_ARM_M)

    @field_validator("antenna_m")
    @classmethod
    def _plausible(cls, v: tuple[float, float, float] | str) -> tuple[float, float, float] | str:
        if v == ESTIMATE:
            return v
        if any(not math.isfinite(x) or abs(x) > MAX_LEVER_ARM_M for x in v):
            raise ValueError(f"implausible lever arm {list(v)} m (each component within +-50 m)")
        return v

    def antenna(self) -> tuple[float, float, float]:
        """``antenna_m``; refuses "estimate"."""
        if self.antenna_m == ESTIMATE:
            raise ValueError(ESTIMATE_LEFT.format("[lever_arm] antenna_m"))
        return self.antenna_m


class FilterSection(_Section):
    """Kalman filter settings."""

    states: list[Block] = Field(default_factory=lambda: ["accel_bias", "gyro_drift"])
    covariance_interval_s: float = Field(0.02, gt=0, le=1.0)
    innovation_gate: float = Field(5.0, gt=0, le=1e6)
    max_rejected_run: int = Field(25, ge=0, le=MAX_REJECTED_RUN)
    zupt_sd_mps: float = Field(0.002, gt=0, le=100.0)
    zupt_interval_s: float = Field(0.2, ge=MIN_UPDATE_INTERVAL_S, le=MAX_SPAN_S)
    zaru: bool = True
    zaru_sd_deg_per_s: float = Field(5.7296e-4, gt=0, le=1e3)  # 1e-5 rad/s
    #: Non-holonomic constraints of a ground vehicle (no lateral, no vertical body
    #: velocity) while it moves faster than nhc_min_speed_mps; off by default.
    nhc: bool = False
    nhc_lateral_sd_mps: float = Field(0.1, gt=0, le=100.0)
    nhc_vertical_sd_mps: float = Field(0.1, gt=0, le=100.0)
    nhc_interval_s: float = Field(0.2, ge=MIN_UPDATE_INTERVAL_S, le=MAX_SPAN_S)
    nhc_min_speed_mps: float = Field(1.0, ge=0, le=1000.0)
    #: From the IMU to the point without sideways and vertical velocity (the middle of the
    #: rear axle), body frame forward, right, down (m).
    nhc_point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: The part of the constraint noise that grows with the speed: the angle between the
    #: body's x axis and its path, sideways (slip) and vertically (suspension pitch), deg.
    nhc_lateral_angle_sd_deg: float = Field(0.0, ge=0, le=90.0)
    nhc_vertical_angle_sd_deg: float = Field(0.0, ge=0, le=90.0)
    #: Vehicle dynamics: the tyre slip angle per m/s^2 of lateral acceleration and the
    #: suspension pitch per m/s^2 of along-track acceleration (deg per m/s^2); the
    #: constraint expects forward speed x angle instead of zero. 0: the plain constraint.
    nhc_slip_deg_per_mps2: float = Field(0.0, ge=-5.0, le=5.0)
    nhc_pitch_deg_per_mps2: float = Field(0.0, ge=-5.0, le=5.0)
    detect_static: bool = True
    static_intervals: list[tuple[float, float]] = Field(default_factory=list)
    #: Reverse pass and smoothing: "auto" smooths when the reverse pass can be aligned
    #: (a rest at the end, or a given attitude) and falls back to the forward solution
    #: otherwise; "on" requires it; "off" runs the forward pass only.
    smooth: Literal["auto", "on", "off"] = "auto"
    #: Forward and reverse pass at once on two threads (same numbers as one after the
    #: other, which ``false`` asks for: e.g. when every core already runs a flight).
    concurrent_passes: bool = True
    #: Memory (MB) for the pass states the smoother stores; beyond it they wait in an
    #: anonymous temporary file in TMPDIR (about 135 bytes per IMU epoch with 15 states).
    store_memory_mb: float = Field(256.0, ge=0, le=MAX_STORE_MEMORY_MB)

    @field_validator("states")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError("a state block is listed twice")
        return v

    @field_validator("static_intervals")
    @classmethod
    def _ordered(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for a, b in v:
            if not b > a:
                raise ValueError(f"interval [{a}, {b}] is empty")
        return v


class StaticDetectionSection(_Section):
    """Thresholds of the automatic static detection (see docs/algorithms.md)."""

    window_s: float = Field(1.0, gt=0, le=3600.0)
    accel_sd_mps2: float = Field(0.05, gt=0, le=1e3)
    gyro_sd_deg_per_s: float = Field(0.1146, gt=0, le=1e4)
    gravity_tolerance_mps2: float = Field(0.1, gt=0, le=1e3)
    gnss_speed_mps: float = Field(0.05, gt=0, le=1e3)
    min_duration_s: float = Field(5.0, ge=0, le=MAX_SPAN_S)
    margin_s: float = Field(0.5, ge=0, le=3600.0)
    #: In a GNSS outage, decide rest by the IMU alone (ground vehicles whose vibration
    #: tells a stop from a steady drive); otherwise nothing in an outage is a rest.
    imu_alone_in_gnss_gaps: bool = False


class AlignmentSection(_Section):
    """Initial attitude: static (levelling + gyrocompassing in a rest), in motion (heading
    from the GNSS course), auto (static when the gyros can gyrocompass, else in motion),
    or given."""

    mode: Literal["auto", "static", "in_motion", "given"] = "auto"
    #: auto: static when the predicted gyrocompass heading sigma is at most this (deg).
    max_gyrocompass_sd_deg: float = Field(1.0, gt=0, le=180.0)
    #: In motion: every quarter of the window at least this fast (m/s) ...
    motion_min_speed_mps: float = Field(5.0, gt=0, le=1000.0)
    #: ... over this window (s) ...
    motion_window_s: float = Field(4.0, ge=0.1, le=3600.0)
    #: ... and within this many degrees of the window's course.
    motion_max_course_change_deg: float = Field(3.0, gt=0, le=180.0)
    #: Heading minus course over ground (side-slip, crab, mounting), 1 sigma (deg).
    motion_heading_sd_deg: float = Field(2.0, gt=0, le=180.0)
    attitude_deg: tuple[float, float, float] | None = None
    attitude_sd_deg: tuple[float, float, float] = (0.1, 0.1, 1.0)
    #: A known antenna position at the first IMU epoch (a surveyed mark the vehicle
    #: stands on): latitude, longitude (deg), ellipsoidal height (m). The forward pass
    #: starts there instead of at the first GNSS epoch; with it, [input] gnss may be left
    #: out (a run aided by GNSS velocity, barometer, heading or rests alone).
    start_lat_lon_deg_height_m: tuple[float, float, float] | None = None
    #: Its sigmas north, east, up (m).
    start_sd_neu_m: tuple[float, float, float] = (0.02, 0.02, 0.03)
    #: The same at the last IMU epoch, where the reverse pass starts (without GNSS and
    #: without it, the run is forward only).
    end_lat_lon_deg_height_m: tuple[float, float, float] | None = None
    end_sd_neu_m: tuple[float, float, float] = (0.02, 0.02, 0.03)

    @field_validator("start_lat_lon_deg_height_m", "end_lat_lon_deg_height_m")
    @classmethod
    def _mark(cls, v: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        if v is not None and not (abs(v[0]) <= 90.0 and abs(v[1]) <= 360.0 and abs(v[2]) <= 1e5):
            raise ValueError("latitude within +-90 deg, longitude within +-360 deg, height in m")
        return v

    _mark_sd = field_validator("start_sd_neu_m", "end_sd_neu_m")(_positive_sigmas)

    def known_points(self) -> dict[str, dict[str, Any] | None]:
        """The core's ``start_position`` and ``end_position`` (SI units), None where not
        given."""

        def point(
            p: tuple[float, float, float] | None, sd: tuple[float, float, float]
        ) -> dict[str, Any] | None:
            if p is None:
                return None
            return {
                "lat_rad": p[0] * DEG,
                "lon_rad": p[1] * DEG,
                "height_m": p[2],
                "sd_neu_m": list(sd),
            }

        return {
            "start_position": point(self.start_lat_lon_deg_height_m, self.start_sd_neu_m),
            "end_position": point(self.end_lat_lon_deg_height_m, self.end_sd_neu_m),
        }


class OutputSection(_Section):
    """Output folder (relative to the config file), rate of the CSV products, binary
    products."""

    dir: str = "out"
    #: Every n-th IMU epoch in the CSV trajectories (and the arrays of the Python API);
    #: "auto": every epoch up to 10 Hz, decimated to 10 Hz above (the SBET has every epoch).
    decimation: int | Literal["auto"] = "auto"
    #: Rate of the CSV rows (Hz, the nearest whole decimation of the IMU rate); 0: use
    #: ``decimation``.
    rate_hz: float = Field(0.0, ge=0.0, le=1e5)
    #: trajectory.sbet (every IMU epoch) and trajectory.smrmsg of the final solution.
    sbet: bool = True
    smrmsg_interval_s: float = Field(1.0, ge=0.0, le=3600.0)
    #: Extra CSV frames of the final solution besides trajectory.csv (geodetic):
    #: trajectory_ecef.csv, trajectory_utm.csv.
    frames: list[Literal["ecef", "utm"]] = Field(default_factory=list)
    #: UTM zone 1..60; 0: the zone of the first epoch.
    utm_zone: int = Field(0, ge=0, le=60)
    #: trajectory.kml, the track for Google Earth.
    kml: bool = True
    #: report.html (self-contained) and plots/*.png.
    report: bool = True

    @field_validator("decimation")
    @classmethod
    def _positive(cls, v: int | str) -> int | str:
        if isinstance(v, int) and not 1 <= v <= MAX_REJECTED_RUN:
            raise ValueError("must be at least 1 (or 'auto')")
        return v

    @field_validator("rate_hz")
    @classmethod
    def _rate(cls, v: float) -> float:
        if v != 0 and v < 1e-3:
            raise ValueError(f"{v:g} Hz: 0 (use decimation) or at least 0.001 Hz")
        return v

    def decimation_for(self, imu_time: np.ndarray) -> int:
        """The decimation to use for an IMU record with these time stamps."""
        if self.rate_hz == 0 and self.decimation != "auto":
            return int(self.decimation)
        if imu_time.size < 2:
            return 1
        rate = 1.0 / nominal_interval(imu_time)
        return max(1, round(rate / (self.rate_hz or AUTO_OUTPUT_RATE_HZ)))


class SensorSection(_Section):
    """A sensor on the IMU's platform (``[[sensor]]``, DESIGN.md "Sensors"): lever arm
    from the IMU centre to the sensor's origin (body FRD, m) and boresight (roll, pitch,
    yaw of the sensor axes in the body frame, ZYX, deg); a camera's axes convention for
    omega-phi-kappa."""

    name: str = Field(min_length=1)
    kind: Literal["camera", "scanner", "other"] = "camera"
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    boresight_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axes: Literal["photogrammetric", "opencv"] = "photogrammetric"

    @field_validator("lever_arm_m")
    @classmethod
    def _plausible(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(not math.isfinite(x) or abs(x) > MAX_LEVER_ARM_M for x in v):
            raise ValueError(f"implausible lever arm {list(v)} m (each component within +-50 m)")
        return v

    @field_validator("boresight_deg")
    @classmethod
    def _angles(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(not math.isfinite(x) or abs(x) > 360.0 for x in v):
            raise ValueError(f"boresight angles must be finite degrees within +-360, got {list(v)}")
        return v

    @field_validator("name")
    @classmethod
    def _file_safe(cls, v: str) -> str:
        if not all(c.isalnum() or c in "-_." for c in v) or v.startswith("."):
            raise ValueError(f"{v!r}: letters, digits, '-', '_' and '.' only (it names files)")
        return v


class GnssRawSection(_Section):
    """Raw GNSS observations that ``process`` turns into its GNSS solution with RTKLIB
    (``gnssins gnss``; the .pos is cached in the output folder while inputs and options
    are unchanged). Paths relative to the config."""

    rover: str = Field(min_length=1)
    base: str | None = None
    nav: list[str] = Field(default_factory=list)
    #: "rinex" (the base's RINEX header) or "LAT,LON,H" (deg, deg, m ellipsoidal).
    base_position: str = "rinex"
    mode: Literal["kinematic", "static", "single"] = "kinematic"
    solution: Literal["combined", "forward", "backward"] = "combined"
    elevation_mask_deg: float = Field(15.0, ge=0.0, lt=90.0)
    systems: str = Field("GREC", pattern=r"^[GRECJSIgrecjsi]+$")
    #: Any other RTKLIB option by its name, e.g. {"pos1-frequency" = "l1"}.
    options: dict[str, str] = Field(default_factory=dict)
    #: "loose": the filter takes RTKLIB's positions; "tight": each satellite's
    #: pseudorange and range rate (Doppler) of the rover's RINEX 3 observations, with
    #: the receiver clock as states (GPS, GLONASS, Galileo, BeiDou of ``systems``); RTKLIB's
    #: positions then only align and start the passes.
    coupling: Literal["loose", "tight"] = "loose"
    #: Tight coupling: pseudorange and range-rate sigma at the zenith (over sin(el)).
    pseudorange_sd_m: float = Field(0.5, gt=0.0)
    range_rate_sd_mps: float = Field(0.05, gt=0.0)
    #: Tight coupling: what is used of each satellite, its pseudorange (always), its
    #: Doppler, its carrier phase differenced over about a second (where the observations
    #: have it: a displacement to millimetres).
    observables: list[Literal["pseudorange", "doppler", "carrier_tdcp"]] = Field(
        default_factory=lambda: ["pseudorange", "doppler", "carrier_tdcp"], min_length=1
    )
    #: Tight coupling: the carrier phase's sigma at the zenith per epoch (over sin(el)).
    carrier_sd_m: float = Field(0.003, gt=0.0)

    @field_validator("observables")
    @classmethod
    def _pseudorange_first(cls, v: list[str]) -> list[str]:
        if "pseudorange" not in v:
            raise ValueError('tight coupling needs the pseudoranges: add "pseudorange"')
        return v

    #: Tight coupling: the receiver's oscillator, "tcxo" (most receivers) or "ocxo".
    clock: Literal["tcxo", "ocxo"] = "tcxo"
    #: Tight coupling: the code's errors correlated over minutes (multipath, atmosphere
    #: residuals, orbits), modelled as an offset of the position the pseudoranges see:
    #: its stationary sigma per axis (m; 0: not modelled, the codes' errors white) and
    #: correlation time (s). docs/algorithms.md, "The codes' correlated error".
    #: One number for all axes or [north, east, down]; the default's vertical is twice
    #: the horizontal, as the atmosphere's errors and the geometry put it.
    range_error_sd_m: float | tuple[float, float, float] = (1.0, 1.0, 2.0)
    range_error_time_s: float = Field(300.0, gt=0.0, le=86400.0)
    #: Tight coupling: the broadcast orbit and clock's error of each satellite of a
    #: system whose messages are metres off (GLONASS, 5 m), a state of its own over each
    #: message: its correlation time (s; 0: none, the error white in the pseudoranges'
    #: sigmas). docs/algorithms.md, "GLONASS".
    broadcast_error_time_s: float = Field(3600.0, ge=0.0, le=86400.0)
    #: Tight coupling: each satellite's sigma from the zenith sigmas by its elevation
    #: (over sin(el)) or by its signal's C/N0 (the receiver's S observations:
    #: ``sd 10^((cn0_reference_dbhz - C/N0) / 20)``; by elevation where a satellite has
    #: none).
    weighting: Literal["elevation", "cn0"] = "elevation"
    cn0_reference_dbhz: float = Field(45.0, gt=0.0, lt=100.0)

    @field_validator("range_error_sd_m")
    @classmethod
    def _range_error(
        cls, v: float | tuple[float, float, float]
    ) -> float | tuple[float, float, float]:
        a = per_axis(v)
        if any(not math.isfinite(x) or not 0.0 <= x <= 1000.0 for x in a) or (0.0 in a and any(a)):
            raise ValueError("0 (not modelled), or sigmas within 0 .. 1000 m, all positive")
        return v


#: The files and folders a ``process`` run writes into its output folder (besides the
#: sensors' own, :func:`sensor_files`); a sensor's file may not be one of them.
RUN_FILES = (
    "trajectory.sbet",
    "trajectory.smrmsg",
    "trajectory.csv",
    "trajectory_ecef.csv",
    "trajectory_utm.csv",
    "trajectory.kml",
    "forward.csv",
    "reverse.csv",
    "separation.csv",
    "imu_errors.csv",
    "innovations.csv",
    "innovations_reverse.csv",
    "rejections.csv",
    "summary.json",
    "comparison.json",
    "config.resolved.toml",
    "report.html",
    "plots",
    "gnss.pos",
    "gnss_raw.json",
)
#: The file names of a sensor's products, ``{}`` its name (``gnssins.products.export``).
SENSOR_FILE_PATTERNS = (
    "{}.csv",
    "{}_metashape.csv",
    "{}_pix4d.csv",
    "{}.sbet",
    "{}.smrmsg",
)


def sensor_files(name: str) -> list[str]:
    """Every file a sensor called ``name`` may write into a run's output folder."""
    return [p.format(name) for p in SENSOR_FILE_PATTERNS]


#: Event-table formats of sensor products, and every format of ``gnssins export
#: --format`` (scanners: "sbet", the full-rate trajectory at the sensor).
TableFormat = Literal["csv", "metashape", "pix4d"]
ExportFormat = Literal["csv", "metashape", "pix4d", "sbet"]


class ExportSection(_Section):
    """The map frame of the sensor products (``gnssins export``, and ``process`` with
    [[sensor]] tables and ``[input] events``)."""

    #: EPSG code or PROJ string of a horizontal CRS; "utm": the WGS 84 UTM zone of the
    #: first event.
    crs: str = "utm"
    heights: Literal["ellipsoidal", "orthometric"] = "ellipsoidal"
    #: Geoid grid for orthometric heights (a file or a name on PROJ's search path);
    #: unset: EGM96 (Debian's proj-data).
    geoid: str | None = None
    #: Geographic 3D CRS of the GNSS solution, e.g. "EPSG:7912" (ITRF2014).
    gnss_frame: str = "EPSG:4979"
    #: Observation epoch (decimal year) for time-dependent datum transformations; unset:
    #: the flight's own date when the GNSS file tells the GPS week.
    epoch_year: float | None = None
    #: Event tables ``process`` writes per sensor (scanners also get their SBET pair).
    formats: list[TableFormat] = Field(default_factory=lambda: ["csv"])


class ProcessConfig(_Section):
    """A whole processing configuration."""

    #: Required by ``gnssins process``; the Python API takes arrays instead.
    input: InputSection | None = None
    imu_text: ImuTextSection = ImuTextSection()
    imu_mounting: ImuMountingSection = ImuMountingSection()
    gnss_text: GnssTextSection = GnssTextSection()
    imu: ImuSection = ImuSection()
    lever_arm: LeverArmSection = LeverArmSection()
    filter: FilterSection = FilterSection()
    static_detection: StaticDetectionSection = StaticDetectionSection()
    alignment: AlignmentSection = AlignmentSection()
    output: OutputSection = OutputSection()
    sensor: list[SensorSection] = Field(default_factory=list)
    export: ExportSection = ExportSection()
    gnss_raw: GnssRawSection | None = None
    baro: BaroSection = BaroSection()

    @field_validator("sensor")
    @classmethod
    def _unique_names(cls, v: list[SensorSection]) -> list[SensorSection]:
        names = [x.name for x in v]
        dup = next((n for n in names if names.count(n) > 1), None)
        if dup is not None:
            raise ValueError(f"two sensors are named {dup!r}")
        # Every sensor's files beside the run's own in one folder: none may be another's
        # (compared without case, as some file systems do).
        owner: dict[str, str] = {f.lower(): "the run" for f in RUN_FILES}
        for x in v:
            for f in sensor_files(x.name):
                other = owner.setdefault(f.lower(), f"sensor {x.name!r}")
                if other != f"sensor {x.name!r}":
                    raise ValueError(
                        f"sensor name {x.name!r}: its file {f} would replace one of {other}'s"
                    )
        return v

    @model_validator(mode="after")
    def _gnss_from_somewhere(self) -> ProcessConfig:
        known = self.alignment.start_lat_lon_deg_height_m is not None
        if self.input is not None and not self.input.gnss and self.gnss_raw is None and not known:
            raise ValueError(
                "[input] gnss: missing (a GNSS solution, a [gnss_raw] table, or a known start "
                "point: [alignment] start_lat_lon_deg_height_m)"
            )
        return self

    @model_validator(mode="after")
    def _sensors_need_sbet(self) -> ProcessConfig:
        if self.sensor and not self.output.sbet:
            raise ValueError("[[sensor]] products are made from the SBET: set [output] sbet = true")
        return self

    def find_sensor(self, name: str) -> SensorSection:
        """The ``[[sensor]]`` called ``name``; KeyError naming the known ones."""
        for x in self.sensor:
            if x.name == name:
                return x
        known = ", ".join(x.name for x in self.sensor) or "none"
        raise KeyError(f"no sensor {name!r} in the config (sensors: {known})")

    def estimates(self) -> list[str]:
        """The keys still set to "estimate", as ``[section] key``."""
        keys = [
            ("imu_mounting", "rpy_deg", self.imu_mounting.rpy_deg),
            ("imu_mounting", "time_offset_s", self.imu_mounting.time_offset_s),
            ("lever_arm", "antenna_m", self.lever_arm.antenna_m),
        ]
        return [f"[{s}] {k}" for s, k, v in keys if v == ESTIMATE]

    def to_core(self) -> dict[str, Any]:
        """The SI mapping of the core's ``run_filter``; refuses a key left at
        "estimate"."""
        i, f, d, a = self.imu, self.filter, self.static_detection, self.alignment
        left = self.estimates()
        if left:
            raise ValueError(ESTIMATE_LEFT.format(left[0]))
        if a.mode == "given" and a.attitude_deg is None:
            raise ValueError("[alignment] mode = 'given' needs attitude_deg")
        accel_bias_sd = i.accel_bias_sd_micro_g * MICRO_G
        gyro_bias_sd = i.gyro_bias_sd_deg_per_h * DEG_PER_H
        return {
            "states": list(f.states),
            # [beta, sigma^2 of the Gauss-Markov part, sd of the turn-on constant]
            "accel_bias": [i.accel_gm_beta_per_s, i.accel_gm_sigma2_m2_per_s4, accel_bias_sd],
            "gyro_drift": [i.gyro_gm_beta_per_s, i.gyro_gm_sigma2_rad2_per_s2, gyro_bias_sd],
            # Scale factors: random constants.
            "accel_scale": [0.0, 0.0, i.accel_scale_sd_ppm * PPM],
            "gyro_scale": [0.0, 0.0, i.gyro_scale_sd_ppm * PPM],
            "lever_arm_sd_m": self.lever_arm.antenna_sd_m,
            "velocity_random_walk": [
                x * MPS_PER_SQRT_H for x in per_axis(i.accel_vrw_mps_per_sqrt_h)
            ],
            "angle_random_walk": [x * DEG_PER_SQRT_H for x in per_axis(i.gyro_arw_deg_per_sqrt_h)],
            "lever_arm_b_m": list(self.lever_arm.antenna()),
            "covariance_interval_s": f.covariance_interval_s,
            "innovation_gate": f.innovation_gate,
            "max_rejected_run": f.max_rejected_run,
            "zupt_sd_mps": f.zupt_sd_mps,
            "zupt_interval_s": f.zupt_interval_s,
            "zaru": f.zaru,
            "zaru_sd_radps": f.zaru_sd_deg_per_s * DEG,
            "static_intervals": [tuple(w) for w in f.static_intervals],
            "nhc": {
                "lateral_sd_mps": f.nhc_lateral_sd_mps,
                "vertical_sd_mps": f.nhc_vertical_sd_mps,
                "interval_s": f.nhc_interval_s,
                "min_speed_mps": f.nhc_min_speed_mps,
                "point_b_m": list(f.nhc_point_m),
                "lateral_angle_sd_rad": f.nhc_lateral_angle_sd_deg * DEG,
                "vertical_angle_sd_rad": f.nhc_vertical_angle_sd_deg * DEG,
                "slip_rad_per_mps2": f.nhc_slip_deg_per_mps2 * DEG,
                "pitch_rad_per_mps2": f.nhc_pitch_deg_per_mps2 * DEG,
            }
            if f.nhc
            else None,
            "detect_static": f.detect_static,
            "detector": {
                "window_s": d.window_s,
                "accel_sd_mps2": d.accel_sd_mps2,
                "gyro_sd_radps": d.gyro_sd_deg_per_s * DEG,
                "gravity_tolerance_mps2": d.gravity_tolerance_mps2,
                "gnss_speed_mps": d.gnss_speed_mps,
                "min_duration_s": d.min_duration_s,
                "margin_s": d.margin_s,
            },
            "detector_imu_alone_in_gnss_gaps": d.imu_alone_in_gnss_gaps,
            "alignment": a.mode,
            "motion": {
                "min_speed_mps": a.motion_min_speed_mps,
                "window_s": a.motion_window_s,
                "max_course_change_rad": a.motion_max_course_change_deg * DEG,
                "heading_sd_rad": a.motion_heading_sd_deg * DEG,
            },
            "max_gyrocompass_sd_rad": a.max_gyrocompass_sd_deg * DEG,
            "attitude_rad": [x * DEG for x in (a.attitude_deg or (0.0, 0.0, 0.0))],
            "attitude_sd_rad": [x * DEG for x in a.attitude_sd_deg],
            # "auto" depends on the IMU rate: process.run resolves it.
            "decimation": self.output.decimation if isinstance(self.output.decimation, int) else 1,
            "smooth": f.smooth != "off",
            "concurrent": f.concurrent_passes,
            "store_memory_bytes": int(f.store_memory_mb * 1e6),
            # Set by process.run when there are barometric heights.
            "baro": None,
            **a.known_points(),
        }

    def to_toml(self) -> str:
        """The configuration with every default filled in, as TOML (without the
        ``[export]`` settings when there is no ``[[sensor]]``)."""
        data = self.model_dump(exclude_none=True)
        if not self.sensor:
            # No sensors: nothing to export ([[sensor]] and [export] can be added by hand).
            del data["sensor"], data["export"]
        if self.input is None or self.input.baro is None:
            del data["baro"]
        return tomli_w.dumps(data)


def _known_keys(path: list[str]) -> list[str]:
    """The keys allowed at ``path`` (a section name, or nothing for the top level)."""
    model: Any = ProcessConfig
    for name in path:
        field = model.model_fields.get(name)
        if field is None:
            return []
        model = next(
            (
                t
                for a in (field.annotation, *getattr(field.annotation, "__args__", ()))
                for t in (a, *getattr(a, "__args__", ()))
                if isinstance(t, type) and issubclass(t, BaseModel)
            ),
            None,
        )
        if model is None:
            return []
    return list(model.model_fields)


#: How pydantic names the member of a union in an error's location.
_UNION_MEMBER = re.compile(r"^(float|int|str|bool|literal\[.*\]|tuple\[.*\]|list\[.*\])$")


def _describe(e: ValidationError) -> str:
    err = e.errors()[0]
    raw = list(err["loc"])
    table = len(raw) > 1 and isinstance(raw[1], int)
    # An array of tables ([[sensor]]): name the table by its number from 1.
    loc = [str(x) for i, x in enumerate(raw) if not (table and i == 1)]
    # A union's member (time_offset_s.float, ...) is no part of the key's name.
    loc = [x for x in loc if not _UNION_MEMBER.match(x)]
    where = f"[{loc[0]}] {'.'.join(loc[1:])}" if len(loc) > 1 else f"[{loc[0]}]" if loc else ""
    if table:
        where = f"[[{loc[0]}]] {int(raw[1]) + 1} {'.'.join(loc[1:])}".rstrip()
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = "unknown key"
        known = _known_keys(loc[:-1])
        close = difflib.get_close_matches(loc[-1], known, n=1, cutoff=0.6) if loc else []
        if close:
            msg += f" (did you mean {close[0]}?)"
    elif err["type"] == "missing":
        msg = "missing"
    msg = msg.removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg


def parse_config(text: str, source: str = "config") -> ProcessConfig:
    """Parses and validates a TOML configuration."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise FileFormatError(source, f"not valid TOML ({e})") from None
    except RecursionError:
        raise FileFormatError(source, "not valid TOML (arrays or tables nested too deep)") from None
    try:
        return ProcessConfig.model_validate(data)
    except ValidationError as e:
        raise FileFormatError(source, _describe(e)) from None


def load_config(path: str | Path) -> ProcessConfig:
    """Reads a configuration file."""
    p = Path(path)
    return parse_config(read_text(p, hint="; TOML files are UTF-8"), source=str(p))


# IMU grades.


def _gm(sd: float, tau_s: float) -> tuple[float, float]:
    """(beta 1/s, sigma^2) of a first-order Gauss-Markov process with standard deviation
    ``sd`` and correlation time ``tau_s``."""
    return 1.0 / tau_s, sd * sd


_TAC_G = _gm(0.3 * DEG_PER_H, 1000.0)
_TAC_A = _gm(50.0 * MICRO_G, 1000.0)
_MEMS_G = _gm(3.0 * DEG_PER_H, 300.0)
_MEMS_A = _gm(200.0 * MICRO_G, 300.0)

#: IMU error models by grade (user units). Navigation grade: the paper's values.
IMU_PROFILES: dict[str, ImuSection] = {
    "navigation": ImuSection(),
    "tactical": ImuSection(
        gyro_arw_deg_per_sqrt_h=0.05,
        accel_vrw_mps_per_sqrt_h=0.05,
        gyro_bias_sd_deg_per_h=1.0,
        accel_bias_sd_micro_g=300.0,
        gyro_gm_beta_per_s=_TAC_G[0],
        gyro_gm_sigma2_rad2_per_s2=_TAC_G[1],
        accel_gm_beta_per_s=_TAC_A[0],
        accel_gm_sigma2_m2_per_s4=_TAC_A[1],
        gyro_scale_sd_ppm=100.0,
        accel_scale_sd_ppm=300.0,
    ),
    "mems": ImuSection(
        gyro_arw_deg_per_sqrt_h=0.2,
        accel_vrw_mps_per_sqrt_h=0.1,
        gyro_bias_sd_deg_per_h=10.0,
        accel_bias_sd_micro_g=3000.0,
        gyro_gm_beta_per_s=_MEMS_G[0],
        gyro_gm_sigma2_rad2_per_s2=_MEMS_G[1],
        accel_gm_beta_per_s=_MEMS_A[0],
        accel_gm_sigma2_m2_per_s4=_MEMS_A[1],
        gyro_scale_sd_ppm=1000.0,
        accel_scale_sd_ppm=1000.0,
    ),
}
