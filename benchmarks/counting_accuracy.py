"""Counting accuracy on synthetic flights with their ground-truth boxes as detections.

    .venv/bin/python -m benchmarks.counting_accuracy [--flights 50] [--seed 0] [--mode gimbal|tello]
        [--method pinhole|paper] [--pitch-source fixed|telemetry|all] [--register]

Flights come from ``windowcount.synthetic.generator`` without rendering (geometry only): per-frame boxes
are the annotated window quads' boxes clipped to the image, the telemetry is the noisy Tello
log, the distance the nominal one in ``sequence.yaml`` (the true one is off by up to
``--depth-error``). Prints the exact-match rate of window and storey counts and the failures.
(``pitch_source=image`` needs rendered frames: see ``docs/counting.md``.)
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from windowcount.synthetic.generator import build_facade, generator_config, make_flight
from windowcount.mapping.counting import CountParams, count_from_boxes, flatten
from windowcount.mapping.plane import camera_attitude


def flight_inputs(flight) -> dict:
    """Arrays count_from_boxes takes, from an in-memory synthetic flight (no images)."""
    intr = flight.intrinsics
    boxes = []
    for anns in flight.annotations:
        q = np.array([a["quad"] for a in anns], dtype=np.float64).reshape(-1, 4, 2)
        b = np.concatenate([q.min(1), q.max(1)], 1) if len(q) else np.zeros((0, 4))
        # a perfect detector: the visible part of each window, cut at the image extent
        b[:, [0, 2]] = b[:, [0, 2]].clip(-0.5, intr.width - 0.5)
        b[:, [1, 3]] = b[:, [1, 3]].clip(-0.5, intr.height - 0.5)
        boxes.append(b[(b[:, 2] - b[:, 0] > 2) & (b[:, 3] - b[:, 1] > 2)])
    st = flight.plan.states
    return dict(
        boxes=boxes,
        height=np.array([s["h"] / 100.0 for s in st]),
        pitch=np.array([s["pitch"] for s in st]),
        roll=np.array([s["roll"] for s in st]),
        yaw=np.array([s["yaw"] for s in st]),
        intr=intr,
        depth=float(flight.sequence["depth_m"]),
        offset=float(flight.sequence["pitch_offset_deg"]),
    )


def make_flights(n: int, seed: int, mode: str, depth_error: float, h_cm: float):
    gen = generator_config({"flight": {"attitude_mode": mode, "depth_error": depth_error, "noise": {"h_cm": h_cm}}})
    out = []
    for i in range(n):
        facade, rng = build_facade(gen, (seed, i), f"flight_{i:04d}")
        flight, _ = make_flight(facade, gen.flight, rng, gen.render, flight_id=f"flight_{i:04d}", images=False)
        out.append(flight)
    return out


def evaluate(flights, pitch_source: str, params: CountParams) -> dict:
    rows = []
    t_map = 0.0
    for fl in flights:
        x = flight_inputs(fl)
        b, fr, s = flatten(x["boxes"])
        t0 = time.perf_counter()
        best = None
        for src in (("fixed", "telemetry") if pitch_source == "auto" else (pitch_source,)):
            att = camera_attitude(x["pitch"], x["roll"], x["yaw"], x["offset"], False, src)
            r = count_from_boxes(b, fr, s, x["height"], att, x["intr"], x["depth"], params)
            if best is None or (r.windows, -r.extra["consistency"]) < (best.windows, -best.extra["consistency"]):
                best = r
        r = best
        t_map += time.perf_counter() - t0
        t = fl.truth
        ratio_err = None if r.window_to_facade_ratio is None else r.window_to_facade_ratio - t["window_to_facade_ratio_strip"]
        rows.append((fl.flight_id, t["windows"], r.windows, t["storeys"], r.storeys, ratio_err, len(x["boxes"])))
    w_ok = np.array([a == b for _, a, b, *_ in rows])
    s_ok = np.array([a == b for _, _, _, a, b, *_ in rows])
    both = w_ok & s_ok
    ratio = np.array([abs(r[5]) for r in rows if r[5] is not None])
    return {
        "flights": len(rows), "windows_exact": float(w_ok.mean()), "storeys_exact": float(s_ok.mean()),
        "both_exact": float(both.mean()), "ratio_abs_err_median": float(np.median(ratio)) if len(ratio) else None,
        "window_abs_err_mean": float(np.mean([abs(r[1] - r[2]) for r in rows])),
        "failures": [r[:5] for r, ok in zip(rows, both) if not ok], "ms_per_flight": 1e3 * t_map / len(rows),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mode", default="gimbal", choices=["gimbal", "tello"])
    ap.add_argument("--method", default="pinhole", choices=["pinhole", "paper"])
    ap.add_argument("--pitch-source", default="all", choices=["fixed", "telemetry", "auto", "all"])
    ap.add_argument("--depth-error", type=float, default=0.05)
    ap.add_argument("--h-cm", type=float, default=5.0)
    ap.add_argument("--register", action="store_true", help="register frames on the plane (off by default)")
    a = ap.parse_args()
    flights = make_flights(a.flights, a.seed, a.mode, a.depth_error, a.h_cm)
    params = CountParams(method=a.method, register=a.register, border_px=0.0)
    sources = ["fixed", "telemetry", "auto"] if a.pitch_source == "all" else [a.pitch_source]
    for src in sources:
        res = evaluate(flights, src, params)
        fails = res.pop("failures")
        print(f"mode={a.mode} method={a.method} pitch_source={src} register={params.register}: {res}")
        for f in fails:
            print(f"   {f[0]}: windows truth {f[1]} got {f[2]}, storeys truth {f[3]} got {f[4]}")


if __name__ == "__main__":
    main()
