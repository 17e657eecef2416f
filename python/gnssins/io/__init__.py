"""Readers and writers of files. Readers refuse what they cannot read, naming the file
and the line.

May import: ``gnssins.errors``, ``gnssins.units``, the core (``gnssins._core``) and
itself.
"""

#: The IMU file formats ``gnssins simulate --imu-format`` writes (here, without numpy, for
#: the command line's choices).
IMU_FORMATS = ("both", "text", "npz", "logger")
