"""Collect evaluate.py results into one ablation table (Markdown).

    python benchmarks/ablation_table.py --out docs/ablation.md \
        --row "Lite0, upsampling head=outputs/evaluate/A/metrics.json" \
        --row "Lite0 + FPN, decoder=corners=outputs/evaluate/B/metrics.json:trained"

Each ``--row LABEL=PATH[:CHECKPOINT]`` reads ``PATH`` (an evaluate.py ``metrics.json``) and, when
the run scored several checkpoints, the named one. The label may contain ``=``; the last ``=``
separates it from the path. Columns: AP50, precision and recall at the run's operating
threshold, and Table II's accuracy before / after post-processing.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from windowcount.atomic_io import atomic_write_text

COLUMNS = (("ap", "AP50"), ("precision", "P"), ("recall", "R"), ("accuracy_model", "Table II model"), ("accuracy_postproc", "Table II post-proc."))


def read_row(spec: str) -> tuple[str, dict]:
    if "=" not in spec:
        raise SystemExit(f"--row {spec!r}: expected LABEL=PATH[:CHECKPOINT]")
    label, target = spec.rsplit("=", 1)
    path, _, name = target.partition(":")
    try:
        m = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise SystemExit(f"--row {label!r}: cannot read {path} ({e})") from e
    if name:
        if name not in m.get("checkpoints", {}):
            raise SystemExit(f"--row {label!r}: {path} has no checkpoint {name!r} (has {sorted(m.get('checkpoints', {}))})")
        m = m["checkpoints"][name]
    return label, m["all"]


def table(rows: list[tuple[str, dict]]) -> str:
    head = "| variant | " + " | ".join(t for _, t in COLUMNS) + " |"
    sep = "|---|" + "---|" * len(COLUMNS)
    body = []
    for label, m in rows:
        cells = []
        for key, _ in COLUMNS:
            v = m.get(key)
            cells.append("-" if v is None else f"{100 * v:.1f}%" if key.startswith("accuracy") else f"{v:.3f}")
        body.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join([head, sep, *body]) + "\n"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--row", action="append", required=True, help="LABEL=PATH/metrics.json[:CHECKPOINT]")
    p.add_argument("--out", default=None, help="write the table here too (atomically)")
    a = p.parse_args(argv)
    text = table([read_row(r) for r in a.row])
    print(text, end="")
    if a.out:
        atomic_write_text(Path(a.out), text)


if __name__ == "__main__":
    main()
