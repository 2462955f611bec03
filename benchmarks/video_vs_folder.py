"""count VIDEO against count FOLDER: each flight folder given is written as a DJI-style video
(its frames in flight order, mp4v) with an SRT beside it (the flight's heights as rel_alt, its
camera's fx as a 35 mm equivalent focal length), in the new and the older SRT form, then counted
both ways with the same model; printed: W / S of each, fx from the SRT against the true one, the
frames chosen and the time. Every frame of the flight is one video frame, so ``--step`` picks
the frames of the video much as the flight's own spacing did.

    python -m benchmarks.video_vs_folder FLIGHT_DIR ... [--out DIR] [--step 0.3] [--fps 2] [--video-args K=V ...]

``--video-args``: count's options for the video runs only, e.g. ``pitch_offset_deg=-11.5`` (the
Tello's camera mount, which a DJI gimbal video does not have: its fixed pitch is level).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.machine import cpu_model  # noqa: E402
from tests.helpers.video_flights import write_video_flight  # noqa: E402


def _count(seq: Path, out: Path, extra: list[str]) -> tuple[dict, float]:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "count.py", f"sequence={seq}", f"output_dir={out}", "progress=false", *extra],
                       capture_output=True, text=True, env={**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1"})
    if r.returncode:
        raise SystemExit(f"count failed on {seq}:\n{r.stderr[-2000:]}")
    return json.loads((out / "count.json").read_text()), time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("flights", nargs="+")
    ap.add_argument("--out", default=None)
    ap.add_argument("--step", type=float, default=0.3)
    ap.add_argument("--fps", type=float, default=2.0)
    ap.add_argument("--video-args", nargs="*", default=[])
    a = ap.parse_args(argv)
    root = Path(a.out or tempfile.mkdtemp(prefix="video_vs_folder_"))
    print(f"video runs: video.step_m={a.step} {' '.join(a.video_args)}")
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}")
    for flight in map(Path, a.flights):
        folder, t_folder = _count(flight, root / flight.name / "folder", [])
        line = [f"{flight.name}: folder W={folder['windows']} S={folder['storeys']} ({folder['frames']} frames, {t_folder:.1f} s)"]
        for form in ("new", "old"):
            video, fx = write_video_flight(flight, root / flight.name / f"card_{form}", fps=a.fps, form=form)
            doc, t = _count(video, root / flight.name / f"video_{form}", [f"video.step_m={a.step}", *a.video_args])
            err = doc["camera"]["fx"] / fx - 1
            same = (doc["windows"], doc["storeys"]) == (folder["windows"], folder["storeys"])
            line.append(f"video ({form} SRT) W={doc['windows']} S={doc['storeys']} ({doc['frames']} frames, {t:.1f} s), "
                        f"fx {doc['camera']['fx']:.1f} vs {fx:.1f} ({100 * err:+.2f} %){'' if same else ' DIFFERENT'}")
        print(" | ".join(line))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
