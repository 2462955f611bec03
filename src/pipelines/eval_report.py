"""Evaluation outputs: Tables I and II (Markdown, CSV), metrics.json, the COCO files
(``coco_ground_truth.json``, ``predictions_<checkpoint>.json``), PR-curve PNG, worst-image overlays,
and with ``sequences=[...]`` the per-flight counting table (``counting.md`` / ``counting.csv``).

Every file is written atomically (temporary file in the same folder, then ``os.replace``), so
an interrupted run never leaves a half-written table. Drawing uses OpenCV only.
"""
from __future__ import annotations

import csv
import io
import json
import math
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable, Mapping, Sequence

import cv2
import numpy as np

from windowcount.atomic_io import atomic_write_text
from windowcount.drawing import draw_overlay
from windowcount.eval.coco_metrics import coco_ground_truth, coco_results_text
from windowcount.eval.detection import pr_curve
from windowcount.image_io import write_image_atomic
from windowcount.pipelines.eval_run import EvalResult, RunMetrics, json_safe, metrics_document, worst_images

# What a run owns in its output folder (write_report's files): removed from a reused folder before
# the next run, so no earlier table or overlay passes for the new run's
OUTPUT_FILES = ("metrics.json", "metrics_detail.json", "table1.md", "table1.csv", "table2.md", "table2.csv",
                "coco_ground_truth.json", "pr_curve.png", "counting.md", "counting.csv")
OUTPUT_PATTERNS = ("predictions_*.json", "worst/[0-9][0-9]_*.png")  # per checkpoint; the ranked overlays

# BGR colours of the checkpoints' PR curves
RUN_COLOURS = [(200, 80, 0), (0, 0, 220), (0, 150, 0), (160, 0, 160), (0, 140, 200), (90, 90, 90)]


def _fmt(x, kind: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if kind == "pct":
        return f"{100 * x:.1f}"
    if kind == "int":
        return str(int(x))
    return f"{x:.3f}"


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _csv(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if (isinstance(v, float) and not math.isfinite(v)) or v is None else v for v in r])
    return buf.getvalue()


def _prefix(name: str, multi: bool) -> str:
    return f"{name} " if multi else ""


def table_rows(metrics: Mapping[str, RunMetrics]) -> list[str]:
    """Row names: the buildings (sorted) then ``All``."""
    names = sorted({g for m in metrics.values() for g in m.per_building})
    return names + ["All"]


def _row_metrics(m: RunMetrics, row: str) -> tuple[dict, dict]:
    if row == "All":
        return m.all, m.detail["model"]
    return m.per_building[row], m.detail["per_building_model"][row]


COCO_COLUMNS = (("ap", "COCO AP"), ("ap50", "COCO AP50"), ("ap75", "COCO AP75"), ("ar100", "COCO AR100"))


def _row_coco(m: RunMetrics, row: str) -> dict:
    coco = m.coco if row == "All" else (m.detail.get("coco_per_building") or {}).get(row, {})
    return {k: coco.get(k, float("nan")) for k, _ in COCO_COLUMNS}


def table1(metrics: Mapping[str, RunMetrics]) -> tuple[list[str], list[list], list[list[str]]]:
    """Table I: per building and All, windows, then AP, precision, recall per checkpoint, then
    (after every checkpoint's, so the paper's columns keep their places) the pycocotools
    summary per checkpoint: AP@[.5:.95], AP50, AP75, AR100.

    Returns (header, raw rows for CSV, formatted rows for Markdown).
    """
    multi = len(metrics) > 1
    header = ["Building", "Images", "Windows"]
    for name in metrics:
        header += [f"{_prefix(name, multi)}AP", f"{_prefix(name, multi)}Precision", f"{_prefix(name, multi)}Recall"]
    for name in metrics:
        header += [f"{_prefix(name, multi)}{label}" for _, label in COCO_COLUMNS]
    first = next(iter(metrics.values()))
    raw, fmt = [], []
    for row in table_rows(metrics):
        _, d0 = _row_metrics(first, row)
        r, f = [row, d0["n_images"], d0["n_gt"]], [row, str(d0["n_images"]), str(d0["n_gt"])]
        for m in metrics.values():
            vals, _ = _row_metrics(m, row)
            r += [vals["ap"], vals["precision"], vals["recall"]]
            f += [_fmt(vals["ap"], "f"), _fmt(vals["precision"], "f"), _fmt(vals["recall"], "f")]
        for m in metrics.values():
            coco = _row_coco(m, row)
            r += [coco[k] for k, _ in COCO_COLUMNS]
            f += [_fmt(coco[k], "f") for k, _ in COCO_COLUMNS]
        raw.append(r)
        fmt.append(f)
    return header, raw, fmt


def table2(metrics: Mapping[str, RunMetrics]) -> tuple[list[str], list[list], list[list[str]]]:
    """Table II: per building and All, detection accuracy (%) of the model and after post-processing."""
    multi = len(metrics) > 1
    header = ["Building", "Windows"]
    for name in metrics:
        header += [f"{_prefix(name, multi)}Model accuracy (%)", f"{_prefix(name, multi)}Post-processed accuracy (%)"]
    first = next(iter(metrics.values()))
    raw, fmt = [], []
    for row in table_rows(metrics):
        _, d0 = _row_metrics(first, row)
        r, f = [row, d0["n_gt"]], [row, str(d0["n_gt"])]
        for m in metrics.values():
            vals, _ = _row_metrics(m, row)
            pct = lambda v: v * 100 if v is not None and math.isfinite(v) else float("nan")  # noqa: E731
            r += [pct(vals["accuracy_model"]), pct(vals["accuracy_postproc"])]
            f += [_fmt(vals["accuracy_model"], "pct"), _fmt(vals["accuracy_postproc"], "pct")]
        raw.append(r)
        fmt.append(f)
    return header, raw, fmt


def format_tables(metrics: Mapping[str, RunMetrics], iou_threshold: float = 0.5, score_threshold: float = 0.5,
                  iou_type: str = "quad") -> dict[str, str]:
    """Markdown and CSV text of both tables: keys ``table1.md``, ``table1.csv``, ``table2.md``, ``table2.csv``."""
    h1, r1, f1 = table1(metrics)
    h2, r2, f2 = table2(metrics)
    note = (f"IoU >= {iou_threshold:g} ({iou_type} IoU); precision and recall at score >= {score_threshold:g}. "
            "COCO: pycocotools bbox AP@[.5:.95], AP50, AP75 and AR@[.5:.95] (100 detections per image).")
    return {
        "table1.md": f"**Table I.** AP (all-point), precision and recall. {note}\n\n" + _markdown(h1, f1),
        "table1.csv": _csv(h1, r1),
        "table2.md": "**Table II.** Detection accuracy: windows found (%), model inference alone and after "
                     f"post-processing. IoU >= {iou_threshold:g}.\n\n" + _markdown(h2, f2),
        "table2.csv": _csv(h2, r2),
    }


# --- PR curves ---------------------------------------------------------------------------------

def draw_pr_curves(curves: Sequence[tuple[str, np.ndarray, np.ndarray, float, tuple[float, float] | None]],
                   size: tuple[int, int] = (720, 540)) -> np.ndarray:
    """PR curves on a white canvas (BGR). ``curves``: (label, recall, precision, ap, operating point)."""
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    x0, y0, x1, y1 = 70, 30, w - 20, h - 60  # plot area

    def px(r, p):
        return (int(round(x0 + r * (x1 - x0))), int(round(y1 - p * (y1 - y0))))

    def px_array(r: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(N, 2) int32 :func:`px` of many points at once (np.rint rounds half to even, as round)."""
        r, p = np.asarray(r, np.float64), np.asarray(p, np.float64)
        return np.stack([np.rint(x0 + r * (x1 - x0)), np.rint(y1 - p * (y1 - y0))], axis=1).astype(np.int32)

    for k in range(11):
        v = k / 10
        cv2.line(img, px(v, 0), px(v, 1), (225, 225, 225), 1)
        cv2.line(img, px(0, v), px(1, v), (225, 225, 225), 1)
        cv2.putText(img, f"{v:.1f}", (px(v, 0)[0] - 12, y1 + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, f"{v:.1f}", (x0 - 40, px(0, v)[1] + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
    cv2.putText(img, "recall", ((x0 + x1) // 2 - 25, h - 18), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "precision", (5, y0 - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    for k, (label, rec, prec, ap, op) in enumerate(curves):
        col = RUN_COLOURS[k % len(RUN_COLOURS)]
        if len(rec):
            # Step curve of the monotone precision, as the AP integrates it.
            env = np.maximum.accumulate(prec[::-1])[::-1]
            # the steps: (0, env[0]), then per detection (previous recall, p) and (recall, p)
            prev_r = np.concatenate([[0.0], rec[:-1]])
            step_r = np.concatenate([[0.0], np.stack([prev_r, rec], axis=1).reshape(-1)])
            step_p = np.concatenate([[env[0]], np.repeat(env, 2)])
            cv2.polylines(img, [px_array(step_r, step_p)], False, col, 2, cv2.LINE_AA)
            cv2.polylines(img, [px_array(rec, prec)], False, col, 1, cv2.LINE_AA)
        if op is not None and all(math.isfinite(v) for v in op):
            cv2.circle(img, px(*op), 6, col, 2, cv2.LINE_AA)
        ap_s = "n/a" if not math.isfinite(ap) else f"{ap:.3f}"
        ly = y1 - 20 - 22 * (len(curves) - 1 - k)
        cv2.line(img, (x0 + 15, ly - 5), (x0 + 45, ly - 5), col, 3)
        cv2.putText(img, f"{label}  AP {ap_s}", (x0 + 55, ly), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def counting_table(counting: Mapping) -> tuple[list[str], list[list], list[list[str]]]:
    """Per flight, then all flights: windows and storeys counted against the truth, the windows
    per storey (bottom to top) when the truth gives them, the ratio error."""
    header = ["Flight", "W", "W true", "W error", "S", "S true", "S error", "Per storey", "Per storey true",
              "Per storey exact", "Ratio error"]
    rows, md = [], []

    def storeys(v) -> str:
        return "" if v is None else " ".join(str(int(x)) for x in v)

    for name, f in counting.get("per_flight", {}).items():
        exact = f.get("per_storey_exact")
        cells = [name, f["windows_pred"], f["windows_true"], f["window_error"], f["storeys_pred"], f["storeys_true"],
                 f["storey_error"], storeys(f.get("windows_per_storey_pred")), storeys(f.get("windows_per_storey_true")),
                 "" if exact is None else ("yes" if exact else "no"), f.get("ratio_error")]
        rows.append(cells)
        md.append([str(c) for c in cells[:7]] + [c or "n/a" for c in cells[7:10]] + [_fmt(cells[10], "f")])
    a = counting.get("all", {})
    if a.get("n_flights"):
        summary = [f"All ({a['n_flights']})", "", "", f"MAE {_fmt(a['window_mae'], 'f')}", "", "",
                   f"MAE {_fmt(a['storey_mae'], 'f')}", "", "",
                   f"{_fmt(a.get('per_storey_exact_rate'), 'pct')} % of {a.get('n_flights_per_storey', 0)}",
                   f"MAE {_fmt(a['ratio_mae'], 'f')}"]
        rows.append(summary)
        md.append(summary)
    return header, rows, md


def write_counting_tables(output_dir: str | Path, counting: Mapping) -> str:
    """``counting.md`` and ``counting.csv`` (:func:`counting_table`) in ``output_dir``; returns the Markdown."""
    header, rows, md = counting_table(counting)
    a = counting.get("all", {})
    text = (f"**Counting.** {a.get('n_flights', 0)} flights; exact W: {_fmt(a.get('window_exact_rate'), 'pct')} %, "
            f"exact S: {_fmt(a.get('storey_exact_rate'), 'pct')} %, both: {_fmt(a.get('both_exact_rate'), 'pct')} %\n\n"
            + _markdown(header, md))
    out = Path(output_dir)
    atomic_write_text(out / "counting.md", text)
    atomic_write_text(out / "counting.csv", _csv(header, rows))
    return text


def _safe_name(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", s)[:80] or "image"


def write_report(
    output_dir: str | Path,
    result: EvalResult,
    metrics: Mapping[str, RunMetrics],
    config: Mapping,
    load_image: Callable[[int], np.ndarray] | None = None,
    iou_threshold: float = 0.5,
    score_threshold: float = 0.5,
    iou_type: str = "quad",
    n_worst: int = 8,
    counting: Mapping | None = None,
    provenance: Mapping | None = None,
) -> dict[str, str]:
    """Write metrics.json, metrics_detail.json, the tables, pr_curve.png, worst/*.png,
    coco_ground_truth.json (the evaluated images, ids 1, 2, ..., and their windows) and
    predictions_<checkpoint>.json (the COCO results of each checkpoint's model detections on
    those image ids: ``COCO("coco_ground_truth.json").loadRes("predictions_<checkpoint>.json")``).

    ``load_image(i)`` returns the RGB image of sample i (overlays are skipped without it). The
    worst images are those of the last checkpoint with the most misses + false positives at the
    operating score (post-processed detections when there are some). Returns the tables' text.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_document(metrics, config, provenance)
    if counting is not None:
        doc["counting"] = counting  # issue 7: counting metrics over flights, when evaluated
        write_counting_tables(out, json_safe(counting))
    atomic_write_text(out / "metrics.json", json.dumps(json_safe(doc), indent=2) + "\n")
    detail = {name: m.detail for name, m in metrics.items()}
    atomic_write_text(out / "metrics_detail.json", json.dumps(json_safe(detail), indent=2) + "\n")
    tables = format_tables(metrics, iou_threshold, score_threshold, iou_type)
    for fname, text in tables.items():
        atomic_write_text(out / fname, text)
    gt = coco_ground_truth(result.samples, result.image_shapes)
    atomic_write_text(out / "coco_ground_truth.json", json.dumps(gt) + "\n")
    for name, run in result.runs.items():
        atomic_write_text(out / f"predictions_{_safe_name(name)}.json", coco_results_text(run.model))

    curves = []
    for name, m in metrics.items():
        for tag, match, summ in (("model", m.match_model, m.detail["model"]),
                                 ("post-processed", m.match_postproc, m.detail["postproc"])):
            if match is None:
                continue
            n_gt = summ["n_gt"]
            prec, rec, _ = pr_curve(match.det_score, match.det_label[0], n_gt)
            if n_gt == 0:
                rec = np.zeros(0)
                prec = np.zeros(0)
            label = f"{name} {tag}" if len(metrics) > 1 else tag
            curves.append((label, rec, prec, summ["ap"], (summ["recall"], summ["precision"])))
    write_image_atomic(out / "pr_curve.png", draw_pr_curves(curves), order="bgr")

    if load_image is not None and n_worst > 0 and metrics:
        last_name = list(metrics)[-1]
        m, run = metrics[last_name], result.runs[last_name]
        use_post = m.match_postproc is not None
        match = m.match_postproc if use_post else m.match_model
        dets = run.postproc if use_post else run.model
        def overlay(rank: int, i: int) -> None:
            s = result.samples[i]
            shown = dets[i].select(dets[i].scores >= score_threshold)
            title = f"#{rank + 1} {Path(s.path).name}"
            img = draw_overlay(load_image(i), s, shown, title)
            write_image_atomic(out / "worst" / f"{rank + 1:02d}_{_safe_name(Path(s.path).stem)}.png", img, order="bgr")

        worst = list(enumerate(worst_images(match, score_threshold, n_worst)))
        # decoding, drawing and PNG encoding release the GIL: two at a time (each file on its own)
        with ThreadPoolExecutor(max_workers=min(2, max(1, len(worst)))) as pool:
            for f in [pool.submit(overlay, rank, i) for rank, i in worst]:
                f.result()  # an error is raised here, not lost
    return tables
