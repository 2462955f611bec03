import contextlib
import io
import json
import math

import cv2
import numpy as np
import pytest

from windowcount.pipelines.eval_run import compute_metrics, metrics_document, run_evaluation, worst_images
from windowcount.pipelines.eval_report import format_tables, write_report
from windowcount.pipelines.evaluation import resolve_checkpoints
from tests.helpers.fake_detectors import FakeDetector, FakePostprocessor, TinyFacades


def oracle(dataset):
    """Predicts the exact ground truth (score 0.9) of the image it is given."""
    idx = {"i": 0}

    def predict(image):
        s = dataset.annotations(idx["i"])
        idx["i"] += 1
        from windowcount.structures import Detections

        return Detections(s.quads[~s.ignore], np.full(int((~s.ignore).sum()), 0.9), "model")

    return predict


def test_oracle_scores_perfectly_and_per_building():
    ds = TinyFacades(n=6)
    res = run_evaluation({"oracle": oracle(ds)}, None, ds, progress=False)
    m = compute_metrics(res)["oracle"]
    assert m.all["ap"] == 1.0 and m.all["precision"] == 1.0 and m.all["recall"] == 1.0
    assert m.all["ap50_coco"] == pytest.approx(1.0)
    assert math.isnan(m.all["accuracy_postproc"])  # no post-processor
    assert sorted(m.per_building) == ["building_0", "building_1", "building_2"]
    # Images 0 and 3 are building_0: 3 + 6 windows.
    assert m.detail["per_building_model"]["building_0"]["n_gt"] == 9
    assert worst_images(m.match_model, 0.5, 3) == []


def test_fake_detector_with_postprocessing(tmp_path):
    ds = TinyFacades(n=9)
    det = FakeDetector(drop=0.3, jitter=0.5, seed=1)
    res = run_evaluation({"trained": det.predict}, FakePostprocessor(), ds, progress=False)
    m = compute_metrics(res)["trained"]
    n_gt = m.detail["model"]["n_gt"]
    found = m.detail["model"]["tp"]
    assert n_gt == sum(int((~ds.annotations(i).ignore).sum()) for i in range(len(ds)))
    assert 0 < found < n_gt  # some were dropped
    assert m.all["recall"] == pytest.approx(found / n_gt)
    # One false positive per image, score 0.6 (above the operating point).
    assert m.detail["model"]["fp"] == len(ds)
    assert m.all["precision"] == pytest.approx(found / (found + len(ds)))
    assert m.all["accuracy_postproc"] == 1.0 > m.all["accuracy_model"]
    assert m.detail["sources_postproc"]["template"]["tp_any_score"] == n_gt - found
    # Worst images are the ones with the most misses + FPs of the post-processed set: all 1 FP.
    assert len(worst_images(m.match_postproc, 0.5, 4)) == 4


def test_report_files(tmp_path):
    ds = TinyFacades(n=6)
    runs = {"pretrained": FakeDetector(0.6, 1.0, 0).predict, "trained": FakeDetector(0.1, 0.5, 0).predict}
    res = run_evaluation(runs, FakePostprocessor(), ds, progress=False)
    metrics = compute_metrics(res)
    tables = write_report(tmp_path, res, metrics, {"note": "test"}, load_image=lambda i: ds[i].image, n_worst=3)
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert set(doc) == {"all", "per_building", "coco", "checkpoints", "config", "schema_version", "provenance"}
    assert list(doc["checkpoints"]) == ["pretrained", "trained"]
    assert doc["coco"] == doc["checkpoints"]["trained"]["coco"]
    assert doc["all"] == doc["checkpoints"]["trained"]["all"]  # the issue's top-level form: the last one
    for v in doc["checkpoints"].values():
        assert set(v["all"]) == {"ap", "ap50_coco", "precision", "recall", "accuracy_model", "accuracy_postproc"}
        assert set(v["per_building"]) == {"building_0", "building_1", "building_2"}
        assert set(v["coco"]) == {"ap", "ap50", "ap75", "ar100"}
    gt = json.loads((tmp_path / "coco_ground_truth.json").read_text())
    assert [im["file_name"] for im in gt["images"]] == [ds[i].path for i in range(len(ds))]
    assert len(gt["annotations"]) == sum(len(ds.annotations(i)) for i in range(len(ds)))
    for name in ("pretrained", "trained"):
        pred = json.loads((tmp_path / f"predictions_{name}.json").read_text())
        assert isinstance(pred, list) and len(pred) == sum(len(d) for d in res.runs[name].model)
    assert doc["checkpoints"]["trained"]["all"]["recall"] > doc["checkpoints"]["pretrained"]["all"]["recall"]
    for f in ("table1.md", "table1.csv", "table2.md", "table2.csv", "pr_curve.png", "metrics_detail.json"):
        assert (tmp_path / f).is_file(), f
    md = tables["table1.md"]
    assert "pretrained AP" in md and "trained Recall" in md and "| All |" in md
    csv_lines = (tmp_path / "table2.csv").read_text().splitlines()
    assert csv_lines[0].startswith("Building,Windows,pretrained Model accuracy (%)")
    assert len(csv_lines) == 1 + 3 + 1  # header, 3 buildings, All
    assert csv_lines[-1].split(",")[-1] == "100.0"  # fake post-processing finds every window
    png = cv2.imread(str(tmp_path / "pr_curve.png"))
    assert png is not None and png.shape[2] == 3
    worst = sorted((tmp_path / "worst").glob("*.png"))
    assert len(worst) == 3
    ov = cv2.imread(str(worst[0]))
    # The 60 x 200 image is enlarged 4x (long side >= 640) under a one-line legend bar.
    assert ov.shape[1] == 800 and ov.shape[0] == 240 + 28
    # The overlay has ground-truth green and template orange pixels.
    assert np.any(np.all(ov == (0, 200, 0), axis=-1))
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes left no temporary file
    # every file written is one the owned list names (what a rerun in this folder removes first)
    from windowcount.pipelines.eval_report import OUTPUT_FILES, OUTPUT_PATTERNS
    from windowcount.pipelines.output_folder import remove_owned

    written = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
    assert sorted(remove_owned(tmp_path, OUTPUT_FILES, OUTPUT_PATTERNS)) == written
    assert not any(tmp_path.iterdir())


def test_single_checkpoint_document_has_issue_keys():
    ds = TinyFacades(n=3)
    res = run_evaluation({"a": FakeDetector(0.0, 0.0, 0).predict}, None, ds, progress=False)
    doc = metrics_document(compute_metrics(res), {"x": 1})
    assert set(doc) == {"all", "per_building", "coco", "config", "schema_version", "provenance"}
    assert doc["provenance"]["config"] == {"x": 1}
    assert doc["all"]["accuracy_postproc"] is None  # NaN -> null
    json.dumps(doc, allow_nan=False)


def test_empty_dataset_gives_defined_tables():
    ds = TinyFacades(n=0)
    res = run_evaluation({"a": FakeDetector(0.0, 0.0, 0).predict}, None, ds, progress=False)
    metrics = compute_metrics(res)
    assert math.isnan(metrics["a"].all["ap"])
    tables = format_tables(metrics)
    assert "| All | 0 | 0 | n/a | n/a | n/a |" in tables["table1.md"]


def test_predictor_must_return_detections():
    ds = TinyFacades(n=1)
    with pytest.raises(TypeError, match="expected windowcount.structures.Detections"):
        run_evaluation({"bad": lambda img: []}, None, ds, progress=False)


def test_resolve_checkpoints(tmp_path):
    a, b = tmp_path / "a.ckpt", tmp_path / "sub"
    a.write_text("x")
    b.mkdir()
    (b / "a.ckpt").write_text("y")
    assert resolve_checkpoints(str(a), None) == {"a": str(a)}
    assert list(resolve_checkpoints([str(a), str(b / "a.ckpt")], None)) == ["a", "a_2"]
    assert list(resolve_checkpoints(None, {"pretrained": str(a), "trained": str(b / "a.ckpt")})) == ["pretrained", "trained"]
    assert resolve_checkpoints(None, {}) == {}
    with pytest.raises(FileNotFoundError, match="nope.ckpt"):
        resolve_checkpoints(str(tmp_path / "nope.ckpt"), None)
    with pytest.raises(ValueError, match="not both"):
        resolve_checkpoints(str(a), {"t": str(a)})


def test_group_by_auto_falls_back_to_source_when_every_image_is_its_own_facade():
    from windowcount.pipelines.eval_run import group_ids
    from windowcount.structures import FacadeSample

    def s(fid, src):
        return FacadeSample(np.zeros((1, 1, 3), np.uint8), np.zeros((0, 4, 2)), f"{fid}.png", src, fid)

    assert group_ids([s("a", "cmp"), s("b", "cmp"), s("c", "spb")], "auto") == ["cmp", "cmp", "spb"]
    assert group_ids([s("B", "iiith"), s("B", "iiith"), s("V", "iiith")], "auto") == ["B", "B", "V"]


def test_an_unreadable_image_is_skipped_not_scored_twice():
    ds = TinyFacades(n=4)

    class WithUnreadable:
        """Like the loaders during training: item 1 cannot be read and is replaced by item 2."""

        def __len__(self):
            return len(ds)

        def __getitem__(self, i):
            return ds[2] if i == 1 else ds[i]

        def annotations(self, i):
            return ds[i]

    with pytest.warns(UserWarning, match="1 unreadable"):
        res = run_evaluation({"m": FakeDetector(0.0, 1.0, 0).predict}, None, WithUnreadable(), progress=False)
    assert [s.path for s in res.samples] == [ds[0].path, ds[2].path, ds[3].path]


def shifted(dataset, dx: float):
    """The exact ground truth moved ``dx`` px to the right, falling scores (no ties)."""
    idx = {"i": 0}

    def predict(image):
        from windowcount.structures import Detections

        s = dataset.annotations(idx["i"])
        idx["i"] += 1
        q = s.quads[~s.ignore] + np.array([dx, 0.0], np.float32)
        return Detections(q, np.linspace(0.9, 0.8, len(q)), "model")

    return predict


def test_coco_summary_perfect_and_shifted_boxes(tmp_path):
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    from windowcount.eval.coco_metrics import coco_ap, coco_ground_truth

    ds = TinyFacades(n=6)
    res = run_evaluation({"perfect": shifted(ds, 0.0), "shifted": shifted(ds, 3.0)}, None, ds, progress=False)
    m = compute_metrics(res)
    assert m["perfect"].coco == pytest.approx({"ap": 1.0, "ap50": 1.0, "ap75": 1.0, "ar100": 1.0})
    # 20 px wide windows moved 3 px: IoU 17/23 = 0.74, a match at IoU .50-.70 only (5 of 10 thresholds)
    assert m["shifted"].coco == pytest.approx({"ap": 0.5, "ap50": 1.0, "ap75": 0.0, "ar100": 0.5})
    # ap50_coco comes from the same pycocotools run and equals the single-threshold number
    assert m["shifted"].all["ap50_coco"] == pytest.approx(coco_ap(res.runs["shifted"].model, res.samples))
    assert m["shifted"].detail["coco_per_building"]["building_1"]["ap"] == pytest.approx(0.5)
    tables = write_report(tmp_path, res, m, {}, n_worst=0)
    assert "shifted COCO AP75" in tables["table1.md"]
    row = [r for r in (tmp_path / "table1.csv").read_text().splitlines() if r.startswith("All,")][0]
    assert row.endswith(",1.0,1.0,1.0,1.0,0.5,1.0,0.0,0.5")
    # the written files are a COCO ground truth and COCO results files pycocotools reads as they
    # are and reproduces the AP from
    pred = json.loads((tmp_path / "predictions_shifted.json").read_text())
    ann = pred[0]
    assert set(ann) == {"image_id", "category_id", "bbox", "score", "segmentation", "source"}
    assert ann["bbox"] == [11.0, 10.0, 20.0, 30.0] and len(ann["segmentation"][0]) == 8 and ann["source"] == "model"
    gt_doc = json.loads((tmp_path / "coco_ground_truth.json").read_text())
    assert gt_doc == json.loads(json.dumps(coco_ground_truth(res.samples, res.image_shapes)))
    assert gt_doc["images"][0] == {"id": 1, "file_name": ds[0].path, "width": 200, "height": 60}
    assert gt_doc["categories"] == [{"id": 1, "name": "window"}]
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(tmp_path / "coco_ground_truth.json"))
        dt = gt.loadRes(str(tmp_path / "predictions_shifted.json"))
    ev = COCOeval(gt, dt, iouType="bbox")
    ev.params.maxDets = [1, 10, 100]
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    assert ev.stats[0] == pytest.approx(0.5) and ev.stats[1] == pytest.approx(1.0)


def _same_detections(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.quads, y.quads)
        np.testing.assert_array_equal(x.scores, y.scores)
        np.testing.assert_array_equal(x.sources, y.sources)


def test_background_decoding_and_overlapped_postprocessing_change_nothing():
    ds = TinyFacades(n=7)
    out = []
    for prefetch, overlap in ((0, False), (2, True), (1, False), (3, True)):
        det = FakeDetector(drop=0.3, jitter=0.5, seed=4)  # its random draws follow the call order
        out.append(run_evaluation({"a": det.predict, "b": oracle(ds)}, FakePostprocessor(), ds, progress=False,
                                  prefetch=prefetch, overlap_postproc=overlap))
    ref = out[0]
    for res in out[1:]:
        assert [s.path for s in res.samples] == [s.path for s in ref.samples] and res.image_shapes == ref.image_shapes
        for name in ("a", "b"):
            _same_detections(res.runs[name].model, ref.runs[name].model)
            _same_detections(res.runs[name].postproc, ref.runs[name].postproc)


def test_errors_of_the_background_threads_reach_the_caller():
    ds = TinyFacades(n=5)

    class Broken:
        def __len__(self):
            return len(ds)

        def __getitem__(self, i):
            if i == 3:
                raise OSError("img03.png: cannot decode")
            return ds[i]

    with pytest.raises(OSError, match="img03.png"):
        run_evaluation({"m": oracle(ds)}, None, Broken(), progress=False, prefetch=2)

    def bad_post(image, d):
        return "not detections"

    with pytest.raises(TypeError, match="post-processing on"):
        run_evaluation({"m": oracle(ds)}, bad_post, ds, progress=False, overlap_postproc=True)


def test_one_group_of_every_image_reuses_the_whole_coco_run():
    from windowcount.eval.coco_metrics import coco_summary

    ds = TinyFacades(n=6)
    res = run_evaluation({"m": FakeDetector(drop=0.3, jitter=1.0, seed=2).predict}, None, ds, progress=False)
    m = compute_metrics(res, group_by="none")["m"]
    direct = coco_summary(res.runs["m"].model, res.samples, 0.5)
    assert m.detail["coco_per_building"]["all"] == {k: v for k, v in direct.items() if k != "ap_iou"}
    assert m.per_building["all"]["ap50_coco"] == direct["ap_iou"] == m.all["ap50_coco"]
    assert m.coco == m.detail["coco_per_building"]["all"]
