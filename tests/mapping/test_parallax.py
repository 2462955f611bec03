"""Depth from parallax (windowcount.mapping.parallax): tracks, their slopes with each frame's own
error taken out, and windows set back from the facade found off the plane."""
import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose
from windowcount.mapping.counting import CountParams, count_from_boxes, flatten
from windowcount.mapping.parallax import (cluster_depths, frame_corrections, link_tracks,
                                          parallax_depths, track_slopes)

from windowcount.mapping.plane import cut_sides

from tests.helpers.mapping_scenes import facade_windows, project_boxes

INTR = CameraIntrinsics()


def _scene(setback_m: float | None, pitch_noise: float = 0.0, seed: int = 0):
    """A climb past a 4 x 2 window facade at 7.5 m; with ``setback_m``, an opening that far behind
    the wall beside the right column. Returns boxes (flat), frame, heights, attitude, labels of
    the truth (0: facade, 1: set back)."""
    rng = np.random.default_rng(seed)
    win = facade_windows(storeys=4, per_storey=2, x0=-2.0)
    hs = np.arange(1.0, win[:, 3].max() + 0.3, 0.35)
    pitch = -11.5 + rng.uniform(-pitch_noise, pitch_noise, len(hs))
    boxes, kinds = [], []
    for h, p in zip(hs, pitch):
        pose = CameraPose(0.0, float(h), 7.5, float(p))
        b = project_boxes(win, INTR, pose)[0]
        k = [0] * len(b)
        if setback_m is not None:
            opening = np.array([[2.6, 4.1, 3.8, 5.6]])  # on the facade's grid rows, beside the right column
            sb = project_boxes(opening, INTR, CameraPose(0.0, float(h), 7.5 + setback_m, float(p)))[0]
            b = np.vstack([b, sb])
            k += [1] * len(sb)
        boxes.append(b)
        kinds.append(np.array(k))
    flat, frame, scores = flatten(boxes)
    # the mapping is told the nominal pitch: pitch noise is each frame's own error
    att = np.column_stack([np.full(len(hs), -11.5), np.zeros(len(hs)), np.zeros(len(hs))])
    return flat, frame, scores, hs, att, np.concatenate(kinds)


def test_link_tracks_follows_each_window_from_frame_to_frame():
    plane = np.array([[0, 0, 1, 1], [5, 0, 6, 1], [0.05, 0, 1.05, 1], [5.1, 0, 6.1, 1], [0.1, 0, 1.1, 1], [9, 9, 10, 10.0]])
    frame = np.array([0, 0, 1, 1, 3, 3])  # frame 2 missed: a gap of 2 still links
    t = link_tracks(plane, frame, 0.3, max_gap=2)
    assert t[0] == t[2] == t[4] and t[1] == t[3] and len({t[0], t[1], t[5]}) == 3


def test_track_slopes_recover_a_known_drift_and_ignore_cut_sides():
    h = np.linspace(0, 4, 9)
    y = 2.0 + 0.3 * h  # a window drifting 0.3 m per metre of climb
    plane = np.column_stack([np.zeros(9), y, np.ones(9), y + 1.5])
    cut = np.zeros((9, 4), bool)
    cut[::2, 3] = True
    plane[::2, 3] = 99.0  # a cut top is the image border: any value, never used
    slope, se, n, span, mean_y, res = track_slopes(plane, cut, h, np.arange(9), np.zeros(9, np.int64))
    assert abs(slope[0] - 0.3) < 1e-9 and se[0] < 1e-6 and n[0] == 9 and abs(span[0] - 4) < 1e-9


def test_frame_corrections_take_out_an_error_every_window_of_a_frame_shares():
    err = np.array([0.0, 0.3, -0.2, 0.1])
    frame = np.repeat(np.arange(4), 3)
    res = err[frame] + np.tile([0.01, -0.01, 0.0], 4)
    c = frame_corrections(res, frame, 4, np.ones(12, bool))
    assert np.allclose(c, err[frame], atol=0.011)


def test_facade_windows_are_on_the_plane_despite_pitch_noise():
    b, fr, s, hs, att, kinds = _scene(None, pitch_noise=1.5)
    tr = parallax_depths(INTR_plane(b, fr, hs, att), fr, cut_sides(b, INTR.width, INTR.height, 0.0), hs, 7.5)
    measured = np.isfinite(tr.residual)
    assert measured.sum() >= 4
    assert not tr.off_plane[measured].any()
    # without attitude errors the facade's distance is the mapping's
    b, fr, s, hs, att, kinds = _scene(None)
    tr = parallax_depths(INTR_plane(b, fr, hs, att), fr, cut_sides(b, INTR.width, INTR.height, 0.0), hs, 7.5)
    assert abs(tr.facade_depth_m - 7.5) < 0.05


def INTR_plane(b, fr, hs, att):
    from windowcount.mapping.plane import map_boxes_pinhole
    centres = np.column_stack([np.zeros(len(hs)), hs, np.full(len(hs), 7.5)])
    return map_boxes_pinhole(b, fr, INTR, centres, att)


def test_an_opening_set_back_is_off_the_plane_and_not_counted():
    b, fr, s, hs, att, kinds = _scene(1.5, pitch_noise=1.5)
    res = count_from_boxes(b, fr, s, hs, att, INTR, 7.5, CountParams(border_px=0.0), camera_x_m=np.zeros(len(hs)))
    off = [r for r in res.rejected if r["reason"] == "off_plane" and "plane_offset_m" in r]
    assert off and all(r["plane_offset_m"] > 1.0 for r in off)
    assert res.windows == 8 and res.storeys == 4
    # the same flight without the parallax test counts the opening
    without = count_from_boxes(b, fr, s, hs, att, INTR, 7.5, CountParams(border_px=0.0, parallax=False),
                               camera_x_m=np.zeros(len(hs)))
    assert without.windows == 9
    # every counted window carries its depth, the facade's distance is measured
    assert np.isfinite(res.plane_offset_m).sum() >= 6 and np.nanmax(np.abs(res.plane_offset_m)) < 0.5
    assert res.facade_depth_m is not None and abs(res.facade_depth_m - 7.5) < 0.6


def test_a_window_a_person_added_is_never_put_off_the_plane():
    b, fr, s, hs, att, kinds = _scene(1.5)
    plane = INTR_plane(b, fr, hs, att)
    cut = cut_sides(b, INTR.width, INTR.height, 0.0)
    tr = parallax_depths(plane, fr, cut, hs, 7.5)
    src = np.full(len(b), "model", "<U8")
    assert cluster_depths(tr, plane, cut, hs, fr, np.where(kinds == 1, 0, -1), 1, src, 7.5).off_plane[0]
    src[np.flatnonzero(kinds == 1)[0]] = "user"
    assert not cluster_depths(tr, plane, cut, hs, fr, np.where(kinds == 1, 0, -1), 1, src, 7.5).off_plane[0]


def test_nothing_measured_gives_no_facade_distance():
    # one frame: no track, no depth; the facade's distance is not the mapping's passed back
    b, fr, s, hs, att, kinds = _scene(None)
    one = fr == 0
    res = count_from_boxes(b[one], fr[one], s[one], hs[:1], att[:1], INTR, 7.5, CountParams(border_px=0.0),
                           camera_x_m=np.zeros(1))
    assert res.facade_depth_m is None and np.isnan(res.plane_offset_m).all()
    empty = parallax_depths(np.full((3, 4), np.nan), np.zeros(3, np.int64), np.zeros((3, 4), bool), hs[:1], 7.5)
    assert np.isnan(empty.facade_depth_m) and len(empty.slope) == 0
