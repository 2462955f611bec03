import numpy as np
import pytest

from windowcount.datasets.base import DatasetWarning
from windowcount.datasets.zju import ZjuFacade
from tests.helpers.dataset_writers import labelme_doc, labelme_shape, write_image, write_json, write_zju_root


def test_layout_splits_and_corner_order(tmp_path):
    write_zju_root(tmp_path, n_json=6, n_xml=4, n_test=3)
    ds = {s: ZjuFacade(tmp_path, split=s) for s in ("train", "val", "test", "all")}
    assert [len(ds[s]) for s in ("train", "val", "test", "all")] == [9, 1, 3, 13]
    paths = {s: {r.image_path for r in d.records} for s, d in ds.items()}
    assert not paths["train"] & paths["val"]
    assert paths["train"] | paths["val"] == {p for p in paths["all"] if "/TRAIN/" in p}
    assert all("/TEST/" in p for p in paths["test"])
    by_stem = {r.facade_id: r for r in ds["all"].records}
    # LabelMe left-top, left-bottom, right-bottom, right-top -> TL, TR, BR, BL; the door is not a window.
    np.testing.assert_allclose(by_stem["j000"].quads, [[[10, 20], [30, 20], [30, 50], [10, 50]]])
    # CMP XML: rows 0.5..1.0 of 90, columns 0.25..0.5 of 120.
    np.testing.assert_allclose(by_stem["x000"].quads[0], [[30, 45], [60, 45], [60, 90], [30, 90]], atol=1e-3)
    assert len(by_stem["x000"].quads) == 2
    np.testing.assert_allclose(by_stem["t001"].quads[0], [[0, 0], [60, 0], [60, 45], [0, 45]], atol=1e-3)
    assert ds["all"][0].image.shape == (90, 120, 3)


def test_val_fraction_zero_trains_on_all_of_train(tmp_path):
    write_zju_root(tmp_path)
    assert len(ZjuFacade(tmp_path, split="train", val_fraction=0)) == 10
    assert len(ZjuFacade(tmp_path, split="val", val_fraction=0)) == 0


def test_wrong_point_count_names_file_and_shape(tmp_path):
    write_zju_root(tmp_path, n_json=1, n_xml=0, n_test=0)
    bad = labelme_doc("j000.jpg", 120, 90, [labelme_shape([[1, 1], [2, 2], [3, 1], [4, 4], [5, 5]])] )
    bad["shapes"].insert(0, labelme_shape([[1, 1], [1, 5], [5, 5], [5, 1]]))
    write_json(tmp_path / "TRAIN/JSON/annotation/j000.json", bad)
    with pytest.raises(ValueError, match=r"j000\.json: shape 1 \('window'\): 5 points, expected exactly 4"):
        ZjuFacade(tmp_path, split="all")


def test_clockwise_source_order_is_repaired_with_warning(tmp_path):
    write_zju_root(tmp_path, n_json=1, n_xml=0, n_test=0)
    # Corners given already clockwise (TL, TR, BR, BL): the documented permutation would flip it.
    doc = labelme_doc("j000.jpg", 120, 90, [labelme_shape([[10, 20], [30, 20], [30, 50], [10, 50]])])
    write_json(tmp_path / "TRAIN/JSON/annotation/j000.json", doc)
    with pytest.warns(DatasetWarning, match="not in the documented corner order"):
        ds = ZjuFacade(tmp_path, split="all")
    np.testing.assert_allclose(ds.annotations(0).quads[0], [[10, 20], [30, 20], [30, 50], [10, 50]])


def test_malformed_json_names_file_and_line(tmp_path):
    write_zju_root(tmp_path, n_json=1, n_xml=0, n_test=0)
    (tmp_path / "TRAIN/JSON/annotation/j000.json").write_text('{"shapes": [\n {"label": "window",, }]}')
    with pytest.raises(ValueError, match=r"j000\.json: malformed JSON at line 2.*LabelMe"):
        ZjuFacade(tmp_path, split="train")


def test_points_not_pairs(tmp_path):
    write_zju_root(tmp_path, n_json=1, n_xml=0, n_test=0)
    doc = labelme_doc("j000.jpg", 120, 90, [{"label": "window", "points": [1, 2, 3, 4], "shape_type": "polygon"}])
    write_json(tmp_path / "TRAIN/JSON/annotation/j000.json", doc)
    with pytest.raises(ValueError, match=r"shape 0 \('window'\): 'points' must be a list of \[x, y\]"):
        ZjuFacade(tmp_path, split="all")


def test_missing_folder_and_missing_image(tmp_path):
    write_zju_root(tmp_path)
    import shutil

    shutil.rmtree(tmp_path / "TEST")
    assert len(ZjuFacade(tmp_path, split="train")) == 9  # TEST not needed for train
    with pytest.raises(FileNotFoundError, match="TEST must hold images/ and annotation/"):
        ZjuFacade(tmp_path, split="test")
    (tmp_path / "TRAIN/JSON/images/j002.jpg").unlink()
    with pytest.raises(FileNotFoundError, match=r"j002\.json: no image"):
        ZjuFacade(tmp_path, split="all")


def test_image_without_annotation_is_reported(tmp_path):
    write_zju_root(tmp_path, n_test=0)
    write_image(tmp_path / "TRAIN/JSON/images/lonely.jpg", 20, 20)
    with pytest.warns(DatasetWarning, match=r"images without an annotation file \(not loaded\): 1"):
        ZjuFacade(tmp_path, split="train")
