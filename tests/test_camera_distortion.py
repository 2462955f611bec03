"""Lens distortion undone on pixels and boxes (``windowcount.camera.undistort_*``): points put
through OpenCV's forward lens model come back where a pinhole camera sees them."""
import cv2
import numpy as np
import pytest

from windowcount.camera import CameraIntrinsics, undistort_boxes, undistort_pixels

CAM = CameraIntrinsics(960, 720, 920.0, 915.0, 482.0, 357.0)
WIDE = np.array([-0.28, 0.11, 0.0012, -0.0009, -0.02])  # a wide lens: ~25 px of barrel at the corners


def distort(pixels: np.ndarray, cam: CameraIntrinsics, dist: np.ndarray) -> np.ndarray:
    """Ideal pinhole pixels (N, 2) -> as the lens shows them (cv2.projectPoints of their rays)."""
    cx, cy = cam.principal_point
    rays = np.c_[(pixels[:, 0] - cx) / cam.fx, (pixels[:, 1] - cy) / cam.fy, np.ones(len(pixels))]
    out, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.K, dist)
    return out.reshape(-1, 2)


def test_projected_points_come_back_sub_pixel():
    grid = np.stack(np.meshgrid(np.linspace(0, 959, 11), np.linspace(0, 719, 9)), -1).reshape(-1, 2)
    seen = distort(grid, CAM, WIDE)
    assert np.abs(seen - grid).max() > 10  # the lens moves the corners by many pixels
    back = undistort_pixels(seen, CAM, WIDE)
    assert back.shape == grid.shape and np.abs(back - grid).max() < 1e-3
    # any leading shape, e.g. (N, 4, 2) quads; 4 coefficients mean k3 = 0
    quads = seen[:8].reshape(2, 4, 2)
    assert undistort_pixels(quads, CAM, WIDE).shape == (2, 4, 2)
    np.testing.assert_allclose(undistort_pixels(distort(grid, CAM, WIDE[:4]), CAM, WIDE[:4]), grid, atol=1e-3)


def test_none_and_zero_are_the_identity_and_nan_stays_nan():
    px = np.array([[1.0, 2.0], [900.5, 700.25]])
    for d in (None, np.zeros(5)):
        out = undistort_pixels(px, CAM, d)
        assert np.array_equal(out, px) and out is not px
        assert np.array_equal(undistort_boxes(np.array([[1, 2, 3, 4.0]]), CAM, d), [[1, 2, 3, 4.0]])
    out = undistort_pixels(np.array([[np.nan, 5.0], [480.0, 360.0]]), CAM, WIDE)
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()
    assert undistort_pixels(np.zeros((0, 2)), CAM, WIDE).shape == (0, 2)
    assert undistort_boxes(np.zeros((0, 4)), CAM, WIDE).shape == (0, 4)


def test_boxes_take_the_mean_of_their_corners():
    ideal = np.array([[40.0, 30.0, 160.0, 210.0], [430.0, 300.0, 530.0, 420.0], [800.0, 560.0, 950.0, 715.0]])
    x1, y1, x2, y2 = ideal.T
    corners = np.stack([np.c_[x1, y1], np.c_[x2, y1], np.c_[x2, y2], np.c_[x1, y2]], 1).reshape(-1, 2)
    seen = distort(corners, CAM, WIDE).reshape(-1, 4, 2)
    # the box a detector reports around the distorted window: its hull
    detected = np.c_[seen[..., 0].min(1), seen[..., 1].min(1), seen[..., 0].max(1), seen[..., 1].max(1)]
    out = undistort_boxes(detected, CAM, WIDE)
    assert out.shape == (3, 4)
    assert np.abs(out[1] - ideal[1]).max() < 0.5  # near the centre the lens barely bends the box
    # at the corners the undistorted box is far closer to the ideal one than the detected box
    assert (np.abs(out - ideal).max(1) < 0.25 * np.abs(detected - ideal).max(1))[[0, 2]].all()
    # one corner moved: only the two coordinates through it change
    p = undistort_pixels(np.array([[40.0, 30.0], [160.0, 30.0], [160.0, 210.0], [40.0, 210.0]]), CAM, WIDE)
    b = undistort_boxes(np.array([[40.0, 30.0, 160.0, 210.0]]), CAM, WIDE)[0]
    assert b == pytest.approx([p[[0, 3], 0].mean(), p[[0, 1], 1].mean(), p[[1, 2], 0].mean(), p[[2, 3], 1].mean()])


def test_distort_pixels_inverts_undistort_pixels():
    from windowcount.camera import CameraIntrinsics, distort_pixels, undistort_pixels

    cam = CameraIntrinsics()
    d = np.array([-0.12, 0.03, 0.001, -0.0005, 0.0])
    px = np.random.default_rng(0).uniform([0, 0], [959, 719], (50, 2))
    assert np.abs(distort_pixels(undistort_pixels(px, cam, d), cam, d) - px).max() < 1e-3
    assert np.array_equal(distort_pixels(px, cam, None), px)
    # barrel: the corner of the ideal image comes out nearer the centre
    corner = distort_pixels(np.array([[0.0, 0.0]]), cam, d)[0]
    assert corner[0] > 0 and corner[1] > 0
