"""What a frame's file name says: its height (``bakul3_002_00090.png``: 90 cm) and so the flight order."""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from windowcount.flights import validation
from windowcount.natural_sort import natural_key

__all__ = ["height_suffix", "names_carry_heights", "flight_order"]

# a height suffix is a number of its own at the end of the stem (``_00090``), not the end of a word (``IMG_A1``)
_SUFFIX = re.compile(r"(?:^|[_\-. ])(\d+)$")


def height_suffix(name: str) -> int | None:
    """The numeric suffix of a file stem (``bakul3_002_00090.png`` -> 90), None without one
    (``IMG_A1.jpg``: the digit ends a word, it is no height)."""
    m = _SUFFIX.search(Path(name).stem)
    return int(m.group(1)) if m else None


def names_carry_heights(names: Sequence[str]) -> bool:
    """Every name ends in a height in cm (Bakul: ``_00090``), and the suffixes are not frame
    counters (``DJI_0001``, ``DJI_0002``, ...)."""
    suffixes = [height_suffix(n) for n in names]
    return all(s is not None for s in suffixes) and not validation.looks_like_frame_numbers(suffixes)


def flight_order(names: Sequence[str], time_s: np.ndarray) -> list[int]:
    """The indices of ``names`` in flight order: by height suffix, then time, then name when every
    name has a suffix; else by time when every frame has one; else by name (natural order)."""
    suffixes = [height_suffix(n) for n in names]
    t = time_s
    if all(s is not None for s in suffixes):
        return sorted(range(len(names)), key=lambda i: (suffixes[i], t[i] if np.isfinite(t[i]) else math.inf, natural_key(names[i])))
    if np.isfinite(t).all():
        return list(np.argsort(t, kind="stable"))
    return sorted(range(len(names)), key=lambda i: natural_key(names[i]))
