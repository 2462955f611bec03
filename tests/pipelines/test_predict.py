"""windowcount predict: folders, globs, videos, unreadable inputs, the files written, and the shipped model."""
import contextlib
import hashlib
import io
import json
import re
import shutil
import subprocess
import sys
import warnings

import cv2
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf, open_dict
from pycocotools.coco import COCO

from tests.helpers.fake_detectors import find_rectangles
from windowcount.config import CONFIG_DIR
from windowcount.detections_csv import read_detections_csv
from windowcount.pipelines import predict as predict_module
from windowcount.pipelines.predict import PredictWarning, list_inputs, run_predict
from windowcount.structures import Detections, boxes_to_quads

H, W = 80, 240


class FakeBatchDetector:
    """Finds the white rectangles of the test images (all but the last one of each image, so
    post-processing has one to add), plus a 0.2-score false positive below the threshold."""

    batches: list[int] = []
    kwargs: dict = {}
    loaded: list[str] = []  # the model files the factory was called on

    def __init__(self, path: str) -> None:
        self.path = path
        FakeBatchDetector.loaded.append(path)

    def predict_batch(self, images, **kwargs):
        FakeBatchDetector.batches.append(len(images))
        FakeBatchDetector.kwargs = kwargs
        out = []
        for im in images:
            b = find_rectangles(im)
            b = b[np.argsort(b[:, 0])][:-1]
            b = np.concatenate([b, [[1, 1, 9, 9]]]).astype(np.float32)
            out.append(Detections(boxes_to_quads(b), np.r_[np.full(len(b) - 1, 0.9), 0.2], "model"))
        return out


def facade(k: int) -> np.ndarray:
    """k white 20 x 30 windows on a dark wall, below the legend corner; RGB."""
    img = np.full((H, W, 3), 40, np.uint8)
    for i in range(k):
        x = 20 + 40 * i
        cv2.rectangle(img, (x, 40), (x + 19, 69), (255, 255, 255), -1)
    return img


def write_rgb(path, img):
    assert cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))


@pytest.fixture()
def folder(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    write_rgb(d / "frame_00090.png", facade(3))
    write_rgb(d / "frame_000100.png", facade(4))
    write_rgb(d / "frame_00110.png", facade(5))
    (d / "frame_00120.png").write_bytes(b"not an image")
    (d / "notes.txt").write_text("ignored")
    return d


def cfg_for(tmp_path, source, *over, postproc=None):
    ck = tmp_path / "fake.ckpt"
    ck.write_bytes(b"x")
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("predict", overrides=[f"source={source}", f"output_dir={tmp_path / 'out'}", f"ckpt={ck}",
                                            "detector._target_=tests.pipelines.test_predict.FakeBatchDetector",
                                            "progress=false", *over])
    if postproc is not None:
        with open_dict(cfg):
            cfg.postproc = OmegaConf.create(postproc)
    FakeBatchDetector.batches = []
    FakeBatchDetector.loaded = []
    return cfg


def test_folder_writes_images_json_and_csv(tmp_path, folder, capsys):
    cfg = cfg_for(tmp_path, folder, "batch_size=2", "postproc=off", "predict.long_side=320")
    with pytest.warns(PredictWarning, match=r"frame_00120.png: unreadable image.*; skipped"):
        doc = run_predict(cfg)
    out = tmp_path / "out"
    assert str(out) in capsys.readouterr().out
    names = ["frame_00090.png", "frame_000100.png", "frame_00110.png"]  # natural order
    assert FakeBatchDetector.batches == [2, 1]
    assert FakeBatchDetector.kwargs == {"long_side": 320, "window_px": 40, "flip_tta": False}
    # predict.json: the run's record, with provenance, the COCO images and the skipped input named
    record = json.loads((out / "predict.json").read_text())
    assert record == json.loads(json.dumps(doc))
    assert record["schema_version"] >= 1 and record["provenance"]["model"]["file"] == "fake.ckpt"
    assert record["provenance"]["model"]["sha256"] == hashlib.sha256(b"x").hexdigest()
    assert [im["file_name"] for im in record["images"]] == names
    assert record["images"][0] == {"id": 1, "file_name": names[0], "width": W, "height": H}
    assert record["categories"] == [{"id": 1, "name": "window"}]
    assert record["skipped"] == ["frame_00120.png"]
    assert record["windows"] == {"total": 9, "by_source": {"model": 9}}
    assert record["files"] == {"predictions": "predictions.json", "detections": "detections.csv", "images": "images/",
                               "videos": []}  # no input video: no annotated MP4
    # predictions.json: a bare COCO results list, one window each
    anns = json.loads((out / "predictions.json").read_text())
    assert isinstance(anns, list) and len(anns) == 2 + 3 + 4  # one window of each image missed, 0.2 one dropped
    a = anns[0]
    assert set(a) == {"image_id", "category_id", "bbox", "score", "segmentation", "source"}
    assert a["image_id"] == 1 and a["bbox"] == [20.0, 40.0, 20.0, 30.0] and a["score"] == 0.9
    assert a["segmentation"] == [[20.0, 40.0, 40.0, 40.0, 40.0, 70.0, 20.0, 70.0]] and a["source"] == "model"
    # pycocotools reads it as it is, against predict.json's images (or a ground truth of them)
    with contextlib.redirect_stdout(io.StringIO()):
        res = COCO(str(out / "predict.json")).loadRes(str(out / "predictions.json"))
        gt = COCO()
        gt.dataset = {"images": record["images"], "categories": record["categories"], "annotations": [
            {"id": 1, "image_id": 3, "category_id": 1, "bbox": [180, 40, 20, 30], "area": 600, "iscrowd": 0}]}
        gt.createIndex()
        res_gt = gt.loadRes(str(out / "predictions.json"))
    assert [len(res.getAnnIds(imgIds=[i])) for i in (1, 2, 3)] == [2, 3, 4]
    assert len(res_gt.getAnnIds()) == 9 and res_gt.loadAnns(res_gt.getAnnIds(imgIds=[3]))[0]["area"] == 600.0
    # detections.csv through the one reader and through count.py's flight reader
    back = read_detections_csv(out / "detections.csv")
    assert list(back) == names and [len(d) for d in back.values()] == [2, 3, 4]
    np.testing.assert_allclose(back[names[0]].boxes[0], [20, 40, 40, 70])
    from windowcount.flights.flight import read_detections, read_flight

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no telemetry: heights from the file names
        flight = read_flight(folder)
    given = read_detections(out / "detections.csv", flight)
    assert {n: len(d) for n, d in given.items()} == {**dict(zip(names, [2, 3, 4])), "frame_00120.png": 0}
    assert given[names[2]].sources.tolist() == ["model"] * 4
    # annotated images: same size, the model's windows in red (BGR 0,0,255), a legend panel
    assert sorted(p.name for p in (out / "images").iterdir()) == sorted(names)
    ann = cv2.imread(str(out / "images" / names[0]))
    assert ann.shape == (H, W, 3)
    b, g, r = (int(v) for v in ann[55, 20])  # the left edge of the first window
    assert r > 200 and b < 100 and g < 100
    assert tuple(ann[55, 100]) == (255, 255, 255)  # the third window was not found: no line on its edge
    assert not list(out.rglob(".*.tmp"))


def test_postprocessing_batches_the_network_and_adds_template_windows(tmp_path, folder):
    cfg = cfg_for(tmp_path, folder, "batch_size=8", "save_images=false",
                  postproc={"_target_": "tests.helpers.fake_detectors.FakePostprocessor"})
    with pytest.warns(PredictWarning):
        doc = run_predict(cfg)
    assert FakeBatchDetector.batches == [3]
    assert doc["windows"] == {"total": 12, "by_source": {"model": 9, "template": 3}}
    back = read_detections_csv(tmp_path / "out" / "detections.csv")
    assert back["frame_00110.png"].sources.tolist() == ["model"] * 4 + ["template"]
    assert not (tmp_path / "out" / "images").exists()


def test_progress_counts_images_through_the_network(tmp_path, folder, monkeypatch):
    """The bar advances per image once its batch has been inferred, and reaches its total."""
    seen = []

    def recording_bar(it, total, desc, enabled, unit="it"):
        assert enabled and desc == "predicting" and unit == "image"
        for k, item in enumerate(it):
            yield item
            # the caller is done with item k: it and every readable item before it were inferred
            readable = sum(1 for _, img, _, _ in seen + [item] if img is not None)
            assert sum(FakeBatchDetector.batches) >= readable
            seen.append(item)
        seen.append(("end", total, None, None))

    monkeypatch.setattr(predict_module, "progress_bar", recording_bar)
    with pytest.warns(PredictWarning):
        run_predict(cfg_for(tmp_path, folder, "batch_size=2", "progress=true", "save_images=false"))
    assert FakeBatchDetector.batches == [2, 1]
    order = [name for name, *_ in seen[:-1]]
    # the unreadable file is counted when read; the third image only after the last batch ran
    assert order == ["frame_00090.png", "frame_000100.png", "frame_00120.png", "frame_00110.png"]
    assert seen[-1][:2] == ("end", 4) and len(seen) - 1 == 4  # all four inputs counted, as announced


def test_glob_and_single_image(tmp_path, folder):
    (folder / "sub").mkdir()
    write_rgb(folder / "sub" / "frame_00090.png", facade(2))
    doc = run_predict(cfg_for(tmp_path, f"{folder}/**/frame_00090.png", "save_images=false"))
    # same file name in two folders: names relative to the common folder keep them apart
    assert [im["file_name"] for im in doc["images"]] == ["frame_00090.png", "sub/frame_00090.png"]
    assert doc["skipped"] == []
    one = run_predict(cfg_for(tmp_path, folder / "frame_00110.png"))
    assert [im["file_name"] for im in one["images"]] == ["frame_00110.png"]
    assert (tmp_path / "out" / "images" / "frame_00110.png").is_file()


def test_video_frames_with_stride(tmp_path):
    clip = None
    for name, fourcc in (("clip.mp4", "mp4v"), ("clip.avi", "MJPG")):
        wr = cv2.VideoWriter(str(tmp_path / name), cv2.VideoWriter_fourcc(*fourcc), 10, (W, H))
        if wr.isOpened():
            for k in range(5):
                wr.write(cv2.cvtColor(facade(2 + k % 3), cv2.COLOR_RGB2BGR))
            wr.release()
            clip = tmp_path / name
            break
    if clip is None:
        pytest.skip("no video codec available to OpenCV")
    doc = run_predict(cfg_for(tmp_path, clip, "video_stride=2", "postproc=off", "video_output=png"))
    names = [im["file_name"] for im in doc["images"]]
    assert names == ["clip_000000.png", "clip_000002.png", "clip_000004.png"]
    assert sorted(p.name for p in (tmp_path / "out" / "images").iterdir()) == names
    assert [len(d) for d in read_detections_csv(tmp_path / "out" / "detections.csv").values()] == [1, 3, 2]
    # by default: one annotated video beside the JSON and CSV, no PNG per frame
    doc = run_predict(cfg_for(tmp_path, clip, "video_stride=2", "postproc=off"))
    out = tmp_path / "out"
    assert doc["files"]["videos"] == [{"source": clip.name, "file": f"{clip.stem}_windows.mp4", "frames": 3}]
    assert doc["files"]["images"] is None and not (out / "images").exists()  # the PNG run's images replaced
    cap = cv2.VideoCapture(str(out / f"{clip.stem}_windows.mp4"))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    assert len(frames) == 3 and frames[0].shape[:2] == (H, W)
    assert abs(cap.get(cv2.CAP_PROP_FPS) - 5.0) < 0.01  # 10 fps over a stride of 2
    assert [len(d) for d in read_detections_csv(out / "detections.csv").values()] == [1, 3, 2]


def test_bad_source_and_inputs(tmp_path, folder):
    with pytest.raises(SystemExit, match="is not an image, a video, a folder or a glob"):
        run_predict(cfg_for(tmp_path, tmp_path / "nope"))
    with pytest.raises(SystemExit, match="matches no image"):
        run_predict(cfg_for(tmp_path, f"{tmp_path}/*.tif"))
    with pytest.raises(SystemExit, match="checkpoint .*missing.ckpt not found"):
        run_predict(cfg_for(tmp_path, folder, f"ckpt={tmp_path / 'missing.ckpt'}"))
    assert [i.name for i in list_inputs(folder)][:3] == ["frame_00090.png", "frame_000100.png", "frame_00110.png"]


def test_bare_path_and_help(tmp_path):
    from windowcount.cli.main import task_argv

    assert task_argv("predict", ["photos/", "postproc=off"]) == ["source='photos/'", "postproc=off"]
    r = subprocess.run([sys.executable, "-m", "windowcount", "predict", "--help"], capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "windowcount predict" in r.stdout and "video_stride=" in r.stdout and "Examples:" in r.stdout
    assert "sequence=" not in r.stdout  # only predict's keys


def test_shipped_model_finds_windows_on_real_facades(tmp_path, shared_data):
    from windowcount.config import CHECKPOINT_DIR
    from windowcount.models.checkpoint import find_shipped_checkpoint

    base = shared_data / "cmp_facade" / "base"
    picks = [base / "cmp_b0001.jpg", base / "cmp_b0342.jpg"]
    if not all(p.is_file() for p in picks) or find_shipped_checkpoint(CHECKPOINT_DIR) is None:
        pytest.skip("cmp_facade images or the shipped model not found")
    src = tmp_path / "cmp"
    src.mkdir()
    for p in picks:
        shutil.copy(p, src / p.name)
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("predict", overrides=[f"source={src}", f"output_dir={tmp_path / 'out'}", "progress=false"])
    doc = run_predict(cfg)
    anns = json.loads((tmp_path / "out" / "predictions.json").read_text())
    per_image = np.bincount([a["image_id"] for a in anns], minlength=3)[1:]
    assert per_image[0] >= 20 and per_image[1] >= 3, per_image  # cmp_b0001 shows a few dozen windows
    assert doc["provenance"]["model"]["sha256"] and all(a["score"] >= 0.4 or a["source"] == "template" for a in anns)
    assert (tmp_path / "out" / "images" / "cmp_b0001.jpg").is_file()


# ----------------------------------------------------------------------------- the output folder (issue 15)
class BrokenDetector(FakeBatchDetector):
    """Loads, then fails on the first batch: a rerun that stops half-way."""

    def predict_batch(self, images, **kwargs):
        raise RuntimeError("out of memory")


@pytest.mark.parametrize("blocked", ["out", "out/images"])
def test_an_output_folder_in_the_way_stops_before_the_detector_loads(tmp_path, folder, blocked):
    (tmp_path / blocked).parent.mkdir(parents=True, exist_ok=True)
    (tmp_path / blocked).write_text("a file where a folder goes")
    cfg = cfg_for(tmp_path, folder)
    with pytest.raises(SystemExit, match=re.escape(f"predict: output_dir {tmp_path / 'out'} is not writable "
                                                   f"({tmp_path / blocked} is a file, not a folder)")):
        run_predict(cfg)
    assert FakeBatchDetector.loaded == [] and FakeBatchDetector.batches == []


def test_a_failed_rerun_keeps_the_earlier_run_whole_and_a_good_one_replaces_it(tmp_path, folder, caplog):
    """No lost results (issue 33): a rerun that fails (a missing checkpoint, a detector that runs
    out of memory) leaves the earlier run's files as they were; one that succeeds replaces exactly
    the files predict owns (its record names its images), the rest stays."""
    with pytest.warns(PredictWarning):
        run_predict(cfg_for(tmp_path, folder, "postproc=off"))
    out = tmp_path / "out"
    earlier = {"frame_00090.png", "frame_000100.png", "frame_00110.png"}
    assert {p.name for p in (out / "images").iterdir()} == earlier
    (out / "notes.txt").write_text("mine")
    (out / "images" / "mine.png").write_bytes(b"not predict's")
    (out / "images" / "frame_00111.png").write_bytes(b"no record names it")
    before = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    other = tmp_path / "other"
    other.mkdir()
    write_rgb(other / "b.png", facade(2))
    for bad in ("detector._target_=tests.pipelines.test_predict.BrokenDetector", f"ckpt={tmp_path / 'missing.safetensors'}"):
        with pytest.raises((RuntimeError, SystemExit)):
            run_predict(cfg_for(tmp_path, other, "postproc=off", bad))
        assert {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    with caplog.at_level("INFO", logger="predict"):
        run_predict(cfg_for(tmp_path, other, "postproc=off"))
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [
        "detections.csv", "images/b.png", "images/frame_00111.png", "images/mine.png", "notes.txt", "predict.json",
        "predictions.json"]
    msg = " ".join(r.getMessage() for r in caplog.records)
    assert "replaced predictions.json, predict.json, detections.csv and 3 files under images/ of an earlier run" in msg


def test_a_rerun_on_its_own_annotated_images_keeps_them(tmp_path, folder):
    with pytest.warns(PredictWarning):
        run_predict(cfg_for(tmp_path, folder, "postproc=off"))
    images = tmp_path / "out" / "images"
    doc = run_predict(cfg_for(tmp_path, images, "postproc=off"))  # the inputs are the earlier run's outputs
    assert len(doc["images"]) == 3 and {p.name for p in images.iterdir()} >= {"frame_00090.png", "frame_00110.png"}


def test_a_list_of_sources_gives_every_file_once(tmp_path):
    """`windowcount predict a.jpg b/c.png a.jpg` (several bare paths: source=[...]): all of them."""
    import cv2
    import numpy as np
    from windowcount.pipelines.predict import list_inputs

    (tmp_path / "b").mkdir()
    for p in (tmp_path / "a.jpg", tmp_path / "b" / "c.png", tmp_path / "b" / "d.png"):
        cv2.imwrite(str(p), np.zeros((8, 8, 3), np.uint8))
    items = list_inputs([str(tmp_path / "a.jpg"), str(tmp_path / "b"), str(tmp_path / "a.jpg")])
    assert [i.name for i in items] == ["a.jpg", "b/c.png", "b/d.png"]
    assert [i.name for i in list_inputs(str(tmp_path / "b"))] == ["c.png", "d.png"]  # one source as before
    with pytest.raises(FileNotFoundError, match="empty list"):
        list_inputs([])
    with pytest.raises(FileNotFoundError, match="is not an image, a video"):
        list_inputs([str(tmp_path / "a.jpg"), str(tmp_path / "nope.jpg")])


def test_device_is_checked_and_says_what_would_give_a_gpu(monkeypatch):
    """device=cpu|cuda|auto for every task that runs the network: auto falls back to the CPU,
    cuda where the backend has none is an error naming what would give it."""
    import onnxruntime as ort
    import torch
    from windowcount.models.backends import resolve_device

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(ort, "get_available_providers", lambda: ["CPUExecutionProvider"])
    for backend in ("torch", "onnxruntime", "openvino"):
        assert resolve_device("cpu", backend) == "cpu" and resolve_device("auto", backend) == "cpu"
    with pytest.raises(ValueError, match="torch sees no CUDA GPU"):
        resolve_device("cuda", "torch")
    with pytest.raises(ValueError, match="no CUDA provider \\(the onnxruntime-gpu package gives it"):
        resolve_device("cuda", "onnxruntime")
    with pytest.raises(ValueError, match="backend=openvino runs on the CPU here"):
        resolve_device("cuda", "openvino")
    with pytest.raises(ValueError, match="unknown device 'gpu'; expected one of cpu|cuda|auto"):
        resolve_device("gpu", "torch")
    monkeypatch.setattr(ort, "get_available_providers", lambda: ["CUDAExecutionProvider", "CPUExecutionProvider"])
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto", "onnxruntime") == resolve_device("cuda", "torch") == "cuda"


def test_verbose_prints_a_line_per_image_and_the_last_line_the_time(tmp_path, folder, capsys):
    with pytest.warns(PredictWarning):
        doc = run_predict(cfg_for(tmp_path, folder, "postproc=off", "verbose=true"))
    lines = capsys.readouterr().out.splitlines()
    per = [ln for ln in lines if re.match(r"^\S+\.png: \d+ windows? \(\d+ ms\)$", ln)]
    assert len(per) == len(doc["images"])
    assert re.match(rf"^predict: {len(doc['images'])} images, \d+ windows .* ms per image -> ", lines[-1])


def test_a_recursive_glob_through_a_symlink_loop_gives_each_file_once(tmp_path):
    import cv2
    import numpy as np
    from windowcount.pipelines.predict import list_inputs

    (tmp_path / "a").mkdir()
    cv2.imwrite(str(tmp_path / "a" / "x.jpg"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "a" / "up").symlink_to("..")  # a link back to its parent: glob walks it 40 deep
    assert [i.name for i in list_inputs(str(tmp_path / "**" / "*.jpg"))] == ["x.jpg"]
