"""``distortion:`` in sequence.yaml: read into ``Flight.distortion`` (k1, k2, p1, p2, k3), checked."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from windowcount.flights.flight import FlightError, read_flight
from windowcount.flights.validation import check_distortion


def _flight(root: Path, yaml_text: str | None = None) -> Path:
    (root / "images").mkdir(parents=True)
    rows = ["image,time_s,height_m,pitch_deg,roll_deg,yaw_deg"]
    for i, h in enumerate((1.0, 1.5, 2.0)):
        name = f"f_{i}.png"
        cv2.imwrite(str(root / "images" / name), np.full((6, 8, 3), 90, np.uint8))
        rows.append(f"{name},{i},{h},-10,0,0")
    (root / "telemetry.csv").write_text("\n".join(rows) + "\n")
    if yaml_text is not None:
        (root / "sequence.yaml").write_text(yaml_text)
    return root


def test_mapping_and_list_forms(tmp_path):
    f = read_flight(_flight(tmp_path / "a", "distortion: {k1: -0.2, p2: 0.001}\n"))
    assert f.distortion.tolist() == [-0.2, 0.0, 0.0, 0.001, 0.0]
    f = read_flight(_flight(tmp_path / "b", "distortion: [-0.2, 0.05, 0.001, 0.002]\n"))
    assert f.distortion.tolist() == [-0.2, 0.05, 0.001, 0.002, 0.0]
    f = read_flight(_flight(tmp_path / "c", "distortion: [-0.2, 0.05, 0.001, 0.002, -0.01]\n"))
    assert f.distortion.shape == (5,) and f.distortion[4] == -0.01
    assert f.select(np.array([True, False, True])).distortion is f.distortion  # kept by a sub-flight


def test_absent_or_zero_is_none_and_the_argument_overrides(tmp_path):
    assert read_flight(_flight(tmp_path / "a")).distortion is None
    assert read_flight(_flight(tmp_path / "b", "distortion: {k1: 0, k2: 0.0}\n")).distortion is None
    assert read_flight(_flight(tmp_path / "c", "distortion:\n")).distortion is None
    f = read_flight(_flight(tmp_path / "d", "distortion: {k1: -0.2}\n"), distortion={"k1": 0.1})
    assert f.distortion[0] == 0.1


@pytest.mark.parametrize("text, msg", [
    ("distortion: {k1: abc}\n", r"distortion\.k1='abc' \(from sequence\.yaml in .*\) must be a finite number"),
    ("distortion: {k1: .nan}\n", r"distortion\.k1=nan .*finite number"),
    ("distortion: {k1: true}\n", r"distortion\.k1=True"),
    ("distortion: {k4: 0.1}\n", r"unknown keys \['k4'\] \(from sequence\.yaml"),
    ("distortion: [0.1, 0.2, 0.3]\n", r"not a mapping or a list of 4 or 5 numbers"),
    ("distortion: [0.1, 0.2, x, 0.3]\n", r"distortion\[2\] \(p1\)='x'"),
    ("distortion: -0.2\n", r"not a mapping or a list of 4 or 5 numbers"),
])
def test_bad_values_name_sequence_yaml_the_key_and_the_form(tmp_path, text, msg):
    with pytest.raises(FlightError, match=msg) as e:
        read_flight(_flight(tmp_path, text))
    assert "expected distortion: {k1" in str(e.value)


def test_check_distortion_alone():
    assert check_distortion(None, "x") is None
    assert check_distortion({"k1": "0.1"}, "x").tolist() == [0.1, 0, 0, 0, 0]  # a quoted YAML number too
    with pytest.raises(ValueError, match=r"distortion\.k2=inf \(from here\)"):
        check_distortion({"k2": float("inf")}, "here")
