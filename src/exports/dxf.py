"""The facade elevation as a DXF drawing (metres), for CAD: outline, windows, storey floors, labels.

One layer per kind of thing, each its own colour, so a CAD user can hide or restyle them:
``FACADE`` (the outline, one closed polyline), ``WINDOWS`` (one closed polyline per counted
window), ``STOREYS`` (one line per storey floor across the facade) and ``LABELS`` (each window's
count.json id at its centre, "storey N" left of the outline, N = 1 for the lowest).
"""
from __future__ import annotations

import logging
from pathlib import Path

import ezdxf
import numpy as np
from ezdxf import units
from ezdxf.document import Drawing
from ezdxf.enums import TextEntityAlignment

from windowcount.atomic_io import atomic_write_with
from windowcount.exports.elevation import FacadeElevation

# ezdxf logs its own housekeeping at INFO ("creating ACAD_GROUP dictionary"): not for count's terminal
logging.getLogger("ezdxf").setLevel(logging.WARNING)

__all__ = ["LAYERS", "facade_dxf", "write_facade_dxf"]

# layer -> AutoCAD colour index: white/black, blue, green, red
LAYERS = {"FACADE": 7, "WINDOWS": 5, "STOREYS": 3, "LABELS": 1}
_LABEL_HEIGHT_M = 0.25  # readable next to a ~1 m window at a whole-facade zoom
_STOREY_LABEL_GAP_M = 0.3  # space between "storey N" and the outline's left edge


def facade_dxf(elevation: FacadeElevation) -> Drawing:
    """A new ezdxf document drawing ``elevation`` in its modelspace (x right, y up, metres)."""
    doc = ezdxf.new("R2010", setup=True)
    doc.units = units.M  # $INSUNITS = 6
    doc.header["$MEASUREMENT"] = 1  # metric
    for name, colour in LAYERS.items():
        doc.layers.add(name, color=colour)
    msp = doc.modelspace()
    w, h = elevation.width_m, elevation.height_m
    msp.add_lwpolyline([(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)], close=True, dxfattribs={"layer": "FACADE"})

    boxes = elevation.windows
    # corners (K, 4, 2) counter-clockwise from the lower left, centres (K, 2)
    corners = boxes[:, [[0, 1], [2, 1], [2, 3], [0, 3]]]
    centres = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    text = {"layer": "LABELS", "height": _LABEL_HEIGHT_M}
    for quad, centre, wid in zip(corners.tolist(), centres.tolist(), elevation.window_ids.tolist()):
        msp.add_lwpolyline(quad, close=True, dxfattribs={"layer": "WINDOWS"})
        msp.add_text(str(wid), dxfattribs=text).set_placement(centre, align=TextEntityAlignment.MIDDLE_CENTER)

    for n, floor in enumerate(np.asarray(elevation.storey_floors_m).tolist(), start=1):
        msp.add_line((0.0, floor), (w, floor), dxfattribs={"layer": "STOREYS"})
        # just above its floor line, right-aligned against the outline's left edge
        msp.add_text(f"storey {n}", dxfattribs=text).set_placement(
            (-_STOREY_LABEL_GAP_M, floor + 0.5 * _LABEL_HEIGHT_M), align=TextEntityAlignment.BOTTOM_RIGHT)
    return doc


def write_facade_dxf(path: str | Path, elevation: FacadeElevation) -> Path:
    """Write ``elevation`` as a DXF file at ``path`` atomically (a temp file beside it, then
    ``os.replace``). Returns ``path``."""
    doc = facade_dxf(elevation)
    return atomic_write_with(path, lambda tmp: doc.saveas(tmp))
