"""The speed-ups of template matching change nothing: threads, the argmax over angles taken only at
peaks, the sub-pixel parabola without numpy, the early exits; each against the plain computation."""
from __future__ import annotations

import numpy as np
import pytest

from windowcount.postproc.post_processor import PostProcessor
from windowcount.postproc.template_match import (
    MatchStats, _best_angle, _match_all_angles, _subpixel_one, score_peaks, match_templates, subpixel_offsets,
)
from windowcount.synthetic.toy_facade import synthetic_facade
from windowcount.structures import Detections


def _reference_subpixel(score: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """The per-axis masked form the module had before (kept here as the definition)."""
    xy = np.asarray(xy, np.int64).reshape(-1, 2)
    off = np.zeros(xy.shape, np.float64)
    h, w = score.shape
    for axis, size in ((0, w), (1, h)):
        ok = (xy[:, axis] > 0) & (xy[:, axis] < size - 1)
        p = xy[ok]
        step = np.zeros(2, np.int64)
        step[axis] = 1
        c = score[p[:, 1], p[:, 0]].astype(np.float64)
        lo = score[p[:, 1] - step[1], p[:, 0] - step[0]].astype(np.float64)
        hi = score[p[:, 1] + step[1], p[:, 0] + step[0]].astype(np.float64)
        den = lo - 2.0 * c + hi
        d = np.where(den < -1e-12, 0.5 * (lo - hi) / np.where(den < -1e-12, den, -1.0), 0.0)
        off[ok, axis] = np.clip(d, -0.5, 0.5)
    return off


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (2, 3), (17, 23)])
def test_subpixel_forms_equal_the_reference_bit_for_bit(shape):
    rng = np.random.default_rng(shape[0] * 31 + shape[1])
    score = rng.uniform(-1, 1, shape).astype(np.float32)
    score[0, 0] = score[0, -1]  # flat neighbours: no curvature, offset 0
    ys, xs = np.mgrid[0 : shape[0], 0 : shape[1]]
    xy = np.stack([xs.ravel(), ys.ravel()], axis=1)
    ref = _reference_subpixel(score, xy)
    np.testing.assert_array_equal(subpixel_offsets(score, xy), ref)
    np.testing.assert_array_equal(np.array([_subpixel_one(score, int(x), int(y)) for x, y in xy]), ref)
    assert subpixel_offsets(score, np.zeros((0, 2))).shape == (0, 2)


def test_best_angle_is_the_first_argmax_and_the_score_the_max():
    rng = np.random.default_rng(0)
    strip = rng.integers(0, 256, (40, 120), np.uint8)
    templates = [strip[5:25, 10:30].copy(), strip[5:25, 10:30].copy(), strip[12:32, 60:80].copy()]
    score, maps = _match_all_angles(strip, templates)  # maps 0 and 1 are equal everywhere: ties
    stacked = np.stack(maps)
    np.testing.assert_array_equal(score, stacked.max(axis=0))
    ys, xs = np.mgrid[0 : score.shape[0], 0 : score.shape[1]]
    xy = np.stack([xs.ravel(), ys.ravel()], axis=1)
    np.testing.assert_array_equal(_best_angle(maps, xy), stacked.argmax(axis=0).ravel())
    assert set(np.unique(_best_angle(maps, xy))) <= {0, 2}  # never 1: the tie goes to the first


def test_score_peaks_below_threshold_is_empty_without_work():
    score = np.full((30, 40), 0.2, np.float32)
    assert score_peaks(score, 0.5, (5, 5)).shape == (0, 2)
    score[10, 20] = 0.9
    np.testing.assert_array_equal(score_peaks(score, 0.5, (5, 5)), [[20, 10]])


@pytest.mark.parametrize("kwargs", [{}, {"match_side": 0}, {"scales": [0.9, 1.0], "min_contrast": 0.0}])
def test_threads_give_the_same_candidates_and_stats(kwargs):
    img, quads, _ = synthetic_facade(width=700, height=420, storeys=3, per_storey=5, seed=4)
    keep = np.arange(len(quads)) % 3 != 0  # some windows missed: the templates must find them
    det = Detections(quads[keep], np.linspace(0.9, 0.6, int(keep.sum())), "model")
    base = {"match_side": 32, "refine_side": 64, "min_contrast": 0.5, **kwargs}
    runs = []
    for workers in (1, 3):
        st = MatchStats()
        runs.append((match_templates(img, det, stats=st, workers=workers, **base), st))
    (a, sa), (b, sb) = runs
    assert len(a) > 0 and sa.templates == int(keep.sum())
    np.testing.assert_array_equal(a.quads, b.quads)
    np.testing.assert_array_equal(a.scores, b.scores)
    np.testing.assert_array_equal(a.sources, b.sources)
    assert sa == sb


def test_postprocessor_workers_are_checked_and_passed_on():
    with pytest.raises(ValueError, match="postproc.workers"):
        PostProcessor(workers=0)
    assert PostProcessor(workers=2).settings.workers == 2


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs os.fork")
def test_a_forked_child_makes_its_own_thread_pool():
    """A child forked after the pool started has none of its threads: it must not wait on them."""
    import os

    img, quads, _ = synthetic_facade(width=500, height=300, storeys=2, per_storey=4, seed=1)
    det = Detections(quads[::2], np.full(len(quads[::2]), 0.9), "model")
    parent = match_templates(img, det, workers=2, match_side=32)
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: same candidates, then report and leave at once
        try:
            child = match_templates(img, det, workers=2, match_side=32)
            os.write(w, b"1" if np.array_equal(child.quads, parent.quads) else b"0")
        finally:
            os._exit(0)
    import select

    os.close(w)
    ready, _, _ = select.select([r], [], [], 30)
    if not ready:  # the child hangs on the parent's pool: stop it, then fail
        os.kill(pid, 9)
    got = os.read(r, 1) if ready else b""
    os.waitpid(pid, 0)
    assert got == b"1"
