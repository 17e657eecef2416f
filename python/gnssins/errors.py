"""The exceptions of gnssins, in one place.

``GnssinsError`` is the base of everything gnssins raises on purpose; ``InputError``
(also a ``ValueError``-like user mistake) covers bad arrays, parameters and files. Both
are defined by the compiled core so that its typed errors arrive as these classes.
"""

from gnssins._core import GnssinsError, InputError, InternalError


class FileFormatError(InputError):
    """A file that cannot be read: names the file and, where known, the line."""

    def __init__(self, path: object, message: str, line: int | None = None) -> None:
        where = f"{path}" if line is None else f"{path}, line {line}"
        super().__init__(f"{where}: {message}")
        self.path = path
        self.line = line


#: Exit status of a run that wrote its products but whose verdict is "failed".
EXIT_FAILED = 3


class FailedVerdictError(GnssinsError):
    """A run that wrote its products but whose verdict is "failed" (its own exit
    status, :data:`EXIT_FAILED`)."""


__all__ = [
    "EXIT_FAILED",
    "FailedVerdictError",
    "FileFormatError",
    "GnssinsError",
    "InputError",
    "InternalError",
]
