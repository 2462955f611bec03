"""Inference API: ``WindowDetector.from_checkpoint(path).predict(image) -> Detections``.

Two checkpoint forms:
- a Lightning ``.ckpt`` from ``train.py`` (loaded with ``torch.load(weights_only=True)``; its
  hyper-parameters are plain dicts), and
- a shippable pair ``NAME.safetensors`` (half-precision state dict of the network) +
  ``NAME.yaml`` beside it (the model config: backbone, head, codec), made by :func:`export`.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from windowcount.codec.letterbox import apply_letterbox, make_letterbox, to_rgb3
from windowcount.codec.window_codec import CodecConfig, decode
from windowcount.models.checkpoint import read_model_file
from windowcount.models.network import WindowNet, predict_maps
from windowcount.structures import Detections

ADAPTIVE_MIN_WINDOWS = 3  # window_px: fewer confident windows than this in the first pass -> keep the model's size
ADAPTIVE_LONG_SIDE = (256, 1536)  # window_px: bounds of the adapted input long side
ADAPTIVE_PASSES = 2  # window_px: measuring passes at most
ADAPTIVE_MAX_IMAGES = 8  # common_long_side: images (evenly spaced) that measure a set such as a flight


class WindowDetector:
    """The trained network + codec, for single images or batches of original-size RGB images."""

    def __init__(self, net: WindowNet, codec: CodecConfig, device: str | torch.device = "cpu", channels_last: bool = True, name: str = "") -> None:
        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.channels_last = channels_last
        if channels_last:
            self.net = self.net.to(memory_format=torch.channels_last)
        codec.check_network(net.has_offsets)
        self.codec = codec
        self.name = name

    @classmethod
    def from_config(cls, config: dict, state_dict: dict[str, torch.Tensor] | None = None, device: str = "cpu",
                    codec: dict | None = None) -> "WindowDetector":
        """``codec``: decoding keys that override the model's own (e.g. ``{"decoder": "corners"}``)."""
        net = WindowNet(config["backbone"], config["head"])
        if state_dict is not None:
            net.load_state_dict(state_dict, strict=True)
        codec_cfg = CodecConfig.from_dict({**(config.get("codec") or {}), **dict(codec or {})})
        return cls(net, codec_cfg, device, bool(config.get("channels_last", True)), str(config.get("name", "")))

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", codec: dict | None = None) -> "WindowDetector":
        """Load a ``.ckpt`` or ``.safetensors`` (+ its yaml); ``codec`` overrides decoding keys."""
        cfg, sd = read_model_file(path)
        return cls.from_config(cfg, sd, device, codec)

    @property
    def config(self) -> dict:
        return {"codec": self.codec.to_dict(), "name": self.name}

    def _long_side(self, h: int, w: int, long_side: int | None, scale: float | None) -> int:
        if long_side is not None and scale is not None:
            raise ValueError("give either long_side or scale, not both")
        if scale is not None:
            return max(self.codec.pad_multiple, int(round(max(h, w) * scale)))
        return int(long_side or self.codec.input_long_side)

    @torch.no_grad()
    def predict_batch(self, images: Sequence[np.ndarray], long_side: int | None = None, flip_tta: bool = False, scale: float | None = None,
                      score_threshold: float | None = None, window_px: float | None = None) -> list[Detections]:
        """Windows in each image's own pixels (``source="model"``). Images may differ in size;
        grayscale and RGBA are converted to RGB. ``window_px``: adapt the scale to each image (see
        :meth:`predict`)."""
        if len(images) == 0:
            return []
        imgs = [to_rgb3(im) for im in images]
        if window_px is not None and long_side is None and scale is None:  # an explicit size wins
            return [self._predict_adaptive(im, float(window_px), flip_tta, score_threshold) for im in imgs]
        lbs = [make_letterbox(im.shape[0], im.shape[1], self._long_side(im.shape[0], im.shape[1], long_side, scale), self.codec.pad_multiple) for im in imgs]
        ph, pw = max(lb.pad_h for lb in lbs), max(lb.pad_w for lb in lbs)
        batch = np.zeros((len(imgs), ph, pw, 3), np.uint8)
        for k, (im, lb) in enumerate(zip(imgs, lbs)):
            batch[k, : lb.pad_h, : lb.pad_w] = apply_letterbox(im, lb)
        x = torch.from_numpy(batch).to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        hm, tg, off = predict_maps(self.net, x, flip_tta)
        # a lower score threshold than the model's operating one keeps the low-score tail that
        # AP integrates over (evaluate.py); precision/recall are taken at their own threshold
        codec = self.codec if score_threshold is None else dataclasses.replace(self.codec, score_threshold=float(score_threshold))
        return decode(hm, tg, lbs, codec, off)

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
        if not imgs:
            return int(self.codec.input_long_side)
        lo, hi = ADAPTIVE_LONG_SIDE
        side = self.codec.input_long_side
        for _ in range(ADAPTIVE_PASSES):
            found = self.predict_batch(imgs, side, flip_tta)
            rel = np.concatenate([(d.boxes[:, 2] - d.boxes[:, 0]) / max(im.shape[:2]) for d, im in zip(found, imgs)])
            if len(rel) < ADAPTIVE_MIN_WINDOWS:
                break
            new = int(np.clip(round(window_px / max(float(np.median(rel)), 1e-9) / self.codec.pad_multiple) * self.codec.pad_multiple, lo, hi))
            moved = abs(new - side) > 0.25 * side
            side = new
            if not moved:
                break
        return int(side)

    def _predict_adaptive(self, image: np.ndarray, window_px: float, flip_tta: bool, score_threshold: float | None) -> Detections:
        side = self.adaptive_long_side(image, window_px, flip_tta)
        return self.predict_batch([image], side, flip_tta, None, score_threshold)[0]

    def predict(self, image: np.ndarray, long_side: int | None = None, flip_tta: bool = False, scale: float | None = None,
                score_threshold: float | None = None, window_px: float | None = None) -> Detections:
        """Windows in one HxWx3 uint8 RGB image, in its pixels. ``long_side`` (or ``scale``, a
        factor on the image's own size) sets the network input size; default the model's.
        ``window_px`` (when neither is given) adapts the size to the image: a first pass finds the
        windows' width and the last runs where they are ``window_px`` wide (the model's best
        window size, chosen on a val split; images whose windows are far from the training sizes
        gain most).
        ``score_threshold`` overrides the model's decoding threshold."""
        return self.predict_batch([image], long_side, flip_tta, scale, score_threshold, window_px)[0]
