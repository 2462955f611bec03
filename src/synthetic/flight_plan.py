"""Trajectory and telemetry of a synthetic vertical UAV ascent along a facade.

The true camera pose of every frame (what the renderer uses, written to ``truth.json``) and the
Tello state log as the drone would have written it (whole degrees, whole cm, sensor noise).
Sign conventions are those of :mod:`windowcount.camera` and the counting issue: camera pitch
> 0 looks up; ``mount_pitch_deg`` (written as ``pitch_offset_deg``) is the camera's pitch
relative to the airframe; the Tello's logged ``pitch`` is the airframe's.

Attitude modes:
- ``gimbal``: the camera's true pitch/roll/yaw jitter (``*_jitter_deg``) and the log follows
  them: logged pitch = round(true camera pitch - mount pitch + noise), likewise roll and yaw.
- ``tello`` (as measured on the real Bakul flights): the camera sits at the mount angle with a
  small true jitter (``tello_true_jitter_deg``); the logged pitch is unrelated whole-degree noise
  in 0..4, the logged roll whole-degree noise in -1..3, the logged yaw constant while the true
  yaw to the facade normal drifts smoothly by up to ``yaw_drift_deg``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from windowcount.flights.tello_log import TOF_OUT_OF_RANGE_CM
from windowcount.camera import TELLO_CAMERA, CameraIntrinsics, CameraPose


@dataclass
class CameraConfig:
    """The rendered camera, as the generator's config spells it; the Tello's by default."""

    width: int = TELLO_CAMERA.width
    height: int = TELLO_CAMERA.height
    fx: float = TELLO_CAMERA.fx
    fy: float = TELLO_CAMERA.fy
    cx: float | None = TELLO_CAMERA.cx  # None: image centre
    cy: float | None = TELLO_CAMERA.cy

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy)


@dataclass
class TelemetryNoise:
    h_cm: float = 3.0  # std of the logged height
    tof_cm: float = 2.0
    tof_offset_cm: tuple[float, float] = (5.0, 40.0)  # sensor below the take-off reference
    tof_max_cm: float = 750.0  # above this the Tello writes 6553
    baro_m: float = 0.08
    attitude_deg: float = 0.3  # gimbal mode: noise before rounding to whole degrees
    accel_mg: float = 35.0


@dataclass
class FlightConfig:
    camera: CameraConfig = field(default_factory=CameraConfig)
    depth_m: float = 7.5  # nominal distance to the facade (written to sequence.yaml)
    depth_error: float = 0.0  # the true mean distance is depth_m * (1 + U(-e, e))
    depth_jitter_m: float = 0.1  # slow wander of the true distance within the flight
    start_height_m: tuple[float, float] = (0.8, 1.2)
    end_above_roof_m: tuple[float, float] = (-0.3, 0.5)  # last frame's height - roof height
    step_m: tuple[float, float] = (0.2, 0.5)  # climb between frames
    max_frames: int = 0  # 0: no limit (else the flight stops early)
    lateral_start: tuple[float, float] = (0.3, 0.7)  # start X as a fraction of the facade width
    lateral_drift_m: float = 0.05  # random-walk step of X per frame
    mount_pitch_deg: float = -11.5  # camera pitch relative to the airframe (Tello: looks down)
    mount_error_deg: float = 0.0  # the true mount angle differs from the written one by U(-e, e)
    attitude_mode: str = "tello"  # tello | gimbal
    pitch_jitter_deg: float = 3.0  # gimbal mode: true camera pitch jitter (uniform +-)
    roll_jitter_deg: float = 1.0
    yaw_jitter_deg: float = 2.0
    tello_true_jitter_deg: float = 0.3  # tello mode: std of the real pitch/roll jitter
    yaw_drift_deg: tuple[float, float] = (1.0, 8.0)  # tello mode: max true yaw drift in a flight
    logged_pitch_probs: tuple[float, ...] = (0.25, 0.3, 0.25, 0.15, 0.05)  # P(logged pitch = 0..4)
    seconds_per_frame: tuple[float, float] = (4.0, 12.0)
    noise: TelemetryNoise = field(default_factory=TelemetryNoise)


@dataclass
class FlightPlan:
    poses: list[CameraPose]
    states: list[dict[str, float]]  # Tello state per frame, in the SDK's key order
    heading_deg: int  # compass heading of the facade normal (logged yaw when looking at it)
    depth_true_m: float  # the flight's true mean distance
    mount_true_deg: float
    frame_seeds: list[int]


def plan_flight(roof_m: float, width_m: float, cfg: FlightConfig, rng: np.random.Generator) -> FlightPlan:
    """True poses and logged telemetry for a climb from ~1 m to the roof."""
    if cfg.attitude_mode not in ("tello", "gimbal"):
        raise ValueError(f"flight.attitude_mode must be tello or gimbal, got {cfg.attitude_mode!r}")
    h0 = float(rng.uniform(*cfg.start_height_m))
    h_end = max(h0 + 0.5, roof_m + float(rng.uniform(*cfg.end_above_roof_m)))
    heights = [h0]
    while heights[-1] < h_end:
        heights.append(heights[-1] + float(rng.uniform(*cfg.step_m)))
        if cfg.max_frames and len(heights) >= cfg.max_frames:
            break
    hs = np.array(heights)
    n = len(hs)
    depth_true = cfg.depth_m * (1.0 + float(rng.uniform(-cfg.depth_error, cfg.depth_error)))
    mount_true = cfg.mount_pitch_deg + float(rng.uniform(-cfg.mount_error_deg, cfg.mount_error_deg))

    def smooth_walk(step: float) -> np.ndarray:
        return np.cumsum(rng.normal(0.0, step, n))

    xs = width_m * float(rng.uniform(*cfg.lateral_start)) + smooth_walk(cfg.lateral_drift_m)
    ds = depth_true + np.clip(smooth_walk(cfg.depth_jitter_m * 0.3), -2 * cfg.depth_jitter_m, 2 * cfg.depth_jitter_m)
    heading = int(rng.integers(0, 360))
    noise = cfg.noise
    if cfg.attitude_mode == "gimbal":
        pitch = mount_true + rng.uniform(-cfg.pitch_jitter_deg, cfg.pitch_jitter_deg, n)
        roll = rng.uniform(-cfg.roll_jitter_deg, cfg.roll_jitter_deg, n)
        yaw = rng.uniform(-cfg.yaw_jitter_deg, cfg.yaw_jitter_deg, n)
        log_pitch = np.round(pitch - cfg.mount_pitch_deg + rng.normal(0, noise.attitude_deg, n))
        log_roll = np.round(roll + rng.normal(0, noise.attitude_deg, n))
        log_yaw = np.round(heading + yaw + rng.normal(0, noise.attitude_deg, n))
    else:
        j = cfg.tello_true_jitter_deg
        pitch = mount_true + rng.normal(0, j, n)
        roll = rng.normal(0, j, n)
        drift_max = float(rng.uniform(*cfg.yaw_drift_deg)) * (1 if rng.random() < 0.5 else -1)
        walk = np.cumsum(np.abs(rng.normal(0, 1.0, n)))
        yaw = drift_max * walk / walk[-1] + rng.normal(0, j, n)
        probs = np.asarray(cfg.logged_pitch_probs, np.float64)
        log_pitch = rng.choice(len(probs), size=n, p=probs / probs.sum()).astype(np.float64)
        log_roll = rng.choice(np.arange(-1, 4), size=n, p=[0.1, 0.3, 0.35, 0.15, 0.1]).astype(np.float64)
        log_yaw = np.full(n, float(heading))
    log_yaw = np.mod(log_yaw + 180.0, 360.0) - 180.0  # the SDK reports yaw in -180..180

    h_log = np.round(hs * 100 + rng.normal(0, noise.h_cm, n))
    tof_off = float(rng.uniform(*noise.tof_offset_cm))
    tof = np.round(hs * 100 + tof_off + rng.normal(0, noise.tof_cm, n))
    tof = np.where(tof > noise.tof_max_cm, TOF_OUT_OF_RANGE_CM, tof)
    baro0 = float(rng.uniform(300.0, 700.0))
    baro = np.round(baro0 + hs + rng.normal(0, noise.baro_m, n), 2)
    t = np.round(float(rng.uniform(10, 200)) + np.cumsum(rng.uniform(*cfg.seconds_per_frame, n)))
    bat = np.round(float(rng.uniform(60, 100)) - (t - t[0]) / float(rng.uniform(5, 9)))
    templ = float(rng.integers(70, 88))
    states = []
    for k in range(n):
        states.append({
            "pitch": float(log_pitch[k]), "roll": float(log_roll[k]), "yaw": float(log_yaw[k]),
            "vgx": 0.0, "vgy": 0.0, "vgz": float(rng.choice([0, 0, 0, -1])),
            "templ": templ, "temph": templ + 2, "tof": float(tof[k]), "h": float(h_log[k]),
            "bat": float(max(bat[k], 5)), "baro": float(baro[k]), "time": float(t[k]),
            "agx": float(np.round(rng.normal(20, noise.accel_mg))), "agy": float(np.round(rng.normal(-30, noise.accel_mg))),
            "agz": float(np.round(rng.normal(-990, noise.accel_mg))),
        })
    poses = [CameraPose(float(xs[k]), float(hs[k]), float(ds[k]), float(pitch[k]), float(roll[k]), float(yaw[k]))
             for k in range(n)]
    seeds = [int(s) for s in rng.integers(0, 2**63, n)]
    return FlightPlan(poses, states, heading, depth_true, mount_true, seeds)


def telemetry_row(image: str, state: dict[str, float], mount_pitch_deg: float, heading_deg: float) -> dict:
    """The generic ``telemetry.csv`` row of one logged state: the camera's pitch (logged
    airframe pitch + mount pitch), yaw relative to the facade normal, height in metres."""
    yaw = (state["yaw"] - heading_deg + 180.0) % 360.0 - 180.0
    return {
        "image": image,
        "time_s": int(state["time"]),
        "height_m": round(state["h"] / 100.0, 2),
        "pitch_deg": round(state["pitch"] + mount_pitch_deg, 3),
        "roll_deg": round(state["roll"], 3),
        "yaw_deg": round(yaw, 3),
        "tof_cm": int(state["tof"]),
    }
