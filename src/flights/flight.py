"""Reading a UAV flight along a facade: frames, their telemetry, the camera, and given detections.

A flight folder holds the frames in ``images/`` (or directly in the folder) and one telemetry
source, looked up in this order:

1. the ``telemetry=`` argument, else ``telemetry:`` in ``sequence.yaml``;
2. ``telemetry.csv``: ``image,time_s,height_m,pitch_deg,roll_deg,yaw_deg[,tof_cm]`` (pitch is the
   camera's pitch);
3. ``images/myfile.txt``: the Tello frame log of the Bakul flights (airframe attitude; the
   camera sits at ``pitch_offset_deg`` relative to the airframe);
4. DJI XMP tags inside the JPEG frames (``drone-dji:RelativeAltitude``, ``GimbalPitchDegree``, ...).

A telemetry file of raw Tello SDK state strings with timestamps (``<time_s>,pitch:1;...;h:120;``
per line, or a CSV with ``time_s,state``) is synchronised to frame timestamps (``frame_times``:
a CSV ``image,time_s``) by linear interpolation.

``sequence.yaml`` (optional): ``camera: {width, height, fx, fy, cx, cy}``, ``distortion: {k1, k2,
p1, p2, k3}`` (OpenCV's lens coefficients, or a list of 4 or 5), ``depth_m``,
``pitch_offset_deg``, ``telemetry``, ``frame_times``, ``facade: {width_m, height_m}``.

Frames are ordered by the numeric height suffix of their file name (``_00090`` < ``_000100``),
then by time. Bad input never passes silently: a frame without telemetry is interpolated (or
skipped) with a warning naming it, out-of-range readings (``tof`` 6553, NaN, impossible angles)
become NaN and are interpolated with a warning, duplicated log lines keep their first entry, a
flight without frames raises :class:`FlightError`.
"""
from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from windowcount.image_io import IMAGE_EXTS, decode_rgb, image_size
from windowcount.natural_sort import natural_key
from windowcount.text_io import read_text
from windowcount.flights import validation
from windowcount.flights.warnings_log import FlightWarning, record_warning
from windowcount.flights.tello_log import TOF_OUT_OF_RANGE_CM, TelloLogError, parse_raw_state, read_tello_log
from windowcount.camera import TELLO_CAMERA, CameraIntrinsics
from windowcount.structures import Detections
from windowcount.detections_csv import (
    DetectionsCSVError, check_for_frames, is_legacy, parse_legacy, parse_plain, read_lines, to_detections,
)

__all__ = [
    "Flight",
    "FlightError",
    "FlightWarning",
    "read_flight",
    "read_detections",
    "load_frame",
    "read_frame",
    "parse_dji_xmp",
    "height_suffix",
    "sync_states",
]

DEFAULT_PITCH_OFFSET_DEG = -11.5
# readings outside these ranges are sensor garbage (NaN), not poses
VALID_RANGES = {"height_m": (-50.0, 2000.0), "pitch_deg": (-90.0, 90.0), "roll_deg": (-90.0, 90.0), "yaw_deg": (-360.0, 360.0)}
POSE_FIELDS = ("time_s", "height_m", "pitch_deg", "roll_deg", "yaw_deg", "tof_cm")
# a height suffix is a number of its own at the end of the stem (``_00090``), not the end of a word (``IMG_A1``)
_SUFFIX = re.compile(r"(?:^|[_\-. ])(\d+)$")


class FlightError(ValueError):
    pass


@dataclass
class Flight:
    """One flight: frames in flight order and their poses as (F,) arrays.

    ``pitch_is_camera``: the logged pitch is the camera's (telemetry.csv, DJI gimbal) rather than
    the airframe's (Tello log; camera pitch = airframe pitch + ``pitch_offset_deg``).
    ``log_order``: image names in the order of the telemetry file's lines (the legacy detection
    CSVs are aligned to it). ``interpolated``: frames whose pose was (partly) interpolated.
    ``distortion``: the lens's OpenCV coefficients ``k1, k2, p1, p2, k3`` (5,), None for a
    pinhole lens (none given, or all zero); the frames and any boxes read from them are as the
    lens saw them (``windowcount.camera.undistort_boxes``).
    """

    root: Path
    image_dir: Path
    images: list[str]
    time_s: np.ndarray
    height_m: np.ndarray
    pitch_deg: np.ndarray
    roll_deg: np.ndarray
    yaw_deg: np.ndarray
    tof_cm: np.ndarray
    camera: CameraIntrinsics
    depth_m: float | None
    pitch_offset_deg: float
    pitch_is_camera: bool
    telemetry_path: Path | None
    telemetry_kind: str
    log_order: list[str]
    interpolated: np.ndarray
    facade_size_m: tuple[float, float] | None = None
    warnings: list[str] = field(default_factory=list)
    distortion: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.images)

    def paths(self) -> list[Path]:
        return [self.image_dir / n for n in self.images]

    def select(self, keep: np.ndarray) -> "Flight":
        """A flight of the frames in ``keep`` (bool mask or indices), same order."""
        idx = np.arange(len(self))[keep]
        arr = {k: getattr(self, k)[idx] for k in (*POSE_FIELDS, "interpolated")}
        return Flight(
            self.root, self.image_dir, [self.images[i] for i in idx], **arr,
            camera=self.camera, depth_m=self.depth_m, pitch_offset_deg=self.pitch_offset_deg,
            pitch_is_camera=self.pitch_is_camera, telemetry_path=self.telemetry_path,
            telemetry_kind=self.telemetry_kind, log_order=self.log_order,
            facade_size_m=self.facade_size_m, warnings=list(self.warnings), distortion=self.distortion,
        )


def height_suffix(name: str) -> int | None:
    """The numeric suffix of a file stem (``bakul3_002_00090.png`` -> 90), None without one
    (``IMG_A1.jpg``: the digit ends a word, it is no height)."""
    m = _SUFFIX.search(Path(name).stem)
    return int(m.group(1)) if m else None


# ----------------------------------------------------------------------------- telemetry parsers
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


def _read_telemetry_csv(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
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


def _read_myfile(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    try:
        frames = read_tello_log(path)
    except TelloLogError as e:
        raise FlightError(str(e)) from None
    return [f.image for f in frames], _state_to_pose([f.state for f in frames])


def _read_raw_state_log(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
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


def _read_frame_times(path: Path) -> dict[str, float]:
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


def _read_dji(image_dir: Path, names: list[str]) -> tuple[list[str], dict[str, np.ndarray], dict[str, float]]:
    rows, kept, cam = [], [], {}
    for n in names:
        with (image_dir / n).open("rb") as f:
            tags = parse_dji_xmp(f.read(1 << 20))  # XMP sits in the first APP segments
        if "RelativeAltitude" not in tags:
            continue
        kept.append(n)
        rows.append(tags)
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
    return kept, pose, cam


# ----------------------------------------------------------------------------- the flight
def _find_image_dir(root: Path) -> Path:
    sub = root / "images"
    return sub if sub.is_dir() else root


def _list_images(image_dir: Path) -> list[str]:
    return sorted((p.name for p in image_dir.iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file()), key=natural_key)


def _read_sequence_yaml(root: Path) -> dict:
    for p in (root / "sequence.yaml", root / "images" / "sequence.yaml"):
        if p.is_file():
            expected = "a mapping with camera, depth_m, pitch_offset_deg, telemetry"
            text = read_text(p, expected=expected, error=FlightError)
            try:
                data = yaml.safe_load(text) or {}  # safe_load: a !!python/... tag is refused, never run
            except yaml.MarkedYAMLError as e:  # syntax errors, and tags safe_load will not construct
                mark = e.problem_mark or e.context_mark
                where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
                raise FlightError(f"{p}: invalid YAML{where}: {e.problem or e.context}; expected {expected} "
                                  "(plain YAML, no !!python tags)") from None
            except yaml.YAMLError as e:
                raise FlightError(f"{p}: invalid YAML ({e}); expected {expected}") from None
            except RecursionError:
                raise FlightError(f"{p}: YAML nested too deeply; expected {expected}") from None
            if not isinstance(data, dict):
                raise FlightError(f"{p}: expected a mapping with camera, depth_m, pitch_offset_deg, telemetry")
            return data
    return {}


def _resolve(root: Path, image_dir: Path, name: str | Path) -> Path:
    p = Path(name)
    if p.is_absolute():
        return p
    for base in (root, image_dir):
        if (base / p).is_file():
            return base / p
    raise FileNotFoundError(f"telemetry file {str(name)!r} not found in {root} or {image_dir}")


_RAW_STATE_START = re.compile(r"^\s*(?:time_s\b|[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?\s*[,\t ])", re.IGNORECASE)


def _telemetry_kind(path: Path) -> str:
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


def _fill_nan(values: np.ndarray, x: np.ndarray) -> np.ndarray:
    ok = np.isfinite(values)
    if ok.all() or not ok.any():
        return values
    out = values.copy()
    out[~ok] = np.interp(x[~ok], x[ok], values[ok])
    return out


def read_flight(
    path: str | Path,
    telemetry: str | Path | None = None,
    frame_times: str | Path | None = None,
    camera: dict | None = None,
    depth_m: float | None = None,
    pitch_offset_deg: float | None = None,
    missing_telemetry: str = "interpolate",
    distortion: dict | list | None = None,
) -> Flight:
    """Read the flight in folder ``path``. Arguments that are not None override ``sequence.yaml``,
    which overrides the Tello defaults (960x720, f = 920 px, mount pitch -11.5 degrees, no lens
    distortion)."""
    if missing_telemetry not in ("interpolate", "skip"):
        raise ValueError(f"missing_telemetry must be 'interpolate' or 'skip', got {missing_telemetry!r}")
    root = Path(str(path)).expanduser()
    if not root.is_dir():
        raise FlightError(f"flight folder {str(root)!r} does not exist (sequence=DIR)")
    image_dir = _find_image_dir(root)
    files = _list_images(image_dir)
    if not files:
        raise FlightError(f"{image_dir}: no frames (expected images {', '.join(IMAGE_EXTS)})")
    seq = _read_sequence_yaml(root)
    notes: list[str] = []
    sfx = [height_suffix(n) for n in files]
    # heights in cm at the end of every name (Bakul: _00090), not frame counters (DJI_0001)
    name_heights = all(s is not None for s in sfx) and not validation.looks_like_frame_numbers(sfx)

    cam = asdict(TELLO_CAMERA)  # the fields as they are (cx/cy None: the centre of the final size)
    cam_origin = {k: "the default camera (Tello 960x720, f = 920 px)" for k in cam}  # named by the camera check
    cam.update({k: v for k, v in (seq.get("camera") or {}).items()})
    cam_origin.update({k: f"sequence.yaml in {root}" for k in (seq.get("camera") or {})})
    tel_name = telemetry or seq.get("telemetry")
    ft_name = frame_times or seq.get("frame_times")
    if tel_name:
        tel_path = _resolve(root, image_dir, tel_name)
    elif (root / "telemetry.csv").is_file():
        tel_path = root / "telemetry.csv"
    elif (image_dir / "myfile.txt").is_file() or (root / "myfile.txt").is_file():
        tel_path = image_dir / "myfile.txt" if (image_dir / "myfile.txt").is_file() else root / "myfile.txt"
    else:
        tel_path = None

    if tel_path is not None:
        kind = _telemetry_kind(tel_path)
        if kind == "tello_log":
            log_names, pose = _read_myfile(tel_path)
        elif kind == "telemetry_csv":
            log_names, pose = _read_telemetry_csv(tel_path)
        else:
            if not ft_name:
                raise FlightError(f"{tel_path}: raw Tello state lines need frame timestamps "
                                  "(frame_times=FILE, a CSV image,time_s, or frame_times: in sequence.yaml)")
            times = _read_frame_times(_resolve(root, image_dir, ft_name))
            st, states = _read_raw_state_log(tel_path)
            log_names = list(times)
            pose = sync_states(st, states, np.array([times[n] for n in log_names]))
        pitch_is_camera = kind == "telemetry_csv"
    else:
        jpgs = [n for n in files if n.lower().endswith((".jpg", ".jpeg"))]
        log_names, pose, dji_cam = _read_dji(image_dir, jpgs) if jpgs else ([], {}, {})
        if log_names:
            kind, pitch_is_camera = "dji_xmp", True
            for k, v in dji_cam.items():
                if not (camera or {}).get(k):
                    cam[k], cam_origin[k] = v, f"the DJI XMP tags of {image_dir}"
            h, w = image_size(image_dir / log_names[0])
            if "camera" not in seq:
                cam["width"], cam["height"] = w, h
                cam_origin["width"] = cam_origin["height"] = f"the size of {image_dir / log_names[0]}"
                if "cx" not in dji_cam:
                    cam["cx"] = cam["cy"] = None
        elif name_heights:
            kind, pitch_is_camera = "file_names", False
            log_names = list(files)
            pose = {k: np.full(len(files), np.nan) for k in POSE_FIELDS}
            pose["height_m"] = np.array([height_suffix(n) / 100.0 for n in files])
            pose["pitch_deg"] = np.zeros(len(files))
            record_warning(notes, f"{root}: no telemetry (telemetry.csv, images/myfile.txt, DJI XMP); heights taken "
                                  "from the file-name suffixes (cm), attitude assumed level")
        else:
            why = ("their names end in frame numbers, not heights" if all(s is not None for s in sfx)
                   else "their names carry no height suffix")
            raise FlightError(f"{root}: no height source for its {len(files)} frames ({why}, e.g. {files[0]!r}); "
                              "expected one of: DIR/telemetry.csv (image,time_s,height_m,pitch_deg,roll_deg,yaw_deg"
                              "[,tof_cm]), DIR/images/myfile.txt (the Tello log), telemetry: FILE in DIR/sequence.yaml, "
                              "DJI XMP tags in the JPEGs, or heights in cm ending every file name (name_00090.png)")
    log_order = [Path(n).name for n in log_names]

    if camera:
        cam.update({k: v for k, v in camera.items() if v is not None})
        cam_origin.update({k: f"the camera.{k}= argument" for k, v in camera.items() if v is not None})
    d, d_origin = (depth_m, "the depth_m= argument") if depth_m is not None else (seq.get("depth_m"), f"sequence.yaml in {root}")
    try:  # fx = 0 or depth -1 would give W 0 silently: stop here, naming where the value came from
        validation.check_camera(cam, cam_origin)
        kinds = {"width": int, "height": int, "fx": float, "fy": float, "cx": float, "cy": float}  # a YAML "920" too
        intr = CameraIntrinsics.from_dict({k: v if v is None or k not in kinds else kinds[k](float(v)) for k, v in cam.items()})
        d = None if d in (None, "auto") else validation.check_depth(d, d_origin)
        dist = validation.check_distortion(*((distortion, "the distortion= argument") if distortion is not None
                                             else (seq.get("distortion"), f"sequence.yaml in {root}")))
    except ValueError as e:
        raise FlightError(str(e)) from None
    po = pitch_offset_deg if pitch_offset_deg is not None else seq.get("pitch_offset_deg", DEFAULT_PITCH_OFFSET_DEG)
    facade = seq.get("facade") or {}
    facade_size = (float(facade["width_m"]), float(facade["height_m"])) if {"width_m", "height_m"} <= set(facade) else None

    # --- join log entries to image files: first entry wins, missing files are named
    present = set(files)
    index: dict[str, int] = {}
    for i, n in enumerate(log_order):
        if n in index:
            record_warning(notes, f"{tel_path}: frame {n} logged more than once; keeping its first entry")
            continue
        if n not in present:
            record_warning(notes, f"{tel_path}: frame {n} has no image in {image_dir}; skipped")
            continue
        index[n] = i
    rows = {k: np.asarray(v, dtype=np.float64) for k, v in pose.items()}
    logged_height = rows["height_m"].copy()  # before the range check blanks readings: a whole log in cm is no garbage

    # --- range checks: garbage readings become NaN, filled below
    tof = rows["tof_cm"].copy()
    tof[(tof >= TOF_OUT_OF_RANGE_CM) | (tof < 0)] = np.nan
    rows["tof_cm"] = tof
    for k, (lo, hi) in VALID_RANGES.items():
        v = rows[k]
        bad = np.isfinite(v) & ((v < lo) | (v > hi))
        if bad.any():
            record_warning(notes, f"{tel_path}: {k} out of range [{lo}, {hi}] for frames "
                                  f"{[log_order[i] for i in np.flatnonzero(bad)][:10]}; interpolated")
            v[bad] = np.nan

    names = [n for n in files if n in index]
    missing = [n for n in files if n not in index]
    if missing:
        can_interp = missing_telemetry == "interpolate" and len(names) >= 2 and name_heights
        if can_interp:
            record_warning(notes, f"{root}: no telemetry for frames {missing}; pose interpolated from the height in the file name")
            names = list(files)
        else:
            record_warning(notes, f"{root}: no telemetry for frames {missing}; skipped")
    if not names:
        raise FlightError(f"{root}: no frame has telemetry ({len(files)} images, {len(log_order)} log entries)")

    arrays = {k: np.array([rows[k][index[n]] if n in index else np.nan for n in names]) for k in POSE_FIELDS}
    interpolated = np.array([n not in index for n in names])
    # frames without telemetry: height from the name, the rest interpolated over height
    for i, n in enumerate(names):
        if n not in index:
            arrays["height_m"][i] = height_suffix(n) / 100.0

    # --- flight order: numeric height suffix, then time, then name
    suffixes = [height_suffix(n) for n in names]
    t = arrays["time_s"]
    if all(s is not None for s in suffixes):
        order = sorted(range(len(names)), key=lambda i: (suffixes[i], t[i] if np.isfinite(t[i]) else math.inf, natural_key(names[i])))
    elif np.isfinite(t).all():
        order = list(np.argsort(t, kind="stable"))
    else:
        order = sorted(range(len(names)), key=lambda i: natural_key(names[i]))
    names = [names[i] for i in order]
    arrays = {k: v[order] for k, v in arrays.items()}
    interpolated = interpolated[order]

    # --- plausible heights (metres, not cm), as logged, in flight order
    h_where = str(tel_path) if tel_path is not None else f"{image_dir} ({kind} heights)"
    h_logged = np.array([logged_height[index[n]] if n in index else h for n, h in zip(names, arrays["height_m"])])
    try:
        for msg in validation.check_heights(h_logged, names, h_where):
            record_warning(notes, msg)
    except ValueError as e:
        raise FlightError(str(e)) from None

    # --- fill NaN readings from the neighbouring frames
    pos = np.arange(len(names), dtype=np.float64)
    for k in ("height_m", "pitch_deg", "roll_deg", "yaw_deg", "time_s"):
        v = arrays[k]
        nan = ~np.isfinite(v)
        if nan.any() and k != "time_s":
            repaired = [n for n, b, m in zip(names, nan, interpolated) if b and not m]
            if repaired:
                record_warning(notes, f"{tel_path}: {k} missing or invalid for frames {repaired[:10]}; interpolated")
            interpolated |= nan
        arrays[k] = _fill_nan(v, pos)  # over flight order (heights need not be monotonic)
        if k in ("pitch_deg", "roll_deg", "yaw_deg") and not np.isfinite(arrays[k]).any():
            arrays[k] = np.zeros(len(names))
    if not np.isfinite(arrays["height_m"]).all():
        raise FlightError(f"{tel_path}: no valid height in any frame")

    return Flight(
        root=root, image_dir=image_dir, images=names, **arrays, camera=intr,
        depth_m=None if d in (None, "auto") else float(d), pitch_offset_deg=float(po),
        pitch_is_camera=pitch_is_camera, telemetry_path=tel_path, telemetry_kind=kind,
        log_order=log_order, interpolated=interpolated, facade_size_m=facade_size, warnings=notes, distortion=dist,
    )


def read_frame(flight: Flight, i: int) -> tuple[np.ndarray | None, str | None]:
    """Frame ``i`` as HxWx3 uint8 RGB and None, or None and the warning naming the file and why it
    is unreadable, not emitted (a decoding thread leaves recording it to its caller)."""
    p = flight.image_dir / flight.images[i]
    try:
        return decode_rgb(p), None
    except OSError as e:  # names the file and why: over the pixel limit, truncated, undecodable
        msg = str(e) if str(p) in str(e) else f"{p}: unreadable image ({e})"
        return None, f"{msg}; frame skipped"


def load_frame(flight: Flight, i: int) -> np.ndarray | None:
    """Frame ``i`` as HxWx3 uint8 RGB, or None (with a warning naming it) when unreadable."""
    img, msg = read_frame(flight, i)
    if msg is not None:
        record_warning(flight.warnings, msg)
    return img


# ----------------------------------------------------------------------------- given detections
def read_detections(path: str | Path, flight: Flight) -> dict[str, Detections]:
    """Per-frame windows from a CSV, keyed by image name (parsed by :mod:`windowcount.detections_csv`).

    Two formats: the earlier system's (no header, one row per line of the telemetry log, groups
    of ``x1,y1,x2,y2`` padded with ``nan``), or ``image,x1,y1,x2,y2[,score[,source]]`` (one window
    per row, optional header; image paths are matched by file name). Frames the file does not
    mention have no windows; every frame of ``flight`` is a key, in flight order.

    Raises FileNotFoundError (no such file), DetectionsCSVError (text not UTF-8 or too large; an
    empty file, one without a window, or one naming none of the flight's frames: it would count
    0 windows), FlightError (a malformed row or score, naming its line; an earlier-system file
    whose row count is not the telemetry log's). Recorded in ``flight.warnings`` (and emitted as
    FlightWarning), in this order: windows of images the flight lacks (how many, an example),
    rows with non-finite boxes dropped (their lines).
    """
    path = Path(str(path)).expanduser()
    lines = read_lines(path)
    legacy = is_legacy(lines)
    try:
        parsed = parse_legacy(lines, path) if legacy else parse_plain(lines, path)
    except DetectionsCSVError as e:
        raise FlightError(str(e)) from None
    notes = check_for_frames(parsed, flight.images)
    if legacy:
        # its rows are the telemetry log's lines: another flight's file would shift every window
        if len(lines) != len(flight.log_order):
            raise FlightError(f"{path}: {len(lines)} rows but the telemetry log {flight.telemetry_path} has "
                              f"{len(flight.log_order)} frames; the earlier system's CSV has one row per log line")
        keys = [flight.log_order[i - 1] for i in parsed.line]
    else:
        keys = [Path(n).name for n in parsed.images]
    for msg in notes:
        record_warning(flight.warnings, msg)
    if parsed.non_finite_lines:
        record_warning(flight.warnings, f"{path}: {len(parsed.non_finite_lines)} rows with non-finite boxes ignored "
                                        f"(lines {parsed.non_finite_lines[:10]})")
    return to_detections(keys, parsed, flight.images)
