"""text_io.read_text, the one reader of the project's text inputs (telemetry, detections,
sequence.yaml): a FIFO, a folder, a symlink loop or an unreadable file is one line naming it,
never a wait or a traceback."""
import os

import pytest
from windowcount.text_io import TextFileError, read_text


def test_a_fifo_a_folder_and_a_symlink_loop_are_named(tmp_path):
    fifo = tmp_path / "telemetry.csv"
    os.mkfifo(fifo)
    with pytest.raises(TextFileError, match=r"telemetry.csv: is not a regular file \(a FIFO"):
        read_text(fifo, expected="a telemetry CSV")  # returns at once: nothing is waited on
    with pytest.raises(TextFileError, match="is a folder; expected a file with a telemetry CSV"):
        read_text(tmp_path, expected="a telemetry CSV")
    loop = tmp_path / "loop.csv"
    loop.symlink_to(loop)
    with pytest.raises(TextFileError, match=r"loop.csv: cannot be read \("):
        read_text(loop, expected="a telemetry CSV")
    with pytest.raises(FileNotFoundError, match="missing.csv: file not found"):
        read_text(tmp_path / "missing.csv", expected="a telemetry CSV")
    ok = tmp_path / "ok.csv"
    ok.write_text("\ufeffimage,height_m\n")
    assert read_text(ok, expected="x") == "image,height_m\n"
