"""Drone views: the homography is the camera's projection, labels follow it, visible-part clipping,
photometric degradations."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from windowcount.datasets import drone_view as dv
from windowcount.structures import boxes_to_quads, order_corners


def _independent_camera(pitch: float, yaw: float, roll: float, target: np.ndarray, dist: float) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera rotation and centre built from the drone's axes, not from camera.py:
    optical axis (sin y cos p, sin p, -cos y cos p), image right horizontal before the roll,
    roll turning image right towards image down."""
    p, y, r = np.deg2rad([pitch, yaw, roll])
    z = np.array([np.sin(y) * np.cos(p), np.sin(p), -np.cos(y) * np.cos(p)])
    x = np.array([np.cos(y), 0.0, np.sin(y)])
    down = np.cross(z, x)
    x, down = np.cos(r) * x + np.sin(r) * down, -np.sin(r) * x + np.cos(r) * down
    r_cw = np.stack([x, down, z])
    centre = np.array([target[0], target[1], 0.0]) - dist / (np.cos(y) * np.cos(p)) * z
    return r_cw, centre


@pytest.mark.parametrize("pitch, yaw, roll", [(-15.0, 25.0, 3.0), (20.0, -30.0, -2.0), (-30.0, -35.0, 0.0)])
def test_homography_is_the_pinhole_projection(pitch: float, yaw: float, roll: float) -> None:
    size, f, m, dist, target = 384, 350.0, 0.02, 8.0, (300.0, 250.0)
    view = dv.make_view(size, f, m, target, dist, pitch, yaw, roll)
    quads = boxes_to_quads(np.array([[250, 200, 290, 260], [310, 240, 350, 300], [200, 300, 240, 360]], np.float32))
    got, depth = dv.apply_homography(view.homography, quads)
    world = np.concatenate([quads.reshape(-1, 2) * [m, -m], np.zeros((12, 1))], 1)
    r_cw, c = _independent_camera(pitch, yaw, roll, np.array(target) * [m, -m], dist)
    k = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]])
    want, _ = cv2.projectPoints(world, cv2.Rodrigues(r_cw)[0], -r_cw @ c, k, None)
    np.testing.assert_allclose(got.reshape(-1, 2), want.reshape(-1, 2), atol=1e-6)
    np.testing.assert_allclose(depth.ravel(), (world - c) @ r_cw[2], rtol=1e-9)  # third component = depth
    centre, _ = dv.apply_homography(view.homography, np.array(target))
    np.testing.assert_allclose(centre, [size / 2, size / 2], atol=1e-9)  # looks at the target
    assert abs(view.pose.depth - dist) < 1e-9


def test_frontal_view_at_unit_scale_is_a_plain_crop() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (200, 240, 3), dtype=np.uint8)
    f, dist = 50.0, 10.0
    view = dv.make_view(64, f, dist / f, (100.0, 80.0), dist, 0.0, 0.0, 0.0)  # f * m / D = 1
    h = view.homography / view.homography[2, 2]
    np.testing.assert_allclose(h, [[1, 0, 32 - 100], [0, 1, 32 - 80], [0, 0, 1]], atol=1e-9)
    out = dv.warp_view(img, view.homography, 64, (0, 0, 0))
    assert np.array_equal(out, img[80 - 32 : 80 + 32, 100 - 32 : 100 + 32])


@pytest.mark.parametrize("scale", [2.0, 0.5])
def test_warped_pixels_land_where_the_quads_go(scale: float) -> None:
    """A bright square's centroid follows its label within a fraction of a pixel, magnified (plain
    warp) and minified (pre-shrunk first): a half-pixel slip in either path is caught."""
    img = np.zeros((400, 400, 3), np.uint8)
    img[150:190, 180:220] = 255
    quad = boxes_to_quads(np.array([[180, 150, 220, 190]], np.float32))
    f, dist = 100.0, 10.0
    view = dv.make_view(128, f, scale * dist / f, (205.0, 170.0), dist, 0.0, 0.0, 0.0)
    out = dv.warp_view(img, view.homography, 128, (0, 0, 0)).astype(np.float64)[..., 0]
    q, keep = dv.project_quads(view.homography, quad)
    ys, xs = np.mgrid[0:128, 0:128] + 0.5
    centroid = np.array([(out * xs).sum(), (out * ys).sum()]) / out.sum()
    np.testing.assert_allclose(centroid, q[0].mean(0), atol=0.05)
    np.testing.assert_allclose(q[0, 1, 0] - q[0, 0, 0], 40 * scale, rtol=1e-6)


def test_minified_views_are_low_passed_first() -> None:
    """One-pixel stripes seen 3x smaller must average to grey, not alias into new stripes."""
    img = np.zeros((300, 300, 3), np.uint8)
    img[:, ::2] = 255
    f, dist = 100.0, 10.0
    view = dv.make_view(64, f, dist / (3 * f), (150.0, 150.0), dist, 0.0, 0.0, 0.0)
    out = dv.warp_view(img, view.homography, 64, (0, 0, 0)).astype(float)
    assert abs(out.mean() - 127.5) < 10 and out.std() < 40  # unfiltered: 0 / 255 stripes, std 127


def _grid_quads() -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(0, 1000, 80.0), np.arange(0, 800, 100.0))
    return boxes_to_quads(np.stack([xs.ravel(), ys.ravel(), xs.ravel() + 50, ys.ravel() + 70], 1).astype(np.float32))


@pytest.mark.parametrize("pitch, yaw, roll", [(p, y, r) for p in (-30.0, 0.0, 30.0) for y in (-35.0, 35.0) for r in (-3.0, 3.0)])
def test_corner_order_survives_poses_in_range(pitch: float, yaw: float, roll: float) -> None:
    quads = _grid_quads()
    view = dv.make_view(384, 0.8 * 384, 0.025, (500.0, 400.0), 5.0, pitch, yaw, roll)
    q, keep = dv.project_quads(view.homography, quads)
    _, depth = dv.apply_homography(view.homography, quads)
    assert np.array_equal(keep, (depth > 0).all(1)) and not keep.all()  # yaw 35 deg at 5 m: some lie behind
    seen = ((q.mean(1) > 0) & (q.mean(1) < 384)).all(1)  # centred in the frame
    assert seen.sum() >= 12
    np.testing.assert_allclose(q[seen], order_corners(q[seen]), atol=1e-4)
    # everywhere in front of the camera the quads stay clockwise (no mirror), even where they are
    # sheared past 45 degrees and the x + y rule of order_corners no longer finds the top-left
    x, y = q[..., 0], q[..., 1]
    assert ((x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum(1) > 0).all()


def test_perspective_has_the_drone_sense() -> None:
    """Looking down (pitch < 0) from above: the upper facade is nearer, its windows wider.
    Yawed right (camera left of its target): windows on the left are the larger ones."""
    quads = _grid_quads()
    width = lambda q: q[:, 1, 0] - q[:, 0, 0]  # noqa: E731
    down = dv.make_view(384, 350, 0.02, (500.0, 400.0), 8.0, -20.0, 0.0, 0.0).homography
    q, _ = dv.project_quads(down, quads)
    top, bottom = q[:, 0, 1] < 100, q[:, 0, 1] > 284
    assert top.any() and bottom.any() and width(q[top]).mean() > 1.05 * width(q[bottom]).mean()
    right = dv.make_view(384, 350, 0.02, (500.0, 400.0), 8.0, 0.0, 25.0, 0.0).homography
    q, _ = dv.project_quads(right, quads)
    left, far = q[:, 0, 0] < 100, q[:, 0, 0] > 284
    assert left.any() and far.any() and width(q[left]).mean() > 1.05 * width(q[far]).mean()


def test_coverage_and_the_horizon() -> None:
    hw = (800, 1000)
    full = dv.make_view(384, 350, 0.02, (500.0, 400.0), 8.0, 0.0, 0.0, 0.0).homography
    assert dv.view_coverage(full, hw, 384) == 1.0
    corner = dv.make_view(384, 350, 0.02, (0.0, 0.0), 8.0, 0.0, 0.0, 0.0).homography
    assert 0.15 < dv.view_coverage(corner, hw, 384) < 0.35  # a quarter of the frame
    past = dv.make_view(384, 350, 0.02, (500.0, 400.0), 8.0, 0.0, 80.0, 0.0).homography
    assert dv.view_coverage(past, hw, 384) == 0.0  # the facade's horizon is in the frame
    with pytest.raises(ValueError, match="do not face the facade"):
        dv.look_at_pose((0.0, 0.0), 8.0, 0.0, 100.0)


def test_sampled_views_size_windows_as_asked() -> None:
    rng = np.random.default_rng(3)
    quads = _grid_quads()
    for _ in range(20):
        v = dv.sample_view(rng, (800, 1000), quads, 384, distance_m=(5, 12), pitch_deg=(0, 0), yaw_deg=(0, 0),
                           roll_deg=(0, 0), focal=(0.8, 1.1), window_m=(1.0, 1.5), window_width=(30, 40), max_upscale=4.0)
        q = v.homography / v.homography[2, 2]
        assert 30 - 1e-6 <= q[0, 0] * 50 <= 40 + 1e-6  # frontal: the 50 px windows become 30-40 px
        assert 5 <= v.pose.depth <= 12


# ----------------------------------------------------------------------------- visible-part labels
def test_clip_to_visible_relabels_cut_windows() -> None:
    s = 100
    quads = np.array([
        [[80, 10], [120, 10], [120, 50], [80, 50]],  # half cut at the right border
        [[96, 60], [136, 60], [136, 90], [96, 90]],  # 90% outside
        [[-10, 10], [20, 13], [22, 40], [-8, 37]],  # slanted, cut at the left
        [[10, 60], [40, 60], [40, 90], [10, 90]],  # inside
        [[70, 90], [90, 90], [90, 120], [70, 120]],  # cut at the bottom
        [[97, 20], [101, 20], [101, 60], [97, 60]],  # 75% inside but 3 px wide
        [[40, 80], [60, 80], [63, 120], [43, 120]],  # slanted, cut at the bottom
    ], np.float32)
    q, keep = dv.clip_to_visible(quads, s, 0.25)
    assert keep.tolist() == [True, False, True, True, True, False, True]
    np.testing.assert_allclose(q[4, 2:], [[61.5, s], [41.5, s]], atol=2e-3)  # slid along the side edges
    np.testing.assert_allclose(q[0, [1, 2], 0], s, atol=2e-3)  # right corners at x = S
    np.testing.assert_array_equal(q[0, [0, 3]], quads[0, [0, 3]])  # left ones kept
    np.testing.assert_allclose(q[0, [1, 2], 1], [10, 50])
    np.testing.assert_allclose(q[1, 0], [0, 10 + 3 * 10 / 30], atol=1e-5)  # slid along the top edge
    np.testing.assert_allclose(q[1, 3], [0, 37 + 3 * 8 / 30], atol=1e-5)
    np.testing.assert_array_equal(q[1, 1:3], quads[2, 1:3])
    np.testing.assert_array_equal(q[2], quads[3])
    np.testing.assert_allclose(q[3, 2:, 1], s, atol=2e-3)  # bottom corners at y = S
    assert (q >= 0).all() and (q < s).all()  # every corner visible to the codec
    np.testing.assert_allclose(q, order_corners(q), atol=1e-4)


def test_clip_to_visible_corner_cut_and_threshold() -> None:
    quad = np.array([[[90, 90], [130, 90], [130, 130], [90, 130]]], np.float32)  # 1/16 inside
    assert not dv.clip_to_visible(quad, 100, 0.25)[1].any()
    q, keep = dv.clip_to_visible(quad, 100, 0.05)
    assert keep.all()
    np.testing.assert_allclose(q[0], [[90, 90], [100, 90], [100, 100], [90, 100]], atol=2e-3)
    empty, k = dv.clip_to_visible(np.zeros((0, 4, 2), np.float32), 100)
    assert empty.shape == (0, 4, 2) and k.shape == (0,)


# ----------------------------------------------------------------------------- photometric
def _photo_image() -> np.ndarray:
    rng = np.random.default_rng(5)
    img = np.full((96, 128, 3), (150, 120, 90), np.uint8)
    img[20:60, 30:70] = (20, 30, 60)
    img[:, 100:] = (240, 235, 230)
    return np.clip(img.astype(int) + rng.integers(-5, 6, img.shape), 0, 255).astype(np.uint8)


def test_photometric_ops_keep_shape_and_change_pixels() -> None:
    img = _photo_image()
    rng = np.random.default_rng(0)
    outs = {
        "motion": dv.motion_blur(img, 15, 30), "defocus": dv.defocus_blur(img, 3), "overcast": dv.overcast(img, 1.0),
        "contrast": dv.low_contrast(img, 0.5), "noise": dv.sensor_noise(img, rng, 6.0), "jpeg": dv.compress(img, 15, 0.5),
        "exposure": dv.exposure(img, 0.5, 1.2),
    }
    for name, out in outs.items():
        assert out.shape == img.shape and out.dtype == np.uint8, name
        assert not np.array_equal(out, img), name
        assert np.abs(out.astype(int) - img).mean() < 40, name  # a degradation, not a new image
    assert np.array_equal(dv.overcast(img, 0.0), img) and np.array_equal(dv.exposure(img, 0.0, 1.0), img)
    assert np.array_equal(dv.low_contrast(img, 1.0), img)
    sat = lambda x: (x.max(-1).astype(int) - x.min(-1)).mean()  # noqa: E731
    assert sat(outs["overcast"]) < 0.6 * sat(img) and outs["overcast"].min() > img.min() + 10  # grey, shadows lifted
    assert outs["contrast"].std() < 0.6 * img.std()
    assert abs((outs["noise"].astype(float) - img).std() - 6.0 * np.sqrt(1 + 0.09)) < 1.5


def test_motion_blur_follows_its_angle() -> None:
    """A dot becomes a streak of the asked length along the asked angle (full-resolution path
    for short kernels, half resolution for long ones)."""
    dot = np.zeros((61, 61, 3), np.uint8)
    dot[30, 30] = 255
    ys, xs = np.mgrid[0:61, 0:61]
    for length in (7.0, 15.0):
        for angle in (0.0, 90.0, 45.0):
            w = dv.motion_blur(dot, length, angle)[..., 0].astype(float)
            w /= w.sum()
            mx, my = (w * xs).sum(), (w * ys).sum()
            cov = np.cov(np.stack([xs.ravel(), ys.ravel()]), aweights=w.ravel())
            evals, evecs = np.linalg.eigh(cov)
            major = evecs[:, 1] * np.sign(evecs[0, 1] + evecs[1, 1] + 1e-9)
            assert abs(mx - 30) < 0.6 and abs(my - 30) < 0.6
            assert abs(np.sqrt(12 * evals[1]) - length) < 0.2 * length, (length, angle)  # uniform streak
            assert np.sqrt(evals[0]) < (0.8 if length < 9 else 1.6), (length, angle)  # thin across (half res: softer)
            want = np.array([np.cos(np.deg2rad(angle)), np.sin(np.deg2rad(angle))])
            assert abs(abs(major @ want) - 1) < 0.02, (length, angle)


def test_a_view_of_an_image_without_windows_upscales_at_most_max_upscale():
    from windowcount.datasets.drone_view import sample_view

    rng = np.random.default_rng(0)
    for _ in range(50):  # a small image: a 10-30 m facade on 60 px would be enlarged ~10x uncapped
        v = sample_view(rng, (40, 60), np.zeros((0, 4, 2), np.float32), 384, distance_m=(5, 12), pitch_deg=(0, 0),
                        yaw_deg=(0, 0), roll_deg=(0, 0), focal=(0.8, 1.1), window_m=(1.0, 1.5),
                        window_width=(20, 100), max_upscale=4.0)
        scale = v.intrinsics.fx * v.metres_per_px / abs(v.pose.depth)  # frontal: output px per source px
        assert 0 < scale <= 4.0 + 1e-6, scale
