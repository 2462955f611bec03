"""Plausibility checks of a flight's physical inputs: depth, camera intrinsics, heights, frame sizes.

Pure functions over plain values, called where the values enter (``read_flight``, the count
pipeline). Each raises ``ValueError`` naming where the value came from and the form expected,
or returns the warnings a user would still want the count with (the callers record them in
``count.json``'s ``warnings``). The limits catch unit mistakes, not rare flights: a facade
survey is flown within tens of metres of the wall and below ~100 m (a Tello reaches ~30 m).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from windowcount.camera import DISTORTION_KEYS

__all__ = [
    "MAX_DEPTH_M",
    "MAX_HEIGHT_M",
    "MAX_STEP_M",
    "HEIGHT_NOISE_M",
    "check_depth",
    "check_camera",
    "check_heights",
    "check_frame_sizes",
    "check_distortion",
    "looks_like_frame_numbers",
]

MAX_DEPTH_M = 100.0  # facade distance: beyond it the windows are a few pixels; 750 is cm
MIN_DEPTH_M = 0.5  # nearer, no window fits a frame: 0.007 is a distance in km
MAX_HEIGHT_M = 100.0  # heights of a facade flight; a median above it is cm
MAX_STEP_M = 5.0  # median climb between consecutive frames; frames that far apart barely overlap
HEIGHT_NOISE_M = 0.5  # barometer / ToF noise below take-off that is no reason to warn


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def check_depth(value: Any, where: str, key: str = "depth_m") -> float:
    """``value`` as a facade distance in metres; ``where`` says where it came from, ``key`` its name."""
    d = _number(value)
    if not math.isfinite(d) or d <= 0:
        raise ValueError(f"{key}={value!r} (from {where}) must be a positive number of metres "
                         "(the camera's distance to the facade, e.g. 7.5), or auto to estimate it")
    if d < MIN_DEPTH_M:
        raise ValueError(f"{key}={value!r} (from {where}) is under {MIN_DEPTH_M:g} m from the facade: a distance in "
                         f"kilometres? give metres ({d * 1000:g}), or auto to estimate it")
    if d > MAX_DEPTH_M:
        raise ValueError(f"{key}={value!r} (from {where}) is over {MAX_DEPTH_M:g} m from the facade: a distance in "
                         f"centimetres? give metres ({d / 100:g}), or auto to estimate it")
    return d


def check_camera(cam: Mapping[str, Any], origin: Mapping[str, str] | str) -> None:
    """Intrinsics ``{width, height, fx, fy, cx, cy}`` (cx/cy None: the image centre) of a pinhole
    camera in pixels. ``origin``: where each key came from (or one label for all)."""
    def src(k: str) -> str:
        return origin if isinstance(origin, str) else origin.get(k, "the default camera")

    for k in ("width", "height"):
        v = _number(cam.get(k))
        if not (math.isfinite(v) and v > 0 and v == int(v)):
            raise ValueError(f"camera.{k}={cam.get(k)!r} (from {src(k)}) must be a positive whole number of pixels")
    for k in ("fx", "fy"):
        v = _number(cam.get(k))
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"camera.{k}={cam.get(k)!r} (from {src(k)}) must be a positive focal length in pixels "
                             "(the Tello's is 920 at 960x720)")
    for k in ("fx", "fy"):  # under a tenth of the width is a field of view over 157 degrees: millimetres
        v, w = _number(cam.get(k)), _number(cam.get("width"))
        if v < 0.1 * w:
            raise ValueError(f"camera.{k}={cam.get(k)!r} (from {src(k)}) is under a tenth of the {int(w)} px width: a "
                             "focal length in millimetres? fx and fy are pixels (f_mm x width_px / sensor width_mm; "
                             "the Tello's is 920 at 960x720)")
    for k, size in (("cx", "width"), ("cy", "height")):
        if cam.get(k) is None:
            continue
        v, n = _number(cam[k]), float(cam[size])
        if not (math.isfinite(v) and -0.5 <= v <= n - 0.5):  # pixel centres at 0..n-1: the image spans -0.5..n-0.5
            raise ValueError(f"camera.{k}={cam[k]!r} (from {src(k)}): the principal point lies outside the "
                             f"{int(cam['width'])}x{int(cam['height'])} image; expected 0 <= {k} < {size} "
                             f"(pixels; null: the centre)")


DISTORTION_FORM = ("distortion: {k1: .., k2: .., p1: .., p2: .., k3: ..} (OpenCV's coefficients, missing ones 0) "
                   "or a list [k1, k2, p1, p2] / [k1, k2, p1, p2, k3]")


def check_distortion(value: Any, where: str) -> np.ndarray | None:
    """OpenCV lens distortion ``value`` (a mapping of k1, k2, p1, p2, k3, missing ones 0, or a list
    of 4 or 5 numbers; ``where``: where it came from) -> (5,) float64 ``k1, k2, p1, p2, k3``, or
    None when absent or all zero (a pinhole lens: every undistortion skipped)."""
    if value is None:
        return None
    if isinstance(value, Mapping):
        unknown = sorted(str(k) for k in value if k not in DISTORTION_KEYS)
        if unknown:  # k4..k6, s1..: OpenCV's rational/thin-prism models, not read here
            raise ValueError(f"distortion: unknown keys {unknown} (from {where}); expected {DISTORTION_FORM}")
        items = [(f"distortion.{k}", value.get(k, 0.0)) for k in DISTORTION_KEYS]
    elif isinstance(value, Sequence) and not isinstance(value, (str, bytes)) and len(value) in (4, 5):  # ListConfig too
        items = [(f"distortion[{i}] ({k})", v) for i, (k, v) in enumerate(zip(DISTORTION_KEYS, value))]
        items += [("distortion.k3", 0.0)] * (5 - len(value))
    else:
        raise ValueError(f"distortion={value!r:.80} (from {where}) is not a mapping or a list of 4 or 5 numbers; "
                         f"expected {DISTORTION_FORM}")
    out = np.zeros(5)
    for i, (key, v) in enumerate(items):
        x = math.nan if isinstance(v, bool) else _number(v)  # YAML's yes/no are no coefficients
        if not math.isfinite(x):
            raise ValueError(f"{key}={v!r:.40} (from {where}) must be a finite number; expected {DISTORTION_FORM}")
        out[i] = x
    return out if out.any() else None


def check_heights(height_m: np.ndarray, names: Sequence[str], where: str) -> list[str]:
    """Camera heights (metres above take-off, flight order, NaN = missing) of frames ``names``
    read from ``where``. Heights in centimetres are an error; frames well below take-off a warning."""
    h = np.asarray(height_m, dtype=np.float64)
    ok = np.isfinite(h)
    if not ok.any():
        return []
    good = h[ok]
    # the median, not the max: one garbage reading is the range check's, a whole log in cm is this one's
    if np.median(good) > MAX_HEIGHT_M:
        top = int(np.argmax(np.where(ok, h, -np.inf)))
        raise ValueError(f"{where}: heights up to {good.max():g} m (frame {names[top]!r}), median {np.median(good):g} m: "
                         f"a facade flight stays below {MAX_HEIGHT_M:g} m; heights in centimetres? height_m must be "
                         f"metres above take-off ({good.min():g} cm -> {good.min() / 100:g} m)")
    steps = np.abs(np.diff(good))
    if len(steps) >= 2 and np.median(steps) > MAX_STEP_M:
        raise ValueError(f"{where}: the camera climbs a median {np.median(steps):g} m between frames (a drone's frames "
                         f"along a facade are centimetres to a few metres apart); heights in centimetres? "
                         "height_m must be metres above take-off")
    low = ok & (h < -HEIGHT_NOISE_M)
    if low.any():
        idx = np.flatnonzero(low)
        return [f"{where}: {len(idx)} frames more than {HEIGHT_NOISE_M:g} m below the take-off ground "
                f"(e.g. {names[idx[0]]!r} at {h[idx[0]]:g} m): a height reference other than take-off?"]
    return []


def check_frame_sizes(sizes: np.ndarray, names: Sequence[str], where: str) -> tuple[np.ndarray, list[str]]:
    """(F, 2) frame sizes ``(width, height)`` (rows of -1: unknown, kept) -> which frames to keep
    and a warning per frame dropped: one camera, so a frame of another size than most of the
    flight's (a crop, a still among video frames) would be mapped with the wrong intrinsics."""
    s = np.asarray(sizes, dtype=np.int64).reshape(-1, 2)
    known = (s > 0).all(axis=1)
    if not known.any():
        return np.ones(len(s), bool), []
    uniq, inverse, counts = np.unique(s[known], axis=0, return_inverse=True, return_counts=True)
    # the most common size; ties go to the first frame's
    first = inverse.reshape(-1)[0]
    common = uniq[first] if counts[first] == counts.max() else uniq[int(np.argmax(counts))]
    keep = ~known | (s == common).all(axis=1)
    w, h = int(common[0]), int(common[1])
    notes = [f"{where}/{names[i]}: frame is {s[i, 0]}x{s[i, 1]}, the flight's other frames {w}x{h}; frame skipped"
             for i in np.flatnonzero(~keep)]
    return keep, notes


def looks_like_frame_numbers(suffixes: Sequence[int]) -> bool:
    """File-name numbers counting frames (``DJI_0001``, ``DJI_0002``, ...) rather than heights in
    cm: consecutive integers, a 1 cm climb per frame no flight makes."""
    s = np.sort(np.asarray(list(suffixes), dtype=np.int64))
    return len(s) >= 3 and bool((np.diff(s) == 1).all())
