"""A task's output folder (predict, evaluate, count): checked for writing before any work, and
cleared of the files the task owns from an earlier run there.

Why both happen first: an unwritable folder found after an hour of inference wastes the hour,
and a rerun that fails half-way must not leave the earlier run's results looking like its own.
Only the files a task names as its own are removed; anything else in the folder stays.

    removed = prepare_output_folder("predict", out_dir, ("predictions.json", ...), log=log)
"""
from __future__ import annotations

import errno
import logging
import os
import tempfile
from pathlib import Path
from typing import Iterable

__all__ = ["check_writable", "remove_owned", "describe_removed", "prepare_output_folder"]


def _not_a_folder(p: Path) -> NotADirectoryError:
    return NotADirectoryError(errno.ENOTDIR, f"{p} is a file, not a folder", str(p))


def check_writable(out_dir: str | Path, *, folders: Iterable[str] = (), files: Iterable[str] = ()) -> Path:
    """Make ``out_dir`` and check a file can be created in it; returns it as a Path.

    ``folders``: subfolders the task writes into (an existing one must be a writable folder);
    ``files``: the names it writes (none may be a folder). Raises OSError whose ``strerror``
    says what is in the way: a file where a folder goes, no permission, a read-only disk."""
    out_dir = Path(out_dir)
    for p in (out_dir, *out_dir.parents):  # the first that exists must be a folder
        if p.exists():
            if not p.is_dir():
                raise _not_a_folder(p)
            break
    out_dir.mkdir(parents=True, exist_ok=True)
    _probe(out_dir)
    for sub in folders:
        p = out_dir / sub
        if p.exists() and not p.is_dir():
            raise _not_a_folder(p)
        if p.is_dir():
            _probe(p)
    for name in files:
        if (out_dir / name).is_dir():
            raise IsADirectoryError(errno.EISDIR, f"{out_dir / name} is a folder where the file {name} is written",
                                    str(out_dir / name))
    return out_dir


def _probe(folder: Path) -> None:
    # create a file rather than ask os.access: that says yes to root on a read-only mount
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-test-")
    except PermissionError:
        raise PermissionError(errno.EACCES, f"no permission to create files in {folder}", str(folder)) from None
    os.close(fd)
    os.unlink(probe)


def remove_owned(out_dir: str | Path, names: Iterable[str] = (), patterns: Iterable[str] = (), *,
                 keep: Iterable[str | Path] = ()) -> list[str]:
    """Remove the files ``names`` (paths relative to ``out_dir``) and those matching the glob
    ``patterns`` (e.g. ``predictions_*.json``, ``worst/[0-9][0-9]_*.png``); returns the removed
    paths, relative, "/"-separated, in order. Folders those removals leave empty go too.

    Never removed: a path leaving ``out_dir`` (``..``, absolute, or through a link to elsewhere),
    a folder, a path in ``keep`` (e.g. this run's own inputs). Raises OSError naming a file
    that cannot be removed."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return []
    root = out_dir.resolve()
    kept = {Path(k).resolve() for k in keep}
    candidates = [out_dir / n for n in names if not Path(n).is_absolute() and ".." not in Path(n).parts]
    for pat in patterns:
        candidates += sorted(out_dir.glob(pat))
    removed: list[str] = []
    emptied: set[Path] = set()
    for p in dict.fromkeys(candidates):  # a name also matched by a pattern: once
        if not (p.is_symlink() or p.is_file()):
            continue
        real = p.parent.resolve() / p.name  # the link itself, not its target, is what goes
        if not real.is_relative_to(root) or real in kept or p.resolve() in kept:
            continue
        try:
            p.unlink()
        except OSError as e:
            raise OSError(e.errno, f"cannot remove {p}, a file of an earlier run ({e.strerror})", str(p)) from None
        removed.append(real.relative_to(root).as_posix())
        emptied.update(q for q in real.parents if q.is_relative_to(root) and q != root)
    for d in sorted(emptied, key=lambda q: len(q.parts), reverse=True):  # deepest first
        try:
            d.rmdir()  # only succeeds when empty
        except OSError:
            pass
    return removed


def describe_removed(removed: Iterable[str]) -> str:
    """``predict.json, detections.csv and 812 files under images/``: top-level files by name,
    those in subfolders counted per subfolder."""
    top, under = [], {}
    for r in removed:
        head, _, rest = r.partition("/")
        if rest:
            under[head] = under.get(head, 0) + 1
        else:
            top.append(r)
    parts = top + [f"{n} file{'s' if n != 1 else ''} under {d}/" for d, n in under.items()]
    if len(parts) <= 1:
        return parts[0] if parts else "nothing"
    return ", ".join(parts[:-1]) + " and " + parts[-1]


def prepare_output_folder(task: str, out_dir: str | Path, names: Iterable[str] = (), patterns: Iterable[str] = (), *,
                          folders: Iterable[str] = (), keep: Iterable[str | Path] = (),
                          log: logging.Logger | None = None) -> list[str]:
    """:func:`check_writable` then :func:`remove_owned`, before a task's work; a folder that
    cannot be written or cleared stops with ``SystemExit("TASK: output_dir DIR is not writable
    (why); ...")``. The removed files are logged (INFO) and returned."""
    names = list(names)
    try:
        check_writable(out_dir, folders=folders, files=[n for n in names if "/" not in n])
        removed = remove_owned(out_dir, names, patterns, keep=keep)
    except OSError as e:
        raise SystemExit(f"{task}: output_dir {out_dir} is not writable ({e.strerror or e}); give output_dir=DIR "
                         "a folder you can write") from None
    if removed:
        (log or logging.getLogger(task)).info("%s: removed %s of an earlier run, so none passes for this run's",
                                              out_dir, describe_removed(removed))
    return removed
