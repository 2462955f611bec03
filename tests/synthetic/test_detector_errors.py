"""The simulated detector: perfect boxes, misses, false boxes on plain wall, a second facade plane
with its own parallax, determinism, config errors; and the fusion benchmark's pure helpers."""
from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np
import pytest

from benchmarks.counting_accuracy import flight_inputs
from benchmarks.counting_fusion import ERRORS_YAML, count_both, load_levels, parse_seeds, parse_sets, summarise
from windowcount.camera import image_to_facade
from windowcount.mapping.counting import CountParams
from windowcount.synthetic.detector_errors import (ErrorModel, error_levels, error_model, simulate_detections)
from windowcount.synthetic.generator import build_facade, make_flight, small_config


@lru_cache(maxsize=None)
def _flight(seed: int, mode: str = "tello"):
    """A geometry-only small flight (240x180 frames), the whole climb."""
    cfg = small_config()
    cfg.flight = dataclasses.replace(cfg.flight, max_frames=0, attitude_mode=mode)
    facade, rng = build_facade(cfg, (seed,), f"f{seed}")
    return make_flight(facade, cfg.flight, rng, cfg.render, flight_id=f"f{seed}", images=False)[0]


def _boxes_of_kind(det, kind: str) -> list[np.ndarray]:
    return [b[k == kind] for b, k in zip(det.boxes, det.kinds)]


def _intersects(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, B) True where boxes a and b share area."""
    return ((np.minimum(a[:, None, 2:], b[None, :, 2:]) - np.maximum(a[:, None, :2], b[None, :, :2])) > 0).all(-1)


def test_zero_error_model_reproduces_the_perfect_boxes():
    fl = _flight(0)
    det = simulate_detections(fl, ErrorModel(), np.random.default_rng(0))
    want = flight_inputs(fl)["boxes"]  # what the counting benchmark feeds as a perfect detector
    assert len(det.boxes) == len(want) == len(fl.annotations)
    for got, exp, k, s, src, wid, anns in zip(det.boxes, want, det.kinds, det.scores, det.sources, det.window_ids,
                                               fl.annotations):
        assert np.array_equal(got, exp)
        assert (k == "window").all() and (src == "model").all() and ((s >= 0.55) & (s <= 0.95)).all()
        assert set(wid.tolist()) <= {a["window_id"] for a in anns}
    assert sum(len(p) for p in det.peak_boxes) == 0 and det.second_plane is None
    x = det.flat()
    assert x["boxes"].shape == (sum(len(b) for b in want), 4) and x["peaks"][0].shape == (0, 4)
    assert np.array_equal(np.bincount(x["frame"], minlength=len(want)), [len(b) for b in want])


def test_miss_rate_drops_about_a_quarter_and_weak_peaks_keep_half_of_them():
    kept = total = peaks = 0
    model = ErrorModel(miss_rate=0.25, weak_peak_rate=0.5)
    for seed in range(10):
        fl = _flight(seed)
        det = simulate_detections(fl, model, np.random.default_rng(seed))
        total += sum(len(b) for b in det.true_boxes)
        kept += sum(len(b) for b in det.boxes)
        peaks += sum(len(b) for b in det.peak_boxes)
        for b, t, pb, ps in zip(det.boxes, det.true_boxes, det.peak_boxes, det.peak_scores):
            # no jitter: kept boxes and peaks are true boxes, never the same one twice in a frame
            both = np.concatenate([b, pb])
            assert (both[:, None, :] == t[None, :, :]).all(-1).any(1).all()
            assert len(np.unique(both, axis=0)) == len(both)
            assert ((ps >= 0.1) & (ps <= 0.4)).all()
    assert total > 500
    assert abs(1 - kept / total - 0.25) < 0.05
    assert abs(peaks / (total - kept) - 0.5) < 0.1


def test_jitter_moves_free_edges_by_its_share_of_the_box_and_keeps_cut_edges():
    rel, cut_moved = [], []
    for seed in range(4):
        fl = _flight(seed)
        det = simulate_detections(fl, ErrorModel(jitter=0.05), np.random.default_rng(seed))
        w, h = fl.intrinsics.width, fl.intrinsics.height
        for b, t, wid, ids in zip(det.boxes, det.true_boxes, det.window_ids, _perfect_ids(fl)):
            t = t[np.searchsorted(ids, wid)]  # the true box of each kept one (ids are sorted in a frame)
            wh = np.tile(t[:, 2:] - t[:, :2], 2)
            on_border = np.concatenate([t[:, :2] <= -0.5, t[:, 2:] >= [w - 0.5, h - 0.5]], 1)
            rel.append(((b - t) / wh)[~on_border])
            cut_moved.append(np.abs(b - t)[on_border])
    rel, cut_moved = np.concatenate(rel), np.concatenate(cut_moved)
    assert len(rel) > 400 and len(cut_moved) > 20
    assert abs(np.std(rel) - 0.05) < 0.01 and abs(np.mean(rel)) < 0.01
    assert cut_moved.max() == 0.0


def _perfect_ids(fl) -> list[np.ndarray]:
    from windowcount.synthetic.detector_errors import perfect_boxes

    ids = perfect_boxes(fl)[1]
    assert all((np.diff(i) > 0).all() for i in ids)
    return ids


def test_false_boxes_lie_on_plain_wall_clear_of_every_window():
    n = frames = 0
    for seed in range(3):
        fl = _flight(seed)
        intr, lay = fl.intrinsics, fl.facade.layout
        det = simulate_detections(fl, ErrorModel(false_per_frame=1.0), np.random.default_rng(seed))
        for f, (fb, anns) in enumerate(zip(_boxes_of_kind(det, "false"), fl.annotations)):
            frames += 1
            n += len(fb)
            if not len(fb):
                continue
            q = np.array([a["quad"] for a in anns]).reshape(-1, 4, 2)
            windows = np.concatenate([q.min(1), q.max(1)], 1)  # unclipped: slivers at the border too
            assert not _intersects(fb, windows).any()
            assert not _intersects(fb, fb)[~np.eye(len(fb), dtype=bool)].any()
            assert (fb[:, :2] >= -0.5).all() and (fb[:, 2] <= intr.width - 0.5).all() and (fb[:, 3] <= intr.height - 0.5).all()
            on = image_to_facade(fb[:, [0, 1, 2, 3, 0, 3, 2, 1]].reshape(-1, 2), intr, fl.plan.poses[f])
            assert (on >= 0).all() and (on[:, 0] <= lay.width_m).all() and (on[:, 1] <= lay.height_m).all()
            whole = windows[[not a["truncated"] for a in anns]]
            if len(whole):  # window-sized: the frame's median whole window
                size = np.median(whole[:, 2:] - whole[:, :2], axis=0)
                assert np.allclose(fb[:, 2:] - fb[:, :2], size)
        assert (det.window_ids[0][det.kinds[0] == "false"] == -1).all()
    # Poisson(1) a frame, fewer where a frame has no window-sized plain wall
    assert 0.5 * frames < n <= 1.3 * frames


def test_second_plane_windows_move_at_their_own_image_speed():
    """A neighbour at 2 x the facade distance moves across the image half as fast as the facade's
    windows when the drone climbs (tello mode: little attitude jitter)."""
    ratios = []
    for seed in range(4):
        fl = _flight(seed)
        det = simulate_detections(fl, ErrorModel(second_plane=1.0, second_plane_depth_factor=2.0), np.random.default_rng(seed))
        plane = det.second_plane
        assert plane is not None and plane.z_m == pytest.approx(-fl.plan.depth_true_m)
        h = fl.intrinsics.height

        def centres(kind: str) -> dict[tuple[int, int], float]:  # (frame, id) -> box centre y
            out = {}
            for f, (b, k, i) in enumerate(zip(det.boxes, det.kinds, det.window_ids)):
                m = (k == kind) & (b[:, 1] > -0.5) & (b[:, 3] < h - 0.5)  # top and bottom seen
                out.update({(f, int(j)): 0.5 * (y1 + y2) for j, y1, y2 in zip(i[m], b[m, 1], b[m, 3])})
            return out

        def speed(c: dict) -> float:  # median image y shift per metre of climb, frame to next frame
            hs = [p.height for p in fl.plan.poses]
            d = [(c[(f + 1, j)] - y) / (hs[f + 1] - hs[f]) for (f, j), y in c.items() if (f + 1, j) in c]
            return float(np.median(d)) if len(d) >= 3 else np.nan

        sec, fac = speed(centres("second_plane")), speed(centres("window"))
        assert fac > 0  # climbing: the facade moves down the image
        ratios.append(sec / fac)
        ids = np.concatenate([i[k == "second_plane"] for i, k in zip(det.window_ids, det.kinds)])
        assert len(ids) and ids.max() < len(plane.windows_m)
    ratios = np.array(ratios)
    assert np.isfinite(ratios).sum() >= 3
    assert np.all(np.abs(ratios[np.isfinite(ratios)] - 0.5) < 0.15), ratios  # the facade: 1
    # the facade windows are the same with or without the neighbour (own random streams)
    fl = _flight(0)
    a = simulate_detections(fl, ErrorModel(miss_rate=0.2, jitter=0.05), np.random.default_rng(9))
    b = simulate_detections(fl, ErrorModel(miss_rate=0.2, jitter=0.05, second_plane=1.0), np.random.default_rng(9))
    for ba, ka, bb, kb in zip(a.boxes, a.kinds, b.boxes, b.kinds):
        assert np.array_equal(ba[ka == "window"], bb[kb == "window"])


def test_seeded_simulation_is_deterministic():
    fl = _flight(2)
    model = error_model({"miss_rate": 0.25, "jitter": 0.05, "false_per_frame": 0.5, "weak_peak_rate": 0.5,
                         "false_peak_per_frame": 0.5, "second_plane": 1.0})
    x1 = simulate_detections(fl, model, np.random.default_rng(5)).flat()
    x2 = simulate_detections(fl, model, np.random.default_rng(5)).flat()
    x3 = simulate_detections(fl, model, np.random.default_rng(6)).flat()
    for k in ("boxes", "frame", "scores", "sources", "kinds", "window_ids", "peak_kinds", "peak_window_ids"):
        assert np.array_equal(x1[k], x2[k]), k
    assert all(np.array_equal(p, q) for p, q in zip(x1["peaks"], x2["peaks"]))
    assert set(x1["kinds"].tolist()) == {"window", "false", "second_plane"}
    assert set(x1["peak_kinds"].tolist()) == {"window", "false", "second_plane"}
    assert x1["boxes"].shape != x3["boxes"].shape or not np.array_equal(x1["boxes"], x3["boxes"])


def test_bad_config_is_an_error_naming_it():
    with pytest.raises(ValueError, match=r"unknown keys \['miss'\]"):
        error_model({"miss": 0.1})
    with pytest.raises(ValueError, match=r"level 'noisy': unknown keys \['jiter'\]"):
        error_levels({"ok": {}, "noisy": {"jiter": 0.1}})
    with pytest.raises(ValueError, match="miss_rate"):
        error_model({"miss_rate": 1.5})
    with pytest.raises(ValueError, match="second_plane_depth_factor"):
        error_model({"second_plane_depth_factor": 1.0})
    with pytest.raises(ValueError, match="peak_score"):
        error_model({"peak_score": [0.5, 0.2]})
    assert error_model({"true_score": [0.6, 0.9]}).true_score == (0.6, 0.9)
    assert error_model(None) == ErrorModel()


def test_committed_error_levels():
    levels = load_levels(ERRORS_YAML)
    assert {"perfect", "realistic", "realistic_second_plane", "persistent"} <= set(levels)
    p = levels["persistent"]
    assert p.setback_openings > 0 and p.doorways > 0 and p.persistent_miss_rate > 0 and p.miss_rate == 0.25
    assert levels["perfect"] == ErrorModel()
    r = levels["realistic"]
    assert (r.miss_rate, r.jitter, r.false_per_frame, r.weak_peak_rate, r.second_plane) == (0.25, 0.05, 0.2, 0.5, 0.0)
    assert levels["realistic_second_plane"] == dataclasses.replace(r, second_plane=1.0)
    with pytest.raises(ValueError, match="no levels"):
        load_levels(ERRORS_YAML, ["nope"])


def test_benchmark_helpers():
    assert parse_seeds("0-3,7,2") == [0, 1, 2, 3, 7]
    assert len(parse_seeds("100-149")) == 50
    with pytest.raises(ValueError):
        parse_seeds("5-1")
    assert parse_sets(["min_frames=2", "fusion=false"]) == {"min_frames": 2, "fusion": False}
    with pytest.raises(ValueError, match="not a CountParams field"):
        parse_sets(["nope=1"])
    # one flight through both counts: perfect boxes of a small flight give numbers and a summary
    fl = _flight(0, "gimbal")
    row = count_both(fl, simulate_detections(fl, ErrorModel(), np.random.default_rng(0)), CountParams())
    assert row["truth_windows"] == fl.truth["windows"] and row["old"]["windows"] > 0
    s = summarise([row])
    assert s["flights"] == 1 and 0.0 <= s["old"]["windows_exact"] <= 1.0 and s["false_per_frame"] == 0.0


def test_persistent_false_windows_are_seen_in_most_frames_and_are_not_windows():
    model = ErrorModel(setback_openings=3.0, doorways=2.0, persistent_hit_rate=0.85)
    found = {"setback": 0, "doorway": 0}
    for seed in range(6):
        fl = _flight(seed)
        det = simulate_detections(fl, model, np.random.default_rng(seed))
        pers = det.persistent
        assert pers is not None and len(pers.boxes_m) == len(pers.z_m) == len(pers.kinds)
        # set back behind the wall, doorways on it and standing on the ground, all clear of the windows
        assert (pers.z_m[pers.kinds == "setback"] <= -0.8).all() and (pers.z_m[pers.kinds == "doorway"] == 0).all()
        assert (pers.boxes_m[pers.kinds == "doorway", 1] == 0).all()
        assert not _intersects(pers.boxes_m, fl.facade.layout.windows_m).any()
        for kind in found:
            n = sum(int((k == kind).sum()) for k in det.kinds)
            found[kind] += n
            ids = np.concatenate([i[k == kind] for i, k in zip(det.window_ids, det.kinds)])
            assert (ids == -1).all()  # never a facade window: not in the truth
    assert found["setback"] > 0 and found["doorway"] > 0


def test_persistent_misses_drop_most_boxes_of_few_windows():
    fl = _flight(1)
    base = simulate_detections(fl, ErrorModel(), np.random.default_rng(3))
    hard = simulate_detections(fl, ErrorModel(persistent_miss_rate=0.3, persistent_miss_frames=0.9),
                               np.random.default_rng(3))
    ids_b = np.concatenate(base.window_ids)
    ids_h = np.concatenate(hard.window_ids)
    kept = {int(w): np.mean(ids_h == w) * len(ids_h) / max(np.sum(ids_b == w), 1) for w in np.unique(ids_b)}
    share = np.array(list(kept.values()))
    assert ((share < 0.4).mean() > 0.1) and ((share == 1.0).mean() > 0.4)  # a few windows lose most boxes, most none


def test_new_errors_off_leave_the_other_errors_as_they_were():
    fl = _flight(2)
    model = ErrorModel(miss_rate=0.25, weak_peak_rate=0.5, jitter=0.05, false_per_frame=0.2, second_plane=1.0)
    a = simulate_detections(fl, model, np.random.default_rng(5)).flat()
    b = simulate_detections(fl, dataclasses.replace(model, setback_openings=3.0, doorways=2.0),
                            np.random.default_rng(5)).flat()
    other = ~np.isin(b["kinds"], ["setback", "doorway"])
    assert (~other).any()  # the new errors are there ...
    assert np.array_equal(a["boxes"], b["boxes"][other]) and np.array_equal(a["peaks"][0], b["peaks"][0])  # ... on top
