"""The one detections-CSV reader and writer: round trip, the forms read, the errors and warnings."""
import numpy as np
import pytest

from windowcount.detections_csv import (
    DetectionsCSVError, DetectionsCSVWarning, format_detections_csv, parse_legacy, read_detections_csv, read_lines,
    write_detections_csv,
)
from windowcount.structures import Detections, boxes_to_quads


def _dets():
    a = Detections(boxes_to_quads(np.array([[1, 2, 30, 40], [50.25, 5, 70, 45.5]])), np.array([0.91, 0.5]),
                   np.array(["model", "template"]))
    b = Detections.from_boxes(np.array([[3, 4, 5, 6]]), np.array([0.4]), source="given")
    return {"img_2.png": a, "sub/img,10.png": b, "empty.png": Detections()}


def test_round_trip_keeps_boxes_scores_sources_and_order(tmp_path):
    p = write_detections_csv(tmp_path / "d.csv", _dets())
    text = p.read_text()
    assert text.splitlines()[0] == "image,x1,y1,x2,y2,score,source"
    assert '"sub/img,10.png"' in text  # a comma in a name is quoted, not a new field
    back = read_detections_csv(p)
    assert list(back) == ["img_2.png", "sub/img,10.png"]  # images without windows have no row
    for k in back:
        np.testing.assert_allclose(back[k].quads, _dets()[k].quads, atol=1e-3)
        np.testing.assert_allclose(back[k].scores, _dets()[k].scores, atol=1e-6)
        assert back[k].sources.tolist() == _dets()[k].sources.tolist()
    assert not list(tmp_path.glob(".*.tmp"))


def test_optional_header_score_and_source_and_corner_order(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("\ufeffa.png,30,40,10,20\na.png,1,2,3,4,0.25\nb.png,1,2,3,4,,model\n\n")
    d = read_detections_csv(p)
    np.testing.assert_allclose(d["a.png"].boxes, [[10, 20, 30, 40], [1, 2, 3, 4]])
    np.testing.assert_allclose(d["a.png"].scores, [1.0, 0.25])
    assert d["a.png"].sources.tolist() == ["given", "given"]
    assert d["b.png"].sources.tolist() == ["model"] and d["b.png"].scores[0] == 1.0


def test_bad_rows_name_file_line_and_form(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("image,x1,y1,x2,y2\na.png,1,2,3\n")
    with pytest.raises(DetectionsCSVError, match=r"bad.csv:2: 4 fields, expected image,x1,y1,x2,y2\[,score\[,source\]\]"):
        read_detections_csv(p)
    p.write_text("image,x1,y1,x2,y2\na.png,1,2,3,4\na.png,1,x,3,4\n")
    with pytest.raises(DetectionsCSVError, match=r"bad.csv:3: non-numeric box"):
        read_detections_csv(p)
    with pytest.raises(FileNotFoundError, match="detections file not found"):
        read_detections_csv(tmp_path / "nope.csv")


def test_non_finite_rows_are_dropped_with_a_warning(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("image,x1,y1,x2,y2,score\na.png,nan,2,3,4,1\na.png,1,2,3,4,0.5\n")
    with pytest.warns(DetectionsCSVWarning, match=r"1 rows with non-finite boxes ignored \(lines \[2\]\)"):
        d = read_detections_csv(p)
    assert len(d["a.png"]) == 1


def test_legacy_form_is_parsed_but_needs_a_flight(tmp_path):
    p = tmp_path / "legacy.csv"
    p.write_text("1,2,30,40,50,60,70,80\nnan,nan,nan,nan\n\n5,6,7,8,nan,nan,nan,nan\n")
    lines = read_lines(p)
    parsed = parse_legacy(lines, p)
    assert parsed.legacy and parsed.n_lines == 4 and parsed.line.tolist() == [1, 1, 4]
    np.testing.assert_allclose(parsed.boxes[2], [5, 6, 7, 8])
    with pytest.raises(DetectionsCSVError, match="read_detections"):
        read_detections_csv(p)
    (tmp_path / "odd.csv").write_text("1,2,3\n")
    with pytest.raises(DetectionsCSVError, match="odd.csv:1: 3 values"):
        parse_legacy(read_lines(tmp_path / "odd.csv"), tmp_path / "odd.csv")


def test_empty_mapping_writes_the_header_only():
    assert format_detections_csv({}) == "image,x1,y1,x2,y2,score,source\n"


@pytest.mark.parametrize("score", ["5", "-3", "nan", "1.0001", "inf"])
def test_scores_outside_0_1_or_nan_name_the_line(tmp_path, score):
    p = tmp_path / "s.csv"
    p.write_text(f"image,x1,y1,x2,y2,score\na.png,1,2,3,4,0.5\na.png,1,2,3,4,{score}\n")
    with pytest.raises(DetectionsCSVError, match=rf"s.csv:3: score {score}.*\[0, 1\]"):
        read_detections_csv(p)
    p.write_text("a.png,1,2,3,4,0\na.png,1,2,3,4,1\n")  # the bounds themselves are scores
    assert read_detections_csv(p)["a.png"].scores.tolist() == [0.0, 1.0]


def test_a_file_for_a_flight_needs_windows_of_its_frames(tmp_path):
    from windowcount.detections_csv import check_for_frames, parse_plain

    frames = ["f1.png", "f2.png", "f3.png"]
    for text, match in [("", "empty"), ("image,x1,y1,x2,y2\n", "header only"),
                        ("image,x1,y1,x2,y2\nx/z1.png,1,2,3,4\nz2.png,1,2,3,4\n", r"none of its 2 images.*z1.png")]:
        p = tmp_path / "d.csv"
        p.write_text(text)
        with pytest.raises(DetectionsCSVError, match=rf"d.csv: .*{match}"):
            check_for_frames(parse_plain(read_lines(p), p), frames)
    p.write_text("image,x1,y1,x2,y2\nf1.png,1,2,3,4\nz2.png,1,2,3,4\nz3.png,1,2,3,4\nz3.png,5,6,7,8\n")
    (w,) = check_for_frames(parse_plain(read_lines(p), p), frames)
    assert "2 of its 3 images" in w and "3 windows" in w and "z2.png" in w
    p.write_text("nan,nan,nan,nan\n\n")
    with pytest.raises(DetectionsCSVError, match="no window"):
        check_for_frames(parse_legacy(read_lines(p), p), frames)


# The last row survives every way a file may end: no final newline, CRLF line ends (Excel,
# Notepad), trailing blank or whitespace-only lines.
_ROWS = ["a.png,1,2,3,4,0.5,model", "b.png,5,6,7,8,0.25,template", "a.png,10,20,30,40,0.75,given",
         "c.png,11.5,12,13,14.25,0.125,model"]
_TAILS = {"no_final_newline": lambda e: "", "final_newline": lambda e: e, "blank_lines": lambda e: e * 3,
          "whitespace_lines": lambda e: e + "  " + e + "\t" + e}


@pytest.mark.parametrize("header", [True, False])
@pytest.mark.parametrize("tail", list(_TAILS))
@pytest.mark.parametrize("eol", ["\n", "\r\n"])
def test_every_row_is_kept_whatever_the_file_ends_with(tmp_path, eol, tail, header):
    rows = (["image,x1,y1,x2,y2,score,source"] if header else []) + _ROWS
    p = tmp_path / "d.csv"
    p.write_bytes((eol.join(rows) + _TAILS[tail](eol)).encode())
    lines = read_lines(p)
    assert lines == rows  # no line end left, no blank line at the end
    d = read_detections_csv(p)
    assert list(d) == ["a.png", "b.png", "c.png"]
    assert {k: len(v) for k, v in d.items()} == {"a.png": 2, "b.png": 1, "c.png": 1}
    # the last row, field by field (a stray "\r" would have stuck to its source)
    np.testing.assert_array_equal(d["c.png"].boxes, [[11.5, 12, 13, 14.25]])
    assert d["c.png"].scores.tolist() == [0.125] and d["c.png"].sources.tolist() == ["model"]
    np.testing.assert_array_equal(d["a.png"].boxes, [[1, 2, 3, 4], [10, 20, 30, 40]])
    assert d["a.png"].sources.tolist() == ["model", "given"] and d["b.png"].sources.tolist() == ["template"]
    from windowcount.detections_csv import parse_plain

    parsed = parse_plain(lines, p)
    assert parsed.line.tolist() == ([2, 3, 4, 5] if header else [1, 2, 3, 4]) and parsed.n_lines == len(rows)


@pytest.mark.parametrize("tail", list(_TAILS))
@pytest.mark.parametrize("eol", ["\n", "\r\n"])
def test_legacy_rows_are_kept_whatever_the_file_ends_with(tmp_path, eol, tail):
    rows = ["1,2,30,40,50,60,70,80", "nan,nan,nan,nan", "", "5,6,7,8,nan,nan,nan,nan"]  # a blank row: no window
    p = tmp_path / "legacy.csv"
    p.write_bytes((eol.join(rows) + _TAILS[tail](eol)).encode())
    lines = read_lines(p)
    assert lines == rows
    parsed = parse_legacy(lines, p)
    assert parsed.n_lines == 4 and parsed.line.tolist() == [1, 1, 4]
    np.testing.assert_array_equal(parsed.boxes, [[1, 2, 30, 40], [50, 60, 70, 80], [5, 6, 7, 8]])
