"""The command line's ``key=value`` options checked against the task's config before Hydra runs,
so that a mistyped key names the keys meant, not Hydra's "To append to your config use +key"
(advice that would make the typo run and be ignored), and a key added with ``+`` that no part of
the task reads is refused (``+conf=0.9``) rather than ignored without a word.

Adding with ``+`` stays open where a task documents it: under an existing node (``+predict.
window_px=40``, ``+detector.codec.decoder=corners``: a node above the key exists) and for config
groups (``+experiment=drone_fpn``); a ``+key`` at the top that is no group is what is refused. An ``output_dir`` under a file is named here too: Hydra would
otherwise stop with a raw NotADirectoryError while making its run folder.
"""
from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, Iterator, Sequence

__all__ = ["check_overrides", "config_keys"]


def config_keys(node: Any, prefix: str = "") -> Iterator[str]:
    """Every dotted key path of a composed config (``mapping.fusion``, ``panorama.px_per_m``)."""
    from omegaconf import DictConfig

    if isinstance(node, DictConfig):
        for k in node.keys():
            path = f"{prefix}{k}"
            yield path
            try:
                child = node._get_node(k)
            except Exception:  # an interpolation that cannot resolve here: the key still exists
                continue
            if isinstance(child, DictConfig):
                yield from config_keys(child, path + ".")


def _groups() -> set[str]:
    """The config groups (``data``, ``mapping``, ``experiment``, ...): folders of conf/."""
    from importlib import resources

    root = resources.files("windowcount.conf")
    return {p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("_")}


def _compose(task: str, group_overrides: list[str]):
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():  # inside a test or a second task in one process
        GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module="windowcount.conf", version_base="1.3"):
            return compose(task, overrides=group_overrides)
    finally:
        GlobalHydra.instance().clear()


def _under_a_file(path: str) -> Path | None:
    p = Path(path).expanduser()
    for q in (p, *p.parents):
        if q.exists():
            return q if not q.is_dir() else None
    return None


def check_overrides(task: str, args: Sequence[str]) -> str | None:
    """The message for the first option of ``args`` that the task's config does not have (with
    the closest keys), for a ``+key`` at the top that nothing reads, and for an output folder
    under a file; None when all are fine, or when the config cannot be composed here (Hydra
    then says why)."""
    opts = [a for a in args if "=" in a and not a.startswith(("-", "~"))]
    groups = _groups()
    group_args = [a for a in opts if a.lstrip("+").split("=", 1)[0].split("/")[0] in groups
                  and "." not in a.lstrip("+").split("=", 1)[0]]
    try:
        cfg = _compose(task, group_args)
    except Exception:  # a bad group option and the like: Hydra's own message is the right one
        return None
    keys = set(config_keys(cfg))
    for a in opts:
        if a in group_args:
            continue
        key, value = a.split("=", 1)
        plus = key.startswith("+")
        key = key.lstrip("+")
        if key.startswith("hydra."):
            continue  # Hydra's own keys
        if key == "output_dir":
            blocker = _under_a_file(value.strip("'\""))
            if blocker is not None:
                return f"output_dir {value} is under {blocker}, a file, not a folder; give output_dir=DIR a folder"
        if key in keys:
            continue
        parts = key.split(".")
        if plus and any(".".join(parts[:i]) in keys for i in range(1, len(parts))):
            continue  # a new key under an existing node: documented (+predict.window_px=40, +detector.codec.KEY=V)
        close = difflib.get_close_matches(key, sorted(keys), n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(close)}?" if close else ""
        what = "is no key of" if not plus else "would add a key that nothing in"
        tail = "" if not plus else " reads"
        return f"{a}: {key!r} {what} {task}'s config{tail}{hint} (windowcount {task} --help lists the keys)"
    return None
