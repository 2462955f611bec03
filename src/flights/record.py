"""A flight as read: its frames in flight order and their poses (the :class:`Flight` record)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from windowcount.camera import CameraIntrinsics

__all__ = ["Flight", "FlightError", "POSE_FIELDS"]

# the per-frame telemetry columns every telemetry reader returns, and a Flight holds as (F,) arrays
POSE_FIELDS = ("time_s", "height_m", "pitch_deg", "roll_deg", "yaw_deg", "tof_cm")


class FlightError(ValueError):
    """A flight (its folder, telemetry, camera or given detections) that cannot be read; the
    message names the file, the line where there is one, and the form expected."""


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
    gps: tuple[float, float] | None = None  # (latitude, longitude) degrees, the median fix, when the telemetry has one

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
            facade_size_m=self.facade_size_m, warnings=list(self.warnings), distortion=self.distortion, gps=self.gps,
        )
