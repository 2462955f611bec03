"""The shipped checkpoint (checkpoints/): loads safely, matches its config, finds windows on real CMP facades."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from windowcount.config import PROJECT_ROOT
from windowcount.eval.detection import evaluate_detections
from windowcount.models.detector import WindowDetector

SHIPPED = PROJECT_ROOT / "checkpoints" / "window_detector.safetensors"
# Fixed CMP images of the cmp *test* split (the model never trained on them), at the inference
# size and operating threshold chosen on the val split (checkpoints/README.md). Issue 8: it must
# find at least 80% of the windows. Measured on these 5 images (132 windows): recall 0.93,
# precision 0.94 (box IoU 0.5, score 0.4).
CMP_IMAGES = 5
MIN_LONG_SIDE = 640
OPERATING_THRESHOLD = 0.4
MIN_RECALL = 0.8
MIN_PRECISION = 0.8


@pytest.fixture(scope="module")
def detector() -> WindowDetector:
    assert SHIPPED.is_file(), f"shipped model missing: {SHIPPED}"
    torch.set_num_threads(1)
    return WindowDetector.from_checkpoint(SHIPPED)


def test_shipped_files_are_small_and_the_config_matches(detector):
    assert SHIPPED.stat().st_size <= 10 * 2**20
    cfg = yaml.safe_load(SHIPPED.with_suffix(".yaml").read_text())
    assert {"backbone", "head", "codec"} <= set(cfg)
    assert detector.config["name"] == cfg["name"]
    assert detector.config["codec"]["input_long_side"] == cfg["codec"]["input_long_side"]
    from safetensors.torch import load_file

    state = load_file(str(SHIPPED))
    net_keys = set(detector.net.state_dict())
    assert set(state) == net_keys  # every tensor of the network, nothing else
    assert all(v.dtype == torch.float16 for v in state.values() if v.is_floating_point())


def test_shipped_model_finds_windows_on_real_cmp_test_images(detector, shared_data):
    from windowcount.datasets.cmp import CmpFacade

    ds = CmpFacade(str(shared_data / "cmp_facade"), split="test")
    samples = [ds[i] for i in range(CMP_IMAGES)]
    preds = [detector.predict(s.image, long_side=MIN_LONG_SIDE) for s in samples]
    m = evaluate_detections(preds, samples, iou_threshold=0.5, score_threshold=OPERATING_THRESHOLD, iou_type="box")
    assert m["recall"] >= MIN_RECALL and m["precision"] >= MIN_PRECISION, m


def test_adaptive_scale_brings_the_windows_near_the_target_width(detector, shared_data):
    """window_px: the input size is chosen so the image's windows come out ~window_px wide; it
    moves a small-window facade up and a large-window one down, and an explicit size wins."""
    from windowcount.datasets.cmp import CmpFacade

    ds = CmpFacade(str(shared_data / "cmp_facade"), split="val")
    for i in range(3):
        s = ds[i]
        gt_w = float(np.median(s.quads[:, :, 0].max(1) - s.quads[:, :, 0].min(1)))
        side = detector.adaptive_long_side(s.image, 40.0)
        at_side = gt_w * side / max(s.image.shape[:2])
        assert 40 / 1.6 <= at_side <= 40 * 1.6, (i, gt_w, side)
    img = ds[0].image
    a = detector.predict(img, long_side=384, window_px=40)
    b = detector.predict(img, long_side=384)
    np.testing.assert_array_equal(a.quads, b.quads)


def test_a_flight_pools_its_frames_to_one_input_size(detector, shared_data):
    """common_long_side (count.py's predict.window_px): windows are measured relative to each
    image's size and pooled, so a frame and its half-size copy agree with the frame alone."""
    import cv2

    from windowcount.datasets.cmp import CmpFacade

    img = CmpFacade(str(shared_data / "cmp_facade"), split="val")[0].image
    half = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
    one = detector.adaptive_long_side(img, 40.0)
    both = detector.common_long_side([img, half], 40.0)
    assert one != detector.codec.input_long_side  # it measured (this facade's windows are small at 384)
    assert abs(both - one) <= 0.25 * one, (one, both)
    assert detector.common_long_side([], 40.0) == detector.codec.input_long_side
    # a long flight is measured on max_images frames, evenly spaced: here the copies alternate
    assert detector.common_long_side([img, half] * 6, 40.0, max_images=3) == detector.common_long_side([img, img, img], 40.0)


def test_the_table_one_pretrained_model_loads_and_is_small():
    """checkpoints/pretrained/source_fpn: the "pre-trained" column of Table I (model card)."""
    path = PROJECT_ROOT / "checkpoints" / "pretrained" / "source_fpn.safetensors"
    assert path.stat().st_size <= 10 * 2**20
    det = WindowDetector.from_checkpoint(path)
    assert det.net.has_offsets and det.codec.decoder == "center"
    from windowcount.models.checkpoint import find_shipped_checkpoint

    assert find_shipped_checkpoint(PROJECT_ROOT / "checkpoints") == SHIPPED  # the default stays the shipped model


PAPER = PROJECT_ROOT / "checkpoints" / "paper_shufflenet.safetensors"


def test_the_paper_network_file_is_the_papers_model_and_finds_windows(shared_data):
    """checkpoints/paper_shufflenet (issue 16): float16, <= 30 MB, model=paper with its tag-grouping
    decoder, not the default model. Measured on the 5 cmp test images (132 windows) at its val best-F1
    points, windows ~30 px (chosen on val): one pass at score 0.38 AP 0.772, recall 0.803, precision
    0.914; with test-time flip and scales [0.8, 1, 1.2] at 0.41 AP 0.836, recall 0.818, precision 0.923."""
    from safetensors.torch import load_file

    from windowcount.datasets.cmp import CmpFacade

    assert PAPER.stat().st_size <= 30 * 2**20
    cfg = yaml.safe_load(PAPER.with_suffix(".yaml").read_text())
    assert cfg["name"] == "paper" and cfg["backbone"] == {"name": "shufflenet_v2", "width": 1.0, "weights": None}
    assert cfg["head"]["neck"] == "none" and not cfg["head"]["offsets"] and cfg["codec"]["decoder"] == "corners"
    assert all(v.dtype == torch.float16 for v in load_file(str(PAPER)).values() if v.is_floating_point())
    assert yaml.safe_load((PROJECT_ROOT / "conf" / "paths" / "default.yaml").read_text())["default_model"] == SHIPPED.name
    torch.set_num_threads(1)
    det = WindowDetector.from_checkpoint(PAPER)
    ds = CmpFacade(str(shared_data / "cmp_facade"), split="test")
    samples = [ds[i] for i in range(CMP_IMAGES)]
    one = evaluate_detections([det.predict(s.image, window_px=30) for s in samples], samples, iou_threshold=0.5,
                              score_threshold=0.38, iou_type="box")
    assert one["recall"] >= 0.7 and one["precision"] >= 0.85 and one["ap"] >= 0.7, one
    tta = evaluate_detections([det.predict(s.image, window_px=30, flip_tta=True, tta_scales=[0.8, 1.0, 1.2]) for s in samples],
                              samples, iou_threshold=0.5, score_threshold=0.41, iou_type="box")
    assert tta["recall"] >= 0.75 and tta["precision"] >= 0.85 and tta["ap"] > one["ap"] + 0.03, tta
