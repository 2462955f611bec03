"""How a call walks through the package: every call between windowcount modules while ``fn``
runs (this thread; the frame pass's workers do per-frame work only), collapsed into visits."""
from __future__ import annotations

import collections
import sys
import threading
from dataclasses import dataclass
from typing import Any, Callable


@dataclass
class Walk:
    result: Any
    handed_to: list[str]  # the modules ``top`` called into, in order, consecutive repeats collapsed
    calls_back_up: collections.Counter  # module -> calls it made into ``top``


def walk(fn: Callable[[], Any], top: str) -> Walk:
    """Run ``fn`` and record which windowcount modules the module ``top`` hands work to."""
    stack: list[str] = []
    handed: list[str] = []
    back: collections.Counter = collections.Counter()
    me = threading.get_ident()

    def prof(frame, event, arg):
        if event not in ("call", "return") or threading.get_ident() != me:
            return
        mod = frame.f_globals.get("__name__", "")
        if not mod.startswith("windowcount."):
            return
        if event == "return":
            if stack:
                stack.pop()
            return
        caller = stack[-1] if stack else None
        if caller == top and mod != top and (not handed or handed[-1] != mod):
            handed.append(mod)
        if mod == top and caller not in (None, top):
            back[caller] += 1
        stack.append(mod)

    sys.setprofile(prof)
    try:
        out = fn()
    finally:
        sys.setprofile(None)
    return Walk(out, handed, back)
