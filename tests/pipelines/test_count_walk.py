"""The count's walk through the package reads as its recipe: the pipeline module hands work to
each stage once, in order, and no stage calls back up into it (issue 29; before, it went down
into flights.flight 13 times and mapping.depth 7 times on a Bakul flight)."""
import collections
import warnings

from tests.helpers.call_walk import walk
from tests.helpers.count_flights import count_cfg, write_small_flight

STAGES = ["count_config", "frame_detection", "camera_trajectory", "mapping.counting", "count_summary", "count_report"]


def test_the_pipeline_enters_each_stage_once_and_nothing_calls_back_up(tmp_path):
    from windowcount.pipelines import counting_pipeline as cp
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    fl = write_small_flight(tmp_path)
    cfg = count_cfg(sequence=fl, detections=gt_detections_csv(fl, tmp_path / "gt.csv"), output_dir=tmp_path / "out",
                    depth_m="auto", pitch_source="auto")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w = walk(lambda: cp.build_count_report(cfg), cp.__name__)
    assert w.result.windows > 0
    assert not w.calls_back_up
    entered = collections.Counter(w.handed_to)
    assert all(n == 1 for n in entered.values()), entered
    stages = [m for m in w.handed_to if m.split(".", 1)[1].removeprefix("pipelines.") in STAGES]
    assert [m.split(".", 1)[1].removeprefix("pipelines.") for m in stages] == STAGES
