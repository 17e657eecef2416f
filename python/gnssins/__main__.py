"""``python -m gnssins``: the command line."""

from gnssins.cli import console

console()
