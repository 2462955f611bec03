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


# ----------------------------------------------------------------------------- reading: limits, truncation
import struct
import zlib

from windowcount import image_io
from windowcount.image_io import ImageTooLarge, TruncatedImage, decode_rgb, image_size


def png_header_only(path, w: int, h: int):
    """A PNG whose header claims ``w`` x ``h`` (1-bit grey) with a tiny body: a decompression bomb's
    shape on disk without its cost (the pixels are never decoded)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))
    return path


def noisy_jpeg(path, w: int = 64, h: int = 48):
    noisy = np.random.default_rng(1).integers(0, 256, (h, w, 3), dtype=np.uint8)
    return write_image_atomic(path, noisy, order="rgb", jpeg_quality=90)


def test_pixel_limit_is_checked_from_the_header_before_decoding(tmp_path):
    bomb = png_header_only(tmp_path / "bomb.png", 20000, 20000)
    assert bomb.stat().st_size < 1000
    for read in (image_size, decode_rgb):
        with pytest.raises(ImageTooLarge, match=r"bomb\.png: 20000x20000 = 400000000 pixels.* limit of 100000000"):
            read(bomb)
    assert read_rgb(bomb) is None  # the None-on-failure form refuses it too


def test_pixel_limit_env_var_and_module_constant(tmp_path, monkeypatch):
    p = write_image_atomic(tmp_path / "a.png", rgb_image(), order="rgb")  # 7x6 = 42 pixels
    monkeypatch.setenv("WINDOWCOUNT_MAX_IMAGE_PIXELS", "40")
    with pytest.raises(ImageTooLarge, match=r"a\.png: 7x6 = 42 pixels.*limit of 40 pixels.*WINDOWCOUNT_MAX_IMAGE_PIXELS"):
        image_size(p)
    assert read_rgb(p) is None
    monkeypatch.setenv("WINDOWCOUNT_MAX_IMAGE_PIXELS", "42")
    assert image_size(p) == (6, 7) and read_rgb(p).shape == (6, 7, 3)
    monkeypatch.setenv("WINDOWCOUNT_MAX_IMAGE_PIXELS", "many")
    with pytest.raises(ValueError, match=r"WINDOWCOUNT_MAX_IMAGE_PIXELS='many'.*positive integer"):
        image_size(p)
    monkeypatch.delenv("WINDOWCOUNT_MAX_IMAGE_PIXELS")
    monkeypatch.setattr(image_io, "MAX_IMAGE_PIXELS", 41)
    with pytest.raises(ImageTooLarge, match="limit of 41 pixels"):
        decode_rgb(p)


def test_pil_bomb_check_is_replaced_by_the_one_limit(tmp_path, monkeypatch):
    # above PIL's own limit (2 x 89 Mpx raises in PIL) but under a raised limit: the header is read
    bomb = png_header_only(tmp_path / "big.png", 20000, 10000)
    monkeypatch.setenv("WINDOWCOUNT_MAX_IMAGE_PIXELS", str(300_000_000))
    assert image_size(bomb) == (10000, 20000)


def test_truncated_jpeg_and_png_are_refused(tmp_path):
    full = noisy_jpeg(tmp_path / "full.jpg")
    data = full.read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[: len(data) * 2 // 3])  # header intact: the size still reads
    assert read_rgb(full).shape == (48, 64, 3)
    with pytest.raises(TruncatedImage, match=r"cut\.jpg: truncated JPEG"):
        image_size(cut)
    with pytest.raises(TruncatedImage, match=r"cut\.jpg: truncated JPEG"):
        decode_rgb(cut)
    assert read_rgb(cut) is None
    png = write_image_atomic(tmp_path / "full.png", np.random.default_rng(2).integers(0, 256, (40, 50, 3), np.uint8),
                             order="rgb")
    cut_png = tmp_path / "cut.png"
    cut_png.write_bytes(png.read_bytes()[:-40])
    with pytest.raises(TruncatedImage, match=r"cut\.png: truncated PNG"):
        image_size(cut_png)
    assert read_rgb(cut_png) is None
    # padding after the end marker (some cameras write it) is not truncation
    padded = tmp_path / "padded.jpg"
    padded.write_bytes(data + b"\0" * 100)
    assert image_size(padded) == (48, 64) and read_rgb(padded).shape == (48, 64, 3)


def test_unreadable_errors_name_the_file(tmp_path):
    p = tmp_path / "text.png"
    p.write_bytes(b"not an image at all")
    with pytest.raises(OSError, match=r"text\.png: unreadable image"):
        image_size(p)
    with pytest.raises(OSError, match=r"text\.png: unreadable image"):
        decode_rgb(p)
    assert read_rgb(p) is None and read_rgb(tmp_path / "missing.png") is None


def test_truncated_bmp_is_refused_when_decoded(tmp_path):
    import cv2 as _cv2

    p = tmp_path / "a.bmp"
    _cv2.imwrite(str(p), np.full((20, 30, 3), 90, np.uint8))
    p.write_bytes(p.read_bytes()[:-300])
    with pytest.raises(TruncatedImage, match=r"a\.bmp: truncated or corrupt BMP"):
        decode_rgb(p)
    assert read_rgb(p) is None
