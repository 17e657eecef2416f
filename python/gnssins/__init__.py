"""gnssins: open GNSS/IMU integration for precise trajectories.

Conventions (docs/conventions.md): frames ``i`` inertial, ``e`` ECEF, ``n`` NED, ``b``
body FRD; a vector in frame ``a`` is ``name_a``; ``c_ab`` maps ``b`` to ``a``. SI units
inside (rad, m, m/s, s); degrees and other units only at the edges, named in the field.
"""

from gnssins.errors import FileFormatError, GnssinsError, InputError
from gnssins.io.trajectory import Trajectory
from gnssins.nav import mechanize
from gnssins.sim import SimConfig, SimResult, simulate, write_simulation

__version__ = "0.1.0"

__all__ = [
    "FileFormatError",
    "GnssinsError",
    "InputError",
    "SimConfig",
    "SimResult",
    "Trajectory",
    "__version__",
    "mechanize",
    "simulate",
    "write_simulation",
]
