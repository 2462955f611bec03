"""``windowcount TASK key=value ...``: one installed command for every task.

Each task takes the Hydra overrides of its config (``conf/<task>.yaml``) exactly as the
checkout's scripts do (``python count.py ...`` == ``windowcount count ...``), multirun
(``-m``) included. ``windowcount TASK --help`` prints what that task uses, with examples
(``conf/hydra/help/<task>.yaml``); ``--hydra-help`` Hydra's own options. A bare path is read as
the task's input: ``windowcount count DIR`` is ``windowcount count sequence=DIR``.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from collections.abc import Sequence

# task -> one-line summary (the full help lives with each task's config)
SUMMARY = {
    "train": "train the window detector (Lightning; sweeps with -m)",
    "evaluate": "Tables I and II (AP, P, R per building; accuracy before/after post-processing), COCO AP",
    "calibrate": "choose the score threshold (best F1) on a labelled val split, per source and pooled; AP50, P/R/F1",
    "count": "count windows and storeys of one UAV flight folder",
    "predict": "detect windows in an image, a folder, a glob or a video; annotated images + COCO JSON + CSV",
    "synthesize": "render synthetic UAV flights with exact ground truth",
    "export": "write a checkpoint as a shippable model file (format=safetensors|onnx)",
    "stats": "one JSON line of dataset statistics",
    "show": "a contact sheet of a dataset's images and windows",
}
# tasks whose main input a bare path stands for
POSITIONAL = {"count": "sequence", "predict": "source", "evaluate": "ckpt", "calibrate": "ckpt", "export": "ckpt"}


def usage() -> str:
    rows = "\n".join(f"  {t:<11} {s}" for t, s in SUMMARY.items())
    return ("usage: windowcount TASK [key=value ...] [-m] [--help]\n\ntasks:\n" + rows +
            "\n\nwindowcount TASK --help lists the keys a task uses, with examples.\n")


def quote_value(text: str) -> str:
    """A path as one Hydra override value: quoted, so globs (``[ab]*.jpg``), commas and brackets
    stay part of the path."""
    return "'" + text.replace("'", "\\'") + "'"


# Hydra flags followed by a value (that value is no input path)
_VALUE_FLAGS = {"--cfg", "-c", "--package", "-p", "--info", "-i", "--config-path", "-cp", "--config-name", "-cn",
                "--config-dir", "-cd", "--experimental-rerun"}


def bare_paths(args: Sequence[str]) -> list[int]:
    """The positions in ``args`` of bare paths: not an override (``k=v``, ``~k``, ``+k=v``), a
    flag, or a flag's value."""
    out = []
    for i, a in enumerate(args):
        after_flag = i > 0 and args[i - 1] in _VALUE_FLAGS
        if not after_flag and "=" not in a and not a.startswith(("-", "~", "+")):
            out.append(i)
    return out


def task_argv(task: str, args: Sequence[str]) -> list[str]:
    """Hydra's argv for a task: a bare path becomes ``<input>=PATH`` (several, for predict, one
    list ``source=[A, B, ...]``: every one is processed); overrides, flags and flag values pass
    unchanged."""
    key = POSITIONAL.get(task)
    bare = bare_paths(args) if key else []
    if task == "predict" and len(bare) > 1:
        first = bare[0]
        listed = f"{key}=[{','.join(quote_value(args[i]) for i in bare)}]"
        return [listed if i == first else a for i, a in enumerate(args) if i == first or i not in bare]
    return [f"{key}={quote_value(a)}" if i in bare else a for i, a in enumerate(args)]


def flight_folder_names(paths: Sequence[str]) -> list[str]:
    """A distinct output folder name per flight: its folder's or video's name, with its parent's
    before it where two are alike (every card holds a DJI_0001.MP4), then a number."""
    from windowcount.flights.video import VIDEO_SUFFIXES

    def stem(p: Path) -> str:
        return p.stem if p.suffix.lower() in VIDEO_SUFFIXES else p.name

    ps = [Path(os.path.expanduser(p)).absolute() for p in paths]
    plain = [stem(p) or "flight" for p in ps]
    names = [f"{p.parent.name}_{n}" if plain.count(n) > 1 and p.parent.name else n for p, n in zip(ps, plain)]
    seen: dict[str, int] = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}-{seen[n]}")
    return out


def _count_each(args: Sequence[str], bare: list[int], prog: str | None) -> int:
    """``windowcount count A B ...``: each flight counted into its own folder (``output_dir=X``:
    X/NAME, else outputs/count/DATE_TIME/NAME), one failing does not stop the others, then one
    table of the counts."""
    import datetime
    import json

    paths = [args[i] for i in bare]
    rest = [a for i, a in enumerate(args) if i not in bare]
    given = [a for a in rest if a.startswith("output_dir=")]
    rest = [a for a in rest if not a.startswith("output_dir=")]
    base = Path(given[-1].split("=", 1)[1]) if given else \
        Path("outputs") / "count" / datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    rows, failed = [], 0
    for path, name in zip(paths, flight_folder_names(paths)):
        out = base / name
        try:
            run_task("count", [path, *rest, f"output_dir={quote_value(str(out))}"], prog)
            doc = json.loads((out / "count.json").read_text())
            rows.append((path, str(doc["windows"]), str(doc["storeys"]), str(doc["windows_per_storey"]),
                         str(len(doc.get("warnings", []))), str(out)))
        except SystemExit as e:  # that flight's own message; the others go on
            if e.code not in (0, None):
                failed += 1
                sys.stderr.write(f"{e.code}\n" if isinstance(e.code, str) else "")
                rows.append((path, "-", "-", "-", "-", f"failed: {str(e.code)[:80]}"))
    head = ("flight", "W", "S", "per storey (1 = lowest first)", "warnings", "output")
    widths = [max(len(r[k]) for r in [head, *rows]) for k in range(len(head))]
    print()
    for r in [head, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    return 1 if failed else 0


# config options that were renamed, with the message that replaces Hydra's "could not find"
RENAMED_OPTIONS = {
    ("model", "shipped"): "model=shufflenet_small (ShuffleNetV2 0.5 from scratch: it never was the shipped "
                          "detector, which is model=lite0_fpn, trained by experiment=drone_fpn)",
}


def renamed_option(args: Sequence[str]) -> str | None:
    """The message for the first ``group=old`` override (also inside a sweep's comma list) whose
    option was renamed, else None."""
    for a in args:
        key, sep, value = a.lstrip("+").partition("=")
        for v in value.split(",") if sep else ():
            if (key, v.strip()) in RENAMED_OPTIONS:
                return f"{key}={v.strip()} was renamed: use {RENAMED_OPTIONS[(key, v.strip())]}"
    return None


def run_task(task: str, args: Sequence[str], prog: str | None = None) -> int:
    from windowcount.cli.tasks import TASKS

    if task not in TASKS:
        sys.stderr.write(f"windowcount: unknown task {task!r}\n\n{usage()}")
        return 2
    renamed = renamed_option(args)
    if renamed:
        sys.stderr.write(f"{prog or f'windowcount {task}'}: {renamed}\n")
        return 2
    from windowcount.cli.overrides import check_overrides

    wrong = check_overrides(task, args)
    if wrong:
        sys.stderr.write(f"{prog or f'windowcount {task}'}: {wrong}\n")
        return 2
    bare = bare_paths(args)
    if task == "count" and len(bare) > 1:
        return _count_each(args, bare, prog)
    saved = sys.argv
    sys.argv = [prog or f"windowcount {task}", *task_argv(task, args)]
    try:
        TASKS[task]()
    except BrokenPipeError:  # output piped into e.g. `head`, which stopped reading: not an error
        sys.stdout = None  # type: ignore[assignment]  (no flush of the closed pipe at exit)
    except KeyboardInterrupt:  # Ctrl+C: a line, not a trace (count and predict leave their output folder as it was)
        sys.stderr.write(f"\n{prog or f'windowcount {task}'}: interrupted\n")
        return 130
    finally:
        sys.argv = saved
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        sys.stdout.write(usage())
        return 0
    if argv[0] in ("-V", "--version"):
        from windowcount.provenance import package_version

        print(f"windowcount {package_version()}")
        return 0
    return run_task(argv[0], argv[1:])


if __name__ == "__main__":
    sys.exit(main())
