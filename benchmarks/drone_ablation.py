"""Ablation runs of the drone-view detector recipe (issue 14), several seeds each, resumable.

    PYTHONPATH=. python benchmarks/drone_ablation.py --spec benchmarks/drone_ablation.yaml \
        --out outputs/drone_ablation [--only NAME ...] [--seeds 1 2] [--jobs 2 --threads 1] [--dry-run]

``--spec`` is a YAML file ``{common: [override, ...], variants: {NAME: [override, ...]}}``; every
(variant, seed) is one ``train.py`` run into ``OUT/NAME/seed_S`` with ``logger=csv``. A finished
run leaves ``result.json`` (the last logged ``val/*`` metrics, the best val AP50 and the wall time)
and is skipped next time; an interrupted one resumes from its ``last.ckpt``. At the end the table
(mean and per seed) is printed and written to ``OUT/ablation.md``, with the machine.
``--jobs 2 --threads 1`` runs two trainings side by side with one torch thread each: on a
2-core machine shared with other work that is faster than one run on two threads, whose OpenMP
threads spin-wait for each other when a core is busy.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

from benchmarks.machine import cpu_model
from windowcount.atomic_io import atomic_write_text

METRICS = ("val/ap50", "val/precision", "val/recall")


def read_metrics(run: Path) -> dict[str, float]:
    """Last and best logged val metrics of a run's CSVLogger file (empty when none)."""
    f = run / "csv" / "metrics.csv"
    if not f.is_file():
        return {}
    with f.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("val/ap50")]
    if not rows:
        return {}
    last = {k: float(rows[-1][k]) for k in METRICS if rows[-1].get(k)}
    best = max(rows, key=lambda r: float(r["val/ap50"]))
    return {**last, "best_ap50": float(best["val/ap50"]), "best_epoch": int(float(best.get("epoch") or -1))}


def run_one(name: str, seed: int, overrides: list[str], out: Path, dry: bool, threads: int | None = None) -> dict | None:
    run = out / name / f"seed_{seed}"
    done = run / "result.json"
    if done.is_file():
        return json.loads(done.read_text())
    args = [sys.executable, "train.py", *overrides, f"seed={seed}", f"output_dir={run}", "logger=csv"]
    last = run / "checkpoints" / "last.ckpt"
    if last.is_file():
        args.append(f"ckpt_path={last}")
    print("$", " ".join(args), flush=True)
    if dry:
        return None
    run.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    env = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1"}
    if threads:
        env.update(OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    with open(run / "train_stdout.log", "a") as log:
        rc = subprocess.call(args, stdout=log, stderr=subprocess.STDOUT, env=env)
    wall = time.perf_counter() - t0
    if rc != 0:
        print(f"{name} seed {seed}: train.py exited {rc}; see {run / 'train_stdout.log'}", flush=True)
        return None
    res = {"variant": name, "seed": seed, "wall_s": round(wall, 1), **read_metrics(run)}
    atomic_write_text(done, json.dumps(res, indent=2) + "\n")
    return res


def table(results: dict[str, list[dict]]) -> str:
    lines = ["| variant | seeds | val AP50 (mean) | per seed | P / R (mean) | wall min / run |", "|---|---|---|---|---|---|"]
    for name, rs in results.items():
        rs = [r for r in rs if r and "val/ap50" in r]
        if not rs:
            lines.append(f"| {name} | 0 | - | - | - | - |")
            continue
        mean = lambda k: sum(r.get(k, float("nan")) for r in rs) / len(rs)  # noqa: E731  (nan: a metric not logged)
        per = ", ".join(f"{r['val/ap50']:.3f}" for r in rs)
        lines.append(f"| {name} | {len(rs)} | {mean('val/ap50'):.3f} | {per} | {mean('val/precision'):.3f} / "
                     f"{mean('val/recall'):.3f} | {mean('wall_s') / 60:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default="benchmarks/drone_ablation.yaml")
    ap.add_argument("--out", default="outputs/drone_ablation")
    ap.add_argument("--only", nargs="*", default=None, help="variant names to run (default: all)")
    ap.add_argument("--seeds", nargs="*", type=int, default=None, help="default: the spec's seeds")
    ap.add_argument("--jobs", type=int, default=1, help="trainings run side by side")
    ap.add_argument("--threads", type=int, default=None, help="torch (OpenMP) threads per training")
    ap.add_argument("--dry-run", action="store_true")
    a = ap.parse_args(argv)
    spec = yaml.safe_load(Path(a.spec).read_text())
    if not isinstance(spec, dict) or not isinstance(spec.get("variants"), dict):
        raise SystemExit(f"{a.spec}: expected {{common: [...], seeds: [...], variants: {{NAME: [override, ...]}}}}")
    seeds = a.seeds or list(spec.get("seeds", [1, 2]))
    names = a.only or list(spec["variants"])
    unknown = [n for n in names if n not in spec["variants"]]
    if unknown:
        raise SystemExit(f"{a.spec}: no variants {unknown} (has {list(spec['variants'])})")
    out = Path(a.out)
    # seed-major: every variant gets its first seed before any gets a second
    jobs = [(name, seed) for seed in seeds for name in names]
    with ThreadPoolExecutor(max_workers=max(1, a.jobs)) as pool:
        done = list(pool.map(lambda j: run_one(j[0], j[1], [*spec.get("common", []), *spec["variants"][j[0]]], out,
                                               a.dry_run, a.threads), jobs))
    results: dict[str, list[dict]] = {}
    for (name, _), r in zip(jobs, done):
        results.setdefault(name, []).append(r)
    text = f"{table(results)}\n\nMachine: {cpu_model()}, {os.cpu_count()} cores\nSpec: {a.spec}\n"
    print(text)
    if not a.dry_run:
        atomic_write_text(out / "ablation.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
