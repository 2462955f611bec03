"""A UAV flight along a facade, in one import: what ``windowcount.flights.flight`` has always offered.

The work lives in one module each: :mod:`~windowcount.flights.record` (the :class:`Flight`
record, :class:`FlightError`), :mod:`~windowcount.flights.folder` (:func:`read_flight`: a flight
folder, its ``sequence.yaml`` and the choice of telemetry source),
:mod:`~windowcount.flights.telemetry` (the telemetry parsers), :mod:`~windowcount.flights.poses`
(log entries joined to frames, checked, ordered, repaired), :mod:`~windowcount.flights.frame_names`
(heights in file names), :mod:`~windowcount.flights.frames` (decoding a frame),
:mod:`~windowcount.flights.detections` (:func:`read_detections`, given detections) and
:mod:`~windowcount.flights.warnings_log` (:class:`FlightWarning`, the one warning recorder).
"""
from __future__ import annotations

from windowcount.flights.detections import read_detections
from windowcount.flights.folder import DEFAULT_PITCH_OFFSET_DEG, read_flight
from windowcount.flights.frame_names import height_suffix
from windowcount.flights.frames import load_frame, read_frame
from windowcount.flights.poses import VALID_RANGES
from windowcount.flights.record import POSE_FIELDS, Flight, FlightError
from windowcount.flights.telemetry import TELEMETRY_COLUMNS, parse_dji_xmp, sync_states
from windowcount.flights.warnings_log import FlightWarning, record_warning

__all__ = [
    "Flight",
    "FlightError",
    "FlightWarning",
    "read_flight",
    "read_detections",
    "load_frame",
    "read_frame",
    "parse_dji_xmp",
    "height_suffix",
    "sync_states",
    "record_warning",
    "DEFAULT_PITCH_OFFSET_DEG",
    "VALID_RANGES",
    "POSE_FIELDS",
    "TELEMETRY_COLUMNS",
]
