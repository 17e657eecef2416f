"""Unit conversions at the edges (config, files, reports), defined once.

Inside the core everything is SI (rad, m, m/s, s). A non-SI quantity carries its unit
in its name (``gyro_bias_sd_deg_per_h``) and is converted here, with these constants.
"""

import math

#: Radians per degree.
DEG: float = math.pi / 180.0
#: Radians per milligon (1 gon = pi / 200 rad).
MGON: float = math.pi / 200_000.0
#: Seconds per hour.
HOUR_S: float = 3600.0
#: Standard gravity (m/s^2), BIPM SI Brochure 9th ed.; defines the unit "g" of sensor specs.
STANDARD_GRAVITY: float = 9.806_65
#: One micro-g in m/s^2.
MICRO_G: float = 1e-6 * STANDARD_GRAVITY
#: One degree per hour in rad/s.
DEG_PER_H: float = DEG / HOUR_S
#: One degree per square-root hour (angle random walk) in rad/sqrt(s).
DEG_PER_SQRT_H: float = DEG / math.sqrt(HOUR_S)
#: One metre per second per square-root hour (velocity random walk) in m/s/sqrt(s).
MPS_PER_SQRT_H: float = 1.0 / math.sqrt(HOUR_S)
#: One part per million.
PPM: float = 1e-6
#: GPS seconds per week.
WEEK_S: float = 604_800.0
