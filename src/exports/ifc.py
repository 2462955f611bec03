"""The facade elevation as an IFC4 model, for BIM tools: storeys and the counted windows in them.

The spatial tree is the one IFC asks for (IfcProject / IfcSite / IfcBuilding / one
IfcBuildingStorey per storey, aggregated), lengths in metres. Each storey sits at its floor
(``Elevation`` and its placement's z). Each counted window is an IfcWindow named after its
count.json id, contained in its storey, placed relative to the storey with its lower-left corner
at (x_left, 0, y_bottom - floor): the facade is the building's XZ plane, so a window's width
runs along X and its height along Z; its body is a thin box behind the plane (+Y), enough for a
viewer to show it.
"""
from __future__ import annotations

from pathlib import Path

import ifcopenshell
import ifcopenshell.api.aggregate
import ifcopenshell.api.context
import ifcopenshell.api.geometry
import ifcopenshell.api.project
import ifcopenshell.api.root
import ifcopenshell.api.spatial
import ifcopenshell.api.unit
import numpy as np

from windowcount.atomic_io import atomic_write_with
from windowcount.exports.elevation import FacadeElevation

__all__ = ["WINDOW_DEPTH_M", "facade_ifc", "write_facade_ifc"]

WINDOW_DEPTH_M = 0.05  # the thin box drawn for a window: a pane's depth, not a measured one


def _translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def facade_ifc(elevation: FacadeElevation, *, name: str) -> ifcopenshell.file:
    """A new IFC4 model of ``elevation``; ``name`` names the project and the building."""
    model = ifcopenshell.api.project.create_file(version="IFC4")
    api = ifcopenshell.api
    project = api.root.create_entity(model, ifc_class="IfcProject", name=name)
    api.unit.assign_unit(model, units=[api.unit.add_si_unit(model, unit_type=t)
                                       for t in ("LENGTHUNIT", "AREAUNIT", "VOLUMEUNIT")])
    context = api.context.add_context(model, context_type="Model")
    body = api.context.add_context(model, context_type="Model", context_identifier="Body",
                                   target_view="MODEL_VIEW", parent=context)
    site = api.root.create_entity(model, ifc_class="IfcSite", name="Site")
    building = api.root.create_entity(model, ifc_class="IfcBuilding", name=name)
    api.aggregate.assign_object(model, products=[site], relating_object=project)
    api.aggregate.assign_object(model, products=[building], relating_object=site)
    # placements after aggregation: the API places each relative to its parent's placement
    api.geometry.edit_object_placement(model, product=site)
    api.geometry.edit_object_placement(model, product=building)

    floors = np.asarray(elevation.storey_floors_m).tolist()
    storeys = []
    for n, floor in enumerate(floors, start=1):
        storey = api.root.create_entity(model, ifc_class="IfcBuildingStorey", name=f"Storey {n}")
        storey.Elevation = floor
        storeys.append(storey)
    if storeys:
        api.aggregate.assign_object(model, products=storeys, relating_object=building)
    for storey, floor in zip(storeys, floors):
        api.geometry.edit_object_placement(model, product=storey, matrix=_translation(0.0, 0.0, floor))

    boxes = elevation.windows
    sizes = np.round(boxes[:, 2:] - boxes[:, :2], 6).tolist()  # as the elevation: no float noise
    for box, (w, h), wid, k in zip(boxes.tolist(), sizes, elevation.window_ids.tolist(),
                                   elevation.storey_of.tolist()):
        window = api.root.create_entity(model, ifc_class="IfcWindow", name=f"Window {wid}")
        window.Tag = str(wid)
        window.OverallWidth, window.OverallHeight = w, h
        api.spatial.assign_container(model, products=[window], relating_structure=storeys[k])
        # the matrix is in the building's frame: the API makes it relative to the storey's placement
        api.geometry.edit_object_placement(model, product=window, matrix=_translation(box[0], 0.0, box[1]))
        rep = api.geometry.add_wall_representation(model, context=body, length=w, height=h,
                                                   thickness=WINDOW_DEPTH_M)
        api.geometry.assign_representation(model, product=window, representation=rep)
    return model


def write_facade_ifc(path: str | Path, elevation: FacadeElevation, name: str) -> Path:
    """Write ``elevation`` as an IFC4 file at ``path`` atomically (a temp path beside it, then
    ``os.replace``). Returns ``path``."""
    model = facade_ifc(elevation, name=name)
    model.header.file_name.name = Path(path).name  # not the temp file's name
    return atomic_write_with(path, lambda tmp: model.write(str(tmp)))
