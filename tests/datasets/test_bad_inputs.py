"""Absurd and broken dataset inputs (issue 15): each is refused with a message naming the file and
the entry, or skipped with a counted DatasetWarning; none passes silently."""
import json
import struct
import zlib

import numpy as np
import pytest

from windowcount.datasets.base import DatasetWarning
from windowcount.datasets.cmp import CmpFacade
from windowcount.datasets.coco import CocoDataset
from windowcount.datasets.iiith import IiithWindows
from windowcount.datasets.yolo import YoloDataset, read_yolo_txt
from tests.helpers.dataset_writers import (coco_doc, labelme_doc, labelme_shape, write_cmp_root, write_coco, write_image,
                                           write_json, write_yolo_root)


def noisy_jpeg(path, w=100, h=50):
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8))
    return path


def big_png_header(path, w, h):
    """PNG bytes claiming w x h pixels (1-bit grey) with a tiny body: never decoded."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))
    return path


# ----------------------------------------------------------------------------- images
def test_truncated_jpeg_is_skipped_and_counted_at_construction(tmp_path):
    write_cmp_root(tmp_path, n=4)
    p = noisy_jpeg(tmp_path / "base" / "cmp_b0002.jpg")
    p.write_bytes(p.read_bytes()[:-300])  # valid header, body cut off
    with pytest.warns(DatasetWarning, match=r"truncated images skipped: 1 .*cmp_b0002\.jpg"):
        ds = CmpFacade(tmp_path, split="all")
    assert len(ds) == 3 and ds.skipped_images == [str(p)]
    with pytest.raises(OSError, match=r"cmp_b0002\.jpg: truncated JPEG"):
        CmpFacade(tmp_path, split="all", on_bad_image="error")


def test_image_over_the_pixel_limit_is_skipped_naming_both_sizes(tmp_path):
    write_cmp_root(tmp_path, n=3, w=100, h=50)
    big_png_header(tmp_path / "base" / "cmp_b0003.jpg", 20000, 20000)  # a PNG under a .jpg name
    with pytest.warns(DatasetWarning, match=r"images over the pixel limit skipped: 1 .*cmp_b0003\.jpg"):
        ds = CmpFacade(tmp_path, split="all")
    assert len(ds) == 2 and len(ds.skipped_images) == 1
    with pytest.raises(OSError, match=r"cmp_b0003\.jpg: 20000x20000 = 400000000 pixels, over the limit of 100000000"):
        CmpFacade(tmp_path, split="all", on_bad_image="error")


def test_image_going_bad_after_construction_is_named_with_the_reason(tmp_path, monkeypatch):
    write_cmp_root(tmp_path, n=2)
    ds = CmpFacade(tmp_path, split="all")
    monkeypatch.setenv("WINDOWCOUNT_MAX_IMAGE_PIXELS", "10")
    with pytest.warns(DatasetWarning, match=r"cmp_b0001\.jpg: 100x50 = 5000 pixels, over the limit of 10 pixels"):
        with pytest.raises(OSError, match="none of the 2 images"):
            ds[0]
    assert len(ds.skipped_images) == 2


# ----------------------------------------------------------------------------- CMP XML
def test_empty_cmp_xml_is_named_and_its_image_left_out(tmp_path):
    from windowcount.datasets.cmp_xml import read_cmp_xml

    write_cmp_root(tmp_path, n=3)
    xml = tmp_path / "base" / "cmp_b0002.xml"
    for data in (b"", b"  \r\n "):
        xml.write_bytes(data)
        with pytest.warns(DatasetWarning, match=r"empty annotation files \(image not loaded\): 1 .*cmp_b0002\.xml"):
            ds = CmpFacade(tmp_path, split="all")
        assert len(ds) == 2 and all(r.ann_path != str(xml) for r in ds.records)
        with pytest.raises(ValueError, match=r"cmp_b0002\.xml: empty file.*expected a sequence of <object>"):
            read_cmp_xml(xml)


def test_cmp_xml_with_bom_reads(tmp_path):
    write_cmp_root(tmp_path, n=1)
    xml = tmp_path / "base" / "cmp_b0001.xml"
    xml.write_bytes(b"\xef\xbb\xbf" + xml.read_bytes())
    assert len(CmpFacade(tmp_path, split="all").annotations(0)) == 2


def test_zero_area_cmp_box_is_skipped_with_a_warning(tmp_path):
    from tests.helpers.dataset_writers import cmp_object, write_cmp_xml

    write_image(tmp_path / "base" / "cmp_b0001.jpg", 100, 50)
    write_cmp_xml(tmp_path / "base" / "cmp_b0001.xml",
                  [cmp_object((0.2, 0.4), (0.1, 0.3)), cmp_object((0.2, 0.2), (0.1, 0.3))])
    # default: kept, with a counted warning naming the entry (the published CMP set has one 0x0 point)
    with pytest.warns(DatasetWarning, match=r"zero-area windows kept .*: 1 .*cmp_b0001\.xml <object> 1"):
        ds = CmpFacade(tmp_path, split="all")
    assert len(ds.annotations(0)) == 2
    with pytest.warns(DatasetWarning, match=r"zero-area windows skipped: 1 .*cmp_b0001\.xml <object> 1"):
        ds = CmpFacade(tmp_path, split="all", zero_area_windows="skip")
    assert len(ds.annotations(0)) == 1
    with pytest.raises(ValueError, match=r"cmp_b0001\.xml: entry <object> 1: window of zero area"):
        CmpFacade(tmp_path, split="all", zero_area_windows="error")


# ----------------------------------------------------------------------------- YOLO
def test_yolo_label_without_image_is_warned_and_counted(tmp_path):
    write_yolo_root(tmp_path, n=3)
    (tmp_path / "labels/train/ghost.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    (tmp_path / "labels/train/ghost2.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    with pytest.warns(DatasetWarning, match=r"label files without an image \(not loaded\): 2 .*ghost\.txt"):
        ds = YoloDataset(tmp_path, split="all")
    assert len(ds) == 3 and ds.problems.count("label files without an image (not loaded)") == 2


def test_yolo_utf8_errors_name_the_file_and_bom_reads(tmp_path):
    p = tmp_path / "x.txt"
    p.write_bytes(b"0 0.5 0.5 0.1 0.1\n0 0.5 0.5 0.1 0.1 \xff\n")
    with pytest.raises(ValueError, match=r"x\.txt: line 2: not UTF-8 text"):
        read_yolo_txt(p, 0)
    p.write_bytes(b"\xef\xbb\xbf0 0.5 0.5 0.1 0.1\n")  # as Excel / Notepad write it
    assert len(read_yolo_txt(p, 0)[0]) == 1


@pytest.mark.parametrize("line", ["nan 0.5 0.5 0.1 0.1", "inf 0.5 0.5 0.1 0.1", "1e400 0.5 0.5 0.1 0.1"])
def test_yolo_non_finite_class_names_the_line(tmp_path, line):
    p = tmp_path / "x.txt"
    p.write_text(line + "\n")
    with pytest.raises(ValueError, match=r"x\.txt: line 1: class .* is not a non-negative integer") as e:
        read_yolo_txt(p, 0)
    assert type(e.value) is ValueError


def test_yolo_zero_area_box_is_skipped(tmp_path):
    write_image(tmp_path / "images/train/a.jpg", 100, 100)
    (tmp_path / "labels/train").mkdir(parents=True)
    (tmp_path / "labels/train/a.txt").write_text("0 0.5 0.5 0.1 0.1\n0 0.5 0.5 0 0.1\n0 0.3 0.3 0.2 0.0\n")
    with pytest.warns(DatasetWarning, match=r"zero-area windows skipped: 2"):
        ds = YoloDataset(tmp_path, split="all", zero_area_windows="skip")
    assert len(ds.annotations(0)) == 1


# ----------------------------------------------------------------------------- COCO
def test_coco_bbox_as_a_string_names_the_annotation(tmp_path):
    doc = coco_doc(2)
    doc["annotations"][0]["bbox"] = "1234"  # read character by character before
    write_coco(tmp_path, doc)
    with pytest.raises(ValueError, match=r"ann\.json: annotation id 1: .*\[x, y, w, h\].*got bbox='1234'"):
        CocoDataset(tmp_path, "all", "ann.json")
    doc["annotations"][0]["bbox"] = ["4", "6", "10", "12"]
    write_json(tmp_path / "ann.json", doc)
    with pytest.raises(ValueError, match=r"annotation id 1: .*\[x, y, w, h\]"):
        CocoDataset(tmp_path, "all", "ann.json")
    doc["annotations"][0]["bbox"] = [4, 6, 10, 12]
    doc["annotations"][1]["segmentation"] = [["50", "25", "30", "5", "50", "5", "30", "25"]]
    write_json(tmp_path / "ann.json", doc)
    with pytest.raises(ValueError, match=r"annotation id 2: segmentation is not 8 numbers"):
        CocoDataset(tmp_path, "all", "ann.json")


@pytest.mark.parametrize("name", ["../outside.png", "imgs/../../outside.png", "/abs/outside.png", "C:\\x\\outside.png",
                                  "imgs\\..\\..\\outside.png"])
def test_coco_file_name_outside_the_root_is_refused(tmp_path, name):
    root = tmp_path / "root"
    doc = coco_doc(2)
    write_coco(root, doc)
    write_image(tmp_path / "outside.png", 64, 48)
    doc["images"][1]["file_name"] = name
    write_json(root / "ann.json", doc)
    with pytest.raises(ValueError, match=r"ann\.json: images\[1\]: file_name .*outside\.png.* inside the root"):
        CocoDataset(root, "all", "ann.json")


def test_coco_zero_area_bbox_is_skipped(tmp_path):
    doc = coco_doc(2)
    doc["annotations"][0]["bbox"] = [4, 6, 0, 12]
    write_coco(tmp_path, doc)
    with pytest.warns(DatasetWarning, match=r"zero-area windows skipped: 1 .*ann\.json"):
        ds = CocoDataset(tmp_path, "all", "ann.json", zero_area_windows="skip")
    s = ds.annotations(0)
    assert len(s) == 2 and s.ignore.tolist() == [False, True]  # the ignore flags stay with their windows


def test_coco_utf8_error_names_the_file_and_bom_reads(tmp_path):
    doc = coco_doc(2)
    write_coco(tmp_path, doc)
    text = json.dumps(doc).encode()
    (tmp_path / "ann.json").write_bytes(b"\xef\xbb\xbf" + text)
    assert len(CocoDataset(tmp_path, "all", "ann.json")) == 2
    (tmp_path / "ann.json").write_bytes(text[:40] + b"\xe9" + text[40:])
    with pytest.raises(ValueError, match=r"ann\.json: line 1: not UTF-8 text at byte 40") as e:
        CocoDataset(tmp_path, "all", "ann.json")
    assert not isinstance(e.value, UnicodeDecodeError)


@pytest.mark.parametrize("edit, msg", [
    (lambda d: d["categories"].append("window"), r"categories\[2\]: expected an object"),
    (lambda d: d["images"][0].update(id=[1]), r"images\[0\]: 'id' must be an integer or a string"),
    (lambda d: d["annotations"][0].update(image_id={"a": 1}), r"annotations\[0\] \(id 1\): 'image_id' must be an integer or a string"),
    (lambda d: d["annotations"][0].update(category_id=[7]), r"annotations\[0\] \(id 1\): 'category_id' must be an integer or a string"),
    (lambda d: d["images"][0].update(file_name="imgs/a\0.png"), r"images\[0\]: file_name .* NUL"),
])
def test_coco_wrong_types_name_the_entry(tmp_path, edit, msg):
    doc = coco_doc(2)
    write_coco(tmp_path, doc)
    edit(doc)
    write_json(tmp_path / "ann.json", doc)
    with pytest.raises(ValueError, match=r"ann\.json: " + msg):
        CocoDataset(tmp_path, "all", "ann.json")


# ----------------------------------------------------------------------------- LabelMe (IIIT-H, zju)
def test_labelme_zero_area_rectangle_is_skipped_and_bom_reads(tmp_path):
    write_image(tmp_path / "images" / "Bakul_1.jpg", 100, 80)
    shapes = [labelme_shape([[10, 10], [30, 30]], shape_type="rectangle"),
              labelme_shape([[50, 50], [50, 50]], shape_type="rectangle")]  # a double click
    p = write_json(tmp_path / "annotation" / "Bakul_1.json", labelme_doc("Bakul_1.jpg", 100, 80, shapes))
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    with pytest.warns(DatasetWarning, match=r"zero-area windows skipped: 1 .*Bakul_1\.json"):
        ds = IiithWindows(tmp_path, split="all", zero_area_windows="skip")
    assert len(ds.annotations(0)) == 1


@pytest.mark.parametrize("size", [250, 0, -32, 256.0, True])
def test_a_training_crop_the_network_cannot_map_is_refused(size):
    # a crop off the padding multiple would give maps of another size than the encoded targets
    from windowcount.datasets.datamodule import FacadeDataModule

    with pytest.raises(ValueError, match=r"augment\.output_size.*multiple of codec\.pad_multiple \(32\)"):
        FacadeDataModule({"_target_": "x"}, augment={"output_size": size})
    assert FacadeDataModule({"_target_": "x"}, augment={"output_size": 256}).augment_cfg.output_size == 256
