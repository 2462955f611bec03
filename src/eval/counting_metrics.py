"""Counting metrics per flight: window and storey count error, exact-match rate, ratio error.

Inputs are plain dicts: the predicted counts in the form of ``count.json`` (``windows``,
``storeys``, ``window_to_facade_ratio``) and the flight's ``truth.json``. Truth files written by
different tools name the fields differently, so a few spellings are accepted (see
``TRUTH_KEYS``); a file with none of them is an error naming the file and the key.

Per flight: ``window_error = predicted - true`` (signed), ``storey_error`` likewise,
``ratio_error = predicted - true`` (NaN when either side has no ratio). Over flights:
mean absolute error, mean signed error (bias), mean absolute relative error (windows), the
exact-match rates of window count, storey count and both, and the ratio MAE over the flights
that have a ratio on both sides (NaN when none).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

# Canonical name -> accepted spellings, first match wins.
TRUTH_KEYS: dict[str, tuple[str, ...]] = {
    "windows": ("windows", "window_count", "n_windows", "num_windows"),
    "storeys": ("storeys", "storey_count", "n_storeys", "num_storeys", "floors", "stories"),
    # the synthetic truth's strip ratio (windows seen whole over the swept extent) is what
    # count.py measures; the whole-facade ratio is the fallback
    "window_to_facade_ratio": ("window_to_facade_ratio_strip", "window_to_facade_ratio", "window_facade_ratio",
                               "window_to_wall_ratio", "wwr"),
}


def _count_value(value, where: str, key: str) -> int:
    # A count may be given as an int or as the list of items (e.g. a list of unique windows).
    if isinstance(value, (list, tuple)):
        return len(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or float(value) != int(value):
        raise ValueError(f"{where}: '{key}' must be a non-negative whole number, got {value!r}")
    return int(value)


def normalize_counts(d: Mapping, where: str = "counts", require_ratio: bool = False) -> dict:
    """``{"windows": int, "storeys": int, "window_to_facade_ratio": float | None}`` from a truth/count dict."""
    if not isinstance(d, Mapping):
        raise ValueError(f"{where}: expected a JSON object, got {type(d).__name__}")
    out: dict = {}
    for canon, names in TRUTH_KEYS.items():
        key = next((k for k in names if k in d), None)
        if key is None:
            if canon == "window_to_facade_ratio" and not require_ratio:
                out[canon] = None
                continue
            raise ValueError(f"{where}: missing '{canon}' (accepted keys: {', '.join(names)})")
        if canon == "window_to_facade_ratio":
            v = d[key]
            if v is None:
                out[canon] = None
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{where}: '{key}' must be a non-negative number, got {v!r}")
            out[canon] = float(v)
        else:
            out[canon] = _count_value(d[key], where, key)
    return out


def load_counts(path: str | Path) -> dict:
    """Read and normalise a ``truth.json`` / ``count.json`` file (strict JSON, clear errors)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: not found") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON (line {e.lineno}: {e.msg})") from None
    return normalize_counts(data, where=str(path))


def counting_metrics(predicted: Sequence[Mapping], truths: Sequence[Mapping],
                     names: Sequence[str] | None = None) -> dict:
    """Per-flight errors and their summary. ``predicted[i]`` and ``truths[i]`` describe flight i.

    Returns ``{"per_flight": {name: {...}}, "all": {...}}``; see the module doc for the fields.
    """
    if len(predicted) != len(truths):
        raise ValueError(f"{len(predicted)} predicted count sets for {len(truths)} truths")
    names = [f"flight_{i}" for i in range(len(truths))] if names is None else [str(n) for n in names]
    if len(names) != len(truths):
        raise ValueError(f"{len(names)} names for {len(truths)} flights")
    per: dict[str, dict] = {}
    for name, p, t in zip(names, predicted, truths):
        p = normalize_counts(p, f"predicted counts of {name}")
        t = normalize_counts(t, f"truth of {name}")
        ratio_err = (p["window_to_facade_ratio"] - t["window_to_facade_ratio"]
                     if p["window_to_facade_ratio"] is not None and t["window_to_facade_ratio"] is not None
                     else float("nan"))
        per[name] = {
            "windows_pred": p["windows"], "windows_true": t["windows"],
            "window_error": p["windows"] - t["windows"],
            "storeys_pred": p["storeys"], "storeys_true": t["storeys"],
            "storey_error": p["storeys"] - t["storeys"],
            "window_exact": p["windows"] == t["windows"],
            "storey_exact": p["storeys"] == t["storeys"],
            "ratio_pred": p["window_to_facade_ratio"], "ratio_true": t["window_to_facade_ratio"],
            "ratio_error": float(ratio_err),
        }
    n = len(per)
    if n == 0:
        nan = float("nan")
        summary = {k: nan for k in ("window_mae", "window_bias", "window_mare", "window_exact_rate", "storey_mae",
                                    "storey_bias", "storey_exact_rate", "both_exact_rate", "ratio_mae")}
        return {"per_flight": per, "all": {**summary, "n_flights": 0}}
    we = np.array([v["window_error"] for v in per.values()], np.float64)
    wt = np.array([v["windows_true"] for v in per.values()], np.float64)
    se = np.array([v["storey_error"] for v in per.values()], np.float64)
    wx = np.array([v["window_exact"] for v in per.values()])
    sx = np.array([v["storey_exact"] for v in per.values()])
    re = np.array([v["ratio_error"] for v in per.values()], np.float64)
    rel = np.abs(we) / np.maximum(wt, 1)  # a flight with 0 true windows: relative to 1
    summary = {
        "window_mae": float(np.mean(np.abs(we))),
        "window_bias": float(np.mean(we)),
        "window_mare": float(np.mean(rel)),
        "window_exact_rate": float(np.mean(wx)),
        "storey_mae": float(np.mean(np.abs(se))),
        "storey_bias": float(np.mean(se)),
        "storey_exact_rate": float(np.mean(sx)),
        "both_exact_rate": float(np.mean(wx & sx)),
        "ratio_mae": float(np.mean(np.abs(re[np.isfinite(re)]))) if np.isfinite(re).any() else float("nan"),
        "n_flights": n,
    }
    return {"per_flight": per, "all": summary}


def evaluate_sequences(sequences: Sequence[str | Path], count_fn: Callable[[Path], Mapping],
                       truth_name: str = "truth.json") -> dict:
    """Counting metrics over flight folders that carry ``truth.json``.

    ``count_fn(folder) -> count dict`` runs (or reads) the counting of one flight, e.g. the
    counting pipeline of ``count.py``; folders without a truth file are an error naming them.
    Flights are named by their folder name (made unique with the parent's name when needed).
    """
    dirs = [Path(s) for s in sequences]
    missing = [str(d / truth_name) for d in dirs if not (d / truth_name).is_file()]
    if missing:
        raise FileNotFoundError(f"no {truth_name} in: {', '.join(missing)}")
    names = [d.name for d in dirs]
    if len(set(names)) < len(names):
        names = [f"{d.parent.name}/{d.name}" for d in dirs]
    truths = [load_counts(d / truth_name) for d in dirs]
    preds = [count_fn(d) for d in dirs]
    return counting_metrics(preds, truths, names)
