"""``count.py``'s pipeline as a callable for ``evaluate.py sequences=[...]`` (counting metrics).

``count_sequence(DIR)`` composes ``conf/count.yaml`` with ``sequence=DIR`` and the given
overrides, runs the same ``run_count`` a user runs, and returns its ``count.json`` dict.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from windowcount.config import CONFIG_DIR


def gt_detections_csv(flight_dir: str | Path, out_csv: str | Path) -> Path:
    """Write ``image,x1,y1,x2,y2`` of every window annotated in a synthetic flight's
    ``annotations.json`` (boxes cut at the image extent): the detector-free input that tests the
    counting stage on its own."""
    flight_dir, out_csv = Path(flight_dir), Path(out_csv)
    ann = json.loads((flight_dir / "annotations.json").read_text())
    w, h = ann["image_size"]
    rows = ["image,x1,y1,x2,y2"]
    for fr in ann["frames"]:
        for win in fr["windows"]:
            q = np.asarray(win["quad"], dtype=np.float64)
            x1, y1 = np.maximum(q.min(0), -0.5)
            x2, y2 = np.minimum(q.max(0), [w - 0.5, h - 0.5])
            if x2 - x1 > 2 and y2 - y1 > 2:
                rows.append(f"{fr['image']},{x1:.3f},{y1:.3f},{x2:.3f},{y2:.3f}")
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out_csv.parent, suffix=".csv")
    with os.fdopen(fd, "w") as f:
        f.write("\n".join(rows) + "\n")
    os.replace(tmp, out_csv)
    return out_csv


def count_sequence(sequence: str | Path, output_root: str | Path | None = None, ckpt: str | None = None,
                   detections: str | None = None, overrides: Sequence[str] = ()) -> dict:
    """Count one flight folder with count.py's pipeline; outputs go to ``output_root/<name>``.

    ``detections``: None runs the detector (``ckpt``, default the shipped model);
    ``"ground_truth"`` uses the flight's annotated boxes (synthetic flights), which measures
    the mapping and counting stage alone; any other string is a file name inside the folder.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    seq = Path(sequence)
    out = Path(output_root) / seq.name if output_root else seq / "count_eval"
    args = [f"sequence={seq}", f"output_dir={out}", "progress=false", *overrides]
    if ckpt:
        args.append(f"ckpt={ckpt}")
    if detections == "ground_truth":
        args.append(f"detections={gt_detections_csv(seq, out / 'ground_truth_boxes.csv')}")
    elif detections:
        args.append(f"detections={seq / detections}")
    if GlobalHydra.instance().is_initialized():  # inside evaluate.py's own Hydra app (same conf/)
        cfg = compose("count", overrides=args)
    else:
        with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
            cfg = compose("count", overrides=args)
    from windowcount.pipelines.counting import run_count

    return run_count(cfg)
