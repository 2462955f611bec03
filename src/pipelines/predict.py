"""The predict task: windows in an image, a folder, a glob or a video -> annotated images, COCO JSON, CSV.

    windowcount predict source=PATH [ckpt=PATH] [postproc=off] [score_threshold=0.4]
        [predict.long_side=640 | predict.window_px=40] [batch_size=4] [video_stride=1]
        [save_images=false] [output_dir=OUT]

Writes into OUT (default the run folder outputs/predict/<date>_<time>):

- ``images/<name>``: each image with its windows drawn as polygons, coloured by source (model,
  template matching), and a legend;
- ``predictions.json``: ``schema_version``, ``provenance``, COCO ``images`` / ``categories`` and
  ``annotations`` in the COCO results form (bbox, score, the quad as ``segmentation``, source),
  ``skipped`` (unreadable inputs, named);
- ``detections.csv``: ``image,x1,y1,x2,y2,score,source``, the form ``count.py detections=FILE``
  reads (:mod:`windowcount.detections_csv`).

Names: an input's path relative to the inputs' common folder (a folder's images: their file
names); a video's frames ``<video stem>_<frame index:06d>.png``.
"""
from __future__ import annotations

import glob
import json
import logging
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import cv2
import numpy as np
from omegaconf import DictConfig, OmegaConf

from windowcount.atomic_io import atomic_write_bytes, atomic_write_text
from windowcount.image_io import IMAGE_EXTS, read_rgb
from windowcount.structures import Detections

log = logging.getLogger("predict")

VIDEO_EXTS: tuple[str, ...] = (".mp4", ".avi", ".mov", ".mkv")
_GLOB_CHARS = ("*", "?", "[")
_WRITABLE = (".png", ".jpg", ".jpeg")  # annotated images keep these names; others get .png appended


class PredictWarning(UserWarning):
    """An input was skipped (always named)."""


@dataclass(frozen=True)
class InputFile:
    path: Path
    name: str  # relative to the inputs' common folder, "/"-separated
    video: bool


def _natural_key(name: str) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def list_inputs(source: str | Path) -> list[InputFile]:
    """The files ``source`` stands for, sorted naturally: an image or video file, a folder's
    images, or a glob pattern's images and videos. Raises FileNotFoundError naming the source."""
    text = os.path.expanduser(str(source))
    p = Path(text)
    if p.is_dir():
        files = [f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_EXTS]
        if not files:
            raise FileNotFoundError(f"predict: no images in folder {p} (expected {', '.join(IMAGE_EXTS)})")
    elif p.is_file():
        files = [p]
    elif any(c in text for c in _GLOB_CHARS):
        exts = IMAGE_EXTS + VIDEO_EXTS
        files = [Path(f) for f in glob.glob(text, recursive=True) if Path(f).is_file() and Path(f).suffix.lower() in exts]
        if not files:
            raise FileNotFoundError(f"predict: the pattern {text!r} matches no image or video ({', '.join(exts)})")
    else:
        raise FileNotFoundError(f"predict: source {text!r} is not an image, a video, a folder or a glob pattern")
    root = Path(os.path.commonpath([str(f.parent.resolve()) for f in files]))
    items = [InputFile(f, f.resolve().relative_to(root).as_posix(), f.suffix.lower() in VIDEO_EXTS) for f in files]
    return sorted(items, key=lambda it: _natural_key(it.name))


def frame_name(video_name: str, index: int) -> str:
    """``clip.mp4`` frame 12 -> ``clip_000012.png`` (relative folders kept)."""
    return f"{video_name.rsplit('.', 1)[0]}_{index:06d}.png"


def _video_frames(item: InputFile, stride: int) -> Iterator[tuple[str, np.ndarray | None, str]]:
    cap = cv2.VideoCapture(str(item.path))
    try:
        if not cap.isOpened():
            yield item.name, None, "video cannot be opened"
            return
        i, seen = 0, False
        while cap.grab():  # grab only: frames between strides are not decoded
            if i % stride == 0:
                ok, frame = cap.retrieve()
                seen = True
                if ok and frame is not None:
                    yield frame_name(item.name, i), cv2.cvtColor(frame, cv2.COLOR_BGR2RGB), ""
                else:
                    yield frame_name(item.name, i), None, "frame cannot be decoded"
            i += 1
        if not seen:
            yield item.name, None, "video has no readable frame"
    finally:
        cap.release()


def iter_frames(items: Sequence[InputFile], video_stride: int = 1) -> Iterator[tuple[str, np.ndarray | None, str]]:
    """(name, RGB image or None, why not) for every image and every ``video_stride``-th video frame."""
    stride = max(1, int(video_stride))
    for it in items:
        if it.video:
            yield from _video_frames(it, stride)
        else:
            img = read_rgb(it.path)
            yield it.name, img, "" if img is not None else "unreadable image"


def _count_frames(items: Sequence[InputFile], video_stride: int) -> int:
    """Frames iter_frames will give (videos: from their header, so approximate)."""
    n = 0
    for it in items:
        if not it.video:
            n += 1
            continue
        cap = cv2.VideoCapture(str(it.path))
        k = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
        cap.release()
        n += max(1, -(-k // max(1, int(video_stride))))
    return n


# ----------------------------------------------------------------------------- drawing
def draw_predictions(image_rgb: np.ndarray, det: Detections) -> np.ndarray:
    """BGR copy of the image with the windows' quads as polygons, one colour per source, and a
    legend (source: count) in the top-left corner; sizes scale with the image."""
    from windowcount.pipelines.report import SOURCE_COLOURS

    img = cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2BGR)
    h, w = img.shape[:2]
    t = max(1, int(round(max(h, w) / 600)))
    sources = det.sources.astype(str)
    for src in np.unique(sources):  # one polylines call per source
        polys = list(np.round(det.quads[sources == src]).astype(np.int32))
        cv2.polylines(img, polys, True, SOURCE_COLOURS.get(src, (255, 255, 0)), t, cv2.LINE_AA)
    names = ["model", "template"] + sorted(set(sources.tolist()) - {"model", "template"})
    items = [(f"{s}: {int(np.sum(sources == s))}", SOURCE_COLOURS.get(s, (255, 255, 0))) for s in names]
    font, fs = cv2.FONT_HERSHEY_SIMPLEX, max(0.35, max(h, w) / 1600)
    th = max(1, int(round(fs * 2)))
    size = [cv2.getTextSize(text, font, fs, th)[0] for text, _ in items]
    lh = max(s[1] for s in size) + int(8 * fs) + 4
    sw = lh - 4  # colour swatch side
    bw = min(w, 8 + sw + 6 + max(s[0] for s in size) + 8)
    bh = min(h, 6 + lh * len(items))
    box = img[:bh, :bw]
    box[:] = (0.35 * box + 0.65 * 255).astype(np.uint8)  # a light panel keeps the text legible on any facade
    for k, (text, col) in enumerate(items):
        y = 4 + k * lh
        cv2.rectangle(img, (8, y + 2), (8 + sw, y + sw), col, -1)
        cv2.putText(img, text, (8 + sw + 6, y + sw), font, fs, (0, 0, 0), th, cv2.LINE_AA)
    return img


def annotated_name(name: str) -> str:
    """The file under images/ of input ``name``: the same name when PNG or JPEG, else + .png."""
    return name if Path(name).suffix.lower() in _WRITABLE else f"{name}.png"


def _encode(img_bgr: np.ndarray, name: str) -> bytes:
    ext = Path(name).suffix.lower()
    params = [cv2.IMWRITE_JPEG_QUALITY, 92] if ext in (".jpg", ".jpeg") else []
    ok, buf = cv2.imencode(ext, img_bgr, params)
    if not ok:
        raise RuntimeError(f"predict: could not encode {name}")
    return buf.tobytes()


# ----------------------------------------------------------------------------- detection
def _find_checkpoint(cfg: DictConfig) -> Path:
    from windowcount.models.checkpoint import resolve_checkpoint

    return resolve_checkpoint(cfg.get("ckpt"), cfg.paths.checkpoint_dir, "predict")


def _run_network(detector, images: list[np.ndarray], kwargs: dict) -> list[Detections]:
    if hasattr(detector, "predict_batch"):
        out = list(detector.predict_batch(images, **kwargs))
    else:
        out = [detector.predict(im, **kwargs) for im in images]
    if len(out) != len(images) or not all(isinstance(d, Detections) for d in out):
        raise TypeError(f"predict: the detector returned {[type(d).__name__ for d in out]} for {len(images)} images, "
                        "expected one windowcount.structures.Detections each")
    return out


def _progress(it, total: int | None, enabled: bool):
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc="predicting", unit="image")


def run_predict(cfg: DictConfig) -> dict:
    """Detect windows in ``cfg.source`` and write the files above; returns predictions.json's dict."""
    import hydra

    from windowcount.detections_csv import write_detections_csv
    from windowcount.eval.coco import CATEGORIES, coco_results
    from windowcount.provenance import SCHEMA_VERSION, provenance

    out_dir = Path(str(cfg.output_dir))
    try:
        items = list_inputs(str(cfg.source))
    except FileNotFoundError as e:
        raise SystemExit(str(e)) from None
    ckpt = _find_checkpoint(cfg)
    try:
        detector = hydra.utils.instantiate(cfg.detector)(str(ckpt))
    except Exception as e:  # the detector module or the model file is not usable
        raise SystemExit(f"predict: the detector could not be loaded from {ckpt} ({type(e).__name__}: {e})") from e
    post = hydra.utils.instantiate(cfg.postproc) if cfg.get("postproc") is not None else None
    if post is not None and getattr(post, "enabled", True) is False:
        post = None  # postproc=off: nothing to call per image
    # keys left null mean the detector's own default; fakes need not accept them
    kwargs = {k: v for k, v in (OmegaConf.to_container(cfg.predict, resolve=True) or {}).items() if v is not None}
    thr = float(cfg.score_threshold)
    batch_size = max(1, int(cfg.batch_size))
    save = bool(cfg.save_images)

    names: list[str] = []
    shapes: list[tuple[int, int]] = []
    dets: list[Detections] = []
    skipped: list[str] = []

    def flush(batch: list[tuple[str, np.ndarray]]) -> None:
        # the network sees the whole batch; thresholding and template matching are per image
        for (name, img), d in zip(batch, _run_network(detector, [im for _, im in batch], kwargs)):
            d = d.select(d.scores >= thr)
            if post is not None:
                d = post(img, d)
            names.append(name)
            shapes.append(img.shape[:2])
            dets.append(d)
            if save:
                an = annotated_name(name)
                atomic_write_bytes(out_dir / "images" / an, _encode(draw_predictions(img, d), an))

    total = _count_frames(items, int(cfg.video_stride)) if cfg.progress else None
    batch: list[tuple[str, np.ndarray]] = []
    for name, img, why in _progress(iter_frames(items, int(cfg.video_stride)), total, bool(cfg.progress)):
        if img is None:
            warnings.warn(f"predict: {name}: {why}; skipped", PredictWarning, stacklevel=2)
            skipped.append(name)
            continue
        batch.append((name, img))
        if len(batch) == batch_size:
            flush(batch)
            batch = []
    if batch:
        flush(batch)

    by_source: dict[str, int] = {}
    for d in dets:
        for s, n in zip(*np.unique(d.sources, return_counts=True)):
            by_source[str(s)] = by_source.get(str(s), 0) + int(n)
    doc = {
        "schema_version": SCHEMA_VERSION,
        "provenance": provenance(config=cfg, models=ckpt),
        "source": str(cfg.source),
        "output_dir": str(out_dir),
        "images": [{"id": i + 1, "file_name": n, "width": int(s[1]), "height": int(s[0])}
                   for i, (n, s) in enumerate(zip(names, shapes))],
        "categories": CATEGORIES,
        "annotations": coco_results(dets, decimals=3),
        "skipped": skipped,
        "windows": {"total": int(sum(len(d) for d in dets)), "by_source": by_source},
    }
    atomic_write_text(out_dir / "predictions.json", json.dumps(doc) + "\n")
    write_detections_csv(out_dir / "detections.csv", dict(zip(names, dets)))
    log.info("%s: %d images, %d windows, %d skipped -> %s", cfg.source, len(names), doc["windows"]["total"], len(skipped), out_dir)
    extra = f", {len(skipped)} skipped" if skipped else ""
    print(f"predict: {len(names)} images, {doc['windows']['total']} windows {by_source}{extra} -> {out_dir}")
    return doc
