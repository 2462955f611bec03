"""Peak resident memory of ``count.py`` on a long flight, on this machine (issue 15).

    python -m benchmarks.count_memory [--frames 2000] [--distinct 100] [--detector-frames 200]
        [--python PY] [--pythonpath DIR] [--keep DIR]

Writes a synthetic flight of ``--frames`` 960x720 frames: ``--distinct`` frames rendered by
``windowcount.synthetic.generator`` (a climb up an 8-storey facade), then flown up and down
again and again (hard links under new names, a telemetry.csv with each frame's true height and
time increasing), so the facade stays the same and only the flight grows. ``count.py`` runs in a
subprocess with ``detections=`` the frames' annotated boxes (the detector's speed would
dominate) and the default mapping (image pitch candidate, visual heights, depth estimated from
the flight: every per-frame stage runs), and once more on the first ``--detector-frames`` frames
with the shipped detector (0: skipped). Reports the child's peak resident memory
(``ru_maxrss`` from ``wait4``), frames, wall time, W/S and the machine, and prints one JSON line.

``--python`` / ``--pythonpath``: run another interpreter or another copy of the package (e.g. a
snapshot of the code before a change) on the same flight.
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

from benchmarks.machine import cpu_model  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def ping_pong(n_frames: int, distinct: int) -> list[int]:
    """Which rendered frame each frame of the long flight shows: up the facade, down, up, ..."""
    if distinct < 2:
        return [0] * n_frames
    cycle = list(range(distinct)) + list(range(distinct - 2, 0, -1))
    return [cycle[j % len(cycle)] for j in range(n_frames)]


def write_long_flight(root: Path, n_frames: int, distinct: int, seed: int = 0) -> tuple[Path, Path]:
    """A flight folder of ``n_frames`` frames made of ``distinct`` rendered ones, and a
    detections CSV of their annotated boxes. Returns (folder, csv)."""
    import yaml

    from windowcount.detections_csv import write_detections_csv
    from windowcount.pipelines.ground_truth_boxes import ground_truth_detections
    from windowcount.synthetic.generator import generate_flights, generator_config

    gen = generator_config({"facade": {"storeys": [8, 8]}, "flight": {"max_frames": distinct, "step_m": [0.2, 0.3]}})
    (src,) = generate_flights(gen, root / "rendered", sequences=1, seed=seed)
    rows = list(csv.DictReader((src / "telemetry.csv").open()))
    boxes = ground_truth_detections(src)

    out = root / f"long_{n_frames}"
    (out / "images").mkdir(parents=True, exist_ok=True)
    telemetry, dets = [], {}
    for j, k in enumerate(ping_pong(n_frames, len(rows))):
        row = dict(rows[k])
        name = f"long_{j:05d}.png"
        dst = out / "images" / name
        try:  # hard links: 2,000 frames cost the disk of the rendered ones
            os.link(src / "images" / row["image"], dst)
        except OSError:
            shutil.copyfile(src / "images" / row["image"], dst)
        dets[name] = boxes[row["image"]]
        row.update(image=name, time_s=str(5 * j))
        telemetry.append(row)
    s = io.StringIO()
    wr = csv.DictWriter(s, fieldnames=list(rows[0]), lineterminator="\n")
    wr.writeheader()
    wr.writerows(telemetry)
    (out / "telemetry.csv").write_text(s.getvalue())
    seq = yaml.safe_load((src / "sequence.yaml").read_text())
    seq["telemetry"] = "telemetry.csv"
    seq.pop("depth_m", None)  # estimated from the flight: the depth pairs are matched too
    (out / "sequence.yaml").write_text(yaml.safe_dump(seq, sort_keys=False))
    return out, write_detections_csv(root / f"long_{n_frames}_boxes.csv", dets)


def run_count(args: list[str], out_dir: Path, python: str, pythonpath: str | None) -> dict:
    """``count.py args`` in a subprocess: its peak resident memory (MiB), wall time, W/S."""
    env = dict(os.environ, NO_ALBUMENTATIONS_UPDATE="1")
    if pythonpath:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (pythonpath, env.get("PYTHONPATH")) if p)
    cmd = [python, str(REPO / "count.py"), *args, f"output_dir={out_dir}", "progress=false"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=out_dir.parent, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage, not every child's so far
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    res = {"rc": proc.returncode, "peak_rss_mib": round(usage.ru_maxrss / 1024, 1), "wall_s": round(wall, 1)}
    doc = out_dir / "count.json"
    if proc.returncode == 0 and doc.is_file():
        d = json.loads(doc.read_text())
        res.update(frames=d["frames"], windows=d["windows"], storeys=d["storeys"])
    else:
        res["log_tail"] = log[-2000:]
    return res


def machine() -> dict:
    mem = next((ln.split()[1] for ln in Path("/proc/meminfo").read_text().splitlines() if ln.startswith("MemTotal")), "0")
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "mem_gib": round(int(mem) / 2**20, 1),
            "python": platform.python_version()}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--distinct", type=int, default=100, help="frames rendered (the rest repeat them)")
    ap.add_argument("--detector-frames", type=int, default=200, help="frames of the run with the shipped detector (0: none)")
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--pythonpath", default=None, help="prepended to PYTHONPATH of the count.py runs")
    ap.add_argument("--keep", default=None, help="write the flights here and keep them (default: a temporary folder)")
    a = ap.parse_args(argv)

    tmp = None if a.keep else tempfile.TemporaryDirectory(prefix="count_memory_")
    root = Path(a.keep or tmp.name)
    root.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seq, boxes = write_long_flight(root, a.frames, a.distinct)
    report = {"benchmark": "count_memory", "machine": machine(), "frame_size": "960x720",
              "distinct_frames": a.distinct, "flight_written_s": round(time.perf_counter() - t0, 1)}
    report["given_boxes"] = run_count([f"sequence={seq}", f"detections={boxes}"], root / "out_boxes", a.python, a.pythonpath)
    print(f"count.py detections=CSV, {a.frames} frames: {report['given_boxes']}", flush=True)
    if a.detector_frames > 0:
        short, _ = write_long_flight(root / "short", min(a.detector_frames, a.frames), a.distinct)
        report["detector"] = run_count([f"sequence={short}"], root / "out_model", a.python, a.pythonpath)
        print(f"count.py shipped detector, {a.detector_frames} frames: {report['detector']}", flush=True)
    print(json.dumps(report))
    if tmp is not None:
        tmp.cleanup()
    return report


if __name__ == "__main__":
    main()
