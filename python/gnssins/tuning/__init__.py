"""Tuning a configuration from the recording: ``gnssins tune``
(:mod:`~gnssins.tuning.tune`, its report :mod:`~gnssins.tuning.report`) and the IMU
noise from a static record, ``gnssins imu-noise`` (:mod:`~gnssins.tuning.noise`).

May import: everything below the commands (the foundation, ``io``, ``sim``, ``gnss``,
``products``, ``run``) and itself.
"""
