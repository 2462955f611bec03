"""A task's output folder (predict, evaluate, count): checked for writing before any work, and
cleared of the files the task owns from an earlier run there.

Why both happen first: an unwritable folder found after an hour of inference wastes the hour,
and a rerun that fails half-way must not leave the earlier run's results looking like its own.
Only the files a task names as its own are removed; anything else in the folder stays.

    removed = prepare_output_folder("predict", out_dir, ("predictions.json", ...), log=log)
"""
from __future__ import annotations

import contextlib
import errno
import logging
import os
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

__all__ = ["check_writable", "remove_owned", "describe_removed", "prepare_output_folder", "staged_output", "owned_files", "LOCK_NAME"]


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


def owned_files(out_dir: Path, names: Iterable[str] = (), patterns: Iterable[str] = (), *,
                keep: Iterable[str | Path] = ()) -> list[tuple[Path, Path]]:
    """The files of ``out_dir`` a task owns (``names``, relative paths, and the glob ``patterns``),
    each once, as ``(path, real path of the entry itself)``: never a path leaving ``out_dir``
    (``..``, absolute, or through a link to elsewhere), a folder, or a path in ``keep``."""
    root = out_dir.resolve()
    kept = {Path(k).resolve() for k in keep}
    candidates = [out_dir / n for n in names if not Path(n).is_absolute() and ".." not in Path(n).parts]
    for pat in patterns:
        candidates += sorted(out_dir.glob(pat))
    out = []
    for p in dict.fromkeys(candidates):  # a name also matched by a pattern: once
        if not (p.is_symlink() or p.is_file()):
            continue
        real = p.parent.resolve() / p.name  # the link itself, not its target, is what is owned
        if real.is_relative_to(root) and real not in kept and p.resolve() not in kept:
            out.append((p, real))
    return out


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
    removed: list[str] = []
    emptied: set[Path] = set()
    for p, real in owned_files(out_dir, names, patterns, keep=keep):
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


# ----------------------------------------------------------------------------- a run staged, then swapped in
LOCK_NAME = ".windowcount.lock"  # the run writing into the folder: "pid task start-time"
_STAGING = ".run-"  # OUT/.run-PID/: a run's files until it has succeeded
_ASIDE = ".previous-"  # OUT/.previous-PID/: the earlier run's files while the new ones move in


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _take_lock(task: str, out_dir: Path) -> Path:
    """``OUT/.windowcount.lock`` created for this run, or ``SystemExit`` naming the live run that
    holds it (a lock whose process is gone is taken over)."""
    import time

    lock = out_dir / LOCK_NAME
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid_text, holder, *_ = (lock.read_text().split() + ["?", "?"])[:3]
                pid = int(pid_text)
            except (OSError, ValueError):
                pid, holder = -1, "?"
            if pid > 0 and pid != os.getpid() and _pid_alive(pid):
                raise SystemExit(f"{task}: output_dir {out_dir} is in use by another run ({holder}, pid {pid}); wait for it "
                                 f"to end or give another output_dir (two runs into one folder would mix their files)")
            lock.unlink(missing_ok=True)  # a run that was killed: its lock is stale
            continue
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()} {task} {time.strftime('%Y-%m-%dT%H:%M:%S')}\n")
        return lock
    raise SystemExit(f"{task}: cannot take the lock {lock} of output_dir {out_dir}")


def _move_tree(src: Path, dst: Path) -> list[Path]:
    """Every file under ``src`` renamed to the same place under ``dst`` (folders made); returns
    the destinations."""
    moved = []
    for p in sorted(q for q in src.rglob("*") if q.is_file() or q.is_symlink()):
        target = dst / p.relative_to(src)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(p, target)
        moved.append(target)
    return moved


@contextlib.contextmanager
def staged_output(task: str, out_dir: str | Path, names: Iterable[str] = (), patterns: Iterable[str] = (), *,
                  folders: Iterable[str] = (), keep: Iterable[str | Path] = (),
                  log: logging.Logger | None = None) -> Iterator[Path]:
    """A run's output folder kept whole: yields a staging folder (``OUT/.run-PID/``) the run
    writes into; when the run ends well, the earlier run's files (``names`` and ``patterns``, as
    :func:`remove_owned`) are replaced by the new ones, else ``OUT`` is left untouched (a failed,
    interrupted or killed run never removes a good earlier result, and never leaves half of its
    own). One run at a time: ``OUT/.windowcount.lock`` names the run; a second is refused while
    the first lives. Staging folders of killed runs are removed at the next run; ``keep``: files
    never set aside (this run's own inputs, when they sit in ``OUT`` under an owned name). The
    folder is checked for writing first (``SystemExit`` as :func:`prepare_output_folder`)."""
    import shutil

    names, patterns = list(names), list(patterns)
    out_dir = Path(out_dir)
    try:
        check_writable(out_dir, folders=folders, files=[n for n in names if "/" not in n])
    except OSError as e:
        raise SystemExit(f"{task}: output_dir {out_dir} is not writable ({e.strerror or e}); give output_dir=DIR "
                         "a folder you can write") from None
    lock = _take_lock(task, out_dir)
    try:
        for stray in [*out_dir.glob(_STAGING + "*"), *out_dir.glob(_ASIDE + "*")]:
            pid = stray.name.rsplit("-", 1)[-1]
            if stray.is_dir() and (not pid.isdigit() or not _pid_alive(int(pid)) or int(pid) == os.getpid()):
                if stray.name.startswith(_ASIDE):  # a swap killed half-way: the earlier files go back first
                    _move_tree(stray, out_dir)
                shutil.rmtree(stray, ignore_errors=True)
        stage = out_dir / f"{_STAGING}{os.getpid()}"
        stage.mkdir()
        try:
            yield stage
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        aside = out_dir / f"{_ASIDE}{os.getpid()}"
        old = [p for p, _ in owned_files(out_dir, names, patterns, keep=keep)]
        for p in old:  # the earlier run's files out of the way, then this run's in
            target = aside / p.relative_to(out_dir)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(p, target)
        _move_tree(stage, out_dir)
        shutil.rmtree(stage, ignore_errors=True)
        shutil.rmtree(aside, ignore_errors=True)
        for d in sorted({p.parent for p in old if p.parent != out_dir}, key=lambda q: len(q.parts), reverse=True):
            try:
                d.rmdir()  # a folder only the earlier run's files were in (e.g. report/ of a run now without it)
            except OSError:
                pass
        if old:
            (log or logging.getLogger(task)).info("%s: replaced %s of an earlier run", out_dir,
                                                  describe_removed(p.relative_to(out_dir).as_posix() for p in old))
    finally:
        lock.unlink(missing_ok=True)
