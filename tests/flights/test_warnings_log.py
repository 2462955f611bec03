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
