"""A flight filmed as a video (a DJI ``DJI_0001.MP4`` with its ``DJI_0001.SRT``) turned into a
flight folder that every stage reads: the frames to count, chosen from the climb, written as
JPEGs with a ``telemetry.csv`` and a ``sequence.yaml`` holding the camera.

Which frames: one each time the height has changed by ``step_m`` since the last one chosen
(:func:`climb_frames`: the climb, up or down, at an even spacing, however slowly the drone
flew), each replaced by the sharpest of the next few frames (variance of the Laplacian: motion
blur and focus hunting are common in drone video). The video is read once, frame by frame, and
only the frames being compared are decoded, so memory holds two frames whatever its length.

The camera: ``camera=`` when given, else the SRT's 35 mm equivalent focal length by the diagonal
rule, the principal point at the centre (``dji_srt.focal_35mm_to_px``). Pitch: these SRT files
log no gimbal pitch, so the telemetry's pitch is the one given (level by default) and the count
also estimates it from the images.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import cv2
import numpy as np

from windowcount.atomic_io import atomic_write_bytes, atomic_write_text
from windowcount.flights.dji_srt import SrtTrack, focal_35mm_to_px, read_srt
from windowcount.flights.record import FlightError

__all__ = ["VIDEO_SUFFIXES", "VideoFlight", "is_video", "telemetry_beside", "climb_frames", "sharpness",
           "video_to_flight_folder"]

VIDEO_SUFFIXES = (".mp4", ".mov", ".m4v", ".avi", ".mkv")


def is_video(path: str | Path) -> bool:
    """A file whose suffix is a video container's (case as DJI writes it, or not)."""
    p = Path(str(path)).expanduser()
    return p.suffix.lower() in VIDEO_SUFFIXES and not p.is_dir()


def telemetry_beside(video: Path) -> Path | None:
    """The ``.SRT`` (or ``.srt``) of the same name beside ``video``, None without one."""
    for suffix in (".SRT", ".srt", ".Srt"):
        p = video.with_suffix(suffix)
        if p.is_file():
            return p
    return None


@dataclass(frozen=True)
class VideoFlight:
    """The flight folder made of a video: ``folder`` (images/, telemetry.csv, sequence.yaml),
    where it came from, the frames chosen (``frames``: video frame indices, from 0), the camera
    with its ``source``, the median GPS fix, and what was assumed (``notes``)."""

    folder: Path
    video: Path
    telemetry: Path
    frames_in_video: int
    fps: float
    frames: list[int]
    camera: dict[str, Any]
    gps: tuple[float, float] | None
    notes: list[str] = field(default_factory=list)

    def record(self) -> dict[str, Any]:
        """count.json's ``video``."""
        return {"path": str(self.video), "telemetry": str(self.telemetry), "frames_in_video": self.frames_in_video,
                "fps": round(self.fps, 3), "frames_counted": self.frames, "folder": str(self.folder)}


def climb_frames(heights_m: np.ndarray, step_m: float, max_frames: int | None = None) -> np.ndarray:
    """Indices of ``heights_m`` (F,) where the height has moved ``step_m`` from the last index
    taken (the first frame is taken); with more than ``max_frames`` the step grows until they fit."""
    h = np.asarray(heights_m, np.float64).reshape(-1)
    if not len(h):
        return np.zeros(0, np.int64)
    step = float(step_m)
    while True:
        out, ref = [0], h[0]
        # a Python loop over frames (not pixels or pairs): each choice depends on the last
        for i in range(1, len(h)):
            if abs(h[i] - ref) >= step - 1e-6:  # heights logged to the millimetre: 1.2 - 0.9 < 0.3
                out.append(i)
                ref = h[i]
        if max_frames is None or len(out) <= max_frames:
            return np.asarray(out, np.int64)
        step *= 1.25


def sharpness(image_bgr: np.ndarray, side: int = 480) -> float:
    """Variance of the Laplacian of the frame scaled to ``side`` px (higher: sharper)."""
    g = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY) if image_bgr.ndim == 3 else image_bgr
    s = side / max(g.shape[:2])
    if s < 1:
        g = cv2.resize(g, (max(1, round(g.shape[1] * s)), max(1, round(g.shape[0] * s))), interpolation=cv2.INTER_AREA)
    return float(cv2.Laplacian(g, cv2.CV_64F).var())


def _srt_of_frames(srt: SrtTrack, n: int, fps: float) -> np.ndarray:
    """The SRT block of each of the video's ``n`` frames: by time (frame k at k / fps), which
    holds when the file has a block per frame and when it has fewer."""
    t = np.arange(n) / max(fps, 1e-6)
    order = np.argsort(srt.start_s, kind="stable")
    k = np.searchsorted(srt.start_s[order], t + 1e-6, side="right") - 1
    return order[np.clip(k, 0, len(order) - 1)]


def video_to_flight_folder(video: str | Path, folder: str | Path, *, telemetry: str | Path | None = None,
                           camera: Mapping[str, Any] | None = None, step_m: float = 0.3, search: int = 6,
                           max_frames: int = 300, jpeg_quality: int = 95, camera_pitch_deg: float = 0.0) -> VideoFlight:
    """Write the flight folder of ``video`` into ``folder`` (see the module docstring); the
    telemetry: ``telemetry`` else the SRT beside the video. ``camera``: given intrinsics (keys
    width, height, fx, fy, cx, cy; None values ignored). ``search``: frames after each chosen
    one compared for sharpness. ``camera_pitch_deg``: the camera's pitch (the SRT logs none;
    level by default), the telemetry's for every frame. Bad input is a :class:`FlightError`
    naming the file."""
    video = Path(str(video)).expanduser()
    if not video.is_file():
        raise FlightError(f"{video}: no such video file")
    tel = Path(str(telemetry)).expanduser() if telemetry else telemetry_beside(video)
    if tel is None:
        raise FlightError(f"{video}: a video without telemetry: no {video.with_suffix('.SRT').name} beside it; give "
                          "telemetry=FILE (the DJI .SRT subtitle file of the flight), or frames as a folder with a "
                          "telemetry.csv (docs/counting.md)")
    srt = read_srt(tel)
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise FlightError(f"{video}: OpenCV cannot open this video (not a video, or a codec it lacks)")
    try:
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(cap.get(cv2.CAP_PROP_FPS)) or 30.0
        width, height = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        if n <= 0 or width <= 0 or height <= 0:
            raise FlightError(f"{video}: OpenCV reads no frame count or size from it (a damaged file?)")
        block = _srt_of_frames(srt, n, fps)
        heights = srt.height_m[block]
        chosen = climb_frames(heights, step_m, max_frames)
        # each chosen frame's search range: up to `search` frames after it, never into the next one's
        ends = np.minimum(np.r_[chosen[1:], n], chosen + max(1, int(search)))
        folder = Path(folder)
        images = folder / "images"
        images.mkdir(parents=True, exist_ok=True)
        best: list[int] = []
        g, k, cur, score, keep = 0, 0, None, -math.inf, None
        while g < len(chosen) and k < n:
            if not cap.grab():
                break
            if chosen[g] <= k < ends[g]:
                ok, img = cap.retrieve()
                if ok:
                    s = sharpness(img)
                    if s > score:
                        cur, score, keep = k, s, img
            if k >= ends[g] - 1:  # the range is over: its sharpest frame is written
                if keep is not None:
                    ok, buf = cv2.imencode(".jpg", keep, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
                    atomic_write_bytes(images / f"frame_{cur:06d}.jpg", buf.tobytes())
                    best.append(int(cur))
                g, cur, score, keep = g + 1, None, -math.inf, None
            k += 1
    finally:
        cap.release()
    if len(best) < 2:
        raise FlightError(f"{video}: {len(best)} frame(s) chosen from {n} (a climb of "
                          f"{np.ptp(heights) if len(heights) else 0:.2f} m in {tel.name}); a count needs a climb past "
                          f"several storeys (or a smaller video.step_m than {step_m})")
    cam, source = _camera(camera, srt, width, height, tel)
    rows = ["image,time_s,height_m,pitch_deg,roll_deg,yaw_deg"]
    rows += [f"frame_{k:06d}.jpg,{k / fps:.4f},{heights[k]:.4f},{float(camera_pitch_deg):g},0,0" for k in best]
    atomic_write_text(folder / "telemetry.csv", "\n".join(rows) + "\n")
    lines = ["# made by windowcount from a video: the frames chosen, their SRT heights, the camera", "camera:"]
    lines += [f"  {key}: {float(cam[key])!r}" for key in ("width", "height", "fx", "fy", "cx", "cy")]
    lines += ["pitch_offset_deg: 0.0   # telemetry.csv's pitch is the camera's: the one given, the SRT logs none"]
    atomic_write_text(folder / "sequence.yaml", "\n".join(lines) + "\n")
    return VideoFlight(folder, video, tel, n, fps, best, {**cam, "source": source}, srt.gps, list(srt.notes))


def _camera(given: Mapping[str, Any] | None, srt: SrtTrack, width: int, height: int, tel: Path) -> tuple[dict, str]:
    g = {k: v for k, v in (given or {}).items() if v is not None}
    if g.get("fx"):
        cam = {"width": int(g.get("width", width)), "height": int(g.get("height", height)), "fx": float(g["fx"]),
               "fy": float(g.get("fy", g["fx"])), "cx": float(g.get("cx", width / 2)), "cy": float(g.get("cy", height / 2))}
        return cam, "camera= (given)"
    f35 = srt.focal_35mm_median
    if f35 is None or not f35 > 0:
        raise FlightError(f"{tel}: no focal_len in its blocks, so the camera is unknown; give camera.fx=PIXELS "
                          "(and camera.fy, camera.cx, camera.cy) for this video")
    fx = focal_35mm_to_px(f35, width, height)
    cam = {"width": width, "height": height, "fx": fx, "fy": fx, "cx": width / 2.0, "cy": height / 2.0}
    return cam, f"{tel.name} focal_len {f35:g} mm (35 mm equivalent, diagonal rule), principal point at the centre"
