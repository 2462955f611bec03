import numpy as np
import pytest

from windowcount.datasets.base import DatasetWarning
from windowcount.datasets.yolo import YoloDataset, read_yolo_txt
from tests.helpers.dataset_writers import write_image, write_yolo_root


def test_boxes_class_filter_and_split(tmp_path):
    write_yolo_root(tmp_path, n=10, w=80, h=40)
    ds = YoloDataset(tmp_path, split="all", window_class=0, source="spb")
    assert len(ds) == 10 and sum(len(ds.annotations(i)) for i in range(10)) == sum(k % 4 for k in range(10))
    s = [ds.annotations(i) for i in range(10) if ds.records[i].facade_id == "img_1"][0]
    # 0 0.1 0.5 0.1 0.2 on 80x40 -> x 4..12, y 16..24
    np.testing.assert_allclose(s.quads[0], [[4, 16], [12, 16], [12, 24], [4, 24]], atol=1e-4)
    assert s.source == "spb"
    doors = YoloDataset(tmp_path, split="all", window_class=5)
    assert sum(len(doors.annotations(i)) for i in range(10)) == 10
    sets = {sp: {r.image_path for r in YoloDataset(tmp_path, split=sp).records} for sp in ("train", "val", "test")}
    assert [len(sets[sp]) for sp in ("train", "val", "test")] == [7, 1, 2]
    assert not sets["train"] & sets["val"] and not sets["train"] & sets["test"]


def test_quad_lines_and_missing_label_file(tmp_path):
    write_image(tmp_path / "images/train/a.jpg", 100, 100)
    write_image(tmp_path / "images/train/b.jpg", 100, 100)
    (tmp_path / "labels/train").mkdir(parents=True)
    (tmp_path / "labels/train/a.txt").write_text("0 0.5 0.1 0.1 0.1 0.1 0.5 0.5 0.5\n\n")
    with pytest.warns(DatasetWarning, match="images without a label file"):
        ds = YoloDataset(tmp_path, split="all")
    np.testing.assert_allclose(ds.annotations(0).quads[0], [[10, 10], [50, 10], [50, 50], [10, 50]], atol=1e-4)
    assert len(ds.annotations(1)) == 0


@pytest.mark.parametrize("line, msg", [("0 0.5 0.5 0.1", "line 2: 4 fields"), ("0 a 0.5 0.1 0.1", "line 2: not numbers"),
                                       ("1.5 0.5 0.5 0.1 0.1", "line 2: class '1.5'"),
                                       ("0 0.5 0.5 -0.1 0.1", "line 2: negative width")])
def test_malformed_lines_name_file_and_line(tmp_path, line, msg):
    p = tmp_path / "x.txt"
    p.write_text("0 0.5 0.5 0.1 0.1\n" + line + "\n")
    with pytest.raises(ValueError, match=rf"x\.txt: {msg}.*expected 'class cx cy w h'"):
        read_yolo_txt(p, 0)


def test_far_outside_box_is_an_error(tmp_path):
    write_image(tmp_path / "images/train/a.jpg", 100, 100)
    (tmp_path / "labels/train").mkdir(parents=True)
    (tmp_path / "labels/train/a.txt").write_text("0 0.5 0.5 0.1 0.1\n0 0.95 0.5 0.3 0.1\n")
    with pytest.raises(ValueError, match=r"a\.txt: entry line 2: .*outside"):
        YoloDataset(tmp_path, split="all")


def test_folder_split_mode(tmp_path):
    write_yolo_root(tmp_path, n=3, subset="train")
    write_yolo_root(tmp_path, n=2, subset="val")
    assert len(YoloDataset(tmp_path, split="val", split_mode="folders")) == 2
    assert len(YoloDataset(tmp_path, split="all", split_mode="folders")) == 5
    with pytest.raises(FileNotFoundError, match=r"images/test does not exist"):
        YoloDataset(tmp_path, split="test", split_mode="folders")


def test_shared_spb_all_counts(shared_data):
    ds = YoloDataset(shared_data / "spb_facades", split="all", source="spb")
    assert (len(ds), sum(len(ds.annotations(i)) for i in range(len(ds)))) == (561, 4557)



def test_complete_labels_flag_travels_with_samples(tmp_path):
    write_yolo_root(tmp_path, n=4, w=80, h=40)
    assert YoloDataset(tmp_path, split="all").annotations(0).complete_labels is True
    ds = YoloDataset(tmp_path, split="all", complete_labels=False)
    assert ds.annotations(1).complete_labels is False and ds[2].complete_labels is False
    with pytest.raises(ValueError, match="complete_labels"):
        YoloDataset(tmp_path, split="all", complete_labels="no")


def test_spb_config_marks_labels_incomplete():
    from omegaconf import OmegaConf

    from windowcount.config import CONFIG_DIR as CONF_DIR
    assert OmegaConf.load(CONF_DIR / "data" / "spb.yaml").complete_labels is False
    assert OmegaConf.load(CONF_DIR / "data" / "cmp.yaml").complete_labels is True
