"""evaluate.py end to end with a fake detector (no checkpoint, no network) on a tiny dataset."""
import contextlib
import hashlib
import io
import json
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf, open_dict
from pycocotools.coco import COCO

from windowcount.config import CONFIG_DIR, PROJECT_ROOT
from windowcount.pipelines.evaluation import evaluate_from_config
from tests.helpers.fake_detectors import write_fake_checkpoint

FAKE = {
    "detector._target_=tests.helpers.fake_detectors.FakeDetector.from_checkpoint",
}


def compose_eval(overrides):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=overrides)
    with open_dict(cfg):
        cfg.data = OmegaConf.create({"_target_": "tests.helpers.fake_detectors.TinyFacades", "root": "tiny", "split": "test", "n": 9})
        cfg.postproc = OmegaConf.create({"_target_": "tests.helpers.fake_detectors.FakePostprocessor"})
    return cfg


def test_config_defaults():
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=["ckpt=x.ckpt", "output_dir=out"])
    assert cfg.data.split == "test"
    assert cfg.iou_threshold == 0.5 and cfg.score_threshold == 0.4 and cfg.iou_type == "quad"
    assert cfg.detector._target_ == "windowcount.models.detector.WindowDetector.from_checkpoint"
    assert list(cfg.sequences) == []


def test_single_checkpoint(tmp_path, capsys):
    ck = write_fake_checkpoint(tmp_path / "model.json", drop=0.25)
    out = tmp_path / "out"
    cfg = compose_eval([f"ckpt={ck}", f"output_dir={out}", *FAKE, "predict.flip_tta=true", "n_worst=2"])
    doc = evaluate_from_config(cfg)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert set(on_disk) == {"all", "per_building", "coco", "config", "schema_version", "provenance"}
    assert on_disk["provenance"]["model"]["file"] == "model.json"
    assert on_disk["provenance"]["model"]["sha256"] == hashlib.sha256(ck.read_bytes()).hexdigest()
    assert on_disk["provenance"]["config"]["ckpt"] == str(ck)
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints as it loads
        coco = COCO(str(out / "coco_ground_truth.json"))
        results = coco.loadRes(str(out / "predictions_model.json"))
    n_results = len(json.loads((out / "predictions_model.json").read_text()))
    assert len(coco.getImgIds()) == 9 and n_results > 0 and len(results.getAnnIds()) == n_results
    assert set(on_disk["all"]) == {"ap", "ap50_coco", "precision", "recall", "accuracy_model", "accuracy_postproc"}
    assert on_disk["all"]["accuracy_postproc"] == 1.0
    assert 0 < on_disk["all"]["accuracy_model"] < 1
    assert on_disk["config"]["n_images"] == 9 and on_disk["config"]["checkpoints"] == {"model": str(ck)}
    assert on_disk["config"]["predict"]["flip_tta"] is True
    assert doc["all"]["ap"] == on_disk["all"]["ap"]
    printed = capsys.readouterr().out
    assert "**Table I.**" in printed and "**Table II.**" in printed and "building_2" in printed
    assert len(list((out / "worst").glob("*.png"))) == 2


def test_named_checkpoints_side_by_side(tmp_path):
    a = write_fake_checkpoint(tmp_path / "a.json", drop=0.7)
    b = write_fake_checkpoint(tmp_path / "b.json", drop=0.0)
    out = tmp_path / "out"
    cfg = compose_eval([f"+ckpts.pretrained={a}", f"+ckpts.trained={b}", f"output_dir={out}", *FAKE, "limit=4"])
    evaluate_from_config(cfg)
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["checkpoints"]) == ["pretrained", "trained"]
    assert doc["config"]["n_images"] == 4
    assert doc["checkpoints"]["trained"]["all"]["accuracy_model"] > doc["checkpoints"]["pretrained"]["all"]["accuracy_model"]
    header = (out / "table1.csv").read_text().splitlines()[0]
    assert header == ("Building,Images,Windows,pretrained AP,pretrained Precision,pretrained Recall,"
                      "trained AP,trained Precision,trained Recall,"
                      "pretrained COCO AP,pretrained COCO AP50,pretrained COCO AP75,pretrained COCO AR100,"
                      "trained COCO AP,trained COCO AP50,trained COCO AP75,trained COCO AR100")
    assert set(doc["provenance"]["models"]) == {"pretrained", "trained"}
    assert {p.name for p in out.glob("predictions_*.json")} == {"predictions_pretrained.json", "predictions_trained.json"}


def test_counting_sequences(tmp_path):
    seq = tmp_path / "flight1"
    seq.mkdir()
    (seq / "truth.json").write_text(json.dumps({"windows": 10, "storeys": 3}))
    out = tmp_path / "out"
    cfg = compose_eval([f"sequences=[{seq}]", f"output_dir={out}"])
    with open_dict(cfg):
        cfg.counting.count_fn = OmegaConf.create({"_target_": "tests.test_evaluate.fake_count", "_partial_": True})
    doc = evaluate_from_config(cfg)
    assert doc["counting"]["per_flight"]["flight1"]["window_error"] == -1
    assert json.loads((out / "metrics.json").read_text())["counting"]["all"]["storey_exact_rate"] == 1.0


class ShiftedDetector:
    """Finds the tiny dataset's windows exactly, then moves them ``shift`` px right (from a JSON file)."""

    def __init__(self, shift: float) -> None:
        self.shift = shift

    @classmethod
    def from_checkpoint(cls, path: str) -> "ShiftedDetector":
        return cls(float(json.loads(Path(path).read_text())["shift"]))

    def predict(self, image, **kwargs):
        import numpy as np

        from tests.helpers.fake_detectors import find_rectangles
        from windowcount.structures import Detections, boxes_to_quads

        b = find_rectangles(image) + np.float32([self.shift, 0, self.shift, 0])
        return Detections(boxes_to_quads(b), np.linspace(0.9, 0.8, len(b)), "model")


def test_coco_ap_of_perfect_and_shifted_boxes(tmp_path, capsys):
    (tmp_path / "perfect.json").write_text(json.dumps({"shift": 0}))
    (tmp_path / "shifted.json").write_text(json.dumps({"shift": 4}))
    out = tmp_path / "out"
    cfg = compose_eval([f"+ckpts.perfect={tmp_path / 'perfect.json'}", f"+ckpts.shifted={tmp_path / 'shifted.json'}",
                        f"output_dir={out}", "detector._target_=tests.test_evaluate.ShiftedDetector.from_checkpoint",
                        "n_worst=0", "progress=false"])
    doc = evaluate_from_config(cfg)
    perfect, moved = doc["checkpoints"]["perfect"]["coco"], doc["checkpoints"]["shifted"]["coco"]
    assert perfect["ap"] == pytest.approx(1.0) and perfect["ar100"] == pytest.approx(1.0)
    assert moved["ap"] < 0.6 and moved["ap50"] == pytest.approx(1.0) and moved["ap75"] == 0.0
    assert json.loads((out / "metrics.json").read_text())["checkpoints"]["shifted"]["coco"] == moved
    assert "perfect COCO AP" in capsys.readouterr().out  # printed in Table I
    pred = json.loads((out / "predictions_perfect.json").read_text())
    assert json.loads((out / "metrics.json").read_text())["provenance"]["models"]["perfect"]["file"] == "perfect.json"
    n_windows = sum(3 + i % 4 for i in range(9))
    assert len(pred) == n_windows and pred[0]["category_id"] == 1


def fake_count(folder):
    return {"windows": 9, "storeys": 3}


def test_nothing_to_evaluate(tmp_path):
    cfg = compose_eval([f"output_dir={tmp_path}", f"paths.checkpoint_dir={tmp_path / 'none'}"])
    with pytest.raises(ValueError, match="nothing to evaluate"):
        evaluate_from_config(cfg)


def test_default_checkpoint_from_checkpoint_dir(tmp_path):
    d = tmp_path / "ckpts"
    d.mkdir()
    write_fake_checkpoint(d / "shipped.ckpt", drop=0.0)
    out = tmp_path / "out"
    cfg = compose_eval([f"output_dir={out}", f"paths.checkpoint_dir={d}", *FAKE, "limit=2"])
    doc = evaluate_from_config(cfg)
    assert doc["config"]["checkpoints"] == {"shipped": str(d / "shipped.ckpt")}
    assert doc["all"]["accuracy_model"] == 1.0


def test_cli(tmp_path):
    """The real entry point, with the tiny dataset and fake detector given on the command line."""
    ck = write_fake_checkpoint(tmp_path / "m.json", drop=0.2)
    out = tmp_path / "cli"
    env = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "PYTHONPATH": str(PROJECT_ROOT)}
    cmd = [sys.executable, "evaluate.py", f"ckpt={ck}", f"output_dir={out}",
           "~data", "+data._target_=tests.helpers.fake_detectors.TinyFacades", "+data.root=tiny",
           "postproc=off", *FAKE, f"hydra.run.dir={tmp_path / 'hydra'}", "progress=false"]
    r = subprocess.run(cmd, cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "**Table I.**" in r.stdout
    doc = json.loads((out / "metrics.json").read_text())
    # postproc=off: the post-processor returns the model output, so both accuracies agree.
    assert doc["all"]["accuracy_postproc"] == doc["all"]["accuracy_model"]


PREDICT_CALLS: list[dict] = []


def kwargs_recording_factory(path, **kwargs):
    """WindowDetector.from_checkpoint, its predict recording the keyword arguments it is called with."""
    from windowcount.models.detector import WindowDetector

    det = WindowDetector.from_checkpoint(path, **kwargs)
    run = det.predict

    def predict(image, **kw):
        PREDICT_CALLS.append(kw)
        return run(image, **kw)

    det.predict = predict
    return det


@pytest.mark.parametrize("extra", [[], ["predict.flip_tta=true", "predict.tta_scales=[0.75,1.0]"]])
def test_real_detector_checkpoint(tmp_path, extra):
    """The default detector factory on a random-weight checkpoint: the interface, not the accuracy
    (also with test-time flip and scales, which reach ``predict`` from the config)."""
    pytest.importorskip("windowcount.models.detector")
    import torch
    import yaml
    from safetensors.torch import save_file

    from windowcount.models.network import WindowNet

    torch.manual_seed(0)
    cfg = {"name": "rand", "backbone": {"name": "shufflenet_v2", "width": 0.5, "weights": None},
           "head": {"channels": 32, "num_deconv": 2, "shared": True}, "codec": {"input_long_side": 128}}
    net = WindowNet(cfg["backbone"], cfg["head"])
    save_file({k: v.contiguous() for k, v in net.state_dict().items()}, str(tmp_path / "rand.safetensors"))
    (tmp_path / "rand.yaml").write_text(yaml.safe_dump(cfg))
    out = tmp_path / "out"
    PREDICT_CALLS.clear()
    c = compose_eval([f"ckpt={tmp_path / 'rand.safetensors'}", f"output_dir={out}", "limit=2", "n_worst=1",
                      "detector._target_=tests.test_evaluate.kwargs_recording_factory", *extra])
    doc = evaluate_from_config(c)
    assert doc["config"]["n_images"] == 2
    assert len(PREDICT_CALLS) == 2
    for kw in PREDICT_CALLS:  # what reached WindowDetector.predict
        assert kw.get("tta_scales") == ([0.75, 1.0] if extra else None) and kw.get("flip_tta") is bool(extra)
    assert set(doc["all"]) == {"ap", "ap50_coco", "precision", "recall", "accuracy_model", "accuracy_postproc"}
    assert (out / "table1.md").is_file()


# ----------------------------------------------------------------------------- the output folder (issue 15)
LOADED: list[str] = []


def recording_factory(path):
    """FakeDetector.from_checkpoint, recording the model files it is called on."""
    from tests.helpers.fake_detectors import FakeDetector

    LOADED.append(str(path))
    return FakeDetector.from_checkpoint(path)


def broken_factory(path):
    raise RuntimeError(f"{path}: cannot load")


def test_an_output_folder_in_the_way_stops_before_any_model_loads(tmp_path):
    ck = write_fake_checkpoint(tmp_path / "model.json", drop=0.25)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    LOADED.clear()
    cfg = compose_eval([f"ckpt={ck}", f"output_dir={blocker / 'out'}",
                        "detector._target_=tests.test_evaluate.recording_factory"])
    with pytest.raises(SystemExit, match=re.escape(f"evaluate: output_dir {blocker / 'out'} is not writable "
                                                   f"({blocker} is a file, not a folder)")):
        evaluate_from_config(cfg)
    assert LOADED == []
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "worst").write_text("a file where the overlays go")
    cfg = compose_eval([f"ckpt={ck}", f"output_dir={tmp_path / 'out'}",
                        "detector._target_=tests.test_evaluate.recording_factory"])
    with pytest.raises(SystemExit, match=r"out/worst is a file, not a folder"):
        evaluate_from_config(cfg)
    assert LOADED == []


def test_a_rerun_removes_the_earlier_runs_files_first_and_keeps_the_rest(tmp_path, caplog):
    a = write_fake_checkpoint(tmp_path / "a.json", drop=0.5)
    b = write_fake_checkpoint(tmp_path / "b.json", drop=0.0)
    out = tmp_path / "out"
    evaluate_from_config(compose_eval([f"+ckpts.first={a}", f"+ckpts.second={b}", f"output_dir={out}", *FAKE,
                                       "limit=3", "n_worst=2", "progress=false"]))
    assert len(list((out / "worst").glob("*.png"))) == 2 and (out / "predictions_first.json").is_file()
    (out / "notes.md").write_text("mine")
    (out / "worst" / "mine.png").write_bytes(b"not evaluate's")
    (out / "predictions.csv").write_text("not evaluate's either")
    cfg = compose_eval([f"ckpt={b}", f"output_dir={out}", "detector._target_=tests.test_evaluate.broken_factory"])
    with caplog.at_level("INFO"), pytest.raises(RuntimeError, match="cannot load"):
        evaluate_from_config(cfg)
    # the failed rerun left no earlier table, prediction or overlay to pass for its own
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [
        "notes.md", "predictions.csv", "worst/mine.png"]
    msg = " ".join(r.getMessage() for r in caplog.records)
    assert "metrics.json" in msg and "predictions_second.json" in msg and "2 files under worst/" in msg
