"""PostProcessor end to end on synthetic facades, configs, and bad input."""
from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from windowcount.geometry import box_iou
from windowcount.postproc.post_processor import PostProcessor
from windowcount.synthetic.toy_facade import synthetic_facade
from windowcount.structures import Detections, quads_to_boxes


def _no_duplicates(out: Detections, thr: float = 0.3) -> bool:
    iou = box_iou(out.boxes, out.boxes)
    np.fill_diagonal(iou, 0.0)
    return bool((iou <= thr).all())


@pytest.fixture(scope="module")
def facade():
    # 4 storeys x 5 windows on a 960x720 frame, the benchmark's frame size.
    return synthetic_facade(seed=11)


@pytest.mark.parametrize("match_side", [0, 32])
def test_deleted_windows_are_recovered_once_and_nothing_else(facade, match_side):
    img, quads, storey = facade
    gt = quads_to_boxes(quads)
    deleted = np.zeros(len(quads), bool)
    deleted[[1, 3, 6, 7, 8, 9, 12, 13]] = True  # incl. 4 of 5 windows of storey 1
    deleted[15:19] = True  # and all but the last one of storey 3
    det = Detections(quads[~deleted], np.linspace(0.6, 0.95, (~deleted).sum()), "model")
    pp = PostProcessor(match_side=match_side)
    out = pp(img, det)
    # Input windows come first, unchanged.
    n_in = len(det)
    np.testing.assert_array_equal(out.quads[:n_in], det.quads)
    np.testing.assert_array_equal(out.scores[:n_in], det.scores)
    assert (out.sources[:n_in] == "model").all()
    new = out.select(np.arange(n_in, len(out)))
    assert (new.sources == "template").all() and (new.scores >= 0.65).all()
    # Every deleted window is back, nothing appears twice, no template window on the wall.
    assert (box_iou(gt[deleted], out.boxes).max(axis=1) >= 0.5).all()
    assert _no_duplicates(out)
    assert (box_iou(new.boxes, gt).max(axis=1) >= 0.5).all()
    assert len(out) == len(quads)
    assert pp.last_stats.templates == n_in


def test_no_false_window_on_plain_wall():
    present = np.ones(12, bool)
    present[[2, 3, 6, 7]] = False  # right half of storey 0 and left half of storey 1 are bare wall
    img, quads, _ = synthetic_facade(width=800, height=480, storeys=3, per_storey=4, present=present, seed=12)
    # Storey 0 is windows 0, 1; storey 1 is 2, 3 (x = 500, 700); storey 2 is 4..7.
    det = Detections(quads[[0, 2, 4]], [0.9, 0.9, 0.9], "model")
    out = PostProcessor()(img, det)
    assert len(out) == len(quads)
    assert (box_iou(quads_to_boxes(quads), out.boxes).max(axis=1) >= 0.5).all()
    assert _no_duplicates(out)


def test_windows_touching_the_border_are_clipped_and_used(facade):
    img, quads, storey = facade
    x_cut = int(quads[0, :, 0].min()) + 20
    y_cut = int(quads[0, :, 1].min()) + 15
    frame = np.ascontiguousarray(img[y_cut:, x_cut:])
    q = quads - np.array([x_cut, y_cut], np.float32)
    det = Detections(q[:1], [0.9], "model")  # only the window cut by both borders
    pp = PostProcessor()
    out = pp(frame, det)
    assert pp.last_stats.templates == 1
    first_storey = quads_to_boxes(q[storey == 0])
    assert (box_iou(first_storey[1:], out.boxes).max(axis=1) >= 0.5).all()
    assert _no_duplicates(out)


def test_no_detection_and_tiny_windows(facade, caplog):
    img, quads, _ = facade
    pp = PostProcessor()
    out = pp(img, Detections())
    assert len(out) == 0
    tiny = Detections.from_boxes(np.array([[5, 5, 7, 40], [100, 100, 140, 102]]), [0.9, 0.8], "model")
    with caplog.at_level(logging.WARNING, logger="windowcount.postproc.post_processor"):
        out = pp(img, tiny)
    assert len(out) == 2 and pp.last_stats.skipped_small == 2
    assert "2 of 2 windows not used" in caplog.text


@pytest.mark.parametrize("channels", [0, 1, 4])
def test_gray_and_rgba_frames(facade, channels):
    img, quads, _ = facade
    gray = (0.299 * img[..., 0] + 0.587 * img[..., 1] + 0.114 * img[..., 2]).round().astype(np.uint8)
    frame = {0: gray, 1: gray[..., None], 4: np.dstack([img, np.full(img.shape[:2], 200, np.uint8)])}[channels]
    det = Detections(quads[::5], np.full(4, 0.9), "model")  # first window of each storey
    out = PostProcessor()(frame, det)
    assert len(out) == len(quads)
    assert (box_iou(quads_to_boxes(quads), out.boxes).max(axis=1) >= 0.5).all()


def test_disabled_returns_input_unchanged(facade):
    img, quads, _ = facade
    det = Detections(quads[:2], [0.9, 0.8], "model")
    out = PostProcessor(enabled=False)(img, det)
    assert out is det


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="nms_iou"):
        PostProcessor(nms_iou=0.0)
    with pytest.raises(ValueError, match="scales"):
        PostProcessor(scales=[1.0, -1.0])


def test_configs_build_the_post_processor(config_dir, facade):
    img, quads, _ = facade
    det = Detections(quads[::5], np.full(4, 0.9), "model")
    with initialize_config_dir(config_dir=str(config_dir / "postproc"), version_base="1.3"):
        default = compose(config_name="default")
        off = compose(config_name="off")
    assert default._target_ == "windowcount.postproc.post_processor.PostProcessor"
    assert list(default.angles) == [-2.5, 0.0, 2.5] and default.match_threshold == 0.65
    pp = instantiate(default)
    assert isinstance(pp, PostProcessor) and pp.enabled
    assert len(pp(img, det)) == len(quads)
    pp_off = instantiate(off)
    assert not pp_off.enabled and pp_off(img, det) is det


def test_off_is_selectable_from_a_primary_config(config_dir, tmp_path):
    # As an entry point would: a primary config with a postproc group, overridden on the CLI.
    (tmp_path / "root.yaml").write_text(
        "defaults:\n  - postproc: default\n  - _self_\n"
        f"hydra:\n  searchpath:\n    - file://{config_dir}\n"
    )
    with initialize_config_dir(config_dir=str(tmp_path), version_base="1.3"):
        on = compose(config_name="root")
        off = compose(config_name="root", overrides=["postproc=off"])
    assert on.postproc.enabled and not off.postproc.enabled
    assert off.postproc.angles == on.postproc.angles  # off only switches it off


@pytest.mark.parametrize("angle", [2.5, -2.5])
@pytest.mark.parametrize(("seed_window", "strip_margin"), [(2, 0.25), (0, 0.4)])
def test_slightly_rotated_facade_still_matches(facade, angle, seed_window, strip_margin):
    # Whole frame rotated (camera roll): windows are rotated and each storey runs uphill, so a
    # window 4 spacings away sits ~35 px lower; a wider strip covers that from the first window.
    img, quads, storey = facade
    rot = cv2.getRotationMatrix2D((480, 360), angle, 1.0)
    frame = cv2.warpAffine(img, rot, (960, 720), borderMode=cv2.BORDER_REFLECT)
    q = (quads.reshape(-1, 2) @ rot[:, :2].T + rot[:, 2]).reshape(-1, 4, 2).astype(np.float32)
    pick = np.flatnonzero(np.r_[True, storey[1:] != storey[:-1]]) + seed_window
    out = PostProcessor(strip_margin=strip_margin)(frame, Detections(q[pick], np.full(4, 0.9), "model"))
    assert (box_iou(quads_to_boxes(q), out.boxes).max(axis=1) >= 0.5).all()
    assert len(out) == len(q) and _no_duplicates(out)
