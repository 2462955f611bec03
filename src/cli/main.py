"""``windowcount TASK key=value ...``: one installed command for every task.

Each task takes the Hydra overrides of its config (``conf/<task>.yaml``) exactly as the
checkout's scripts do (``python count.py ...`` == ``windowcount count ...``), multirun
(``-m``) included. ``windowcount TASK --help`` prints what that task uses, with examples
(``conf/hydra/help/<task>.yaml``); ``--hydra-help`` Hydra's own options. A bare path is read as
the task's input: ``windowcount count DIR`` is ``windowcount count sequence=DIR``.
"""
from __future__ import annotations

import sys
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


def task_argv(task: str, args: Sequence[str]) -> list[str]:
    """Hydra's argv for a task: a bare path becomes ``<input>=PATH``; overrides (``k=v``,
    ``~k``, ``+k=v``), flags and flag values pass unchanged."""
    out: list[str] = []
    key = POSITIONAL.get(task)
    for a in args:
        after_flag = bool(out) and out[-1] in _VALUE_FLAGS
        if key and not after_flag and "=" not in a and not a.startswith(("-", "~", "+")):
            a = f"{key}={quote_value(a)}"
        out.append(a)
    return out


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
    saved = sys.argv
    sys.argv = [prog or f"windowcount {task}", *task_argv(task, args)]
    try:
        TASKS[task]()
    except BrokenPipeError:  # output piped into e.g. `head`, which stopped reading: not an error
        sys.stdout = None  # type: ignore[assignment]  (no flush of the closed pipe at exit)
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
