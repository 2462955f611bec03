"""Counting metrics per flight: window and storey count error, exact-match rate, ratio error.

Inputs are plain dicts: the predicted counts in the form of ``count.json`` (``windows``,
``storeys``, ``window_to_facade_ratio``, ``windows_per_storey``) and the flight's ``truth.json``.
A real flight's truth needs no more than ``{"windows": 12, "storeys": 4}`` (optionally
``"windows_per_storey": [3, 3, 3, 3]``, bottom to top, and a ratio); the synthetic flights'
files carry many more keys, which are ignored. Truth files written by different tools name the
fields differently, so a few spellings are accepted (see ``TRUTH_KEYS``); a file without the
counts, or with a value of the wrong kind, is an error naming the file, the key and the form
expected (:data:`TRUTH_FORM`).

Per flight: ``window_error = predicted - true`` (signed), ``storey_error`` likewise,
``ratio_error = predicted - true`` (NaN when either side has no ratio); with a per-storey truth,
``per_storey_exact`` (the same count on every storey, bottom to top) and ``per_storey_error``
(predicted - true per storey, when both have as many storeys), else None. Over flights: mean
absolute error, mean signed error (bias), mean absolute relative error (windows), the exact-match
rates of window count, storey count and both, the ratio MAE over the flights that have a ratio
on both sides, and ``per_storey_exact_rate`` over the flights whose truth has
``windows_per_storey`` (``n_flights_per_storey`` of them; NaN when none).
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
    "windows_per_storey": ("windows_per_storey",),  # optional, bottom to top
}
OPTIONAL = ("window_to_facade_ratio", "windows_per_storey")
TRUTH_FORM = ('a JSON object {"windows": 12, "storeys": 4} (whole numbers; optional: "windows_per_storey": '
              '[3, 3, 3, 3] bottom to top, summing to windows, one per storey, and "window_to_facade_ratio": 0.21)')


def _count_value(value, where: str, key: str) -> int:
    # A count may be given as an int or as the list of items (e.g. a list of unique windows).
    if isinstance(value, (list, tuple)):
        return len(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or float(value) != int(value):
        raise ValueError(f"{where}: '{key}' must be a non-negative whole number, got {value!r:.60}; expected {TRUTH_FORM}")
    return int(value)


def _per_storey(value, where: str, key: str, windows: int, storeys: int) -> list[int] | None:
    if value is None:
        return None
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{where}: '{key}' must be a list of whole numbers (windows on each storey, bottom to top), "
                         f"got {value!r:.60}; expected {TRUTH_FORM}")
    bad = next((i for i, v in enumerate(value) if isinstance(v, (list, tuple))), None)
    if bad is not None:  # a nested list is no count here (a list of windows is, for "windows")
        raise ValueError(f"{where}: '{key}[{bad}]' must be a non-negative whole number, got {value[bad]!r:.60}; "
                         f"expected {TRUTH_FORM}")
    per = [_count_value(v, where, f"{key}[{i}]") for i, v in enumerate(value)]
    # one of the three is a typo: which one only the user knows
    if len(per) != storeys or sum(per) != windows:
        raise ValueError(f"{where}: '{key}' {per} has {len(per)} storeys summing to {sum(per)} windows, but the file "
                         f"says {storeys} storeys and {windows} windows; expected {TRUTH_FORM}")
    return per


def normalize_counts(d: Mapping, where: str = "counts", require_ratio: bool = False) -> dict:
    """``{"windows": int, "storeys": int, "window_to_facade_ratio": float | None,
    "windows_per_storey": list[int] | None}`` from a truth/count dict."""
    if not isinstance(d, Mapping):
        raise ValueError(f"{where}: expected a JSON object, got {type(d).__name__}; expected {TRUTH_FORM}")
    out: dict = {}
    for canon, names in TRUTH_KEYS.items():
        key = next((k for k in names if k in d), None)
        if key is None:
            if canon in OPTIONAL and not (require_ratio and canon == "window_to_facade_ratio"):
                out[canon] = None
                continue
            raise ValueError(f"{where}: missing '{canon}' (accepted keys: {', '.join(names)}); expected {TRUTH_FORM}")
        if canon == "windows_per_storey":
            out[canon] = _per_storey(d[key], where, key, out["windows"], out["storeys"])
        elif canon == "window_to_facade_ratio":
            v = d[key]
            if v is None:
                out[canon] = None
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{where}: '{key}' must be a non-negative number, got {v!r:.60}; expected {TRUTH_FORM}")
            out[canon] = float(v)
        else:
            out[canon] = _count_value(d[key], where, key)
    return out


def load_counts(path: str | Path) -> dict:
    """Read and normalise a ``truth.json`` / ``count.json`` file (strict JSON, clear errors)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))  # a BOM from a Windows editor is no error
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: not found; expected {TRUTH_FORM}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not UTF-8 text (byte {e.start}); expected {TRUTH_FORM}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON (line {e.lineno}: {e.msg}); expected {TRUTH_FORM}") from None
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
        ps, ts = p["windows_per_storey"], t["windows_per_storey"]
        per_exact = None if ts is None else ps == ts  # a count without it: its storeys were not split
        per_err = [a - b for a, b in zip(ps, ts)] if ps is not None and ts is not None and len(ps) == len(ts) else None
        per[name] = {
            "windows_pred": p["windows"], "windows_true": t["windows"],
            "window_error": p["windows"] - t["windows"],
            "storeys_pred": p["storeys"], "storeys_true": t["storeys"],
            "storey_error": p["storeys"] - t["storeys"],
            "window_exact": p["windows"] == t["windows"],
            "storey_exact": p["storeys"] == t["storeys"],
            "ratio_pred": p["window_to_facade_ratio"], "ratio_true": t["window_to_facade_ratio"],
            "ratio_error": float(ratio_err),
            "windows_per_storey_pred": ps, "windows_per_storey_true": ts,
            "per_storey_exact": per_exact, "per_storey_error": per_err,
        }
    n = len(per)
    if n == 0:
        nan = float("nan")
        summary = {k: nan for k in ("window_mae", "window_bias", "window_mare", "window_exact_rate", "storey_mae",
                                    "storey_bias", "storey_exact_rate", "both_exact_rate", "ratio_mae",
                                    "per_storey_exact_rate")}
        return {"per_flight": per, "all": {**summary, "n_flights": 0, "n_flights_per_storey": 0}}
    we = np.array([v["window_error"] for v in per.values()], np.float64)
    wt = np.array([v["windows_true"] for v in per.values()], np.float64)
    se = np.array([v["storey_error"] for v in per.values()], np.float64)
    wx = np.array([v["window_exact"] for v in per.values()])
    sx = np.array([v["storey_exact"] for v in per.values()])
    re = np.array([v["ratio_error"] for v in per.values()], np.float64)
    rel = np.abs(we) / np.maximum(wt, 1)  # a flight with 0 true windows: relative to 1
    px = np.array([v["per_storey_exact"] for v in per.values() if v["per_storey_exact"] is not None], bool)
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
        "per_storey_exact_rate": float(np.mean(px)) if len(px) else float("nan"),
        "n_flights": n,
        "n_flights_per_storey": int(len(px)),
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
        raise FileNotFoundError(f"no {truth_name} in: {', '.join(missing)}; write each as {TRUTH_FORM}")
    names = [d.name for d in dirs]
    if len(set(names)) < len(names):
        names = [f"{d.parent.name}/{d.name}" for d in dirs]
    truths = [load_counts(d / truth_name) for d in dirs]
    preds = [count_fn(d) for d in dirs]
    return counting_metrics(preds, truths, names)
