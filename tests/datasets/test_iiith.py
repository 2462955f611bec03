import numpy as np
import pytest

from windowcount.datasets.base import DatasetWarning
from windowcount.datasets.iiith import IiithWindows, building_id
from tests.helpers.dataset_writers import IIITH_NAMES, labelme_shape, write_iiith


@pytest.mark.parametrize(
    "name, bid",
    [("Bakul_001.jpg", "B"), ("bakul2.png", "B"), ("VINDHYA 3.jpg", "V"), ("NFQ-12.jpg", "N"),
     ("New Faculty Quarters 5.jpg", "N"), ("new_faculty_quarters_1.jpg", "N"), ("OBH_7.jpg", "O"),
     ("Anand Niwas 2.jpg", "A"), ("anand-niwas_9.png", "A"), ("Parijaat_1.jpg", None), ("xbakul.jpg", None)],
)
def test_building_prefix(name, bid):
    assert building_id(name) == bid


def test_polygons_and_rectangles_to_corner_order(tmp_path):
    ds = IiithWindows(write_iiith(tmp_path, IIITH_NAMES), split="all")
    assert len(ds) == 10
    s = ds.annotations(0)
    np.testing.assert_allclose(s.quads[0], [[10, 12], [40, 10], [42, 38], [12, 40]])
    np.testing.assert_allclose(s.quads[1], [[60, 50], [90, 50], [90, 70], [60, 70]])
    assert sorted({r.facade_id for r in ds.records}) == ["A", "B", "N", "O", "V"]
    assert s.source == "iiith"


def test_split_and_building_filter(tmp_path):
    write_iiith(tmp_path, IIITH_NAMES)
    parts = {s: {r.image_path for r in IiithWindows(tmp_path, split=s).records} for s in ("train", "val", "test")}
    assert [len(parts[s]) for s in ("train", "val", "test")] == [7, 1, 2]
    assert not (parts["train"] & parts["val"]) and not (parts["train"] & parts["test"])
    only_b = IiithWindows(tmp_path, split="all", buildings=["b"])
    assert len(only_b) == 4 and {r.facade_id for r in only_b.records} == {"B"}


def test_wrong_point_count_names_shape(tmp_path):
    write_iiith(tmp_path, ["Bakul_1"], [labelme_shape([[0, 0], [5, 5]], shape_type="rectangle"),
                                        labelme_shape([[0, 0], [5, 5], [0, 5]])])
    with pytest.raises(ValueError, match=r"Bakul_1\.json: shape 1 \('window', polygon\): 3 points, expected a 4-point"):
        IiithWindows(tmp_path, split="all")


def test_unknown_building_error_or_stem_fallback(tmp_path):
    write_iiith(tmp_path, ["Bakul_1", "Parijaat_2"])
    with pytest.raises(ValueError, match=r"Parijaat_2\.jpg: file name does not start with a known building"):
        IiithWindows(tmp_path, split="all")
    with pytest.warns(DatasetWarning, match="no known building prefix"):
        ds = IiithWindows(tmp_path, split="all", unknown_building="stem")
    assert sorted(r.facade_id for r in ds.records) == ["B", "Parijaat_2"]


def test_rectangle_outside_image_names_entry(tmp_path):
    write_iiith(tmp_path, ["OBH_1"], [labelme_shape([[10, 10], [300, 40]], shape_type="rectangle")])
    with pytest.raises(ValueError, match=r"OBH_1\.json: entry shape 0: .*outside the 100x80 image"):
        IiithWindows(tmp_path, split="all")
