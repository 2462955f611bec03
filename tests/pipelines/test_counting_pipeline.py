"""The counting pipeline as a library: the report (built, nothing written) and its writer apart."""
import csv
import hashlib
import json
import warnings

import numpy as np
import pytest
from windowcount.pipelines.count_report import CountReport, write_count_report
from windowcount.pipelines.counting_pipeline import build_count_report, run_count
from windowcount.provenance import SCHEMA_VERSION

from tests.helpers.count_flights import count_cfg, write_small_flight


_cfg = count_cfg


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A small synthetic flight and a CSV of its ground-truth boxes."""
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    root = tmp_path_factory.mktemp("flight")
    fl = write_small_flight(root)
    return fl, gt_detections_csv(fl, root / "gt.csv")


def _report(cfg, **kw) -> CountReport:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_count_report(cfg, **kw)


def _gt_cfg(flight, out, **over):
    seq, det = flight
    return _cfg(sequence=seq, detections=det, output_dir=out, **{"mapping.border_px": 0.0, **over})


def test_the_report_is_built_without_writing_anything(flight, tmp_path):
    out = tmp_path / "out"
    rep = _report(_gt_cfg(flight, out))
    truth = json.loads((flight[0] / "truth.json").read_text())
    assert not out.exists()
    assert (rep.windows, rep.storeys) == (truth["windows"], truth["storeys"])
    assert rep.summary["windows"] == rep.result.windows and rep.summary["frames"] == len(rep.flight) == len(truth["poses"])
    assert rep.summary["pitch_source"] in rep.candidates and rep.result is rep.candidates[rep.summary["pitch_source"]]
    f = len(rep.flight)
    assert rep.attitude.shape == rep.centres.shape == (f, 3) and rep.depth_m == 7.5
    assert np.all(rep.centres[:, 2] == 7.5)
    assert list(rep.detections) == list(rep.flight.images) and len(rep.frame_index) == f
    assert rep.summary["detections"] == str(flight[1])
    assert rep.text == f"W = {rep.windows}  S = {rep.storeys}"


def test_the_writer_writes_count_json_csv_and_pictures(flight, tmp_path):
    out = tmp_path / "out"
    rep = _report(_gt_cfg(flight, out))
    written = write_count_report(rep, out, detections_sheet={"cols": 4, "cell": 100}, panorama={"px_per_m": 20.0, "max_side": 1500})
    assert set(written) == {"count.json", "unique_windows.csv", "detections.csv", "detections.png", "panorama.png",
                            "report.html", "facade.dxf", "facade.ifc", "building.csv"}
    assert all(p.is_file() and p.parent == out for p in written.values())
    pictures = sorted(p.name for p in (out / "report").iterdir())  # report.html's, beside it
    assert pictures == sorted(["elevation.jpg", *(f"frame_{k:04d}.jpg" for k in range(len(rep.flight))),
                               *(f"window_{i}_{j}.jpg" for i in range(rep.windows) for j in range(3))])
    doc = json.loads((out / "count.json").read_text())
    assert doc == json.loads(json.dumps(rep.to_json()))
    assert doc["schema_version"] == SCHEMA_VERSION and doc["provenance"]["schema_version"] == SCHEMA_VERSION
    cfg = doc["provenance"]["config"]  # the resolved config
    assert cfg["sequence"] == str(flight[0]) and cfg["output_dir"] == str(out) and cfg["mapping"]["border_px"] == 0.0
    assert doc["provenance"]["model"] is None  # boxes were given: no model
    rows = list(csv.DictReader((out / "unique_windows.csv").open()))
    assert len(rows) == doc["windows"] == len(doc["unique_windows"])
    # storeys numbered from 0 (storey) and from 1 at the lowest (storey_number), the same in both files
    assert [(int(r["id"]), int(r["storey"]), int(r["storey_number"])) for r in rows] == [
        (w["id"], w["storey"], w["storey_number"]) for w in doc["unique_windows"]]
    assert all(w["storey_number"] == w["storey"] + 1 for w in doc["unique_windows"])
    assert sorted({w["storey_number"] for w in doc["unique_windows"]}) == list(range(1, doc["storeys"] + 1))
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*"))

    only = tmp_path / "only"
    off = {"enabled": False}
    assert set(write_count_report(rep, only, panorama=off, report_page=off, exports=off)) == {
        "count.json", "detections.csv", "unique_windows.csv"}
    assert sorted(p.name for p in only.iterdir()) == ["count.json", "detections.csv", "unique_windows.csv"]
    some = tmp_path / "some"  # each export has its own key
    assert set(write_count_report(rep, some, panorama=off, report_page=off, exports={"ifc": False, "csv": False})) == {
        "count.json", "detections.csv", "unique_windows.csv", "facade.dxf"}


def test_run_count_is_build_plus_write(flight, tmp_path):
    rep = _report(_gt_cfg(flight, tmp_path / "lib"))
    out = tmp_path / "cli"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = run_count(_gt_cfg(flight, out, **{"panorama.enabled": False}))
    assert doc == json.loads((out / "count.json").read_text())
    assert (doc["windows"], doc["storeys"], doc["windows_per_storey"]) == (rep.windows, rep.storeys, rep.result.windows_per_storey)
    lib = rep.to_json()
    run_only = ("provenance", "timings_s")  # how and how fast it ran, not what it found
    assert {k: v for k, v in doc.items() if k not in run_only} == {k: v for k, v in lib.items() if k not in run_only}
    assert doc["timings_s"]["frames"] >= 0 and "report_files" in doc["timings_s"]
    assert sorted(p.name for p in out.iterdir()) == ["building.csv", "count.json", "detections.csv", "detections.png",
                                                     "facade.dxf", "facade.ifc", "report", "report.html", "unique_windows.csv"]


def test_given_detections_and_an_injected_detector(flight, tmp_path):
    from windowcount.flights.flight import read_detections, read_flight
    from windowcount.structures import Detections

    seq, det_csv = flight
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dets = read_detections(det_csv, read_flight(seq))
    cfg = _cfg(sequence=seq, output_dir=tmp_path, **{"mapping.border_px": 0.0})
    given = _report(cfg, detections=dets)
    from_csv = _report(_gt_cfg(flight, tmp_path))
    assert given.summary["detections"] == "given" and given.provenance["model"] is None
    assert given.summary["unique_windows"] == from_csv.summary["unique_windows"]

    class GroundTruthDetector:  # stands in for a model: returns the flight's annotated boxes
        calls = 0

        def predict(self, image, **_):
            GroundTruthDetector.calls += 1
            d = dets[names[GroundTruthDetector.calls - 1]]
            return Detections.from_boxes(d.boxes, np.ones(len(d)), source="model")

    names = list(read_flight(seq).images)
    model = tmp_path / "model.safetensors"
    model.write_bytes(b"weights")
    rep = _report(_cfg(sequence=seq, output_dir=tmp_path, postproc="off", **{"mapping.border_px": 0.0}),
                  detector=GroundTruthDetector(), model=model)
    assert GroundTruthDetector.calls == len(names) and rep.summary["detections"] == "model"
    assert (rep.windows, rep.storeys) == (from_csv.windows, from_csv.storeys)
    assert rep.provenance["model"] == {"file": "model.safetensors", "path": str(model),
                                       "sha256": hashlib.sha256(b"weights").hexdigest()}


def test_the_provenance_records_the_given_boxes_file(flight, tmp_path):
    seq, det_csv = flight
    rep = _report(_gt_cfg(flight, tmp_path / "out"))
    assert rep.provenance["inputs"] == {"detections": {"file": det_csv.name, "path": str(det_csv),
                                                       "sha256": hashlib.sha256(det_csv.read_bytes()).hexdigest()}}


def test_count_flight_folder_takes_boxes_in_memory_or_a_file(flight, tmp_path, monkeypatch):
    from windowcount.pipelines.counting_pipeline import count_flight_folder
    from windowcount.pipelines.ground_truth_boxes import ground_truth_detections

    seq, det_csv = flight
    monkeypatch.chdir(tmp_path)  # nothing is written, not even Hydra's outputs/
    over = ["mapping.border_px=0.0"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        in_memory = count_flight_folder(seq, detections=ground_truth_detections(seq), overrides=over)
        from_file = count_flight_folder(seq, detections=det_csv, overrides=over)
    reference = _report(_gt_cfg(flight, tmp_path / "ref"))
    assert list(tmp_path.iterdir()) == []
    assert in_memory.summary["detections"] == "given" and "inputs" not in in_memory.provenance
    assert from_file.provenance["inputs"]["detections"]["path"] == str(det_csv)
    assert in_memory.provenance["config"]["output_dir"] is None  # resolved outside a Hydra app
    assert from_file.summary["unique_windows"] == reference.summary["unique_windows"]
    assert (in_memory.windows, in_memory.storeys) == (reference.windows, reference.storeys)
    box_m = [[w["box_m"] for w in r.summary["unique_windows"]] for r in (in_memory, reference)]
    assert np.allclose(*box_m, atol=1e-3)  # the CSV keeps 3 decimals of a pixel


# ----------------------------------------------------------------------------- bad inputs: an error or a recorded warning
def _copy(flight, tmp_path):
    import shutil

    return shutil.copytree(flight[0], tmp_path / "fl")


@pytest.mark.parametrize("over, match", [
    ({"depth_m": -1}, r"depth_m=-1.*depth_m= argument"), ({"depth_m": 0}, r"depth_m=0"),
    ({"depth_m": 750}, r"over 100 m.*centimetres"), ({"camera.fx": 0}, r"camera\.fx=0"),
    ({"camera.cx": 5000}, r"principal point"), ({"camera.width": -240}, r"camera\.width"),
    ({"depth.fallback_m": -7, "depth_m": "auto"}, r"depth\.fallback_m"),
])
def test_impossible_depth_and_camera_values_are_errors(flight, tmp_path, over, match):
    with pytest.raises(SystemExit, match=match):
        _report(_gt_cfg(flight, tmp_path, **over))


def test_an_impossible_estimated_depth_is_an_error(flight, tmp_path, monkeypatch):
    import windowcount.mapping.depth as depth_mod

    monkeypatch.setattr(depth_mod, "depth_from_matches", lambda *a, **k: depth_mod.DepthEstimate(-3.0, 5, 0.0))
    with pytest.raises(SystemExit, match=r"depth_m=-3.*estimated"):
        _report(_gt_cfg(flight, tmp_path, depth_m="auto"))


def test_heights_in_centimetres_are_an_error(flight, tmp_path):
    import yaml

    fl = _copy(flight, tmp_path)
    rows = list(csv.DictReader((fl / "telemetry.csv").open()))
    for r in rows:
        r["height_m"] = str(round(float(r["height_m"]) * 100))  # cm under height_m
    with (fl / "telemetry.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    seq = yaml.safe_load((fl / "sequence.yaml").read_text())
    seq["telemetry"] = "telemetry.csv"
    (fl / "sequence.yaml").write_text(yaml.safe_dump(seq))
    with pytest.raises(SystemExit, match=r"telemetry\.csv.*centimetres"):
        _report(_cfg(sequence=fl, detections=flight[1], output_dir=tmp_path / "o"))


def test_a_frame_of_another_size_is_skipped_and_named(flight, tmp_path):
    import cv2

    fl = _copy(flight, tmp_path)
    odd = sorted((fl / "images").glob("*.png"))[4]
    img = cv2.imread(str(odd))
    cv2.imwrite(str(odd), cv2.resize(img, (200, 150)))
    rep = _report(_cfg(sequence=fl, detections=flight[1], output_dir=tmp_path / "o", **{"mapping.border_px": 0.0}))
    assert odd.name not in rep.flight.images and odd.name in rep.summary["frames_skipped"]
    assert any(odd.name in w and "200x150" in w and "240x180" in w for w in rep.summary["warnings"])


@pytest.mark.parametrize("text, match", [("", "empty"), ("image,x1,y1,x2,y2,score\n", "header only"),
                                         ("image,x1,y1,x2,y2\nnot_a_frame.png,1,2,30,40\n", "none of its 1 images"),
                                         ("image,x1,y1,x2,y2,score\nX,1,2,30,40,0.5\nX,1,2,30,40,5\n", r":3: score 5")])
def test_a_detections_file_without_usable_windows_is_an_error_naming_it(flight, tmp_path, text, match):
    p = tmp_path / "det.csv"
    p.write_text(text)
    with pytest.raises(SystemExit, match=rf"det\.csv.*{match}"):
        _report(_cfg(sequence=flight[0], detections=p, output_dir=tmp_path / "o"))


def test_windows_of_unknown_images_are_a_recorded_warning(flight, tmp_path):
    p = tmp_path / "det.csv"
    p.write_text(flight[1].read_text() + "ghost_1.png,1,2,30,40,0.9\nghost_2.png,1,2,30,40,0.9\n")
    rep = _report(_gt_cfg((flight[0], p), tmp_path))
    assert any("2 of its" in w and "ghost_1.png" in w for w in rep.summary["warnings"])
    reference = _report(_gt_cfg(flight, tmp_path))
    assert (rep.windows, rep.storeys) == (reference.windows, reference.storeys)


# ----------------------------------------------------------------------------- memory: frames streamed, never all kept
@pytest.fixture(scope="module")
def long_flight(tmp_path_factory):
    """40 frames of 160x120 (a climb in small steps: depth pairs up to depth.max_gap apart) and its boxes."""
    import dataclasses

    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv
    from windowcount.synthetic.flight_plan import CameraConfig
    from windowcount.synthetic.generator import build_facade, make_flight, small_config, write_flight

    gen = small_config()
    gen.flight = dataclasses.replace(gen.flight, camera=CameraConfig(160, 120, 153.0, 153.0, None, None),
                                     step_m=(0.1, 0.15), max_frames=40)
    facade, rng = build_facade(gen, (7, 0), "flight_0000")
    fl, _ = make_flight(facade, gen.flight, rng, gen.render, flight_id="flight_0000")
    root = tmp_path_factory.mktemp("long")
    seq = write_flight(fl, root / "flight_0000")
    return seq, gt_detections_csv(seq, root / "gt.csv")


class _LiveFrames:
    """Wraps ``load_frame`` (or ``read_frame``, ``tuple_out``): every frame decoded, and the most
    alive at once (weak references); called from the decoding threads too."""

    def __init__(self, tuple_out: bool = False):
        import threading

        from windowcount.flights.flight import load_frame, read_frame

        self.load, self.refs, self.decoded, self.peak = read_frame if tuple_out else load_frame, [], 0, 0
        self.lock = threading.Lock()

    def __call__(self, flight, i):
        import weakref

        out = self.load(flight, i)
        img = out[0] if isinstance(out, tuple) else out
        if img is not None:
            with self.lock:
                self.refs = [r for r in self.refs if r() is not None] + [weakref.ref(img)]
                self.decoded += 1
                self.peak = max(self.peak, len(self.refs))
        return out

    def alive(self) -> int:
        import gc

        gc.collect()
        return sum(r() is not None for r in self.refs)


class _FixedBoxes:
    """A detector: two windows per frame; measures the input size on the frames it is given."""

    measured: list = []

    def predict(self, image, **_):
        from windowcount.structures import Detections

        h, w = image.shape[:2]
        return Detections.from_boxes(np.array([[w * 0.2, h * 0.3, w * 0.35, h * 0.5], [w * 0.6, h * 0.3, w * 0.75, h * 0.5]]),
                                     np.array([0.9, 0.8]), source="model")

    def common_long_side(self, images, window_px, flip_tta=False):
        _FixedBoxes.measured.append(len(images))
        return 256


@pytest.mark.parametrize("boxes", ["given", "model"])
def test_frames_are_streamed_never_all_kept(long_flight, tmp_path, monkeypatch, boxes):
    import dataclasses

    import windowcount.pipelines.count_report as cr
    import windowcount.pipelines.frame_pass as fp

    live, reads = _LiveFrames(), _LiveFrames(tuple_out=True)
    monkeypatch.setattr(fp, "load_frame", live)  # the detector's measuring pass
    monkeypatch.setattr(fp, "read_frame", reads)  # the frame pass (decoding threads)
    monkeypatch.setattr(cr, "load_frame", live)
    seq, det_csv = long_flight
    over = {"depth_m": "auto", "pitch_source": "auto", "heights": "visual"}  # every stage that reads frames
    most = fp.FRAME_WORKERS + 1  # the frame pass: the frames decoded ahead and the one detected
    measured = 0
    if boxes == "given":
        rep = _report(_cfg(sequence=seq, detections=det_csv, output_dir=tmp_path, **over))
    else:
        _FixedBoxes.measured = []
        rep = _report(_cfg(sequence=seq, output_dir=tmp_path, postproc="off", **{"+predict.window_px": 40}, **over),
                      detector=_FixedBoxes())
        from windowcount.models.detector import ADAPTIVE_MAX_IMAGES

        assert _FixedBoxes.measured == [ADAPTIVE_MAX_IMAGES]  # the evenly spaced frames it measures, not all 40
        measured = 40 + ADAPTIVE_MAX_IMAGES  # readability, then the frames measured
        assert live.peak <= ADAPTIVE_MAX_IMAGES
    assert len(rep.flight) == 40 and rep.summary["depth_source"] == "auto"
    assert rep.summary["pitch_source"] in ("fixed", "telemetry", "image") and len(rep.candidates) == 3
    assert reads.decoded == 40 and live.decoded == measured  # one pass: boxes, line segments, features of one decoding
    assert reads.peak <= most
    assert live.alive() == 0 and reads.alive() == 0  # nothing kept them: not the report, not a cache
    assert "frames" not in {f.name for f in dataclasses.fields(CountReport)}
    assert not [k for k, v in vars(rep).items() if isinstance(v, np.ndarray) and v.ndim == 3]

    live.peak, live.decoded = 0, 0
    written = write_count_report(rep, tmp_path / "out", detections_sheet={"cols": 4, "cell": 80, "max_frames": 8},
                                 panorama={"px_per_m": 20.0, "max_side": 800})
    assert {"detections.png", "panorama.png"} <= set(written)
    # read again once for both pictures: the one drawn and the next one being decoded
    assert live.peak <= 2 and live.decoded == 40 and live.alive() == 0
    import cv2

    from windowcount.drawing import detections_sheet, sheet_frames

    sheet = cv2.imread(str(written["detections.png"]))
    shown = sheet_frames(40, 8)
    names = [rep.flight.images[k] for k in shown]
    eight = detections_sheet(lambda k: rep.image(int(shown[k])), [rep.detections[n] for n in names], names, cols=4, cell=80)
    assert np.array_equal(sheet[28:], eight)  # the 8 evenly spaced frames, the note on top


def test_the_detections_sheet_is_capped_at_evenly_spaced_frames():
    from windowcount.drawing import detections_sheet, sheet_frames
    from windowcount.structures import Detections

    assert sheet_frames(5, 8).tolist() == [0, 1, 2, 3, 4] and sheet_frames(5, None).tolist() == [0, 1, 2, 3, 4]
    assert sheet_frames(2000, 5).tolist() == [0, 500, 1000, 1499, 1999]
    assert len(sheet_frames(2000, 60)) == 60 and sheet_frames(3, 1).tolist() == [0]
    asked = []

    def frame(k):
        asked.append(k)
        return np.full((30, 40, 3), 200, np.uint8)

    names = [f"f{k}.png" for k in range(100)]
    capped = detections_sheet(frame, [Detections()] * 100, names, cols=3, cell=40, max_frames=6)
    assert asked == [0, 20, 40, 59, 79, 99]  # only the frames shown are read
    full = detections_sheet(frame, [Detections()] * 6, names[:6], cols=3, cell=40)
    assert capped.shape == (28 + full.shape[0], full.shape[1], 3)  # the same grid, the note on top
    assert (capped[:28] > 200).any()  # the note is written


def test_lens_distortion_in_sequence_yaml_undistorts_the_boxes_before_mapping(flight, tmp_path):
    import shutil

    import yaml

    seq = tmp_path / "distorted"
    shutil.copytree(flight[0], seq)
    doc = yaml.safe_load((seq / "sequence.yaml").read_text())
    doc["distortion"] = {"k1": -0.08, "k2": 0.01}
    (seq / "sequence.yaml").write_text(yaml.safe_dump(doc))
    plain = _report(_gt_cfg(flight, tmp_path / "a", **{"pitch_source": "fixed", "heights": "telemetry"}))
    bent = _report(_gt_cfg((seq, flight[1]), tmp_path / "b", **{"pitch_source": "fixed", "heights": "telemetry"}))
    assert bent.flight.distortion is not None and plain.flight.distortion is None
    # barrel coefficients: undistorted corners move outwards, most at the frame border
    d = np.abs(bent.result.plane_boxes - plain.result.plane_boxes)
    assert d.max() > 0.01 and np.isfinite(bent.result.plane_boxes).all()
    # the border test uses the boxes as detected: the same windows are seen cut
    assert bent.result.partial.sum() == plain.result.partial.sum()
    assert bent.detections.keys() == plain.detections.keys()  # report keeps the frames' own pixels
    first = next(iter(plain.detections))
    assert np.array_equal(bent.detections[first].boxes, plain.detections[first].boxes)
