"""Inference API: ``WindowDetector.from_checkpoint(path).predict(image) -> Detections``.

Two checkpoint forms:
- a Lightning ``.ckpt`` from ``train.py`` (loaded with ``torch.load(weights_only=True)``; its
  hyper-parameters are plain dicts), and
- a shippable pair ``NAME.safetensors`` (half-precision state dict of the network) +
  ``NAME.yaml`` beside it (the model config: backbone, head, codec), made by :func:`export`.

The network runs on a backend (:mod:`windowcount.models.backends`): ``torch`` (the PyTorch
network), ``onnxruntime`` or ``openvino`` (``NAME.onnx`` beside the model file). Decoding is numpy
whatever the backend, and this module imports torch only for the ``torch`` backend.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from windowcount.codec.letterbox import Letterbox, apply_letterbox, make_letterbox, to_rgb3
from windowcount.codec.window_codec import CodecConfig, decode, flip_merge, flip_merge_offsets
from windowcount.geometry import nms
from windowcount.models.backends import MapsBackend, check_backend, onnx_backend, resolve_device
from windowcount.models.checkpoint import read_model_config, read_model_file
from windowcount.postproc.nms import suppress_candidates
from windowcount.structures import Detections

ADAPTIVE_MIN_WINDOWS = 3  # window_px: fewer confident windows than this in the first pass -> keep the model's size
ADAPTIVE_LONG_SIDE = (256, 1536)  # window_px: bounds of the adapted input long side
ADAPTIVE_PASSES = 2  # window_px: measuring passes at most
ADAPTIVE_MAX_IMAGES = 8  # common_long_side: images (evenly spaced) that measure a set such as a flight
SMALL_FROM = ("tiles", "tiles_then_normal", "both")  # predict.tiles.small_from
Maps = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]  # a backend's heatmaps, tags, offsets


@dataclasses.dataclass(frozen=True)
class TileConfig:
    """``predict.tiles``: an extra pass for small windows (opt-in; ``None`` / ``tile_scale: null`` = off).

    Besides the normal pass, the image is upscaled ``tile_scale`` x (relative to the normal
    pass's input) and cut into overlapping square tiles of the model's input size; the tiles'
    windows are mapped back. Windows narrower than ``max_window_px`` at the normal pass's input
    scale are small, wider ones come from the normal pass. ``small_from``: ``tiles``, small
    windows come from the tiles only (the normal pass's small ones are dropped: at that size they
    are localised worse); ``tiles_then_normal``, from the tiles, then the normal pass's small
    ones that duplicate none of them (where the tiles missed a window); ``both``, every normal
    window stays and tile windows are added where new. A window that duplicates a kept one (or
    a better one of its own kind) goes. Defaults chosen on cmp val at 384 px
    (benchmarks/tiled_inference.py)."""

    tile_scale: float = 2.0
    max_window_px: float = 40.0  # small = narrower than this (normal-pass input px): where the model is weaker
    small_from: str = "tiles"  # tiles | tiles_then_normal | both: where small windows come from (see above)
    overlap_px: int = 64  # neighbouring tiles share this many upscaled px: a small window lies whole in one
    edge_margin_px: float = 2.0  # a tile window this close to an inner tile edge is cut: its neighbour has it whole
    iou: float = 0.5  # merge: IoU above this with a kept or better tile window = a duplicate
    max_overlap: float = 0.7  # ... as is more than this share of its own area on one (a pane of a big window)
    batch: int = 8  # tiles per network call

    @classmethod
    def from_value(cls, value: "TileConfig | Mapping[str, Any] | None") -> "TileConfig | None":
        """A TileConfig from ``predict.tiles`` (a mapping of its keys); None when off."""
        if value is None or isinstance(value, TileConfig):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"predict.tiles: expected null or a mapping such as {{tile_scale: 2.0}}, got {value!r}")
        d = dict(value)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"predict.tiles: unknown keys {unknown}; expected some of {sorted(known)}")
        if d.get("tile_scale", cls.tile_scale) is None:
            return None
        cfg = cls(**d)
        if not cfg.tile_scale > 1.0:
            raise ValueError(f"predict.tiles.tile_scale must be > 1 (an upscaling), got {cfg.tile_scale}")
        if cfg.small_from not in SMALL_FROM:
            raise ValueError(f"predict.tiles.small_from must be one of {SMALL_FROM}, got {cfg.small_from!r}")
        if cfg.max_window_px <= 0 or cfg.overlap_px < 0 or cfg.batch < 1:
            raise ValueError(f"predict.tiles: max_window_px > 0, overlap_px >= 0 and batch >= 1 expected, got {d}")
        return cfg


def tile_origins(length: int, tile: int, overlap: int) -> np.ndarray:
    """Start offsets of tiles of size ``tile`` covering ``[0, length)``, neighbours sharing at
    least ``overlap`` px, spread evenly, the last ending at ``length`` (one at 0 when it fits)."""
    if overlap >= tile:
        raise ValueError(f"predict.tiles.overlap_px ({overlap}) must be smaller than the tile size ({tile})")
    if length <= tile:
        return np.zeros(1, np.int64)
    n = int(math.ceil((length - overlap) / (tile - overlap)))
    return np.round(np.linspace(0, length - tile, max(n, 2))).astype(np.int64)


def merge_tile_detections(normal: Detections, tiled: Detections, normal_scale: float, cfg: TileConfig) -> Detections:
    """The normal pass's windows and the tile pass's (both in image px) merged by size (see
    :class:`TileConfig`): small = narrower than ``cfg.max_window_px`` at the normal pass's
    input scale (``normal_scale`` input px per image px). The normal windows kept first stay as
    they are; later ones that duplicate a kept window or a better one of theirs go
    (:func:`suppress_candidates`: IoU or share of their own area). Best score first."""
    width = lambda d: (d.boxes[:, 2] - d.boxes[:, 0]) * float(normal_scale)  # noqa: E731
    big_normal = width(normal) >= cfg.max_window_px
    fixed = normal if cfg.small_from == "both" else normal.select(big_normal)
    small = tiled.select(width(tiled) < cfg.max_window_px)
    keep = suppress_candidates(small.boxes, small.scores, fixed.boxes, cfg.iou, cfg.max_overlap)
    out = Detections.concat([fixed, small.select(keep)])
    if cfg.small_from == "tiles_then_normal":  # the tiles' misses, from the normal pass
        rest = normal.select(~big_normal)
        out = Detections.concat([out, rest.select(suppress_candidates(rest.boxes, rest.scores, out.boxes, cfg.iou, cfg.max_overlap))])
    return out.select(np.argsort(-out.scores, kind="stable"))


def check_tta_scales(value: Sequence[float] | None) -> tuple[float, ...]:
    """``predict.tta_scales`` -> its factors; ``(1.0,)`` (one pass) for None."""
    if value is None:
        return (1.0,)
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) == 0:
        raise ValueError(f"predict.tta_scales: expected null or a list of input-size factors such as [0.8, 1.0, 1.2], got {value!r}")
    factors = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and v > 0):
            raise ValueError(f"predict.tta_scales: every factor must be a number > 0, got {value!r}")
        factors.append(float(v))
    return tuple(factors)


def scale_merge_iou(codec: CodecConfig) -> float:
    """The box IoU above which windows of different test scales are one: the codec's ``nms_iou``,
    or 0.5 where that is off (the passes find the same windows again, so they must be merged
    even when one pass's duplicate groups are kept)."""
    return 0.5 if codec.nms_iou is None else float(codec.nms_iou)


def merge_scale_detections(parts: Sequence[Detections], iou: float) -> Detections:
    """The windows of one image found at several input sizes (multi-scale testing, as CornerNet
    evaluates): all of them, duplicates (box IoU above ``iou`` with a better one) suppressed, best first."""
    both = Detections.concat(list(parts))
    if len(both) > 1:
        both = both.select(nms(both.boxes, both.scores, iou))
    return both.select(np.argsort(-both.scores, kind="stable"))


class WindowDetector:
    """The trained network + codec, for single images or batches of original-size RGB images.

    ``net``: a :class:`~windowcount.models.backends.MapsBackend`, or a torch module (run by the
    ``torch`` backend on ``device``)."""

    def __init__(self, net: Any, codec: CodecConfig, device: Any = "cpu", channels_last: bool = True, name: str = "") -> None:
        if hasattr(net, "maps"):
            self.backend: MapsBackend = net
        else:
            from windowcount.models.backend_torch import TorchBackend

            self.backend = TorchBackend(net, device, channels_last)
        codec.check_network(self.backend.has_offsets)
        self.codec = codec
        self.name = name

    @property
    def net(self) -> Any:
        """The torch module of the ``torch`` backend (None on the others)."""
        return getattr(self.backend, "net", None)

    @property
    def device(self) -> Any:
        return getattr(self.backend, "device", "cpu")

    @classmethod
    def from_config(cls, config: dict, state_dict: dict | None = None, device: str = "cpu",
                    codec: dict | None = None, threads: int | None = None) -> "WindowDetector":
        """The ``torch`` backend; ``codec``: decoding keys that override the model's own (e.g.
        ``{"decoder": "corners"}``)."""
        from windowcount.models.backend_torch import TorchBackend
        from windowcount.models.network import WindowNet

        net = WindowNet(config["backbone"], config["head"])
        if state_dict is not None:
            net.load_state_dict(state_dict, strict=True)
        backend = TorchBackend(net, device, bool(config.get("channels_last", True)), threads)
        return cls(backend, cls._codec(config, codec), name=str(config.get("name", "")))

    @staticmethod
    def _codec(config: dict, codec: dict | None) -> CodecConfig:
        return CodecConfig.from_dict({**(config.get("codec") or {}), **dict(codec or {})})

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", codec: dict | None = None, backend: str = "torch",
                        threads: int | None = None) -> "WindowDetector":
        """Load a ``.ckpt`` or ``.safetensors`` (+ its yaml); ``codec`` overrides decoding keys.
        ``backend``: torch | onnxruntime | openvino (the last two run ``NAME.onnx`` beside the
        model file, exported once when missing); ``threads``: the backend's CPU threads (None:
        its default). ``device``: cpu | cuda | auto (``models.backends.resolve_device``: onnxruntime's
        CUDA provider when installed; cuda where the backend has none is an error saying so)."""
        check_backend(str(backend))
        if backend == "torch":
            cfg, sd = read_model_file(path)
            return cls.from_config(cfg, sd, resolve_device(str(device), "torch"), codec, threads)
        cfg = read_model_config(path)
        codec_cfg = cls._codec(cfg, codec)
        return cls(onnx_backend(str(backend), path, threads, int(codec_cfg.input_long_side), device=str(device)), codec_cfg,
                   name=str(cfg.get("name", "")))

    @property
    def config(self) -> dict:
        return {"codec": self.codec.to_dict(), "name": self.name}

    def _long_side(self, h: int, w: int, long_side: int | None, scale: float | None) -> int:
        if long_side is not None and scale is not None:
            raise ValueError("give either long_side or scale, not both")
        if scale is not None:
            return max(self.codec.pad_multiple, int(round(max(h, w) * scale)))
        return int(long_side or self.codec.input_long_side)

    def _thresholded(self, score_threshold: float | None) -> CodecConfig:
        # a lower score threshold than the model's operating one keeps the low-score tail that
        # AP integrates over (evaluate.py); precision/recall are taken at their own threshold
        return self.codec if score_threshold is None else dataclasses.replace(self.codec, score_threshold=float(score_threshold))

    def _letterboxed(self, imgs: Sequence[np.ndarray], long_side: int | None, scale: float | None) -> tuple[np.ndarray, list[Letterbox]]:
        """RGB images -> one zero-padded (B, H, W, 3) uint8 batch and each image's letterbox."""
        lbs = [make_letterbox(im.shape[0], im.shape[1], self._long_side(im.shape[0], im.shape[1], long_side, scale), self.codec.pad_multiple) for im in imgs]
        ph, pw = max(lb.pad_h for lb in lbs), max(lb.pad_w for lb in lbs)
        batch = np.zeros((len(imgs), ph, pw, 3), np.uint8)
        for k, (im, lb) in enumerate(zip(imgs, lbs)):
            batch[k, : lb.pad_h, : lb.pad_w] = apply_letterbox(im, lb)
        return batch, lbs

    def predict_batch(self, images: Sequence[np.ndarray], long_side: int | None = None, flip_tta: bool = False, scale: float | None = None,
                      score_threshold: float | None = None, window_px: float | None = None,
                      tiles: TileConfig | Mapping[str, Any] | None = None,
                      tta_scales: Sequence[float] | None = None) -> list[Detections]:
        """Windows in each image's own pixels (``source="model"``). Images may differ in size;
        grayscale and RGBA are converted to RGB. ``window_px``: adapt the scale to each image (see
        :meth:`predict`); ``tiles``: the opt-in small-window pass (:class:`TileConfig`);
        ``tta_scales``: multi-scale testing (see :meth:`predict`)."""
        tile_cfg = TileConfig.from_value(tiles)
        factors = check_tta_scales(tta_scales)
        if len(images) == 0:
            return []
        imgs = [to_rgb3(im) for im in images]
        if window_px is not None and long_side is None and scale is None:  # an explicit size wins
            return [self._predict_adaptive(im, float(window_px), flip_tta, score_threshold, tile_cfg, factors) for im in imgs]
        if factors != (1.0,):  # one batch per factor, on the size given (a scale, a long side or the model's)
            if scale is not None and long_side is None:
                parts = [self.predict_batch(imgs, None, flip_tta, scale * f, score_threshold, tiles=tile_cfg) for f in factors]
            else:
                base = int(long_side or self.codec.input_long_side)
                parts = [self.predict_batch(imgs, self.scaled_long_side(base, f), flip_tta, scale, score_threshold, tiles=tile_cfg) for f in factors]
            return [merge_scale_detections(found, scale_merge_iou(self.codec)) for found in zip(*parts)]
        batch, lbs = self._letterboxed(imgs, long_side, scale)
        out = self._run(batch, lbs, self._thresholded(score_threshold), flip_tta)
        return self._with_tiles(imgs, lbs, out, tile_cfg, flip_tta, score_threshold)

    def _with_tiles(self, imgs: Sequence[np.ndarray], lbs: Sequence[Letterbox], out: list[Detections], tile_cfg: TileConfig | None,
                    flip_tta: bool, score_threshold: float | None) -> list[Detections]:
        if tile_cfg is None:
            return out
        tiled = self.tile_pass(imgs, lbs, tile_cfg, flip_tta, score_threshold)
        return [merge_tile_detections(d, t, lb.scale_x, tile_cfg) for d, t, lb in zip(out, tiled, lbs)]

    def _maps(self, batch: np.ndarray, flip_tta: bool) -> Maps:
        """The backend's maps of a (B, H, W, 3) uint8 batch, merged with those of its mirror if
        ``flip_tta``."""
        hm, tg, off = self.backend.maps(batch)
        if flip_tta:
            hm_f, tg_f, off_f = self.backend.maps(np.ascontiguousarray(batch[:, :, ::-1]))
            hm, tg = flip_merge(hm, tg, hm_f, tg_f)
            off = None if off is None else flip_merge_offsets(off, off_f)
        return hm, tg, off

    def maps_at(self, image: np.ndarray, long_side: int | None = None, flip_tta: bool = False) -> tuple[Maps, Letterbox]:
        """The network's maps (heatmaps, tags, offsets; batch of one) of one image at ``long_side``
        (default the model's) and its letterbox: :func:`decode` turns them into windows with any
        codec config, so decoding choices can be compared on one network pass."""
        batch, lbs = self._letterboxed([to_rgb3(image)], long_side, None)
        return self._maps(batch, flip_tta), lbs[0]

    def _decode(self, maps: Maps, lbs: Sequence[Letterbox], codec: CodecConfig) -> list[Detections]:
        hm, tg, off = maps
        return decode(hm, tg, list(lbs), codec, off)

    def _run(self, batch: np.ndarray, lbs: Sequence[Letterbox], codec: CodecConfig, flip_tta: bool) -> list[Detections]:
        """One network pass over a (B, H, W, 3) uint8 batch, decoded through ``lbs``."""
        return self._decode(self._maps(batch, flip_tta), lbs, codec)

    def tile_pass(self, images: Sequence[np.ndarray], lbs: Sequence[Letterbox], tiles: TileConfig | Mapping[str, Any],
                  flip_tta: bool = False, score_threshold: float | None = None) -> list[Detections]:
        """The tiles' windows of each RGB image, in its pixels, before the size filter and the
        merge (:func:`merge_tile_detections`): the image resized to ``tile_scale`` x its normal
        input size (``lbs``, the normal pass's letterboxes), cut into overlapping tiles of the
        model's input size; windows cut by an inner tile edge are dropped (the overlap gives the
        neighbour the whole window) and duplicates between tiles are left to the merge."""
        cfg = TileConfig.from_value(tiles)
        if cfg is None:
            raise ValueError("tile_pass: tiles is off (tile_scale: null)")
        codec = self._thresholded(score_threshold)
        side = int(math.ceil(self.codec.input_long_side / self.codec.pad_multiple)) * self.codec.pad_multiple
        unit = Letterbox(side, side, 1.0, 1.0, side, side, side, side)  # a tile is its own network input
        crops, owner, origin, ups = [], [], [], []
        for i, (im, lb) in enumerate(zip(images, lbs)):
            up_lb = make_letterbox(im.shape[0], im.shape[1], max(1, int(round(max(lb.in_h, lb.in_w) * cfg.tile_scale))), 1)
            up = apply_letterbox(im, up_lb)
            ups.append(up_lb)
            for y0 in tile_origins(up.shape[0], side, cfg.overlap_px):
                for x0 in tile_origins(up.shape[1], side, cfg.overlap_px):  # a few tiles per image, not pixels
                    crop = np.zeros((side, side, 3), np.uint8)
                    part = up[y0 : y0 + side, x0 : x0 + side]
                    crop[: part.shape[0], : part.shape[1]] = part
                    crops.append(crop)
                    owner.append(i)
                    origin.append((x0, y0, up.shape[1], up.shape[0]))
        found: list[Detections] = []
        for a in range(0, len(crops), cfg.batch):
            chunk = np.stack(crops[a : a + cfg.batch])
            found += self._run(chunk, [unit] * len(chunk), codec, flip_tta)
        per_image: list[list[Detections]] = [[] for _ in images]
        m = float(cfg.edge_margin_px)
        for d, i, (x0, y0, w, h) in zip(found, owner, origin):
            b = d.boxes
            cut = (((b[:, 0] < m) & (x0 > 0)) | ((b[:, 1] < m) & (y0 > 0))
                   | ((b[:, 2] > side - m) & (x0 + side < w)) | ((b[:, 3] > side - m) & (y0 + side < h)))
            d = d.select(~cut)
            q = (d.quads + np.array([x0, y0], np.float32)) / np.array([ups[i].scale_x, ups[i].scale_y], np.float32)
            per_image[i].append(Detections(q, d.scores, d.sources))
        return [Detections.concat(p) for p in per_image]

    def adaptive_long_side(self, image: np.ndarray, window_px: float, flip_tta: bool = False) -> int:
        """The input long side at which this image's windows are about ``window_px`` wide (see
        :meth:`common_long_side`, of which this is the one-image case)."""
        return self.common_long_side([image], window_px, flip_tta)

    def common_long_side(self, images: Sequence[np.ndarray], window_px: float, flip_tta: bool = False,
                         max_images: int = ADAPTIVE_MAX_IMAGES) -> int:
        """One input long side at which the windows of all ``images`` (e.g. frames of one
        flight, measured on at most ``max_images`` of them, evenly spaced) are about
        ``window_px`` wide. A pass at the model's own size measures the median
        width, relative to each image's long side, of the windows it is confident of (score >=
        ``codec.score_threshold``), pooled over the images, and rescales; while that moves the size
        by more than a quarter, one more pass measures again at the new size (windows too small to
        be seen in the first pass bias it up), ``ADAPTIVE_PASSES`` passes at most. With fewer than
        ``ADAPTIVE_MIN_WINDOWS`` confident windows in all the size stays (pooling frames is what
        lets a flight whose frames show 1-2 windows each adapt). Clamped to ``ADAPTIVE_LONG_SIDE``."""
        imgs = [to_rgb3(im) for im in list(images)[:: max(1, -(-len(images) // max(1, int(max_images))))]]
        return self._measure_long_side(imgs, window_px, flip_tta)[0]

    def _measure_long_side(self, imgs: list[np.ndarray], window_px: float,
                           flip_tta: bool) -> tuple[int, tuple[int, Maps, list[Letterbox]] | None]:
        """:meth:`common_long_side` on RGB images; also the last measuring pass (its long side, maps
        and letterboxes), which a final pass at that size reuses."""
        if not imgs:
            return int(self.codec.input_long_side), None
        lo, hi = ADAPTIVE_LONG_SIDE
        side = self.codec.input_long_side
        last = None
        for _ in range(ADAPTIVE_PASSES):
            batch, lbs = self._letterboxed(imgs, side, None)
            maps = self._maps(batch, flip_tta)
            last = (int(side), maps, lbs)
            found = self._decode(maps, lbs, self.codec)
            rel = np.concatenate([(d.boxes[:, 2] - d.boxes[:, 0]) / max(im.shape[:2]) for d, im in zip(found, imgs)])
            if len(rel) < ADAPTIVE_MIN_WINDOWS:
                break
            new = int(np.clip(round(window_px / max(float(np.median(rel)), 1e-9) / self.codec.pad_multiple) * self.codec.pad_multiple, lo, hi))
            moved = abs(new - side) > 0.25 * side
            side = new
            if not moved:
                break
        return int(side), last

    def scaled_long_side(self, side: int, factor: float) -> int:
        """``factor`` x the input long side ``side``, on the padding grid (``side`` itself at 1)."""
        if factor == 1.0:
            return int(side)
        pad = self.codec.pad_multiple
        return max(pad, int(round(side * factor / pad)) * pad)

    def _predict_adaptive(self, image: np.ndarray, window_px: float, flip_tta: bool, score_threshold: float | None,
                          tiles: TileConfig | None = None, factors: tuple[float, ...] = (1.0,)) -> Detections:
        side, last = self._measure_long_side([image], window_px, flip_tta)  # measured without tiles
        if factors != (1.0,):
            parts = [self._predict_at(image, self.scaled_long_side(side, f), last, flip_tta, score_threshold, tiles) for f in factors]
            return merge_scale_detections(parts, scale_merge_iou(self.codec))
        return self._predict_at(image, side, last, flip_tta, score_threshold, tiles)

    def _predict_at(self, image: np.ndarray, side: int, last: tuple[int, Maps, list[Letterbox]] | None, flip_tta: bool,
                    score_threshold: float | None, tiles: TileConfig | None) -> Detections:
        """One RGB image's windows at input long side ``side``; ``last``: the last measuring pass."""
        if last is None or last[0] != side:
            return self.predict_batch([image], side, flip_tta, None, score_threshold, tiles=tiles)[0]
        # the final pass would run the network on the very batch of the last measuring pass: decode
        # its maps again at the final threshold instead (the same windows, one network pass fewer)
        _, maps, lbs = last
        out = self._decode(maps, lbs, self._thresholded(score_threshold))
        return self._with_tiles([image], lbs, out, tiles, flip_tta, score_threshold)[0]

    def predict(self, image: np.ndarray, long_side: int | None = None, flip_tta: bool = False, scale: float | None = None,
                score_threshold: float | None = None, window_px: float | None = None,
                tiles: TileConfig | Mapping[str, Any] | None = None, tta_scales: Sequence[float] | None = None) -> Detections:
        """Windows in one HxWx3 uint8 RGB image, in its pixels. ``long_side`` (or ``scale``, a
        factor on the image's own size) sets the network input size; default the model's.
        ``window_px`` (when neither is given) adapts the size to the image: a first pass finds the
        windows' width and the last runs where they are ``window_px`` wide (the model's best
        window size, chosen on a val split; images whose windows are far from the training sizes
        gain most).
        ``score_threshold`` overrides the model's decoding threshold.
        ``tiles`` (off by default): also run the image upscaled in overlapping tiles and add the
        small windows found there (:class:`TileConfig`, e.g. ``{"tile_scale": 2.0}``).
        ``tta_scales`` (off by default; e.g. ``[0.8, 1.0, 1.2]``): multi-scale testing -- one pass
        at each factor x the input size chosen above, windows merged by NMS
        (:func:`merge_scale_detections`); the cost grows with the sum of the factors squared."""
        return self.predict_batch([image], long_side, flip_tta, scale, score_threshold, window_px, tiles, tta_scales)[0]
