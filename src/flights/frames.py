"""Decoding a flight's frames: an unreadable one is named and skipped, never fatal."""
from __future__ import annotations

import numpy as np

from windowcount.flights.record import Flight
from windowcount.flights.warnings_log import record_warning
from windowcount.image_io import decode_rgb

__all__ = ["read_frame", "load_frame"]


def read_frame(flight: Flight, i: int) -> tuple[np.ndarray | None, str | None]:
    """Frame ``i`` as HxWx3 uint8 RGB and None, or None and the warning naming the file and why it
    is unreadable, not emitted (a decoding thread leaves recording it to its caller)."""
    p = flight.image_dir / flight.images[i]
    try:
        return decode_rgb(p), None
    except OSError as e:  # names the file and why: over the pixel limit, truncated, undecodable
        msg = str(e) if str(p) in str(e) else f"{p}: unreadable image ({e})"
        return None, f"{msg}; frame skipped"


def load_frame(flight: Flight, i: int) -> np.ndarray | None:
    """Frame ``i`` as HxWx3 uint8 RGB, or None (with a warning naming it) when unreadable."""
    img, msg = read_frame(flight, i)
    if msg is not None:
        record_warning(flight.warnings, msg)
    return img
