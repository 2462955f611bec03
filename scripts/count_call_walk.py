"""How ``count`` walks through the package on one flight: the modules the pipeline hands work to,
in order, and any call back up into it (issue 29: each stage once, going down).

    .venv/bin/python scripts/count_call_walk.py sequence=DIR [detections=FILE] [key=value ...]
"""
from __future__ import annotations

import collections
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.helpers


def main(argv: list[str]) -> None:
    from tests.helpers.call_walk import walk
    from windowcount.pipelines import counting_pipeline as cp

    cfg = cp.compose_count(["output_dir=null", "progress=false", *argv])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w = walk(lambda: cp.build_count_report(cfg), cp.__name__)
    print(f"{w.result.text}; calls back up into the pipeline: {sum(w.calls_back_up.values())} {dict(w.calls_back_up) or ''}")
    print("the pipeline hands work to, in order:", " -> ".join(m.removeprefix("windowcount.") for m in w.handed_to))
    again = {m.removeprefix("windowcount."): n for m, n in collections.Counter(w.handed_to).items() if n > 1}
    print("modules it enters more than once:", again or "none")


if __name__ == "__main__":
    main(sys.argv[1:])
