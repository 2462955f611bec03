"""Tello telemetry: the ``myfile.txt`` frame log of the Bakul flights, and raw SDK state strings.

Line format of ``myfile.txt`` (one frame per line)::

    ImgName: bakul3_001_000100.png , {'pitch': 1, 'roll': 1, 'yaw': 128, ..., 'h': 100, ...}

The dict is parsed with ``ast.literal_eval`` (never ``eval``) and must hold numbers only.
Raw Tello SDK state strings look like ``pitch:1;roll:0;yaw:128;...;h:120;...;agz:-981.00;``.
Reading and writing live in this one module so the two formats cannot drift.
"""
from __future__ import annotations

import ast
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

from windowcount.atomic_io import atomic_write_text
from windowcount.text_io import read_text

_LINE = re.compile(r"^\s*ImgName:\s*(?P<image>\S.*?)\s*,\s*(?P<state>\{.*\})\s*$")
EXPECTED_LINE = "ImgName: <file> , {'pitch': 1, 'roll': 0, 'yaw': 128, ..., 'h': 100, ...}"
# keys the Tello SDK writes as integers; everything else is written as a float
TELLO_INT_KEYS = ("pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h", "bat", "time")
TELLO_FLOAT_KEYS = ("baro", "agx", "agy", "agz")
TOF_OUT_OF_RANGE_CM = 6553


@dataclass(frozen=True)
class TelloFrame:
    image: str
    state: dict[str, float]
    line_no: int


class TelloLogError(ValueError):
    pass


def parse_state_dict(text: str, where: str = "<string>") -> dict[str, float]:
    """Parse the ``{'pitch': 1, ...}`` part of a log line into a dict of floats."""
    try:
        value = ast.literal_eval(text)
    # TypeError: an unhashable key ({[1]: 2}); ValueError also: an int of over 4300 digits;
    # MemoryError / RecursionError: nesting past the parser's limits
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError) as exc:
        raise TelloLogError(f"{where}: state is not a Python dict literal ({type(exc).__name__}: {str(exc)[:80]}); "
                            f"expected {EXPECTED_LINE}") from None
    if not isinstance(value, dict):
        raise TelloLogError(f"{where}: state is a {type(value).__name__}, expected a dict; {EXPECTED_LINE}")
    out: dict[str, float] = {}
    for k, v in value.items():
        if not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TelloLogError(f"{where}: entry {k!r:.40}: {v!r:.40} is not a number; expected {EXPECTED_LINE}")
        try:
            out[k] = float(v)
        except OverflowError:  # an integer beyond float range
            raise TelloLogError(f"{where}: entry {k!r:.40}: {str(v)[:20]}... is too large a number; "
                                f"expected {EXPECTED_LINE}") from None
    return out


def parse_log_line(line: str, where: str = "<string>") -> tuple[str, dict[str, float]]:
    m = _LINE.match(line)
    if not m:
        raise TelloLogError(f"{where}: cannot parse {line.strip()[:80]!r}; expected {EXPECTED_LINE}")
    return m.group("image"), parse_state_dict(m.group("state"), where)


def read_tello_log(path: str | Path) -> list[TelloFrame]:
    """Read a ``myfile.txt`` frame log; blank lines are skipped, anything else malformed raises
    an error naming the file and line."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"Tello log not found: {path}")
    # size-capped (a FIFO or /dev/zero is refused, not read forever), UTF-8 with an optional BOM
    text = read_text(path, expected=f"one line per frame: {EXPECTED_LINE}", error=TelloLogError)
    frames = []
    for i, line in enumerate(io.StringIO(text, newline=None), start=1):  # universal newlines, as open() reads
        if not line.strip():
            continue
        image, state = parse_log_line(line, f"{path}:{i}")
        frames.append(TelloFrame(image, state, i))
    return frames


def parse_raw_state(text: str, where: str = "<string>") -> dict[str, float]:
    """Parse a raw SDK state string ``pitch:1;roll:0;...;`` into a dict of floats."""
    out: dict[str, float] = {}
    for item in text.strip().strip(";").split(";"):
        if not item.strip():
            continue
        key, sep, val = item.partition(":")
        try:
            if not sep:
                raise ValueError
            out[key.strip()] = float(val)
        except ValueError:
            raise TelloLogError(f"{where}: bad field {item!r}; expected key:value pairs like 'pitch:1;h:120;'") from None
    if not out:
        raise TelloLogError(f"{where}: empty state string; expected key:value pairs like 'pitch:1;h:120;'")
    return out


def format_state(state: dict[str, float]) -> str:
    """The dict part of a log line as the Tello recorder printed it (ints stay ints)."""
    parts = []
    for k, v in state.items():
        if k in TELLO_INT_KEYS:
            parts.append(f"'{k}': {int(round(v))}")
        else:
            parts.append(f"'{k}': {float(v)!r}" if math.isfinite(v) else f"'{k}': 0.0")
    return "{" + ", ".join(parts) + "}"


def format_log_line(image: str, state: dict[str, float]) -> str:
    return f"ImgName: {image} , {format_state(state)}"


def write_tello_log(path: str | Path, frames: list[tuple[str, dict[str, float]]]) -> None:
    """Write a ``myfile.txt`` atomically."""
    atomic_write_text(path, "".join(format_log_line(img, st) + "\n" for img, st in frames))
