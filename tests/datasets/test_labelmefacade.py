"""``data=labelmefacade``: the coco loader over LabelMeFacade's two files, pooled and re-split."""
from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from windowcount.datasets.coco import CocoDataset
from windowcount.datasets.synthetic_frames import TEXTURE_LOADERS


def _compose(config_dir, *overrides: str):
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        return compose("train", overrides=["data=labelmefacade", *overrides])


def test_config_keys(config_dir):
    c = _compose(config_dir)
    assert c.data._target_ == "windowcount.datasets.coco.CocoDataset"
    assert list(c.data.ann_file) == ["annotations_train.json", "annotations_test.json"]
    assert dict(c.data.fractions) == {"train": 0.75, "val": 0.10, "test": 0.15} and c.data.seed == 0
    assert c.data.complete_labels is False and c.data.source == "labelmefacade"
    # the texture loader of the synthetic flights reads the same split as the data config
    cls, kw = TEXTURE_LOADERS["labelmefacade"]
    assert cls is CocoDataset
    for k in ("ann_file", "fractions", "seed", "category", "complete_labels", "source"):
        assert kw[k] == (list(c.data[k]) if k == "ann_file" else dict(c.data[k]) if k == "fractions" else c.data[k]), k


def test_shared_labelmefacade_counts(shared_data, config_dir):
    if not (shared_data / "labelmefacade").is_dir():
        pytest.skip("labelmefacade not in the shared data")
    c = _compose(config_dir, f"paths.data_dir={shared_data}")
    parts = {s: instantiate(c.data, split=s) for s in ("train", "val", "test", "all")}
    assert [len(parts[s]) for s in ("train", "val", "test", "all")] == [634, 84, 127, 845]
    wins = {s: sum(len(d.annotations(i)) for i in range(len(d))) for s, d in parts.items()}
    assert wins["all"] == 6854 and wins["train"] + wins["val"] + wins["test"] == 6854
    names = {s: {r.image_path for r in d.records} for s, d in parts.items()}
    assert names["train"] | names["val"] | names["test"] == names["all"]
    assert not names["train"] & names["val"] and not names["val"] & names["test"] and not names["train"] & names["test"]
    s = parts["val"][0]
    assert s.complete_labels is False and s.source == "labelmefacade" and s.image.shape[0] == 512
