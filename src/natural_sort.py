"""The natural order of file names: ``frame_9`` before ``frame_10``, case ignored.

One key for every listing the toolkit sorts (a flight's frames, predict's inputs), so the same
folder comes out in the same order wherever it is read.
"""
from __future__ import annotations

import re

__all__ = ["natural_key"]

_DIGITS = re.compile(r"(\d+)")


def natural_key(name: str) -> list[int | str]:
    """``name`` as alternating text and numbers (``"IMG_10.png"`` -> ``["img_", 10, ".png"]``).

    The split always starts with a text part, so two keys compare text with text and numbers
    with numbers; the parts are told apart by position, not ``str.isdigit`` (which ``"²"``
    passes but ``int`` refuses).
    """
    return [int(t) if i % 2 else t.lower() for i, t in enumerate(_DIGITS.split(name))]
