from gnssins._core import *  # noqa
