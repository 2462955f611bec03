"""Property-based tests (hypothesis) of the geometry, the codec and the parsers: invariants that
must hold for every input, not just the hand-picked ones of the unit tests. ``max_examples`` is
kept small so the file runs in seconds; ``derandomize`` makes every run draw the same examples."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from windowcount.codec.letterbox import make_letterbox
from windowcount.codec.window_codec import CodecConfig, decode
from windowcount.detections_csv import (
    DetectionsCSVError, format_detections_csv, parse_legacy, parse_plain, read_detections_csv, write_detections_csv,
)
from windowcount.eval.iou import box_overlaps, quad_iou, quad_overlaps
from windowcount.flights.tello_log import (
    TELLO_FLOAT_KEYS, TELLO_INT_KEYS, TelloLogError, format_log_line, format_state, parse_log_line, parse_raw_state,
    parse_state_dict,
)
from windowcount.geometry import box_area, box_iou
from windowcount.mapping.merge import merge_windows
from windowcount.structures import Detections, boxes_to_quads, order_corners

from tests.codec.test_window_codec import ideal_maps

FAST = settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])

coord = st.floats(-500, 500, allow_nan=False, allow_infinity=False, width=32)
size = st.floats(1.0, 300, allow_nan=False, allow_infinity=False, width=32)


@st.composite
def boxes(draw, min_n: int = 1, max_n: int = 6) -> np.ndarray:
    """(N, 4) boxes x1, y1, x2, y2 with positive width and height."""
    n = draw(st.integers(min_n, max_n))
    x, y = draw(st.lists(coord, min_size=n, max_size=n)), draw(st.lists(coord, min_size=n, max_size=n))
    w, h = draw(st.lists(size, min_size=n, max_size=n)), draw(st.lists(size, min_size=n, max_size=n))
    x, y, w, h = (np.asarray(v, np.float64) for v in (x, y, w, h))
    return np.stack([x, y, x + w, y + h], 1)


# ----------------------------------------------------------------------------- geometry
@FAST
@given(boxes(), boxes())
def test_box_iou_is_symmetric_bounded_and_one_on_itself(a: np.ndarray, b: np.ndarray) -> None:
    ab, ba = box_iou(a, b), box_iou(b, a)
    assert ab.shape == (len(a), len(b))
    np.testing.assert_allclose(ab, ba.T, rtol=0, atol=1e-12)
    assert np.all((ab >= 0) & (ab <= 1 + 1e-12))
    np.testing.assert_allclose(np.diag(box_iou(a, a)), 1.0, atol=1e-9)


@FAST
@given(boxes(), boxes(), coord, coord, st.floats(0.1, 10))
def test_box_iou_is_invariant_under_translation_and_scale(a, b, dx, dy, s) -> None:
    move = np.array([dx, dy, dx, dy])
    np.testing.assert_allclose(box_iou(a + move, b + move), box_iou(a, b), atol=1e-6)
    np.testing.assert_allclose(box_iou(a * s, b * s), box_iou(a, b), atol=1e-6)


@FAST
@given(boxes(), st.floats(0.05, 0.95), st.floats(0.05, 0.95))
def test_a_box_inside_another_has_iou_its_area_ratio(a, fx, fy) -> None:
    w, h = a[:, 2] - a[:, 0], a[:, 3] - a[:, 1]
    inner = np.stack([a[:, 0], a[:, 1], a[:, 0] + fx * w, a[:, 1] + fy * h], 1)
    np.testing.assert_allclose(np.diag(box_iou(inner, a)), fx * fy, rtol=1e-6)
    np.testing.assert_allclose(np.diag(box_overlaps(inner, a, "iof")), 1.0, rtol=1e-6)  # inner lies wholly in a


@FAST
@given(boxes(max_n=5), boxes(max_n=5))
def test_quad_iou_of_axis_aligned_quads_equals_box_iou(a, b) -> None:
    qa, qb = boxes_to_quads(a).astype(np.float64), boxes_to_quads(b).astype(np.float64)
    expected = box_iou(quads_box(qa), quads_box(qb))
    np.testing.assert_allclose(quad_iou(qa, qb), expected, atol=1e-6)
    # corner order does not matter: any cyclic start, either orientation
    np.testing.assert_allclose(quad_iou(np.roll(qa, 1, axis=1), qb[:, ::-1]), expected, atol=1e-6)


def quads_box(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q.min(axis=1), q.max(axis=1)], axis=1)


@st.composite
def convex_quads(draw, max_n: int = 5) -> np.ndarray:
    """Rectangles rotated by up to 30 degrees, corners slightly moved: convex, no ties in x + y."""
    b = draw(boxes(max_n=max_n))
    n = len(b)
    ang = np.radians(np.asarray(draw(st.lists(st.floats(-30, 30), min_size=n, max_size=n))))
    q = boxes_to_quads(b).astype(np.float64)
    c = q.mean(axis=1, keepdims=True)
    cos, sin = np.cos(ang)[:, None], np.sin(ang)[:, None]
    d = q - c
    rot = np.stack([cos * d[..., 0] - sin * d[..., 1], sin * d[..., 0] + cos * d[..., 1]], -1)
    return rot + c


@FAST
@given(convex_quads(), convex_quads())
def test_quad_iou_is_symmetric_bounded_and_one_on_itself(a, b) -> None:
    ab = quad_iou(a, b)
    np.testing.assert_allclose(ab, quad_iou(b, a).T, atol=1e-9)
    assert np.all((ab >= -1e-12) & (ab <= 1 + 1e-9))
    np.testing.assert_allclose(np.diag(quad_iou(a, a)), 1.0, atol=1e-6)
    # the intersection over the first quad's area is at least the IoU
    assert np.all(quad_overlaps(a, b, "iof") >= ab - 1e-9)


@FAST
@given(convex_quads(), st.permutations(range(4)))
def test_order_corners_is_idempotent_and_ignores_the_given_order(q, perm) -> None:
    ordered = order_corners(q)
    np.testing.assert_array_equal(order_corners(ordered), ordered)
    np.testing.assert_array_equal(order_corners(q[:, list(perm)]), ordered)
    # the same four points, first the top-left (smallest x + y), clockwise on the image (y down)
    np.testing.assert_allclose(np.sort(ordered.reshape(len(q), -1), 1), np.sort(q.astype(np.float32).reshape(len(q), -1), 1))
    s = ordered[..., 0] + ordered[..., 1]
    assert np.all(np.argmin(s, axis=1) == 0)
    x, y = ordered[..., 0].astype(np.float64), ordered[..., 1].astype(np.float64)
    signed = 0.5 * np.sum(x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y, axis=1)
    assert np.all(signed > 0)  # positive shoelace with y down = clockwise on screen


# ----------------------------------------------------------------------------- codec
@st.composite
def window_grids(draw) -> tuple[np.ndarray, int, int]:
    """Non-overlapping windows on an image: a grid of cells, a box inside each chosen cell with
    a margin, so windows are at least 16 px wide / tall and at least 16 px apart."""
    rows, cols = draw(st.integers(1, 4)), draw(st.integers(1, 5))
    cw, ch = draw(st.integers(48, 90)), draw(st.integers(48, 90))
    h, w = rows * ch + draw(st.integers(0, 40)), cols * cw + draw(st.integers(0, 40))
    keep = draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    assume(any(keep))
    out = []
    for k, on in enumerate(keep):
        if not on:
            continue
        r, c = divmod(k, cols)
        fx0, fy0 = draw(st.floats(0.1, 0.3)), draw(st.floats(0.1, 0.3))
        fx1, fy1 = draw(st.floats(0.7, 0.9)), draw(st.floats(0.7, 0.9))
        out.append([c * cw + fx0 * cw, r * ch + fy0 * ch, c * cw + fx1 * cw, r * ch + fy1 * ch])
    return np.asarray(out, np.float64), h, w


@SLOW
@given(window_grids(), st.sampled_from([256, 384]))
def test_codec_encode_then_decode_returns_the_windows(grid, long_side) -> None:
    b, h, w = grid
    cfg = CodecConfig(input_long_side=long_side)
    lb = make_letterbox(h, w, long_side)
    # the windows must stay resolvable at the network's stride after the resize
    assume((b[:, 2:] - b[:, :2]).min() * min(lb.scale_x, lb.scale_y) >= 4 * cfg.stride)
    # corners on the outermost map cells get no sub-pixel refinement (no neighbour beyond the
    # edge: up to half a cell off, a known limit); keep them at least one cell inside
    q_in = lb.to_input(boxes_to_quads(b))
    assume(q_in.min() >= 1.5 * cfg.stride and (q_in[..., 0].max() <= lb.pad_w - 1.5 * cfg.stride)
           and q_in[..., 1].max() <= lb.pad_h - 1.5 * cfg.stride)
    quads = boxes_to_quads(b)
    hm, tg = ideal_maps(quads, lb, cfg)
    det = decode(hm, tg, [lb], cfg)[0]
    assert len(det) == len(b)
    iou = box_iou(det.boxes, b)
    assert np.all(iou.max(axis=0) > 0.9), iou.max(axis=0)  # every window found once, closely
    assert sorted(iou.argmax(axis=1).tolist()) == list(range(len(b)))
    err = np.abs(det.quads[iou.argmax(axis=0)] - quads).max() * max(lb.scale_x, lb.scale_y)  # in network-input pixels
    assert err < 1.0, err


# ----------------------------------------------------------------------------- merge (facade plane)
unit = st.floats(0.2, 3.0, allow_nan=False)
pos = st.floats(-5, 5, allow_nan=False)


@st.composite
def plane_boxes(draw, n: int) -> np.ndarray:
    x, y = (np.asarray(draw(st.lists(pos, min_size=n, max_size=n)), np.float64) for _ in range(2))
    w, h = (np.asarray(draw(st.lists(unit, min_size=n, max_size=n)), np.float64) for _ in range(2))
    return np.stack([x, y, x + w, y + h], 1)


@st.composite
def overlapping_pairs(draw) -> np.ndarray:
    """Two boxes, the second the first moved by up to its size and resized: IoU over all of [0, 1]."""
    a = draw(plane_boxes(1))[0]
    w, h = a[2] - a[0], a[3] - a[1]
    dx, dy = draw(st.floats(-1, 1)) * w, draw(st.floats(-1, 1)) * h
    sw, sh = draw(st.floats(0.5, 2)), draw(st.floats(0.5, 2))
    b = np.array([a[0] + dx, a[1] + dy, a[0] + dx + sw * w, a[1] + dy + sh * h])
    return np.stack([a, b])


@FAST
@given(overlapping_pairs(), st.floats(0.05, 0.6), st.floats(0, 1), st.floats(0, 1))
def test_two_frames_boxes_merge_exactly_when_their_iou_exceeds_the_threshold(b, t, s0, s1) -> None:
    iou = float(box_iou(b[:1], b[1:])[0, 0])
    assume(abs(iou - t) > 1e-6)
    res = merge_windows(b, [0, 1], np.array([s0, s1]), iou_threshold=t)
    if iou > t:
        assert len(res.boxes) == 1 and res.support.tolist() == [2] and res.labels.tolist() == [0, 0]
        np.testing.assert_allclose(res.boxes[0], b.mean(axis=0))  # the median of two
        np.testing.assert_allclose(res.scores, [(s0 + s1) / 2])
    else:
        assert len(res.boxes) == 2 and res.support.tolist() == [1, 1] and sorted(res.labels.tolist()) == [0, 1]
        np.testing.assert_allclose(np.sort(res.scores), np.sort([s0, s1]))
    assert res.support.dtype.kind == "i" and res.truncated_only.dtype == bool and not res.truncated_only.any()


@FAST
@given(st.integers(1, 6).flatmap(lambda n: st.tuples(plane_boxes(n), st.lists(st.floats(0, 1), min_size=n, max_size=n, unique=True))))
def test_boxes_of_one_frame_never_merge_and_the_best_seeds_the_first_window(data) -> None:
    b, scores = data
    res = merge_windows(b, np.zeros(len(b), int), np.asarray(scores), iou_threshold=0.01)
    assert len(res.boxes) == len(b) and np.all(res.support == 1)
    assert sorted(res.labels.tolist()) == list(range(len(b)))
    assert res.labels[int(np.argmax(scores))] == 0  # windows in seed order: best score first
    np.testing.assert_allclose(res.boxes[res.labels], b)
    np.testing.assert_allclose(res.scores[res.labels], scores, rtol=1e-12)


@FAST
@given(plane_boxes(1), st.lists(st.tuples(st.floats(0.02, 0.3), st.floats(0.02, 0.3), st.booleans()), min_size=1, max_size=3))
def test_a_window_takes_one_box_per_frame_the_strongest_overlap(seed, frames) -> None:
    """In each later frame two boxes overlap the best box of frame 0: the nearer one joins its
    window, the other is left for a window of its own (a frame never sees one window twice)."""
    w = seed[0, 2] - seed[0, 0]
    boxes, frame, near_idx, far_idx = [seed[0]], [0], [], []
    for f, (d1, d2, swap) in enumerate(frames, start=1):
        assume(abs(d1 - d2) > 0.01)
        near, far = sorted([d1, d2])
        pair = [(seed[0] + np.array([near * w, 0, near * w, 0]), near_idx), (seed[0] + np.array([-far * w, 0, -far * w, 0]), far_idx)]
        for box, where in (pair[::-1] if swap else pair):
            where.append(len(boxes))
            boxes.append(box)
            frame.append(f)
    scores = np.r_[0.9, np.full(len(boxes) - 1, 0.5)]
    res = merge_windows(np.asarray(boxes), np.asarray(frame), scores, iou_threshold=0.1)
    assert res.labels[0] == 0 and all(res.labels[k] == 0 for k in near_idx)
    assert all(res.labels[k] > 0 for k in far_idx)
    assert res.support[0] == len(frames) + 1


@FAST
@given(st.integers(2, 5).flatmap(lambda n: st.tuples(plane_boxes(n), st.lists(st.floats(0, 1), min_size=n, max_size=n, unique=True))))
def test_equal_scores_the_box_nearest_the_image_centre_seeds_first(data) -> None:
    b, cen = data
    res = merge_windows(b, np.zeros(len(b), int), np.full(len(b), 0.7), centrality=np.asarray(cen), iou_threshold=0.01)
    assert res.labels.tolist() == np.argsort(np.argsort(cen)).tolist()  # seed order: smallest centrality first


@FAST
@given(plane_boxes(1), st.floats(0.05, 0.4), st.floats(0.05, 0.4), st.floats(2.0, 4.0))
def test_a_border_cut_box_joins_the_window_it_lies_inside_and_no_other(seed, fx, fy, away) -> None:
    """Boxes cut by the image border (``truncated``) join a whole window when most of their area
    lies inside it, whatever their IoU; windows only ever seen cut are not counted by default."""
    x0, y0, x1, y1 = seed[0]
    w, h = x1 - x0, y1 - y0
    inside = np.array([x0, y0, x0 + fx * w, y0 + fy * h])  # IoU fx * fy < 0.16: below the IoU rule
    outside = inside + np.array([away * w, 0, away * w, 0])  # disjoint from the seed
    b = np.vstack([seed, inside, outside])
    res = merge_windows(b, [0, 1, 2], truncated=np.array([False, True, True]), iou_threshold=0.2, contain_threshold=0.6)
    assert res.labels.tolist() == [0, 0, -1] and len(res.boxes) == 1 and res.support.tolist() == [2]
    np.testing.assert_allclose(res.boxes[0], seed[0])  # the window's box: its whole members only
    kept = merge_windows(b, [0, 1, 2], truncated=np.array([False, True, True]), iou_threshold=0.2,
                         contain_threshold=0.6, count_truncated_only=True)
    assert kept.labels.tolist() == [0, 0, 1] and kept.truncated_only.tolist() == [False, True]


def test_merge_of_nothing_has_the_documented_shapes() -> None:
    degenerate = np.array([[0, 0, 0, 1], [0, 0, 1, 0], [2, 0, 1, 1], [0, 2, 1, 1], [np.nan, 0, 1, 1]], float)  # no area
    for boxes, frame in ((np.zeros((0, 4)), np.zeros(0, int)), (np.full((2, 4), np.nan), np.array([0, 1])),
                         (degenerate, np.arange(5))):
        res = merge_windows(boxes, frame)
        assert res.boxes.shape == (0, 4) and res.support.shape == res.scores.shape == res.truncated_only.shape == (0,)
        assert res.support.dtype.kind == "i" and res.truncated_only.dtype == bool
        assert res.labels.tolist() == [-1] * len(boxes)


# ----------------------------------------------------------------------------- detections CSV
name_chars = st.characters(codec="ascii", categories=("L", "N"), include_characters="_-. ,")
image_names = st.text(name_chars, min_size=1, max_size=20).map(lambda s: s.strip()).filter(lambda s: s and s.lower() != "image")
SOURCES = st.sampled_from(["model", "template", "given"])


@st.composite
def detections_dicts(draw) -> dict[str, Detections]:
    names = draw(st.lists(image_names, min_size=1, max_size=5, unique=True))
    out = {}
    for n in names:
        k = draw(st.integers(1, 4))
        b = draw(boxes(min_n=k, max_n=k))
        scores = np.asarray(draw(st.lists(st.floats(0, 1, width=32), min_size=k, max_size=k)), np.float32)
        src = draw(st.lists(SOURCES, min_size=k, max_size=k))
        out[n] = Detections(boxes_to_quads(b), scores, np.asarray(src))
    return out


def _assert_same(got: dict[str, Detections], want: dict[str, Detections], decimals: int) -> None:
    assert list(got) == list(want)  # names as written, in order of first appearance
    for n in want:
        g, w = got[n], want[n]
        assert len(g) == len(w)
        np.testing.assert_allclose(g.boxes, w.boxes, atol=0.5 * 10.0**-decimals + 1e-4)
        np.testing.assert_allclose(g.scores, w.scores, rtol=1e-5, atol=1e-7)
        assert g.sources.tolist() == w.sources.tolist()


@FAST
@given(detections_dicts(), st.sampled_from([2, 3, 4]))
def test_detections_csv_write_then_read_round_trip(dets, decimals) -> None:
    with tempfile.TemporaryDirectory() as d:
        p = write_detections_csv(Path(d) / "dets.csv", dets, decimals=decimals)
        _assert_same(read_detections_csv(p), dets, decimals)


@FAST
@given(st.lists(st.text(st.characters(codec="ascii", exclude_characters="\r\n"), max_size=40), max_size=6))
def test_detections_csv_parsers_raise_only_their_own_error(lines) -> None:
    """Fuzz: arbitrary lines are parsed or refused with DetectionsCSVError (naming the file)."""
    for parse in (parse_plain, parse_legacy):
        try:
            parsed = parse(lines, "fuzz.csv")
        except DetectionsCSVError as e:
            assert "fuzz.csv" in str(e)
        else:
            assert parsed.boxes.shape == (len(parsed.scores), 4)
            assert np.all(parsed.boxes[:, :2] <= parsed.boxes[:, 2:])  # corners ordered
            assert np.all((parsed.scores >= 0) & (parsed.scores <= 1))


# ----------------------------------------------------------------------------- Tello state
int_val = st.integers(-2000, 70000)
float_val = st.floats(-1e5, 1e5, allow_nan=False, allow_infinity=False)


@st.composite
def tello_states(draw) -> dict[str, float]:
    keys = draw(st.lists(st.sampled_from(TELLO_INT_KEYS + TELLO_FLOAT_KEYS), min_size=1, unique=True))
    return {k: float(draw(int_val)) if k in TELLO_INT_KEYS else draw(float_val) for k in keys}


log_names = st.text(st.characters(codec="ascii", categories=("L", "N"), include_characters="_-. "), min_size=1,
                    max_size=24).map(str.strip).filter(bool)


@FAST
@given(log_names, tello_states())
def test_tello_log_line_format_then_parse_round_trip(image, state) -> None:
    name, parsed = parse_log_line(format_log_line(image, state))
    assert name == image
    assert list(parsed) == list(state) and all(isinstance(v, float) for v in parsed.values())
    for k, v in state.items():
        assert parsed[k] == v, (k, v, parsed[k])  # ints stay exact, floats via repr
    assert parse_state_dict(format_state(state)) == parsed


@FAST
@given(tello_states())
def test_raw_state_string_round_trip(state) -> None:
    text = "".join(f"{k}:{v!r};" for k, v in state.items())
    assert parse_raw_state(text) == state


@FAST
@given(st.text(st.characters(codec="ascii"), max_size=60))
def test_raw_state_parser_raises_only_its_own_error(text) -> None:
    try:
        out = parse_raw_state(text)
    except TelloLogError:
        return
    assert out and all(isinstance(v, float) for v in out.values())


@FAST
@example("{[]: 1}")  # an unhashable key: literal_eval raises TypeError
@given(st.text(st.sampled_from(list("{}[]()'\":, 0123456789.-eahj")), max_size=30))
def test_state_dict_parser_raises_only_its_own_error(text) -> None:
    try:
        out = parse_state_dict(text, "myfile.txt:3")
    except TelloLogError as e:
        assert "myfile.txt:3" in str(e)
        return
    assert isinstance(out, dict) and all(isinstance(v, float) for v in out.values())
