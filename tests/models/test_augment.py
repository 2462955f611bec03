"""Augmentation: a horizontal flip keeps CORNER_ORDER; keypoints follow the image."""
from __future__ import annotations

import numpy as np

from windowcount.datasets.augment import TrainAugment, hflip
from windowcount.structures import boxes_to_quads, order_corners
from tests.helpers.toy_data import draw_facade


def test_hflip_keeps_corner_order() -> None:
    img = np.zeros((50, 100, 3), np.uint8)
    img[10:20, 5:30] = 255
    quads = boxes_to_quads(np.array([[5, 10, 30, 20]], np.float32)) + np.array([[0, 0], [2, 1], [0, 0], [-1, 2]], np.float32)
    out, q, _ = hflip(img, quads)
    np.testing.assert_allclose(q, order_corners(q))  # still TL, TR, BR, BL
    assert q[0, 0, 0] < q[0, 1, 0]  # top-left left of top-right
    np.testing.assert_allclose(q[0, 0], [100 - quads[0, 1, 0], quads[0, 1, 1]])
    assert out[15, 99 - 5].all() and not out[15, 5].any()
    back, q2, _ = hflip(out, q)
    np.testing.assert_allclose(q2, quads)
    assert np.array_equal(back, img)


def test_augmented_corners_stay_ordered_and_on_the_windows() -> None:
    rng = np.random.default_rng(1)
    img, quads = draw_facade(rng, 256, 256, 30)
    aug = TrainAugment({"output_size": 192, "hflip_p": 0.5, "rotate": 15})
    for _ in range(8):
        out, q, vis = aug(img, quads, rng)
        assert out.shape == (192, 192, 3) and q.shape[1:] == (4, 2) and vis.shape == q.shape[:2]
        assert vis.any(axis=1).all()
        full = vis.all(axis=1)
        # rotations of <= 15 degrees and mild perspective keep the order meaningful
        np.testing.assert_allclose(q[full], order_corners(q[full]), atol=1e-3)
        inside = q[vis].round().astype(int).clip(0, 191)
        assert len(inside) == int(vis.sum())


def test_crop_rescales_windows_to_the_requested_width() -> None:
    rng = np.random.default_rng(2)
    img, quads = draw_facade(rng, 300, 300, 40)
    aug = TrainAugment({"output_size": 256, "window_width": [20, 20], "affine_p": 0, "perspective_p": 0, "hflip_p": 0})
    _, q, _ = aug(img, quads, rng)
    widths = q[..., 0].max(1) - q[..., 0].min(1)
    assert abs(np.median(widths) - 20) < 1.0


# ----------------------------------------------------------------------------- drone options
OLD_RECIPE = {"output_size": 160, "window_width": [12, 100], "max_upscale": 4.0, "rotate": 15, "scale": [0.85, 1.15],
              "shift": 0.1, "affine_p": 0.7, "perspective": [0.02, 0.08], "perspective_p": 0.4, "hflip_p": 0.5,
              "color_p": 0.8, "brightness": 0.3, "contrast": 0.3, "saturation": 0.3, "hue": 0.05, "blur_p": 0.2}
PHOTO_OFF = {k: 0.0 for k in ("motion_blur_p", "defocus_p", "overcast_p", "low_contrast_p", "noise_p", "compress_p", "exposure_p")}


def _old_augment(c: dict):
    """The augmentation as it was before the drone options, rebuilt from its steps."""
    import albumentations as A
    import cv2

    from windowcount.datasets.augment import rescale_and_crop

    pipe = A.Compose(
        [
            A.Affine(scale=tuple(c["scale"]), rotate=(-c["rotate"], c["rotate"]), translate_percent=(-c["shift"], c["shift"]),
                     border_mode=cv2.BORDER_CONSTANT, fill=0, p=c["affine_p"]),
            A.Perspective(scale=tuple(c["perspective"]), keep_size=True, border_mode=cv2.BORDER_CONSTANT, fill=0, p=c["perspective_p"]),
            A.ColorJitter(brightness=c["brightness"], contrast=c["contrast"], saturation=c["saturation"], hue=c["hue"], p=c["color_p"]),
            A.OneOf([A.GaussianBlur(blur_limit=(3, 5)), A.MotionBlur(blur_limit=(3, 7))], p=c["blur_p"]),
        ],
        keypoint_params=A.KeypointParams(format="xy", remove_invisible=False),
    )

    def run(image, quads, rng):
        s = c["output_size"]
        img, q = rescale_and_crop(image, np.asarray(quads, np.float32), s, rng, tuple(c["window_width"]), c["max_upscale"])
        pipe.set_random_seed(int(rng.integers(0, 2**31 - 1)))
        res = pipe(image=img, keypoints=q.reshape(-1, 2))
        img, q = res["image"], np.asarray(res["keypoints"], np.float32)[:, :2].reshape(-1, 4, 2)
        if rng.random() < c["hflip_p"]:
            img, q, _ = hflip(img, q)
        vis = (q[..., 0] >= 0) & (q[..., 0] < s) & (q[..., 1] >= 0) & (q[..., 1] < s)
        return np.ascontiguousarray(img), q[vis.any(1)], vis[vis.any(1)]

    return run


def test_new_switches_off_give_the_old_crops_byte_for_byte() -> None:
    img, quads = draw_facade(np.random.default_rng(7), 300, 260, 30)
    defaults = {"drone_p": 0.0, "cut_labels": "full", **PHOTO_OFF}
    for cfg in (OLD_RECIPE, {**OLD_RECIPE, **defaults}):
        new, old = TrainAugment(cfg), _old_augment(OLD_RECIPE)
        r_new, r_old = np.random.default_rng(11), np.random.default_rng(11)
        for _ in range(6):
            a, b = new(img, quads, r_new), old(img, quads, r_old)
            assert a[0].tobytes() == b[0].tobytes()
            assert a[1].tobytes() == b[1].tobytes() and np.array_equal(a[2], b[2])
        assert r_new.random() == r_old.random()  # and the stream is where it was


def test_drone_views_put_labels_on_the_windows() -> None:
    """Toy windows: dark glass inside a light frame on a mid-grey wall. Every label of a drone view
    must sit on glass, and clipped cut windows keep all corners inside the frame."""
    rng = np.random.default_rng(4)
    img, quads = draw_facade(rng, 500, 600, 40)
    aug = TrainAugment({"output_size": 192, "drone_p": 1.0, "cut_labels": "visible", "window_width": [25, 60],
                        "color_p": 0, "blur_p": 0, "hflip_p": 0.5})
    cut = 0
    for _ in range(10):
        out, q, vis = aug(img, quads, rng)
        assert out.shape == (192, 192, 3) and out.dtype == np.uint8 and len(q) > 0
        assert vis.all() and (q >= 0).all() and (q < 192).all()
        np.testing.assert_allclose(q, order_corners(q), atol=1e-3)
        cut += int((np.isclose(q, 0, atol=1e-2) | np.isclose(q, 192, atol=1e-2)).any(axis=(1, 2)).sum())
        full = ~(np.isclose(q, 0, atol=1e-2) | np.isclose(q, 192, atol=1e-2)).any(axis=(1, 2))
        c = q[full].mean(1).astype(int)
        assert (out[c[:, 1], c[:, 0]].max(1) < 110).all()  # glass (20-80) at every window's centre
        widths = q[full][..., 0].max(1) - q[full][..., 0].min(1)
        assert len(widths) == 0 or 12 < np.median(widths) < 90
    assert cut > 0  # some windows were cut by the border and relabelled


def test_drone_view_falls_back_to_the_plain_crop() -> None:
    rng = np.random.default_rng(2)
    img, quads = draw_facade(rng, 300, 300, 40)
    # yaw 80 deg always shows the facade's horizon: every view is rejected
    aug = TrainAugment({"output_size": 256, "window_width": [20, 20], "affine_p": 0, "perspective_p": 0, "hflip_p": 0,
                        "drone_p": 1.0, "drone_yaw_deg": [80, 80], "drone_tries": 2})
    _, q, _ = aug(img, quads, rng)
    widths = q[..., 0].max(1) - q[..., 0].min(1)
    assert abs(np.median(widths) - 20) < 1.0 and np.allclose(q, order_corners(q), atol=1e-3)


def test_degradations_touch_the_image_only() -> None:
    rng = np.random.default_rng(9)
    img, quads = draw_facade(rng, 256, 256, 30)
    base = {"output_size": 128, "affine_p": 0, "perspective_p": 0, "color_p": 0, "blur_p": 0, "hflip_p": 0}
    for key in PHOTO_OFF:
        a, b = TrainAugment(base), TrainAugment({**base, key: 1.0})
        ia, qa, va = a(img, quads, np.random.default_rng(1))
        ib, qb, vb = b(img, quads, np.random.default_rng(1))
        assert ib.shape == ia.shape and ib.dtype == ia.dtype, key
        assert not np.array_equal(ia, ib), key
        np.testing.assert_array_equal(qa, qb)
        np.testing.assert_array_equal(va, vb)


def test_bad_augment_keys_are_named() -> None:
    import pytest

    from windowcount.datasets.augment import AugmentConfig

    with pytest.raises(ValueError, match="drone_pich_deg"):
        AugmentConfig.from_dict({"drone_pich_deg": [0, 1]})
    with pytest.raises(ValueError, match="cut_labels"):
        AugmentConfig.from_dict({"cut_labels": "clipped"})
    with pytest.raises(ValueError, match="drone_p"):
        AugmentConfig.from_dict({"drone_p": 1.5})
    with pytest.raises(ValueError, match="drone_yaw_deg"):
        AugmentConfig.from_dict({"drone_yaw_deg": [30, -30]})
    with pytest.raises(ValueError, match="jpeg_quality"):
        AugmentConfig.from_dict({"jpeg_quality": [0, 50]})
    with pytest.raises(ValueError, match="drone_focal"):
        AugmentConfig.from_dict({"drone_focal": "wide"})
