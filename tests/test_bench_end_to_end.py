"""benchmarks/bench_end_to_end.py without running anything: arguments, results read from the files
the children write, medians of fake timings, the Markdown table."""
import json

import pytest

from benchmarks import bench_end_to_end as bench


def test_parse_args_defaults_and_choices():
    a = bench.parse_args([])
    assert a.backends == ["torch"] and a.repeat == 1 and a.limit is None and a.flights == list(bench.FLIGHTS)
    assert a.count and a.evaluate and a.startup and a.out.endswith("bench_end_to_end.json")
    a = bench.parse_args(["--backends", "torch", "onnxruntime", "openvino", "--repeat", "3", "--limit", "5",
                          "--flights", "002_new", "--no-startup"])
    assert a.backends == ["torch", "onnxruntime", "openvino"] and a.repeat == 3 and a.limit == 5
    assert a.flights == ["002_new"] and not a.startup
    for bad in (["--backends", "tensorflow"], ["--repeat", "0"], ["--flights", "004_new"], ["--limit", "0"]):
        with pytest.raises(SystemExit):
            bench.parse_args(bad)


def test_backend_override_follows_the_config(tmp_path):
    with_key, without = tmp_path / "a.yaml", tmp_path / "b.yaml"
    with_key.write_text("task_name: count\nbackend: torch\n")
    without.write_text("task_name: count\n")
    assert bench.backend_override(with_key, "onnxruntime") == "backend=onnxruntime"
    assert bench.backend_override(without, "onnxruntime") == "+backend=onnxruntime"


def test_jobs_pass_backend_limit_and_flights(tmp_path):
    a = bench.parse_args(["--flights", "001_new", "--limit", "7", "--data-root", str(tmp_path),
                          "--override", "+postproc.workers=2"])
    plan = bench.jobs(a, "onnxruntime", tmp_path / "work")
    names = [name for name, *_ in plan]
    assert names == ["startup", "count 001_new", "evaluate cmp test (limit 7)"]
    count_cmd, eval_cmd = plan[1][1], plan[2][1]
    assert f"sequence={tmp_path / '001_new'}" in count_cmd and any(c.endswith("backend=onnxruntime") for c in count_cmd)
    assert "data=cmp" in eval_cmd and "limit=7" in eval_cmd and "progress=false" in eval_cmd
    assert "+postproc.workers=2" in count_cmd and "+postproc.workers=2" in eval_cmd and "+postproc.workers=2" not in plan[0][1]


def test_results_read_from_the_children_files(tmp_path):
    (tmp_path / "count.json").write_text(json.dumps(
        {"frames": 29, "windows": 60, "storeys": 4, "timings_s": {"detect": 1.5, "postproc": 0.25, "note": "x"}}))
    assert bench.count_result(tmp_path) == {"frames": 29, "windows": 60, "storeys": 4,
                                            "timings_s": {"detect": 1.5, "postproc": 0.25}}
    (tmp_path / "metrics.json").write_text(json.dumps(
        {"all": {"ap": 0.81, "precision": 0.9, "recall": 0.8, "accuracy_postproc": 0.85}, "config": {"n_images": 75}}))
    assert bench.evaluate_result(tmp_path) == {"images": 75, "ap": 0.81, "precision": 0.9, "recall": 0.8,
                                               "accuracy_postproc": 0.85}
    log = "noise\nSTARTUP " + json.dumps({"imports_config_s": 0.9, "load_s": 0.3, "detector": "D"}) + "\n"
    assert bench._result("startup", None, log)["load_s"] == 0.3


def _run(wall, windows=60, detect=1.0, rc=0):
    return {"rc": rc, "wall_s": wall, "peak_rss_mib": 500 + wall, "log": "boom" if rc else "",
            "result": {"frames": 29, "windows": windows, "storeys": 4, "timings_s": {"detect": detect}}}


def test_summary_is_the_median_and_flags_disagreeing_repeats():
    row = bench.summarize_runs("count 001_new", "torch", [_run(3.0, detect=1.0), _run(9.0, detect=5.0), _run(4.0, detect=2.0)])
    assert row["wall_s"] == 4.0 and row["peak_rss_mib"] == 509.0 and row["items"] == 29
    assert row["items_per_s"] == round(29 / 4.0, 2) and row["timings_s"] == {"detect": 2.0}
    assert row["results_equal"] and row["failed"] == 0
    assert "pass_items_per_s" not in row  # no frame-pass time in these fakes
    timed = _run(2.0)
    timed["result"]["timings_s"]["frames"] = 1.45
    assert bench.summarize_runs("count 001_new", "torch", [timed])["pass_items_per_s"] == 20.0  # 29 frames in 1.45 s
    start = [{"rc": 0, "wall_s": w, "peak_rss_mib": 300.0, "result": {"imports_config_s": w / 2, "load_s": 0.2, "detector": "D"}}
             for w in (1.0, 1.4)]
    assert bench.summarize_runs("startup", "torch", start)["results_equal"]  # timings differ, the outcome does not
    start[1]["result"]["detector"] = "E"
    assert not bench.summarize_runs("startup", "torch", start)["results_equal"]
    row = bench.summarize_runs("count 001_new", "torch", [_run(3.0), _run(3.0, windows=61), _run(1.0, rc=1)])
    assert not row["results_equal"] and row["failed"] == 1
    failed = bench.summarize_runs("count 001_new", "openvino", [_run(1.0, rc=2)])
    assert "wall_s" not in failed and failed["error"] == "boom"


def test_table_shows_machine_results_stages_and_skips():
    rows = [bench.summarize_runs("count 001_new", "torch", [_run(2.0)]),
            bench.summarize_runs("evaluate cmp test", "onnxruntime", [
                {"rc": 0, "wall_s": 15.0, "peak_rss_mib": 900.0, "result": {"images": 75, "ap": 0.8123, "accuracy_postproc": 0.9}}]),
            bench.summarize_runs("startup", "torch", [
                {"rc": 0, "wall_s": 1.5, "peak_rss_mib": 300.0, "result": {"imports_config_s": 1.0, "load_s": 0.25}}]),
            bench.summarize_runs("count 002_new", "openvino", [_run(1.0, rc=1)]),
            {"run": "all", "backend": "openvino", "skipped": "openvino not installed"}]
    text = bench.format_table({"cpu": "Fake CPU", "cores": 2, "mem_gib": 8.0, "torch": "2.5", "onnxruntime": "1.32.0"}, rows)
    assert text.startswith("Machine: Fake CPU, 2 cores, 8.0 GiB\ntorch 2.5, onnxruntime 1.32.0")
    lines = text.splitlines()
    row = {ln.split("|")[1].strip() + "/" + ln.split("|")[2].strip(): ln for ln in lines if ln.startswith("| ") and "Run" not in ln}
    assert "W 60 / S 4" in row["count 001_new/torch"] and "detect 1.00" in row["count 001_new/torch"]
    assert "| 14.50 |  |" in row["count 001_new/torch"]  # 29 frames in 2 s, no frame-pass time
    assert "AP 0.8123" in row["evaluate cmp test/onnxruntime"] and "| 5.00 |" in row["evaluate cmp test/onnxruntime"]
    assert "load 0.25 s" in row["startup/torch"]
    assert "failed" in row["count 002_new/openvino"] and "skipped" in row["all/openvino"]
