"""The counting pipeline over rendered flight folders that carry ``truth.json`` (synthetic),
ground-truth boxes as detections, one run per pitch source: exact-match rates and per-flight counts.

    .venv/bin/python -m benchmarks.counting_flights DIR [--sources fixed telemetry image auto]
        [--heights visual telemetry] [--out OUT]

Reports are built in memory (``count_flight_folder``, the boxes passed as a dict, nothing
written); ``--out`` writes each flight's count.json and unique_windows.csv there. (Make flights with ``windowcount synthesize out=DIR
sequences=N seed=S``.)
"""
from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from windowcount.pipelines.ground_truth_boxes import ground_truth_detections


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--sources", nargs="+", default=["auto"], help="auto also reports every candidate")
    ap.add_argument("--heights", nargs="+", default=["visual"])
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    from windowcount.pipelines.counting_pipeline import count_flight_folder, write_count_report

    flights = sorted(p for p in Path(a.root).iterdir() if (p / "truth.json").is_file())
    boxes = {fd: ground_truth_detections(fd) for fd in flights}
    for hs in a.heights:
        for src in a.sources:
            rows = []
            for fd in flights:
                out = Path(a.out) / hs / src / fd.name if a.out else None
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    report = count_flight_folder(fd, detections=boxes[fd], overrides=[
                        f"pitch_source={src}", f"heights={hs}", "panorama.enabled=false",
                        "mapping.border_px=0.0", "mapping.auto_candidates=[fixed,telemetry,image]",
                        *([f"output_dir={out}"] if out else []),
                    ])
                if out:
                    write_count_report(report, out)
                res = report.summary
                t = json.loads((fd / "truth.json").read_text())
                rows.append((fd.name, t["windows"], res["windows"], t["storeys"], res["storeys"], res["pitch_source"], res["depth_m"],
                             t["depth_m_true_mean"], res["counts_by_pitch_source"]))
            w_ok = np.mean([r[1] == r[2] for r in rows])
            s_ok = np.mean([r[3] == r[4] for r in rows])
            both = np.mean([r[1] == r[2] and r[3] == r[4] for r in rows])
            print(f"heights={hs} pitch_source={src}: windows exact {w_ok:.2f}, storeys exact {s_ok:.2f}, both {both:.2f} ({len(rows)} flights)")
            if src == "auto":  # every candidate ran inside auto: their own exact-match rates
                for c in rows[0][8]:
                    ok = np.mean([r[8][c]["windows"] == r[1] and r[8][c]["storeys"] == r[3] for r in rows])
                    print(f"   candidate {c}: both exact {ok:.2f}")
            for r in rows:
                print(f"   {r[0]}: W {r[1]}->{r[2]}  S {r[3]}->{r[4]}  chose {r[5]}  D {r[6]:.2f} (true {r[7]:.2f})")


if __name__ == "__main__":
    main()
