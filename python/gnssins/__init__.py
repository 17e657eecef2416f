"""gnssins: open GNSS/IMU integration for precise trajectories.

Conventions (docs/conventions.md): frames ``i`` inertial, ``e`` ECEF, ``n`` NED, ``b``
body FRD; a vector in frame ``a`` is ``name_a``; ``c_ab`` maps ``b`` to ``a``. SI units
inside (rad, m, m/s, s); degrees and other units only at the edges, named in the field.

The package, in layers; a module imports only from its own layer and those above it
(``tests/test_imports.py`` walks the graph):

1. the foundation: ``errors``, ``units``, ``config`` (the settings, their bounds, the IMU
   grades), ``engine`` (the distributed engine), and the core ``_core``;
2. ``io``: readers and writers;
3. ``sim`` (the simulator), ``gnss`` (GNSS front ends), ``products`` (at a sensor);
4. ``run``: a run and its verdict;
5. ``tuning``: ``tune`` and ``imu-noise``;
6. ``commands``: the command line.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gnssins.errors import FileFormatError, GnssinsError, InputError
    from gnssins.io.trajectory import Trajectory
    from gnssins.run.nav import mechanize
    from gnssins.sim import SimConfig, SimResult, simulate, write_simulation

__version__ = "0.1.0"

#: The public names and their modules, imported on first use (PEP 562): ``gnssins --help``
#: then starts without numpy, pydantic and the rest.
_LAZY = {
    "FileFormatError": "gnssins.errors",
    "GnssinsError": "gnssins.errors",
    "InputError": "gnssins.errors",
    "SimConfig": "gnssins.sim",
    "SimResult": "gnssins.sim",
    "Trajectory": "gnssins.io.trajectory",
    "mechanize": "gnssins.run.nav",
    "simulate": "gnssins.sim",
    "write_simulation": "gnssins.sim",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gnssins' has no attribute {name!r}")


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
