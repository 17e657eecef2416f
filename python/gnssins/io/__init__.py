"""File readers and writers. Readers refuse what they cannot read, naming file and line."""

#: The IMU file formats ``gnssins simulate --imu-format`` writes (here, without numpy, for
#: the command line's choices).
IMU_FORMATS = ("both", "text", "npz")
