import numpy as np
import pytest

from windowcount.camera import CameraIntrinsics, CameraPose, project_points
from windowcount.mapping.plane import pixels_to_facade, camera_attitude, frame_footprints, map_boxes_paper, map_boxes_pinhole, truncated_boxes
from tests.helpers.mapping_scenes import facade_windows, project_boxes


@pytest.mark.parametrize("pitch,roll,yaw", [(-11.5, 0.0, 0.0), (-20.0, 2.0, 5.0), (6.0, -3.0, -8.0)])
def test_pinhole_inverts_projection_exactly(pitch, roll, yaw):
    intr = CameraIntrinsics(960, 720, 920.0, 930.0, 470.0, 350.0)  # off-centre principal point
    pose = CameraPose(0.4, 5.0, 7.0, pitch, roll, yaw)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-3, 3, 50), rng.uniform(3, 7, 50), np.zeros(50)])
    uv, z = project_points(pts, intr, pose)
    back = pixels_to_facade(uv, np.zeros(50, int), intr, np.array([[0.4, 5.0, 7.0]]), np.array([[pitch, roll, yaw]]))
    np.testing.assert_allclose(back, pts[:, :2], atol=1e-9)


@pytest.mark.parametrize("pitch,roll,yaw,tol", [(-11.5, 0.0, 0.0, 0.03), (-20.0, 2.0, 5.0, 0.08), (6.0, -3.0, -8.0, 0.08)])
def test_pinhole_maps_window_boxes_back(pitch, roll, yaw, tol):
    intr = CameraIntrinsics(960, 720, 920.0, 930.0, 470.0, 350.0)
    pose = CameraPose(0.4, 5.0, 7.0, pitch, roll, yaw)
    win = facade_windows()
    boxes, whole = project_boxes(win, intr, pose)
    assert whole.sum() >= 2
    mapped = map_boxes_pinhole(boxes, np.zeros(len(boxes), int), intr, np.array([[0.4, 5.0, 7.0]]), np.array([[pitch, roll, yaw]]))
    centres = 0.5 * (mapped[:, :2] + mapped[:, 2:])
    true_c = 0.5 * (win[:, :2] + win[:, 2:])
    # a box is the hull of a perspective quad: centres agree to centimetres, not exactly
    d = np.linalg.norm(centres[whole][:, None] - true_c[None], axis=-1).min(1)
    assert d.max() < tol


def test_pinhole_with_wrong_pitch_shifts_windows_by_d_tan():
    intr = CameraIntrinsics()
    pose = CameraPose(0.0, 5.0, 7.0, -11.5)
    win = facade_windows(storeys=3)
    boxes, whole = project_boxes(win, intr, pose)
    good = map_boxes_pinhole(boxes, np.zeros(len(boxes), int), intr, np.array([[0, 5.0, 7.0]]), np.array([[-11.5, 0, 0]]))
    bad = map_boxes_pinhole(boxes, np.zeros(len(boxes), int), intr, np.array([[0, 5.0, 7.0]]), np.array([[-10.5, 0, 0]]))
    shift = (bad[:, 1] - good[:, 1])[whole]
    assert np.all(shift > 0.1) and np.all(shift < 0.25)  # ~ 7 m x 1 degree, more away from the axis


def test_paper_equals_pinhole_for_a_level_centred_camera():
    intr = CameraIntrinsics()  # principal point at the centre
    pose = CameraPose(0.0, 4.0, 7.5, 0.0)
    boxes, _ = project_boxes(facade_windows(storeys=3), intr, pose)
    fr = np.zeros(len(boxes), int)
    pin = map_boxes_pinhole(boxes, fr, intr, np.array([[0, 4.0, 7.5]]), np.zeros((1, 3)))
    pap = map_boxes_paper(boxes, fr, intr.height, intr.fy, 7.5, np.array([4.0]), np.zeros(1))
    # Y agrees up to the half-pixel centre convention; X stays pixels in Algorithm 1
    np.testing.assert_allclose(pap[:, [1, 3]], pin[:, [1, 3]], atol=7.5 / 920)
    np.testing.assert_allclose(pap[:, [0, 2]], boxes[:, [0, 2]])


def test_paper_pitch_correction_is_minus_d_tan_beta():
    b = np.array([[100.0, 360.0, 200.0, 360.0]])
    base = map_boxes_paper(b, [0], 720, 920.0, 7.0, np.array([3.0]), np.array([0.0]))
    tilted = map_boxes_paper(b, [0], 720, 920.0, 7.0, np.array([3.0]), np.array([10.0]))
    np.testing.assert_allclose(tilted[0, 1] - base[0, 1], -7.0 * np.tan(np.deg2rad(10.0)))


def test_camera_attitude_sources():
    p, r, y = np.array([1.0, 3.0]), np.array([0.0, 2.0]), np.array([128.0, 130.0])
    np.testing.assert_allclose(camera_attitude(p, r, y, -11.5, False, "fixed"), [[-11.5, 0, 0]] * 2)
    np.testing.assert_allclose(camera_attitude(p, r, y, -11.5, False, "telemetry"), [[-10.5, 0, 0], [-8.5, 2, 2]])
    np.testing.assert_allclose(camera_attitude(p - 20, r, y, -11.5, True, "telemetry")[:, 0], p - 20)  # camera log
    est = np.array([[-12.0, 0.1, np.nan], [np.nan, np.nan, np.nan]])
    a = camera_attitude(p, r, y, -11.5, False, "image", est)
    np.testing.assert_allclose(a, [[-12.0, 0.1, 0.0], [-12.0, 0.1, 0.0]])  # neighbour fill, fixed where none
    with pytest.raises(ValueError):
        camera_attitude(p, r, y, -11.5, False, "gps")


def test_yaw_wraps_around_north():
    a = camera_attitude(np.zeros(2), np.zeros(2), np.array([179.0, -179.0]), 0.0, False, "telemetry")
    np.testing.assert_allclose(a[:, 2], [0.0, 2.0])


def test_truncated_and_footprints():
    t = truncated_boxes(np.array([[0, 10, 50, 60], [10, 10, 50, 60], [900, 600, 959, 700]]), 960, 720)
    assert t.tolist() == [True, False, True]
    fp = frame_footprints(CameraIntrinsics(), np.array([[0, 5.0, 7.0]]), np.array([[0.0, 0, 0]]))
    half_w, half_h = 7.0 * 480 / 920, 7.0 * 360 / 920
    np.testing.assert_allclose(fp[0, 0], [-half_w, 5 + half_h], atol=1e-9)
    np.testing.assert_allclose(fp[0, 2], [half_w, 5 - half_h], atol=1e-9)
