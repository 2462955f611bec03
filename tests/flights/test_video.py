"""A video + its SRT as a flight folder (flights.video): the frames chosen along the climb, the
sharpest near each, the camera from the SRT, and the named errors."""
import cv2
import numpy as np
import pytest
import yaml
from windowcount.flights.folder import read_flight
from windowcount.flights.record import FlightError
from windowcount.flights.video import climb_frames, is_video, sharpness, telemetry_beside, video_to_flight_folder

from tests.helpers.video_flights import srt_text


def test_climb_frames_are_evenly_spaced_in_height():
    h = np.r_[np.zeros(5), np.linspace(0, 3, 31), np.full(5, 3.0), np.linspace(3, 2, 11)]  # hover, climb, hover, descend
    idx = climb_frames(h, 0.5)
    assert idx[0] == 0 and np.all(np.diff(idx) > 0)
    assert np.all(np.abs(np.diff(h[idx])) >= 0.5 - 1e-9)
    assert len(idx) == 1 + 6 + 2  # six steps up, two down
    assert len(climb_frames(h, 0.05, max_frames=10)) <= 10  # the step grows to fit
    assert climb_frames(np.zeros(0), 0.3).tolist() == []


def test_sharpness_prefers_the_sharp_frame():
    rng = np.random.default_rng(0)
    sharp = (rng.random((120, 160, 3)) * 255).astype(np.uint8)
    blurred = cv2.GaussianBlur(sharp, (9, 9), 3)
    assert sharpness(sharp) > 5 * sharpness(blurred)


def _video(path, frames, fps=5.0):
    h, w = frames[0].shape[:2]
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for f in frames:
        wr.write(f)
    wr.release()
    return path


def test_a_video_becomes_a_flight_folder_with_the_sharpest_frames(tmp_path):
    rng = np.random.default_rng(1)
    base = (rng.random((96, 128, 3)) * 255).astype(np.uint8)
    # 20 frames climbing 0.1 m each; every third frame blurred
    frames = [cv2.GaussianBlur(base, (11, 11), 4) if k % 3 else base.copy() for k in range(20)]
    video = _video(tmp_path / "DJI_0007.MP4", frames)
    heights = [0.1 * k for k in range(20)]
    (tmp_path / "DJI_0007.SRT").write_text(srt_text(heights, 5.0, 24.0))
    assert is_video(video) and not is_video(tmp_path) and telemetry_beside(video) == tmp_path / "DJI_0007.SRT"
    vf = video_to_flight_folder(video, tmp_path / "flight", step_m=0.3, search=3)
    # a frame each 0.3 m (every third), each the sharpest of its three: the unblurred one
    assert vf.frames == [0, 3, 6, 9, 12, 15, 18] and vf.frames_in_video == 20 and vf.fps == 5.0
    assert vf.camera["fx"] == pytest.approx(24.0 * np.hypot(128, 96) / 43.27) and vf.camera["cx"] == 64.0
    assert "focal_len 24 mm" in vf.camera["source"] and vf.gps is not None
    f = read_flight(vf.folder)
    assert f.images == [f"frame_{k:06d}.jpg" for k in vf.frames]
    np.testing.assert_allclose(f.height_m, [heights[k] for k in vf.frames], atol=1e-3)
    assert f.camera.fx == pytest.approx(vf.camera["fx"]) and (f.camera.width, f.camera.height) == (128, 96)
    seq = yaml.safe_load((vf.folder / "sequence.yaml").read_text())
    assert seq["pitch_offset_deg"] == 0.0
    # camera= given wins over the SRT
    given = video_to_flight_folder(video, tmp_path / "given", camera={"fx": 100.0, "fy": None}, step_m=0.3)
    assert given.camera["fx"] == given.camera["fy"] == 100.0 and given.camera["source"].startswith("camera=")


def test_what_a_video_without_telemetry_or_frames_says(tmp_path):
    base = np.zeros((48, 64, 3), np.uint8)
    video = _video(tmp_path / "clip.mp4", [base] * 4)
    with pytest.raises(FlightError, match=r"clip.mp4: a video without telemetry: no clip.SRT beside it; give telemetry=FILE"):
        video_to_flight_folder(video, tmp_path / "f")
    (tmp_path / "hover.srt").write_text(srt_text([1.0] * 4, 5.0, 24.0))
    with pytest.raises(FlightError, match=r"1 frame\(s\) chosen from 4 \(a climb of 0.00 m"):
        video_to_flight_folder(video, tmp_path / "f", telemetry=tmp_path / "hover.srt")
    (tmp_path / "nofocal.srt").write_text(srt_text([1.0, 2.0, 3.0, 4.0], 5.0, 24.0).replace("[focal_len: 24.00] ", ""))
    with pytest.raises(FlightError, match="no focal_len in its blocks, so the camera is unknown; give camera.fx"):
        video_to_flight_folder(video, tmp_path / "f", telemetry=tmp_path / "nofocal.srt")
    (tmp_path / "bad.mp4").write_bytes(b"not a video")
    (tmp_path / "bad.srt").write_text(srt_text([1.0, 2.0], 5.0, 24.0))
    with pytest.raises(FlightError, match="bad.mp4: OpenCV"):
        video_to_flight_folder(tmp_path / "bad.mp4", tmp_path / "f")
