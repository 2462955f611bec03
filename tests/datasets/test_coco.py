import numpy as np
import pytest

from windowcount.datasets.coco import CocoDataset
from tests.helpers.dataset_writers import coco_doc, write_coco, write_json


def test_bbox_polygon_and_crowd(tmp_path):
    write_coco(tmp_path, coco_doc())
    ds = CocoDataset(tmp_path, split="all", ann_file="ann.json")
    assert len(ds) == 10
    s = ds.annotations(0)
    np.testing.assert_allclose(s.quads[0], [[4, 6], [14, 6], [14, 18], [4, 18]])
    np.testing.assert_allclose(s.quads[1], [[30, 5], [50, 5], [50, 25], [30, 25]])  # polygon reordered
    assert s.ignore.tolist() == [False, False, True] and s.facade_id == "im0"
    assert ds[0].image.shape == (48, 64, 3)


def test_hash_split_of_one_file_and_split_files(tmp_path):
    write_coco(tmp_path, coco_doc())
    sets = {s: {r.image_path for r in CocoDataset(tmp_path, s, "ann.json").records} for s in ("train", "val", "test")}
    assert [len(sets[s]) for s in ("train", "val", "test")] == [7, 1, 2]
    assert not sets["train"] & sets["test"]
    doc = coco_doc(4)
    write_json(tmp_path / "annotations" / "train.json", doc)
    doc_val = coco_doc(2)
    doc_val["images"] = doc_val["images"][:1]
    doc_val["annotations"] = [a for a in doc_val["annotations"] if a["image_id"] == 1]
    write_json(tmp_path / "annotations" / "val.json", doc_val)
    assert len(CocoDataset(tmp_path, "train", "annotations/{split}.json")) == 4
    assert len(CocoDataset(tmp_path, "all", "annotations/{split}.json")) == 5
    with pytest.raises(FileNotFoundError, match=r"test\.json does not exist"):
        CocoDataset(tmp_path, "test", "annotations/{split}.json")


def test_bad_coco_inputs(tmp_path):
    write_coco(tmp_path, coco_doc(2))
    doc = coco_doc(2)
    doc["categories"] = [{"id": 7, "name": "door"}]
    write_json(tmp_path / "nocat.json", doc)
    with pytest.raises(ValueError, match=r"nocat\.json: no category named 'window'"):
        CocoDataset(tmp_path, "all", "nocat.json")
    doc = coco_doc(2)
    doc["annotations"][1]["bbox"] = [1, 2, 3]
    del doc["annotations"][1]["segmentation"]
    write_json(tmp_path / "badbox.json", doc)
    with pytest.raises(ValueError, match=r"badbox\.json: annotation id 2: needs 'bbox': \[x, y, w, h\]"):
        CocoDataset(tmp_path, "all", "badbox.json")
    (tmp_path / "broken.json").write_text('{"images": [\n\n}')
    with pytest.raises(ValueError, match=r"broken\.json: malformed JSON at line 3"):
        CocoDataset(tmp_path, "all", "broken.json")
    doc = coco_doc(2)
    doc["images"][1]["file_name"] = "imgs/missing.png"
    write_json(tmp_path / "missing.json", doc)
    with pytest.raises(FileNotFoundError, match=r"missing\.png: image file is missing"):
        CocoDataset(tmp_path, "all", "missing.json")
    with pytest.raises(FileNotFoundError, match="nothere.json"):
        CocoDataset(tmp_path, "all", "nothere.json")


def _two_files(root, n_a: int = 6, n_b: int = 14) -> None:
    """Two COCO files with overlapping image ids (ids are local to a file) and distinct names."""
    a = coco_doc(n_a)
    b = coco_doc(n_b)
    for im in b["images"]:
        im["file_name"] = im["file_name"].replace("im", "other")
    write_coco(root, a, "a.json")
    write_coco(root, b, "b.json")


def test_ann_file_list_pools_and_hash_splits(tmp_path):
    _two_files(tmp_path)
    fr = {"train": 0.75, "val": 0.10, "test": 0.15}
    parts = {s: CocoDataset(tmp_path, s, ["a.json", "b.json"], fractions=fr, seed=0) for s in ("train", "val", "test", "all")}
    names = {s: [r.image_path for r in d.records] for s, d in parts.items()}
    assert len(names["all"]) == 20 and [len(names[s]) for s in ("train", "val", "test")] == [15, 2, 3]
    sets = {s: set(v) for s, v in names.items()}
    assert sets["train"] | sets["val"] | sets["test"] == sets["all"]
    assert not sets["train"] & sets["val"] and not sets["train"] & sets["test"] and not sets["val"] & sets["test"]
    # both files feed the pool (ids 1.. exist in each) and each image keeps its own file's windows
    assert any("/other" in n for n in names["all"]) and any("/im" in n for n in names["all"])
    assert all(len(parts["all"].annotations(i)) == 3 for i in range(20))
    assert {r.ann_path.rsplit("/", 1)[-1] for r in parts["all"].records} == {"a.json", "b.json"}
    # the split is the seeded rule over the pooled names (another seed, another split; same seed, same)
    again = CocoDataset(tmp_path, "val", ["a.json", "b.json"], fractions=fr, seed=0)
    assert [r.image_path for r in again.records] == names["val"]
    other = {r.image_path for r in CocoDataset(tmp_path, "train", ["a.json", "b.json"], fractions=fr, seed=1).records}
    assert other != sets["train"]


def test_ann_file_list_duplicate_and_bad_forms(tmp_path):
    _two_files(tmp_path)
    dup = coco_doc(3)  # imgs/im0.png .. im2.png are also in a.json
    write_json(tmp_path / "dup.json", dup)
    with pytest.raises(ValueError, match=r"imgs/im0\.png.* in both .*a\.json and .*dup\.json"):
        CocoDataset(tmp_path, "all", ["a.json", "dup.json"])
    with pytest.raises(ValueError, match=r"cannot contain '\{split\}'"):
        CocoDataset(tmp_path, "all", ["a.json", "{split}.json"])
    with pytest.raises(ValueError, match="ann_file must be a file name or a non-empty list"):
        CocoDataset(tmp_path, "all", [])
    with pytest.raises(FileNotFoundError, match=r"nothere\.json does not exist"):
        CocoDataset(tmp_path, "all", ["a.json", "nothere.json"])
