"""``gnssins init``: a commented processing configuration with the defaults of an IMU
grade (navigation: the paper's values; tactical; MEMS), pointing at the user's files.

The template is text with comments; ``tests/test_template.py`` checks that it parses to
exactly the configuration it claims and names every key of the schema.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from gnssins.config import IMU_PROFILES, ProcessConfig, parse_config
from gnssins.errors import InputError
from gnssins.io._util import atomic_file

_ALIGNMENT_NOTE = {
    "tactical": "\n# A 1 deg/h gyro bias gyrocompasses to about 6 deg at mid latitudes: auto"
    " aligns in motion (heading from the GNSS course).",
    "mems": "\n# MEMS gyros cannot sense the earth rate: auto aligns in motion (heading from"
    " the GNSS course).",
}


def _f(x: float) -> str:
    """A float as TOML that reads back exactly."""
    if x == 0 or (1e-3 <= abs(x) < 1e6):
        r = repr(float(x))
    else:
        r = f"{x:.17g}"
        if "e" not in r and "." not in r:
            r += ".0"
    assert math.isfinite(float(r))
    return r


def _s(x: str) -> str:
    """A TOML basic string (JSON's escaping is TOML's for these)."""
    return json.dumps(x)


def render(
    profile: str = "navigation",
    imu: str = "imu.txt",
    gnss: str = "gnss.pos",
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> str:
    """The commented template for an IMU grade, the two input files and the antenna
    lever arm."""
    if profile not in IMU_PROFILES:
        raise InputError(f"unknown IMU profile {profile!r} ({', '.join(IMU_PROFILES)})")
    i = IMU_PROFILES[profile]
    d = ProcessConfig()
    f, sd, al, o, t = d.filter, d.static_detection, d.alignment, d.output, d.imu_text
    g = d.gnss_text
    return f"""# gnssins processing configuration ({profile}-grade IMU). Written by `gnssins init`.
# Units are in the key names; paths are relative to this file. Reference:
# docs/configuration.md. Unknown keys are refused.

[input]
imu = {_s(imu)}
gnss = {_s(gnss)}
imu_format = "auto"            # auto (binary .npz by content, else KF-GINS text), npz, kfgins, text
gnss_format = "auto"           # auto (RTKLIB .pos by extension or header), rtklib, kfgins, text
gnss_max_q = 6                 # worst RTKLIB Q: 1 fix, 2 float, 3 sbas, 4 dgps, 5 single, 6 ppp
gnss_sd_neu_m = [2.5, 2.5, 5.0]  # GNSS sigma of formats without sigmas (umn_mat)
gnss_vel_sd_neu_mps = [0.2, 0.2, 0.4]  # ... of their velocities (m/s)
gnss_sd_scale = 1.0            # sigma used: sqrt((scale * sd)^2 + floor^2) (gnssins tune fits)
gnss_sd_floor_m = 0.0
use_gnss_velocity = false      # also use the GNSS velocities (updates, static test)
# gnss_velocity = "vel.txt"    # or a file: t, vn, ve, vd, sd_n, sd_e, sd_d (m/s)
# imu_timetag = "imu.csv.tag"  # RTKLIB time tag of a text IMU with a tick time column
imu_bridge_max_s = 0.0         # longest IMU gap bridged (s; 0: 5 samples), for quiet gaps
# heading = "heading.txt"      # dual-antenna heading: t, heading (deg), sd (deg)
heading_offset_deg = 0.0       # baseline azimuth minus body heading (deg)
# baro = "baro.txt"            # barometer: t, pressure (Pa) or height (m), sd; layout: [baro]
# reference = "ref.sbet"       # a reference trajectory (CSV, SBET, .nav) to compare with
# events = "events.txt"        # exposure times (text, RTKLIB _events.pos, u-blox .ubx)
# Simulated outages: GNSS withheld in windows (s from the first epoch) score the solution
withhold_gnss_windows_s = []   # e.g. [[300.0, 330.0]]
withhold_gnss_every_s = 0.0    # or every this many seconds (0: off) ...
withhold_gnss_duration_s = 15.0  # ... for this long ...
withhold_gnss_offset_s = 45.0  # ... the first this long after the first epoch

[imu_text]                     # layout of a generic IMU text file (imu_format = "text")
delimiter = {_s(t.delimiter)}                # one character, or "whitespace"
skip_lines = {t.skip_lines}                 # header lines
time_column = {t.time_column}                # columns count from 1
time_scale_s = {_f(t.time_scale_s)}           # seconds per unit of the time column (0.001: ms)
gyro_columns = {list(t.gyro_columns)}
accel_columns = {list(t.accel_columns)}
gyro_unit = {_s(t.gyro_unit)}         # rates rad_per_s, deg_per_s; increments rad, deg
accel_unit = {_s(t.accel_unit)}             # rates mps2, g; increments mps
axes = {_s(t.axes)}                   # sensor x, y, z in the body frame (F/B, R/L, D/U), e.g. "RFU"

[gnss_text]                    # layout of a generic GNSS text file (gnss_format = "text")
delimiter = {_s(g.delimiter)}
skip_lines = {g.skip_lines}
time_column = {g.time_column}
time_scale_s = {_f(g.time_scale_s)}
lat_column = {g.lat_column}
lon_column = {g.lon_column}
height_column = {g.height_column}             # ellipsoidal height (m)
sd_columns = {list(g.sd_columns)}           # sigmas north, east, up (m); [] for sd_neu_m
sd_neu_m = {list(g.sd_neu_m)}      # used when the file has no sigmas
angle_unit = {_s(g.angle_unit)}             # deg or rad

[imu_mounting]                 # the IMU in the vehicle (output attitude: the vehicle's)
# "estimate" for rpy_deg or time_offset_s: gnssins tune finds it (process refuses it)
rpy_deg = {list(d.imu_mounting.rpy())}      # sensor roll, pitch, yaw in the body frame (ZYX)
misalignment_deg = {list(d.imu_mounting.misalignment_deg)}  # measured, on top of rpy_deg
time_offset_s = {_f(d.imu_mounting.offset())}           # added to the IMU time stamps

[imu]                          # error model, {profile} grade
gyro_arw_deg_per_sqrt_h = {_f(i.gyro_arw_deg_per_sqrt_h)}        # angle random walk (or [x, y, z])
accel_vrw_mps_per_sqrt_h = {_f(i.accel_vrw_mps_per_sqrt_h)}      # velocity random walk (or [x,y,z])
gyro_bias_sd_deg_per_h = {_f(i.gyro_bias_sd_deg_per_h)}         # turn-on gyro bias
accel_bias_sd_micro_g = {_f(i.accel_bias_sd_micro_g)}          # turn-on accelerometer bias
gyro_gm_beta_per_s = {_f(i.gyro_gm_beta_per_s)}             # Gauss-Markov: 1 / correlation time
gyro_gm_sigma2_rad2_per_s2 = {_f(i.gyro_gm_sigma2_rad2_per_s2)}     # Gauss-Markov variance
accel_gm_beta_per_s = {_f(i.accel_gm_beta_per_s)}
accel_gm_sigma2_m2_per_s4 = {_f(i.accel_gm_sigma2_m2_per_s4)}
gyro_scale_sd_ppm = {_f(i.gyro_scale_sd_ppm)}              # used with the gyro_scale state block
accel_scale_sd_ppm = {_f(i.accel_scale_sd_ppm)}             # used with the accel_scale state block

[lever_arm]
# IMU centre to antenna phase centre: forward, right, down (m); "estimate" asks
# gnssins tune for it (the lever-arm state block, [filter] states += "lever_arm", also
# estimates it in process, from antenna_m with the sigma antenna_sd_m)
antenna_m = {[float(x) for x in lever_arm_m]}
antenna_sd_m = 0.5

[filter]
states = {list(f.states)!r}    # + "accel_scale", "gyro_scale", "lever_arm"; [] for 9
covariance_interval_s = {_f(f.covariance_interval_s)}
innovation_gate = {_f(f.innovation_gate)}          # refuse above this normalized innovation
max_rejected_run = {f.max_rejected_run}           # then accept one anyway (0: never)
zupt_sd_mps = {_f(f.zupt_sd_mps)}
zupt_interval_s = {_f(f.zupt_interval_s)}
zaru = {str(f.zaru).lower()}
zaru_sd_deg_per_s = {_f(f.zaru_sd_deg_per_s)}
nhc = {str(f.nhc).lower()}                    # ground vehicle: no lateral / vertical body velocity
nhc_lateral_sd_mps = {_f(f.nhc_lateral_sd_mps)}
nhc_vertical_sd_mps = {_f(f.nhc_vertical_sd_mps)}
nhc_interval_s = {_f(f.nhc_interval_s)}
nhc_min_speed_mps = {_f(f.nhc_min_speed_mps)}        # only while faster
nhc_point_m = {list(f.nhc_point_m)}       # IMU to the rear axle's middle (forward, right, down)
nhc_lateral_angle_sd_deg = {_f(f.nhc_lateral_angle_sd_deg)}  # + speed x angle: tyre slip
nhc_vertical_angle_sd_deg = {_f(f.nhc_vertical_angle_sd_deg)} #   and suspension pitch
nhc_slip_deg_per_mps2 = {_f(f.nhc_slip_deg_per_mps2)}     # slip per m/s^2 sideways,
nhc_pitch_deg_per_mps2 = {_f(f.nhc_pitch_deg_per_mps2)}    #   squat per m/s^2 along track
detect_static = {str(f.detect_static).lower()}           # find rest periods from the IMU and GNSS
static_intervals = []          # [[start, end], ...] GPS s, in addition
smooth = {_s(f.smooth)}                # auto, on, off: reverse pass and smoothing
concurrent_passes = {str(f.concurrent_passes).lower()}      # both passes at once (same numbers)
store_memory_mb = {_f(f.store_memory_mb)}        # pass states kept in memory, the rest in TMPDIR

[static_detection]
window_s = {_f(sd.window_s)}
accel_sd_mps2 = {_f(sd.accel_sd_mps2)}
gyro_sd_deg_per_s = {_f(sd.gyro_sd_deg_per_s)}
gravity_tolerance_mps2 = {_f(sd.gravity_tolerance_mps2)}
gnss_speed_mps = {_f(sd.gnss_speed_mps)}
min_duration_s = {_f(sd.min_duration_s)}
margin_s = {_f(sd.margin_s)}
imu_alone_in_gnss_gaps = {str(sd.imu_alone_in_gnss_gaps).lower()}  # cars: outage rests by IMU

[alignment]{_ALIGNMENT_NOTE.get(profile, "")}
# mode: auto, static (gyrocompassing in a rest), in_motion (GNSS course), given
mode = {_s(al.mode)}
# auto: static if gyrocompassing predicts a heading sigma this small (deg)
max_gyrocompass_sd_deg = {_f(al.max_gyrocompass_sd_deg)}
# in motion: heading = course over ground once the track is this fast and straight
# (a track never so fast, a walk: its own best window, noted by process)
motion_min_speed_mps = {_f(al.motion_min_speed_mps)}
motion_window_s = {_f(al.motion_window_s)}
motion_max_course_change_deg = {_f(al.motion_max_course_change_deg)}
# heading minus course (side-slip, crab, mounting), 1 sigma (deg)
motion_heading_sd_deg = {_f(al.motion_heading_sd_deg)}
# attitude_deg = [0.0, 0.0, 0.0] # roll, pitch, heading for mode = "given"
attitude_sd_deg = {list(al.attitude_sd_deg)}
# a known antenna position (surveyed mark) at the first / last IMU epoch: the pass starts
# there; with a start point [input] gnss may be left out (lat, lon deg, ellipsoidal h m)
# start_lat_lon_deg_height_m = [48.2, 16.37, 180.0]
start_sd_neu_m = {list(al.start_sd_neu_m)}
# end_lat_lon_deg_height_m = [48.2, 16.37, 180.0]
end_sd_neu_m = {list(al.end_sd_neu_m)}

[output]
dir = {_s(o.dir)}
decimation = {_s(str(o.decimation))}            # CSV every n-th IMU epoch; "auto": <= 10 Hz
rate_hz = {_f(o.rate_hz)}                  # or a CSV rate (Hz); 0: use decimation
sbet = {str(o.sbet).lower()}                    # trajectory.sbet (every epoch) + .smrmsg
smrmsg_interval_s = {_f(o.smrmsg_interval_s)}
frames = []                    # also "ecef", "utm": trajectory_ecef.csv, trajectory_utm.csv
utm_zone = {o.utm_zone}                   # 0: the zone of the first epoch
kml = {str(o.kml).lower()}                    # trajectory.kml (Google Earth)
report = {str(o.report).lower()}                 # report.html + plots/*.png

# Sensors exported at [input] events in the [export] map frame (gnssins export, too):
# [[sensor]]
# name = "camera"
# kind = "camera"                # camera | scanner | other
# lever_arm_m = [0.0, 0.0, 0.0]  # IMU centre to the sensor, body frame FRD (m)
# boresight_deg = [0.0, 0.0, 0.0]  # roll, pitch, yaw of the sensor in the body (ZYX, deg)
# axes = "photogrammetric"       # camera axes of omega-phi-kappa: photogrammetric | opencv
#
# [export]
# crs = "utm"                    # EPSG:XXXX or a PROJ string; utm: the zone of the flight
# heights = "ellipsoidal"        # or orthometric (geoid: EGM96 unless named)
# geoid = "my_geoid.tif"         # a PROJ geoid grid (file or name)
# gnss_frame = "EPSG:4979"       # the GNSS solution's frame (EPSG:7912: ITRF2014)
# epoch_year = 2026.95           # for time-dependent datum transformations
# formats = ["csv"]              # and "metashape", "pix4d" (cameras)

# The barometer of [input] baro: the file's layout and its error model.
# [baro]
# delimiter = "whitespace"       # or "," (CSV)
# skip_lines = 0
# time_column = 1                # columns count from 1
# time_scale_s = 1.0
# value_column = 2               # pressure or height
# sd_column = 3                  # 0: sd for every epoch
# sd = 0.5                       # in the value's unit
# quantity = "auto"              # auto | pressure | height
# pressure_unit = "Pa"           # Pa | hPa | kPa
# interval_s = 0.5               # least time between two updates (s)
# bias_sd_m = 100.0              # barometric minus ellipsoidal height at the start (m)
# bias_drift_sd_m = 1.0          # its drift: sigma (m) and correlation time (s)
# bias_drift_time_s = 3600.0
""" + _commented(gnss_raw_table("rover.obs", "base.obs"))


def _commented(table: str) -> str:
    """A TOML table with its key lines commented out (its comment lines kept)."""
    return "".join(
        line if not line.strip() or line.startswith("#") else f"# {line}"
        for line in table.splitlines(keepends=True)
    )


def expected(
    profile: str, imu: str, gnss: str, lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> ProcessConfig:
    """The configuration the template stands for."""
    from gnssins.config import InputSection, LeverArmSection

    return ProcessConfig(
        input=InputSection(imu=imu, gnss=gnss),
        imu=IMU_PROFILES[profile],
        lever_arm=LeverArmSection(antenna_m=lever_arm_m),
    )


def write_template(
    path: str | os.PathLike[str],
    profile: str = "navigation",
    imu: str | None = None,
    gnss: str | None = None,
    force: bool = False,
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rover: str | None = None,
    base_station: str | None = None,
) -> Path:
    """Writes the template to ``path`` (refuses to overwrite without ``force``); input paths
    are written relative to the config's folder when they lie below it. With ``rover``
    (raw GNSS observations, and ``base_station``) the GNSS solution comes from a
    ``[gnss_raw]`` table instead of ``gnss``."""
    p = Path(path)
    if p.exists() and not force:
        raise InputError(f"{p}: exists (use --force to overwrite)")
    base = p.resolve().parent

    def rel(x: str | None, default: str) -> str:
        if x is None:
            return default
        q = Path(x).resolve()
        try:
            return q.relative_to(base).as_posix()
        except ValueError:
            return str(q)

    if rover is not None and gnss is not None:
        raise InputError("give --gnss (a solution) or --rover (raw observations), not both")
    text = render(profile, rel(imu, "imu.txt"), rel(gnss, "gnss.pos"), lever_arm_m)
    if rover is not None:
        text = text.replace(f"gnss = {_s(rel(gnss, 'gnss.pos'))}\n", "", 1)
        text = text.replace(
            _commented(gnss_raw_table("rover.obs", "base.obs")),
            gnss_raw_table(rel(rover, ""), rel(base_station, "") if base_station else None),
        )
    parse_config(text, str(p))  # never write what would not load
    with atomic_file(p) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return p


def gnss_raw_table(rover: str, base: str | None) -> str:
    """The commented ``[gnss_raw]`` table of raw GNSS observations."""
    base_line = f"base = {_s(base)}" if base else '# base = "base.obs"'
    mode = "kinematic" if base else "single"
    return f"""
# GNSS from raw observations through RTKLIB (Debian's rtklib) instead of [input] gnss,
# cached in the output folder while files and options are unchanged (gnssins init --rover):
[gnss_raw]
# rover and base: RINEX 2/3, or receiver logs that convbin converts (u-blox .ubx)
rover = {_s(rover)}
{base_line}
nav = []                       # RINEX navigation files; [] finds them beside the rover
base_position = "rinex"        # the base's RINEX header, or "LAT,LON,H" (deg, deg, m)
mode = "{mode}"  # kinematic | static | single (no base)
solution = "combined"          # combined (forward + backward) | forward | backward
elevation_mask_deg = 15.0
systems = "GREC"               # GPS, GLONASS, Galileo, BeiDou (also J, S, I)
options = {{}}                   # any other RTKLIB option, e.g. {{"pos1-frequency" = "l1"}}
# tight: each satellite's pseudorange and Doppler in the filter (RINEX 3; G, R, E, C of
# systems), RTKLIB's positions only align and start it; for mode = "single" and a
# partial sky (docs/configuration.md)
coupling = "loose"             # loose | tight
pseudorange_sd_m = 0.5         # tight: sigmas at the zenith (over sin(el))
range_rate_sd_mps = 0.05
observables = ["pseudorange", "doppler", "carrier_tdcp"]   # tight: what is used
carrier_sd_m = 0.003           # tight: carrier phase sigma at the zenith (over sin(el))
clock = "tcxo"                 # tight: the receiver's oscillator, tcxo | ocxo
range_error_sd_m = [1.0, 1.0, 2.0]  # tight: the codes' error correlated over minutes
range_error_time_s = 300.0     #   (m, north east down; 0: none) and its correlation time (s)
broadcast_error_time_s = 3600.0  # tight: each GLONASS satellite's orbit error a state (s; 0: white)
weighting = "elevation"        # tight: sigmas by elevation, or by C/N0 ("cn0": the S values)
cn0_reference_dbhz = 45.0      #   the C/N0 at which a sigma is its zenith value
"""
