"""Configs (every conf/data/*.yaml of the loaders), the stats and show tools."""
import json
import os
import subprocess
import sys

import cv2
import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from windowcount.config import CONFIG_DIR, PROJECT_ROOT
from windowcount.datasets.contact_sheet import contact_sheet, pick_indices
from windowcount.datasets.dataset_stats import dataset_stats
from tests.helpers.dataset_writers import (
    IIITH_NAMES, coco_doc, write_cmp_root, write_coco, write_iiith, write_yolo_root, write_zju_root,
)

LOADERS = ["cmp", "spb", "yolo", "zju", "iiith", "coco", "combined", "rectified"]


def cfg_for(tool, overrides):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name=tool, overrides=overrides)


@pytest.fixture(scope="module")
def fixture_roots(tmp_path_factory):
    t = tmp_path_factory.mktemp("roots")
    write_cmp_root(t / "cmp_facade", n=10)
    write_yolo_root(t / "spb_facades", n=10)
    write_yolo_root(t / "yolo", n=10)
    write_zju_root(t / "zju")
    write_iiith(t / "iiith", IIITH_NAMES)
    write_coco(t / "coco", coco_doc(), "annotations.json")
    return t


ROOTS = {"cmp": "cmp_facade", "spb": "spb_facades", "yolo": "yolo", "zju": "zju", "iiith": "iiith", "coco": "coco",
         "combined": ".", "rectified": "."}
# split=all on the fixture roots: (images, windows)
EXPECTED = {"cmp": (10, 20), "spb": (10, 13), "yolo": (10, 13), "zju": (13, 17), "iiith": (10, 20), "coco": (10, 20),
            "combined": (23, 37), "rectified": (20, 33)}


@pytest.mark.parametrize("name", LOADERS)
def test_every_config_composes_and_loads(name, fixture_roots):
    cfg = cfg_for("stats", [f"data={name}", f"data.root={fixture_roots / ROOTS[name]}", "data.split=all"])
    assert {"_target_", "root", "split"} <= set(cfg.data)
    ds = instantiate(cfg.data)
    st = dataset_stats(ds, name)
    assert (st["images"], st["windows"]) == EXPECTED[name]
    assert st["dataset"] == name and st["split"] == "all"
    if name == "coco":
        assert st["ignored"] == 10
    if name == "iiith":
        assert st["facades"] == 5
    if name == "rectified":
        assert st["sources"] == {"cmp": {"images": 10, "windows": 20}, "spb": {"images": 10, "windows": 13}}
    for sp in ("train", "val", "test"):
        cfg_s = cfg_for("stats", [f"data={name}", f"data.root={fixture_roots / ROOTS[name]}", f"data.split={sp}"])
        assert instantiate(cfg_s.data).split == sp


def test_real_is_rectified_plus_synthetic_uav_views_without_cmp_test_facades():
    cfg = cfg_for("stats", ["data=real"])
    assert set(cfg.data.parts) == {"cmp", "spb", "uav_procedural", "uav_cmp"}
    assert set(cfg.data.weights) == set(cfg.data.parts)
    assert cfg.data.parts.uav_procedural.root is None and cfg.data.parts.uav_cmp.root is None
    assert cfg.data.parts.uav_cmp.generator.source == "cmp"
    assert cfg.data.parts.uav_cmp.generator.cmp.split == "train"  # no CMP test facade in training flights
    rect = cfg_for("stats", ["data=rectified"]).data
    assert set(rect.parts) == {"cmp", "spb"}


def test_default_roots_point_into_data_dir():
    cfg = cfg_for("stats", ["data=real"])
    assert cfg.data.root == cfg.paths.data_dir
    assert cfg.data.parts.cmp.root == "cmp_facade" and cfg.data.parts.spb.root == "spb_facades"
    assert cfg_for("stats", ["data=spb"]).data.root == os.path.join(cfg.paths.data_dir, "spb_facades")


def run_module(args, cwd):
    env = dict(os.environ, NO_ALBUMENTATIONS_UPDATE="1", PYTHONPATH=str(PROJECT_ROOT))
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_stats_cli_prints_one_json_line(fixture_roots, tmp_path):
    # No data.split: stats default to the whole root (split=all).
    r = run_module(["windowcount", "stats", "data=coco", f"data.root={fixture_roots / 'coco'}",
                    "data.ann_file=annotations.json"], tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    st = json.loads(lines[0])
    assert (st["dataset"], st["split"], st["images"], st["windows"], st["ignored"]) == ("coco", "all", 10, 20, 10)
    assert st["window_width_px_median"] == pytest.approx(15.0) and st["windows_per_image_median"] == 2
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_stats_cli_bad_root_fails_naming_it(tmp_path):
    r = run_module(["windowcount", "stats", "data=cmp", f"data.root={tmp_path / 'absent'}"], tmp_path)
    assert r.returncode != 0 and "absent" in r.stderr


def test_show_cli_writes_png(fixture_roots, tmp_path):
    out = tmp_path / "sheet" / "cmp.png"
    r = run_module(["windowcount", "show", "data=cmp", f"data.root={fixture_roots / 'cmp_facade'}", "n=3", "cols=2",
                    "cell=120", f"out={out}"], tmp_path)
    assert r.returncode == 0, r.stderr
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] == 540  # 2 x 120 px, widened for the legend
    assert sorted(p.name for p in out.parent.iterdir()) == ["cmp.png"]  # no temp file left


def test_contact_sheet_draws_corner_colours(fixture_roots):
    from windowcount.datasets.cmp import CmpFacade
    from windowcount.datasets.contact_sheet import CORNER_COLOURS, HEADER

    ds = CmpFacade(fixture_roots / "cmp_facade", split="all")
    s = ds[0]
    sheet = contact_sheet([s], cols=1, cell=100)
    x, y = s.quads[0, 0] * (100 / max(s.image.shape[:2]))  # top-left corner, scaled
    assert tuple(sheet[int(round(y)) + HEADER, int(round(x))]) == CORNER_COLOURS[0]
    x, y = s.quads[0, 2] * (100 / max(s.image.shape[:2]))
    assert tuple(sheet[int(round(y)) + HEADER, int(round(x))]) == CORNER_COLOURS[2]
    assert pick_indices(10, 4) == [0, 3, 6, 9] and pick_indices(3, 8) == [0, 1, 2]
    assert len(pick_indices(100, 5, shuffle=True, seed=1)) == 5


def test_shared_stats_numbers(shared_data):
    cmp = dataset_stats(instantiate(cfg_for("stats", ["data=cmp", "data.split=all"]).data), "cmp")
    assert (cmp["images"], cmp["windows"], cmp["facades"]) == (378, 12222, 378)
    spb = dataset_stats(instantiate(cfg_for("stats", ["data=spb", "data.split=all"]).data), "spb")
    assert (spb["images"], spb["windows"]) == (561, 4557)
    parts = [instantiate(cfg_for("stats", ["data=spb", f"data.split={s}"]).data) for s in ("train", "val", "test")]
    assert sum(len(p) for p in parts) == 561
    assert not {r.image_path for r in parts[0].records} & {r.image_path for r in parts[2].records}


# combined configs: part name -> (config of the part alone, fixture root)
COMBINED_PARTS = {"rectified": {"cmp": "cmp", "spb": "spb"}, "combined": {"zju": "zju", "iiith": "iiith"}}


@pytest.mark.parametrize("split", ["val", "test", "train", "all"])
@pytest.mark.parametrize("name", list(COMBINED_PARTS))
def test_every_part_of_a_combined_dataset_gets_the_split_asked_for(name, split, fixture_roots, tmp_path):
    """data=rectified data.split=val: each part is its val split, as when used alone (not train)."""
    root = fixture_roots / ROOTS[name]
    parts = COMBINED_PARTS[name]
    cfg = cfg_for("stats", [f"data={name}", f"data.root={root}", f"data.split={split}"])
    ds = instantiate(cfg.data)
    assert ds.split == split and ds.names == list(parts)
    assert [p.split for p in ds.parts] == [split] * len(parts)
    # train.py's datamodule builds its splits from the same node (split given at instantiation)
    from windowcount.datasets.datamodule import FacadeDataModule

    tcfg = cfg_for("train", [f"data={name}", f"data.root={root}", f"data.split={split}", f"output_dir={tmp_path}"])
    dm_ds = FacadeDataModule(data=tcfg.data).make_dataset(split)
    assert [p.split for p in dm_ds.parts] == [split] * len(parts)
    if name == "rectified":  # the parts' own configs are used unchanged: the same images as alone
        for k, part in enumerate(parts.values()):
            alone = instantiate(cfg_for("stats", [f"data={part}", f"data.root={fixture_roots / ROOTS[part]}",
                                                  f"data.split={split}"]).data)
            want = [alone.annotations(i).path for i in range(len(alone))]
            assert [ds.parts[k].annotations(i).path for i in range(len(ds.parts[k]))] == want, part
            assert [dm_ds.parts[k].annotations(i).path for i in range(len(dm_ds.parts[k]))] == want, part
        got = [ds.annotations(i).path for i in range(len(ds))]
        assert len(got) == sum(len(p) for p in ds.parts) and len(set(got)) == len(got)
    # the splits of a part do not overlap: val images are none of the train images
    if split == "val":
        train = instantiate(cfg_for("stats", [f"data={name}", f"data.root={root}", "data.split=train"]).data)
        assert not {ds.annotations(i).path for i in range(len(ds))} & {train.annotations(i).path for i in range(len(train))}
        assert len(ds) > 0
