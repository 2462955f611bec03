"""count.py's outputs a user reads or feeds back: ``detections.csv`` (every box of the run, with
its source, re-countable), the panorama's window styles, the detections sheet's captions."""
from __future__ import annotations

import copy
import dataclasses
import warnings

import cv2
import numpy as np
import pytest

from windowcount.detections_csv import read_detections_csv
from windowcount.drawing import SOURCE_COLOURS, detections_sheet, draw_detections, sheet_text_scale
from windowcount.pipelines.count_report import OUTPUT_FILES, CountReport, render_panorama, run_detections, write_count_report
from windowcount.pipelines.counting_pipeline import build_count_report
from windowcount.pipelines.output_folder import prepare_output_folder
from windowcount.structures import Detections

from tests.helpers.count_flights import count_cfg, write_small_flight


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> CountReport:
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    root = tmp_path_factory.mktemp("outputs")
    fl = write_small_flight(root)
    cfg = count_cfg(sequence=fl, detections=gt_detections_csv(fl, root / "gt.csv"), output_dir=root / "out",
                    **{"mapping.border_px": 0.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_count_report(cfg)


def _with_peaks(rep: CountReport) -> CountReport:
    """The report with the detector's candidates of a few frames and a mix of counted sources."""
    names = rep.flight.images
    dets = dict(rep.detections)
    d0 = dets[names[0]]
    src = np.array(["model", "template", "redetect", "given"] * len(d0))[: len(d0)]
    dets[names[0]] = Detections(d0.quads, np.linspace(0.95, 0.5, len(d0)), src)
    peaks = {names[0]: Detections.from_boxes(np.array([[5.5, 6.25, 40.0, 70.125]]), np.array([0.21]), source="peak"),
             names[2]: Detections.from_boxes(np.array([[100.0, 50.0, 130.0, 99.0], [1.0, 2.0, 3.0, 4.0]]),
                                             np.array([0.3, 0.05]), source="redetect")}
    return dataclasses.replace(rep, detections=dets, peaks=peaks)


def test_detections_csv_holds_every_box_of_the_run_with_its_source(report, tmp_path):
    rep = _with_peaks(report)
    written = write_count_report(rep, tmp_path, panorama={"enabled": False})
    assert written["detections.csv"] == tmp_path / "detections.csv" and "detections.csv" in OUTPUT_FILES
    back = read_detections_csv(tmp_path / "detections.csv")
    want = {n: d for n, d in run_detections(rep).items() if len(d)}
    assert list(back) == list(want)  # flight order; frames without a box are not in the file
    for name, d in want.items():
        np.testing.assert_allclose(back[name].boxes, d.boxes, atol=5e-4)  # written to 3 decimals
        np.testing.assert_allclose(back[name].scores, d.scores, atol=1e-6)
        assert back[name].sources.tolist() == d.sources.tolist()
    first, third = rep.flight.images[0], rep.flight.images[2]
    assert back[first].sources.tolist() == [*rep.detections[first].sources.tolist(), "peak"]  # counted, then candidates
    assert back[third].sources.tolist()[-2:] == ["redetect", "redetect"]
    assert sum(len(d) for d in back.values()) == sum(len(d) for d in rep.detections.values()) + 3
    # the fields last, with defaults (no candidates, ids 0..K-1): reports built without them still work
    peaks, ids = dataclasses.fields(CountReport)[-2:]
    assert peaks.name == "peaks" and peaks.default_factory() == {}
    assert ids.name == "window_ids" and ids.default is None and rep.ids.tolist() == list(range(rep.windows))


def test_counting_detections_csv_again_gives_the_same_count(report, tmp_path):
    write_count_report(report, tmp_path / "first", panorama={"enabled": False})
    again = count_cfg(sequence=report.flight.root, detections=tmp_path / "first" / "detections.csv",
                      output_dir=tmp_path / "again", **{"mapping.border_px": 0.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep2 = build_count_report(again)
    assert (rep2.windows, rep2.storeys, rep2.summary["windows_per_storey"]) == \
        (report.windows, report.storeys, report.summary["windows_per_storey"])


def test_a_rerun_keeps_the_detections_it_reads(tmp_path):
    for name in OUTPUT_FILES:
        (tmp_path / name).write_text("earlier run")
    removed = prepare_output_folder("count", tmp_path, OUTPUT_FILES, keep=[tmp_path / "detections.csv"])
    assert "detections.csv" not in removed and set(removed) == set(OUTPUT_FILES) - {"detections.csv"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["detections.csv"]
    # not an input this time: an earlier run's output
    assert prepare_output_folder("count", tmp_path, OUTPUT_FILES) == ["detections.csv"]


def test_the_panorama_draws_the_counts_flags(report):
    rep = report
    frames = [rep.image(k) for k in range(len(rep.flight))]
    plain = render_panorama(rep, iter(frames), 20.0, 1500)
    res = copy.copy(rep.result)  # a FlightCount of the multi-view fusion: per-window flags
    res.partial = np.zeros(rep.windows, bool)
    res.partial[0] = True
    res.low_support = np.zeros(rep.windows, bool)
    flagged = render_panorama(dataclasses.replace(rep, result=res), iter(frames), 20.0, 1500)
    assert plain.shape == flagged.shape and (plain != flagged).any()


def test_sheet_captions_are_legible_and_boxes_coloured_by_source():
    img = np.full((720, 960, 3), 128, np.uint8)
    boxes = np.array([[100, 100, 300, 300], [400, 100, 600, 300], [700, 100, 900, 300.0]])
    det = Detections(Detections.from_boxes(boxes).quads, np.full(3, 0.9), np.array(["model", "template", "redetect"]))
    sheet = detections_sheet([img, img], [det, Detections()], ["a_00100.png", "a_00120.png"], cols=2, cell=384)
    fs, th = sheet_text_scale(384)
    (_, letter), _ = cv2.getTextSize("W", cv2.FONT_HERSHEY_SIMPLEX, fs, th)
    assert letter >= 9  # ~10 px letters at 100 %, not the ~4 px of a full-size caption scaled down
    # each tile's caption: white text on a black band above the frame
    rows = np.flatnonzero((sheet[:, :384] == 0).all(axis=2).mean(axis=1) > 0.5)
    assert len(rows) >= 10 and np.all(np.diff(rows) == 1)
    assert (sheet[rows[0]: rows[-1] + 1, :384].min(axis=2) > 200).any()
    legend, body = sheet[: rows[0]], sheet[rows[-1] + 1:, :384]
    for src in ("model", "template", "redetect"):  # each box in its source's colour, each source in the legend
        assert (body == SOURCE_COLOURS[src]).all(axis=2).any() and (legend == SOURCE_COLOURS[src]).all(axis=2).any()
    assert not (legend == SOURCE_COLOURS["given"]).all(axis=2).any()  # only the sources present
    # sizes follow the cell
    assert sheet_text_scale(1000)[0] > sheet_text_scale(384)[0] >= sheet_text_scale(40)[0] == 0.35


def test_drawing_empty_input_does_not_crash():
    assert detections_sheet([], [], [], cols=5, cell=100).shape[1] == 100
    sheet = detections_sheet([None], [Detections()], ["gone.png"], cell=64)
    assert sheet.shape[1] == 64 and (sheet == 128).all(axis=2).any()  # the grey tile of an unreadable frame
    assert draw_detections(np.zeros((20, 30, 3), np.uint8), Detections()).shape == (20, 30, 3)
