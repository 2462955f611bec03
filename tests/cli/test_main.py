"""The one command: task dispatch, per-task help, bare paths, run folders, export."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from windowcount.cli.main import SUMMARY, task_argv
from windowcount.cli.tasks import TASKS
from windowcount.config import CHECKPOINT_DIR, CONFIG_DIR

ENV = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1"}


def wc(*args, cwd):
    return subprocess.run([sys.executable, "-m", "windowcount", *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=300)


def test_every_task_has_a_summary_a_config_and_a_help():
    assert set(TASKS) == set(SUMMARY) == {"train", "evaluate", "count", "predict", "synthesize", "export", "stats", "show", "calibrate"}
    for task in TASKS:
        help_file = CONFIG_DIR / "hydra" / "help" / f"{task}.yaml"
        assert help_file.is_file(), help_file
        text = help_file.read_text()
        assert text.count(f"    windowcount {task} ") >= 2, f"{task}: two examples"


def test_bare_path_is_the_task_input():
    assert task_argv("count", ["flights/f1", "mapping=paper", "-m"]) == ["sequence='flights/f1'", "mapping=paper", "-m"]
    assert task_argv("predict", ["photos/"]) == ["source='photos/'"]
    assert task_argv("stats", ["data=cmp"]) == ["data=cmp"]
    assert task_argv("evaluate", ["~data", "+x=1", "--cfg", "job", "m.safetensors"]) == ["~data", "+x=1", "--cfg", "job", "ckpt='m.safetensors'"]


def test_bare_paths_with_hydra_syntax_survive_the_parser():
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for path in ["photos/[ab]*.jpg", "a,b (1)/x's.png", "/tmp/two words/f.mp4"]:
        (arg,) = task_argv("predict", [path])
        assert parser.parse_override(arg).value() == path


def test_missing_input_is_named_not_a_traceback(tmp_path):
    for task, key in (("count", "sequence"), ("predict", "source"), ("export", "ckpt")):
        r = wc(task, cwd=tmp_path)
        assert r.returncode != 0 and f"give {key}=" in r.stderr and "Traceback" not in r.stderr, (task, r.stderr[-500:])


def test_usage_and_unknown_task(tmp_path):
    r = wc(cwd=tmp_path)
    assert r.returncode == 0 and all(t in r.stdout for t in TASKS)
    r = wc("detect", cwd=tmp_path)
    assert r.returncode == 2 and "unknown task 'detect'" in r.stderr


def test_task_help_lists_only_its_keys(tmp_path):
    r = wc("count", "--help", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "sequence=DIR" in r.stdout and "detections=FILE" in r.stdout and "Examples:" in r.stdout
    assert "data=" not in r.stdout and "trainer" not in r.stdout  # Hydra's generic group list is gone
    r = wc("stats", "--help", cwd=tmp_path)
    assert "data=NAME" in r.stdout and "sequence=" not in r.stdout
    assert list(tmp_path.iterdir()) == []  # help writes nothing


def test_output_dir_is_the_run_folder(tmp_path):
    """With output_dir= given, nothing (no outputs/) appears in the working folder."""
    cwd, out = tmp_path / "cwd", tmp_path / "out"
    cwd.mkdir()
    r = wc("count", "sequence=" + str(tmp_path / "absent"), f"output_dir={out}", cwd=cwd)
    assert r.returncode != 0 and "absent" in (r.stderr + r.stdout)
    assert list(cwd.iterdir()) == []
    assert (out / ".hydra" / "config.yaml").is_file()  # Hydra's record of the run is in the output folder


def test_export_safetensors_roundtrip(tmp_path):
    import numpy as np

    from windowcount.models.detector import WindowDetector

    src = CHECKPOINT_DIR / "window_detector.safetensors"
    if not src.is_file():
        pytest.skip("no shipped model")
    r = wc("export", str(src), f"out={tmp_path / 'm'}", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "m.safetensors"
    assert out.is_file() and (tmp_path / "m.yaml").is_file()
    assert oct(out.stat().st_mode & 0o777) in ("0o644", "0o664")  # readable by others, not 0600
    img = (np.random.default_rng(0).integers(0, 255, (96, 128, 3))).astype(np.uint8)
    a = WindowDetector.from_checkpoint(src).predict(img, score_threshold=0.0)
    b = WindowDetector.from_checkpoint(out).predict(img, score_threshold=0.0)
    assert np.allclose(a.quads, b.quads) and np.allclose(a.scores, b.scores)


def test_export_rejects_unknown_format_and_missing_file(tmp_path):
    r = wc("export", "ckpt=" + str(tmp_path / "none.ckpt"), f"out={tmp_path / 'm'}", cwd=tmp_path)
    assert r.returncode != 0 and "none.ckpt" in r.stderr
    src = CHECKPOINT_DIR / "window_detector.safetensors"
    r = wc("export", f"ckpt={src}", f"out={tmp_path / 'm'}", "format=tflite", cwd=tmp_path)
    assert r.returncode != 0 and "export: format='tflite' is not one of safetensors | onnx" in r.stderr


def test_export_onnx(tmp_path):
    src = CHECKPOINT_DIR / "window_detector.safetensors"
    r = wc("export", f"ckpt={src}", f"out={tmp_path / 'm.onnx'}", "format=onnx", "onnx.long_side=128", cwd=tmp_path)
    try:
        import onnx
    except ImportError:
        assert r.returncode != 0 and "needs the onnx package" in r.stderr
        return
    assert r.returncode == 0, r.stderr
    model = onnx.load(str(tmp_path / "m.onnx"))
    assert [o.name for o in model.graph.output][:2] == ["heatmaps", "tags"]


def test_scripts_are_thin_wrappers():
    root = Path(__file__).resolve().parents[2]
    for name in ("train.py", "evaluate.py", "count.py"):
        text = (root / name).read_text()
        assert "run_task(" in text and len(text.splitlines()) <= 30, name


def test_a_renamed_model_option_gets_a_clear_message(tmp_path):
    from windowcount.cli.main import renamed_option, run_task

    assert renamed_option(["model=paper", "data=cmp"]) is None
    assert "use model=shufflenet_small" in renamed_option(["data=cmp", "model=shipped"])
    assert "use model=shufflenet_small" in renamed_option(["-m", "model=paper,shipped"])  # inside a sweep
    assert renamed_option(["+model=shipped"]) is not None
    assert renamed_option(["data=shipped"]) is None  # another group's option of that name is not renamed
    assert run_task("train", ["model=shipped", f"output_dir={tmp_path}"], prog="train.py") == 2
    assert not any(tmp_path.iterdir())  # stopped before any work


def test_export_writes_codec_overrides_into_the_yaml_and_checks_them(tmp_path):
    import yaml

    src = CHECKPOINT_DIR / "window_detector.safetensors"
    if not src.is_file():
        pytest.skip("no shipped model")
    r = wc("export", f"ckpt={src}", f"out={tmp_path / 'm'}", "+codec.center_threshold=0.1", "+codec.snap_radius=0.3", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    codec = yaml.safe_load((tmp_path / "m.yaml").read_text())["codec"]
    original = yaml.safe_load(src.with_suffix(".yaml").read_text())["codec"]
    assert codec == {**original, "center_threshold": 0.1, "snap_radius": 0.3}
    r = wc("export", f"ckpt={src}", f"out={tmp_path / 'n'}", "+codec.centre_threshold=0.1", cwd=tmp_path)
    assert r.returncode != 0 and "centre_threshold" in r.stderr and not (tmp_path / "n.yaml").exists()
    r = wc("export", f"ckpt={src}", f"out={tmp_path / 'o'}", "+codec.decoder=sideways", cwd=tmp_path)
    assert r.returncode != 0 and "decoder must be one of" in r.stderr


def test_several_bare_paths_are_all_processed():
    """`windowcount predict photos/*.jpg` unquoted (the shell expands it) and `windowcount count A B`:
    every path, never only the last."""
    from windowcount.cli.main import flight_folder_names

    assert task_argv("predict", ["a.jpg", "score_threshold=0.3", "b.jpg", "c d.jpg"]) == [
        "source=['a.jpg','b.jpg','c d.jpg']", "score_threshold=0.3"]
    assert flight_folder_names(["card1/DJI_0001.MP4", "card2/DJI_0001.MP4", "flights/f1", "other/f1/", "x/f1"]) == [
        "card1_DJI_0001", "card2_DJI_0001", "flights_f1", "other_f1", "x_f1"]
    assert flight_folder_names(["a/f", "a/f"]) == ["a_f", "a_f-2"]


def test_count_of_several_flights_gives_a_folder_each_and_one_table(tmp_path, capsys):
    import json
    import shutil
    import warnings

    from windowcount.cli.main import run_task
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    from tests.helpers.count_flights import write_small_flight

    one = write_small_flight(tmp_path / "card1")
    two = tmp_path / "card2" / one.name
    shutil.copytree(one, two)  # the same flight on a second card: alike names, distinct folders
    det = gt_detections_csv(one, tmp_path / "gt.csv")
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = run_task("count", [str(one), str(two), str(tmp_path / "missing"), f"detections={det}", f"output_dir={out}",
                                "progress=false", "panorama.enabled=false", "detections_sheet.enabled=false",
                                "report.enabled=false", "mapping.border_px=0.0"])
    assert rc == 1  # one flight failed; the others were counted
    docs = [json.loads((out / f"card{k}_{one.name}" / "count.json").read_text()) for k in (1, 2)]
    assert docs[0]["windows"] == docs[1]["windows"] > 0 and docs[0]["sequence"] != docs[1]["sequence"]
    printed = capsys.readouterr().out.splitlines()
    table = printed[printed.index(next(ln for ln in printed if ln.startswith("flight "))):]
    assert len(table) == 4 and table[1].startswith(str(one)) and f" {docs[0]['windows']} " in table[1]
    assert "failed: count: flight folder" in table[3]


def test_export_finds_a_shipped_model_by_name_and_says_where_it_looked(tmp_path):
    from windowcount.config import CHECKPOINT_DIR
    from windowcount.models.checkpoint import resolve_checkpoint
    from windowcount.pipelines.export import export_from_config
    from omegaconf import OmegaConf

    assert resolve_checkpoint("window_detector.safetensors", CHECKPOINT_DIR) == CHECKPOINT_DIR / "window_detector.safetensors"
    assert resolve_checkpoint("source_fpn.safetensors", CHECKPOINT_DIR) == CHECKPOINT_DIR / "pretrained" / "source_fpn.safetensors"
    with pytest.raises(FileNotFoundError, match=r"nope.safetensors not found \(looked for nope.safetensors, .*checkpoints/nope"):
        resolve_checkpoint("nope.safetensors", CHECKPOINT_DIR)
    cfg = OmegaConf.create({"ckpt": "window_detector.safetensors", "out": str(tmp_path / "copy.safetensors"),
                            "format": "safetensors", "codec": {}, "paths": {"checkpoint_dir": str(CHECKPOINT_DIR)}})
    assert export_from_config(cfg) == tmp_path / "copy.safetensors" and (tmp_path / "copy.yaml").is_file()
    cfg.ckpt = "nope.safetensors"
    with pytest.raises(SystemExit, match=r"^export: checkpoint nope.safetensors not found \(looked for"):
        export_from_config(cfg)


def test_missing_data_names_the_keys_and_the_folder(tmp_path):
    from windowcount.datasets.base import instantiate_dataset

    node = {"_target_": "windowcount.datasets.cmp.CmpFacade", "root": str(tmp_path / "cmp_facade")}
    with pytest.raises(SystemExit, match=r"^stats: CmpFacade: root folder .* does not exist; set data.root=PATH, or "
                                         r"paths.data_dir=DIR \(default: the FACADE_DATA_DIR environment variable\) "
                                         rf"to the folder that holds cmp_facade/ \(looked in {tmp_path}\)"):
        instantiate_dataset(node, "stats")


def test_a_photo_folder_given_to_count_points_to_predict(tmp_path):
    import cv2
    import numpy as np
    from windowcount.flights.folder import read_flight
    from windowcount.flights.record import FlightError

    for n in ("IMG_A.jpg", "IMG_B.jpg"):
        cv2.imwrite(str(tmp_path / n), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(FlightError, match=rf"no height source.*`windowcount predict {tmp_path}` finds their windows"):
        read_flight(tmp_path)


def test_the_demo_prints_each_step_label_before_its_step(monkeypatch, tmp_path, capsys):
    import json

    import windowcount.pipelines.demo as demo

    def flights(gen, out, sequences, seed):
        print("RENDERING")
        (out / "f").mkdir(parents=True)
        (out / "f" / "truth.json").write_text(json.dumps({"poses": [1], "windows": 1, "storeys": 1, "windows_per_storey": [1],
                                                          "window_to_facade_ratio": 0.1}))
        return [out / "f"]

    def count(flight, out, **kw):
        print("COUNTING")
        return {"windows": 1, "storeys": 1, "windows_per_storey": [1], "window_to_facade_ratio": 0.1}

    monkeypatch.setattr(demo, "generate_flights", flights)
    monkeypatch.setattr(demo, "count_for_metrics", count)
    demo.main(["--out", str(tmp_path)])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("[1/3]") and lines[1] == "RENDERING"
    two = next(i for i, ln in enumerate(lines) if ln.startswith("[2/3]"))
    three = next(i for i, ln in enumerate(lines) if ln.startswith("[3/3]"))
    assert lines[two + 1] == "COUNTING" and lines[three + 1] == "COUNTING"


def test_ctrl_c_ends_with_a_line(monkeypatch, capsys):
    import windowcount.cli.tasks as tasks
    from windowcount.cli.main import run_task

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setitem(tasks.TASKS, "stats", interrupted)
    assert run_task("stats", []) == 130
    assert capsys.readouterr().err.strip() == "windowcount stats: interrupted"
