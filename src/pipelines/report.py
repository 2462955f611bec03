"""Evaluation outputs: Tables I and II (Markdown, CSV), metrics.json, PR-curve PNG, overlays.

Every file is written atomically (temporary file in the same folder, then ``os.replace``), so
an interrupted run never leaves a half-written table. Drawing uses OpenCV only.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from pathlib import Path
from typing import Callable, Mapping, Sequence

import cv2
import numpy as np

from windowcount.eval.detection import pr_curve
from windowcount.pipelines.eval_run import EvalResult, RunMetrics, json_safe, metrics_document, predictions_document, worst_images
from windowcount.atomic_io import atomic_write_bytes, atomic_write_text  # noqa: F401  (re-exported)
from windowcount.structures import Detections, FacadeSample

# BGR colours for OpenCV.
GT_COLOUR = (0, 200, 0)
IGNORE_COLOUR = (160, 160, 160)
SOURCE_COLOURS = {"model": (0, 0, 255), "template": (0, 165, 255), "given": (255, 0, 255)}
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


# --- drawing -----------------------------------------------------------------------------------

def draw_pr_curves(curves: Sequence[tuple[str, np.ndarray, np.ndarray, float, tuple[float, float] | None]],
                   size: tuple[int, int] = (720, 540)) -> np.ndarray:
    """PR curves on a white canvas (BGR). ``curves``: (label, recall, precision, ap, operating point)."""
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    x0, y0, x1, y1 = 70, 30, w - 20, h - 60  # plot area

    def px(r, p):
        return (int(round(x0 + r * (x1 - x0))), int(round(y1 - p * (y1 - y0))))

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
            pts = [px(0, env[0])]
            prev_r = 0.0
            for r, p in zip(rec, env):
                pts += [px(prev_r, p), px(r, p)]
                prev_r = r
            cv2.polylines(img, [np.asarray(pts, np.int32)], False, col, 2, cv2.LINE_AA)
            cv2.polylines(img, [np.asarray([px(r, p) for r, p in zip(rec, prec)], np.int32)], False, col, 1, cv2.LINE_AA)
        if op is not None and all(math.isfinite(v) for v in op):
            cv2.circle(img, px(*op), 6, col, 2, cv2.LINE_AA)
        ap_s = "n/a" if not math.isfinite(ap) else f"{ap:.3f}"
        ly = y1 - 20 - 22 * (len(curves) - 1 - k)
        cv2.line(img, (x0 + 15, ly - 5), (x0 + 45, ly - 5), col, 3)
        cv2.putText(img, f"{label}  AP {ap_s}", (x0 + 55, ly), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def draw_overlay(image_rgb: np.ndarray, gt: FacadeSample, dets: Detections, title: str = "",
                 min_side: int = 640) -> np.ndarray:
    """Ground truth (green, ignored grey) and detections coloured by source, on a BGR copy.

    Images whose long side is under ``min_side`` are enlarged by an integer factor so that the
    lines and the legend stay readable. A legend bar (wrapped to the width) sits on top.
    """
    img = cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2BGR) if image_rgb.size else \
        np.full((256, 256, 3), 255, np.uint8)
    k = max(1, int(math.ceil(min_side / max(img.shape[:2]))))
    if k > 1:
        img = cv2.resize(img, (img.shape[1] * k, img.shape[0] * k), interpolation=cv2.INTER_NEAREST)
    t = max(1, int(round(max(img.shape[:2]) / 500)))
    for q, ig in zip(gt.quads, gt.ignore):
        cv2.polylines(img, [np.round(q * k).astype(np.int32)], True, IGNORE_COLOUR if ig else GT_COLOUR, t + 1,
                      cv2.LINE_AA)
    for q, src in zip(dets.quads, dets.sources):
        col = SOURCE_COLOURS.get(str(src), (255, 255, 0))
        cv2.polylines(img, [np.round(q * k).astype(np.int32)], True, col, t, cv2.LINE_AA)
    gt_items = [("ground truth", GT_COLOUR), ("ignored", IGNORE_COLOUR)] if len(gt) else []
    items = ([(title, (0, 0, 0))] if title else []) + gt_items + \
        [(s, SOURCE_COLOURS.get(s, (255, 255, 0))) for s in sorted(set(dets.sources.tolist()))]
    font, fs, w = cv2.FONT_HERSHEY_SIMPLEX, 0.5, img.shape[1]
    lines, x = [[]], 5
    for text, col in items:
        tw = cv2.getTextSize(text, font, fs, 1)[0][0]
        if x + tw > w - 5 and lines[-1]:
            lines.append([])
            x = 5
        lines[-1].append((text, col, x))
        x += tw + 12
    bar = np.full((24 * len(lines) + 4, w, 3), 255, np.uint8)
    for row, line in enumerate(lines):
        for text, col, x in line:
            cv2.putText(bar, text, (x, 19 + 24 * row), font, fs, col, 1, cv2.LINE_AA)
    return np.concatenate([bar, img], axis=0)


def detections_sheet(images: Sequence[np.ndarray | None], detections: Sequence[Detections], names: Sequence[str],
                     cols: int = 5, cell: int = 384) -> np.ndarray:
    """Contact sheet (BGR) of frames with their detections coloured by source (no ground truth):
    how a user checks per-frame detections of a flight. Unreadable frames (None) are grey tiles."""
    cols = max(1, min(cols, len(images)))
    tiles = []
    for img, det, name in zip(images, detections, names):
        if img is None:
            tile = np.full((cell * 3 // 4, cell, 3), 128, np.uint8)
        else:
            empty = FacadeSample(np.zeros((0, 0, 0), np.uint8), np.zeros((0, 4, 2)), name, "", "")
            n_t = int(np.sum(det.sources == "template"))
            tile = draw_overlay(img, empty, det, title=f"{name}: {len(det)} ({n_t} template)", min_side=0)
            tile = cv2.resize(tile, (cell, max(1, round(tile.shape[0] * cell / tile.shape[1]))), interpolation=cv2.INTER_AREA)
        tiles.append(tile)
    row_h = [max(t.shape[0] for t in tiles[r: r + cols]) for r in range(0, len(tiles), cols)]
    sheet = np.full((sum(row_h), cols * cell, 3), 30, np.uint8)
    y = 0
    for r, h in enumerate(row_h):
        for c, tile in enumerate(tiles[r * cols: (r + 1) * cols]):
            sheet[y: y + tile.shape[0], c * cell: c * cell + tile.shape[1]] = tile
        y += h
    return sheet


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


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
    """Write metrics.json, metrics_detail.json, the tables, pr_curve.png, worst/*.png and
    predictions_<checkpoint>.json (COCO results of each checkpoint's model detections).

    ``load_image(i)`` returns the RGB image of sample i (overlays are skipped without it). The
    worst images are those of the last checkpoint with the most misses + false positives at the
    operating score (post-processed detections when there are some). Returns the tables' text.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_document(metrics, config, provenance)
    if counting is not None:
        doc["counting"] = counting  # issue 7: counting metrics over flights, when evaluated
    atomic_write_text(out / "metrics.json", json.dumps(json_safe(doc), indent=2) + "\n")
    detail = {name: m.detail for name, m in metrics.items()}
    atomic_write_text(out / "metrics_detail.json", json.dumps(json_safe(detail), indent=2) + "\n")
    tables = format_tables(metrics, iou_threshold, score_threshold, iou_type)
    for fname, text in tables.items():
        atomic_write_text(out / fname, text)
    for name in result.runs:
        pred = predictions_document(result, name, doc["provenance"])
        atomic_write_text(out / f"predictions_{_safe_name(name)}.json", json.dumps(pred) + "\n")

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
    atomic_write_bytes(out / "pr_curve.png", _png(draw_pr_curves(curves)))

    if load_image is not None and n_worst > 0 and metrics:
        last_name = list(metrics)[-1]
        m, run = metrics[last_name], result.runs[last_name]
        use_post = m.match_postproc is not None
        match = m.match_postproc if use_post else m.match_model
        dets = run.postproc if use_post else run.model
        for rank, i in enumerate(worst_images(match, score_threshold, n_worst)):
            s = result.samples[i]
            shown = dets[i].select(dets[i].scores >= score_threshold)
            title = f"#{rank + 1} {Path(s.path).name}"
            img = draw_overlay(load_image(i), s, shown, title)
            atomic_write_bytes(out / "worst" / f"{rank + 1:02d}_{_safe_name(Path(s.path).stem)}.png", _png(img))
    return tables
