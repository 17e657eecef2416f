"""Products at a sensor: the trajectory moved to a camera or scanner through its
lever arm and boresight (:mod:`gnssins.products.sensor`), in a map frame
(:mod:`gnssins.products.mapframe`), written per event or as a sensor SBET
(:mod:`gnssins.products.export`).

May import: the foundation (``errors``, ``units``, ``config``, ``engine``), ``gnssins.io``
and itself.
"""
