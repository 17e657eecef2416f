"""The flight simulator from Python: configuration in user units, results as arrays,
and the files of a simulated data set.

The numerics live in the core (``gnssins._core.simulate``); this module converts units,
validates, and writes files. Defaults are the paper's scenario: a 2 h helicopter survey
flight, 10 min rest at each end, a navigation-grade IMU at 1000 Hz, GNSS at 5 Hz.

May import: the foundation (``errors``, ``units``, ``config``, ``engine``), ``gnssins.io``
and itself.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gnssins import _core
from gnssins.config import (
    IMU_PROFILES,
    BaroSection,
    FilterSection,
    ImuMountingSection,
    ImuSection,
    ImuTextSection,
    InputSection,
    LeverArmSection,
    OutputSection,
    ProcessConfig,
)
from gnssins.errors import FileFormatError, InputError
from gnssins.io import IMU_FORMATS
from gnssins.io._util import atomic_dir, atomic_file
from gnssins.io.baro import height_pressure
from gnssins.io.events import write_events
from gnssins.io.gnss import GnssPositions, satellite_name, write_kfgins_gnss, write_rtklib_pos
from gnssins.io.imu import write_kfgins_imu, write_npz_imu
from gnssins.io.trajectory import Trajectory, write_trajectory_csv
from gnssins.units import (
    DEG,
    DEG_PER_H,
    DEG_PER_SQRT_H,
    MICRO_G,
    MPS_PER_SQRT_H,
    PPM,
    WEEK_S,
)

#: Default IMU time offset as a fraction of the sample interval: GNSS epochs on the
#: whole 0.2 s grid then fall 37 % of an interval after an IMU sample, as on real systems
#: whose clocks are not aligned.
IMU_OFFSET_FRACTION = 0.37
#: The vehicles the simulator moves (docs/simulator.md).
VEHICLES = ("helicopter", "fixed-wing", "car", "pedestrian", "multicopter")
#: What differs from :class:`SimConfig`'s defaults (the helicopter of the paper) for each
#: vehicle, in :meth:`SimConfig.for_vehicle`: its pattern, its IMU's grade and rate, its
#: GNSS and antenna. The walker: 1.3 m/s with 180-degree turns in about 3 s, a MEMS IMU
#: at 166 Hz held tilted in the hand, RTK at 4 Hz 10 cm away; the multicopter: lines at
#: 10 m/s, 40 m above the take-off point, a MEMS IMU at 200 Hz; the fixed wing: a survey
#: aircraft's lines at 60 m/s 500 m up from a runway, a tactical IMU at 200 Hz, GNSS at
#: 2 Hz.
VEHICLE_DEFAULTS: dict[str, dict[str, Any]] = {
    "helicopter": {},
    "fixed-wing": dict(
        duration_s=1200.0,
        rest_s=120.0,
        speed_mps=60.0,
        bank_deg=20.0,
        survey_height_m=500.0,
        line_s=150.0,
        ground_roll_deg=0.3,
        ground_pitch_deg=1.0,
        imu_rate_hz=200.0,
        gnss_rate_hz=2.0,
        lever_arm_m=(0.1, 0.0, -1.3),
    ),
    "car": dict(
        duration_s=1500.0,
        rest_s=120.0,
        speed_mps=15.0,
        bank_deg=12.0,
        line_s=120.0,
        ground_roll_deg=0.0,
        ground_pitch_deg=0.0,
        imu_rate_hz=100.0,
        gnss_rate_hz=1.0,
        lever_arm_m=(0.0, 0.0, -1.5),
    ),
    "pedestrian": dict(
        duration_s=300.0,
        rest_s=20.0,
        speed_mps=1.3,
        bank_deg=10.0,
        line_s=25.0,
        ground_roll_deg=3.0,
        ground_pitch_deg=-12.0,
        imu_rate_hz=166.0,
        gnss_rate_hz=4.0,
        gnss_sigma_horizontal_m=0.01,
        gnss_sigma_vertical_m=0.02,
        lever_arm_m=(0.05, 0.0, -0.08),
    ),
    "multicopter": dict(
        duration_s=600.0,
        rest_s=30.0,
        speed_mps=10.0,
        survey_height_m=40.0,
        line_s=60.0,
        ground_roll_deg=0.3,
        ground_pitch_deg=-0.5,
        imu_rate_hz=200.0,
        gnss_rate_hz=5.0,
        lever_arm_m=(0.0, 0.05, -0.15),
    ),
}
#: The IMU grade of each vehicle's defaults (``gnssins init --profile``).
VEHICLE_GRADE = {
    "helicopter": None,
    "fixed-wing": "tactical",
    "car": "mems",
    "pedestrian": "mems",
    "multicopter": "mems",
}
#: Offset (s) of the simulated events after the whole seconds of the flight.
EVENT_PHASE_S = 0.3141


@dataclass
class SimConfig:
    """Every simulation parameter, in the units named by the field (defaults documented
    in docs/simulator.md). Outage windows are in seconds from the start of the flight."""

    # Flight profile (VEHICLES; SimConfig.for_vehicle sets each one's own defaults);
    # "car": a drive at the take-off height (docs/simulator.md), whose body slips and
    # pitches by these angles per m/s^2 of lateral and along-track acceleration.
    vehicle: str = "helicopter"
    car_slip_deg_per_mps2: float = 0.0
    car_pitch_deg_per_mps2: float = 0.0
    duration_s: float = 7200.0
    rest_s: float = 600.0
    speed_mps: float = 50.0
    bank_deg: float = 25.0
    survey_height_m: float = 300.0
    line_s: float = 300.0
    initial_heading_deg: float = 20.0
    ground_roll_deg: float = 0.4
    ground_pitch_deg: float = 1.5
    # Take-off point and time.
    lat_deg: float = 48.2
    lon_deg: float = 16.37
    height_m: float = 180.0
    gps_week: int = 2400
    start_tow_s: float = 345_600.0
    # IMU grid and window of the flight to simulate (s from the start).
    imu_rate_hz: float = 1000.0
    imu_time_offset_s: float | None = None
    window_start_s: float = 0.0
    window_end_s: float | None = None
    # GNSS.
    gnss_rate_hz: float = 5.0
    gnss_sigma_horizontal_m: float = 0.02
    gnss_sigma_vertical_m: float = 0.04
    lever_arm_m: tuple[float, float, float] = (0.3, -0.1, -1.2)
    outages_s: list[tuple[float, float]] = field(default_factory=list)
    outlier_fraction: float = 0.0
    outlier_min_m: float = 0.5
    outlier_max_m: float = 10.0
    # IMU errors (navigation grade; Gauss-Markov parameters from the paper).
    sensor_errors: bool = True
    gyro_bias_sd_deg_per_h: float = 0.003
    gyro_gm_beta_per_s: float = 3.494e-4
    gyro_gm_sigma2_rad2_per_s2: float = 8.56e-18
    gyro_arw_deg_per_sqrt_h: float = 0.002
    gyro_scale_sd_ppm: float = 0.0
    accel_bias_sd_micro_g: float = 30.0
    accel_gm_beta_per_s: float = 5.3986e-4
    accel_gm_sigma2_m2_per_s4: float = 3.82e-10
    accel_vrw_mps_per_sqrt_h: float = 0.005
    accel_scale_sd_ppm: float = 0.0
    seed: int = 1
    # Events (camera exposures): every 1 / events_hz s while airborne (0: none), and/or
    # at the given GPS times; the exact truth is simulated at each.
    events_hz: float = 0.0
    event_times_s: list[float] = field(default_factory=list)
    # Barometer (0 Hz: none): pressures of the standard atmosphere at the true height
    # plus a bias (its start, and a random walk) and white noise (docs/simulator.md).
    baro_rate_hz: float = 0.0
    baro_noise_pa: float = 3.0
    baro_bias_m: float = 40.0
    baro_drift_m_per_sqrt_h: float = 0.5
    # Raw GNSS observations of the antenna (rover.obs, RINEX 3) against the orbits of
    # these RINEX 3 navigation files (none: not simulated): pseudorange, carrier phase,
    # Doppler and strength of each system's first signal, a receiver clock (tcxo or ocxo) from the
    # given bias and drift, the broadcast ionosphere and Saastamoinen troposphere, noise
    # over sin(el); sky blockages (start s, end s from the start, azimuth from, to, below
    # elevation, deg) take away a sector of the sky. docs/simulator.md.
    raw_nav: list[str] = field(default_factory=list)
    raw_systems: str = "G"
    raw_cutoff_deg: float = 10.0
    raw_pseudorange_sd_m: float = 0.5
    raw_range_rate_sd_mps: float = 0.05
    # The carrier phase's noise at the zenith (m; none: no carrier phase), and cycle
    # slips per satellite and hour that the receiver does not flag.
    raw_carrier_sd_m: float | None = 0.003
    raw_slips_per_hour: float = 0.0
    # Errors the filter's models lack: code multipath per satellite (m at the zenith, over
    # sin(el); a Gauss-Markov process of the correlation time, s) and an ionosphere this
    # fraction off the broadcast model's (0.3: 30 % more delay).
    raw_multipath_sd_m: float = 0.0
    # The white noises by elevation (over sin(el)) or by the strength recorded ("cn0":
    # 10^((50 - S) / 20) times the zenith sigmas, S = 30 + 20 sin(el) dB-Hz).
    raw_weighting: str = "elevation"
    raw_multipath_time_s: float = 60.0
    raw_iono_error: float = 0.0
    # The broadcast orbits' and clocks' error along each range, per satellite a sinusoid
    # of this period (s; none: exact orbits), a random amplitude and phase, and the sigma
    # the filter weighs its system by (GLONASS 5 m, the others 0).
    raw_ephemeris_error_period_s: float | None = None
    raw_clock: str = "tcxo"
    raw_clock_bias_m: float = 250.0
    raw_clock_drift_mps: float = 40.0
    raw_blockages: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    # A base station (base.obs, its true position in the header) this far east, north
    # and up of the first antenna position (m), with a receiver clock of its own; None:
    # none.
    raw_base_offset_m: tuple[float, float, float] | None = None

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "config") -> SimConfig:
        """Builds a config from a mapping, refusing unknown keys."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InputError(f"{source}: unknown simulation parameter(s): {', '.join(unknown)}")
        d = dict(d)
        if "lever_arm_m" in d:
            d["lever_arm_m"] = tuple(float(x) for x in d["lever_arm_m"])
        if "outages_s" in d:
            d["outages_s"] = [(float(a), float(b)) for a, b in d["outages_s"]]
        if "event_times_s" in d:
            d["event_times_s"] = [float(x) for x in d["event_times_s"]]
        if "raw_nav" in d:
            d["raw_nav"] = [str(x) for x in d["raw_nav"]]
        if "raw_blockages" in d:
            d["raw_blockages"] = [tuple(float(x) for x in b) for b in d["raw_blockages"]]
        if d.get("raw_base_offset_m") is not None:
            d["raw_base_offset_m"] = tuple(float(x) for x in d["raw_base_offset_m"])
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-friendly)."""
        d = dataclasses.asdict(self)
        d["lever_arm_m"] = list(self.lever_arm_m)
        d["outages_s"] = [list(w) for w in self.outages_s]
        d["event_times_s"] = list(self.event_times_s)
        return d

    @classmethod
    def for_vehicle(cls, vehicle: str, **fields: Any) -> SimConfig:
        """The defaults of ``vehicle`` (:data:`VEHICLE_DEFAULTS`, with its IMU grade's
        sensor errors), then ``fields``."""
        if vehicle not in VEHICLES:
            raise InputError(f"vehicle: must be one of {', '.join(VEHICLES)}, got {vehicle!r}")
        grade = VEHICLE_GRADE[vehicle]
        errors = profile_errors(grade) if grade else {}
        return cls(vehicle=vehicle, **{**errors, **VEHICLE_DEFAULTS[vehicle], **fields})

    @property
    def time0_s(self) -> float:
        """GPS seconds of week at the start of the flight."""
        return self.start_tow_s

    def imu_offset(self) -> float:
        """IMU time offset actually used (s)."""
        if self.imu_time_offset_s is not None:
            return self.imu_time_offset_s
        return IMU_OFFSET_FRACTION / self.imu_rate_hz

    def validate(self) -> None:
        """Checks ranges the core cannot know about (units, integer seed)."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise InputError(f"{f.name}: must be finite, got {v}")
        for name in ("imu_rate_hz", "gnss_rate_hz", "duration_s"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name}: must be positive, got {getattr(self, name)}")
        if not (-90.0 <= self.lat_deg <= 90.0):
            raise InputError(f"lat_deg: must lie in [-90, 90], got {self.lat_deg}")
        if abs(self.lat_deg) > 85.0:
            raise InputError("lat_deg: the NED mechanization is not meant for |lat| > 85 deg")
        if not (0 <= self.seed < 2**64):
            raise InputError(f"seed: must be a non-negative 64-bit integer, got {self.seed}")
        if not (0.0 <= self.start_tow_s < WEEK_S):
            raise InputError(f"start_tow_s: must lie in [0, {WEEK_S}), got {self.start_tow_s}")
        if not 0.0 <= self.events_hz <= 100.0:
            raise InputError(f"events_hz: must lie in [0, 100], got {self.events_hz}")
        if len(self.lever_arm_m) != 3:
            raise InputError("lever_arm_m: needs three values (x forward, y right, z down)")
        if self.vehicle not in VEHICLES:
            raise InputError(f"vehicle: must be one of {', '.join(VEHICLES)}, got {self.vehicle!r}")
        tau = self.raw_ephemeris_error_period_s
        if tau is not None and not tau > 0.0:
            raise InputError(f"raw_ephemeris_error_period_s: must be positive (or null), got {tau}")

    def to_core(self) -> dict[str, Any]:
        """The SI mapping the core's ``simulate`` takes."""
        self.validate()
        on = 1.0 if self.sensor_errors else 0.0
        end = self.duration_s if self.window_end_s is None else self.window_end_s
        car = [self.car_slip_deg_per_mps2 * DEG, self.car_pitch_deg_per_mps2 * DEG]
        return {
            "vehicle": self.vehicle,
            "car": car,
            "duration_s": self.duration_s,
            "rest_s": self.rest_s,
            "speed_mps": self.speed_mps,
            "bank_rad": self.bank_deg * DEG,
            "survey_height_m": self.survey_height_m,
            "line_s": self.line_s,
            "initial_heading_rad": self.initial_heading_deg * DEG,
            "ground_roll_rad": self.ground_roll_deg * DEG,
            "ground_pitch_rad": self.ground_pitch_deg * DEG,
            "lat_rad": self.lat_deg * DEG,
            "lon_rad": self.lon_deg * DEG,
            "height_m": self.height_m,
            "time0_s": self.time0_s,
            "imu_rate_hz": self.imu_rate_hz,
            "imu_time_offset_s": self.imu_offset(),
            "window_start_s": self.window_start_s,
            "window_end_s": end,
            "gnss_rate_hz": self.gnss_rate_hz,
            "gnss_sigma_horizontal_m": self.gnss_sigma_horizontal_m,
            "gnss_sigma_vertical_m": self.gnss_sigma_vertical_m,
            "lever_arm_b_m": [float(x) for x in self.lever_arm_m],
            "outages_s": [(self.time0_s + a, self.time0_s + b) for a, b in self.outages_s],
            "outlier_fraction": self.outlier_fraction,
            "outlier_min_m": self.outlier_min_m,
            "outlier_max_m": self.outlier_max_m,
            "gyro": [
                on * self.gyro_bias_sd_deg_per_h * DEG_PER_H,
                self.gyro_gm_beta_per_s,
                on * self.gyro_gm_sigma2_rad2_per_s2,
                on * self.gyro_arw_deg_per_sqrt_h * DEG_PER_SQRT_H,
                on * self.gyro_scale_sd_ppm * PPM,
            ],
            "accel": [
                on * self.accel_bias_sd_micro_g * MICRO_G,
                self.accel_gm_beta_per_s,
                on * self.accel_gm_sigma2_m2_per_s4,
                on * self.accel_vrw_mps_per_sqrt_h * MPS_PER_SQRT_H,
                on * self.accel_scale_sd_ppm * PPM,
            ],
            "seed": int(self.seed),
            "event_times_s": self.events(),
            **({"raw": self._raw_core()} if self.raw_nav else {}),
        }

    def true_ranges(self, obs: str | Path) -> dict[str, Any]:
        """The core's ``run_filter`` ``ranges`` for this simulation's raw observations
        written to ``obs`` (:attr:`Simulation.raw_rinex`): the true sigmas, clock and
        mask, the carrier phase where simulated (tight coupling with the true model)."""
        if not self.raw_nav:
            raise InputError("tight coupling needs raw observations: set raw_nav")
        return {
            "obs": str(obs),
            "nav": list(self.raw_nav),
            "systems": self.raw_systems,
            "elevation_mask_rad": self.raw_cutoff_deg * DEG,
            "pseudorange_sd_m": self.raw_pseudorange_sd_m,
            "range_rate_sd_mps": self.raw_range_rate_sd_mps,
            "carrier_sd_m": self.raw_carrier_sd_m,
            "doppler": True,
            "clock": self.raw_clock,
            "range_error_sd_m": None,
            "range_error_time_s": 60.0,
            # The true model: the broadcast orbits' error a state per satellite where it
            # is simulated, as slow as the simulator's sinusoid of the orbit's period.
            "broadcast_error_time_s": 3600.0 if self.raw_ephemeris_error_period_s else None,
            "weighting": self.raw_weighting,
            # The simulator's strength at the zenith: its noise's reference.
            "cn0_reference_dbhz": 50.0,
        }

    def _raw_core(self) -> dict[str, Any]:
        for b in self.raw_blockages:
            if len(b) != 5:
                raise InputError(
                    "raw_blockages: each is [start_s, end_s, az_from_deg, az_to_deg, below_deg]"
                )
        return {
            "nav": list(self.raw_nav),
            "week": int(self.gps_week),
            "systems": self.raw_systems,
            "cutoff_rad": self.raw_cutoff_deg * DEG,
            "pseudorange_sd_m": self.raw_pseudorange_sd_m,
            "range_rate_sd_mps": self.raw_range_rate_sd_mps,
            "carrier_sd_m": self.raw_carrier_sd_m,
            "slips_per_hour": self.raw_slips_per_hour,
            "multipath_sd_m": self.raw_multipath_sd_m,
            "noise_weighting": self.raw_weighting,
            "multipath_time_s": self.raw_multipath_time_s,
            "iono_error": self.raw_iono_error,
            "ephemeris_error_period_s": self.raw_ephemeris_error_period_s,
            "clock": self.raw_clock,
            "clock_bias_m": self.raw_clock_bias_m,
            "clock_drift_mps": self.raw_clock_drift_mps,
            "blockages": [
                (self.time0_s + a, self.time0_s + b, f * DEG, t * DEG, e * DEG)
                for a, b, f, t, e in self.raw_blockages
            ],
            "base_offset_enu_m": (
                None
                if self.raw_base_offset_m is None
                else [float(v) for v in self.raw_base_offset_m]
            ),
        }

    def events(self) -> list[float]:
        """GPS times of the simulated events, sorted: ``event_times_s`` and, with
        ``events_hz``, one every ``1 / events_hz`` s from the end of the first rest to the
        start of the last, EVENT_PHASE_S after the whole second so that they fall between
        IMU and GNSS epochs."""
        times = list(self.event_times_s)
        if self.events_hz > 0:
            a, b = self.rest_s, self.duration_s - self.rest_s
            k = np.arange(math.floor((b - a) * self.events_hz))
            times += (self.time0_s + a + EVENT_PHASE_S + k / self.events_hz).tolist()
        return sorted(set(times))


@dataclass(frozen=True)
class SimResult:
    """A simulated data set with its exact truth (SI units)."""

    config: SimConfig
    #: (n, 7) IMU record with sensor errors, KF-GINS layout.
    imu: np.ndarray
    #: (n, 7) the same record without any sensor error.
    imu_exact: np.ndarray
    #: Truth at every IMU epoch.
    truth: Trajectory
    #: Simulated GNSS solution at the antenna.
    gnss: GnssPositions
    #: (m, 3) error added to each GNSS epoch, north/east/up (m).
    gnss_error_neu: np.ndarray
    #: (m,) whether each GNSS epoch is an outlier.
    gnss_outlier: np.ndarray
    #: (m, 3) true antenna position: lat, lon (rad), height (m).
    gnss_truth: np.ndarray
    #: (n, 3) total accelerometer bias (m/s^2) and gyro drift (rad/s) per IMU interval.
    accel_bias: np.ndarray
    gyro_drift: np.ndarray
    #: Turn-on biases and scale factors drawn, (3,) each, SI.
    turn_on: dict[str, np.ndarray]
    #: (k, 2) start and end of each survey line (GPS s).
    lines: np.ndarray
    #: The exact truth at the events inside the record (``SimConfig.events``).
    events: Trajectory
    #: (b, 3) barometer: time (GPS s), pressure (Pa), its sd (Pa); None without one.
    baro: np.ndarray | None = None
    #: (b,) the barometer's true bias (m) at each of its epochs.
    baro_bias_m: np.ndarray | None = None
    #: The raw observations' RINEX 3 text (``raw_nav``), None without.
    raw_rinex: str | None = None
    #: (m, 2) the receiver clock's true bias (m) and drift (m/s) at each GNSS epoch.
    raw_clock: np.ndarray | None = None
    #: (k, 12) every raw observation's error terms (:data:`RAW_ERROR_HEADER`; the label a
    #: satellite's letter code times 256 plus its number, the elevation in rad).
    raw_errors: np.ndarray | None = None
    #: The base station's RINEX 3 text (``raw_base_offset_m``) and its true position
    #: (ECEF, m), None without.
    raw_base_rinex: str | None = None
    raw_base_xyz: tuple[float, float, float] | None = None

    def with_outages(self, windows_s: list[tuple[float, float]]) -> SimResult:
        """The same flight with GNSS outages ``[start, end]`` (s from the record's start)
        added: the epochs inside dropped. The same as simulating with them, to the bit,
        since the simulator draws every epoch's noise, outage or not; the IMU and the
        truth are shared, not simulated again."""
        t = self.gnss.time_s
        inside = np.zeros(len(t), dtype=bool)
        for a, b in windows_s:
            inside |= (t >= self.config.time0_s + a) & (t <= self.config.time0_s + b)
        keep = ~inside
        outages = [*self.config.outages_s, *((float(a), float(b)) for a, b in windows_s)]
        return replace(
            self,
            config=replace(self.config, outages_s=outages),
            gnss=self.gnss.subset(keep),
            gnss_error_neu=self.gnss_error_neu[keep],
            gnss_outlier=self.gnss_outlier[keep],
            gnss_truth=self.gnss_truth[keep],
        )


def simulate(config: SimConfig | None = None) -> SimResult:
    """Simulates a flight: exact truth, IMU increments with errors, GNSS positions."""
    cfg = config or SimConfig()
    d = _core.simulate(cfg.to_core())
    g = d["gnss"]
    sd = np.tile(
        [cfg.gnss_sigma_horizontal_m, cfg.gnss_sigma_horizontal_m, cfg.gnss_sigma_vertical_m],
        (g.shape[0], 1),
    )
    gnss = GnssPositions(
        time_s=g[:, 0].copy(),
        lat_rad=g[:, 1].copy(),
        lon_rad=g[:, 2].copy(),
        height_m=g[:, 3].copy(),
        sd_neu_m=sd,
        week=cfg.gps_week,
        quality=np.ones(g.shape[0], dtype=int),
    )
    return SimResult(
        config=cfg,
        imu=d["imu"],
        imu_exact=d["imu_exact"],
        truth=Trajectory(state=d["truth"]),
        gnss=gnss,
        gnss_error_neu=g[:, 4:7].copy(),
        gnss_outlier=g[:, 7] > 0.5,
        gnss_truth=g[:, 8:11].copy(),
        accel_bias=d["accel_bias"],
        gyro_drift=d["gyro_drift"],
        turn_on={k: d[k] for k in ("gyro_bias", "accel_bias_turn_on", "gyro_scale", "accel_scale")},
        lines=d["lines"],
        events=Trajectory(state=d["events"]),
        raw_rinex=d.get("raw_rinex"),
        raw_clock=d.get("raw_clock"),
        raw_errors=d.get("raw_errors"),
        raw_base_rinex=d.get("raw_base_rinex"),
        raw_base_xyz=tuple(d["raw_base_xyz"]) if "raw_base_xyz" in d else None,
        **_baro(cfg, d["truth"]),
    )


def _baro(cfg: SimConfig, truth: np.ndarray) -> dict[str, np.ndarray | None]:
    """The barometer at ``baro_rate_hz`` from the truth (time in column 0, height in 3):
    the height plus a bias (``baro_bias_m`` and a random walk of
    ``baro_drift_m_per_sqrt_h``), as a pressure of the standard atmosphere with white noise
    of ``baro_noise_pa``. Its own random stream, so that the rest of the data set does not
    change with it."""
    if cfg.baro_rate_hz <= 0:
        return {"baro": None, "baro_bias_m": None}
    step = max(1, round(cfg.imu_rate_hz / cfg.baro_rate_hz))
    t, h = truth[::step, 0], truth[::step, 3]
    rng = np.random.default_rng([int(cfg.seed), 0xBA40])
    walk = cfg.baro_drift_m_per_sqrt_h * np.sqrt(np.diff(t, prepend=t[0]) / 3600.0)
    bias = cfg.baro_bias_m + np.cumsum(walk * rng.standard_normal(t.size))
    p = height_pressure(h + bias) + cfg.baro_noise_pa * rng.standard_normal(t.size)
    table = np.column_stack([t, p, np.full(t.size, cfg.baro_noise_pa)])
    return {"baro": table, "baro_bias_m": bias}


def write_simulation(
    result: SimResult,
    out_dir: str | os.PathLike[str],
    imu_format: str = "both",
    truth_rate_hz: float | None = 100.0,
) -> list[Path]:
    """Writes a simulated data set into ``out_dir`` (all files or none):

    ``imu.txt`` (KF-GINS text) and/or ``imu.npz`` (binary), ``gnss.pos`` (RTKLIB),
    ``gnss.txt`` (KF-GINS), ``truth.csv`` (trajectory CSV, decimated to ``truth_rate_hz``;
    ``None`` for every IMU epoch), ``truth.npz`` (truth and sensor errors at every IMU
    epoch), ``gnss_truth.csv`` (true antenna position and the errors added per epoch),
    ``simulation.json`` (every parameter, the errors drawn, the files); with ``raw_nav``
    ``rover.obs`` (the raw observations, RINEX 3), ``rover_errors.csv`` (every
    observation's error terms and the receiver clock) and a copy of each navigation file; with
    events
    ``events.txt`` (the event file) and ``events_truth.csv`` (the truth at the IMU centre at
    each event).
    """
    if imu_format not in IMU_FORMATS:
        raise InputError(f"imu format must be one of {', '.join(IMU_FORMATS)}, got {imu_format!r}")
    cfg = result.config
    with atomic_dir(out_dir) as tmp:
        if imu_format in ("both", "text"):
            write_kfgins_imu(tmp / "imu.txt", result.imu)
        if imu_format in ("both", "npz"):
            write_npz_imu(tmp / "imu.npz", result.imu)
        offset = 0.0
        if imu_format == "logger":
            from gnssins.sim.logger import Logger, write_logger

            logger = Logger(seed=cfg.seed)
            _, _, offset = write_logger(tmp / "imu.csv", result.imu, cfg.gps_week, logger)
        write_rtklib_pos(tmp / "gnss.pos", result.gnss, week=cfg.gps_week)
        write_kfgins_gnss(tmp / "gnss.txt", result.gnss)
        state = result.truth.state
        if truth_rate_hz is not None:
            if truth_rate_hz <= 0:
                raise InputError(f"truth rate must be positive, got {truth_rate_hz}")
            step = max(1, round(cfg.imu_rate_hz / truth_rate_hz))
            state = state[::step]
        write_trajectory_csv(tmp / "truth.csv", Trajectory(state=state))
        with atomic_file(tmp / "truth.npz") as t, open(t, "wb") as f:
            np.savez(
                f,
                format=np.array("gnssins-truth-1"),
                state=result.truth.state,
                accel_bias_mps2=result.accel_bias,
                gyro_drift_radps=result.gyro_drift,
            )
        _write_gnss_truth(tmp / "gnss_truth.csv", result)
        if result.baro is not None:
            with atomic_file(tmp / "baro.txt") as t:
                np.savetxt(t, result.baro, fmt=["%.6f", "%.3f", "%.3f"], header="t_s p_pa sd_pa")
        if result.raw_rinex is not None:
            with atomic_file(tmp / "rover.obs") as t:
                t.write_text(result.raw_rinex, encoding="ascii")
            if result.raw_errors is not None:
                _write_raw_errors(tmp / "rover_errors.csv", result)
            if result.raw_base_rinex is not None:
                with atomic_file(tmp / "base.obs") as t:
                    t.write_text(result.raw_base_rinex, encoding="ascii")
            for p in cfg.raw_nav:
                shutil.copyfile(p, tmp / Path(p).name)
        events = result.events.state[:, 0]
        if events.size:
            write_events(tmp / "events.txt", events, [str(i + 1) for i in range(events.size)])
            write_trajectory_csv(tmp / "events_truth.csv", result.events)
        # A processing configuration for this data set, with the sensor model it was made with.
        imu_name = {"both": "imu.npz", "npz": "imu.npz", "text": "imu.txt"}.get(
            imu_format, "imu.csv"
        )
        inputs = InputSection(
            imu=imu_name,
            gnss="gnss.pos",
            events="events.txt" if events.size else None,
            baro="baro.txt" if result.baro is not None else None,
        )
        proc = filter_config(cfg, list(FilterSection().states), "auto", inputs)
        if imu_format == "logger":
            # The logger's file as it reads: its layout, its tag, the sensor's mounting and
            # the time offset its latency leaves.
            from gnssins.sim.logger import LAYOUT

            proc = proc.model_copy(
                update={
                    "input": inputs.model_copy(
                        update={"imu_format": "text", "imu_timetag": "imu.csv.tag"}
                    ),
                    "imu_text": ImuTextSection(**LAYOUT),
                    "imu_mounting": ImuMountingSection(
                        rpy_deg=logger.rpy_deg, time_offset_s=round(offset, 6)
                    ),
                }
            )
        with atomic_file(tmp / "process.toml") as t:
            t.write_text(proc.to_toml(), encoding="utf-8")
        meta = {
            "software": "gnssins",
            "config": cfg.to_dict(),
            "imu_time_offset_s": cfg.imu_offset(),
            **({"logger_time_offset_s": offset} if imu_format == "logger" else {}),
            "samples": int(result.imu.shape[0]),
            "gnss_epochs": len(result.gnss),
            "gnss_outliers": int(result.gnss_outlier.sum()),
            "survey_lines_gps_s": result.lines.tolist(),
            "drawn": {
                "gyro_bias_deg_per_h": (result.turn_on["gyro_bias"] / DEG_PER_H).tolist(),
                "accel_bias_micro_g": (result.turn_on["accel_bias_turn_on"] / MICRO_G).tolist(),
                "gyro_scale_ppm": (result.turn_on["gyro_scale"] / PPM).tolist(),
                "accel_scale_ppm": (result.turn_on["accel_scale"] / PPM).tolist(),
                **(
                    {}
                    if result.baro_bias_m is None
                    else {
                        "baro_bias_m_first_last": [
                            float(result.baro_bias_m[0]),
                            float(result.baro_bias_m[-1]),
                        ]
                    }
                ),
            },
            "files": [*sorted(p.name for p in tmp.iterdir()), "simulation.json"],
            "created_unix_s": time.time(),
        }
        with atomic_file(tmp / "simulation.json") as t:
            t.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        names = sorted(p.name for p in tmp.iterdir())
    return [Path(out_dir) / n for n in names]


#: The columns of ``rover_errors.csv``: a line per epoch and satellite.
RAW_ERROR_HEADER = (
    "time_s,satellite,elevation_deg,clock_bias_m,clock_drift_mps,iono_m,tropo_m,multipath_m,"
    "ephemeris_m,pseudorange_noise_m,range_rate_noise_mps,carrier_noise_m"
)


def _write_raw_errors(path: Path, r: SimResult) -> None:
    """Every raw observation's error terms (:data:`RAW_ERROR_HEADER`): the pseudorange is
    the range plus the clocks plus iono + tropo + multipath + ephemeris + noise; the
    carrier phase (m) the same with -iono, no multipath, and its own noise (empty without
    a phase)."""
    e = r.raw_errors
    assert e is not None
    labels, which = np.unique(e[:, 1], return_inverse=True)
    columns = [
        np.char.mod("%.3f", e[:, 0]),
        np.array([satellite_name(v) for v in labels])[which],
        np.char.mod("%.4f", e[:, 2] / DEG),
        *(np.char.mod("%.6f", e[:, k]) for k in range(3, 11)),
        np.where(np.isfinite(e[:, 11]), np.char.mod("%.6f", e[:, 11]), ""),
    ]
    with atomic_file(path) as t:
        np.savetxt(
            t,
            np.column_stack(columns),
            fmt="%s",
            delimiter=",",
            header=RAW_ERROR_HEADER,
            comments="",
        )


def _write_gnss_truth(path: Path, r: SimResult) -> None:
    table = np.column_stack(
        [
            r.gnss.time_s,
            r.gnss_truth[:, 0] / DEG,
            r.gnss_truth[:, 1] / DEG,
            r.gnss_truth[:, 2],
            r.gnss_error_neu,
            r.gnss_outlier.astype(int),
        ]
    )
    header = "time_s,lat_deg,lon_deg,height_m,error_north_m,error_east_m,error_up_m,outlier"
    with atomic_file(path) as t:
        np.savetxt(
            t,
            table,
            delimiter=",",
            header=header,
            comments="",
            fmt=["%.6f", "%.11f", "%.11f", "%.5f", "%.5f", "%.5f", "%.5f", "%d"],
        )


def filter_config(
    sim: SimConfig,
    states: list[str],
    decimation: int | Literal["auto"],
    input: InputSection | None = None,
    smooth: str = "auto",
) -> ProcessConfig:
    """The processing configuration matching a simulation's sensor model and lever arm."""
    return ProcessConfig(
        input=input,
        imu=ImuSection(
            gyro_arw_deg_per_sqrt_h=sim.gyro_arw_deg_per_sqrt_h,
            accel_vrw_mps_per_sqrt_h=sim.accel_vrw_mps_per_sqrt_h,
            gyro_bias_sd_deg_per_h=sim.gyro_bias_sd_deg_per_h,
            accel_bias_sd_micro_g=sim.accel_bias_sd_micro_g,
            gyro_gm_beta_per_s=sim.gyro_gm_beta_per_s,
            gyro_gm_sigma2_rad2_per_s2=sim.gyro_gm_sigma2_rad2_per_s2,
            accel_gm_beta_per_s=sim.accel_gm_beta_per_s,
            accel_gm_sigma2_m2_per_s4=sim.accel_gm_sigma2_m2_per_s4,
        ),
        lever_arm=LeverArmSection(antenna_m=sim.lever_arm_m),
        filter=FilterSection(states=states, smooth=smooth),
        output=OutputSection(decimation=decimation),
        # A random walk of q m/sqrt(h) is the drift model's density 2 sigma^2 / tau.
        baro=BaroSection(
            bias_drift_sd_m=max(sim.baro_drift_m_per_sqrt_h, 1e-3) / math.sqrt(2.0),
            bias_drift_time_s=3600.0,
        ),
    )


#: The IMU error fields of :class:`SimConfig` that an IMU profile of ``gnssins init``
#: sets (same names in :class:`gnssins.config.ImuSection`).
PROFILE_FIELDS = (
    "gyro_bias_sd_deg_per_h",
    "gyro_gm_beta_per_s",
    "gyro_gm_sigma2_rad2_per_s2",
    "gyro_arw_deg_per_sqrt_h",
    "gyro_scale_sd_ppm",
    "accel_bias_sd_micro_g",
    "accel_gm_beta_per_s",
    "accel_gm_sigma2_m2_per_s4",
    "accel_vrw_mps_per_sqrt_h",
    "accel_scale_sd_ppm",
)


def profile_errors(profile: str, scale_factors: bool = False) -> dict[str, float]:
    """The sensor errors of an IMU profile (``navigation``, ``tactical``, ``mems``) as
    :class:`SimConfig` fields; scale-factor errors only with ``scale_factors``."""

    imu = IMU_PROFILES[profile]
    out = {name: float(getattr(imu, name)) for name in PROFILE_FIELDS}
    if not scale_factors:
        out["gyro_scale_sd_ppm"] = out["accel_scale_sd_ppm"] = 0.0
    return out


def load_sim_config(path: str | os.PathLike[str]) -> SimConfig:
    """Reads a JSON file of simulation parameters: a ``simulation.json`` written by
    :func:`write_simulation` (its ``config``) or a plain mapping of :class:`SimConfig`
    fields."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FileFormatError(p, f"not valid JSON ({e})") from None
    if isinstance(d, dict) and "config" in d and isinstance(d["config"], dict):
        d = d["config"]
    if not isinstance(d, dict):
        raise FileFormatError(p, "expected a JSON object of simulation parameters")
    try:
        return SimConfig.from_dict(d, source=str(p))
    except TypeError as e:
        raise FileFormatError(p, str(e)) from None
