"""count ... corrections=FILE end to end on a small synthetic flight (ground-truth boxes): a box a
person adds brings back a window the boxes missed, a removed window stays out on a rerun and
when corrected again, and the rest keep their ids; the terminal's summary lines say so."""
import hashlib
import json
import warnings

import numpy as np
import pytest
from windowcount.detections_csv import write_detections_csv
from windowcount.pipelines.counting_pipeline import build_count_report, run_count, summary_lines
from windowcount.structures import Detections

from tests.helpers.count_flights import count_cfg, write_small_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    root = tmp_path_factory.mktemp("corr")
    seq = write_small_flight(root)
    return seq, gt_detections_csv(seq, root / "gt.csv")


def _run(**over):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_count(count_cfg(**{"mapping.border_px": 0.0, "panorama.enabled": False,
                                      "detections_sheet.enabled": False, **over}))


def test_an_added_box_brings_back_a_missed_window(flight, tmp_path):
    seq, det = flight
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = build_count_report(count_cfg(sequence=seq, detections=det, **{"mapping.border_px": 0.0}))
    res = full.result
    target = int(np.argmax(res.support))  # the best-seen window: its boxes, every frame
    names = list(full.flight.images)
    # the boxes without that window's: it is missed
    missed, k = {}, 0
    kept_out = []
    for n in names:
        d = full.detections[n]
        mine = res.labels[k:k + len(d)] == target
        k += len(d)
        missed[n] = Detections(d.quads[~mine], d.scores[~mine], d.sources[~mine])
        kept_out += [(n, b) for b in d.boxes[mine]]
    csv = write_detections_csv(tmp_path / "missed.csv", missed)
    out = tmp_path / "out"
    before = _run(sequence=seq, detections=csv, output_dir=out)
    assert before["windows"] == full.windows - 1
    # a person draws it on two frames where it was whole
    add = [{"frame": n, "box": [round(float(v), 1) for v in b]} for n, b in kept_out[1:3]]
    corr = tmp_path / "corrections.json"
    corr.write_text(json.dumps({"add": add}))
    after = _run(sequence=seq, detections=csv, output_dir=out, corrections=corr)
    assert after["windows"] == full.windows and after["storeys"] == full.storeys
    new = [w for w in after["unique_windows"] if "user" in w["sources"]]
    assert len(new) == 1 and new[0]["sources"]["user"] == 2
    assert new[0]["id"] == max(w["id"] for w in before["unique_windows"]) + 1  # a new id after the others
    assert {w["id"] for w in after["unique_windows"]} - {new[0]["id"]} == {w["id"] for w in before["unique_windows"]}
    c = after["corrections"]
    assert c["added"] == add and c["removed"] == [] and c["before"]["windows"] == before["windows"]
    # detections.csv of the corrected run holds the user boxes; counted again with the same file, once
    again = _run(sequence=seq, detections=out / "detections.csv", output_dir=tmp_path / "again", corrections=corr)
    assert again["windows"] == after["windows"]
    assert [w["sources"].get("user") for w in again["unique_windows"] if "user" in w["sources"]] == [2]


def test_removals_stay_out_on_a_rerun_and_when_corrected_again(flight, tmp_path):
    seq, det = flight
    out = tmp_path / "out"
    first = _run(sequence=seq, detections=det, output_dir=out)
    ids = [w["id"] for w in first["unique_windows"]]
    sha = hashlib.sha256((out / "count.json").read_bytes()).hexdigest()
    corr = tmp_path / "c1.json"
    corr.write_text(json.dumps({"remove": [ids[0]], "sha256": sha}))
    one = _run(sequence=seq, detections=det, output_dir=out, corrections=corr)
    rerun = _run(sequence=seq, detections=det, output_dir=out, corrections=corr)  # the same command twice
    assert one["windows"] == rerun["windows"] == first["windows"] - 1
    assert [w["id"] for w in rerun["unique_windows"]] == ids[1:]
    assert rerun["corrections"]["count_json_sha256"] == sha  # still the count the ids are from
    # the corrected count's page corrected again: both windows out, the counts before are the first run's
    sha2 = hashlib.sha256((out / "count.json").read_bytes()).hexdigest()
    corr2 = tmp_path / "c2.json"
    corr2.write_text(json.dumps({"remove": [ids[1]], "sha256": sha2}))
    two = _run(sequence=seq, detections=det, output_dir=out, corrections=corr2)
    assert two["windows"] == first["windows"] - 2 and [w["id"] for w in two["unique_windows"]] == ids[2:]
    assert [w["id"] for w in two["corrections"]["removed_windows"]] == [ids[0], ids[1]]
    assert two["corrections"]["before"]["windows"] == first["windows"]
    assert sum(r["reason"] == "removed" for r in two["fusion"]["rejected"]) == 2


def test_a_bad_corrections_file_stops_before_the_folder_is_cleared(flight, tmp_path):
    seq, det = flight
    out = tmp_path / "out"
    _run(sequence=seq, detections=det, output_dir=out)
    corr = tmp_path / "bad.json"
    corr.write_text(json.dumps({"remove": [999]}))
    with pytest.raises(SystemExit, match=r"window id\(s\) \[999\] are not in"):
        _run(sequence=seq, detections=det, output_dir=out, corrections=corr)
    assert (out / "count.json").is_file()  # the earlier good count is still there
    corr.write_text(json.dumps({"add": [{"frame": "nope.png", "box": [1, 1, 20, 20]}]}))
    with pytest.raises(SystemExit, match="'nope.png' is not a frame of this flight"):
        _run(sequence=seq, detections=det, output_dir=out, corrections=corr)


def test_the_terminal_summary_numbers_storeys_from_1_and_points_to_the_page(flight, tmp_path, capsys):
    seq, det = flight
    out = tmp_path / "out"
    doc = _run(sequence=seq, detections=det, output_dir=out)
    printed = capsys.readouterr().out.splitlines()
    per = ", ".join(f"{k + 1}: {n} window{'s' if n != 1 else ''}" for k, n in enumerate(doc["windows_per_storey"]))
    assert printed[1] == f"storeys (1 = lowest): {per}"
    assert printed[2].startswith("confidence: ") and f"of {doc['windows']} windows" in printed[2]
    assert printed[-1].startswith(f"report: {out / 'report.html'} ")
    assert sum(p.startswith("warning: ") for p in printed) == len(doc["warnings"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep = build_count_report(count_cfg(sequence=seq, detections=det, **{"mapping.border_px": 0.0}))
    assert not any(line.startswith("report: ") for line in summary_lines(rep, tmp_path / "elsewhere"))  # no page there


def test_a_flight_of_too_many_frames_is_counted_on_an_even_subset(flight, tmp_path):
    """Thousands of frames (5,000 took 457 s): at most max_frames, evenly spaced, and said."""
    seq, det = flight
    doc = _run(sequence=seq, detections=det, output_dir=tmp_path / "out", max_frames=5)
    assert doc["frames"] == 5
    assert any("12 frames; 5 evenly spaced along the flight are counted (max_frames=5" in w for w in doc["warnings"])
    names = list(doc["heights_m"])
    assert names[0].endswith("_000_000100.png") and doc["windows"] > 0
    full = _run(sequence=seq, detections=det, output_dir=tmp_path / "all")
    assert full["frames"] == 12 and not any("evenly spaced" in w for w in full["warnings"])
