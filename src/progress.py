"""The one progress bar: an iterable wrapped in tqdm when asked (tqdm imported only then)."""
from __future__ import annotations

from typing import Iterable, TypeVar

T = TypeVar("T")


def progress_bar(it: Iterable[T], total: int | None, desc: str, enabled: bool, unit: str = "it") -> Iterable[T]:
    """``it`` itself when not ``enabled``, else ``it`` with a bar that advances each time the
    caller has finished with an item (so it counts work done, not items handed out)."""
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc=desc, unit=unit)
