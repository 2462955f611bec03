"""The predict task: windows in an image, a folder, a glob or a video -> annotated images, COCO JSON, CSV.

    windowcount predict source=PATH [ckpt=PATH] [postproc=off] [score_threshold=0.4]
        [predict.long_side=640 | predict.window_px=40] [batch_size=4] [video_stride=1]
        [save_images=false] [output_dir=OUT]

Writes into OUT (default the run folder outputs/predict/<date>_<time>):

- ``images/<name>``: each image with its windows drawn as polygons, coloured by source (model,
  template matching), and a legend;
- ``predictions.json``: a COCO results file, the bare list ``COCO.loadRes`` reads: one
  ``{image_id, category_id, bbox [x, y, w, h], score, segmentation (the quad), source}`` a window;
- ``predict.json``: the run's record: ``schema_version``, ``provenance``, the COCO ``images``
  (the ids of predictions.json) and ``categories``, ``skipped`` (unreadable inputs, named),
  ``windows`` (total and per source) and ``files`` (what was written), so
  ``COCO("predict.json").loadRes("predictions.json")`` works;
- ``detections.csv``: ``image,x1,y1,x2,y2,score,source``, the form ``count.py detections=FILE``
  reads (:mod:`windowcount.detections_csv`).

Names: an input's path relative to the inputs' common folder (a folder's images: their file
names); a video's frames ``<video stem>_<frame index:06d>.png``.

OUT is checked for writing before the detector is loaded; a reused OUT loses the files above of
the earlier run first (its images/ files as its predict.json lists them), and the log says which.
"""
from __future__ import annotations

import glob
import json
import logging
import os
import warnings
from time import perf_counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import cv2
import numpy as np
from omegaconf import DictConfig, ListConfig

from windowcount.atomic_io import atomic_write_text
from windowcount.drawing import draw_detections
from windowcount.image_io import IMAGE_EXTS, UnreadableImage, decode_rgb, write_image_atomic
from windowcount.natural_sort import natural_key
from windowcount.progress import progress_bar
from windowcount.structures import Detections, Detector

log = logging.getLogger("predict")

VIDEO_EXTS: tuple[str, ...] = (".mp4", ".avi", ".mov", ".mkv")
_GLOB_CHARS = ("*", "?", "[")
_WRITABLE = (".png", ".jpg", ".jpeg")  # annotated images keep these names; others get .png appended
OUTPUT_FILES = ("predictions.json", "predict.json", "detections.csv")  # besides images/: what a run owns in OUT


class PredictWarning(UserWarning):
    """An input was skipped (always named)."""


@dataclass(frozen=True)
class InputFile:
    path: Path
    name: str  # relative to the inputs' common folder, "/"-separated
    video: bool


def list_inputs(source: str | Path | Sequence[str | Path]) -> list[InputFile]:
    """The files ``source`` stands for, sorted naturally: an image or video file, a folder's
    images, or a glob pattern's images and videos; a list of these (``windowcount predict a.jpg
    b.jpg``): all of their files, once each. Raises FileNotFoundError naming the source."""
    sources = [source] if isinstance(source, (str, Path)) else list(source)
    if not sources:
        raise FileNotFoundError("predict: source is an empty list; give an image, a folder, a glob pattern or a video")
    files = list(dict.fromkeys(f.resolve() for s in sources for f in _files_of(s)))
    root = Path(os.path.commonpath([str(f.parent) for f in files]))
    items = [InputFile(f, f.relative_to(root).as_posix(), f.suffix.lower() in VIDEO_EXTS) for f in files]
    return sorted(items, key=lambda it: natural_key(it.name))


def _files_of(source: str | Path) -> list[Path]:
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
    return files


def _sources(value: Any) -> str | list[str]:
    """predict.yaml's ``source``: one path, or a list of them (several bare paths)."""
    if isinstance(value, (list, tuple, ListConfig)):
        return [str(v) for v in value]
    return str(value)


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
            try:
                yield it.name, decode_rgb(it.path), ""
            except UnreadableImage as e:  # the reason: too large, truncated, not an image
                yield it.name, None, str(e).removeprefix(f"{it.path}: ")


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


# ----------------------------------------------------------------------------- outputs
def annotated_name(name: str) -> str:
    """The file under images/ of input ``name``: the same name when PNG or JPEG, else + .png."""
    return name if Path(name).suffix.lower() in _WRITABLE else f"{name}.png"


def annotated_video_name(video_name: str) -> str:
    """``sub/clip.mp4`` -> ``sub/clip_windows.mp4``: the annotated video, beside predict.json."""
    return f"{video_name.rsplit('.', 1)[0]}_windows.mp4"


class AnnotatedVideos:
    """The annotated frames of each input video written as one MP4 (mp4v) per video under
    ``folder``, at the video's frame rate over ``stride``; a writer is opened at a video's first
    frame and closed at the end (:meth:`close`: the files written, relative to ``folder``)."""

    def __init__(self, folder: Path, items: Sequence[InputFile], stride: int) -> None:
        self.folder, self.stride = folder, max(1, int(stride))
        # a video frame's name is frame_name(video, i): "<video stem>_<6 digits>.png"
        self.of_frame = {frame_name(it.name, 0)[: -len("000000.png")]: it for it in items if it.video}
        self.writers: dict[str, Any] = {}
        self.frames: dict[str, int] = {}

    def video_of(self, frame: str) -> InputFile | None:
        return self.of_frame.get(frame[: -len("000000.png")]) if frame.endswith(".png") else None

    def add(self, item: InputFile, frame_bgr: np.ndarray) -> None:
        wr = self.writers.get(item.name)
        if wr is None:
            cap = cv2.VideoCapture(str(item.path))
            fps = (cap.get(cv2.CAP_PROP_FPS) or 30.0) / self.stride
            cap.release()
            out = self.folder / annotated_video_name(item.name)
            out.parent.mkdir(parents=True, exist_ok=True)
            h, w = frame_bgr.shape[:2]
            wr = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), max(fps, 1.0), (w, h))
            if not wr.isOpened():
                raise SystemExit(f"predict: OpenCV cannot write the MP4 {out} here; give video_output=png "
                                 "(a PNG per frame)")
            self.writers[item.name] = wr
        wr.write(frame_bgr)
        self.frames[item.name] = self.frames.get(item.name, 0) + 1

    def close(self) -> list[dict[str, Any]]:
        for wr in self.writers.values():
            wr.release()
        return [{"source": n, "file": annotated_video_name(n), "frames": self.frames[n]} for n in self.writers]


def earlier_images(out_dir: Path) -> list[str]:
    """The images/ files an earlier run wrote into ``out_dir``, as its predict.json lists them
    (relative to ``out_dir``); none when there is no readable record of saved images, so that
    images/ files no record names are never taken for predict's."""
    try:
        record = json.loads((out_dir / "predict.json").read_text(encoding="utf-8"))
        files = record.get("files") or {}
        videos = [v["file"] for v in files.get("videos") or [] if isinstance(v, dict) and isinstance(v.get("file"), str)
                  and ".." not in Path(v["file"]).parts]
        if files.get("images") != "images/":
            return videos
        return [*videos, *(f"images/{annotated_name(im['file_name'])}" for im in record["images"]
                           if isinstance(im, dict) and isinstance(im.get("file_name"), str))]
    except (OSError, ValueError, AttributeError, KeyError, TypeError):  # no or another file: nothing known
        return []


def predict_record(*, provenance: dict[str, Any], source: str | list[str], out_dir: Path, names: Sequence[str],
                   shapes: Sequence[tuple[int, int]], detections: Sequence[Detections], skipped: Sequence[str],
                   images_saved: bool, videos: Sequence[dict[str, Any]] = ()) -> dict:
    """``predict.json``: the run's record; its ``images`` carry the ids of predictions.json
    (1, 2, ... in the order of ``names``, as :func:`windowcount.eval.coco_metrics.coco_results_text`)."""
    from windowcount.eval.coco_metrics import CATEGORIES, coco_images
    from windowcount.provenance import SCHEMA_VERSION

    by_source: dict[str, int] = {}
    for d in detections:
        for s, n in zip(*np.unique(d.sources, return_counts=True)):
            by_source[str(s)] = by_source.get(str(s), 0) + int(n)
    return {
        "schema_version": SCHEMA_VERSION,
        "provenance": provenance,
        "source": source,
        "output_dir": str(out_dir),
        "images": coco_images(names, shapes),
        "categories": CATEGORIES,
        "skipped": list(skipped),
        "windows": {"total": int(sum(len(d) for d in detections)), "by_source": by_source},
        "files": {"predictions": "predictions.json", "detections": "detections.csv",
                  "images": "images/" if images_saved else None,
                  "videos": list(videos)},  # each input video's annotated MP4 (video_output=mp4)
    }


# ----------------------------------------------------------------------------- detection
def _run_network(detector: Detector, images: list[np.ndarray], kwargs: dict) -> list[Detections]:
    if hasattr(detector, "predict_batch"):  # the optional batch method of windowcount.structures.Detector
        out = list(detector.predict_batch(images, **kwargs))
    else:
        out = [detector.predict(im, **kwargs) for im in images]
    if len(out) != len(images) or not all(isinstance(d, Detections) for d in out):
        raise TypeError(f"predict: the detector returned {[type(d).__name__ for d in out]} for {len(images)} images, "
                        "expected one windowcount.structures.Detections each")
    return out


def batched_detections(frames: Iterator[tuple[str, np.ndarray | None, str]],
                       run_network: Callable[[list[np.ndarray]], list[Detections]],
                       batch_size: int) -> Iterator[tuple[str, np.ndarray | None, Detections | None, str]]:
    """``frames`` (name, image or None, why not) again, each readable one with its detections:
    given out only once its batch of ``batch_size`` has been through ``run_network`` (so a
    progress bar over this counts inference done); unreadable ones (None) at once."""
    batch: list[tuple[str, np.ndarray]] = []
    for name, img, why in frames:
        if img is None:
            yield name, None, None, why
            continue
        batch.append((name, img))
        if len(batch) == batch_size:
            yield from _with_detections(batch, run_network)
            batch = []
    if batch:
        yield from _with_detections(batch, run_network)


def _with_detections(batch: list[tuple[str, np.ndarray]], run_network: Callable[[list[np.ndarray]], list[Detections]]
                     ) -> Iterator[tuple[str, np.ndarray, Detections, str]]:
    for (name, img), d in zip(batch, run_network([im for _, im in batch])):
        yield name, img, d, ""


def run_predict(cfg: DictConfig) -> dict:
    """Detect windows in ``cfg.source`` and write the files above; returns predict.json's dict."""
    from windowcount.pipelines.output_folder import staged_output

    out_dir = Path(str(cfg.output_dir))
    try:
        items = list_inputs(_sources(cfg.source))
    except FileNotFoundError as e:
        raise SystemExit(str(e)) from None
    # before the model loads: a folder in the way is found now; the run is staged, so a failed or
    # interrupted one leaves the earlier run's files whole, and they are replaced when it succeeds
    with staged_output("predict", out_dir, [*OUTPUT_FILES, *earlier_images(out_dir)],
                       folders=["images"] if cfg.save_images else [], keep=[it.path for it in items], log=log) as stage:
        record = _predict_into(cfg, items, stage, out_dir)
    n_windows, by_source = record["windows"]["total"], record["windows"]["by_source"]
    log.info("%s: %d images, %d windows, %d skipped -> %s", cfg.source, len(record["images"]), n_windows,
             len(record.get("skipped", [])), out_dir)
    return record


def _predict_into(cfg: DictConfig, items: list[InputFile], stage: Path, out_dir: Path) -> dict:
    """The detections of ``items`` written into ``stage`` (to be ``out_dir``); predict.json's dict."""
    import hydra

    from windowcount.detections_csv import write_detections_csv
    from windowcount.eval.coco_metrics import coco_results_text
    from windowcount.pipelines.detector_loading import load_detector, predict_options
    from windowcount.provenance import provenance

    save = bool(cfg.save_images)
    detector, ckpt = load_detector(cfg, "predict")
    post = hydra.utils.instantiate(cfg.postproc) if cfg.get("postproc") is not None else None
    if post is not None and getattr(post, "enabled", True) is False:
        post = None  # postproc=off: nothing to call per image
    kwargs = predict_options(cfg.predict)
    thr = float(cfg.score_threshold)
    batch_size = max(1, int(cfg.batch_size))

    names: list[str] = []
    shapes: list[tuple[int, int]] = []
    dets: list[Detections] = []
    skipped: list[str] = []
    stride = int(cfg.video_stride)
    verbose = bool(cfg.get("verbose", False))
    as_mp4 = str(cfg.get("video_output", "mp4")) == "mp4"
    if str(cfg.get("video_output", "mp4")) not in ("mp4", "png"):
        raise SystemExit(f"predict: video_output must be mp4 or png, got {cfg.video_output!r}")
    sink = AnnotatedVideos(stage, items, stride)
    t0 = last = perf_counter()
    total = _count_frames(items, stride) if cfg.progress else None
    results = batched_detections(iter_frames(items, stride), lambda ims: _run_network(detector, ims, kwargs),
                                 batch_size)
    # the bar advances once an image has been through the network, its post-processing and its writing
    for name, img, d, why in progress_bar(results, total, "predicting", bool(cfg.progress), unit="image"):
        if img is None:
            warnings.warn(f"predict: {name}: {why}; skipped", PredictWarning, stacklevel=2)
            skipped.append(name)
            continue
        # the network saw the whole batch; thresholding and template matching are per image
        d = d.select(d.scores >= thr)
        if post is not None:
            d = post(img, d)
        names.append(name)
        shapes.append(img.shape[:2])
        dets.append(d)
        if save:
            video = sink.video_of(name) if as_mp4 else None
            if video is not None:
                sink.add(video, draw_detections(img, d))
            else:
                write_image_atomic(stage / "images" / annotated_name(name), draw_detections(img, d), order="bgr")
        if verbose:
            now = perf_counter()
            print(f"{name}: {len(d)} window{'s' if len(d) != 1 else ''} ({1000 * (now - last):.0f} ms)", flush=True)
            last = now

    seconds = perf_counter() - t0
    videos = sink.close()
    pngs = any(sink.video_of(n) is None or not as_mp4 for n in names)  # a PNG was written under images/
    record = predict_record(provenance=provenance(config=cfg, models=ckpt), source=_sources(cfg.source), out_dir=out_dir,
                            names=names, shapes=shapes, detections=dets, skipped=skipped, images_saved=save and pngs,
                            videos=videos)
    atomic_write_text(stage / "predictions.json", coco_results_text(dets))
    write_detections_csv(stage / "detections.csv", dict(zip(names, dets)))
    atomic_write_text(stage / "predict.json", json.dumps(record, indent=1) + "\n")
    n_windows, by_source = record["windows"]["total"], record["windows"]["by_source"]
    extra = f", {len(skipped)} skipped" if skipped else ""
    per = f", {1000 * seconds / len(names):.0f} ms per image" if names else ""
    print(f"predict: {len(names)} images, {n_windows} windows {by_source}{extra}{per} -> {out_dir}")
    return record
