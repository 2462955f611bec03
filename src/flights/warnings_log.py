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


def record_warning(notes: list[str], msg: str) -> None:
    """Append ``msg`` to ``notes`` (e.g. ``flight.warnings``) and emit it as a FlightWarning.

    The warning is attributed to the caller of the function that records it (stacklevel 3):
    that is the code which asked for the flight, not the reader's internals.
    """
    notes.append(msg)
    warnings.warn(msg, FlightWarning, stacklevel=3)
