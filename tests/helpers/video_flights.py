"""A flight folder written as a DJI-style video: DJI_0001.MP4 (its frames, in flight order) and
DJI_0001.SRT beside it (one subtitle block per video frame, the frame's height as rel_alt, the
camera's focal length as a 35 mm equivalent), in the new or the older form DJI writes."""
from __future__ import annotations

import math
from pathlib import Path

import cv2


def _stamp(t: float) -> str:
    ms = int(round(t * 1000))
    return f"{ms // 3600000:02d}:{ms // 60000 % 60:02d}:{ms // 1000 % 60:02d},{ms % 1000:03d}"


def srt_text(heights, fps: float, f35: float, form: str = "new", gps=(48.8402, 2.3502)) -> str:
    """The SRT of frames at ``heights`` (one block each, ``fps``), ``f35`` mm focal length."""
    out = []
    for k, h in enumerate(heights):
        t0, t1 = k / fps, (k + 1) / fps
        lat, lon = gps[0] + 1e-6 * k, gps[1] - 1e-6 * k
        if form == "new":
            body = (f'<font size="28">FrameCnt: {k + 1}, DiffTime: {1000 / fps:.0f}ms\n2026-05-01 12:00:{k % 60:02d}.123\n'
                    f"[iso: 100] [shutter: 1/500.0] [fnum: 2.8] [ev: 0] [color_md: default] [focal_len: {f35:.2f}] "
                    f"[latitude: {lat:.6f}] [longitude: {lon:.6f}] [rel_alt: {h:.3f} abs_alt: {520 + h:.3f}] [ct: 5500] </font>")
        else:  # the older form: spaces before the colons, focal_len in tenths of a millimetre, 'longtitude'
            body = (f'<font size="36">SrtCnt : {k + 1}, DiffTime : {1000 / fps:.0f}ms\n2020-01-01 12:00:{k % 60:02d},123,456\n'
                    f"[iso : 100] [shutter : 1/500.0] [fnum : 280] [ev : 0] [ct : 5500] [color_md : default] "
                    f"[focal_len : {round(f35 * 10):d}] [latitude : {lat:.6f}] [longtitude : {lon:.6f}] "
                    f"[rel_alt: {h:.3f} abs_alt: {520 + h:.3f}] </font>")
        out.append(f"{k + 1}\n{_stamp(t0)} --> {_stamp(t1)}\n{body}\n")
    return "\n".join(out)


def write_video_flight(flight: Path, out: Path, *, fps: float = 2.0, form: str = "new", name: str = "DJI_0001",
                       srt: bool = True) -> tuple[Path, float]:
    """``flight``'s frames, in flight order, as ``out/NAME.MP4`` + ``out/NAME.SRT`` (its heights as
    the flight reader gives them, its camera's fx as a 35 mm equivalent focal length); returns the
    video and the true fx."""
    from windowcount.flights.folder import read_flight

    fl = read_flight(flight)
    frames = [cv2.imread(str(fl.image_dir / n)) for n in fl.images]
    h, w = frames[0].shape[:2]
    out.mkdir(parents=True, exist_ok=True)
    video = out / f"{name}.MP4"
    wr = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    assert wr.isOpened(), "OpenCV cannot write mp4v here"
    wr.set(cv2.VIDEOWRITER_PROP_QUALITY, 95)  # about 42 dB PSNR, as a drone's own bitrate gives, not mp4v's default 39
    for f in frames:
        wr.write(f)
    wr.release()
    fx = float(fl.camera.fx) * w / fl.camera.width  # the camera scaled to the frames' size
    f35 = fx * 43.27 / math.hypot(w, h)
    if srt:
        (out / f"{name}.SRT").write_text(srt_text([float(v) for v in fl.height_m], fps, f35, form))
    return video, fx


def renamed_detections(csv_in: Path, flight: Path, csv_out: Path) -> Path:
    """A detections CSV of ``flight``'s frames renamed as the video's frames (every frame chosen:
    frame k of the video is the k-th of the flight)."""
    from windowcount.flights.folder import read_flight

    name = {n: f"frame_{k:06d}.jpg" for k, n in enumerate(read_flight(flight).images)}
    lines = csv_in.read_text().splitlines()
    out = [lines[0]]
    for ln in lines[1:]:
        img, rest = ln.split(",", 1)
        out.append(f"{name.get(Path(img).name, img)},{rest}")
    csv_out.write_text("\n".join(out) + "\n")
    return csv_out
