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
    assert res["both_exact"] == 1.0, res["failures"]
