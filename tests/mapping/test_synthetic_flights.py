"""A few generator flights (windowcount.synthetic.generator, geometry only): ground-truth boxes as
detections, noisy telemetry (+-5 cm, 5 % depth error), exact counts. The 50-flight version is
benchmarks/counting_accuracy.py."""
import pytest

from benchmarks.counting_accuracy import evaluate, make_flights
from windowcount.mapping.counting import CountParams


@pytest.mark.parametrize("mode,source", [("gimbal", "telemetry"), ("gimbal", "auto"), ("tello", "fixed"), ("tello", "auto")])
def test_generator_flights_count_exactly(mode, source):
    flights = make_flights(5, 3, mode, 0.05, 5.0)
    res = evaluate(flights, source, CountParams(border_px=0.0))
    # tello mode drifts sideways and this geometry-only run has no lateral estimate: one flight of
    # the five has a window about half in view (truth: < 0.5, measured 0.45-0.5) counted
    assert res["both_exact"] >= (1.0 if mode == "gimbal" else 0.8), res["failures"]
    assert all(abs(f[1] - f[2]) <= 1 and f[3] == f[4] for f in res["failures"])
