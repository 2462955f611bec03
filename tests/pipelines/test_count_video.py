"""count VIDEO: a DJI-style video + SRT of a synthetic flight counts the same W / S as the flight's
frames folder, with the camera from the SRT alone (fx within 3 % of the true one) in both SRT
forms; count.json names the video, its camera and source, and its GPS fix."""
import json
import warnings

import pytest
from windowcount.pipelines.counting_pipeline import count_flight_folder, run_count

from tests.helpers.count_flights import count_cfg, write_small_flight
from tests.helpers.video_flights import renamed_detections, write_video_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    root = tmp_path_factory.mktemp("video")
    seq = write_small_flight(root)
    return root, seq, gt_detections_csv(seq, root / "gt.csv")


def _run(**over):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_count(count_cfg(**{"mapping.border_px": 0.0, "panorama.enabled": False,
                                      "detections_sheet.enabled": False, "depth_m": 7.5, **over}))


@pytest.mark.parametrize("form", ["new", "old"])
def test_a_video_counts_as_its_frames_folder(flight, tmp_path, form):
    root, seq, gt = flight
    video, fx = write_video_flight(seq, tmp_path / "card", form=form)
    det = renamed_detections(gt, seq, tmp_path / "gt_video.csv")
    folder = _run(sequence=seq, detections=gt, output_dir=tmp_path / "folder", pitch_source="image")
    out = tmp_path / "out"
    doc = _run(sequence=video, detections=det, output_dir=out, **{"video.step_m": 0.01})
    assert (doc["windows"], doc["storeys"]) == (folder["windows"], folder["storeys"])
    cam = doc["camera"]
    assert abs(cam["fx"] / fx - 1) < 0.03 and cam["fy"] == cam["fx"]
    assert (cam["width"], cam["height"], cam["cx"], cam["cy"]) == (240, 180, 120.0, 90.0)
    assert "DJI_0001.SRT focal_len" in cam["source"]
    assert doc["sequence"] == str(video) and doc["telemetry"] == str(video.with_suffix(".SRT"))
    assert doc["video"]["frames_counted"] == list(range(doc["frames"]))
    assert set(doc["counts_by_pitch_source"]) == {"fixed", "image"}  # the SRT has no gimbal pitch to try
    assert doc["gps"] == pytest.approx({"latitude": 48.8402055, "longitude": 2.3501945}, abs=1e-6)
    assert (out / "video_frames" / "telemetry.csv").is_file() and (out / "report.html").is_file()
    row = (out / "building.csv").read_text().splitlines()[1]
    assert "48.84" in row and "2.35" in row  # latitude, longitude from the SRT


def test_a_rerun_replaces_the_video_frames_and_a_video_needs_its_srt(flight, tmp_path):
    root, seq, gt = flight
    video, _ = write_video_flight(seq, tmp_path / "card")
    out = tmp_path / "out"
    det = renamed_detections(gt, seq, tmp_path / "gt_video.csv")
    _run(sequence=video, detections=det, output_dir=out, **{"video.step_m": 0.01})
    first = sorted(p.name for p in (out / "video_frames" / "images").iterdir())
    again = _run(sequence=video, detections=det, output_dir=out, **{"video.step_m": 0.6})
    now = sorted(p.name for p in (out / "video_frames" / "images").iterdir())
    assert len(now) == again["frames"] < len(first)  # the earlier run's frames are gone
    bare, _ = write_video_flight(seq, tmp_path / "nosrt", srt=False)
    with pytest.raises(SystemExit, match=r"DJI_0001.MP4: a video without telemetry: no DJI_0001.SRT beside it"):
        _run(sequence=bare, output_dir=tmp_path / "x")
    with pytest.raises(SystemExit, match="is a video: give output_dir"):
        count_flight_folder(bare)
    # telemetry=FILE: the SRT from elsewhere
    doc = _run(sequence=bare, detections=det, output_dir=tmp_path / "y", telemetry=video.with_suffix(".SRT"),
               **{"video.step_m": 0.01})
    assert json.loads((tmp_path / "y" / "count.json").read_text())["windows"] == doc["windows"] > 0
