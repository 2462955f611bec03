"""Counting with the per-frame merge (old) and with multi-view fusion (new) on synthetic flights
seen by a simulated detector, at the error levels of ``benchmarks/counting_errors.yaml``.

    NO_ALBUMENTATIONS_UPDATE=1 .venv/bin/python -m benchmarks.counting_fusion [--seeds 0-49]
        [--levels perfect,realistic,realistic_second_plane] [--set min_support=0.4 ...]
        [--mode gimbal|tello] [--pitch-source fixed|telemetry] [--lateral none|truth] [--json OUT]

Seeds 0-49 are for tuning, 100-149 for the report (never tune on them). Flight ``s`` is the
geometry-only flight ``(0, s)`` of ``windowcount.synthetic.generator`` (flight_s of
``benchmarks.counting_accuracy --seed 0``); its detections come from
``windowcount.synthetic.detector_errors`` with the rng ``(DETECTION_STREAM, s)`` at every level,
so the levels differ by their errors only (realistic_second_plane = realistic + a neighbour).
``count_from_boxes`` runs twice a flight, with ``fusion=False`` and ``fusion=True`` (both given the
boxes' sources and the low-score peaks); truth is ``flight.truth`` (windows at least half in view
in some frame). ``--set key=value`` overrides CountParams fields for both runs (yaml values;
``fusion`` itself is set by the run).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import inspect
import json
import os
import platform
import time
import typing
from pathlib import Path

import numpy as np
import yaml

from benchmarks.machine import cpu_model
from windowcount.mapping import counting
from windowcount.mapping.counting import CountParams, count_from_boxes
from windowcount.mapping.plane import camera_attitude
from windowcount.pipelines.count_summary import fusion_warnings
from windowcount.synthetic.detector_errors import ErrorModel, SimulatedDetections, error_levels, simulate_detections
from windowcount.synthetic.generator import build_facade, generator_config, make_flight

ERRORS_YAML = Path(__file__).with_name("counting_errors.yaml")
DETECTION_STREAM = 7001  # detections' seed words (DETECTION_STREAM, s): apart from the flights' (0, s)
LATERAL_STREAM = 7002  # lateral-estimate noise's seed words (LATERAL_STREAM, s)
LATERAL_NOISE_M = 0.03  # sd of the stand-in for count.py's visual lateral estimate (lateral=visual)


def lateral_x(flight, kind: str, seed: int) -> np.ndarray | None:
    """The camera X per frame given to count_from_boxes: ``none`` -> None (all zeros, the old
    behaviour); ``truth`` -> the true pose X minus its mean plus N(0, 3 cm) noise (seeded by
    ``(LATERAL_STREAM, seed)``), a stand-in for count.py's visual lateral estimate."""
    if kind == "none":
        return None
    x = np.array([float(p["x_m"]) for p in flight.truth["poses"]])
    rng = np.random.default_rng([LATERAL_STREAM, int(seed)])
    return x - x.mean() + rng.normal(0.0, LATERAL_NOISE_M, len(x))


def parse_seeds(text: str) -> list[int]:
    """``"0-49"``, ``"100-149"``, ``"3,5,10-12"`` -> the seeds, in order, without repeats."""
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        rng = range(int(lo), int(hi) + 1) if sep else [int(lo)]
        if sep and int(hi) < int(lo):
            raise ValueError(f"--seeds: empty range {part!r}")
        out += [s for s in rng if s not in out]
    if not out:
        raise ValueError(f"--seeds: no seeds in {text!r}")
    return out


def parse_sets(items: typing.Sequence[str]) -> dict[str, typing.Any]:
    """``["min_support=0.4", "fusion=false"]`` -> CountParams overrides (values read as yaml);
    unknown fields are an error naming them."""
    names = {f.name for f in dataclasses.fields(CountParams)}
    out = {}
    for it in items:
        key, sep, val = it.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set wants key=value, got {it!r}")
        if key not in names:
            raise ValueError(f"--set {key}: not a CountParams field; expected one of {sorted(names)}")
        out[key] = yaml.safe_load(val)
    return out


def load_levels(path: str | Path = ERRORS_YAML, names: typing.Sequence[str] | None = None) -> dict[str, ErrorModel]:
    """The named error levels of a yaml file (all of them, or ``names`` in that order)."""
    levels = error_levels(yaml.safe_load(Path(path).read_text()) or {})
    if names is None:
        return levels
    missing = [n for n in names if n not in levels]
    if missing:
        raise ValueError(f"{path}: no levels {missing}; it has {sorted(levels)}")
    return {n: levels[n] for n in names}


def make_flights(seeds: typing.Sequence[int], mode: str = "gimbal", depth_error: float = 0.05, h_cm: float = 5.0):
    """Geometry-only flights ``(0, s)`` (those of ``benchmarks.counting_accuracy``)."""
    gen = generator_config({"flight": {"attitude_mode": mode, "depth_error": depth_error, "noise": {"h_cm": h_cm}}})
    out = []
    for s in seeds:
        facade, rng = build_facade(gen, (0, int(s)), f"flight_{int(s):04d}")
        out.append(make_flight(facade, gen.flight, rng, gen.render, flight_id=f"flight_{int(s):04d}", images=False)[0])
    return out


def detect(flight, model: ErrorModel, seed: int) -> SimulatedDetections:
    return simulate_detections(flight, model, np.random.default_rng([DETECTION_STREAM, int(seed)]))


def fusion_api() -> bool:
    """Whether count_from_boxes has the fusion switch and the sources/peaks inputs."""
    sig = inspect.signature(count_from_boxes).parameters
    return "fusion" in {f.name for f in dataclasses.fields(CountParams)} and "sources" in sig and "peaks" in sig


@contextlib.contextmanager
def timed_fusion(spent: list[float]):
    """Adds the seconds spent in ``counting.fuse_windows`` to ``spent`` while active: the
    fusion's own cost (count_from_boxes calls it with fusion=False too, for its diagnostics, so the
    difference of the two calls' times does not show it)."""
    inner = getattr(counting, "fuse_windows", None)
    if inner is None:
        yield
        return

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - t0)

    counting.fuse_windows = wrapper
    try:
        yield
    finally:
        counting.fuse_windows = inner


def count_both(flight, det: SimulatedDetections, params: CountParams, pitch_source: str = "fixed",
               camera_x_m: np.ndarray | None = None) -> dict:
    """count_from_boxes over one flight's simulated detections, old merge and new fusion: counts,
    truth and seconds per call (``new`` is None without the fusion API)."""
    st = flight.plan.states
    heights = np.array([s["h"] / 100.0 for s in st])
    att = camera_attitude(np.array([s["pitch"] for s in st]), np.array([s["roll"] for s in st]),
                          np.array([s["yaw"] for s in st]), float(flight.sequence["pitch_offset_deg"]), False, pitch_source)
    x = det.flat()
    args = (x["boxes"], x["frame"], x["scores"], heights, att, flight.intrinsics, float(flight.sequence["depth_m"]))
    out = {"flight": flight.flight_id, "frames": len(st), "truth_windows": int(flight.truth["windows"]),
           "truth_storeys": int(flight.truth["storeys"]), "boxes": len(x["boxes"]), "peaks": len(x["peaks"][0]),
           "false_boxes": int(np.sum(x["kinds"] == "false")), "second_plane_boxes": int(np.sum(x["kinds"] == "second_plane"))}
    api = fusion_api()
    for name, fusion in (("old", False), ("new", True)):
        if fusion and not api:
            out["new"] = None
            continue
        spent: list[float] = []
        with timed_fusion(spent):
            t0 = time.perf_counter()
            if api:
                r = count_from_boxes(*args, dataclasses.replace(params, fusion=fusion), camera_x_m=camera_x_m,
                                sources=x["sources"], peaks=x["peaks"])
            else:  # the merge-only count_from_boxes
                r = count_from_boxes(*args, params, camera_x_m=camera_x_m)
            seconds = time.perf_counter() - t0
        out[name] = {"windows": int(r.windows), "storeys": int(r.storeys), "seconds": seconds,
                     "fuse_seconds": float(sum(spent)),
                     "warnings": fusion_warnings(r, len(st), x["frame"]) if fusion else []}
    return out


def summarise(rows: list[dict]) -> dict:
    """Exact-match rates and errors of old and new over a level's flights, and the fusion's added
    time per frame."""
    frames = sum(r["frames"] for r in rows)
    res: dict[str, typing.Any] = {"flights": len(rows), "frames": frames,
                                  "false_per_frame": sum(r["false_boxes"] for r in rows) / max(frames, 1),
                                  "second_plane_boxes_per_flight": float(np.mean([r["second_plane_boxes"] for r in rows]))}
    for name in ("old", "new"):
        got = [r[name] for r in rows]
        if any(g is None for g in got):
            res[name] = None
            continue
        w = np.array([g["windows"] - r["truth_windows"] for g, r in zip(got, rows)])
        s = np.array([g["storeys"] - r["truth_storeys"] for g, r in zip(got, rows)])
        res[name] = {"windows_exact": float(np.mean(w == 0)), "storeys_exact": float(np.mean(s == 0)),
                     "both_exact": float(np.mean((w == 0) & (s == 0))), "window_error_mean": float(w.mean()),
                     "window_abs_error_mean": float(np.abs(w).mean()),
                     "ms_per_frame": 1e3 * sum(g["seconds"] for g in got) / max(frames, 1),
                     "fuse_ms_per_frame": 1e3 * sum(g["fuse_seconds"] for g in got) / max(frames, 1)}
        warned = np.array([bool(g.get("warnings")) for g in got])
        exact = (w == 0) & (s == 0)
        res[name].update({"exact_warned": int((exact & warned).sum()), "exact": int(exact.sum()),
                          "wrong_unwarned": int((~exact & ~warned).sum()), "wrong": int((~exact).sum())})
    if res["new"]:  # what fusion=True costs on top of the merge: its fuse_windows call
        res["fusion_added_ms_per_frame"] = res["new"]["fuse_ms_per_frame"]
    return res


def table(level: str, s: dict) -> str:
    """One level's summary as a small text table."""
    head = (f"{level}: {s['flights']} flights, {s['frames']} frames, false boxes {s['false_per_frame']:.2f}/frame, "
            f"second-plane boxes {s['second_plane_boxes_per_flight']:.1f}/flight")
    lines = [head, f"  {'':6s} {'windows exact':>13s} {'storeys exact':>13s} {'both exact':>10s} "
                   f"{'window err':>10s} {'|err|':>6s} {'ms/frame':>8s}"]
    for name in ("old", "new"):
        r = s[name]
        if r is None:
            lines.append(f"  {name:6s} (count_from_boxes has no fusion yet)")
            continue
        lines.append(f"  {name:6s} {r['windows_exact']:13.2f} {r['storeys_exact']:13.2f} {r['both_exact']:10.2f} "
                     f"{r['window_error_mean']:+10.2f} {r['window_abs_error_mean']:6.2f} {r['ms_per_frame']:8.3f}")
    if s["new"]:
        r = s["new"]
        lines.append(f"  new: warnings on {r['exact_warned']} of {r['exact']} exact flights; "
                     f"{r['wrong_unwarned']} of {r['wrong']} wrong counts without a warning")
    if "fusion_added_ms_per_frame" in s:
        lines.append(f"  fusion adds {s['fusion_added_ms_per_frame']:.3f} ms per frame (fuse_windows in the fusion=True "
                     f"calls; fusion=False spends {s['old']['fuse_ms_per_frame']:.3f} in it too)")
    return "\n".join(lines)


def main(argv: typing.Sequence[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-49", help="0-49: tuning, 100-149: report")
    ap.add_argument("--levels", default=None, help="comma-separated level names (default: all of --errors)")
    ap.add_argument("--errors", default=str(ERRORS_YAML), help="yaml file of error levels")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="CountParams override")
    ap.add_argument("--mode", default="gimbal", choices=["gimbal", "tello"])
    ap.add_argument("--pitch-source", default="fixed", choices=["fixed", "telemetry"])
    ap.add_argument("--depth-error", type=float, default=0.05)
    ap.add_argument("--h-cm", type=float, default=5.0)
    ap.add_argument("--lateral", default="truth", choices=["none", "truth"],
                    help="camera X given to count_from_boxes: truth = true X - mean + N(0, 3 cm) (stand-in for "
                         "lateral=visual); none = all zeros")
    ap.add_argument("--json", default=None, metavar="OUT", help="write the summaries and per-flight rows here")
    a = ap.parse_args(argv)
    seeds = parse_seeds(a.seeds)
    levels = load_levels(a.errors, a.levels.split(",") if a.levels else None)
    params = CountParams(**parse_sets(a.set))
    print(f"machine: {cpu_model()}, {os.cpu_count()} cpus visible, numpy {np.__version__}, python {platform.python_version()}")
    print(f"seeds {a.seeds} ({len(seeds)} flights), mode={a.mode}, pitch_source={a.pitch_source}, "
          f"lateral={a.lateral}, overrides {parse_sets(a.set) or 'none'}" + ("" if fusion_api() else "; count_from_boxes has no fusion API yet"))
    t0 = time.perf_counter()
    flights = make_flights(seeds, a.mode, a.depth_error, a.h_cm)
    print(f"{len(flights)} flights generated in {time.perf_counter() - t0:.1f} s")
    report: dict[str, typing.Any] = {"seeds": a.seeds, "mode": a.mode, "pitch_source": a.pitch_source,
                                     "lateral": a.lateral, "overrides": parse_sets(a.set), "machine": cpu_model(), "levels": {}}
    xs = [lateral_x(fl, a.lateral, s) for fl, s in zip(flights, seeds)]
    for name, model in levels.items():
        rows = [count_both(fl, detect(fl, model, s), params, a.pitch_source, x)
                for fl, s, x in zip(flights, seeds, xs)]
        summary = summarise(rows)
        print(table(name, summary))
        report["levels"][name] = {"model": dataclasses.asdict(model), "summary": summary, "flights": rows}
    if a.json:
        Path(a.json).write_text(json.dumps(report, indent=1))
    return report


if __name__ == "__main__":
    main()
