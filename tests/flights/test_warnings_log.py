import sys
import warnings

import pytest

from windowcount.flights import flight
from windowcount.flights.warnings_log import FlightWarning, record_warning


def test_record_warning_keeps_and_emits():
    notes: list[str] = ["earlier"]
    with pytest.warns(FlightWarning, match="frame x skipped") as caught:
        record_warning(notes, "frame x skipped")
    assert notes == ["earlier", "frame x skipped"]
    assert len(caught) == 1


def test_record_warning_names_the_callers_caller():
    """stacklevel 3: a reader recording a warning points at the code that called the reader."""
    def reader(notes):
        record_warning(notes, "repaired")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        line = sys._getframe().f_lineno + 1
        reader([])
    assert (caught[0].filename, caught[0].lineno) == (__file__, line)


def test_flight_warning_is_still_importable_from_flight():
    assert flight.FlightWarning is FlightWarning



def _named_here(caught, line: int) -> list[tuple[str, bool]]:
    """Each warning (its message's end) and whether it names ``line`` of this file."""
    return [(str(w.message)[-60:], w.filename == __file__ and w.lineno == line) for w in caught]


def test_every_warning_of_a_flight_names_the_readers_caller(tmp_path):
    """However deep in the reader a repair is noticed, its warning points at the code that read the
    flight (as it did when read_flight was one function)."""
    import cv2
    import numpy as np

    from windowcount.flights.flight import load_frame, read_detections, read_flight
    from windowcount.flights.tello_log import format_log_line

    names = [f"a_000{h}.png" for h in (100, 130, 160, 190)]
    for n in names:
        (tmp_path / "images").mkdir(exist_ok=True)
        cv2.imwrite(str(tmp_path / "images" / n), np.zeros((6, 8, 3), np.uint8))
    (tmp_path / "images" / names[3]).write_bytes(b"not a png")

    def state(h, roll=0):
        return {"pitch": 1, "roll": roll, "yaw": 3, "tof": 6553, "h": h, "bat": 80, "time": h / 10}

    log = [format_log_line(names[0], state(100)), format_log_line(names[0], state(100)),  # logged twice
           format_log_line(names[1], state(-80, roll=400)),  # below take-off, roll out of range
           format_log_line("ghost_000500.png", state(500)), format_log_line(names[3], state(190))]  # names[2] unlogged
    (tmp_path / "images" / "myfile.txt").write_text("\n".join(log) + "\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        line = sys._getframe().f_lineno + 1
        flight = read_flight(tmp_path)
    named = _named_here(caught, line)
    assert len(named) == 6 and all(here for _, here in named), named
    assert len(flight.warnings) == 6
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        line = sys._getframe().f_lineno + 1
        load_frame(flight, 3)
    named = _named_here(caught, line)
    assert len(named) == 1 and all(here for _, here in named), named
    csv = tmp_path / "d.csv"
    csv.write_text(f"image,x1,y1,x2,y2\n{names[0]},1,2,3,4\nghost.png,1,2,3,4\n{names[0]},nan,2,3,4\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        line = sys._getframe().f_lineno + 1
        read_detections(csv, flight)
    named = _named_here(caught, line)
    assert len(named) == 2 and all(here for _, here in named), named

    (tmp_path / "images" / "myfile.txt").unlink()  # no telemetry: heights from the names
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        line = sys._getframe().f_lineno + 1
        read_flight(tmp_path)
    named = _named_here(caught, line)
    assert named and all(here for _, here in named), named
