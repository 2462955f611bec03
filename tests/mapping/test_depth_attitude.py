import cv2
import numpy as np
import pytest

from windowcount.mapping.attitude import estimate_attitude, line_segments
from windowcount.camera import CameraIntrinsics, CameraPose, facade_to_image_homography, project_points
from windowcount.mapping.depth import depth_from_matches, pair_indices, refine_heights, visual_height_steps


def _matches(intr, poses, n=200, seed=0):
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(0, 12, n), np.zeros(n)])
    uv = [project_points(pts, intr, p)[0] for p in poses]
    inside = [(u[:, 0] > 0) & (u[:, 0] < intr.width) & (u[:, 1] > 0) & (u[:, 1] < intr.height) for u in uv]
    return uv, inside


def test_depth_from_feature_shifts_recovers_the_distance():
    intr = CameraIntrinsics()
    hs = np.arange(1.0, 6.0, 0.4)
    poses = [CameraPose(0.0, h, 6.3, -11.5) for h in hs]
    uv, inside = _matches(intr, poses)
    att = np.tile([-11.5, 0.0, 0.0], (len(hs), 1))
    m = [(a, b, uv[a][inside[a] & inside[b]], uv[b][inside[a] & inside[b]]) for a, b in pair_indices(hs)]
    est = depth_from_matches(m, hs, att, intr)
    assert est.pairs > 5 and est.depth_m == pytest.approx(6.3, rel=1e-6)
    # +-3 cm height noise: still within 5 %
    noisy = hs + np.random.default_rng(1).uniform(-0.03, 0.03, len(hs))
    assert depth_from_matches(m, noisy, att, intr).depth_m == pytest.approx(6.3, rel=0.05)
    assert depth_from_matches([], hs, att, intr).depth_m is None


def test_visual_steps_and_height_refinement_fix_a_barometric_drift():
    intr = CameraIntrinsics()
    hs = np.arange(1.0, 9.0, 0.4)
    xs = np.cumsum(np.r_[0, np.full(len(hs) - 1, 0.05)])
    poses = [CameraPose(x, h, 7.0, -11.5) for x, h in zip(xs, hs)]
    uv, inside = _matches(intr, poses, n=400)
    att = np.tile([-11.5, 0.0, 0.0], (len(hs), 1))
    matches = {(k, k + 1): (uv[k][inside[k] & inside[k + 1]], uv[k + 1][inside[k] & inside[k + 1]]) for k in range(len(hs) - 1)}
    steps, ok = visual_height_steps(matches, len(hs), att, intr, 7.0)
    assert ok.all()
    np.testing.assert_allclose(steps[:, 1], np.diff(hs), atol=1e-6)
    np.testing.assert_allclose(steps[:, 0], np.diff(xs), atol=1e-6)
    logged = hs.copy()
    reliable = hs < 6.0  # above: the log drifts (barometer)
    logged[~reliable] -= np.linspace(0.1, 1.0, (~reliable).sum())
    fixed = refine_heights(logged, reliable, steps[:, 1], ok)
    assert np.abs(fixed - hs).max() < 0.1 < 1.0 - 1e-9 <= np.abs(logged - hs).max()


def _segments(intr, pose, rng):
    """Image segments of vertical and horizontal facade lines, plus clutter."""
    segs = []
    for x in np.linspace(-5, 5, 12):  # verticals
        y0 = rng.uniform(0, 4)
        segs.append([[x, y0, 0], [x, y0 + rng.uniform(2, 5), 0]])
    for y in np.linspace(1, 10, 10):  # horizontals
        x0 = rng.uniform(-5, 0)
        segs.append([[x0, y, 0], [x0 + rng.uniform(2, 5), y, 0]])
    segs = np.asarray(segs, float)
    uv = project_points(segs.reshape(-1, 3), intr, pose)[0].reshape(-1, 4) + rng.normal(0, 0.3, (len(segs), 4))
    clutter = rng.uniform(0, 700, (6, 4))
    return np.concatenate([uv, clutter])


@pytest.mark.parametrize("pitch,roll,yaw", [(-11.5, 0.0, 0.0), (-14.0, 1.5, -6.0), (-8.0, -2.0, 9.0)])
def test_attitude_from_vanishing_points(pitch, roll, yaw):
    intr = CameraIntrinsics()
    pose = CameraPose(0.0, 5.0, 7.0, pitch, roll, yaw)
    est = estimate_attitude(_segments(intr, pose, np.random.default_rng(0)), intr)
    assert est[0] == pytest.approx(pitch, abs=0.3)
    assert est[1] == pytest.approx(roll, abs=0.3)
    assert est[2] == pytest.approx(yaw, abs=1.0)


def test_attitude_needs_enough_lines():
    assert all(np.isnan(estimate_attitude(np.zeros((0, 4)), CameraIntrinsics())))


def test_line_segments_find_the_edges_of_a_rendered_facade():
    intr = CameraIntrinsics(480, 360, 460.0, 460.0)
    pose = CameraPose(0.0, 4.0, 7.0, -12.0, 0.0, 4.0)
    # a facade texture of dark window rectangles, 20 px per metre, warped into the camera
    tex = np.full((300, 240), 200, np.uint8)
    for r in range(1, 15, 2):
        for c in range(1, 12, 2):
            tex[300 - (r + 1) * 20 + 4:300 - r * 20, c * 20:(c + 1) * 20] = 40
    a = np.array([[20.0, 0, 120.0], [0, -20.0, 300.0], [0, 0, 1]])  # facade metres -> texture px (X from -6 m)
    h = facade_to_image_homography(intr, pose) @ np.linalg.inv(a)
    img = cv2.warpPerspective(tex, h, (intr.width, intr.height), borderValue=120)
    seg = line_segments(img, min_length_px=15)
    assert len(seg) >= 10
    est = estimate_attitude(seg, intr)
    assert est[0] == pytest.approx(-12.0, abs=0.7)
    assert est[2] == pytest.approx(4.0, abs=1.5)


def test_step_scale_calibrates_the_image_climb_on_trusted_heights():
    from windowcount.mapping.depth import step_scale

    h = np.arange(0.0, 10.0, 0.5)
    reliable = h < 6.0
    steps = np.diff(h) * 0.95  # the image climb at a distance 5 % too small
    ok = np.ones(len(steps), bool)
    assert step_scale(steps, ok, h, reliable) == pytest.approx(1 / 0.95)
    assert step_scale(steps, ok, h, np.zeros(len(h), bool)) == 1.0  # nothing trusted
    assert step_scale(steps * 0.1, ok, h, reliable) == 1.4  # bounded
