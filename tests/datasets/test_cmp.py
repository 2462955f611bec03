import numpy as np
import pytest

from windowcount.datasets.base import DatasetWarning
from windowcount.datasets.cmp import CmpFacade
from windowcount.datasets.cmp_xml import read_cmp_xml
from windowcount.structures import CORNER_ORDER
from tests.helpers.dataset_writers import (RGB_FILL, cmp_object, write_cmp_root, write_cmp_xml, write_garbage, write_image,
                                    write_truncated_png)


def one_image_root(tmp_path, objects, w=100, h=50, ext=".png"):
    base = tmp_path / "base"
    write_image(base / f"cmp_b0001{ext}", w, h)
    write_cmp_xml(base / "cmp_b0001.xml", objects)
    return tmp_path


def test_transposed_coordinates_become_image_quads_in_corner_order(tmp_path):
    # <x> are rows (0.2..0.4 of H=50), <y> columns (0.1..0.3 of W=100).
    root = one_image_root(tmp_path, [cmp_object((0.2, 0.4), (0.1, 0.3)), cmp_object((0.0, 1.0), (0.0, 1.0), "door")])
    ds = CmpFacade(tmp_path, split="all", image_exts=[".png"])
    s = ds.annotations(0)
    assert CORNER_ORDER == ("top_left", "top_right", "bottom_right", "bottom_left")
    np.testing.assert_allclose(s.quads[0], [[10, 10], [30, 10], [30, 20], [10, 20]], atol=1e-4)
    assert len(s) == 1 and s.source == "cmp" and s.facade_id == "cmp_b0001"
    assert s.image.size == 0 and s.image.shape[:2] == (50, 100)
    full = ds[0]
    assert full.image.shape == (50, 100, 3) and full.image.dtype == np.uint8
    assert tuple(full.image[0, 0]) == RGB_FILL  # RGB, not BGR (PNG is lossless)
    # transposed=False reads the file literally (x = columns).
    lit = CmpFacade(root, split="all", image_exts=[".png"], transposed=False).annotations(0)
    np.testing.assert_allclose(lit.quads[0, 0], [20, 5], atol=1e-4)


def test_split_rule_on_fixture(tmp_path):
    write_cmp_root(tmp_path, n=10)
    parts = {s: CmpFacade(tmp_path, split=s) for s in ("train", "val", "test", "all")}
    assert [len(parts[s]) for s in ("train", "val", "test", "all")] == [7, 1, 2, 10]
    paths = {s: {r.image_path for r in d.records} for s, d in parts.items()}
    assert paths["train"] | paths["val"] | paths["test"] == paths["all"]
    assert not paths["train"] & paths["test"] and not paths["val"] & paths["test"]
    assert all(p.endswith(".jpg") for p in paths["all"])  # not the .png label masks
    # window count: image k has k % 3 + 1 windows
    assert sum(len(parts["all"].annotations(i)) for i in range(10)) == sum(k % 3 + 1 for k in range(1, 11))
    assert {r.image_path for r in CmpFacade(tmp_path, split="train").records} == paths["train"]


def test_missing_root_names_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        CmpFacade(tmp_path / "nowhere")


def test_malformed_xml_names_file_and_line(tmp_path):
    p = write_cmp_xml(tmp_path / "a.xml", [cmp_object((0.1, 0.2), (0.1, 0.2)), "<object><points><x>0.1</x></points"])
    with pytest.raises(ValueError, match=r"a\.xml: malformed XML at line \d+.*expected a sequence of <object>"):
        read_cmp_xml(p)


def test_wrong_number_of_coordinates_names_object(tmp_path):
    bad = "<object><points><x>0.1</x><x>0.2</x><x>0.3</x><y>0.1</y><y>0.2</y></points><labelname>window</labelname></object>"
    p = write_cmp_xml(tmp_path / "a.xml", [cmp_object((0.1, 0.2), (0.1, 0.2)), bad])
    with pytest.raises(ValueError, match=r"a\.xml: <object> 1 \(window\): 3 <x> and 2 <y>"):
        read_cmp_xml(p)


def test_non_numeric_coordinate(tmp_path):
    bad = "<object><points><x>0.1</x><x>abc</x><y>0.1</y><y>0.2</y></points><labelname>window</labelname></object>"
    with pytest.raises(ValueError, match=r"<object> 0 \(window\): coordinate is not a number"):
        read_cmp_xml(write_cmp_xml(tmp_path / "a.xml", [bad]))


def test_missing_image_names_annotation(tmp_path):
    write_cmp_xml(tmp_path / "base" / "cmp_b0001.xml", [cmp_object((0.1, 0.2), (0.1, 0.2))])
    with pytest.raises(FileNotFoundError, match=r"cmp_b0001\.xml: no image"):
        CmpFacade(tmp_path, split="all")


def test_corners_slightly_outside_are_clipped_with_warning(tmp_path):
    one_image_root(tmp_path, [cmp_object((0.2, 1.01), (0.1, 0.3))])
    with pytest.warns(DatasetWarning, match="clipped"):
        ds = CmpFacade(tmp_path, split="all", image_exts=[".png"])
    assert ds.annotations(0).quads[..., 1].max() == pytest.approx(50.0)


def test_corners_far_outside_raise_naming_entry(tmp_path):
    one_image_root(tmp_path, [cmp_object((0.2, 0.4), (0.1, 0.3)), cmp_object((0.2, 1.5), (0.1, 0.3))])
    with pytest.raises(ValueError, match=r"cmp_b0001\.xml: entry <object> 1: .*outside the 100x50 image"):
        CmpFacade(tmp_path, split="all", image_exts=[".png"])


def test_unreadable_image_is_skipped_with_warning_and_count(tmp_path):
    write_cmp_root(tmp_path, n=4)
    write_garbage(tmp_path / "base" / "cmp_b0002.jpg")
    with pytest.warns(DatasetWarning, match=r"unreadable images skipped: 1 .*cmp_b0002\.jpg"):
        ds = CmpFacade(tmp_path, split="all")
    assert len(ds) == 3 and len(ds.skipped_images) == 1
    with pytest.raises(OSError, match="cmp_b0002.jpg"):
        CmpFacade(tmp_path, split="all", on_bad_image="error")


def write_undecodable_png(path, w: int, h: int):
    """PNG bytes (whatever the extension) complete to IEND, header readable, pixel data not zlib."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", b"not zlib data") + chunk(b"IEND", b""))
    return path


def test_truncated_image_is_skipped_at_construction(tmp_path):
    write_cmp_root(tmp_path, n=3)
    write_truncated_png(tmp_path / "base" / "cmp_b0001.jpg", 100, 50)  # header fine, pixels cut off
    with pytest.warns(DatasetWarning, match=r"truncated images skipped: 1 .*cmp_b0001\.jpg"):
        ds = CmpFacade(tmp_path, split="all")
    assert len(ds) == 2 and ds.skipped_images == [str(tmp_path / "base" / "cmp_b0001.jpg")]


def test_undecodable_image_in_getitem_warns_and_uses_next(tmp_path):
    write_cmp_root(tmp_path, n=3)
    # complete to its end marker, so construction keeps it; decoding fails
    write_undecodable_png(tmp_path / "base" / "cmp_b0001.jpg", 100, 50)
    ds = CmpFacade(tmp_path, split="all")
    assert len(ds) == 3
    with pytest.warns(DatasetWarning, match=r"cmp_b0001\.jpg: image cannot be decoded, skipped \(1 skipped"):
        s = ds[0]
    assert s.path.endswith("cmp_b0002.jpg") and ds.skipped_images == [str(tmp_path / "base" / "cmp_b0001.jpg")]
    strict = CmpFacade(tmp_path, split="all", on_bad_image="error")
    with pytest.raises(OSError, match="cannot be decoded"):
        strict[0]


def test_shared_cmp_all_counts(shared_data):
    ds = CmpFacade(shared_data / "cmp_facade", split="all")
    n_windows = sum(len(ds.annotations(i)) for i in range(len(ds)))
    assert (len(ds), n_windows) == (378, 12222)
    # Transposition check without decoding: windows are taller than wide on most facades.
    q = np.concatenate([ds.annotations(i).boxes for i in range(len(ds))])
    assert np.median(q[:, 3] - q[:, 1]) > np.median(q[:, 2] - q[:, 0])


def test_dataset_pickles_for_dataloader_workers(tmp_path):
    import pickle

    write_cmp_root(tmp_path, n=3)
    ds = CmpFacade(tmp_path, split="all")
    back = pickle.loads(pickle.dumps(ds))
    assert len(back) == 3 and back[1].path == ds[1].path
    np.testing.assert_array_equal(back.annotations(2).quads, ds.annotations(2).quads)


def test_an_image_without_its_xml_is_named_not_loaded(tmp_path):
    root = one_image_root(tmp_path, [cmp_object((0.2, 0.4), (0.1, 0.3))], ext=".jpg")
    write_image(root / "base" / "cmp_b0002.jpg", 100, 50)  # its XML is missing
    with pytest.warns(DatasetWarning, match=r"images without their .xml annotation \(not loaded\): 1 \(e.g. .*cmp_b0002.jpg\)"):
        ds = CmpFacade(root, split="all")
    assert len(ds) == 1 and ds.records[0].image_path.endswith("cmp_b0001.jpg")
