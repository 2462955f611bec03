"""Atomic writes: plain-file mode (0644 under umask 022), old file kept on failure, no temp left."""
import os
import stat

import pytest

from windowcount.atomic_io import atomic_write_bytes, atomic_write_text, atomic_write_with


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_files_get_the_mode_of_a_plain_open(tmp_path, umask_022):
    atomic_write_bytes(tmp_path / "a.bin", b"\x00\x01")
    atomic_write_text(tmp_path / "sub" / "b.txt", "ok\n")
    atomic_write_with(tmp_path / "c.dat", lambda p: p.write_bytes(b"c"))
    for name in ("a.bin", "sub/b.txt", "c.dat"):
        assert _mode(tmp_path / name) == 0o644, name
    assert (tmp_path / "sub" / "b.txt").read_text() == "ok\n"


def test_mode_follows_the_umask(tmp_path):
    old = os.umask(0o077)
    try:
        atomic_write_text(tmp_path / "private.txt", "x")
    finally:
        os.umask(old)
    assert _mode(tmp_path / "private.txt") == 0o600


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "out.safetensors"
    atomic_write_bytes(target, b"old")

    def fail_half_way(p):
        p.write_bytes(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write_with(target, fail_half_way)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.safetensors"]


def test_writer_sees_a_temp_path_with_the_target_suffix(tmp_path):
    seen = []

    def write(p):
        seen.append(p)
        assert p.parent == tmp_path and p.suffix == ".png" and p != tmp_path / "img.png"
        p.write_bytes(b"png")

    assert atomic_write_with(tmp_path / "img.png", write) == tmp_path / "img.png"
    assert (tmp_path / "img.png").read_bytes() == b"png" and not seen[0].exists()


def test_safetensors_save_file_gets_the_plain_mode_too(tmp_path, umask_022):
    # save_file swaps in a 0600 file of its own; the writer must still end at 0644
    np = pytest.importorskip("numpy")
    st = pytest.importorskip("safetensors.numpy")
    out = atomic_write_with(tmp_path / "m.safetensors", lambda p: st.save_file({"w": np.ones(3, np.float32)}, str(p)))
    assert _mode(out) == 0o644 and st.load_file(str(out))["w"].tolist() == [1.0, 1.0, 1.0]
    assert [p.name for p in tmp_path.iterdir()] == ["m.safetensors"]
