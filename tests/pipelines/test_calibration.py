"""windowcount calibrate end to end with a fake detector (no network) on a tiny two-source set:
the rows equal the metrics computed independently, the files are written, and test splits,
unlabelled flights and unlabelled data are refused."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf, open_dict

from windowcount.config import CONFIG_DIR
from windowcount.eval.detection import evaluate_detections
from windowcount.eval.thresholds import best_f1_threshold
from windowcount.pipelines.calibration import calibrate_from_config, check_calibration_data
from windowcount.structures import Detections, FacadeSample, boxes_to_quads

HERE = "tests.pipelines.test_calibration"


class TwoSources:
    """Images 0-3 source ``a``, 4-7 source ``b``; image i has 2 + i % 3 white windows."""

    def __init__(self, root: str = "", split: str = "val", n: int = 8, labelled: bool = True, **kwargs) -> None:
        self.n, self.labelled = int(n), bool(labelled)

    def __len__(self) -> int:
        return self.n

    def _boxes(self, i: int) -> np.ndarray:
        k = 2 + i % 3
        x = 6 + 30 * np.arange(k)
        return np.stack([x, np.full(k, 8), x + 20, np.full(k, 38)], 1).astype(np.float32)

    def __getitem__(self, i: int) -> FacadeSample:
        img = np.full((50, 130, 3), 20, np.uint8)
        for x1, y1, x2, y2 in self._boxes(i).astype(int):
            cv2.rectangle(img, (x1, y1), (x2 - 1, y2 - 1), (255, 255, 255), -1)
        q = boxes_to_quads(self._boxes(i)) if self.labelled else np.zeros((0, 4, 2))
        return FacadeSample(img, q, f"img{i}.png", "a" if i < 4 else "b", f"f{i}")


class ScoredDetector:
    """Finds the white windows; scores fall with x, so the last window of an image scores low;
    two false positives per image (0.45 and 0.2), and a mislocated window at 0.35."""

    def __init__(self, path: str) -> None:
        self.path = path

    @classmethod
    def from_checkpoint(cls, path: str) -> "ScoredDetector":
        return cls(path)

    def predict(self, image: np.ndarray, long_side=None, window_px=None, flip_tta=False, score_threshold=None) -> Detections:
        n, _, st, _ = cv2.connectedComponentsWithStats((image[..., 0] > 128).astype(np.uint8))
        b = np.stack([st[1:, 0], st[1:, 1], st[1:, 0] + st[1:, 2], st[1:, 1] + st[1:, 3]], 1).astype(np.float32)
        scores = 0.95 - 0.25 * np.arange(len(b))
        extra = np.array([[100, 40, 120, 49], [0, 40, 10, 49], [b[0, 0] + 12, 8, b[0, 2] + 12, 38]], np.float32)
        boxes = np.concatenate([b, extra])
        return Detections(boxes_to_quads(boxes), np.concatenate([scores, [0.45, 0.2, 0.35]]), "model")


def compose_cal(overrides: list[str], labelled: bool = True):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="calibrate", overrides=overrides)
    with open_dict(cfg):
        cfg.data = OmegaConf.create({"_target_": f"{HERE}.TwoSources", "root": "tiny", "split": cfg.data.split,
                                     "labelled": labelled})
        cfg.detector = OmegaConf.create({"_target_": f"{HERE}.ScoredDetector.from_checkpoint", "_partial_": True})
    return cfg


def test_config_defaults():
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="calibrate", overrides=["output_dir=out"])
    assert cfg.data.split == "val" and list(cfg.allowed_splits) == ["val"]
    assert cfg.score_threshold == 0.4 and cfg.iou_threshold == 0.5 and cfg.predict.window_px == 40
    assert cfg.predict.score_threshold == 0.05
    assert set(cfg.data.parts) == {"cmp", "spb"}


def test_rows_files_and_independent_metrics(tmp_path, capsys):
    ck = tmp_path / "model.json"
    ck.write_text("{}")
    out = tmp_path / "run"
    out.mkdir()
    (out / "calibration.md").write_text("an earlier run's table")
    (out / "notes.txt").write_text("mine")
    doc = calibrate_from_config(compose_cal([f"ckpt={ck}", f"output_dir={out}", "progress=false"]))
    on_disk = json.loads((out / "calibration.json").read_text())
    assert on_disk == json.loads(json.dumps(doc))
    assert list(on_disk["rows"]) == ["a", "b", "all"]
    assert on_disk["provenance"]["model"]["file"] == "model.json"
    assert (out / "notes.txt").read_text() == "mine"
    md = (out / "calibration.md").read_text()
    assert md.startswith("| source | images | windows | AP50 | best-F1 thr") and "| all | 8 |" in md
    assert "| all | 8 |" in capsys.readouterr().out

    ds, det = TwoSources(), ScoredDetector("x")
    samples = [ds[i] for i in range(len(ds))]
    preds = [det.predict(s.image) for s in samples]
    for name, idx in (("a", range(4)), ("b", range(4, 8)), ("all", range(8))):
        p, g = [preds[i] for i in idx], [samples[i] for i in idx]
        row = on_disk["rows"][name]
        thr, bp, br, bf = best_f1_threshold(p, g)
        assert (row["best_f1_threshold"], row["best_precision"], row["best_recall"], row["best_f1"]) == pytest.approx((thr, bp, br, bf))
        m = evaluate_detections(p, g, 0.5, 0.4)
        assert row["ap"] == pytest.approx(m["ap"]) and row["n_gt"] == m["n_gt"]
        assert (row["precision"], row["recall"]) == pytest.approx((m["precision"], m["recall"]))
    # the fake's scores put the best threshold above the operating one: 0.45 FP excluded
    assert on_disk["rows"]["all"]["best_f1_threshold"] > 0.45
    assert on_disk["rows"]["all"]["best_f1"] > on_disk["rows"]["all"]["f1"]
    assert on_disk["recommended_threshold"] == on_disk["rows"]["all"]["best_f1_threshold"]


def test_test_split_and_unlabelled_data_are_refused(tmp_path):
    ck = tmp_path / "m.json"
    ck.write_text("{}")
    with pytest.raises(ValueError, match=r"data.split=test: a threshold is a model choice"):
        calibrate_from_config(compose_cal([f"ckpt={ck}", f"output_dir={tmp_path / 'o1'}", "data.split=test"]))
    assert not (tmp_path / "o1").exists()  # refused before any work
    with pytest.raises(ValueError, match="has no labelled window"):
        calibrate_from_config(compose_cal([f"ckpt={ck}", f"output_dir={tmp_path / 'o2'}", "progress=false"], labelled=False))
    assert not (tmp_path / "o2" / "calibration.json").exists()


def test_an_operating_threshold_under_the_decoding_floor_is_refused(tmp_path):
    ck = tmp_path / "m.json"
    ck.write_text("{}")
    with pytest.raises(ValueError, match="below predict.score_threshold"):
        calibrate_from_config(compose_cal([f"ckpt={ck}", f"output_dir={tmp_path / 'o'}", "score_threshold=0.3",
                                           "predict.score_threshold=0.5", "progress=false"]))


def test_bakul_flights_are_refused_by_name():
    flights = "/work/shared/data/iiith_bakul_uav/sample_seq_data/001_new"
    with pytest.raises(ValueError, match="iiith_bakul_uav"):
        check_calibration_data({"split": "val", "root": flights}, ["val"])
    combined = {"split": "val", "root": "/data", "parts": {"cmp": {"root": "cmp_facade"}, "uav": {"root": "iiith_bakul_uav"}}}
    with pytest.raises(ValueError, match="without window labels"):
        check_calibration_data(combined, ["val"])
    check_calibration_data({"split": "val", "root": "/data/cmp_facade"}, ["val"])  # fine


def test_task_is_registered():
    from windowcount.cli.main import SUMMARY, task_argv
    from windowcount.cli.tasks import TASKS

    assert "calibrate" in TASKS and "calibrate" in SUMMARY
    assert task_argv("calibrate", ["m.safetensors", "data=cmp"]) == ["ckpt='m.safetensors'", "data=cmp"]
    help_text = (CONFIG_DIR / "hydra" / "help" / "calibrate.yaml").read_text()
    assert help_text.count("    windowcount calibrate ") >= 2
