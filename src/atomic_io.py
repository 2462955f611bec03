"""Atomic file writes: a temp file beside the target, then ``os.replace``, so a reader never sees
a half-written file and a failed write leaves the old one (and no temp file) behind.

The final file has the mode of a plain ``open(path, "w")``: 0o666 less the umask (0644 under
the usual umask 022), not the 0600 of ``tempfile.mkstemp``.
"""
from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path
from typing import Callable

_NEW_FILE_MODE = 0o666  # the kernel takes the umask off, as for open(path, "w")


def _create_temp_beside(path: Path) -> tuple[Path, int]:
    """A new empty file ``.NAME.RANDOM.tmpSUFFIX`` in ``path``'s folder, and its mode. It keeps
    ``path``'s suffix last so that writers choosing a format by extension (cv2.imwrite) see it."""
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp{path.suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _NEW_FILE_MODE)
        except FileExistsError:
            continue
        try:
            return tmp, stat.S_IMODE(os.fstat(fd).st_mode)
        finally:
            os.close(fd)
    raise FileExistsError(f"{path.parent}: no free temporary name for {path.name}")


def atomic_write_with(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Let ``write(tmp_path)`` write the file (for libraries that only write to a path, such as
    safetensors' ``save_file``), then move it onto ``path``. Returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, mode = _create_temp_beside(path)
    try:
        write(tmp)
        # safetensors replaces the file by its own 0600 temp file: give back the plain mode
        if stat.S_IMODE(os.stat(tmp).st_mode) != mode:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    return atomic_write_with(path, write)


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))
