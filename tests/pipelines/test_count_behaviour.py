"""count.py's behaviour a user would notice: post-processing adds the windows the detector
missed, and flight frames are handled as RGB (detector input, panorama colours).

The detector here is a stand-in that knows a small synthetic flight's true windows and reports
only every other one of each frame (by x); template matching along the storey must find the rest.
It recognises each frame by its pixels, decoded independently of windowcount, so it can also tell
whether it was handed the frame in RGB or in BGR order."""
from __future__ import annotations

import hashlib
import json
import shutil
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from windowcount.flights.flight import load_frame, read_flight
from windowcount.flights.tello_log import format_log_line
from windowcount.pipelines.counting_pipeline import build_count_report, run_count
from windowcount.pipelines.ground_truth_boxes import ground_truth_detections
from windowcount.structures import Detections

from tests.helpers.count_flights import count_cfg, write_small_flight

TARGET = "tests.pipelines.test_count_behaviour.EveryOtherWindow"


def _digest(img: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(img).tobytes()).hexdigest()


class EveryOtherWindow:
    """``detector._target_``: built from a JSON "checkpoint" naming the flight folder."""

    orders: list[str] = []  # "rgb" / "bgr" / "other": how each frame was handed over

    def __init__(self, path: str) -> None:
        flight = Path(json.loads(Path(path).read_text())["flight"])
        gt = ground_truth_detections(flight)
        self.rgb, self.bgr = {}, {}
        for name, det in gt.items():
            bgr = cv2.imread(str(flight / "images" / name), cv2.IMREAD_COLOR)
            self.rgb[_digest(bgr[..., ::-1])] = det
            self.bgr[_digest(bgr)] = det

    def predict(self, image: np.ndarray, **kwargs) -> Detections:
        key = _digest(image)
        if key in self.rgb:
            EveryOtherWindow.orders.append("rgb")
            det = self.rgb[key]
        elif key in self.bgr:
            EveryOtherWindow.orders.append("bgr")
            det = self.bgr[key]
        else:
            EveryOtherWindow.orders.append("other")
            return Detections()
        b = det.boxes[np.argsort(det.boxes[:, 0])][::2]
        return Detections.from_boxes(b, np.full(len(b), 0.9), source="model")


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    return write_small_flight(tmp_path_factory.mktemp("behaviour"))


def _ckpt(tmp_path: Path, flight: Path) -> Path:
    p = tmp_path / "detector.json"
    p.write_text(json.dumps({"flight": str(flight)}))
    return p


def _count(flight: Path, tmp_path: Path, out: str, build: bool = False, **over):
    cfg = count_cfg(sequence=flight, ckpt=_ckpt(tmp_path, flight), output_dir=tmp_path / out,
                    **{"detector._target_": TARGET, "mapping.border_px": 0.0, "detections_sheet.enabled": False,
                       "panorama.enabled": False, **over})
    EveryOtherWindow.orders = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_count_report(cfg) if build else run_count(cfg)


def test_template_matching_adds_the_windows_the_detector_missed(flight: Path, tmp_path: Path) -> None:
    truth = json.loads((flight / "truth.json").read_text())
    assert truth["windows"] >= 4  # every other window dropped leaves something to recover

    off = _count(flight, tmp_path, "off", postproc="off")
    assert off["windows"] < truth["windows"]  # the detector alone misses windows
    assert EveryOtherWindow.orders and set(EveryOtherWindow.orders) == {"rgb"}

    res = _count(flight, tmp_path, "default")  # count.py's default: postproc=default
    # every whole window is found again; a window only ever seen cut by the frame border (counted
    # by the truth when half of it was in view) that the stand-in skipped is not: template matching
    # looks for whole windows along the storey
    partial_only = [w for w in truth["window_boxes_m"] if w["counted"] and w["in_frame_fraction_max"] < 1.0]
    assert partial_only
    assert res["windows"] > off["windows"] and truth["windows"] - len(partial_only) <= res["windows"] <= truth["windows"]
    assert res["storeys"] == truth["storeys"]
    on_disk = json.loads((tmp_path / "default" / "count.json").read_text())
    assert on_disk["windows"] == res["windows"] and on_disk["provenance"]["config"]["postproc"]["enabled"] is True
    # per frame: the detector's windows kept, the missed ones added in (at least) most frames
    gained = [res["per_frame_windows"][n] - off["per_frame_windows"][n] for n in res["per_frame_windows"]]
    assert min(gained) >= 0 and sum(g > 0 for g in gained) > len(gained) // 2, gained

    # the windows added come from template matching (source "template"), the model's are kept
    report = _count(flight, tmp_path, "report", build=True)
    sources = np.concatenate([d.sources for d in report.detections.values()])
    n_model = sum(off["per_frame_windows"].values())
    assert int((sources == "model").sum()) == n_model
    assert int((sources == "template").sum()) == sum(gained) > 0
    assert set(sources.tolist()) == {"model", "template"}


def _red_marked(flight: Path, dst: Path) -> Path:
    """A copy of ``flight`` with a pure red square (written from a BGR array) on every frame."""
    shutil.copytree(flight, dst)
    for p in sorted((dst / "images").glob("*.png")):
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
        bgr[10:40, 100:140] = (0, 0, 255)  # red, in OpenCV's BGR order
        cv2.imwrite(str(p), bgr)
    return dst


def test_count_hands_rgb_frames_to_the_detector_and_the_panorama(flight: Path, tmp_path: Path) -> None:
    fl = _red_marked(flight, tmp_path / "red")
    f = read_flight(fl)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        img = load_frame(f, 0)
    assert img[25, 120].tolist() == [255, 0, 0]  # RGB: red first
    assert np.abs(img[..., 0].astype(int) - img[..., 2].astype(int)).max() > 60  # a coloured frame: order matters

    res = _count(fl, tmp_path, "o", postproc="off", **{"panorama.enabled": True})
    assert EveryOtherWindow.orders == ["rgb"] * res["frames"]
    pano = cv2.imread(str(tmp_path / "o" / "panorama.png"), cv2.IMREAD_COLOR).astype(int)  # BGR from disk
    b, g, r = pano[..., 0], pano[..., 1], pano[..., 2]
    red = (r > 200) & (g < 60) & (b < 60)
    blue = (b > 200) & (g < 60) & (r < 60)
    assert red.sum() > 100 and blue.sum() == 0, (int(red.sum()), int(blue.sum()))


def _one_frame_flight(root: Path, suffix: str) -> Path:
    """A Tello-style flight folder of two frames: left half red, right half blue."""
    img_dir = root / "images"
    img_dir.mkdir(parents=True)
    bgr = np.zeros((32, 48, 3), np.uint8)
    bgr[:, :24] = (0, 0, 255)  # red
    bgr[:, 24:] = (255, 0, 0)  # blue
    names = [f"a_000100{suffix}", f"a_000130{suffix}"]
    state = {"pitch": 1, "roll": 0, "yaw": 128, "tof": 120, "h": 100, "bat": 80, "baro": 600.0, "time": 10.0}
    for k, n in enumerate(names):
        assert cv2.imwrite(str(img_dir / n), bgr)
    (img_dir / "myfile.txt").write_text("\n".join(format_log_line(n, {**state, "h": 100 + 30 * k, "tof": 120 + 30 * k})
                                                  for k, n in enumerate(names)) + "\n")
    return root


@pytest.mark.parametrize("suffix", [".png", ".jpg"])
def test_load_frame_returns_rgb(tmp_path: Path, suffix: str) -> None:
    f = read_flight(_one_frame_flight(tmp_path, suffix))
    img = load_frame(f, 0)
    assert img.shape == (32, 48, 3) and img.dtype == np.uint8
    left, right = img[16, 4].astype(int), img[16, 44].astype(int)
    tol = 0 if suffix == ".png" else 12  # JPEG: near, not exact
    assert np.abs(left - [255, 0, 0]).max() <= tol, left.tolist()
    assert np.abs(right - [0, 0, 255]).max() <= tol, right.tolist()


class WeakOnEveryOther(EveryOtherWindow):
    """Every true window, every other one (by x) at a score below count's threshold (0.3 < 0.4),
    so the first pass misses them and only the fusion's re-detection finds them."""

    def predict(self, image: np.ndarray, score_threshold=None, **kwargs) -> Detections:
        key = _digest(image)
        det = self.rgb.get(key)
        if det is None:
            return Detections()
        b = det.boxes[np.argsort(det.boxes[:, 0])]
        s = np.where(np.arange(len(b)) % 2 == 0, 0.9, 0.3)
        keep = s >= (0.3 if score_threshold is None else float(score_threshold))
        return Detections.from_boxes(b[keep], s[keep], source="model")


def test_redetected_peaks_are_written_and_recounted_the_same(flight: Path, tmp_path: Path) -> None:
    over = {"detector._target_": "tests.pipelines.test_count_behaviour.WeakOnEveryOther", "postproc": "off"}
    res = _count(flight, tmp_path, "weak", **over)
    assert res["fusion"]["redetected_boxes"] > 0
    assert any(u["sources"].get("redetect") for u in res["unique_windows"])
    no_peaks = _count(flight, tmp_path, "nopeaks", peak_threshold="null", **over)
    assert sum(u["detections"] for u in res["unique_windows"]) > sum(u["detections"] for u in no_peaks["unique_windows"])
    # the run's detections.csv holds the windows and the candidates; counted again without the
    # detector it gives the same windows, storeys and support
    csv_path = tmp_path / "weak" / "detections.csv"
    rows = csv_path.read_text().splitlines()
    assert rows[0].startswith("image,x1,y1,x2,y2,score,source") and any(r.endswith(",redetect") for r in rows)
    again = _count(flight, tmp_path, "again", detections=str(csv_path))
    assert (again["windows"], again["storeys"], again["windows_per_storey"]) == (res["windows"], res["storeys"], res["windows_per_storey"])
    assert [u["visibility_support"] for u in again["unique_windows"]] == [u["visibility_support"] for u in res["unique_windows"]]
