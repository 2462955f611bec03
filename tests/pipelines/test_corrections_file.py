"""The corrections file of `count ... corrections=FILE` (pipelines.corrections_file): its form
checked before any work (each fault a SystemExit naming the file and what is wrong), the earlier
count.json found (count_json key, output folder, beside the file; sha256 picks among them), the
corrections a rerun's count.json records carried again, and the count.json record of them."""
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from windowcount.pipelines.corrections_file import (
    Corrections,
    check_added_frames,
    corrections_record,
    read_corrections,
)

BOXES = {0: [0.0, 0.0, 1.0, 1.5], 2: [2.0, 0.0, 3.0, 1.5], 5: [0.0, 3.0, 1.0, 4.5]}


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _count(path: Path, boxes=None, corrections=None, windows=None, storeys=2, per_storey=None, pitch="imu") -> str:
    """Write a count.json with windows ``boxes`` ({id: box_m}); return its sha256."""
    boxes = BOXES if boxes is None else boxes
    doc = {"unique_windows": [{"id": i, "box_m": b} for i, b in boxes.items()],
           "windows": len(boxes) if windows is None else windows, "storeys": storeys,
           "windows_per_storey": per_storey if per_storey is not None else [2, 1], "pitch_source": pitch}
    if corrections is not None:
        doc["corrections"] = corrections
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc), encoding="utf-8")
    return _sha(path)


def _corr(path: Path, doc) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    return path


def _fails(path: Path, **kw) -> str:
    with pytest.raises(SystemExit) as e:
        read_corrections(path, **kw)
    msg = str(e.value.code)
    assert msg.startswith("count: corrections file ")
    assert str(path) in msg
    return msg


# --- the file's form -------------------------------------------------------------------------


def test_not_json_names_line_and_column(tmp_path):
    p = _corr(tmp_path / "c.json", '{"remove": [1,\n]}')
    msg = _fails(p)
    assert f"count: corrections file {p}: not JSON (line 2, column 1: Expecting value)" in msg
    assert "expected {" in msg  # the form expected follows


def test_not_an_object(tmp_path):
    msg = _fails(_corr(tmp_path / "c.json", "[1, 2]"))
    assert ": a JSON list, not an object;" in msg
    msg = _fails(_corr(tmp_path / "d.json", '"remove"'))
    assert ": a JSON str, not an object;" in msg


def test_unknown_key_is_named(tmp_path):
    msg = _fails(_corr(tmp_path / "c.json", {"ad": [], "remove": []}))
    assert "unknown key(s) ['ad'] (keys: remove, add, sha256, count_json, note)" in msg


def test_note_key_is_allowed(tmp_path):
    c = read_corrections(_corr(tmp_path / "c.json", {"note": "checked by hand"}))
    assert c.removed_ids == [] and c.added == []


@pytest.mark.parametrize("remove", ["3", 3, [1, "2"], [True], [1, False], [1.0], [None], {"1": 1}])
def test_remove_must_be_a_list_of_ints(tmp_path, remove):
    msg = _fails(_corr(tmp_path / "c.json", {"remove": remove}))
    assert f"'remove' must be a list of window ids (integers), got {remove!r}" in msg


def test_add_must_be_a_list(tmp_path):
    msg = _fails(_corr(tmp_path / "c.json", {"add": {"frame": "a.jpg", "box": [0, 0, 1, 1]}}))
    assert "'add' must be a list, got {'frame': 'a.jpg', 'box': [0, 0, 1, 1]}" in msg


@pytest.mark.parametrize("entry", [
    {"box": [0, 0, 10, 10]},  # no frame
    {"frame": "a.jpg"},  # no box
    {"frame": "a.jpg", "box": [0, 0, 10]},  # three numbers
    {"frame": "a.jpg", "box": [0, 0, 10, 10, 1]},  # five
    {"frame": "a.jpg", "box": [0, 0, "10", 10]},
    {"frame": "a.jpg", "box": [0, 0, True, 10]},
    {"frame": 3, "box": [0, 0, 10, 10]},
    {"frame": "a.jpg", "box": [0, 0, 10, 10], "label": "window"},  # unknown key of an entry
    "a.jpg",
])
def test_bad_add_entry_is_named_by_index(tmp_path, entry):
    good = {"frame": "a.jpg", "box": [0, 0, 10, 10]}
    msg = _fails(_corr(tmp_path / "c.json", {"add": [good, entry]}))
    assert f"'add' entry 1 is {entry!r}, not " in msg


def test_add_box_with_nan_is_refused(tmp_path):
    msg = _fails(_corr(tmp_path / "c.json", '{"add": [{"frame": "a.jpg", "box": [0, 0, NaN, 10]}]}'))
    assert "'add' entry 0 is " in msg


@pytest.mark.parametrize("box", [[10, 0, 10, 5], [10, 0, 4, 5], [0, 5, 10, 5], [0, 5, 10, 1]])
def test_add_box_must_have_x2_above_x1_and_y2_above_y1(tmp_path, box):
    msg = _fails(_corr(tmp_path / "c.json", {"add": [{"frame": "a.jpg", "box": box}]}))
    assert f"'add' entry 0: box {box} must have x2 > x1 and y2 > y1" in msg


def test_add_entry_may_carry_a_score_which_is_dropped(tmp_path):
    c = read_corrections(_corr(tmp_path / "c.json", {"add": [{"frame": "a.jpg", "box": [1, 2, 3, 4], "score": 0.5}]}))
    assert c.added == [{"frame": "a.jpg", "box": [1.0, 2.0, 3.0, 4.0]}]
    assert all(isinstance(v, float) for v in c.added[0]["box"])


@pytest.mark.parametrize("key,value", [("sha256", 5), ("sha256", ["ab"]), ("count_json", 1)])
def test_sha256_and_count_json_must_be_strings(tmp_path, key, value):
    msg = _fails(_corr(tmp_path / "c.json", {key: value}))
    assert f"'{key}' must be a string, got {value!r}" in msg


def test_null_sha256_is_as_if_absent(tmp_path):
    c = read_corrections(_corr(tmp_path / "c.json", {"sha256": None, "add": []}))
    assert c.previous is None


def test_missing_and_non_utf8_files(tmp_path):
    with pytest.raises(SystemExit) as e:
        read_corrections(tmp_path / "none.json")
    assert str(e.value.code).startswith(f"count: corrections file {tmp_path / 'none.json'} cannot be read")
    p = tmp_path / "c.json"
    p.write_bytes(b'{"note": "\xff\xfe"}')
    assert "not UTF-8 text" in _fails(p)


# --- ids and the earlier count.json -----------------------------------------------------------


def test_resolved_against_the_count_json_beside_the_file(tmp_path):
    sha = _count(tmp_path / "count.json")
    p = _corr(tmp_path / "c.json", {"remove": [5, 2, 5], "sha256": sha})
    c = read_corrections(p)
    assert isinstance(c, Corrections)
    assert c.path == p and c.sha256 == _sha(p)
    assert c.removed_ids == [5, 2]  # once each, in the order asked
    np.testing.assert_array_equal(c.removed_m, [BOXES[5], BOXES[2]])
    assert c.removed_windows == [{"id": 5, "box_m": BOXES[5]}, {"id": 2, "box_m": BOXES[2]}]
    prev = c.previous
    assert prev["count_json"] == str(tmp_path / "count.json") and prev["sha256"] == sha
    assert (prev["windows"], prev["storeys"], prev["windows_per_storey"], prev["pitch_source"]) == (3, 2, [2, 1], "imu")
    assert prev["ids"].tolist() == [0, 2, 5] and prev["ids"].dtype == np.int64
    np.testing.assert_array_equal(prev["boxes_m"], [BOXES[0], BOXES[2], BOXES[5]])
    assert c.carried == {} and c.added == []


def test_ids_not_in_the_count_json_are_named_with_those_that_exist(tmp_path):
    _count(tmp_path / "count.json")
    p = _corr(tmp_path / "c.json", {"remove": [2, 9, 11]})
    with pytest.raises(SystemExit) as e:
        read_corrections(p)
    assert str(e.value.code) == (f"count: corrections file {p}: window id(s) [9, 11] are not in "
                                 f"{tmp_path / 'count.json'} (its ids: [0, 2, 5])")


def test_remove_without_any_count_json(tmp_path):
    p = _corr(tmp_path / "c.json", {"remove": [1]})
    with pytest.raises(SystemExit) as e:
        read_corrections(p)
    msg = str(e.value.code)
    assert msg.startswith(f"count: corrections file {p} removes window ids [1], but no count.json they are from was found")
    assert str(tmp_path / "count.json") in msg and '"count_json": PATH' in msg
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as e:
        read_corrections(p, output_dir=out)
    assert str(out / "count.json") in str(e.value.code)


def test_add_only_needs_no_count_json(tmp_path):
    c = read_corrections(_corr(tmp_path / "c.json", {"add": [{"frame": "a.jpg", "box": [1, 2, 3, 4]}]}))
    assert c.previous is None and c.removed_ids == [] and c.removed_windows == []
    assert c.removed_m.shape == (0, 4)


def test_count_json_without_windows_or_not_json(tmp_path):
    (tmp_path / "count.json").write_text(json.dumps({"windows": 3}), encoding="utf-8")
    p = _corr(tmp_path / "c.json", {"remove": [1]})
    with pytest.raises(SystemExit) as e:
        read_corrections(p)
    assert str(e.value.code) == (f"count: {tmp_path / 'count.json'} (the count.json of corrections file {p}) has no "
                                 "unique_windows with id and box_m")
    (tmp_path / "count.json").write_text("{", encoding="utf-8")
    with pytest.raises(SystemExit) as e:
        read_corrections(p)
    assert f"the count.json it may be made on, {tmp_path / 'count.json'}, cannot be read" in str(e.value.code)


def test_count_json_that_is_not_an_object_is_a_clean_error(tmp_path):
    (tmp_path / "count.json").write_text("[]", encoding="utf-8")
    p = _corr(tmp_path / "c.json", {"remove": [1]})
    with pytest.raises(SystemExit):
        read_corrections(p)


def _three(tmp_path):
    """A count.json named by the file's count_json key, one in the output folder and one beside."""
    _count(tmp_path / "corr" / "sub" / "named.json", {10: [0, 0, 1, 1]})
    _count(tmp_path / "out" / "count.json", {20: [0, 0, 1, 1]})
    _count(tmp_path / "corr" / "count.json", {30: [0, 0, 1, 1]})


def test_lookup_order_count_json_key_then_output_dir_then_beside(tmp_path):
    _three(tmp_path)
    out = tmp_path / "out"
    named = read_corrections(_corr(tmp_path / "corr" / "a.json", {"count_json": "sub/named.json"}), output_dir=out)
    assert named.previous["ids"].tolist() == [10]
    assert named.previous["count_json"] == str(tmp_path / "corr" / "sub" / "named.json")
    in_out = read_corrections(_corr(tmp_path / "corr" / "b.json", {}), output_dir=out)
    assert in_out.previous["ids"].tolist() == [20]
    beside = read_corrections(tmp_path / "corr" / "b.json")
    assert beside.previous["ids"].tolist() == [30]
    # a count_json that is not there: on to the output folder's
    gone = read_corrections(_corr(tmp_path / "corr" / "c.json", {"count_json": "sub/gone.json"}), output_dir=out)
    assert gone.previous["ids"].tolist() == [20]
    # an absolute count_json path is taken as it is
    absolute = read_corrections(_corr(tmp_path / "elsewhere" / "d.json",
                                      {"count_json": str(tmp_path / "corr" / "sub" / "named.json")}))
    assert absolute.previous["ids"].tolist() == [10]


def test_sha256_picks_the_matching_count_json(tmp_path):
    _three(tmp_path)
    out = tmp_path / "out"
    beside_sha = _sha(tmp_path / "corr" / "count.json")
    c = read_corrections(_corr(tmp_path / "corr" / "a.json", {"count_json": "sub/named.json", "sha256": beside_sha}),
                         output_dir=out)
    assert c.previous["ids"].tolist() == [30] and c.previous["sha256"] == beside_sha
    out_sha = _sha(out / "count.json")
    c = read_corrections(_corr(tmp_path / "corr" / "b.json", {"sha256": out_sha}), output_dir=out)
    assert c.previous["ids"].tolist() == [20]


def test_sha256_matching_none_is_named(tmp_path):
    _three(tmp_path)
    out = tmp_path / "out"
    want = "0" * 64
    p = _corr(tmp_path / "corr" / "a.json", {"count_json": "sub/named.json", "sha256": want})
    with pytest.raises(SystemExit) as e:
        read_corrections(p, output_dir=out)
    msg = str(e.value.code)
    assert msg.startswith(f"count: corrections file {p} was made on a count.json of sha256 {want}, and none of ")
    for q in (tmp_path / "corr" / "sub" / "named.json", out / "count.json", tmp_path / "corr" / "count.json"):
        assert str(q) in msg
    assert 'give "count_json": PATH in the file, or drop its "sha256"' in msg
    # even with nothing to remove, a sha256 that matches nothing stops
    with pytest.raises(SystemExit):
        read_corrections(_corr(tmp_path / "empty" / "e.json", {"sha256": want}))


# --- a rerun: the output folder's count.json was made by these corrections --------------------


def _rerun(tmp_path, remove=(2,), add=()):
    """count.json A (ids 0, 2, 5) beside nothing; corrections on it; the output folder holds the
    count those corrections made (2 removed, one box added)."""
    a = tmp_path / "first" / "count.json"
    sha_a = _count(a)
    old_add = {"frame": "f1.jpg", "box": [10.0, 20.0, 30.0, 40.0]}
    out = tmp_path / "out"
    _count(out / "count.json", {0: BOXES[0], 5: BOXES[5], 6: [4.0, 0.0, 5.0, 1.5]}, per_storey=[2, 1], corrections={
        "count_json_sha256": sha_a, "removed": [2], "removed_ids_not_found": [],
        "removed_windows": [{"id": 2, "box_m": BOXES[2]}], "added": [old_add],
        "before": {"windows": 3, "storeys": 2, "windows_per_storey": [2, 1]}})
    p = _corr(tmp_path / "dl" / "corrections.json", {"remove": list(remove), "add": list(add), "sha256": sha_a})
    return p, out, sha_a, old_add


def test_rerun_accepts_the_count_made_from_the_file_and_keeps_removed_windows(tmp_path):
    p, out, sha_a, old_add = _rerun(tmp_path)
    c = read_corrections(p, output_dir=out)
    assert c.previous["count_json"] == str(out / "count.json")
    assert c.previous["ids"].tolist() == [0, 5, 6, 2]  # the window removed earlier stays known
    assert c.removed_ids == [2]
    assert c.removed_windows == [{"id": 2, "box_m": BOXES[2]}]  # once, not twice
    np.testing.assert_array_equal(c.removed_m, [BOXES[2]])
    assert c.previous["windows"] == 3 and c.previous["windows_per_storey"] == [2, 1]  # counts before any correction
    assert c.added == [old_add]
    assert c.carried["count_json_sha256"] == sha_a


def test_rerun_keeps_earlier_removals_when_removing_more(tmp_path):
    p, out, _, _ = _rerun(tmp_path, remove=(6,))
    c = read_corrections(p, output_dir=out)
    assert c.removed_ids == [6]
    assert c.removed_windows == [{"id": 2, "box_m": BOXES[2]}, {"id": 6, "box_m": [4.0, 0.0, 5.0, 1.5]}]
    np.testing.assert_array_equal(c.removed_m, [BOXES[2], [4.0, 0.0, 5.0, 1.5]])


def test_rerun_added_boxes_carried_once(tmp_path):
    new = {"frame": "f2.jpg", "box": [1.0, 2.0, 3.0, 4.0]}
    p, out, _, old_add = _rerun(tmp_path, add=[{"frame": "f1.jpg", "box": [10, 20, 30, 40]}, new])
    c = read_corrections(p, output_dir=out)
    assert c.added == [old_add, new]


def test_the_same_corrections_can_be_rerun_again_and_again(tmp_path):
    p, out, sha_a, _ = _rerun(tmp_path)
    for _ in range(3):  # each run reads the output folder's count.json, then writes its own there
        c = read_corrections(p, output_dir=out)  # now the second of these stops: no count.json of its sha256
        assert c.removed_ids == [2] and c.previous["ids"].tolist() == [0, 5, 6, 2]
        rec = corrections_record(c, [2], {"windows": 3, "storeys": 2, "windows_per_storey": [2, 1]})
        _count(out / "count.json", {0: BOXES[0], 5: BOXES[5], 6: [4.0, 0.0, 5.0, 1.5]}, corrections=rec)
    assert rec["count_json_sha256"] == sha_a  # the count.json the ids are from


# --- added boxes against the flight, and as detections ------------------------------------------


def _added(tmp_path, add):
    return read_corrections(_corr(tmp_path / "c.json", {"add": add}))


def test_check_added_frames_refuses_an_unknown_frame(tmp_path):
    c = _added(tmp_path, [{"frame": "img_9.jpg", "box": [1, 1, 5, 5]}])
    with pytest.raises(SystemExit) as e:
        check_added_frames(c, ["img_1.jpg", "img_2.jpg"], (100, 80))
    msg = str(e.value.code)
    assert msg.startswith(f"count: corrections file {c.path}: 'add' frame 'img_9.jpg' is not a frame of this flight")
    assert "(its frames: img_1.jpg, img_2.jpg, ...)" in msg


@pytest.mark.parametrize("box", [[-1, 0, 10, 10], [0, -0.6, 10, 10], [0, 0, 100.6, 10], [0, 0, 10, 81]])
def test_check_added_frames_refuses_a_box_outside_the_frame(tmp_path, box):
    c = _added(tmp_path, [{"frame": "img_1.jpg", "box": box}])
    with pytest.raises(SystemExit) as e:
        check_added_frames(c, ["img_1.jpg"], (100, 80))
    assert f"'add' box {[float(v) for v in box]} of img_1.jpg is outside its 100x80 pixels" in str(e.value.code)


def test_check_added_frames_accepts_boxes_inside_within_half_a_pixel(tmp_path):
    c = _added(tmp_path, [{"frame": "img_1.jpg", "box": [-0.5, -0.5, 100.5, 80.5]},
                          {"frame": "img_2.jpg", "box": [10, 10, 20, 20]}])
    assert check_added_frames(c, ["img_1.jpg", "img_2.jpg"], (100, 80)) is None


def test_added_detections_by_frame_score_1_source_user(tmp_path):
    c = _added(tmp_path, [{"frame": "b.jpg", "box": [1, 2, 11, 12]}, {"frame": "a.jpg", "box": [5, 5, 9, 9]},
                          {"frame": "b.jpg", "box": [20, 2, 30, 12]}])
    dets = c.added_detections()
    assert sorted(dets) == ["a.jpg", "b.jpg"]
    np.testing.assert_allclose(dets["b.jpg"].boxes, [[1, 2, 11, 12], [20, 2, 30, 12]])
    np.testing.assert_allclose(dets["a.jpg"].boxes, [[5, 5, 9, 9]])
    assert dets["b.jpg"].scores.tolist() == [1.0, 1.0] and dets["a.jpg"].scores.tolist() == [1.0]
    assert dets["b.jpg"].sources.tolist() == ["user", "user"] and dets["a.jpg"].sources.tolist() == ["user"]
    assert _added(tmp_path, []).added_detections() == {}


# --- count.json's record -----------------------------------------------------------------------


def test_corrections_record(tmp_path):
    sha = _count(tmp_path / "count.json", {0: BOXES[0], 2: [2.0, 0.0, 3.123456, 1.5], 5: BOXES[5]})
    add = [{"frame": "a.jpg", "box": [1.0, 2.0, 3.0, 4.0]}]
    p = _corr(tmp_path / "c.json", {"remove": [2, 5], "add": add, "sha256": sha})
    c = read_corrections(p)
    rec = corrections_record(c, [2], {"windows": 2, "storeys": 1, "windows_per_storey": [2], "other": 1})
    assert rec == {
        "file": str(p), "file_sha256": _sha(p),
        "count_json": str(tmp_path / "count.json"), "count_json_sha256": sha,
        "removed": [2, 5], "removed_ids_not_found": [5],
        "removed_windows": [{"id": 2, "box_m": [2.0, 0.0, 3.1235, 1.5]}, {"id": 5, "box_m": BOXES[5]}],
        "added": add,
        "before": {"windows": 3, "storeys": 2, "windows_per_storey": [2, 1]},
        "after": {"windows": 2, "storeys": 1, "windows_per_storey": [2]},
    }
    json.dumps(rec)  # plain JSON


def test_corrections_record_without_an_earlier_count(tmp_path):
    c = _added(tmp_path, [{"frame": "a.jpg", "box": [1, 2, 3, 4]}])
    rec = corrections_record(c, [], {"windows": 4})
    assert rec["count_json"] is None and rec["count_json_sha256"] is None and rec["before"] is None
    assert rec["removed"] == [] and rec["removed_ids_not_found"] == [] and rec["removed_windows"] == []
    assert rec["after"] == {"windows": 4, "storeys": None, "windows_per_storey": None}
    assert rec["added"] == [{"frame": "a.jpg", "box": [1.0, 2.0, 3.0, 4.0]}]
