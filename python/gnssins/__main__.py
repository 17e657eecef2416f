"""``python -m gnssins``: the command line."""

import sys

from gnssins.cli import main

sys.exit(main())
