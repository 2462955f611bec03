"""Fuzzing the annotation parsers (issue 15): random byte and value mutations of a valid fixture.

Each parser must either return a result or raise its documented error, a ValueError (or a
FileNotFoundError for an image that is not there) whose message names the file; never a bare
KeyError / IndexError / TypeError / UnicodeDecodeError or a numpy ValueError without the file.
Seeded ``random.Random`` loops, a few seconds in all.
"""
from __future__ import annotations

import copy
import json
import random
import warnings
from pathlib import Path

import numpy as np
import pytest

from windowcount.datasets.base import DatasetWarning
from windowcount.datasets.cmp import CmpFacade
from windowcount.datasets.cmp_xml import read_cmp_xml
from windowcount.datasets.coco import CocoDataset
from windowcount.datasets.labelme import read_labelme
from windowcount.datasets.yolo import YoloDataset, read_yolo_txt
from tests.helpers.dataset_writers import (cmp_object, coco_doc, labelme_doc, labelme_shape, write_coco, write_image,
                                           write_yolo_root)

TOKENS = [b'"', b"{", b"}", b"[", b"]", b",", b":", b"-", b".", b"e", b"nan", b"inf", b"1e999", b"-1", b"0", b"9" * 30,
          b"\xff", b"\xe9", b"\x00", b"\n", b"\r", b" ", b"\t", b"<", b">", b"/", b"&", b"&#0;", b"<object>", b"</x>",
          b"null", b"true", b"\xef\xbb\xbf"]


def mutate(data: bytes, rng: random.Random) -> bytes:
    """1-4 random edits: overwrite, insert a token, delete, duplicate a range, truncate."""
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        n = len(b)
        op = rng.randrange(5)
        i = rng.randrange(n + 1)
        if op == 0 and n:
            b[min(i, n - 1)] = rng.randrange(256)
        elif op == 1:
            b[i:i] = rng.choice(TOKENS)
        elif op == 2 and n:
            del b[i:i + rng.randint(1, 16)]
        elif op == 3 and n:
            j = min(n, i + rng.randint(1, 32))
            b[j:j] = b[i:j]
        elif op == 4:
            del b[i:]
    return bytes(b)


def check_error(e: BaseException, *files: Path) -> None:
    """The documented failure: ValueError or FileNotFoundError naming one of ``files``."""
    assert type(e) in (ValueError, FileNotFoundError), f"{type(e).__name__}: {e}"
    assert any(str(f) in str(e) for f in files), f"message does not name the file: {e}"


def run(fn, *files: Path) -> object:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DatasetWarning)
            return fn()
    except Exception as e:  # noqa: BLE001 - the point: which exceptions escape
        check_error(e, *files)
        return None


# ----------------------------------------------------------------------------- COCO JSON
WEIRD = [None, "", "1234", "../x.png", [], {}, [1, 2], [[1, 2, 3, 4]], -5, 0, 1e308, float("nan"), True, 10 ** 30,
         {"a": 1}, "imgs/im0.png", 7, 1]


def _paths(doc, prefix=()):
    """Every (container, key) position in a JSON tree."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield doc, k
            yield from _paths(v)
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield doc, i
            yield from _paths(v)


def test_fuzz_coco(tmp_path):
    doc = coco_doc(2)
    write_coco(tmp_path, doc)
    ann = tmp_path / "ann.json"
    valid = json.dumps(doc, indent=1).encode()
    rng = random.Random(15)
    results = 0
    for it in range(300):
        if it % 2:
            data = mutate(valid, rng)
        else:  # a value of the wrong type or range somewhere in the tree
            d = copy.deepcopy(doc)
            for _ in range(rng.randint(1, 2)):
                container, key = rng.choice(list(_paths(d)))
                container[key] = copy.deepcopy(rng.choice(WEIRD))
            data = json.dumps(d).encode()
        ann.write_bytes(data)
        ds = run(lambda: CocoDataset(tmp_path, "all", "ann.json"), ann, tmp_path)
        if ds is not None:
            results += 1
            for i in range(len(ds)):
                ds.annotations(i)
    assert 10 < results < 290  # both outcomes are exercised


# ----------------------------------------------------------------------------- CMP XML
def test_fuzz_cmp_xml(tmp_path):
    xml = tmp_path / "base" / "cmp_b0001.xml"
    write_image(tmp_path / "base" / "cmp_b0001.jpg", 100, 50)
    valid = "".join([cmp_object((0.2, 0.4), (0.1, 0.3)), cmp_object((0.0, 1.0), (0.0, 1.0), "door"),
                     cmp_object((0.5, 0.9), (0.6, 0.8))]).encode()
    rng = random.Random(16)
    results = 0
    for it in range(600):
        xml.write_bytes(mutate(valid, rng))
        if run(lambda: read_cmp_xml(xml), xml) is not None:
            results += 1
        if it % 10 == 0:
            run(lambda: CmpFacade(tmp_path, split="all"), xml)
    assert 10 < results < 590


# ----------------------------------------------------------------------------- YOLO labels
def test_fuzz_yolo_lines(tmp_path):
    write_yolo_root(tmp_path, n=1, w=80, h=40)
    txt = tmp_path / "labels" / "train" / "img_0.txt"
    valid = b"0 0.5 0.5 0.2 0.4\n5 0.1 0.2 0.1 0.1\n0 0.1 0.1 0.3 0.1 0.3 0.3 0.1 0.3\n"
    rng = random.Random(17)
    results = 0
    for it in range(800):
        txt.write_bytes(mutate(valid, rng))
        if run(lambda: read_yolo_txt(txt, 0), txt) is not None:
            results += 1
        if it % 10 == 0:
            run(lambda: YoloDataset(tmp_path, split="all"), txt)
    assert 10 < results < 790


# ----------------------------------------------------------------------------- LabelMe JSON
def test_fuzz_labelme(tmp_path):
    p = tmp_path / "a.json"
    doc = labelme_doc("a.jpg", 100, 80, [labelme_shape([[40, 10], [10, 12], [12, 40], [42, 38]]),
                                         labelme_shape([[90, 70], [60, 50]], shape_type="rectangle")])
    valid = json.dumps(doc).encode()
    rng = random.Random(18)
    results = 0
    for it in range(400):
        if it % 2:
            data = mutate(valid, rng)
        else:
            d = copy.deepcopy(doc)
            container, key = rng.choice(list(_paths(d)))
            container[key] = copy.deepcopy(rng.choice(WEIRD))
            data = json.dumps(d).encode()
        p.write_bytes(data)
        if run(lambda: read_labelme(p), p) is not None:
            results += 1
    assert 10 < results < 390  # both outcomes are exercised

    # The fixture itself, and random valid files: they parse to the shapes written, window labels only.
    p.write_bytes(valid)
    lm = read_labelme(p)
    assert (lm.image_path, lm.size, [s.shape_type for s in lm.shapes]) == ("a.jpg", (80, 100), ["polygon", "rectangle"])
    assert [_box(s.points) for s in lm.shapes] == [[10, 10, 42, 40], [60, 50, 90, 70]]
    for it in range(150):
        w, h = rng.randint(1, 4000), rng.randint(1, 4000)
        shapes, want = [], []
        for k in range(rng.randint(0, 6)):
            label = rng.choice(["window", "Window", " WINDOW ", "door", "balcony"])
            kind = rng.choice(["polygon", "rectangle", None])
            n = 2 if kind == "rectangle" else rng.randint(3, 8)
            pts = [[round(rng.uniform(-5, w + 5), rng.choice([0, 1, 3])), round(rng.uniform(-5, h + 5), rng.choice([0, 1, 3]))]
                   for _ in range(n)]
            shapes.append(labelme_shape(pts, label, kind))
            if label.strip().lower() == "window":
                want.append((k, label, kind or "polygon", pts))
        valid_doc = labelme_doc(f"img_{it}.jpg", w, h, shapes)
        p.write_text(json.dumps(valid_doc, indent=rng.choice([None, 1])))
        lm = read_labelme(p)  # a valid file: no error
        assert lm.path == p and lm.image_path == f"img_{it}.jpg" and lm.size == (h, w)
        assert [(s.index, s.label, s.shape_type) for s in lm.shapes] == [x[:3] for x in want]
        for s, (_, _, _, pts) in zip(lm.shapes, want):
            assert s.points.shape == (len(pts), 2) and s.points.dtype.name == "float32"
            assert s.points.tolist() == [[float(np.float32(v)) for v in pt] for pt in pts]
            assert _box(s.points) == _box(np.asarray(pts, np.float32))
        assert len(read_labelme(p, labels=("window", "door")).shapes) == sum(
            sh["label"].strip().lower() in ("window", "door") for sh in shapes)


def _box(points) -> list[float]:
    """The axis-aligned box [x1, y1, x2, y2] of a shape's points."""
    pts = np.asarray(points, np.float64)
    return [*pts.min(0).tolist(), *pts.max(0).tolist()]


@pytest.mark.parametrize("data", [b"[" * 100000, b'{"images": ' + b"[" * 100000])
def test_deeply_nested_json_names_the_file(tmp_path, data):
    write_coco(tmp_path, coco_doc(1))
    (tmp_path / "ann.json").write_bytes(data)
    with pytest.raises(ValueError, match=r"ann\.json: (JSON nested too deeply|malformed JSON)"):
        CocoDataset(tmp_path, "all", "ann.json")
