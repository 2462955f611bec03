"""Writers of tiny fixture datasets in every format the loaders read (used by the tests)."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

# A colour that is not symmetric under BGR<->RGB, to catch a missing conversion.
RGB_FILL = (200, 40, 10)


def write_image(path: Path, w: int, h: int, rgb: tuple[int, int, int] = RGB_FILL) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = rgb[::-1]  # cv2 writes BGR
    ok = cv2.imwrite(str(path), img)
    assert ok, path
    return path


def write_garbage(path: Path) -> Path:
    """A file with an image extension that no reader can open."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"this is not an image" * 10)
    return path


def write_truncated_png(path: Path, w: int, h: int) -> Path:
    """PNG bytes (whatever the extension) whose header (size) is readable but pixel data cut off."""
    tmp = write_image(path.with_name(path.stem + "_full.png"), w, h)
    data = tmp.read_bytes()
    tmp.unlink()
    path.write_bytes(data[:60])
    return path


def cmp_object(rows: tuple[float, float], cols: tuple[float, float], label: str = "window", lid: int = 3) -> str:
    """One CMP <object>; as in the real files, <x> holds the rows and <y> the columns."""
    return (
        f"<object>\r<points>\r<x>\r{rows[0]}\r</x>\r<x>\r{rows[1]}\r</x>\r<y>\r{cols[0]}\r</y>\r<y>\r{cols[1]}\r</y>\r"
        f"</points>\r<label>\r{lid}\r</label>\r<labelname>\r{label}\r</labelname>\r<flag>\r1\r</flag>\r</object>\r"
    )


def write_cmp_xml(path: Path, objects: list[str]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(objects), newline="")
    return path


def labelme_doc(image_name: str, w: int, h: int, shapes: list[dict]) -> dict:
    return {"version": "4.5.6", "flags": {}, "shapes": shapes, "imagePath": image_name, "imageData": None,
            "imageHeight": h, "imageWidth": w}


def labelme_shape(points, label: str = "window", shape_type: str = "polygon") -> dict:
    return {"label": label, "points": [list(map(float, p)) for p in points], "group_id": None,
            "shape_type": shape_type, "flags": {}}


def write_json(path: Path, doc) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1))
    return path


def zju_points(x1: float, y1: float, x2: float, y2: float) -> list[list[float]]:
    """A box's corners in the published zju order: left-top, left-bottom, right-bottom, right-top."""
    return [[x1, y1], [x1, y2], [x2, y2], [x2, y1]]


def write_cmp_root(root: Path, n: int = 10, w: int = 100, h: int = 50) -> Path:
    """ROOT/base/cmp_bNNNN.{jpg,xml,png}; image k has k % 3 + 1 windows plus one door."""
    base = root / "base"
    for k in range(1, n + 1):
        stem = f"cmp_b{k:04d}"
        write_image(base / f"{stem}.jpg", w, h)
        write_image(base / f"{stem}.png", w, h, (1, 2, 3))  # the label mask beside the photo
        objs = [cmp_object((0.0, 1.0), (0.0, 1.0), "facade", 2), cmp_object((0.1, 0.3), (0.5, 0.9), "door", 4)]
        objs += [cmp_object((0.2, 0.4), (0.1 * j, 0.1 * j + 0.05)) for j in range(k % 3 + 1)]
        write_cmp_xml(base / f"{stem}.xml", objs)
    return root


def write_yolo_root(root: Path, n: int = 10, w: int = 80, h: int = 40, subset: str = "train") -> Path:
    """ROOT/{images,labels}/<subset>; image k has k % 4 windows (class 0) and one class-5 door."""
    for k in range(n):
        write_image(root / "images" / subset / f"img_{k}.jpg", w, h)
        lines = ["5 0.5 0.5 0.2 0.4"] + [f"0 {0.1 + 0.2 * j} 0.5 0.1 0.2" for j in range(k % 4)]
        p = root / "labels" / subset / f"img_{k}.txt"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("\n".join(lines) + "\n")
    return root


def write_zju_root(root: Path, n_json: int = 6, n_xml: int = 4, n_test: int = 3, w: int = 120, h: int = 90) -> Path:
    """The published zju layout with LabelMe (zju corner order) and CMP XML files."""
    for part in ("TRAIN/JSON", "TRAIN/XML", "TEST"):
        for sub in ("images", "annotation"):
            (root / part / sub).mkdir(parents=True, exist_ok=True)
    for k in range(n_json):
        name = f"j{k:03d}.jpg"
        write_image(root / "TRAIN/JSON/images" / name, w, h)
        shapes = [labelme_shape(zju_points(10, 20, 30, 50)), labelme_shape([[1, 1], [5, 5]], "door", "rectangle")]
        write_json(root / f"TRAIN/JSON/annotation/j{k:03d}.json", labelme_doc(name, w, h, shapes))
    for k in range(n_xml):
        write_image(root / f"TRAIN/XML/images/x{k:03d}.png", w, h)
        write_cmp_xml(root / f"TRAIN/XML/annotation/x{k:03d}.xml", [cmp_object((0.5, 1.0), (0.25, 0.5))] * 2)
    for k in range(n_test):
        name = f"t{k:03d}.jpg"
        write_image(root / "TEST/images" / name, w, h)
        if k % 2 == 0:
            write_json(root / f"TEST/annotation/t{k:03d}.json", labelme_doc(name, w, h, [labelme_shape(zju_points(0, 0, 60, 45))]))
        else:
            write_cmp_xml(root / f"TEST/annotation/t{k:03d}.xml", [cmp_object((0.0, 0.5), (0.0, 0.5))])
    return root


def coco_doc(n_images: int = 10, w: int = 64, h: int = 48) -> dict:
    """A COCO document: per image two windows (one box, one polygon), a crowd window, a door."""
    images = [{"id": k + 1, "file_name": f"imgs/im{k}.png", "width": w, "height": h} for k in range(n_images)]
    anns = []
    for im in images:
        anns.append({"id": len(anns) + 1, "image_id": im["id"], "category_id": 7, "bbox": [4, 6, 10, 12], "iscrowd": 0})
        anns.append({"id": len(anns) + 1, "image_id": im["id"], "category_id": 7, "bbox": [30, 5, 20, 20],
                     "segmentation": [[50, 25, 30, 5, 50, 5, 30, 25]], "iscrowd": 0})
        anns.append({"id": len(anns) + 1, "image_id": im["id"], "category_id": 7, "bbox": [0, 30, 60, 15], "iscrowd": 1,
                     "segmentation": {"counts": [0, 10], "size": [h, w]}})
        anns.append({"id": len(anns) + 1, "image_id": im["id"], "category_id": 2, "bbox": [1, 1, 2, 2], "iscrowd": 0})
    cats = [{"id": 2, "name": "door"}, {"id": 7, "name": "Window"}]
    return {"images": images, "annotations": anns, "categories": cats}


def write_coco(root: Path, doc: dict, ann: str = "ann.json") -> Path:
    for im in doc["images"]:
        write_image(root / im["file_name"], im["width"], im["height"])
    return write_json(root / ann, doc)


# IIITH image names: every building prefix, with spaces and underscores as in the real files
IIITH_NAMES = [f"Bakul_{k}" for k in range(4)] + [f"Vindhya {k}" for k in range(3)] + ["NFQ_1", "OBH_1", "Anand Niwas 1"]


def write_iiith(root: Path, names: list[str], shapes: list[dict] | None = None, w: int = 100, h: int = 80) -> Path:
    """ROOT/images/NAME.jpg + ROOT/annotation/NAME.json (LabelMe); by default a scrambled polygon
    window, a rectangle window given bottom-right first, and a door."""
    for n in names:
        write_image(root / "images" / f"{n}.jpg", w, h)
        sh = shapes if shapes is not None else [
            labelme_shape([[40, 10], [10, 12], [12, 40], [42, 38]]),          # polygon, scrambled order
            labelme_shape([[90, 70], [60, 50]], shape_type="rectangle"),      # rectangle, BR then TL
            labelme_shape([[0, 0], [5, 5]], label="door", shape_type="rectangle"),
        ]
        write_json(root / "annotation" / f"{n}.json", labelme_doc(f"{n}.jpg", w, h, sh))
    return root
