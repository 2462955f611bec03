"""The one way a flight reader (or the count) records a problem it goes on with.

A warning is both kept (the list ends up in ``count.json``, so a run's report names every frame
or reading that was skipped or repaired) and emitted as a :class:`FlightWarning` (so a library
caller or a test sees it as it happens).
"""
from __future__ import annotations

import warnings

__all__ = ["FlightWarning", "record_warning"]


class FlightWarning(UserWarning):
    """A frame or reading was skipped or repaired while reading a flight (always named)."""


def record_warning(notes: list[str], msg: str, *, stacklevel: int = 3) -> None:
    """Append ``msg`` to ``notes`` (e.g. ``flight.warnings``) and emit it as a FlightWarning.

    ``stacklevel`` as :func:`warnings.warn` counts it from here: the default 3 attributes the
    warning to the caller of the function recording it, i.e. the code that asked for the flight,
    not the reader's internals; a step one call further down passes 4.
    """
    notes.append(msg)
    warnings.warn(msg, FlightWarning, stacklevel=stacklevel)
