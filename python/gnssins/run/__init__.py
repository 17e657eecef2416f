"""A run and its verdict: the recording read through the input registry
(:mod:`~gnssins.run.inputs`), the passes (:mod:`~gnssins.run.process`), what they
produced (:mod:`~gnssins.run.result`), the checks (:mod:`~gnssins.run.quality`,
:mod:`~gnssins.run.kinematics`, :mod:`~gnssins.run.withhold`), the comparison with a
reference (:mod:`~gnssins.run.compare`) and the report (:mod:`~gnssins.run.report`).

May import: the foundation (``errors``, ``units``, ``config``, ``engine``), ``gnssins.io``,
``gnssins.sim``, ``gnssins.gnss``, ``gnssins.products`` and itself.
"""
