"""The poses of a flight's frames: the telemetry log's entries joined to the image files, checked,
put in flight order and repaired.

A frame logged twice keeps its first entry; a logged frame without an image is dropped; readings
out of range (``tof`` 6553, impossible angles or heights) become NaN; a frame without an entry
gets the height in its file name (or is skipped); NaN readings are interpolated from the
neighbouring frames. Each repair is a recorded warning naming the frames.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from windowcount.flights import validation
from windowcount.flights.frame_names import flight_order, height_suffix
from windowcount.flights.record import POSE_FIELDS, FlightError
from windowcount.flights.tello_log import TOF_OUT_OF_RANGE_CM
from windowcount.flights.telemetry import TelemetryLog
from windowcount.flights.warnings_log import record_warning

__all__ = ["VALID_RANGES", "FramePoses", "frame_poses"]

# readings outside these ranges are sensor garbage (NaN), not poses
VALID_RANGES = {"height_m": (-50.0, 2000.0), "pitch_deg": (-90.0, 90.0), "roll_deg": (-90.0, 90.0), "yaw_deg": (-360.0, 360.0)}
# record_warning, a step below, frame_poses, read_flight: a flight's warnings name read_flight's caller
_CALLER = 5


@dataclass(frozen=True)
class FramePoses:
    """The frames that have a pose, in flight order, their ``POSE_FIELDS`` as (F,) arrays, and
    which were (partly) interpolated."""

    names: list[str]
    arrays: dict[str, np.ndarray]
    interpolated: np.ndarray


def frame_poses(files: list[str], log: TelemetryLog, *, root: Path, image_dir: Path, missing_telemetry: str,
                name_heights: bool, notes: list[str]) -> FramePoses:
    """The poses of the image ``files`` of the flight in ``root`` from ``log``; warnings go to ``notes``.

    ``missing_telemetry``: ``interpolate`` (a frame without an entry takes the height in its name,
    possible when ``name_heights``) or ``skip``. Raises FlightError when no frame has a pose or
    the heights are implausible (cm, not metres)."""
    index = _join(log, files, image_dir, notes)
    rows = {k: np.asarray(v, dtype=np.float64) for k, v in log.pose.items()}
    logged_height = rows["height_m"].copy()  # before the range check blanks readings: a whole log in cm is no garbage
    _blank_out_of_range(rows, log, notes)
    names = _frames_with_poses(files, index, len(log.order), root, missing_telemetry, name_heights, notes)
    arrays, interpolated = _gather(rows, index, names)
    order = flight_order(names, arrays["time_s"])
    names = [names[i] for i in order]
    arrays = {k: v[order] for k, v in arrays.items()}
    interpolated = interpolated[order]
    h_where = str(log.path) if log.path is not None else f"{image_dir} ({log.kind} heights)"
    h_logged = np.array([logged_height[index[n]] if n in index else h for n, h in zip(names, arrays["height_m"])])
    _check_heights(h_logged, names, h_where, notes)
    _fill_gaps(arrays, names, interpolated, log.path, notes)
    if not np.isfinite(arrays["height_m"]).all():
        raise FlightError(f"{log.path}: no valid height in any frame")
    return FramePoses(names, arrays, interpolated)


def _join(log: TelemetryLog, files: list[str], image_dir: Path, notes: list[str]) -> dict[str, int]:
    """Image name -> its log entry: the first entry wins, entries without an image are named."""
    present = set(files)
    index: dict[str, int] = {}
    for i, n in enumerate(log.order):
        if n in index:
            record_warning(notes, f"{log.path}: frame {n} logged more than once; keeping its first entry", stacklevel=_CALLER)
            continue
        if n not in present:
            record_warning(notes, f"{log.path}: frame {n} has no image in {image_dir}; skipped", stacklevel=_CALLER)
            continue
        index[n] = i
    return index


def _blank_out_of_range(rows: dict[str, np.ndarray], log: TelemetryLog, notes: list[str]) -> None:
    """Garbage readings become NaN (filled by ``_fill_gaps``); the ToF sensor's out-of-range code silently."""
    tof = rows["tof_cm"].copy()
    tof[(tof >= TOF_OUT_OF_RANGE_CM) | (tof < 0)] = np.nan
    rows["tof_cm"] = tof
    for k, (lo, hi) in VALID_RANGES.items():
        v = rows[k]
        bad = np.isfinite(v) & ((v < lo) | (v > hi))
        if k != "height_m" and bad.sum() > 0.5 * max(int(np.isfinite(v).sum()), 1) and bad.sum() >= 2:
            # most readings out of range is no glitch but another unit: hundredths of a degree, radians x 100
            worst = v[bad][np.argmax(np.abs(v[bad]))]
            raise FlightError(f"{log.path}: {k} out of [{lo:g}, {hi:g}] in {int(bad.sum())} of {int(np.isfinite(v).sum())} "
                              f"readings (e.g. {worst:g}): {k} in hundredths of a degree? expected degrees")
        if bad.any():
            record_warning(notes, f"{log.path}: {k} out of range [{lo}, {hi}] for frames "
                                  f"{[log.order[i] for i in np.flatnonzero(bad)][:10]}; interpolated", stacklevel=_CALLER)
            v[bad] = np.nan


def _frames_with_poses(files: list[str], index: dict[str, int], n_log: int, root: Path, missing_telemetry: str,
                       name_heights: bool, notes: list[str]) -> list[str]:
    """The frames that get a pose: the logged ones, and the rest too when their names give heights."""
    names = [n for n in files if n in index]
    missing = [n for n in files if n not in index]
    if missing:
        can_interp = missing_telemetry == "interpolate" and len(names) >= 2 and name_heights
        if can_interp:
            record_warning(notes, f"{root}: no telemetry for frames {missing}; pose interpolated from the height in the file name",
                           stacklevel=_CALLER)
            names = list(files)
        else:
            record_warning(notes, f"{root}: no telemetry for frames {missing}; skipped", stacklevel=_CALLER)
    if not names:
        raise FlightError(f"{root}: no frame has telemetry ({len(files)} images, {n_log} log entries)")
    return names


def _gather(rows: dict[str, np.ndarray], index: dict[str, int], names: list[str]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Each frame's readings (NaN for a frame without an entry, whose height comes from its name)
    and which frames had no entry."""
    arrays = {k: np.array([rows[k][index[n]] if n in index else np.nan for n in names]) for k in POSE_FIELDS}
    interpolated = np.array([n not in index for n in names])
    # frames without telemetry: height from the name, the rest interpolated over height
    for i, n in enumerate(names):
        if n not in index:
            arrays["height_m"][i] = height_suffix(n) / 100.0
    return arrays, interpolated


def _check_heights(h_logged: np.ndarray, names: list[str], where: str, notes: list[str]) -> None:
    """Plausible heights (metres, not cm), as logged, in flight order."""
    try:
        for msg in validation.check_heights(h_logged, names, where):
            record_warning(notes, msg, stacklevel=_CALLER)
    except ValueError as e:
        raise FlightError(str(e)) from None


def _fill_gaps(arrays: dict[str, np.ndarray], names: list[str], interpolated: np.ndarray, where: Path | None,
               notes: list[str]) -> None:
    """NaN readings filled from the neighbouring frames (in place; ``interpolated`` marks them);
    an attitude never logged is level."""
    pos = np.arange(len(names), dtype=np.float64)
    for k in ("height_m", "pitch_deg", "roll_deg", "yaw_deg", "time_s"):
        v = arrays[k]
        nan = ~np.isfinite(v)
        if nan.any() and k != "time_s":
            repaired = [n for n, b, m in zip(names, nan, interpolated) if b and not m]
            if repaired:
                record_warning(notes, f"{where}: {k} missing or invalid for frames {repaired[:10]}; interpolated",
                               stacklevel=_CALLER)
            interpolated |= nan
        arrays[k] = _fill_nan(v, pos)  # over flight order (heights need not be monotonic)
        if k in ("pitch_deg", "roll_deg", "yaw_deg") and not np.isfinite(arrays[k]).any():
            arrays[k] = np.zeros(len(names))


def _fill_nan(values: np.ndarray, x: np.ndarray) -> np.ndarray:
    ok = np.isfinite(values)
    if ok.all() or not ok.any():
        return values
    out = values.copy()
    out[~ok] = np.interp(x[~ok], x[ok], values[ok])
    return out
