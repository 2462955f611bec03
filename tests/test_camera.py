import numpy as np

from windowcount.camera import (
    CameraIntrinsics,
    CameraPose,
    facade_to_image_homography,
    image_to_facade,
    project_points,
    rotation_camera_to_world,
)

K = CameraIntrinsics()


def test_rotation_is_orthonormal_and_batched():
    r = rotation_camera_to_world(np.array([3.0, -11.5]), np.array([1.0, 0.0]), np.array([-4.0, 8.0]))
    assert r.shape == (2, 3, 3)
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0)


def test_sign_conventions():
    # a point straight ahead at the camera's height projects to the principal point
    pose = CameraPose(0.0, 3.0, 7.0)
    uv, z = project_points(np.array([[0.0, 3.0, 0.0]]), K, pose)
    np.testing.assert_allclose(uv[0], K.principal_point)
    assert z[0] == 7.0
    # pitch up: the facade point at camera height moves down in the image
    uv_up, _ = project_points(np.array([[0.0, 3.0, 0.0]]), K, CameraPose(0, 3.0, 7.0, pitch_deg=10))
    assert uv_up[0, 1] > K.principal_point[1]
    # yaw right: the point straight ahead moves left
    uv_y, _ = project_points(np.array([[0.0, 3.0, 0.0]]), K, CameraPose(0, 3.0, 7.0, yaw_deg=10))
    assert uv_y[0, 0] < K.principal_point[0]
    # a higher point is higher (smaller v) in the image
    uv2, _ = project_points(np.array([[0.0, 4.0, 0.0]]), K, pose)
    assert uv2[0, 1] < K.principal_point[1]


def test_round_trip_subpixel_and_homography():
    rng = np.random.default_rng(1)
    for _ in range(20):
        pose = CameraPose(rng.uniform(-2, 2), rng.uniform(1, 10), rng.uniform(5, 9),
                          rng.uniform(-15, 5), rng.uniform(-3, 3), rng.uniform(-8, 8))
        pts = np.column_stack([rng.uniform(-4, 4, 50), rng.uniform(0, 12, 50), np.zeros(50)])
        uv, z = project_points(pts, K, pose)
        assert np.all(z > 0)
        back = image_to_facade(uv, K, pose)
        np.testing.assert_allclose(back, pts[:, :2], atol=1e-9)
        h = facade_to_image_homography(K, pose)
        hom = np.column_stack([pts[:, :2], np.ones(50)]) @ h.T
        np.testing.assert_allclose(hom[:, :2] / hom[:, 2:], uv, atol=1e-6)


def test_rays_missing_the_facade_are_nan():
    pose = CameraPose(0, 3, 7, pitch_deg=0)
    # looking straight ahead, a pixel far above the horizon still hits the plane; a camera
    # turned away (yaw 120 degrees) does not
    away = CameraPose(0, 3, 7, yaw_deg=120)
    out = image_to_facade(np.array([[480.0, 360.0]]), K, away)
    assert np.isnan(out).all()
    assert np.isfinite(image_to_facade(np.array([[480.0, 0.0]]), K, pose)).all()


def test_one_tello_default_camera():
    import dataclasses

    import yaml

    from windowcount.camera import TELLO_CAMERA
    from windowcount.config import CONFIG_DIR
    from windowcount.synthetic.flight_plan import CameraConfig

    assert (TELLO_CAMERA.width, TELLO_CAMERA.height, TELLO_CAMERA.fx, TELLO_CAMERA.fy) == (960, 720, 920.0, 920.0)
    assert TELLO_CAMERA.principal_point == (479.5, 359.5)
    assert CameraConfig().intrinsics() == TELLO_CAMERA
    conf = yaml.safe_load((CONFIG_DIR / "synthetic.yaml").read_text())
    assert conf["flight"]["camera"] == dataclasses.asdict(TELLO_CAMERA)
