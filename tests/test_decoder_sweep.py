"""benchmarks/decoder_sweep.py: the grid parser, and that decoding stored maps reproduces the
detector's own predictions and metrics (shipped model, real cmp val images)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from benchmarks import decoder_sweep as sweep_tool
from windowcount.codec.window_codec import decode
from windowcount.config import PROJECT_ROOT
from windowcount.eval.detection import evaluate_detections
from windowcount.models.detector import WindowDetector

SHIPPED = PROJECT_ROOT / "checkpoints" / "window_detector.safetensors"


def test_parse_grid_reads_lists_and_scalars_and_refuses_unknown_keys():
    grid = sweep_tool.parse_grid(["codec.tag_threshold=[0.5,1,2]", "codec.decoder=center", "codec.missing_corner=[drop,complete]"])
    assert grid == {"tag_threshold": [0.5, 1, 2], "decoder": ["center"], "missing_corner": ["drop", "complete"]}
    with pytest.raises(SystemExit, match="not a codec key"):
        sweep_tool.parse_grid(["codec.tag_treshold=[1]"])


@pytest.fixture(scope="module")
def cmp_val(shared_data):
    from windowcount.datasets.cmp import CmpFacade

    torch.set_num_threads(1)
    ds = CmpFacade(str(shared_data / "cmp_facade"), split="val")
    det = WindowDetector.from_checkpoint(SHIPPED)
    samples = [ds[i] for i in range(3)]
    return det, samples


def test_maps_at_then_decode_is_predict(cmp_val):
    det, samples = cmp_val
    for s in samples[:2]:
        (hm, tg, off), lb = det.maps_at(s.image, 448)
        got = decode(hm, tg, [lb], det.codec, off)[0]
        ref = det.predict(s.image, long_side=448)
        assert len(ref) > 5 and len(got) == len(ref)
        np.testing.assert_allclose(got.quads, ref.quads, atol=1e-4)
        np.testing.assert_allclose(got.scores, ref.scores, atol=1e-6)


def test_sweep_rows_match_evaluate_and_follow_the_grid(cmp_val):
    det, samples = cmp_val
    maps = [det.maps_at(s.image, 448) for s in samples]
    rows = sweep_tool.sweep(det, samples, maps, {"peak_threshold": [det.codec.peak_threshold, 0.9]})
    ref = evaluate_detections([det.predict(s.image, long_side=448, score_threshold=0.05) for s in samples], samples,
                              score_threshold=0.4)
    assert rows[0]["ap50"]["all"] == pytest.approx(ref["ap"], abs=1e-4) and rows[0]["ap50"]["cmp"] == rows[0]["ap50"]["all"]
    assert ref["ap"] > 0.5
    # peaks must clear 0.9 to be decoded: fewer windows found, a lower AP
    assert rows[1]["codec"] == {"peak_threshold": 0.9} and rows[1]["ap50"]["all"] < rows[0]["ap50"]["all"]
    stripped = [dataclasses.replace(s, image=s.image[:0, :0]) for s in samples]
    assert sweep_tool.sweep(det, stripped, maps, {"peak_threshold": [det.codec.peak_threshold]})[0] == rows[0]


def test_test_scale_maps_decode_as_predict_merges_them(cmp_val):
    det, samples = cmp_val
    s = samples[0]
    side = det.adaptive_long_side(s.image, 40, flip_tta=True)
    maps = [det.maps_at(s.image, det.scaled_long_side(side, f), flip_tta=True) for f in (0.75, 1.0)]
    codec = dataclasses.replace(det.codec, score_threshold=0.05)
    got = sweep_tool.decode_sample(maps, codec)
    ref = det.predict(s.image, window_px=40, flip_tta=True, tta_scales=[0.75, 1.0], score_threshold=0.05)
    one = det.predict(s.image, window_px=40, flip_tta=True, score_threshold=0.05)
    assert len(ref) > 5 and len(got) == len(ref) != len(one)
    np.testing.assert_allclose(got.quads, ref.quads, atol=1e-4)
    np.testing.assert_allclose(got.scores, ref.scores, atol=1e-6)
