"""Per-frame work cached for the frame pass: ORB features once per frame, matched per pair; the
attitude's grid residuals computed without (C, N, 2) temporaries (same values)."""
import cv2
import numpy as np
import pytest

from windowcount.camera import CameraIntrinsics, rotation_camera_to_world
from windowcount.mapping import attitude
from windowcount.mapping.depth import FrameFeatures, match_feature_sets, match_features, orb_features


def _textured(seed: int, shift: tuple[int, int] = (0, 0)) -> np.ndarray:
    """A 240x320 RGB frame of random blobs, its content moved by ``shift`` (dx, dy) pixels."""
    rng = np.random.default_rng(seed)
    big = cv2.GaussianBlur((rng.random((400, 500)) * 255).astype(np.uint8), (0, 0), 2.0)
    big = cv2.equalizeHist(big)
    dx, dy = shift
    crop = big[40 - dy: 280 - dy, 60 - dx: 380 - dx]
    return np.ascontiguousarray(np.repeat(crop[..., None], 3, axis=2))


def test_match_features_is_orb_features_then_match_feature_sets():
    a, b = _textured(0), _textured(0, (6, -9))
    fa, fb = orb_features(a), orb_features(b)
    assert isinstance(fa, FrameFeatures) and fa.points.shape == (len(fa), 2) and fa.descriptors.shape == (len(fa), 32)
    assert len(fa) > 100
    pa, pb = match_feature_sets(fa, fb)
    qa, qb = match_features(a, b)
    assert np.array_equal(pa, qa) and np.array_equal(pb, qb)  # the same matches as before the split
    assert len(pa) > 50
    assert np.allclose(np.median(pb - pa, axis=0), [6, -9], atol=0.5)  # the content's shift
    # the features of a gray frame are those of its RGB frame
    g = orb_features(cv2.cvtColor(a, cv2.COLOR_RGB2GRAY))
    assert np.array_equal(g.points, fa.points) and np.array_equal(g.descriptors, fa.descriptors)


def test_a_frame_without_features_matches_nothing():
    flat = np.full((120, 160, 3), 90, np.uint8)
    f = orb_features(flat)
    assert len(f) == 0 and f.points.shape == (0, 2)
    pa, pb = match_feature_sets(f, orb_features(_textured(1)))
    assert pa.shape == pb.shape == (0, 2)


def _residuals_direct(seg: np.ndarray, vps: np.ndarray) -> np.ndarray:
    """The sine of the angle between each segment and midpoint->VP, by unit vectors (the definition)."""
    mid = 0.5 * (seg[:, :2] + seg[:, 2:])
    d = seg[:, 2:] - seg[:, :2]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    t = vps[:, None, :2] - mid[None] * vps[:, None, 2:3]
    t = t / np.linalg.norm(t, axis=-1, keepdims=True)
    return np.abs(d[None, :, 0] * t[..., 1] - d[None, :, 1] * t[..., 0])


def test_residuals_are_the_sine_of_the_angle_to_the_vanishing_point():
    rng = np.random.default_rng(3)
    seg = rng.uniform(0, 900, (50, 4))
    vps = np.c_[rng.uniform(-5e4, 5e4, (30, 2)), rng.uniform(-1, 1, 30)]
    assert np.allclose(attitude._residuals(seg, vps), _residuals_direct(seg, vps), rtol=1e-12, atol=1e-15)
    # a segment pointing at the VP: 0; one across it: 1
    vp = np.array([[500.0, 1e5, 1.0]])
    s = np.array([[500.0, 100.0, 500.0, 300.0], [400.0, 200.0, 600.0, 200.0]])
    assert attitude._residuals(s, vp)[0] == pytest.approx([0.0, 1.0], abs=1e-6)


def test_the_first_grid_is_computed_once_per_camera():
    cam = CameraIntrinsics()
    attitude._coarse_vertical_vps.cache_clear()
    k = tuple(cam.K.ravel().tolist())
    pg, rg, vps = attitude._coarse_vertical_vps(k, (-45.0, 30.0), (-8.0, 8.0))
    assert attitude._coarse_vertical_vps(k, (-45.0, 30.0), (-8.0, 8.0))[2] is vps  # cached
    assert len(pg) == 150 * 33 and not vps.flags.writeable
    ref = rotation_camera_to_world(pg, rg, np.zeros(len(pg)))[..., 1, :] @ cam.K.T
    assert np.array_equal(vps, ref)


def test_estimate_attitude_recovers_a_rendered_pitch_and_roll():
    """Vertical lines of a facade seen by a camera of known pitch / roll -> that attitude (to the finest step)."""
    cam = CameraIntrinsics()
    pitch, roll = -12.3, 1.7
    rot = rotation_camera_to_world(pitch, roll, 0.0)  # camera -> world
    xs = np.linspace(-6, 6, 13)
    segs = []
    for x in xs:  # vertical world segments on a plane 8 m in front (-z world is forward here via rot)
        pts = np.array([[x, 1.0, -8.0], [x, 6.0, -8.0]]) @ rot  # world -> camera (rows: R^T p)
        uv = pts[:, :2] / pts[:, 2:3] * [cam.fx, cam.fy] + cam.principal_point
        segs.append(uv.ravel())
    segs = np.array(segs)
    est = attitude.estimate_attitude(segs, cam)
    assert est[0] == pytest.approx(pitch, abs=0.05) and est[1] == pytest.approx(roll, abs=0.05)
