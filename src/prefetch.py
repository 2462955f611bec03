"""Items fetched one step ahead in a background thread: what count's report writer and evaluate
use so that decoding the next image (OpenCV and PIL release the GIL) overlaps the work on the
current one, with memory bounded to the few items in flight."""
from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, Iterator, TypeVar

__all__ = ["prefetched"]

T = TypeVar("T")


def prefetched(fetch: Callable[[int], T], positions: Iterable[int], ahead: int = 1,
               thread_name: str = "prefetch") -> Iterator[T]:
    """``fetch(k)`` for each position in order, the next ``ahead`` fetched by one background thread
    while the caller works on the current one (``ahead < 1``, or a single position: in this thread);
    at most ``ahead + 1`` items alive. An error of ``fetch`` is raised in order, at its item."""
    positions = list(positions)
    if ahead < 1 or len(positions) < 2:
        for k in positions:
            yield fetch(k)
        return
    pending: deque = deque()
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix=thread_name) as pool:
        try:
            for k in positions:
                pending.append(pool.submit(fetch, k))
                if len(pending) > ahead:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:  # the caller stopped early: what is queued is not fetched
            for f in pending:
                f.cancel()
