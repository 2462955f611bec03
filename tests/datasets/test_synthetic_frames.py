"""``data=synthetic``: frames of generated flights in the common sample schema."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from windowcount.synthetic.generator import generate_flights, generator_config
from windowcount.datasets.synthetic_frames import SyntheticFrames
from windowcount.structures import FacadeSample

TINY = {
    "flight": {"camera": {"width": 160, "height": 120, "fx": 153.0, "fy": 153.0}, "max_frames": 3},
    "procedural": {"px_per_m": 20.0, "storeys": [2, 3]},
}


def test_generated_splits_samples_and_cache(tmp_path):
    kw = dict(num_sequences={"train": 3, "val": 2, "test": 1}, seed=4, cache_dir=tmp_path, generator=TINY)
    train = SyntheticFrames(split="train", **kw)
    val = SyntheticFrames(split="val", **kw)
    assert len(train) == 9 and len(val) == 6
    s = train[1]
    assert isinstance(s, FacadeSample) and s.source == "synthetic"
    assert s.image.shape == (120, 160, 3) and s.image.dtype == np.uint8
    assert s.facade_id == "synthetic/train/flight_0000"
    assert len(s.ignore) == len(s.quads)
    assert np.all(s.quads >= 0) and np.all(s.quads[..., 0] <= 160) and np.all(s.quads[..., 1] <= 120)
    a = train.annotations(1)
    assert a.image.shape == (120, 160, 0) and np.array_equal(a.quads, s.quads) and np.array_equal(a.ignore, s.ignore)
    assert sum(len(train.annotations(i)) for i in range(len(train))) > 0
    w = train.sample_weights()
    assert w.shape == (9,) and np.allclose(w, 1 / 9)
    # splits come from their own seed streams: no facade shared between train and val
    def facades(ds):
        return {json.dumps(json.loads((p.parent / "truth.json").read_text())["window_boxes_m"])
                for p in {Path(r.ann_path) for r in ds.records}}
    assert not facades(train) & facades(val)
    # a second dataset reads the cache (no regeneration: files untouched) and gives the same sample
    img_path = train.records[0].image_path
    mtime = os.stat(img_path).st_mtime_ns
    again = SyntheticFrames(split="train", **kw)
    assert os.stat(img_path).st_mtime_ns == mtime
    assert np.array_equal(again[1].image, s.image)
    both = SyntheticFrames(split="all", **kw)
    assert len(both) == 9 + 6 + 3


def test_same_seed_same_frames_in_another_cache(tmp_path):
    kw = dict(num_sequences=1, seed=9, generator=TINY)
    a = SyntheticFrames(split="test", cache_dir=tmp_path / "a", **kw)
    b = SyntheticFrames(split="test", cache_dir=tmp_path / "b", **kw)
    assert np.array_equal(a[2].image, b[2].image) and np.array_equal(a[2].quads, b[2].quads)
    c = SyntheticFrames(split="test", cache_dir=tmp_path / "c", **dict(kw, seed=10))
    assert not np.array_equal(a[2].image, c[2].image)


def test_reads_written_flights_with_hash_split(tmp_path):
    generate_flights(generator_config(TINY), tmp_path, 5, seed=1)
    parts = {s: SyntheticFrames(root=tmp_path, split=s) for s in ("train", "val", "test", "all")}
    ids = {s: {r.facade_id for r in d.records} for s, d in parts.items()}
    assert ids["train"] | ids["val"] | ids["test"] == ids["all"] and len(ids["all"]) == 5
    assert not (ids["train"] & ids["val"]) and not (ids["train"] & ids["test"]) and not (ids["val"] & ids["test"])
    assert len(parts["all"]) == 15
    truncated = [sum(a["truncated"] for a in fr["windows"])
                 for fr in json.loads((tmp_path / "flight_0000" / "annotations.json").read_text())["frames"]]
    assert len(truncated) == 3
    with pytest.raises(FileNotFoundError, match="annotations.json"):
        SyntheticFrames(root=tmp_path / "flight_0000" / "images")


def test_bad_annotation_file_is_named(tmp_path):
    generate_flights(generator_config(TINY), tmp_path, 1, seed=2)
    p = tmp_path / "flight_0000" / "annotations.json"
    d = json.loads(p.read_text())
    d["frames"][0]["windows"] = [{"quad": [[0, 0]]}]
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"annotations.json: frame .*bad window entry"):
        SyntheticFrames(root=tmp_path, split="all")


def test_data_config_instantiates(tmp_path, config_dir):
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        c = compose(config_name="stats", overrides=["data=synthetic", f"data.cache_dir={tmp_path}", "data.num_sequences=1",
                                                     "data.split=val", "+data.generator.flight.max_frames=2",
                                                     "+data.generator.flight.camera={width:80,height:60,fx:77,fy:77}",
                                                     "+data.generator.procedural.px_per_m=10"])
    ds = instantiate(c.data)
    assert isinstance(ds, SyntheticFrames) and len(ds) == 1  # frame_stride 2 of 2 frames
    assert ds[0].image.shape == (60, 80, 3)
