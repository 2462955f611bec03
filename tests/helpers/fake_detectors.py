"""Test doubles for the evaluation pipeline: a tiny synthetic dataset and a fake detector.

The dataset draws white rectangles (the windows) on a dark image; the fake detector really
finds them (connected components), then drops and jitters some as its "checkpoint" says, so
the pipeline is exercised end to end without a trained model.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from windowcount.structures import Detections, FacadeSample, boxes_to_quads


class TinyFacades:
    """``n`` images of 3 buildings; image i has 3-6 windows, the last image also an ignored region."""

    def __init__(self, root: str = "", split: str = "test", n: int = 9, **kwargs) -> None:
        self.root, self.split, self.n = root, split, int(n)

    def __len__(self) -> int:
        return self.n

    def _boxes(self, i: int) -> np.ndarray:
        k = 3 + i % 4
        x = 8 + 30 * np.arange(k)
        return np.stack([x, np.full(k, 10), x + 20, np.full(k, 40)], 1).astype(np.float32)

    def annotations(self, i: int) -> FacadeSample:
        b = self._boxes(i)
        ignore = np.zeros(len(b), bool)
        if i == self.n - 1:
            ignore[-1] = True
        return FacadeSample(np.zeros((0, 0, 3), np.uint8), boxes_to_quads(b), f"{self.root}/img{i:02d}.png",
                            "tiny", f"building_{i % 3}", ignore)

    def __getitem__(self, i: int) -> FacadeSample:
        s = self.annotations(i)
        img = np.full((60, 200, 3), 30, np.uint8)
        for x1, y1, x2, y2 in self._boxes(i).astype(int):
            cv2.rectangle(img, (x1, y1), (x2 - 1, y2 - 1), (255, 255, 255), -1)
        s.image = img
        return s


def find_rectangles(image: np.ndarray) -> np.ndarray:
    n, _, stats, _ = cv2.connectedComponentsWithStats((image[..., 0] > 128).astype(np.uint8))
    st = stats[1:]
    return np.stack([st[:, 0], st[:, 1], st[:, 0] + st[:, 2], st[:, 1] + st[:, 3]], 1).astype(np.float32)


class FakeDetector:
    """``from_checkpoint(path)`` reads ``{"drop": p, "jitter": px, "seed": s}`` from a JSON file."""

    def __init__(self, drop: float, jitter: float, seed: int) -> None:
        self.drop, self.jitter = drop, jitter
        self.rng = np.random.default_rng(seed)
        self.calls: list[dict] = []

    @classmethod
    def from_checkpoint(cls, path: str) -> "FakeDetector":
        cfg = json.loads(Path(path).read_text())
        return cls(float(cfg["drop"]), float(cfg["jitter"]), int(cfg["seed"]))

    def predict(self, image: np.ndarray, long_side=None, flip_tta: bool = False, score_threshold=None, window_px=None) -> Detections:
        self.calls.append({"long_side": long_side, "flip_tta": flip_tta})
        b = find_rectangles(image)
        keep = self.rng.random(len(b)) >= self.drop
        b = b[keep] + self.rng.normal(0, self.jitter, (int(keep.sum()), 4)).astype(np.float32)
        fp = np.array([[150, 45, 170, 58]], np.float32)  # one false positive per image
        b = np.concatenate([b, fp])
        scores = np.concatenate([self.rng.uniform(0.55, 1.0, len(b) - 1), [0.6]])
        return Detections(boxes_to_quads(b), scores, "model")


class FakePostprocessor:
    """Adds every rectangle the detections miss, as ``template`` windows (score 0.7)."""

    def __init__(self, **kwargs) -> None:
        pass

    def __call__(self, image: np.ndarray, detections: Detections) -> Detections:
        b = find_rectangles(image)
        if len(detections):
            from windowcount.geometry import box_iou

            found = box_iou(b, detections.boxes).max(axis=1) >= 0.5
            b = b[~found]
        return Detections.concat([detections, Detections(boxes_to_quads(b), np.full(len(b), 0.7), "template")])


def write_fake_checkpoint(path: Path, drop: float, jitter: float = 1.0, seed: int = 0) -> Path:
    path.write_text(json.dumps({"drop": drop, "jitter": jitter, "seed": seed}))
    return path
