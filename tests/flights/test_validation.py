"""Physical inputs of a flight checked at the edge: depth, camera, heights, frame sizes, height suffixes."""
import csv
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from windowcount.flights.flight import FlightError, FlightWarning, height_suffix, read_flight
from windowcount.flights.validation import (
    check_camera, check_depth, check_frame_sizes, check_heights, looks_like_frame_numbers,
)


def _png(path: Path, size=(8, 6)) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((size[1], size[0], 3), 100, np.uint8))


def _csv_flight(root: Path, heights_m, names=None, seq: dict | None = None) -> Path:
    """Frames + telemetry.csv with the given ``height_m`` column (+ sequence.yaml)."""
    names = names or [f"f_{i:05d}.png" for i in range(len(heights_m))]
    for n in names:
        _png(root / "images" / n)
    with (root / "telemetry.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["image", "time_s", "height_m", "pitch_deg", "roll_deg", "yaw_deg"])
        w.writerows([n, i, h, 0, 0, 0] for i, (n, h) in enumerate(zip(names, heights_m)))
    if seq is not None:
        (root / "sequence.yaml").write_text(yaml.safe_dump(seq))
    return root


# ----------------------------------------------------------------------------- depth
@pytest.mark.parametrize("bad", [-1.0, 0.0, float("nan"), float("inf"), "abc"])
def test_depth_must_be_a_positive_number_of_metres(bad):
    with pytest.raises(ValueError, match=r"depth_m.*from the depth_m= argument.*metres"):
        check_depth(bad, "the depth_m= argument")


def test_depth_in_centimetres_is_named_as_such():
    with pytest.raises(ValueError, match=r"750.*over 100 m.*centimetres"):
        check_depth(750, "sequence.yaml")
    assert check_depth(7.5, "x") == 7.5 and check_depth("6", "x") == 6.0


@pytest.mark.parametrize("seq_depth, arg, match", [(-2, None, r"sequence\.yaml"), (5, 0.0, r"depth_m= argument"),
                                                   (750, None, r"sequence\.yaml.*centimetres")])
def test_read_flight_rejects_bad_depth_naming_its_source(tmp_path, seq_depth, arg, match):
    root = _csv_flight(tmp_path, [1.0, 1.5, 2.0], seq={"depth_m": seq_depth})
    with pytest.raises(FlightError, match=match):
        read_flight(root, depth_m=arg)


# ----------------------------------------------------------------------------- camera
@pytest.mark.parametrize("key, value, match", [
    ("fx", 0, "camera.fx"), ("fy", -920, "camera.fy"), ("fx", float("nan"), "camera.fx"), ("width", 0, "camera.width"),
    ("height", -1, "camera.height"), ("cx", 2000, "principal point"), ("cy", -10, "principal point"),
    ("width", 960.5, "camera.width"), ("fx", "abc", "camera.fx"),
])
def test_camera_intrinsics_are_checked(key, value, match):
    cam = {"width": 960, "height": 720, "fx": 920.0, "fy": 920.0, "cx": None, "cy": None, key: value}
    with pytest.raises(ValueError, match=match):
        check_camera(cam, {key: "sequence.yaml"})
    check_camera({"width": 960, "height": 720, "fx": 920.0, "fy": 920.0, "cx": 479.5, "cy": 359.5}, "default")


def test_read_flight_rejects_a_zero_focal_length_naming_its_source(tmp_path):
    root = _csv_flight(tmp_path, [1.0, 1.5, 2.0], seq={"camera": {"cx": 5000}})
    with pytest.raises(FlightError, match=r"camera\.cx=5000.*sequence\.yaml.*principal point"):
        read_flight(root)
    with pytest.raises(FlightError, match=r"camera\.fx=0.*camera\.fx= argument"):
        read_flight(root, camera={"fx": 0, "cx": 400})


# ----------------------------------------------------------------------------- heights
def test_heights_in_centimetres_are_an_error_suggesting_the_unit():
    h = np.array([100.0, 130, 160, 190, 730])
    with pytest.raises(ValueError, match=r"telemetry\.csv.*730.*centimetres"):
        check_heights(h, [f"f{i}" for i in range(5)], "telemetry.csv")


def test_a_climb_no_drone_makes_between_frames_is_an_error():
    h = np.array([0.2, 12.0, 24.0, 36.0, 48.0, 60.0])  # 12 m per frame: cm read as m (0.2 -> 0.6 m)
    with pytest.raises(ValueError, match=r"12.* m between frames.*centimetres"):
        check_heights(h, [f"f{i}" for i in range(6)], "log")


def test_negative_heights_beyond_noise_are_a_warning():
    names = ["a", "b", "c", "d"]
    assert check_heights(np.array([-0.1, 1.0, 1.5, 2.0]), names, "log") == []  # sensor noise at take-off
    (w,) = check_heights(np.array([-3.0, 1.0, 1.5, 2.0]), names, "log")
    assert "below the take-off" in w and "'a'" in w and "-3" in w
    assert check_heights(np.array([0.9, 1.0, 1.3, 1.6, np.nan, 9.8, 10.2]), list("abcdefg"), "log") == []  # Bakul-like


def test_read_flight_with_heights_in_cm_is_an_error(tmp_path):
    root = _csv_flight(tmp_path, [100, 130, 160, 190, 220, 730])
    with pytest.raises(FlightError, match=r"telemetry\.csv.*centimetres"):
        read_flight(root)


def test_read_flight_records_negative_heights(tmp_path):
    root = _csv_flight(tmp_path, [-4.0, 1.0, 1.5, 2.0])
    with pytest.warns(FlightWarning, match="below the take-off"):
        f = read_flight(root)
    assert any("below the take-off" in w for w in f.warnings)


# ----------------------------------------------------------------------------- frame sizes
def test_frames_of_another_size_are_named_and_dropped():
    sizes = np.array([[960, 720], [960, 720], [640, 480], [960, 720]])
    keep, notes = check_frame_sizes(sizes, ["a", "b", "c", "d"], "DIR/images")
    assert keep.tolist() == [True, True, False, True]
    assert len(notes) == 1 and "c" in notes[0] and "640x480" in notes[0] and "960x720" in notes[0]
    keep, notes = check_frame_sizes(sizes[[0, 1, 3]], ["a", "b", "d"], "x")
    assert keep.all() and notes == []


# ----------------------------------------------------------------------------- height suffixes
def test_only_a_separate_number_is_a_height_suffix():
    assert height_suffix("IMG_A1.jpg") is None and height_suffix("frameA12.png") is None
    assert height_suffix("bakul3_002_00090.png") == 90 and height_suffix("00090.png") == 90
    assert looks_like_frame_numbers([1, 2, 3, 4]) and not looks_like_frame_numbers([90, 100, 130, 160])


def test_names_without_a_height_suffix_give_no_height(tmp_path):
    for n in ("IMG_A1.jpg", "IMG_A2.jpg", "IMG_A3.jpg"):
        _png(tmp_path / "images" / n)
    with pytest.raises(FlightError, match=rf"{tmp_path}.*telemetry\.csv.*myfile\.txt.*_00090"):
        read_flight(tmp_path)


def test_frame_counters_are_not_heights(tmp_path):
    for i in range(1, 6):
        _png(tmp_path / f"DJI_{i:04d}.png")
    with pytest.raises(FlightError, match="frame numbers"):
        read_flight(tmp_path)


def test_a_frame_without_telemetry_or_height_suffix_is_skipped_not_guessed(tmp_path):
    root = _csv_flight(tmp_path, [1.0, 2.0, 3.0], names=["IMG_A1.png", "IMG_A3.png", "IMG_A4.png"])
    _png(root / "images" / "IMG_A2.png")  # no telemetry line, no height in its name
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = read_flight(root)
    assert "IMG_A2.png" not in f.images and (f.height_m >= 1.0).all()
