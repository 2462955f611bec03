"""The telemetry sources of a flight, each parsed into per-frame pose columns (``POSE_FIELDS``).

A telemetry CSV (``image,time_s,height_m,pitch_deg,roll_deg,yaw_deg[,tof_cm]``), the Tello frame log (``images/myfile.txt``), raw Tello SDK
state lines with frame timestamps (synchronised by :func:`sync_states`), and the DJI XMP tags
of JPEG frames. Each reader returns the image names in the file's order and the columns
(NaN where a reading is absent); an unreadable file or line is a :class:`FlightError` naming it.
Which source a flight uses is decided by :mod:`windowcount.flights.folder`.
"""
from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from windowcount.flights.record import POSE_FIELDS, FlightError
from windowcount.flights.tello_log import TelloLogError, parse_raw_state, read_tello_log
from windowcount.text_io import read_text

__all__ = [
    "TELEMETRY_COLUMNS",
    "TelemetryLog",
    "read_telemetry_csv",
    "read_tello_frames",
    "read_raw_state_log",
    "read_frame_times",
    "sync_states",
    "parse_dji_xmp",
    "read_dji",
    "telemetry_kind",
]


@dataclass(frozen=True)
class TelemetryLog:
    """What a flight's telemetry source gave: ``order``, the image file name of each entry in the
    source's own order (the earlier system's detection CSVs are aligned to it); ``pose``, the
    ``POSE_FIELDS`` columns, one value per entry. ``path``: None when the frames themselves were
    the source (``kind`` ``dji_xmp`` or ``file_names``)."""

    path: Path | None
    kind: str
    order: list[str]
    pose: dict[str, np.ndarray]
    pitch_is_camera: bool
    gps: tuple[float, float] | None = None  # the median fix (latitude, longitude, degrees) when the source logs one


def _float(value: str | None) -> float:
    if value is None:
        return math.nan
    value = value.strip()
    if not value or value.lower() in {"nan", "none", "null", "na"}:
        return math.nan
    return float(value)


TELEMETRY_COLUMNS = "image,time_s,height_m,pitch_deg,roll_deg,yaw_deg[,tof_cm]"


def _csv_rows(path: Path, text: str, expected: str):
    """(line number, fields) of each non-empty CSV row; csv.Error (e.g. a field over the csv
    module's size limit) as a FlightError naming the file and line."""
    reader = csv.reader(io.StringIO(text, newline=""))
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            raise FlightError(f"{path}:{reader.line_num}: malformed CSV ({e}); expected {expected}") from None
        if any(c.strip() for c in row):
            yield reader.line_num, row


def read_telemetry_csv(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    """A telemetry CSV (header ``TELEMETRY_COLUMNS``, any column order, ``tof_cm`` optional): the
    image of each row and the pose columns (pitch: the camera's)."""
    expected = f"a CSV with the header {TELEMETRY_COLUMNS}"
    rows = _csv_rows(path, read_text(path, expected=expected, error=FlightError), expected)
    first = next(rows, None)
    if first is None:
        raise FlightError(f"{path}: no rows; expected a header {TELEMETRY_COLUMNS}")
    header = [h.strip() for h in first[1]]
    if not {"image", "height_m"} <= set(header):
        raise FlightError(f"{path}: header {header[:12]} is not a telemetry header (it needs 'image' and 'height_m'); "
                          f"expected the columns {TELEMETRY_COLUMNS}")
    col = {k: header.index(k) for k in ("image", *POSE_FIELDS) if k in header}
    names, cols = [], {k: [] for k in POSE_FIELDS}
    for i, row in rows:
        def cell(k: str) -> str | None:
            return row[col[k]] if k in col and col[k] < len(row) else None
        names.append((cell("image") or "").strip())
        for k in POSE_FIELDS:
            try:
                cols[k].append(_float(cell(k)))
            except ValueError:
                raise FlightError(f"{path}:{i}: {k}={cell(k)!r:.40} is not a number; expected {expected}") from None
    if not names:
        raise FlightError(f"{path}: a header but no rows; expected one row per frame under {TELEMETRY_COLUMNS}")
    return names, {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}


def _state_to_pose(states: list[dict[str, float]]) -> dict[str, np.ndarray]:
    def col(key: str, scale: float = 1.0) -> np.ndarray:
        return np.array([s.get(key, math.nan) * scale for s in states], dtype=np.float64)

    return {
        "time_s": col("time"),
        "height_m": col("h", 0.01),
        "pitch_deg": col("pitch"),
        "roll_deg": col("roll"),
        "yaw_deg": col("yaw"),
        "tof_cm": col("tof"),
    }


def read_tello_frames(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    """The Tello frame log (``myfile.txt``): the image of each line and the pose columns (heights
    logged in cm, returned in metres; pitch: the airframe's)."""
    try:
        frames = read_tello_log(path)
    except TelloLogError as e:
        raise FlightError(str(e)) from None
    return [f.image for f in frames], _state_to_pose([f.state for f in frames])


def read_raw_state_log(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``<time_s><sep><state string>`` lines (sep: comma, tab or space), or CSV ``time_s,state``."""
    times, states = [], []
    expected = "lines '<time_s>,pitch:1;roll:0;...;h:120;'"
    text = read_text(path, expected=expected, error=FlightError)
    for i, line in enumerate(io.StringIO(text, newline=None), start=1):
        line = line.strip()
        if not line or line.lower().startswith("time_s"):
            continue
        m = re.match(r"^([-+0-9.eE]+)\s*[,\t ]\s*(.+)$", line)
        if not m:
            raise FlightError(f"{path}:{i}: expected '<time_s>,pitch:1;roll:0;...;h:120;', got {line[:80]!r}")
        try:
            t = float(m.group(1))
        except ValueError:
            raise FlightError(f"{path}:{i}: time_s {m.group(1)[:40]!r} is not a number; expected {expected}") from None
        try:
            states.append(parse_raw_state(m.group(2), f"{path}:{i}"))
        except TelloLogError as e:
            raise FlightError(str(e)) from None
        times.append(t)
    if not states:
        raise FlightError(f"{path}: no state lines")
    pose = _state_to_pose(states)
    pose["time_s"] = np.asarray(times, dtype=np.float64)
    return pose["time_s"], pose


def sync_states(state_times: np.ndarray, states: dict[str, np.ndarray], frame_times: np.ndarray) -> dict[str, np.ndarray]:
    """Telemetry sampled at ``state_times`` -> values at ``frame_times`` (linear interpolation;
    frames outside the logged span take the nearest reading). NaN readings are ignored."""
    st = np.asarray(state_times, dtype=np.float64)
    order = np.argsort(st, kind="stable")
    st = st[order]
    ft = np.asarray(frame_times, dtype=np.float64)
    out = {}
    for k, v in states.items():
        v = np.asarray(v, dtype=np.float64)[order]
        ok = np.isfinite(v) & np.isfinite(st)
        out[k] = np.interp(ft, st[ok], v[ok]) if ok.any() else np.full(len(ft), np.nan)
    out["time_s"] = ft.copy()
    return out


def read_frame_times(path: Path) -> dict[str, float]:
    """``image,time_s`` rows: each frame's timestamp, in the file's order."""
    expected = "a CSV with header image,time_s"
    rows = _csv_rows(path, read_text(path, expected=expected, error=FlightError), expected)
    first = next(rows, None)
    header = [h.strip() for h in first[1]] if first else []
    if "image" not in header or "time_s" not in header:
        raise FlightError(f"{path}: header {header[:12]}; expected {expected}")
    ci, ct = header.index("image"), header.index("time_s")
    names, cols = [], []
    for i, row in rows:
        value = row[ct] if ct < len(row) else None
        try:
            cols.append(float(value))
        except (TypeError, ValueError):
            raise FlightError(f"{path}:{i}: time_s={value!r:.40} is not a number; expected {expected}") from None
        names.append(row[ci].strip() if ci < len(row) else "")
    return dict(zip(names, cols))


_XMP_ATTR = re.compile(rb"drone-dji:(\w+)\s*=\s*\"([^\"]*)\"")
_XMP_ELEM = re.compile(rb"<drone-dji:(\w+)>\s*([^<]*?)\s*</drone-dji:\1>")


def parse_dji_xmp(data: bytes) -> dict[str, float]:
    """``drone-dji:*`` numeric tags of a DJI photo's XMP block (attribute or element form;
    values like ``"+12.30"``). Non-numeric tags are left out."""
    out: dict[str, float] = {}
    for m in list(_XMP_ATTR.finditer(data)) + list(_XMP_ELEM.finditer(data)):
        try:
            out.setdefault(m.group(1).decode("ascii", "replace"), float(m.group(2).decode("ascii", "replace")))
        except ValueError:
            continue
    return out


def read_dji(image_dir: Path, names: list[str]) -> tuple[list[str], dict[str, np.ndarray], dict[str, float]]:
    """The frames among ``names`` whose XMP tags hold a height, their pose columns (the gimbal's
    attitude), and the camera values the tags give (``fx``/``fy``, ``cx``/``cy``), with ``gps``:
    the median (latitude, longitude) of the frames' fixes when they have one."""
    rows, kept, cam, fixes = [], [], {}, []
    for n in names:
        with (image_dir / n).open("rb") as f:
            tags = parse_dji_xmp(f.read(1 << 20))  # XMP sits in the first APP segments
        if "RelativeAltitude" not in tags:
            continue
        kept.append(n)
        rows.append(tags)
        lat, lon = tags.get("GpsLatitude"), tags.get("GpsLongitude", tags.get("GpsLongtitude"))  # both spellings DJI writes
        if lat is not None and lon is not None and (lat, lon) != (0.0, 0.0) and abs(lat) <= 90 and abs(lon) <= 180:
            fixes.append((lat, lon))
        if "CalibratedFocalLength" in tags and "fx" not in cam:
            cam["fx"] = cam["fy"] = tags["CalibratedFocalLength"]
            if "CalibratedOpticalCenterX" in tags and "CalibratedOpticalCenterY" in tags:
                cam["cx"], cam["cy"] = tags["CalibratedOpticalCenterX"], tags["CalibratedOpticalCenterY"]

    def col(key: str) -> np.ndarray:
        return np.array([r.get(key, math.nan) for r in rows], dtype=np.float64)

    pose = {
        "time_s": np.full(len(rows), np.nan),
        "height_m": col("RelativeAltitude"),
        "pitch_deg": col("GimbalPitchDegree"),
        "roll_deg": col("GimbalRollDegree"),
        "yaw_deg": col("GimbalYawDegree"),
        "tof_cm": np.full(len(rows), np.nan),
    }
    if fixes:  # the median fix: the building's place (a fix of 0, 0 is a receiver without one)
        cam["gps"] = tuple(float(v) for v in np.median(np.array(fixes), axis=0))
    return kept, pose, cam


_RAW_STATE_START = re.compile(r"^\s*(?:time_s\b|[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?\s*[,\t ])", re.IGNORECASE)


def telemetry_kind(path: Path) -> str:
    """From the first non-empty line (of the first 64 KB only: /dev/zero has no line end): the
    Tello log, raw state lines (a timestamp or a ``time_s`` header first), else a telemetry CSV,
    whose reader names a header that is not one."""
    with path.open("rb") as f:
        head = f.read(64 * 1024).decode("utf-8", errors="replace").lstrip("\ufeff")  # the parsers decode strictly
    first = next((ln for ln in head.splitlines() if ln.strip()), "")
    if first.lstrip().startswith("ImgName:"):
        return "tello_log"
    if "image" in [h.strip() for h in first.strip().split(",")]:
        return "telemetry_csv"
    if _RAW_STATE_START.match(first) or (":" in first and ";" in first):
        return "raw_state"
    return "telemetry_csv"
