"""The core's aiding sources by name, as the innovation table numbers them."""

from __future__ import annotations

from gnssins import _core

#: The core's aiding sources by name: the kind number of a row of the innovation table
#: is its index here (the core's registration order).
MEASUREMENT_KINDS: tuple[str, ...] = tuple(_core.measurement_names())


#: The satellites' measurements of tight coupling, per satellite in the innovation table
#: (its label in column 12; columns 13 and 14 its exact log-likelihood terms).
RANGE_KINDS: tuple[str, ...] = ("gnss_pseudorange", "gnss_range_rate", "gnss_carrier_delta")


def kind_code(name: str) -> int:
    """The kind number of the measurement source `name` in the innovation table."""
    return MEASUREMENT_KINDS.index(name)
