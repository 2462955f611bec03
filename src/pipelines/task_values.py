"""The numbers a task is given, checked before any work (pure: a composed config in, a message
out): a value that is no number, out of its range, NaN, an empty list, or a size that would need
gigabytes stops the task with one line naming the key, the value and the form expected, instead
of a traceback an hour later (or a 5 GB contact sheet).

One table per task (:data:`RULES`): key -> the rule. Keys absent from a config (another task's,
or an optional node) are skipped; ``None`` is allowed where the rule says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from omegaconf import DictConfig, ListConfig, OmegaConf

__all__ = ["Rule", "RULES", "check_values"]

_MISSING = object()


@dataclass(frozen=True)
class Rule:
    """A number in [lo, hi] (``lo_open``: lo excluded), an integer when ``integer``; ``none``:
    null allowed; ``words``: strings allowed besides numbers (``depth_m: auto``); ``list``: a
    non-empty list (of anything)."""

    lo: float = -math.inf
    hi: float = math.inf
    integer: bool = False
    none: bool = False
    lo_open: bool = False
    words: tuple[str, ...] = ()
    list: bool = False
    choices: tuple[str, ...] = ()  # one of these words (and no number)

    def expected(self) -> str:
        if self.list:
            return "a non-empty list"
        if self.choices:
            return "one of " + " | ".join(self.choices) + (" (or null)" if self.none else "")
        kind = "an integer" if self.integer else "a number"
        left = "(" if self.lo_open else "["
        rng = f" in {left}{self.lo:g}, {self.hi:g}]" if math.isfinite(self.lo) and math.isfinite(self.hi) else \
            (f" {'>' if self.lo_open else '>='} {self.lo:g}" if math.isfinite(self.lo) else
             (f" <= {self.hi:g}" if math.isfinite(self.hi) else ""))
        extra = [*(repr(w) for w in self.words), *(["null"] if self.none else [])]
        return kind + rng + (f" (or {' or '.join(extra)})" if extra else "")


PROB = Rule(0.0, 1.0)
SIZE_PX = Rule(32, 8192, integer=True)  # an input or a picture's side: beyond it, gigabytes
POSITIVE_INT = Rule(1, 10**6, integer=True)

_NETWORK = {"backend": Rule(choices=("torch", "onnxruntime", "openvino")), "device": Rule(choices=("cpu", "cuda", "auto")),
            "score_threshold": PROB, "predict.long_side": Rule(32, 8192, integer=True, none=True),
            "predict.window_px": Rule(4, 1000, lo_open=False, none=True), "batch_size": Rule(1, 256, integer=True),
            "threads": Rule(1, 1024, integer=True, none=True)}
RULES: dict[str, dict[str, Rule]] = {
    "count": {
        **_NETWORK, "peak_threshold": PROB, "pitch_offset_deg": Rule(-90, 90, none=True),
        "depth_m": Rule(0, 100, lo_open=True, none=True, words=("auto",)),
        "facade.width_m": Rule(0, 10000, lo_open=True, none=True), "facade.height_m": Rule(0, 10000, lo_open=True, none=True),
        "panorama.px_per_m": Rule(0, 1000, lo_open=True), "panorama.max_side": Rule(64, 20000, integer=True),
        "detections_sheet.cols": Rule(1, 50, integer=True), "detections_sheet.cell": Rule(32, 2048, integer=True),
        "detections_sheet.max_frames": Rule(1, 10**5, integer=True, none=True),
        "report.frame_side": Rule(64, 4096, integer=True), "report.crop_side": Rule(32, 2048, integer=True),
        "video.step_m": Rule(0, 100, lo_open=True), "video.search": Rule(1, 1000, integer=True),
        "video.max_frames": Rule(2, 10**5, integer=True),
        "mapping.storey_overlap": PROB, "mapping.merge_iou": PROB, "mapping.min_support": PROB,
        "mapping.auto_candidates": Rule(list=True), "depth.fallback_m": Rule(0, 100, lo_open=True),
        "frame_workers": Rule(0, 64, integer=True, none=True),
        "missing_telemetry": Rule(choices=("interpolate", "skip")),
        "pitch_source": Rule(choices=("auto", "telemetry", "fixed", "image"), none=True),
        "method": Rule(choices=("pinhole", "paper"), none=True), "heights": Rule(choices=("visual", "telemetry"), none=True),
        "lateral": Rule(choices=("visual", "none"), none=True), "max_frames": Rule(2, 10**6, integer=True, none=True),
    },
    "predict": {**_NETWORK, "video_stride": POSITIVE_INT, "video_output": Rule(choices=("mp4", "png"))},
    "evaluate": {**_NETWORK, "iou_type": Rule(choices=("quad", "box")), "iou_threshold": Rule(0, 1, lo_open=True), "limit": Rule(1, 10**9, integer=True, none=True),
                 "n_worst": Rule(0, 1000, integer=True)},
    "calibrate": {**_NETWORK, "iou_type": Rule(choices=("quad", "box")), "iou_threshold": Rule(0, 1, lo_open=True), "limit": Rule(1, 10**9, integer=True, none=True)},
    "export": {"format": Rule(choices=("safetensors", "onnx"))},
    "show": {"n": Rule(1, 10000, integer=True), "cols": Rule(1, 100, integer=True), "cell": Rule(16, 4096, integer=True)},
    "synthesize": {"sequences": Rule(1, 10**6, integer=True), "seed": Rule(0, 2**63 - 1, integer=True),
                   "png_compression": Rule(0, 9, integer=True)},
}


def _get(cfg: DictConfig, key: str) -> Any:
    node: Any = cfg
    for part in key.split("."):
        if not isinstance(node, DictConfig) or part not in node:
            return _MISSING
        try:
            node = node[part]
        except Exception:  # an interpolation that resolves only inside Hydra's run: not a number to check
            return _MISSING
    return node


def _as_number(v: Any) -> float | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):  # a command line value OmegaConf kept as text ('0.3' typed as a string)
        try:
            return float(v)
        except ValueError:
            return None
    return None


def check_values(task: str, cfg: DictConfig) -> str | None:
    """The message for the first key of ``RULES[task]`` whose value breaks its rule, else None."""
    for key, rule in RULES.get(task, {}).items():
        v = _get(cfg, key)
        if v is _MISSING:
            continue
        shown = OmegaConf.to_container(v) if isinstance(v, (DictConfig, ListConfig)) else v
        if rule.list:
            if not isinstance(v, (ListConfig, list, tuple)) or len(v) == 0:
                return f"{task}: {key}={shown!r} is not {rule.expected()}"
            continue
        if v is None:
            if rule.none:
                continue
            return f"{task}: {key} is null; expected {rule.expected()}"
        if rule.choices:
            if str(v) not in rule.choices:
                return f"{task}: {key}={shown!r} is not {rule.expected()}"
            continue
        if isinstance(v, str) and v in rule.words:
            continue
        x = _as_number(v)
        if x is None or math.isnan(x):
            return f"{task}: {key}={shown!r} is not a number; expected {rule.expected()}"
        if rule.integer and x != int(x):
            return f"{task}: {key}={shown!r} is not an integer; expected {rule.expected()}"
        low = x <= rule.lo if rule.lo_open else x < rule.lo
        if low or x > rule.hi:
            return f"{task}: {key}={shown!r} is out of range; expected {rule.expected()}"
    return None
