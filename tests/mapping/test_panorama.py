import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose, facade_to_image_homography
from windowcount.mapping.panorama import build_panorama, draw_windows, mosaic_transform, to_mosaic_px


def _render(tex: np.ndarray, a: np.ndarray, intr: CameraIntrinsics, pose: CameraPose) -> np.ndarray:
    h = facade_to_image_homography(intr, pose) @ a  # texture px -> image px
    return cv2.warpPerspective(tex, h, (intr.width, intr.height))


def test_panorama_puts_frames_back_on_the_facade():
    rng = np.random.default_rng(0)
    ppm = 20.0
    extent = np.array([-3.0, 2.0, 3.0, 8.0])
    a, (w, hgt) = mosaic_transform(extent, ppm)
    assert (w, hgt) == (120, 120)
    tex = cv2.resize(rng.integers(0, 255, (12, 12, 3), dtype=np.uint8), (w, hgt), interpolation=cv2.INTER_NEAREST)
    intr = CameraIntrinsics(320, 240, 300.0, 300.0)
    poses = [CameraPose(0.0, h, 6.0, -10.0, 1.0, 3.0) for h in (3.5, 5.0, 6.5)]
    frames = [_render(tex, a, intr, p) for p in poses]
    centres = np.array([[p.x, p.height, p.depth] for p in poses])
    att = np.array([[p.pitch_deg, p.roll_deg, p.yaw_deg] for p in poses])
    pano = build_panorama(frames + [None], intr, np.r_[centres, [[0, 0, 6]]], np.r_[att, [[0, 0, 0]]], extent, ppm)
    seen = pano.sum(-1) > 0
    assert seen.mean() > 0.5
    err = np.abs(pano.astype(int) - tex.astype(int))[seen]
    assert np.median(err) < 3  # interpolation at block edges only


def test_draw_windows_and_mosaic_coordinates():
    extent = np.array([0.0, 0.0, 10.0, 5.0])
    px = to_mosaic_px(np.array([[0.0, 5.0], [10.0, 0.0]]), extent, 10.0)
    np.testing.assert_allclose(px, [[0, 0], [100, 50]])
    img = draw_windows(np.zeros((50, 100, 3), np.uint8), np.array([[2.0, 1.0, 4.0, 3.0]]), np.array([0]), extent, 10.0, "W = 1  S = 1")
    assert img[20:40, 20].any() and not img[45, 60].any()


def test_panorama_reads_frames_one_at_a_time():
    import weakref

    rng = np.random.default_rng(1)
    ppm, extent = 20.0, np.array([-3.0, 0.0, 3.0, 12.0])
    intr = CameraIntrinsics(160, 120, 150.0, 150.0)
    n = 12
    centres = np.c_[rng.uniform(-0.5, 0.5, n), np.linspace(2, 10, n), np.full(n, 6.0)]
    att = np.c_[np.full(n, -10.0), rng.uniform(-1, 1, (n, 2))]
    stored = [rng.integers(0, 255, (120, 160, 3), dtype=np.uint8) for _ in range(n)]
    refs, most = [], [0]

    def frames():  # a fresh copy per frame, as read from disk
        for img in stored:
            out = img.copy()
            refs.append(weakref.ref(out))
            most[0] = max(most[0], sum(r() is not None for r in refs))
            yield out
            del out

    streamed = build_panorama(frames(), intr, centres, att, extent, ppm)
    assert most[0] == 1  # the last frame is dropped before the next is read
    assert np.array_equal(streamed, build_panorama(stored, intr, centres, att, extent, ppm))  # a list as before
    assert (streamed.sum(-1) > 0).mean() > 0.5


def test_the_legend_never_covers_a_window_and_ids_are_written():
    from windowcount.mapping.panorama import LEGEND_BG

    extent = np.array([0.0, 0.0, 20.0, 15.0])
    ppm = 20.0
    # a window in each corner of a 400 x 300 mosaic: no corner is free for the legend
    boxes = np.array([[0.2, 0.2, 2.5, 2.5], [17.5, 0.2, 19.8, 2.5], [0.2, 12.5, 2.5, 14.8], [17.5, 12.5, 19.8, 14.8]])
    wall = np.full((300, 400, 3), 128, np.uint8)
    img = draw_windows(wall, boxes, np.array([0, 0, 1, 1]), extent, ppm, "W = 4  S = 2", ids=np.array([3, 5, 8, 13]))
    assert img.shape[0] > 300 and img.shape[1] == 400  # a band added below the mosaic
    assert (img[300:] == np.uint8(LEGEND_BG)).all(axis=2).mean() > 0.5  # the legend's own background there
    plain = draw_windows(wall, boxes, np.array([0, 0, 1, 1]), extent, ppm, "W = 4  S = 2")
    assert plain.shape == img.shape
    # the ids are drawn inside the windows (white text): only there do the two differ
    diff = (img[:300] != plain[:300]).any(axis=2)
    assert diff.any()
    ys, xs = np.nonzero(diff)
    px = np.c_[boxes[:, 0] * ppm, (15.0 - boxes[:, 3]) * ppm, boxes[:, 2] * ppm, (15.0 - boxes[:, 1]) * ppm]
    inside = np.zeros(len(xs), bool)
    for a, b, c, d in px:
        inside |= (xs >= a) & (xs <= c) & (ys >= b) & (ys <= d)
    assert inside.all()
    # with a free corner the mosaic keeps its size
    free = draw_windows(wall, boxes[:1] + [8.0, 6.0, 8.0, 6.0], np.array([0]), extent, ppm, "W = 1  S = 1")
    assert free.shape == wall.shape
