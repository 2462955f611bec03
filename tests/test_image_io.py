"""The one PNG/JPEG writer: format from the suffix, channel order, atomic replace, errors naming the file."""
import cv2
import numpy as np
import pytest

from windowcount.image_io import read_rgb, write_image_atomic


def rgb_image() -> np.ndarray:
    img = np.zeros((6, 7, 3), np.uint8)
    img[..., 0] = 200  # red in RGB
    return img


def test_png_keeps_the_pixels_in_either_channel_order(tmp_path):
    p = tmp_path / "a.png"
    write_image_atomic(p, rgb_image(), order="rgb")
    assert np.array_equal(read_rgb(p), rgb_image())
    write_image_atomic(p, rgb_image(), order="bgr")  # the same array read as BGR: blue
    assert read_rgb(p)[0, 0].tolist() == [0, 0, 200]
    assert [q.name for q in tmp_path.iterdir()] == ["a.png"]  # replaced, no temporary file left


def test_jpeg_by_suffix_and_quality(tmp_path):
    noisy = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    hi = write_image_atomic(tmp_path / "hi.JPG", noisy, order="bgr", jpeg_quality=95)
    lo = write_image_atomic(tmp_path / "lo.jpeg", noisy, order="bgr", jpeg_quality=20)
    assert hi.read_bytes()[:2] == b"\xff\xd8" and lo.read_bytes()[:2] == b"\xff\xd8"  # JPEG magic
    assert lo.stat().st_size < hi.stat().st_size
    assert cv2.imread(str(hi)).shape == (64, 64, 3)


def test_grey_and_png_compression(tmp_path):
    grey = np.tile(np.arange(50, dtype=np.uint8), (40, 1))
    p = write_image_atomic(tmp_path / "g.png", grey, order="rgb", png_compression=9)
    assert np.array_equal(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), grey)


def test_errors_name_the_file(tmp_path):
    p = tmp_path / "empty.png"
    with pytest.raises(OSError, match=r"empty\.png: PNG encoding failed"):
        write_image_atomic(p, np.zeros((0, 0, 3), np.uint8), order="bgr")
    assert not list(tmp_path.iterdir())  # nothing written, not even a temporary file
    with pytest.raises(ValueError, match=r"a\.tif.*\.png, \.jpg or \.jpeg"):
        write_image_atomic(tmp_path / "a.tif", rgb_image(), order="rgb")
    with pytest.raises(ValueError, match=r"b\.png.*'rgb' or 'bgr'"):
        write_image_atomic(tmp_path / "b.png", rgb_image(), order="RGB")
