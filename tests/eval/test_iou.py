import numpy as np
import pytest

from windowcount.eval.iou import box_overlaps, polygon_area, quad_intersection_pairs, quad_iou, quad_overlaps
from windowcount.structures import boxes_to_quads

SQ = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], np.float64)


def rotate(q: np.ndarray, deg: float, centre=(1.0, 1.0)) -> np.ndarray:
    th = np.deg2rad(deg)
    r = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    c = np.asarray(centre)
    return (q - c) @ r.T + c


def test_square_rotated_45_degrees_is_octagon():
    # Intersection is a regular octagon of area 8 (sqrt 2 - 1); union = 8 - that.
    inter = 8 * (np.sqrt(2) - 1)
    iou = quad_iou(SQ[None], rotate(SQ, 45)[None])[0, 0]
    assert iou == pytest.approx(inter / (8 - inter), abs=1e-12)


@pytest.mark.parametrize("deg", [0, 10, 30, 60, 90, 135])
def test_rotation_matches_raster_estimate(deg):
    b = rotate(SQ, deg, centre=(1.5, 1.2))
    iou = quad_iou(SQ[None], b[None])[0, 0]
    # Independent check: Monte-Carlo-free raster count on a fine grid.
    xs = np.linspace(-1, 4, 601)
    X, Y = np.meshgrid(xs, xs)
    pts = np.stack([X.ravel(), Y.ravel()], 1)

    def inside(q):
        e = np.roll(q, -1, 0) - q
        c = e[None, :, 0] * (pts[:, None, 1] - q[None, :, 1]) - e[None, :, 1] * (pts[:, None, 0] - q[None, :, 0])
        return np.all(c >= 0, 1) | np.all(c <= 0, 1)

    ia, ib = inside(SQ), inside(b)
    assert iou == pytest.approx((ia & ib).sum() / (ia | ib).sum(), abs=0.01)


def test_shifted_identical_nested_and_disjoint():
    assert quad_iou(SQ[None], (SQ + [1, 0])[None])[0, 0] == pytest.approx(1 / 3)
    assert quad_iou(SQ[None], SQ[None])[0, 0] == pytest.approx(1.0)
    assert quad_iou(SQ[None], (SQ * 0.5)[None])[0, 0] == pytest.approx(0.25)
    assert quad_iou(SQ[None], (SQ + [2, 0])[None])[0, 0] == 0.0  # touching edge
    assert quad_iou(SQ[None], (SQ + [5, 5])[None])[0, 0] == 0.0


def test_orientation_independent():
    cw, ccw = SQ, SQ[::-1]
    b = rotate(SQ, 20) + [0.3, 0.1]
    ref = quad_iou(cw[None], b[None])[0, 0]
    for x in (cw, ccw):
        for y in (b, b[::-1]):
            assert quad_iou(x[None], y[None])[0, 0] == pytest.approx(ref, abs=1e-12)


def test_axis_aligned_quads_equal_box_iou():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 50, (40, 2))
    wh = rng.uniform(2, 30, (40, 2))
    boxes = np.concatenate([xy, xy + wh], 1).astype(np.float32)  # boxes_to_quads is float32
    a, b = boxes[:20], boxes[20:]
    np.testing.assert_allclose(quad_iou(boxes_to_quads(a), boxes_to_quads(b)), box_overlaps(a, b), atol=1e-9)
    np.testing.assert_allclose(quad_overlaps(boxes_to_quads(a), boxes_to_quads(b), "iof"),
                               box_overlaps(a, b, "iof"), atol=1e-9)


def test_intersection_pairs_symmetric_and_bounded():
    rng = np.random.default_rng(1)
    c = rng.uniform(0, 10, (200, 1, 2))
    a = np.stack([rotate(SQ * s, d) for s, d in zip(rng.uniform(0.5, 3, 200), rng.uniform(0, 90, 200))]) + c
    b = np.stack([rotate(SQ * s, d) for s, d in zip(rng.uniform(0.5, 3, 200), rng.uniform(0, 90, 200))]) + c + 0.5
    ab, ba = quad_intersection_pairs(a, b), quad_intersection_pairs(b, a)
    np.testing.assert_allclose(ab, ba, atol=1e-9)
    assert np.all(ab <= np.minimum(polygon_area(a), polygon_area(b)) + 1e-9)
    assert np.all(ab >= 0)


def test_empty_inputs():
    assert quad_iou(np.zeros((0, 4, 2)), SQ[None]).shape == (0, 1)
    assert quad_iou(SQ[None], np.zeros((0, 4, 2))).shape == (1, 0)
    assert quad_intersection_pairs(np.zeros((0, 4, 2)), np.zeros((0, 4, 2))).shape == (0,)


def test_degenerate_quad_has_zero_iou():
    line = np.array([[0, 0], [2, 0], [2, 0], [0, 0]], np.float64)
    assert quad_iou(SQ[None], line[None])[0, 0] == 0.0


def test_crossing_and_concave_quads_use_convex_hull():
    from windowcount.eval.iou import convex_hull_quads

    bowtie = SQ[[0, 2, 1, 3]]  # corners in a crossing order: same square
    assert quad_iou(SQ[None], bowtie[None])[0, 0] == pytest.approx(1.0)
    dart = np.array([[0, 0], [2, 0], [1, 0.5], [0, 2]], np.float64)  # hull: triangle of area 2
    assert polygon_area(convex_hull_quads(dart[None]))[0] == pytest.approx(2.0)
    assert quad_iou(SQ[None], dart[None])[0, 0] == pytest.approx(0.5)
    np.testing.assert_allclose(polygon_area(convex_hull_quads(SQ[None])), [4.0])
