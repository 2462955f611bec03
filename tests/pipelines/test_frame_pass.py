"""The frame pass of the counting pipeline: each frame decoded once, by threads ahead of the
detector, with the same attitudes and feature matches as the stages that decoded it themselves."""
import warnings

import numpy as np
import pytest

import windowcount.pipelines.camera_trajectory as ct
import windowcount.pipelines.frame_pass as fp
from windowcount.flights.flight import read_flight

from tests.helpers.count_flights import write_small_flight


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    seq = write_small_flight(tmp_path_factory.mktemp("pass"))
    return fp.FrameSource(read_flight(seq))


def match_pairs(frames, depth_opts, need_depth, need_steps):
    """The matching stage as it was before the single pass (the reference the pass must equal):
    each pair's frames decoded again, features computed per frame, in pair order."""
    from windowcount.mapping.depth import match_feature_sets, orb_features

    rule = fp.PairRule(need_depth, need_steps, depth_opts["min_dh_m"], depth_opts["max_dh_m"], depth_opts["max_gap"])
    out, live = {}, {}
    for a, b in sorted(rule.pairs(frames.flight.height_m)):
        for k in [k for k in live if k < a]:
            del live[k]
        for k in (a, b):
            if k not in live:
                img = frames[k]
                live[k] = None if img is None else orb_features(img)
        if live[a] is not None and live[b] is not None:
            out[(a, b)] = match_feature_sets(live[a], live[b])
    return out


def _pass(frames, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fp.scan_frames(frames, frames.flight.camera, **kw)


@pytest.mark.parametrize("workers", [0, 2])
def test_the_pass_gives_what_the_stages_gave_one_by_one(frames, workers):
    rule = fp.PairRule(depth=True, steps=True, min_dh_m=0.1, max_dh_m=3.0, max_gap=3)
    got = _pass(frames, lines=True, pairs=rule, workers=workers)
    n = len(frames)
    assert got.kept.tolist() == list(range(n)) and got.unreadable == []
    # the stages as they were: the attitude from each frame's lines, matches of each pair decoded again
    ref_att = ct._image_attitude(frames, frames.flight.camera, False)
    assert np.array_equal(got.image_attitude, ref_att, equal_nan=True)
    ref = match_pairs(frames, {"min_dh_m": 0.1, "max_dh_m": 3.0, "max_gap": 3}, True, True)
    assert list(got.matches) == sorted(ref) == sorted(rule.pairs(frames.flight.height_m))
    assert any(k[1] - k[0] > 1 for k in got.matches)  # depth pairs, not only the consecutive ones
    for p in ref:
        assert np.array_equal(got.matches[p][0], ref[p][0]) and np.array_equal(got.matches[p][1], ref[p][1])
    assert sum(len(m[0]) for m in got.matches.values()) > 0
    assert got.seconds["pass"] > 0 and got.seconds["line_segments"] > 0 and got.seconds["match"] > 0


def test_the_detector_sees_every_readable_frame_in_order_and_the_wanted_ones_are_kept(frames):
    seen = []
    wanted = set(frames.flight.images[::2])
    got = _pass(frames, detect=lambda name, img: seen.append((name, img.shape)), wanted=wanted.__contains__,
                pairs=fp.PairRule(depth=False, steps=True), workers=2)
    h, w = frames.flight.camera.height, frames.flight.camera.width
    assert seen == [(n, (h, w, 3)) for n in frames.flight.images]
    assert got.kept.tolist() == list(range(0, len(frames), 2)) and got.image_attitude is None
    assert list(got.matches) == [(k, k + 1) for k in range(len(got.kept) - 1)]  # consecutive among the kept


def test_an_unreadable_frame_is_warned_once_and_skipped(frames, tmp_path):
    import shutil

    seq = tmp_path / "fl"
    shutil.copytree(frames.flight.root, seq)
    bad = sorted((seq / "images").glob("*.png"))[2]
    bad.write_bytes(b"broken")
    src = fp.FrameSource(read_flight(seq))
    with pytest.warns(UserWarning, match=bad.name) as rec:
        got = fp.scan_frames(src, src.flight.camera, lines=True, workers=2)
    assert got.unreadable == [bad.name] and 2 not in got.kept.tolist() and len(got.image_attitude) == len(src) - 1
    assert sum(bad.name in str(r.message) for r in rec) == 1
    assert sum(bad.name in m for m in src.flight.warnings) == 1
    again = fp.scan_frames(src, workers=2)  # known unreadable: not decoded nor warned again
    assert again.unreadable == [bad.name] and sum(bad.name in m for m in src.flight.warnings) == 1


def test_an_error_in_a_worker_reaches_the_caller(frames, monkeypatch):
    def broken(flight, i):
        raise RuntimeError("decoder exploded")

    monkeypatch.setattr(fp, "read_frame", broken)
    with pytest.raises(RuntimeError, match="decoder exploded"):
        fp.scan_frames(fp.FrameSource(frames.flight), workers=2)
