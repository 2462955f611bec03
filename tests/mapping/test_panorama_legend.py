"""panorama.png's windows by how sure the count is (solid / dashed / thin with a cross), its
legend, and frames through a distorting lens undistorted before they are warped."""
import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose, facade_to_image_homography, undistort_pixels
from windowcount.mapping.panorama import STOREY_PALETTE, build_panorama, draw_windows, mosaic_transform, to_mosaic_px

EXTENT = np.array([0.0, 0.0, 10.0, 16.0])
PPM = 40.0  # a 400 x 640 mosaic


def _facade():
    """Twelve windows, 3 columns x 4 storeys, and their storeys."""
    wins = np.array([[1 + 3 * c, 1 + 3.6 * s, 2.5 + 3 * c, 2.8 + 3.6 * s] for s in range(4) for c in range(3)])
    return wins, np.repeat(np.arange(4), 3)


def _px(box):
    p = to_mosaic_px(np.array([[box[0], box[3]], [box[2], box[1]]]), EXTENT, PPM).round().astype(int)
    return p[0, 0], p[0, 1], p[1, 0], p[1, 1]  # x1, y1 (top), x2, y2


def _legend_box(img: np.ndarray) -> tuple[slice, slice]:
    """Rows and columns of the legend: its panel is the only dark thing on a mid-grey mosaic."""
    ys, xs = np.nonzero(img.max(axis=2) < 60)
    return slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1)


def _draw(**flags):
    wins, st = _facade()
    return draw_windows(np.full((640, 400, 3), 90, np.uint8), wins, st, EXTENT, PPM, "W = 12  S = 4", **flags)


def test_partial_windows_are_dashed_where_confident_ones_are_solid():
    wins, _ = _facade()
    part = np.zeros(12, bool)
    part[1] = True  # bottom storey, middle column
    solid, dashed = _draw(), _draw(partial=part)
    diff = np.abs(solid.astype(int) - dashed.astype(int)).sum(axis=2) > 0
    x1, y1, x2, y2 = _px(wins[1])
    inside = np.zeros_like(diff)
    inside[y1 - 4: y2 + 5, x1 - 4: x2 + 5] = True
    legend = np.zeros_like(diff)
    legend[_legend_box(solid)] = True
    assert diff[inside].any() and not diff[~inside & ~legend].any()  # only that window changed, and the counts
    assert diff[legend].any()  # "confident (11)", "partial (1)"
    edge = dashed[y2, x1 + 2: x2 - 2]  # its bottom edge: dashes of the storey colour with gaps between
    on = (np.abs(edge.astype(int) - STOREY_PALETTE[0]).sum(axis=1) < 60)
    assert 0.3 < on.mean() < 0.8 and (np.abs(solid[y2, x1 + 2: x2 - 2].astype(int) - STOREY_PALETTE[0]).sum(1) < 60).all()


def test_low_support_windows_are_thin_with_a_cross():
    wins, _ = _facade()
    low = np.zeros(12, bool)
    low[4] = True
    solid, thin = _draw(), _draw(low_support=low)
    x1, y1, x2, y2 = _px(wins[4])
    colour = np.array(STOREY_PALETTE[1])
    near = lambda img: (np.abs(img.astype(int) - colour).sum(axis=-1) < 80)  # noqa: E731
    assert near(solid[y1 - 3: y1 + 4, (x1 + x2) // 2]).sum() > near(thin[y1 - 3: y1 + 4, (x1 + x2) // 2]).sum() > 0
    cy, cx = (y1 + y2) // 2, (x1 + x2) // 2
    assert near(thin[cy - 2: cy + 3, cx - 2: cx + 3]).any() and not near(solid[cy - 2: cy + 3, cx - 2: cx + 3]).any()


def test_the_legend_lists_the_styles_and_the_counts():
    wins, st = _facade()
    plain = np.full((640, 400, 3), 90, np.uint8)
    bare = draw_windows(plain, np.zeros((0, 4)), np.zeros(0, int), EXTENT, PPM, "W = 0  S = 0")  # empty: no crash
    dark = (bare.max(axis=2) < 60)
    ys, xs = np.nonzero(dark)
    assert ys.min() == 0 and xs.min() == 0  # the panel, top-left when nothing is hidden by it
    assert 60 < ys.max() < 200 and 100 < xs.max() < 300  # four lines of ~10 px letters, not a banner
    assert (bare[: ys.max(), : xs.max()].min(axis=2) > 200).any()  # white text on it
    assert (bare[ys.max() + 2:, :] == 90).all()  # the rest of the mosaic untouched
    # the legend goes to a corner that hides no window (the top storey gone: both top corners
    # free, the first taken); where every corner would hide one, to a band below the mosaic
    img = draw_windows(plain, wins[np.r_[0:9]], st[np.r_[0:9]], EXTENT, PPM, "W  S")
    assert img.shape == plain.shape and img[5, 5].max() < 60
    img = draw_windows(plain, wins[np.r_[0:11]], st[np.r_[0:11]], EXTENT, PPM, "W  S")
    assert img.shape[0] > plain.shape[0] and img[plain.shape[0] + 5, 5].max() < 60
    assert not (img[:plain.shape[0]].max(axis=2) < 60).any()  # no panel over the mosaic
    img = draw_windows(plain, wins[np.r_[3:12]], st[np.r_[3:12]], EXTENT, PPM, "W  S")  # the bottom storey gone
    assert img[635, 5].max() < 60 and img[5, 5].max() == 90
    # a mosaic too small for the legend keeps the counts alone
    tiny = draw_windows(np.zeros((50, 100, 3), np.uint8), np.array([[2.0, 1.0, 4.0, 3.0]]), np.array([0]),
                        np.array([0.0, 0.0, 10.0, 5.0]), 10.0, "W = 1  S = 1")
    assert tiny[20:40, 20].any() and not tiny[45, 60].any()
    # empty mosaic, flags of the wrong length (an older count): no crash
    assert draw_windows(np.zeros((0, 0, 3), np.uint8), wins, st, EXTENT, PPM, "W").shape == (0, 0, 3)
    assert np.array_equal(_draw(partial=np.ones(3, bool)), _draw())


def _distort_image(ideal: np.ndarray, intr: CameraIntrinsics, dist: np.ndarray) -> np.ndarray:
    """What the lens shows: each pixel takes the ideal image where its undistorted position falls."""
    h, w = ideal.shape[:2]
    grid = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), -1)
    src = undistort_pixels(grid, intr, dist).astype(np.float32)
    return cv2.remap(ideal, src[..., 0], src[..., 1], cv2.INTER_LINEAR)


def test_frames_through_a_distorting_lens_are_undistorted_first():
    rng = np.random.default_rng(3)
    ppm, extent = 20.0, np.array([-4.0, 1.0, 4.0, 9.0])
    a, (w, h) = mosaic_transform(extent, ppm)
    tex = cv2.resize(rng.integers(0, 255, (40, 40, 3), dtype=np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    intr = CameraIntrinsics(320, 240, 260.0, 260.0)
    dist = np.array([-0.3, 0.09, 0.0, 0.0, 0.0])
    pose = CameraPose(0.0, 5.0, 6.0, -5.0)
    ideal = cv2.warpPerspective(tex, facade_to_image_homography(intr, pose) @ a, (intr.width, intr.height))
    seen = _distort_image(ideal, intr, dist)
    args = (intr, np.array([[0.0, 5.0, 6.0]]), np.array([[-5.0, 0.0, 0.0]]), extent, ppm)
    fixed, raw = build_panorama([seen], *args, distortion=dist), build_panorama([seen], *args)
    both = (fixed.sum(-1) > 0) & (raw.sum(-1) > 0)
    err_fixed = np.abs(fixed.astype(int) - tex.astype(int))[both].mean()
    err_raw = np.abs(raw.astype(int) - tex.astype(int))[both].mean()
    # 4 px texture blocks resampled three times (lens, undistortion, plane): ~10 grey levels left; unfixed ~50
    assert err_fixed < 15 and err_raw > 3 * err_fixed, (err_fixed, err_raw)
    assert np.array_equal(build_panorama([seen], *args, distortion=np.zeros(5)), raw)
    assert build_panorama([], *args).shape == (h, w, 3)  # no frame: an empty mosaic
