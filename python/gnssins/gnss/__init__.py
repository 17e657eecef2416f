"""GNSS front ends: raw observations (RINEX, u-blox) to the position solution that
a run takes, through RTKLIB (:mod:`gnssins.gnss.raw`).

May import: the foundation (``errors``, ``units``, ``config``, ``engine``), ``gnssins.io``
and itself.
"""
