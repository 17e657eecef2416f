"""``python -m gnssins``: the command line."""

from gnssins.commands.cli import console

console()
