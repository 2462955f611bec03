import numpy as np
import pytest

from windowcount.datasets.cmp import CmpFacade
from windowcount.datasets.combined import CombinedDataset
from windowcount.datasets.yolo import YoloDataset
from tests.helpers.dataset_writers import write_cmp_root, write_yolo_root


@pytest.fixture()
def two_roots(tmp_path):
    write_cmp_root(tmp_path / "cmp_facade", n=10)
    write_yolo_root(tmp_path / "spb_facades", n=20)
    return tmp_path


PARTS = {
    "cmp": {"_target_": "windowcount.datasets.cmp.CmpFacade", "root": "cmp_facade"},
    "spb": {"_target_": "windowcount.datasets.yolo.YoloDataset", "root": "spb_facades", "source": "spb"},
}


def test_parts_get_split_and_relative_root(two_roots):
    ds = CombinedDataset(two_roots, split="train", parts=PARTS, weights={"cmp": 0.5, "spb": 0.5})
    assert [len(p) for p in ds.parts] == [7, 14] and len(ds) == 21
    assert ds.parts[0].split == "train" and str(ds.parts[1].root) == str(two_roots / "spb_facades")
    assert ds[0].source == "cmp" and ds[7].source == "spb" and ds.annotations(20).source == "spb"
    assert ds.locate(-1) == (1, 13)
    with pytest.raises(IndexError):
        ds[21]
    # Same items as the part used alone.
    alone = CmpFacade(two_roots / "cmp_facade", split="train")
    assert [ds.annotations(i).path for i in range(7)] == [alone.annotations(i).path for i in range(7)]


def test_sample_weights_give_each_source_its_share(two_roots):
    ds = CombinedDataset(two_roots, split="all", parts=PARTS, weights={"cmp": 3, "spb": 1})
    w = ds.sample_weights()
    part = ds.part_of()
    assert w.shape == (30,) and np.isclose(w.sum(), 1)
    assert np.isclose(w[part == 0].sum(), 0.75) and np.isclose(w[part == 1].sum(), 0.25)
    assert np.allclose(w[part == 0], w[0])  # uniform inside a part
    by_size = CombinedDataset(two_roots, split="all", parts=PARTS, weights=None).sample_weights()
    assert np.allclose(by_size, 1 / 30)


def test_built_datasets_as_parts_and_bad_weights(two_roots):
    a = CmpFacade(two_roots / "cmp_facade", split="all")
    b = YoloDataset(two_roots / "spb_facades", split="all")
    ds = CombinedDataset(two_roots, split="all", parts={"a": a, "b": b}, weights={"a": 1, "b": 1})
    assert len(ds) == 30
    with pytest.raises(ValueError, match="must name exactly the parts"):
        CombinedDataset(two_roots, split="all", parts={"a": a, "b": b}, weights={"a": 1})
    with pytest.raises(ValueError, match="no parts"):
        CombinedDataset(two_roots, split="all", parts={})
    with pytest.raises(ValueError, match="no _target_"):
        CombinedDataset(two_roots, split="all", parts={"a": {"root": "x"}})


def test_nested_combined_keeps_inner_weights(two_roots):
    inner = {"_target_": "windowcount.datasets.combined.CombinedDataset", "root": ".", "parts": PARTS,
             "weights": {"cmp": 1, "spb": 3}}
    outer = CombinedDataset(two_roots, split="all", parts={"inner": inner, "cmp2": PARTS["cmp"]},
                            weights={"inner": 1, "cmp2": 1})
    w = outer.sample_weights()
    assert np.isclose(w[:10].sum(), 0.125) and np.isclose(w[10:30].sum(), 0.375) and np.isclose(w[30:].sum(), 0.5)
