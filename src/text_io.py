"""Reading the small text files the toolkit parses (telemetry, logs, labels, CSVs): UTF-8 with an
optional BOM (as Excel and Notepad write it), a size cap, and errors that name the file and line.

The cap matters because a path such as ``/dev/zero``, a FIFO or a mistaken multi-GB file would
otherwise be read until memory runs out: at most ``max_bytes + 1`` bytes are ever read.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

# Telemetry of a 2,000-frame flight is well under 1 MB; 64 MB leaves room for long raw logs.
MAX_TEXT_BYTES = 64 * 1024 * 1024
_BOM = b"\xef\xbb\xbf"
_DEFAULT_CAP = -1  # max_bytes default: MAX_TEXT_BYTES as it is at call time (tests lower it)


class TextFileError(ValueError):
    """A text file that cannot be read as UTF-8 text within the size cap (names the file)."""


def read_text(path: str | Path, *, expected: str, max_bytes: int | None = _DEFAULT_CAP,
              error: type[ValueError] = TextFileError) -> str:
    """The text of ``path`` (UTF-8, a leading BOM dropped, line ends as in the file).

    ``expected``: the file's form, for the messages. ``error`` (a ValueError subclass) is raised
    naming the file: over ``max_bytes`` (default :data:`MAX_TEXT_BYTES`; None: no cap), or not
    UTF-8 (with the line and byte offset). A missing file raises FileNotFoundError naming it.
    """
    path = Path(path)
    if max_bytes == _DEFAULT_CAP:
        max_bytes = MAX_TEXT_BYTES
    try:  # a FIFO or a device would be waited on or read forever: only regular files
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file not found; expected {expected}") from None
    except OSError as e:  # a symlink loop, no permission on a folder above it
        raise error(f"{path}: cannot be read ({e.strerror or e}); expected a file with {expected}") from None
    if stat.S_ISDIR(mode):
        raise error(f"{path}: is a folder; expected a file with {expected}")
    if not stat.S_ISREG(mode):
        raise error(f"{path}: is not a regular file (a FIFO, socket or device); expected a file with {expected}")
    try:
        with open(path, "rb") as f:
            data = f.read() if max_bytes is None else f.read(max_bytes + 1)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file not found; expected {expected}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder; expected a file with {expected}") from None
    except PermissionError:
        raise error(f"{path}: no permission to read it; expected a file with {expected}") from None
    if max_bytes is not None and len(data) > max_bytes:
        size = f"{max_bytes // (1024 * 1024)} MB" if max_bytes >= 1024 * 1024 else f"{max_bytes} bytes"
        raise error(f"{path}: larger than {size} (read stopped there); expected a text file with {expected}")
    start = len(_BOM) if data.startswith(_BOM) else 0
    try:
        return data[start:].decode("utf-8")
    except UnicodeDecodeError as e:
        at = start + e.start
        line = data.count(b"\n", 0, at) + 1
        raise error(f"{path}: line {line}: not UTF-8 text at byte {at} ({data[at:at + 1]!r}); "
                    f"expected {expected}") from None
