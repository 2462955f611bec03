"""The counting stage on simulated flights: windows projected with project_points, noisy
telemetry (whole-degree pitch, +-3 degree jitter, +-5 cm height, 5 % depth error)."""
import numpy as np
import pytest

from windowcount.camera import CameraIntrinsics
from windowcount.mapping.counting import CountParams, count_from_boxes, flatten
from windowcount.mapping.plane import camera_attitude
from tests.helpers.mapping_scenes import facade_windows, seen_in_view, seen_whole, simulate_flight


def _run(seed: int, method: str = "pinhole", source: str = "telemetry", depth_error: float = 0.05, fusion: bool = True):
    rng = np.random.default_rng(seed)
    win = facade_windows(storeys=int(rng.integers(2, 6)), per_storey=int(rng.integers(1, 4)),
                         storey_h=float(rng.uniform(2.8, 3.8)), x0=float(rng.uniform(-3.5, -1.0)))
    intr = CameraIntrinsics()
    poses, boxes, whole, log_h, log_pitch = simulate_flight(win, rng)
    b, fr, s = flatten(boxes)
    att = camera_attitude(log_pitch, np.zeros(len(poses)), np.zeros(len(poses)), -11.5, False, source)
    depth = 7.5 * (1 + rng.choice([-1, 1]) * depth_error)
    res = count_from_boxes(b, fr, s, log_h, att, intr, depth, CountParams(method=method, border_px=0.0, fusion=fusion))
    # the fusion counts windows half in view in some frame; the per-frame merge those seen whole
    truth = seen_in_view(win, intr, poses) if fusion else seen_whole(win, intr, poses)
    storeys = len(np.unique(np.round(win[truth, 1], 3)))
    return res, int(truth.sum()), storeys


@pytest.mark.parametrize("fusion", [True, False])
@pytest.mark.parametrize("seed", range(12))
def test_noisy_flights_count_exactly(seed, fusion):
    res, windows, storeys = _run(seed, fusion=fusion)
    assert (res.windows, res.storeys) == (windows, storeys)
    assert len(res.windows_per_storey) == storeys and sum(res.windows_per_storey) == windows
    assert all(2.5 < h < 4.0 for h in res.storey_heights_m)


def test_the_right_pitch_source_makes_frames_agree():
    # the logged pitch follows the camera here: ignoring it (fixed) leaves +-3 degree errors
    for seed in range(6):
        assert _run(seed)[0].extra["consistency"] > _run(seed, source="fixed")[0].extra["consistency"]


def test_paper_method_counts_with_exact_telemetry():
    rng = np.random.default_rng(3)
    win = facade_windows(storeys=3, per_storey=2)
    intr = CameraIntrinsics()
    poses, boxes, whole, log_h, log_pitch = simulate_flight(win, rng, mount=0.0, pitch_jitter=0.0, h_noise=0.0)
    b, fr, s = flatten(boxes)
    res = count_from_boxes(b, fr, s, log_h, np.zeros((len(poses), 3)), intr, 7.5, CountParams(method="paper", border_px=0.0))
    assert (res.windows, res.storeys) == (int(seen_whole(win, intr, poses).sum()), 3)
    # X came back in metres for the output (D/f about the principal point)
    assert np.all(np.abs(res.unique[:, 0] - np.array([-3.0, -0.5])[None].T).min(0) < 0.1)


def test_ratio_uses_given_facade_size():
    res, *_ = _run(0)
    b = res.unique
    res2, *_ = _run(0)
    area = np.sum((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))
    assert 0 < res.window_to_facade_ratio < 1
    rng = np.random.default_rng(0)
    from windowcount.mapping.counting import count_from_boxes as cf  # same inputs, user-given 10 x 20 m facade
    win = facade_windows(storeys=int(rng.integers(2, 6)), per_storey=int(rng.integers(1, 4)),
                         storey_h=float(rng.uniform(2.8, 3.8)), x0=float(rng.uniform(-3.5, -1.0)))
    poses, boxes, _, log_h, log_pitch = simulate_flight(win, rng)
    bb, fr, s = flatten(boxes)
    att = camera_attitude(log_pitch, np.zeros(len(poses)), np.zeros(len(poses)), -11.5, False, "telemetry")
    r = cf(bb, fr, s, log_h, att, CameraIntrinsics(), 7.5, CountParams(border_px=0.0), facade_size_m=(10.0, 20.0))
    assert r.facade_area_m2 == 200.0
    assert abs(r.window_to_facade_ratio - area / 200.0) < 0.02


def test_counting_errors():
    from windowcount.mapping.counting import counting_errors

    e = counting_errors({"windows": 9, "storeys": 3, "window_to_facade_ratio": 0.2},
                        {"windows": 10, "storeys": 3, "window_to_facade_ratio_strip": 0.25})
    assert e["window_error"] == -1 and e["storey_error"] == 0 and not e["exact"] and e["storeys_exact"]
    assert e["ratio_error"] == pytest.approx(-0.05)
    assert counting_errors({"windows": 2, "storeys": 1, "window_to_facade_ratio": None}, {"windows": 2, "storeys": 1})["ratio_error"] is None
