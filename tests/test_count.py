"""count.py end to end: a small synthetic flight with its ground-truth boxes, a real Bakul flight
with the earlier system's CSV, and the errors a user can hit."""
import csv
import json
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from windowcount.config import CONFIG_DIR
from windowcount.pipelines.counting_pipeline import run_count

from tests.helpers.count_flights import count_cfg, write_small_flight

KEYS = {"windows", "storeys", "windows_per_storey", "window_to_facade_ratio", "top_window_height_m", "frames", "unique_windows"}


_cfg = count_cfg


@pytest.fixture(scope="module")
def small_flight(tmp_path_factory):
    return write_small_flight(tmp_path_factory.mktemp("flight"))


def _gt_csv(flight_dir: Path, out: Path) -> Path:
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    return gt_detections_csv(flight_dir, out)


def test_count_synthetic_flight_with_true_boxes(small_flight, tmp_path):
    det = _gt_csv(small_flight, tmp_path / "gt.csv")
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_count(_cfg(sequence=small_flight, detections=det, output_dir=out, **{"mapping.border_px": 0.0}))
    res = json.loads((out / "count.json").read_text())
    truth = json.loads((small_flight / "truth.json").read_text())
    assert KEYS <= set(res)
    assert (res["windows"], res["storeys"]) == (truth["windows"], truth["storeys"])
    assert res["windows_per_storey"] == truth["windows_per_storey"]
    assert res["frames"] == len(truth["poses"]) and len(res["unique_windows"]) == res["windows"]
    assert res["depth_source"] == "sequence.yaml" and res["depth_m"] == 7.5
    assert res["schema_version"] >= 1 and res["provenance"]["model"] is None  # boxes given: no model
    assert res["provenance"]["config"]["detections"] == str(det)
    assert abs(res["top_window_height_m"] - truth["top_window_height_m"]) < 0.5
    pano = cv2.imread(str(out / "panorama.png"))
    assert pano is not None and pano.shape[0] > 50
    rows = list(csv.DictReader((out / "unique_windows.csv").open()))
    assert len(rows) == res["windows"] and {"storey", "x_left_m", "y_top_m", "frames"} <= set(rows[0])
    assert not list(out.glob("*.tmp"))  # atomic writes leave no temp files


def test_depth_auto_and_paper_method(small_flight, tmp_path):
    det = _gt_csv(small_flight, tmp_path / "gt.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_count(_cfg(sequence=small_flight, detections=det, output_dir=tmp_path / "a", depth_m="auto",
                             mapping="paper", **{"panorama.enabled": False}))
    truth = json.loads((small_flight / "truth.json").read_text())
    assert res["method"] == "paper" and res["pitch_source"] == "telemetry"
    assert res["depth_source"] == "auto" and abs(res["depth_m"] - truth["depth_m_true_mean"]) < 1.0
    assert res["storeys"] == truth["storeys"]


def test_no_model_and_no_detections_is_a_clear_error(small_flight, tmp_path):
    with pytest.raises(SystemExit, match="no detector model|detector could not be loaded"):
        run_count(_cfg(sequence=small_flight, output_dir=tmp_path, **{"paths.checkpoint_dir": str(tmp_path / "none")}))


def test_unreadable_frame_is_skipped_and_named(small_flight, tmp_path):
    import shutil

    fl = tmp_path / "fl"
    shutil.copytree(small_flight, fl)
    bad = sorted((fl / "images").glob("*.png"))[3]
    bad.write_bytes(b"broken")
    det = _gt_csv(fl, tmp_path / "gt.csv")
    with pytest.warns(UserWarning, match=bad.name):
        res = run_count(_cfg(sequence=fl, detections=det, output_dir=tmp_path / "o", **{"panorama.enabled": False}))
    assert res["frames_skipped"] == [bad.name] and res["frames"] == len(list((fl / "images").glob("*.png"))) - 1


def test_a_checkpoint_without_a_usable_detector_is_a_clear_error(small_flight, tmp_path):
    ck = tmp_path / "model.ckpt"
    ck.write_bytes(b"x")
    with pytest.raises(SystemExit, match="detector could not be loaded|no detector"):
        run_count(_cfg(sequence=small_flight, ckpt=ck, output_dir=tmp_path / "o"))


class FakeDetector:
    """Stands in for WindowDetector: two fixed windows per frame."""

    calls = 0

    def __init__(self, path):
        self.path = path

    def predict(self, image):
        from windowcount.structures import Detections

        FakeDetector.calls += 1
        h, w = image.shape[:2]
        return Detections.from_boxes(np.array([[w * 0.2, h * 0.3, w * 0.35, h * 0.5], [w * 0.6, h * 0.3, w * 0.75, h * 0.5]]),
                                     np.array([0.9, 0.3]), source="model")


def test_detector_path_with_postprocessing(small_flight, tmp_path):
    ck = tmp_path / "model.safetensors"
    ck.write_bytes(b"x")
    FakeDetector.calls = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_count(_cfg(sequence=small_flight, ckpt=ck, output_dir=tmp_path / "o",
                             **{"detector._target_": "tests.test_count.FakeDetector", "panorama.enabled": False}))
    assert FakeDetector.calls == res["frames"] > 0
    assert res["provenance"]["model"]["file"] == "model.safetensors" and len(res["provenance"]["model"]["sha256"]) == 64
    # its boxes sit at the same pixels in every frame: on the plane they climb with the camera, so
    # the fusion counts none of them and says why
    assert res["detections"] == "model" and res["windows"] == 0
    assert res["fusion"]["rejected"] or res["fusion"]["off_plane"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        old = run_count(_cfg(sequence=small_flight, ckpt=ck, output_dir=tmp_path / "o2",
                             **{"detector._target_": "tests.test_count.FakeDetector", "panorama.enabled": False,
                                "mapping.fusion": False}))
    assert old["windows"] >= 1 and old["fusion"]["enabled"] is False  # the per-frame merge keeps them


class ScaleAwareDetector(FakeDetector):
    """FakeDetector that records the input size it is asked for and measures like WindowDetector."""

    sizes: list = []
    measured: list = []

    def common_long_side(self, images, window_px, flip_tta=False):
        ScaleAwareDetector.measured.append(len(images))
        return 256

    def predict(self, image, long_side=None, flip_tta=False):
        ScaleAwareDetector.sizes.append(long_side)
        return super().predict(image)


@pytest.mark.parametrize("extra, side", [({"+predict.window_px": 40}, 256),
                                         ({"+predict.window_px": 40, "+predict.long_side": 512}, 512),
                                         ({}, None)])
def test_window_px_picks_one_input_size_for_the_whole_flight(small_flight, tmp_path, extra, side):
    ck = tmp_path / "model.safetensors"
    ck.write_bytes(b"x")
    ScaleAwareDetector.sizes, ScaleAwareDetector.measured = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_count(_cfg(sequence=small_flight, ckpt=ck, output_dir=tmp_path / "o",
                             **{"detector._target_": "tests.test_count.ScaleAwareDetector", "panorama.enabled": False}, **extra))
    assert set(ScaleAwareDetector.sizes) == {side} and len(ScaleAwareDetector.sizes) == res["frames"]
    assert res["input_long_side"] == side
    # measured once over the flight's frames, only when window_px decides the size
    assert ScaleAwareDetector.measured == ([res["frames"]] if side == 256 else [])


def test_missing_flight_is_a_clear_error(tmp_path):
    with pytest.raises(SystemExit, match="does not exist"):
        run_count(_cfg(sequence=tmp_path / "nope", detections="x.csv", output_dir=tmp_path))


def _bakul_count(shared_data, tmp_path, flight: int, csv: bool = True, **over):
    seq = shared_data / "iiith_bakul_uav" / "sample_seq_data"
    if csv:
        over["detections"] = seq / f"coordinatesFromPostProcessing-{flight}_new-shufflenet.csv"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_count(_cfg(sequence=seq / f"00{flight}_new", output_dir=tmp_path,
                              **{"panorama.enabled": False, "detections_sheet.enabled": False, **over}))


# ORB keypoints per frame -> (depth m, storey heights m, window/facade ratio). 1500 was the default
# before issue 17: the fewer keypoints move the auto depth by 2% (6.81 -> 6.67 m), not the counts.
EARLIER_CSV_FLIGHT2 = {1000: (6.674, [3.2311, 2.5927, 2.7772], 0.0540),
                       1500: (6.814, [3.2385, 2.5836, 2.8104], 0.0548)}


@pytest.mark.parametrize("n_features", sorted(EARLIER_CSV_FLIGHT2))
def test_real_flight_with_the_earlier_csv(shared_data, tmp_path, n_features):
    """Flight 002 with the earlier system's boxes, logged heights, fixed pitch: deterministic (no
    model), so the result is pinned: 4 windows, one per storey, over 4 storeys about 3 m high."""
    depth, heights, ratio = EARLIER_CSV_FLIGHT2[n_features]
    res = _bakul_count(shared_data, tmp_path, 2, heights="telemetry",
                       **{"mapping.pitch_source": "fixed", "depth.orb_features": n_features})
    assert KEYS <= set(res) and res["frames"] == 26
    assert (res["windows"], res["storeys"]) == (4, 4) and res["windows_per_storey"] == [1, 1, 1, 1]
    assert res["pitch_source"] == "fixed" and res["heights"] == "telemetry"
    assert res["depth_m"] == pytest.approx(depth, abs=0.005)
    assert res["storey_heights_m"] == pytest.approx(heights, abs=0.005)
    assert res["window_to_facade_ratio"] == pytest.approx(ratio, abs=0.0005)


# count.py's defaults (pitch source auto, visual heights) on the earlier system's boxes: what it
# gives today (flight: frames, W, S, windows per storey, pitch source chosen, window/facade ratio)
# (truth by our annotation: 8 / 4, 4 / 4, 8 / 4). The per-frame merge (mapping.fusion=false) gave
# flight 1 W 6 / S 3: the fusion adds the windows seen only cut by the frame border. Flight 2's
# pitch source was "image" with the line segments found at 960 px (before issue 17), the same W / S.
BAKUL_CSV = {1: (29, 7, 4, [2, 2, 2, 1], "image", 0.0878), 2: (26, 4, 4, [1, 1, 1, 1], "fixed", 0.0488),
             3: (20, 8, 4, [2, 2, 2, 2], "telemetry", 0.1109)}


@pytest.mark.parametrize("flight", sorted(BAKUL_CSV))
def test_real_flights_with_the_earlier_csv_at_the_defaults(shared_data, tmp_path, flight):
    frames, w, s, per_storey, source, ratio = BAKUL_CSV[flight]
    res = _bakul_count(shared_data, tmp_path, flight)
    assert res["frames"] == frames and res["frames_skipped"] == []
    assert (res["windows"], res["storeys"]) == (w, s) and res["windows_per_storey"] == per_storey
    assert res["pitch_source"] == source
    assert res["window_to_facade_ratio"] == pytest.approx(ratio, abs=0.003)
    assert all(2.5 < h < 3.6 for h in res["storey_heights_m"])  # Bakul's storeys are about 3 m


def test_real_flight_with_the_shipped_model(shared_data, tmp_path):
    """Flight 003 through the shipped detector + post-processing at count.py's defaults: W 9 / S 4
    today (the CSV of the earlier system gives 8 / 4). The network's float arithmetic may differ
    by CPU, so one window of slack; the storeys are exact."""
    res = _bakul_count(shared_data, tmp_path, 3, csv=False)
    assert res["detections"] == "model" and res["frames"] == 20
    assert res["storeys"] == 4 and abs(res["windows"] - 9) <= 1, (res["windows"], res["storeys"])
    assert len(res["windows_per_storey"]) == 4 and min(res["windows_per_storey"]) >= 2
    assert all(2.5 < h < 3.6 for h in res["storey_heights_m"])


def test_evaluate_counting_metrics_through_the_count_pipeline(small_flight, tmp_path):
    """evaluate.py sequences=[DIR] runs count.py's pipeline per flight and scores it against truth.json."""
    from windowcount.pipelines.evaluation import evaluate_from_config

    out = tmp_path / "eval"
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=[f"sequences=[{small_flight}]", f"output_dir={out}",
                                             "counting.count_fn.detections=ground_truth",
                                             "counting.count_fn.overrides=['mapping.border_px=0.0','panorama.enabled=false']"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = evaluate_from_config(cfg)
    truth = json.loads((small_flight / "truth.json").read_text())
    flight = doc["counting"]["per_flight"][small_flight.name]
    assert flight["window_error"] == 0 and flight["storey_error"] == 0, flight
    assert doc["counting"]["all"]["both_exact_rate"] == 1.0 and doc["counting"]["all"]["ratio_mae"] < 0.05
    assert (out / "counting" / small_flight.name / "count.json").is_file()
    assert json.loads((out / "metrics.json").read_text())["counting"]["all"]["storey_exact_rate"] == 1.0
    assert truth["windows"] > 0


def test_detections_sheet_shows_every_frame(small_flight, tmp_path):
    det = _gt_csv(small_flight, tmp_path / "gt.csv")
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_count(_cfg(sequence=small_flight, detections=det, output_dir=out, **{"detections_sheet.cols": 4,
                                                                                     "detections_sheet.cell": 100}))
    sheet = cv2.imread(str(out / "detections.png"))
    rows = -(-res["frames"] // 4)
    assert sheet.shape[1] == 400 and sheet.shape[0] >= rows * 75
    # windows are drawn in the "given" colour: the sheet is not just the frames
    assert (np.abs(sheet.astype(int) - sheet.mean(axis=2, keepdims=True)).max(axis=2) > 60).any()


def test_an_unwritable_output_dir_is_an_error_before_any_work(small_flight, tmp_path, monkeypatch):
    import windowcount.pipelines.counting_pipeline as cp

    def no_work(*a, **k):
        raise AssertionError("the work started before output_dir was checked")

    monkeypatch.setattr(cp, "build_count_report", no_work)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(SystemExit, match=rf"output_dir {blocker / 'out'}.*not writable"):
        run_count(_cfg(sequence=small_flight, detections=_gt_csv(small_flight, tmp_path / "gt.csv"),
                       output_dir=blocker / "out"))


def test_a_rerun_replaces_the_previous_run_files_and_says_so(small_flight, tmp_path, caplog):
    det = _gt_csv(small_flight, tmp_path / "gt.csv")
    out = tmp_path / "out"
    out.mkdir()
    for name in ("count.json", "panorama.png", "detections.png", "unique_windows.csv", "report.html", "facade.dxf",
                 "facade.ifc", "building.csv", "report/frame_0099.jpg", "report/window_99_0.jpg"):
        (out / name).parent.mkdir(exist_ok=True)
        (out / name).write_text("from an older run")
    (out / "mine.txt").write_text("not count.py's")
    (out / "report" / "notes.txt").write_text("mine too")
    with warnings.catch_warnings(), caplog.at_level("INFO", logger="count"):
        warnings.simplefilter("ignore")
        run_count(_cfg(sequence=small_flight, detections=det, output_dir=out,
                       **{"panorama.enabled": False, "detections_sheet.enabled": False, "report.enabled": False,
                          "exports.dxf": False, "exports.ifc": False, "exports.csv": False}))
    assert sorted(p.name for p in out.iterdir()) == ["count.json", "detections.csv", "mine.txt", "report", "unique_windows.csv"]
    assert sorted(p.name for p in (out / "report").iterdir()) == ["notes.txt"]  # only the page's own pictures went
    assert "replaced" in caplog.text and "panorama.png" in caplog.text
    good = (out / "count.json").read_bytes()
    assert json.loads(good)["windows"] > 0
    # a rerun that fails removes nothing: the earlier good count stays whole, nothing of the failed run is left
    before = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    for bad in ({"depth_m": -1}, {"detections": tmp_path / "missing.csv"}):
        with pytest.raises(SystemExit):
            run_count(_cfg(sequence=small_flight, output_dir=out, **{"detections": det, **bad}))
        assert (out / "count.json").read_bytes() == good and (out / "mine.txt").exists()
        assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == before


def test_every_warning_is_printed_as_a_warning_line(small_flight, tmp_path, capsys):
    """count.json's warnings reach the terminal: one ``warning: `` line each, after the count line."""
    det = _gt_csv(small_flight, tmp_path / "gt.csv")
    rows = det.read_text().splitlines()
    names = sorted({r.split(",")[0] for r in rows[1:]})
    drop = set(names[: int(0.4 * len(names))])  # no boxes in the first 40% of the frames: a warning
    thinned = tmp_path / "thin.csv"
    thinned.write_text("\n".join([rows[0]] + [r for r in rows[1:] if r.split(",")[0] not in drop]) + "\n")
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_count(_cfg(sequence=small_flight, detections=thinned, output_dir=out, **{"mapping.border_px": 0.0}))
    printed = capsys.readouterr().out.splitlines()
    lines = [ln for ln in printed if ln.startswith("warning: ")]
    assert any("have no detection" in w for w in res["warnings"])
    assert len(lines) == len(res["warnings"]) and all(not ln.startswith("warning: count: ") for ln in lines)
    assert printed.index(lines[0]) > next(i for i, ln in enumerate(printed) if "W = " in ln)
    # every counted window carries its evidence; the facade's distance from parallax is recorded
    ev = {"frames_in_view", "frames_detected", "best_score", "depth_m", "plane_offset_m", "lattice_row",
          "lattice_column", "off_lattice", "size_ratio"}
    assert all(ev <= set(u) for u in res["unique_windows"])
    assert all(u["frames_detected"] <= u["frames_in_view"] and u["best_score"] == 1.0 for u in res["unique_windows"])
    assert "facade_plane_depth_m" in res["fusion"]
