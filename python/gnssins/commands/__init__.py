"""The command line (:mod:`~gnssins.commands.cli`) and the commands that are more than
a call into a lower package: ``demo``, ``init``, ``batch`` and ``montecarlo``.

May import: any package of gnssins. Nothing below imports from here.
"""
