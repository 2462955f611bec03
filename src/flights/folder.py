"""Reading a UAV flight folder along a facade: its frames, their telemetry and the camera.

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

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from windowcount.camera import TELLO_CAMERA, CameraIntrinsics
from windowcount.flights import validation
from windowcount.flights.frame_names import height_suffix, names_carry_heights
from windowcount.flights.poses import frame_poses
from windowcount.flights.record import POSE_FIELDS, Flight, FlightError
from windowcount.flights.telemetry import (
    TelemetryLog, read_dji, read_frame_times, read_raw_state_log, read_telemetry_csv, read_tello_frames, sync_states,
    telemetry_kind,
)
from windowcount.flights.warnings_log import record_warning
from windowcount.image_io import IMAGE_EXTS, image_size
from windowcount.natural_sort import natural_key
from windowcount.text_io import read_text

__all__ = ["DEFAULT_PITCH_OFFSET_DEG", "read_flight"]

DEFAULT_PITCH_OFFSET_DEG = -11.5
# record_warning, a step, read_flight: a flight's warnings name read_flight's caller
_CALLER = 4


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
    root, image_dir, files = _frames_of(path)
    seq = _read_sequence_yaml(root)
    notes: list[str] = []
    # heights in cm at the end of every name (Bakul: _00090), not frame counters (DJI_0001)
    name_heights = names_carry_heights(files)
    cam, cam_origin = _camera_of_sequence(seq, root)
    tel_path = _telemetry_path(root, image_dir, telemetry or seq.get("telemetry"))
    if tel_path is not None:
        log = _read_telemetry_file(tel_path, root, image_dir, frame_times or seq.get("frame_times"))
    else:
        log = _telemetry_of_frames(root, image_dir, files, name_heights, seq, camera, cam, cam_origin, notes)
    intr, depth, dist = _camera_and_lens(cam, cam_origin, camera, depth_m, distortion, seq, root)
    po = pitch_offset_deg if pitch_offset_deg is not None else seq.get("pitch_offset_deg", DEFAULT_PITCH_OFFSET_DEG)
    facade_size = _facade_size(seq)
    poses = frame_poses(files, log, root=root, image_dir=image_dir, missing_telemetry=missing_telemetry,
                        name_heights=name_heights, notes=notes)
    return Flight(
        root=root, image_dir=image_dir, images=poses.names, **poses.arrays, camera=intr,
        depth_m=depth, pitch_offset_deg=float(po),
        pitch_is_camera=log.pitch_is_camera, telemetry_path=log.path, telemetry_kind=log.kind,
        log_order=log.order, interpolated=poses.interpolated, facade_size_m=facade_size, warnings=notes, distortion=dist,
        gps=log.gps,
    )


# ----------------------------------------------------------------------------- the folder
def _frames_of(path: str | Path) -> tuple[Path, Path, list[str]]:
    """The flight folder, the folder of its frames, and their file names (natural order)."""
    root = Path(str(path)).expanduser()
    if not root.is_dir():
        raise FlightError(f"flight folder {str(root)!r} does not exist (sequence=DIR)")
    image_dir = _find_image_dir(root)
    files = _list_images(image_dir)
    if not files:
        raise FlightError(f"{image_dir}: no frames (expected images {', '.join(IMAGE_EXTS)})")
    return root, image_dir, files


def _find_image_dir(root: Path) -> Path:
    sub = root / "images"
    return sub if sub.is_dir() else root


def _list_images(image_dir: Path) -> list[str]:
    return sorted((p.name for p in image_dir.iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file()), key=natural_key)


SEQUENCE_KEYS = {"camera": ("width", "height", "fx", "fy", "cx", "cy"), "distortion": None, "depth_m": None,
                 "pitch_offset_deg": None, "telemetry": None, "frame_times": None, "facade": ("width_m", "height_m")}


def _check_keys(path: Path, data: dict) -> None:
    """An unknown key of sequence.yaml (``depht_m: 3.0``) is an error naming the closest ones: a
    typo would otherwise be ignored and the flight counted with the default."""
    import difflib

    for key, value in data.items():
        if key not in SEQUENCE_KEYS:
            close = difflib.get_close_matches(str(key), list(SEQUENCE_KEYS), n=2, cutoff=0.6)
            hint = f"; did you mean {' or '.join(close)}?" if close else ""
            raise FlightError(f"{path}: unknown key {key!r}{hint} (the keys: {', '.join(SEQUENCE_KEYS)})")
        sub = SEQUENCE_KEYS[key]
        if sub and isinstance(value, dict):
            for k in value:
                if k not in sub:
                    close = difflib.get_close_matches(str(k), list(sub), n=2, cutoff=0.6)
                    hint = f"; did you mean {key}.{' or '.join(close)}?" if close else ""
                    raise FlightError(f"{path}: unknown key {key}.{k}{hint} ({key} takes {', '.join(sub)})")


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
            _check_keys(p, data)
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


def _facade_size(seq: dict) -> tuple[float, float] | None:
    facade = seq.get("facade") or {}
    return (float(facade["width_m"]), float(facade["height_m"])) if {"width_m", "height_m"} <= set(facade) else None


# ----------------------------------------------------------------------------- the telemetry source
def _telemetry_path(root: Path, image_dir: Path, name: str | Path | None) -> Path | None:
    """The telemetry file named (argument or sequence.yaml), else ``telemetry.csv``, else the
    Tello log ``myfile.txt`` (in images/ or the folder); None: the frames must say."""
    if name:
        return _resolve(root, image_dir, name)
    if (root / "telemetry.csv").is_file():
        return root / "telemetry.csv"
    if (image_dir / "myfile.txt").is_file():
        return image_dir / "myfile.txt"
    if (root / "myfile.txt").is_file():
        return root / "myfile.txt"
    return None


def _read_telemetry_file(tel_path: Path, root: Path, image_dir: Path, frame_times: str | Path | None) -> TelemetryLog:
    """The log of a telemetry file, by what its first line looks like."""
    kind = telemetry_kind(tel_path)
    if kind == "tello_log":
        log_names, pose = read_tello_frames(tel_path)
    elif kind == "telemetry_csv":
        log_names, pose = read_telemetry_csv(tel_path)
    else:
        if not frame_times:
            raise FlightError(f"{tel_path}: raw Tello state lines need frame timestamps "
                              "(frame_times=FILE, a CSV image,time_s, or frame_times: in sequence.yaml)")
        times = read_frame_times(_resolve(root, image_dir, frame_times))
        st, states = read_raw_state_log(tel_path)
        log_names = list(times)
        pose = sync_states(st, states, np.array([times[n] for n in log_names]))
    return TelemetryLog(tel_path, kind, [Path(n).name for n in log_names], pose, pitch_is_camera=kind == "telemetry_csv")


def _telemetry_of_frames(root: Path, image_dir: Path, files: list[str], name_heights: bool, seq: dict,
                         camera: dict | None, cam: dict[str, Any], cam_origin: dict[str, str],
                         notes: list[str]) -> TelemetryLog:
    """No telemetry file: the DJI XMP tags of the JPEG frames (which may give the camera too),
    else the heights in the file names (attitude level), else a FlightError listing the layouts."""
    jpgs = [n for n in files if n.lower().endswith((".jpg", ".jpeg"))]
    log_names, pose, dji_cam = read_dji(image_dir, jpgs) if jpgs else ([], {}, {})
    if log_names:
        gps = dji_cam.pop("gps", None)
        for k, v in dji_cam.items():
            if not (camera or {}).get(k):
                cam[k], cam_origin[k] = v, f"the DJI XMP tags of {image_dir}"
        h, w = image_size(image_dir / log_names[0])
        if "camera" not in seq:
            cam["width"], cam["height"] = w, h
            cam_origin["width"] = cam_origin["height"] = f"the size of {image_dir / log_names[0]}"
            if "cx" not in dji_cam:
                cam["cx"] = cam["cy"] = None
        return TelemetryLog(None, "dji_xmp", [Path(n).name for n in log_names], pose, pitch_is_camera=True, gps=gps)
    if name_heights:
        pose = {k: np.full(len(files), np.nan) for k in POSE_FIELDS}
        pose["height_m"] = np.array([height_suffix(n) / 100.0 for n in files])
        pose["pitch_deg"] = np.zeros(len(files))
        record_warning(notes, f"{root}: no telemetry (telemetry.csv, images/myfile.txt, DJI XMP); heights taken "
                              "from the file-name suffixes (cm), attitude assumed level", stacklevel=_CALLER)
        return TelemetryLog(None, "file_names", [Path(n).name for n in files], pose, pitch_is_camera=False)
    why = ("their names end in frame numbers, not heights" if all(height_suffix(n) is not None for n in files)
           else "their names carry no height suffix")
    raise FlightError(f"{root}: no height source for its {len(files)} frames ({why}, e.g. {files[0]!r}); "
                      "expected one of: DIR/telemetry.csv (image,time_s,height_m,pitch_deg,roll_deg,yaw_deg"
                      "[,tof_cm]), DIR/images/myfile.txt (the Tello log), telemetry: FILE in DIR/sequence.yaml, "
                      "DJI XMP tags in the JPEGs, or heights in cm ending every file name (name_00090.png). "
                      f"Photos without heights cannot be counted as a flight: `windowcount predict {root}` finds "
                      "their windows")


# ----------------------------------------------------------------------------- the camera
def _camera_of_sequence(seq: dict, root: Path) -> tuple[dict[str, Any], dict[str, str]]:
    """The camera's values so far (the Tello defaults, then sequence.yaml's) and where each came
    from, for the camera check to name."""
    cam = asdict(TELLO_CAMERA)  # the fields as they are (cx/cy None: the centre of the final size)
    cam_origin = {k: "the default camera (Tello 960x720, f = 920 px)" for k in cam}
    cam.update({k: v for k, v in (seq.get("camera") or {}).items()})
    cam_origin.update({k: f"sequence.yaml in {root}" for k in (seq.get("camera") or {})})
    return cam, cam_origin


def _camera_and_lens(cam: dict[str, Any], cam_origin: dict[str, str], camera: dict | None, depth_m: float | None,
                     distortion: dict | list | None, seq: dict, root: Path) -> tuple[CameraIntrinsics, float | None, np.ndarray | None]:
    """The intrinsics (the camera= argument over the values so far), the facade depth and the lens
    distortion, checked: fx = 0 or depth -1 would give W 0 silently, so stop here, naming where
    the value came from."""
    if camera:
        cam.update({k: v for k, v in camera.items() if v is not None})
        cam_origin.update({k: f"the camera.{k}= argument" for k, v in camera.items() if v is not None})
    d, d_origin = (depth_m, "the depth_m= argument") if depth_m is not None else (seq.get("depth_m"), f"sequence.yaml in {root}")
    try:
        validation.check_camera(cam, cam_origin)
        kinds = {"width": int, "height": int, "fx": float, "fy": float, "cx": float, "cy": float}  # a YAML "920" too
        intr = CameraIntrinsics.from_dict({k: v if v is None or k not in kinds else kinds[k](float(v)) for k, v in cam.items()})
        d = None if d in (None, "auto") else validation.check_depth(d, d_origin)
        dist = validation.check_distortion(*((distortion, "the distortion= argument") if distortion is not None
                                             else (seq.get("distortion"), f"sequence.yaml in {root}")))
    except ValueError as e:
        raise FlightError(str(e)) from None
    return intr, None if d is None else float(d), dist
