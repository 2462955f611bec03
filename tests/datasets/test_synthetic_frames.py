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


# -- photo textures, the cache key, data=drone -------------------------------------------------------


def _old_key(cfg, seed: int) -> str:
    """The cache key as computed before the photo sources were added (their fields did not exist)."""
    import dataclasses
    import hashlib

    d = dataclasses.asdict(cfg)
    for name in ("spb", "labelmefacade"):
        del d[name]
    text = json.dumps({"cfg": d, "seed": seed, "n": 0, "v": 1}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def test_cache_key_of_existing_configs_unchanged(config_dir):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from windowcount.datasets.synthetic_frames import _config_key
    from windowcount.synthetic.generator import GeneratorConfig

    gens = [(GeneratorConfig(), 0), (generator_config(TINY), 4)]
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        for data in ("synthetic", "synthetic_tiny", "real"):
            d = OmegaConf.to_container(compose("train", overrides=[f"data={data}"]).data, resolve=True)
            for part in (d["parts"].values() if "parts" in d else [d]):
                if part["_target_"].endswith("SyntheticFrames"):
                    gens.append((generator_config(part.get("generator")), part.get("seed", 0)))
    assert len(gens) >= 5
    for cfg, seed in gens:
        assert _config_key(cfg, seed, 0) == _old_key(cfg, seed), cfg.source
    # a photo source is in the key (its flights are other flights)
    spb = generator_config({"source": "spb", "spb": {"root": "/x"}})
    assert _config_key(spb, 0, 0) != _config_key(generator_config({"source": "spb", "spb": {"root": "/y"}}), 0, 0)


def _flight_facades(ds) -> dict[str, str]:
    """flight folder -> facade id (from truth.json) of a generated dataset."""
    return {Path(r.ann_path).parent.name + Path(r.ann_path).parent.parent.name: json.loads(
        (Path(r.ann_path).parent / "truth.json").read_text())["facade_id"] for r in ds.records}


def test_spb_texture_flights_match_splits_and_carry_incomplete_labels(tmp_path):
    from tests.synthetic.test_generator import write_texture_photos
    from windowcount.datasets.yolo import YoloDataset

    write_texture_photos(tmp_path / "spb", "yolo", [12] * 10)
    gen = dict(TINY, source="spb", spb={"root": str(tmp_path / "spb"), "split": "match"})
    kw = dict(num_sequences={"train": 3, "val": 2, "test": 2}, seed=0, cache_dir=tmp_path / "cache", generator=gen)
    for split in ("train", "val", "test"):
        ds = SyntheticFrames(split=split, **kw)
        photos = {f"spb:{Path(r.image_path).stem}" for r in YoloDataset(tmp_path / "spb", split=split).records}
        used = set(_flight_facades(ds).values())
        assert used and used <= photos, split  # val flights over val photos only, ...
        assert ds.complete_labels is False and all(ds[i].complete_labels is False for i in (0, len(ds) - 1))
        assert ds.annotations(0).complete_labels is False
    forced = SyntheticFrames(split="val", complete_labels=True, **kw)
    assert forced[0].complete_labels is True
    procedural = SyntheticFrames(split="val", num_sequences=1, seed=0, cache_dir=tmp_path / "cache", generator=TINY)
    assert procedural.complete_labels is True and procedural[0].complete_labels is True


def _write_drone_root(root: Path) -> None:
    from tests.synthetic.test_generator import write_texture_photos

    write_texture_photos(root / "cmp_facade", "cmp", [8] * 10, ext=".jpg")
    write_texture_photos(root / "spb_facades", "yolo", [8] * 10, ext=".jpg")
    write_texture_photos(root / "labelmefacade", "coco", [8] * 20, ext=".jpg")


def test_drone_config_composes_and_instantiates(tmp_path, config_dir):
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    _write_drone_root(tmp_path)
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        c = compose("train", overrides=["data=drone", f"paths.data_dir={tmp_path}", f"paths.cache_dir={tmp_path / 'cache'}",
                                        "data.split=val"])
    uav = ["uav_procedural", "uav_cmp", "uav_spb", "uav_labelmefacade"]
    assert list(c.data.parts) == ["cmp", "spb", "labelmefacade", *uav]
    assert sum(c.data.weights.values()) == pytest.approx(1.0)
    assert [c.data.parts[p].seed for p in uav] == [0, 1, 2, 3]
    assert all(dict(c.data.parts[p].num_sequences) == {"train": 20, "val": 3, "test": 3} for p in uav)
    OmegaConf.set_struct(c, False)
    for p in uav:  # tiny flights for the test
        OmegaConf.update(c, f"data.parts.{p}.num_sequences", {"train": 1, "val": 1, "test": 1})
        OmegaConf.update(c, f"data.parts.{p}.generator.flight",
                         {"camera": {"width": 80, "height": 60, "fx": 77.0, "fy": 77.0}, "max_frames": 2}, merge=True)
        OmegaConf.update(c, f"data.parts.{p}.generator.procedural.px_per_m", 10.0)
    ds = instantiate(c.data)
    assert ds.split == "val" and ds.names == list(c.data.parts)
    complete = {n: {ds[i].complete_labels for i in np.flatnonzero(ds.part_of() == k)} for k, n in enumerate(ds.names)}
    assert complete == {"cmp": {True}, "spb": {False}, "labelmefacade": {False}, "uav_procedural": {True},
                        "uav_cmp": {True}, "uav_spb": {False}, "uav_labelmefacade": {False}}
    sources = {n: ds[int(np.flatnonzero(ds.part_of() == k)[0])].source for k, n in enumerate(ds.names)}
    assert sources["labelmefacade"] == "labelmefacade" and sources["uav_spb"] == "synthetic"
    # the val flights over photos use the val photos of their dataset
    lmf_val = {f"labelmefacade:{Path(r.image_path).stem}" for r in ds.parts[2].records}
    assert set(_flight_facades(ds.parts[6]).values()) <= lmf_val
    assert np.isclose(ds.sample_weights().sum(), 1.0)
