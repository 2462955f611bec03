"""The flight's warnings (pipelines.count_summary.fusion_warnings): each names the windows or
candidates to check, and stays quiet on a clean count."""
import dataclasses

import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose
from windowcount.mapping.counting import CountParams, count_from_boxes, flatten
from windowcount.pipelines.count_summary import BORDERLINE_FRACTION, fusion_warnings

from tests.helpers.mapping_scenes import facade_windows, project_boxes

INTR = CameraIntrinsics()


def _clean_count():
    win = facade_windows(storeys=3, per_storey=2, x0=-2.0)
    poses = [CameraPose(0.0, float(h), 7.5, -11.5) for h in np.arange(1.0, win[:, 3].max() + 0.3, 0.35)]
    b, fr, s = flatten([project_boxes(win, INTR, p)[0] for p in poses])
    att = np.array([[p.pitch_deg, 0.0, 0.0] for p in poses])
    res = count_from_boxes(b, fr, s, np.array([p.height for p in poses]), att, INTR, 7.5, CountParams(border_px=0.0),
                           camera_x_m=np.zeros(len(poses)))
    return res, len(poses), fr


def test_a_clean_count_has_no_warning():
    res, n, fr = _clean_count()
    assert res.windows == 6 and fusion_warnings(res, n, fr) == []


def test_borderline_cut_windows_and_often_seen_candidates_are_named():
    res, n, fr = _clean_count()
    part = np.zeros(res.windows, bool)
    part[[1, 4]] = True
    vf = np.ones(res.windows)
    vf[1], vf[4] = BORDERLINE_FRACTION - 0.05, BORDERLINE_FRACTION + 0.05  # only window 1 is near the half
    rejected = [
        {"id": "r0", "reason": "low_support", "partial": False, "detections": 6, "visibility_support": 0.4},
        {"id": "r1", "reason": "low_support", "partial": False, "detections": 1, "visibility_support": 0.1},
        {"id": "r2", "reason": "off_plane", "partial": False, "detections": 9, "visibility_support": 0.9},
    ]
    w = fusion_warnings(dataclasses.replace(res, partial=part, visible_fraction=vf, rejected=rejected), n, fr)
    assert any("(ids [1])" in x and "cut" in x for x in w)
    assert any("r0" in x and "r1" not in x and "r2" not in x for x in w)
    filled = np.zeros(res.windows, bool)
    filled[2] = True
    w = fusion_warnings(dataclasses.replace(res, cell_filled=filled), n, fr)
    assert len(w) == 1 and "(ids [2])" in w[0] and "lattice" in w[0]
