"""Typed keys checked before any work (pipelines.task_values): non-numbers, NaN, out-of-range
values, empty lists and sizes that would need gigabytes are one line naming the key."""
import pytest
from windowcount.cli.main import run_task
from windowcount.pipelines.task_values import RULES, check_values

from tests.helpers.count_flights import count_cfg


@pytest.mark.parametrize("over, said", [
    ({"score_threshold": "abc"}, "score_threshold='abc' is not a number; expected a number in [0, 1]"),
    ({"score_threshold": "nan"}, "score_threshold=nan is not a number"),
    ({"score_threshold": 2}, "score_threshold=2 is out of range; expected a number in [0, 1]"),
    ({"score_threshold": -1}, "score_threshold=-1 is out of range"),
    ({"pitch_offset_deg": "abc"}, "pitch_offset_deg='abc' is not a number"),
    ({"facade.width_m": "abc"}, "facade.width_m='abc' is not a number"),
    ({"panorama.max_side": 0}, "panorama.max_side=0 is out of range; expected an integer in [64, 20000]"),
    ({"detections_sheet.cols": 0}, "detections_sheet.cols=0 is out of range"),
    ({"detections_sheet.cell": 100000}, "detections_sheet.cell=100000 is out of range; expected an integer in [32, 2048]"),
    ({"mapping.storey_overlap": -1}, "mapping.storey_overlap=-1 is out of range"),
    ({"mapping.auto_candidates": "[]"}, "mapping.auto_candidates=[] is not a non-empty list"),
    ({"+predict.long_side": -5}, "predict.long_side=-5 is out of range"),
    ({"depth_m": 0.007}, None), ({"depth_m": "auto"}, None), ({"depth_m": 0}, "depth_m=0 is out of range"),
    ({"video.step_m": 0}, "video.step_m=0 is out of range"),
    ({"panorama.max_side": 2.5}, "panorama.max_side=2.5 is not an integer"),
])
def test_count_values(over, said):
    cfg = count_cfg(sequence="x", **over)
    msg = check_values("count", cfg)
    assert (msg is None) if said is None else (msg is not None and msg.startswith("count: ") and said in msg), msg


def test_the_defaults_pass_every_task():
    from windowcount.cli.overrides import _compose

    for task in RULES:
        name = {"synthesize": "synthetic"}.get(task, task)
        assert check_values(task, _compose(name, [])) is None, task


@pytest.mark.parametrize("task, args, said", [
    ("predict", ["x.jpg", "batch_size=0"], "predict: batch_size=0 is out of range"),
    ("predict", ["x.jpg", "video_stride=0"], "predict: video_stride=0 is out of range"),
    ("predict", ["x.jpg", "predict.long_side=100000"], "predict: predict.long_side=100000 is out of range"),
    ("evaluate", ["limit=-1"], "evaluate: limit=-1 is out of range"),
    ("evaluate", ["iou_threshold=5"], "evaluate: iou_threshold=5 is out of range; expected a number in (0, 1]"),
    ("show", ["n=0"], "show: n=0 is out of range"),
    ("synthesize", ["sequences=-3", "out=/tmp/never"], "synthesize: sequences=-3 is out of range"),
    ("count", ["flights/f1", "score_threshold=abc"], "count: score_threshold='abc' is not a number"),
    ("count", ["flights/f1", "missing_telemetry=ignore"], "count: missing_telemetry='ignore' is not one of interpolate | skip"),
    ("count", ["flights/f1", "device=gpu"], "count: device='gpu' is not one of cpu | cuda | auto"),
    ("evaluate", ["iou_type=mask"], "evaluate: iou_type='mask' is not one of quad | box"),
    ("predict", ["x.jpg", "video_output=avi"], "predict: video_output='avi' is not one of mp4 | png"),
    ("export", ["ckpt=x", "out=y", "format=pt"], "export: format='pt' is not one of safetensors | onnx"),
])
def test_the_command_stops_before_any_work(task, args, said, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no run folder is left behind in the checkout
    with pytest.raises(SystemExit) as e:
        run_task(task, args)
    assert said in str(e.value.code)
