"""Whole-process speed of ``count.py`` and ``evaluate.py`` as a user runs them, per detector backend (issue 17).

    PYTHONPATH=. python -m benchmarks.bench_end_to_end [--backends torch onnxruntime openvino]
        [--repeat 3] [--limit N] [--flights 001_new 002_new 003_new] [--no-count] [--no-evaluate]
        [--no-startup] [--override KEY=VALUE ...] [--python PY] [--out outputs/bench_end_to_end.json]

Every run is a fresh child process (``count.py sequence=FLIGHT`` on the real Bakul flights,
``evaluate.py data=cmp`` on the cmp test split, ``backend=NAME`` on the command line), timed by
its whole-process wall clock, with the child's peak resident memory (``ru_maxrss`` from
``wait4``: that child alone). Start-up: a ``python -c`` that composes count's config and loads
the shipped detector (``windowcount.pipelines.detector_loading.load_detector``), per backend.
Backends, repeats and runs are interleaved (repeat 1 of every run, then repeat 2, ...) so that
a busy spell of the machine spreads over all of them; the medians are reported. A backend whose
package is missing from the interpreter is skipped (said so). The counts (W/S per flight) and
evaluate's AP are printed beside the times, so a reader sees that the results did not change;
``count.json``'s ``timings_s`` (per-stage seconds), when present, are printed beside the wall clock.

Prints the machine and a Markdown table, and writes the same as JSON to ``--out``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

from benchmarks.machine import cpu_model  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BAKUL = REPO.parent / "shared" / "data" / "iiith_bakul_uav" / "sample_seq_data"  # ../shared beside the checkout
FLIGHTS = ("001_new", "002_new", "003_new")
BACKENDS = ("torch", "onnxruntime", "openvino")
# the package each backend needs (a backend without it is skipped)
BACKEND_PACKAGE = {"torch": "torch", "onnxruntime": "onnxruntime", "openvino": "openvino"}
VERSIONS = ("torch", "onnxruntime", "openvino", "numpy", "opencv-python-headless", "opencv-python")

STARTUP_CODE = """
import json, sys, time
t0 = time.perf_counter()
from hydra import compose, initialize_config_dir
from windowcount.config import CONFIG_DIR
from windowcount.pipelines.detector_loading import load_detector
with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
    cfg = compose("count", overrides=["sequence=.", *sys.argv[1:]])
t1 = time.perf_counter()
detector, ckpt = load_detector(cfg, "count")
t2 = time.perf_counter()
print("STARTUP " + json.dumps({"imports_config_s": t1 - t0, "load_s": t2 - t1, "detector": type(detector).__name__}))
"""


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backends", nargs="+", choices=BACKENDS, default=["torch"], help="run side by side")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each child; the median is reported")
    ap.add_argument("--limit", type=int, default=None, help="evaluate.py limit=N (default: the whole test split)")
    ap.add_argument("--flights", nargs="+", choices=FLIGHTS, default=list(FLIGHTS), help="Bakul flights counted")
    ap.add_argument("--data-root", default=str(BAKUL), help="folder holding the Bakul flights")
    ap.add_argument("--no-count", dest="count", action="store_false", help="skip count.py")
    ap.add_argument("--no-evaluate", dest="evaluate", action="store_false", help="skip evaluate.py")
    ap.add_argument("--no-startup", dest="startup", action="store_false", help="skip the start-up runs")
    ap.add_argument("--python", default=sys.executable, help="interpreter of the children")
    ap.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                    help="extra override for every count.py / evaluate.py run (repeatable), e.g. +postproc.workers=2")
    ap.add_argument("--out", default=str(REPO / "outputs" / "bench_end_to_end.json"))
    a = ap.parse_args(argv)
    if a.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {a.repeat}")
    if a.limit is not None and a.limit < 1:
        ap.error(f"--limit must be >= 1, got {a.limit}")
    return a


def backend_override(conf_file: Path, backend: str) -> str:
    """``backend=NAME`` when the task's config has a top-level ``backend`` key, else ``+backend=NAME``
    (Hydra refuses to set a key the config lacks without ``+``)."""
    import yaml

    doc = yaml.safe_load(conf_file.read_text()) or {}
    return f"backend={backend}" if "backend" in doc else f"+backend={backend}"


def interpreter_info(python: str) -> dict:
    """Package versions and which backend packages the children's interpreter can import."""
    code = ("import importlib.metadata as m, importlib.util as u, json, platform\n"
            f"v = {{}}\nfor n in {list(VERSIONS)!r}:\n"
            "    try: v[n] = m.version(n)\n    except m.PackageNotFoundError: v[n] = None\n"
            f"print(json.dumps({{'python': platform.python_version(), 'versions': v, "
            f"'importable': {{b: u.find_spec(p) is not None for b, p in {BACKEND_PACKAGE!r}.items()}}}}))\n")
    out = subprocess.run([python, "-c", code], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def machine(info: Mapping[str, Any]) -> dict:
    mem = next((ln.split()[1] for ln in Path("/proc/meminfo").read_text().splitlines() if ln.startswith("MemTotal")), "0")
    versions = {k: v for k, v in info["versions"].items() if v is not None}
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "mem_gib": round(int(mem) / 2**20, 1),
            "python": info["python"], "platform": platform.platform(), **versions}


def run_child(cmd: Sequence[str], cwd: Path) -> dict:
    """One child process: rc, whole-process wall seconds, its own peak resident memory (MiB), output."""
    env = dict(os.environ, NO_ALBUMENTATIONS_UPDATE="1")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    t0 = time.perf_counter()
    proc = subprocess.Popen(list(cmd), cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)  # this child's rusage only (not every child so far)
    wall = time.perf_counter() - t0
    proc.stdout.close()
    return {"rc": os.waitstatus_to_exitcode(status), "wall_s": wall, "peak_rss_mib": usage.ru_maxrss / 1024, "log": log}


def count_result(out_dir: Path) -> dict:
    """What count.py's ``count.json`` says: frames, W, S and, when it carries them, ``timings_s``."""
    d = json.loads((out_dir / "count.json").read_text())
    res = {"frames": d.get("frames"), "windows": d.get("windows"), "storeys": d.get("storeys")}
    if isinstance(d.get("timings_s"), Mapping):
        res["timings_s"] = {str(k): float(v) for k, v in d["timings_s"].items() if isinstance(v, (int, float))}
    return res


def evaluate_result(out_dir: Path) -> dict:
    """evaluate.py's ``metrics.json``: images evaluated, AP, precision, recall, post-processed accuracy."""
    d = json.loads((out_dir / "metrics.json").read_text())
    a = d.get("all", {})
    return {"images": (d.get("config") or {}).get("n_images"), "ap": a.get("ap"), "precision": a.get("precision"),
            "recall": a.get("recall"), "accuracy_postproc": a.get("accuracy_postproc")}


# result keys that are measurements, not outcomes: repeats may differ in them
TIMING_KEYS = ("timings_s", "imports_config_s", "load_s")


def summarize_runs(name: str, backend: str, runs: Sequence[Mapping[str, Any]]) -> dict:
    """Median wall time and per-stage time, largest peak memory, throughput and the results of
    repeated runs of one job; ``results_equal`` is False when repeats disagree."""
    ok = [r for r in runs if r["rc"] == 0]
    row: dict[str, Any] = {"run": name, "backend": backend, "repeats": len(runs), "failed": len(runs) - len(ok)}
    if not ok:
        row["error"] = runs[-1].get("log", "")[-1500:] if runs else "not run"
        return row
    wall = statistics.median(r["wall_s"] for r in ok)
    row.update(wall_s=round(wall, 2), wall_all_s=[round(r["wall_s"], 2) for r in ok],
               peak_rss_mib=round(max(r["peak_rss_mib"] for r in ok), 1))
    def outcome(r: Mapping[str, Any]) -> dict:  # what a run gave, without its timings (those differ by nature)
        return {k: v for k, v in r.get("result", {}).items() if k not in TIMING_KEYS}

    result = outcome(ok[0])
    row["result"] = result
    row["results_equal"] = all(outcome(r) == result for r in ok)
    items = result.get("frames") or result.get("images")
    if items:
        row["items"] = items
        row["items_per_s"] = round(items / wall, 2)
    stages = [r["result"]["timings_s"] for r in ok if "timings_s" in r.get("result", {})]
    if stages:
        keys = list(dict.fromkeys(k for s in stages for k in s))
        row["timings_s"] = {k: round(statistics.median(s[k] for s in stages if k in s), 3) for k in keys}
        if items and row["timings_s"].get("frames"):  # the "frames/s once started": the frame pass alone
            row["pass_items_per_s"] = round(items / row["timings_s"]["frames"], 2)
    for k in ("imports_config_s", "load_s"):  # start-up runs
        vals = [r["result"][k] for r in ok if k in r.get("result", {})]
        if vals:
            row[k] = round(statistics.median(vals), 2)
    return row


def _fmt_result(row: Mapping[str, Any]) -> str:
    r = row.get("result") or {}
    if "windows" in r:
        return f"W {r['windows']} / S {r['storeys']}"
    if "ap" in r:
        ap = "n/a" if r["ap"] is None else f"{r['ap']:.4f}"
        acc = r.get("accuracy_postproc")
        return f"AP {ap}" + ("" if acc is None else f", acc post {100 * acc:.1f} %")
    if "load_s" in row:
        return f"imports+config {row['imports_config_s']:.2f} s, load {row['load_s']:.2f} s"
    return ""


def format_table(machine_info: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> str:
    """The Markdown report: the machine, then one row per run and backend."""
    m = dict(machine_info)
    head = [f"Machine: {m.pop('cpu', '?')}, {m.pop('cores', '?')} cores, {m.pop('mem_gib', '?')} GiB"]
    head.append(", ".join(f"{k} {v}" for k, v in m.items()))
    lines = ["| Run | Backend | Items | Wall s (median) | Items/s | Frames/s in the pass | Peak RSS MiB | Result | Stages s (count.json) |",
             "|---|---|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        if r.get("skipped"):
            lines.append(f"| {r['run']} | {r['backend']} | | | | | | skipped: {r['skipped']} | |")
            continue
        if "wall_s" not in r:
            lines.append(f"| {r['run']} | {r['backend']} | | failed | | | | {r.get('failed', 0)} of {r.get('repeats', 0)} runs failed | |")
            continue
        stages = ", ".join(f"{k} {v:.2f}" for k, v in (r.get("timings_s") or {}).items())
        same = "" if r.get("results_equal", True) else " (REPEATS DIFFER)"
        lines.append(f"| {r['run']} | {r['backend']} | {r.get('items', '')} | {r['wall_s']:.2f} | "
                     f"{format(r['items_per_s'], '.2f') if 'items_per_s' in r else ''} | "
                     f"{format(r['pass_items_per_s'], '.2f') if 'pass_items_per_s' in r else ''} | {r['peak_rss_mib']:.0f} | "
                     f"{_fmt_result(r)}{same} | {stages} |")
    return "\n".join(head) + "\n\n" + "\n".join(lines) + "\n"


def jobs(a: argparse.Namespace, backend: str, work: Path) -> list[tuple[str, list[str], Path | None, str]]:
    """(name, command, output folder, kind) of every child run for one backend."""
    py, out = a.python, []
    if a.startup:
        over = backend_override(REPO / "conf" / "count.yaml", backend)
        out.append(("startup", [py, "-c", STARTUP_CODE, over], None, "startup"))
    if a.count:
        over = backend_override(REPO / "conf" / "count.yaml", backend)
        for f in a.flights:
            o = work / backend / f"count_{f}"
            out.append((f"count {f}", [py, str(REPO / "count.py"), f"sequence={Path(a.data_root) / f}", f"output_dir={o}",
                                       "progress=false", over, *a.override], o, "count"))
    if a.evaluate:
        over = backend_override(REPO / "conf" / "evaluate.yaml", backend)
        o = work / backend / "evaluate_cmp"
        cmd = [py, str(REPO / "evaluate.py"), "data=cmp", f"output_dir={o}", "progress=false", over, *a.override]
        if a.limit is not None:
            cmd.append(f"limit={a.limit}")
        out.append(("evaluate cmp test" + (f" (limit {a.limit})" if a.limit else ""), cmd, o, "evaluate"))
    return out


def _result(kind: str, out_dir: Path | None, log: str) -> dict:
    if kind == "startup":
        line = next((ln for ln in reversed(log.splitlines()) if ln.startswith("STARTUP ")), None)
        return json.loads(line[len("STARTUP "):]) if line else {}
    return count_result(out_dir) if kind == "count" else evaluate_result(out_dir)


def main(argv: Sequence[str] | None = None) -> dict:
    a = parse_args(argv)
    info = interpreter_info(a.python)
    mach = machine(info)
    print("machine:", json.dumps(mach), flush=True)
    rows_skipped, backends = [], []
    for b in a.backends:
        if info["importable"].get(b):
            backends.append(b)
        else:
            print(f"backend {b}: package {BACKEND_PACKAGE[b]!r} not importable by {a.python}: skipped", flush=True)
            rows_skipped.append({"run": "all", "backend": b, "skipped": f"{BACKEND_PACKAGE[b]} not installed"})
    with tempfile.TemporaryDirectory(prefix="bench_e2e_") as tmp:
        work = Path(tmp)
        plan = {b: jobs(a, b, work) for b in backends}
        runs: dict[tuple[str, str], list[dict]] = {}
        for rep in range(a.repeat):  # interleaved: a busy spell of the machine hits every run alike
            for b in backends:
                for name, cmd, out_dir, kind in plan[b]:
                    r = run_child(cmd, REPO)
                    if r["rc"] == 0:
                        try:
                            r["result"] = _result(kind, out_dir, r["log"])
                        except (OSError, ValueError, KeyError) as e:
                            r["rc"], r["log"] = -1, r["log"] + f"\nbench: no result read: {e}"
                    runs.setdefault((name, b), []).append(r)
                    status = f"{r['wall_s']:.2f} s" if r["rc"] == 0 else f"FAILED rc={r['rc']}: {r['log'][-600:]}"
                    print(f"[{rep + 1}/{a.repeat}] {b:12s} {name}: {status}", flush=True)
    rows = [summarize_runs(name, b, rs) for (name, b), rs in runs.items()] + rows_skipped
    table = format_table(mach, rows)
    print(table)
    doc = {"benchmark": "bench_end_to_end", "machine": mach, "repeat": a.repeat, "limit": a.limit, "overrides": a.override,
           "flights": list(a.flights) if a.count else [], "rows": rows, "table_md": table}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"written to {out}")
    return doc


if __name__ == "__main__":
    main()
